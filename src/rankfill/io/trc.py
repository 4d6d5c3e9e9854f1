"""TRC marker files (OpenSim / Motion Analysis "Track Row Column").

Layout (tabs shown as ``→``)::

    PathFileType→4→(X/Y/Z)→walk.trc
    DataRate→CameraRate→NumFrames→NumMarkers→Units→OrigDataRate→OrigDataStartFrame→OrigNumFrames
    60.0→60.0→900→41→mm→60.0→1→900
    Frame#→Time→R.ASIS→→→L.ASIS→→→
    →→X1→Y1→Z1→X2→Y2→Z2→
    (blank)
    1→0.0→608.66→1072.71→157.44→→→→
    2→0.016666666666666666→608.61→1072.71→157.56→610.72→1060.48→-103.82→

Reading accepts what real files do: spaces around or instead of tabs in the header, header lines
with or without trailing tabs, marker names followed by one or three tabs, a blank line (or none)
before the data, CRLF or CR line ends, rows with a trailing tab, frame numbers starting anywhere,
a ``NumFrames`` that disagrees with the rows (read as they are, with a warning, as OpenSim does;
but fewer rows than stated, the last one short, is a cut file and an error).
A missing sample is an empty field (OpenSim's convention); ``NaN`` is read as missing too, and a
row that stops early leaves the markers after it missing. Errors (:class:`FormatError`, naming the
line): a first line not starting with ``PathFileType``, header keys and values of different
counts, a marker count that disagrees with ``NumMarkers``, repeated marker names, frame numbers
that are not consecutive (repeated, missing or shuffled rows), non-numeric or infinite values,
more values than markers, a row that ends inside a marker's triple, a marker with some but not
all of its three coordinates.

Writing follows OpenSim's ``TRCFileAdapter`` layout above: every field, the last one included,
is followed by a tab, so a missing last marker still counts as three (empty) fields for
OpenSim's row-length check. Units are kept when they are mm, cm or m; other units are converted
to millimetres. Frames are numbered from 1 and the time starts at 0 unless the motion was read
from a TRC (or another file recording its :class:`~rankfill.io.csv.TimeBase`), whose numbering,
start time and header extras (``CameraRate``, ``Orig*``) are given back.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError, InputError
from ..limits import check_motion
from ..motion import Motion
from ..units import conversion_factor
from ._text import (
    check_frame_numbers,
    check_frame_rate,
    check_times,
    check_triples,
    parse_number,
    parse_numbers,
    read_text,
    steady_rate,
)
from .csv import (
    TimeBase,
    check_precision,
    check_units,
    format_value,
    time_base,
    utf8_encodable,
    warn_overridden_units,
)

#: Header keys of line 2, in OpenSim's order.
#: A motion that states no frame numbers (a BVH) is numbered from 1, TRC's custom.
DEFAULT_FIRST_FRAME = 1

KEYS = (
    "DataRate",
    "CameraRate",
    "NumFrames",
    "NumMarkers",
    "Units",
    "OrigDataRate",
    "OrigDataStartFrame",
    "OrigNumFrames",
)
#: Units written as they are; a motion in any other unit is converted to millimetres.
TRC_UNITS = ("mm", "cm", "m")
_AXES = ("X", "Y", "Z")
# rankfill.io.write hands writers a temporary ".<name>.<random>.part" path beside the target.
_ATOMIC_TMP = re.compile(r"\.(?P<name>.+)\.[A-Za-z0-9_]+\.part")


@dataclass(frozen=True)
class TrcSource(TimeBase):
    """What a TRC file holds beyond the positions, for writing it back.

    Parameters
    ----------
    first_frame, start_time
        Frame number and time of the first data row.
    n_frames
        Rows in the file; the header extras below are reused only while the motion keeps them.
    camera_rate, orig_data_rate, orig_data_start_frame, orig_num_frames
        The header values as written in the file (text), or ``""`` when absent.
    file_name
        The name on line 1 after ``(X/Y/Z)``.
    """

    n_frames: int = 0
    camera_rate: str = ""
    orig_data_rate: str = ""
    orig_data_start_frame: str = ""
    orig_num_frames: str = ""
    file_name: str = ""


def _fields(line: str) -> list[str]:
    """Split a line on tabs (keeping empty fields) or, in a tab-less line, on whitespace."""
    if "\t" in line:
        return [f.strip() for f in line.split("\t")]
    return line.split()


def _count(value: str, key: str, path: Path) -> int:
    number = parse_number(value, path, 3, key, missing_ok=False)
    if number < 0 or number != int(number):
        raise FormatError(path, f"{key}={value!r} is not a whole number", line=3)
    return int(number)


def read(path: str | Path, *, units: str | None = None, zeros_missing: bool = False) -> Motion:
    """Read a TRC marker file.

    Parameters
    ----------
    path
        The ``.trc`` file.
    units
        Override the header's ``Units`` (for files that state them wrongly).
    zeros_missing
        Read a sample written as exactly ``0 0 0`` as missing, for exporters that write a lost
        marker that way. Default ``False``: a position at the origin, as OpenSim reads it.

    Returns
    -------
    Motion
        Positions in the header's units, frame rate from ``DataRate``; ``source`` is a
        :class:`TrcSource`.

    Raises
    ------
    FormatError
        When the file does not follow the layout; names the file and line.
    """
    p = Path(path)
    if units is not None:
        conversion_factor(units, "m")
    lines = read_text(p).split("\n")
    for index in range(5):
        if index >= len(lines) or (index < 3 and not lines[index].strip()):
            raise FormatError(
                p, "truncated header: a TRC file starts with 5 header lines", line=index + 1
            )

    first = lines[0].split()
    if first[0].lower() != "pathfiletype":
        raise FormatError(
            p, f"not a TRC file: line 1 starts with {first[0][:40]!r}, not 'PathFileType'", line=1
        )
    file_name = " ".join(first[3:]) if len(first) > 3 else ""

    keys = lines[1].split()
    values = lines[2].split()
    if len(keys) != len(values):
        raise FormatError(
            p, f"{len(values)} header values for {len(keys)} header keys on line 2", line=3
        )
    header: dict[str, str] = {}
    for key, value in zip(keys, values, strict=True):
        canonical = next((k for k in KEYS if k.lower() == key.lower()), key)
        if canonical in header:
            raise FormatError(p, f"header key {key!r} appears twice", line=2)
        header[canonical] = value
    for key in ("DataRate", "NumFrames", "NumMarkers"):
        if key not in header:
            raise FormatError(p, f"header key {key} is missing", line=2)
    rate = parse_number(header["DataRate"], p, 3, "DataRate", missing_ok=False)
    check_frame_rate(rate, p, "DataRate", line=3)
    n_frames = _count(header["NumFrames"], "NumFrames", p)
    n_markers = _count(header["NumMarkers"], "NumMarkers", p)
    stated = (
        check_units(header["Units"], p, 3, where="the TRC header") if "Units" in header else None
    )
    unit = units.strip().lower() if units is not None else stated or "mm"
    warn_overridden_units(p, stated, unit, "its header")

    labels = [f for f in _fields(lines[3]) if f]
    if (
        len(labels) < 2
        or labels[0].lower() not in ("frame#", "frame")
        or (labels[1].lower() != "time")
    ):
        raise FormatError(p, "line 4 should start with 'Frame#' and 'Time'", line=4)
    names = labels[2:]
    if len(names) != n_markers:
        raise FormatError(
            p, f"{len(names)} marker names, but the header says NumMarkers={n_markers}", line=4
        )
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise FormatError(p, f"marker name {name!r} appears twice", line=4)
        seen.add(name)

    axes = [f for f in _fields(lines[4]) if f]
    if len(axes) != 3 * n_markers:
        raise FormatError(
            p,
            f"{len(axes)} coordinate labels on line 5, expected {3 * n_markers} (X1 Y1 Z1 ...)",
            line=5,
        )
    for k, label in enumerate(axes):
        if label[:1].upper() != _AXES[k % 3]:
            raise FormatError(
                p, f"coordinate label {label!r} where {_AXES[k % 3]}{k // 3 + 1} belongs", line=5
            )

    n_values = 3 * n_markers
    what = [f"{name} {axis}" for name in names for axis in _AXES]
    data_lines = [i for i in range(5, len(lines)) if lines[i].strip()]
    # The header's NumFrames is compared with the rows below; memory is sized by the rows
    # the file really has, and short rows are padded in the array, not in Python lists.
    check_motion(p, len(data_lines), n_markers)
    values_out = np.full((len(data_lines), n_values), np.nan)
    frame_text: list[str] = []
    times: list[float] = []
    last_short = False
    for row, index in enumerate(data_lines):
        line = lines[index]
        line_no = index + 1
        fields = _fields(line)
        if len(fields) < 2 or not fields[0] or not fields[1]:
            raise FormatError(p, "a data row starts with its frame number and time", line=line_no)
        vals = fields[2:]
        last_short = len(vals) < n_values
        if len(vals) > n_values:
            extra = [v for v in vals[n_values:] if v]
            if extra:
                raise FormatError(
                    p,
                    f"{len(vals) - vals.count('')} values in this row, more than "
                    f"{n_markers} markers x 3 allow",
                    line=line_no,
                )
            vals = vals[:n_values]
        # A sample is missing as a whole: a row that stops inside a triple, or some but not all
        # of x, y, z empty, is a damaged row (a cut line with OpenSim's trailing tab looks like
        # that), not a gap.
        check_triples(vals, names, p, line_no)
        vals = vals[: len(vals) - len(vals) % 3]
        frame_text.append(fields[0])
        times.append(parse_number(fields[1], p, line_no, "time", missing_ok=False))
        if vals:
            values_out[row, : len(vals)] = parse_numbers(vals, p, line_no, what[: len(vals)])
    rows = values_out
    # Rows are taken in file order; their frame numbers must say that order is the take's.
    first_frame = (
        check_frame_numbers(frame_text, [i + 1 for i in data_lines], p) if frame_text else None
    )

    if len(rows) < n_frames and data_lines and last_short:
        # Fewer rows than stated and the last one short: the file was cut inside that row (at
        # a marker's boundary, which the triple check above cannot see).
        raise FormatError(
            p,
            f"the header says NumFrames={n_frames} but the file has {len(rows)} data rows, the "
            "last one short (truncated file?)",
            line=data_lines[-1] + 1,
        )
    if len(rows) != n_frames:
        # OpenSim's TRCFileAdapter reads the rows there are and never looks at NumFrames, and
        # real files keep a stale one: MATLAB crops of a 900-frame trial (opensim-core
        # Bindings/Java/Matlab/examples/testData/Subject01/MarkerData/walk_free_01.trc, 73 rows),
        # an IK test trial (Applications/IK/tests/resources/abdbonepin.trc, 1991 of 3514).
        warnings.warn(
            f"{p}:3: the header says NumFrames={n_frames} but the file has {len(rows)} data "
            f"rows; the {len(rows)} rows are read"
            + (" (truncated file?)" if len(rows) < n_frames else ""),
            stacklevel=2,
        )
    steady = steady_rate(times)
    if steady is not None and abs(steady - rate) > 0.01 * rate:
        # The rows' own times win over a header left as it was (opensim-core's
        # std_walking2_markers.trc, "ds_": every 0.04 s under DataRate 250), as in OpenSim.
        warnings.warn(
            f"{p}:3: DataRate is {rate:g} Hz but the Time column steps by {1 / steady:.6g} s"
            f" ({steady:.6g} Hz): read at {steady:.6g} Hz",
            stacklevel=2,
        )
        rate = float(f"{steady:.6g}")  # a column printed to a few decimals: 0.04 s is 25 Hz
    check_times(times, rate, p, [i + 1 for i in data_lines], "DataRate")
    source = TrcSource(
        first_frame=1 if first_frame is None else first_frame,
        start_time=times[0] if times else 0.0,
        n_frames=len(rows),
        camera_rate=header.get("CameraRate", ""),
        orig_data_rate=header.get("OrigDataRate", ""),
        orig_data_start_frame=header.get("OrigDataStartFrame", ""),
        orig_num_frames=header.get("OrigNumFrames", ""),
        file_name=file_name,
    )
    positions = rows.reshape(len(rows), n_markers, 3)
    _zero_samples(positions, zeros_missing, p)
    return Motion(
        positions, names, rate, unit, source=source, source_path=p, first_frame=source.first_frame
    )


def _zero_samples(positions: NDArray[np.float64], zeros_missing: bool, path: Path) -> None:
    """With ``zeros_missing``, make the samples at exactly (0, 0, 0) missing, in place; without
    it, say how many there are (read as positions).

    MATLAB and Cortex exports write a lost marker that way (opensim-core
    OpenSim/Sandbox/MatlabScripts/temp_trc_file.trc: 10455 such samples in gaps; opensim-models
    Pipelines/Hamner/subject02_running.trc: L.Bicep at 0 0 0 in all 600 frames). Read as
    positions, a gap becomes a jump to the origin that fill leaves alone.
    """
    zero = (positions == 0.0).all(axis=2)
    if zeros_missing:
        positions[zero] = np.nan
    elif zero.any():
        n, k = int(zero.sum()), int(zero.any(axis=0).sum())
        warnings.warn(
            f"{path}: {n} sample{'s' if n != 1 else ''} of {k} marker{'s' if k != 1 else ''}"
            f" {'are' if n != 1 else 'is'} exactly (0, 0, 0), which some exporters write for a"
            " lost marker; read as positions (rankfill.read(..., zeros_missing=True) reads"
            " them as missing)",
            stacklevel=3,
        )


def write(
    motion: Motion,
    path: str | Path,
    *,
    units: str | None = None,
    precision: int | None = None,
    file_name: str | None = None,
) -> None:
    """Write ``motion`` as an OpenSim TRC file.

    Parameters
    ----------
    motion
        The motion; missing samples (NaN) become empty fields. ``filled`` is not stored.
    path
        Output file, written as given (the caller handles atomic renaming).
    units
        ``"mm"``, ``"cm"`` or ``"m"``; default: the motion's units when one of these, else mm.
    precision
        Decimals for coordinates; ``None`` (default) writes the shortest exact text.
    file_name
        Name written on line 1; default: the output's name (the final name when ``path`` is a
        temporary file of :func:`rankfill.io.write`).

    Raises
    ------
    InputError
        For a marker name that TRC cannot hold (empty, repeated, containing a tab or line
        break), an unknown unit or a bad ``precision``.
    """
    check_precision(precision)
    target_units = _target_units(motion.units, units)
    names = [n.strip() for n in motion.point_names]
    _check_names(names)
    out_path = Path(path)
    if file_name is None:
        match = _ATOMIC_TMP.fullmatch(out_path.name)
        file_name = match.group("name") if match else out_path.name
    file_name = " ".join(file_name.split())

    positions = motion.positions * conversion_factor(motion.units, target_units)
    n_frames, n_markers = motion.n_frames, motion.n_points
    base = time_base(motion, DEFAULT_FIRST_FRAME)
    rate_text = repr(float(motion.frame_rate))
    src = motion.source
    keep = isinstance(src, TrcSource) and src.n_frames == n_frames

    def extra(attr: str, default: str) -> str:
        value = str(getattr(src, attr, "")) if keep else ""
        return value if value and not any(c.isspace() for c in value) else default

    camera = extra("camera_rate", rate_text)
    orig_rate = extra("orig_data_rate", rate_text)
    orig_start = extra("orig_data_start_frame", str(base.first_frame))
    orig_frames = extra("orig_num_frames", str(n_frames))

    parts = [
        f"PathFileType\t4\t(X/Y/Z)\t{file_name}\n",
        "\t".join(KEYS) + "\n",
        "\t".join((rate_text, camera, str(n_frames), str(n_markers), target_units))
        + f"\t{orig_rate}\t{orig_start}\t{orig_frames}\n",
        "Frame#\tTime\t" + "".join(f"{name}\t\t\t" for name in names) + "\n",
        "\t\t" + "".join(f"X{i}\tY{i}\tZ{i}\t" for i in range(1, n_markers + 1)) + "\n",
        "\n",
    ]
    flat = positions.reshape(n_frames, 3 * n_markers).tolist()
    for i, values in enumerate(flat):
        t = float(base.start_time + i / motion.frame_rate)
        cells = "".join(format_value(v, precision) + "\t" for v in values)
        parts.append(f"{base.first_frame + i}\t{t!r}\t{cells}\n")
    with open(out_path, "w", encoding="utf-8", newline="") as fh:
        fh.write("".join(parts))


def _target_units(motion_units: str, requested: str | None) -> str:
    if requested is not None:
        key = requested.strip().lower()
        if key not in TRC_UNITS:
            raise InputError(f"TRC units must be one of {', '.join(TRC_UNITS)}, got {requested!r}")
        return key
    key = motion_units.strip().lower()
    if key in TRC_UNITS:
        return key
    # The values stay right; the unit is not the one the motion (or --units) is in. (An AMC's
    # ASF units, a skeleton file's own, are written in mm without a word, as every TRC tool
    # expects.)
    if key != "asf":
        warnings.warn(
            f"TRC holds {', '.join(TRC_UNITS)} only: the motion, in {motion_units}, is written "
            "in mm",
            stacklevel=3,
        )
    return "mm"


def _check_names(names: list[str]) -> None:
    seen: set[str] = set()
    for name in names:
        if not name:
            raise InputError("a marker has an empty name; TRC needs a name per marker")
        if any(c in name for c in "\t\n\r\x00") or not utf8_encodable(name):
            raise InputError(f"marker name {name!r} contains a tab, line break or NUL")
        if name in seen:
            raise InputError(f"marker name {name!r} appears twice; TRC names must be unique")
        seen.add(name)


__all__ = ["KEYS", "TRC_UNITS", "TrcSource", "read", "write"]
