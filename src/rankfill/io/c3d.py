"""C3D marker files: read into a :class:`~rankfill.motion.Motion`, write back with everything else.

Decoding is rankfill's own (pure Python + numpy, :mod:`rankfill.io._c3d_format`), not ezc3d or
py-c3d. Both libraries misread or refuse some real files (measured on the project's shared
data, and encoded in ``tests/test_c3d.py``):

* ezc3d 1.7.2 drops the analog words of files without an ``ANALOG:RATE`` parameter (c3d.org
  sample28 ``dynamic.C3D``, BTK ``others/561xxa01_anonym.C3D``: float files with the 1.0 scale in
  the header only), so every frame after the first is read from the wrong offset; it refuses
  c3d.org sample13 (``ANALOG:OFFSET`` stored as floats).
* py-c3d 0.6.0 refuses CMU ``05_13.c3d`` (``ANALOG:RATE`` 600 Hz with no analog channel) and
  rounds DEC floats through float32.

Reading
    Positions come from ``POINT:USED`` points, labels from ``POINT:LABELS``, ``LABELS2``, ...
    (stripped), units from ``POINT:UNITS`` (``mm`` when absent), the frame rate from
    ``POINT:RATE`` (else the header). A sample is missing (NaN) when its fourth word is
    negative or NaN, or a coordinate is not finite, or all three coordinates are exactly 0
    (the old "all-zero" convention) - except in files rankfill wrote (``RANKFILL:ZERO_IS_DATA``
    is 1), where only the word says missing, so a measured (0, 0, 0) stays measured (model
    outputs, which rankfill writes back as stored, keep the zero rule there too). Model
    outputs that Vicon lists in ``POINT:ANGLES``,
    ``FORCES``, ``MOMENTS``, ``POWERS``, ``SCALARS`` and ``REACTIONS`` (degrees, newtons, ...)
    are not marker positions; they stay in the source and are written back untouched unless
    ``model_outputs=True`` asks for them as points too.

Filled samples (the C3D convention, c3d.org user guide, "3D data" notes)
    The fourth word of a point holds a 7-bit camera mask in its high byte and the residual in
    its low byte; negative means invalid. A valid point whose whole word is 0 (no camera, zero
    residual) is "interpolated, filtered or otherwise modified": not a measurement. rankfill
    writes filled samples with word 0 and coordinates, and missing samples with word -1 (and
    the source's own coordinates for samples that were already missing). On reading, samples
    with word 0 are returned as ``Motion.filled`` when the file carries residuals at all (some
    valid sample has a positive word); files whose every word is 0 say nothing about fills.
    When a motion with filled samples is written and its measured samples have no residual
    (from such a file, or a motion not read from C3D), the measured ones get word 1 (the
    smallest residual, no camera bits) so that the filled ones stand out to any reader.

Provenance
    Every file rankfill writes carries a ``RANKFILL`` parameter group: ``SOFTWARE``
    ("rankfill"), ``VERSION``, ``METHOD`` (the fill method of ``Motion.fill_report``, "none"
    without one), ``DATE`` (UTC, ISO 8601), ``FILLED`` (samples marked filled) and
    ``ZERO_IS_DATA`` (1: every missing sample has a negative word). A file rewritten by
    rankfill gets a fresh group; one that keeps an earlier rankfill fill's marks without filling
    again (a crop, a denoise, a conversion) keeps that fill's ``METHOD`` (``"unrecorded"`` when
    it comes from a TRC, CSV, BVH or AMC with rankfill's side file, which names none).

Frames and cropping
    ``Motion.first_frame`` is the header's first frame (0 in some files, e.g. Kinetics
    Toolkit's); the writer puts it back in the header, so a rewritten file keeps its numbering and
    every frame. :meth:`Motion.select_frames` crops the whole source: analog samples of the kept
    frames, model outputs, every parameter (force plates included), and the header's first
    frame.

Writing
    An Intel C3D in the source's storage: an integer file stays integer (16-bit words at its
    ``POINT:SCALE``, so its measured samples are the same words and filled ones are rounded to
    the scale; floating point, with a warning, when a coordinate does not fit 16 bits), a float
    one float (``POINT:SCALE`` negative); DEC and MIPS files are converted to Intel. Analog words
    are copied as stored (their ``ANALOG:SCALE``/``OFFSET`` kept), all
    parameter groups, header events and the other points (model outputs) are given back. A
    motion reduced to some of its markers (same frames, names each labelling one marker of the
    source) keeps all of that too, with only those markers. A motion not read from C3D is
    written as a plain points-only file; so is one whose frames or markers no longer match its
    source, with a warning. Written to TRC, CSV or NPZ, a motion read from C3D keeps its points
    only, and :func:`rankfill.io.write` warns about what is left behind
    (:meth:`C3DSource.only_in_c3d`).
"""

from __future__ import annotations

import copy
import struct
import warnings
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError, InputError, OutputError, RankfillError
from ..limits import beyond_volume
from ..motion import Motion
from ..units import conversion_factor
from ._c3d_format import (
    Group,
    Header,
    Param,
    RawC3D,
    Stored,
    encode,
    integer_words,
    make_param,
    parse,
    set_param,
)
from .csv import time_base

#: POINT parameters (Vicon convention) listing the labels of points that are model outputs.
MODEL_OUTPUT_PARAMS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")

#: Parameter group rankfill adds to every C3D it writes (see the module docstring).
PROVENANCE_GROUP = "RANKFILL"

#: Fourth-word values rankfill writes (see the module docstring).
WORD_FILLED = 0.0
WORD_MEASURED_UNKNOWN = 1.0
WORD_INVALID = -1.0

_UNITS = {
    "mm": "mm",
    "millimeter": "mm",
    "millimeters": "mm",
    "millimetre": "mm",
    "millimetres": "mm",
    "m": "m",
    "meter": "m",
    "meters": "m",
    "metre": "m",
    "metres": "m",
    "cm": "cm",
    "centimeter": "cm",
    "centimeters": "cm",
    "in": "in",
    "inch": "in",
    "inches": "in",
    "ft": "ft",
    "feet": "ft",
    "foot": "ft",
}


@dataclass
class C3DSource:
    """What :func:`write` needs to give back the rest of a C3D file (``Motion.source``).

    ``numbered``: the file states its frame numbers (a header counting from 0 is kept as 0 by
    the text writers, see :func:`rankfill.io.csv.time_base`).

    Attributes
    ----------
    raw
        The whole decoded file: header, parameters, every point (fourth words included) and the
        analog words.
    point_index
        For each point of the motion, its index among the file's points.
    units
        The file's ``POINT:UNITS`` as a rankfill unit name.
    residuals_known
        True when some valid sample of the file has a positive fourth word.
    """

    raw: RawC3D
    point_index: NDArray[np.int64]
    units: str
    residuals_known: bool
    numbered: ClassVar[bool] = True

    @property
    def n_frames(self) -> int:
        """Frames in the source file."""
        return int(self.raw.points.shape[0])

    @property
    def labels(self) -> list[str]:
        """Labels of all the file's points (model outputs included)."""
        return _labels(self.raw)

    @property
    def analog(self) -> Stored:
        """Analog channels as stored, ``(n_frames * ratio, channels)`` (no scale applied)."""
        a = self.raw.analog
        return a.reshape(a.shape[0] * a.shape[1], a.shape[2])

    def only_in_c3d(self) -> list[str]:
        """What of the file a points-only format (TRC, CSV, NPZ) cannot hold, in words
        ("16 analog channels", "9 events", "2 force plates", "80 other points (model
        outputs)"); empty when the motion is all the file holds."""
        out = []
        channels = int(self.raw.analog.shape[2]) if self.raw.analog.ndim == 3 else 0
        if channels:
            out.append(f"{channels} analog channel{'s' * (channels != 1)}")
        used = self.raw.param("EVENT", "USED")
        events = max(len(self.raw.header.event_times), int((used.unsigned() or 0) if used else 0))
        if events:
            out.append(f"{events} event{'s' * (events != 1)}")
        plates = self.raw.param("FORCE_PLATFORM", "USED")
        n_plates = int((plates.unsigned() or 0) if plates else 0)
        if n_plates:
            out.append(f"{n_plates} force plate{'s' * (n_plates != 1)}")
        others = int(self.raw.points.shape[1]) - len(self.point_index)
        if others > 0:
            out.append(f"{others} other point{'s' * (others != 1)} (model outputs)")
        return out

    def select_frames(self, start: int, stop: int) -> C3DSource:
        """The same file cropped to frames ``start:stop`` (``0 <= start <= stop``).

        Points (model outputs included) and the analog samples of the kept frames are kept, every
        parameter group (force plates included) is kept, and the header's first frame (with
        Vicon's ``TRIAL:ACTUAL_START_FIELD``/``ACTUAL_END_FIELD`` when present, set by the
        writer) moves with the crop, so that the cropped file still lines up with the
        original's frame numbers.
        """
        raw = copy.deepcopy(self.raw)
        raw.points = raw.points[start:stop].copy()
        raw.analog = raw.analog[start:stop].copy()
        first = raw.header.first_frame + start
        raw.header.first_frame = first
        raw.header.last_frame = first + raw.points.shape[0] - 1
        return C3DSource(raw, self.point_index.copy(), self.units, self.residuals_known)


# --------------------------------------------------------------------------- reading
def read(path: str | Path, *, model_outputs: bool = False, units: str | None = None) -> Motion:
    """Read a C3D file.

    Parameters
    ----------
    path
        The ``.c3d`` file.
    model_outputs
        Also return model outputs (angles, forces, moments, powers listed in the POINT group)
        as points. By default only marker trajectories are returned; the rest is kept in
        ``Motion.source`` and written back unchanged.
    units
        Convert positions to these units (the writer converts back to the file's units).

    Returns
    -------
    Motion
        NaN where a sample is missing, ``filled`` set from the file's residual words, and a
        :class:`C3DSource` as ``source``.

    Raises
    ------
    FormatError
        When the file is not a readable C3D file (empty, truncated, garbage, inconsistent
        header); names the file, and the frame where the data section ends early.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise FormatError(p, f"cannot read the file: {exc.strerror or exc}") from None
    try:
        # Garbage floats times a scale overflow to inf: that is a missing sample, not a warning.
        with np.errstate(all="ignore"):
            raw = parse(data, p)
            motion = _to_motion(raw, p, model_outputs)
    except RankfillError:
        raise
    except (ValueError, IndexError, OverflowError, TypeError, MemoryError, KeyError) as exc:
        # parse() checks sizes first; this is a last guard so no decoding error escapes raw.
        raise FormatError(p, f"not a valid C3D file ({type(exc).__name__}: {exc})") from None
    return motion if units is None or units == motion.units else motion.to_units(units)


def _labels(raw: RawC3D) -> list[str]:
    n = raw.points.shape[1]
    names = _stored_labels(raw)[:n]
    names += [""] * max(0, n - len(names))
    return [name if name else f"POINT{i + 1}" for i, name in enumerate(names)]


def _stored_labels(raw: RawC3D) -> list[str]:
    """Every label of ``POINT:LABELS``, ``LABELS2``, ..., spare ones past ``POINT:USED`` too."""
    point = raw.groups.get("POINT")
    return [] if point is None else _continued_strings(point, "LABELS")


def _continued_strings(point: Group, base: str) -> list[str]:
    """The strings of ``base``, ``base2``, ``base3``, ... (a list longer than 255 is continued
    in the next parameter)."""
    names: list[str] = []
    for key in [base] + [f"{base}{i}" for i in range(2, 100)]:
        prm = point.params.get(key)
        if prm is None:
            if key != base:
                break
            continue
        names.extend(prm.strings())
    return names


def _model_output_labels(raw: RawC3D) -> set[str]:
    point = raw.groups["POINT"]
    out: set[str] = set()
    for key in MODEL_OUTPUT_PARAMS:
        prm = point.params.get(key)
        if prm is not None and prm.type == -1:
            out.update(s for s in prm.strings() if s)
    return out


def _units(raw: RawC3D, path: Path) -> str:
    prm = raw.param("POINT", "UNITS")
    text = prm.strings()[0] if prm is not None and prm.strings() else ""
    key = text.strip().lower()
    if not key:
        return "mm"  # the C3D default
    if key in _UNITS:
        return _UNITS[key]
    # A unit cut to the parameter's width ('mete' in c3d.org's force-plate samples) is read
    # when every unit name it begins is the same unit.
    meant = {unit for name, unit in _UNITS.items() if len(key) >= 3 and name.startswith(key)}
    if len(meant) != 1:
        raise FormatError(path, f"POINT:UNITS is {text!r}, not a length unit rankfill knows")
    return meant.pop()


def invalid_mask(points: Stored, *, zeros_missing: bool = True) -> NDArray[np.bool_]:
    """``(frames, points)``: True where a stored sample is missing by any C3D convention.

    ``zeros_missing=False`` trusts the residual word alone (files rankfill wrote, which mark
    every missing sample with a negative word, so that a measured (0, 0, 0) stays measured).
    """
    xyz, word = points[..., :3], points[..., 3]
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(xyz).all(axis=-1) | ~(word >= 0)
        if zeros_missing:
            bad |= (xyz == 0).all(axis=-1)
        return np.asarray(bad)


def _zero_is_data(raw: RawC3D) -> bool:
    """True for files rankfill wrote: a negative word, not zero coordinates, marks missing."""
    prm = raw.param(PROVENANCE_GROUP, "ZERO_IS_DATA")
    return prm is not None and prm.number() == 1


def _to_motion(raw: RawC3D, path: Path, model_outputs: bool) -> Motion:
    n_frames, n_points = raw.points.shape[:2]
    if n_points == 0:
        raise FormatError(path, "the file has no 3D points (POINT:USED is 0)")
    if n_frames == 0:
        raise FormatError(path, "the file has no frames")
    labels = _labels(raw)
    units = _units(raw, path)
    skip = _model_output_labels(raw)
    if model_outputs:
        index = np.arange(n_points)
    else:
        index = np.array([i for i, name in enumerate(labels) if name not in skip], dtype=np.int64)
        if index.size == 0:
            index = np.arange(n_points)
    invalid = invalid_mask(raw.points, zeros_missing=not _zero_is_data(raw))
    outputs = [i for i, name in enumerate(labels[:n_points]) if name in skip]
    if outputs and _zero_is_data(raw):
        # Model outputs are written back as stored (a power of (0, 0, 0) with word 0 is
        # Vicon's), so their zeros keep the source's convention in rankfill's files too.
        invalid[:, outputs] = invalid_mask(raw.points[:, outputs])
    word = raw.points[..., 3]
    residuals_known = bool((word[~invalid] > 0).any())
    pos = raw.points[:, index, :3].astype(np.float64)
    pos[invalid[:, index]] = np.nan
    filled = (~invalid & (word == 0))[:, index] if residuals_known else None
    source = C3DSource(raw, index.astype(np.int64), units, residuals_known)
    names = [labels[i] for i in index]
    beyond = beyond_volume(pos, names, raw.header.first_frame, units)
    if beyond is not None:  # a corrupt sample, or a POINT:SCALE that is not the file's
        raise FormatError(path, beyond[0], frame=beyond[1])
    return Motion(
        pos,
        names,
        raw.header.frame_rate,
        units,
        filled=filled,
        source=source,
        source_path=path,
        first_frame=raw.header.first_frame,
    )


# --------------------------------------------------------------------------- writing
def write(motion: Motion, path: str | Path, **options: Any) -> None:
    """Write ``motion`` as a C3D file at ``path`` (see the module docstring for conventions).

    Parameters
    ----------
    motion
        The motion; when its ``source`` is a :class:`C3DSource` of the same shape, the whole
        source file is given back with the motion's points, fills and gaps in place.
    path
        Output path (``rankfill.io.write`` passes a temporary file beside the target).
    **options
        None are defined; any given raises :class:`~rankfill.errors.InputError`.
    """
    if options:
        raise InputError(f"{path}: the C3D writer takes no options (got {sorted(options)})")
    for name in motion.point_names:
        size = len(name.encode("utf-8"))
        if size > 255:
            # (no path: rankfill.io.write names the output, not its temporary file)
            raise InputError(
                f"point name {name[:40]!r}... is {size} bytes long: a C3D label holds at most 255"
            )
    unnamed = [i + 1 for i, name in enumerate(motion.point_names) if not name.strip()]
    if unnamed:
        warnings.warn(
            f"{path}: {len(unnamed)} point(s) without a name (number {unnamed[0]} first): C3D "
            f"readers, rankfill's too, call them POINT{unnamed[0]}, ...",
            stacklevel=2,
        )
    src = motion.source if isinstance(motion.source, C3DSource) else None
    if (
        src is not None
        and src.n_frames == motion.n_frames
        and (
            len(src.point_index) != motion.n_points
            or motion.point_names != [src.labels[int(i)] for i in src.point_index]
        )
    ):
        # Fewer markers, or the same reordered: each keeps its own residual and camera bits
        # (a name the source lacks, or holds twice, cannot be matched: then by position).
        src = _subset(src, motion.point_names, motion.to_units(src.units).positions) or src
    if src is not None and (
        src.n_frames != motion.n_frames or len(src.point_index) != motion.n_points
    ):
        warnings.warn(
            f"{path}: the motion no longer matches the C3D it was read from "
            f"({motion.n_frames} x {motion.n_points} vs {src.n_frames} x {len(src.point_index)}); "
            "writing a points-only C3D",
            stacklevel=2,
        )
        src = None
    if motion.first_frame < 0:
        warnings.warn(
            f"{path}: C3D frame numbers start at 0 or more; frames {motion.first_frame}.. are"
            f" written as {1 if src is None else 0}.. (the file's numbering is lost)",
            stacklevel=2,
        )
    raw = _from_source(motion, src) if src is not None else _plain(motion)
    _set_provenance(raw, motion)
    if not raw.is_float and integer_words(raw) is None:
        warnings.warn(
            f"{path}: a coordinate does not fit the source's integer storage at POINT:SCALE "
            f"{raw.header.scale:g}; writing floating point",
            stacklevel=2,
        )
        raw.is_float = True
    try:
        data = encode(raw)
    except (ValueError, struct.error) as exc:
        raise OutputError(f"{path}: cannot encode the motion as C3D ({exc})") from None
    Path(path).write_bytes(data)


def _subset(
    src: C3DSource, names: list[str], positions: NDArray[np.float64] | None = None
) -> C3DSource | None:
    """The source with only the markers ``names`` (in that order) and every model output, so
    that a motion reduced to some of its markers, or reordered, is still written with the
    file's analog data and parameters and each marker's own fourth words; None when a name is
    not one of the source's markers (or is used more often than the file has it)."""
    labels = src.labels
    # A label some files give two markers: its k-th use in ``names`` is its k-th in the file.
    where: dict[str, list[int]] = {}
    for i in src.point_index:
        where.setdefault(labels[int(i)], []).append(int(i))
    chosen: list[int] = []
    for k, n in enumerate(names):
        free = [i for i in where.get(n, []) if i not in chosen]
        if not free:
            return None
        if len(free) > 1:
            if positions is None:
                return None
            # Which of the file's markers of that label this point is: the one whose stored
            # coordinates its measured samples are.
            mine = positions[:, k]
            free.sort(key=lambda i: _mismatch(mine, src, i))
        chosen.append(free[0])
    rest = [i for i in range(src.raw.points.shape[1]) if i not in set(src.point_index.tolist())]
    keep = chosen + rest
    raw = copy.deepcopy(src.raw)
    raw.points = raw.points[:, keep].copy()
    point = raw.groups["POINT"]
    _set_labels(point, [labels[i] for i in keep])
    desc = point.params.get("DESCRIPTIONS")
    texts = _continued_strings(point, "DESCRIPTIONS")
    if desc is not None and desc.type == -1 and len(texts) == len(labels):
        _set_continued(point, "DESCRIPTIONS", [texts[i] for i in keep], desc.description)
    return C3DSource(raw, np.arange(len(names), dtype=np.int64), src.units, src.residuals_known)


def _mismatch(values: NDArray[np.float64], src: C3DSource, index: int) -> float:
    """Mean distance between a point's coordinates (in the source's units) and the stored ones
    of the file's marker ``index``, over the samples both hold (inf when none)."""
    stored = src.raw.points[:, index, :3]
    both = (
        np.isfinite(values).all(axis=1) & ~invalid_mask(src.raw.points[:, index : index + 1])[:, 0]
    )
    if not both.any():
        return float("inf")
    return float(np.mean(np.linalg.norm(values[both] - stored[both], axis=1)))


def _fourth_words(
    motion: Motion,
    old_word: Stored | None,
    old_invalid: NDArray[np.bool_] | None,
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The fourth word of every sample (written into ``out`` when given: a long take's
    ``(frames, points)`` arrays are large, so no temporaries of that size but masks)."""
    missing = motion.missing
    filled = motion.filled & ~missing
    word = np.empty(missing.shape) if out is None else out
    word[...] = WORD_MEASURED_UNKNOWN if filled.any() else WORD_FILLED
    if old_word is not None and old_invalid is not None:
        np.copyto(word, old_word, where=~old_invalid & (old_word > 0))
    np.copyto(word, WORD_FILLED, where=filled)
    np.copyto(word, WORD_INVALID, where=missing)
    return word


def _from_source(motion: Motion, src: C3DSource) -> RawC3D:
    # The parameters and header are copied; the point data, the file's largest array, is
    # built anew (a deep copy of it was overwritten) and the analog data is only read.
    raw = copy.copy(src.raw)
    raw.header = copy.deepcopy(src.raw.header)
    raw.groups = copy.deepcopy(src.raw.groups)
    stored_all = src.raw.points
    raw.points = stored_all.copy()
    idx = src.point_index
    every = idx.size == stored_all.shape[1] and bool(np.all(idx == np.arange(idx.size)))
    old = stored_all if every else stored_all[:, idx, :]
    old_invalid = invalid_mask(old)
    missing = motion.missing
    new = raw.points if every else np.empty_like(old)
    np.multiply(motion.positions, conversion_factor(motion.units, src.units), out=new[..., :3])
    # Samples missing in the source too keep their stored coordinates; the word says missing.
    keep = missing & old_invalid
    new[missing & ~old_invalid, :3] = 0.0
    new[keep, :3] = old[keep, :3]
    new[..., 3] = _fourth_words(motion, old[..., 3], old_invalid)
    if not every:
        raw.points[:, idx, :] = new
    # The other points (model outputs) are given back as stored, bit for bit: their words and
    # zeros are the capture software's (the reader keeps the zero convention for them).
    raw.header.first_frame = max(0, motion.first_frame)
    analog = raw.groups.get("ANALOG")
    if analog is not None and raw.analog.shape[2] and "RATE" not in analog.params:
        # Required by the spec; without it ezc3d skips the analog words and misreads frames.
        rate = raw.header.frame_rate * raw.analog.shape[1]
        analog.params["RATE"] = make_param("RATE", analog.id, rate, description="Analog rate")
    _set_labels(raw.groups["POINT"], _merged_labels(src, motion))
    return raw


def _merged_labels(src: C3DSource, motion: Motion) -> list[str]:
    # Labels past POINT:USED (some writers keep spares) are given back as well.
    labels = src.labels + _stored_labels(src.raw)[src.raw.points.shape[1] :]
    for k, i in enumerate(src.point_index):
        labels[int(i)] = motion.point_names[k]
    return labels


def _set_labels(point: Group, labels: list[str]) -> None:
    _set_continued(point, "LABELS", labels, "Point labels")


def _set_continued(point: Group, base: str, values: list[str], description: str) -> None:
    """Set ``base``, ``base2``, ... to ``values``, 255 to a parameter, removing stale ones."""
    keys = [base if j == 0 else f"{base}{j // 255 + 1}" for j in range(0, max(1, len(values)), 255)]
    for key in [k for k in point.params if k.startswith(base) and k not in keys]:
        if key == base or key[len(base) :].isdigit():
            del point.params[key]
    for n, key in enumerate(keys):
        set_param(point, key, values[255 * n : 255 * (n + 1)] or [""], description=description)


def _plain(motion: Motion) -> RawC3D:
    m = motion if motion.units in _UNITS.values() else motion.to_units("mm")
    pos = m.positions
    n_frames, n_points = pos.shape[:2]
    finite = pos[np.isfinite(pos)]
    peak = float(np.abs(finite).max()) if finite.size else 0.0
    # The spec asks for a real scale even in float files: it scales the residual byte.
    scale = -(peak / 32000.0) if peak > 0 else -1.0
    missing = m.missing
    points = np.empty((n_frames, n_points, 4))
    points[..., :3] = np.where(missing[..., None], 0.0, pos)
    points[..., 3] = _fourth_words(m, None, None)
    # A numbering the motion states (a TRC or CSV counting from 0) is kept; one that states
    # none (a BVH) counts from 1, as C3D files do; below 0 C3D cannot go.
    stated = time_base(m, 1).first_frame
    first = stated if stated >= 0 else 1
    point = Group(1, "POINT", "3-D point parameters")
    analog = Group(2, "ANALOG", "Analog data parameters")
    point.params["USED"] = make_param("USED", 1, n_points)
    point.params["SCALE"] = make_param("SCALE", 1, scale)
    point.params["RATE"] = make_param("RATE", 1, m.frame_rate)
    point.params["FRAMES"] = make_param("FRAMES", 1, n_frames)
    point.params["UNITS"] = make_param("UNITS", 1, m.units)
    _set_labels(point, list(m.point_names))
    analog.params["USED"] = make_param("USED", 2, 0)
    analog.params["RATE"] = make_param("RATE", 2, m.frame_rate)
    header = Header(
        param_block=2,
        n_points=n_points,
        analog_per_frame=0,
        first_frame=first,
        last_frame=first + n_frames - 1,
        max_gap=0,
        scale=scale,
        data_block=0,
        analog_ratio=0,
        frame_rate=m.frame_rate,
    )
    return RawC3D(
        header,
        {"POINT": point, "ANALOG": analog},
        84,
        True,
        points,
        np.zeros((n_frames, 0, 0)),
    )


def _set_provenance(raw: RawC3D, motion: Motion) -> None:
    """Add (or replace) the :data:`PROVENANCE_GROUP` group: who wrote the file, how, and when."""
    from .. import __version__

    old = raw.groups.pop(PROVENANCE_GROUP, None)
    used = {g.id for g in raw.groups.values()}
    gid = old.id if old is not None and old.id not in used else min(set(range(1, 128)) - used)
    report = getattr(motion, "fill_report", None)
    method = str(getattr(report, "method", "") or "")
    group = Group(gid, PROVENANCE_GROUP, "Written by rankfill (motion-capture gap filling)")
    n_filled = int((motion.filled & ~motion.missing).sum())
    if not method and n_filled:
        # A rewrite (a crop, a denoise, a conversion) keeps an earlier fill's marks: "none" would
        # say they are the capture software's, and the viewer would show rankfill's fills as
        # the input's own interpolation.
        method = _earlier_method(motion)
    values: list[tuple[str, object, str]] = [
        ("SOFTWARE", "rankfill", "Software that wrote this file"),
        ("VERSION", __version__, "rankfill version"),
        (
            "METHOD",
            method or "none",
            "Fill method (none: not filled by rankfill; unrecorded: its method is not known)",
        ),
        ("DATE", datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "Date written (UTC)"),
        # A float: a 16-bit integer parameter cannot count past 32767.
        ("FILLED", float(n_filled), "Samples marked filled (residual word 0)"),
        ("ZERO_IS_DATA", 1, "1: only a negative residual word marks a missing sample"),
    ]
    for name, value, desc in values:
        group.params[name] = make_param(name, gid, value, description=desc)
    raw.groups[PROVENANCE_GROUP] = group


def _earlier_method(motion: Motion) -> str:
    """The method of the rankfill fill whose marks ``motion`` carries from the file it was read
    from: the METHOD of a rankfill C3D, ``"unrecorded"`` for a text file with rankfill's side
    file of filled samples (it names no method), else ``""`` (the marks are the file's own)."""
    from .filled_flags import is_ours, side_path

    src = motion.source
    if isinstance(src, C3DSource):
        prm = src.raw.param(PROVENANCE_GROUP, "METHOD")
        text = prm.strings() if prm is not None else []
        return text[0] if text and text[0] not in ("", "none") else ""
    path = motion.source_path
    if path is not None and is_ours(side_path(path)):
        return "unrecorded"
    return ""


def source_summary(motion: Motion) -> dict[str, Any]:
    """A short description of a C3D source (for ``rankfill info``): format, counts, groups."""
    src = motion.source
    if not isinstance(src, C3DSource):
        return {}
    raw = src.raw
    proc = {84: "Intel", 85: "DEC", 86: "MIPS"}.get(raw.processor, str(raw.processor))
    return {
        "processor": proc,
        "storage": "float" if raw.is_float else "integer",
        "points_in_file": int(raw.points.shape[1]),
        "analog_channels": int(raw.analog.shape[2]),
        "analog_ratio": int(raw.analog.shape[1]),
        "groups": list(raw.groups),
        "residuals_known": src.residuals_known,
    }


__all__ = [
    "MODEL_OUTPUT_PARAMS",
    "PROVENANCE_GROUP",
    "C3DSource",
    "Param",
    "invalid_mask",
    "read",
    "source_summary",
    "write",
]
