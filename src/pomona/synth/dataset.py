"""Render a preset into a dataset that pomona's own readers load.

``render_dataset`` writes pomona's dataset format through :func:`pomona.io.datasets.write_dataset`
(COCO-style ``annotations.json`` with pomona's extensions, PNG colour in ``images/``, 16-bit PNG
depth in millimetres in ``depth/``, 16-bit IR in ``ir/``, 16-bit semantic maps, the camera pose
and the 3D fruit per frame), so :func:`pomona.io.datasets.open_dataset` reads synthetic and real
data through the same code. Beside it:

* ``synth.json``: the preset, seed, overrides, per-frame seeds and the scene parameters drawn;
* stereo presets: ``right/<frame>.png`` (the right image), ``disparity/<frame>.png`` (true
  disparity, KITTI encoding: uint16 = round(256·d), 0 = none) and the rig in ``synth.json``; the
  dataset frames are the left images;
* ``previews/``: preview PNGs of the first frames (``previews=k``).

Frame ``i`` uses the seed :func:`frame_seed` ``(seed, i)``, so any frame can be re-rendered alone
and the same arguments always give the same bytes.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pomona.core.labeled import LabeledFrame
from pomona.errors import InputError
from pomona.synth.presets import PRESETS, generate_scene, preset_sensor
from pomona.synth.previews import stereo_left_frame, write_previews
from pomona.synth.render import render_rgbd
from pomona.synth.scene import Scene
from pomona.synth.sensors import get_sensor
from pomona.synth.stereo import StereoSample, render_stereo

__all__ = ["frame_seed", "render_dataset", "render_sample"]


def frame_seed(seed: int, index: int) -> int:
    """The scene seed of frame ``index`` of a dataset rendered with ``seed`` (31-bit)."""
    state = np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint32)
    return int(state[0]) >> 1


def _is_stereo(preset: str, overrides: dict[str, Any]) -> bool:
    sensor = get_sensor(overrides.get("sensor") or preset_sensor(preset))
    return sensor.kind == "stereo"


def render_sample(scene: Scene, *, noise: bool = True) -> LabeledFrame | StereoSample:
    """:func:`render_stereo` for stereo sensors, :func:`render_rgbd` otherwise."""
    if scene.sensor.kind == "stereo":
        return render_stereo(scene, noise=noise)
    return render_rgbd(scene, noise=noise)


def render_dataset(
    preset: str,
    *,
    n: int,
    seed: int,
    out: str | Path,
    progress: bool = False,
    previews: int = 0,
    noise: bool = True,
    overwrite: bool = False,
    on_frame: Callable[[str], None] | None = None,
    **overrides: Any,
) -> Path:
    """Render ``n`` frames of ``preset`` into the dataset folder ``out`` and return its path.

    Args:
        preset: a name in :data:`~pomona.synth.PRESETS`.
        n: number of frames (>= 1).
        seed: dataset seed; frame ``i`` uses :func:`frame_seed` ``(seed, i)``.
        out: folder to create (must be empty or absent unless ``overwrite``).
        progress: show a progress bar on stderr.
        previews: write preview PNGs of the first ``previews`` frames into ``out/previews``.
        noise: False renders ideal sensors.
        overwrite: allow writing into a non-empty folder.
        on_frame: called with each frame id once the frame is rendered (progress reporting).
        **overrides: passed to :func:`~pomona.synth.generate_scene` for every frame.
    """
    from pomona.io.datasets import write_dataset

    if preset not in PRESETS:
        raise InputError("preset", f"one of {sorted(PRESETS)}", repr(preset))
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError("n", "an integer >= 1", repr(n))
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise InputError("out", "a folder path", f"{root} is a file")
    if root.is_dir() and any(root.iterdir()) and not overwrite:
        raise InputError(
            "out", "an empty or new folder (or overwrite=True)", f"{root} is not empty"
        )
    stereo = _is_stereo(preset, overrides)
    records: list[dict[str, Any]] = []
    rig: dict[str, Any] | None = None

    def frames() -> Iterator[LabeledFrame]:
        nonlocal rig
        for i in range(n):
            s = frame_seed(seed, i)
            scene = generate_scene(preset, seed=s, **overrides)
            scene = scene.with_(frame_id=f"{preset}-{i:05d}")
            sample = render_sample(scene, noise=noise)
            rec: dict[str, Any] = {
                "frame_id": scene.frame_id,
                "seed": s,
                "params": dict(scene.params),
                "n_fruits_in_scene": len(scene.fruits),
            }
            if isinstance(sample, StereoSample):
                lf = stereo_left_frame(sample)
                rig = sample.frame.rig.to_dict()
                _write_stereo_extras(root, scene.frame_id, sample)
                rec["right"] = f"right/{scene.frame_id}.png"
                rec["disparity"] = f"disparity/{scene.frame_id}.png"
            else:
                lf = sample
            if i < previews:
                write_previews(sample, root / "previews", stem=scene.frame_id)
            records.append(rec)
            if on_frame is not None:
                on_frame(scene.frame_id)
            yield lf

    root.mkdir(parents=True, exist_ok=True)
    if progress:
        from pomona._progress import progress_bar

        with progress_bar() as bar:
            task = bar.add_task(f"synth {preset}", total=n)

            def ticking() -> Iterator[LabeledFrame]:
                for lf in frames():
                    yield lf
                    bar.advance(task)

            write_dataset(ticking(), root, format="pomona", overwrite=True)
    else:
        write_dataset(frames(), root, format="pomona", overwrite=True)
    meta = {
        "generator": "pomona.synth",
        "preset": preset,
        "description": PRESETS[preset],
        "seed": int(seed),
        "n": n,
        "noise": noise,
        "overrides": {k: _jsonable(v) for k, v in sorted(overrides.items())},
        "stereo_rig": rig if stereo else None,
        "frames": records,
    }
    (root / "synth.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return root


def _jsonable(v: Any) -> Any:
    if isinstance(v, str | int | float | bool) or v is None:
        return v
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    return getattr(v, "name", repr(v))


def _write_stereo_extras(root: Path, frame_id: str, sample: StereoSample) -> None:
    (root / "right").mkdir(parents=True, exist_ok=True)
    (root / "disparity").mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(sample.frame.right_rgb[:, :, ::-1]))
    assert ok
    (root / "right" / f"{frame_id}.png").write_bytes(buf.tobytes())
    d = np.nan_to_num(sample.disparity_px.astype(np.float64), nan=0.0)
    kitti = np.clip(np.round(d * 256.0), 0, 65535).astype(np.uint16)
    ok, buf = cv2.imencode(".png", kitti)
    assert ok
    (root / "disparity" / f"{frame_id}.png").write_bytes(buf.tobytes())
