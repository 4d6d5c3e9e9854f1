"""C3D round trips that must lose nothing: every frame, analog channel, parameter and label,
first frames other than 1, crops, measured zeros and rankfill's provenance group; checked with
ezc3d and py-c3d, two readers independent of rankfill's own."""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

import rankfill
import rankfill.io as rio
from rankfill.data import SAMPLE_C3D
from rankfill.io import _c3d_format as fmt
from rankfill.io import c3d
from rankfill.motion import Motion
from test_c3d import DISAGREE, SOURCES, _c3d_dir, _ezc3d_points, _same

#: ezc3d 1.7.2 refuses these (ANALOG:OFFSET stored as floats).
EZC3D_REFUSES = ("c3d.org_sample13_Dance.c3d", "c3d.org_sample13_golfswing.c3d")
#: py-c3d 0.6.0 refuses 05_13 (ANALOG:RATE with no analog channel). In the sample13 files it
#: finds only the POINT group; the rewritten files give it every group, and it then fails on
#: their ANALOG:OFFSET, stored as floats (as in the source), which it reads as 16-bit integers.
PYC3D_REFUSES = ("05_13.c3d", *EZC3D_REFUSES)
#: Parameters the writer sets itself (counts, pointers, float storage, the rate it must state).
REWRITTEN = {("POINT", "DATA_START"), ("POINT", "SCALE"), ("POINT", "FRAMES"), ("ANALOG", "RATE")}


def _ezc3d(path: Path) -> dict:
    ezc3d = pytest.importorskip("ezc3d")
    return ezc3d.c3d(str(path))


def _pyc3d(path: Path) -> tuple[np.ndarray, np.ndarray, list[str], int]:
    pyc3d = pytest.importorskip("c3d")
    with open(path, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = pyc3d.Reader(handle)
        labels = [s.strip() for s in reader.point_labels]
        first = reader.first_frame
        pts, ana = [], []
        for _, p, a in reader.read_frames():
            pts.append(p)
            ana.append(a)
    return np.array(pts, float), np.array(ana, float), labels, first


def _params(c: dict) -> dict[tuple[str, str], object]:
    out = {}
    for g, grp in c["parameters"].items():
        for name, prm in grp.items():
            if name != "__METADATA__":
                out[(g, name)] = prm["value"]
    return out


def _equal_values(a: object, b: object) -> bool:
    if isinstance(a, list) or isinstance(b, list):
        return [str(v).strip() for v in list(a)] == [str(v).strip() for v in list(b)]
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return x.shape == y.shape and np.allclose(x, y, rtol=1e-6, atol=1e-6, equal_nan=True)


@pytest.mark.parametrize("rel", sorted(SOURCES))
def test_round_trip_loses_nothing(shared_data: Path, tmp_path: Path, rel: str) -> None:
    src = _c3d_dir(shared_data) / rel
    if not src.exists():
        pytest.skip(f"{rel} absent")
    m = rio.read(src)
    out = rio.write(m, tmp_path / "out.c3d")
    back = rio.read(out)
    assert back.n_frames == m.n_frames and back.first_frame == m.first_frame
    assert back.point_names == m.point_names
    assert np.array_equal(back.missing, m.missing)
    name = src.name
    if name not in EZC3D_REFUSES:
        a, b = _ezc3d(src), _ezc3d(out)
        assert b["header"]["points"]["first_frame"] == a["header"]["points"]["first_frame"]
        assert b["data"]["points"].shape == a["data"]["points"].shape
        n_samples, n_channels = m.source.analog.shape
        if n_channels:
            assert b["data"]["analogs"].shape == (1, n_channels, n_samples)
        pa, pb = _params(a), _params(b)
        assert set(pa) - {("ANALOG", "RATE")} <= set(pb)
        # Without ANALOG:RATE ezc3d reads those sources' ANALOG:USED as 0 (see test_c3d.py).
        skip = REWRITTEN | ({("ANALOG", "USED")} if rel in DISAGREE else set())
        changed = [k for k in pa if k not in skip and not _equal_values(pa[k], pb[k])]
        assert not changed, changed
        assert pb[("RANKFILL", "SOFTWARE")] == ["rankfill"]
        if rel not in DISAGREE:  # ezc3d misreads those sources' data section (test_c3d.py)
            assert np.allclose(b["data"]["analogs"], a["data"]["analogs"], rtol=1e-6, atol=1e-6)
            # Every point (model outputs too), to float32 precision of the largest coordinate.
            peak = max(1.0, float(np.nanmax(np.abs(c3d.read(src, model_outputs=True).positions))))
            assert _same(_ezc3d_points(out), _ezc3d_points(src), 1e-6 * peak)
    if name not in PYC3D_REFUSES:
        p_pts, p_ana, p_lab, p_first = _pyc3d(src)
        q_pts, q_ana, q_lab, q_first = _pyc3d(out)
        assert q_lab == p_lab and q_first == p_first
        assert q_pts.shape == p_pts.shape and q_ana.shape == p_ana.shape
        assert np.allclose(q_ana, p_ana, rtol=1e-5, atol=1e-5)


def _with_first_frame(tmp_path: Path, first: int) -> Path:
    data = bytearray(SAMPLE_C3D.read_bytes())
    n = struct.unpack_from("<H", data, 8)[0] - struct.unpack_from("<H", data, 6)[0] + 1
    struct.pack_into("<HH", data, 6, first, first + n - 1)
    path = tmp_path / f"first{first}.c3d"
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("first", [0, 1, 695])
def test_first_frame_kept_and_no_frame_lost(tmp_path: Path, first: int) -> None:
    path = _with_first_frame(tmp_path, first)
    m = rio.read(path)
    assert m.n_frames == 89 and m.first_frame == first
    out = rio.write(m, tmp_path / "out.c3d")
    back = rio.read(out)
    assert back.n_frames == 89 and back.first_frame == first
    assert np.array_equal(back.missing, m.missing)
    c = _ezc3d(out)
    assert c["data"]["points"].shape[2] == 89
    assert c["header"]["points"]["last_frame"] - c["header"]["points"]["first_frame"] == 88


def test_crop_keeps_analog_and_force_plates(shared_data: Path, tmp_path: Path) -> None:
    path = _c3d_dir(shared_data) / "btkdata/others_Gait.c3d"
    m = rio.read(path)
    crop = m.select_frames(140, 320)
    assert crop.first_frame == m.first_frame + 140
    out = rankfill.write(rankfill.fill(crop), tmp_path / "crop.c3d")
    a, b = _ezc3d(path), _ezc3d(out)
    ratio = m.source.raw.analog.shape[1]
    assert b["data"]["analogs"].shape == (1, 28, 180 * ratio)
    assert np.allclose(
        b["data"]["analogs"], a["data"]["analogs"][:, :, 140 * ratio : 320 * ratio], atol=1e-6
    )
    for key in ("USED", "CHANNEL", "CORNERS", "ORIGIN", "TYPE"):
        assert _equal_values(
            a["parameters"]["FORCE_PLATFORM"][key]["value"],
            b["parameters"]["FORCE_PLATFORM"][key]["value"],
        ), key
    assert b["parameters"]["FORCE_PLATFORM"]["USED"]["value"][0] > 0
    assert b["header"]["points"]["first_frame"] == a["header"]["points"]["first_frame"] + 140
    assert np.allclose(_ezc3d_points(out), _ezc3d_points(path)[140:320], atol=1e-3, equal_nan=True)
    back = rio.read(out)
    assert back.first_frame == crop.first_frame and back.n_frames == 180


def test_crop_moves_vicon_trial_fields(shared_data: Path, tmp_path: Path) -> None:
    path = _c3d_dir(shared_data) / "pycgm/Movement_trial.c3d"
    m = rio.read(path)
    assert m.first_frame == 695
    out = rio.write(m.select_frames(10, 60), tmp_path / "crop.c3d")
    c = _ezc3d(out)
    assert list(c["parameters"]["TRIAL"]["ACTUAL_START_FIELD"]["value"][:1]) == [705]
    assert list(c["parameters"]["TRIAL"]["ACTUAL_END_FIELD"]["value"][:1]) == [754]
    assert c["data"]["analogs"].shape[2] == 50 * m.source.raw.analog.shape[1]


def test_a_take_beyond_16_bit_frame_numbers_keeps_every_frame_and_its_numbers(
    tmp_path: Path,
) -> None:
    # POINT:FRAMES and the header hold 16 bits. A longer take wrote a float FRAMES, which
    # ezc3d refuses, and a first frame above 65535 was cut to 65535 without a word.
    rng = np.random.default_rng(0)
    long = Motion(rng.normal(0, 100, (70_000, 2, 3)), ["A", "B"], 200.0, "mm")
    out = rio.write(long, tmp_path / "long.c3d")
    raw = fmt.parse(out.read_bytes())
    frames = raw.groups["POINT"].params["FRAMES"]
    assert frames.type == 2 and frames.unsigned() == 65535
    assert raw.groups["POINT"].params["LONG_FRAMES"].number() == 70_000
    assert fmt.trial_field(raw.groups, "ACTUAL_END_FIELD") == 70_000
    back = rio.read(out)
    assert back.n_frames == 70_000 and back.first_frame == 1
    assert np.allclose(back.positions, long.positions, atol=1e-3)
    c = _ezc3d(out)
    assert c["data"]["points"].shape[2] == 70_000
    # Cropped to fewer frames, nothing stale is left to say 70 000.
    short = rio.write(back.select_frames(100, 400), tmp_path / "short.c3d")
    assert rio.read(short).n_frames == 300 and rio.read(short).first_frame == 101

    late = Motion(rng.normal(0, 100, (20, 2, 3)), ["A", "B"], 100.0, "mm", first_frame=70_000)
    out = rio.write(late, tmp_path / "late.c3d")
    again = rio.read(out)
    assert again.first_frame == 70_000 and again.n_frames == 20
    assert struct.unpack_from("<HH", out.read_bytes(), 6) == (65535, 65535)
    trial = _ezc3d(out)["parameters"]["TRIAL"]
    assert list(trial["ACTUAL_START_FIELD"]["value"]) == [70_000 & 0xFFFF, 1]
    assert list(trial["ACTUAL_END_FIELD"]["value"]) == [70_019 & 0xFFFF, 1]


def test_fewer_of_more_than_255_markers_keep_each_its_description(tmp_path: Path) -> None:
    # LABELS2 and DESCRIPTIONS2 continue the lists past 255: a reduced motion rewrote the
    # labels and left all the descriptions, each then beside another marker's label.
    rng = np.random.default_rng(1)
    names = [f"M{i:03d}" for i in range(300)]
    made = rio.write(
        Motion(rng.normal(0, 100, (5, 300, 3)), names, 100.0, "mm"), tmp_path / "a.c3d"
    )
    raw = fmt.parse(made.read_bytes())
    point = raw.groups["POINT"]
    fmt.set_param(point, "DESCRIPTIONS", [f"about {n}" for n in names[:255]])
    fmt.set_param(point, "DESCRIPTIONS2", [f"about {n}" for n in names[255:]])
    src = tmp_path / "described.c3d"
    src.write_bytes(bytes(fmt.encode(raw)))
    m = rio.read(src)
    keep = list(range(0, 300, 2))
    sub = m.replace(positions=m.positions[:, keep], point_names=[names[i] for i in keep])
    e = _ezc3d(rio.write(sub, tmp_path / "fewer.c3d"))["parameters"]["POINT"]
    labels = [s.strip() for k in ("LABELS", "LABELS2") if k in e for s in e[k]["value"]]
    texts = [s.strip() for k in ("DESCRIPTIONS", "DESCRIPTIONS2") if k in e for s in e[k]["value"]]
    assert labels == [names[i] for i in keep]
    assert texts == [f"about {n}" for n in labels]


def test_analog_offsets_stored_as_floats_are_written_as_the_standards_integers(
    tmp_path: Path,
) -> None:
    # c3d.org's sample13 stores ANALOG:OFFSET and GAIN as floats (0.0, 1.0): once rewritten,
    # py-c3d read them as 16-bit words and failed ("cannot reshape array of size 16").
    raw = fmt.parse(SAMPLE_C3D.read_bytes())
    analog = raw.groups["ANALOG"]
    n = len(analog.params["OFFSET"].values)
    fmt.set_param(analog, "OFFSET", [0.0] * n)
    fmt.set_param(analog, "GAIN", [1.0] * n)
    assert analog.params["OFFSET"].type == 4
    out = tmp_path / "out.c3d"
    out.write_bytes(bytes(fmt.encode(raw)))
    back = fmt.parse(out.read_bytes()).groups["ANALOG"]
    for key, value in (("OFFSET", 0), ("GAIN", 1)):
        assert back.params[key].type == 2 and back.params[key].values.tolist() == [value] * n
    _, ana, _, _ = _pyc3d(out)
    _, ana_src, _, _ = _pyc3d(SAMPLE_C3D)
    assert ana.shape == ana_src.shape  # (the values: the offsets were changed above)
    # A float offset that is not a whole number is written as it is.
    fmt.set_param(analog, "OFFSET", [0.5] * n)
    out.write_bytes(bytes(fmt.encode(raw)))
    assert fmt.parse(out.read_bytes()).groups["ANALOG"].params["OFFSET"].type == 4


def test_replace_with_fewer_points() -> None:
    m = c3d.read(SAMPLE_C3D)
    filled = m.filled.copy()
    filled[5:9, 3] = True
    m = m.replace(filled=filled)
    names = m.point_names[:5]
    sub = m.replace(positions=m.positions[:, :5], point_names=names)
    assert sub.n_points == 5 and sub.point_names == names
    assert np.array_equal(sub.filled, filled[:, :5])
    picked = [m.point_names[7], m.point_names[3]]
    other = m.replace(positions=m.positions[:, [7, 3]], point_names=picked)
    assert np.array_equal(other.filled, filled[:, [7, 3]])


def test_measured_zero_stays_measured(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    pos = rng.normal(0, 100, (30, 4, 3))
    pos[7, 2] = 0.0  # a real measurement exactly at the origin
    pos[10:14, 1] = np.nan
    filled = np.zeros((30, 4), bool)
    filled[3, 0] = True
    m = Motion(pos, ["A", "B", "C", "D"], 100.0, "mm", filled=filled)
    back = rio.read(rio.write(m, tmp_path / "zero.c3d"))
    assert not back.missing[7, 2] and np.array_equal(back.positions[7, 2], [0.0, 0.0, 0.0])
    assert np.array_equal(back.missing, m.missing) and np.array_equal(back.filled, filled)
    # Written again from its source (the other branch of the writer): still measured.
    again = rio.read(rio.write(back, tmp_path / "zero2.c3d"))
    assert not again.missing[7, 2] and np.array_equal(again.missing, m.missing)
    c = _ezc3d(tmp_path / "zero2.c3d")
    assert c["data"]["meta_points"]["residuals"][0, 2, 7] >= 0


def test_provenance_group(tmp_path: Path) -> None:
    m = c3d.read(SAMPLE_C3D)
    filled = rankfill.fill(m)
    out = rio.write(filled, tmp_path / "filled.c3d")
    c = _ezc3d(out)
    grp = c["parameters"]["RANKFILL"]
    assert grp["SOFTWARE"]["value"] == ["rankfill"]
    assert grp["VERSION"]["value"] == [rankfill.__version__]
    assert grp["METHOD"]["value"] == [filled.fill_report.method]
    assert grp["DATE"]["value"][0].startswith("20") and grp["DATE"]["value"][0].endswith("Z")
    n = int(filled.filled.sum())
    assert n > 0 and grp["FILLED"]["value"][0] == n
    # A rewrite replaces the group instead of adding a second one.
    again = _ezc3d(rio.write(rio.read(out), tmp_path / "again.c3d"))
    assert list(again["parameters"]).count("RANKFILL") == 1
    # The rewrite filled nothing, but its marks are still that fill's.
    assert again["parameters"]["RANKFILL"]["METHOD"]["value"] == [filled.fill_report.method]
    # A motion rankfill did not fill says so.
    plain = _ezc3d(rio.write(m, tmp_path / "plain.c3d"))
    assert plain["parameters"]["RANKFILL"]["METHOD"]["value"] == ["none"]


def test_rewrites_keep_the_fill_method_so_fills_stay_rankfills(tmp_path: Path) -> None:
    from rankfill.viz.viewer import FILLED, INTERPOLATED, sample_status

    m = c3d.read(SAMPLE_C3D)
    filled = rankfill.fill(m, method="pchip")
    n = int((filled.filled & ~filled.missing).sum())
    back = rio.read(rio.write(filled, tmp_path / "filled.c3d"))
    # A crop and a conversion through TRC (its side file lists the fills) rewrite the marks
    # without filling: ezc3d must still read who filled them, and the viewer call them fills.
    crop = back.select_frames(10, 60)
    n_crop = int((crop.filled & ~crop.missing).sum())
    with pytest.warns(UserWarning, match="TRC holds the points only"):
        trc = rio.read(rio.write(back, tmp_path / "filled.trc"))
    for motion, name, method, count in (
        (crop, "crop.c3d", "pchip", n_crop),
        (trc, "from_trc.c3d", "unrecorded", n),
    ):
        out = rio.write(motion, tmp_path / name)
        grp = _ezc3d(out)["parameters"]["RANKFILL"]
        assert grp["METHOD"]["value"] == [method], name
        assert grp["FILLED"]["value"][0] == count > 0
        status = sample_status(rio.read(out))
        assert (status == FILLED).sum() == count and not (status == INTERPOLATED).any(), name


def test_fewer_markers_keep_the_rest_of_the_file(shared_data: Path, tmp_path: Path) -> None:
    path = _c3d_dir(shared_data) / "btkdata/others_Gait.c3d"
    m = rio.read(path)
    unique = [n for n in m.point_names if m.point_names.count(n) == 1]
    assert len(unique) < m.n_points  # this file repeats some labels
    names = [unique[7], unique[2], unique[4]]
    idx = [m.point_names.index(n) for n in names]
    sub = m.replace(positions=m.positions[:, idx], point_names=names)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "writing a points-only C3D"
        out = rio.write(sub, tmp_path / "sub.c3d")
    a, b = _ezc3d(path), _ezc3d(out)
    assert np.allclose(b["data"]["analogs"], a["data"]["analogs"], atol=1e-6)
    assert b["parameters"]["FORCE_PLATFORM"]["USED"]["value"][0] > 0
    back = rio.read(out)
    assert back.point_names == names
    assert _same(back.positions, m.positions[:, idx], 1e-3)
    labels = [s.strip() for s in b["parameters"]["POINT"]["LABELS"]["value"]]
    assert labels[:3] == names and len(labels) == b["data"]["points"].shape[1]
    # A repeated label is told apart by the data: the point is the file's marker of that label
    # whose stored coordinates it holds (the second one here), with its own fourth words.
    twice = next(n for n in m.point_names if m.point_names.count(n) > 1)
    j = [k for k, n in enumerate(m.point_names) if n == twice][1]
    amb = m.replace(positions=m.positions[:, [j]], point_names=[twice])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the whole file is written, not points-only
        rio.write(amb, tmp_path / "amb.c3d")
    got = rio.read(tmp_path / "amb.c3d")
    assert got.point_names == [twice] and _same(got.positions, m.positions[:, [j]], 1e-3)
    src = m.source
    np.testing.assert_array_equal(
        got.source.raw.points[:, got.source.point_index[0], 3],
        src.raw.points[:, src.point_index[j], 3],
    )


def test_reordered_markers_keep_their_own_residuals(tmp_path: Path) -> None:
    # Sorting or reversing the points used to write each marker's residual and camera words
    # on the marker now at its old index (others_Gait-like labels used twice included).
    m = rio.read(SAMPLE_C3D)
    order = list(range(m.n_points))[::-1]
    rev = m.replace(
        positions=m.positions[:, order],
        point_names=[m.point_names[i] for i in order],
        filled=m.filled[:, order],
    )
    rio.write(rev, tmp_path / "rev.c3d")
    back = rio.read(tmp_path / "rev.c3d")
    assert back.point_names == rev.point_names
    np.testing.assert_array_equal(back.filled, rev.filled)
    src = m.source
    for k, i in enumerate(order):
        np.testing.assert_array_equal(
            back.source.raw.points[:, back.source.point_index[k], 3],
            src.raw.points[:, src.point_index[i], 3],
        )


def test_a_label_used_twice_survives_c3d_and_gets_a_suffix_where_names_are_columns(
    tmp_path: Path,
) -> None:
    """C3D allows a label twice (c3d.org's sample28_dynamic has two ``r should``); TRC, CSV and
    NPZ find columns by name: there the repeat is written as the first free ``NAME_k``, with a
    warning naming the file, and every sample is kept."""
    rng = np.random.default_rng(4)
    pos = rng.normal(0.0, 100.0, (20, 4, 3))
    pos[3:6, 2] = np.nan
    names = ["RKNE", "LKNE", "RKNE", "RKNE_2"]
    m = Motion(pos, names, 100.0, units="mm")
    rio.write(m, tmp_path / "dup.c3d")
    back = rankfill.read(tmp_path / "dup.c3d")
    assert list(back.point_names) == names
    assert rio.unique_names(names) == ["RKNE", "LKNE", "RKNE_3", "RKNE_2"]
    for ext in (".trc", ".csv", ".npz"):
        out = tmp_path / f"dup{ext}"
        with pytest.warns(UserWarning, match=r"dup\..*'RKNE' -> 'RKNE_3'"):
            rio.write(back, out)
        again = rankfill.read(out).to_units("mm")
        assert list(again.point_names) == ["RKNE", "LKNE", "RKNE_3", "RKNE_2"]
        np.testing.assert_allclose(
            again.positions, back.positions, rtol=0, atol=1e-9, equal_nan=True
        )
    # Unique names are written as they are, without a warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rio.write(m.replace(point_names=["a", "b", "c", "d"]), tmp_path / "plain.trc")
    # TRC and CSV hold names without their surrounding spaces: "a " repeats "a" there (it was
    # refused as a repeated name instead of renamed).
    spaced = m.replace(point_names=["a", "a ", "c", "d"])
    for ext in (".trc", ".csv"):
        with pytest.warns(UserWarning, match=r"'a ' -> 'a_2'"):
            out = rio.write(spaced, tmp_path / f"spaced{ext}")
        assert rankfill.read(out).point_names == ["a", "a_2", "c", "d"]


def test_a_points_only_file_is_read_alike_by_both_libraries(tmp_path: Path) -> None:
    # A motion from another format gets a points-only C3D. Its header said 0 analog samples per
    # frame beside ANALOG:RATE = the frame rate, and py-c3d refused every such file.
    walk = rankfill.read(rankfill.data.CMU_07_01_AMC)
    out = rio.write(walk, tmp_path / "walk.c3d")
    assert struct.unpack_from("<H", out.read_bytes(), 18)[0] == 1  # header word 10
    pts, ana, labels, first = _pyc3d(out)
    assert labels == walk.point_names and first == walk.first_frame and ana.size == 0
    back = rankfill.read(out)
    assert np.allclose(pts[..., :3], back.positions, rtol=0, atol=0)
    assert _same(_ezc3d_points(out), back.positions, 0.0)
    # A file's own word 10 comes back as it was when it has no analog channel to count.
    for src, word in ((rankfill.data.TENNIS_NAN_C3D, 0), (rankfill.data.TENNIS_C3D, None)):
        stated = struct.unpack_from("<H", Path(src).read_bytes(), 18)[0]
        again = rio.write(rankfill.read(src), tmp_path / f"again_{Path(src).name}")
        assert struct.unpack_from("<H", again.read_bytes(), 18)[0] == stated
        assert word is None or stated == word


@pytest.mark.parametrize("ext", [".trc", ".csv", ".npz"])
def test_what_a_text_format_cannot_hold_is_named(tmp_path: Path, ext: str) -> None:
    gait = rankfill.read(SAMPLE_C3D)
    with pytest.warns(UserWarning, match="holds the points only") as caught:
        rio.write(gait, tmp_path / f"gait{ext}")
    (text,) = [str(w.message) for w in caught if "points only" in str(w.message)]
    assert "16 analog channels" in text and "2 force plates" in text and "9 events" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a motion holding all its file has nothing to name
        rio.write(rankfill.read(rankfill.data.TENNIS_C3D), tmp_path / f"serve{ext}")


def test_names_a_c3d_label_cannot_hold_are_named_or_warned_about(tmp_path: Path) -> None:
    # A 300-byte name failed with "bytes must be in range(0, 256)" naming a temporary file;
    # empty names were written and read back as POINT1, POINT2 without a word.
    pos = np.random.default_rng(0).normal(0, 100, (5, 3, 3))
    long = Motion(pos, ["L" * 300, "b", "c"], 100.0)
    out = tmp_path / "long.c3d"
    with pytest.raises(rankfill.RankfillError, match=r"long\.c3d: point name 'L+'\.\.\. is 300"):
        rio.write(long, out)
    assert not out.exists() and not list(tmp_path.iterdir())
    unnamed = Motion(pos, ["", "b", ""], 100.0)
    with pytest.warns(UserWarning, match=r"unnamed\.c3d: 2 point\(s\) without a name"):
        back = rio.read(rio.write(unnamed, tmp_path / "unnamed.c3d"))
    assert back.point_names == ["POINT1", "b", "POINT3"]
