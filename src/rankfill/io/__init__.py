"""Readers and writers, one module per format; :func:`read` and :func:`write` pick by extension."""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import FormatError, InputError, UnsupportedFormatError
from ..limits import beyond_volume, check_regular_file
from ..motion import Motion, Skeleton
from .atomic import atomic_path, check_not_input, create_or_match
from .csv import time_base
from .filled_flags import SIDE_FILE_FORMATS, apply_side_file, check_side_names, write_side_file

#: extension (lower case) -> module name under rankfill.io
_READERS: dict[str, str] = {
    ".amc": "asf_amc",
    ".c3d": "c3d",
    ".bvh": "bvh",
    ".trc": "trc",
    ".csv": "csv",
    ".npz": "npz",
    ".tsv": "qtm",
}
_WRITERS: dict[str, str] = {
    ".amc": "asf_amc",
    ".bvh": "bvh",
    ".c3d": "c3d",
    ".trc": "trc",
    ".csv": "csv",
    ".npz": "npz",
}

READABLE_EXTENSIONS = tuple(sorted(_READERS))
WRITABLE_EXTENSIONS = tuple(sorted(_WRITERS))


def _module(table: dict[str, str], path: Path, verb: str) -> ModuleType:
    ext = path.suffix.lower()
    if ext not in table:
        known = ", ".join(sorted(table))
        raise UnsupportedFormatError(
            path, f"cannot {verb} '{ext or 'no extension'}' files ({known})"
        )
    name = table[ext]
    if verb == "read" and ext == ".csv":
        from .nexus import is_nexus_csv

        # Nexus exports share the extension with rankfill's wide CSV; their content differs.
        name = "nexus" if is_nexus_csv(path) else name
    return importlib.import_module(f"{__name__}.{name}")


def read(
    path: str | Path, *, skeleton: str | Path | Skeleton | None = None, **options: Any
) -> Motion:
    """Read a motion file, choosing the reader from the extension.

    Parameters
    ----------
    path
        ``.amc`` (with its ``.asf``), ``.c3d``, ``.bvh``, ``.trc``, ``.csv`` (rankfill's wide CSV
        or a Vicon Nexus export, told apart by content), ``.tsv`` (a Qualisys QTM export) or
        ``.npz``.
    skeleton
        For AMC: the ASF file (found beside the AMC when omitted). For marker formats: a
        :class:`Skeleton` to attach.
    **options
        Passed to the format's reader (e.g. ``frame_rate=`` for AMC). ``units=``: for formats
        that do not state a unit (BVH, CSV without its comment line) the unit the numbers are in
        (BVH otherwise guesses it from the figure's height); TRC: overrides the header; C3D,
        AMC and NPZ: positions are converted to it.

    Returns
    -------
    Motion
        Positions ``(n_frames, n_points, 3)``, NaN where a sample is missing.

    Raises
    ------
    FormatError
        When the file cannot be parsed or holds no frames or no points; names the file and the
        line or frame.
    InputError
        For a missing file, a folder or a device, and for values a reader accepts but a
        :class:`Motion` does not; the message starts with the file.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not a motion file")
    check_regular_file(p)  # a FIFO would block forever, /dev/zero never ends
    mod = _module(_READERS, p, "read")
    convert_to = None
    if "units" in options and not _takes_units(mod):
        convert_to = options.pop("units")  # the file states its units: convert to the asked ones
    _check_options(mod.read, options, p, "reader")
    try:
        if p.suffix.lower() == ".amc":
            motion: Motion = mod.read(p, skeleton=skeleton, **options)
        else:
            motion = mod.read(p, **options)
    except InputError as exc:
        # A check deep in Motion or a helper knows what is wrong but not which file it is.
        if str(p) in str(exc):
            raise
        raise InputError(f"{p}: {exc}") from exc
    if motion.n_frames == 0 or motion.n_points == 0:
        # A header with no data (or data with no markers) has nothing to fill; refusing it here
        # keeps every format and command alike instead of writing empty outputs.
        what = "frames" if motion.n_frames == 0 else "points"
        raise FormatError(p, f"the file holds no {what} (a header without data?)")
    if p.suffix.lower() != ".amc":
        if isinstance(skeleton, Skeleton):
            skeleton.validate(motion.n_points)
            motion.skeleton = skeleton
        elif skeleton is not None:
            raise InputError(f"{p}: an ASF skeleton file applies to AMC motions only")
    motion.source_path = p
    if p.suffix.lower() in SIDE_FILE_FORMATS:
        motion = apply_side_file(motion, p)
    if convert_to is not None and convert_to != motion.units:
        motion = motion.to_units(convert_to)
    return motion


def _check_options(func: Any, options: dict[str, Any], path: Path, role: str) -> None:
    """Refuse, by name, options the format's reader or writer does not take."""
    import inspect

    params = inspect.signature(func).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return  # the function checks its own (the C3D writer)
    taken = [
        n
        for n, p in params.items()
        if p.kind in (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        and n not in ("path", "motion", "skeleton")
    ]
    unknown = sorted(set(options) - set(taken))
    if unknown:
        raise InputError(
            f"{path}: the {path.suffix.lower() or 'format'} {role} takes no option"
            f" {', '.join(map(repr, unknown))} (it takes: {', '.join(taken) or 'none'})"
        )


def _takes_units(mod: ModuleType) -> bool:
    import inspect

    return "units" in inspect.signature(mod.read).parameters


#: Formats whose columns are found by point name. A C3D file may use a label twice (c3d.org's
#: sample28_dynamic has two ``r should``, others_Gait two ``RKNE``): written to these, a repeat
#: gets the first free suffix (``RKNE_2``) and a warning says so, rather than no output at all.
UNIQUE_NAME_FORMATS = frozenset({".trc", ".csv", ".npz"})


def unique_names(names: list[str]) -> list[str]:
    """``names`` with each repeat of a name renamed ``NAME_2``, ``NAME_3``, ... (the first
    suffix no other point has); first occurrences keep their names."""
    taken = set(names)
    seen: set[str] = set()
    out = []
    for name in names:
        if name in seen:
            k = 2
            while f"{name}_{k}" in taken:
                k += 1
            name = f"{name}_{k}"
            taken.add(name)
        seen.add(name)
        out.append(name)
    return out


def _with_unique_names(motion: Motion, path: Path) -> Motion:
    """``motion`` itself when its point names are unique, else a copy with
    :func:`unique_names` and a warning naming ``path`` and each renamed point."""
    # TRC and CSV columns hold names without the spaces around them: "RFT1 " is "RFT1" there.
    stripped = path.suffix.lower() in (".trc", ".csv")
    names = [n.strip() if stripped else n for n in motion.point_names]
    if len(set(names)) == len(names):
        # The names as the columns hold them, which the side file of filled flags then lists.
        return motion if names == motion.point_names else motion.replace(point_names=names)
    renamed = unique_names(names)
    changes = ", ".join(
        f"{a!r} -> {b!r}"
        for a, n, b in zip(motion.point_names, names, renamed, strict=True)
        if n != b
    )
    warnings.warn(
        f"{path}: point names used more than once are written with a suffix "
        f"({path.suffix.lower()} columns are found by name): {changes}",
        stacklevel=3,
    )
    return motion.replace(point_names=renamed)


def write(motion: Motion, path: str | Path, **options: Any) -> Path:
    """Write ``motion`` to ``path`` atomically, choosing the writer from the extension.

    Missing samples are written in the format's own convention. The motion's source file is never
    overwritten. TRC, CSV, BVH and AMC outputs of a motion with filled samples get a side file
    ``PATH.filled`` listing them (see :mod:`rankfill.io.filled_flags`); :func:`read` restores
    ``Motion.filled`` from it.

    Parameters
    ----------
    motion
        The motion to write.
    path
        ``.c3d``, ``.trc``, ``.csv`` or ``.npz``; ``.bvh`` or ``.amc`` for a motion read from
        that format (``.amc`` also writes its ``.asf`` beside it).
    **options
        Passed to the format's writer.

    Returns
    -------
    Path
        The written path.
    """
    p = Path(path)
    mod = _module(_WRITERS, p, "write")
    check_not_input(p, [motion.source_path])
    # A Motion refuses such values when made; these were put into its positions after.
    beyond = beyond_volume(motion.positions, motion.point_names, motion.first_frame, motion.units)
    if beyond is not None:
        raise InputError(f"{p}: not written: frame {beyond[1]}, {beyond[0]}")
    if p.suffix.lower() in UNIQUE_NAME_FORMATS:
        motion = _with_unique_names(motion, p)
    from ..warning_capture import record_warnings

    _check_options(mod.write, options, p, "writer")
    left = getattr(motion.source, "only_in_c3d", None)
    # (BVH and AMC refuse a C3D's motion outright: no warning before the refusal.)
    if p.suffix.lower() not in (".c3d", ".bvh", ".amc") and callable(left) and left():
        warnings.warn(
            f"{p}: {p.suffix.lstrip('.').upper()} holds the points only; the C3D's "
            f"{', '.join(left())} are not written (a .c3d output keeps them)",
            stacklevel=2,
        )
    # An AMC output needs its ASF beside it; refused before anything is written when another
    # skeleton already has that name.
    try:
        beside = mod.skeleton_for(motion, p) if p.suffix.lower() == ".amc" else None
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from exc
    if beside is not None:
        # The skeleton first, and never over another one (a batch's workers may race to it):
        # an AMC is only written where its ASF is.
        create_or_match(beside[0], beside[1], "skeleton")
    if p.suffix.lower() in SIDE_FILE_FORMATS:
        # Before the output: a name the side file cannot hold must not leave the output
        # written without its flags.
        check_side_names(motion, p)
    caught: list[warnings.WarningMessage] = []
    part = ""
    try:
        with atomic_path(p, protect=[motion.source_path]) as tmp, record_warnings() as caught:
            part = str(tmp)
            mod.write(motion, tmp, **options)
    except InputError as exc:
        # A writer's check knows what is wrong (a name the format cannot hold), not the file.
        if str(p) in str(exc):
            raise
        raise InputError(f"{p}: {exc}") from exc
    finally:
        # A writer warns about the temporary file it was given; the user named the output.
        for w in caught:
            text = str(w.message)
            warnings.warn(text.replace(part, str(p)) if part else text, w.category, stacklevel=2)
    if p.suffix.lower() in SIDE_FILE_FORMATS:
        # A BVH numbers no frames: read again, its first frame is 0 whatever the motion's was.
        first = 0 if p.suffix.lower() == ".bvh" else None
        write_side_file(
            motion,
            p,
            time_base(motion, mod.DEFAULT_FIRST_FRAME).first_frame if first is None else first,
        )
    return p


__all__ = [
    "READABLE_EXTENSIONS",
    "WRITABLE_EXTENSIONS",
    "FormatError",
    "atomic_path",
    "read",
    "write",
]
