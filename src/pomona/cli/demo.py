"""``pomona demo``: render synthetic scenes, measure their fruit, write a report."""

from __future__ import annotations

from pathlib import Path

import typer

from pomona.cli._console import kv_table, out, print_json, progress_bar
from pomona.cli.app import app


@app.command()
def demo(
    out_dir: Path = typer.Option(Path("pomona-demo"), "--out", "-o", help="Output folder."),
    n: int = typer.Option(4, "--n", min=1, help="Number of synthetic scenes."),
    seed: int = typer.Option(0, help="Seed of the first scene (scene i uses seed + i)."),
    preset: str = typer.Option("cluster", help="Synthetic scene preset (pomona synth --list)."),
    json_: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    """Synthetic RGB-D scenes → pomona dataset → per-fruit 3D centre and size → report.html."""
    from pomona.demo import run_demo

    with progress_bar() as progress:
        job = progress.add_task("demo", total=2 * n + 1)

        def on_step(message: str) -> None:
            progress.update(job, advance=1, description=message)

        summary = run_demo(out_dir, n=n, seed=seed, preset=preset, on_step=on_step)
    if json_:
        print_json(summary.to_dict())
        return
    data = summary.to_dict()
    out.print(
        kv_table(
            "pomona demo",
            {k: v for k, v in data.items() if not isinstance(v, dict | list)},
        )
    )
    for key, title in (
        ("equatorial", "equatorial diameter error"),
        ("polar", "polar diameter error"),
        ("center_error", "3D centre error"),
    ):
        if data[key]:
            out.print(kv_table(title, data[key]))
    out.print(f"report: {summary.report}")
