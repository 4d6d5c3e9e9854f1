"""Filled flags kept through TRC and CSV outputs by their side file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rankfill
from rankfill.data import SAMPLE_C3D
from rankfill.errors import FormatError, OutputError
from rankfill.io.filled_flags import side_path

#: The bundled gait trial's analog channels, events and force plates stay behind in text formats
#: (rankfill.io.write warns; tests/test_c3d_roundtrip.py checks the warning).
pytestmark = pytest.mark.filterwarnings("ignore:.*holds the points only:UserWarning")


@pytest.fixture(scope="module")
def filled() -> rankfill.Motion:
    m = rankfill.read(SAMPLE_C3D)
    out = rankfill.fill(m, method="pchip")
    assert out.filled.sum() > 50
    return out


@pytest.mark.parametrize("ext", [".trc", ".csv"])
def test_filled_flags_round_trip(tmp_path: Path, filled: rankfill.Motion, ext: str) -> None:
    out = rankfill.write(filled, tmp_path / f"walk{ext}")
    side = side_path(out)
    assert side.name == f"walk{ext}.filled"
    back = rankfill.read(out)
    assert np.array_equal(back.filled, filled.filled & ~filled.missing)
    assert np.array_equal(back.missing, filled.missing)
    # The side file lists, in the file's frame numbers, exactly the filled samples.
    rows = [line.split("\t") for line in side.read_text().splitlines()[2:]]
    marks = np.zeros_like(filled.filled)
    for name, a, b in rows:
        p = filled.point_names.index(name)
        marks[int(a) - back.first_frame : int(b) - back.first_frame + 1, p] = True
    assert np.array_equal(marks, filled.filled)
    assert back.first_frame == filled.first_frame


@pytest.mark.parametrize("ext", [".trc", ".csv"])
@pytest.mark.parametrize("stated", [True, False])
def test_flags_of_a_motion_numbered_from_0_land_on_their_frames(
    tmp_path: Path, filled: rankfill.Motion, ext: str, stated: bool
) -> None:
    # A C3D whose header counts from 0 states its numbering: every output keeps it. A motion
    # that states none (a BVH, a Motion built in Python) is numbered by the format's custom
    # (TRC from 1, CSV from 0); its side file follows the rows either way, and a filled first
    # frame is read back (it was refused as "outside 1-...": the flags were one frame early).
    flags = filled.filled.copy()
    flags[0, ~filled.missing[0]] = True
    m = filled.replace(filled=flags, first_frame=0, **({} if stated else {"source": None}))
    back = rankfill.read(rankfill.write(m, tmp_path / f"zero{ext}"))
    assert back.first_frame == (0 if stated or ext == ".csv" else 1)
    assert np.array_equal(back.filled, flags & ~filled.missing)


def test_side_file_follows_a_crop(tmp_path: Path, filled: rankfill.Motion) -> None:
    crop = filled.select_frames(20, 70)
    back = rankfill.read(rankfill.write(crop, tmp_path / "crop.trc"))
    assert back.first_frame == filled.first_frame + 20
    assert np.array_equal(back.filled, filled.filled[20:70])


def test_stale_side_file_removed_and_bad_one_refused(
    tmp_path: Path, filled: rankfill.Motion
) -> None:
    out = rankfill.write(filled, tmp_path / "w.csv")
    assert side_path(out).exists()
    plain = rankfill.read(SAMPLE_C3D)
    rankfill.write(plain.replace(filled=np.zeros_like(plain.filled)), out)  # nothing filled
    assert not side_path(out).exists() and not rankfill.read(out).filled.any()
    rankfill.write(filled, out)
    side = side_path(out)
    side.write_text(side.read_text().replace(filled.fill_report.filled_points[0], "NOPE", 1))
    with pytest.raises(FormatError, match="NOPE"):
        rankfill.read(out)


@pytest.mark.parametrize("ext", [".trc", ".csv"])
def test_names_with_spaces_around_them_are_listed_as_their_columns_hold_them(
    tmp_path: Path, ext: str
) -> None:
    # The columns hold "RASI", the side file said "RASI ": the output could not be read back.
    pos = np.random.default_rng(0).normal(0, 100, (6, 2, 3))
    flags = np.zeros((6, 2), dtype=bool)
    flags[2, 1] = True
    m = rankfill.Motion(pos, ["LASI", "RASI "], 100.0, filled=flags)
    back = rankfill.read(rankfill.write(m, tmp_path / f"spaced{ext}"))
    assert back.point_names == ["LASI", "RASI"]
    assert np.array_equal(back.filled, flags)


def test_a_name_the_side_file_cannot_hold_is_refused_before_the_output_is_written(
    tmp_path: Path,
) -> None:
    # The CSV was written and then its side file refused: the flags were lost without a trace.
    flags = np.zeros((6, 2), dtype=bool)
    flags[2, 1] = True
    m = rankfill.Motion(np.ones((6, 2, 3)), ["a", "b\tc"], 100.0, filled=flags)
    out = tmp_path / "tab.csv"
    with pytest.raises(OutputError, match="tab or line break"):
        rankfill.write(m, out)
    assert not out.exists() and not side_path(out).exists()
