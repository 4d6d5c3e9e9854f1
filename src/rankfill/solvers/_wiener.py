"""Empirical Wiener filtering with a pilot estimate: the second stage of ``lowrank-smooth``.

With white noise of unit variance and an orthonormal transform ``T``, the best gain of each
coefficient ``c`` of the data is ``x_c^2 / (x_c^2 + 1)``, ``x_c`` the signal's coefficient. A
pilot estimate ``p`` stands in for the signal (``g_c = p_c^2 / (p_c^2 + 1)``): the second
stage of BM3D (Dabov et al. 2007), there on groups of similar patches. Here the transform is
the DCT of short windows of time (overlapping: every shift of the windows' grid by ``hop``
frames, averaged, i.e. cycle spinning), applied to rows rotated onto the pilot's principal
directions: those of the whole matrix, or those of each point and its rigid partners
(:func:`rankfill.solvers._localpca.rigid_partners`). A rotation keeps the noise white, and in
the pilot's own directions its energy sits in few rows, so most coefficients are noise alone
and their gains near 0.

The gains depend on the data through the pilot; ``lowrank-smooth`` estimates the divergence
of the result with the same probe as its first stage's (the pilot of the probed data).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.fft import dct, idct

from ._localpca import distinct_groups
from .linalg import principal_directions

Array = NDArray[np.float64]

#: Frames per window of the windowed DCT. Measured on the denoising bench (the second stage
#: of the local kind alone, mean log-ratio of the error to the first stage's over 27 cases):
#: 8 frames -0.0086, 16 -0.0082, 32 -0.0063, 64 -0.0036.
WIENER_WINDOW = 16
#: Shifts of the windows' grid averaged (every ``WIENER_WINDOW / WIENER_SHIFTS`` frames); 8
#: instead of 4 gave -0.0096 against -0.0082 at twice the cost.
WIENER_SHIFTS = 4
#: Entries of the stacked groups handled at once (bounds the memory of long takes).
CHUNK_VALUES = 4_000_000


def windowed_wiener(
    y: Array, pilot: Array, *, window: int = WIENER_WINDOW, shifts: int = WIENER_SHIFTS
) -> Array:
    """Empirical Wiener filter of each row of ``y`` in the DCT of windows of ``window`` frames.

    Parameters
    ----------
    y
        ``(..., n)`` rows with white noise of unit variance.
    pilot
        An estimate of the signal, ``y``'s shape.
    window, shifts
        Window length and the number of shifts of the windows' grid averaged (``shifts``
        evenly spaced offsets; 1: one tiling).

    Returns
    -------
    ndarray
        ``y``'s shape. The ends are reflected (half-sample) by ``window`` frames, so every
        frame is covered by exactly ``shifts`` windows.
    """
    n = y.shape[-1]
    window = int(min(window, n))
    pad = window
    width = [(0, 0)] * (y.ndim - 1) + [(pad, pad)]
    yp = np.pad(y, width, mode="symmetric")
    pp = np.pad(pilot, width, mode="symmetric")
    length = n + 2 * pad
    acc = np.zeros_like(yp)
    hop = max(1, window // max(1, int(shifts)))
    offsets = range(0, window, hop)
    for o in offsets:
        count = (length - o) // window
        stop = o + count * window
        shape = (*y.shape[:-1], count, window)
        cy = dct(yp[..., o:stop].reshape(shape), norm="ortho", axis=-1)
        cp = dct(pp[..., o:stop].reshape(shape), norm="ortho", axis=-1)
        p2 = cp**2
        filt = idct(cy * (p2 / (p2 + 1.0)), norm="ortho", axis=-1)
        acc[..., o:stop] += filt.reshape(*y.shape[:-1], count * window)
    return np.asarray(acc[..., pad : pad + n] / len(offsets), dtype=np.float64)


def _directions(pilot: Array) -> Array:
    """All principal directions of the pilot's rows (an orthonormal basis of the rows' space,
    strongest first), from the eigenvectors of ``pilot pilot^T`` (batched over leading axes).

    With fewer frames than rows only the pilot's own span (its left singular vectors): in the
    other directions the pilot is zero and so is every Wiener gain, and a full basis of 6000
    rows for a 2-frame take cost a minute and gigabytes.

    Each direction gets its own gains, so the directions must not turn with rounding: they
    come from :func:`rankfill.solvers.linalg.principal_directions`, accurate for the weak ones
    too."""
    rows, cols = pilot.shape[-2:]
    if cols < rows:
        u, _, _ = np.linalg.svd(pilot, full_matrices=False)
        return np.asarray(u, dtype=np.float64)
    return np.asarray(principal_directions(pilot)[1], dtype=np.float64)


def pca_wiener(y: Array, pilot: Array, **kw: int) -> Array:
    """:func:`windowed_wiener` of ``y`` rotated onto all principal directions of the pilot."""
    u = _directions(pilot)
    out = u @ windowed_wiener(u.T @ y, u.T @ pilot, **kw)
    return np.asarray(out, dtype=np.float64)


def local_wiener(y: Array, pilot: Array, groups: NDArray[np.intp], **kw: int) -> Array:
    """Each point's rows from :func:`windowed_wiener` of its group rotated onto the pilot's
    principal directions of that group (``groups``: ``(P, m)``, the point itself first).

    Groups that hold the same points (in another order) share one filter: the pilot's
    directions of a reordered group are the same directions, reordered, and the filter in
    them is the same (:func:`rankfill.solvers._localpca.distinct_groups`)."""
    m = groups.shape[1]
    n = y.shape[1]
    sets, owner, own = distinct_groups(groups)
    out = np.empty_like(y)
    per_chunk = max(1, CHUNK_VALUES // max(1, 3 * m * n))
    for first in range(0, len(sets), per_chunk):
        chunk = sets[first : first + per_chunk]
        points = np.flatnonzero((owner >= first) & (owner < first + len(chunk)))
        rows = (3 * chunk[:, :, None] + np.arange(3)).reshape(len(chunk), 3 * m)
        gy, gp = y[rows], pilot[rows]  # (sets, 3m, n)
        u = _directions(gp)  # (sets, 3m, 3m)
        ut = np.swapaxes(u, 1, 2)
        est = u @ windowed_wiener(ut @ gy, ut @ gp, **kw)
        own_rows = est[(owner[points] - first)[:, None], own[points]]  # (points, 3, n)
        out[(3 * points[:, None] + np.arange(3)).ravel()] = own_rows.reshape(-1, n)
    return out


__all__ = ["WIENER_SHIFTS", "WIENER_WINDOW", "local_wiener", "pca_wiener", "windowed_wiener"]
