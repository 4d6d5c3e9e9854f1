"""Hidden runs imitating the real gaps, and the predictions built on them."""

from __future__ import annotations

import numpy as np

from rankfill.gap_validation import PREDICTION_SCALE, GapShape, place_hidden, predict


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
    missing = np.zeros((400, 4), dtype=bool)
    missing[200:220, 1] = True
    truth = np.zeros((400, 4, 3))

    def fill_hidden(hidden: np.ndarray) -> dict[str, np.ndarray]:
        # 5 units off on every hidden sample (the variants hold the hidden samples only).
        return {"constrained": truth[hidden] + np.array([3.0, 4.0, 0.0])}

    out = predict(missing, [GapShape(1, 200, 220)], fill_hidden, truth, 1000.0, rounds=2)
    preds, checks = out["constrained"]
    assert len(checks[0]) >= 2 and np.allclose(checks[0], 5000.0)
    assert preds[0] is not None and abs(preds[0] - PREDICTION_SCALE * 5000.0) < 1e-6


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
