"""``rankfill gaps``: every gap of a motion file, one row each (a gap navigator)."""

from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.table import Table

from . import app
from ._shared import READ_HELP, SKELETON_OPT, UNITS_OPT, ZEROS_OPT, read_motion
from .common import console, handle_errors, print_json

if TYPE_CHECKING:
    from ..motion import Motion

#: Columns of the table and the CSV, in order (``predicted_rmse_mm`` only with ``--predict``).
COLUMNS = (
    "point",
    "first_frame",
    "last_frame",
    "n_frames",
    "seconds",
    "start_seconds",
    "touches_start",
    "touches_end",
    "seen_before",
    "seen_after",
    "others_seen_all",
    "others_seen_mean",
)


def predicted_errors(motion: Motion, rows: list[dict[str, Any]]) -> bool:
    """Add ``predicted_rmse_mm`` to each row from a fill's per-gap prediction, when it has one.

    Fills with nothing refused (``max_error=None``, ``max_edge_gap=None``, unlabelled points
    too) and gives each row the RMS, over frames, of the predictions of the fill's gaps that
    make it up: the fill splits a gap where no point is seen (those frames are no part of any
    fill) and at the samples a file marks as interpolated. A row some part of which the fill
    does not predict gets none (matching by first frame alone had given a 47-frame gap the
    prediction of its first frame, an audit). Returns False, leaving the rows as they are,
    when the fill predicted nothing (no gap to fill).
    """
    import numpy as np

    import rankfill

    report = rankfill.fill(
        motion, max_error=None, max_edge_gap=None, include_unlabelled=True
    ).fill_report
    entries = getattr(report, "gaps", None) or []
    parts: dict[int, list[tuple[int, int, float | None]]] = {}
    for g in entries:
        pred = g.predicted_rmse_mm
        parts.setdefault(int(g.point_index), []).append(
            (int(g.start), int(g.stop), None if pred is None else float(pred))
        )
    if not any(p[2] is not None for ps in parts.values() for p in ps):
        return False
    empty = np.asarray(motion.missing.all(axis=1))  # no point seen: no fill holds them
    for r in rows:
        a = int(r["first_frame"]) - motion.first_frame
        b = a + int(r["n_frames"])
        weighted, covered = 0.0, 0
        for lo, hi, pred in parts.get(int(r["point_index"]), []):
            n = min(b, hi) - max(a, lo)
            if n > 0 and pred is not None:
                weighted += n * pred * pred
                covered += n
        fillable = int((~empty[a:b]).sum())
        r["predicted_rmse_mm"] = (
            float(np.sqrt(weighted / covered)) if covered and covered == fillable else None
        )
    return True


@app.command(
    epilog="Examples:\n\n"
    "  rankfill gaps walk.c3d\n\n"
    "  rankfill gaps walk.c3d --min-frames 10 --csv > walk-gaps.csv\n\n"
    "  rankfill gaps walk.c3d --json | jq '.[] | select(.touches_end)'",
)
@handle_errors
def gaps(
    file: Path = typer.Argument(..., help=f"Motion file ({READ_HELP})."),
    skeleton: Path | None = SKELETON_OPT,
    units: str | None = UNITS_OPT,
    zeros_missing: bool = ZEROS_OPT,
    min_frames: int = typer.Option(1, "--min-frames", help="Only gaps this long or longer.", min=1),
    as_csv: bool = typer.Option(False, "--csv", help="Print CSV on stdout instead of a table."),
    predict: bool = typer.Option(
        False,
        "--predict",
        help="Also run a fill and show its predicted error per gap (when the fill reports one).",
    ),
    as_json: bool = typer.Option(
        False, "--json", help="Print a JSON list of gaps (one object each) on stdout."
    ),
) -> None:
    """List every gap (run of missing frames of one point) with what is seen around it.

    Frames are the file's own numbers (a C3D counts from its header's first frame; last_frame is
    inclusive), so they match Nexus, QTM or Mokka. touches_start / touches_end: the gap reaches
    the take's edge (a fill can only extrapolate); seen_before / seen_after: observed frames of
    the point next to the gap; others_seen_all: other points seen during the whole gap.
    """
    from ..motion import describe_gaps

    motion = read_motion(file, skeleton, units, zeros_missing)
    rows = [r for r in describe_gaps(motion) if r["n_frames"] >= min_frames]
    columns = list(COLUMNS)
    if predict and predicted_errors(motion, rows):
        columns.append("predicted_rmse_mm")
    elif predict and not (as_json or as_csv):
        console.print("(this rankfill's fill reports no per-gap predicted error)", highlight=False)
    for r in rows:
        del r["point_index"]
    if as_json:
        print_json(rows)
        return
    if as_csv:
        writer = csv.DictWriter(sys.stdout, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows([{k: _inert(v) for k, v in r.items()} for r in rows])
        return
    if not rows:
        console.print(f"{file}: no gaps" + (f" of {min_frames}+ frames" if min_frames > 1 else ""))
        return
    table = Table(title=f"{file.name}: {len(rows)} gaps", title_justify="left")
    heads = {
        "point": "point",
        "first_frame": "first",
        "last_frame": "last",
        "n_frames": "frames",
        "seconds": "s",
        "start_seconds": "at (s)",
        "touches_start": "at start",
        "touches_end": "at end",
        "seen_before": "seen before",
        "seen_after": "seen after",
        "others_seen_all": "others seen",
        "others_seen_mean": "others (mean)",
        "predicted_rmse_mm": "pred. RMSE (mm)",
    }
    for c in columns:
        table.add_column(heads[c], justify="left" if c == "point" else "right")
    for r in rows:
        table.add_row(*(_cell(r.get(c)) for c in columns))
    console.print(table)


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else ""
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 100 else f"{v:.1f}"
    return "" if v is None else str(v)


def _inert(value: object) -> object:
    """A text cell a spreadsheet would run as a formula (a label ``=HYPERLINK(...)`` from a
    file) with a leading ``'``, which spreadsheets show as text; numbers as they are."""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value
