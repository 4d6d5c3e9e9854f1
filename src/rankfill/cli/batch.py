"""``rankfill batch``: fill many takes on a Dask cluster (local by default)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.table import Table
from rich.text import Text

from . import app
from ._shared import INCLUDE_UNLABELLED_OPT, check_fill_limits
from .common import (
    EXIT_SOME_FAILED,
    MAX_MEMORY_OPT,
    console,
    err_console,
    handle_errors,
    print_json,
    progress_bar,
    visible,
)
from .fill import DEFAULT_MAX_EDGE_SECONDS, DEFAULT_MAX_ERROR_MM

if TYPE_CHECKING:
    from ..batch import BatchReport, FileRecord


@app.command(
    "batch",
    epilog="Examples:\n\n"
    "  rankfill batch 'takes/**/*.c3d' -o filled/ --workers 2\n\n"
    "  rankfill batch takes/ -o filled/ --method pchip --max-gap 0.5 --json\n\n"
    "  rankfill batch 'cmu/**/*.amc' -o out/ --max-memory 2000\n\n"
    "  rankfill batch 'takes/**/*.c3d' -o filled/ --max-error 20 --include-unlabelled\n\n"
    "  rankfill batch 'takes/**/*.c3d' -o filled/ --scheduler tls://cluster:8786",
)
@handle_errors
def batch_command(
    patterns: list[str] = typer.Argument(
        ...,
        help="Input files, folders or glob patterns, quoted so rankfill expands them "
        "('takes/**/*.c3d'; ** recurses).",
        show_default=False,
    ),
    out_dir: Path = typer.Option(
        ...,
        "--out-dir",
        "-o",
        help="Output folder; mirrors the input tree below each pattern's fixed prefix.",
        file_okay=False,
    ),
    method: str = typer.Option("auto", "--method", "-m", help="Completion method."),
    scheduler: str | None = typer.Option(
        None,
        "--scheduler",
        help="Address of a running Dask scheduler, e.g. tcp://host:8786 (default: a local "
        "cluster on this machine).",
    ),
    workers: int | None = typer.Option(
        None, "--workers", "-w", help="Local worker processes (default: one per core).", min=1
    ),
    max_gap: float | None = typer.Option(
        None, "--max-gap", help="Leave gaps longer than this many seconds missing.", min=0.0
    ),
    max_error: float | None = typer.Option(
        None,
        "--max-error",
        help="Leave gaps whose predicted RMS error exceeds this many mm missing (default: "
        f"{DEFAULT_MAX_ERROR_MM:g}, as rankfill fill).",
    ),
    max_edge_gap: float | None = typer.Option(
        None,
        "--max-edge-gap",
        help="Leave gaps at the start or end of a take longer than this many seconds, or than "
        f"a quarter of the take, missing (default: {DEFAULT_MAX_EDGE_SECONDS:g}).",
        min=0.0,
    ),
    fill_all: bool = typer.Option(
        False,
        "--fill-all",
        help="Fill everything fillable: no --max-error, no --max-edge-gap (as rankfill fill).",
    ),
    include_unlabelled: bool = INCLUDE_UNLABELLED_OPT,
    force: bool = typer.Option(
        False, "--force", help="Refill files whose output is already up to date."
    ),
    max_memory: float | None = MAX_MEMORY_OPT,
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar and no summary."),
) -> None:
    """Fill every take matching PATTERNS into OUT_DIR, one task per file.

    Outputs keep the input format (an AMC with its ASF beside it; QTM .tsv becomes .npz) and
    always land inside OUT_DIR. A take that fails is listed in OUT_DIR/rankfill-batch.json and
    the others go on. Re-running skips a file only when the record beside its output
    (.NAME.rankfill.json) shows it was made from the same input (size and times) with the same
    method and options. Patterns match
    extensions in any case (*.c3d matches .C3D) and ** never follows links to folders. Local
    workers are processes joined by pipes (no network port); --scheduler hands the work to a
    Dask cluster, which runs whatever its clients send: secure it (TLS, private network). Files
    whose tasks a lost Dask scheduler took with it are listed as not run (a re-run fills them);
    after Ctrl-C, tasks already running on the cluster write nothing more.
    Exit status: 0 all done, 1 some files failed or were not run, 2 bad usage or input.
    """
    from ..batch import batch

    # Only what was given: a file's recorded settings (what a re-run compares) stay those of
    # the library's defaults otherwise.
    check_fill_limits(
        max_error,
        fill_all,
        {"--max-error": max_error is not None, "--max-edge-gap": max_edge_gap is not None},
    )
    options: dict[str, Any] = {}
    if max_gap is not None:
        options["max_gap"] = max_gap
    if max_error is not None:
        options["max_error"] = max_error
    if max_edge_gap is not None:
        options["max_edge_gap"] = max_edge_gap
    if fill_all:
        options["max_error"] = options["max_edge_gap"] = None
    if include_unlabelled:
        options["include_unlabelled"] = True
    with progress_bar(quiet=quiet or as_json) as prog:
        task = prog.add_task("filling", total=None)

        def on_file(done: int, total: int, rec: FileRecord) -> None:
            prog.update(task, completed=done, total=total, description=Path(rec.input).name)

        report = batch(
            patterns,
            out_dir,
            method=method,
            scheduler=scheduler,
            workers=workers,
            progress=on_file,
            force=force,
            max_mb=max_memory,
            **options,
        )
    if as_json:
        print_json(report.as_dict())
    elif not quiet:
        _summary(report)
    else:
        # Quiet drops the table, not the failures: an exit status of 1 with nothing said would
        # leave the files to be found in the JSON report (the warnings below are printed too).
        for file, error in report.failed:
            err_console.print(Text.assemble(("failed: ", "red"), visible(_named(file, error))))
        for file, reason in report.pending:
            err_console.print(Text.assemble(("not run: ", "yellow"), visible(_named(file, reason))))
    for pattern in report.unmatched_patterns:
        err_console.print(
            Text.assemble(("warning: ", "yellow"), visible(f"no motion files match {pattern!r}"))
        )
    for rec in report.files:
        for message in rec.warnings:
            # A reader's message names its file; a fill's may not.
            named = message if rec.input in message else f"{rec.input}: {message}"
            err_console.print(Text.assemble(("warning: ", "yellow"), visible(named)))
    if report.failed or report.pending:
        raise typer.Exit(EXIT_SOME_FAILED)


def _summary(report: BatchReport) -> None:
    table = Table(title=f"rankfill batch -> {report.out_dir}", show_header=False)
    table.add_column(style="bold")
    table.add_column(justify="right")
    table.add_row("done", str(len(report.done)))
    table.add_row("skipped (up to date)", str(len(report.skipped)))
    table.add_row("failed", str(len(report.failed)), style="red" if report.failed else None)
    if report.pending:
        table.add_row("not run (re-run to fill)", str(len(report.pending)), style="yellow")
    table.add_row("samples filled", f"{report.samples_filled:,}")
    table.add_row("seconds", f"{report.seconds:.1f}")
    console.print(table)
    for file, error in report.failed:
        console.print(
            Text.assemble(("failed: ", "red"), visible(_named(file, error))), highlight=False
        )
    for file, reason in report.pending:
        console.print(
            Text.assemble(("not run: ", "yellow"), visible(_named(file, reason))), highlight=False
        )
    console.print(f"report: {Path(report.out_dir) / 'rankfill-batch.json'}", highlight=False)


def _named(file: str, message: str) -> str:
    """``message`` led by the input it is about (an output's error names the output only)."""
    return message if message.startswith(file) else f"{file}: {message}"
