"""``rankfill info``: what a motion file holds and where its gaps are."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.table import Table
from rich.text import Text

from . import app
from ._shared import (
    JSON_OPT,
    READ_HELP,
    SKELETON_OPT,
    UNITS_OPT,
    ZEROS_OPT,
    motion_summary,
    read_motion,
)
from .common import console, handle_errors, print_json, visible

if TYPE_CHECKING:
    pass


#: Points with gaps listed in the table before "... N more" (``--all`` lists every point).
MAX_TABLE_ROWS = 200


@app.command(
    epilog="Examples:\n\n"
    "  rankfill info walk.c3d\n\n"
    "  rankfill info 07_01.amc --skeleton 07.asf\n\n"
    "  rankfill info walk.c3d --json > walk-gaps.json",
)
@handle_errors
def info(
    file: Path = typer.Argument(..., help=f"Motion file ({READ_HELP}).", dir_okay=True),
    skeleton: Path | None = SKELETON_OPT,
    all_points: bool = typer.Option(
        False, "--all", "-a", help="List every point, not only those with gaps."
    ),
    as_json: bool = JSON_OPT,
    units: str | None = UNITS_OPT,
    zeros_missing: bool = ZEROS_OPT,
) -> None:
    """Show points, frames, rate, units, duration and a gap table of a motion file.

    Frames are numbered as the file numbers them (a C3D from its header's first frame), as in
    Nexus, QTM or Mokka; ``rankfill gaps`` lists every gap with its frames.
    """
    motion = read_motion(file, skeleton, units, zeros_missing)
    summary = motion_summary(motion)
    if as_json:
        print_json(summary)
        return
    tot = summary["totals"]
    console.print(
        Text(visible(str(file)), style="bold"),
        f" {motion.n_points} points, {motion.n_frames} frames "
        f"({summary['first_frame']}-{summary['last_frame']}) @ "
        f"{motion.frame_rate:g} Hz = {motion.duration:.2f} s, units {motion.units}"
        + (
            f", skeleton with {summary['skeleton_edges']} bones"
            if summary["skeleton_edges"]
            else ""
        ),
        highlight=False,
    )
    rows = summary["points"] if all_points else [r for r in summary["points"] if r["n_gaps"]]
    # rich takes seconds per thousand rows: a 20 000-point take would print for half a minute.
    hidden = 0 if all_points else max(0, len(rows) - MAX_TABLE_ROWS)
    rows = rows if all_points else rows[:MAX_TABLE_ROWS]
    if rows:
        table = Table(title=None if all_points else "points with gaps", title_justify="left")
        table.add_column("point")
        table.add_column("gaps", justify="right")
        table.add_column("missing frames", justify="right")
        table.add_column("longest gap (frames)", justify="right")
        table.add_column("longest gap (s)", justify="right")
        for r in rows:
            table.add_row(
                r["point"] + (" (never observed)" if r["never_observed"] else ""),
                str(r["n_gaps"]),
                str(r["missing_frames"]),
                str(r["longest_gap_frames"]),
                f"{r['longest_gap_seconds']:.3f}",
            )
        if hidden:
            table.add_row(f"... {hidden} more (--all)", "", "", "", "")
        table.add_section()
        table.add_row(
            Text("total", style="bold"),
            str(tot["n_gaps"]),
            str(tot["missing_samples"]),
            str(tot["longest_gap_frames"]),
            f"{tot['longest_gap_seconds']:.3f}",
        )
        console.print(table)
    console.print(
        f"{tot['points_with_gaps']} of {motion.n_points} points have gaps; "
        f"{tot['missing_samples']} samples missing ({tot['missing_fraction']:.1%})"
        + (
            f"; {tot['points_never_observed']} never observed"
            if tot["points_never_observed"]
            else ""
        )
        + (f"; {tot['filled_samples']} samples marked filled" if tot["filled_samples"] else ""),
        highlight=False,
    )
