"""rankfill.smoothing.gaussian_smooth against scipy.ndimage.gaussian_filter1d (its definition)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import gaussian_filter1d

from rankfill.smoothing import gaussian_smooth


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 60),
    width=st.integers(1, 4),
    sigma=st.floats(0.05, 40.0),
    mode=st.sampled_from(["reflect", "nearest"]),
    axis=st.sampled_from([0, 1]),
    seed=st.integers(0, 2**16),
)
def test_equals_scipy(n: int, width: int, sigma: float, mode: str, axis: int, seed: int) -> None:
    x = np.random.default_rng(seed).standard_normal((n, width, 3)) * 100.0
    got = gaussian_smooth(x, sigma, axis=axis, mode=mode)
    want = gaussian_filter1d(x, sigma, axis=axis, mode=mode)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)


def test_no_smoothing_and_bad_mode() -> None:
    x = np.arange(6.0)
    assert np.array_equal(gaussian_smooth(x, 0.0), x)
    try:
        gaussian_smooth(x, 1.0, mode="wrap")
    except ValueError as exc:
        assert "wrap" in str(exc)
    else:
        raise AssertionError("an unknown mode must be refused")
