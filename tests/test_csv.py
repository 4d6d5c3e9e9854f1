"""Wide CSV reading and writing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import rankfill
from rankfill.errors import FormatError, InputError
from rankfill.io import csv as rcsv
from rankfill.limits import MAX_COORDINATE
from rankfill.motion import Motion

#: The bundled gait trial's analog channels, events and force plates stay behind in text formats
#: (rankfill.io.write warns; tests/test_c3d_roundtrip.py checks the warning).
pytestmark = pytest.mark.filterwarnings("ignore:.*holds the points only:UserWarning")


def _write_text(tmp_path: Path, text: str, name: str = "m.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8", newline="")
    return path


SIMPLE = (
    "frame,time,L_HEEL_X,L_HEEL_Y,L_HEEL_Z,toe_x,toe_y,toe_z\n"
    "0,0.0000,1,2,3,4,5,6\n"
    "1,0.0083,1.5,,3.5,NaN,nan,\n"
    "2,0.0167,2,3,4,7,8,9\n"
)


def test_reads_names_split_on_the_last_axis_suffix(tmp_path: Path) -> None:
    m = rcsv.read(_write_text(tmp_path, SIMPLE))
    assert m.point_names == ["L_HEEL", "toe"]
    assert m.units == "mm"
    # Times printed to 4 decimals allow 119.76..120.48 Hz; the simplest value inside wins.
    assert m.frame_rate == 120.0
    np.testing.assert_array_equal(m.missing, [[0, 0], [1, 1], [0, 0]])
    np.testing.assert_array_equal(m.positions[2, 1], [7, 8, 9])


@pytest.mark.parametrize(
    ("times", "rate"),
    [
        (["0", "0.033367", "0.066733", "0.1001"], 29.97),
        (["10.0", "10.01", "10.02"], 100.0),
        (["0", "1e-3", "2e-3"], 1000.0),
        (["0", "0.303", "0.606"], 3.3),
    ],
)
def test_rate_from_the_time_column(tmp_path: Path, times: list[str], rate: float) -> None:
    rows = "".join(f"{t},1,2,3\n" for t in times)
    m = rcsv.read(_write_text(tmp_path, "time,a_X,a_Y,a_Z\n" + rows))
    assert m.frame_rate == pytest.approx(rate, rel=1e-12)
    assert m.source == rcsv.TimeBase(0, float(times[0]))


@pytest.mark.parametrize(
    ("rate", "fmt", "n_frames"),
    [
        (29.97, "{:g}", 300),
        (120.0, "{:.4f}", 1000),
        (59.94, "{:.6f}", 100),
        (1000.0, "{!r}", 2000),
        (148.0, "{:.5g}", 500),
    ],
)
def test_rate_from_common_time_formats(
    tmp_path: Path, rate: float, fmt: str, n_frames: int
) -> None:
    rows = "".join(f"{fmt.format(i / rate)},1,2,3\n" for i in range(n_frames))
    m = rcsv.read(_write_text(tmp_path, "time,a_X,a_Y,a_Z\n" + rows))
    assert m.frame_rate == rate


def test_uneven_time_names_the_line(tmp_path: Path) -> None:
    text = "frame,time,a_X,a_Y,a_Z\n0,0.000,1,2,3\n1,0.010,1,2,3\n2,0.030,1,2,3\n3,0.040,1,2,3\n"
    with pytest.raises(FormatError, match="not evenly spaced") as info:
        rcsv.read(_write_text(tmp_path, text))
    assert info.value.line == 4
    # The frame column catches it too once the rate is given.
    with pytest.raises(FormatError, match="consecutive") as info:
        rcsv.read(
            _write_text(tmp_path, text.replace("2,0.030", "3,0.030").replace("3,0.040", "4,0.040")),
            frame_rate=100,
        )
    assert info.value.line == 4


def test_time_must_increase(tmp_path: Path) -> None:
    text = "time,a_X,a_Y,a_Z\n0.0,1,2,3\n0.0,1,2,3\n"
    with pytest.raises(FormatError, match="does not increase") as info:
        rcsv.read(_write_text(tmp_path, text))
    assert info.value.line == 3


def test_comment_line_gives_units_and_exact_rate(tmp_path: Path) -> None:
    text = (
        "# exported by hand\n# rankfill units=m frame_rate=59.94 future=1\n"
        "time,a_X,a_Y,a_Z\n0,1,2,3\n0.016683,1,2,3\n0.033367,1,2,3\n"
    )
    m = rcsv.read(_write_text(tmp_path, text))
    assert (m.units, m.frame_rate) == ("m", 59.94)
    # Options beat the comment line; relabelling a stated unit is said (no silent 100x).
    with pytest.warns(UserWarning, match="comment line says m; the numbers are read as cm"):
        m = rcsv.read(_write_text(tmp_path, text), units="cm", frame_rate=60)
    assert (m.units, m.frame_rate) == ("cm", 60.0)


def test_comment_rate_must_agree_with_the_time_column(tmp_path: Path) -> None:
    text = "# rankfill frame_rate=100\n" + SIMPLE
    with pytest.raises(FormatError, match="spaced for 120 Hz") as info:
        rcsv.read(_write_text(tmp_path, text))
    assert info.value.line == 1


def test_no_time_column(tmp_path: Path) -> None:
    text = "frame,a_X,a_Y,a_Z\n5,1,2,3\n6,4,5,6\n"
    with pytest.raises(FormatError, match="frame rate"):
        rcsv.read(_write_text(tmp_path, text))
    m = rcsv.read(_write_text(tmp_path, text), frame_rate=50)
    assert m.frame_rate == 50.0 and m.source == rcsv.TimeBase(5, 0.0)
    one = "# rankfill frame_rate=25\na_X,a_Y,a_Z\n1,2,3\n"
    assert rcsv.read(_write_text(tmp_path, one)).frame_rate == 25.0


def test_semicolon_delimiter_and_quoted_names(tmp_path: Path) -> None:
    text = 'frame;time;"knee; left_X";"knee; left_Y";"knee; left_Z"\n0;0;1;2;3\n1;0.5;4;5;6\n'
    m = rcsv.read(_write_text(tmp_path, text), delimiter=";")
    assert m.point_names == ["knee; left"] and m.frame_rate == 2.0


def _names(n: int, forbidden: str) -> st.SearchStrategy[list[str]]:
    name = (
        st.text(
            st.characters(blacklist_categories=("Cs",), blacklist_characters=forbidden),
            min_size=1,
            max_size=6,
        )
        .map(str.strip)
        .filter(bool)
    )
    return st.lists(name, min_size=n, max_size=n, unique=True)


#: What a motion drawn by :func:`motions` may be in.
UNITS = ("mm", "cm", "m", "in", "asf")


@st.composite
def motions(draw: st.DrawFn, units: tuple[str, ...] = UNITS, forbidden: str = "\n\r\x00") -> Motion:
    """Small motions (NaN samples among any finite values) whose point names hold none of
    ``forbidden`` (characters a text format cannot hold in a name), in one of ``units``."""
    n_frames = draw(st.integers(0, 6))
    n_points = draw(st.integers(0, 4))
    # Any coordinate a Motion holds (rankfill.limits.MAX_COORDINATE), to the last digit.
    values = st.floats(-MAX_COORDINATE, MAX_COORDINATE, width=64) | st.just(math.nan)
    pos = draw(arrays(np.float64, (n_frames, n_points, 3), elements=values))
    rate = draw(st.floats(0.01, 1e5))
    unit = draw(st.sampled_from(units))
    return Motion(pos, draw(_names(n_points, forbidden)), rate, unit)


@settings(max_examples=60, deadline=2000)
@given(motion=motions(), delimiter=st.sampled_from([",", ";", "\t"]))
def test_round_trip_is_exact(
    tmp_path_factory: pytest.TempPathFactory, motion: Motion, delimiter: str
) -> None:
    path = tmp_path_factory.mktemp("csv") / "rt.csv"
    rcsv.write(motion, path, delimiter=delimiter)
    back = rcsv.read(path, delimiter=delimiter)
    np.testing.assert_array_equal(back.positions, motion.positions)
    assert back.point_names == motion.point_names
    assert back.frame_rate == motion.frame_rate
    assert back.units == motion.units


@settings(max_examples=30, deadline=2000)
@given(
    rate=st.sampled_from([24.0, 25.0, 29.97, 50.0, 59.94, 100.0, 120.0, 240.0, 1000.0]),
    n_frames=st.integers(2, 400),
    start=st.integers(0, 10**6),
)
def test_rate_is_recovered_without_the_comment(
    tmp_path_factory: pytest.TempPathFactory, rate: float, n_frames: int, start: int
) -> None:
    m = Motion(np.zeros((n_frames, 1, 3)), ["a"], rate, source=rcsv.TimeBase(start, start / rate))
    path = tmp_path_factory.mktemp("csv") / "nc.csv"
    rcsv.write(m, path, comment=False)
    back = rcsv.read(path)
    assert back.frame_rate == rate
    assert back.source == rcsv.TimeBase(start, start / rate)


def test_precision_and_layout(tmp_path: Path) -> None:
    m = Motion(np.array([[[1.23456, 2.0, 3.0], [math.nan, 0, 0]]]), ["a", "b"], 10.0, "cm")
    out = tmp_path / "p.csv"
    rcsv.write(m, out, precision=2)
    assert out.read_text().split("\n")[:3] == [
        "# rankfill units=cm frame_rate=10.0",
        "frame,time,a_X,a_Y,a_Z,b_X,b_Y,b_Z",
        "0,0.0,1.23,2.00,3.00,,,",
    ]


def test_write_through_rankfill_write_is_atomic(tmp_path: Path) -> None:
    m = Motion(np.ones((3, 1, 3)), ["a"], 30.0)
    out = rankfill.write(m, tmp_path / "x.csv")
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]
    assert rankfill.read(out).frame_rate == 30.0


@pytest.mark.parametrize("names", [["a", "a"], ["a", " "], ["a\nb"], ["a\x00"]])
def test_unwritable_names(tmp_path: Path, names: list[str]) -> None:
    m = Motion(np.zeros((1, len(names), 3)), names, 50.0)
    with pytest.raises(InputError):
        rcsv.write(m, tmp_path / "x.csv")


def test_bad_options() -> None:
    with pytest.raises(InputError):
        rcsv.read("x.csv", frame_rate=-1)
    with pytest.raises(InputError):
        rcsv.read("x.csv", units="furlong")
    with pytest.raises(InputError):
        rcsv.read("x.csv", delimiter='"')


HEADER = "frame,time,a_X,a_Y,a_Z\n"
BAD_FILES = [
    ("", 1, "empty"),
    ("# only a comment\n", None, "no header"),
    ("frame,time,a_X,a_Z,a_Y\n", 1, "column 4 is 'a_Z'; expected NAME_Y"),
    ("frame,time,a_X,a_Y\n", 1, "lacks its Z column"),
    ("frame,time,a_X,b_Y,b_Z\n", 1, "mix points"),
    ("frame,time,a_X,a_Y,a_Z,a_X,a_Y,a_Z\n", 1, "appears twice"),
    ("frame,time,X,Y,Z\n", 1, "expected NAME_X"),
    ("frame,time,_X,_Y,_Z\n", 1, "expected NAME_X"),
    (HEADER + "0,0,1,2\n", 2, "4 cells in this row, the header has 5"),
    (HEADER + "0,0,1,2,3,4\n", 2, "6 cells"),
    (HEADER + "0,0,1,2,abc\n0,1,1,2,3\n", 2, "a_Z: 'abc' is not a number"),
    (HEADER + "0,0,1,2,3\n1,1,1,-inf,3\n", 3, "infinite"),
    (HEADER + "0,0,1,2,3\n1,1,1,1_000,3\n", 3, "not a number"),
    (HEADER + "0,0,1,2,3\n1,1,1,\u0661,3\n", 3, "not a number"),
    (HEADER + "0,,1,2,3\n1,1,1,2,3\n", 2, "time is missing"),
    (HEADER + "0,0,1,2,3\n1.5,1,1,2,3\n", 3, "not an integer"),
    (HEADER + '0,0,1,"2,3\n', 2, "malformed CSV"),
    (HEADER + "0,0,1,2,3\n", None, "cannot tell the frame rate"),
    ("# rankfill units=parsec\n" + HEADER + "0,0,1,2,3\n1,1,1,2,3\n", 1, "unknown length unit"),
    ("# rankfill frame_rate=fast\n" + HEADER + "0,0,1,2,3\n", 1, "not a number"),
    ("# rankfill frame_rate=-5\n" + HEADER + "0,0,1,2,3\n", 1, "not positive"),
]


@pytest.mark.parametrize(("text", "line", "fragment"), BAD_FILES)
def test_bad_files_name_the_line(
    tmp_path: Path, text: str, line: int | None, fragment: str
) -> None:
    path = _write_text(tmp_path, text)
    with pytest.raises(FormatError) as info:
        rcsv.read(path)
    assert info.value.line == line
    assert fragment in info.value.message
    assert info.value.path == path


def test_real_c3d_converts_and_reads_back(tmp_path: Path) -> None:
    src = rankfill.data.load_sample_c3d()
    back = rankfill.read(rankfill.write(src, tmp_path / "sample02.csv"))
    assert back.point_names == [n.strip() for n in src.point_names]
    assert (back.frame_rate, back.units) == (src.frame_rate, src.units)
    np.testing.assert_array_equal(back.positions, src.positions)
