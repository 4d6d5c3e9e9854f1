"""Qualisys Track Manager TSV exports (3D data, ``.tsv``).

A QTM TSV file starts with tab-separated ``KEY<tab>value`` header lines, then the data::

    NO_OF_FRAMES	720
    NO_OF_CAMERAS	7
    NO_OF_MARKERS	2
    FREQUENCY	120
    NO_OF_ANALOG	0
    ANALOG_FREQUENCY	0
    DESCRIPTION	--
    TIME_STAMP	2014-06-17, 08:53:44.000	912.56663253
    DATA_INCLUDED	3D
    MARKER_NAMES	RIGHT_KNEE	right_ankle
    TRAJECTORY_TYPES	Measured	Gap-filled
    Frame	Time	RIGHT_KNEE X	RIGHT_KNEE Y	RIGHT_KNEE Z	right_ankle X	...
    1	0.00000	1440.857	2052.804	474.694	1501.102	2073.985	102.815

Read here: ``FREQUENCY`` (Hz), ``MARKER_NAMES`` (as many as ``NO_OF_MARKERS``), ``NO_OF_FRAMES``
(checked against the rows), optional ``EVENT`` lines and other keys are skipped. ``Frame``
numbers, when exported, must be consecutive; a marker with some but not all of X, Y, Z in a
row (a cut or damaged row) is an error, one with none of them is missing. The column-name
row (``Frame``, ``Time``, ``<name> X`` ...) is optional: without it, rows hold either the X, Y,
Z of every marker, or ``Frame`` and ``Time`` first (told apart by the column count).
``<name> Type`` columns, when exported, mark samples ``Gap-filled`` by QTM, which become
``Motion.filled``. QTM writes 3D data in millimetres; a missing sample is empty, ``NaN``,
``NULL`` or written as 0, 0, 0 (QTM's convention for a marker not seen in a frame).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..errors import FormatError
from ..limits import check_motion
from ..motion import Motion
from ._text import (
    check_frame_numbers,
    check_frame_rate,
    check_times,
    check_triples,
    parse_number,
    parse_numbers,
    read_text,
)
from .csv import TimeBase

_MISSING = frozenset({"null", "nan", "-"})


def _check_count(
    header: dict[str, tuple[list[str], int]], key: str, found: int, p: Path, where: str
) -> None:
    """Check a count the header states, where it states one.

    Parameters
    ----------
    header
        The header lines: values and line number by key.
    key
        The count's key (``NO_OF_MARKERS``, ``NO_OF_FRAMES``).
    found
        The count the file holds.
    p
        The file, for the error.
    where
        What holds ``found``, for the error ("MARKER_NAMES lists 3").

    Raises
    ------
    FormatError
        Where the header's count is not a number, or is not ``found``.
    """
    if key in header:
        vals, line = header[key]
        count = parse_number(vals[0] if vals else "", p, line, key, missing_ok=False)
        if count != found:
            raise FormatError(p, f"{key} is {count:g} but {where}", line=line)


def read(path: str | Path, *, units: str | None = None) -> Motion:
    """Read a QTM 3D TSV export.

    Parameters
    ----------
    path
        The ``.tsv`` file.
    units
        The unit of the numbers (QTM writes millimetres; override for edited files).

    Raises
    ------
    FormatError
        For a missing ``FREQUENCY`` or ``MARKER_NAMES``, wrong column counts, non-numeric values
        or a frame count that differs from ``NO_OF_FRAMES`` (names the file and line).
    """
    from ..units import metres_per_unit

    p = Path(path)
    lines = read_text(p).split("\n")
    header: dict[str, tuple[list[str], int]] = {}
    no = events = 0
    while no < len(lines):
        cells = lines[no].rstrip("\r").split("\t")
        key = cells[0].strip()
        if not key or not key.replace("_", "").isalpha() or key != key.upper():
            break
        header.setdefault(key, ([c.strip() for c in cells[1:]], no + 1))
        events += key == "EVENT"
        no += 1
    if events:
        warnings.warn(
            f"{p}: its {events} EVENT line{'s are' if events > 1 else ' is'} not read (a motion "
            "holds points only; no output of this take keeps them)",
            stacklevel=2,
        )
    for need in ("FREQUENCY", "MARKER_NAMES"):
        if need not in header:
            raise FormatError(p, f"no {need} header line (is this a QTM 3D TSV export?)")
    vals, line = header["FREQUENCY"]
    rate = parse_number(vals[0] if vals else "", p, line, "FREQUENCY", missing_ok=False)
    if not rate > 0:
        raise FormatError(p, f"FREQUENCY {rate:g} is not positive", line=line)
    check_frame_rate(rate, p, "FREQUENCY", line=line)
    names = [n for n in header["MARKER_NAMES"][0] if n]
    if not names:
        raise FormatError(p, "MARKER_NAMES lists no marker", line=header["MARKER_NAMES"][1])
    twice = next((m for k, m in enumerate(names) if m in names[:k]), None)
    if twice is not None:
        # Columns are found by name: a second marker of that name would get the first's data.
        raise FormatError(p, f"marker name {twice!r} appears twice", line=header["MARKER_NAMES"][1])
    _check_count(header, "NO_OF_MARKERS", len(names), p, f"MARKER_NAMES lists {len(names)}")
    unit = (units or "mm").strip().lower()
    metres_per_unit(unit)
    n = len(names)
    xyz_cols = [(3 * k, 3 * k + 1, 3 * k + 2) for k in range(n)]
    type_cols: list[int | None] = [None] * n
    frame_col: int | None = None
    time_col: int | None = None
    first_cells = lines[no].split("\t") if no < len(lines) else []
    head = first_cells[0].strip() if first_cells else ""
    if head in ("Frame", "Time") or head.endswith(" X"):
        columns = [c.strip() for c in first_cells]
        where = {c: j for j, c in enumerate(columns)}
        try:
            xyz_cols = [(where[f"{m} X"], where[f"{m} Y"], where[f"{m} Z"]) for m in names]
        except KeyError as exc:
            raise FormatError(
                p, f"no column {exc.args[0]!r} in the column row", line=no + 1
            ) from None
        type_cols = [where.get(f"{m} Type") for m in names]
        frame_col = where.get("Frame")
        time_col = where.get("Time")
        no += 1
        width = len(columns)
    else:
        width = None
    rows: list[list[float]] = []
    gap_filled: list[list[bool]] = []
    frame_text: list[str] = []
    frame_lines: list[int] = []
    times: list[float] = []
    time_lines: list[int] = []
    what = [f"{m} {a}" for m in names for a in "XYZ"]
    for k in range(no, len(lines)):
        raw = lines[k].rstrip("\r")
        if not raw.strip():
            continue
        cells = [c.strip() for c in raw.split("\t")]
        if width is None:
            # No column row: 3 values per marker, or Frame and Time first.
            width = len(cells)
            if width == 3 * n + 2:
                xyz_cols = [(c + 2, c + 3, c + 4) for c, _, _ in xyz_cols]
                frame_col, time_col = 0, 1
            elif width != 3 * n:
                raise FormatError(
                    p,
                    f"{width} columns for {n} markers (expected {3 * n} or {3 * n + 2})",
                    line=k + 1,
                )
        if len(cells) < width:
            cells += [""] * (width - len(cells))
        elif any(cells[width:]):
            raise FormatError(
                p, f"{len(cells)} values in this row, more than its {width} columns", line=k + 1
            )
        tokens = ["" if cells[j].lower() in _MISSING else cells[j] for c in xyz_cols for j in c]
        # A row cut short (or a lost tab) leaves a marker with some of x, y, z: damaged, not
        # missing; a marker with none of them is a gap.
        check_triples(tokens, names, p, k + 1)
        values = parse_numbers(tokens, p, k + 1, what)
        rows.append(values)
        gap_filled.append([t is not None and cells[t].lower() == "gap-filled" for t in type_cols])
        if frame_col is not None:
            frame_text.append(cells[frame_col])
            frame_lines.append(k + 1)
        if time_col is not None:
            times.append(parse_number(cells[time_col], p, k + 1, "Time", missing_ok=False))
            time_lines.append(k + 1)
    if not rows:
        raise FormatError(p, "no data rows after the header")
    _check_count(header, "NO_OF_FRAMES", len(rows), p, f"the file has {len(rows)} data rows")
    first_frame = check_frame_numbers(frame_text, frame_lines, p) if frame_text else 1
    check_times(times, rate, p, time_lines, "FREQUENCY")
    check_motion(p, len(rows), n)
    pos = np.array(rows, dtype=np.float64).reshape(len(rows), n, 3)
    pos[(pos == 0).all(axis=2)] = np.nan  # QTM writes an unseen marker as 0, 0, 0
    filled = np.array(gap_filled, dtype=bool) & ~np.isnan(pos).any(axis=2)
    return Motion(
        pos,
        names,
        rate,
        unit,
        filled=filled,
        # The file numbers its frames (else they count from 1): a take from 0 is written from 0,
        # its first time kept.
        source=TimeBase(first_frame, times[0] if times else 0.0),
        source_path=p,
        first_frame=first_frame,
    )


__all__ = ["read"]
