"""Static figures (matplotlib, Agg, PNG): trajectories with gaps, and a gap map.

The paper's stick-figure strip is :func:`rankfill.viz.strip.plot_strip`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..io.atomic import atomic_path
from ..motion import Motion, find_gaps

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: x, y, z of the observed samples (z not purple: that is "interpolated in the file").
OBSERVED_COLOURS = ("#1f77b4", "#2ca02c", "#495057")
FILLED_COLOUR = "#e8590c"
GAP_SHADE = (0.47, 0.47, 0.47, 0.22)
FILLED_SHADE = (0.91, 0.35, 0.05, 0.18)
#: Points shown by :func:`plot_trajectories` when none are named.
DEFAULT_TRAJECTORY_POINTS = 4


#: Image formats the figures can be written as (matplotlib's Agg canvas; by the file's suffix).
IMAGE_EXTENSIONS = (
    ".png",
    ".svg",
    ".pdf",
    ".jpg",
    ".jpeg",
    ".webp",
    ".tif",
    ".tiff",
    ".eps",
    ".ps",
)


def image_format(path: str | Path) -> str:
    """matplotlib's format name for ``path``'s suffix; :class:`InputError` for a suffix that is
    not an image (``-o take.c3d`` must not reach matplotlib, or write a PNG named .c3d)."""
    from ..errors import UnsupportedFormatError

    suffix = Path(path).suffix.lower()
    if suffix not in IMAGE_EXTENSIONS:
        raise UnsupportedFormatError(
            Path(path),
            f"cannot draw '{suffix or 'no extension'}' files ({', '.join(IMAGE_EXTENSIONS)})",
        )
    return suffix.lstrip(".")


def _check_image_output(path: str | Path, motion: Motion) -> None:
    """Before drawing: never the motion's own file, and an image suffix (:func:`image_format`)."""
    from ..io.atomic import check_not_input

    check_not_input(path, [motion.source_path])
    image_format(path)


def plain_text(text: str) -> str:
    """``text`` as matplotlib must show it: a point or file name is not mathtext, so every ``$``
    is escaped (``a$\\foo$`` would otherwise be parsed, and fail, as a formula)."""
    return str(text).replace("$", r"\$")


def _figure(width: float, height: float) -> Figure:
    # The object-oriented API with no pyplot state: safe in threads and never opens a window.
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=100, layout="constrained")


def _save(fig: Figure, path: str | Path, protect: Sequence[Path | None]) -> Path:
    out = Path(path)
    with atomic_path(out, protect=protect) as tmp:
        fig.savefig(tmp, format=image_format(out))
    return out


def _check_points(motion: Motion, points: Sequence[int] | None) -> list[int]:
    if points is None:
        return list(range(motion.n_points))
    sel = [int(p) for p in points]
    bad = [p for p in sel if not 0 <= p < motion.n_points]
    if bad:
        raise InputError(f"point indices {bad} are out of range for {motion.n_points} points")
    if not sel:
        raise InputError("no points selected")
    return sel


def interesting_points(motion: Motion, n: int = DEFAULT_TRAJECTORY_POINTS) -> list[int]:
    """The ``n`` points most worth a look: most filled samples, then most missing, then order."""
    filled = motion.filled.sum(axis=0)
    missing = motion.missing.sum(axis=0)
    never = np.asarray(motion.missing.all(axis=0))
    # Points never observed have nothing to plot; they go last.
    key = [(bool(never[p]), -int(filled[p]), -int(missing[p]), p) for p in range(motion.n_points)]
    return [k[3] for k in sorted(key)[:n]]


def plot_trajectories(
    motion: Motion,
    path: str | Path,
    *,
    points: Sequence[int] | None = None,
    title: str | None = None,
) -> Path:
    """x, y, z of some points over time, gaps shaded grey, filled samples marked in orange.

    Parameters
    ----------
    motion
        The motion; ``motion.filled`` marks filled samples.
    path
        Output image (``.png``; any format matplotlib writes), written atomically.
    points
        Point indices, one row of three panels each; by default the
        :data:`DEFAULT_TRAJECTORY_POINTS` points with the most filled or missing samples.
    title
        Figure title.

    Returns
    -------
    Path
        The written file.
    """
    _check_image_output(path, motion)
    sel = interesting_points(motion) if points is None else _check_points(motion, points)
    t = motion.times
    fig = _figure(12.0, 0.6 + 2.1 * len(sel))
    axes = np.atleast_2d(fig.subplots(len(sel), 3, sharex=True, squeeze=False))
    for row, p in enumerate(sel):
        pos = motion.positions[:, p, :]
        filled = motion.filled[:, p] & np.isfinite(pos).all(axis=1)
        for c in range(3):
            ax = axes[row, c]
            for mask, shade in ((motion.missing[:, p], GAP_SHADE), (filled, FILLED_SHADE)):
                for a, b in find_gaps(mask):
                    ax.axvspan(
                        (a - 0.5) / motion.frame_rate,
                        (b - 0.5) / motion.frame_rate,
                        color=shade,
                        lw=0,
                    )
            ax.plot(t, np.where(filled, np.nan, pos[:, c]), color=OBSERVED_COLOURS[c], lw=1.2)
            if filled.any():
                ax.plot(
                    t,
                    np.where(filled, pos[:, c], np.nan),
                    color=FILLED_COLOUR,
                    lw=1.2,
                    marker=".",
                    ms=3,
                )
            ax.set_ylabel(f"{'xyz'[c]} ({motion.units})")
            ax.grid(True, color="#eeeeee", lw=0.6)
            ax.set_title(plain_text(motion.point_names[p]) if c == 1 else "", fontsize=10)
            if row == len(sel) - 1:
                ax.set_xlabel("time (s)")
    if motion.n_frames:
        axes[0, 0].set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0 / motion.frame_rate)
    entries: list[tuple[str, Any, str]] = [("observed", OBSERVED_COLOURS[0], "line")]
    if motion.filled[:, sel].any():
        entries += [("filled", FILLED_COLOUR, "line"), ("filled span", FILLED_SHADE, "patch")]
    if motion.missing[:, sel].any():
        entries.append(("gap", GAP_SHADE, "patch"))
    _legend(fig, entries)
    if title:
        fig.suptitle(plain_text(title))
    return _save(fig, path, [motion.source_path])


def _legend(fig: Figure, entries: list[tuple[str, Any, str]]) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [
        Patch(color=colour, label=label)
        if kind == "patch"
        else Line2D([], [], color=colour, label=label)
        for label, colour, kind in entries
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)


def plot_gap_map(
    motion: Motion,
    path: str | Path,
    *,
    points: Sequence[int] | None = None,
    title: str | None = None,
) -> Path:
    """A points x frames map: observed, missing and filled samples in three colours.

    Parameters
    ----------
    motion
        The motion.
    path
        Output image (``.png``), written atomically.
    points
        Point indices to show (all by default), top to bottom.
    title
        Figure title.

    Returns
    -------
    Path
        The written file.
    """
    from matplotlib.colors import ListedColormap

    _check_image_output(path, motion)
    sel = _check_points(motion, points)
    state = np.zeros((len(sel), motion.n_frames), dtype=np.int8)
    state[motion.missing[:, sel].T] = 1
    state[(motion.filled[:, sel] & ~motion.missing[:, sel]).T] = 2
    colours = ["#d9e6f2", "#404040", FILLED_COLOUR]
    height = min(30.0, 1.4 + 0.18 * len(sel))
    fig = _figure(12.0, height)
    ax = fig.subplots()
    ax.imshow(
        state,
        aspect="auto",
        interpolation="nearest",
        cmap=ListedColormap(colours),
        vmin=0,
        vmax=2,
        extent=(
            -0.5 / motion.frame_rate,
            (motion.n_frames - 0.5) / motion.frame_rate,
            len(sel) - 0.5,
            -0.5,
        ),
    )
    step = max(1, int(np.ceil(len(sel) / 80)))
    ticks = list(range(0, len(sel), step))
    ax.set_yticks(ticks, [plain_text(motion.point_names[sel[i]]) for i in ticks], fontsize=7)
    ax.set_xlabel("time (s)")
    miss = motion.missing[:, sel]
    ax.set_title(
        f"{int(miss.sum())} of {miss.size} samples missing ({miss.mean():.1%}), "
        f"{int(motion.filled[:, sel].sum())} filled",
        fontsize=9,
    )
    entries = [("observed", colours[0], "patch")]
    if (state == 1).any():
        entries.append(("missing", colours[1], "patch"))
    if (state == 2).any():
        entries.append(("filled", colours[2], "patch"))
    _legend(fig, entries)
    if title:
        fig.suptitle(plain_text(title))
    return _save(fig, path, [motion.source_path])


__all__ = ["interesting_points", "plot_gap_map", "plot_trajectories"]
