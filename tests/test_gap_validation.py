"""Hidden runs imitating the real gaps, and the predictions built on them."""

from __future__ import annotations

import numpy as np
import pytest

from rankfill.gap_validation import (
    ACTIVITY_EXPONENT,
    ACTIVITY_FLOOR_MM,
    ACTIVITY_SCALE,
    PREDICTION_SCALE,
    GapShape,
    activity,
    place_hidden,
    predict,
)


def test_hidden_runs_imitate_their_gap() -> None:
    rng = np.random.default_rng(0)
    missing = np.zeros((500, 6), dtype=bool)
    missing[100:140, 2] = True  # interior
    missing[:30, 4] = True  # at the start
    missing[470:, 5] = True  # at the end
    shapes = [GapShape(2, 100, 140), GapShape(4, 0, 30), GapShape(5, 470, 500)]
    for r in (0, 1):
        hidden, runs = place_hidden(missing, shapes, r, rng)
        assert not (hidden & missing).any()
        assert hidden.sum() == sum(h.stop - h.start for h in runs)
        for h in runs:
            shape = shapes[h.gap]
            assert h.point == shape.point and h.stop - h.start == shape.stop - shape.start
            assert hidden[h.start : h.stop, h.point].all()
            if shape.kind(500) == "interior":  # flanked by measured samples of the point
                assert not missing[h.start - 1, h.point] and not missing[h.stop, h.point]
                assert not hidden[h.start - 1, h.point] and not hidden[h.stop, h.point]
        edge = {shapes[h.gap].point: (h.start, h.stop) for h in runs if h.gap > 0}
        if r == 0:  # the edge gap extended by its own length
            assert edge == {4: (30, 60), 5: (440, 470)}
        else:  # mirrored at the other end
            assert edge == {4: (470, 500), 5: (0, 30)}


def test_prediction_is_the_scaled_geometric_mean_of_the_hidden_runs() -> None:
    """A still body: every run as active as the gap, so the runs' errors carry over as they are."""
    missing = np.zeros((400, 4), dtype=bool)
    missing[200:220, 1] = True
    truth = np.zeros((400, 4, 3))

    def fill_hidden(hidden: np.ndarray) -> dict[str, np.ndarray]:
        # 5 units off on every hidden sample (the variants hold the hidden samples only).
        return {"constrained": truth[hidden] + np.array([3.0, 4.0, 0.0])}

    out = predict(missing, [GapShape(1, 200, 220)], fill_hidden, truth, 1000.0, rounds=2)
    preds, checks = out.variants["constrained"]
    assert len(checks[0]) >= 2 and np.allclose(checks[0], 5000.0)
    assert preds[0] is not None and abs(preds[0] - ACTIVITY_SCALE * 5000.0) < 1e-6


def test_validated_sample_spreads_over_points_and_lengths() -> None:
    """A take with more gaps than the limit validates a sample that still holds every point and
    length class (each stratum before any gets a second), and borrows for the rest."""
    from rankfill.gap_validation import validated_sample

    rng = np.random.default_rng(0)
    shapes = []
    for p in range(10):
        for k in range(30):
            ell = [3, 20, 100][k % 3]
            a = 10 + 150 * k
            shapes.append(GapShape(p, a, a + ell))
    assert validated_sample(shapes[:50], rng, limit=60) == list(range(50))
    picked = validated_sample(shapes, rng, limit=40)
    assert len(picked) == 40 and len(set(picked)) == 40
    strata = {(shapes[i].point, int(np.log2(shapes[i].stop - shapes[i].start))) for i in picked}
    assert len(strata) == 30  # 10 points x 3 length classes, each once before any twice


def test_gaps_without_runs_borrow_from_their_own_point_first() -> None:
    from rankfill.gap_validation import _predictions

    shapes = [GapShape(0, 10, 30), GapShape(1, 50, 70), GapShape(0, 100, 125)]
    errors = [[2.0, 2.0], [50.0, 50.0], []]
    got = _predictions(shapes, errors, 1000)
    assert got[2] == PREDICTION_SCALE * 2.0


def test_a_gap_whose_runs_were_reproduced_is_predicted_by_them_alone() -> None:
    """Runs all within EXACT_MM: their geometric mean, not scaled, not shrunk toward the take's
    other runs and not corrected by the activity (an exact rigid fill is exact however the body
    moves); one run above it and the usual prediction applies."""
    from rankfill.gap_validation import EXACT_MM, _predictions

    shapes = [GapShape(0, 10, 30), GapShape(1, 50, 70), GapShape(2, 100, 125)]
    errors = [[2e-13, 8e-13], [20.0, 30.0, 25.0], [0.01, 2 * EXACT_MM]]
    gap_act = [50.0, 5.0, 5.0]
    run_act = [[1.0, 1.0], [5.0, 5.0, 5.0], [5.0, 5.0]]
    got = _predictions(shapes, errors, 1000, gap_act, run_act)
    assert got[0] == pytest.approx(4e-13, rel=1e-9)
    assert got[1] is not None and got[1] > 1.0
    # Not reproduced (0.1 mm > EXACT_MM): the activity-corrected prediction, shrunk toward the
    # take's median run (residuals floored at 1e-6 mm as before).
    from rankfill.gap_validation import ACTIVITY_SCALE, TAKE_PRIOR_RUNS

    res = [
        np.log(max(e, 1e-6)) - ACTIVITY_EXPONENT * np.log(a)
        for es, xs in zip(errors, run_act, strict=True)
        for e, a in zip(es, xs, strict=True)
    ]
    a2 = (sum(res[-2:]) + TAKE_PRIOR_RUNS * np.median(res)) / (2 + TAKE_PRIOR_RUNS)
    want = ACTIVITY_SCALE * np.exp(a2 + ACTIVITY_EXPONENT * np.log(gap_act[2]))
    assert got[2] == pytest.approx(want, rel=1e-9)
    assert got[2] != pytest.approx(np.sqrt(0.01 * 2 * EXACT_MM), rel=0.05)


def test_activity_is_the_neighbours_distance_from_their_chord() -> None:
    """Against a direct computation, and blind to any uniform motion of the whole body."""
    n = 300
    t = np.arange(n, dtype=np.float64)
    pos = np.zeros((n, 4, 3))
    pos[:, 1, 0] = 100.0 + 20.0 * np.sin(t / 7.0)  # the only neighbour that bends
    pos[:, 2, 1] = 200.0
    pos[:, 3, 2] = 5000.0  # far away: not among the nearest two
    observed = np.ones((n, 4), dtype=bool)
    import rankfill.gap_validation as gv

    old = gv.ACTIVITY_NEIGHBOURS
    gv.ACTIVITY_NEIGHBOURS = 2
    try:
        got = activity(pos, observed, 0, 50, 90, 1.0)
        drift = pos + (3.0 * t)[:, None, None]
        assert abs(activity(drift, observed, 0, 50, 90, 1.0) - got) < 1e-9
    finally:
        gv.ACTIVITY_NEIGHBOURS = old
    sq = []
    for q in (1, 2):
        for f in range(49, 91):
            chord = pos[49, q] + (f - 49) / 41.0 * (pos[90, q] - pos[49, q])
            sq.append(np.sum((pos[f, q] - chord) ** 2))
    assert abs(got - np.sqrt(np.mean(sq))) < 1e-9
    # Units: the same motion in metres gives the same mm.
    assert (
        abs(
            activity(pos / 1000.0, observed, 0, 50, 90, 1000.0)
            - activity(pos, observed, 0, 50, 90, 1.0)
        )
        < 1e-9
    )
    # At the ends of the take, or with no neighbour measured throughout, there is none.
    assert np.isnan(activity(pos, observed, 0, 0, 20, 1.0))
    observed[60, 1:] = False
    assert np.isnan(activity(pos, observed, 0, 50, 90, 1.0))


def test_a_gap_while_the_body_moves_is_predicted_harder_than_its_still_runs() -> None:
    """Runs hidden where the body is still, errors 5 units everywhere: the gap's prediction
    grows as its activity over theirs to the power ACTIVITY_EXPONENT."""
    n = 400
    missing = np.zeros((n, 4), dtype=bool)
    missing[200:220, 1] = True
    truth = np.zeros((n, 4, 3))
    truth[:, 0, 0] = 10.0
    truth[:, 2, 1] = 10.0
    truth[:, 3, 2] = 10.0
    bump = np.sin(np.linspace(0.0, np.pi, 22))
    truth[199:221, [0, 2, 3], 0] += 30.0 * bump[:, None]  # the neighbours move during the gap

    def fill_hidden(hidden: np.ndarray) -> dict[str, np.ndarray]:
        return {"constrained": truth[hidden] + np.array([3.0, 4.0, 0.0])}

    shape = GapShape(1, 200, 220)
    out = predict(missing, [shape], fill_hidden, truth, 1.0, rounds=2)
    preds, checks = out.variants["constrained"]
    act = activity(truth, ~missing, 1, 200, 220, 1.0)
    assert act > 100 * ACTIVITY_FLOOR_MM
    expected = ACTIVITY_SCALE * 5.0 * (act / ACTIVITY_FLOOR_MM) ** ACTIVITY_EXPONENT
    assert len(checks[0]) >= 2 and np.allclose(checks[0], 5.0)
    assert preds[0] is not None and abs(preds[0] / expected - 1.0) < 1e-9
    assert preds[0] > 10 * ACTIVITY_SCALE * 5.0  # harder than the still runs it imitates


def test_a_run_hidden_in_two_rounds_is_one_check() -> None:
    """A take with room for one run only: both rounds place it, it counts once, and the round
    with nothing new is not filled again."""
    missing = np.zeros((62, 3), dtype=bool)
    missing[20:40, 1] = True
    truth = np.zeros((62, 3, 3))
    truth[:, 0, 0] = 100.0
    truth[:, 2, 1] = 100.0
    placed = []

    def fill_hidden(hidden: np.ndarray) -> dict[str, np.ndarray]:
        placed.append(np.flatnonzero(hidden[:, 1]).tolist())
        return {"constrained": truth[hidden] + np.array([3.0, 4.0, 0.0])}

    out = predict(missing, [GapShape(1, 20, 40)], fill_hidden, truth, 1.0, rounds=2)
    assert placed == [list(range(41, 61))]
    _, checks = out.variants["constrained"]
    assert checks[0] == [5.0]


def test_a_long_take_hides_every_rounds_interior_runs_at_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Each round of a long take refills nearly all of it: its interior gaps get all their runs
    # in the first round; the second holds the mirrored edge runs alone.
    import rankfill.gap_validation as gv

    missing = np.zeros((3000, 6), dtype=bool)
    missing[1000:1040, 2] = True
    missing[:30, 4] = True
    shapes = [GapShape(2, 1000, 1040), GapShape(4, 0, 30)]
    truth = np.zeros((3000, 6, 3))
    rounds: list[list[tuple[int, int, int]]] = []

    def fill_hidden(hidden: np.ndarray) -> dict[str, np.ndarray]:
        fr, pt = np.nonzero(hidden)
        rounds.append(sorted({(int(p), int(f)) for f, p in zip(fr, pt, strict=True)}))
        return {"constrained": truth[hidden] + 1.0}

    monkeypatch.setattr(gv, "MERGED_ROUNDS_FRAMES", 3000)
    _, checks = predict(missing, shapes, fill_hidden, truth, 1.0, rounds=2).variants["constrained"]
    assert len(rounds) == 2
    first, second = ({p for p, _ in r} for r in rounds)
    assert first == {2, 4} and second == {4}  # round 2: the edge gap's mirrored run only
    assert len(checks[0]) == 2 * gv.RUNS_PER_ROUND and len(checks[1]) == 2
    monkeypatch.setattr(gv, "MERGED_ROUNDS_FRAMES", 3001)  # a shorter take: as before
    rounds.clear()
    _, checks = predict(missing, shapes, fill_hidden, truth, 1.0, rounds=2).variants["constrained"]
    assert {p for p, _ in rounds[1]} == {2, 4}
    assert gv.RUNS_PER_ROUND < len(checks[0]) <= 2 * gv.RUNS_PER_ROUND


def test_a_gap_longer_than_every_stretch_of_its_point_gets_shorter_runs() -> None:
    """Runs of the longest fraction of the gap that fits (and a prediction, where there was
    none); a gap whose length fits the point's observed stretches keeps its own length, even
    when other gaps' runs took the room (it then borrows, as before)."""
    from rankfill.gap_validation import SHORT_RUN_FACTORS, _run_starts

    missing = np.zeros((300, 4), dtype=bool)
    missing[100:220, 1] = True  # 120 frames; point 1 seen for 100 and 80 frames around it
    truth = np.zeros((300, 4, 3))
    shapes = [GapShape(1, 100, 220)]

    def fill_hidden(hidden: np.ndarray) -> dict[str, np.ndarray]:
        return {"constrained": truth[hidden] + np.array([3.0, 4.0, 0.0])}

    rng = np.random.default_rng(0)
    _, runs = place_hidden(missing, shapes, 0, rng)
    assert runs and all(h.stop - h.start == int(120 * SHORT_RUN_FACTORS[0]) for h in runs)
    assert all(h.stop <= 100 or h.start >= 220 for h in runs)
    out = predict(missing, shapes, fill_hidden, truth, 1.0, rounds=2)
    assert out.shortened == [True] and out.variants["constrained"][0][0] is not None
    assert out.run_frames == [int(120 * SHORT_RUN_FACTORS[0])]
    # 40 frames fit: the gap's own length, shortened never.
    missing[:] = False
    missing[100:140, 1] = True
    out = predict(missing, [GapShape(1, 100, 140)], fill_hidden, truth, 1.0, rounds=2)
    assert out.shortened == [False]
    assert out.variants["constrained"][1][0]
    # Room taken by other runs is not a reason to shorten.
    seen = np.ones(300, dtype=bool)
    free = seen.copy()
    free[::35] = False  # stretches of 34 frames: a flanked run of 30 fits, 40 does not
    ell, starts = _run_starts(free, seen, 300, 40)
    assert ell == 40 and starts.size == 0
    ell, starts = _run_starts(free, seen, 34, 40)
    assert ell == int(40 * SHORT_RUN_FACTORS[0]) and starts.size > 0
