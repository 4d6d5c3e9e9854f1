"""The same take in another length unit gives the same result, converted (issue: units22)."""

from __future__ import annotations

import warnings
from pathlib import Path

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


def test_denoise_is_the_same_in_m_and_mm_where_its_estimates_nearly_agree(
    shared_data: Path,
) -> None:
    """The mix of the denoiser's estimates solved their weights with no ridge: where estimates
    nearly agree the weights were not unique and split by rounding, and the same take in m and
    in mm came apart by up to 0.2 mm (an audit; this take, 0.103 mm)."""
    path = shared_data / "c3d" / "numediart_mocaprecovery" / "HDM_mm_01-02_03_120.c3d"
    if not path.exists():
        pytest.skip(f"{path} not found")
    take = rankfill.read(path).to_units("mm")
    keep = np.isfinite(take.positions).all(axis=(0, 2))
    x = take.positions[:600, keep]
    y = x + np.random.default_rng(0).normal(0, 1.0, x.shape)
    names = [n for n, k in zip(take.point_names, keep, strict=True) if k]
    mm = rankfill.denoise(rankfill.Motion(y, names, take.frame_rate, "mm"))
    m = rankfill.denoise(rankfill.Motion(y / 1000, names, take.frame_rate, "m"))
    assert np.nanmax(np.abs(m.positions * 1000 - mm.positions)) < 1e-5
