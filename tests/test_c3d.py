"""C3D reading and writing, checked against the shared data, two independent libraries, and
physical plausibility where those libraries disagree."""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

import rankfill.io as rio
from rankfill.data import SAMPLE_C3D, TENNIS_C3D, TENNIS_NAN_C3D, load_sample_c3d
from rankfill.errors import FormatError
from rankfill.io import c3d
from rankfill.io._c3d_format import dec_to_float, encode, parse, set_param
from rankfill.motion import Motion

# From shared/data/SOURCES.md: frames, points (model outputs included), rate, invalid samples %.
SOURCES = {
    "btkdata/others_561xxa01_anonym.C3D": (361, 34, 100.0, 8.0),
    "btkdata/c3d.org_sample02_pc_real.c3d": (89, 36, 50.0, 7.1),
    "btkdata/c3d.org_sample10_type-2a.c3d": (360, 25, 60.0, 69.7),
    "btkdata/c3d.org_sample13_Dance.c3d": (499, 40, 65.053, 0.0),
    "btkdata/c3d.org_sample13_golfswing.c3d": (514, 29, 107.527, 0.0),
    "btkdata/c3d.org_sample28_dynamic.C3D": (296, 34, 100.0, 35.5),
    "btkdata/others_Gait.c3d": (487, 33, 100.0, 60.2),
    "btkdata/others_FunctionalWalk.c3d": (438, 146, 120.0, 26.1),
    "btkdata/PiG_PiG_Motion-FlatFoot-Full.c3d": (315, 193, 100.0, 10.0),
    "btkdata/PiG_PiG_Motion-FlatFoot-Hole.c3d": (320, 193, 100.0, 10.5),
    "cmu_mocap_data_utilities/05_13.c3d": (1095, 330, 120.0, 0.0),
    "kineticstoolkit/kinematics_tennis_serve.c3d": (1092, 39, 50.0, 0.0),
    "kineticstoolkit/kinematics_tennis_serve_nan.c3d": (1092, 39, 50.0, 0.3),
    "kineticstoolkit/c3d_sample.c3d": (675, 22, 100.0, 51.6),
    "numediart_mocaprecovery/03_rolling.c3d": (2305, 68, 175.0, 22.9),
    "numediart_mocaprecovery/85_02.c3d": (810, 41, 120.0, 0.0),
    "numediart_mocaprecovery/135_02.c3d": (5202, 41, 120.0, 0.0),
    "numediart_mocaprecovery/HDM_mm_01-02_03_120.c3d": (3990, 44, 120.0, 0.0),
    "pycgm/Movement_trial.c3d": (323, 239, 120.0, 3.5),
}
#: SOURCES.md rounds PiG Full's 6048 invalid of 315 x 193 samples (9.948%) to "10.0%"; ezc3d,
#: py-c3d and rankfill all count 6048.
SOURCES_FIXED = {"btkdata/PiG_PiG_Motion-FlatFoot-Full.c3d": 100 * 6048 / (315 * 193)}
#: The files where ezc3d 1.7.2 and py-c3d 0.6.0 give different data.
DISAGREE = ["btkdata/c3d.org_sample28_dynamic.C3D", "btkdata/others_561xxa01_anonym.C3D"]


def _c3d_dir(shared_data: Path) -> Path:
    d = shared_data / "c3d"
    if not d.is_dir():
        pytest.skip("no shared C3D data")
    return d


def _ezc3d_points(path: Path) -> np.ndarray:
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d(str(path))
    pts = c["data"]["points"][:3].transpose(2, 1, 0).copy()
    res = c["data"]["meta_points"]["residuals"][0].T
    bad = np.isnan(pts).any(axis=2) | (pts == 0).all(axis=2) | (res < 0)
    pts[bad] = np.nan
    return pts


def _pyc3d_points(path: Path) -> np.ndarray:
    pyc3d = pytest.importorskip("c3d")
    with open(path, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        frames = np.array([p for _, p, _ in pyc3d.Reader(handle).read_frames()], dtype=float)
    pts = frames[..., :3].copy()
    pts[(frames[..., 3] < 0) | (pts == 0).all(axis=2)] = np.nan
    return pts


def _same(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    return bool(
        a.shape == b.shape
        and np.array_equal(np.isnan(a), np.isnan(b))
        and np.allclose(np.nan_to_num(a), np.nan_to_num(b), atol=atol, rtol=0)
    )


def _median_step_mm(m: Motion) -> float:
    step = np.linalg.norm(np.diff(m.positions, axis=0), axis=2)
    return float(np.nanmedian(step)) * (1000.0 if m.units == "m" else 1.0)


def _most_rigid_pair_std(pos: np.ndarray) -> float:
    """Smallest std over time of a marker-pair distance (a rigid cluster keeps it ~constant)."""
    best = np.inf
    for i in range(pos.shape[1]):
        d = np.linalg.norm(pos[:, i + 1 :] - pos[:, i : i + 1], axis=2)
        ok = np.isfinite(d).sum(axis=0) > 50
        if ok.any():
            stds = np.nanstd(d[:, ok], axis=0)
            stds = stds[np.nanmean(d[:, ok], axis=0) > 20]  # not the same marker twice
            if stds.size:
                best = min(best, float(stds.min()))
    return best


# --------------------------------------------------------------------------- every shared file
@pytest.mark.parametrize("rel", sorted(SOURCES))
def test_shared_file_matches_sources(shared_data: Path, rel: str) -> None:
    path = _c3d_dir(shared_data) / rel
    if not path.exists():
        pytest.skip(f"{rel} absent")
    frames, points, rate, missing_pct = SOURCES[rel]
    missing_pct = SOURCES_FIXED.get(rel, missing_pct)
    m = c3d.read(path, model_outputs=True)
    assert (m.n_frames, m.n_points) == (frames, points)
    assert m.frame_rate == pytest.approx(rate, abs=1e-3)
    assert 100 * m.missing.mean() == pytest.approx(missing_pct, abs=0.05)
    assert all(name == name.strip() and name for name in m.point_names)
    assert m.units in ("mm", "m")
    # Markers move at walking/dancing speeds: a misread data section jumps metres per frame.
    assert 0.5 < _median_step_mm(m) < 50


def test_model_outputs_are_written_back_bit_for_bit(shared_data: Path, tmp_path: Path) -> None:
    """A model output of (0, 0, 0) with word 0 (Vicon's zero power) was written back with word
    -1, missing to every reader, though rankfill never touches model outputs (an audit:
    BTKData's sub_labels, 1062 samples of its powers, with nothing filled)."""
    from rankfill.io._c3d_format import encode, parse

    path = _c3d_dir(shared_data) / "btkdata/PiG_PiG_Motion-FlatFoot-Full.c3d"
    if not path.exists():
        pytest.skip(f"{path} absent")
    raw = rio.read(path).source.raw
    outputs = [i for i, n in enumerate(c3d._labels(raw)) if n in c3d._model_output_labels(raw)]
    raw.points[10:40, outputs[0]] = (0.0, 0.0, 0.0, 0.0)  # computed, and zero
    zeroed = tmp_path / "zero_power.c3d"
    zeroed.write_bytes(bytes(encode(raw)))
    take = rio.read(zeroed)
    written = rio.write(take, tmp_path / "out.c3d")
    back = parse(Path(written).read_bytes())
    np.testing.assert_array_equal(
        back.points[:, outputs], parse(zeroed.read_bytes()).points[:, outputs]
    )
    # ... and read as the source reads them, model outputs asked for
    np.testing.assert_array_equal(
        c3d.read(written, model_outputs=True).missing, c3d.read(zeroed, model_outputs=True).missing
    )


def test_markers_only_by_default(shared_data: Path) -> None:
    path = _c3d_dir(shared_data) / "btkdata/PiG_PiG_Motion-FlatFoot-Full.c3d"
    full = c3d.read(path, model_outputs=True)
    markers = rio.read(path)
    raw = markers.source.raw
    outputs = set()
    for key in c3d.MODEL_OUTPUT_PARAMS:
        prm = raw.param("POINT", key)
        if prm is not None:
            outputs.update(prm.strings())
    assert outputs and not outputs & set(markers.point_names)
    assert markers.n_points == full.n_points - len(outputs & set(full.point_names))
    assert "LASI" in markers.point_names and "LHipAngles" in full.point_names
    idx = [full.point_names.index(n) for n in markers.point_names]
    assert _same(markers.positions, full.positions[:, idx], 0)


def test_agrees_with_ezc3d_where_it_reads_right(shared_data: Path) -> None:
    d = _c3d_dir(shared_data)
    for rel in SOURCES:
        if rel in DISAGREE or "sample13" in rel:
            continue
        m = c3d.read(d / rel, model_outputs=True)
        assert _same(m.positions, _ezc3d_points(d / rel), 1e-9), rel


def test_agrees_with_pyc3d_on_small_files(shared_data: Path) -> None:
    d = _c3d_dir(shared_data)
    # DEC files (sample10, Gait): py-c3d rounds through float32, so a small tolerance.
    for rel in ["btkdata/c3d.org_sample10_type-2a.c3d", "btkdata/c3d.org_sample13_Dance.c3d"]:
        m = c3d.read(d / rel, model_outputs=True)
        assert _same(m.positions, _pyc3d_points(d / rel), 1e-3), rel


def test_library_failures_are_read(shared_data: Path) -> None:
    d = _c3d_dir(shared_data)
    ezc3d = pytest.importorskip("ezc3d")
    pyc3d = pytest.importorskip("c3d")
    dance = d / "btkdata/c3d.org_sample13_Dance.c3d"
    with pytest.raises(ValueError):  # ANALOG:OFFSET stored as floats
        ezc3d.c3d(str(dance))
    assert _same(c3d.read(dance).positions, _pyc3d_points(dance), 1e-9)
    cmu = d / "cmu_mocap_data_utilities/05_13.c3d"
    with open(cmu, "rb") as handle, pytest.raises(AssertionError):  # ANALOG:RATE, no channel
        pyc3d.Reader(handle)
    assert _same(c3d.read(cmu).positions, _ezc3d_points(cmu), 1e-9)


@pytest.mark.parametrize("rel", DISAGREE)
def test_disagreement_resolved(shared_data: Path, rel: str) -> None:
    """ezc3d and py-c3d disagree; the raw bytes and the physics say py-c3d (and we) are right.

    The files are floating point (header scale -1.0, no POINT:SCALE parameter) with analog
    channels but no ANALOG:RATE; ezc3d then skips the analog words of each frame record, so
    frame 0 matches but every later frame is read from a shifted offset.
    """
    path = _c3d_dir(shared_data) / rel
    raw = Path(path).read_bytes()
    assert struct.unpack("<f", raw[12:16])[0] == -1.0  # header: float data
    m = c3d.read(path)
    assert m.source.raw.param("POINT", "SCALE") is None
    assert m.source.raw.param("ANALOG", "RATE") is None
    assert m.source.analog.shape[1] == struct.unpack("<H", raw[4:6])[0] > 0
    ez, pyc = _ezc3d_points(path), _pyc3d_points(path)
    assert _same(m.positions, pyc, 1e-9)
    assert _same(m.positions[:1], ez[:1], 1e-9) and not _same(m.positions, ez, 1.0)
    # Physics: ours moves ~1 m/s with rigid marker pairs; ezc3d's jumps ~1.3 m per frame.
    assert (
        _median_step_mm(m)
        < 20
        < 500
        < float(np.nanmedian(np.linalg.norm(np.diff(ez, axis=0), axis=2)))
    )
    assert _most_rigid_pair_std(m.positions) < 2.0 < 100 < _most_rigid_pair_std(ez)


def test_dec_float_decoding() -> None:
    # DEC F_floating: 1.0 is 0x4080 0x0000, -2.5 is 0xC120 0x0000 (little-endian words).
    buf = bytes([0x80, 0x40, 0, 0, 0x20, 0xC1, 0, 0, 0, 0, 0, 0])
    assert dec_to_float(buf).tolist() == [1.0, -2.5, 0.0]


def test_tennis_pair_identical_where_valid() -> None:
    gaps, full = c3d.read(TENNIS_NAN_C3D), c3d.read(TENNIS_C3D)
    assert gaps.point_names == full.point_names and gaps.units == "m"
    valid = ~gaps.missing
    assert np.array_equal(gaps.positions[valid], full.positions[valid])
    assert not full.missing.any()
    gappy = [gaps.point_names[j] for j in np.flatnonzero(gaps.missing.any(axis=0))]
    assert gappy == ["Derrick:RSHO"]


def test_bundled_sample() -> None:
    m = load_sample_c3d()
    assert (m.n_frames, m.n_points, m.frame_rate, m.units) == (89, 36, 50.0, "mm")
    assert 100 * m.missing.mean() == pytest.approx(7.1, abs=0.05)
    assert m.source_path == SAMPLE_C3D


# --------------------------------------------------------------------------- writing
def _fake_fill(m: Motion) -> Motion:
    """Fill every gap of observed points with a constant, marked filled; delete a new gap."""
    pos = m.positions.copy()
    gap = m.missing & ~m.missing.all(axis=0)
    pos[gap] = 123.0
    best = int(np.argmax((~m.missing).sum(axis=0)))
    pos[3:9, best] = np.nan
    filled = m.filled | gap
    filled[3:9, best] = False
    return m.replace(positions=pos, filled=filled)


@pytest.mark.parametrize(
    "rel",
    [
        "btkdata/c3d.org_sample10_type-2a.c3d",  # DEC, integer storage
        "btkdata/others_FunctionalWalk.c3d",  # model outputs, residuals, events
        "btkdata/c3d.org_sample28_dynamic.C3D",  # analog without ANALOG:RATE
        "cmu_mocap_data_utilities/05_13.c3d",  # LABELS2
    ],
)
def test_round_trip_keeps_the_file(shared_data: Path, tmp_path: Path, rel: str) -> None:
    src = _c3d_dir(shared_data) / rel
    m = c3d.read(src)
    filled = _fake_fill(m)
    assert filled.missing.sum() >= 6
    out = rio.write(filled, tmp_path / "out.c3d")
    back = c3d.read(out)
    assert back.point_names == m.point_names and back.frame_rate == m.frame_rate
    assert np.array_equal(back.missing, filled.missing)
    assert np.array_equal(back.filled, filled.filled)
    a, b = m.source, back.source
    # The source's storage is kept: an integer file's measured samples are the same words,
    # its filled ones are rounded to the scale; a float file's are float32.
    assert b.raw.is_float == a.raw.is_float
    measured = ~filled.missing & ~filled.filled
    if a.raw.is_float:
        assert _same(back.positions, filled.positions, 1e-6 * np.nanmax(np.abs(m.positions)))
        assert np.array_equal(b.analog, a.analog.astype(np.float32))
    else:
        assert np.array_equal(back.positions[measured], filled.positions[measured])
        assert _same(back.positions, filled.positions, abs(a.raw.header.scale) / 2 + 1e-9)
        assert np.array_equal(b.analog, a.analog)
    others = np.setdiff1d(np.arange(a.raw.points.shape[1]), a.point_index)
    assert np.allclose(
        b.raw.points[:, others], a.raw.points[:, others].astype(np.float32), equal_nan=True
    )
    assert b.labels == a.labels and list(b.raw.groups) == [*a.raw.groups, c3d.PROVENANCE_GROUP]
    assert b.raw.header.event_times == pytest.approx(a.raw.header.event_times)
    # An independent reader agrees with what we wrote, filled marks included (word 0).
    ez = _ezc3d_points(out)
    assert _same(back.positions, ez[:, b.point_index], 1e-9)


def test_integer_file_too_far_for_its_scale_is_written_as_floats(
    shared_data: Path, tmp_path: Path
) -> None:
    src = _c3d_dir(shared_data) / "btkdata/others_Gait.c3d"
    if not src.exists():
        pytest.skip("others_Gait.c3d absent")
    m = c3d.read(src)
    assert not m.source.raw.is_float
    far = _fake_fill(m)
    pos, gap = far.positions.copy(), far.filled & ~m.filled
    pos[np.argwhere(gap)[0][0], np.argwhere(gap)[0][1]] = 40_000 * abs(m.source.raw.header.scale)
    far = far.replace(positions=pos)
    with pytest.warns(UserWarning, match="does not fit"):
        out = rio.write(far, tmp_path / "far.c3d")
    back = c3d.read(out)
    assert back.source.raw.is_float
    assert _same(back.positions, far.positions, 1e-6 * np.nanmax(np.abs(far.positions)))


def test_filled_marking_seen_by_ezc3d(tmp_path: Path) -> None:
    ezc3d = pytest.importorskip("ezc3d")
    m = _fake_fill(c3d.read(SAMPLE_C3D))
    out = rio.write(m, tmp_path / "filled.c3d")
    c = ezc3d.c3d(str(out))
    res = c["data"]["meta_points"]["residuals"][0].T
    cams = c["data"]["meta_points"]["camera_masks"].transpose(2, 1, 0)
    assert (res[m.missing] < 0).all()
    assert (res[m.filled] == 0).all() and not cams[m.filled].any()
    measured = ~m.missing & ~m.filled
    assert (res[measured] > 0).all()


def test_write_without_source(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    pos = rng.normal(0, 500, (40, 300, 3))
    pos[rng.random((40, 300)) < 0.1] = np.nan
    filled = ~np.isnan(pos).any(axis=2) & (rng.random((40, 300)) < 0.1)
    names = [f"M{i:03d}" for i in range(300)]  # > 255: needs LABELS2
    m = Motion(pos, names, 75.0, "m", filled=filled)
    out = rio.write(m, tmp_path / "plain.c3d")
    back = c3d.read(out)
    assert back.point_names == names and back.units == "m" and back.frame_rate == 75.0
    assert np.array_equal(back.filled, filled) and np.array_equal(back.missing, m.missing)
    assert _same(back.positions, m.positions.astype(np.float32), 1e-9)
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d(str(out))
    labels = (
        c["parameters"]["POINT"]["LABELS"]["value"] + c["parameters"]["POINT"]["LABELS2"]["value"]
    )
    assert [s.strip() for s in labels] == names
    assert _same(back.positions, _ezc3d_points(out), 1e-9)


def test_write_after_unit_change_keeps_file_units(tmp_path: Path) -> None:
    m = c3d.read(SAMPLE_C3D)
    in_m = rio.read(SAMPLE_C3D, units="m")
    assert in_m.units == "m" and _same(in_m.positions * 1000, m.positions, 1e-9)
    back = c3d.read(rio.write(in_m, tmp_path / "m.c3d"))
    assert back.units == "mm"
    assert _same(back.positions, m.positions, 1e-3)


def test_write_refuses_input(tmp_path: Path) -> None:
    src = tmp_path / "in.c3d"
    src.write_bytes(SAMPLE_C3D.read_bytes())
    m = rio.read(src)
    with pytest.raises(Exception, match="refusing to overwrite"):
        rio.write(m, src)
    assert src.read_bytes() == SAMPLE_C3D.read_bytes()


# --------------------------------------------------------------------------- bad files
def _bad(tmp_path: Path, data: bytes) -> FormatError:
    p = tmp_path / "bad.c3d"
    p.write_bytes(data)
    with pytest.raises(FormatError) as info:
        c3d.read(p)
    assert "bad.c3d" in str(info.value)
    return info.value


def test_bad_files(tmp_path: Path) -> None:
    good = SAMPLE_C3D.read_bytes()
    assert "empty" in _bad(tmp_path, b"").message
    _bad(tmp_path, good[:300])
    _bad(tmp_path, b"\x02\x51" + good[2:])  # wrong magic
    _bad(tmp_path, bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)))
    err = _bad(tmp_path, good[: len(good) - 5000])
    assert err.frame is not None and 0 < err.frame < 89
    lie = bytearray(good)
    struct.pack_into("<H", lie, 8, 60000)  # last frame far past the data
    # POINT:FRAMES (89) fills the data section: read by it, with a warning.
    (tmp_path / "lie.c3d").write_bytes(bytes(lie))
    with pytest.warns(UserWarning, match="POINT:FRAMES"):
        assert rio.read(tmp_path / "lie.c3d").n_frames == 89
    struct.pack_into("<H", lie, 8, 60000)
    struct.pack_into("<H", lie, 6, 1)
    cut = bytes(lie[: len(lie) - 5000])  # and with the data cut short: neither count fits
    assert _bad(tmp_path, cut).frame is not None
    lie = bytearray(good)
    lie[0] = 200  # parameter block past the end
    _bad(tmp_path, bytes(lie))


def _with_rates(tmp_path: Path, point_rate: float, header_rate: float) -> Path:
    """A small C3D written by rankfill, with POINT:RATE and the header rate overwritten."""
    m = Motion(np.arange(36.0).reshape(4, 3, 3), ["a", "b", "c"], 60.0)
    path = tmp_path / "rate.c3d"
    c3d.write(m, path)
    data = bytearray(path.read_bytes())
    sixty = struct.pack("<f", 60.0)
    # The header's rate sits at byte 20; the parameter section's only other 60.0 is POINT:RATE
    # (the analog rate of a file without analog channels is written as 60.0 too: set both).
    assert data[20:24] == sixty
    struct.pack_into("<f", data, 20, header_rate)
    start = 512
    while (at := data.find(sixty, start)) != -1 and at < 512 * data[0]:
        struct.pack_into("<f", data, at, point_rate)
        start = at + 4
    path.write_bytes(bytes(data))
    return path


def test_point_rate_no_capture_has_falls_back_to_the_header(tmp_path: Path) -> None:
    # Fuzzing: POINT:RATE 1e30 was taken as is and failed in Motion without naming the file.
    assert c3d.read(_with_rates(tmp_path, 1e30, 60.0)).frame_rate == 60.0


@pytest.mark.parametrize("rate", [1e30, 1e-30, float("nan")])
def test_no_usable_rate_names_the_file(tmp_path: Path, rate: float) -> None:
    path = _with_rates(tmp_path, rate, rate)
    with pytest.raises(FormatError, match="no usable frame rate") as info:
        rio.read(path)
    assert str(path) in str(info.value)


def test_scale_signs_that_disagree_are_settled_by_the_data_size(tmp_path: Path) -> None:
    # Fuzzing: a positive POINT:SCALE in a float file (header scale negative) read the floats'
    # bytes as 16-bit integers times the scale: 1e30-sized coordinates and no word about it.
    data = bytearray(SAMPLE_C3D.read_bytes())
    good = c3d.read(SAMPLE_C3D)
    header_scale = struct.unpack_from("<f", data, 12)[0]
    assert header_scale < 0
    param_block_end = data[0] * 512 + 512 * data[(data[0] - 1) * 512 + 2]
    at = data.find(struct.pack("<f", header_scale), 512, param_block_end)
    assert at > 0
    struct.pack_into("<f", data, at, 1e30)
    path = tmp_path / "lying_scale.c3d"
    path.write_bytes(bytes(data))
    with pytest.warns(UserWarning, match="disagree on integer or float") as record:
        m = rio.read(path)
    assert str(path) in str(record[0].message)
    np.testing.assert_array_equal(m.positions, good.positions)


def test_counts_that_use_a_fraction_of_the_data_warn(tmp_path: Path) -> None:
    # Fuzzing: a header last frame of 1 read 1 frame of the 89 without a word (a POINT:USED of
    # 1 likewise cut the frames' bytes into one-point frames), then with a warning.
    data = bytearray(SAMPLE_C3D.read_bytes())
    struct.pack_into("<H", data, 8, 1)
    path = tmp_path / "lying_count.c3d"
    path.write_bytes(bytes(data))
    # Now POINT:FRAMES, which fills the data section, is what is read, with a warning.
    with pytest.warns(UserWarning, match="POINT:FRAMES") as record:
        m = rio.read(path)
    assert str(path) in str(record[0].message)
    assert m.n_frames == 89


def test_valid_files_leave_less_than_a_block(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for path in (SAMPLE_C3D, TENNIS_C3D, TENNIS_NAN_C3D):
            c3d.read(path)


def _point_labels_record(data: bytes) -> int:
    """Byte position of POINT:LABELS's record in a little-endian file's parameter section."""
    return _param_record(data, b"POINT", b"LABELS")


def _param_record(data: bytes, group: bytes, param: bytes) -> int:
    """Byte position of ``group:param``'s record in a little-endian file's parameter section."""
    start = (data[0] - 1) * 512
    end = start + 512 * data[start + 2]
    group_id = None
    pos = start + 4
    while pos < end:
        n = abs(struct.unpack_from("b", data, pos)[0])
        gid = struct.unpack_from("b", data, pos + 1)[0]
        name = data[pos + 2 : pos + 2 + n]
        if gid < 0 and name == group:
            group_id = -gid
        if gid == group_id and name == param:
            return pos
        pos += 2 + n + struct.unpack_from("<H", data, pos + 2 + n)[0]
    raise AssertionError(f"no {group!r}:{param!r} record")


def test_a_parameter_larger_than_its_record_is_refused_where_read_else_cut(
    tmp_path: Path,
) -> None:
    # POINT:LABELS of dimensions 255 x 255 in a record of 300 bytes gave a 253-character first
    # label and a second one of control bytes, silently. BTKData's badParameterOffset.c3d has
    # an ANALOG:UNITS of 4 x 32 in a record of 4 bytes: not read by rankfill, and cut.
    good = c3d.read(SAMPLE_C3D)
    for param, refused in ((b"LABELS", True), (b"DESCRIPTIONS", False)):
        data = bytearray(SAMPLE_C3D.read_bytes())
        dims = _param_record(data, b"POINT", param) + 2 + len(param) + 2 + 2
        assert data[dims - 1] == 2  # a 2-D char parameter
        data[dims : dims + 2] = bytes([255, 255])
        path = tmp_path / f"{param.decode()}_overrun.c3d"
        path.write_bytes(bytes(data))
        if refused:
            with pytest.raises(FormatError, match="POINT:LABELS declares dimensions 255x255"):
                rio.read(path)
            continue
        with pytest.warns(UserWarning, match="POINT:DESCRIPTIONS declares .* cut to 255x"):
            m = rio.read(path)
        assert m.point_names == good.point_names
        np.testing.assert_array_equal(m.positions, good.positions)


def test_a_parameter_offset_past_the_section_is_followed_by_the_records_own_length(
    tmp_path: Path,
) -> None:
    # c3d.org's SGI samples (sample02 sgi_int/sgi_real) store POINT:LABELS with an offset of
    # 16129 in an 11-block parameter section: the records after it were read from the data.
    data = bytearray(SAMPLE_C3D.read_bytes())
    good = c3d.read(SAMPLE_C3D)
    at = _point_labels_record(data)
    struct.pack_into("<H", data, at + 2 + 6, 16129)
    path = tmp_path / "labels_offset.c3d"
    path.write_bytes(bytes(data))
    want = {(g, k) for g, grp in parse(SAMPLE_C3D.read_bytes()).groups.items() for k in grp.params}
    assert {(g, k) for g, grp in parse(bytes(data)).groups.items() for k in grp.params} == want
    m = rio.read(path)
    assert m.point_names == good.point_names
    assert m.frame_rate == good.frame_rate
    np.testing.assert_array_equal(m.positions, good.positions)


def test_an_empty_parameter_section_is_read_from_the_header(tmp_path: Path) -> None:
    # c3d.org's PhaseSpace sample (sample20) has a parameter section of zero blocks: the
    # header alone gives the points, scale, rate and data start (py-c3d reads it so).
    truth = np.arange(60.0).reshape(5, 4, 3) + 1.0
    truth[2, 1] = np.nan
    path = tmp_path / "full.c3d"
    c3d.write(Motion(truth, ["a", "b", "c", "d"], 30.0, units="mm"), path)
    data = bytearray(path.read_bytes())
    start = (data[0] - 1) * 512
    blocks = data[start + 2]
    data[start + 2] = 0
    data[start + 4 : start + 512 * blocks] = bytes(512 * blocks - 4)
    empty = tmp_path / "header_only.c3d"
    empty.write_bytes(bytes(data))
    with pytest.warns(UserWarning, match="parameter section is empty") as record:
        m = rio.read(empty)
    assert str(empty) in str(record[0].message)
    assert m.point_names == ["POINT1", "POINT2", "POINT3", "POINT4"]
    assert (m.frame_rate, m.units) == (30.0, "mm")
    np.testing.assert_array_equal(m.positions, truth)
    # A section that says it has blocks but holds nothing is damaged: refused, not guessed.
    data[start + 2] = blocks
    damaged = tmp_path / "damaged.c3d"
    damaged.write_bytes(bytes(data))
    with pytest.raises(FormatError, match="no POINT group"):
        rio.read(damaged)


@pytest.mark.parametrize(("stored", "units"), [("mete", "m"), ("millim", "mm"), ("cent", "cm")])
def test_a_unit_cut_to_its_field_is_read(tmp_path: Path, stored: str, units: str) -> None:
    # c3d.org's force-plate samples (sample15 FP1/FP2) store POINT:UNITS as 'mete'.
    raw = parse(SAMPLE_C3D.read_bytes())
    set_param(raw.groups["POINT"], "UNITS", stored)
    path = tmp_path / "units.c3d"
    path.write_bytes(bytes(encode(raw)))
    assert rio.read(path).units == units


@pytest.mark.parametrize("stored", ["me", "mi", "furlong"])
def test_a_unit_that_names_no_one_length_is_refused(tmp_path: Path, stored: str) -> None:
    raw = parse(SAMPLE_C3D.read_bytes())
    set_param(raw.groups["POINT"], "UNITS", stored)
    path = tmp_path / "units.c3d"
    path.write_bytes(bytes(encode(raw)))
    with pytest.raises(FormatError, match="not a length unit"):
        rio.read(path)
