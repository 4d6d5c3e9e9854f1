"""``rankfill clean``: find and repair spikes and label swaps in a motion file."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from . import app
from ._shared import (
    HTML_EXTENSIONS,
    JSON_OPT,
    QUIET_OPT,
    READ_HELP,
    SKELETON_OPT,
    UNITS_OPT,
    WRITE_HELP,
    ZEROS_OPT,
    check_method,
    check_output,
    discard_on_failure,
    read_motion,
    step,
    summary_table,
    writing,
)
from .common import console, handle_errors, print_json, progress_bar


def _events_table(events: list[dict[str, Any]], limit: int = 30) -> Table:
    table = Table(title="events", title_justify="left")
    for col in ("kind", "points", "frames", "size (mm)", "what was done"):
        table.add_column(col, justify="right" if col == "size (mm)" else "left")
    for e in events[:limit]:
        frames = (
            str(e["first_frame"])
            if e["first_frame"] == e["last_frame"]
            else f"{e['first_frame']}-{e['last_frame']}"
        )
        table.add_row(e["kind"], ", ".join(e["points"]), frames, f"{e['size_mm']:.1f}", e["action"])
    if len(events) > limit:
        table.add_row(f"... and {len(events) - limit} more", "", "", "", "")
    return table


@app.command(
    epilog="Examples:\n\n"
    "  rankfill clean take.c3d -o fixed.c3d\n\n"
    "  rankfill clean take.c3d -o fixed.c3d --report fixed.html --json\n\n"
    "  rankfill clean take.trc -o fixed.trc --denoise --spike-mm 20\n\n"
    "Frames are given in the file's own numbering. Spikes are removed and filled (marked as "
    "filled, in orange in the --report viewer); swapped labels are swapped back.",
)
@handle_errors
def clean(
    file: Path = typer.Argument(..., help=f"Motion to clean ({READ_HELP})."),
    output: Path = typer.Option(..., "--output", "-o", help=f"Output file ({WRITE_HELP})."),
    denoise: bool = typer.Option(
        False, "--denoise", help="Finish with rankfill's default denoiser (guarded)."
    ),
    spikes: bool = typer.Option(True, "--spikes/--no-spikes", help="Find and repair spikes."),
    swaps: bool = typer.Option(True, "--swaps/--no-swaps", help="Find and repair label swaps."),
    spike_mm: float = typer.Option(
        10.0, "--spike-mm", help="Smallest spike acted on (mm).", min=0.1
    ),
    fill_method: str = typer.Option(
        "auto", "--fill-method", help="Method that fills the spikes' samples."
    ),
    report_html: Path | None = typer.Option(
        None,
        "--report",
        help="Also write an HTML viewer of the result to this path, the input beside it and "
        "its repairs marked "
        "(an events table; spikes and swaps banded in the trajectories, ringed in 3-D).",
    ),
    skeleton: Path | None = SKELETON_OPT,
    units: str | None = UNITS_OPT,
    zeros_missing: bool = ZEROS_OPT,
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Find spikes and label swaps, repair them, fill the spikes' samples (-> optional denoise)."""
    from .. import io
    from ..clean import clean as clean_motion

    check_method(fill_method, "completion")
    check_output(output, [file], io.WRITABLE_EXTENSIONS)
    if report_html is not None:
        check_output(report_html, [file], HTML_EXTENSIONS, (output,))
    t0 = time.perf_counter()
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {file.name}"):
            motion = read_motion(file, skeleton, units, zeros_missing)
        with step(prog, "finding and repairing spikes and swaps", total=None):
            result = clean_motion(
                motion,
                spikes=spikes,
                swaps=swaps,
                denoise=denoise,
                spike_mm=spike_mm,
                fill_method=fill_method,
            )
        with writing(prog, output):
            io.write(result, output)
        if report_html is not None:
            from ..viz.viewer import write_viewer

            with writing(prog, report_html), discard_on_failure(output):
                write_viewer(
                    result,
                    report_html,
                    compare=motion,
                    title=f"{file.name} cleaned",
                    events=[e.as_dict() for e in result.report.events],
                )
    rep = result.report.as_dict()
    out = {
        "input": str(file),
        "output": str(output),
        "report": None if report_html is None else str(report_html),
        "units": motion.units,
        **rep,
        "seconds": time.perf_counter() - t0,
    }
    if as_json:
        print_json(out)
        return
    if quiet:
        return
    table = summary_table("clean summary")
    table.add_row("spikes removed", f"{rep['n_spikes']} ({rep['spike_samples']} samples)")
    table.add_row("spike samples filled", str(rep["filled_samples"]))
    if rep["unconfirmed_spikes"]:
        table.add_row("spikes the fill did not confirm, left", str(rep["unconfirmed_spikes"]))
    table.add_row("swaps repaired", f"{rep['n_swaps']} ({rep['swapped_samples']} samples)")
    if rep["reference_frames"]:
        frames = rep["reference_frames"]
        table.add_row(
            "reference pose, left as it is",
            f"frame {frames[0]}" if len(frames) == 1 else f"frames {', '.join(map(str, frames))}",
        )
    if rep["denoise"] is not None:
        table.add_row("denoised: noise level (mm)", f"{rep['denoise']['noise_level_mm']:.3g}")
    table.add_row("seconds", f"{out['seconds']:.2f}")
    console.print(table)
    if rep["events"]:
        console.print(_events_table(rep["events"]))
    console.print(
        f"wrote {output}" + (f" and {report_html}" if report_html else ""), highlight=False
    )
