"""Speed of :func:`~pomona.depthsphere.recognise` on 640×480 F200 depth frames, one thread."""

from __future__ import annotations

import contextlib
import statistics
import time
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

__all__ = ["bench_recognise"]

_SCENES = (
    ("isolated-fruit", 0),
    ("isolated-leaf", 0),
    ("fruit-leaf", 0),
    ("occlusion-little", 0),
    ("occlusion-serious", 0),
    ("close-shot", 0),
    ("close-shot", 1),
    ("close-shot", 2),
)


@contextlib.contextmanager
def _one_thread() -> Iterator[None]:
    import cv2

    previous = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(previous)


def bench_recognise(*, repeats: int = 20) -> dict[str, Any]:
    """Median wall-clock and CPU (process) milliseconds per frame of the paper's method (plane
    and sphere cuts), the earlier successive-cut variant and the improved (arc) variant on eight
    synthetic close shots (F200 640×480), with OpenCV on one thread (numpy's element-wise work
    is single-threaded)."""
    from pomona.depthsphere.recognise import (
        PAPER_PARAMS,
        improved_params,
        recognise,
        successive_params,
    )
    from pomona.synth import generate_scene, render_rgbd

    frames = []
    for preset, seed in _SCENES:
        f = render_rgbd(generate_scene(preset, seed=seed, variety="jiangxinzhou-tangerine"))
        frames.append((preset, seed, f.frame.require_depth(), f.frame.require_intrinsics()))
    methods = {
        "paper": PAPER_PARAMS,
        "paper-sphere": replace(PAPER_PARAMS, cut_mode="sphere"),
        "successive": successive_params(),
        "improved": improved_params(),
    }
    rows = []
    with _one_thread():
        for preset, seed, depth, intr in frames:
            row: dict[str, Any] = {"scene": f"{preset}:{seed}"}
            for name, params in methods.items():
                recognise(depth, intr, params=params)
                ts, cpu = [], []
                for _ in range(repeats):
                    t0, c0 = time.perf_counter(), time.process_time()
                    recognise(depth, intr, params=params)
                    cpu.append((time.process_time() - c0) * 1000)
                    ts.append((time.perf_counter() - t0) * 1000)
                row[f"{name}_ms"] = round(statistics.median(ts), 2)
                row[f"{name}_cpu_ms"] = round(statistics.median(cpu), 2)
            rows.append(row)
    summary: dict[str, Any] = {
        "resolution": "640x480",
        "threads": "1 (cv2.setNumThreads(1))",
        "repeats": repeats,
        "target_ms": 10.0,
    }
    for name in methods:
        summary[f"{name}_median_ms"] = round(statistics.median(r[f"{name}_ms"] for r in rows), 2)
        summary[f"{name}_max_ms"] = round(max(r[f"{name}_ms"] for r in rows), 2)
        summary[f"{name}_median_cpu_ms"] = round(
            statistics.median(r[f"{name}_cpu_ms"] for r in rows), 2
        )
    summary["rows"] = rows
    return summary
