"""Gaussian smoothing along one axis, as :func:`scipy.ndimage.gaussian_filter1d` computes it.

The animator commands smooth a few trajectories and headings; importing ``scipy.ndimage`` for
that took 0.2 s of a 1 s command (it loads ``scipy.special`` and parses its docstrings).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: scipy's boundary modes by numpy's names for the same padding.
_PAD = {"reflect": "symmetric", "nearest": "edge"}


def gaussian_smooth(
    x: ArrayLike, sigma: float, *, axis: int = 0, mode: str = "reflect", truncate: float = 4.0
) -> NDArray[np.float64]:
    """``x`` convolved along ``axis`` with a Gaussian of standard deviation ``sigma`` samples,
    cut at ``truncate`` deviations and normalised; the ends extended by ``mode`` ("reflect":
    ``d c b a | a b c d``, or "nearest": the end sample repeated), as scipy does."""
    arr = np.asarray(x, dtype=np.float64)
    if not sigma > 0 or arr.shape[axis] == 0:
        return arr.copy()
    if mode not in _PAD:
        raise ValueError(f"mode must be one of {', '.join(_PAD)}, got {mode!r}")
    radius = int(truncate * float(sigma) + 0.5)
    taps = np.arange(-radius, radius + 1)
    weights = np.exp(-0.5 * (taps / float(sigma)) ** 2)
    weights /= weights.sum()
    moved = np.moveaxis(arr, axis, 0)
    n = moved.shape[0]
    padded = np.pad(moved, [(radius, radius)] + [(0, 0)] * (moved.ndim - 1), mode=_PAD[mode])  # type: ignore[call-overload]
    out = np.zeros(moved.shape)
    for k, w in enumerate(weights):
        out += w * padded[k : k + n]
    return np.moveaxis(out, 0, axis)
