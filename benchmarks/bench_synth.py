"""Render time per frame of each synthetic preset, one thread, native resolution.

Usage::

    python benchmarks/bench_synth.py [--json] [--repeats N] [--preset NAME ...] [--scale S]

Prints one row per preset: image size, number of primitives, scene generation and render time
(median of the repeats, stereo presets render both images).
"""

from __future__ import annotations

# isort: off
import _one_thread  # noqa: F401  (first, before NumPy: one BLAS/OpenMP thread)

# isort: on

import argparse
import json
import sys

import cv2

from pomona.synth.bench import bench_synth


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--preset", action="append", default=None)
    parser.add_argument("--scale", type=float, default=None, help="resolution scale")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    result = bench_synth(
        presets=args.preset, repeats=args.repeats, seed=args.seed, resolution_scale=args.scale
    )
    result["cv2_threads"] = cv2.getNumThreads()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"pomona.synth render time, 1 thread (OMP={result['threads']['OMP_NUM_THREADS']}, "
        f"cv2={result['cv2_threads']}), median of {args.repeats}"
    )
    print(
        f"{'preset':20s} {'size':>10s} {'objects':>8s} {'fruit':>6s} {'gen ms':>8s} "
        f"{'render ms':>10s}"
    )
    for name, r in result["presets"].items():
        size = f"{r['width']}x{r['height']}" + ("x2" if r["stereo"] else "")
        print(
            f"{name:20s} {size:>10s} {r['objects']:8d} {r['fruits']:6d} "
            f"{r['generate_ms']:8.1f} {r['render_ms']:10.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
