"""``rankfill paper``: reproduce the founding paper's experiments and compare with its numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.progress import TaskID
from rich.table import Table

from . import app
from .common import console, err_console, handle_errors, print_json, progress_bar


@app.command(
    "paper",
    epilog="Examples:\n\n  rankfill paper --out rankfill-paper\n\n"
    "  rankfill paper --seeds 3 --json",
)
@handle_errors
def paper(
    out: Annotated[
        Path, typer.Option("--out", help="Folder for the figures (PNG) and paper.json.")
    ] = Path("rankfill-paper"),
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout.")
    ] = False,
    seeds: Annotated[
        int, typer.Option("--seeds", min=1, help="Random masks in E1 (completion).")
    ] = 10,
    data: Annotated[
        Path | None,
        typer.Option(
            "--data", help="Folder of CMU ASF/AMC trials for E3 (default: the bundled 07_01)."
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress on stderr.")] = False,
) -> None:
    """Run E1 (completion), E2 (denoising) and E3 (spectra) on CMU 07_01; paper vs ours."""
    from ..experiments.paper import run_paper

    out.mkdir(parents=True, exist_ok=True)
    with progress_bar(quiet) as prog:
        tasks: dict[str, TaskID] = {}

        def report(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = prog.add_task(stage, total=total)
            prog.update(tasks[stage], completed=done, total=total)

        result = run_paper(out_dir=out, seeds=seeds, data_dir=data, progress=report)

    from ..jsonable import dumps, to_jsonable

    (out / "paper.json").write_text(dumps(to_jsonable(result), indent=2) + "\n")
    if as_json:
        print_json(result)
        return
    table = Table(title="rankfill paper: the founding paper's numbers beside ours")
    table.add_column("quantity")
    table.add_column("paper", justify="right")
    table.add_column("ours", justify="right")
    for row in result["table"]:
        table.add_row(escape(row["quantity"]), row["paper"], row["ours"])
    console.print(table)
    if not quiet:
        err_console.print(f"figures and paper.json in {out}/")
