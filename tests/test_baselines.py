"""Baselines: linear, pchip, spline (interpolation), pca (Gløersen & Federolf), softimpute."""

from __future__ import annotations

import numpy as np
import pytest

import rankfill
from rankfill import gaps, metrics
from rankfill.errors import InputError
from rankfill.motion import Motion

BASELINES = ["linear", "pchip", "spline", "pca", "softimpute"]
INTERP = ["linear", "pchip", "spline"]


def _smooth_low_rank_motion(n_frames: int = 400, n_points: int = 10, seed: int = 0) -> Motion:
    """Markers rigidly attached to two moving segments plus a common translation: low rank."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, n_frames)
    offsets = rng.normal(scale=100.0, size=(n_points, 3))
    seg = np.arange(n_points) % 2
    pos = np.empty((n_frames, n_points, 3))
    for s in (0, 1):
        ang = 0.5 * np.sin(t * (1 + s))
        c, si = np.cos(ang), np.sin(ang)
        rot = np.stack(
            [
                np.stack([c, -si, 0 * c], 1),
                np.stack([si, c, 0 * c], 1),
                np.tile([0, 0, 1], (n_frames, 1)),
            ],
            1,
        )  # (F, 3, 3)
        pts = offsets[seg == s]
        pos[:, seg == s] = np.einsum("fij,pj->fpi", rot, pts)
    pos += np.stack([300 * np.sin(0.5 * t), 200 * t, 50 * np.cos(t)], axis=1)[:, None, :] + 1000
    return Motion(pos, [f"m{i}" for i in range(n_points)], 100.0, units="mm")


@pytest.mark.parametrize("method", BASELINES)
def test_fills_exactly_the_missing_entries(method: str) -> None:
    mo = _smooth_low_rank_motion()
    miss = gaps.marker_gaps(mo.n_frames, mo.n_points, frame_rate=100, n_markers=3, seed=1)
    mat = gaps.apply_mask(mo, miss).to_matrix()
    res = rankfill.complete(mat, method=method)
    obs = np.isfinite(mat)
    assert res.matrix.shape == mat.shape
    np.testing.assert_array_equal(res.matrix[obs], mat[obs])  # observed entries kept
    assert np.isfinite(res.matrix).all()  # every gap filled
    assert res.method == method


@pytest.mark.parametrize("method", INTERP)
def test_interpolation_recovers_a_line_exactly(method: str) -> None:
    cols = np.arange(60, dtype=float)
    truth = np.stack([2.0 * cols + 1.0, -0.5 * cols + 3.0, 0 * cols + 7.0])
    mask = np.ones_like(truth, dtype=bool)
    mask[0, 10:30] = False
    mask[1, [3, 4, 40, 41, 42]] = False
    mask[2, 20:25] = False
    res = rankfill.complete(np.where(mask, truth, np.nan), mask, method=method)
    np.testing.assert_allclose(res.matrix, truth, atol=1e-9)


def test_spline_recovers_a_cubic_and_pchip_is_shape_preserving() -> None:
    x = np.linspace(-1, 1, 80)
    truth = (x**3 - x)[None, :]
    mask = np.ones_like(truth, dtype=bool)
    mask[0, 30:50] = False
    spl = rankfill.complete(np.where(mask, truth, np.nan), mask, method="spline").matrix
    np.testing.assert_allclose(spl, truth, atol=1e-9)
    # A step: PCHIP stays within the data's range (no overshoot), a cubic spline does not.
    step = np.r_[np.zeros(20), np.ones(20)][None, :]
    m2 = np.ones_like(step, dtype=bool)
    m2[0, 15:25] = False
    p = rankfill.complete(step, m2, method="pchip").matrix
    assert p.min() >= 0.0 and p.max() <= 1.0
    assert (np.diff(p[0]) >= -1e-12).all()  # monotone data stays monotone


@pytest.mark.parametrize("method", INTERP)
def test_ends_hold_nearest_and_sparse_rows(method: str) -> None:
    m = np.array([[np.nan, np.nan, 1.0, 2.0, np.nan], [np.nan, 5.0, np.nan, np.nan, np.nan],
                  [np.nan] * 5, [1.0, 2.0, 3.0, 4.0, 5.0]])  # fmt: skip
    res = rankfill.complete(m, method=method)
    np.testing.assert_allclose(res.matrix[0], [1, 1, 1, 2, 2])  # ends held
    np.testing.assert_allclose(res.matrix[1], [5] * 5)  # one sample: constant
    assert np.isnan(res.matrix[2]).all()  # nothing observed: left NaN, and counted
    assert res.info["n_unfilled"] == 5
    np.testing.assert_array_equal(res.matrix[3], m[3])


def test_interpolation_rejects_parameters() -> None:
    with pytest.raises(InputError, match=r"does not take option.*order.*accepts: none"):
        rankfill.complete(np.array([[1.0, np.nan, 3.0]]), method="pchip", order=3)


def test_pca_recovers_low_rank_smooth_motion() -> None:
    mo = _smooth_low_rank_motion()
    miss = gaps.marker_gaps(mo.n_frames, mo.n_points, frame_rate=100, n_markers=3,
                            gaps_per_marker=2, length_s=(0.5, 1.0), seed=2)  # fmt: skip
    g = gaps.apply_mask(mo, miss)
    pca = Motion.from_matrix(rankfill.complete(g.to_matrix(), method="pca").matrix, g)
    pchip = Motion.from_matrix(rankfill.complete(g.to_matrix(), method="pchip").matrix, g)
    err_pca = metrics.rmse(mo, pca, miss)
    err_pchip = metrics.rmse(mo, pchip, miss)
    # Rigid segments: the gapped markers are linear in the others, up to the small weights.
    assert err_pca < 0.02 * err_pchip
    assert err_pca < 5.0  # mm, on a motion spanning metres
    # R1 (all at once) works too when complete frames exist.
    r1 = rankfill.complete(g.to_matrix(), method="pca", algorithm=1)
    assert metrics.rmse(mo, Motion.from_matrix(r1.matrix, g), miss) < 0.05 * err_pchip


def test_pca_never_observed_marker_and_bad_params() -> None:
    mo = _smooth_low_rank_motion(100, 6)
    miss = gaps.whole_marker(100, 6, marker=2)
    res = rankfill.complete(gaps.apply_mask(mo, miss).to_matrix(), method="pca")
    # No training frame for that marker: nothing to reconstruct from, left NaN and said so.
    assert np.isnan(res.matrix[6:9]).all()
    assert "without a complete training frame" in res.message
    with pytest.raises(InputError):
        rankfill.complete(mo.to_matrix(), method="pca", algorithm=3)
    with pytest.raises(InputError):
        rankfill.complete(np.ones((4, 5)), method="pca", dims=3)


def test_pca_weight_scale_follows_units() -> None:
    mo = _smooth_low_rank_motion()
    miss = gaps.marker_gaps(mo.n_frames, mo.n_points, frame_rate=100, n_markers=2, seed=4)
    in_mm = rankfill.complete(gaps.apply_mask(mo, miss).to_matrix(), method="pca").matrix
    mo_m = mo.to_units("m")
    in_m = rankfill.complete(gaps.apply_mask(mo_m, miss).to_matrix(), method="pca", units="m")
    # Same fill up to round-off (the data are exactly low rank, so tiny components are noise).
    np.testing.assert_allclose(in_m.matrix * 1000.0, in_mm, atol=0.1)
    with pytest.raises(InputError):
        rankfill.complete(in_m.matrix, method="pca", units="parsec")


def test_pca_fill_does_not_hang_on_the_eigensolvers_signs(monkeypatch: pytest.MonkeyPatch) -> None:
    """An eigenvector's sign is arbitrary (a rounding-level change of the input flips it), so
    the fill must not depend on it: the bundled Vicon trial filled with every component's sign
    drawn at random is the same fill. (Federolf's product pairs components by index; with
    the signs as the solver gave them, a relative 1e-15 change of the input moved LFT3's fill
    by 48 mm.)"""
    from rankfill.data import SAMPLE_C3D
    from rankfill.solvers import pca as pca_module

    m = rankfill.read(SAMPLE_C3D)
    x = m.to_matrix()
    base = rankfill.complete(x, method="pca").matrix
    tiny = rankfill.complete(
        x * (1 + 1e-15 * np.random.default_rng(0).standard_normal(x.shape)), method="pca"
    )
    np.testing.assert_allclose(tiny.matrix, base, atol=1e-6)
    solve = pca_module._pca
    rng = np.random.default_rng(1)

    def flipped(y: np.ndarray, gram: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        v, s = solve(y, gram)
        return v * rng.choice([-1.0, 1.0], size=v.shape[1]), s

    monkeypatch.setattr(pca_module, "_pca", flipped)
    np.testing.assert_allclose(rankfill.complete(x, method="pca").matrix, base, atol=1e-6)


def test_pca_fill_does_not_hang_on_a_null_space_basis(monkeypatch: pytest.MonkeyPatch) -> None:
    """Donors that move as one (a marker and a copy of it at a fixed offset) leave the
    zeroed basis rank-deficient; any orthonormal basis of its null space is as good an
    eigendecomposition, so the fill must not depend on which the solver returns."""
    from rankfill.solvers import pca as pca_module

    t = np.linspace(0, 6, 300)
    a = np.stack([300 * np.sin(t), 200 * np.cos(1.3 * t), 900 + 50 * np.sin(2.1 * t)], axis=1)
    b = a + np.array([120.0, -40.0, 15.0])  # moves exactly with a where c is seen ...
    b[120:170] += np.linspace(0, 20, 50)[:, None]  # ... and slides off it while c is not
    c = a + 80 * np.stack([np.cos(t), np.sin(t), 0.3 * np.sin(0.7 * t)], axis=1)
    pos = np.stack([c, a, b], axis=1)
    pos[120:170, 0] = np.nan
    m = Motion(pos, ["c", "a", "b"], 100.0)
    base = rankfill.complete(m.to_matrix(), method="pca").matrix
    solve = pca_module._pca
    spin = np.random.default_rng(2)

    def other_null_basis(y: np.ndarray, gram: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        v, sv = solve(y, gram)
        null = sv < 1e-6 * sv[0]
        if null.sum() > 1:
            q, _ = np.linalg.qr(spin.normal(size=(int(null.sum()), int(null.sum()))))
            v = v.copy()
            v[:, null] = v[:, null] @ q
        return v, sv

    monkeypatch.setattr(pca_module, "_pca", other_null_basis)
    np.testing.assert_allclose(
        rankfill.complete(m.to_matrix(), method="pca").matrix, base, atol=1e-6
    )


def test_softimpute_recovers_a_low_rank_matrix() -> None:
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(30, 3)) @ rng.normal(size=(3, 200)) + rng.normal(size=(30, 1)) * 5
    miss = gaps.random_entries(truth.shape, 0.5, seed=1)
    res = rankfill.complete(np.where(miss, np.nan, truth), ~miss, method="softimpute")
    rel = np.linalg.norm((res.matrix - truth)[miss]) / np.linalg.norm(truth[miss])
    assert rel < 0.05
    assert res.rank < min(truth.shape)
    assert res.params["lam"] < res.info["lam_max"]
    fixed = rankfill.complete(np.where(miss, np.nan, truth), ~miss, method="softimpute", lam=1.0)
    assert fixed.params["lam"] == 1.0 and fixed.info["validation_rmse"] == []


def test_baselines_work_through_fill() -> None:
    mo = _smooth_low_rank_motion(200, 6)
    miss = gaps.marker_gaps(200, 6, frame_rate=100, n_markers=2, seed=3)
    g = gaps.apply_mask(mo, miss)
    for method in BASELINES:
        out = rankfill.fill(g, method=method, max_error=None)
        np.testing.assert_array_equal(out.filled, miss)
        assert not np.isnan(out.positions).any()


def test_woltring_fills_a_row_seen_only_twice() -> None:
    # Two samples 16 frames apart made the quintic's collocation singular: a scipy traceback
    # from `rankfill fill --method woltring`. Two samples give the line through them.
    x = np.full((3, 60), np.nan)
    x[:, 22] = [1.0, 22.0, 2.0]
    x[:, 38] = [3.0, 38.0, 2.0]
    got = rankfill.complete(x, method="woltring").matrix
    t = np.arange(22, 39)
    line = np.stack([1 + (t - 22) / 8, t.astype(float), np.full(t.size, 2.0)])
    np.testing.assert_allclose(got[:, 22:39], line, atol=1e-9)
