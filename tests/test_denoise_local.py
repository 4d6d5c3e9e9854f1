"""Low rank near each point (solvers/_localpca.py), per-point SURE weights, the DCT-domain
weight search of long rows: against definitions, the existing per-matrix code and the truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.fft import dct
from scipy.spatial.transform import Rotation

from rankfill import data
from rankfill.solvers import complete
from rankfill.solvers._bandsvd import band_shrink, windowed_band_shrink
from rankfill.solvers._localpca import (
    dct_cp,
    dct_fixed,
    distinct_groups,
    local_band_shrink,
    local_pca_smooth,
    rigid_partners,
)
from rankfill.solvers.filters import whittaker


def _clusters(
    n_frames: int = 600,
    n_clusters: int = 4,
    per: int = 4,
    seed: int = 0,
    fast: tuple[float, float] | None = None,
):
    """``(3P, F)`` markers of rigid clusters, each moving (translation and rotation) on its own
    smooth path (0.5-3 cycles over the take; ``fast``: every second cluster's range instead);
    returns the matrix and each point's cluster."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n_frames)
    rows, label = [], []
    for c in range(n_clusters):
        local = rng.normal(0, 60.0, (per, 3))
        lo, hi = fast if fast is not None and c % 2 else (0.5, 3.0)
        freq = rng.uniform(lo, hi, 6)
        phase = rng.uniform(0, 2 * np.pi, 6)
        angles = 0.8 * np.sin(2 * np.pi * freq[:3, None] * t + phase[:3, None]).T  # (F, 3)
        shift = 300 * np.sin(2 * np.pi * freq[3:, None] * t + phase[3:, None]).T + 500 * c
        rot = Rotation.from_rotvec(angles).as_matrix()  # (F, 3, 3)
        pos = np.einsum("fij,pj->fpi", rot, local) + shift[:, None, :]  # (F, per, 3)
        rows.append(pos.transpose(1, 2, 0).reshape(3 * per, n_frames))
        label += [c] * per
    return np.concatenate(rows), np.array(label)


def test_rigid_partners_stay_in_their_own_rigid_cluster() -> None:
    truth, label = _clusters()
    noisy = truth + np.random.default_rng(1).normal(0, 1.0, truth.shape)
    groups = rigid_partners(noisy, 3)
    assert groups.shape == (len(label), 4)
    assert (groups[:, 0] == np.arange(len(label))).all()  # the point itself first
    assert (label[groups] == label[:, None]).all()


def test_rigid_partners_of_exactly_rigid_points_do_not_depend_on_the_unit() -> None:
    """Forward-kinematics joints are rigid to rounding: their spreads are noise, so the
    partners must come out the same in any unit (the same take in mm, m and inches), among
    equally rigid ones by index, and still inside the point's own cluster."""
    truth, label = _clusters(per=5)
    groups = rigid_partners(truth, 4)
    for scale in (1e-3, 1 / 25.4):
        np.testing.assert_array_equal(rigid_partners(truth * scale, 4), groups)
    assert (label[groups] == label[:, None]).all()
    first = [np.flatnonzero(label == label[p])[:5] for p in range(len(label))]
    assert all(sorted(g) == sorted(f) for g, f in zip(groups, first, strict=True))


def test_dct_smoother_is_the_exact_first_difference_smoother() -> None:
    # The DCT-II diagonalises D1^T D1 (the path Laplacian) exactly: order 1 is exact.
    rng = np.random.default_rng(2)
    y = rng.normal(size=(3, 200))
    d1 = np.diff(np.eye(200), axis=0)
    lam = 7.5
    ref = np.linalg.solve(np.eye(200) + lam * d1.T @ d1, y.T).T
    out = dct_fixed(y, np.full(3, lam), np.full(3, 1))
    np.testing.assert_allclose(out, ref, atol=1e-10)


def test_dct_cp_picks_the_weight_of_least_unbiased_risk() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(800) / 100.0
    clean = np.stack([20 * np.sin(2 * np.pi * 0.7 * t), 5 * np.cos(2 * np.pi * 2.1 * t)])
    noisy = clean + rng.normal(0, 1.0, clean.shape)
    fit, lam, order = dct_cp(noisy, (2, 3))
    c = dct(noisy, norm="ortho", axis=1)
    mu = {o: (2 * np.sin(np.pi * np.arange(800) / 1600)) ** (2 * o) for o in (2, 3)}

    def cp(row: int, lam_: float, o: int) -> float:
        g = 1 / (1 + lam_ * mu[o])
        return float(np.sum((1 - g) ** 2 * c[row] ** 2) + 2 * g.sum())

    for r in range(2):
        chosen = cp(r, lam[r], int(order[r]))
        for o in (2, 3):
            for g in np.arange(-3, 12.01, 0.25):
                assert chosen <= cp(r, 10.0**g, o) + 1e-9
        # and it denoises: well below the noise
        assert np.sqrt(np.mean((fit[r] - clean[r]) ** 2)) < 0.5


def _whitened_clusters(per: int, scale: float, seed: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Three rigid clusters of ``per`` points, centred, in units of unit noise, and noisy; with
    each point's 4 rigid partners."""
    truth, _ = _clusters(n_frames=300, n_clusters=3, per=per)
    z = (truth - truth.mean(axis=1, keepdims=True)) / scale
    z += np.random.default_rng(seed).normal(size=z.shape)
    return z, rigid_partners(z, 4)


@pytest.mark.parametrize("per", [3, 5])
def test_local_band_shrink_is_band_shrink_of_each_group(per: int) -> None:
    # per=5 with 4 partners: the points of a cluster share their group in other orders, and
    # the estimate made once per set must still give each point its own rows.
    z, groups = _whitened_clusters(per, scale=50.0, seed=4)
    sets, owner, own = distinct_groups(groups)
    if per == 5:
        assert len(sets) == 3  # one per cluster
    for p, g in enumerate(groups):
        assert sorted(g) == list(sets[owner[p]]) and (sets[owner[p]][own[p] // 3] == p).all()
    for window in (None, 128, 64):
        out = local_band_shrink(z, groups, window=window)
        for p, g in enumerate(groups):
            rows = (3 * g[:, None] + np.arange(3)).ravel()
            ref = (
                band_shrink(z[rows], min_width=32, growth=0.4)
                if window is None
                else windowed_band_shrink(z[rows], window=window, min_width=32, growth=0.4)
            )
            np.testing.assert_allclose(out[3 * p : 3 * p + 3], ref[:3], atol=1e-9)


@pytest.mark.parametrize("per", [3, 5])
def test_local_pca_smooth_is_the_smoothed_components_of_each_group(per: int) -> None:
    # The definition, point by point in its group's own order (per=5: shared groups).
    z, groups = _whitened_clusters(per, scale=20.0, seed=7)
    out, chosen = local_pca_smooth(z, groups, (2, 3))
    assert len(chosen) == len(groups)
    for p, g in enumerate(groups):
        rows = (3 * g[:, None] + np.arange(3)).ravel()
        u, s, vt = np.linalg.svd(z[rows], full_matrices=False)
        smooth, lams, ords = dct_cp(s[:, None] * vt, (2, 3))
        np.testing.assert_allclose(out[3 * p : 3 * p + 3], u[:3] @ smooth, atol=1e-9)
        np.testing.assert_array_equal(chosen[p][0], lams)
        np.testing.assert_array_equal(chosen[p][1], ords)


def test_local_components_denoise_rigid_clusters_and_hold_their_choice() -> None:
    truth, _ = _clusters()
    sigma = 1.0
    noisy = truth + np.random.default_rng(5).normal(0, sigma, truth.shape)
    mean = noisy.mean(axis=1, keepdims=True)
    z = (noisy - mean) / sigma
    groups = rigid_partners(noisy)
    est, chosen = local_pca_smooth(z, groups, (2, 3, 4))
    err = np.sqrt(np.mean((mean + est * sigma - truth) ** 2))
    assert err < 0.5 * sigma
    # the weights chosen on the data, given back, give the same estimate (the SURE probe)
    again, _ = local_pca_smooth(z, groups, (2, 3, 4), chosen)
    np.testing.assert_allclose(again, est, atol=1e-9)


def _noisy_serve(sigma_mm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bundled tennis serve's markers seen in every frame, in mm, with white noise of
    ``sigma_mm`` (seed 11): the noisy ``(3P, F)`` matrix, the clean one and an all-True mask."""
    truth = data.load_tennis_serve()[1].to_units("mm")
    keep = np.isfinite(truth.positions).all(axis=(0, 2))
    clean = truth.positions[:, keep]
    noisy = clean + np.random.default_rng(11).normal(0, sigma_mm, clean.shape)
    matrix = noisy.transpose(1, 2, 0).reshape(-1, noisy.shape[0])
    ref = clean.transpose(1, 2, 0).reshape(-1, clean.shape[0])
    return matrix, ref, np.ones(matrix.shape, dtype=bool)


@pytest.mark.parametrize("sigma_mm", [1.0, 3.0])
def test_local_estimates_lower_the_default_denoisers_error_on_real_markers(
    sigma_mm: float,
) -> None:
    # The bundled tennis serve (39 skin markers, 50 Hz): the estimates near each point lower
    # the error against the truth (here to 0.93-0.94 of it; on the denoising bench's 10 s of
    # the take 0.756 -> 0.715 and 0.818 -> 0.767 of the best Butterworth at 1 and 3 mm).
    matrix, ref, mask = _noisy_serve(sigma_mm)
    errs = {}
    for local in (True, False):
        res = complete(matrix, mask, method="lowrank-smooth", local=local)
        errs[local] = float(np.sqrt(np.mean((res.matrix - ref) ** 2)))
    assert errs[True] < 0.98 * errs[False], errs


def test_long_rows_choose_their_weight_in_the_dct_domain_near_the_exact_criterion() -> None:
    rng = np.random.default_rng(10)
    t = np.arange(2600) / 120.0
    clean = 40 * np.sin(2 * np.pi * 0.4 * t) + 8 * np.sin(2 * np.pi * 1.7 * t + 1)
    y = (clean + rng.normal(0, 1.0, t.size))[None, :]
    _, lam, _ = whittaker(y, order=3, sigma=1.0)  # 2600 > EXACT_TRACE_FRAMES: the DCT search

    def exact_cp(lam_: float) -> float:
        fit, _, edf = whittaker(y, order=3, lam=lam_)
        return float(np.sum((y - fit) ** 2) + 2 * edf[0])

    def error(lam_: float) -> float:
        fit, _, _ = whittaker(y, order=3, lam=lam_)
        return float(np.sum((fit - clean) ** 2))

    grid = 10.0 ** np.arange(-3, 12.01, 0.25)
    best = grid[np.argmin([exact_cp(v) for v in grid])]
    # the exact criterion's choice and the DCT one's give errors within 10 % of each other
    assert error(float(lam[0])) <= 1.1 * error(float(best))
    assert abs(np.log10(lam[0] / best)) <= 0.5
