"""The shortcuts that let validation reuse the fill's model choice, against their definitions:
``auto`` told its own choice gives its own result; the final fill from the first solve, or with
each unchanged window's choice, is the plain fill; the validation's window gets the choice of
the window it overlaps most."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rankfill import Motion, fill
from rankfill import gap_validation as gv
from rankfill.errors import InputError
from rankfill.experiments.scale import build_long_take
from rankfill.fill import _fill_positions, _nearest_choice, _solve_only, _window_choice
from rankfill.layout import positions_to_matrix
from rankfill.solvers import complete


def _take(frames: int = 1500, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A bundled-data take with per-point gaps, some at the edges; and its gap mask."""
    pos, _, _ = build_long_take(frames, 20, seed, None)
    rng = np.random.default_rng(seed)
    gappy = pos.copy()
    for p in range(pos.shape[1]):
        for _ in range(2):
            a = int(rng.integers(0, frames - 60))
            gappy[a : a + int(rng.integers(5, 60)), p] = np.nan
    gappy[:30, 3] = np.nan
    gappy[-25:, 7] = np.nan
    return gappy, np.isnan(gappy[..., 0])


def test_auto_with_its_own_choice_is_auto() -> None:
    gappy, _ = _take()
    m = positions_to_matrix(gappy)
    # What fill runs per window (per_gap=False); told models, auto skips the per-gap fill.
    plain = complete(m, np.isfinite(m), method="auto", constraints=False, per_gap=False)
    info = plain.summary()["info"]
    assert info.get("chosen_edge"), "the take has edge gaps"
    again = complete(
        m,
        np.isfinite(m),
        method="auto",
        constraints=False,
        models=info["chosen"],
        edge_models=info["chosen_edge"],
    )
    np.testing.assert_array_equal(again.matrix, plain.matrix)


@pytest.mark.parametrize(
    ("models", "edge"), [(["nope"], None), ([], None), (None, ["pchip"]), (["pchip"], ["x"])]
)
def test_auto_refuses_models_it_does_not_have(
    models: list[str] | None, edge: list[str] | None
) -> None:
    gappy, _ = _take(400)
    m = positions_to_matrix(gappy)
    with pytest.raises(InputError):
        complete(m, np.isfinite(m), method="auto", models=models, edge_models=edge)


def test_final_fill_from_the_first_solve_or_its_choice_is_the_plain_fill() -> None:
    gappy, target = _take(3000)
    keep = np.arange(gappy.shape[1])
    sizes = (1200, 200)  # several windows
    opts: dict[str, Any] = {"constraints": False, "per_gap": False}  # what fill passes

    def run(t: np.ndarray, **how: Any) -> Any:
        return _fill_positions(gappy, t, keep, "auto", opts, sizes, [], "mm", None, **how)

    plain = run(target)
    first = _solve_only(gappy, target, keep, "auto", opts, sizes, None)
    again = run(target, solved=first)
    np.testing.assert_array_equal(again[0], plain[0])
    np.testing.assert_array_equal(again[1], plain[1])
    timeless = [
        [{k: v for k, v in s.items() if k != "seconds"} for s in r[2]] for r in (again, plain)
    ]
    assert timeless[0] == timeless[1]
    # Fewer gaps to fill (some left out): each window solved over the same frames as before
    # averages the models chosen then, which is what it would choose again.
    fewer = target.copy()
    fewer[:, 5] = False
    by_frames = _window_choice(first.summaries)
    assert len(by_frames) > 1
    ref = run(fewer)
    got = run(fewer, window_options=lambda lo, hi: by_frames.get((lo, hi), {}))
    np.testing.assert_array_equal(got[0], ref[0])


def test_nearest_choice_is_the_most_overlapping_window() -> None:
    choice = {(0, 100): {"models": ["a"]}, (80, 300): {"models": ["b"]}}
    pick = _nearest_choice(choice, 50)
    assert pick(0, 40) == {"models": ["a"]}  # frames 50..90: 50 with the first, 10 the second
    assert pick(20, 100) == {"models": ["b"]}  # frames 70..150: 30 against 70
    assert pick(400, 500) == {}  # none overlaps: auto chooses itself


def test_fill_with_validation_and_left_out_gaps_runs_both_paths() -> None:
    gappy, _ = _take(1500)
    m = Motion(gappy, [f"m{i}" for i in range(gappy.shape[1])], 120.0, units="mm")
    every = fill(m, max_error=None, validation_rounds=1)
    preds = [g.predicted_rmse_mm for g in every.fill_report.gaps if g.filled]
    assert preds and all(p is not None and np.isfinite(p) for p in preds)
    # A limit below some predictions leaves those gaps out; the rest is filled again.
    limit = float(np.median(preds))
    some = fill(m, max_error=limit, validation_rounds=1)
    left = [g for g in some.fill_report.gaps if not g.filled]
    # (a gap that took the second fill is judged on the first fill's prediction too)
    assert left and all(
        max(g.predicted_rmse_mm or 0.0, g.first_pass_predicted_rmse_mm or 0.0) > limit for g in left
    )
    for g in left:
        p = m.point_names.index(g.point)
        assert np.isnan(some.positions[g.start : g.stop, p]).all()
    assert [g.predicted_rmse_mm for g in some.fill_report.gaps] == [
        g.predicted_rmse_mm for g in every.fill_report.gaps
    ]


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 40))
def test_place_hidden_window_counts_are_the_plain_sums(seed: int, length: int) -> None:
    rng = np.random.default_rng(seed)
    obs = rng.random(300) > 0.1
    counts = rng.integers(0, 50, 300)
    brute = [s for s in range(1, 300 - length) if obs[s - 1 : s + length + 1].all()]
    got = gv._interior_starts(obs, length)
    np.testing.assert_array_equal(got, brute)
    starts = np.arange(300 - length + 1)
    for x in (obs, counts):
        np.testing.assert_array_equal(
            gv._count_sums(x, starts, length), gv._window_sum(x.astype(np.float64), length)
        )
        ref = [int(x[s : s + length].sum()) for s in starts]
        np.testing.assert_array_equal(gv._count_sums(x, starts, length), ref)


def test_fill_with_models_named_by_the_user_validates_those() -> None:
    gappy, _ = _take(800)
    m = Motion(gappy, [f"m{i}" for i in range(gappy.shape[1])], 120.0, units="mm")
    out = fill(m, max_error=None, validation_rounds=1, models=["pca-0.5"])
    methods = {g.method for g in out.fill_report.gaps if g.filled}
    assert "auto (pca-0.5)" in methods
    blends = {
        f"{m}{share} + auto (pca-0.5)"
        for m in ("rigid", "segment")
        for share in ("", " 25%", " 75%")
    }
    blends.add("consensus + auto (pca-0.5)")
    first = {"auto (pca-0.5)", "rigid", "segment", "pchip"} | blends
    # The second pass's labels name the same fills.
    assert methods <= first | {f"{x} + second pass" for x in first} | {
        f"second pass: {x}" for x in first
    }
