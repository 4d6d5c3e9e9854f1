"""Cross-format audit: every reader, through rankfill.read, rejects broken files with a FormatError
that names the file (and the line or frame where one applies), never a deep traceback."""

from __future__ import annotations

import io
import shutil
import struct
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import rankfill
from rankfill import FormatError, InputError, data

EXTS = (".amc", ".c3d", ".bvh", ".trc", ".csv", ".npz")
BVH_SAMPLE = "bvh/lawrennd_mocap/11_01.bvh"


def _expect_format_error(path: Path, *, located: bool = False) -> FormatError:
    with pytest.raises(FormatError) as info:
        rankfill.read(path)
    err = info.value
    assert path.name in str(err), f"error does not name the file: {err}"
    if located:
        assert err.line is not None or err.frame is not None, f"no line/frame in: {err}"
    return err


def _read_ok_or_format_error(path: Path) -> None:
    """A cut text file may still be a valid (shorter) file; anything else must be a FormatError.

    A TRC cut at a line end reads (as in OpenSim) with a warning that its rows fall short of
    the header's NumFrames; no other warning is expected.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rankfill.read(path)
        except FormatError as err:
            assert path.name in str(err)
    for w in caught:
        assert path.name in str(w.message) and "NumFrames" in str(w.message), w.message


@pytest.fixture(scope="module")
def samples(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One good file per extension (the ASF beside the AMC)."""
    root = tmp_path_factory.mktemp("good")
    shutil.copyfile(data.CMU_07_ASF, root / "07.asf")
    shutil.copyfile(data.CMU_07_01_AMC, root / "07_01.amc")
    shutil.copyfile(data.SAMPLE_C3D, root / "s.c3d")
    motion = rankfill.read(data.TENNIS_NAN_C3D).select_frames(0, 60)
    for ext in (".trc", ".csv", ".npz"):
        rankfill.write(motion, root / f"t{ext}")
    out = {".amc": root / "07_01.amc", ".c3d": root / "s.c3d"}
    out.update({ext: root / f"t{ext}" for ext in (".trc", ".csv", ".npz")})
    from conftest import shared_data_dir

    bvh = shared_data_dir() / BVH_SAMPLE
    if bvh.is_file():
        shutil.copyfile(bvh, root / "b.bvh")
        out[".bvh"] = root / "b.bvh"
    for p in out.values():
        rankfill.read(p)  # all good to start from
    return out


def _variant(samples: dict[str, Path], ext: str, tmp: Path, body: bytes, name: str = "") -> Path:
    """Write ``body`` as a file of format ``ext`` in ``tmp`` (with an ASF beside an AMC)."""
    if ext not in samples:
        pytest.skip(f"no {ext} sample (shared data absent)")
    dst = tmp / f"bad{name}{ext}"
    if ext == ".amc":
        shutil.copyfile(samples[".amc"].with_name("07.asf"), tmp / "07.asf")
        dst = tmp / f"07_01{name}.amc"
    dst.write_bytes(body)
    return dst


@pytest.mark.parametrize("ext", EXTS)
def test_empty_file(samples: dict[str, Path], ext: str, tmp_path: Path) -> None:
    _expect_format_error(_variant(samples, ext, tmp_path, b""))


@pytest.mark.parametrize("ext", EXTS)
def test_binary_garbage_with_right_extension(
    samples: dict[str, Path], ext: str, tmp_path: Path
) -> None:
    rng = np.random.default_rng(7)
    for i in range(3):
        body = rng.integers(0, 256, size=int(rng.integers(1, 6000)), dtype=np.uint8).tobytes()
        _expect_format_error(_variant(samples, ext, tmp_path, body, str(i)))


@pytest.mark.parametrize("ext", EXTS)
def test_truncated_at_random_offsets(samples: dict[str, Path], ext: str, tmp_path: Path) -> None:
    if ext not in samples:
        pytest.skip(f"no {ext} sample")
    good = samples[ext].read_bytes()
    rng = np.random.default_rng(3)
    binary = ext in (".c3d", ".npz")
    for i, cut in enumerate(sorted(rng.integers(1, len(good) - 1, size=8))):
        path = _variant(samples, ext, tmp_path, good[:cut], f"cut{i}")
        if binary:  # their headers fix the size: any cut is an error
            _expect_format_error(path)
        else:
            _read_ok_or_format_error(path)


def _text_lines(samples: dict[str, Path], ext: str) -> list[str]:
    if ext not in samples:
        pytest.skip(f"no {ext} sample")
    return samples[ext].read_text().splitlines(keepends=True)


def _data_line(lines: list[str], ext: str) -> int:
    """Index of a line holding numbers well inside the data section."""
    if ext == ".amc":
        return next(i for i, ln in enumerate(lines) if ln.startswith("lfemur ") and i > 40)
    if ext == ".bvh":
        start = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time"))
        return start + 5
    if ext == ".trc":
        return 10
    return next(i for i, ln in enumerate(lines) if ln[:1].isdigit()) + 5  # csv


def _edit(lines: list[str], i: int, fn: Callable[[list[str]], list[str]], ext: str) -> str:
    sep = "," if ext == ".csv" else ("\t" if ext == ".trc" else " ")
    core = lines[i].rstrip("\r\n")
    end = lines[i][len(core) :]
    # TRC rows end with a tab (OpenSim's layout): keep it out of the tokens being edited.
    trail = sep if ext == ".trc" and core.endswith(sep) else ""
    tokens = core[: len(core) - len(trail)].split(sep)
    out = list(lines)
    out[i] = sep.join(fn(tokens)) + trail + end
    return "".join(out)


TEXT = (".amc", ".bvh", ".trc", ".csv")


@pytest.mark.parametrize("ext", TEXT)
def test_cut_mid_line(samples: dict[str, Path], ext: str, tmp_path: Path) -> None:
    lines = _text_lines(samples, ext)
    i = _data_line(lines, ext)
    cut = _edit(lines, i, lambda t: t[: len(t) // 2], ext).splitlines(keepends=True)
    body = "".join(cut[:i]) + cut[i].rstrip("\r\n")  # the file ends inside line i
    _expect_format_error(_variant(samples, ext, tmp_path, body.encode()), located=True)


@pytest.mark.parametrize("ext", TEXT)
@pytest.mark.parametrize("word", ["abc", "1.2.3", "inf", "-Infinity"])
def test_non_numeric_and_infinite_values(
    samples: dict[str, Path], ext: str, word: str, tmp_path: Path
) -> None:
    lines = _text_lines(samples, ext)
    i = _data_line(lines, ext)
    body = _edit(lines, i, lambda t: [*t[:-2], word, t[-1]], ext)
    _expect_format_error(_variant(samples, ext, tmp_path, body.encode()), located=True)


@pytest.mark.parametrize("ext", [".amc", ".bvh"])
def test_nan_text_in_angles(samples: dict[str, Path], ext: str, tmp_path: Path) -> None:
    # Joint angles have no "missing" convention: NaN there is corruption, not a gap.
    lines = _text_lines(samples, ext)
    i = _data_line(lines, ext)
    body = _edit(lines, i, lambda t: [*t[:-2], "nan", t[-1]], ext)
    _expect_format_error(_variant(samples, ext, tmp_path, body.encode()), located=True)


@pytest.mark.parametrize(("ext", "change"), [(ext, c) for ext in TEXT for c in ("drop", "add")])
def test_wrong_value_count(samples: dict[str, Path], ext: str, change: str, tmp_path: Path) -> None:
    lines = _text_lines(samples, ext)
    i = _data_line(lines, ext)
    fn = (lambda t: t[:-1]) if change == "drop" else (lambda t: [*t, t[-1]])
    body = _edit(lines, i, fn, ext)
    _expect_format_error(_variant(samples, ext, tmp_path, body.encode()), located=True)


def test_amc_unknown_bone(samples: dict[str, Path], tmp_path: Path) -> None:
    lines = _text_lines(samples, ".amc")
    i = _data_line(lines, ".amc")
    body = _edit(lines, i, lambda t: ["lfemurx", *t[1:]], ".amc")
    err = _expect_format_error(_variant(samples, ".amc", tmp_path, body.encode()), located=True)
    assert "lfemurx" in str(err)


@pytest.mark.parametrize("ext", [".amc", ".bvh", ".trc", ".csv", ".c3d", ".npz"])
def test_wrong_magic_or_header(samples: dict[str, Path], ext: str, tmp_path: Path) -> None:
    if ext not in samples:
        pytest.skip(f"no {ext} sample")
    good = samples[ext].read_bytes()
    if ext == ".c3d":
        body = good[:1] + b"\x00" + good[2:]  # byte 2 must be 0x50
    elif ext == ".npz":
        body = b"PK\x05\x06" + good[4:]
    elif ext == ".amc":
        body = good.replace(b":DEGREES", b":RADIANZ", 1)
        body = b"1\nnot a bone line at all\n" + body[body.index(b"\n1") + 3 :]
    elif ext == ".bvh":
        body = good.replace(b"HIERARCHY", b"HIERARCHX", 1)
    else:
        body = b"this is not a " + ext[1:].encode() + b" file\n" + good
    _expect_format_error(_variant(samples, ext, tmp_path, body))


def _c3d_words(good: bytes) -> tuple[int, str]:
    """The C3D header's parameter block and processor type (which fixes the byte order)."""
    param_block = good[0]
    proc = good[(param_block - 1) * 512 + 3]
    return param_block, {84: "<", 85: "<", 86: ">"}.get(proc, "<")


@pytest.mark.parametrize("lie", ["last_frame", "n_points", "data_start", "param_block"])
def test_c3d_header_lies_about_sizes(samples: dict[str, Path], lie: str, tmp_path: Path) -> None:
    good = bytearray(samples[".c3d"].read_bytes())
    _, order = _c3d_words(bytes(good))
    if lie == "last_frame":
        good[8:10] = struct.pack(f"{order}H", 60000)
    elif lie == "n_points":
        good[2:4] = struct.pack(f"{order}H", 9000)
    elif lie == "data_start":
        good[16:18] = struct.pack(f"{order}H", 60000)
    else:
        good[0] = 250
    path = _variant(samples, ".c3d", tmp_path, bytes(good), lie)
    if lie in ("n_points", "data_start", "last_frame"):
        # These header words repeat POINT:USED / POINT:DATA_START / POINT:FRAMES; a reader may
        # trust the parameter section (as ezc3d and btk do; rankfill for the frames only when
        # they fill the data section exactly), but then it must read the true data, not
        # garbage from a wrong offset.
        try:
            with warnings.catch_warnings():
                # Reading by the parameter's count is said with a warning naming the file.
                warnings.simplefilter("ignore", UserWarning)
                motion = rankfill.read(path)
        except FormatError as err:
            assert path.name in str(err)
        else:
            ref = rankfill.read(samples[".c3d"])
            np.testing.assert_array_equal(motion.positions, ref.positions)
    else:
        _expect_format_error(path)


def test_npz_missing_or_bad_arrays(samples: dict[str, Path], tmp_path: Path) -> None:
    with np.load(samples[".npz"], allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    key = next(k for k in arrays if arrays[k].ndim == 3)
    for i, change in enumerate(("drop", "shape", "inf")):
        bad = dict(arrays)
        if change == "drop":
            del bad[key]
        elif change == "shape":
            bad[key] = arrays[key][..., :2]
        else:
            bad[key] = arrays[key].copy()
            bad[key][3, 0, 0] = np.inf
        buf = io.BytesIO()
        np.savez(buf, **bad)
        _expect_format_error(_variant(samples, ".npz", tmp_path, buf.getvalue(), str(i)))


def test_npz_that_is_a_zip_of_other_things(samples: dict[str, Path], tmp_path: Path) -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("hello.txt", "not an array")
    _expect_format_error(_variant(samples, ".npz", tmp_path, buf.getvalue()))


# ------------------------------------------------- found by fuzzing (docs/benchmark.md)
def _no_frames_npz(path: Path, n_frames: int, n_points: int) -> Path:
    np.savez(
        path,
        format_version=np.array(1),
        positions=np.zeros((n_frames, n_points, 3)),
        point_names=np.array([f"p{i}" for i in range(n_points)], dtype="<U4"),
        frame_rate=np.array(100.0),
        units=np.array("mm"),
    )
    return path


def _header_only(tmp_path: Path, ext: str) -> Path:
    """A file that is all header: what a capture stopped before its first frame leaves."""
    path = tmp_path / f"header_only{ext}"
    if ext == ".csv":
        path.write_text("# rankfill units=mm frame_rate=100.0\nframe,time,A_X,A_Y,A_Z\n")
    elif ext == ".trc":
        path.write_text(
            "PathFileType\t4\t(X/Y/Z)\tx.trc\n"
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n100\t100\t0\t1\tmm\n"
            "Frame#\tTime\tA\t\t\t\n\t\tX1\tY1\tZ1\t\n\n"
        )
    elif ext == ".bvh":
        path.write_text(
            "HIERARCHY\nROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n"
            "  End Site\n  {\n    OFFSET 0 10 0\n  }\n}\nMOTION\nFrames: 0\nFrame Time: 0.01\n"
        )
    elif ext == ".npz":
        _no_frames_npz(path, 0, 2)
    return path


@pytest.mark.parametrize("ext", [".csv", ".trc", ".bvh", ".npz"])
def test_a_file_without_frames_is_refused(tmp_path: Path, ext: str) -> None:
    # These gave an empty Motion; `fill` then wrote an empty output (or, to C3D, failed naming
    # its temporary file). C3D, AMC, QTM and Nexus files without frames were refused already.
    err = _expect_format_error(_header_only(tmp_path, ext))
    assert "no frames" in err.message


def test_an_npz_without_points_is_refused(tmp_path: Path) -> None:
    err = _expect_format_error(_no_frames_npz(tmp_path / "nopoints.npz", 5, 0))
    assert "no points" in err.message


def _cli_refuses(tmp_path: Path, path: Path, fragment: str) -> None:
    from typer.testing import CliRunner

    from rankfill.cli import app

    out = tmp_path / "out" / "filled.c3d"
    out.parent.mkdir()
    res = CliRunner().invoke(app, ["fill", str(path), "-o", str(out)])
    assert res.exit_code == 2, res.output
    assert not isinstance(res.exception, Exception) or isinstance(res.exception, SystemExit)
    assert "Traceback" not in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and str(path) in errors[0] and fragment in errors[0], res.output
    assert not any(out.parent.iterdir())  # nothing written, not even a temporary file


@pytest.mark.parametrize(
    ("name", "fragment"),
    [("header_only.csv", "no frames"), ("rate.tsv", "FREQUENCY: 1e+09 Hz"), ("dup.trc", "follows")],
)
def test_cli_fill_refuses_fuzz_findings_with_one_line(
    tmp_path: Path, name: str, fragment: str
) -> None:
    if name.endswith(".csv"):
        path = _header_only(tmp_path, ".csv")
    elif name.endswith(".tsv"):
        path = tmp_path / name
        path.write_text(
            "NO_OF_FRAMES\t2\nNO_OF_MARKERS\t1\nFREQUENCY\t1e9\nMARKER_NAMES\tA\n1\t2\t3\n4\t5\t6\n"
        )
    else:
        path = tmp_path / name
        path.write_text(
            "PathFileType\t4\t(X/Y/Z)\tx.trc\n"
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n100\t100\t3\t1\tmm\n"
            "Frame#\tTime\tA\t\t\t\n\t\tX1\tY1\tZ1\t\n\n"
            "1\t0.00\t1\t2\t3\t\n2\t0.01\t1\t2\t3\t\n2\t0.02\t1\t2\t3\t\n"
        )
    before = path.read_bytes()
    _cli_refuses(tmp_path, path, fragment)
    assert path.read_bytes() == before


def test_a_name_a_format_cannot_hold_is_refused_naming_the_output(tmp_path: Path) -> None:
    """A writer's own check (a line break in a TRC or CSV name) says which output it refused,
    and leaves nothing there."""
    import re

    m = rankfill.Motion(np.zeros((3, 1, 3)), ["a\nb"], 100.0, units="mm")
    for ext in (".trc", ".csv"):
        out = tmp_path / f"x{ext}"
        with pytest.raises(rankfill.InputError, match=re.escape(str(out)) + ": "):
            rankfill.write(m, out)
    assert list(tmp_path.iterdir()) == []


def test_unknown_reader_and_writer_options_are_refused_by_name(tmp_path: Path) -> None:
    m = rankfill.read(rankfill.data.SAMPLE_C3D)
    with pytest.raises(InputError, match="takes no option 'foo'"):
        rankfill.read(rankfill.data.SAMPLE_C3D, foo=1)
    with pytest.raises(InputError, match="takes no option 'foo'"):
        rankfill.write(m, tmp_path / "x.trc", foo=1)
    assert not (tmp_path / "x.trc").exists()


def test_api_values_of_the_wrong_kind_are_input_errors(tmp_path: Path) -> None:
    from rankfill.prior import Prior

    x = np.random.default_rng(0).normal(size=(6, 20))
    with pytest.raises(InputError, match="mask must be boolean"):
        rankfill.complete(x, np.full(x.shape, 0.5), method="pchip")
    with pytest.raises(InputError, match="numbers"):
        rankfill.complete([["a"]], [[True]])
    m = rankfill.read(data.SAMPLE_C3D)
    with pytest.raises(InputError, match="sigma_mm must be a number"):
        rankfill.denoise(m, sigma_mm="1")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="takes Motions"):
        Prior.build([m.positions])  # type: ignore[list-item]
    with pytest.raises(InputError, match="no such file"):
        Prior.load(tmp_path / "missing.prior")
    walk = rankfill.read(data.CMU_07_01_AMC)
    with pytest.raises(InputError, match="nope"):
        rankfill.complete_from(walk, ["root", "nope"], Prior.build([walk]))


@pytest.mark.parametrize("ext", [".trc", ".csv"])
def test_a_coordinate_beyond_any_capture_volume_is_refused_naming_frame_and_point(
    samples: dict[str, Path], ext: str, tmp_path: Path
) -> None:
    # One stray 1e308 (finite, but its square is not) made `fill` loop in LAPACK's SVD for
    # minutes, deaf to SIGTERM; a 10 m value beside it is a coordinate like any other.
    lines = _text_lines(samples, ext)
    i = _data_line(lines, ext)
    body = _edit(lines, i, lambda t: [*t[:-2], "1e308", t[-1]], ext)
    path = _variant(samples, ext, tmp_path, body.encode())
    with pytest.raises(InputError) as info:
        rankfill.read(path)
    names = rankfill.read(samples[ext]).point_names
    frame = int(lines[i].split("," if ext == ".csv" else "\t")[0])  # the file's own numbering
    assert path.name in str(info.value) and "1e+308" in str(info.value)
    assert f"frame {frame}, point {names[-1]!r}" in str(info.value)
    _cli_refuses(tmp_path, path, "beyond any capture volume")
    ten_m = _edit(lines, i, lambda t: [*t[:-2], "1e4", t[-1]], ext)
    assert rankfill.read(_variant(samples, ext, tmp_path, ten_m.encode(), "10m")).n_frames


def test_the_matrix_api_refuses_entries_beyond_any_capture_volume() -> None:
    x = np.arange(60, dtype=float).reshape(6, 10)
    x[2, 7] = -1e300
    with pytest.raises(InputError, match=r"row 2, column 7 is -1e\+300"):
        rankfill.complete(x)
    with pytest.raises(InputError, match="beyond any capture volume"):
        rankfill.denoise_matrix(x, sigma_hat=0.1)
    p = np.zeros((5, 2, 3))
    p[3, 1, 2] = 2e12
    with pytest.raises(InputError, match=r"frame 13, point 'b': z = 2e\+12"):
        rankfill.Motion(p, ["a", "b"], 100.0, first_frame=10)


def test_a_value_put_beyond_any_capture_volume_after_reading_is_not_written(
    tmp_path: Path,
) -> None:
    # A C3D writer raised OverflowError (float32) with a traceback, or wrote the sample missing.
    motion = rankfill.read(data.SAMPLE_C3D)
    motion.positions[3, 2, 1] = 1e200
    with pytest.raises(InputError, match=r"not written: frame \d+, point .*1e\+200"):
        rankfill.write(motion, tmp_path / "out.c3d")
    assert not any(tmp_path.iterdir())


def test_the_matrix_api_refuses_complex_numbers_and_infinities_without_a_mask() -> None:
    # Complex input lost its imaginary part with a numpy warning alone; an infinity without
    # a mask was taken for a missing entry and filled (a Motion refuses both).
    x = np.arange(60, dtype=float).reshape(6, 10)
    with pytest.raises(InputError, match="complex"):
        rankfill.complete(x + 1j)
    x[0, 2] = np.inf
    with pytest.raises(InputError, match=r"infinite \(first at row 0, column 2\)"):
        rankfill.complete(x)
    x[0, 2] = np.nan  # NaN is the missing entry
    assert np.isfinite(rankfill.complete(x, method="pchip").matrix).all()
