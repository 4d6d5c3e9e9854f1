"""Denoisers of solvers/filters.py against their definitions and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, savgol_filter, sosfiltfilt

import rankfill
from rankfill import data
from rankfill.errors import InputError
from rankfill.solvers import available_methods, complete, solver_spec
from rankfill.solvers.filters import (
    _whittaker_cp,
    gavish_donoho_rank,
    noise_level,
    whittaker,
    winter_cutoff,
)

RATE = 100.0


def _signal(n: int = 600, rows: int = 6, sigma: float = 0.3, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    clean = np.stack(
        [
            10 * np.sin(2 * np.pi * (0.5 + 0.3 * k) * t + k) + 3 * np.cos(2 * np.pi * 2 * t)
            for k in range(rows)
        ]
    )
    return clean, clean + rng.normal(0, sigma, clean.shape)


def test_registered_as_denoisers() -> None:
    names = set(available_methods(kind="denoiser"))
    assert {"butterworth", "gcvspl", "savgol", "tsvd-denoise", "lowrank-smooth"} <= names
    assert "frame_rate" in solver_spec("butterworth").options


def test_butterworth_matches_scipy_on_complete_rows() -> None:
    _, noisy = _signal()
    res = complete(noisy, method="butterworth", frame_rate=RATE, cutoff=6.0)
    sos = butter(2, 6.0 / (RATE / 2), output="sos")
    np.testing.assert_allclose(res.matrix, sosfiltfilt(sos, noisy, axis=1), atol=1e-9)


def test_butterworth_filters_each_run_and_keeps_gaps() -> None:
    _, noisy = _signal()
    mask = np.ones(noisy.shape, dtype=bool)
    mask[2, 200:260] = False
    res = complete(
        np.where(mask, noisy, np.nan), mask, method="butterworth", frame_rate=RATE, cutoff=6.0
    )
    assert np.isnan(res.matrix[2, 200:260]).all() and np.isfinite(res.matrix[mask]).all()
    sos = butter(2, 6.0 / (RATE / 2), output="sos")
    np.testing.assert_allclose(res.matrix[2, :200], sosfiltfilt(sos, noisy[2, :200]), atol=1e-9)
    np.testing.assert_allclose(res.matrix[2, 260:], sosfiltfilt(sos, noisy[2, 260:]), atol=1e-9)


def test_winter_cutoff_is_sensible_and_finds_the_noise_line() -> None:
    clean, noisy = _signal(n=1000, sigma=0.5)
    cutoffs, curves = winter_cutoff(noisy, frame_rate=RATE)
    # Content up to ~2 Hz, noise white: the cutoff lies above the content, well below Nyquist.
    assert ((cutoffs > 2.0) & (cutoffs < 15.0)).all(), cutoffs
    # At the top of the grid the residual is (almost) all the noise passed through.
    assert curves["residual"][:, 0].min() > curves["residual"][:, -1].max()
    res = complete(noisy, method="butterworth", frame_rate=RATE)
    err = np.sqrt(np.mean((res.matrix - clean) ** 2))
    assert err < 0.5 * np.sqrt(np.mean((noisy - clean) ** 2))


def test_savgol_matches_scipy() -> None:
    _, noisy = _signal()
    res = complete(noisy, method="savgol", window=31, polyorder=3)
    np.testing.assert_allclose(res.matrix, savgol_filter(noisy, 31, 3, axis=1, mode="interp"))
    auto = complete(noisy, method="savgol")
    assert 5 <= auto.info["median_window"] <= 301


def test_whittaker_matches_its_definition() -> None:
    _, noisy = _signal(n=120, rows=2)
    d3 = np.diff(np.eye(120), 3, axis=0)
    direct = np.linalg.solve(np.eye(120) + 50.0 * d3.T @ d3, noisy.T).T
    out, _lam, edf = whittaker(noisy, order=3, lam=50.0)
    np.testing.assert_allclose(out, direct, atol=1e-8)
    hat = np.linalg.inv(np.eye(120) + 50.0 * d3.T @ d3)
    assert edf[0] == pytest.approx(np.trace(hat), rel=1e-6)


@pytest.mark.parametrize("n", [400, 3000])  # exact trace, and the cosine approximation
def test_gcv_picks_a_near_optimal_lambda(n: int) -> None:
    clean, noisy = _signal(n=n, rows=3, sigma=0.5, seed=3)
    out, lam, _ = whittaker(noisy, order=3)
    mse_gcv = np.mean((out - clean) ** 2, axis=1)
    best = np.full(3, np.inf)
    for g in np.arange(-2, 12, 0.25):
        fit, _, _ = whittaker(noisy, order=3, lam=10.0**g)
        best = np.minimum(best, np.mean((fit - clean) ** 2, axis=1))
    assert (mse_gcv <= 1.3 * best).all(), (mse_gcv, best, lam)
    assert (mse_gcv < 0.25 * 0.5**2).all()


def test_gcvspl_runs_and_gaps() -> None:
    clean, noisy = _signal()
    mask = np.ones(noisy.shape, dtype=bool)
    mask[0, 100:150] = False
    res = complete(np.where(mask, noisy, np.nan), mask, method="gcvspl")
    assert np.isnan(res.matrix[~mask]).all()
    assert np.mean((res.matrix[mask] - clean[mask]) ** 2) < 0.3 * np.mean(
        (noisy[mask] - clean[mask]) ** 2
    )


def test_noise_level_recovers_sigma_and_ignores_spikes() -> None:
    _, noisy = _signal(n=2000, sigma=0.4)
    est = noise_level(noisy)
    assert np.allclose(est, 0.4, rtol=0.1), est
    spiky = noisy.copy()
    spiky[:, ::97] += 30.0
    assert np.allclose(noise_level(spiky), 0.4, rtol=0.15)


def test_gavish_donoho_rank_on_a_known_low_rank_matrix() -> None:
    rng = np.random.default_rng(0)
    low = rng.standard_normal((60, 4)) @ rng.standard_normal((4, 500)) * 5
    noisy = low + rng.standard_normal(low.shape)
    s = np.linalg.svd(noisy, compute_uv=False)
    assert gavish_donoho_rank(s, noisy.shape, 1.0) == 4
    res = complete(noisy, method="tsvd-denoise", sigma=1.0)
    assert res.info["chosen_rank"] == 4


def _noisy_walk(sigma_mm: float, seed: int = 0):
    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    truth = walk.to_matrix()
    noisy = truth + np.random.default_rng(seed).normal(0, sigma_mm, truth.shape)
    return truth, noisy


def test_lowrank_smooth_helps_and_is_guarded() -> None:
    truth, noisy = _noisy_walk(2.0)
    res = complete(noisy, method="lowrank-smooth")
    rmse = np.sqrt(np.mean((res.matrix - truth) ** 2))
    assert rmse < 0.7 * np.sqrt(np.mean((noisy - truth) ** 2))
    assert res.info["sigma_median"] == pytest.approx(2.0, rel=0.15)
    # The guard: no point moves (RMS over its coordinates) by more than 2x its noise level.
    change = (res.matrix - noisy).reshape(-1, 3, noisy.shape[1])
    per_point = np.sqrt(np.mean(change**2, axis=(1, 2)))
    assert per_point.max() <= 2.0 * 2.0 * 1.15
    tight = complete(noisy, method="lowrank-smooth", sigma=2.0, guard=0.2)
    change = (tight.matrix - noisy).reshape(-1, 3, noisy.shape[1])
    assert np.sqrt(np.mean(change**2, axis=(1, 2))).max() <= 0.4 + 1e-9
    assert tight.info["guarded_groups"]


def test_lowrank_smooth_keeps_gaps_and_never_returns_zeros() -> None:
    truth, noisy = _noisy_walk(1.0, seed=2)
    mask = np.ones(noisy.shape, dtype=bool)
    mask[9:12, 50:90] = False
    mask[30:33, 200:210] = False
    res = complete(np.where(mask, noisy, np.nan), mask, method="lowrank-smooth")
    assert np.isnan(res.matrix[~mask]).all() and np.isfinite(res.matrix[mask]).all()
    assert np.abs(res.matrix[mask]).max() > 0 and res.rank >= 1
    assert np.mean((res.matrix[mask] - truth[mask]) ** 2) < np.mean(
        (noisy[mask] - truth[mask]) ** 2
    )
    # A clean, constant-free matrix is left as it is: there is no noise to remove. The walk's
    # bones keep their lengths to the last digit, so the noise its distances allow is that of
    # floating point, and so is the change (it was the walk's own detail, at the 0.13 mm that
    # its fast movements gave the differences over time).
    flat = complete(truth, method="lowrank-smooth")
    level = flat.info["sigma_median"]
    assert level < 1e-9
    change = flat.matrix - truth
    assert np.sqrt(np.mean(change**2)) < 1e-9
    per_point = np.sqrt(np.mean((change.reshape(-1, 3, truth.shape[1])) ** 2, (1, 2)))
    assert (per_point <= 2.0 * np.asarray(flat.info["point_sigma"]) + 1e-12).all()


def test_order_chosen_per_row_by_unbiased_risk() -> None:
    # Unit noise: each row's fit must be the single-order fit with the smallest C_p, and its
    # true error close to the best single order's chosen in hindsight.
    rng = np.random.default_rng(5)
    t = np.arange(800) / RATE
    smooth_rows = [40 * np.sin(2 * np.pi * f * t) for f in (0.2, 1.0, 4.0)]
    kinked = [30 * np.abs(((t * f) % 1.0) - 0.5) for f in (0.7, 2.0)]  # a triangle wave
    clean = np.stack(smooth_rows + kinked)
    noisy = clean + rng.normal(0, 1.0, clean.shape)
    fit, lam, _edf, order = _whittaker_cp(noisy, (2, 3, 4))
    cps = {}
    for o in (2, 3, 4):
        one, lam_o, edf_o = whittaker(noisy, order=o, sigma=1.0)
        cps[o] = (np.sum((noisy - one) ** 2, axis=1) + 2 * edf_o, one, lam_o)
    for r in range(noisy.shape[0]):
        o = min(cps, key=lambda k: cps[k][0][r])
        assert order[r] == o
        np.testing.assert_allclose(fit[r], cps[o][1][r])
        assert lam[r] == pytest.approx(cps[o][2][r])
    err = np.sum((fit - clean) ** 2)
    hindsight = min(np.sum((cps[o][1] - clean) ** 2) for o in cps)
    assert err <= 1.1 * hindsight
    # Sines favour a high order, the triangle wave's kinks a low one: orders differ by row.
    assert order[0] > order[-1]
    # A fixed order is that order's fit.
    fixed = complete(noisy, method="lowrank-smooth", order=3, sigma=1.0, guard=100.0)
    assert fixed.info["orders_chosen"].keys() == {3}


def test_bad_options_refused() -> None:
    _, noisy = _signal()
    with pytest.raises(InputError, match="cutoff"):
        complete(noisy, method="butterworth", frame_rate=RATE, cutoff=80.0)
    with pytest.raises(InputError, match="window"):
        complete(noisy, method="savgol", window=10)
    with pytest.raises(InputError, match="guard"):
        complete(noisy, method="lowrank-smooth", guard=0.0)
    with pytest.raises(InputError, match="does not take"):
        complete(noisy, method="gcvspl", cutoff=3.0)
