"""Bone-length projection of filled samples (the paper's future work)."""

from __future__ import annotations

import numpy as np
import pytest

import rankfill
from rankfill.constraints import (
    band_distances,
    learn_distances,
    project_bone_lengths,
    rest_lengths,
)
from rankfill.motion import Skeleton


def test_projection_restores_lengths_and_never_moves_measured_samples() -> None:
    rng = np.random.default_rng(0)
    n = 50
    root = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    pos = np.stack([root, root + 10.0 * direction], axis=1)  # one rigid segment of length 10
    filled = np.zeros((n, 2), dtype=bool)
    filled[10:30, 1] = True
    truth = pos.copy()
    pos[filled] += rng.normal(scale=2.0, size=(int(filled.sum()), 3))
    noisy = pos.copy()
    report = project_bone_lengths(pos, filled, Skeleton([(0, 1)]))
    np.testing.assert_array_equal(pos[~filled], truth[~filled])
    lengths = np.linalg.norm(pos[:, 1] - pos[:, 0], axis=1)
    np.testing.assert_allclose(lengths, 10.0, atol=1e-9)
    assert report.length_error_after < 1e-9 < report.length_error_before
    assert report.n_samples_moved == int(filled.sum())
    # Removing the radial part of the error brings the estimates closer to the truth.
    err_before = np.linalg.norm(noisy[filled] - truth[filled], axis=1)
    err_after = np.linalg.norm(pos[filled] - truth[filled], axis=1)
    assert err_after.mean() < 0.9 * err_before.mean()


def test_rest_length_from_measured_frames() -> None:
    pos = np.zeros((4, 2, 3))
    pos[:, 1, 0] = [5.0, 5.0, 7.0, 5.0]
    measured = np.array([[True, True], [True, True], [True, False], [True, True]])
    assert rest_lengths(pos, measured, Skeleton([(0, 1)]))[0] == 5.0
    assert rest_lengths(pos, measured, Skeleton([(0, 1)], lengths=[5.2]))[0] == 5.2
    # Stated lengths far from the measured ones (other units) are not trusted.
    with pytest.warns(UserWarning, match="0.6 x those measured"):
        assert rest_lengths(pos, measured, Skeleton([(0, 1)], lengths=[3.0]))[0] == 5.0


def test_a_skeleton_in_other_units_still_helps() -> None:
    """A motion in mm given its ASF skeleton with lengths in ASF units (a mix-up a script can
    make): the bones are measured instead, so the skeleton still beats no constraints."""
    walk = rankfill.data.load_cmu_07_01(units="mm")
    asf = rankfill.data.load_cmu_07_01()
    assert asf.skeleton is not None and asf.skeleton.lengths is not None
    miss = rankfill.gaps.marker_gaps(walk.n_frames, walk.n_points, frame_rate=120.0, seed=3)
    gapped = rankfill.gaps.apply_mask(walk, miss).replace(skeleton=asf.skeleton)
    kw = {"max_error": None, "validation_rounds": 0}

    def rmse(m: rankfill.Motion) -> float:
        return float(np.sqrt(np.mean((m.positions - walk.positions)[miss] ** 2)))

    with pytest.warns(UserWarning, match="other units"):
        mixed = rankfill.fill(gapped, constraints="skeleton", **kw)
    without = rankfill.fill(gapped, constraints="none", **kw)
    assert rmse(mixed) < 0.8 * rmse(without)


def test_fill_with_a_skeleton_beats_fill_without() -> None:
    walk = rankfill.data.load_cmu_07_01(units="mm")
    miss = rankfill.gaps.marker_gaps(walk.n_frames, walk.n_points, frame_rate=120.0, seed=3)
    gapped = rankfill.gaps.apply_mask(walk, miss)

    def rmse(m: rankfill.Motion) -> float:
        return float(np.sqrt(np.mean((m.positions - walk.positions)[miss] ** 2)))

    kw = {"max_error": None, "validation_rounds": 0}
    with_bones = rankfill.fill(gapped, constraints="skeleton", **kw)
    without = rankfill.fill(gapped, constraints="none", **kw)
    assert rmse(with_bones) < 0.8 * rmse(without)
    rep = with_bones.fill_report.constraints
    assert rep["n_skeleton"] == 30 and rep["n_learned"] == 0
    assert rep["violation_after_mm"] < 0.1 * rep["violation_before_mm"]


def test_learned_distances_recover_most_of_the_skeleton_gain() -> None:
    """Without a skeleton, the distances the take keeps stand in for the bones."""
    walk = rankfill.data.load_cmu_07_01(units="mm")
    miss = rankfill.gaps.marker_gaps(walk.n_frames, walk.n_points, frame_rate=120.0, seed=3)
    gapped = rankfill.gaps.apply_mask(walk, miss).replace(skeleton=None)

    def rmse(m: rankfill.Motion) -> float:
        return float(np.sqrt(np.mean((m.positions - walk.positions)[miss] ** 2)))

    kw = {"max_error": None, "validation_rounds": 0}
    learned = rankfill.fill(gapped, **kw)
    none = rankfill.fill(gapped, constraints="none", **kw)
    assert rmse(learned) < 0.8 * rmse(none)
    assert learned.fill_report.constraints["n_learned"] > 0
    seen = ~gapped.missing
    np.testing.assert_array_equal(learned.positions[seen], gapped.positions[seen])


def test_learned_pairs_are_the_rigid_ones() -> None:
    """Bones of a CMU walk keep their length exactly; the learned pairs include every bone and
    no pair whose distance the joints change (checked against the definition directly)."""
    walk = rankfill.data.load_cmu_07_01(units="mm")
    learned = learn_distances(walk.positions, ~walk.missing, units="mm")
    pairs = {(c.a, c.b) for c in learned}
    for a, b in walk.skeleton.edges:
        assert (min(a, b), max(a, b)) in pairs
    for c in learned:
        d = np.linalg.norm(walk.positions[:, c.a] - walk.positions[:, c.b], axis=1)
        mad = 1.4826 * np.median(np.abs(d - np.median(d)))
        assert mad <= min(0.02 * np.median(d), 3.0) + 1e-9


def test_a_pair_constant_in_most_frames_only_is_not_rigid() -> None:
    """The robust spread passes a pair that holds in 85 % of the frames; the stray frames'
    share rejects it (CMU 16_01's knee to upper back), unless asked to keep it (an edit to
    repair); a rigid pair with a few spikes (3 %) stays."""
    rng = np.random.default_rng(1)
    n = 400
    base = rng.normal(size=(n, 3)) * 50.0
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    length = np.full(n, 300.0)
    length[:60] = np.linspace(300.0, 200.0, 60)  # 15 % of the frames: the joint bends
    spiky = np.full(n, 100.0)
    spiky[rng.choice(n, 12, replace=False)] += 40.0  # 3 %: spikes
    pos = np.stack([base, base + length[:, None] * direction, base + spiky[:, None] * direction], 1)
    seen = np.ones((n, 3), dtype=bool)
    for c in learn_distances(pos, seen, units="mm"):
        d = np.linalg.norm(pos[:, c.a] - pos[:, c.b], axis=1)
        mad = 1.4826 * np.median(np.abs(d - np.median(d)))
        assert mad < 1e-9  # the robust spread alone would keep all three pairs
    pairs = {(c.a, c.b) for c in learn_distances(pos, seen, units="mm")}
    assert (0, 2) in pairs and (0, 1) not in pairs
    kept = {(c.a, c.b) for c in learn_distances(pos, seen, max_stray_fraction=1.0, units="mm")}
    assert (0, 1) in kept and (0, 2) in kept


def test_auto_refuses_skeleton_edges() -> None:
    """Matrix-level solvers never see a skeleton: fill holds every method to the distances."""
    walk = rankfill.data.load_cmu_07_01(units="mm")
    truth = walk.to_matrix()
    obs = np.random.default_rng(4).random(truth.shape) > 0.4
    with pytest.raises(rankfill.InputError, match="edges"):
        rankfill.complete(
            np.where(obs, truth, np.nan), obs, method="auto", edges=walk.skeleton.edges
        )


def test_band_partners_are_measured_during_the_gap_and_keep_their_band() -> None:
    """The loose tier: up to 3 partners per gapped point, measured in every frame of its gaps,
    of distance std below the bound, with the 1-99 % quantile band of the observed distances."""
    walk = rankfill.data.load_cmu_07_01(units="mm")
    miss = rankfill.gaps.marker_gaps(walk.n_frames, walk.n_points, frame_rate=120.0, seed=3)
    gapped = rankfill.gaps.apply_mask(walk, miss)
    measured = ~gapped.missing
    bands = band_distances(gapped.positions, measured, miss, units="mm")
    assert bands
    per_point: dict[int, int] = {}
    for c in bands:
        j = c.a if miss[:, c.a].any() and measured[miss[:, c.a], c.b].all() else c.b
        partner = c.b if j == c.a else c.a
        assert measured[miss[:, j], partner].all()
        per_point[j] = per_point.get(j, 0) + 1
        both = measured[:, c.a] & measured[:, c.b]
        d = np.linalg.norm(gapped.positions[both, c.a] - gapped.positions[both, c.b], axis=1)
        assert d.std() < 10.0
        lo, hi = c.band
        assert lo <= np.median(d) <= hi and np.mean((d >= lo - 1e-9) & (d <= hi + 1e-9)) > 0.95
    assert max(per_point.values()) <= 3
