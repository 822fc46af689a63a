"""``pomona train segmenter``: DeepLabv3+ fruit segmenters (003 §2.3), trained on a dataset or by
003's three-stage procedure (synthetic controlled/harsh light, then a few real in-field frames).

Registered on ``train_app`` when imported (``pomona.cli.app`` imports it with the other command
modules)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from pomona.cli._console import kv_table, out, print_json, table
from pomona.cli.app import train_app

_DEFAULT_FIELD = Path("../shared/data/ak-apple-rgbd")


def _stage_row(rep: dict[str, Any]) -> list[Any]:
    r = rep.get("real") or {}
    h = rep["synthetic_harsh"]
    return [
        rep["stage"],
        rep["n_train"],
        r.get("precision"),
        r.get("recall"),
        r.get("f1"),
        h["precision"],
        h["recall"],
        h["f1"],
        rep["train_seconds"],
    ]


_STAGE_COLUMNS = [
    "stage",
    "train images",
    "real P",
    "real R",
    "real F1",
    "synth harsh P",
    "synth harsh R",
    "synth harsh F1",
    "train s",
]


@train_app.command("segmenter")
def train_segmenter_cmd(
    data: Path | None = typer.Option(
        None, "--data", help="Training dataset (semantic maps or instance masks → fruit labels)."
    ),
    split: str | None = typer.Option(None, help="Split of --data to train on (e.g. train)."),
    val_split: str | None = typer.Option(None, help="Split of --data to validate on each epoch."),
    arch: str = typer.Option("deeplabv3plus-resnet18", help="Architecture (003: ResNet18)."),
    epochs: int = typer.Option(30, min=1, help="Epochs (with --three-stage: per stage)."),
    batch: int = typer.Option(4, min=2, help="Images per step (>= 2 for BatchNorm)."),
    imgsz: int = typer.Option(512, min=32, help="Longer image side the model sees (px, /32)."),
    crop: int | None = typer.Option(None, help="Train on random crops of this size (px, /32)."),
    lr: float = typer.Option(1e-3, help="Peak AdamW learning rate (cosine decay)."),
    weights: Path | None = typer.Option(None, help="Start from this checkpoint / state dict."),
    resume: Path | None = typer.Option(None, help="Continue the run of this last.pt."),
    out_dir: Path = typer.Option(Path("runs/segmenter"), "--out", "-o", help="Output folder."),
    seed: int = typer.Option(0, min=0, help="Seed of initialisation and batches."),
    device: str = typer.Option("auto", help="auto | cpu | cuda | cuda:N."),
    threads: int | None = typer.Option(None, min=1, help="CPU threads (default: all cores)."),
    export_onnx: bool = typer.Option(False, "--onnx", help="Also export best.pt to best.onnx."),
    three_stage: bool = typer.Option(
        False, "--three-stage", help="Run 003's three-stage procedure (synthetic + real frames)."
    ),
    field: Path = typer.Option(
        _DEFAULT_FIELD, help="--three-stage: ak-apple-rgbd folder for stage 3 and evaluation."
    ),
    holdout: list[str] | None = typer.Option(
        None, help="--three-stage: frame ids held out for evaluation (default: the last)."
    ),
    field_labels: str = typer.Option(
        "pseudo", help="--three-stage stage-3 labels: pseudo | truth."
    ),
    n_stage1: int = typer.Option(12, min=2, help="--three-stage: synthetic images of stage 1."),
    n_stage2: int = typer.Option(12, min=1, help="--three-stage: synthetic images of stage 2."),
    field_repeats: int = typer.Option(6, min=1, help="--three-stage: copies of each field image."),
    resolution_scale: float = typer.Option(0.8, help="--three-stage: synthetic sensor scale."),
    stage_epochs: str | None = typer.Option(
        None, help="--three-stage: epochs of stages 1,2,3 as 'E1,E2,E3' (default: --epochs each)."
    ),
    stage2_scene: str = typer.Option(
        "studio",
        help="--three-stage: stage-2 harsh-light scenes: studio (003) | orchard (with foliage)"
        " | mixed.",
    ),
    stage2_gate: str = typer.Option(
        "none",
        help="--three-stage: and the stage-2 pseudo-labels with a fruit-hue gate: none | hue.",
    ),
    json_: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Train a DeepLabv3+ fruit/background segmenter; checkpoints last.pt / best.pt and
    metrics.jsonl in --out, resumable with --resume OUT/last.pt.

    --three-stage runs 003 §2.3: stage 1 on synthetic fruit on a white background under diffuse
    light with colour-threshold labels, stage 2 adding harsh-light scenes labelled by the stage-1
    model refined by morphology, stage 3 adding the real frames of --field that are not held out,
    labelled likewise; pixel P/R/F1 after each stage on the held-out real frames (inside their
    fruit boxes) and on held-out synthetic harsh-light scenes. The synthetic scenes are
    ``cluster`` scenes of apples at 0.9–1.6 m (fruit about as large in the image as in the
    ak-apple-rgbd frames).
    """
    if three_stage:
        per_stage = (epochs, epochs, epochs)
        if stage_epochs is not None:
            try:
                e1, e2, e3 = (int(v) for v in stage_epochs.split(","))
            except ValueError:
                from pomona.errors import InputError

                raise InputError(
                    "--stage-epochs", "three integers 'E1,E2,E3'", stage_epochs
                ) from None
            per_stage = (e1, e2, e3)
        _three_stage(
            arch=arch,
            out_dir=out_dir,
            epochs=per_stage,
            batch=batch,
            imgsz=imgsz,
            crop=crop,
            lr=lr,
            seed=seed,
            device=device,
            threads=threads,
            field=field,
            holdout=holdout,
            field_labels=field_labels,
            n_stage1=n_stage1,
            n_stage2=n_stage2,
            field_repeats=field_repeats,
            resolution_scale=resolution_scale,
            stage2_scene=stage2_scene,
            stage2_gate=stage2_gate,
            json_=json_,
        )
        return
    if data is None:
        from pomona.cli._console import print_error

        print_error("give --data DATASET (or --three-stage)")
        raise SystemExit(2)
    from pomona.deep.segment_train import train_segmenter
    from pomona.io import open_dataset

    ds = open_dataset(data, split=split)
    val = open_dataset(data, split=val_split) if val_split is not None else None
    res = train_segmenter(
        ds,
        arch=arch,
        out_dir=out_dir,
        epochs=epochs,
        batch_size=batch,
        imgsz=imgsz,
        crop_px=crop,
        lr=lr,
        weights=weights,
        resume=resume,
        seed=seed,
        device=device,
        threads=threads,
        val_data=val,
        progress=not json_,
        meta={"dataset": str(data), "split": split},
    )
    summary = res.to_dict()
    if export_onnx:
        from pomona.deep.segment_onnx import export_segmenter_onnx

        summary["onnx"] = str(export_segmenter_onnx(res.best_path, out_dir / "best.onnx"))
    if json_:
        print_json(summary)
        return
    out.print(
        table(
            f"segmenter {arch} ({res.device}, {res.threads} threads, {res.n_train} images)",
            ["epoch", "loss", "lr", "val P", "val R", "val F1", "val IoU", "s"],
            [
                [
                    r.epoch + 1,
                    r.loss,
                    r.lr,
                    r.val_precision,
                    r.val_recall,
                    r.val_f1,
                    r.val_iou,
                    r.seconds,
                ]
                for r in res.history
            ],
        )
    )
    out.print(
        kv_table(
            "files",
            {k: summary[k] for k in ("best", "last", "metrics")}
            | ({"onnx": summary["onnx"]} if "onnx" in summary else {}),
        )
    )


def _three_stage(
    *,
    arch: str,
    out_dir: Path,
    epochs: tuple[int, int, int],
    batch: int,
    imgsz: int,
    crop: int | None,
    lr: float,
    seed: int,
    device: str,
    threads: int | None,
    field: Path,
    holdout: list[str] | None,
    field_labels: str,
    n_stage1: int,
    n_stage2: int,
    field_repeats: int,
    resolution_scale: float,
    json_: bool,
    stage2_scene: str = "studio",
    stage2_gate: str = "none",
) -> None:
    from pomona.deep.threestage import StageReport, run_three_stage_akapple

    if field_labels not in ("pseudo", "truth"):
        from pomona.errors import InputError

        raise InputError("--field-labels", "'pseudo' or 'truth'", repr(field_labels))
    if stage2_scene not in ("studio", "orchard", "mixed"):
        from pomona.errors import InputError

        raise InputError("--stage2-scene", "studio, orchard or mixed", repr(stage2_scene))
    if stage2_gate not in ("none", "hue"):
        from pomona.errors import InputError

        raise InputError("--stage2-gate", "none or hue", repr(stage2_gate))

    def on_stage(rep: StageReport) -> None:
        if not json_:
            out.print(
                table(f"after stage {rep.stage}", _STAGE_COLUMNS, [_stage_row(rep.to_dict())])
            )

    res = run_three_stage_akapple(
        field,
        holdout=holdout or None,
        field_labels=field_labels,  # type: ignore[arg-type]
        out_dir=out_dir,
        arch=arch,
        epochs=epochs,
        batch_size=batch,
        imgsz=imgsz,
        crop_px=crop,
        lr=lr,
        seed=seed,
        device=device,
        threads=threads,
        n_stage1=n_stage1,
        n_stage2=n_stage2,
        field_repeats=field_repeats,
        resolution_scale=resolution_scale,
        scene_overrides={"distance_m": (0.9, 1.6)},
        stage2_scene=stage2_scene,
        stage2_gate=stage2_gate,
        progress=not json_,
        on_stage=on_stage,
    )
    d = res.to_dict()
    if json_:
        print_json(d)
        return
    out.print(
        table("003 three-stage training", _STAGE_COLUMNS, [_stage_row(s) for s in d["stages"]])
    )
    rows = []
    for name, b in d["baselines"].items():
        r = b.get("real") or {}
        h = b["synthetic_harsh"]
        rows.append(
            [
                name,
                r.get("precision"),
                r.get("recall"),
                r.get("f1"),
                h["precision"],
                h["recall"],
                h["f1"],
            ]
        )
    out.print(
        table(
            "baselines on the same pixels",
            ["method", "real P", "real R", "real F1", "synth P", "synth R", "synth F1"],
            rows,
        )
    )
    out.print("003 (its field images): P 93.33 %, R 81.49 %, F1 86.42 %")
