"""Readers for Vicon Nexus CSV and Qualisys QTM TSV exports, on files written by hand following
the layouts the two programs' exports use (see the modules' docstrings)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rankfill
from rankfill.errors import FormatError
from rankfill.io import nexus

NEXUS = """Devices
1000
,,Force Plate 1 - Force,,
Frame,Sub Frame,Fx,Fy,Fz
,,N,N,N
101,0,1.5,2.5,700.0
101,1,1.6,2.4,701.0

Trajectories
100
,,Pat:LASI,,,Pat:RASI,,
Frame,Sub Frame,X,Y,Z,X,Y,Z
,,mm,mm,mm,mm,mm,mm
101,0,-391.888,-6180.01,1734.43,-378.647,-6190.14,1713.82
102,0,-391.978,-6180.03,1734.43,,,
103,0,-392.012,-6180.04,1734.48,-378.718,-6189.96,1714.06

Model Outputs
100
,,Pat:LKneeAngles,,
Frame,Sub Frame,X,Y,Z
,,deg,deg,deg
101,0,10,2,3
"""

QTM = (
    "NO_OF_FRAMES\t3\nNO_OF_CAMERAS\t7\nNO_OF_MARKERS\t2\nFREQUENCY\t120\nNO_OF_ANALOG\t0\n"
    "ANALOG_FREQUENCY\t0\nDESCRIPTION\t--\nTIME_STAMP\t2014-06-17, 08:53:44.000\t912.5\n"
    "DATA_INCLUDED\t3D\nMARKER_NAMES\tRIGHT_KNEE\tright_ankle\n"
    "TRAJECTORY_TYPES\tMeasured\tMixed\n"
)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_nexus_trajectories(tmp_path: Path) -> None:
    path = _write(tmp_path, "trial.csv", NEXUS)
    assert nexus.is_nexus_csv(path)
    m = rankfill.read(path)
    assert m.point_names == ["Pat:LASI", "Pat:RASI"]
    assert (m.n_frames, m.frame_rate, m.units, m.first_frame) == (3, 100.0, "mm", 101)
    np.testing.assert_array_equal(m.positions[0, 0], [-391.888, -6180.01, 1734.43])
    np.testing.assert_array_equal(m.positions[2, 1], [-378.718, -6189.96, 1714.06])
    assert m.missing.tolist() == [[False, False], [False, True], [False, False]]


def test_nexus_told_apart_from_rankfill_csv(tmp_path: Path) -> None:
    m = rankfill.read(_write(tmp_path, "trial.csv", NEXUS))
    out = rankfill.write(m, tmp_path / "ours.csv")
    assert not nexus.is_nexus_csv(out)
    back = rankfill.read(out)
    assert back.point_names == m.point_names and back.first_frame == 101
    np.testing.assert_array_equal(back.positions, m.positions)


def test_nexus_bad_files(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="Trajectories"):
        nexus.read(_write(tmp_path, "a.csv", NEXUS.split("Trajectories")[0]))
    bad = NEXUS.replace("102,0,-391.978", "105,0,-391.978")
    with pytest.raises(FormatError, match="consecutive") as info:
        rankfill.read(_write(tmp_path, "b.csv", bad))
    assert info.value.line == 15
    with pytest.raises(FormatError, match="not a number"):
        rankfill.read(_write(tmp_path, "c.csv", NEXUS.replace("-6180.03", "abc")))


def test_qtm_with_column_row_and_types(tmp_path: Path) -> None:
    text = QTM + (
        "Frame\tTime\tRIGHT_KNEE X\tRIGHT_KNEE Y\tRIGHT_KNEE Z\tRIGHT_KNEE Type\t"
        "right_ankle X\tright_ankle Y\tright_ankle Z\tright_ankle Type\n"
        "1\t0.00000\t1440.857\t2052.804\t474.694\tMeasured\t1501.102\t2073.985\t102.815\tMeasured\n"
        "2\t0.00833\t1440.625\t2052.820\t474.753\tMeasured\t1501.187\t2074.183\t103.058\tGap-filled\n"
        "3\t0.01667\t0.000\t0.000\t0.000\t\t1501.052\t2073.905\t102.775\tMeasured\n"
    )
    m = rankfill.read(_write(tmp_path, "take.tsv", text))
    assert m.point_names == ["RIGHT_KNEE", "right_ankle"]
    assert (m.n_frames, m.frame_rate, m.units, m.first_frame) == (3, 120.0, "mm", 1)
    np.testing.assert_array_equal(m.positions[1, 1], [1501.187, 2074.183, 103.058])
    assert m.missing[2, 0] and not m.missing[2, 1]
    assert m.filled.tolist() == [[False, False], [False, True], [False, False]]


def test_qtm_without_column_row(tmp_path: Path) -> None:
    rows = "1440.857\t2052.804\t474.694\t1501.102\t2073.985\t102.815\n" * 3
    m = rankfill.read(_write(tmp_path, "plain.tsv", QTM + rows))
    assert m.n_frames == 3 and not m.missing.any()
    framed = "".join(f"{i + 7}\t{i / 120}\t1.0\t2.0\t3.0\t4.0\t5.0\t6.0\n" for i in range(3))
    m2 = rankfill.read(_write(tmp_path, "framed.tsv", QTM + framed))
    assert m2.first_frame == 7 and m2.positions[0, 1].tolist() == [4.0, 5.0, 6.0]
    with pytest.raises(FormatError, match="NO_OF_FRAMES"):
        rankfill.read(_write(tmp_path, "short.tsv", QTM + rows[: rows.index("\n") + 1]))
    with pytest.raises(FormatError, match="MARKER_NAMES"):
        rankfill.read(_write(tmp_path, "none.tsv", "NO_OF_FRAMES\t1\nFREQUENCY\t100\n1\t2\t3\n"))


# ----------------------------------------------------------- damaged files found by fuzzing
_QTM_FRAMED = QTM + "".join(
    f"{i + 1}\t{i / 120:.5f}\t1440.857\t2052.804\t474.694\t1501.102\t2073.985\t102.815\n"
    for i in range(3)
)
_NEXUS_ROWS = NEXUS.split("\n")
_ROW_102 = _NEXUS_ROWS.index("102,0,-391.978,-6180.03,1734.43,,,")

DAMAGED = [
    # A row cut inside a number (a truncated file): was read with the cut markers missing.
    (
        "cut.tsv",
        _QTM_FRAMED[: _QTM_FRAMED.rindex("\t2073.985")],
        14,
        "'right_ankle' has 1 of its 3",
    ),
    # Frame numbers repeated or shuffled: rows were taken in file order.
    ("dup.tsv", _QTM_FRAMED.replace("\n2\t", "\n1\t"), 13, "frame 1 follows frame 1"),
    ("shuffled.tsv", _QTM_FRAMED.replace("\n2\t", "\n3\t", 1), 13, "frame 3 follows frame 1"),
    # A rate no capture has: was an InputError from Motion without the file or line.
    ("rate.tsv", _QTM_FRAMED.replace("FREQUENCY\t120", "FREQUENCY\t1e9"), 4, "FREQUENCY: 1e+09 Hz"),
    # A blank line inside the data: the frames after it were dropped without a word.
    (
        "blank.csv",
        "\n".join([*_NEXUS_ROWS[: _ROW_102 + 1], "", *_NEXUS_ROWS[_ROW_102 + 1 :]]),
        _ROW_102 + 2,
        "blank line inside the Trajectories data",
    ),
    # A label lost from the label row: that trajectory's columns were dropped.
    (
        "unlabelled.csv",
        NEXUS.replace(",,Pat:LASI,,,Pat:RASI,,", ",,Pat:LASI,,,,,"),
        11,
        "columns 6-8 (X, Y, Z) have no trajectory name",
    ),
    # A row cut inside a trajectory: was read with its other coordinates missing.
    ("cutrow.csv", NEXUS.replace("-378.718,-6189.96,1714.06", "-378.718"), 16, "'Pat:RASI' has 1"),
    ("nexusrate.csv", NEXUS.replace("Trajectories\n100\n", "Trajectories\n1e9\n"), 10, "1e+09 Hz"),
]


@pytest.mark.parametrize(("name", "text", "line", "fragment"), DAMAGED)
def test_damaged_exports_are_refused_with_the_line(
    tmp_path: Path, name: str, text: str, line: int, fragment: str
) -> None:
    path = _write(tmp_path, name, text)
    with pytest.raises(FormatError) as info:
        rankfill.read(path)
    assert fragment in info.value.message
    assert info.value.line == line
    assert str(path) in str(info.value)


def test_undamaged_variants_still_read(tmp_path: Path) -> None:
    # A trailing blank line and another section after the data are how Nexus ends a section;
    # a marker with none of x, y, z in a row is a gap.
    assert rankfill.read(_write(tmp_path, "a.csv", NEXUS + "\n\n")).n_frames == 3
    gap = _QTM_FRAMED.replace("1501.102\t2073.985\t102.815\n", "\t\t\n", 1)
    m = rankfill.read(_write(tmp_path, "gap.tsv", gap))
    assert m.missing.tolist() == [[False, True], [False, False], [False, False]]


_QTM_OK = (
    "NO_OF_FRAMES\t4\nNO_OF_MARKERS\t2\nFREQUENCY\t100\nMARKER_NAMES\tA\tB\n"
    "Frame\tTime\tA X\tA Y\tA Z\tB X\tB Y\tB Z\n"
)
_QTM_ROWS = ["1\t0.00\t1\t2\t3\t4\t5\t6", "2\t0.01\t2\t2\t3\t4\t6\t6", "3\t0.02\t3\t2\t3\t4\t7\t6"]


def test_qtm_damaged_layouts_are_refused_or_warned(tmp_path: Path) -> None:
    rows = [*_QTM_ROWS, "4\t0.03\t4\t2\t3\t4\t8\t6"]
    good = _write(tmp_path, "ok.tsv", _QTM_OK + "\n".join(rows) + "\n")
    assert rankfill.read(good).n_frames == 4
    # Two markers of one name: columns are found by name, so the first's data would be lost.
    twice = _write(
        tmp_path, "twice.tsv", (_QTM_OK + "\n".join(rows) + "\n").replace("B\n", "A\n", 1)
    )
    with pytest.raises(FormatError, match="'A' appears twice"):
        rankfill.read(twice)
    # Values past the last column are not dropped without a word.
    long = _write(
        tmp_path,
        "long.tsv",
        _QTM_OK + "\n".join([*rows[:2], rows[2] + "\t9\t9"]) + "\n" + rows[3] + "\n",
    )
    with pytest.raises(FormatError, match="more than its 8 columns") as err:
        rankfill.read(long)
    assert err.value.line == 8  # 4 header lines, the column row, then the third data row
    # A time column that disagrees with FREQUENCY is said (the rows are read in order).
    shuffled = _write(
        tmp_path, "times.tsv", _QTM_OK + "\n".join(rows).replace("0.02", "0.09") + "\n"
    )
    with pytest.warns(UserWarning, match="time 0.09 s, where FREQUENCY 100 Hz"):
        rankfill.read(shuffled)


def test_nexus_long_rows_and_mixed_units_are_refused(tmp_path: Path) -> None:
    head = "Trajectories\n100\n,,S:A,,,S:B,,\nFrame,Sub Frame,X,Y,Z,X,Y,Z\n"
    rows = "1,0,1,2,3,4,5,6\n2,0,2,2,3,4,6,6\n"
    assert (
        rankfill.read(_write(tmp_path, "ok.csv", head + ",,mm,mm,mm,mm,mm,mm\n" + rows)).n_frames
        == 2
    )
    long = _write(
        tmp_path, "long.csv", head + ",,mm,mm,mm,mm,mm,mm\n" + rows + "3,0,3,2,3,4,7,6,9,9\n"
    )
    with pytest.raises(FormatError, match="more than its 8 columns"):
        rankfill.read(long)
    mixed = _write(tmp_path, "mixed.csv", head + ",,m,m,m,mm,mm,mm\n" + rows)
    with pytest.raises(FormatError, match="one unit"):
        rankfill.read(mixed)
    twice = _write(
        tmp_path,
        "twice.csv",
        head + ",,mm,mm,mm,mm,mm,mm\n" + rows + "\n" + head + ",,mm,mm,mm,mm,mm,mm\n" + rows,
    )
    with pytest.raises(FormatError, match="second 'Trajectories'"):
        rankfill.read(twice)


def test_qtm_events_left_behind_are_said(tmp_path: Path) -> None:
    # They were dropped without a word (the README warns for a C3D's events only).
    rows = "1501.1\t2073.9\t102.8\t1440.8\t2052.8\t474.6\n" * 3
    text = QTM + "EVENT\tstart\t1\t0.0\nEVENT\tstop\t3\t0.0167\n" + rows
    with pytest.warns(UserWarning, match="its 2 EVENT lines are not read"):
        m = rankfill.read(_write(tmp_path, "ev.tsv", text))
    assert m.n_frames == 3


@pytest.mark.parametrize("ext", [".trc", ".c3d", ".csv", ".npz"])
def test_exports_numbered_from_0_keep_their_numbers_in_every_output(
    tmp_path: Path, ext: str
) -> None:
    # A first frame of 0 read as "no numbering stated": TRC and C3D renumbered it from 1.
    zero_nexus = NEXUS.replace("\n101,0,-391.888", "\n0,0,-391.888")
    zero_nexus = zero_nexus.replace("\n102,0,", "\n1,0,").replace("\n103,0,", "\n2,0,")
    qtm = QTM + "Frame\tTime\tRIGHT_KNEE X\tRIGHT_KNEE Y\tRIGHT_KNEE Z\tright_ankle X\t"
    qtm += "right_ankle Y\tright_ankle Z\n"
    qtm += "".join(f"{i}\t{i / 120}\t1\t2\t3\t4\t5\t6\n" for i in range(3))
    for name, text in (("zero.csv", zero_nexus), ("zero.tsv", qtm)):
        m = rankfill.read(_write(tmp_path, name, text))
        assert m.first_frame == 0
        back = rankfill.read(rankfill.write(m, tmp_path / f"{name}_out{ext}"))
        assert back.first_frame == 0 and back.n_frames == 3
