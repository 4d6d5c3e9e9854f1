"""How ``auto`` validates: where it hides runs, and the shared work of its local PCA widths,
each against an independent reference (a definition, a plain loop, or the single-width
solver)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rankfill
from rankfill.solvers._auto_core import make_holdout
from rankfill.solvers.auto import LinearRows
from rankfill.solvers.pca import pca, pca_fills
from test_fill_behaviour import _motion, _point_gaps, _rmse


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.05, 0.95))
def test_linear_rows_is_np_interp_row_by_row(seed: int, keep: float) -> None:
    rng = np.random.default_rng(seed)
    mask = rng.random((6, 25)) < keep
    mask[rng.integers(6)] = False  # a row never observed gets 0
    values = rng.normal(size=mask.shape)
    want = np.where(mask, values, 0.0)
    for i in range(mask.shape[0]):
        if mask[i].any():
            t = np.flatnonzero(mask[i])
            want[i, ~mask[i]] = np.interp(np.flatnonzero(~mask[i]), t, values[i, t])
    np.testing.assert_allclose(LinearRows(mask)(values), want, atol=1e-12)
    # The same in Fortran order (a transposed matrix): the layout must not matter.
    fmask, fvalues = np.asfortranarray(mask), np.asfortranarray(values)
    np.testing.assert_allclose(LinearRows(fmask)(fvalues), want, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.05, 0.95))
def test_bridge_in_place_is_the_interpolated_residual_to_the_bit(seed: int, keep: float) -> None:
    rng = np.random.default_rng(seed)
    mask = rng.random((6, 25)) < keep
    mask[rng.integers(6)] = False
    matrix = np.where(mask, rng.normal(size=mask.shape), np.nan)
    low = np.asfortranarray(rng.normal(size=mask.shape))  # any layout
    rows = LinearRows(mask)
    want = np.where(mask, matrix, low + rows(np.where(mask, matrix, 0.0) - low))
    x = np.where(mask, matrix, rng.normal(size=mask.shape))  # whatever the gaps held before
    flat = matrix.ravel()
    rows.bridge(x, low, flat.take(rows.left), flat.take(rows.right))
    np.testing.assert_array_equal(x, want)


def test_complete_ignores_the_memory_layout() -> None:
    """``positions.reshape(F, -1).T`` is the natural way to build the matrix and is Fortran
    ordered; ``auto`` once filled its gaps from zeros instead of interpolation on such input."""
    motion = _motion(seed=3)
    x = np.asarray(motion.positions).reshape(motion.n_frames, -1).T
    gapped = x.copy()
    for r0, a, b in ((0, 40, 90), (12, 150, 200), (21, 60, 75)):
        gapped[r0 : r0 + 3, a:b] = np.nan
    transposed = np.ascontiguousarray(gapped.T).T
    assert not transposed.flags.c_contiguous
    for method in ("auto", "pca", "pchip"):
        a = rankfill.complete(transposed, method=method).matrix
        b = rankfill.complete(np.ascontiguousarray(transposed), method=method).matrix
        np.testing.assert_array_equal(a, b)


def test_holdout_hides_runs_only_in_points_with_gaps() -> None:
    """Hiding runs in markers without gaps would leave every marker with a gap, which the take
    does not have; the hidden runs stay in the gapped points."""
    rng = np.random.default_rng(0)
    mask = np.ones((3 * 12, 500), dtype=bool)
    gapped_points = [1, 4, 9]
    for p in gapped_points:
        a = int(rng.integers(50, 400))
        mask[3 * p : 3 * p + 3, a : a + 40] = False
    for seed in range(5):
        hide = make_holdout(mask, 3, np.random.default_rng(seed))
        assert hide.any()
        assert not (hide & ~mask).any()
        hidden_points = np.flatnonzero(hide.reshape(12, 3, -1).any(axis=(1, 2)))
        assert set(hidden_points.tolist()) <= set(gapped_points)


def test_pca_widths_together_equal_pca_alone() -> None:
    motion = _point_gaps(_motion(seed=3))
    m = motion.to_matrix()
    k = np.isfinite(m)
    m0 = np.where(k, m, 0.0)
    sigmas = [150.0, 300.0, 600.0]
    together, _ = pca_fills(m0, k, sigmas, bridge=True, max_train_frames=200, max_markers=6)
    assert together is not None
    for sigma, got in zip(sigmas, together, strict=True):
        alone = pca(m0, k, weight_scale=sigma, bridge=True, max_train_frames=200, max_markers=6)
        np.testing.assert_allclose(got, alone.matrix, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_auto_is_never_far_worse_than_its_best_model(seed: int) -> None:
    """On a small marker set with overlapping gaps, validation must not prefer interpolation
    over time (tens of mm) when the markers' coordination gets well under 2 mm."""
    motion = _motion(seed=seed)
    truth = motion.to_matrix()
    given_ = _point_gaps(motion).to_matrix()
    gap = np.isnan(given_)
    auto = rankfill.complete(given_, method="auto")
    best = min(
        _rmse(
            rankfill.complete(given_, method="auto", pca_widths=[w], max_models=1).matrix,
            truth,
            gap,
        )
        for w in (0.35, 0.5, 0.7, 1.0)
    )
    assert _rmse(auto.matrix, truth, gap) < 2.0 * best + 0.5


def test_separate_bodies_are_found_and_one_body_is_not_split() -> None:
    """The PCA widths are in units of a body's own size: two bodies 3 m apart must not set it
    to the distance between them, and one body (even with nearly coincident points) stays one."""
    from rankfill.data import load_cmu_07_01
    from rankfill.solvers.auto import _bodies, _median_distance

    walk = load_cmu_07_01().to_units("mm")
    centre = walk.positions.mean(axis=0)
    d = np.linalg.norm(centre[:, None] - centre[None], axis=2)
    assert _bodies(d) is None
    two = np.concatenate([walk.positions, walk.positions + np.array([3000.0, 0.0, 0.0])], axis=1)
    c2 = two.mean(axis=0)
    labels = _bodies(np.linalg.norm(c2[:, None] - c2[None], axis=2))
    assert labels is not None and np.bincount(labels).tolist() == [31, 31]
    one = walk.to_matrix()
    both = walk.replace(positions=two, point_names=[f"p{i}" for i in range(62)]).to_matrix()
    assert _median_distance(both) == pytest.approx(_median_distance(one), rel=1e-9)
