"""Behaviour of ``auto`` and ``fill`` that a regression would change, through the public API.

Each test guards one property that a deliberate mutation of the code once survived: averaging
of validated models in ``auto``, the bridge (the model's error on the observed samples carried
across each gap), the linear ramp that blends overlapping fill windows, and the exact
``max_gap`` limit. The data is synthetic: a rank-3 motion of 10 markers, smooth in time, plus a
slow per-coordinate wiggle that no low-rank model of the markers can represent.
"""

from __future__ import annotations

import numpy as np
import pytest

import rankfill
from rankfill import Motion, data

GAPS = [(1, 50, 90), (3, 120, 170), (5, 200, 260), (7, 300, 330), (2, 150, 185)]


def _motion(n_frames: int = 400, seed: int = 0, wiggle: float = 3.0, rate: float = 100.0) -> Motion:
    rng = np.random.default_rng(seed)
    n_points = 10
    t = np.arange(n_frames) / 100.0
    base = np.stack([np.sin(2 * np.pi * f * t + p) for f, p in [(0.5, 0), (1.1, 1), (0.7, 2)]])
    loadings = rng.normal(scale=60, size=(3 * n_points, 3))
    offsets = rng.normal(scale=400, size=(3 * n_points, 1))
    freq = rng.uniform(0.2, 0.6, size=(3 * n_points, 1))
    phase = rng.uniform(0, 6, size=(3 * n_points, 1))
    m = loadings @ base + offsets + wiggle * np.sin(2 * np.pi * freq * t + phase)
    pos = m.reshape(n_points, 3, n_frames).transpose(2, 0, 1)
    return Motion(pos, [f"m{i}" for i in range(n_points)], rate, units="mm")


def _point_gaps(motion: Motion) -> Motion:
    pos = motion.positions.copy()
    for p, a, b in GAPS:
        pos[a:b, p] = np.nan
    return motion.replace(positions=pos)


def _rmse(est: np.ndarray, truth: np.ndarray, where: np.ndarray) -> float:
    return float(np.sqrt(np.mean((est - truth)[where] ** 2)))


@pytest.mark.parametrize("seed", [4])
def test_auto_averages_models_when_validation_says_so(seed: int) -> None:
    """Here the hidden-sample validation averages several models: the average has clearly less
    error than the single best model (``max_models=1``)."""
    motion = _motion(seed=seed)
    truth = motion.to_matrix()
    given = _point_gaps(motion).to_matrix()
    gap = np.isnan(given)
    averaged = rankfill.complete(given, method="auto").matrix
    single = rankfill.complete(given, method="auto", max_models=1).matrix
    assert _rmse(averaged, truth, gap) < 0.75 * _rmse(single, truth, gap)


@pytest.mark.parametrize("seed", [2, 5])
def test_auto_beats_pchip_on_marker_gaps(seed: int) -> None:
    """Whole markers missing: the bridged local PCA uses the other markers; without its bridge
    (the fill then misses the measured trajectory at the gap ends) validation falls back to
    PCHIP alone."""
    motion = _motion(seed=seed)
    truth = motion.to_matrix()
    given = _point_gaps(motion).to_matrix()
    gap = np.isnan(given)
    auto = rankfill.complete(given, method="auto").matrix
    pchip = rankfill.complete(given, method="pchip").matrix
    assert _rmse(auto, truth, gap) < 0.7 * _rmse(pchip, truth, gap)


def test_auto_bridges_the_low_rank_model_on_scattered_entries() -> None:
    """Scattered entries: the low-rank projection misses the per-coordinate wiggle; the bridge
    interpolates that error from the neighbouring observed samples. Bridged, auto is several
    times better than linear interpolation; plain low rank is not."""
    motion = _motion(seed=0, wiggle=15.0)
    truth = motion.to_matrix()
    gap = np.random.default_rng(0).random(truth.shape) < 0.3
    given = np.where(gap, np.nan, truth)
    auto = rankfill.complete(given, method="auto").matrix
    linear = rankfill.complete(given, method="linear").matrix
    assert _rmse(auto, truth, gap) < 0.5 * _rmse(linear, truth, gap)


@pytest.mark.parametrize(("method", "options"), [("lowrank", {"rank": 2}), ("tsvd", {"rank": 2})])
def test_fill_windows_join_without_a_jump(method: str, options: dict[str, int]) -> None:
    """A gap crossing window joins, filled by a model fitted per window (the windows disagree):
    the ramp hands one window over to the next smoothly, so no step of the filled trajectory
    inside the gap stands out. Flat weights would jump where an overlap starts or ends."""
    motion = _motion(n_frames=600, seed=1, wiggle=15.0)
    pos = motion.positions.copy()
    a, b = 100, 260  # windows of 200 frames overlapping by 60: joins at 135 and 195
    pos[a:b, 1] = np.nan
    pos[300:480, 4] = np.nan
    # max_error=None: the windows are under test here, not which gaps the default refuses.
    out = rankfill.fill(
        motion.replace(positions=pos),
        method,
        window_frames=200,
        overlap_frames=60,
        max_error=None,
        **options,
    )
    assert len(out.fill_report.solver) > 1  # really solved in windows
    steps = np.linalg.norm(np.diff(out.positions[a + 3 : b - 3, 1], axis=0), axis=1)
    assert steps.max() < 5 * np.median(steps)


@pytest.mark.parametrize(("rate", "max_gap", "frames"), [(100.0, 0.25, 25), (120.0, 0.1, 12)])
def test_max_gap_is_exact_to_the_frame(rate: float, max_gap: float, frames: int) -> None:
    """A gap of exactly ``max_gap`` seconds is filled; one frame longer is left missing."""
    motion = _motion(seed=3, rate=rate)
    pos = motion.positions.copy()
    pos[50 : 50 + frames, 2] = np.nan  # max_gap long
    pos[200 : 200 + frames + 1, 6] = np.nan  # one frame longer
    out = rankfill.fill(motion.replace(positions=pos), "pchip", max_gap=max_gap)
    assert np.isfinite(out.positions[50 : 50 + frames, 2]).all()
    assert np.isnan(out.positions[200 : 200 + frames + 1, 6]).all()
    assert [u.point for u in out.fill_report.unfilled] == ["m6"]


def test_one_hidden_run_replaces_the_method_only_when_reproduced_exactly() -> None:
    """A model wins a gap on all of at least two distinct runs, or on one it reproduced to
    within EXACT_MM; one run ten times better is not enough (CMU 09_01: a "rigid" elbow)."""
    import sys

    import rankfill.fill  # noqa: F401

    fill_module = sys.modules["rankfill.fill"]
    better = fill_module._clearly_better

    def variants(mine: list[float], other: list[float]) -> dict:
        return {"constrained": ([None], [mine]), "rigid": ([None], [other])}

    assert better(variants([9.0], [0.0]), "rigid", "constrained", 0, 0.5)
    assert not better(variants([9.0], [0.9]), "rigid", "constrained", 0, 0.5)
    assert better(variants([9.0, 8.0], [0.9, 0.8]), "rigid", "constrained", 0, 0.5)
    assert not better(variants([9.0, 0.5], [0.9, 0.8]), "rigid", "constrained", 0, 0.5)


def test_points_labelled_alike_are_filled_each_as_itself() -> None:
    # A real C3D (btk's others_561xxa01_anonym.C3D) labels eight pairs of points alike. A gap
    # of the second of a pair must be filled in that point, never written over the first's
    # measured samples (which the fill once did, flagging them filled).
    base = data.load_tennis_serve()[1].to_units("mm")
    names = list(base.point_names)
    names[7] = names[3]
    pos = base.positions.copy()
    pos[300:340, 7] = np.nan
    motion = base.replace(positions=pos, point_names=names, filled=None)
    out = rankfill.fill(motion, max_error=None)
    measured = ~motion.missing
    np.testing.assert_array_equal(out.positions[measured], motion.positions[measured])
    assert not (out.filled & measured).any()
    assert out.filled[300:340, 7].all() and not out.filled[:, 3].any()
    (gap,) = out.fill_report.gaps
    assert (gap.point, gap.point_index, gap.start, gap.stop) == (names[3], 7, 300, 340)
    assert gap.as_dict()["point_index"] == 7
    # Left missing, the two are told apart by index too.
    pos[:, 3] = np.nan
    both = rankfill.fill(base.replace(positions=pos, point_names=names, filled=None))
    assert sorted(u.point_index for u in both.fill_report.unfilled) == [3]
    assert both.fill_report.as_dict()["unfilled"][0]["point_index"] == 3
    err = np.linalg.norm(out.positions[300:340, 7] - base.positions[300:340, 7], axis=1)
    assert err.max() < 50.0


def test_a_filled_file_filled_again_is_a_fixed_point() -> None:
    # Samples an earlier fill produced are not measurements: filling the result again fills
    # nothing more (a gap refused as too uncertain stays refused, though the neighbours it
    # is predicted from are filled now) and gives every earlier fill back as it was.
    gait = rankfill.read(data.SAMPLE_C3D)
    first = rankfill.fill(gait, max_error=3.0)
    left = {(u.point_index, u.start, u.stop) for u in first.fill_report.unfilled}
    assert left and first.fill_report.n_filled_samples > 0
    again = rankfill.fill(first, max_error=3.0)
    rep = again.fill_report
    assert rep.n_filled_samples == 0 and not any(g.filled for g in rep.gaps)
    assert {(u.point_index, u.start, u.stop) for u in rep.unfilled} == left
    assert np.array_equal(again.positions, first.positions, equal_nan=True)
    assert np.array_equal(again.filled, first.filled)
    assert rep.settings["earlier_filled_samples"] == int((first.filled & ~first.missing).sum())
    # Its second pass, as its gaps, counts the runs that held missing samples only.
    assert rep.second_pass.get("changed", 0) == 0
    for r in (first.fill_report, rep):
        passed = [g for g in r.gaps if g.second_pass is not None]
        passed = [g for g in passed if g.filled]
        assert r.second_pass.get("gaps", 0) == len(passed)
        assert r.second_pass.get("changed", 0) == sum(g.second_pass != "kept" for g in passed)
    # The same fills as from the measured samples alone, where the input marks some filled.
    measured = gait.replace(
        positions=np.where(gait.filled[..., None], np.nan, gait.positions),
        filled=np.zeros_like(gait.filled),
    )
    plain = rankfill.fill(measured, max_error=3.0)
    new = first.filled & gait.missing
    assert np.array_equal(new, plain.filled & gait.missing)
    assert np.allclose(first.positions[new], plain.positions[new])
    # A point marked filled wherever it is present (a C3D's virtual points, residual 0 in
    # every frame) is a point the file made that way: taken as measured, as unmarked.
    j = int(np.flatnonzero(~gait.missing.any(axis=0))[0])
    made = gait.filled.copy()
    made[:, j] = True
    virtual = rankfill.fill(gait.replace(filled=made), max_error=3.0)
    assert np.array_equal(virtual.positions, first.positions, equal_nan=True)
    assert virtual.filled[:, j].all()  # its marks are the file's: kept, as a plain write does
    assert np.array_equal(
        virtual.filled[:, np.arange(gait.n_points) != j],
        first.filled[:, np.arange(gait.n_points) != j],
    )
    assert virtual.fill_report.settings.get("earlier_filled_samples", 0) == int(
        (gait.filled & ~gait.missing).sum()
    )


def test_a_point_seen_for_a_fifth_of_the_take_is_filled_from_its_donors() -> None:
    # Nothing can be hidden to judge the models by (the gap is longer than four times every
    # stretch the point is seen for). Interpolation over time was the fallback: 0.8 s of the
    # serve's wrist marker guessed from its two ends. The hinge on its least varying donors
    # (the hand's other markers) is what such a gap gets now, and the matrix API's validated
    # average falls back to the local PCA.
    serve = rankfill.read(data.TENNIS_C3D).to_units("mm")
    seen = ~serve.missing.any(axis=1)
    a, b = np.flatnonzero(seen)[[0, -1]]
    take = serve.select_frames(int(a), int(b) + 1)
    truth = take.positions.copy()
    p = take.point_names.index("Derrick:RWRA")
    n = take.n_frames
    lo, hi = n // 10, n - n // 10
    holed = take.copy()
    holed.positions[lo:hi, p] = np.nan
    out = rankfill.fill(holed, max_error=None, max_edge_gap=None)
    gap = next(g for g in out.fill_report.gaps if g.point_index == p)
    assert gap.predicted_rmse_mm is None and gap.method == "segment"
    err = np.sqrt(np.mean(np.sum((out.positions[lo:hi, p] - truth[lo:hi, p]) ** 2, axis=1)))
    pchip = rankfill.complete(holed.to_matrix(), method="pchip").matrix
    x = rankfill.Motion.from_matrix(pchip, holed).positions
    err_pchip = np.sqrt(np.mean(np.sum((x[lo:hi, p] - truth[lo:hi, p]) ** 2, axis=1)))
    assert err < 0.1 * err_pchip, (err, err_pchip)
    res = rankfill.complete(holed.to_matrix(), method="auto", per_gap=False)
    assert res.info["chosen"] == ["pca-0.5"]
    # By default such a gap is left missing, with its reason.
    default = rankfill.fill(holed)
    assert default.missing[lo:hi, p].all()


def test_the_bridge_steps_past_glitches_before_a_gap(monkeypatch: pytest.MonkeyPatch) -> None:
    """A marker going out of view often gives a few erratic samples first. The bridge carries
    the reconstruction's error at the gap's ends into it; anchored on such a sample it carried
    the glitch (the Kinetics Toolkit serve: 42 mm against 8.7 mm unbridged). The anchor now
    moves outward past samples that break the error's course; a take without them is filled
    as before, to the bit."""
    from rankfill.solvers import _glitch
    from rankfill.solvers import pca as pca_module

    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    truth = walk.to_matrix()
    point, a, b = walk.point_names.index("lradius"), 150, 190
    gapped = truth.copy()
    gapped[3 * point : 3 * point + 3, a:b] = np.nan
    rng = np.random.default_rng(0)
    glitched = gapped.copy()
    glitched[3 * point : 3 * point + 3, a - 4 : a] += rng.normal(0.0, 60.0, (3, 4))

    def fill(m: np.ndarray, bridge: bool = True) -> np.ndarray:
        out = pca_module.pca(m, np.isfinite(m), weight_scale=200.0, bridge=bridge).matrix
        return np.asarray(out[3 * point : 3 * point + 3, a:b])

    def err(got: np.ndarray) -> float:
        return float(np.sqrt(np.mean((got - truth[3 * point : 3 * point + 3, a:b]) ** 2)))

    clean, steady = fill(gapped), fill(glitched)
    monkeypatch.setattr(_glitch, "FACTOR", np.inf)
    assert np.array_equal(fill(gapped), clean)
    anchored = fill(glitched)
    # The glitches also enter the training frames, so even unbridged the fill is worse than on
    # the clean take (3.4 against 0.2 mm); anchored on them, 17 mm; past them, 2.6 mm.
    assert err(anchored) > 3 * err(steady)
    assert err(steady) < err(fill(glitched, bridge=False))
