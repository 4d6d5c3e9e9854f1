"""``rankfill fill``: fill the gaps of a motion file."""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from ..errors import InputError
from . import app
from ._shared import (
    HTML_EXTENSIONS,
    INCLUDE_UNLABELLED_OPT,
    JSON_OPT,
    QUIET_OPT,
    READ_HELP,
    SKELETON_OPT,
    UNITS_OPT,
    WRITE_HELP,
    ZEROS_OPT,
    check_fill_limits,
    check_method,
    check_output,
    discard_on_failure,
    parse_frames,
    read_motion,
    step,
    summary_table,
    warn_not_converged,
    writing,
)
from .common import console, handle_errors, print_json, progress_bar

# rankfill.fill's defaults (not imported: the CLI imports the numeric stack lazily; a test
# checks that they agree).
DEFAULT_MAX_ERROR_MM = 50.0
DEFAULT_MAX_EDGE_SECONDS = 1.0


def _fill_table(report: dict[str, Any], method: str) -> Table:
    table = summary_table("fill summary")
    table.add_row("points filled", str(report["n_filled_points"]))
    table.add_row("samples filled", str(report["n_filled_samples"]))
    table.add_row(
        "longest gap filled",
        f"{report['longest_gap_filled_frames']} frames "
        f"({report['longest_gap_filled_seconds']:.3f} s)",
    )
    table.add_row("samples left missing", str(report["n_unfilled_samples"]))
    filled = [g["predicted_rmse_mm"] for g in report["gaps"] if g["filled"]]
    preds = [p for p in filled if p is not None]
    if preds:
        table.add_row("predicted error, worst gap filled", f"{max(preds):.1f} mm")
    if len(preds) < len(filled):
        # Gaps no hidden run fits in (too long for their take): their error is not known.
        table.add_row("gaps filled without a predicted error", str(len(filled) - len(preds)))
    cons = report.get("constraints") or {}
    if cons.get("n_used"):
        table.add_row(
            "distance constraints",
            f"{cons['n_used']} used ({cons['n_learned']} learned, {cons['n_skeleton']} skeleton"
            + (
                f", {cons['n_confirmed']} of them exact in the take)"
                if cons.get("n_confirmed")
                else ")"
            ),
        )
    passed = report.get("second_pass") or {}
    if passed.get("skipped") and method == "auto" and passed["skipped"] != "second_pass=False":
        table.add_row("second pass", f"skipped: {passed['skipped']}")
    elif passed.get("gaps"):
        table.add_row(
            "second pass",
            f"{passed.get('changed', 0)} of {passed['gaps']} gaps changed"
            f" ({passed.get('calls', 0)} refills)"
            + (f"; not refilled: {passed['not_refilled']}" if passed.get("not_refilled") else ""),
        )
    table.add_row("method", method)
    table.add_row("seconds", f"{report['seconds']:.2f}")
    return table


#: The fill's keywords as this command's options, for the reasons the library gives (longest
#: first: ``max_error=None`` before ``max_error``).
_OPTIONS = (
    ("max_error=None", "--fill-all"),
    ("max_error", "--max-error"),
    ("max_edge_gap", "--max-edge-gap"),
    ("max_gap", "--max-gap"),
    ("include_unlabelled", "--include-unlabelled"),
)


def as_options(reason: str) -> str:
    """A reason of :func:`rankfill.fill` with its keyword names as this command's options."""
    for keyword, option in _OPTIONS:
        reason = re.sub(rf"(?<![\w-]){re.escape(keyword)}(?![\w=])", option, reason)
    return reason


def _gap_table(gaps: list[dict[str, Any]], limit: int = 20) -> Table:
    """Gaps left missing first, then the filled ones by predicted error, worst first."""
    # Gaps of points the user did not ask for are summed up, one row per reason.
    not_asked = ("unlabelled", "excluded", "not among the points asked for")
    skipped: dict[str, list[dict[str, Any]]] = {}
    rest = []
    for g in gaps:
        if not g["filled"] and str(g["reason"]).startswith(not_asked):
            skipped.setdefault(str(g["reason"]), []).append(g)
        else:
            rest.append(g)
    order = sorted(rest, key=lambda g: (g["filled"], -(g["predicted_rmse_mm"] or 0.0), g["point"]))
    table = Table(title=f"gaps ({len(gaps)})", title_justify="left")
    for col in ("point", "frames", "s", "predicted mm", "filled", "method or reason"):
        # A long word (an option's name) folds onto the next line rather than being cut.
        table.add_column(
            col, justify="right" if col in ("s", "predicted mm") else "left", overflow="fold"
        )
    for g in order[:limit]:
        pred = g["predicted_rmse_mm"]
        table.add_row(
            g["point"],
            f"{g['first_frame']}-{g['last_frame']}",
            f"{g['seconds']:.2f}",
            "-" if pred is None else f"{pred:.1f}",
            "yes" if g["filled"] else "no",
            g["method"] if g["filled"] else as_options(str(g["reason"])),
        )
    if len(order) > limit:
        table.add_row(f"... and {len(order) - limit} more (--json lists all)", "", "", "", "", "")
    for reason, group in skipped.items():
        n_points = len({g["point"] for g in group})
        table.add_row(
            f"{len(group)} gaps of {n_points} points", "", "", "", "no", as_options(reason)
        )
    return table


def _names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    return [n.strip() for n in text.split(",") if n.strip()]


@app.command(
    epilog="Examples:\n\n"
    "  rankfill fill walk.c3d -o walk_filled.c3d\n\n"
    "  rankfill fill walk.c3d -o walk_filled.c3d --max-gap 0.5 --report walk_filled.html\n\n"
    "  rankfill fill 07_01.amc -o 07_01_filled.npz --method pchip\n\n"
    "  rankfill fill walk.trc -o walk_filled.csv --json --quiet\n\n"
    "  rankfill fill walk.c3d -o out.c3d --max-error 15 --exclude LFHD --frames 100:900\n\n"
    "  rankfill fill walk.c3d -o out.c3d --fill-all --include-unlabelled",
)
@handle_errors
def fill(
    file: Path = typer.Argument(..., help=f"Input motion ({READ_HELP})."),
    output: Path = typer.Option(
        ..., "--output", "-o", help=f"Output file ({WRITE_HELP}); never the input itself."
    ),
    method: str = typer.Option(
        "auto",
        "--method",
        "-m",
        help="Completion method: auto (rankfill's default), svt (the paper's), pchip, linear, "
        "spline, pca, softimpute, ...; an unknown name lists all.",
    ),
    max_gap: float | None = typer.Option(
        None,
        "--max-gap",
        help="Leave gaps longer than this many seconds missing (they are listed).",
        min=0.0,
    ),
    max_error: float = typer.Option(
        DEFAULT_MAX_ERROR_MM,
        "--max-error",
        help="Leave gaps whose predicted RMS error exceeds this many mm (> 0) missing (listed).",
    ),
    max_edge_gap: float = typer.Option(
        DEFAULT_MAX_EDGE_SECONDS,
        "--max-edge-gap",
        help="Leave gaps at the start or end of the take (extrapolations) longer than this many "
        "seconds, or than a quarter of the take, missing.",
        min=0.0,
    ),
    fill_all: bool = typer.Option(
        False,
        "--fill-all",
        help="Fill everything fillable: no --max-error (gaps without a prediction too), "
        "no --max-edge-gap.",
    ),
    points: str | None = typer.Option(
        None, "--points", help="Fill only these points (comma-separated names)."
    ),
    exclude: str | None = typer.Option(
        None, "--exclude", help="Do not fill these points (comma-separated names)."
    ),
    frames: str | None = typer.Option(
        None,
        "--frames",
        help="Fill only inside frames FIRST:LAST (the file's frame numbers, both included).",
    ),
    include_unlabelled: bool = INCLUDE_UNLABELLED_OPT,
    constraints: str = typer.Option(
        "auto",
        "--constraints",
        help="Distances filled samples are held to: auto (learned from the take + skeleton), "
        "learned, skeleton or none.",
    ),
    second_pass: bool = typer.Option(
        True,
        "--second-pass/--no-second-pass",
        help="Fill again each gap another point's gap overlaps, with the others at their first "
        "fill, where that predicts less error (auto; about twice the time).",
    ),
    plan: Path | None = typer.Option(
        None,
        "--plan",
        help="A fill plan (.toml with [[fill]] tables or .csv): rows of points, frames, method "
        "and options, applied in order (see rankfill.plan). The rows hold the fill options: "
        "given beside --plan they are refused; --prior is every row's default prior.",
    ),
    skeleton: Path | None = SKELETON_OPT,
    units: str | None = UNITS_OPT,
    zeros_missing: bool = ZEROS_OPT,
    prior: Path | None = typer.Option(
        None,
        "--prior",
        help="A motion-library prior (rankfill prior build): points missing for the whole take "
        "are placed from it, and it fills a gap of a point it knows where the gap's hidden runs "
        "predict it better than the method, or where the gap is too long to predict.",
        dir_okay=False,
    ),
    report: Path | None = typer.Option(
        None,
        "--report",
        help="Also write an HTML viewer of the result, the input shown beside it.",
    ),
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Fill the gaps of a motion file and write the result.

    C3D to C3D keeps everything else in the file (analog channels, events, parameters). Every
    gap gets a predicted error, measured on observed runs of the same marker hidden and filled
    the same way (runs of its length, or shorter when the marker is never seen that long). By
    default, gaps predicted worse than --max-error, gaps no run can be hidden like (so no
    error can be predicted), long extrapolations at the ends of the take and unlabelled
    trajectories stay missing; every gap is listed with its prediction or the reason it was
    left.
    """
    from .. import io
    from ..fill import fill as fill_motion

    check_output(output, [file], io.WRITABLE_EXTENSIONS)
    check_fill_limits(
        max_error,
        fill_all,
        {
            "--max-error": max_error != DEFAULT_MAX_ERROR_MM,
            "--max-edge-gap": max_edge_gap != DEFAULT_MAX_EDGE_SECONDS,
        },
    )
    plan_rows = []
    if plan is not None:
        from ..plan import read_plan

        # The plan's rows say how each part is filled: an option given beside it would be
        # silently overridden, so it is refused (--prior is every row's default prior).
        beside = [
            name
            for name, given in (
                ("--points", points is not None),
                ("--frames", frames is not None),
                ("--method", method != "auto"),
                ("--max-gap", max_gap is not None),
                ("--max-error", max_error != DEFAULT_MAX_ERROR_MM),
                ("--max-edge-gap", max_edge_gap != DEFAULT_MAX_EDGE_SECONDS),
                ("--fill-all", fill_all),
                ("--exclude", exclude is not None),
                ("--include-unlabelled", include_unlabelled),
                ("--constraints", constraints != "auto"),
                ("--no-second-pass", not second_pass),
            )
            if given
        ]
        if beside:
            raise InputError(
                f"--plan gives the points, frames, method and options of each row; drop "
                f"{', '.join(beside)} (or put them in the plan's rows)"
            )
        plan_rows = read_plan(plan)
    if report is not None:
        check_output(report, [file], HTML_EXTENSIONS, (output,))
    method_used = check_method(method, "completion")
    t0 = time.perf_counter()
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {file.name}"):
            motion = read_motion(file, skeleton, units, zeros_missing)
            library = None
            if prior is not None:
                from ..prior import Prior

                library = Prior.load(prior)
        with step(prog, f"filling ({method_used})", total=None) as task:
            label = f"filling ({method_used})"

            def on_progress(done: int, total: int) -> None:
                # The fill reports the windows of its solves (auto's first solve, the final
                # fill); between them it checks every gap on hidden runs and refills the gaps
                # others overlap, most of the time on a long take: the bar pulses then rather
                # than standing at "done".
                if done < total:
                    prog.update(task, completed=done, total=total, description=label)
                else:
                    prog.update(
                        task,
                        completed=0,
                        total=None,
                        description=f"{label}: hidden runs, refills",
                    )

            if plan is not None:
                from ..plan import apply_plan

                if library is not None:
                    for row in plan_rows:
                        row.options.setdefault("prior", library)
                filled, row_reports = apply_plan(motion, plan_rows)
            else:
                row_reports = []
                filled = fill_motion(
                    motion,
                    method=method_used,
                    max_gap=max_gap,
                    max_error=None if fill_all else max_error,
                    max_edge_gap=None if fill_all else max_edge_gap,
                    points=_names(points),
                    exclude=_names(exclude),
                    frames=parse_frames(frames),
                    include_unlabelled=include_unlabelled,
                    constraints=constraints,
                    prior=library,
                    progress=on_progress,
                    second_pass=second_pass,
                )
            prog.update(task, description=label)
        with writing(prog, output):
            io.write(filled, output)
        if report is not None:
            from ..viz.viewer import write_viewer

            with writing(prog, report), discard_on_failure(output):
                write_viewer(filled, report, compare=motion, title=f"{file.name} filled")
    rep = filled.fill_report.as_dict()
    for gap in rep.get("gaps", []):  # this command's options, as in its table
        if gap.get("reason"):
            gap["reason"] = as_options(str(gap["reason"]))
    total_s = time.perf_counter() - t0
    if as_json:
        print_json(
            {
                "input": str(file),
                "output": str(output),
                "report": None if report is None else str(report),
                "method_requested": method,
                "plan": [r.as_dict() for r in row_reports] if plan is not None else None,
                "total_seconds": total_s,
                **rep,
                "method": method_used,
            }
        )
        return
    warn_not_converged(rep["solver"])
    if quiet:
        return
    if rep["gaps"]:
        console.print(_gap_table(rep["gaps"]))
    console.print(_fill_table(rep, method_used))
    console.print(
        f"wrote {output}" + (f" and {report}" if report is not None else ""), highlight=False
    )
