"""The white-noise regime of the denoising bench (rankfill.experiments.denoise_bench)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

import rankfill
from rankfill import data
from rankfill.experiments.bench import Take
from rankfill.experiments.denoise_bench import (
    ABLATIONS,
    DENOISERS,
    HINDSIGHT,
    add_noise,
    best_butterworth,
    noise_cases,
    summarize,
    to_markdown,
)


def _take() -> Take:
    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm").select_frames(0, 240)
    return Take("walk", walk)


def test_best_butterworth_is_the_best_scipy_cutoff_on_the_grid() -> None:
    take = _take()
    noisy = add_noise(take.motion, 1.0, seed=0)
    err, fc = best_butterworth(noisy, take.motion)
    rate = noisy.frame_rate

    def rmse(cutoff: float) -> float:
        sos = butter(2, cutoff / (rate / 2), output="sos")
        return float(
            np.sqrt(
                np.mean((sosfiltfilt(sos, noisy.positions, axis=0) - take.motion.positions) ** 2)
            )
        )

    grid = {float(c): rmse(float(c)) for c in np.arange(1.0, 0.45 * rate, 0.5)}
    assert err == pytest.approx(min(grid.values()), rel=1e-3)
    assert grid[fc] == pytest.approx(min(grid.values()), rel=1e-3)


def test_noise_regime_rows_summary_and_tables() -> None:
    rows = noise_cases(_take(), seed=0, levels=(1.0,))
    methods = [r["method"] for r in rows]
    assert methods == ["noisy input", HINDSIGHT, *DENOISERS, *ABLATIONS]
    by = {r["method"]: r for r in rows}
    assert abs(by["noisy input"]["rmse_mm"] - 1.0) < 0.05
    # The hindsight oracle is no worse than the Butterworth with Winter's cutoff.
    assert by[HINDSIGHT]["rmse_mm"] <= by["butterworth"]["rmse_mm"] + 1e-12
    for r in rows[2:]:
        assert np.isclose(r["ratio_to_hindsight"], r["rmse_mm"] / by[HINDSIGHT]["rmse_mm"])
        assert np.isclose(r["ratio_to_noisy"], r["rmse_mm"] / by["noisy input"]["rmse_mm"])
    assert by["auto"]["ratio_to_noisy"] < 1
    summary = summarize(rows, [])
    assert summary["targets"]["auto_median_ratio_to_hindsight"] == by["auto"]["ratio_to_hindsight"]
    assert summary["targets"]["auto_below_noisy_every_case"] is True
    text = to_markdown({"summary": summary})
    assert "| walk | " in text and "auto without the mix" in text
