"""rankfill.denoise (motions) and rankfill.denoise_matrix (the paper's problem (2)-(3))."""

from __future__ import annotations

import numpy as np
import pytest

import rankfill
from rankfill import data
from rankfill.errors import InputError
from rankfill.motion import Motion


def _case(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    truth = rng.standard_normal((24, 3)) @ rng.standard_normal((3, 90))
    noisy_set = rng.random(truth.shape) < 0.5
    noisy = truth + np.where(noisy_set, rng.normal(0, 0.2, truth.shape), 0.0)
    return truth, noisy, noisy_set


def test_denoise_matrix_respects_confident_entries_and_boxes() -> None:
    truth, noisy, noisy_set = _case()
    res = rankfill.denoise_matrix(noisy, sigma_hat=0.4, confident=~noisy_set, max_iter=3000)
    assert isinstance(res, rankfill.CompletionResult)
    assert res.method == "svt-box"
    assert res.info["n_box"] == noisy_set.sum()
    d = res.matrix - noisy
    tol = 1e-3 * np.abs(noisy).max()
    assert np.abs(d[~noisy_set]).max() < 50 * tol
    assert (np.abs(d[noisy_set]) <= 0.4 + 50 * tol).all()
    assert res.info["kkt"]["max_violation"] == pytest.approx(
        max(np.abs(d[~noisy_set]).max(), (np.abs(d[noisy_set]) - 0.4).clip(0).max())
    )
    assert np.mean((res.matrix - truth) ** 2) < np.mean((noisy - truth) ** 2)


def test_denoise_motion_with_per_sample_mask_and_missing_samples() -> None:
    _truth, noisy, _ = _case(1)
    motion = Motion.from_matrix(noisy, Motion(np.zeros((90, 8, 3)), list("abcdefgh"), 100.0))
    positions = motion.positions.copy()
    positions[5, 2] = np.nan
    motion = motion.replace(positions=positions)
    confident = np.zeros((90, 8), dtype=bool)
    confident[:, :4] = True
    out = rankfill.denoise(
        motion, method="svt-box", sigma_hat=0.4, confident=confident, max_iter=2000
    )
    assert isinstance(out, Motion)
    # The gap stays a gap (the SVT iterate put long gaps near the origin): fill fills it.
    assert out.missing[5, 2] and out.missing.sum() == 1 and not out.filled.any()
    kept = np.abs(out.positions[:, :4] - motion.positions[:, :4])
    assert np.nanmax(kept) < 0.05
    assert out.report.method == "svt-box" and out.report.filled_samples == 0


def test_denoise_other_methods_and_bad_input() -> None:
    _truth, noisy, _noisy_set = _case(2)
    res = rankfill.denoise_matrix(noisy, method="tsvd", rank=3)
    assert res.rank == 3
    with pytest.raises(InputError):
        rankfill.denoise_matrix(noisy, sigma_hat=0.4, method="tsvd", rank=3)
    with pytest.raises(InputError):
        rankfill.denoise_matrix(noisy)  # svt-box needs sigma_hat
    with pytest.raises(InputError):
        rankfill.denoise_matrix(noisy, sigma_hat=0.4, confident=np.ones((2, 2), bool))
    with pytest.raises(InputError):
        rankfill.denoise_matrix(noisy, sigma_hat=-1.0)
    with pytest.raises(InputError, match="denoise_matrix"):
        rankfill.denoise(noisy)  # one return type: rankfill.denoise takes a Motion only


def _noisy_tennis(sigma_mm: float, seed: int = 0) -> tuple[Motion, Motion]:
    truth = rankfill.read(data.TENNIS_C3D).select_frames(0, 300)  # metres
    rng = np.random.default_rng(seed)
    noisy = truth.replace(
        positions=truth.positions + rng.normal(0, sigma_mm / 1000, truth.positions.shape)
    )
    return truth, noisy


def _rmse(a: Motion, b: Motion) -> float:
    d = (a.positions - b.positions)[~a.missing & ~b.missing]
    return float(np.sqrt(np.mean(d**2)))


def test_denoise_auto_on_a_motion_estimates_the_noise_and_helps() -> None:
    truth, noisy = _noisy_tennis(3.0)
    out = rankfill.denoise(noisy)
    rep = out.report
    assert isinstance(rep, rankfill.DenoiseReport) and rep.method == "auto"
    assert rep.noise_level_mm == pytest.approx(3.0, rel=0.15)
    assert _rmse(out, truth) < 0.8 * _rmse(noisy, truth)
    assert out.units == "m" and out.frame_rate == noisy.frame_rate
    # A noise level in mm on a file in metres means the same thing as in the file's units.
    same = rankfill.denoise(noisy, sigma_mm=3.0)
    assert np.allclose(same.positions, rankfill.denoise(noisy, sigma=0.003).positions)
    assert rep.rms_change_mm <= 2.0 * rep.noise_level_mm * 1.2


def test_data_rounded_to_a_grid_has_the_grids_noise_level() -> None:
    """Rounding to 1 mm errs by up to half a millimetre, uniformly: 1 / sqrt(12) = 0.289 mm of
    noise. On slow movement sampled fast most differences of rounded data are 0, and their
    median put the noise at 3e-4 mm, so the denoiser left the steps in (an audit: every such
    take it tried)."""
    from scipy.interpolate import CubicSpline

    from rankfill.solvers.filters import noise_level

    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    frames = np.arange(walk.n_frames)
    fine = np.linspace(0, walk.n_frames - 1, 4 * (walk.n_frames - 1) + 1)
    slow = CubicSpline(frames, walk.positions, axis=0)(fine)  # the walk at 480 Hz
    truth = Motion(slow, walk.point_names, 4 * walk.frame_rate, "mm")
    rounded = truth.replace(positions=np.round(slow))
    levels = noise_level(rounded.to_matrix())
    assert np.median(levels) == pytest.approx(1 / np.sqrt(12), rel=0.05)
    # ... and no floor on float data, whose smallest gaps lie on no grid
    assert np.median(noise_level(truth.to_matrix())) < 0.01
    out = rankfill.denoise(rounded)
    assert out.report.noise_level_mm == pytest.approx(0.289, rel=0.1)
    # measured 0.139 mm against the rounded data's 0.288 (0.236 before)
    assert _rmse(out, truth) < 0.6 * _rmse(rounded, truth)


def test_clean_fast_motion_is_not_taken_for_noise() -> None:
    """A walk that is exact (forward kinematics) has no noise; at a low frame rate its fast
    movements look like noise to the differences over time, and the denoiser moved it (an
    audit: runs at 20-33 Hz moved by up to 9.9 mm). Its bones' lengths do not move: the
    distances to rigid partners bound each point's noise."""
    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    for step in (1, 4):  # 120 Hz and 30 Hz
        x = walk.positions[::step]
        clean = Motion(x, walk.point_names, walk.frame_rate / step, "mm")
        out = rankfill.denoise(clean)
        # measured before: 0.056 / 1.67 mm at 120 Hz, 0.437 / 6.56 mm at 30 Hz
        assert out.report.rms_change_mm < 1e-3 and out.report.max_change < 1e-2
        # ... and white noise on the same take is still measured as such (1.25 mm, 1.31 before)
        noisy = clean.replace(positions=x + np.random.default_rng(step).normal(0, 1, x.shape))
        out = rankfill.denoise(noisy)
        assert out.report.noise_level_mm == pytest.approx(1.0, rel=0.35)
        assert _rmse(out, clean) < 0.9 * _rmse(noisy, clean)


def test_a_point_listed_twice_is_denoised_like_the_others() -> None:
    """A copy (the same trajectory, or shifted by a constant) shares its point's noise, which
    cancels in their distance: taken as a rigid partner it bounded both at 1e-3 mm and left
    them noisy (an audit)."""
    truth, noisy = _noisy_tennis(1.0, seed=6)
    for shift in (0.0, 0.05):  # metres
        pos = np.concatenate([noisy.positions, noisy.positions[:, :1] + shift], axis=1)
        names = [*noisy.point_names, "copy"]
        out = rankfill.denoise(noisy.replace(positions=pos, point_names=names))
        assert out.report.noise_level_per_point["copy"] * 1000 == pytest.approx(1.0, rel=0.2)
        err = out.positions[:, -1] - shift - truth.positions[:, 0]
        before = noisy.positions[:, 0] - truth.positions[:, 0]
        assert np.sqrt(np.mean(err**2)) < 0.7 * np.sqrt(np.mean(before**2))


def test_a_noisy_point_among_clean_partners_keeps_its_level() -> None:
    """The distance bound holds a point to the noise of its distances, which carry its own
    noise whatever its partners': a point with 5 mm among points with 0.5 mm keeps 5 mm."""
    truth, noisy = _noisy_tennis(0.5, seed=4)
    pos = noisy.positions.copy()
    rng = np.random.default_rng(5)
    pos[:, 7] = truth.positions[:, 7] + rng.normal(0, 0.005, pos[:, 7].shape)
    out = rankfill.denoise(noisy.replace(positions=pos))
    levels = out.report.noise_level_per_point
    name = noisy.point_names[7]
    assert levels[name] * 1000 == pytest.approx(5.0, rel=0.15)


def test_the_report_keeps_each_points_noise_level_and_the_guards_bound() -> None:
    truth, noisy = _noisy_tennis(1.0, seed=2)
    names = list(noisy.point_names)
    names[5] = names[2]  # a label used twice (c3d.org's sample28 has four such)
    pos = noisy.positions.copy()
    pos[:, 5] = truth.positions[:, 5]  # a point without noise beside its namesake with 1 mm
    twice = noisy.replace(positions=pos, point_names=names)
    out = rankfill.denoise(twice)
    levels = out.report.noise_level_per_point
    to_mm = rankfill.units.conversion_factor(twice.units, "mm")
    assert set(levels) == set(rankfill.io.unique_names(names)) and f"{names[2]}_2" in levels
    assert levels[names[2]] * to_mm == pytest.approx(1.0, rel=0.2)
    assert levels[f"{names[2]}_2"] < 0.5 * levels[names[2]]
    # The guard's bound: each point's RMS change over its coordinates (per coordinate, as the
    # levels), within twice the level the denoiser used for it.
    change = out.positions - twice.positions
    rms = np.sqrt(np.nanmean(change**2, axis=(0, 2)))
    used = np.array(out.report.solver["info"].get("point_sigma", []))
    assert used.shape == (twice.n_points,)
    assert (rms <= 2.0 * used * (1 + 1e-9)).all()


def test_denoise_keeps_gaps_as_gaps() -> None:
    _, noisy = _noisy_tennis(1.0, seed=1)
    pos = noisy.positions.copy()
    pos[40:70, 3] = np.nan
    gappy = noisy.replace(positions=pos)
    for method in ("auto", "butterworth", "gcvspl", "savgol", "tsvd-denoise"):
        out = rankfill.denoise(gappy, method=method)
        assert np.array_equal(out.missing, gappy.missing), method
        assert not out.filled.any()


def test_denoise_baselines_and_refusals() -> None:
    truth, noisy = _noisy_tennis(2.0, seed=2)
    bw = rankfill.denoise(noisy, method="butterworth", cutoff=10.0)
    assert bw.report.solver["params"]["frame_rate"] == noisy.frame_rate
    assert _rmse(bw, truth) < _rmse(noisy, truth)
    with pytest.raises(InputError, match="gap-filling"):
        rankfill.denoise(noisy, method="pchip")
    with pytest.raises(InputError, match="noise level"):
        rankfill.denoise(noisy, method="butterworth", sigma_mm=1.0)
    with pytest.raises(InputError, match="once"):
        rankfill.denoise(noisy, sigma=0.001, sigma_mm=1.0)
    # The README's sigma_hat 6 copied onto a file in metres: refused, not a motion of zeros.
    with pytest.raises(InputError, match="spread"):
        rankfill.denoise(noisy, method="svt-box", sigma_hat=6.0)


def test_a_result_shrunk_to_zero_is_refused() -> None:
    _, noisy = _noisy_tennis(1.0, seed=3)
    short = noisy.select_frames(0, 60)
    with pytest.raises(InputError, match="zero"):
        rankfill.denoise(short, method="svt-box", sigma_hat=0.001, tau=1e9, max_iter=3)


def test_a_long_take_is_denoised_in_windows_that_leave_no_seam(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sys

    mod = sys.modules["rankfill.denoise"]
    truth = rankfill.read(data.TENNIS_C3D)  # 1092 frames, metres
    noisy = truth.replace(
        positions=truth.positions + np.random.default_rng(3).normal(0, 1e-3, truth.positions.shape)
    )
    pos = noisy.positions.copy()
    pos[500:540, 4] = np.nan
    noisy = noisy.replace(positions=pos)
    whole = rankfill.denoise(noisy)
    # Windows of 300 frames overlapping by 60 (a take of 100 000 frames gets windows of
    # WINDOW_SAMPLES / points frames: memory bounded by the window, not the take).
    monkeypatch.setattr(mod, "MIN_WINDOW_FRAMES", 300)
    monkeypatch.setattr(mod, "WINDOW_SAMPLES", 300 * truth.n_points)
    monkeypatch.setattr(mod, "WINDOW_OVERLAP_FRAMES", 60)
    parts = rankfill.denoise(noisy)
    spans = parts.report.solver["info"]["windows"]
    assert len(spans) == 5 and spans[0][0] == 0 and spans[-1][1] == truth.n_frames
    assert np.array_equal(parts.missing, noisy.missing)
    assert _rmse(parts, truth) < 1.1 * _rmse(whole, truth) < 0.8 * _rmse(noisy, truth)
    # No seam: the windowed result's steps across each window edge are like its others.
    steps = np.linalg.norm(np.diff(parts.positions, axis=0), axis=2)
    edges = [b for _, b in spans[:-1]] + [a for a, _ in spans[1:]]
    typical = np.nanpercentile(steps, 99)
    assert all(np.nanmax(steps[max(0, e - 3) : e + 2]) < 2 * typical for e in edges)
    assert parts.report.noise_level_mm == pytest.approx(whole.report.noise_level_mm, rel=0.1)


@pytest.mark.parametrize("method", ["auto", "butterworth", "gcvspl", "savgol", "tsvd-denoise"])
def test_a_motion_with_nothing_observed_is_refused_as_such(method: str) -> None:
    # btk's parameterOverflow.c3d: every marker (0, 0, 0) in every frame; the error said
    # "nothing to complete from", a gap filler's words.
    m = Motion(np.full((50, 3, 3), np.nan), ["a", "b", "c"], 100.0)
    with pytest.raises(InputError, match="nothing to denoise"):
        rankfill.denoise(m, method)


def test_denoise_matrix_refuses_svt_box_settings_it_makes_itself() -> None:
    # eps= and box= gave "got multiple values for keyword argument"; a text sigma_hat a raw
    # ValueError.
    _truth, noisy, _ = _case(2)
    with pytest.raises(InputError, match="sets svt-box's eps from sigma_hat"):
        rankfill.denoise_matrix(noisy, sigma_hat=0.4, eps=0.4)
    with pytest.raises(InputError, match="sigma_hat must be a number"):
        rankfill.denoise_matrix(noisy, sigma_hat="x")


def test_denoise_does_not_turn_with_rounding_when_some_points_are_noise_free() -> None:
    """Points computed by the lab's software (a hip centre: an average, no noise of its own)
    are whitened by a floor far below the markers' noise level, so the whitened matrix's
    singular values span about 7 decades. The denoiser rotates onto every direction and
    smooths each its own way; found from one Gram matrix, the directions near the noise level
    turned with rounding, and a relative change of 1e-15 of the input moved the output by
    0.055 mm here (0.78 mm on c3d.org's sample28). Now by about 5e-5 mm."""
    rng = np.random.default_rng(0)
    t = np.arange(600) / 100.0
    base = np.stack(
        [
            np.stack(
                [
                    300 * np.sin(2 * np.pi * (0.3 + 0.1 * j) * t + j),
                    200 * np.cos(2 * np.pi * (0.5 + 0.05 * j) * t),
                    1000 + 50 * j + 80 * np.sin(2 * np.pi * 0.7 * t + 0.3 * j),
                ],
                axis=1,
            )
            for j in range(12)
        ],
        axis=1,
    )
    centres = np.stack([base[:, c].mean(axis=1) for c in ([0, 1, 2], [3, 4], [5, 6, 7])], axis=1)
    pos = np.concatenate([base + 0.5 * rng.standard_normal(base.shape), centres], axis=1)
    pos[100:180, 2] = pos[300:420, 7] = pos[200:260, 9] = np.nan
    m = Motion(
        positions=pos, point_names=[f"m{i}" for i in range(15)], frame_rate=100.0, units="mm"
    )
    ref = rankfill.denoise(m).positions
    for seed in range(2):
        scale = 1 + 1e-15 * np.random.default_rng(seed).standard_normal(pos.shape)
        got = rankfill.denoise(m.replace(positions=pos * scale)).positions
        assert np.nanmax(np.abs(got - ref)) < 5e-3


def test_a_noise_level_no_capture_system_has_is_warned_about_in_mm() -> None:
    # An audit: --sigma-hat 6 on an AMC (ASF units: 339 mm) and --sigma 1 there (56 mm) ran
    # with no word about units, moving the motion by 300 mm.
    walk = rankfill.read(data.CMU_07_01_AMC).select_frames(0, 120)
    with pytest.warns(UserWarning, match=r"sigma 1 asf = 56\.4 mm is far above"):
        rankfill.denoise(walk, sigma=1.0)
    with pytest.warns(UserWarning, match=r"sigma_hat 6 asf = 339 mm"):
        rankfill.denoise(walk, method="svt-box", sigma_hat=6.0, max_iter=5)
    with pytest.warns(UserWarning, match=r"sigma_mm 50 mm"):
        rankfill.denoise(walk.to_units("mm"), sigma_mm=50.0)
    # Plausible levels, in whatever units, say nothing (warnings are errors in this suite).
    rankfill.denoise(walk, sigma_mm=2.0)
    rankfill.denoise(walk.to_units("m"), sigma=0.002)
