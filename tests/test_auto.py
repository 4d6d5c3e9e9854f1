"""Tests of rankfill's default gap filler ``auto`` (validated low rank + temporal smoothness)."""

from __future__ import annotations

import numpy as np
import pytest

import rankfill
from rankfill.solvers import complete
from rankfill.solvers._auto_core import make_holdout, pchip_start


def synthetic_motion(
    n_points: int = 12, n_frames: int = 240, rank: int = 4, seed: int = 1
) -> np.ndarray:
    """Points moving as fixed combinations of a few smooth signals, plus a shared translation.

    With the per-frame centroid removed the matrix has rank ``rank + 1`` (the signals and the
    mean pose).
    """
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, n_frames)
    signals = np.stack([np.sin((k + 1) * t + rng.uniform(0, 6)) for k in range(rank)])
    mix = rng.normal(size=(3 * n_points, rank)) * 100.0
    offset = rng.normal(size=(3 * n_points, 1)) * 300.0
    walk = np.vstack([np.linspace(0, 2000, n_frames), 50 * np.sin(t), np.zeros(n_frames)])
    return mix @ signals + offset + np.tile(walk, (n_points, 1))


def contiguous_gaps(n_points: int, n_frames: int, seed: int = 2) -> np.ndarray:
    """Mask (True = observed) with 4 points each missing one 40-70 frame run."""
    rng = np.random.default_rng(seed)
    obs = np.ones((n_points, n_frames), dtype=bool)
    for p in rng.choice(n_points, size=4, replace=False):
        length = int(rng.integers(40, 70))
        a = int(rng.integers(10, n_frames - length - 10))
        obs[p, a : a + length] = False
    return np.repeat(obs, 3, axis=0)


def rmse(x: np.ndarray, truth: np.ndarray, miss: np.ndarray) -> float:
    return float(np.sqrt(np.mean((x[miss] - truth[miss]) ** 2)))


@pytest.fixture(scope="module")
def problem() -> tuple[np.ndarray, np.ndarray]:
    truth = synthetic_motion()
    return truth, contiguous_gaps(12, truth.shape[1])


@pytest.fixture(scope="module")
def auto_result(problem: tuple[np.ndarray, np.ndarray]) -> rankfill.CompletionResult:
    truth, obs = problem
    return complete(np.where(obs, truth, np.nan), obs, method="auto")


def test_auto_beats_pchip_on_contiguous_gaps(
    problem: tuple[np.ndarray, np.ndarray], auto_result: rankfill.CompletionResult
) -> None:
    truth, obs = problem
    pchip = pchip_start(np.where(obs, truth, 0.0), obs)
    e_auto = rmse(auto_result.matrix, truth, ~obs)
    e_pchip = rmse(pchip, truth, ~obs)
    assert e_auto < 0.2 * e_pchip, (e_auto, e_pchip)


def test_auto_returns_observed_entries_unchanged(
    problem: tuple[np.ndarray, np.ndarray], auto_result: rankfill.CompletionResult
) -> None:
    truth, obs = problem
    np.testing.assert_array_equal(auto_result.matrix[obs], truth[obs])
    assert np.isfinite(auto_result.matrix).all()


def test_auto_reports_what_it_chose(auto_result: rankfill.CompletionResult) -> None:
    p, found = auto_result.params, auto_result.info  # settings used, and what it found
    assert found["gaps"] == "per point" and p["n_folds"] == 2
    assert 1 <= len(found["chosen"]) <= p["max_models"]
    scores = found["validation_rmse"]
    assert set(found["chosen"]) <= set(scores)
    assert "pchip" in scores and any(name.startswith("pca-") for name in scores)
    # What was chosen scored no worse on the hidden samples than plain interpolation.
    assert found["validation_rmse_chosen"] <= scores["pchip"]
    assert found["n_holdout"] > 0
    assert auto_result.summary()["info"]["chosen"] == found["chosen"]


def test_auto_is_deterministic_for_a_seed(problem: tuple[np.ndarray, np.ndarray]) -> None:
    truth, obs = problem
    m = np.where(obs, truth, np.nan)
    a = complete(m, obs, method="auto", seed=5)
    b = complete(m, obs, method="auto", seed=5)
    np.testing.assert_array_equal(a.matrix, b.matrix)
    assert a.params == b.params


def test_holdout_imitates_the_gaps(problem: tuple[np.ndarray, np.ndarray]) -> None:
    _, obs = problem
    hide = make_holdout(obs, 3, np.random.default_rng(0), max_fraction=0.1)
    assert hide.any() and not (hide & ~obs).any()
    pts = hide.reshape(-1, 3, hide.shape[1])
    assert (pts == pts[:, :1]).all(), "whole points are hidden, like the real gaps"
    assert hide.sum() <= 0.1 * obs.sum() + 1
    run_lengths = [int(r.sum()) for r in pts[:, 0] if r.any()]
    assert max(run_lengths) >= 20, "hidden runs are contiguous, not scattered entries"


def test_auto_with_entry_level_random_gaps() -> None:
    truth = synthetic_motion(n_points=8, n_frames=150, rank=3, seed=3)
    obs = np.random.default_rng(0).random(truth.shape) > 0.3
    res = complete(np.where(obs, truth, np.nan), obs, method="auto")
    pchip = pchip_start(np.where(obs, truth, 0.0), obs)
    assert rmse(res.matrix, truth, ~obs) < rmse(pchip, truth, ~obs)
    assert res.params["n_folds"] == 1 and res.info["gaps"] == "per entry"
    assert res.rank >= 1 and res.n_iter >= 1


def test_auto_one_row_mostly_missing() -> None:
    truth = synthetic_motion(n_points=6, n_frames=120, rank=3, seed=4)
    obs = np.ones_like(truth, dtype=bool)
    obs[6:9, 5:115] = False  # point 2 seen in 10 frames only
    res = complete(np.where(obs, truth, np.nan), obs, method="auto")
    assert np.isfinite(res.matrix).all()
    np.testing.assert_array_equal(res.matrix[obs], truth[obs])


def test_auto_row_never_observed_gets_a_finite_guess() -> None:
    truth = synthetic_motion(n_points=5, n_frames=60, rank=2, seed=5)
    obs = np.ones_like(truth, dtype=bool)
    obs[3:6] = False
    res = complete(np.where(obs, truth, np.nan), obs, method="auto")
    assert np.isfinite(res.matrix).all()


@pytest.mark.parametrize("shape", [(3, 4), (2, 5), (7, 40), (1, 30)])
def test_auto_tiny_and_non_triplet_matrices(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(7)
    m = np.cumsum(rng.normal(size=shape), axis=1)
    obs = np.ones(shape, dtype=bool)
    obs[0, shape[1] // 2] = False
    res = complete(np.where(obs, m, np.nan), obs, method="auto")
    assert res.matrix.shape == shape
    assert np.isfinite(res.matrix).all()
    np.testing.assert_array_equal(res.matrix[obs], m[obs])
    assert res.info["gaps"] == "per entry"


def test_auto_nothing_missing_is_identity() -> None:
    m = synthetic_motion(n_points=4, n_frames=30)
    res = complete(m, method="auto")
    np.testing.assert_array_equal(res.matrix, m)
    assert res.n_iter == 0


def test_auto_rejects_bad_parameters(problem: tuple[np.ndarray, np.ndarray]) -> None:
    truth, obs = problem
    with pytest.raises(rankfill.InputError):
        complete(truth, obs, method="auto", holdout_fraction=1.5)
    with pytest.raises(rankfill.InputError):
        complete(truth, obs, method="auto", max_models=0)
    with pytest.raises(rankfill.InputError):
        complete(truth, obs, method="auto", ranks=[0])


def test_auto_on_real_walk_beats_pchip(shared_data) -> None:
    """CMU 07_01 (bundled), 3 joints each hidden for 0.5 s: auto well under PCHIP's error."""
    motion = rankfill.data.load_cmu_07_01(units="mm")
    truth = motion.to_matrix()
    obs = np.ones(truth.shape, dtype=bool)
    for p, a in [(8, 40), (15, 150), (24, 220)]:
        obs[3 * p : 3 * p + 3, a : a + 60] = False
    res = complete(np.where(obs, truth, np.nan), obs, method="auto")
    pchip = pchip_start(np.where(obs, truth, 0.0), obs)
    assert rmse(res.matrix, truth, ~obs) < 0.3 * rmse(pchip, truth, ~obs)


def test_gaps_at_the_take_edges_are_judged_apart() -> None:
    """A marker not yet seen at the start (and lost at the end): holding its first value, as
    interpolation must, is far off; auto chooses a model for those gaps on hidden edge runs."""
    truth = synthetic_motion(n_points=12, n_frames=240, rank=4, seed=8)
    obs = contiguous_gaps(12, 240, seed=9)
    obs[6:9, :50] = False
    obs[15:18, 200:] = False
    res = complete(np.where(obs, truth, np.nan), obs, method="auto")
    assert "chosen_edge" in res.info and res.info["validation_rmse_edge"]
    edge = np.zeros_like(obs)
    edge[6:9, :50] = True
    edge[15:18, 200:] = True
    pchip = pchip_start(np.where(obs, truth, 0.0), obs)
    assert rmse(res.matrix, truth, edge) < 0.3 * rmse(pchip, truth, edge)


def test_selection_hedges_against_noisy_validation() -> None:
    """Interpolation must clearly beat the marker-based models to be chosen; models close to the
    best are averaged, the others are not (scores checked against their definition)."""
    from rankfill.solvers.auto import AVERAGE_BAND, INTERPOLATION_MARGIN, _select

    rng = np.random.default_rng(0)
    truth = rng.normal(size=400)
    which = np.ones(400, dtype=bool)

    def with_rmse(value: float) -> np.ndarray:
        noise = rng.normal(size=400)
        return truth + value * noise / np.sqrt(np.mean(noise**2))

    near = 1.0 + AVERAGE_BAND * 0.9
    far = 1.0 + AVERAGE_BAND * 1.5
    preds = {"pca-0.5": with_rmse(1.0), "pca-1": with_rmse(near), "pca-0.35": with_rmse(far)}
    preds["pchip"] = with_rmse(0.95)  # best, but not by the margin
    chosen, scores, best = _select(preds, truth, which, 3)
    assert chosen == ["pca-0.5", "pca-1"]
    assert scores["pchip"] < scores["pca-0.5"]
    average = np.mean([preds[n] for n in chosen], axis=0)
    assert best == pytest.approx(np.sqrt(np.mean((average - truth) ** 2)), abs=1e-6)
    preds["pchip"] = with_rmse(0.9 * INTERPOLATION_MARGIN)  # clearly better: chosen alone
    assert _select(preds, truth, which, 3)[0] == ["pchip"]


def test_auto_on_a_motion_matrix_is_the_motion_fill(
    problem: tuple[np.ndarray, np.ndarray], auto_result: rankfill.CompletionResult
) -> None:
    """One path: ``complete(method="auto")`` on a motion's matrix gives what ``rankfill.fill``
    gives the same Motion with everything filled, and says per gap what filled it."""
    from rankfill.layout import matrix_to_positions

    truth, obs = problem
    gapped = np.where(obs, truth, np.nan)
    motion = rankfill.Motion(
        matrix_to_positions(gapped), [f"p{i}" for i in range(12)], 100.0, units="mm"
    )
    out = rankfill.fill(motion, max_error=None, max_edge_gap=None, include_unlabelled=True)
    np.testing.assert_array_equal(auto_result.matrix, out.to_matrix())
    found = auto_result.info
    assert found["units_used"] == "mm" and found["frame_rate_used"] == 100.0
    gaps = found["gap_fills"]
    assert [(g["point"], g["start"], g["stop"]) for g in gaps] == [
        (g.point_index, g.start, g.stop) for g in out.fill_report.gaps
    ]
    assert all(g["predicted_rmse"] is not None and g["predicted_rmse"] >= 0 for g in gaps)
    # per_gap=False: the validated average of the models alone, which the fill runs inside.
    plain = complete(gapped, obs, method="auto", per_gap=False)
    assert "gap_fills" not in plain.info and plain.info["chosen"]
    with pytest.raises(rankfill.InputError, match="per_gap"):
        complete(gapped, obs, method="auto", per_gap="yes")
    with pytest.raises(rankfill.InputError, match="frame_rate"):
        complete(gapped, obs, method="auto", frame_rate=0)
