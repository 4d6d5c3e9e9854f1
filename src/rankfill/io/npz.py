"""rankfill's own NumPy ``.npz`` format: everything a :class:`Motion` holds, losslessly.

Arrays in the archive (no pickled objects; read with ``allow_pickle=False``):

==================  ============  ==========================================================
key                 shape, dtype  meaning
==================  ============  ==========================================================
format_version      (), int       1
positions           (F, P, 3) f8  NaN = missing
point_names         (P,) str      unique, non-empty
frame_rate          (), f8        Hz, > 0
units               (), str       ``mm``, ``cm``, ``m``, ``in``, ``ft`` or ``asf``
filled              (F, P) bool   samples a fill produced (optional on reading: all False)
skeleton_edges      (E, 2) int    point index pairs; present only when the motion has a
                                  skeleton (``E`` may be 0)
skeleton_lengths    (E,) f8       rest lengths; present only when the skeleton has them
skeleton_name       (), str       optional
first_frame         (), int       optional: frame number of the first frame
start_time          (), f8        optional: time of the first frame (s)
==================  ============  ==========================================================

Reading checks every array's shape and dtype and raises :class:`FormatError` naming the key;
unknown keys are ignored (never decompressed) so that files from newer versions still open.
A key listed twice is refused, and the arrays' declared sizes are checked against
:mod:`rankfill.limits` before anything is decompressed.
"""

from __future__ import annotations

import math
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError, InputError, RankfillError
from ..limits import check_bytes, check_motion
from ..motion import Motion, Skeleton
from ..units import metres_per_unit
from .csv import TimeBase, time_base

FORMAT_VERSION = 1
_REQUIRED = ("positions", "point_names", "frame_rate", "units")
#: Keys this version reads; others are skipped without being decompressed.
_KNOWN = frozenset(
    {
        "format_version",
        "positions",
        "point_names",
        "frame_rate",
        "units",
        "filled",
        "skeleton_edges",
        "skeleton_lengths",
        "skeleton_name",
        "first_frame",
        "start_time",
    }
)


def write(motion: Motion, path: str | Path, *, compress: bool = True) -> None:
    """Write ``motion`` to a ``.npz`` archive (keys in the module docstring).

    Parameters
    ----------
    motion
        The motion, its ``filled`` mask and skeleton included.
    path
        Output file, written exactly there whatever its extension (the caller handles atomic
        renaming; NumPy would otherwise append ``.npz`` to a temporary name).
    compress
        Deflate the arrays (default) or store them.
    """
    _check_names(list(motion.point_names))
    arrays: dict[str, NDArray[Any]] = {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "positions": np.ascontiguousarray(motion.positions, dtype=np.float64),
        "point_names": np.array(list(motion.point_names), dtype=np.str_).reshape(-1),
        "frame_rate": np.array(float(motion.frame_rate), dtype=np.float64),
        "units": np.array(str(motion.units), dtype=np.str_),
        "filled": np.ascontiguousarray(motion.filled, dtype=np.bool_),
    }
    skel = motion.skeleton
    if skel is not None:
        arrays["skeleton_edges"] = np.array(skel.edges, dtype=np.int64).reshape(-1, 2)
        if skel.lengths is not None:
            arrays["skeleton_lengths"] = np.array(skel.lengths, dtype=np.float64)
        arrays["skeleton_name"] = np.array(str(skel.name), dtype=np.str_)
    if isinstance(motion.source, TimeBase) or motion.first_frame:  # keep the numbering
        base = time_base(motion, 0)
        arrays["first_frame"] = np.array(int(base.first_frame), dtype=np.int64)
        arrays["start_time"] = np.array(float(base.start_time), dtype=np.float64)
    # Any: NumPy's stubs type the **kwds of savez like its allow_pickle flag.
    named: dict[str, Any] = dict(arrays)
    with open(path, "wb") as fh:
        if compress:
            np.savez_compressed(fh, **named)
        else:
            np.savez(fh, **named)


def read(path: str | Path) -> Motion:
    """Read a ``.npz`` written by :func:`write` (or built by hand with the same keys).

    Raises
    ------
    FormatError
        For a file that is not a zip archive, an archive without the required keys, an array of
        the wrong shape or dtype, pickled (object) arrays, non-finite or out-of-range values.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from exc
    if not magic:
        raise FormatError(p, "file is empty")
    if magic[:2] != b"PK" or not zipfile.is_zipfile(p):
        raise FormatError(p, "not an .npz file (no zip archive signature)")
    arrays = _load_all(p)

    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise FormatError(p, f"missing array(s) {', '.join(missing)}")
    if "format_version" in arrays:
        version = _int_scalar(arrays, "format_version", p)
        if version > FORMAT_VERSION:
            raise FormatError(
                p, f"format_version {version} is newer than this rankfill reads ({FORMAT_VERSION})"
            )

    positions = arrays["positions"]
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise FormatError(
            p, f"positions must have shape (frames, points, 3), not {positions.shape}"
        )
    if positions.dtype.kind not in "fiu":
        raise FormatError(p, f"positions must be numbers, not dtype {positions.dtype}")
    positions = positions.astype(np.float64, copy=False)  # Motion makes its own copy
    if np.isinf(positions).any():
        frame = int(np.flatnonzero(np.isinf(positions).any(axis=(1, 2)))[0])
        raise FormatError(p, "positions contain infinite values", frame=frame)
    n_frames, n_points = positions.shape[:2]

    names_arr = arrays["point_names"]
    if names_arr.dtype.kind != "U" or names_arr.shape != (n_points,):
        raise FormatError(
            p,
            f"point_names must be {n_points} strings, got dtype {names_arr.dtype} "
            f"shape {names_arr.shape}",
        )
    names = [str(n) for n in names_arr.tolist()]
    seen: set[str] = set()
    for name in names:
        if not name.strip():
            raise FormatError(p, "point_names contains an empty name")
        if name in seen:
            raise FormatError(p, f"point name {name!r} appears twice")
        seen.add(name)

    rate = _float_scalar(arrays, "frame_rate", p)
    if not (math.isfinite(rate) and rate > 0):
        raise FormatError(p, f"frame_rate must be a positive number of Hz, got {rate!r}")
    units = _str_scalar(arrays, "units", p)
    try:
        metres_per_unit(units)
    except InputError as exc:
        raise FormatError(p, f"units: {exc}") from None

    filled = None
    if "filled" in arrays:
        filled = arrays["filled"]
        if filled.dtype != np.bool_ or filled.shape != (n_frames, n_points):
            raise FormatError(
                p,
                f"filled must be bool of shape {(n_frames, n_points)}, got dtype "
                f"{filled.dtype} shape {filled.shape}",
            )

    skeleton = _read_skeleton(arrays, n_points, p)
    source = None
    if "first_frame" in arrays or "start_time" in arrays:
        first = _int_scalar(arrays, "first_frame", p) if "first_frame" in arrays else 0
        start = _float_scalar(arrays, "start_time", p) if "start_time" in arrays else 0.0
        if not math.isfinite(start):
            raise FormatError(p, "start_time is not finite")
        source = TimeBase(first, start)
    try:
        return Motion(
            positions, names, rate, units, skeleton, filled=filled, source=source, source_path=p
        )
    except InputError as exc:  # every field was checked above; this is a safety net
        raise FormatError(p, str(exc)) from None


def _check_names(names: list[str]) -> None:
    seen: set[str] = set()
    for name in names:
        # NumPy string arrays drop trailing NULs, so such a name would not read back.
        if not name.strip() or "\x00" in name:
            raise InputError(f"point name {name!r} is empty or contains a NUL character")
        if name in seen:
            raise InputError(f"point name {name!r} appears twice")
        seen.add(name)


def _load_all(path: Path) -> dict[str, NDArray[Any]]:
    """The known arrays of a motion archive (:func:`load_arrays`), its declared ``positions``
    checked against the motion limit and the names' and flags' shapes first."""

    def check(headers: dict[str, tuple[tuple[int, ...], np.dtype[Any]]]) -> None:
        pos = headers.get("positions", ((), np.dtype(np.float64)))[0]
        if len(pos) == 3 and pos[2] == 3:
            check_motion(path, pos[0], pos[1])
            _check_declared_shapes(headers, pos, path)

    return load_arrays(path, _KNOWN, check)


def load_arrays(
    path: Path,
    known: frozenset[str],
    check: Callable[[dict[str, tuple[tuple[int, ...], np.dtype[Any]]]], None] | None = None,
) -> dict[str, NDArray[Any]]:
    """The arrays ``known`` of an NPZ archive, after checking what they would take in memory.

    Every member's ``.npy`` header is read first (a few hundred bytes each): unknown keys are
    never decompressed, a key listed twice is refused (each copy would be decompressed),
    ``check`` sees the declared shapes and dtypes, and their sizes go through
    :func:`rankfill.limits.check_bytes` before any data is inflated, so a small archive cannot
    expand into gigabytes. Pickled (object) arrays are refused unread.
    """
    out: dict[str, NDArray[Any]] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            members: dict[str, zipfile.ZipInfo] = {}
            seen: set[str] = set()
            for info in zf.infolist():
                if info.filename in seen:
                    raise FormatError(path, f"the archive lists {info.filename!r} twice")
                seen.add(info.filename)
                key = info.filename.removesuffix(".npy")
                if key in known:
                    members[key] = info
            headers: dict[str, tuple[tuple[int, ...], np.dtype[Any]]] = {}
            total = 0
            for key, info in members.items():
                with zf.open(info) as fh:
                    shape, dtype = _npy_header(fh, path, key)
                headers[key] = (shape, dtype)
                total += math.prod(shape) * dtype.itemsize
            if check is not None:
                check(headers)
            check_bytes(path, total, "its arrays, once decompressed,")
            for key, info in members.items():
                with zf.open(info) as fh:
                    out[key] = np.asarray(np.lib.format.read_array(fh, allow_pickle=False))
                if out[key].shape != headers[key][0]:  # pragma: no cover - numpy checks this
                    raise FormatError(path, f"{key}: data does not match its header")
    except RankfillError:
        raise
    # NumPy and zipfile report a damaged archive with many exception types (BadZipFile,
    # ValueError for pickles or bad headers, EOFError, zlib.error, KeyError, MemoryError for
    # absurd shapes); to the user each means the same thing.
    except Exception as exc:
        reason = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        raise FormatError(path, f"cannot read the .npz archive ({reason})") from exc
    return out


def _check_declared_shapes(
    headers: dict[str, tuple[tuple[int, ...], np.dtype[Any]]], pos: tuple[int, ...], path: Path
) -> None:
    """Refuse names and flags whose declared shapes contradict ``positions``' before inflating it.

    :func:`read` finds the same mismatch after loading; checked on the headers, a small archive
    that declares a big ``positions`` beside a few names costs nothing to refuse.
    """
    if "point_names" in headers and headers["point_names"][0] != (pos[1],):
        raise FormatError(
            path,
            f"point_names must be {pos[1]} strings, got shape {headers['point_names'][0]}",
        )
    if "filled" in headers and headers["filled"][0] != (pos[0], pos[1]):
        raise FormatError(
            path,
            f"filled must be bool of shape {(pos[0], pos[1])}, got shape {headers['filled'][0]}",
        )


def _npy_header(fh: Any, path: Path, key: str) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """Shape and dtype from a member's ``.npy`` header, without reading its data."""
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, _, dtype = fmt.read_array_header_2_0(fh)
        else:
            raise FormatError(path, f"{key}: .npy format version {version} is not supported")
    except ValueError as exc:
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise FormatError(path, f"{key}: not a .npy array ({reason})") from None
    if dtype.hasobject:
        raise FormatError(path, f"{key}: holds pickled objects (Python objects are never loaded)")
    return tuple(int(n) for n in shape), dtype


def _scalar(arrays: dict[str, NDArray[Any]], key: str, path: Path, kinds: str) -> Any:
    arr = arrays[key]
    if arr.shape not in ((), (1,)) or arr.dtype.kind not in kinds:
        raise FormatError(
            path, f"{key} must be a single value, got dtype {arr.dtype} shape {arr.shape}"
        )
    return arr.reshape(()).item()


def _float_scalar(arrays: dict[str, NDArray[Any]], key: str, path: Path) -> float:
    return float(_scalar(arrays, key, path, "fiu"))


def _int_scalar(arrays: dict[str, NDArray[Any]], key: str, path: Path) -> int:
    return int(_scalar(arrays, key, path, "iu"))


def _str_scalar(arrays: dict[str, NDArray[Any]], key: str, path: Path) -> str:
    return str(_scalar(arrays, key, path, "U"))


def _read_skeleton(arrays: dict[str, NDArray[Any]], n_points: int, path: Path) -> Skeleton | None:
    if "skeleton_edges" not in arrays:
        if "skeleton_lengths" in arrays:
            raise FormatError(path, "skeleton_lengths without skeleton_edges")
        return None
    edges = arrays["skeleton_edges"]
    if edges.dtype.kind not in "iu" or edges.ndim != 2 or edges.shape[1] != 2:
        raise FormatError(
            path,
            f"skeleton_edges must be integers of shape (E, 2), got dtype {edges.dtype} "
            f"shape {edges.shape}",
        )
    bad = (edges < 0) | (edges >= n_points)
    if bad.any() or (edges.size and (edges[:, 0] == edges[:, 1]).any()):
        row = int(np.flatnonzero(bad.any(axis=1) | (edges[:, 0] == edges[:, 1]))[0])
        raise FormatError(
            path, f"skeleton edge {edges[row].tolist()} is invalid for {n_points} points"
        )
    lengths = None
    if "skeleton_lengths" in arrays:
        arr = arrays["skeleton_lengths"]
        if arr.dtype.kind not in "fiu" or arr.shape != (edges.shape[0],):
            raise FormatError(
                path,
                f"skeleton_lengths must be {edges.shape[0]} numbers, got dtype {arr.dtype} "
                f"shape {arr.shape}",
            )
        lengths = arr.astype(np.float64)
        if not np.isfinite(lengths).all() or (lengths < 0).any():
            raise FormatError(path, "skeleton_lengths must be finite and non-negative")
    name = _str_scalar(arrays, "skeleton_name", path) if "skeleton_name" in arrays else ""
    return Skeleton(
        [(int(a), int(b)) for a, b in edges.tolist()],
        None if lengths is None else lengths.tolist(),
        name,
    )


__all__ = ["FORMAT_VERSION", "read", "write"]
