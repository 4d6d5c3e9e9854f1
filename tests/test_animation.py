"""Prior, complete_from, fill_with_prior, repair_edit and their commands, on bundled CMU 07_01.

The prior is built from the first part of the take and used on the last part, so what is
checked is generalisation to frames the prior never saw (the leave-subjects-out figures on the
shared data are in docs/animation.md).
"""

from __future__ import annotations

import json
import pickle
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill.animation import parse_pins, validity
from rankfill.cli import app
from rankfill.data import load_cmu_07_01
from rankfill.errors import FormatError, InputError
from rankfill.motion import Skeleton
from rankfill.prior import Prior, fill_with_prior, from_z_up, to_z_up, up_axis
from rankfill.units import conversion_factor

KEEP = ["root", "head", "lhand", "rhand", "lfoot", "rfoot"]


@pytest.fixture(scope="module")
def take() -> rankfill.Motion:
    return load_cmu_07_01()


@pytest.fixture(scope="module")
def split(take: rankfill.Motion) -> tuple[Prior, rankfill.Motion]:
    train = take.select_frames(0, 200)
    test = take.select_frames(200, take.n_frames)
    return Prior.build([train]), test


def _mm(m: rankfill.Motion) -> float:
    return conversion_factor(m.units, "mm")


def _assert_pins_and_bones(
    got: rankfill.Motion, edited: rankfill.Motion, pins: np.ndarray, original: rankfill.Motion
) -> None:
    """A repair of ``edited`` keeps its pinned samples and gives every bone of ``original``'s
    skeleton its length back, to within 1 mm."""
    np.testing.assert_array_equal(got.positions[pins], edited.positions[pins])
    skel = original.skeleton
    assert skel is not None and skel.lengths is not None
    dev = np.abs(skel.edge_lengths(got.positions) - np.asarray(skel.lengths)[None])
    assert dev.max() * _mm(original) < 1.0


def _held_out_errors(
    shared_data: Path, subjects: tuple[str, ...], variants: list[dict[str, Any]]
) -> Iterator[tuple[str, list[float]]]:
    """For each CMU subject held out of a prior of the others (two takes a subject): the mean
    error (mm) of complete_from's produced joints on its first take, one per keyword set of
    ``variants``; the kept points are checked to come back unchanged."""
    cmu = shared_data / "cmu" / "asf_amc"
    if not cmu.is_dir():
        pytest.skip("no CMU ASF/AMC in the shared data")
    from rankfill.experiments.animation import load_cmu

    lib = load_cmu(cmu, max_takes_per_subject=2)
    for subject in subjects:
        if subject not in lib:
            pytest.skip(f"no CMU subject {subject} in the shared data")
        prior = Prior.build([m for s, ms in lib.items() if s != subject for m in ms])
        m = lib[subject][0]
        names = [n for n in prior.point_names if n not in KEEP]
        truth = m.positions[:, [m.point_names.index(n) for n in names]]
        errors = []
        for options in variants:
            got = rankfill.complete_from(m, KEEP, prior, **options)
            kept = got.positions[:, [got.point_names.index(n) for n in KEEP]]
            assert np.array_equal(kept, m.positions[:, [m.point_names.index(n) for n in KEEP]])
            produced = got.positions[:, [got.point_names.index(n) for n in names]]
            errors.append(float(np.linalg.norm(produced - truth, axis=2).mean() * _mm(m)))
        yield subject, errors


def test_up_axis_and_axis_permutation_round_trip(take: rankfill.Motion) -> None:
    assert up_axis(take) == 1  # CMU ASF is y-up
    zup = take.replace(positions=to_z_up(take.positions, 1), units="mm")
    assert up_axis(zup) == 2  # detected from the body's extent, not the units
    x = np.random.default_rng(0).standard_normal((5, 4, 3))
    for up in range(3):
        np.testing.assert_array_equal(from_z_up(to_z_up(x, up), up), x)
        assert to_z_up(x, up)[..., 2].tolist() == x[..., up].tolist()


def test_prior_file_round_trip(split: tuple[Prior, rankfill.Motion], tmp_path: Path) -> None:
    prior, test = split
    path = prior.save(tmp_path / "walk.prior")
    back = Prior.load(path)
    assert back.point_names == prior.point_names
    assert back.edges == prior.edges
    assert repr(back) == repr(prior) and "\n" not in repr(back)  # not every library frame
    np.testing.assert_array_equal(back.frames, prior.frames)
    np.testing.assert_array_equal(back.reference, prior.reference)
    a = rankfill.complete_from(test, KEEP, prior)
    b = rankfill.complete_from(test, KEEP, back)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-9)
    # no pickled object anywhere in the file
    with np.load(path, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


def test_a_motion_file_given_as_a_prior_is_not_called_pickled() -> None:
    # numpy takes any non-NPZ for a pickle: an AMC given as the prior "held pickled objects".
    with pytest.raises(FormatError, match="not a rankfill prior"):
        Prior.load(rankfill.data.CMU_07_01_AMC)


def test_prior_load_refuses_pickle_and_garbage(tmp_path: Path) -> None:
    pick = tmp_path / "evil.prior"
    with open(pick, "wb") as fh:
        np.savez(fh, meta=np.array([{"format": "rankfill-prior"}], dtype=object))
    with pytest.raises(FormatError, match="pickled objects"):
        Prior.load(pick)
    raw = tmp_path / "raw.prior"
    raw.write_bytes(pickle.dumps({"format": "rankfill-prior"}))
    with pytest.raises(FormatError):
        Prior.load(raw)
    junk = tmp_path / "junk.prior"
    junk.write_bytes(b"\x00garbage" * 50)
    with pytest.raises(FormatError):
        Prior.load(junk)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(FormatError, match="missing"):
        Prior.load(other)


def test_prior_load_refuses_negative_segments_and_repeated_names(
    split: tuple[Prior, rankfill.Motion], tmp_path: Path
) -> None:
    import json

    with np.load(split[0].save(tmp_path / "walk.prior"), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    names = list(meta["point_names"])
    for what, change in (
        ("bone_ratio must be >= 0", {"bone_ratio": -arrays["bone_ratio"]}),
        (
            "'root' twice",
            {"meta": np.array(json.dumps({**meta, "point_names": ["root", *names[:-1]]}))},
        ),
    ):
        bad = tmp_path / "bad.prior"
        with open(bad, "wb") as fh:
            np.savez(fh, **{**arrays, **change})
        with pytest.raises(FormatError, match=what):
            Prior.load(bad)


def test_prior_build_says_what_it_leaves_out(take: rankfill.Motion) -> None:
    fewer = take.select_frames(0, 100)
    fewer = fewer.replace(
        positions=fewer.positions[:, :20], point_names=fewer.point_names[:20], skeleton=None
    )
    with pytest.warns(UserWarning, match=r"keeps the 20 points every take has: 11 others"):
        prior = Prior.build([take, fewer])
    assert prior.n_points == 20
    slow = take.select_frames(0, 100).replace(frame_rate=60.0)
    with pytest.warns(UserWarning, match="at 60, 120 Hz"):
        Prior.build([take, slow])
    # A take the prior does not cover: its other points are not in the result, and it says so.
    with pytest.warns(UserWarning, match="11 point.* not in the prior"):
        out = rankfill.complete_from(take, ["root", "lfemur", "rfemur"], prior)
    assert out.point_names == prior.point_names


def test_prior_needs_shared_points(take: rankfill.Motion) -> None:
    other = take.replace(point_names=[f"m{i}" for i in range(take.n_points)], skeleton=None)
    with pytest.raises(InputError, match="share"):
        Prior.build([take, other])
    with pytest.raises(InputError):
        Prior.build([])


def test_complete_from_keeps_joints_and_beats_mean_pose(
    split: tuple[Prior, rankfill.Motion],
) -> None:
    prior, test = split
    got = rankfill.complete_from(test, KEEP, prior)
    assert got.point_names == test.point_names
    kept = [test.point_names.index(n) for n in KEEP]
    np.testing.assert_array_equal(got.positions[:, kept], test.positions[:, kept])
    assert not got.filled[:, kept].any() and got.filled.sum() == test.n_frames * 25
    others = [i for i in range(test.n_points) if i not in kept]
    err = np.linalg.norm(got.positions[:, others] - test.positions[:, others], axis=2).mean()
    # naive reference: the prior's mean pose placed on the kept joints' centroid and size
    model = prior.conditional(prior.indices(KEEP))
    z = to_z_up(test.positions[:, sorted(kept)], 1)
    from rankfill.prior import normalise

    _, frame = normalise(z, model.ref_obs)
    mean_pose = prior.reference[model.predicted] - prior.reference[model.observed].mean(axis=0)
    naive = frame.to_world(np.broadcast_to(mean_pose / model.scale, (len(z), 25, 3)).copy())
    naive_err = np.linalg.norm(from_z_up(naive, 1) - test.positions[:, others], axis=2).mean()
    assert err * _mm(test) < 40.0
    assert err < 0.5 * naive_err
    # bone lengths of the take's skeleton are held (to a fraction of a millimetre)
    skel = test.skeleton
    assert skel is not None and skel.lengths is not None
    dev = np.abs(skel.edge_lengths(got.positions) - np.asarray(skel.lengths)[None])
    assert dev.max() * _mm(test) < 1.0


def test_complete_from_refuses_unknown_or_missing_joints(
    split: tuple[Prior, rankfill.Motion],
) -> None:
    prior, test = split
    with pytest.raises(InputError, match="nose"):
        rankfill.complete_from(test, ["root", "nose"], prior)
    holed = test.copy()
    holed.positions[3, test.point_names.index("head")] = np.nan
    with pytest.raises(InputError, match="head"):
        rankfill.complete_from(holed, KEEP, prior)


def test_fill_with_prior_whole_point(split: tuple[Prior, rankfill.Motion]) -> None:
    prior, test = split
    i = test.point_names.index("lhumerus")
    holed = test.copy()
    holed.positions[:, i] = np.nan
    holed.positions[10:20, 3] = np.nan  # an ordinary gap elsewhere is left for fill()
    got = fill_with_prior(holed, prior)
    assert got.filled[:, i].all() and np.isnan(got.positions[10:20, 3]).all()
    observed = ~holed.missing
    np.testing.assert_array_equal(got.positions[observed], holed.positions[observed])
    rmse = np.sqrt(np.mean(np.sum((got.positions[:, i] - test.positions[:, i]) ** 2, axis=1)))
    # versus the same joint placed at the mean offset from its skeleton parent over the take
    assert rmse * _mm(test) < 30.0


def _resaved(src: Path, dst: Path, **changes: Any) -> Path:
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    with open(dst, "wb") as fh:  # a name not ending .npz is kept
        np.savez_compressed(fh, **{**arrays, **changes})
    return dst


def test_prior_load_reads_its_own_arrays_within_the_memory_limit(
    split: tuple[Prior, rankfill.Motion], tmp_path: Path
) -> None:
    # Every member was decompressed first: a 2 MB file with a junk key took 2 GB under any
    # --max-memory; a float64 1e300 loaded as inf; a deeply nested meta was a RecursionError.
    prior, _ = split
    path = tmp_path / "walk.prior"
    prior.save(path)
    junk = _resaved(path, tmp_path / "junk.prior", junk=np.zeros(40_000_000 // 8))
    with rankfill.limits.max_memory(20):
        np.testing.assert_array_equal(Prior.load(junk).frames, prior.frames)
        big = _resaved(path, tmp_path / "big.prior", frames=np.zeros((200_000, prior.n_points, 3)))
        with pytest.raises(InputError, match="would need"):
            Prior.load(big)
    huge = prior.frames.astype(np.float64)
    huge[0, 0, 0] = 1e300
    with pytest.raises(FormatError, match="float32"):
        Prior.load(_resaved(path, tmp_path / "huge.prior", frames=huge))
    deep = _resaved(path, tmp_path / "deep.prior", meta=np.array("[" * 100_000 + "]" * 100_000))
    with pytest.raises(FormatError, match="nested too deeply"):
        Prior.load(deep)
    with pytest.raises(InputError, match="is a folder"):
        Prior.load(tmp_path)


def test_prior_rate_is_that_of_the_takes_it_learns_from(take: rankfill.Motion) -> None:
    holed = take.copy()
    holed.positions[::2, 0] = np.nan
    holed.positions[1::2, 1] = np.nan  # no frame with every point: left out
    faster = holed.replace(frame_rate=2 * take.frame_rate)
    with pytest.warns(UserWarning, match="left out"), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="the takes are at")
        prior = Prior.build([take, faster])
    assert prior.frame_rate == take.frame_rate


def test_fill_with_prior_holds_the_priors_segments_without_a_skeleton(
    split: tuple[Prior, rankfill.Motion],
) -> None:
    # A take without a skeleton (a TRC of the same joints) got no segments at all: the knee's
    # thigh length swung 275-469 mm where the prior knows the segment.
    prior, test = split
    bare = test.replace(skeleton=None)
    i, hip, ankle = (test.point_names.index(n) for n in ("lfemur", "lhipjoint", "ltibia"))
    bare.positions[:, i] = np.nan
    got = fill_with_prior(bare, prior)
    assert got.filled[:, i].all()
    for j in (hip, ankle):
        length = np.linalg.norm(got.positions[:, i] - got.positions[:, j], axis=1)
        true = np.linalg.norm(test.positions[:, i] - test.positions[:, j], axis=1)
        assert np.ptp(length) < 0.01 * np.median(length)
        assert abs(np.median(length) / np.median(true) - 1) < 0.05
    with pytest.raises(InputError, match=r"prior must be a rankfill\.Prior"):
        rankfill.fill(bare, prior="walk.prior")  # type: ignore[arg-type]


def test_parse_pins(take: rankfill.Motion) -> None:
    f = take.first_frame  # ranges are the file's own frame numbers
    pins = parse_pins(f"lhand:{f + 10}-{f + 20}+{f + 30},head:*,root", take)
    li, hi, ri = (take.point_names.index(n) for n in ("lhand", "head", "root"))
    assert pins[:, hi].all() and pins[:, ri].all()
    assert pins[10:21, li].all() and pins[30, li] and pins[:, li].sum() == 12
    assert pins.sum() == 12 + 2 * take.n_frames
    last = f + take.n_frames - 1
    for bad in (
        "",
        ",",
        "lhand:",
        "lhand:20-10",
        "lhand:x",
        f"lhand:{f - 1}-{f + 5}",
        f"lhand:{f}-{last + 1}",
        "nose:*",
    ):
        with pytest.raises(InputError):
            parse_pins(bad, take)


def test_parse_pins_splits_vicon_names_at_their_last_colon() -> None:
    m = rankfill.Motion(
        np.zeros((20, 3, 3)), ["Male:LFWT", "Male:RFWT", "C7"], 100.0, first_frame=101
    )
    f = m.first_frame
    pins = parse_pins(f"Male:LFWT:{f + 2}-{f + 4},Male:RFWT,C7:{f}", m)
    assert pins[:, 0].tolist() == [2 <= t <= 4 for t in range(20)]
    assert pins[:, 1].all() and pins[:, 2].tolist() == [t == 0 for t in range(20)]
    with pytest.raises(InputError, match="reversed"):
        parse_pins(f"C7:{f + 5}-{f + 1}", m)


def _rms(x: np.ndarray, truth: rankfill.Motion, where: np.ndarray | None = None) -> float:
    d = np.sum((x - truth.positions) ** 2, axis=2)
    return float(np.sqrt(np.mean(d if where is None else d[where])) * _mm(truth))


@pytest.mark.parametrize("seed", [1, 5])
def test_repair_edit_keeps_pins_restores_bones_and_cuts_error(
    take: rankfill.Motion, seed: int
) -> None:
    from rankfill.experiments.animation import make_edit

    edited, pins = make_edit(take, np.random.default_rng(seed))
    got = rankfill.repair_edit(edited, pins)
    _assert_pins_and_bones(got, edited, pins, take)
    # measured: 6.2x (seed 1) and 11.9x (seed 5) closer to the original than the edit
    assert _rms(got.positions, take) * 3 <= _rms(edited.positions, take)
    # samples the edit did not touch stay where they were (measured 0.09 and 0.04 mm)
    untouched = np.all(edited.positions == take.positions, axis=2)
    assert _rms(got.positions, take, untouched) < 0.5
    rep = got.fill_report
    assert rep.after.bone_error < rep.before.bone_error
    assert validity(take).score < rep.before.score
    assert rep.n_released + rep.n_adjusted == int(got.filled.sum()) and not got.filled[pins].any()
    # Every sample the repair moved is flagged (those the lengths carried along too).
    moved = np.linalg.norm(got.positions - edited.positions, axis=2) * _mm(take) > 0.01
    assert np.array_equal(moved, got.filled)
    assert rep.as_dict()["after_mm"]["score"] == pytest.approx(rep.after.score * _mm(take))


def test_repair_edit_does_not_put_a_knee_on_the_wrong_side(shared_data: Path) -> None:
    """CMU 135_06 (a kick): a smooth edit of 86 mm on the right knee over frames 274-547, 5
    true-valued pins. The local PCA behind ``auto``, trained on frames unlike those, put the
    knee up to 632 mm off, on the wrong side of its hip-ankle line, with the bones exact: the
    repair ended farther from the original than the edit (11.6 mm RMSE against 7.5)."""
    from scipy.ndimage import gaussian_filter1d

    m = rankfill.read(shared_data / "cmu/asf_amc/135/135_06.amc").select_frames(0, 1000)
    rng = np.random.default_rng(501)
    x, pins = m.positions.copy(), np.zeros(m.positions.shape[:2], dtype=bool)
    for name in ["lhand", "rfemur", "upperback"]:
        j = m.point_names.index(name)
        n = int(rng.integers(len(x) // 6, len(x) // 2))
        s = int(rng.integers(0, len(x) - n))
        amp = rng.uniform(20, 100) / _mm(m)
        d = gaussian_filter1d(rng.standard_normal((n, 3)), n / 6, axis=0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        x[s : s + n, j] += amp * (np.sin(np.linspace(0, np.pi, n)) ** 2)[:, None] * d
        pins[rng.choice(np.arange(s, s + n), size=5, replace=False), j] = True
    x[pins] = m.positions[pins]
    edited = m.replace(positions=x)
    got = rankfill.repair_edit(edited, pins)
    assert np.array_equal(got.positions[pins], edited.positions[pins])
    # measured 2.33 mm against the edit's 7.46 (11.63 before); the knee 12.8 mm (27.4, 64.7)
    assert _rms(got.positions, m) * 2.5 <= _rms(edited.positions, m)
    knee = np.zeros(pins.shape, dtype=bool)
    knee[:, m.point_names.index("rfemur")] = True
    assert _rms(got.positions, m, knee) * 1.5 <= _rms(edited.positions, m, knee)


def test_stretched_finds_the_edited_joints(take: rankfill.Motion) -> None:
    """The joints an edit moved, not their neighbours: a knee between an intact hip and ankle,
    two hips but not the root between them, a foot but not its toe, a toe but not its foot, a
    hand and a thumb but not the wrist between them."""
    from rankfill.animation import BONE_TOL, _pair_violation, _rigid_pairs, _stretched

    names = take.point_names
    offset = np.array([0.6, -0.4, 0.5])  # about 50 mm in ASF units
    pairs = _rigid_pairs(take)  # rest lengths from the unedited take
    tol = BONE_TOL * float(np.median([c.length for c in pairs]))
    for moved in (
        ["rfemur"],
        ["lhipjoint", "rhipjoint"],
        ["rfoot"],
        ["rtoes"],
        ["thorax"],
        ["rhand", "rthumb"],  # both hang from the wrist, whose forearm stays intact
    ):
        x = take.positions.copy()
        idx = [names.index(n) for n in moved]
        x[100:140, idx] += offset
        flag = _stretched(x, pairs, tol)
        assert not flag[:100].any() and not flag[140:].any()
        # The frames where the offset stretches every segment of the moved joints (in the
        # others it is nearly perpendicular to one, and which end moved is ambiguous there).
        mine = [k for k, c in enumerate(pairs) if c.a in idx or c.b in idx]
        clear = np.flatnonzero((_pair_violation(x, pairs)[:, mine] > tol).all(axis=1))
        assert clear.size >= 30, moved
        want = np.zeros(take.n_points, dtype=bool)
        want[idx] = True
        for t in clear:
            assert np.array_equal(flag[t], want), (moved, t, np.flatnonzero(flag[t]))


def test_repair_edit_without_skeleton_uses_rigid_pairs(take: rankfill.Motion) -> None:
    from rankfill.experiments.animation import make_edit

    edited, pins = make_edit(take, np.random.default_rng(0))
    bare = edited.replace(skeleton=None)
    got = rankfill.repair_edit(bare, pins)
    np.testing.assert_array_equal(got.positions[pins], edited.positions[pins])
    # measured 10x: the pairs of near-constant distance learned from the take include every
    # segment of the skeleton it was not given, which ends within 1 mm of its lengths
    assert _rms(got.positions, take) * 3 <= _rms(edited.positions, take)
    skel = take.skeleton
    assert skel is not None and skel.lengths is not None
    dev = np.abs(skel.edge_lengths(got.positions) - np.asarray(skel.lengths)[None])
    assert dev.max() * _mm(take) < 1.0
    nothing = rankfill.repair_edit(bare, np.zeros(take.missing.shape, dtype=bool))
    assert nothing.positions.shape == take.positions.shape


def test_repair_edit_says_when_pins_hold_a_broken_length(take: rankfill.Motion) -> None:
    edited = take.copy()
    j = take.point_names.index("lhand")
    edited.positions[100:150, j] += 60.0 * conversion_factor("mm", take.units)
    with pytest.warns(UserWarning, match="50 frames pin both ends"):
        got = rankfill.repair_edit(edited, np.ones(take.missing.shape, dtype=bool))
    assert np.array_equal(got.positions, edited.positions) and not got.filled.any()


def test_repair_edit_refuses_what_it_cannot_judge(take: rankfill.Motion) -> None:
    with pytest.raises(InputError, match="pins"):
        rankfill.repair_edit(take, np.zeros((3, 3), dtype=bool))
    # independent random walks: no skeleton and no pair of near-constant distance
    walk = np.cumsum(np.random.default_rng(0).standard_normal((200, 5, 3)), axis=0)
    loose = rankfill.Motion(walk, [f"p{i}" for i in range(5)], 100.0, "mm")
    with pytest.raises(InputError, match="keeps its distance within"):
        rankfill.repair_edit(loose, np.zeros((200, 5), dtype=bool))
    holed = take.copy()
    holed.positions[5, 3] = np.nan
    with pytest.raises(InputError, match="missing"):
        rankfill.repair_edit(holed, np.zeros(take.missing.shape, dtype=bool))


def test_cli_prior_sketch_repair(take: rankfill.Motion, tmp_path: Path) -> None:
    runner = CliRunner()
    src = Path(rankfill.data.__file__).parent
    prior = tmp_path / "walk.prior"
    res = runner.invoke(app, ["prior", "build", str(src / "07_01.amc"), "-o", str(prior), "-q"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "full.npz"
    amc = str(src / "07_01.amc")
    res = runner.invoke(app, ["sketch", amc, "--prior", str(prior), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    full = rankfill.read(out)
    kept = [full.point_names.index(n) for n in KEEP]
    np.testing.assert_allclose(full.positions[:, kept], take.positions[:, kept], atol=1e-9)
    rep = tmp_path / "rep.npz"
    res = runner.invoke(app, ["repair", amc, "--pin", "lhand:1-50,head:*", "-o", str(rep), "-q"])
    assert res.exit_code == 0, res.output
    pins_file = tmp_path / "pins.npy"
    np.save(pins_file, np.zeros((take.n_frames, take.n_points), dtype=bool))
    res = runner.invoke(app, ["repair", amc, "--pin", str(pins_file), "-o", str(rep), "-q"])
    assert res.exit_code == 0, res.output
    # bad inputs: one line, exit 2
    bad = tmp_path / "bad.prior"
    bad.write_bytes(b"nope")
    for args in (
        ["sketch", amc, "--prior", str(bad), "-o", str(out)],
        ["sketch", amc, "--prior", str(prior), "--keep", "root,nose", "-o", str(out)],
        ["repair", amc, "--pin", "lhand:9-1", "-o", str(rep)],
        ["repair", amc, "--pin", str(tmp_path / "typo.npy"), "-o", str(rep)],
        ["prior", "build", str(tmp_path / "none*.amc"), "-o", str(prior)],
    ):
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert "Traceback" not in res.output
    res = runner.invoke(app, ["repair", amc, "--pin", str(tmp_path / "typo.npy"), "-o", str(rep)])
    assert "no such pin file" in res.output
    res = runner.invoke(app, ["prior", "info", str(prior), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["point_names"] == take.point_names and info["frame_rate"] == take.frame_rate
    assert len(info["segments"]) == info["n_edges"] == len(take.skeleton.edges)


def test_leave_subjects_out_on_shared_cmu(shared_data: Path) -> None:
    cmu = shared_data / "cmu" / "asf_amc"
    if not cmu.is_dir():
        pytest.skip("no CMU ASF/AMC in the shared data")
    from rankfill.experiments.animation import load_cmu

    lib = load_cmu(cmu, max_takes_per_subject=1)
    lib = {k: v for k, v in list(lib.items())[:5]}
    test_subject = next(iter(lib))
    prior = Prior.build([m for s, ms in lib.items() if s != test_subject for m in ms])
    m = lib[test_subject][0].select_frames(0, 300)
    got = rankfill.complete_from(m, KEEP, prior)
    others = [i for i, n in enumerate(m.point_names) if n not in KEEP]
    err = np.linalg.norm(got.positions[:, others] - m.positions[:, others], axis=2).mean()
    # the baselines of the bench, on the same prior: a ridge regression and a 5-NN lookup
    from rankfill.experiments.animation import _baselines
    from rankfill.prior import to_z_up

    truth = to_z_up(m.positions[:, others], 1)
    for name, pred in _baselines(prior, prior.indices(KEEP), m).items():
        assert err < np.linalg.norm(pred - truth, axis=2).mean(), name


def test_a_prior_replaces_the_fill_of_a_gap_only_where_its_runs_predict_better(
    take: rankfill.Motion,
) -> None:
    """A gap of a joint: a prior that knows this motion's poses places it (and the gap says
    so, with the prior's predicted error); a prior whose left and right elbows are swapped
    predicts badly on the gap's own hidden runs and changes nothing, to the bit."""
    j = take.point_names.index("lhumerus")
    w = take.point_names.index("lradius")
    gapped = take.replace(positions=take.positions.copy())
    # The wrist too: with it seen, the segment model places the elbow from its bones exactly.
    gapped.positions[130:190, [j, w]] = np.nan
    plain = rankfill.fill(gapped, max_error=None)
    good = rankfill.fill(gapped, max_error=None, prior=Prior.build([take]))
    (gap,) = [g for g in good.fill_report.gaps if g.point_index == j]
    assert gap.method == "prior" and gap.filled and gap.predicted_rmse_mm is not None

    def rmse(m: rankfill.Motion, a: int, b: int) -> float:
        d = m.positions[a:b, j] - take.positions[a:b, j]
        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))

    assert rmse(good, 130, 190) < 0.5 * rmse(plain, 130, 190)
    measured = ~gapped.missing
    np.testing.assert_array_equal(good.positions[measured], gapped.positions[measured])
    k = take.point_names.index("rhumerus")
    v = take.point_names.index("rradius")
    swapped = take.replace(positions=take.positions.copy())
    swapped.positions[:, [j, k, w, v]] = take.positions[:, [k, j, v, w]]
    wrong = rankfill.fill(gapped, max_error=None, prior=Prior.build([swapped]))
    assert [g.method for g in wrong.fill_report.gaps] == [g.method for g in plain.fill_report.gaps]
    np.testing.assert_array_equal(wrong.positions, plain.positions)
    # A gap too long for any hidden run to fit in the take: no prediction either way, and the
    # prior's placement is used (by default too: the prior is what is known of it).
    long = take.replace(positions=take.positions.copy())
    long.positions[60:300, [j, w]] = np.nan
    plain = rankfill.fill(long, max_error=None)
    placed = rankfill.fill(long, prior=Prior.build([take]))
    (gap,) = [g for g in placed.fill_report.gaps if g.point_index == j]
    assert gap.method == "prior" and gap.filled and gap.predicted_rmse_mm is None
    assert rmse(placed, 60, 300) < 0.5 * rmse(plain, 60, 300)
    # Longer than every stretch the joint is seen for, but not four times: predicted from
    # shorter runs, both ways, and the prior chosen on those predictions.
    long.positions[260:300, [j, w]] = take.positions[260:300, [j, w]]
    placed = rankfill.fill(long, max_error=None, prior=Prior.build([take]))
    (gap,) = [g for g in placed.fill_report.gaps if g.point_index == j]
    assert gap.method == "prior" and gap.predicted_rmse_mm is not None
    assert 0 < max(gap.checks_mm) and gap.n_checks >= 1 and 0 < gap.check_frames < 200


def test_fill_with_a_prior_places_a_joint_missing_for_the_whole_take(
    split: tuple[Prior, rankfill.Motion], tmp_path: Path
) -> None:
    """`fill(prior=)` and `rankfill fill --prior` place a never-seen joint; without the prior
    it stays missing, and the input is not modified."""
    prior, test = split
    j = test.point_names.index("lhumerus")
    gapped = test.replace(positions=test.positions.copy())
    gapped.positions[:, j] = np.nan
    before = gapped.positions.copy()
    plain = rankfill.fill(gapped)
    assert np.isnan(plain.positions[:, j]).all()
    out = rankfill.fill(gapped, prior=prior)
    np.testing.assert_array_equal(gapped.positions, before, strict=True)
    assert out.fill_report.prior == {"points": ["lhumerus"], "n_samples": test.n_frames}
    assert out.filled[:, j].all() and np.isfinite(out.positions[:, j]).all()
    err = np.linalg.norm(out.positions[:, j] - test.positions[:, j], axis=1)
    # An arm joint from a prior of the same subject: within a few cm (the joint's own
    # distance to the body centre is tens of cm).
    spread = np.linalg.norm(test.positions[:, j] - test.positions.mean(axis=1), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.3 * np.median(spread)

    from typer.testing import CliRunner

    from rankfill.cli import app

    src = tmp_path / "gapped.npz"
    rankfill.write(gapped, src)
    path = tmp_path / "walk.prior"
    prior.save(path)
    res = CliRunner().invoke(
        app, ["fill", str(src), "-o", str(tmp_path / "out.npz"), "--prior", str(path), "--json"]
    )
    assert res.exit_code == 0, res.output
    back = rankfill.read(tmp_path / "out.npz")
    assert np.isfinite(back.positions[:, j]).all()


def test_window_features_match_per_frame_definition() -> None:
    from rankfill.prior import Frame, window_features, window_offsets

    assert window_offsets((0.05, 0.125, 0.25), 120.0) == [-30, -15, -6, 6, 15, 30]
    assert window_offsets((0.001,), 120.0) == [-1, 1]
    rng = np.random.default_rng(3)
    x = rng.standard_normal((9, 4, 3))
    frame = Frame(rng.standard_normal((9, 1, 3)), rng.uniform(-3, 3, 9), 1.7)
    got = window_features(x, frame, [-2, 3])
    for t in range(9):
        parts = []
        for d in (-2, 3):
            s = min(max(t + d, 0), 8)  # clipped at the take's ends
            c, si = np.cos(-frame.theta[t]), np.sin(-frame.theta[t])
            rot = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])
            parts.append(((x[s] - frame.centre[t, 0]) @ rot.T / 1.7).ravel())
        np.testing.assert_allclose(got[t], np.concatenate(parts), atol=1e-12)


def test_complete_from_window_used_only_with_enough_library(
    take: rankfill.Motion, split: tuple[Prior, rankfill.Motion], tmp_path: Path
) -> None:
    from rankfill.prior import SKETCH_WINDOW

    small, test = split
    assert small.frame_rate == take.frame_rate
    model = small.conditional(small.indices(KEEP), window=SKETCH_WINDOW)
    assert model.window == ()  # 200 frames cannot carry 141 inputs
    # a larger library: the training part repeated with independent 2 mm jitter
    rng = np.random.default_rng(0)
    train = take.select_frames(0, 200)
    jitter = 2.0 / _mm(take)
    copies = [
        train.replace(
            positions=train.positions + jitter * rng.standard_normal(train.positions.shape)
        )
        for _ in range(16)
    ]
    big = Prior.load(Prior.build(copies).save(tmp_path / "big.prior"))
    assert big.frame_rate == take.frame_rate  # stored in the file
    model = big.conditional(big.indices(KEEP), window=SKETCH_WINDOW)
    assert model.window == SKETCH_WINDOW
    z = to_z_up(test.positions[:, sorted(big.indices(KEEP))], 1)
    with pytest.raises(InputError, match="frame rate"):
        model.predict(z)
    got = rankfill.complete_from(test, KEEP, big)
    kept = [test.point_names.index(n) for n in KEEP]
    np.testing.assert_array_equal(got.positions[:, kept], test.positions[:, kept])
    others = [i for i in range(test.n_points) if i not in kept]
    err = np.linalg.norm(got.positions[:, others] - test.positions[:, others], axis=2).mean()
    assert err * _mm(test) < 40.0
    skel = test.skeleton
    assert skel is not None and skel.lengths is not None
    dev = np.abs(skel.edge_lengths(got.positions) - np.asarray(skel.lengths)[None])
    assert dev.max() * _mm(test) < 1.0


def test_repair_edit_on_shared_cmu_takes(shared_data: Path) -> None:
    """The edit bench's regime on the first take of 5 shared CMU subjects: pins exact, bones
    within 1 mm, and the median cut of the RMSE to the original at least 3x (measured on the
    whole bench: median 13x, 50 of 57 takes at 3x or more)."""
    cmu = shared_data / "cmu" / "asf_amc"
    if not cmu.is_dir():
        pytest.skip("no CMU ASF/AMC in the shared data")
    from rankfill.experiments.animation import load_cmu, make_edit

    lib = load_cmu(cmu, max_takes_per_subject=1)
    rng = np.random.default_rng(0)
    cuts = []
    for takes in list(lib.values())[:5]:
        m = takes[0].select_frames(0, min(takes[0].n_frames, 600))
        edited, pins = make_edit(m, rng)
        got = rankfill.repair_edit(edited, pins)
        _assert_pins_and_bones(got, edited, pins, m)
        cuts.append(_rms(edited.positions, m) / _rms(got.positions, m))
    assert np.median(cuts) >= 3.0, cuts


def test_local_correction_is_the_mean_residual_of_the_nearest_library_frames(
    split: tuple[Prior, rankfill.Motion],
) -> None:
    """conditional(local=True) adds LOCAL_WEIGHT x the mean ridge residual of the LOCAL_K
    library frames nearest in the model's directions, found here by brute force."""
    from rankfill.prior import LOCAL_K, LOCAL_WEIGHT, _features, normalise, rotate_z

    prior, test = split
    from dataclasses import replace

    plain = prior.conditional(prior.indices(KEEP))
    approx = prior.conditional(prior.indices(KEEP), local=True)
    assert approx.local is not None and plain.local is None
    model = replace(approx, local=replace(approx.local, eps=0.0))  # exact neighbours
    assert model.local is not None
    x = prior.frames.astype(np.float64)
    c, frame = normalise(x[:, model.observed], model.ref_obs)
    fz = (_features(c) - model.mu) / model.sd
    y = (rotate_z(x[:, model.predicted] - frame.centre, -frame.theta) / frame.size).reshape(
        len(x), -1
    )
    residual = y - (fz @ model.weights + model.my)
    z = to_z_up(test.positions[:40, sorted(test.point_names.index(n) for n in KEEP)], 1)
    cq, fq = normalise(z, model.ref_obs)
    q = (_features(cq) - model.mu) / model.sd
    d = model.local.directions
    dist = np.linalg.norm((q @ d)[:, None, :] - (fz @ d)[None], axis=2)
    nearest = np.argsort(dist, axis=1)[:, :LOCAL_K]
    want = q @ model.weights + model.my + LOCAL_WEIGHT * residual[nearest].mean(axis=1)
    got, _ = model.predict(z)
    expect = fq.to_world(want.reshape(len(q), len(model.predicted), 3))
    np.testing.assert_allclose(got, expect, atol=1e-5)
    base, _ = plain.predict(z)
    assert not np.allclose(got, base)


def test_smoothed_heading_is_the_low_passed_procrustes_heading() -> None:
    from scipy.ndimage import gaussian_filter1d

    from rankfill.prior import heading, normalise, rotate_z

    # a body turning steadily (3 full turns, so the heading wraps) whose points wobble
    rng = np.random.default_rng(5)
    ref = rng.standard_normal((6, 3))
    ref -= ref.mean(axis=0)
    n = 400
    true = np.linspace(0.0, 6 * np.pi, n)
    x = rotate_z(np.broadcast_to(ref, (n, 6, 3)), true) + 0.05 * rng.standard_normal((n, 6, 3))
    x += np.array([1.0, -2.0, 0.5])
    plain, f0 = normalise(x, ref)
    c, f = normalise(x, ref, smooth=6.0)
    per_frame = heading(x - x.mean(axis=1, keepdims=True), ref)
    np.testing.assert_allclose(f0.theta, per_frame, atol=1e-12)
    want = gaussian_filter1d(np.unwrap(per_frame), 6.0, mode="nearest")
    np.testing.assert_allclose(f.theta, want, atol=1e-12)
    # the low-passed heading follows the true facing more closely than the per-frame one
    inner = slice(20, n - 20)
    err = np.abs(np.angle(np.exp(1j * (f.theta - true))))[inner]
    err0 = np.abs(np.angle(np.exp(1j * (f0.theta - true))))[inner]
    assert err.mean() < 0.6 * err0.mean()
    # its coordinates are those of the frame it reports, and a subset is the same subset
    # (at a given size: the spread-based one is a median over the frames normalised)
    np.testing.assert_allclose(f.to_world(c), x, atol=1e-12)
    c, f = normalise(x, ref, smooth=6.0, size=1.3)
    at = np.arange(3, n, 7)
    c_at, f_at = normalise(x, ref, smooth=6.0, at=at, size=1.3)
    np.testing.assert_allclose(f_at.theta, f.theta[at], atol=1e-12)
    np.testing.assert_allclose(c_at, c[at], atol=1e-12)
    assert plain.shape == c.shape


def test_conditional_spread_is_the_rms_ridge_residual_per_point(
    split: tuple[Prior, rankfill.Motion],
) -> None:
    """``Conditional.spread``: the RMS distance of the ridge's prediction of each point from
    the library's own, on the library frames (canonical units), recomputed here."""
    from rankfill.prior import _features, normalise, rotate_z

    prior, _ = split
    model = prior.conditional(prior.indices(KEEP))
    assert model.spread is not None and model.spread.shape == (len(model.predicted),)
    x = prior.frames.astype(np.float64)
    c, frame = normalise(x[:, model.observed], model.ref_obs)
    fz = (_features(c) - model.mu) / model.sd
    y = (rotate_z(x[:, model.predicted] - frame.centre, -frame.theta) / frame.size).reshape(
        len(x), -1
    )
    residual = (y - (fz @ model.weights + model.my)).reshape(len(x), -1, 3)
    want = np.sqrt(np.mean(np.sum(residual**2, axis=2), axis=0))
    np.testing.assert_allclose(model.spread, want, rtol=1e-9)
    # the regression knows the hips beside the kept root better than the knees
    names = [prior.point_names[i] for i in model.predicted]
    spread = dict(zip(names, model.spread, strict=True))
    assert max(spread["lhipjoint"], spread["rhipjoint"]) < min(spread["lfemur"], spread["rfemur"])


def test_weighted_bone_pass_lowers_the_error_on_held_out_subjects(shared_data: Path) -> None:
    """complete_from's first bone pass moves each produced joint by the variance of the
    regression's error on it (``weighted=True``, the default): on held-out CMU subjects it is
    closer to the captured joints than the same solve with every joint moving alike."""
    held_out = _held_out_errors(
        shared_data, ("07", "16"), [{"weighted": True}, {"weighted": False}]
    )
    for subject, errors in held_out:
        assert errors[0] < errors[1] - 0.2, (subject, errors)


def test_weighted_ridge_fits_the_rows_it_weighs() -> None:
    """``weighted_ridge``: equal weights give the ordinary ridge on centred data; weights on
    one of two regions that follow different linear maps recover that region's map."""
    from rankfill.prior import weighted_ridge

    rng = np.random.default_rng(3)
    n = 400
    x = rng.standard_normal((n, 4))
    a = rng.standard_normal((4, 2))
    b = rng.standard_normal((4, 2))
    region = x[:, 0] > 0
    y = np.where(region[:, None], x @ a + 1.0, x @ b - 1.0)
    coef, icpt = weighted_ridge(x, y, np.ones(n), 1e-3)
    xc, yc = x - x.mean(axis=0), y - y.mean(axis=0)
    want = np.linalg.solve(xc.T @ xc + 1e-3 * n * np.eye(4), xc.T @ yc)
    np.testing.assert_allclose(coef, want, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(icpt, y.mean(axis=0) - x.mean(axis=0) @ want, atol=1e-12)
    coef, icpt = weighted_ridge(x, y, np.where(region, 1.0, 1e-9), 1e-9)
    np.testing.assert_allclose(coef, a, atol=1e-6)
    np.testing.assert_allclose(icpt, [1.0, 1.0], atol=1e-6)


def test_adapt_weights_favour_the_library_takes_near_the_query() -> None:
    """Each library take gets one weight: 1 for the take whose frames are nearest the query,
    the floor for one far from it, in between for one half near, half far."""
    from rankfill.prior import _adapt_weights

    takes = np.repeat([0, 1, 2], [50, 30, 40])
    near, far = np.full(50, 0.1), np.full(30, 100.0)
    distance = np.concatenate([near, far, np.r_[np.full(20, 0.1), np.full(20, 100.0)]])
    w = _adapt_weights(distance, takes, 0.5, 0.03)
    for t in range(3):
        assert np.ptp(w[takes == t]) == 0
    assert w[0] == pytest.approx(1.0)
    assert w[50] == pytest.approx(0.03, abs=1e-9)
    assert w[80] == pytest.approx(0.03 + 0.97 * 0.5)
    # without a spread of distances there is nothing to prefer
    np.testing.assert_array_equal(_adapt_weights(np.zeros(120), takes, 0.5, 0.03), 1.0)


def test_adapted_prediction_is_the_library_fit_with_equal_weights(
    take: rankfill.Motion, split: tuple[Prior, rankfill.Motion]
) -> None:
    """``predict(adapt=...)`` refits the ridge on the library weighted toward the query: with
    every take weighted alike (floor 1, or a one-take library) it is the one fit plus its
    local correction at ADAPT_LOCAL_WEIGHT; with the default weights on a library of two
    takes the fit moves; the kept joints' frame never does."""
    from rankfill.prior import ADAPT_LOCAL_WEIGHT, SKETCH_ADAPT, _features, normalise

    one, test = split
    two = Prior.build([take.select_frames(0, 100), take.select_frames(100, 200)])
    z = to_z_up(test.positions[:300, sorted(test.point_names.index(n) for n in KEEP)], 1)
    for prior in (one, two):
        model = prior.conditional(prior.indices(KEEP), local=True)
        assert model.local is not None and model.local.inputs is not None
        c, frame = normalise(z, model.ref_obs)
        fz = (_features(c) - model.mu) / model.sd
        alike = model.local.adapted(fz, SKETCH_ADAPT, floor=1.0)
        assert alike is not None
        share = ADAPT_LOCAL_WEIGHT / model.local.weight
        want = fz @ model.weights + model.my + share * model.local(fz)
        np.testing.assert_allclose(alike, want, atol=1e-8)
        adapted = model.local.adapted(fz, SKETCH_ADAPT)
        assert adapted is not None
        got, f1 = model.predict(z, adapt=SKETCH_ADAPT)
        np.testing.assert_allclose(got, frame.to_world(adapted.reshape(len(z), -1, 3)), atol=1e-8)
        _, f0 = model.predict(z)
        assert np.array_equal(f0.theta, f1.theta) and np.array_equal(f0.centre, f1.centre)
        if prior is one:
            np.testing.assert_allclose(adapted, alike, atol=1e-8)
        else:
            assert not np.allclose(adapted, alike, atol=1e-3)


def test_adapting_to_the_take_lowers_the_error_on_held_out_subjects(shared_data: Path) -> None:
    """complete_from's per-take adaptation (``adapt``, the default) is closer to the captured
    joints of held-out CMU subjects (a walk, a golf swing) than the one fit over the whole
    library (here, with two takes a subject: 09_01 33.1 -> 29.6 mm, 64_01 61.9 -> 59.9)."""
    held_out = _held_out_errors(shared_data, ("09", "64"), [{"adapt": 0.5}, {"adapt": 0.0}])
    for subject, errors in held_out:
        assert errors[0] < errors[1] - 1.0, (subject, errors)


def test_a_prior_with_zero_length_segments_loads(tmp_path: Path) -> None:
    # CMU's BVH joins hips, spine and shoulders by OFFSET 0 0 0: `prior build` wrote those
    # segments with length 0, and `Prior.load` (so `sketch`, `prior info`) refused the file.
    walk = rankfill.read(rankfill.data.CMU_07_01_AMC)
    root = walk.point_names.index("root")
    pos = np.concatenate([walk.positions, walk.positions[:, [root]]], axis=1)
    assert walk.skeleton is not None
    edges = [*walk.skeleton.edges, (root, walk.n_points)]
    take = rankfill.Motion(
        pos, [*walk.point_names, "root_end"], walk.frame_rate, walk.units, Skeleton(edges)
    )
    prior = Prior.build([take])
    assert prior.bone_ratio[-1] == 0
    back = Prior.load(prior.save(tmp_path / "zero.prior"))
    np.testing.assert_array_equal(back.bone_ratio, prior.bone_ratio)
    out = rankfill.complete_from(take, KEEP, back)
    assert not out.missing.any()


def test_repair_of_an_unedited_marker_take_moves_nothing() -> None:
    # Skin markers' learned distances leave their bands in real motion: the repair settled
    # them anyway and wrote measured samples back moved (up to 1.3 mm on 85_02) and flagged
    # as filled, while saying the motion was valid before and after.
    take = rankfill.read(rankfill.data.TENNIS_C3D)
    pins = np.zeros(take.missing.shape, dtype=bool)
    pins[0, 0] = True
    with pytest.warns(UserWarning, match="nothing was repaired"):
        out = rankfill.repair_edit(take, pins)
    np.testing.assert_array_equal(out.positions, take.positions)
    assert not out.filled.any() and out.fill_report.n_adjusted == 0


def test_repair_edit_refuses_what_is_not_a_motion_a_prior_or_a_pin(
    take: rankfill.Motion, tmp_path: Path
) -> None:
    pins = np.zeros(take.missing.shape, dtype=bool)
    with pytest.raises(InputError, match=r"takes a rankfill\.Motion"):
        rankfill.repair_edit(take.positions, pins)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"prior must be a rankfill.Prior \(rankfill.Prior.load"):
        rankfill.repair_edit(take, pins, prior=str(tmp_path / "walk.prior"))  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"prior must be a rankfill\.Prior"):
        rankfill.complete_from(take, KEEP, None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="boolean"):
        rankfill.repair_edit(take, np.full(take.missing.shape, 0.5))  # 0.5 was "pinned"
    with pytest.raises(InputError, match="rank"):
        rankfill.repair_edit(take, pins, rank=0)
    with pytest.raises(InputError, match="bone_tolerance"):
        rankfill.repair_edit(take, pins, bone_tolerance=-1)


def test_repair_refuses_a_prior_of_another_body_and_an_open_pin_range(
    take: rankfill.Motion,
) -> None:
    # Both were accepted: the prior was looked at only if a point had to be rebuilt from it,
    # and "lhand:5-" pinned frame 5 alone.
    markers = Prior.build([rankfill.read(rankfill.data.TENNIS_C3D)])
    pins = np.zeros(take.missing.shape, dtype=bool)
    with pytest.raises(InputError, match="not this motion's"):
        rankfill.repair_edit(take, pins, prior=markers)
    with pytest.raises(InputError, match="is not A-B"):
        parse_pins("lhand:5-", take)


def test_prior_load_refuses_metadata_build_never_writes(
    split: tuple[Prior, rankfill.Motion], tmp_path: Path
) -> None:
    """An audit: frame rates of inf, 1e300 or 1e-300, sources that are not a list, a library of
    one frame, no components, a reference pose of one place and ``version: true`` loaded, and
    the sketch then failed with a traceback or answered from nothing."""
    with np.load(split[0].save(tmp_path / "walk.prior"), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    for what, change in (
        ("frame_rate", {"meta": np.array(json.dumps({**meta, "frame_rate": float("inf")}))}),
        ("frame_rate", {"meta": np.array(json.dumps({**meta, "frame_rate": 1e300}))}),
        ("frame_rate", {"meta": np.array(json.dumps({**meta, "frame_rate": 1e-300}))}),
        ("sources", {"meta": np.array(json.dumps({**meta, "sources": 5}))}),
        ("version True", {"meta": np.array(json.dumps({**meta, "version": True}))}),
        ("2 frames", {"frames": arrays["frames"][:1], "take_start": np.array([0, 1])}),
        (
            "components",
            {
                "components": arrays["components"][:0],
                "singular_values": arrays["singular_values"][:0],
            },
        ),
        ("one place", {"reference": np.zeros_like(arrays["reference"])}),
    ):
        bad = tmp_path / "bad.prior"
        with open(bad, "wb") as fh:
            np.savez(fh, **{**arrays, **change})
        with pytest.raises(FormatError, match=what):
            Prior.load(bad)


def test_a_sketch_at_a_frame_rate_too_low_for_its_windows(
    take: rankfill.Motion, tmp_path: Path
) -> None:
    """At 10 Hz the windows of 0.05 s and 0.125 s are both one frame: the query gave the model
    fitted at 120 Hz 4 window offsets for its 6 and the sketch died with a traceback."""
    rng = np.random.default_rng(0)
    train = take.select_frames(0, 200)
    jitter = 2.0 / _mm(take)
    copies = [
        train.replace(positions=train.positions + jitter * rng.standard_normal((200, 31, 3)))
        for _ in range(16)
    ]
    big = Prior.build(copies)
    slow = rankfill.Motion(take.positions[::12], take.point_names, take.frame_rate / 12, take.units)
    got = rankfill.complete_from(slow, KEEP, big)
    kept = [slow.point_names.index(n) for n in KEEP]
    np.testing.assert_array_equal(got.positions[:, kept], slow.positions[:, kept])
    assert np.isfinite(got.positions).all()


def test_a_sketch_does_not_depend_on_the_order_of_its_joints(
    split: tuple[Prior, rankfill.Motion],
) -> None:
    prior, test = split
    a = rankfill.complete_from(test, KEEP, prior)
    b = rankfill.complete_from(test, KEEP[::-1], prior)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_repair_keeps_the_skeletons_lengths_when_the_edit_moves_most_joints(
    take: rankfill.Motion,
) -> None:
    """22 of 31 joints moved 80 mm for the whole take measure their bones 0.80 x the skeleton's:
    the 10 % agreement that tells a skeleton in other units dropped the skeleton's lengths for
    the edit's own, and the repair came back up to 121 mm off the skeleton, its report saying
    0.0002 mm."""
    rng = np.random.default_rng(3)
    x = take.positions.copy()
    step = 80.0 / _mm(take)
    for j in rng.choice(np.arange(1, take.n_points), 22, replace=False):
        d = rng.normal(size=3)
        x[:, j] += step * d / np.linalg.norm(d)
    pins = np.zeros(x.shape[:2], dtype=bool)
    pins[:, [0, take.point_names.index("head")]] = True
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "other units?" warning either
        got = rankfill.repair_edit(take.replace(positions=x), pins)
    _assert_pins_and_bones(got, take.replace(positions=x), pins, take)


def test_repair_says_when_a_pin_is_out_of_the_bodys_reach(take: rankfill.Motion) -> None:
    x = take.positions.copy()
    j = take.point_names.index("lhand")
    rise = np.sin(np.linspace(0, np.pi, 101)) ** 2
    x[100:201, j] += (3000.0 / _mm(take)) * rise[:, None] * np.array([0.88, 0.44, 0.18])
    pins = np.zeros(x.shape[:2], dtype=bool)
    pins[[99, 149, 199], j] = True
    with pytest.warns(UserWarning, match="more than the body reaches"):
        rankfill.repair_edit(take.replace(positions=x), pins)


def test_repair_pins_whole_samples_and_never_writes_over_its_pin_file(
    take: rankfill.Motion, tmp_path: Path
) -> None:
    edited = tmp_path / "edited.npz"
    rankfill.write(take, edited)
    pins = np.zeros((take.n_frames, take.n_points), dtype=bool)
    pins[:, 0] = True
    pin_file = tmp_path / "pins.npz"
    np.savez(pin_file, pins=pins)
    before = pin_file.read_bytes()
    res = CliRunner().invoke(
        app, ["repair", str(edited), "--pin", str(pin_file), "-o", str(pin_file)]
    )
    assert res.exit_code == 2 and "input" in res.output
    assert pin_file.read_bytes() == before
    # a mask of rows pinning some coordinates of a sample only: refused, not read as no pin
    rows = np.repeat(pins.T, 3, axis=0)
    rows[1::3] = False
    np.save(tmp_path / "x_only.npy", rows)
    out = tmp_path / "out.npz"
    res = CliRunner().invoke(
        app, ["repair", str(edited), "--pin", str(tmp_path / "x_only.npy"), "-o", str(out)]
    )
    assert res.exit_code == 2 and "some coordinates only" in res.output and not out.exists()
    with pytest.raises(InputError, match="pins must be"):
        rankfill.repair_edit(take, [[True] * take.n_points, [True]])
