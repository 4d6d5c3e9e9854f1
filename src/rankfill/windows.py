"""Overlapping windows of frames, and the weights that blend their results into one take.

A long take is solved window by window (:func:`rankfill.fill` and :func:`rankfill.denoise`)
to bound memory and time by the window, not the take; neighbouring windows overlap, and each
sample is the weighted mean of the windows that hold it, the weights ramping linearly over
the overlaps so that no seam shows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def windows(n: int, win: int, ovl: int) -> list[tuple[int, int]]:
    """``(start, stop)`` frame spans of windows of about ``win`` frames over ``n`` frames, each
    overlapping the next by ``ovl``; one span when ``n <= win``."""
    if n <= win:
        return [(0, n)]
    step = win - ovl
    count = int(np.ceil((n - ovl) / step))
    # Even out the window length so the last window is not a sliver.
    step = int(np.ceil((n - ovl) / count))
    spans = []
    for k in range(count):
        a = k * step
        spans.append((a, min(n, a + step + ovl)))
    return spans


def ramp(a: int, b: int, prev_end: int, next_start: int) -> NDArray[np.float64]:
    """Blend weights over frames a..b: rising over the overlap with the previous window, falling
    over the overlap with the next."""
    w = np.ones(b - a)
    t = np.arange(a, b) + 0.5
    if prev_end > a:
        rise = (t - a) / (prev_end - a)
        w = np.minimum(w, np.clip(rise, 0.0, 1.0))
    if next_start < b:
        fall = (b - t) / (b - next_start)
        w = np.minimum(w, np.clip(fall, 0.0, 1.0))
    return w


def span_weights(spans: list[tuple[int, int]], i: int) -> NDArray[np.float64]:
    """:func:`ramp` of the ``i``-th of ``spans`` between its neighbours."""
    a, b = spans[i]
    prev_end = spans[i - 1][1] if i > 0 else a
    next_start = spans[i + 1][0] if i + 1 < len(spans) else b
    return ramp(a, b, prev_end, next_start)
