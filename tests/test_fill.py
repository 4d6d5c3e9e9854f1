"""fill(): what is filled, what is left missing and why, and windowing of long takes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rankfill
from rankfill import InputError, Motion
from rankfill.data import load_cmu_07_01, load_sample_c3d, load_tennis_serve
from rankfill.windows import windows as _windows


def _smooth(n_frames: int, n_points: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None, None] / 120.0
    freq = rng.uniform(0.2, 1.5, size=(1, n_points, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(1, n_points, 3))
    return 200.0 * np.sin(2 * np.pi * freq * t + phase) + 50.0 * np.arange(n_points)[None, :, None]


def _motion(pos: np.ndarray) -> Motion:
    return Motion(pos, [f"p{i}" for i in range(pos.shape[1])], 120.0)


def test_unfillable_samples_stay_missing_with_reasons() -> None:
    pos = _smooth(400, 6)
    pos[:, 2] = np.nan  # whole row missing: the paper's limitation
    pos[100:110] = np.nan  # frames with every point missing
    pos[200:230, 4] = np.nan  # an ordinary gap
    motion = _motion(pos)
    before = motion.positions.copy()
    out = rankfill.fill(motion, "pchip", max_error=None)
    rep = out.fill_report

    assert np.isnan(out.positions[:, 2]).all()
    assert np.isnan(out.positions[100:110]).all()
    assert np.isfinite(out.positions[200:230, 4]).all()
    np.testing.assert_array_equal(motion.positions, before)  # the input is not touched
    reasons = {(g.point, g.start, g.stop): g.reason for g in rep.unfilled}
    assert reasons[("p2", 0, 400)] == "point never observed in the take"
    for p in (0, 1, 3, 4, 5):
        assert "no point is observed" in reasons[(f"p{p}", 100, 110)]
    assert rep.n_filled_samples == 30
    assert rep.filled_points == ["p4"]
    assert rep.longest_gap_filled_frames == 30
    assert out.filled.sum() == 30 and out.filled[200:230, 4].all()
    d = rep.as_dict()
    assert d["n_unfilled_samples"] == 400 + 5 * 10


def test_max_gap_leaves_long_gaps_and_reports_them() -> None:
    pos = _smooth(600, 4)
    pos[50:62, 1] = np.nan  # 0.1 s
    pos[300:420, 1] = np.nan  # 1.0 s
    out = rankfill.fill(_motion(pos), "pchip", max_gap=0.5, max_error=None)
    rep = out.fill_report
    assert np.isfinite(out.positions[50:62, 1]).all()
    assert np.isnan(out.positions[300:420, 1]).all()
    assert [(g.point, g.start, g.stop) for g in rep.unfilled] == [("p1", 300, 420)]
    assert "longer than max_gap" in rep.unfilled[0].reason
    assert rep.longest_gap_filled_frames == 12
    assert rep.longest_gap_filled_seconds == pytest.approx(0.1)
    with pytest.raises(InputError):
        rankfill.fill(_motion(pos), "pchip", max_gap=-1)


def test_observed_samples_are_kept_exactly() -> None:
    with_gaps, _truth = load_tennis_serve()
    out = rankfill.fill(with_gaps, "pchip", max_error=None)
    seen = ~with_gaps.missing
    np.testing.assert_array_equal(out.positions[seen], with_gaps.positions[seen])
    assert (out.filled == (with_gaps.missing & ~out.missing)).all()
    assert out.fill_report.n_filled_samples == int(with_gaps.missing.sum())


@pytest.mark.parametrize(("n", "win", "ovl"), [(100, 100, 10), (101, 100, 10), (5000, 1200, 300)])
def test_windows_cover_the_take(n: int, win: int, ovl: int) -> None:
    spans = _windows(n, win, ovl)
    assert spans[0][0] == 0 and spans[-1][1] == n
    for (a0, b0), (a1, b1) in itertools.pairwise(spans):
        assert a1 <= b0 and b0 - a1 >= min(ovl, b0 - a0)  # neighbours overlap
        assert b1 - a1 <= win
    assert all(b - a <= win for a, b in spans)


def test_windowed_pchip_matches_unwindowed_and_reports_progress() -> None:
    pos = _smooth(3000, 8, seed=1)
    rng = np.random.default_rng(2)
    for p in range(8):
        for s in rng.integers(0, 2900, 6):
            pos[s : s + rng.integers(5, 90), p] = np.nan
    pos[980:1100, 3] = np.nan  # crosses a window edge
    motion = _motion(pos)
    calls: list[tuple[int, int]] = []
    one = rankfill.fill(motion, "pchip", max_error=None)
    win = rankfill.fill(
        motion,
        "pchip",
        max_error=None,
        window_frames=700,
        overlap_frames=100,
        progress=lambda d, t: calls.append((d, t)),
    )
    assert len(win.fill_report.solver) > 3
    assert calls[-1][0] == calls[-1][1] == len(_windows(3000, 700, 100))
    # Windows are widened to the observed samples around a gap, so a local method sees what it
    # sees without windows.
    np.testing.assert_allclose(win.positions, one.positions, atol=1e-6)
    assert (win.filled == one.filled).all()


def test_windowed_lowrank_close_to_unwindowed_on_a_real_take(shared_data) -> None:
    truth = rankfill.read(shared_data / "c3d/numediart_mocaprecovery/135_02.c3d")
    truth = truth.select_frames(0, 2400)
    truth = Motion(truth.positions[:, :20], truth.point_names[:20], truth.frame_rate)
    pos = truth.positions.copy()
    rng = np.random.default_rng(0)
    for p in range(truth.n_points):
        for s in rng.integers(0, truth.n_frames - 60, 2):
            pos[s : s + 40, p] = np.nan
    gapped = truth.replace(positions=pos)
    miss = gapped.missing

    def rmse(m: Motion) -> float:
        return float(np.sqrt(np.mean(np.sum((m.positions - truth.positions) ** 2, axis=2)[miss])))

    kw = {"max_error": None, "validation_rounds": 0}
    one = rankfill.fill(gapped, "lowrank", **kw)
    win = rankfill.fill(gapped, "lowrank", window_frames=1000, overlap_frames=200, **kw)
    assert len(win.fill_report.solver) == 3
    assert not win.missing.any()
    assert rmse(win) < 1.3 * rmse(one) + 5.0


def test_gap_wider_than_the_window_is_left_missing() -> None:
    pos = _smooth(2000, 5)
    pos[200:1800, 2] = np.nan
    out = rankfill.fill(_motion(pos), "pchip", window_frames=400, overlap_frames=50, max_error=None)
    gone = [g for g in out.fill_report.unfilled if g.point == "p2"]
    assert gone and all("fill window" in g.reason for g in gone)
    assert np.isnan(out.positions[800:1200, 2]).all()
    filled = out.filled[:, 2]
    assert np.isfinite(out.positions[filled, 2]).all()
    assert out.fill_report.n_filled_samples == int(filled.sum())


def test_bad_window_options() -> None:
    motion = _motion(_smooth(50, 2))
    with pytest.raises(InputError):
        rankfill.fill(motion, "pchip", window_frames=10, overlap_frames=10)
    with pytest.raises(InputError):
        rankfill.fill(motion, "pchip", window_frames=0)


def test_fill_stays_callable_after_importing_its_module() -> None:
    import importlib

    import rankfill.fill

    fill_module = importlib.import_module("rankfill.fill")
    assert fill_module.FillReport is rankfill.FillReport
    assert callable(rankfill.fill) and rankfill.fill is fill_module.fill
    out = rankfill.fill(_motion(_smooth(20, 2)), "pchip")
    assert isinstance(out, Motion)


def test_auto_fills_a_real_take_when_available() -> None:
    if "auto" not in rankfill.available_methods():
        pytest.skip("the 'auto' method is not registered")
    with_gaps = load_sample_c3d()
    out = rankfill.fill(with_gaps)
    assert out.fill_report.method == "auto"
    miss = with_gaps.missing
    seen = ~miss
    np.testing.assert_allclose(out.positions[seen], with_gaps.positions[seen])
    assert out.fill_report.n_filled_samples == int((miss & ~out.missing).sum()) > 0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**16),
    n_frames=st.integers(2, 120),
    n_points=st.integers(1, 5),
    frac=st.floats(0.0, 0.9),
    window=st.sampled_from([None, 30]),
)
def test_fill_invariants(seed: int, n_frames: int, n_points: int, frac: float, window) -> None:
    rng = np.random.default_rng(seed)
    pos = _smooth(n_frames, n_points, seed)
    pos[rng.random((n_frames, n_points)) < frac] = np.nan
    motion = _motion(pos)
    if not np.isfinite(pos).any():
        return
    out = rankfill.fill(motion, "pchip", window_frames=window, overlap_frames=5 if window else None)
    miss = motion.missing
    seen = ~miss
    np.testing.assert_array_equal(out.positions[seen], motion.positions[seen])
    # Filled exactly where a value was produced; nothing else changes; never zeros made up.
    assert (out.filled == (miss & ~out.missing)).all()
    assert np.isfinite(out.positions[out.filled]).all()
    never = miss.all(axis=0)
    empty = miss.all(axis=1)
    assert out.missing[:, never].all() and out.missing[empty].all()
    left = int((miss & out.missing).sum())
    assert left == sum(g.n_frames for g in out.fill_report.unfilled)


def _walk_with_gaps() -> tuple[Motion, Motion, np.ndarray]:
    walk = rankfill.data.load_cmu_07_01(units="mm").replace(skeleton=None)
    miss = np.zeros(walk.missing.shape, dtype=bool)
    miss[100:112, 5] = True  # 0.1 s
    miss[150:270, 9] = True  # 1.0 s
    miss[-30:, 20] = True  # 0.25 s at the end of the take
    return walk, rankfill.gaps.apply_mask(walk, miss), miss


def test_every_gap_is_reported_with_a_predicted_error() -> None:
    walk, gapped, _ = _walk_with_gaps()
    gapped = gapped.replace(first_frame=1)  # an AMC numbers its frames from 1
    before = gapped.positions.copy()
    out = rankfill.fill(gapped, max_error=None)
    np.testing.assert_array_equal(gapped.positions, before)
    gaps = {g.point: g for g in out.fill_report.gaps}
    assert out.report is out.fill_report  # `.report` as after denoise and clean
    names = walk.point_names
    assert set(gaps) == {names[5], names[9], names[20]}
    long = gaps[names[9]]
    assert (long.start, long.stop, long.first_frame, long.last_frame) == (150, 270, 151, 270)
    assert long.seconds == pytest.approx(1.0) and long.kind == "interior"
    assert gaps[names[20]].kind == "end"
    assert all(g.filled and g.reason is None and g.n_checks >= 1 for g in gaps.values())
    # The end gap of lwrist is refilled exactly by its rigid hand cluster (CMU joints of one
    # segment keep their distances), which its hidden runs show.
    assert all(g.method.startswith("auto") or g.method == "rigid" for g in gaps.values())
    # A 0.1 s gap is predicted easier than a 1 s gap of the same take; every prediction is a
    # finite error in mm measured on hidden runs.
    assert 0 < gaps[names[5]].predicted_rmse_mm < gaps[names[9]].predicted_rmse_mm < 1e3
    d = out.fill_report.as_dict()["gaps"][0]
    assert {
        "point",
        "start",
        "stop",
        "first_frame",
        "last_frame",
        "seconds",
        "method",
        "predicted_rmse_mm",
        "filled",
        "reason",
    } <= set(d)


def test_max_error_leaves_the_worst_gaps_missing_with_the_reason() -> None:
    _, gapped, _ = _walk_with_gaps()
    every = rankfill.fill(gapped, max_error=None)
    preds = sorted(g.predicted_rmse_mm for g in every.fill_report.gaps)
    limit = (preds[1] + preds[2]) / 2  # between the second and the worst prediction
    out = rankfill.fill(gapped, max_error=limit)
    left = [g for g in out.fill_report.gaps if not g.filled]
    assert len(left) == 1 and left[0].predicted_rmse_mm == pytest.approx(preds[2])
    assert "max_error" in left[0].reason
    p = gapped.point_names.index(left[0].point)
    assert out.missing[left[0].start : left[0].stop, p].all()
    assert out.fill_report.n_filled_samples == int(out.filled.sum())
    with pytest.raises(InputError):
        rankfill.fill(gapped, max_error=0)


def test_long_extrapolation_at_the_end_is_not_filled_by_default() -> None:
    pos = _smooth(600, 6)
    pos[300:, 2] = np.nan  # 2.5 s, half of the take
    pos[:20, 3] = np.nan  # 0.17 s at the start: filled
    motion = _motion(pos)
    out = rankfill.fill(motion, "pchip", max_error=None)
    assert out.missing[300:, 2].all() and not out.missing[:20, 3].any()
    (left,) = [g for g in out.fill_report.gaps if not g.filled]
    assert left.kind == "end" and "max_edge_gap" in left.reason
    out = rankfill.fill(motion, "pchip", max_edge_gap=None, max_error=None)
    assert not out.missing.any()


def test_unlabelled_points_are_left_unless_asked() -> None:
    pos = _smooth(300, 4)
    pos[100:120, 1] = np.nan
    pos[100:120, 3] = np.nan
    motion = Motion(pos, ["LASI", "RASI", "*12", "Unlabeled 4"], 120.0)
    motion.positions[100:120, 2] = np.nan
    out = rankfill.fill(motion, "pchip", max_error=None)
    assert out.filled[:, 1].any() and not out.filled[:, 2:].any()
    reasons = {g.point: g.reason for g in out.fill_report.gaps if not g.filled}
    assert set(reasons) == {"*12", "Unlabeled 4"} and "unlabelled" in reasons["*12"]
    out = rankfill.fill(motion, "pchip", include_unlabelled=True, max_error=None)
    assert not out.missing.any()
    assert (
        rankfill.fill(motion, "pchip", points=["*12"], max_error=None).filled[:, 2].any()
    )  # named = asked


def test_points_exclude_and_frames_choose_what_is_filled() -> None:
    pos = _smooth(400, 4)
    pos[50:60, 0] = np.nan
    pos[200:260, 1] = np.nan
    pos[300:310, 2] = np.nan
    motion = _motion(pos).replace(first_frame=1000)
    kw = {"max_error": None}
    out = rankfill.fill(motion, "pchip", points=["p0", "p1"], exclude=["p0"], **kw)
    # excluding every point asked for left nothing to fill, silently; a string is not a bool
    with pytest.raises(InputError, match="nothing would be filled"):
        rankfill.fill(motion, "pchip", points=["p0"], exclude=["p0"], **kw)
    with pytest.raises(InputError, match="include_unlabelled must be True or False"):
        rankfill.fill(motion, "pchip", include_unlabelled="no", **kw)  # type: ignore[arg-type]
    assert out.filled[200:260, 1].all() and out.filled[:, 1].sum() == 60
    assert not out.filled[:, [0, 2]].any()
    # frames: file numbering, both ends included; a gap crossing the range is cut at it.
    out = rankfill.fill(motion, "pchip", frames=(1230, 1305), **kw)
    assert out.filled[230:260, 1].all() and not out.filled[200:230, 1].any()
    assert out.filled[300:306, 2].all() and not out.filled[306:310, 2].any()
    assert not out.filled[:, 0].any()
    outside = [g for g in out.fill_report.gaps if g.reason == "outside the frames asked for"]
    assert {(g.point, g.first_frame, g.last_frame) for g in outside} == {
        ("p0", 1050, 1059),
        ("p1", 1200, 1229),
        ("p2", 1306, 1309),
    }
    for bad in (
        {"points": ["nope"]},
        {"exclude": ["p9"]},
        {"frames": (5, 10)},
        {"frames": (1300, 1200)},
    ):
        with pytest.raises(InputError):
            rankfill.fill(motion, "pchip", **kw, **bad)


def _rotation(t: np.ndarray) -> np.ndarray:
    """Rotations (len(t), 3, 3) about a tumbling axis: a body that turns, which no linear
    model over the other markers follows exactly."""
    ax = np.stack([np.sin(0.7 * t), np.cos(0.7 * t), 0.5 + 0.0 * t], axis=1)
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    ang = 2.5 * np.sin(1.3 * t)
    k = np.zeros((t.size, 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -ax[:, 2], ax[:, 1], -ax[:, 0]
    k -= k.transpose(0, 2, 1)
    s, c = np.sin(ang)[:, None, None], np.cos(ang)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _rigid_cluster_take() -> tuple[Motion, np.ndarray]:
    """Four markers on one rigid segment that tumbles, plus six that move on their own; marker
    0 of the segment has a 0.8 s gap."""
    n = 900
    t = np.arange(n) / 120.0
    local = np.array([[60.0, 10, 5], [-40, 50, 0], [0, -55, 30], [20, 15, -60]])
    rot = _rotation(t)
    centre = np.stack([300 * np.sin(0.4 * t), 200 * np.cos(0.3 * t), 900 + 50 * t], axis=1)
    seg = np.einsum("fij,pj->fpi", rot, local) + centre[:, None, :]
    truth = np.concatenate([seg, _smooth(n, 6, seed=3)], axis=1)
    pos = truth.copy()
    pos[400:496, 0] = np.nan
    return _motion(pos), truth


def test_rigid_body_model_fills_a_marker_of_a_rigid_cluster() -> None:
    motion, truth = _rigid_cluster_take()
    out = rankfill.fill(motion, max_error=None)
    (gap,) = [g for g in out.fill_report.gaps if g.point == "p0"]
    assert gap.method == "rigid"
    # The segment is exactly rigid, so the rigid-body fill is exact; the prediction says so.
    np.testing.assert_allclose(out.positions[400:496, 0], truth[400:496, 0], atol=1e-6)
    assert gap.predicted_rmse_mm is not None and gap.predicted_rmse_mm < 1e-3
    # Where no rigid cluster exists, the method stays.
    pos = motion.positions.copy()
    pos[300:360, 6] = np.nan
    other = rankfill.fill(_motion(pos), max_error=None)
    assert [g.method for g in other.fill_report.gaps if g.point == "p6"] != ["rigid"]


@given(
    st.lists(st.booleans(), min_size=1, max_size=60),
    st.integers(min_value=0, max_value=8),
)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_validation_spans_cover_the_context_of_every_gap(rows: list[bool], context: int) -> None:
    """Validation refills only frames within ``context`` of a wanted sample: by definition,
    frame f is in a span iff some wanted frame lies within ``context`` of it."""
    from rankfill.fill import _local_spans

    want = np.zeros((len(rows), 3), dtype=bool)
    want[:, 1] = rows
    inside = np.zeros(len(rows), dtype=bool)
    for a, b in _local_spans(want, context):
        assert not inside[a:b].any()  # disjoint
        inside[a:b] = True
    wanted = np.flatnonzero(rows)
    expect = [
        bool(wanted.size) and bool(np.abs(wanted - f).min() <= context) for f in range(len(rows))
    ]
    np.testing.assert_array_equal(inside, expect)


def test_validation_of_a_long_take_is_local_to_its_gaps() -> None:
    """A gap's prediction comes from the frames around it: a very different motion far away in
    the take (beyond the validation context) does not change it (whole-take refills would:
    local PCA learns from frames spread over the whole take)."""
    seconds = 5.0  # rankfill.fill.VALIDATION_CONTEXT_SECONDS

    near = _smooth(2400, 8, seed=1)  # the gap and its hidden runs, with 5 s either side
    near[500:560, 2] = np.nan
    far_frames = int(3 * seconds * 120)
    a = np.concatenate([near, _smooth(far_frames, 8, seed=5)])
    b = np.concatenate([near, 3.0 * _smooth(far_frames, 8, seed=9)])
    preds = []
    for pos in (a, b):
        rep = rankfill.fill(_motion(pos), "pca", max_error=None, constraints="none").fill_report
        (gap,) = rep.gaps
        preds.append(gap.predicted_rmse_mm)
    assert preds[0] is not None and preds[0] == pytest.approx(preds[1], rel=1e-9)


def test_runs_shorter_than_the_gap_believe_only_an_exact_model() -> None:
    """On runs shorter than the gap a model replaces the method only when it reproduced every
    run exactly (a rigid cluster): winning short runs is no promise on a longer gap."""
    from rankfill.fill import RIGID_MARGIN, _clearly_better

    variants = {"constrained": ([None], [[10.0, 12.0]]), "rigid": ([None], [[1.0, 2.0]])}
    assert _clearly_better(variants, "rigid", "constrained", 0, RIGID_MARGIN)
    assert not _clearly_better(variants, "rigid", "constrained", 0, RIGID_MARGIN, exact_only=True)
    variants["rigid"] = ([None], [[0.0, 0.01]])
    assert _clearly_better(variants, "rigid", "constrained", 0, RIGID_MARGIN, exact_only=True)


def test_rigid_model_must_win_every_hidden_run_of_the_gap() -> None:
    """A lower geometric mean is not enough: one hidden run where the rigid model is worse
    keeps the method (the looser rule made 14 of 51 peer cases worse)."""
    from rankfill.fill import RIGID_MARGIN, RUN_MARGIN, _clearly_better

    def _rigid_wins(v: dict, pick: str, k: int) -> bool:
        return _clearly_better(v, "rigid", pick, k, RIGID_MARGIN)

    method = [10.0, 10.0, 10.0, 10.0]
    clear = [1.0, 2.0, 3.0, 4.0]
    one_loss = [1.0, 1.0, 1.0, 12.0]  # geometric mean 1.86 < 0.5 x 10, but loses run 4
    assert np.exp(np.mean(np.log(one_loss))) < RIGID_MARGIN * 10
    variants = {"constrained": ([None], [method]), "rigid": ([None], [clear])}
    assert _rigid_wins(variants, "constrained", 0)
    variants["rigid"] = ([None], [one_loss])
    assert not _rigid_wins(variants, "constrained", 0)
    # A tie on one run (0.9 x) and disasters of the method on the others: the geometric mean
    # says 0.3 x, but the model is not clearly better (c_rolling_on_85_02: a toe, 19 mm
    # against 14.5 on the real gap).
    tie = [9.0, 1.0, 1.0, 1.0]
    assert np.exp(np.mean(np.log(tie))) < RIGID_MARGIN * 10 and tie[0] > RUN_MARGIN * 10
    variants["rigid"] = ([None], [tie])
    assert not _rigid_wins(variants, "constrained", 0)
    variants["rigid"] = ([None], [[0.4, 0.3, 0.2, 0.45]])
    assert _rigid_wins(variants, "constrained", 0)
    variants["rigid"] = ([None], [[1.0]])  # a single run is not enough
    variants["constrained"] = ([None], [[10.0]])
    assert not _rigid_wins(variants, "constrained", 0)


def _lone_marker_take() -> tuple[Motion, np.ndarray]:
    """Eight markers moving together with long gaps (the other markers explain them), and one
    marker moving on its own with a short gap (only its own past and future do)."""
    rng = np.random.default_rng(0)
    t = np.arange(800) / 100.0
    path = np.stack([200 * np.sin(1.7 * t), 150 * np.cos(1.5 * t), 50 * np.sin(1.3 * t)], axis=1)
    pos = rng.normal(scale=300, size=(8, 3))[None] + path[:, None, :]
    pos += rng.normal(scale=20, size=(1, 8, 3)) * np.sin(1.3 * t)[:, None, None]
    lone = np.stack(
        [400 + 80 * np.sin(0.9 * t + 1), 100 * np.cos(0.7 * t), 60 * np.sin(1.1 * t)], axis=1
    )
    pos = np.concatenate([pos, lone[:, None, :]], axis=1)
    truth = pos.copy()
    pos[300:312, 8] = np.nan
    for p, a in [(1, 100), (3, 250), (5, 420), (6, 600), (2, 500)]:
        pos[a : a + 120, p] = np.nan
    return Motion(pos, [f"m{i}" for i in range(9)], 100.0, units="mm"), truth


def test_a_gap_its_hidden_runs_say_interpolation_fills_gets_pchip(monkeypatch) -> None:
    """auto picks local PCA for the take (its long gaps need the other markers); the lone
    marker's short gap is better interpolated over time on every one of its hidden runs, and is
    filled so, with the report saying it."""
    import importlib

    fill_module = importlib.import_module("rankfill.fill")  # the module, not the function
    motion, truth = _lone_marker_take()
    out = rankfill.fill(motion, max_error=None)
    lone = next(g for g in out.fill_report.gaps if g.point == "m8")
    others = [g for g in out.fill_report.gaps if g.point != "m8"]
    assert lone.method == "pchip" and all("pca" in g.method for g in others)
    err = np.linalg.norm(out.positions[300:312, 8] - truth[300:312, 8], axis=1)
    monkeypatch.setattr(fill_module, "PCHIP_MARGIN", 0.0)  # the alternative switched off
    without = rankfill.fill(motion, max_error=None)
    err_without = np.linalg.norm(without.positions[300:312, 8] - truth[300:312, 8], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.5 * np.sqrt(np.mean(err_without**2))


def test_interpolation_over_time_never_takes_a_long_gap(monkeypatch: pytest.MonkeyPatch) -> None:
    """PCHIP replaces the method on a gap its runs clearly favour only when the gap lasts at
    most PCHIP_MAX_SECONDS: across a longer one it guesses what the body did."""
    import importlib

    fill_module = importlib.import_module("rankfill.fill")
    walk = rankfill.data.load_cmu_07_01(units="mm")
    rate = walk.frame_rate
    j = walk.point_names.index("rtibia")
    gapped = walk.copy()
    short = int(0.5 * rate)
    long = int(fill_module.PCHIP_MAX_SECONDS * rate) + 10
    gapped.positions[20 : 20 + short, j] = np.nan
    gapped.positions[150 : 150 + long, j] = np.nan
    monkeypatch.setattr(fill_module, "_clearly_better", lambda v, alt, *a, **k: alt == "pchip")
    out = rankfill.fill(gapped, max_error=None)
    methods = {g.start: g.method for g in out.fill_report.gaps if g.point_index == j}
    assert methods[20] == "pchip" and methods[150] != "pchip"


def test_a_gap_prediction_is_tempered_by_the_other_models_fills_of_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A gap's predicted error, where its hidden runs predict more than 0.05 mm, is their
    prediction ``p`` tempered by how far the fills of the gap by the rigid-body, segment and
    PCA models (each as ``fill(method=..., validation_rounds=0)`` gives it) lie from its own:
    ``p ** 0.3 * (0.7 * d) ** 0.7``, ``d`` the geometric mean of their RMS distances, the
    model it was filled by left out."""
    import importlib

    fm = importlib.import_module("rankfill.fill")
    m = rankfill.data.load_sample_c3d()
    # (The first pass's predictions: the second one's are tested on their own below.)
    out = rankfill.fill(m, max_error=None, second_pass=False)
    monkeypatch.setattr(fm, "DISAGREEMENT_WEIGHT", 0.0)
    runs = rankfill.fill(m, max_error=None, second_pass=False)
    monkeypatch.undo()
    refs = {
        name: rankfill.fill(m, method=name, validation_rounds=0, max_error=None).positions
        for name in ("rigid", "segment", "pca")
    }
    checked = 0
    for g, r in zip(out.fill_report.gaps, runs.fill_report.gaps, strict=True):
        assert (g.point, g.start, g.method) == (r.point, r.start, r.method)
        if not g.filled or r.predicted_rmse_mm is None or r.predicted_rmse_mm <= 0.05:
            assert g.predicted_rmse_mm == r.predicted_rmse_mm
            continue
        own = out.positions[g.start : g.stop, g.point_index]
        dist = []
        for name, pos in refs.items():
            theirs = pos[g.start : g.stop, g.point_index]
            if name != g.method and np.isfinite(theirs).all():
                dist.append(np.sqrt(np.mean(np.sum((theirs - own) ** 2, axis=1))))
        spread = float(np.exp(np.mean(np.log(dist))))
        expected = r.predicted_rmse_mm**0.3 * (0.7 * spread) ** 0.7
        assert g.predicted_rmse_mm == pytest.approx(expected, rel=1e-9)
        checked += 1
    assert checked >= 10


def test_fill_tells_a_solver_that_takes_units_those_of_the_motion(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The PCA's distance weights are in mm (200 mm): a take in metres must reach it with
    ``units="m"`` (it got the default "mm", and filled the bundled Vicon trial 420 mm off the
    same take in mm); a solver without the option gets none; a caller's own value is kept."""
    import importlib

    fm = importlib.import_module("rankfill.fill")
    seen: list[tuple[str, object]] = []
    real = fm.complete

    def spy(matrix, mask, method, **opts):  # type: ignore[no-untyped-def]
        seen.append((method, opts.get("units", "-")))
        return real(matrix, mask, method=method, **opts)

    monkeypatch.setattr(fm, "complete", spy)
    m = load_sample_c3d().to_units("m")
    for method in ("pca", "linear"):
        seen.clear()
        rankfill.fill(m, method=method, validation_rounds=0, max_error=None)
        assert seen and {u for _, u in seen} == {"m" if method == "pca" else "-"}
    seen.clear()
    rankfill.fill(m, method="pca", validation_rounds=0, max_error=None, units="mm")
    assert {u for _, u in seen} == {"mm"}


def test_the_second_pass_refills_overlapping_gaps_with_the_others_at_their_first_fill() -> None:
    """Its definition through the public API: a gap that another point's gap overlaps in time
    is filled again (``fill(second_pass=False)`` of the take with every other gap at its first
    fill, as measured samples); where that predicts less error than the first fill, the gap
    takes the mean of the two fills and keeps its prediction, or, where the second predicts
    less than half the first's, the second fill, predicted as its runs with the
    overlapping gap's prediction added in quadrature, at most the first's. Gaps that overlap
    no other point's are left alone."""
    serve = load_tennis_serve()[0].to_units("mm")
    whole = ~np.isnan(serve.positions[100:500]).any(axis=(0, 2))
    names = [n for n, ok in zip(serve.point_names, whole, strict=True) if ok]
    pos = serve.positions[100:500][:, whole].copy()  # no gaps but those cut here
    cuts = {"Derrick:LKNE": (150, 230), "Derrick:LTHI": (180, 262), "Derrick:RELB": (20, 60)}
    for name, (a, b) in cuts.items():
        pos[a:b, names.index(name)] = np.nan
    m = rankfill.Motion(pos, names, serve.frame_rate, units="mm")
    first = rankfill.fill(m, max_error=None, second_pass=False)
    out = rankfill.fill(m, max_error=None)
    by = {g.point: g for g in first.fill_report.gaps if g.filled}
    changed = 0
    for g in out.fill_report.gaps:
        if not g.filled:
            continue
        p, rows = g.point_index, slice(g.start, g.stop)
        g1 = by[g.point]
        if g.point == "Derrick:RELB":
            np.testing.assert_array_equal(out.positions[rows, p], first.positions[rows, p])
            assert g.predicted_rmse_mm == g1.predicted_rmse_mm and g.method == g1.method
            continue
        given = first.positions.copy()
        given[rows, p] = np.nan
        again = rankfill.fill(
            m.replace(positions=given), max_error=None, max_edge_gap=None, second_pass=False
        )
        (g2,) = [h for h in again.fill_report.gaps if h.point_index == p]
        p1, p2 = g1.predicted_rmse_mm, g2.predicted_rmse_mm
        assert p1 is not None and p2 is not None
        one, two = first.positions[rows, p], again.positions[rows, p]
        if not p2 < p1:
            np.testing.assert_array_equal(out.positions[rows, p], one)
            continue
        expected = two if p2 < 0.5 * p1 else 0.5 * (one + two)
        np.testing.assert_allclose(out.positions[rows, p], expected, rtol=0, atol=1e-9)
        other = by["Derrick:LTHI" if g.point == "Derrick:LKNE" else "Derrick:LKNE"]
        assert other.predicted_rmse_mm is not None
        pred = p1 if p2 >= 0.5 * p1 else min(p1, float(np.hypot(p2, other.predicted_rmse_mm)))
        assert g.predicted_rmse_mm == pytest.approx(pred, rel=1e-12)
        assert "second pass" in g.method
        changed += 1
    assert changed >= 1
    # Every sample the first pass filled is filled, measured samples unchanged.
    assert np.array_equal(np.isnan(out.positions), np.isnan(first.positions))
    seen = ~np.isnan(pos)
    np.testing.assert_array_equal(out.positions[seen], pos[seen])


def test_the_second_pass_is_skipped_above_its_budget_and_says_so(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Its refill calls are bounded (calls x frames x points): above the bound the fill is the
    first pass's, bit for bit, and the report says why; below it, what it did."""
    import importlib

    fm = importlib.import_module("rankfill.fill")
    serve = load_tennis_serve()[0].to_units("mm")
    pos = serve.positions[:300].copy()
    pos[100:160, 5] = np.nan
    pos[120:180, 6] = np.nan
    m = rankfill.Motion(pos, list(serve.point_names), serve.frame_rate, units="mm")
    ran = rankfill.fill(m, max_error=None).fill_report
    assert ran is not None and ran.second_pass["gaps"] >= 2 and "skipped" not in ran.second_pass
    assert ran.as_dict()["second_pass"] == ran.second_pass
    monkeypatch.setattr(fm, "SECOND_PASS_MAX_SAMPLES", 0)
    out = rankfill.fill(m, max_error=None)
    plain = rankfill.fill(m, max_error=None, second_pass=False)
    np.testing.assert_array_equal(out.positions, plain.positions)
    assert (
        out.fill_report is not None and "above 0 samples" in out.fill_report.second_pass["skipped"]
    )
    assert [g.method for g in out.fill_report.gaps] == [g.method for g in plain.fill_report.gaps]


@pytest.mark.parametrize(
    "bad",
    [
        {"max_gap": "1"},
        {"max_error": "50"},
        {"seed": None},
        {"seed": 1.5},
        {"frames": 5},
        {"points": "C7"},
        {"validation_rounds": "1"},
    ],
)
def test_fill_refuses_keyword_values_it_cannot_use_by_name(bad: dict[str, object]) -> None:
    m = load_sample_c3d()
    with pytest.raises(InputError, match=next(iter(bad))):
        rankfill.fill(m, **bad)  # type: ignore[arg-type]


def test_fill_refuses_an_unknown_option_even_with_nothing_to_fill() -> None:
    # The solver is never called on a complete take, or with every gap left out: the option
    # was accepted there and refused on the first take with gaps.
    walk = rankfill.read(rankfill.data.CMU_07_01_AMC)
    assert not walk.missing.any()
    gait = load_sample_c3d()
    for motion, kwargs in (
        (walk, {}),
        (gait, {"exclude": list(gait.point_names)}),
        (gait, {"frames": (1, 2)}),
    ):
        for method in ("auto", "pchip"):
            with pytest.raises(InputError, match="bogus_opt"):
                rankfill.fill(motion, method=method, bogus_opt=3, **kwargs)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="ranks"):
        rankfill.fill(walk, ranks=[-1])


def test_second_pass_says_why_it_did_not_run() -> None:
    m = load_sample_c3d()
    assert rankfill.fill(m, second_pass=False).fill_report.second_pass == {
        "skipped": "second_pass=False"
    }
    assert "pchip" in rankfill.fill(m, method="pchip").fill_report.second_pass["skipped"]


def _serve_with_overlapping_gaps() -> rankfill.Motion:
    serve = load_tennis_serve()[0].to_units("mm")
    whole = ~np.isnan(serve.positions[100:500]).any(axis=(0, 2))
    names = [n for n, ok in zip(serve.point_names, whole, strict=True) if ok]
    pos = serve.positions[100:500][:, whole].copy()
    for name, (a, b) in {"Derrick:LKNE": (150, 230), "Derrick:LTHI": (180, 262)}.items():
        pos[a:b, names.index(name)] = np.nan
    return rankfill.Motion(pos, names, serve.frame_rate, units="mm")


def test_max_error_judges_a_second_fill_on_the_first_fills_prediction_too() -> None:
    # The second fill's runs take the other gaps' first fills for measurements: its
    # prediction is optimistic where neighbours are missing together, and lowered below the
    # limit it wrote gaps 68-185 mm off (an audit; a whole head missing on numediart 85_02:
    # 36.5 mm predicted, 110 by the first fill, 185 actual).
    m = _serve_with_overlapping_gaps()
    every = {g.point: g for g in rankfill.fill(m, max_error=None).fill_report.gaps}
    thigh, knee = every["Derrick:LTHI"], every["Derrick:LKNE"]
    assert thigh.second_pass == "second" and thigh.first_pass_predicted_rmse_mm is not None
    first, after = thigh.first_pass_predicted_rmse_mm, thigh.predicted_rmse_mm
    assert after is not None and after < first
    limit = 0.5 * (first + after)
    assert knee.predicted_rmse_mm is not None and knee.predicted_rmse_mm < limit
    out = rankfill.fill(m, max_error=limit)
    by_point = {g.point: g for g in out.fill_report.gaps}
    assert not by_point["Derrick:LTHI"].filled
    assert "first fill" in (by_point["Derrick:LTHI"].reason or "")
    assert np.isnan(out.positions[180:262, m.point_names.index("Derrick:LTHI")]).all()
    assert by_point["Derrick:LKNE"].filled
    assert by_point["Derrick:LTHI"].as_dict()["first_pass_predicted_rmse_mm"] == first


def test_a_head_missing_whole_is_predicted_within_twice_its_error() -> None:
    """Four head markers hidden together: each second fill leans on the other three's first
    fills. With half their predicted error in quadrature the predictions were 2.1-2.9 x below
    the actual errors (an audit found the same on numediart's 85_02 and 135_02); with all of
    it, 1.3-1.5 x."""
    take = load_tennis_serve()[1]
    head = ["Derrick:LFHD", "Derrick:RFHD", "Derrick:LBHD", "Derrick:RBHD"]
    pos = take.positions.copy()
    for k, name in enumerate(head):
        pos[300 + 5 * k : 420 - 3 * k, take.point_names.index(name)] = np.nan
    out = rankfill.fill(take.replace(positions=pos), max_error=None)
    seconds = 0
    for gap in out.fill_report.gaps:
        if gap.point not in head:
            continue
        rows = slice(gap.start, gap.stop)
        error = take.positions[rows, gap.point_index] - out.positions[rows, gap.point_index]
        actual = float(np.sqrt(np.mean(np.sum(error**2, axis=1)))) * 1000
        assert gap.predicted_rmse_mm is not None
        assert 0.5 < actual / gap.predicted_rmse_mm < 2.0, (gap.point, actual, gap)
        seconds += gap.second_pass == "second"
    assert seconds >= 2  # the refill was taken, and its prediction is what was checked


def test_the_second_pass_learns_the_takes_distances_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """Its refills hold the distances learned from the measured samples: the other gaps' first
    fills are not measurements of a marker's distances (and each call learned them again: 13
    of a Plug-in Gait take's 14 s went to 50 refills)."""
    import importlib

    cm = importlib.import_module("rankfill.constraints")
    calls: list[int] = []
    real = cm.learn_distances

    def counted(*args: object, **kwargs: object) -> object:
        calls.append(1)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(cm, "learn_distances", counted)
    out = rankfill.fill(_serve_with_overlapping_gaps(), max_error=None)
    assert out.fill_report is not None and out.fill_report.second_pass["calls"] >= 2
    assert len(calls) == 1


def test_the_second_pass_refills_the_gaps_of_largest_predicted_error_within_its_calls(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Beyond SECOND_PASS_MAX_CALLS refill calls the gaps of smaller predicted error keep
    their first fill, and the report says how many."""
    import importlib

    fm = importlib.import_module("rankfill.fill")
    m = _serve_with_overlapping_gaps()
    first = rankfill.fill(m, max_error=None, second_pass=False)
    assert first.fill_report is not None
    by_error = sorted(first.fill_report.gaps, key=lambda g: -(g.predicted_rmse_mm or 0.0))
    monkeypatch.setattr(fm, "SECOND_PASS_MAX_CALLS", 1)
    out = rankfill.fill(m, max_error=None)
    assert out.fill_report is not None
    assert out.fill_report.second_pass["calls"] == 1
    assert out.fill_report.second_pass["not_refilled"].startswith("1 gaps of smaller")
    small = by_error[-1]
    rows, p = slice(small.start, small.stop), small.point_index
    np.testing.assert_array_equal(out.positions[rows, p], first.positions[rows, p])
    big = by_error[0]
    (after,) = [g for g in out.fill_report.gaps if g.point_index == big.point_index]
    assert "second pass" in after.method


def test_a_rigid_second_fill_counts_the_errors_of_its_own_donors_only() -> None:
    """A gap refilled by the rigid-body model from a marker that was itself filled carries
    that marker's error, and not that of every gap overlapping it in time (a far toe's): its
    prediction counts the donors' predictions only (on the calibration bench Spearman 0.950 ->
    0.962, the fills unchanged)."""
    import importlib

    fm = importlib.import_module("rankfill.fill")
    m = load_cmu_07_01("mm").replace(skeleton=None)
    pos = m.positions.copy()
    cuts = {"lfingers": (120, 170), "lhand": (110, 160), "rtoes": (100, 200)}
    for name, (a, b) in cuts.items():
        pos[a:b, m.point_names.index(name)] = np.nan
    cut = m.replace(positions=pos)
    first = rankfill.fill(cut, max_error=None, second_pass=False)
    out = rankfill.fill(cut, max_error=None).fill_report
    assert first.fill_report is not None and out is not None
    p1 = {g.point: g.predicted_rmse_mm for g in first.fill_report.gaps}
    (fingers,) = [g for g in out.gaps if g.point == "lfingers"]
    assert fingers.method == "second pass: rigid"
    given = first.positions.copy()  # what the second pass refills the fingers from
    given[120:170, m.point_names.index("lfingers")] = np.nan
    donors = fm._model_donors(given, fingers, "rigid")
    assert donors is not None and m.point_names.index("lhand") in donors
    assert m.point_names.index("rtoes") not in donors
    assert fm._model_donors(given, fingers, "auto (pca-0.5)") is None
    hand, toes, own = p1["lhand"], p1["rtoes"], p1["lfingers"]
    assert hand is not None and toes is not None and own is not None
    # Every overlapping gap counted (40 frames of the hand's, 50 of the toes'):
    theirs = np.sqrt((40 * hand**2 + 50 * toes**2) / 90)
    assert fingers.predicted_rmse_mm is not None
    assert fingers.predicted_rmse_mm < min(own, 0.5 * theirs)
    assert fingers.predicted_rmse_mm >= 0.5 * hand - 1e-12


def test_unfilled_samples_do_not_count_earlier_fills_given_back() -> None:
    """A run of an earlier fill's samples and missing ones is one gap; left missing (here an
    extrapolation of 2 s), the earlier fill's samples are given back, and were counted in
    n_unfilled_samples all the same (an audit: 03_rolling, 25536 against 25534 missing)."""
    pos = _smooth(480, 6)
    pos[242:, 0] = np.nan
    filled = np.zeros(pos.shape[:2], dtype=bool)
    filled[240:242, 0] = True  # an earlier tool's interpolation, at the edge of the gap
    out = rankfill.fill(_motion(pos).replace(filled=filled))
    rep = out.fill_report.as_dict()
    assert [u["start"] for u in rep["unfilled"]] == [240]
    assert rep["n_unfilled_samples"] == int(out.missing.sum()) == 480 - 242
    np.testing.assert_array_equal(out.positions[240:242, 0], pos[240:242, 0])
