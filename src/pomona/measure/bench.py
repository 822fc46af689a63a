"""Speed of the sizing stage: ms per frame at 1920×1080 with ~30 fruit, per method, one thread.

The frame is a rendered ``tree-row`` scene on the Azure Kinect 1080p sensor with ``n_fruits``
fruit, sized from its ground-truth masks (so the figure is the sizing stage alone, depth
registration included; its own time is the last row).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from pomona.measure.register import align_depth
from pomona.measure.size import METHODS, measure_fruits


def bench_sizing(
    *, methods: Sequence[str] | None = None, n_fruits: int = 30, repeats: int = 3, seed: int = 0
) -> dict[str, Any]:
    """Median wall time of :func:`measure_fruits` per method over ``repeats`` runs."""
    import cv2

    from pomona.synth import generate_scene, render_rgbd

    cv2.setNumThreads(1)
    scene = generate_scene("tree-row", seed=seed, sensor="azure-kinect-1080p", n_fruits=n_fruits)
    lf = render_rgbd(scene)
    rows = []
    for method in methods or list(METHODS):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            measure_fruits(lf.frame, lf.truth, method=method)
            times.append(1000.0 * (time.perf_counter() - t0))
        ms = float(np.median(times))
        rows.append(
            {"method": method, "ms_per_frame": ms, "ms_per_fruit": ms / max(len(lf.truth), 1)}
        )
    assert lf.truth.masks is not None
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        align_depth(lf.frame, lf.truth.masks, boxes_xyxy_px=lf.truth.xyxy_px)
        times.append(1000.0 * (time.perf_counter() - t0))
    ms = float(np.median(times))
    rows.append(
        {
            "method": "(depth registration, included above)",
            "ms_per_frame": ms,
            "ms_per_fruit": ms / max(len(lf.truth), 1),
        }
    )
    h, w = lf.frame.shape_hw
    return {
        "resolution": f"{w}x{h}",
        "fruits": len(lf.truth),
        "repeats": repeats,
        "threads": "1 (OpenCV); BLAS threads per OMP_NUM_THREADS="
        + os.environ.get("OMP_NUM_THREADS", "unset"),
        "rows": rows,
    }
