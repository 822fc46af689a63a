"""``pomona run``: a pipeline over a dataset or over colour + depth files."""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import typer

from pomona.cli._console import kv_table, out, print_error, print_json, progress_bar
from pomona.cli.app import app
from pomona.core import CameraIntrinsics, LabeledFrame, RGBDFrame, SceneResult, StereoFrame
from pomona.errors import InputError


def _intrinsics_source(value: str | None) -> CameraIntrinsics | None:
    if value is None:
        return None
    from pomona.io import preset_intrinsics, read_intrinsics

    return read_intrinsics(value) if Path(value).exists() else preset_intrinsics(value)


Job = tuple[str, Callable[[], LabeledFrame | RGBDFrame | StereoFrame]]


def _jobs(
    inputs: list[Path],
    *,
    depth: list[Path],
    camera: CameraIntrinsics | None,
    rig: Path | None,
    format_: str | None,
    stereo: bool,
) -> tuple[Iterable[Job], int | None]:
    """The frames to process as lazy ``(frame_id, load)`` jobs, and their number if known."""
    from pomona.io import open_dataset, read_color, read_depth

    if stereo:
        from pomona.io import read_stereo_rig
        from pomona.stereo.localise import pairs_from_folder

        if rig is None or len(inputs) != 1:
            raise InputError("stereo input", "one folder of pairs and --rig FILE", f"{inputs}")

        def pair_jobs() -> Iterator[Job]:
            for i, pair in enumerate(pairs_from_folder(inputs[0], read_stereo_rig(rig))):
                if isinstance(pair, Exception):
                    yield f"pair-{i}", functools.partial(_raise, pair)
                else:
                    yield pair.frame_id, functools.partial(lambda p: p, pair)

        return pair_jobs(), None
    if len(inputs) == 1 and (inputs[0].is_dir() or inputs[0].suffix.lower() == ".json"):
        dataset = open_dataset(inputs[0], format=format_)

        def load_sample(i: int) -> LabeledFrame:
            sample = dataset[i]
            if camera is None:
                return sample
            return dataclasses.replace(sample, frame=sample.frame.with_intrinsics(camera))

        ids = dataset.frame_ids
        return [(ids[i], functools.partial(load_sample, i)) for i in range(len(dataset))], len(ids)
    if depth and len(depth) != len(inputs):
        raise InputError("--depth", f"{len(inputs)} depth files, one per image", str(len(depth)))

    def load_files(color: Path, depth_file: Path | None) -> RGBDFrame:
        depth_m = None if depth_file is None else read_depth(depth_file)
        return RGBDFrame(read_color(color), depth_m, camera, frame_id=color.stem)

    files = [
        (c.stem, functools.partial(load_files, c, depth[i] if depth else None))
        for i, c in enumerate(inputs)
    ]
    return files, len(files)


def _overrides(items: list[str]) -> dict[str, Any]:
    """``["detector.model=det.onnx", "measure.method=pinhole"]`` → a mapping for
    :meth:`PipelineConfig.with_params` (values read as YAML scalars)."""
    import yaml

    overrides: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or "." not in key:
            raise InputError("--set", "STAGE.PARAM=VALUE, e.g. detector.model=det.onnx", item)
        overrides[key.strip()] = yaml.safe_load(value)
    return overrides


def _raise(exc: Exception) -> LabeledFrame:
    raise exc


def _collect_truth_sizes(sample: LabeledFrame, truth: dict[str, list[float]]) -> None:
    """Add a labelled frame's caliper diameters (reference objects excluded) to ``truth``."""
    data = sample.truth.data
    fruit = ~np.asarray(data.get("is_reference", np.zeros(len(sample.truth), bool)), dtype=bool)
    for key in ("equatorial", "polar"):
        column = f"diameter_{key}_mm"
        if column in data:
            truth[key].extend(float(v) for v in np.asarray(data[column])[fruit])


@app.command()
def run(
    inputs: list[Path] = typer.Argument(
        ..., help="A dataset folder/annotation file, or colour image files (with --depth)."
    ),
    config: str = typer.Option(
        ..., "--config", "-c", help="Pipeline config: a built-in name or a YAML/JSON/TOML file."
    ),
    out_dir: Path = typer.Option(..., "--out", "-o", help="Output folder."),
    depth: list[Path] = typer.Option(
        [], "--depth", help="Depth files matching the colour images, in order."
    ),
    intrinsics: str | None = typer.Option(
        None, help="Calibration file or intrinsics preset name (overrides the dataset's)."
    ),
    format_: str | None = typer.Option(None, "--format", "-f", help="Dataset format."),
    rig: Path | None = typer.Option(
        None, help="Stereo calibration file, for stereo pipelines (INPUT: a folder of pairs)."
    ),
    hand_eye: Path | None = typer.Option(
        None,
        "--hand-eye",
        help="gripper_from_camera calibration file (pomona calibrate hand-eye): pick targets "
        "then include gripper-frame poses and deflection angles.",
    ),
    set_: list[str] = typer.Option(
        [],
        "--set",
        help="Set a stage parameter, STAGE.PARAM=VALUE (VALUE read as YAML), e.g. "
        "--set detector.model=det.onnx; repeatable.",
    ),
    overlays: bool = typer.Option(True, help="Write overlay images with the sizes."),
    json_: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    """Run a pipeline (e.g. ``rgbd-truth-masks``) frame by frame; a bad frame is reported and the
    others are processed; results.json, fruits.csv, overlays/, plots/ (and pick_targets.json for
    pipelines with a pick stage) go to --out."""
    from pomona.core import results_to_csv, results_to_json
    from pomona.io import write_color
    from pomona.pipeline import Pipeline, PipelineConfig, builtin_configs, frame_of, run_batch
    from pomona.report import draw_overlay, plot_size_distribution

    pipeline_config = PipelineConfig.load(config if config in builtin_configs() else Path(config))
    if set_:
        pipeline_config = pipeline_config.with_params(_overrides(set_))
    pipeline = Pipeline(pipeline_config)
    camera = _intrinsics_source(intrinsics)
    jobs, total = _jobs(
        inputs,
        depth=depth,
        camera=camera,
        rig=rig,
        format_=format_,
        stereo=pipeline.config.input == "stereo",
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    results: list[SceneResult] = []
    errors: dict[str, str] = {}
    truth: dict[str, list[float]] = {"equatorial": [], "polar": []}
    with progress_bar() as progress:
        job = progress.add_task(pipeline.config.name, total=total)
        for outcome in run_batch(pipeline, jobs):
            progress.advance(job)
            if outcome.result is None:
                errors[outcome.frame_id] = outcome.error or "failed"
                print_error(f"{outcome.frame_id}: {outcome.error}")
                continue
            result = outcome.result
            detections = result.detections
            if detections is not None:  # keep memory flat over long batches: masks go
                results.append(dataclasses.replace(result, detections=detections.without_masks()))
            else:
                results.append(result)
            item = outcome.item
            frame = None if item is None else frame_of(item)
            if isinstance(item, LabeledFrame):
                _collect_truth_sizes(item, truth)
            if overlays and frame is not None:
                stem = outcome.frame_id.replace("/", "_")
                overlay = draw_overlay(frame, result, masks=detections)
                write_color(out_dir / "overlays" / f"{stem}.png", overlay)

    (out_dir / "results.json").write_text(results_to_json(results, include_masks=False))
    (out_dir / "fruits.csv").write_text(results_to_csv(results))
    if errors:
        (out_dir / "errors.json").write_text(json.dumps(errors, indent=1))
    if any(info.kind == "pick" for info in pipeline.stage_infos):
        from pomona.io import read_transform
        from pomona.pick.stages import pick_targets

        gripper_from_camera = None if hand_eye is None else read_transform(hand_eye)
        targets = {
            r.frame_id: pick_targets(r, gripper_from_camera=gripper_from_camera) for r in results
        }
        (out_dir / "pick_targets.json").write_text(json.dumps(targets, indent=1))
    plot = plot_size_distribution(results, out_dir / "plots" / "sizes.png", truth_mm=truth)
    fruits = [f for r in results for f in r.fruits]
    summary = {
        "pipeline": pipeline.config.name,
        "frames": len(results) + len(errors),
        "frames_done": len(results),
        "frames_failed": len(errors),
        "fruits": len(fruits),
        "fruits_located": sum(f.center_m is not None for f in fruits),
        "fruits_sized": sum(f.diameter_equatorial_mm is not None for f in fruits),
        "fruits_flagged": sum(not f.quality.ok for f in fruits),
        "out": str(out_dir),
        "plot": str(plot),
    }
    if json_:
        print_json(summary)
    else:
        out.print(kv_table(f"pomona run {pipeline.config.name}", summary))
    if errors:
        raise typer.Exit(code=1)
