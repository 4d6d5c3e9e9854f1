"""``rankfill view`` (HTML viewer) and ``rankfill plot`` (static figures)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from ..errors import InputError
from . import app
from ._shared import (
    HTML_EXTENSIONS,
    JSON_OPT,
    QUIET_OPT,
    READ_HELP,
    SKELETON_OPT,
    UNITS_OPT,
    ZEROS_OPT,
    check_output,
    output_errors,
    parse_frames,
    read_motion,
    step,
    writing,
)
from .common import console, handle_errors, print_json, progress_bar

if TYPE_CHECKING:
    from ..motion import Motion


#: A viewer page larger than this is warned about (browsers slow down well before it).
LARGE_PAGE_BYTES = 50_000_000


def _crop(motion: Motion, span: tuple[int, int], path: Path) -> Motion:
    """Frames ``FIRST:LAST`` (the file's numbering, both included) of ``motion``: the part of
    them the take has, as ``rankfill fill --frames`` takes them."""
    first, last = span
    lo, hi = motion.first_frame, motion.first_frame + motion.n_frames - 1
    if first > last:
        raise InputError(f"--frames {first}:{last} is reversed")
    if last < lo or first > hi:
        raise InputError(f"{path}: --frames {first}:{last} is outside the take's frames {lo}-{hi}")
    if first < lo or last > hi:
        warnings.warn(
            f"{path}: --frames {first}:{last} reaches past the take's frames {lo}-{hi}; "
            f"showing {max(first, lo)}-{min(last, hi)}",
            stacklevel=2,
        )
    return motion.select_frames(max(first, lo) - lo, min(last, hi) - lo + 1)


@app.command(
    epilog="Examples:\n\n"
    "  rankfill view walk.c3d\n\n"
    "  rankfill view walk_filled.c3d --compare walk.c3d -o walk_compare.html\n\n"
    "  rankfill view walk_filled.c3d --compare walk.c3d --overlay\n\n"
    "  rankfill view 07_01.amc --skeleton 07.asf",
)
@handle_errors
def view(
    file: Path = typer.Argument(..., help=f"Motion file ({READ_HELP})."),
    compare: Path | None = typer.Option(
        None,
        "--compare",
        "-c",
        help="Another version of the same take (same frames, rate and points; other units are "
        "converted) shown side by side, e.g. the input of a fill.",
    ),
    overlay: bool = typer.Option(
        False,
        "--overlay",
        help="With --compare: draw both in one 3-D view (the compared one pale grey) instead "
        "of side by side.",
    ),
    output: Path | None = typer.Option(
        None, "--output", "-o", help="HTML file to write (default: FILE's name + .html here)."
    ),
    frames: str | None = typer.Option(
        None,
        "--frames",
        help="Show only frames FIRST:LAST (the file's frame numbers, both included): a long "
        "take's page is large (100 markers x 100 000 frames: about 100 MB).",
    ),
    skeleton: Path | None = SKELETON_OPT,
    units: str | None = UNITS_OPT,
    zeros_missing: bool = ZEROS_OPT,
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Write an interactive HTML viewer (works offline; open it in any browser).

    A 3-D stick-figure animation with play/pause and a frame slider, and per-point trajectories
    with gaps shaded and filled samples highlighted.
    """
    from ..viz.viewer import write_viewer

    if overlay and compare is None:
        raise InputError("--overlay needs --compare (the second version to draw over)")
    out = output if output is not None else Path(f"{file.stem}.html")
    inputs = [file] + ([compare] if compare else [])
    check_output(out, inputs, HTML_EXTENSIONS)
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {file.name}"):
            motion = read_motion(file, skeleton, units, zeros_missing)
            other = (
                None if compare is None else read_motion(compare, skeleton, units, zeros_missing)
            )
            span = parse_frames(frames)
            if span is not None:
                motion = _crop(motion, span, file)
                other = None if other is None else _crop(other, span, compare or file)
        with writing(prog, out):
            labels = None if other is None else [file.name, compare.name if compare else ""]
            write_viewer(
                motion, out, compare=other, title=file.name, labels=labels, overlay=overlay
            )
    shown = motion.n_frames  # the page holds every frame
    if out.stat().st_size > LARGE_PAGE_BYTES:
        warnings.warn(
            f"{out}: the page is {out.stat().st_size / 1e6:.0f} MB, which browsers open slowly; "
            "--frames FIRST:LAST shows a part of the take",
            stacklevel=1,
        )
    if as_json:
        print_json(
            {
                "input": str(file),
                "compare": None if compare is None else str(compare),
                "output": str(out),
                "bytes": out.stat().st_size,
                "animation_frames": shown,
                "n_frames": motion.n_frames,
            }
        )
    elif not quiet:
        plural = "s" if shown != 1 else ""
        last = motion.first_frame + shown - 1
        console.print(
            f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, "
            f"{'all ' if span is None and shown > 1 else ''}{shown} frame{plural}"
            f"{'' if span is None else f' {motion.first_frame}-{last}'}); "
            "open it in a browser",
            highlight=False,
        )


def _select_points(motion: Motion, points: list[str] | None) -> list[int] | None:
    from ..errors import InputError

    if not points:
        return None
    names = [n.strip() for item in points for n in item.split(",") if n.strip()]
    index = {n: i for i, n in enumerate(motion.point_names)}
    out = []
    for n in names:
        if n in index:
            out.append(index[n])
        elif n.isdigit() and int(n) < motion.n_points:
            out.append(int(n))
        else:
            some = ", ".join(motion.point_names[:8])
            raise InputError(f"no point {n!r} in this motion (points: {some}, ...)")
    return out


@app.command(
    epilog="Examples:\n\n"
    "  rankfill plot walk.c3d --kind gaps\n\n"
    "  rankfill plot walk_filled.c3d --kind trajectories --points LTOE,RTOE -o toes.png\n\n"
    "  rankfill plot 07_01.amc --kind strip --every 50",
)
@handle_errors
def plot(
    file: Path = typer.Argument(..., help=f"Motion file ({READ_HELP})."),
    kind: str = typer.Option(
        "gaps",
        "--kind",
        "-k",
        help="strip (stick figures every N frames, as the paper's figures), trajectories "
        "(x, y, z over time, gaps shaded, filled samples marked) or gaps (a points x frames map).",
    ),
    output: Path | None = typer.Option(
        None, "--output", "-o", help="PNG to write (default: FILE's name + _KIND.png here)."
    ),
    points: list[str] | None = typer.Option(
        None, "--points", "-p", help="Points to show (names or indices, comma-separated)."
    ),
    every: int = typer.Option(50, "--every", help="strip: draw every N-th frame.", min=1),
    skeleton: Path | None = SKELETON_OPT,
    units: str | None = UNITS_OPT,
    zeros_missing: bool = ZEROS_OPT,
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Draw a static figure (PNG) of a motion file."""
    from ..errors import InputError

    kinds = ("strip", "trajectories", "gaps")
    if kind not in kinds:
        raise InputError(f"unknown --kind {kind!r}; choose one of {', '.join(kinds)}")
    from ..viz.plots import IMAGE_EXTENSIONS

    out = output if output is not None else Path(f"{file.stem}_{kind}.png")
    check_output(out, [file], IMAGE_EXTENSIONS)
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {file.name}"):
            motion = read_motion(file, skeleton, units, zeros_missing)
            selected = _select_points(motion, points)
        with step(prog, f"drawing {out.name}"), output_errors(out):
            if kind == "strip":
                from ..viz.strip import plot_strip

                shown = motion if selected is None else _subset(motion, selected)
                plot_strip(
                    shown,
                    out,
                    every=every,
                    missing=shown.missing if shown.missing.any() else None,
                    title=file.name,
                )
            elif kind == "trajectories":
                from ..viz.plots import plot_trajectories

                plot_trajectories(motion, out, points=selected, title=file.name)
            else:
                from ..viz.plots import plot_gap_map

                plot_gap_map(motion, out, points=selected, title=file.name)
    if as_json:
        print_json({"input": str(file), "kind": kind, "output": str(out)})
    elif not quiet:
        console.print(f"wrote {out}", highlight=False)


def _subset(motion: Motion, selected: list[int]) -> Motion:
    """The motion restricted to some points (skeleton edges between them kept)."""
    from ..motion import Motion as _Motion
    from ..motion import Skeleton

    where = {p: i for i, p in enumerate(selected)}
    skel = None
    if motion.skeleton is not None:
        edges = [
            (where[a], where[b]) for a, b in motion.skeleton.edges if a in where and b in where
        ]
        skel = Skeleton(edges, name=motion.skeleton.name)
    return _Motion(
        motion.positions[:, selected],
        [motion.point_names[p] for p in selected],
        motion.frame_rate,
        motion.units,
        skel,
        filled=motion.filled[:, selected],
        source_path=motion.source_path,
    )
