"""The pieces complete_from is built from: exact segment lengths (rankfill.ik), and the
prior's mirror image, torso-tilted frame, skeleton size and retargeting (rankfill.prior).

Checked against definitions (distances, coplanarity, rotations) and the bundled CMU take.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rankfill
from rankfill.data import CMU_07_01_AMC, CMU_07_ASF, load_cmu_07_01
from rankfill.errors import InputError
from rankfill.ik import fabrik, solve_skeleton, swivel, two_bone, weighted_lengths
from rankfill.prior import (
    Prior,
    mirror_frames,
    normalise,
    retarget,
    rotate_z,
    skeleton_lengths,
    skeleton_size,
    tilt_axis,
    to_z_up,
)

KEEP = ["root", "head", "lhand", "rhand", "lfoot", "rfoot"]


@pytest.fixture(scope="module")
def take() -> rankfill.Motion:
    return load_cmu_07_01()


@pytest.fixture(scope="module")
def prior(take: rankfill.Motion) -> Prior:
    return Prior.build([take.select_frames(0, 200)])


def _limb(rng: np.random.Generator, n: int = 50) -> tuple[np.ndarray, ...]:
    """Random shoulders, elbows at 0.3 from them, wrists at 0.25 from the elbows."""
    s = rng.standard_normal((n, 3))
    e = s + 0.3 * _unit(rng.standard_normal((n, 3)))
    w = e + 0.25 * _unit(rng.standard_normal((n, 3)))
    return s, e, w


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_two_bone_reproduces_a_pose_from_its_ends_and_swivel() -> None:
    rng = np.random.default_rng(0)
    s, e, w = _limb(rng)
    # the elbow itself as the pole: the pose comes back
    np.testing.assert_allclose(two_bone(s, w, 0.3, 0.25, e), e, atol=1e-12)
    # any pole on the elbow's side of the line, in its plane: the same elbow
    u = _unit(w - s)
    pole = s + 2.0 * (e - s) + 0.7 * (w - s)
    np.testing.assert_allclose(two_bone(s, w, 0.3, 0.25, pole), e, atol=1e-12)
    # a pole off that plane: segment lengths exact, the elbow in the plane of line and pole,
    # on the pole's side, at the pole's swivel angle
    pole = e + 0.2 * rng.standard_normal(e.shape)
    got = two_bone(s, w, 0.3, 0.25, pole)
    np.testing.assert_allclose(np.linalg.norm(got - s, axis=1), 0.3, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(got - w, axis=1), 0.25, atol=1e-12)
    det = np.einsum("fi,fi->f", np.cross(w - s, pole - s), got - s)
    np.testing.assert_allclose(det, 0.0, atol=1e-12)

    def perp(x: np.ndarray) -> np.ndarray:
        p = x - s
        return p - np.sum(p * u, axis=1, keepdims=True) * u

    assert (np.sum(perp(got) * perp(pole), axis=1) > 0).all()
    np.testing.assert_allclose(swivel(s, w, got, e), swivel(s, w, pole, e), atol=1e-9)


def test_two_bone_out_of_reach_lies_on_the_line() -> None:
    s = np.zeros((1, 3))
    w = np.array([[1.0, 0.0, 0.0]])
    got = two_bone(s, w, 0.3, 0.25, np.array([[0.2, 0.5, 0.0]]))
    np.testing.assert_allclose(got, [[0.3, 0.0, 0.0]], atol=1e-12)


def test_fabrik_makes_every_segment_exact_and_keeps_the_ends() -> None:
    rng = np.random.default_rng(1)
    lengths = [0.2, 0.35, 0.3, 0.1]
    x = np.zeros((40, 5, 3))
    x[:, 0] = rng.standard_normal((40, 3))
    for i, length in enumerate(lengths):
        x[:, i + 1] = x[:, i] + length * _unit(rng.standard_normal((40, 3)))
    # a valid chain is a fixed point
    np.testing.assert_allclose(fabrik(x, lengths), x, atol=1e-9)
    noisy = x.copy()
    noisy[:, 1:4] += 0.05 * rng.standard_normal((40, 3, 3))
    got = fabrik(noisy, lengths)
    np.testing.assert_array_equal(got[:, [0, 4]], noisy[:, [0, 4]])
    seg = np.linalg.norm(np.diff(got, axis=1), axis=2)
    np.testing.assert_allclose(seg, np.broadcast_to(lengths, seg.shape), atol=1e-9)


def test_solve_skeleton_on_a_cmu_take(take: rankfill.Motion) -> None:
    skel = take.skeleton
    assert skel is not None and skel.lengths is not None
    held = [take.point_names.index(n) for n in KEEP]
    x = take.positions[:100]
    same = solve_skeleton(x, held, skel.edges, skel.lengths)
    assert same is not None
    np.testing.assert_allclose(same, x, atol=1e-6)  # the truth is a fixed point
    rng = np.random.default_rng(2)
    noisy = x + 0.05 * rng.standard_normal(x.shape)  # about 3 mm (ASF units)
    noisy[:, held] = x[:, held]
    got = solve_skeleton(noisy, held, skel.edges, skel.lengths)
    assert got is not None
    np.testing.assert_array_equal(got[:, held], x[:, held])
    dev = np.abs(skel.edge_lengths(got) - np.asarray(skel.lengths)[None])
    assert dev.max() < 1e-6
    # closer to the truth than the noisy guess it started from
    assert np.linalg.norm(got - x, axis=2).mean() < np.linalg.norm(noisy - x, axis=2).mean()
    # not a tree through a held point: declined
    assert solve_skeleton(x, [], skel.edges, skel.lengths) is None
    assert solve_skeleton(x, held, [*skel.edges, (2, 7)], [*skel.lengths, 1.0]) is None


def test_complete_from_segments_exact_where_reachable(take: rankfill.Motion, prior: Prior) -> None:
    test = take.select_frames(200, take.n_frames)
    got = rankfill.complete_from(test, KEEP, prior)
    skel = test.skeleton
    assert skel is not None and skel.lengths is not None
    dev = np.abs(skel.edge_lengths(got.positions) - np.asarray(skel.lengths)[None])
    mm = rankfill.units.conversion_factor(test.units, "mm")
    assert np.median(dev.max(axis=1)) * mm < 1e-6
    assert dev.max() * mm < 1.0


def test_complete_from_holds_the_skeletons_rigid_pelvis(
    tmp_path: Path, take: rankfill.Motion, prior: Prior
) -> None:
    """CMU's hip joints have no degrees of freedom, so their distance is the ASF's in every
    frame. A body whose hips are closer than the library's (07's hip directions changed): the
    sketch keeps the skeleton's distance, where the bones alone left the library's."""
    text = CMU_07_ASF.read_text()
    narrow = text.replace("direction 0.692024 -0.648617 0.316857", "direction 0.3 -0.9 0.3")
    narrow = narrow.replace("direction -0.656075 -0.678108 0.331264", "direction -0.3 -0.9 0.3")
    assert narrow.count("direction 0.3 -0.9 0.3") == 1 and "-0.3 -0.9 0.3" in narrow
    (tmp_path / "narrow.asf").write_text(narrow)
    test = rankfill.read(CMU_07_01_AMC, skeleton=tmp_path / "narrow.asf").select_frames(200, 316)
    got = rankfill.complete_from(test, KEEP, prior)
    i, j = got.point_names.index("lhipjoint"), got.point_names.index("rhipjoint")
    mm = rankfill.units.conversion_factor(test.units, "mm")

    def apart(m: rankfill.Motion) -> np.ndarray:
        return np.asarray(np.linalg.norm(m.positions[:, i] - m.positions[:, j], axis=1) * mm)

    rest = apart(test)
    np.testing.assert_allclose(rest, rest[0], rtol=1e-9)  # rigid, by forward kinematics
    assert abs(apart(take)[0] - rest[0]) > 100.0  # the library's hips are 110 mm wider
    off = np.abs(apart(got) - rest[0])
    assert np.median(off) < 5.0 and off.max() < 10.0  # the bones alone: 92 mm on the median


def test_mirror_image_swaps_left_and_right(take: rankfill.Motion, prior: Prior) -> None:
    perm = prior.mirror_permutation()
    assert perm is not None
    names = prior.point_names
    assert names[perm[names.index("lhand")]] == "rhand"
    assert names[perm[names.index("rfemur")]] == "lfemur"
    assert perm[names.index("root")] == names.index("root")
    assert perm[names.index("lowerback")] == names.index("lowerback")  # no "rowerback"
    x = to_z_up(take.positions[:20], 1)
    m = mirror_frames(x, perm)
    np.testing.assert_allclose(mirror_frames(m, perm), x, atol=0)
    # a reflection keeps every distance, with the points renamed
    d = np.linalg.norm(x[:, :, None] - x[:, None], axis=3)
    dm = np.linalg.norm(m[:, :, None] - m[:, None], axis=3)
    np.testing.assert_allclose(dm, d[:, perm][:, :, perm], atol=1e-12)
    # and turns the body's handedness: the left hand ends on the other side of the mid-plane
    lat = x[:, names.index("lhand")] - x[:, names.index("rhand")]
    lat_m = m[:, names.index("lhand")] - m[:, names.index("rhand")]
    np.testing.assert_allclose(lat_m[:, 1], lat[:, 1], atol=1e-12)
    np.testing.assert_allclose(lat_m[:, 0], -lat[:, 0], atol=1e-12)
    # a point with no partner off the mid-plane: no mirror image
    lone = Prior(
        point_names=["a", "lb", "rb", "c"],
        frames=np.zeros((2, 4, 3), dtype=np.float32),
        take_start=np.array([0, 2]),
        reference=np.array([[0, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0.5, 1.0]]),
        components=np.zeros((0, 12)),
        singular_values=np.zeros(0),
    )
    assert lone.mirror_permutation() is None
    lone.reference[3] = [0.0, 0.01, 1.0]
    assert lone.mirror_permutation() == [0, 2, 1, 3]


def test_tilted_frame_round_trip_and_axis(take: rankfill.Motion, prior: Prior) -> None:
    obs = sorted(prior.indices(KEEP))
    axis = tilt_axis(prior.reference, obs)
    assert axis is not None
    assert [prior.point_names[obs[i]] for i in axis] == ["root", "head"]
    x = to_z_up(take.positions[:30, obs], 1)
    flat, plain = normalise(x, prior.reference[obs])
    level, _ = normalise(x, prior.reference[obs], tilt=0.0, axis=axis)
    np.testing.assert_array_equal(flat, level)
    c, frame = normalise(x, prior.reference[obs], tilt=1.0, axis=axis)
    np.testing.assert_allclose(frame.to_world(c), x, atol=1e-12)
    assert frame.axes is not None
    np.testing.assert_allclose(
        np.einsum("fij,fkj->fik", frame.axes, frame.axes),
        np.broadcast_to(np.eye(3), (30, 3, 3)),
        atol=1e-12,
    )
    # tilt 1: the root-to-head axis is the canonical up
    up = c[:, axis[1]] - c[:, axis[0]]
    np.testing.assert_allclose(up[:, :2], 0.0, atol=1e-12)
    # the heading axis is the level heading made orthogonal to the tilted up: in their plane
    h = rotate_z(np.array([[[1.0, 0.0, 0.0]]]).repeat(30, 0), plain.theta)[:, 0]
    det = np.einsum("fi,fi->f", np.cross(h, frame.axes[:, 2]), frame.axes[:, 0])
    np.testing.assert_allclose(det, 0.0, atol=1e-12)
    assert (np.sum(h * frame.axes[:, 0], axis=1) > 0).all()


def test_skeleton_size_and_retarget(take: rankfill.Motion, prior: Prior) -> None:
    lengths = skeleton_lengths(take, prior)
    assert lengths is not None and take.skeleton is not None and take.skeleton.lengths
    assert skeleton_size(take, prior) == pytest.approx(sum(take.skeleton.lengths))
    assert skeleton_size(take.replace(skeleton=None), prior) is None
    x = to_z_up(take.positions[:50], 1)
    # its own proportions: the same frames
    np.testing.assert_allclose(retarget(x, prior.edges, lengths), x, atol=1e-9)
    # other proportions: directions kept, lengths in the new ratios, the total kept
    shape = np.random.default_rng(4).uniform(0.5, 2.0, len(prior.edges))
    got = retarget(x, prior.edges, shape)
    ends = np.asarray(prior.edges)
    before = x[:, ends[:, 1]] - x[:, ends[:, 0]]
    after = got[:, ends[:, 1]] - got[:, ends[:, 0]]
    la = np.linalg.norm(after, axis=2)
    np.testing.assert_allclose(
        la / la.sum(axis=1, keepdims=True),
        np.broadcast_to(shape / shape.sum(), la.shape),
        atol=1e-9,
    )
    np.testing.assert_allclose(la.sum(axis=1), lengths.sum(), rtol=1e-9)
    cos = np.sum(before * after, axis=2) / np.linalg.norm(before, axis=2) / la
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)
    np.testing.assert_array_equal(got[:, 0], x[:, 0])  # the root stays
    with pytest.raises(InputError):
        retarget(x, [(0, 1), (1, 0)], np.ones(2))
    with pytest.raises(InputError, match="lengths"):
        prior.conditional(prior.indices(KEEP), skeleton_size=True, lengths=[1.0, 2.0])


def test_weighted_lengths_moves_each_end_by_its_share() -> None:
    # one segment twice its length: the ends close the gap in proportion to their inverse mass
    x = np.array([[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]])
    got = weighted_lengths(x, np.array([1.0, 3.0]), [(0, 1)], [1.0], rounds=1)
    np.testing.assert_allclose(got[0, 0], [0.25, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(got[0, 1], [1.25, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(x[0, 1], [2.0, 0.0, 0.0])  # a copy
    # a point of no mass never moves; nor does a segment between two of them
    got = weighted_lengths(x, np.array([0.0, 1.0]), [(0, 1)], [1.0], rounds=1)
    np.testing.assert_array_equal(got[0, 0], x[0, 0])
    np.testing.assert_allclose(got[0, 1], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(weighted_lengths(x, np.zeros(2), [(0, 1)], [1.0]), x)


def test_weighted_lengths_keeps_the_sure_joints_on_a_cmu_take(take: rankfill.Motion) -> None:
    """On noisy CMU poses with the kept joints held, the rounds bring every segment toward its
    length, and joints given a small inverse mass (guesses trusted more) move less."""
    skel = take.skeleton
    assert skel is not None and skel.lengths is not None
    held = [take.point_names.index(n) for n in KEEP]
    x = take.positions[:100]
    rng = np.random.default_rng(4)
    noisy = x + 0.1 * rng.standard_normal(x.shape)  # about 6 mm (ASF units)
    noisy[:, held] = x[:, held]
    rest = np.asarray(skel.lengths)[None]
    mass = np.ones(take.n_points)
    mass[held] = 0.0
    even = weighted_lengths(noisy, mass, skel.edges, skel.lengths, rounds=100)
    np.testing.assert_array_equal(even[:, held], x[:, held])
    before = np.abs(skel.edge_lengths(noisy) - rest).mean()
    assert np.abs(skel.edge_lengths(even) - rest).mean() < 0.05 * before
    # the knees, between a produced hip and ankle, trusted more
    knees = [take.point_names.index(n) for n in ("lfemur", "rfemur")]
    mass[knees] = 0.01
    sure = weighted_lengths(noisy, mass, skel.edges, skel.lengths, rounds=100)
    moved = np.linalg.norm(sure[:, knees] - noisy[:, knees], axis=2).mean()
    assert moved < 0.2 * np.linalg.norm(even[:, knees] - noisy[:, knees], axis=2).mean()
