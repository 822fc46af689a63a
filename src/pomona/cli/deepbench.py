"""``pomona bench deep``: ms per image and peak memory of deep models, torch vs onnxruntime."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from pomona.cli._console import err
from pomona.cli.app import bench_app
from pomona.cli.bench import show_benchmark


@bench_app.command("deep")
def deep(
    model: list[str] = typer.Option(
        ...,
        "--model",
        help="Model to time; repeat for several. A pomona checkpoint (.pt: torch, plus its .onnx "
        "sibling or an on-the-fly export in onnxruntime), an exported .onnx, an Ultralytics .pt "
        "(YOLO adapter), or FILE.py:FACTORY returning a DetectorModel/SegmenterModel.",
    ),
    sizes: str = typer.Option("320,640", help="Square image sides in pixels, comma-separated."),
    threads: str = typer.Option("1,all", help="Thread counts, comma-separated; 'all' = all cores."),
    onnx: bool = typer.Option(
        True, "--onnx/--no-onnx", help="Also time each checkpoint in onnxruntime."
    ),
    native_size: bool = typer.Option(
        False,
        "--native-size",
        help="Run each network at its own input size (default: at each --sizes value).",
    ),
    device: str = typer.Option("cpu", help="cpu (default), cuda or auto, for back-ends that can."),
    warmup: int = typer.Option(2, min=0, help="Untimed calls before timing."),
    repeats: int = typer.Option(10, min=1, help="Timed calls per configuration (median shown)."),
    score_threshold: float = typer.Option(0.25, min=0.0, max=1.0, help="Detector score cut."),
    json_: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Time deep models: ms per image (median after warm-up) at each size, on one thread and on
    all cores, in torch and onnxruntime, with each configuration's peak memory (RSS high-water
    mark of a fresh subprocess). ``onnx_vs_torch`` is the ratio in this run."""
    from pomona.deep.bench import BenchCase, bench_deep, parse_sizes, parse_threads

    for name in model:
        if ":" not in name and not Path(name).exists():
            from pomona.errors import DataFileError

            raise DataFileError(name, "model file not found")

    def progress(case: BenchCase) -> None:
        if not json_:
            what = f"{case.model}: {case.backend}, {case.size_px} px, {case.threads} thread(s)…"
            err.print(f"[dim]{escape(what)}[/]", highlight=False)

    result = bench_deep(
        model,
        sizes=parse_sizes(sizes),
        threads=parse_threads(threads),
        onnx=onnx,
        device=device,
        warmup=warmup,
        repeats=repeats,
        score_threshold=score_threshold,
        set_input_size=not native_size,
        on_case=progress,
    )
    show_benchmark("bench deep", result, json_=json_)
