"""The same take in another length unit gives the same result, converted (issue: units22)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import rankfill
from rankfill import data
from rankfill.units import conversion_factor


@pytest.mark.parametrize("units", ["cm", "in"])
def test_denoise_with_gaps_is_the_same_in_cm_and_inches(units: str) -> None:
    # The gaps are completed before denoising by ``auto``, whose held distances have a
    # tolerance in mm: told nothing, it guessed mm for a take in cm or inches (a body's points
    # lie tens of cm apart), and the denoised take moved by 0.02 mm.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        take = rankfill.read(data.TENNIS_NAN_C3D).select_frames(0, 300).to_units("mm")
    assert np.isnan(take.positions).any()
    ref = rankfill.denoise(take)
    other = rankfill.denoise(take.to_units(units))
    moved = other.positions * conversion_factor(units, "mm") - ref.positions
    assert np.nanmax(np.abs(moved)) < 1e-4
    assert other.report.noise_level_mm == pytest.approx(ref.report.noise_level_mm, rel=1e-9)
    assert other.report.rms_change_mm == pytest.approx(ref.report.rms_change_mm, rel=1e-6)
