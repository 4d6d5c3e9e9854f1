"""Vicon Nexus CSV exports ("Export ASCII"/"Export CSV"): the Trajectories section.

A Nexus export holds sections (``Devices``, ``Trajectories``, ``Model Outputs``, ``Joints``,
``Segments``), each laid out as::

    Trajectories
    100
    ,,Subject:LASI,,,Subject:RASI,,,
    Frame,Sub Frame,X,Y,Z,X,Y,Z
    ,,mm,mm,mm,mm,mm,mm
    1,0,-391.888,-6180.01,1734.43,-378.647,-6190.14,1713.82
    2,0,...

and a blank line before the next section: the section name, the capture rate (Hz), one row with
each trajectory's label over its ``X`` column, the column names, one row of units, then one row
per frame (``Frame`` is the trial's own frame number, ``Sub Frame`` is 0 for trajectories). A
missing sample is an empty cell; a trajectory with some but not all of X, Y, Z in a row, an X, Y,
Z triple with no label, and data rows after a blank line are damaged files (errors). Only the
Trajectories section is read (device and model data are not marker positions); labels are kept
as written (``Subject:LASI`` when Nexus prefixes them). Columns other than ``X, Y, Z`` of a
trajectory (velocity ``X'``, acceleration ``X''`` exports) are skipped.

:func:`is_nexus_csv` tells such a file from rankfill's own wide CSV by content: its first
non-empty line is a Nexus section name.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..errors import FormatError
from ..limits import check_motion
from ..motion import Motion
from ._text import check_frame_rate, check_triples, parse_number, parse_numbers, read_text
from .c3d import _UNITS as UNIT_NAMES
from .csv import TimeBase

#: Section names a Nexus export starts with (or has) on a line of their own.
SECTIONS = ("Devices", "Trajectories", "Model Outputs", "Joints", "Segments", "Events")


def _first_cell(line: str) -> str:
    return line.split(",", 1)[0].strip().strip('"').strip()


def is_nexus_csv(path: str | Path) -> bool:
    """True when the file's first non-empty line is a Nexus section name."""
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as fh:
            for _ in range(20):
                line = fh.readline()
                if not line:
                    return False
                if line.strip().strip(","):
                    return _first_cell(line) in SECTIONS
    except OSError:
        return False
    return False


def read(path: str | Path, *, units: str | None = None) -> Motion:
    """Read the Trajectories section of a Vicon Nexus CSV export.

    Parameters
    ----------
    path
        The ``.csv`` file.
    units
        Override the units row (for exports that state them wrongly).

    Raises
    ------
    FormatError
        When there is no Trajectories section or it does not follow the layout above (names
        the file and line).
    """
    p = Path(path)
    lines = read_text(p).split("\n")
    starts = [i for i, ln in enumerate(lines) if _first_cell(ln) == "Trajectories"]
    if len(starts) > 1:
        # Two exports pasted together (or two subjects' trials): which one is the take?
        raise FormatError(
            p, "a second 'Trajectories' section (one take per file)", line=starts[1] + 1
        )
    start = starts[0] if starts else None
    if start is None:
        raise FormatError(p, "no 'Trajectories' section (is this a Nexus CSV export?)")
    if start + 4 >= len(lines):
        raise FormatError(p, "the Trajectories section ends before its header rows", line=start + 1)
    rows = list(csv.reader(io.StringIO("\n".join(lines[start + 1 : start + 5]))))
    if len(rows) < 4:
        raise FormatError(p, "the Trajectories section ends before its header rows", line=start + 1)
    rate_row, label_row, column_row, unit_row = rows
    rate = parse_number(
        rate_row[0].strip() if rate_row else "", p, start + 2, "capture rate", missing_ok=False
    )
    if not rate > 0:
        raise FormatError(p, f"capture rate {rate:g} Hz is not positive", line=start + 2)
    check_frame_rate(rate, p, "capture rate", line=start + 2)
    columns = [c.strip() for c in column_row]
    if columns[:2] != ["Frame", "Sub Frame"]:
        raise FormatError(
            p, "expected the column row to start with 'Frame,Sub Frame'", line=start + 4
        )
    names: list[str] = []
    cols: list[int] = []
    for j, cell in enumerate(label_row):
        name = cell.strip()
        if j < 2 or not name:
            continue
        if [c for c in columns[j : j + 3]] != ["X", "Y", "Z"]:
            raise FormatError(
                p, f"trajectory {name!r} has no X, Y, Z columns under it", line=start + 4
            )
        if name in names:
            raise FormatError(p, f"trajectory {name!r} appears twice", line=start + 3)
        names.append(name)
        cols.append(j)
    if not names:
        raise FormatError(p, "the Trajectories section names no trajectory", line=start + 3)
    for j in range(2, len(columns) - 2):
        # An X, Y, Z triple with no name over it would be dropped without a word.
        if columns[j : j + 3] == ["X", "Y", "Z"] and j not in cols:
            raise FormatError(
                p,
                f"columns {j + 1}-{j + 3} (X, Y, Z) have no trajectory name above them",
                line=start + 3,
            )
    unit = units or (unit_row[cols[0]].strip() if len(unit_row) > cols[0] else "") or "mm"
    key = unit.strip().lower()
    if key not in UNIT_NAMES:
        raise FormatError(p, f"unit {unit!r} is not a length unit rankfill knows", line=start + 5)
    if units is None:
        # One unit for the whole motion: a column in another would be read in the wrong one.
        others = {
            unit_row[j + k].strip()
            for j in cols
            for k in range(3)
            if j + k < len(unit_row) and unit_row[j + k].strip()
        } - {unit.strip()}
        if others:
            raise FormatError(
                p,
                f"columns in {', '.join(sorted(map(repr, others)))} beside {unit!r}: one unit"
                " for every trajectory is expected",
                line=start + 5,
            )
    width = max(len(columns), cols[-1] + 3)
    data: list[list[float]] = []
    frames: list[int] = []
    what = [f"{n} {a}" for n in names for a in "XYZ"]
    for no in range(start + 5, len(lines)):
        line = lines[no]
        if not line.strip().strip(","):
            _check_section_end(lines, no, p)  # a blank line ends the section
            break
        cells = [c.strip() for c in next(csv.reader([line]))]
        if len(cells) < cols[-1] + 3:
            cells += [""] * (cols[-1] + 3 - len(cells))
        elif any(cells[width:]):
            raise FormatError(
                p, f"{len(cells)} values in this row, more than its {width} columns", line=no + 1
            )
        frame = parse_number(cells[0], p, no + 1, "Frame", missing_ok=False)
        sub = parse_number(cells[1], p, no + 1, "Sub Frame", missing_ok=False)
        if frame != int(frame) or sub != 0:
            raise FormatError(p, f"row Frame={cells[0]} Sub Frame={cells[1]}", line=no + 1)
        if frames and int(frame) != frames[-1] + 1:
            raise FormatError(
                p,
                f"frame {int(frame)} follows frame {frames[-1]} (frames must be consecutive)",
                line=no + 1,
            )
        frames.append(int(frame))
        tokens = [cells[j + k] for j in cols for k in range(3)]
        check_triples(tokens, names, p, no + 1)
        data.append(parse_numbers(tokens, p, no + 1, what))
    if not data:
        raise FormatError(p, "the Trajectories section has no frames", line=start + 6)
    check_motion(p, len(data), len(names))
    positions = np.array(data, dtype=np.float64).reshape(len(data), len(names), 3)
    return Motion(
        positions,
        names,
        rate,
        UNIT_NAMES[key],
        # The file numbers its frames: a take counting from 0 is written back from 0.
        source=TimeBase(frames[0], 0.0),
        source_path=p,
        first_frame=frames[0],
    )


def _check_section_end(lines: list[str], blank: int, path: Path) -> None:
    """After the blank line that ends the Trajectories section, only another section (or the
    end of the file) may follow: data rows there mean a blank line inside the data, and reading
    stopped there would drop every frame after it."""
    for no in range(blank + 1, len(lines)):
        if not lines[no].strip().strip(","):
            continue
        if _first_cell(lines[no]) not in SECTIONS:
            raise FormatError(
                path,
                "blank line inside the Trajectories data (rows follow it, not a section name)",
                line=blank + 1,
            )
        return


__all__ = ["SECTIONS", "is_nexus_csv", "read"]
