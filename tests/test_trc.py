"""TRC (OpenSim / Motion Analysis) reading and writing."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings

import rankfill
from rankfill.errors import FormatError, InputError
from rankfill.io import trc
from rankfill.motion import Motion
from test_csv import motions

#: The bundled gait trial's analog channels, events and force plates stay behind in text formats
#: (rankfill.io.write warns; tests/test_c3d_roundtrip.py checks the warning).
pytestmark = pytest.mark.filterwarnings("ignore:.*holds the points only:UserWarning")

# A file in the style Motion Analysis Cortex / OpenSim's examples use: a padded header, names
# followed by three tabs and a trailing tab, a blank line before the data, frames counted from
# 185, trailing tabs on the rows, an occluded marker as empty fields and a row cut short.
CORTEX = (
    "PathFileType\t4\t(X/Y/Z)\twalk1.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "60.00\t60.00\t       4\t3\tmm\t60.00\t185\t       900\n"
    "Frame#\tTime\tR.ASIS\t\t\tL.ASIS\t\t\tV.Sacral\t\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\tX3\tY3\tZ3\t\n"
    "\n"
    "185\t3.067000\t596.88\t1044.68\t118.56\t604.53\t1031.04\t-141.86\t404.70\t1036.63\t0.82\t\n"
    "186\t3.083000\t600.40\t1043.75\t120.01\t\t\t\t406.50\t1034.23\t2.91\t\n"
    "187\t3.100000\t601.28\t1041.95\t121.34\tNaN\tNaN\tNaN\t409.09\t1032.69\t5.24\t\n"
    "188\t3.117000\t606.56\t1041.51\t122.76\n"
)


def _write_text(tmp_path: Path, text: str, name: str = "m.trc") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8", newline="")
    return path


def test_reads_a_cortex_style_file(tmp_path: Path) -> None:
    m = trc.read(_write_text(tmp_path, CORTEX))
    assert m.point_names == ["R.ASIS", "L.ASIS", "V.Sacral"]
    assert m.frame_rate == 60.0
    assert m.units == "mm"
    assert m.n_frames == 4
    np.testing.assert_array_equal(m.positions[0, 2], [404.70, 1036.63, 0.82])
    expected_missing = [[0, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 1]]
    np.testing.assert_array_equal(m.missing, np.array(expected_missing, dtype=bool))
    assert isinstance(m.source, trc.TrcSource)
    assert (m.source.first_frame, m.source.start_time) == (185, 3.067)
    assert m.source.orig_num_frames == "900" and m.source.file_name == "walk1.trc"


def test_header_variations_spaces_crlf_and_no_blank_line(tmp_path: Path) -> None:
    text = (
        "PathFileType  4\t(X/Y/Z)\n"
        "DataRate CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame "
        "OrigNumFrames\n"
        "  200.0 \t  200.0 \t    2 \t     2 \tm \t  200.0 \t      1 \t    2\n"
        "Frame#\tTime\tR Shoulder\tR.Clavicle\n"
        "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
        "1 0.000 1.5 2.5 3.5 4.5 5.5 6.5\n"
        "2 0.005 1.6 2.6 3.6 4.6 5.6 6.6\n"
    ).replace("\n", "\r\n")
    m = trc.read(_write_text(tmp_path, text))
    assert m.point_names == ["R Shoulder", "R.Clavicle"]
    assert m.units == "m" and m.frame_rate == 200.0
    np.testing.assert_allclose(m.positions[1, 1], [4.6, 5.6, 6.6])


def test_old_mac_line_ends_and_utf16(tmp_path: Path) -> None:
    text = CORTEX.replace("\n", "\r")
    assert trc.read(_write_text(tmp_path, text)).n_frames == 4
    path = tmp_path / "u16.trc"
    path.write_bytes(CORTEX.encode("utf-16"))
    assert trc.read(path).point_names[2] == "V.Sacral"


def _opensim_tokens(line: str) -> list[str]:
    """OpenSim 4's FileAdapter::tokenize: split on tabs, keep empty fields, no trailing one."""
    line = line.rstrip("\r")
    tokens = [t.strip() for t in line.split("\t")]
    if line.endswith("\t"):
        tokens.pop()
    return tokens


def _read_like_opensim(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The checks and parsing of OpenSim 4's TRCFileAdapter::extendRead, in Python."""
    lines = [ln for ln in path.read_text().split("\n") if _opensim_tokens(ln) != [""]]
    assert lines[0].split()[0] == "PathFileType"
    keys = [k for k in _opensim_tokens(lines[1]) if k]
    assert keys == list(trc.KEYS)
    values = [v for v in _opensim_tokens(lines[2]) if v]
    assert len(values) == len(keys)
    n_markers = int(values[3])
    labels = [c for c in _opensim_tokens(lines[3]) if c]
    assert len(labels) == n_markers + 2 and labels[:2] == ["Frame#", "Time"]
    xyz = [c for c in _opensim_tokens(lines[4]) if c]
    assert xyz == [f"{a}{i}" for i in range(1, n_markers + 1) for a in "XYZ"]
    times, rows = [], []
    for line in lines[5:]:
        row = _opensim_tokens(line)
        if not line.strip():
            break
        assert len(row) == 3 * n_markers + 2, "OpenSim's RowLengthMismatch"
        times.append(float(row[1]))
        vals = []
        for c in range(2, len(row), 3):
            triple = row[c : c + 3]
            vals.extend([math.nan] * 3 if "" in triple else [float(v) for v in triple])
        rows.append(vals)
    assert len(rows) == int(values[2])
    return labels[2:], np.array(times), np.array(rows).reshape(len(rows), n_markers, 3)


def test_written_file_passes_opensims_reader_checks(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(12, 4, 3)) * 300
    pos[2:5, 1] = np.nan
    pos[:, 3][rng.random(12) < 0.5] = np.nan  # the last marker: the trailing-tab case
    m = Motion(pos, ["LASI", "R ASIS", "V.Sacral", "toe"], 100.0)
    path = tmp_path / "opensim.trc"
    trc.write(m, path)
    names, times, data = _read_like_opensim(path)
    assert names == m.point_names
    np.testing.assert_allclose(times, np.arange(12) / 100.0)
    np.testing.assert_array_equal(data, m.positions)


# A drawn sample at exactly (0, 0, 0) is read back as a position, with a word about it.
@pytest.mark.filterwarnings(r"ignore:.*exactly \(0, 0, 0\)")
@settings(max_examples=60, deadline=2000)
@given(motion=motions(trc.TRC_UNITS, "\t\n\r\x00"))  # a tab separates TRC fields
def test_round_trip_is_exact(tmp_path_factory: pytest.TempPathFactory, motion: Motion) -> None:
    path = tmp_path_factory.mktemp("trc") / "rt.trc"
    trc.write(motion, path)
    back = trc.read(path)
    np.testing.assert_array_equal(back.positions, motion.positions)
    assert back.point_names == motion.point_names
    assert back.frame_rate == motion.frame_rate
    assert back.units == motion.units
    # Reading back the written file gives the same file again (header extras included).
    again = tmp_path_factory.mktemp("trc") / "rt.trc"
    trc.write(back, again)
    assert again.read_bytes() == path.read_bytes()


def test_frame_numbers_time_and_header_extras_survive(tmp_path: Path) -> None:
    m = trc.read(_write_text(tmp_path, CORTEX))
    out = tmp_path / "out.trc"
    trc.write(m, out)
    lines = out.read_text().split("\n")
    assert lines[2].split("\t") == ["60.0", "60.00", "4", "3", "mm", "60.00", "185", "900"]
    assert lines[6].split("\t")[:2] == ["185", "3.067"]
    assert lines[9].split("\t")[:2] == ["188", "3.117"]
    # A slice keeps the file's numbering and clock from its first kept frame on; the header
    # extras that described the whole file fall back to describing the slice.
    trc.write(m.select_frames(1, 3), out)
    lines = out.read_text().split("\n")
    assert lines[2].split("\t") == ["60.0", "60.0", "2", "3", "mm", "60.0", "186", "2"]
    assert lines[6].split("\t")[:2] == ["186", repr(3.067 + 1 / 60)]
    assert trc.read(out).first_frame == 186
    # A motion with no numbering of its own starts at TRC's 1.
    trc.write(Motion(m.positions, m.point_names, 60.0), out)
    assert out.read_text().split("\n")[6].split("\t")[:2] == ["1", "0.0"]


def test_units_are_converted_when_trc_cannot_hold_them(tmp_path: Path) -> None:
    pos = np.array([[[1.0, 2.0, 3.0]]])
    m = Motion(pos, ["a"], 10.0, "in")
    out = tmp_path / "in.trc"
    with pytest.warns(UserWarning, match="in in, is written in mm"):
        trc.write(m, out)
    back = trc.read(out)
    assert back.units == "mm"
    np.testing.assert_allclose(back.positions, pos * 25.4)
    trc.write(m, out, units="m")
    np.testing.assert_allclose(trc.read(out).positions, pos * 0.0254)
    with pytest.raises(InputError):
        trc.write(m, out, units="furlong")


def test_precision_option_rounds(tmp_path: Path) -> None:
    m = Motion(np.array([[[1.23456, -2.5, math.nan]]]), ["a"], 10.0)
    out = tmp_path / "p.trc"
    trc.write(m, out, precision=2)
    assert out.read_text().split("\n")[6] == "1\t0.0\t\t\t\t"  # a NaN hides the whole sample
    m = Motion(np.array([[[1.23456, -2.5, 7.0]]]), ["a"], 10.0)
    trc.write(m, out, precision=2)
    assert out.read_text().split("\n")[6] == "1\t0.0\t1.23\t-2.50\t7.00\t"


def test_atomic_write_puts_the_final_name_on_line_1(tmp_path: Path) -> None:
    m = Motion(np.ones((2, 1, 3)), ["a"], 50.0)
    out = rankfill.write(m, tmp_path / "final name.trc")
    assert out.read_text().split("\n")[0] == "PathFileType\t4\t(X/Y/Z)\tfinal name.trc"
    assert rankfill.read(out).source_path == out


@pytest.mark.parametrize("name", ["", "  ", "a\tb", "a\nb"])
def test_unwritable_names(tmp_path: Path, name: str) -> None:
    m = Motion(np.zeros((1, 2, 3)), ["ok", name], 50.0)
    with pytest.raises(InputError):
        trc.write(m, tmp_path / "x.trc")


def test_duplicate_names_are_refused_on_writing(tmp_path: Path) -> None:
    m = Motion(np.zeros((1, 2, 3)), ["a", " a"], 50.0)
    with pytest.raises(InputError, match="twice"):
        trc.write(m, tmp_path / "x.trc")


def _edit(line_no: int, new: str | None) -> str:
    lines = CORTEX.split("\n")
    if new is None:
        del lines[line_no - 1]
    else:
        lines[line_no - 1] = new
    return "\n".join(lines)


BAD_FILES = [
    ("", 1, "empty"),
    ("\n\n  \n", 1, "no text"),
    ("PathFileType\t4\n", 2, "truncated header"),
    (_edit(1, "Path\t4\t(X/Y/Z)"), 1, "PathFileType"),
    (_edit(3, "60\t60\t4\t3\tmm\t60\t1"), 3, "7 header values for 8"),
    (_edit(2, "DataRate\tDataRate\tNumFrames\tNumMarkers\tUnits\tA\tB\tC"), 2, "twice"),
    (_edit(2, "Rate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tA\tB\tC"), 2, "DataRate"),
    (_edit(3, "-60\t60\t4\t3\tmm\t60\t1\t9"), 3, "is outside"),
    (_edit(3, "inf\t60\t4\t3\tmm\t60\t1\t9"), 3, "infinite"),
    (_edit(3, "60\t60\t4.5\t3\tmm\t60\t1\t9"), 3, "whole number"),
    (_edit(3, "60\t60\tfour\t3\tmm\t60\t1\t9"), 3, "not a number"),
    (_edit(3, "60\t60\t4\t3\tinches\t60\t1\t9"), 3, "unit"),
    (_edit(3, "60\t60\t4\t4\tmm\t60\t1\t9"), 4, "NumMarkers=4"),
    (_edit(4, "Frame#\tTime\tA\t\t\tB\t\t\tA"), 4, "twice"),
    (_edit(4, "Time\tFrame#\tA\t\t\tB\t\t\tC"), 4, "Frame#"),
    (_edit(5, "\t\tX1\tY1\tZ1\tX2\tY2\tZ2"), 5, "expected 9"),
    (_edit(5, "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\tX3\tZ3\tY3"), 5, "Y3 belongs"),
    (_edit(7, "185\t3.067\t1\t2\tthree\t4\t5\t6\t7\t8\t9"), 7, "'three' is not a number"),
    (_edit(7, "185\t3.067\t1\t2\t3\t4\t5\tinf\t7\t8\t9"), 7, "infinite"),
    (_edit(7, "185\t3.067\t1\t2\t3\t4\t5\t1e999\t7\t8\t9"), 7, "range"),
    (_edit(7, "185\t3.067\t1\t2\t3\t4\t5\t1_0\t7\t8\t9"), 7, "not a number"),
    (_edit(7, "185\t3.067\t1\t2\t3\t4\t5\t6\t7\t8\t9\t10"), 7, "more than 3 markers"),
    (_edit(7, "185\t3.067\t1\t2\t3\t4"), 7, "inside the coordinates of marker 'L.ASIS'"),
    (_edit(7, "185 3.067 1 2 3 4 5 6 7 8"), 7, "inside the coordinates of marker 'V.Sacral'"),
    (_edit(7, "185\t\t1\t2\t3"), 7, "frame number and time"),
    (_edit(7, "185\tnan\t1\t2\t3"), 7, "time is missing"),
    (_edit(7, "18.5\t3.067\t1\t2\t3"), 7, "not an integer"),
    # Repeated and shuffled rows (fuzzing found them read in file order, without a word).
    (_edit(8, "185" + CORTEX.split("\n")[7][3:]), 8, "frame 185 follows frame 185"),
    (
        "\n".join([*CORTEX.split("\n")[:7], CORTEX.split("\n")[8], CORTEX.split("\n")[7]])
        + "\n"
        + CORTEX.split("\n")[9],
        8,
        "frame 187 follows frame 185; frames must be consecutive",
    ),
    (CORTEX[: CORTEX.index("186\t") + 20], 8, "inside the coordinates of marker 'R.ASIS'"),
]


# opensim-org/opensim-core Bindings/Java/Matlab/examples/testData/Subject01/MarkerData/
# walk_free_01.trc: a MATLAB crop (frames 185-257) of a 900-frame trial that kept NumFrames=900;
# Applications/IK/tests/resources/abdbonepin.trc says 3514 for 1991 rows, and
# OpenSim/Sandbox/futureOrientationInverseKinematics.trc 1203 for 1202. OpenSim reads all three.
STALE_NUM_FRAMES = (
    "PathFileType\t4\t(X/Y/Z)\tsubject01_walk1.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "60.00\t60.00\t       900\t2\tmm\t60.00\t1\t       900\n"
    "Frame#\tTime\tR.ASIS\t\t\tL.ASIS\t\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\n"
    "\n"
    "185\t3.067000\t596.881230\t1044.682860\t118.560020\t604.533390\t1031.048460\t-141.862350\t\n"
    "186\t3.083000\t600.405880\t1043.754520\t120.011420\t605.162350\t1028.521850\t-140.566620\t\n"
    "187\t3.100000\t601.284180\t1041.954100\t121.343640\t606.044190\t1026.405030\t-139.123500\t\n"
)


@pytest.mark.parametrize(("stated", "hint"), [("900", "truncated"), ("2", "")])
def test_a_stale_num_frames_is_told_and_the_rows_are_read(
    tmp_path: Path, stated: str, hint: str
) -> None:
    text = STALE_NUM_FRAMES.replace("       900\t2", f"{stated}\t2", 1)
    path = _write_text(tmp_path, text)
    with pytest.warns(UserWarning, match=f"NumFrames={stated} but the file has 3 data rows") as rec:
        m = trc.read(path)
    assert ("truncated" in str(rec[0].message)) == bool(hint)
    assert m.n_frames == 3 and m.first_frame == 185
    np.testing.assert_array_equal(m.positions[2, 1], [606.044190, 1026.405030, -139.123500])
    # Written back, the header states the rows there are and keeps the file's other extras.
    out = tmp_path / "out.trc"
    rankfill.write(m, out)
    header = out.read_text().split("\n")[2].split("\t")
    assert header[2] == "3" and header[6:] == ["1", "900"]
    back = trc.read(out)
    np.testing.assert_array_equal(back.positions, m.positions)
    assert back.first_frame == 185


def test_a_row_cut_short_is_still_refused_when_num_frames_is_stale(tmp_path: Path) -> None:
    text = STALE_NUM_FRAMES[: STALE_NUM_FRAMES.rindex("\t-139")]
    with pytest.raises(FormatError, match=r"inside the coordinates of marker 'L\.ASIS'"):
        trc.read(_write_text(tmp_path, text))
    # Cut between two markers, the last row reads as a short row: with fewer rows than
    # NumFrames says, that is a cut file, not a gap.
    text = STALE_NUM_FRAMES[: STALE_NUM_FRAMES.rindex("\t606.044190")]
    with pytest.raises(FormatError, match="the last one short") as info:
        trc.read(_write_text(tmp_path, text))
    assert info.value.line == 9


@pytest.mark.parametrize(("text", "line", "fragment"), BAD_FILES)
def test_bad_files_name_the_line(tmp_path: Path, text: str, line: int, fragment: str) -> None:
    path = _write_text(tmp_path, text)
    with pytest.raises(FormatError) as info:
        trc.read(path)
    assert info.value.line == line
    assert fragment in info.value.message
    assert str(path) in str(info.value)


def test_binary_file_is_a_format_error(tmp_path: Path) -> None:
    path = tmp_path / "bin.trc"
    path.write_bytes(b"PathFileType\t4\x00\x01\x02")
    with pytest.raises(FormatError, match="binary"):
        trc.read(path)


def test_units_override(tmp_path: Path) -> None:
    with pytest.warns(UserWarning, match="header says mm; the numbers are read as m"):
        m = trc.read(_write_text(tmp_path, CORTEX), units="m")
    assert m.units == "m"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the header's own unit: nothing to say
        assert trc.read(_write_text(tmp_path, CORTEX), units="mm").units == "mm"


def test_real_c3d_converts_and_reads_back(tmp_path: Path) -> None:
    src = rankfill.data.load_sample_c3d()
    out = rankfill.write(src, tmp_path / "sample02.trc")
    back = rankfill.read(out)
    assert back.point_names == [n.strip() for n in src.point_names]
    assert back.frame_rate == src.frame_rate and back.n_frames == src.n_frames
    np.testing.assert_array_equal(back.missing, src.missing)
    factor = rankfill.units.conversion_factor(src.units, back.units)
    np.testing.assert_array_equal(back.positions, src.positions * factor)


def test_cmu_joints_convert_from_asf_units_to_mm(tmp_path: Path) -> None:
    src = rankfill.data.load_cmu_07_01()
    back = rankfill.read(rankfill.write(src, tmp_path / "07_01.trc"))
    assert back.units == "mm" and back.frame_rate == 120.0
    assert back.point_names == src.point_names
    np.testing.assert_allclose(back.positions, src.to_units("mm").positions, rtol=1e-15)


def test_a_subnormal_frame_rate_is_a_format_error(tmp_path) -> None:
    """Hypothesis found DataRate 1e-320: it is positive, but no frame rate; the reader names the
    file and line instead of letting Motion raise."""
    p = tmp_path / "tiny.trc"
    p.write_text(
        "PathFileType\t4\t(X/Y/Z)\ttiny.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames\n1e-320\t1e-320\t2\t1\tmm\t1\t1\t2\n"
        "Frame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n\n1\t0\t1\t2\t3\n2\t1\t1\t2\t3\n"
    )
    with pytest.raises(FormatError) as err:
        rankfill.read(p)
    assert err.value.line == 3 and "DataRate" in err.value.message


def test_a_time_column_that_disagrees_with_the_data_rate_is_said(tmp_path: Path) -> None:
    m = rankfill.Motion(np.arange(18.0).reshape(3, 2, 3) + 100.0, ["A", "B"], 100.0, "mm")
    path = tmp_path / "t.trc"
    rankfill.write(m, path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a file rankfill writes is consistent
        rankfill.read(path)
    text = path.read_text().splitlines()
    i = next(k for k, line in enumerate(text) if line.split("\t")[0] == "3")
    fields = text[i].split("\t")
    fields[1] = "7.0"  # 7 s where DataRate 100 Hz puts frame 3 at 0.02 s
    text[i] = "\t".join(fields)
    path.write_text("\n".join(text) + "\n")
    with pytest.warns(UserWarning, match="time 7 s, where DataRate 100 Hz"):
        back = rankfill.read(path)
    np.testing.assert_allclose(back.positions, m.positions)


# opensim-core OpenSim/Sandbox/MatlabScripts/temp_trc_file.trc writes a lost marker as 0 0 0
# inside its track (C7 below, frame 2); OpenSim, and rankfill by default, read that as a position.
ZERO_GAPS = (
    "PathFileType\t4\t(X/Y/Z)\ttemp_trc_file.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "250\t250\t3\t2\tmm\t250\t1\t3\n"
    "Frame#\tTime\tC7\t\t\tCLAV\t\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\n"
    "\n"
    "1\t0\t-275.4\t1407.2\t-27.6\t-119.1\t1364.5\t-38.8\t\n"
    "2\t0.004\t0\t0\t0\t-118.9\t1364.6\t0\t\n"
    "3\t0.008\t-275.1\t1407.5\t-27.4\t-118.7\t1364.7\t-38.6\t\n"
)


@pytest.mark.parametrize("zeros_missing", [False, True])
def test_zeros_missing_reads_a_zero_triple_as_a_gap(tmp_path: Path, zeros_missing: bool) -> None:
    path = _write_text(tmp_path, ZERO_GAPS)
    if zeros_missing:
        m = rankfill.read(path, zeros_missing=zeros_missing)
    else:
        with pytest.warns(UserWarning, match="1 sample of 1 marker is exactly"):
            m = rankfill.read(path)
    # Only the whole triple is a gap: CLAV's single 0 in frame 2 is a coordinate.
    assert m.missing.tolist() == [[False, False], [zeros_missing, False], [False, False]]
    assert m.positions[1, 1, 2] == 0.0
    if not zeros_missing:
        np.testing.assert_array_equal(m.positions[1, 0], [0.0, 0.0, 0.0])


def test_samples_at_exactly_the_origin_are_told(tmp_path: Path) -> None:
    # opensim-models Hamner subject02_running.trc: L.Bicep at 0 0 0 in all 600 frames, read as
    # a marker at the origin without a word.
    pos = np.arange(1.0, 37.0).reshape(4, 3, 3)
    pos[:, 1] = 0.0
    pos[2, 2] = 0.0
    path = tmp_path / "zeros.trc"
    trc.write(Motion(pos, ["a", "b", "c"], 100.0), path)
    with pytest.warns(UserWarning, match=r"5 samples of 2 markers are exactly \(0, 0, 0\)"):
        m = trc.read(path)
    np.testing.assert_array_equal(m.positions, pos)


def test_a_steady_time_column_gives_the_rate_a_stale_data_rate_does_not(tmp_path: Path) -> None:
    # opensim-core std_walking2_markers.trc ("ds_", downsampled): DataRate 250 while the Time
    # column steps by 0.04 s and ends on a shorter step; read at 250 Hz, the 5 s trial lasted
    # 0.5 s. OpenSim reads the Time column.
    rows = "".join(
        f"{k + 1}\t{t:.3g}\t{k}.0\t1.0\t2.0\n"
        for k, t in enumerate([0.04 * i for i in range(30)] + [1.192])
    )
    text = (
        "PathFileType\t4\t(X/Y/Z)\tds.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames\n"
        "250.000000\t250.000000\t31\t1\tmm\t250.000000\t1\t31\n"
        "Frame#\tTime\tA\t\t\n"
        "\t\tX1\tY1\tZ1\n"
        "\n" + rows
    )
    path = _write_text(tmp_path, text)
    with pytest.warns(UserWarning, match=r"DataRate is 250 Hz but the Time column steps by 0.04"):
        m = trc.read(path)
    assert m.frame_rate == 25.0 and m.n_frames == 31
    # A column whose steps wander (rounded to too few decimals) leaves the header's rate.
    jitter = text.replace("\t0.04\t", "\t0.05\t").replace("\t0.08\t", "\t0.07\t")
    jitter = jitter.replace("\t0.12\t", "\t0.13\t")
    path = _write_text(tmp_path, jitter, "j.trc")
    with pytest.warns(UserWarning, match="DataRate 250 Hz puts this row"):
        assert trc.read(path).frame_rate == 250.0
