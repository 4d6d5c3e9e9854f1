"""Gap patterns: advertised shapes, counts and lengths; reproducible from a seed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rankfill import gaps
from rankfill.errors import InputError
from rankfill.motion import Motion, find_gaps


def _motion(n_frames: int = 300, n_points: int = 8, rate: float = 100.0) -> Motion:
    rng = np.random.default_rng(1)
    return Motion(
        rng.normal(size=(n_frames, n_points, 3)), [f"m{i}" for i in range(n_points)], rate
    )


def test_random_entries_exact_count_and_seed() -> None:
    a = gaps.random_entries((24, 100), 0.5, seed=3)
    assert a.shape == (24, 100) and a.dtype == bool
    assert a.sum() == 1200
    np.testing.assert_array_equal(a, gaps.random_entries((24, 100), 0.5, seed=3))
    assert not np.array_equal(a, gaps.random_entries((24, 100), 0.5, seed=4))
    # A Generator is accepted and advances.
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(gaps.random_entries((24, 100), 0.5, seed=rng), a)


def test_random_samples_shape() -> None:
    m = gaps.random_samples(50, 7, 0.2, seed=0)
    assert m.shape == (50, 7) and m.sum() == 70


@given(
    seed=st.integers(0, 10_000),
    n_markers=st.integers(1, 6),
    per=st.integers(1, 3),
    lo=st.floats(0.05, 0.3),
    span=st.floats(0.0, 0.4),
)
@settings(max_examples=40, deadline=None)
def test_marker_gaps_lengths_in_range(
    seed: int, n_markers: int, per: int, lo: float, span: float
) -> None:
    rate = 120.0
    hi = lo + span

    def draw() -> np.ndarray:
        return gaps.marker_gaps(
            600,
            10,
            frame_rate=rate,
            n_markers=n_markers,
            gaps_per_marker=per,
            length_s=(lo, hi),
            seed=seed,
        )

    m = draw()
    assert m.shape == (600, 10)
    hit = np.flatnonzero(m.any(axis=0))
    assert hit.size == n_markers
    fmin, fmax = max(1, round(lo * rate)), max(1, round(hi * rate))
    for p in hit:
        runs = find_gaps(m[:, p])
        assert len(runs) == per  # non-touching, so they stay separate gaps
        for a, b in runs:
            assert fmin <= b - a <= fmax
            assert a >= 1 and b <= 599  # first and last frame kept
    np.testing.assert_array_equal(m, draw())  # the same seed, the same gaps


def test_marker_gaps_that_cannot_fit_raise() -> None:
    with pytest.raises(InputError, match="cannot place"):
        gaps.marker_gaps(
            100, 5, frame_rate=100, n_markers=2, gaps_per_marker=3, length_s=(0.5, 0.9)
        )


def test_simultaneous_gaps_hide_markers_together() -> None:
    m = gaps.simultaneous_gaps(
        1000, 12, frame_rate=100, n_markers=4, n_events=3, length_s=(0.2, 0.5), seed=7
    )
    rows = m.any(axis=1)
    events = find_gaps(rows)
    assert len(events) == 3
    for a, b in events:
        assert 20 <= b - a <= 50
        block = m[a:b]
        # The same 4 markers are missing in every frame of an event.
        assert (block.sum(axis=1) == 4).all()
        assert (block == block[0]).all()


def test_whole_frames_and_whole_marker() -> None:
    w = gaps.whole_frames(200, 6, 0.1, seed=2)
    assert w.shape == (200, 6)
    full = w.all(axis=1)
    assert full.sum() == 20 and (w.any(axis=1) == full).all()
    assert not full[0] and not full[-1]
    k = gaps.whole_marker(50, 6, marker=4)
    assert k[:, 4].all() and k.sum() == 50
    r = gaps.whole_marker(50, 6, seed=9)
    assert r.all(axis=0).sum() == 1
    with pytest.raises(InputError):
        gaps.whole_marker(50, 6, marker=6)


def test_matrix_mask_round_trip_and_apply() -> None:
    mo = _motion(40, 5)
    pm = gaps.marker_gaps(
        40, 5, frame_rate=100, n_markers=2, gaps_per_marker=1, length_s=(0.05, 0.1), seed=1
    )
    mm = gaps.to_matrix_mask(pm)
    assert mm.shape == (15, 40)
    # The matrix mask lines up with Motion.to_matrix: NaN exactly where the mask says.
    g = gaps.apply_mask(mo, pm)
    np.testing.assert_array_equal(np.isnan(g.to_matrix()), mm)
    np.testing.assert_array_equal(g.missing, pm)
    np.testing.assert_array_equal(gaps.to_point_mask(mm), pm)
    # An entry-level matrix mask removes whole samples.
    e = gaps.random_entries((15, 40), 0.1, seed=0)
    np.testing.assert_array_equal(gaps.apply_mask(mo, e).missing, gaps.to_point_mask(e))
    assert not np.isnan(mo.positions).any()  # the input is not modified
    with pytest.raises(InputError):
        gaps.apply_mask(mo, np.zeros((3, 3), dtype=bool))


def test_make_gaps_by_name() -> None:
    mo = _motion()
    m = gaps.make_gaps(mo, "marker_gaps", seed=5, n_markers=3)
    assert m.shape == (mo.n_frames, mo.n_points) and m.any(axis=0).sum() == 3
    with pytest.raises(InputError, match="unknown gap pattern"):
        gaps.make_gaps(mo, "nope")
