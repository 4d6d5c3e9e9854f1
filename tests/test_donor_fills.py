"""Woltring, pattern and rigid-body fills, each against its definition."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import rankfill
from rankfill import Motion
from rankfill.errors import InputError
from rankfill.solvers import available_methods, complete, solver_spec


def _matrix(pos: np.ndarray) -> np.ndarray:
    return pos.transpose(1, 2, 0).reshape(-1, pos.shape[0])


def _points(mat: np.ndarray) -> np.ndarray:
    return mat.reshape(-1, 3, mat.shape[1]).transpose(2, 0, 1)


def test_registered_and_usable_through_fill() -> None:
    for name in ("woltring", "pattern", "rigid"):
        assert name in available_methods(kind="completion")
    assert solver_spec("pattern").options == {"donors"}
    assert solver_spec("rigid").options == {"donors", "n_donors", "fallback", "wanted"}
    m = rankfill.data.load_sample_c3d()
    for name in ("woltring", "pattern", "rigid"):
        out = rankfill.fill(m, method=name)
        assert out.fill_report.method == name
        seen = ~m.missing
        assert np.array_equal(out.positions[seen], m.positions[seen])
        assert out.filled.sum() > 0
    with pytest.raises(InputError, match="does not take"):
        complete(np.ones((3, 5)), method="pattern", n_donors=3)


# ---------------------------------------------------------------------- Woltring
def test_woltring_is_the_natural_quintic_spline() -> None:
    t = np.arange(200.0)
    row = np.sin(t / 17) + 0.3 * np.cos(t / 11)
    mask = np.ones(t.size, bool)
    mask[60:75] = False
    mask[120:124] = False
    res = complete(row[None], mask[None], method="woltring")
    got = res.matrix[0]
    assert np.array_equal(got[mask], row[mask])
    # Independent reference: the minimiser of the summed squared third differences (discrete
    # jerk) through the observed samples, solved as a least-squares problem on the unknowns.
    d3 = np.diff(np.eye(t.size), 3, axis=0)
    unknown = ~mask
    a = d3[:, unknown]
    b = -d3[:, mask] @ row[mask]
    ref = row.copy()
    ref[unknown] = np.linalg.lstsq(a, b, rcond=None)[0]
    amplitude = np.ptp(row)
    assert np.max(np.abs(got[unknown] - ref[unknown])) < 1e-4 * amplitude
    # The cubic spline minimises the squared second derivative instead: 100x farther here.
    cubic = complete(row[None], mask[None], method="spline").matrix[0]
    err_quintic = np.max(np.abs(got[unknown] - ref[unknown]))
    assert np.max(np.abs(cubic[unknown] - ref[unknown])) > 10 * err_quintic
    # A quadratic has zero third and fourth derivatives: the natural quintic reproduces it.
    quad = 0.002 * (t - 80) ** 2 - 0.1 * t + 3
    q = complete(quad[None], mask[None], method="woltring").matrix[0]
    np.testing.assert_allclose(q, quad, atol=1e-8)


# ---------------------------------------------------------------------- pattern
def test_pattern_reproduces_the_donors_shape() -> None:
    rng = np.random.default_rng(2)
    n = 150
    t = np.arange(n)
    donor = np.stack([np.sin(t / 9) * 100, np.cos(t / 13) * 80, 0.5 * t], axis=1)
    drift = np.outer(t, [0.2, -0.1, 0.05])  # the offset moves linearly: still exact
    target = donor + np.array([30.0, -20.0, 5.0]) + drift
    noise = rng.normal(0, 50, (n, 3))  # an unrelated point
    pos = np.stack([target, donor, noise], axis=1)
    gap = slice(50, 90)
    pos[gap, 0] = np.nan
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="pattern")
    out = _points(res.matrix)
    np.testing.assert_allclose(out[gap, 0], target[gap], atol=1e-9)
    assert res.info["donors_used"] == {"0:50": 1}
    # Naming a donor forces it (here the unrelated point): its shape is copied, ends matched.
    forced = _points(complete(mat, np.isfinite(mat), method="pattern", donors={0: 2}).matrix)
    w = (np.arange(50, 90) - 49) / 41
    off0, off1 = target[49] - noise[49], target[90] - noise[90]
    expect = noise[gap] + (1 - w)[:, None] * off0 + w[:, None] * off1
    np.testing.assert_allclose(forced[gap, 0], expect, atol=1e-9)


def test_pattern_edge_gap_and_no_donor() -> None:
    n = 40
    t = np.arange(n, dtype=float)
    donor = np.stack([t, t**2 / 10, np.sin(t)], axis=1)
    pos = np.stack([donor + 5.0, donor], axis=1)
    pos[30:, 0] = np.nan  # reaches the end: one anchor, constant offset
    pos[10:15, 1] = np.nan  # the donor's own gap: point 0 is seen there, but not at 30.. (ok)
    mat = _matrix(pos)
    out = _points(complete(mat, np.isfinite(mat), method="pattern").matrix)
    np.testing.assert_allclose(out[30:, 0], donor[30:] + 5.0, atol=1e-9)
    np.testing.assert_allclose(out[10:15, 1], donor[10:15], atol=1e-9)
    lone = _matrix(np.where(np.arange(n)[:, None, None] < 20, pos[:, :1], np.nan))
    lone[:, 25:] = np.nan
    res = complete(lone, np.isfinite(lone), method="pattern")
    assert res.info["n_unfilled"] > 0


# ---------------------------------------------------------------------- rigid
def _rigid_take(n: int = 120, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    body = rng.normal(0, 60, (5, 3))  # 5 markers on one segment
    rots = Rotation.from_rotvec(np.outer(np.sin(np.arange(n) / 15), [0.3, 1.0, -0.4]))
    trans = np.stack(
        [np.arange(n) * 8.0, 300 * np.sin(np.arange(n) / 20), 900 + 0 * np.arange(n)], 1
    )
    seg = np.einsum("nij,kj->nki", rots.as_matrix(), body) + trans[:, None]
    other = rng.normal(0, 200, (n, 2, 3)).cumsum(axis=0)  # two unrelated markers
    return np.concatenate([seg, other], axis=1)


def test_rigid_cluster_refilled_exactly() -> None:
    truth = _rigid_take()
    pos = truth.copy()
    pos[40:80, 0] = np.nan
    pos[:10, 2] = np.nan  # at the take's start: one anchor
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="rigid")
    out = _points(res.matrix)
    np.testing.assert_allclose(out[40:80, 0], truth[40:80, 0], atol=1e-8)
    np.testing.assert_allclose(out[:10, 2], truth[:10, 2], atol=1e-8)
    # The automatic choice took markers of the same segment, not the unrelated ones.
    assert set(res.info["clusters_used"]["0:40"]) <= {1, 2, 3, 4}
    named = complete(mat, np.isfinite(mat), method="rigid", donors={0: [4, 3, 1]}, n_donors=3)
    np.testing.assert_allclose(_points(named.matrix)[40:80, 0], truth[40:80, 0], atol=1e-8)
    assert named.info["clusters_used"]["0:40"] == [4, 3, 1] or set(
        named.info["clusters_used"]["0:40"]
    ) == {1, 3, 4}


def test_coincident_donors_are_one_point_whatever_their_rounding() -> None:
    """Three joints at one place (a BVH hand, its finger base and its thumb, zero offsets) are
    rigid with the point and rank first, but they are one point, not a plane: with a relative
    change of 1e-15 their extent was rounding noise that passed for a shape, and the Kabsch
    fit on it moved CMU 07_01's thumb by 76 mm. Each change must give the accurate fill."""
    seg = _rigid_take()[:, :5]
    rng = np.random.default_rng(5)
    wobble = np.cumsum(rng.normal(0, 0.05, seg[:, 2:].shape), axis=0)  # skin-like, not rigid
    truth = np.concatenate([seg[:, :1], seg[:, [1, 1, 1]], seg[:, 2:] + wobble], axis=1)
    pos = truth.copy()
    pos[40:80, 0] = np.nan
    fills = []
    for seed in range(4):
        scale = 1 + (1e-15 * np.random.default_rng(seed).standard_normal(pos.shape) if seed else 0)
        mat = _matrix(pos * scale)
        fills.append(_points(complete(mat, np.isfinite(mat), method="rigid").matrix)[40:80, 0])
    for got in fills:
        assert np.abs(got - truth[40:80, 0]).max() < 5.0
        np.testing.assert_allclose(got, fills[0], atol=1e-6)


def test_rigid_needs_three_donors() -> None:
    truth = _rigid_take()
    pos = truth.copy()
    pos[40:80, 0] = np.nan
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="rigid", donors={0: [1, 2]})
    assert res.info["n_unfilled"] == 3 * 40
    # fallback: donors that cannot serve the gap give way to the model's own choice.
    res = complete(mat, np.isfinite(mat), method="rigid", donors={0: [1, 2]}, fallback=True)
    assert res.info["n_unfilled"] == 0
    np.testing.assert_allclose(_points(res.matrix)[40:80, 0], truth[40:80, 0], atol=1e-8)
    with pytest.raises(InputError, match="fallback"):
        complete(mat, np.isfinite(mat), method="rigid", fallback="yes")
    with pytest.raises(InputError, match="n_donors"):
        complete(mat, np.isfinite(mat), method="rigid", n_donors=2)
    with pytest.raises(InputError, match="point indices"):
        complete(mat, np.isfinite(mat), method="rigid", donors=[99])


def _tethered(truth: np.ndarray, seed: int = 0) -> np.ndarray:
    """Three markers each at a constant distance from marker 0 but swinging about it on their
    own (a chain of bones around a joint): no rigid body with it or with each other."""
    rng = np.random.default_rng(seed)
    n = truth.shape[0]
    out = []
    for k in range(3):
        axis = rng.normal(size=3)
        rot = Rotation.from_rotvec(np.outer(np.sin(np.arange(n) / (7 + 3 * k)), axis))
        out.append(truth[:, 0] + rot.apply(rng.normal(0, 80, 3)))
    return np.stack(out, axis=1)


def test_rigid_takes_a_cluster_rigid_with_itself_not_only_with_the_point() -> None:
    """Donors first in the pool and each at a constant distance from the point (zero spread to
    it) but moving against each other must lose to a truly rigid cluster: the distances to the
    point alone do not make a rigid body."""
    from rankfill.solvers._donors import Gap, Rigidity
    from rankfill.solvers.rigid import choose_cluster

    seg = _rigid_take()[:, :5]
    truth = np.concatenate([seg[:, :1], _tethered(seg), seg[:, 1:]], axis=1)  # 0, 3 tethered, 4
    pos = truth.copy()
    pos[40:80, 0] = np.nan
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="rigid")
    assert set(res.info["clusters_used"]["0:40"]) <= {4, 5, 6, 7}
    assert res.info["cluster_spread"]["0:40"] < 1e-9
    np.testing.assert_allclose(_points(res.matrix)[40:80, 0], truth[40:80, 0], atol=1e-8)
    # The tethered markers alone: a cluster is found, and its spread says it is not rigid.
    seen = ~np.isnan(pos[..., 0])
    found = choose_cluster(pos, Rigidity(pos, seen), Gap(0, 40, 80, 120), [1, 2, 3], 3)
    assert found is not None and found[1] > 1.0


def test_shared_spreads_are_those_of_the_data(monkeypatch: pytest.MonkeyPatch) -> None:
    """Within ``Rigidity.sharing`` (one fill), ``Rigidity.shared`` hands the same spreads to
    every caller with equal data (a copy, or other values where unseen), new ones for other
    data, each the standard deviation of the pair's distance over the frames both are seen
    (numpy's nanstd, the definition); outside, and once the fill is over, nothing is kept."""
    from rankfill.solvers import _donors
    from rankfill.solvers._donors import Rigidity

    rng = np.random.default_rng(3)
    pos = rng.normal(size=(60, 6, 3)).cumsum(axis=0)
    seen = rng.random((60, 6)) > 0.2
    pos[~seen] = np.nan
    assert Rigidity.shared(pos, seen) is not Rigidity.shared(pos, seen)  # not sharing
    with Rigidity.sharing():
        first = Rigidity.shared(pos, seen)
        other = pos.copy()
        other[~seen] = 1e3  # unseen values do not enter the spreads
        assert Rigidity.shared(other, seen.copy()) is first
        moved = pos.copy()
        moved[seen[:, 2].argmax(), 2] += 1.0
        assert Rigidity.shared(moved, seen) is not first
        d = np.linalg.norm(pos[:, :1] - pos[:, 1:], axis=2)  # NaN where either is unseen
        np.testing.assert_allclose(first.row(0)[1:], np.nanstd(d, axis=0), rtol=1e-12)
        assert first.row(0)[0] == np.inf
        np.testing.assert_array_equal(first.row(3), Rigidity(pos, seen).row(3))
        # Bounded: the oldest are let go.
        for k in range(_donors.SHARED_TAKES + 1):
            Rigidity.shared(pos + k + 1.0, seen)
        assert len(Rigidity._cache) <= _donors.SHARED_TAKES
        assert Rigidity.shared(pos, seen) is not first
    assert not Rigidity._cache
    # A fill shares them among its models (fewer made than asked for), and keeps none after.
    made, asked = [], []
    init, shared = Rigidity.__init__, Rigidity.shared.__func__  # type: ignore[attr-defined]
    monkeypatch.setattr(Rigidity, "__init__", lambda self, *a: made.append(1) or init(self, *a))
    monkeypatch.setattr(
        Rigidity, "shared", classmethod(lambda cls, *a: asked.append(1) or shared(cls, *a))
    )
    truth = _rigid_take()
    gapped = truth.copy()
    gapped[40:80, 0] = np.nan
    gapped[60:90, 6] = np.nan
    rankfill.fill(Motion(gapped, [f"p{i}" for i in range(truth.shape[1])], 100.0))
    assert 0 < len(made) < len(asked)
    assert not Rigidity._cache


def test_fill_does_not_trust_a_rigid_cluster_missing_a_donor_during_the_gap() -> None:
    """Validation hides runs of the point where all its rigid partners are seen and the rigid
    model reproduces them exactly; if one partner is missing during the real gap the model fills
    it from a looser cluster, which validation never measured: the method keeps the gap."""
    import sys

    import rankfill.fill
    from rankfill.solvers.rigid import gap_clusters

    fill_module = sys.modules["rankfill.fill"]
    n = 600
    seg = _rigid_take(n)[:, :4]  # 4 markers of one segment: 0 and its 3 rigid partners
    truth = np.concatenate([seg, _tethered(seg, seed=2)], axis=1)
    rng = np.random.default_rng(4)
    truth = truth + rng.normal(0, 0.05, truth.shape)  # a little noise: spreads are not all 0
    pos = truth.copy()
    pos[200:300, 0] = np.nan
    pos[230:260, 1] = np.nan  # a rigid partner occluded inside the gap
    motion = rankfill.Motion(pos, [f"m{i}" for i in range(7)], 100.0, units="mm")
    (found,) = gap_clusters(pos, [(0, 200, 300)])
    assert found.donors is not None and 1 not in found.donors
    tol = fill_module.CLUSTER_TOLERANCE_MM
    assert found.spread > fill_module.CLUSTER_RATIO * found.best_spread + tol

    def method_of_gap(out: Motion) -> str:
        return next(g.method for g in out.fill_report.gaps if g.point == "m0")

    # Validation as the hidden runs saw it: the rigid model clearly better (on this smooth
    # synthetic take local PCA is as good, so its verdict is imposed here).
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fill_module, "_clearly_better", lambda v, alt, *a, **k: alt == "rigid")
        # (The first pass's choice: the second one refills the gap with its partner's fill.)
        careful = rankfill.fill(motion, max_error=None, constraints="none", second_pass=False)
        mp.setattr(fill_module, "CLUSTER_RATIO", np.inf)
        naive = rankfill.fill(motion, max_error=None, constraints="none", second_pass=False)
    assert method_of_gap(naive) == "rigid"
    assert method_of_gap(careful) != "rigid"

    def error(out: Motion) -> float:
        d = out.positions[200:300, 0] - truth[200:300, 0]
        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))

    assert error(careful) < 1.0 < 10.0 < error(naive)


# ---------------------------------------------------------------------- segment
def _flexing_take(n: int = 240, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A segment of 4 markers (0 the target) whose marker 3 and the target move with one flex
    ``s(t)`` in the segment's own frame (a foot whose toes bend: the ankle sits elsewhere
    against knee, ball and toes), plus two unrelated markers; the segment turns and travels."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    flex = 25.0 * np.sin(t / 9.0) + 10.0 * np.sin(t / 23.0)
    local = np.repeat(rng.normal(0, 70, (1, 4, 3)), n, axis=0)
    local[:, 0] += flex[:, None] * np.array([0.8, -0.3, 0.5])
    local[:, 3] += flex[:, None] * np.array([-0.2, 0.9, 0.1])
    rots = Rotation.from_rotvec(np.outer(np.sin(t / 17), [0.4, 1.0, -0.3])).as_matrix()
    trans = np.stack([t * 6.0, 250 * np.sin(t / 25), 800 + 0 * t], 1)
    seg = np.einsum("nij,nkj->nki", rots, local) + trans[:, None]
    other = rng.normal(0, 150, (n, 2, 3)).cumsum(axis=0)
    return np.concatenate([seg, other], axis=1), flex


def test_segment_learns_how_the_point_sits_in_a_flexing_segment() -> None:
    truth, _ = _flexing_take()
    pos = truth.copy()
    pos[100:160, 0] = np.nan  # 60 frames, several flex cycles
    mat = _matrix(pos)
    seg = complete(mat, np.isfinite(mat), method="segment")
    rig = complete(mat, np.isfinite(mat), method="rigid")
    assert seg.info["clusters_used"]["0:100"] == rig.info["clusters_used"]["0:100"]
    assert set(seg.info["clusters_used"]["0:100"]) == {1, 2, 3}

    def err(res: rankfill.CompletionResult) -> float:
        d = _points(res.matrix)[100:160, 0] - truth[100:160, 0]
        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))

    # The rigid-body fill holds the flex of the anchors (tens of mm off); the regression on
    # the cluster's shape follows it, up to the ridge's shrinkage.
    assert err(rig) > 10.0
    assert err(seg) < 0.02 * err(rig)
    # Measured samples are untouched.
    seen = np.isfinite(mat)
    assert np.array_equal(seg.matrix[seen], mat[seen])
    # The point's distances to its donors vary (the flex; by millimetres): a limit below the
    # largest spread leaves the gap to the caller, one above it fills the same.
    seen_rows = np.isfinite(pos[:, 0, 0])
    spread = max(
        float(np.std(np.linalg.norm(pos[seen_rows, q] - pos[seen_rows, 0], axis=1)))
        for q in (1, 2, 3)
    )
    assert spread > 1.0
    tight = complete(mat, np.isfinite(mat), method="segment", max_spread=0.5 * spread)
    assert tight.info["n_loose"] == 1 and tight.info["n_unfilled"] == 3 * 60
    wide = complete(mat, np.isfinite(mat), method="segment", max_spread=2.0 * spread)
    assert np.array_equal(wide.matrix, seg.matrix)
    with pytest.raises(InputError, match="max_spread"):
        complete(mat, np.isfinite(mat), method="segment", max_spread=-1.0)


def test_segment_on_a_rigid_cluster_is_the_rigid_fill() -> None:
    truth = _rigid_take()
    pos = truth.copy()
    pos[40:80, 0] = np.nan
    pos[:10, 2] = np.nan  # one anchor only
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="segment")
    out = _points(res.matrix)
    np.testing.assert_allclose(out[40:80, 0], truth[40:80, 0], atol=1e-6)
    np.testing.assert_allclose(out[:10, 2], truth[:10, 2], atol=1e-6)
    assert solver_spec("segment").options == {
        "donors",
        "n_donors",
        "fallback",
        "wanted",
        "max_spread",
    }
    with pytest.raises(InputError, match="n_donors"):
        complete(mat, np.isfinite(mat), method="segment", n_donors=2)
    # Named donors that cannot make a cluster (and none named for point 2): left NaN.
    res = complete(mat, np.isfinite(mat), method="segment", donors={0: [1, 2]})
    assert res.info["n_unfilled"] == 3 * (40 + 10)


def test_fill_takes_the_segment_model_where_its_runs_say_so() -> None:
    """The flexing segment's target, in a take where the method can only interpolate its
    neighbours: ``fill`` validates the segment model on the gap's own hidden runs and uses it."""
    truth, _ = _flexing_take(n=600)
    pos = truth.copy()
    pos[300:360, 0] = np.nan
    m = Motion(pos, [f"m{i}" for i in range(pos.shape[1])], 100.0, units="mm")
    out = rankfill.fill(m)
    (gap,) = [g for g in out.fill_report.gaps if g.point == "m0"]
    assert gap.method == "segment"
    d = out.positions[300:360, 0] - truth[300:360, 0]
    assert float(np.sqrt(np.mean(np.sum(d**2, axis=1)))) < 1.0


def test_a_blend_is_the_mean_of_the_method_and_the_donor_model(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A noisy take where neither the method nor the rigid-body model is clearly better on the
    gap's hidden runs, but their mean is better than the method on each: the gap gets the mean
    of the two fills (without constraints, exactly), and says so. Its cluster flexes by more
    than the 10 mm a blend's rigid-body half may come from: refused by default, taken with
    the limit raised."""
    import importlib

    # The module (``rankfill.fill`` is also the function re-exported by the package).
    fill_module = importlib.import_module("rankfill.fill")
    truth, _ = _flexing_take(n=600, seed=9)
    pos = truth + np.random.default_rng(9).normal(0, 4.0, truth.shape)
    pos[300:360, 0] = np.nan
    m = Motion(pos, [f"m{i}" for i in range(pos.shape[1])], 100.0, units="mm")
    (kept,) = [g for g in rankfill.fill(m, constraints="none").fill_report.gaps if g.point == "m0"]
    assert kept.method.startswith("auto (")
    monkeypatch.setattr(fill_module, "SEGMENT_MAX_SPREAD_MM", 1e9)
    out = rankfill.fill(m, constraints="none")
    (gap,) = [g for g in out.fill_report.gaps if g.point == "m0"]
    # With the limit raised the segment model is a candidate too, and its blend wins.
    assert gap.method.startswith("segment + auto (") and gap.predicted_rmse_mm is not None
    own = rankfill.fill(m, constraints="none", validation_rounds=0)
    mat = m.to_matrix()
    seg = Motion.from_matrix(complete(mat, np.isfinite(mat), method="segment").matrix, m)
    np.testing.assert_allclose(
        out.positions[300:360, 0],
        0.5 * (own.positions[300:360, 0] + seg.positions[300:360, 0]),
        atol=1e-9,
    )


def test_a_blend_takes_the_share_of_its_variant(monkeypatch: pytest.MonkeyPatch) -> None:
    """The blend of the test above with only a 75 % share measured: the gap gets exactly 0.75 of
    the segment model's fill and 0.25 of the method's, and its report names the share."""
    import importlib

    fill_module = importlib.import_module("rankfill.fill")
    truth, _ = _flexing_take(n=600, seed=9)
    pos = truth + np.random.default_rng(9).normal(0, 4.0, truth.shape)
    pos[300:360, 0] = np.nan
    m = Motion(pos, [f"m{i}" for i in range(pos.shape[1])], 100.0, units="mm")
    monkeypatch.setattr(fill_module, "SEGMENT_MAX_SPREAD_MM", 1e9)
    monkeypatch.setattr(fill_module, "BLEND_WEIGHTS", (0.75,))
    monkeypatch.setattr(fill_module, "BLEND_UNEVEN_PENALTY", 1.0)
    out = rankfill.fill(m, constraints="none")
    (gap,) = [g for g in out.fill_report.gaps if g.point == "m0"]
    assert gap.method.startswith("segment 75% + auto (")
    own = rankfill.fill(m, constraints="none", validation_rounds=0)
    mat = m.to_matrix()
    seg = Motion.from_matrix(complete(mat, np.isfinite(mat), method="segment").matrix, m)
    np.testing.assert_allclose(
        out.positions[300:360, 0],
        0.75 * seg.positions[300:360, 0] + 0.25 * own.positions[300:360, 0],
        atol=1e-9,
    )


def test_the_blend_rule_on_its_definition() -> None:
    """``_blend_better`` on hand-made run errors: every run better by 0.9x in geometric mean;
    from 4 runs on, one run may be lost, by at most 1.3x."""
    import importlib

    fm = importlib.import_module("rankfill.fill")

    def better(blend: list[float], method: list[float]) -> bool:
        variants = {"b": ([None], [blend]), "m": ([None], [method])}
        return bool(fm._blend_better(variants, "b", "m", 0))

    assert better([1.0, 1.0], [2.0, 2.0])
    assert not better([1.0], [2.0])  # one run is not enough
    assert not better([0.5, 2.1, 0.5], [1.0, 2.0, 1.0])  # 3 runs: no loss allowed
    assert better([0.5, 2.1, 0.5, 0.5], [1.0, 2.0, 1.0, 1.0])  # 4 runs: one small loss
    assert not better([0.5, 2.7, 0.5, 0.5], [1.0, 2.0, 1.0, 1.0])  # ... by more than 1.3x
    assert not better([0.5, 2.1, 2.1, 0.5], [1.0, 2.0, 2.0, 1.0])  # two losses
    assert not better([0.95, 0.95, 0.95, 0.95], [1.0, 1.0, 1.0, 1.0])  # not by 0.9x
    assert fm._blend_of(fm._blend("rigid", 0.25)) == ("rigid", 0.25)
    assert fm._blend_of("rigid") is None
    assert fm._blend_label(fm._blend("segment", 0.5)) == "segment"


def test_the_consensus_and_its_rules_on_their_definitions() -> None:
    """The consensus is the mean of the method's values and the coordinate-wise median of them
    and the other models' (a model without a value left out); it is validated like a blend
    but must win every run by 0.9x; and a gap overlapping in time a gap of a point it keeps a
    learned distance to is coupled (no consensus there)."""
    import importlib

    from rankfill.constraints import Distance

    fm = importlib.import_module("rankfill.fill")
    rng = np.random.default_rng(2)
    own, a, b, c = (rng.normal(size=(7, 3)) for _ in range(4))
    b[2] = np.nan
    got = fm._consensus(own, [a, b, c])
    for i in range(7):
        rows = [own[i], a[i], c[i]] if i == 2 else [own[i], a[i], b[i], c[i]]
        np.testing.assert_allclose(got[i], 0.5 * own[i] + 0.5 * np.median(rows, axis=0))

    def better(cons_runs: list[float], method: list[float]) -> bool:
        return bool(
            fm._consensus_better(
                {fm.CONSENSUS: ([None], [cons_runs]), "m": ([None], [method])}, "m", 0
            )
        )

    assert better([0.5, 0.5], [1.0, 1.0])
    assert not better([0.5, 1.1, 0.5, 0.5], [1.0, 1.0, 1.0, 1.0])  # no lost run, unlike a blend
    assert not better([0.95, 0.95], [1.0, 1.0])

    def gap(p: int, start: int, stop: int) -> fm.GapReport:
        return fm.GapReport(
            point=f"p{p}",
            start=start,
            stop=stop,
            first_frame=start,
            last_frame=stop - 1,
            seconds=(stop - start) / 100,
            method="",
            predicted_rmse_mm=None,
            filled=False,
            point_index=p,
        )

    gaps = [gap(0, 10, 20), gap(1, 15, 30), gap(2, 0, 12), gap(3, 40, 50)]
    coupled = fm._coupled(
        [Distance(0, 1, 100.0, 1.0, 50, "learned"), Distance(2, 3, 80.0, 1.0, 50, "learned")], gaps
    )
    assert [coupled(g) for g in gaps] == [True, True, False, False]


@pytest.mark.parametrize("method", ["rigid", "segment"])
def test_glitches_beside_a_gap_are_not_carried_into_it(
    method: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A rigid body turning and travelling, 0.3 mm of noise; its fifth marker erratic for the
    # 3 frames before a 40-frame gap (40 mm: a marker going out of view). The fill holds the
    # marker where it sits in its cluster at the anchor: there, the glitch's offset stayed for
    # the whole gap (75 mm); the first steady frame outward is taken instead.
    from rankfill.solvers import _glitch

    rng = np.random.default_rng(1)
    t = np.arange(400) / 100.0
    turn = Rotation.from_euler("z", 0.8 * np.sin(2 * np.pi * 0.7 * t)[:, None]).as_matrix()
    body = np.array([[0, 0, 0], [100, 0, 0], [0, 120, 0], [30, 40, 90.0], [60, 60, 30]])
    path = np.stack([500 * t, 100 * np.sin(t), 0 * t], axis=-1)
    truth = np.einsum("fij,pj->fpi", turn, body) + path[:, None, :]
    truth += rng.normal(0.0, 0.3, truth.shape)
    gapped = truth.copy()
    gapped[200:240, 4] = np.nan
    glitched = gapped.copy()
    glitched[197:200, 4] += rng.normal(0.0, 40.0, (3, 3))

    def err(pos: np.ndarray) -> float:
        m = _matrix(pos)
        out = _points(complete(m, np.isfinite(m), method=method).matrix)
        return float(np.sqrt(np.mean(np.sum((out[200:240, 4] - truth[200:240, 4]) ** 2, -1))))

    clean, steady = err(gapped), err(glitched)
    assert steady < 2 * clean
    monkeypatch.setattr(_glitch, "FACTOR", np.inf)
    assert err(gapped) == clean
    assert err(glitched) > 20 * clean
