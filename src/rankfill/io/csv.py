"""Wide CSV marker files: one row per frame, one ``NAME_X,NAME_Y,NAME_Z`` column triple per point.

Layout written by :func:`write` (and read back by :func:`read`)::

    # rankfill units=mm frame_rate=120.0
    frame,time,LASI_X,LASI_Y,LASI_Z,RASI_X,RASI_Y,RASI_Z
    0,0.0,512.25,-80.5,931.0,,,
    1,0.008333333333333333,512.5,-80.25,931.5,498.0,101.75,930.5

Conventions
-----------
* The optional first line ``# rankfill key=value ...`` carries what the table cannot: ``units``
  and the exact ``frame_rate`` (so a round trip keeps both). Other leading ``#`` lines are
  comments and are skipped; unknown ``key=value`` pairs are ignored so newer files still read.
* ``frame`` and ``time`` lead the columns; each is optional on reading (``frame`` numbers must
  then be consecutive integers, ``time`` must be finite and evenly spaced). Frames are written
  0-based, so ``time = frame / frame_rate`` unless the motion came from a file whose first frame
  and start time differ (see :class:`TimeBase`).
* Point columns come in X, Y, Z order and the point name is what precedes the **last**
  ``_X``/``_Y``/``_Z`` (so ``L_HEEL_X`` is point ``L_HEEL``). Axis letters may be lower case.
* A missing sample is an empty cell (``nan`` is read as missing too); ``inf`` is an error.
* The frame rate is, in order of precedence: the ``frame_rate=`` option, the comment line, or
  the spacing of the ``time`` column (rounded to the simplest value the printed precision allows).
  When two of them are present they must agree. Units: the ``units=`` option, the comment line,
  else millimetres.
* Values are written with the shortest text that reads back to the same float64.

The text helpers here (:func:`read_text`, :func:`parse_number`) are shared with the TRC module.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError, InputError
from ..limits import check_motion
from ..motion import Motion
from ..units import metres_per_unit
from ._text import check_frame_numbers, parse_number, parse_numbers, read_text


@dataclass(frozen=True)
class TimeBase:
    """Where a text file's frame numbers and times start, so writers can give them back.

    Set as :attr:`Motion.source` by the CSV, TRC and NPZ readers. Writers of those formats use it
    only when ``motion.source`` is a ``TimeBase``; anything else gets the format's default.

    Parameters
    ----------
    first_frame
        Frame number of the first row.
    start_time
        Time of the first row, in seconds.
    """

    first_frame: int = 0
    start_time: float = 0.0

    def select_frames(self, start: int, stop: int) -> TimeBase:
        """Kept as it is when a motion is cropped: :func:`time_base` shifts it by the motion's
        ``first_frame``, which :meth:`Motion.select_frames` moves."""
        return self


#: Number of a motion's first row when it states none (a BVH): the writers of numbered rows
#: and the filled-flags side file beside them use one numbering.
DEFAULT_FIRST_FRAME = 0


def time_base(motion: Motion, default_first_frame: int) -> TimeBase:
    """Frame number and time of the motion's frame 0, for a writer of numbered rows.

    ``motion.first_frame`` gives the number (the format's default when it is 0 and the motion's
    source states no numbering, e.g. a BVH; a C3D whose header counts from 0 keeps 0); a time
    base from the source file gives the time, shifted by as many frames as the motion was
    cropped by.
    """
    src = motion.source
    if isinstance(src, TimeBase) and math.isfinite(src.start_time):
        shift = motion.first_frame - src.first_frame
        return replace(
            src,
            first_frame=motion.first_frame,
            start_time=src.start_time + shift / motion.frame_rate,
        )
    if motion.first_frame or getattr(src, "numbered", False):
        return TimeBase(motion.first_frame, 0.0)
    return TimeBase(default_first_frame, 0.0)


def warn_overridden_units(path: Path, stated: str | None, given: str, where: str) -> None:
    """Warn when ``units=`` relabels numbers whose unit the file states otherwise: the values
    are read as ``given`` (not converted), which is right only for a file that states its unit
    wrongly."""
    import warnings

    if stated is not None and metres_per_unit(stated) != metres_per_unit(given):
        warnings.warn(
            f"{path}: {where} says {stated}; the numbers are read as {given}, as units= asks,"
            " without converting them (to convert, read without units= and use"
            " Motion.to_units)",
            stacklevel=3,
        )


def check_units(
    units: str, path: Path | None, line: int | None, *, where: str, allow_asf: bool = False
) -> str:
    """Validate a length unit read from a file; return it in lower case."""
    key = units.strip().lower()
    try:
        metres_per_unit(key)
    except InputError:
        raise FormatError(
            path, f"unknown length unit {units!r} in {where} (use mm, cm, m or in)", line=line
        ) from None
    if key == "asf" and not allow_asf:
        raise FormatError(path, f"ASF units are not valid in {where}", line=line)
    return key


def format_value(value: float, precision: int | None) -> str:
    """Text of one coordinate: empty for NaN, shortest round-trip text unless ``precision``."""
    if value != value:  # NaN
        return ""
    if precision is None:
        return repr(value)
    return f"{value:.{precision}f}"


def infer_frame_rate(
    times: NDArray[np.float64],
    time_text: Sequence[str],
    lines: Sequence[int],
    path: Path,
) -> tuple[float, float, float]:
    """Frame rate from an evenly spaced time column.

    Returns ``(rate, rate_low, rate_high)``: the estimate and the range the printed precision of
    the times allows. The estimate is snapped to the number with the fewest significant digits
    inside that range (hundreds, tens, units, then decimals), so ``0, 0.0083, 0.0167, ...``
    gives 120 Hz, not 120.48.

    Raises
    ------
    FormatError
        Naming the first line whose spacing differs, or for non-increasing times.
    """
    n = len(times)
    quanta = _rounding_errors(times, time_text)
    steps = np.diff(times)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise FormatError(
            path,
            f"time {time_text[i]} does not increase (previous {time_text[i - 1]})",
            line=lines[i],
        )
    noise = 1e-9 * max(1.0, float(np.abs(times).max()))
    step_err = quanta[:-1] + quanta[1:]
    # The median step is robust to the odd dropped frame, so the error points at that frame.
    typical = float(np.median(steps))
    allowed = step_err + step_err.max() + noise + 1e-6 * typical
    off = np.flatnonzero(np.abs(steps - typical) > allowed)
    if off.size:
        i = int(off[0]) + 1
        raise FormatError(
            path,
            f"time column is not evenly spaced: step {steps[i - 1]:.6g} s here, "
            f"{typical:.6g} s typically (a dropped frame?); pass frame_rate= to override",
            line=lines[i],
        )
    span = float(times[-1] - times[0])
    rate = (n - 1) / span
    if not math.isfinite(rate):
        raise FormatError(path, f"time steps of {typical:.3g} s are too small", line=lines[1])
    err = float(quanta[0] + quanta[-1]) + 1e-3 * noise
    low = (n - 1) / (span + err)
    high = math.inf if span <= err else (n - 1) / (span - err)
    # A rate that is already a short number up to float noise is kept: the times were printed
    # exactly (short texts such as "0.04" then overstate the rounding range).
    float_noise = 1e-12 + 8 * np.finfo(np.float64).eps * float(np.abs(times).max()) / span
    for decimals in range(-2, 5):
        snapped = round(rate, decimals)
        if snapped > 0 and abs(snapped - rate) <= float_noise * rate:
            return snapped, low, high
    for decimals in range(-2, 7):
        snapped = round(rate, decimals)
        if low <= snapped <= high and snapped > 0:
            return snapped, low, high
    return rate, low, high


def _rounding_errors(times: NDArray[np.float64], texts: Sequence[str]) -> NDArray[np.float64]:
    """Bound on how far each printed time can be from the value it was printed from.

    Half a unit in the last printed digit bounds it for fixed decimals (``%.4f``), but short
    texts overstate it when the writer printed the shortest exact text (``0.0`` from ``repr``)
    or dropped trailing zeros (``%g``). So each bound is also capped by the file's best
    precision: the finest absolute quantum and ten times the finest relative one.
    """
    digits = np.array([_print_quantum(t) for t in texts])
    nonzero = np.abs(times) > 0
    finest = float(digits.min())
    finest_rel = float((digits[nonzero] / np.abs(times[nonzero])).min()) if nonzero.any() else 0
    cap = np.maximum(10.0 * finest_rel * np.abs(times), finest)
    return np.asarray(np.minimum(digits, cap), dtype=np.float64)


def _print_quantum(text: str) -> float:
    mantissa, _, exponent = text.lower().partition("e")
    _, _, frac = mantissa.partition(".")
    exp = int(exponent) if exponent.lstrip("+-").isdigit() else 0
    return 0.5 * 10.0 ** (exp - len(frac))


# ------------------------------------------------------------------ CSV reading

_META_KEYS = ("units", "frame_rate")
_AXES = ("X", "Y", "Z")


def read(
    path: str | Path,
    *,
    frame_rate: float | None = None,
    units: str | None = None,
    delimiter: str = ",",
) -> Motion:
    """Read a wide CSV marker file (layout in the module docstring).

    Parameters
    ----------
    path
        The ``.csv`` file.
    frame_rate
        Frames per second; overrides the comment line and the time column.
    units
        Length unit of the values; overrides the comment line (default ``"mm"``).
    delimiter
        Field separator (``";"`` for some European spreadsheet exports).

    Returns
    -------
    Motion
        With ``source`` a :class:`TimeBase` (first frame number and start time).

    Raises
    ------
    FormatError
        For an empty file, a bad header, non-numeric or infinite values, wrong cell counts, an
        uneven time column or a frame rate that cannot be determined. Names file and line.
    """
    p = Path(path)
    rate_option = None if frame_rate is None else _positive_rate(frame_rate)
    if units is not None:
        metres_per_unit(units)
    _check_delimiter(delimiter)
    text = read_text(p)
    lines = text.split("\n")

    meta: dict[str, tuple[str, int]] = {}
    first = 0
    while first < len(lines) and (
        lines[first].lstrip().startswith("#") or not lines[first].strip()
    ):
        _parse_comment(lines[first], first + 1, meta)
        first += 1
    if first == len(lines):
        raise FormatError(p, "no header line (expected frame,time,NAME_X,NAME_Y,NAME_Z,...)")

    body = "\n".join(lines[first:])
    reader = csv.reader(io.StringIO(body, newline=""), delimiter=delimiter, strict=True)
    try:
        header = next(reader)
        header_line = first + 1
        has_frame, has_time, names = _parse_header(header, p, header_line)
        n_cols = int(has_frame) + int(has_time) + 3 * len(names)
        col_what = [f"{n}_{a}" for n in names for a in _AXES]
        # Every row has a cell per column, so the motion is bounded by the file; the lines left
        # bound the rows before any is parsed.
        check_motion(p, max(0, len(lines) - first - 1), len(names))
        rows: list[NDArray[np.float64]] = []
        frame_text: list[str] = []
        time_text: list[str] = []
        row_lines: list[int] = []
        for row in reader:
            line_no = first + reader.line_num
            if not row or (len(row) == 1 and not row[0].strip()):
                continue
            cells = [c.strip() for c in row]
            if len(cells) > n_cols and not any(cells[n_cols:]):
                cells = cells[:n_cols]
            if len(cells) != n_cols:
                raise FormatError(
                    p, f"{len(cells)} cells in this row, the header has {n_cols}", line=line_no
                )
            c = 0
            if has_frame:
                frame_text.append(cells[0])
                c = 1
            if has_time:
                time_text.append(cells[c])
                c += 1
            # An array per row: a list of Python floats would take four times the memory.
            rows.append(np.array(parse_numbers(cells[c:], p, line_no, col_what), dtype=np.float64))
            row_lines.append(line_no)
    except csv.Error as exc:
        raise FormatError(p, f"malformed CSV ({exc})", line=first + reader.line_num) from None
    except StopIteration:
        raise FormatError(p, "no header line") from None

    first_frame = 0
    if has_frame and frame_text:
        first_frame = check_frame_numbers(frame_text, row_lines, p)
    start_time = 0.0
    time_lines = row_lines if has_time else []
    times = np.array(
        [
            parse_number(t, p, ln, "time", missing_ok=False)
            for t, ln in zip(time_text, time_lines, strict=True)
        ],
        dtype=np.float64,
    )
    if times.size:
        start_time = float(times[0])

    rate = _resolve_rate(rate_option, meta, times, time_text, row_lines, p)
    stated = None
    if "units" in meta:
        value, line_no = meta["units"]
        stated = check_units(value, p, line_no, where="the rankfill comment line", allow_asf=True)
    unit = units.strip().lower() if units is not None else stated or "mm"
    warn_overridden_units(p, stated, unit, "its comment line")

    flat = np.stack(rows) if rows else np.empty((0, 3 * len(names)))
    del rows
    positions = flat.reshape(len(flat), len(names), 3)
    return Motion(
        positions,
        names,
        rate,
        unit,
        source=TimeBase(first_frame, start_time),
        source_path=p,
        first_frame=first_frame,
    )


def _parse_comment(line: str, line_no: int, meta: dict[str, tuple[str, int]]) -> None:
    words = line.strip().lstrip("#").split()
    if not words or words[0].lower() != "rankfill":
        return
    for word in words[1:]:
        key, sep, value = word.partition("=")
        key = key.lower()
        if sep and key in _META_KEYS:
            meta[key] = (value, line_no)


def _parse_header(header: list[str], path: Path, line: int) -> tuple[bool, bool, list[str]]:
    cols = [c.strip() for c in header]
    while cols and not cols[-1]:
        cols.pop()
    if not cols:
        raise FormatError(path, "empty header line", line=line)
    i = 0
    has_frame = cols[0].lower() in ("frame", "frame#")
    if has_frame:
        i = 1
    has_time = i < len(cols) and cols[i].lower() == "time"
    if has_time:
        i += 1
    rest = cols[i:]
    if not (has_frame or has_time or rest):
        raise FormatError(path, "no columns", line=line)
    names: list[str] = []
    seen: set[str] = set()
    for k in range(0, len(rest), 3):
        triple = rest[k : k + 3]
        col = i + k + 1
        bases: list[str] = []
        for axis, cell in zip(_AXES, triple, strict=False):
            base, sep, suffix = cell.rpartition("_")
            if not sep or suffix.upper() != axis or not base:
                raise FormatError(
                    path,
                    f"column {col + len(bases)} is {cell!r}; expected NAME_{axis} "
                    "(header: frame,time,NAME_X,NAME_Y,NAME_Z,...)",
                    line=line,
                )
            bases.append(base)
        if len(triple) < 3:
            raise FormatError(
                path,
                f"point {bases[0]!r} lacks its {'/'.join(_AXES[len(triple) :])} column",
                line=line,
            )
        if len(set(bases)) != 1:
            raise FormatError(
                path, f"columns {col}-{col + 2} mix points {sorted(set(bases))}", line=line
            )
        if bases[0] in seen:
            raise FormatError(path, f"point {bases[0]!r} appears twice", line=line)
        seen.add(bases[0])
        names.append(bases[0])
    return has_frame, has_time, names


def _resolve_rate(
    option: float | None,
    meta: dict[str, tuple[str, int]],
    times: NDArray[np.float64],
    time_text: list[str],
    lines: list[int],
    path: Path,
) -> float:
    if option is not None:
        return float(option)
    declared: float | None = None
    if "frame_rate" in meta:
        value, line_no = meta["frame_rate"]
        declared = parse_number(value, path, line_no, "frame_rate", missing_ok=False)
        if declared <= 0:
            raise FormatError(path, f"frame_rate={value} is not positive", line=line_no)
    if times.size >= 2:
        rate, low, high = infer_frame_rate(times, time_text, lines, path)
        if declared is None:
            return rate
        if not low * (1 - 1e-9) <= declared <= high * (1 + 1e-9):
            raise FormatError(
                path,
                f"frame_rate={declared:g} in the comment line, but the time column is spaced "
                f"for {rate:g} Hz",
                line=meta["frame_rate"][1],
            )
    if declared is not None:
        return declared
    raise FormatError(
        path,
        f"cannot tell the frame rate from {times.size} time value(s); add a time column, a "
        "'# rankfill frame_rate=...' line, or pass frame_rate=",
    )


# ------------------------------------------------------------------ CSV writing


def write(
    motion: Motion,
    path: str | Path,
    *,
    comment: bool = True,
    precision: int | None = None,
    delimiter: str = ",",
) -> None:
    """Write ``motion`` as a wide CSV (layout in the module docstring).

    Parameters
    ----------
    motion
        The motion; missing samples (NaN) become empty cells. ``filled`` is not stored.
    path
        Output file, written as given (the caller handles atomic renaming).
    comment
        Write the leading ``# rankfill units=... frame_rate=...`` line (recommended: without
        it the units are lost and the rate is re-estimated from the time column).
    precision
        Decimals for coordinates; ``None`` (default) writes the shortest exact text.
    delimiter
        Field separator.

    Raises
    ------
    InputError
        When a point name is empty, repeated, or ``precision`` is negative.
    """
    check_precision(precision)
    _check_delimiter(delimiter)
    names = [n.strip() for n in motion.point_names]
    _check_names(names)
    base = time_base(motion, DEFAULT_FIRST_FRAME)
    out = io.StringIO(newline="")
    if comment:
        unit = motion.units.strip().lower()
        out.write(f"# rankfill units={unit} frame_rate={float(motion.frame_rate)!r}\n")
    writer = csv.writer(out, delimiter=delimiter, lineterminator="\n")
    writer.writerow(["frame", "time", *[f"{n}_{a}" for n in names for a in _AXES]])
    flat = motion.positions.reshape(motion.n_frames, 3 * motion.n_points).tolist()
    for i, values in enumerate(flat):
        t = base.start_time + i / motion.frame_rate
        writer.writerow(
            [
                str(base.first_frame + i),
                repr(float(t)),
                *[format_value(v, precision) for v in values],
            ]
        )
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(out.getvalue())


def _positive_rate(value: object) -> float:
    try:
        rate = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"frame_rate must be a positive number of Hz, got {value!r}")
    return rate


def _check_delimiter(delimiter: str) -> None:
    if not isinstance(delimiter, str) or len(delimiter) != 1 or delimiter in '\n\r"#':
        raise InputError("delimiter must be one character other than newline, quote or #")


def check_precision(precision: int | None) -> None:
    """Raise :class:`InputError` unless ``precision`` is None or a non-negative int."""
    if precision is not None and (
        isinstance(precision, bool) or not isinstance(precision, int) or precision < 0
    ):
        raise InputError(f"precision must be a non-negative integer, got {precision!r}")


def utf8_encodable(name: str) -> bool:
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _check_names(names: list[str]) -> None:
    seen: set[str] = set()
    for name in names:
        if not name:
            raise InputError("a point has an empty name; CSV columns need a name")
        if any(c in name for c in "\n\r\x00") or not utf8_encodable(name):
            raise InputError(f"point name {name!r} contains a line break, NUL or bad character")
        if name in seen:
            raise InputError(f"point name {name!r} appears twice; CSV columns must be unique")
        seen.add(name)


__all__ = ["TimeBase", "read", "write"]
