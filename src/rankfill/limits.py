"""How much memory an input may make rankfill hold, and refusing inputs that would need more.

The policy, for every reader and command:

* What rankfill holds is bounded by what the file contains. Readers never build per-sample
  Python objects or per-frame copies of per-joint data; they fill preallocated arrays row by row,
  and a count a file *declares* (frames, markers, labels, array shapes) is trusted only as far as
  the bytes that back it.
* The one thing a small file can legitimately ask for is a big motion: a BVH with 10 000 joints
  without channels really does describe 10 000 positions per frame. Before allocating it, a reader
  calls :func:`check_motion` with the motion's shape; when the motion would need more than the
  limit, the input is refused with an :class:`~rankfill.errors.InputError` saying how much it
  would need and how to raise the limit. Compressed inputs (``.npz``) are checked the same way
  against the size they declare once decompressed, before decompressing anything.
* The limit is :data:`DEFAULT_MAX_MB` (4 GiB) unless set by the ``RANKFILL_MAX_MB`` environment
  variable, ``rankfill --max-memory MB ...``, ``rankfill.batch(..., max_mb=)`` or the
  :func:`max_memory` context manager. It counts the motion rankfill keeps (positions and filled
  flags, :func:`motion_bytes`), not the working memory of a solver, which is a small multiple of it.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator
from contextvars import ContextVar
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

#: Default limit on the in-memory motion, in MiB.
DEFAULT_MAX_MB = 4096
#: Environment variable that sets the limit (MiB) for every command and worker.
ENV_VAR = "RANKFILL_MAX_MB"
#: Bytes a motion holds per sample: three float64 coordinates and one filled flag.
BYTES_PER_SAMPLE = 3 * 8 + 1

#: The largest coordinate rankfill takes, in any unit: beyond any capture volume (a million km
#: in mm). A stray value near the float64 range (1e308) overflows the squares the solvers take
#: and sent LAPACK's SVD into a loop that no signal stopped.
MAX_COORDINATE = 1e12

_MB = 1024 * 1024
_override: ContextVar[float | None] = ContextVar("rankfill_max_mb", default=None)


def _parse_mb(value: object, where: str) -> float:
    try:
        mb = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{where} must be a number of MiB, got {value!r}") from None
    if not (math.isfinite(mb) and mb > 0):
        raise InputError(f"{where} must be a positive number of MiB, got {value!r}")
    return mb


def max_mb() -> float:
    """The limit now in force, in MiB (context manager, then environment, then the default)."""
    override = _override.get()
    if override is not None:
        return override
    env = os.environ.get(ENV_VAR, "").strip()
    if env:
        return _parse_mb(env, ENV_VAR)
    return float(DEFAULT_MAX_MB)


def max_bytes() -> int:
    """The limit now in force, in bytes."""
    return int(max_mb() * _MB)


def set_max_mb(mb: float | None) -> None:
    """Set the limit for this thread/context (None: back to the environment or the default)."""
    _override.set(None if mb is None else _parse_mb(mb, "max_mb"))


@contextlib.contextmanager
def max_memory(mb: float | None) -> Iterator[None]:
    """Run a block under a limit of ``mb`` MiB (None: leave the limit as it is)."""
    if mb is None:
        yield
        return
    token = _override.set(_parse_mb(mb, "max_mb"))
    try:
        yield
    finally:
        _override.reset(token)


def motion_bytes(n_frames: int, n_points: int) -> int:
    """Bytes a motion of this shape holds (positions and filled flags)."""
    return int(n_frames) * int(n_points) * BYTES_PER_SAMPLE


def format_bytes(n: float) -> str:
    """``n`` bytes for a person: ``512 B``, ``3.2 MiB``, ``2.4 GiB`` (powers of 1024, named
    as such: the limits they are compared with are given in MiB)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def check_bytes(path: str | Path | None, needed: int, what: str) -> None:
    """Refuse an input that would make rankfill hold ``needed`` bytes for ``what``.

    Raises
    ------
    InputError
        One line: the file, what it asks for, how much that needs, the limit and how to raise it.
    """
    limit = max_bytes()
    if needed <= limit:
        return
    prefix = f"{path}: " if path is not None else ""
    raise InputError(
        f"{prefix}{what} would need {format_bytes(needed)} of memory, over the limit of "
        f"{format_bytes(limit)} (raise it with --max-memory MIB or {ENV_VAR})"
    )


def check_motion(path: str | Path | None, n_frames: int, n_points: int) -> None:
    """Refuse an input whose motion (``n_frames`` x ``n_points``) would exceed the limit."""
    check_bytes(
        path,
        motion_bytes(n_frames, n_points),
        f"a motion of {int(n_frames):,} frames x {int(n_points):,} points",
    )


def check_regular_file(path: str | Path) -> None:
    """Refuse what is not a regular file (a FIFO would block, ``/dev/zero`` never ends).

    Raises
    ------
    InputError
        For FIFOs, sockets and devices.
    """
    import stat

    p = Path(path)
    try:
        mode = p.stat().st_mode
    except OSError:
        return  # the reader reports a missing or unreadable file in its own words
    if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
        return
    kind = (
        "a FIFO (named pipe)"
        if stat.S_ISFIFO(mode)
        else "a socket"
        if stat.S_ISSOCK(mode)
        else "a device"
    )
    raise InputError(f"{p}: is {kind}, not a motion file")


__all__ = [
    "BYTES_PER_SAMPLE",
    "DEFAULT_MAX_MB",
    "ENV_VAR",
    "check_bytes",
    "check_motion",
    "check_regular_file",
    "format_bytes",
    "max_bytes",
    "max_mb",
    "max_memory",
    "motion_bytes",
    "set_max_mb",
]


def first_beyond(values: NDArray[np.float64]) -> tuple[int, ...] | None:
    """The index of the first entry of ``values`` whose magnitude exceeds
    :data:`MAX_COORDINATE` (NaN entries are not), or None."""
    if not values.size:
        return None
    # fmax / fmin skip NaN and allocate nothing (a long take's |values| would be its size again).
    peak = max(float(np.fmax.reduce(values, axis=None)), -float(np.fmin.reduce(values, axis=None)))
    if not peak > MAX_COORDINATE:
        return None
    with np.errstate(invalid="ignore"):
        return tuple(int(i[0]) for i in np.nonzero(np.abs(values) > MAX_COORDINATE))


def beyond_volume(
    pos: NDArray[np.float64], names: list[str], first_frame: int, units: str
) -> tuple[str, int] | None:
    """For positions ``(frames, points, 3)`` with a coordinate beyond :data:`MAX_COORDINATE`:
    the message naming the first such sample's point and value, and its frame in the file's
    numbering (for the caller to name: :class:`~rankfill.errors.FormatError` has a place for
    it)."""
    far = first_beyond(pos)
    if far is None:
        return None
    t, p, c = far
    frame = first_frame + t
    return (
        f"point {names[p]!r}: {'xyz'[c]} = {pos[t, p, c]:g} {units} is beyond "
        f"any capture volume (|coordinate| > {MAX_COORDINATE:g} {units}); a stray value: set "
        "it missing (NaN)",
        frame,
    )
