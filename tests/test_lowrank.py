"""Tests of the fixed-rank iterative fill ``lowrank``."""

from __future__ import annotations

import numpy as np
import pytest

import rankfill
from rankfill.solvers import complete
from rankfill.solvers._auto_core import pchip_start
from test_auto import contiguous_gaps, rmse, synthetic_motion


def test_lowrank_at_true_rank_beats_pchip() -> None:
    truth = synthetic_motion(rank=4)
    obs = contiguous_gaps(12, truth.shape[1])
    res = complete(np.where(obs, truth, np.nan), obs, method="lowrank", rank=5)
    pchip = pchip_start(np.where(obs, truth, 0.0), obs)
    assert rmse(res.matrix, truth, ~obs) < 0.2 * rmse(pchip, truth, ~obs)
    np.testing.assert_array_equal(res.matrix[obs], truth[obs])
    assert res.params["rank"] == 5 and res.rank == 5
    assert res.params["center"] is True
    assert res.converged and res.n_iter == len(res.history)
    assert 0 <= res.residual < 1e-3


def test_lowrank_history_decreases_overall() -> None:
    truth = synthetic_motion(rank=3, seed=9)
    obs = contiguous_gaps(12, truth.shape[1], seed=4)
    res = complete(np.where(obs, truth, np.nan), obs, method="lowrank", rank=4, tol=1e-8)
    assert res.history[-1] < 1e-3 * res.history[0]


def test_pchip_start_holds_ends_and_interpolates() -> None:
    m = np.array([[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]])
    obs = np.array([[False, True, True, False, True, False]])
    out = pchip_start(np.where(obs, m, 0.0), obs)
    assert out[0, 0] == 1.0 and out[0, 5] == 4.0
    assert 2.0 < out[0, 3] < 4.0


def test_lowrank_non_triplet_rows_and_rank_clipping() -> None:
    rng = np.random.default_rng(0)
    m = rng.normal(size=(5, 2)) @ rng.normal(size=(2, 80))
    obs = np.ones(m.shape, dtype=bool)
    obs[1, 20:40] = False
    res = complete(np.where(obs, m, np.nan), obs, method="lowrank", rank=50)
    assert res.rank == 5 and res.params["center"] is False
    # What it did is said: the rank asked, and that a full-rank model infers nothing (the
    # gap keeps its PCHIP start, scipy's interpolation of the row's observed samples).
    assert res.info["rank_requested"] == 50 and "capped to 5" in res.message
    from scipy.interpolate import PchipInterpolator

    t = np.flatnonzero(obs[1])
    start = PchipInterpolator(t, m[1, t])(np.arange(20, 40))
    np.testing.assert_allclose(res.matrix[1, 20:40], start, atol=1e-9)
    res2 = complete(np.where(obs, m, np.nan), obs, method="lowrank", rank=2, tol=1e-10)
    assert rmse(res2.matrix, m, ~obs) < 1e-3


def test_lowrank_rejects_bad_rank() -> None:
    with pytest.raises(rankfill.InputError):
        complete(np.ones((3, 4)), method="lowrank", rank=0)
