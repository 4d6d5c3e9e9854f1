"""Glitches beside a gap: erratic samples a marker gives as it goes out of view.

A fill anchored on the samples next to a gap (the local PCA's bridge, the rigid body's
reference frame) carries their error into it. A sample is a glitch when it leaves the course
of the marker's trajectory and of a second series that should be steady there (the
reconstruction's error, the marker's position in its cluster's frame): a second difference
over the frames outward of the gap above :data:`FACTOR` times its robust spread (1.4826 x the
median, the glitch's own included). The anchor then moves outward past such samples, by at
most :data:`SHIFT` frames, beside gaps of at least :data:`MIN_GAP` frames. In the Kinetics
Toolkit tennis serve (50 Hz) an upper-arm marker's last 7 samples before a gap jump by 100-185
mm a frame, and the bridged local PCA carried their 40-115 mm error into the gap (42 mm against
8.7 unbridged; peer case n_c_rolling_on_kinematics_tennis_serve_s1, auto 7.04 -> 4.40 mm).
One series alone also breaks at fast movement and at a donor's glitch: 37 peer cases changed
with the error alone, 22 with both (docs/method.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

FACTOR = 6.0
#: Frames either side of an anchor (complete ones, for the local PCA) its spread is read on.
ROWS = 21
SHIFT = 5
#: Shorter gaps are their anchors' interpolation: the fill of a one-frame spike at a serve's
#: impact, where a neighbour glitches a frame later, left its anchor and no longer confirmed
#: that the sample was right (``clean``).
MIN_GAP = 10
#: Second differences a spread is taken from, at least.
MIN_SAMPLES = 5


def second_differences(values: Array, frames: NDArray[np.intp]) -> Array:
    """``|x_j - 2 x_j+1 + x_j+2|`` along each row of ``frames`` ``(n, places)`` (-1: none) for
    ``values`` ``(dims, n, places)`` there: ``(n, places - 2)``, NaN where the three frames do
    not follow one another."""
    ok = frames >= 0
    step_ok = ok[:, :-1] & ok[:, 1:] & (np.abs(np.diff(frames, axis=1)) == 1)
    valid = step_ok[:, :-1] & step_ok[:, 1:]
    d2 = np.linalg.norm(values[:, :, :-2] - 2 * values[:, :, 1:-1] + values[:, :, 2:], axis=0)
    return np.asarray(np.where(valid, d2, np.nan))


def breaks(outward: Array, pooled: Array) -> NDArray[np.bool_]:
    """Where the second differences ``outward`` ``(n, places)`` exceed :data:`FACTOR` times
    the robust spread of ``pooled`` ``(n, m)`` (NaN ignored; False with too few)."""
    count = np.isfinite(pooled).sum(axis=1)
    enough = count >= MIN_SAMPLES
    # Each row's median of its finite entries (NaN sorts last; nanmedian's per-call cost
    # was a seventh of a long take's fill).
    ordered = np.sort(pooled, axis=1)
    rows = np.arange(pooled.shape[0])
    lo = np.maximum((count - 1) // 2, 0)
    hi = np.maximum(count // 2, 0)
    median = 0.5 * (ordered[rows, lo] + ordered[rows, np.minimum(hi, pooled.shape[1] - 1)])
    scale = 1.4826 * np.where(enough, median, 0.0)
    hit = np.nan_to_num(outward) > FACTOR * scale[:, None]
    return np.asarray(hit & enough[:, None])


def shifts(glitch: NDArray[np.bool_]) -> NDArray[np.intp]:
    """How far each anchor moves: the glitches next to it, one frame at a time, at most
    :data:`SHIFT`."""
    shift = np.zeros(glitch.shape[0], dtype=np.intp)
    going = np.ones(glitch.shape[0], dtype=bool)
    for j in range(min(SHIFT, glitch.shape[1])):
        going &= glitch[:, j]
        shift += going
    return shift


def outward(seen: NDArray[np.bool_], start: int, stop: int, anchor: int) -> NDArray[np.intp]:
    """The frames ``anchor``, then away from the gap ``start:stop``, while ``seen`` (a mask over
    frames) holds, at most :data:`ROWS` + 1 of them; none beside a gap shorter than
    :data:`MIN_GAP`."""
    if stop - start < MIN_GAP:
        return np.zeros(0, dtype=np.intp)
    step = -1 if anchor < start else 1
    idx = anchor + step * np.arange(ROWS + 1)
    idx = idx[(idx >= 0) & (idx < seen.size)]
    ok = seen[idx]
    end = idx.size if ok.all() else int(np.argmin(ok))
    return np.asarray(idx[:end], dtype=np.intp)


def steady_place(series: Array, own: Array) -> int:
    """How many places ``(places, dims)`` an anchor moves along its outward frames (the first
    place is the anchor's), from a series that should be steady there and the marker's own
    positions: 0 unless both break their course at the anchor."""
    if series.shape[0] < MIN_SAMPLES + 2:
        return 0
    frames = np.arange(series.shape[0])[None, :]
    a = second_differences(series.T[:, None, :], frames)
    b = second_differences(own.T[:, None, :], frames)
    return int(shifts(breaks(a, a) & breaks(b, b))[0])
