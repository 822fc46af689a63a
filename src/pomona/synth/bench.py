"""Render-time benchmark of the synthetic presets (``benchmarks/bench_synth.py``).

Times scene generation and rendering separately, per preset at the sensor's native resolution,
in the calling process: set ``OMP_NUM_THREADS=1`` (and friends) *before* numpy is imported for a
one-core figure, as the benchmark script does. The median of ``repeats`` renders is reported (the
first, which warms caches, is not counted when ``repeats > 1``).
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from pomona.synth.dataset import render_sample
from pomona.synth.layouts import Builder
from pomona.synth.lighting import make_lighting
from pomona.synth.presets import PRESETS, generate_scene
from pomona.synth.scene import Background, Scene, look_at
from pomona.synth.sensors import get_sensor
from pomona.synth.varieties import get_variety

__all__ = ["SIMPLE_SCENE", "bench_synth", "simple_scene"]

SIMPLE_SCENE = "simple-20"
"""Name of the reference scene of the issue's speed target: 640×480 RGB-D, about 20 objects."""


def simple_scene(*, seed: int = 0, resolution_scale: float | None = None) -> Scene:
    """The speed reference: an F200 640×480 view of 4 citrus fruit with their stems, 8 leaves and
    4 branches in front of the orchard background (20 primitives)."""
    rng = np.random.default_rng(seed)
    b = Builder(rng)
    variety = get_variety("gannan-navel-orange")
    pose = look_at([0.0, 0.0, 1.0], [0.0, 1.0, 1.0])
    xs = (-0.12, -0.04, 0.04, 0.12)
    for x in xs:
        b.fruits.append(b.hang_fruit(variety, (x, 0.45, 1.12)))
    b.add_polyline(
        [(-0.4, 0.47, 1.13), (-0.1, 0.46, 1.12), (0.1, 0.46, 1.13), (0.4, 0.48, 1.12)],
        radius_m=(0.008, 0.005),
    )
    b.add_polyline([(0.0, 0.5, 0.7), (0.0, 0.48, 1.12)], radius_m=0.01)
    for i in range(8):
        c = np.array([-0.2 + 0.055 * i, 0.42 + 0.01 * (i % 3), 1.05 + 0.06 * (i % 2)])
        b.add_leaf(
            b.make_leaf(
                variety,
                center_m=c,
                normal=(0.2 * (i - 4), -1.0, 0.4),
                major_axis=(1.0, 0.0, 0.3 * (i % 3)),
            ),
            check=False,
        )
    sensor = get_sensor("realsense-f200")
    if resolution_scale is not None:
        sensor = sensor.scaled(resolution_scale)
    return b.scene(
        preset=SIMPLE_SCENE,
        seed=seed,
        sensor=sensor,
        camera_pose=pose,
        lighting=make_lighting("sunny-front", forward=(0, 1, 0), rng=rng),
        background=Background(far_point_m=(0.0, 4.0, 0.0), far_normal=(0.0, -1.0, 0.0)),
        params={},
    )


def bench_synth(
    *,
    presets: Sequence[str] | None = None,
    repeats: int = 3,
    seed: int = 0,
    resolution_scale: float | None = None,
) -> dict[str, Any]:
    """Milliseconds per frame for each preset.

    Args:
        presets: names (default: :data:`SIMPLE_SCENE`, the issue's 640×480 ~20-object reference,
            then all of :data:`~pomona.synth.PRESETS`).
        repeats: renders per preset (the median is reported).
        seed: scene seed.
        resolution_scale: render smaller than native (None: native size).

    Returns:
        ``{"presets": {name: {"width", "height", "objects", "fruits", "generate_ms",
        "render_ms", "render_ms_all", "stereo"}}, "threads": ..., "python": ..., "machine": ...}``.
    """
    names = list(presets) if presets is not None else [SIMPLE_SCENE, *PRESETS]
    kw: dict[str, Any] = {}
    if resolution_scale is not None:
        kw["resolution_scale"] = resolution_scale
    out: dict[str, Any] = {}
    for name in names:
        t0 = time.perf_counter()
        if name == SIMPLE_SCENE:
            scene = simple_scene(seed=seed, resolution_scale=resolution_scale)
        else:
            scene = generate_scene(name, seed=seed, **kw)
        gen_ms = 1000 * (time.perf_counter() - t0)
        times = []
        for _ in range(max(1, repeats) + (1 if repeats > 1 else 0)):
            t1 = time.perf_counter()
            render_sample(scene)
            times.append(1000 * (time.perf_counter() - t1))
        counted = times[1:] if repeats > 1 else times
        k = scene.sensor.intrinsics
        out[name] = {
            "width": k.width,
            "height": k.height,
            "sensor": scene.sensor.name,
            "objects": scene.n_objects,
            "fruits": len(scene.fruits),
            "stereo": scene.sensor.kind == "stereo",
            "generate_ms": round(gen_ms, 1),
            "render_ms": round(statistics.median(counted), 1),
            "render_ms_all": [round(t, 1) for t in counted],
        }
    return {
        "presets": out,
        "threads": {
            key: os.environ.get(key)
            for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
        },
        "python": platform.python_version(),
        "machine": platform.processor() or platform.machine(),
        "repeats": repeats,
        "seed": seed,
    }
