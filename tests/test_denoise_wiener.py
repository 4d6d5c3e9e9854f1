"""The default denoiser's second stage (solvers/_wiener.py, sure_mix's ``refine``): empirical
Wiener filters with a pilot, against their definition, the oracle and the first stage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.fft import dct, idct

from rankfill.solvers import complete, filters
from rankfill.solvers._localpca import rigid_clusters, rigid_partners
from rankfill.solvers._sure import sure_mix
from rankfill.solvers._wiener import local_wiener, pca_wiener, windowed_wiener
from test_denoise_local import _clusters, _noisy_serve


def test_one_window_is_the_dct_wiener_filter_with_the_pilots_gains() -> None:
    rng = np.random.default_rng(0)
    y = rng.normal(size=(4, 64))
    pilot = 3.0 * rng.normal(size=(4, 64))
    out = windowed_wiener(y, pilot, window=64, shifts=1)
    p2 = dct(pilot, norm="ortho", axis=1) ** 2
    ref = idct(dct(y, norm="ortho", axis=1) * p2 / (p2 + 1.0), norm="ortho", axis=1)
    np.testing.assert_allclose(out, ref, atol=1e-12)


@pytest.mark.parametrize("window, shifts", [(16, 4), (32, 8), (7, 3)])
def test_gains_of_one_and_zero_give_the_data_and_nothing(window: int, shifts: int) -> None:
    # A pilot far above the noise passes every coefficient (gain -> 1): the windows, their
    # shifts, the reflected ends and the rotations add up to the data exactly; a zero pilot
    # says there is no signal.
    truth, _ = _clusters(n_frames=203, n_clusters=3, per=3)
    rng = np.random.default_rng(1)
    y = rng.normal(size=truth.shape)
    loud = 1e9 * (truth - truth.mean(axis=1, keepdims=True) + rng.normal(size=truth.shape))
    groups = rigid_partners(truth, 3)
    kw = {"window": window, "shifts": shifts}
    for out in (
        windowed_wiener(y, loud, **kw),
        pca_wiener(y, loud, **kw),
        local_wiener(y, loud, groups, **kw),
    ):
        np.testing.assert_allclose(out, y, atol=1e-5)
    assert np.abs(windowed_wiener(y, np.zeros_like(y), **kw)).max() == 0.0


def test_with_the_truth_as_pilot_the_pilots_directions_help() -> None:
    # The oracle pilot: in the directions of each point's rigid group the signal sits in few
    # rows, so the Wiener filter there removes more noise than row by row.
    truth, _ = _clusters(n_frames=600)
    z = (truth - truth.mean(axis=1, keepdims=True)) / 20.0
    y = z + np.random.default_rng(2).normal(size=z.shape)
    groups = rigid_partners(truth)

    def err(est: np.ndarray) -> float:
        return float(np.sqrt(np.mean((est - z) ** 2)))

    rows, local, whole = (
        err(windowed_wiener(y, z)),
        err(local_wiener(y, z, groups)),
        err(pca_wiener(y, z)),
    )
    assert local < rows < 1.0 and whole < rows


@pytest.mark.parametrize("per", [3, 5])
def test_local_wiener_is_the_filter_in_each_groups_pilot_directions(per: int) -> None:
    # The definition, point by point in its group's own order; per=5 with 4 partners: the
    # points of a cluster share their group (one filter per set of points).
    truth, _ = _clusters(n_frames=250, n_clusters=3, per=per)
    rng = np.random.default_rng(6)
    pilot = (truth - truth.mean(axis=1, keepdims=True)) / 30.0 + 0.3 * rng.normal(size=truth.shape)
    y = pilot + rng.normal(size=truth.shape)
    groups = rigid_partners(truth, 4)
    out = local_wiener(y, pilot, groups)
    for p, g in enumerate(groups):
        rows = (3 * g[:, None] + np.arange(3)).ravel()
        _, vec = np.linalg.eigh(pilot[rows] @ pilot[rows].T)
        ref = vec[:3] @ windowed_wiener(vec.T @ y[rows], vec.T @ pilot[rows])
        np.testing.assert_allclose(out[3 * p : 3 * p + 3], ref, atol=1e-9)


def test_refine_counts_the_pilots_divergence_and_is_never_riskier() -> None:
    rng = np.random.default_rng(3)
    truth = np.outer(rng.standard_normal(12), np.sin(np.arange(400) / 25.0)) * 4.0
    y = truth + rng.standard_normal(truth.shape)

    def estimators(v: np.ndarray) -> list[np.ndarray]:
        return [0.5 * v, _box(v, 7)]

    _, w, div = sure_mix(y, estimators)
    # A refiner that returns the pilot has the first mix's divergence (the same probe);
    # one that ignores it has its own (a quarter of the data: 0.25 N).
    # (One mix for all frequencies: the weights reported are then the mix's.)
    mix, w2, div2 = sure_mix(y, estimators, refine=lambda v, p: [p, 0.25 * v], band_start=None)
    assert div2[:2] == pytest.approx(div)
    assert div2[2] == pytest.approx(float(w @ div), rel=1e-6)
    assert div2[3] == pytest.approx(0.25 * y.size, rel=1e-6)

    def risk(weights: np.ndarray, fits: list[np.ndarray], d: np.ndarray) -> float:
        f = sum(a * b for a, b in zip(weights, fits, strict=True))
        return float(np.sum((y - f) ** 2) + 2 * weights @ d)

    first = risk(w, estimators(y), div)
    fits2 = [*estimators(y), sum(a * b for a, b in zip(w, estimators(y), strict=True))]
    fits2.append(0.25 * y)
    assert risk(w2, fits2, div2) <= first + 1e-9
    assert np.allclose(mix, sum(a * b for a, b in zip(w2, fits2, strict=True)))


@pytest.mark.parametrize("sigma_mm", [1.0, 3.0])
def test_the_wiener_stage_lowers_the_default_denoisers_error_on_real_markers(
    sigma_mm: float,
) -> None:
    # The bundled tennis serve (39 skin markers, 50 Hz), as in test_denoise_local.
    matrix, ref, mask = _noisy_serve(sigma_mm)
    errs, weights = {}, {}
    for wiener in (True, False):
        res = complete(matrix, mask, method="lowrank-smooth", wiener=wiener)
        errs[wiener] = float(np.sqrt(np.mean((res.matrix - ref) ** 2)))
        weights[wiener] = res.info["mix_weights"]
    assert len(weights[True]) == len(weights[False]) + 2
    assert sum(weights[True][-2:]) > 0.1  # the mix uses the second stage
    assert errs[True] < errs[False], errs


def _two_segments(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows 0-59 a slow movement, rows 60-119 a fast one (unit noise added)."""
    rng = np.random.default_rng(seed)
    t = np.arange(600)
    slow = np.outer(rng.standard_normal(60), np.sin(t / 60.0)) * 6.0
    fast = np.outer(rng.standard_normal(60), np.sin(t / 3.0)) * 6.0
    truth = np.concatenate([slow, fast])
    return truth, truth + rng.standard_normal(truth.shape)


def _box(v: np.ndarray, width: int) -> np.ndarray:
    kernel = np.ones(width) / width
    return np.stack([np.convolve(r, kernel, mode="same") for r in v])


def _wide_and_narrow(v: np.ndarray) -> list[np.ndarray]:
    """Two estimators: a wide moving average (slow movement) and a narrow one (fast)."""
    return [_box(v, 31), _box(v, 3)]


def _towards_pilot(v: np.ndarray, pilot: np.ndarray) -> list[np.ndarray]:
    return [0.5 * (v + pilot)]


def test_weights_per_group_of_rows_follow_what_each_segment_needs() -> None:
    # A wide smoother suits the slow rows, a narrow one the fast rows: one set of weights for
    # all rows is a compromise; each group moving towards its own weights (the whole
    # matrix's a candidate) beats it.
    estimators, refine = _wide_and_narrow, _towards_pilot
    groups = [np.arange(60), np.arange(60, 120)]
    for seed in range(3):
        truth, y = _two_segments(seed)
        one, w, _ = sure_mix(y, estimators, refine=refine, band_start=None)
        per, w_per, _ = sure_mix(y, estimators, refine=refine, row_groups=groups, band_start=None)
        assert np.array_equal(w_per, w)  # the whole matrix's weights are reported
        err_one = float(np.mean((one - truth) ** 2))
        err_per = float(np.mean((per - truth) ** 2))
        assert err_per < 0.8 * err_one, (err_per, err_one)
        for rows in groups:  # each group gains
            own = float(np.mean((per[rows] - truth[rows]) ** 2))
            assert own < float(np.mean((one[rows] - truth[rows]) ** 2))
    # A single group of all rows gives the whole matrix's mix again.
    whole = sure_mix(y, estimators, refine=refine, row_groups=[np.arange(120)], band_start=None)
    assert np.allclose(whole[0], one)


def test_weights_per_band_of_frequencies_follow_what_each_time_scale_needs() -> None:
    # Every row moves slowly and, more weakly, fast (a vibration): a wide smoother suits the
    # slow movement and the noise above the vibration, a narrow one the vibration's band.
    # One set of weights for all frequencies is a compromise; a mix per band (the whole
    # matrix's weights a candidate of each) takes each where it is right.
    estimators, refine = _wide_and_narrow, _towards_pilot
    t = np.arange(600)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        truth = np.outer(rng.standard_normal(60), np.sin(t / 60.0)) * 6.0
        truth += np.outer(rng.standard_normal(60), np.sin(t / 3.0)) * 2.0
        y = truth + rng.standard_normal(truth.shape)
        one, w, _ = sure_mix(y, estimators, refine=refine, band_start=None)
        per, w_band, _ = sure_mix(y, estimators, refine=refine)
        assert np.array_equal(w_band, w)  # the whole matrix's weights are reported
        err_one = float(np.mean((one - truth) ** 2))
        err_band = float(np.mean((per - truth) ** 2))
        assert err_band < 0.8 * err_one, (err_band, err_one)
    # Bands wider than the take: one band, the whole matrix's mix.
    assert np.allclose(sure_mix(y, estimators, refine=refine, band_start=600)[0], one)


def test_rigid_clusters_partition_the_points_within_rigid_bodies() -> None:
    truth, label = _clusters(n_frames=300, n_clusters=5, per=4)
    groups = rigid_partners(truth, 5)
    clusters = rigid_clusters(groups)
    points = np.concatenate(clusters)
    assert np.array_equal(np.sort(points), np.arange(label.size))  # each point exactly once
    assert min(len(c) for c in clusters) >= 3
    # With 4-marker rigid bodies and 5 partners, a cluster holds a body and spills over at
    # most into one other; no body is split over more than two clusters.
    for body in range(5):
        assert (
            len(
                {
                    i
                    for i, c in enumerate(clusters)
                    if np.isin(c, np.flatnonzero(label == body)).any()
                }
            )
            <= 2
        )
    # A point alone would be a cluster of one: it joins its most rigid partner's cluster.
    g = np.array([[0, 1, 2], [1, 0, 2], [2, 1, 0], [3, 2, 1]])
    assert [c.tolist() for c in rigid_clusters(g)] == [[0, 1, 2, 3]]
    assert [c.tolist() for c in rigid_clusters(g, min_size=1)] == [[0, 1, 2], [3]]


def test_weights_per_cluster_lower_the_default_denoisers_error_on_mixed_segments(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Rigid clusters, every second one moving 4-8 times faster: per cluster of rigid partners
    # the second mix follows what each needs; with no clusters it is the previous default.
    truth, _ = _clusters(n_frames=600, n_clusters=6, per=4, seed=1, fast=(6.0, 12.0))
    mask = np.ones(truth.shape, dtype=bool)
    for sigma in (1.0, 3.0):
        noisy = truth + np.random.default_rng(11).normal(0, sigma, truth.shape)
        errs = {}
        for per_cluster in (True, False):
            if not per_cluster:
                monkeypatch.setattr(filters, "rigid_clusters", lambda groups: [])
            res = complete(noisy, mask, method="lowrank-smooth")
            errs[per_cluster] = float(np.sqrt(np.mean((res.matrix - truth) ** 2)))
            assert (res.info["mix_clusters"] > 1) == per_cluster
        monkeypatch.undo()
        # 0.998 and 0.995 x since the mixes' weights may not sum above MAX_WEIGHT_SUM, which
        # lowered both errors (0.997 and 0.991 x before).
        assert errs[True] < 0.999 * errs[False], errs


def test_pca_wiener_with_fewer_frames_than_rows_is_the_full_basis_filter() -> None:
    # 60 rows, 12 frames: the pilot spans 12 directions; the other 48 carry zero gain, so the
    # filter in the pilot's span alone must equal the filter in a full orthonormal basis.
    rng = np.random.default_rng(3)
    pilot = rng.normal(size=(60, 12))
    y = pilot + rng.normal(size=pilot.shape)
    _, vec = np.linalg.eigh(pilot @ pilot.T)
    full = vec[:, ::-1]
    reference = full @ windowed_wiener(full.T @ y, full.T @ pilot, window=4, shifts=2)
    got = pca_wiener(y, pilot, window=4, shifts=2)
    np.testing.assert_allclose(got, reference, atol=1e-8)
