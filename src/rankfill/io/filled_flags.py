"""Filled flags beside text outputs: which samples of a TRC, CSV or BVH file a fill produced.

TRC, BVH, AMC and rankfill's wide CSV cannot mark a sample as filled, and other programs read them
(OpenSim, Excel, MATLAB, Blender), so an extra column would break them. :func:`rankfill.io.write`
therefore writes, next to ``walk.trc``, ``walk.bvh`` or ``walk.csv`` of a motion with filled
samples, a side file ``walk.trc.filled`` (``walk.csv.filled``), and :func:`rankfill.io.read`
restores ``Motion.filled`` from it. Layout (tab-separated UTF-8 text, one run of consecutive
filled frames of one point per row; frames in the main file's own numbering, both ends
inclusive, as ``rankfill gaps`` lists them)::

    # rankfill filled samples of walk.trc
    point	first_frame	last_frame
    LASI	120	135
    RTOE	7	7

A motion without filled samples gets no side file, and writing it removes a side file that an
earlier write left there (a file starting with the header line above), so that reading the new
file never restores stale flags. A side file whose names or frames do not fit the file it sits
beside is an error naming it.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from ..errors import FormatError, OutputError
from ..motion import Motion, find_gaps
from .atomic import atomic_path

#: Extensions whose outputs get a side file.
SIDE_FILE_FORMATS = (".trc", ".csv", ".bvh", ".amc")
SUFFIX = ".filled"
_MAGIC = "# rankfill filled samples of "
_HEADER = "point\tfirst_frame\tlast_frame"


def side_path(path: str | Path) -> Path:
    """The side file of ``path`` (``walk.trc`` -> ``walk.trc.filled``)."""
    p = Path(path)
    return p.with_name(p.name + SUFFIX)


def write_side_file(
    motion: Motion, path: str | Path, first_frame: int | None = None
) -> Path | None:
    """Write (atomically) or remove the side file of the output ``path``; returns it if written.

    ``first_frame``: the number the output gave the motion's first row (default
    ``motion.first_frame``), so that the flags are read back onto the frames they belong to.
    """
    f0 = motion.first_frame if first_frame is None else first_frame
    side = side_path(path)
    filled = motion.filled & ~motion.missing
    if not filled.any():
        if side.exists() and is_ours(side):
            with contextlib.suppress(OSError):
                side.unlink()
        return None
    check_side_names(motion, path)
    lines = [_MAGIC + Path(path).name, _HEADER]
    for p, name in enumerate(motion.point_names):
        for a, b in find_gaps(filled[:, p]):
            lines.append(f"{name}\t{f0 + a}\t{f0 + b - 1}")
    with atomic_path(side, protect=[motion.source_path]) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return side


def check_side_names(motion: Motion, path: str | Path) -> None:
    """Refuse (:class:`OutputError`) a motion with filled samples whose point names the side
    file of ``path`` cannot hold (a tab or a line break)."""
    if not (motion.filled & ~motion.missing).any():
        return
    for name in motion.point_names:
        if any(c in name for c in "\t\r\n"):
            raise OutputError(
                f"{side_path(path)}: point name {name!r} contains a tab or line break, which "
                "the filled flags' side file cannot hold; rename the point"
            )


def is_ours(side: Path) -> bool:
    """True when ``side`` is a side file rankfill wrote (its first line says so)."""
    try:
        with open(side, encoding="utf-8", errors="replace") as fh:
            return fh.readline().startswith(_MAGIC)
    except OSError:
        return False


def apply_side_file(motion: Motion, path: str | Path) -> Motion:
    """``motion`` with ``filled`` set from the side file of ``path``, when there is one."""
    side = side_path(path)
    if not side.is_file():
        return motion
    try:
        text = side.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(side, f"cannot read the filled-flags side file: {exc}") from None
    lines = text.splitlines()
    if len(lines) < 2 or not lines[0].startswith(_MAGIC) or lines[1].strip() != _HEADER:
        raise FormatError(side, f"not a rankfill filled-flags file (expected {_MAGIC!r} ...)")
    index = {n: i for i, n in enumerate(motion.point_names)}
    filled = np.zeros((motion.n_frames, motion.n_points), dtype=bool)
    for no, line in enumerate(lines[2:], start=3):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) != 3:
            raise FormatError(side, "expected point, first_frame, last_frame", line=no)
        name, first, last = parts
        if name not in index:
            raise FormatError(side, f"no point {name!r} in {Path(path).name}", line=no)
        try:
            a, b = int(first) - motion.first_frame, int(last) - motion.first_frame
        except ValueError:
            raise FormatError(
                side, f"frames {first!r}-{last!r} are not whole numbers", line=no
            ) from None
        if not 0 <= a <= b < motion.n_frames:
            raise FormatError(
                side,
                f"frames {first}-{last} lie outside {Path(path).name}'s "
                f"{motion.first_frame}-{motion.first_frame + motion.n_frames - 1}",
                line=no,
            )
        filled[a : b + 1, index[name]] = True
    if (filled & motion.missing).any():
        raise FormatError(side, f"marks samples filled that {Path(path).name} has missing")
    motion.filled = filled
    return motion


__all__ = [
    "SIDE_FILE_FORMATS",
    "apply_side_file",
    "check_side_names",
    "side_path",
    "write_side_file",
]
