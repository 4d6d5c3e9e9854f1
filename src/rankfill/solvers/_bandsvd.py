"""Low rank at each time scale: singular-value shrinkage of the frequency bands of a matrix.

One rotation for the whole spectrum (the principal components of the take) is dominated by the
large slow movements; the fast part of a motion is carried by other, fewer directions (a hand
in a tennis serve). :func:`band_shrink` takes the orthonormal DCT of every row of a matrix
with white noise of unit variance (still white and of unit variance after an orthonormal
transform), cuts the coefficients into bands of frequencies and shrinks the singular values of
each band's ``(n_rows, band width)`` block with Gavish & Donoho's optimal shrinker for the
Frobenius loss (:func:`optimal_shrink`): each band keeps the directions in which it carries
signal above the noise, each by its own amount.

``lowrank-smooth`` mixes these estimates (the whole take, and overlapping windows of time of
two lengths, :func:`windowed_band_shrink`) with its Whittaker smoothers, by Stein's unbiased
risk: the errors of the kinds of estimate are far from equal, and on the denoising bench's
takes the mix was better than the component smoother alone on every case.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.fft import dct, idct

from .linalg import principal_directions

Array = NDArray[np.float64]

#: Band layouts ``(smallest width, growth)`` of the whole take mixed by ``lowrank-smooth``
#: (see :func:`frequency_bands`). Wide bands estimate each band's directions from many
#: coefficients; a narrower layout (8, 0.15) got weights near 0 in the mix once the windowed
#: estimates were in it.
DEFAULT_LAYOUTS: tuple[tuple[int, float], ...] = ((32, 0.4),)
#: Frames per window of :func:`windowed_band_shrink` (about 2 s at 120 Hz).
WINDOW = 256
#: Windows of the windowed estimates ``lowrank-smooth`` mixes (about 2 s and 1 s at 120 Hz);
#: 512 frames added nothing on the bench.
MIX_WINDOWS = (256, 128)
#: Entries of the stacked windows of :func:`windowed_band_shrink` handled at once (bounds the
#: memory of long takes).
CHUNK_VALUES = 4_000_000


def optimal_shrink(s: Array, shape: tuple[int, int]) -> Array:
    """Gavish & Donoho's optimal shrinker (Frobenius loss) for white noise of unit variance.

    ``s`` are the singular values of an ``m x n`` matrix ``X + Z`` with ``Z`` i.i.d. of unit
    variance. With ``beta = min/max`` of the shape and ``y = s / sqrt(max(m, n))``, the shrunk
    value is ``sqrt((y^2 - beta - 1)^2 - 4 beta) / y`` (times ``sqrt(max(m, n))``) above the
    bulk edge ``1 + sqrt(beta)`` and 0 below it ("Optimal shrinkage of singular values", IEEE
    Trans. Inf. Theory 2017, eq. (7)).
    """
    m, n = sorted(shape)
    beta = m / n
    scale = math.sqrt(n)
    y = np.asarray(s, dtype=np.float64) / scale
    out = np.zeros_like(y)
    ok = y > 1.0 + math.sqrt(beta)
    out[ok] = np.sqrt((y[ok] ** 2 - beta - 1.0) ** 2 - 4.0 * beta) / y[ok]
    return out * scale


def shrink_operator(blocks: Array) -> tuple[Array, bool]:
    """The linear map that takes each block of a stack to its :func:`optimal_shrink` estimate.

    The estimate ``(u * optimal_shrink(s, (m, n))) @ vt`` of an ``(m, n)`` block ``B`` (its
    SVD ``u s vt``) is ``M @ B`` with ``M = u diag(g) u^T``, ``g = shrunk / s`` (0 where the
    shrinker gives 0), or ``B @ N`` with ``N = v diag(g) v^T``. Both come from the symmetric
    eigendecomposition of the smaller Gram matrix (``B B^T`` or ``B^T B``): a batched ``eigh``
    of an 18 x 18 matrix costs about half the SVD of an 18 x 32 block, less the wider the block.

    Parameters
    ----------
    blocks
        ``(..., m, n)`` stack of blocks with white noise of unit variance.

    Returns
    -------
    operator, right
        ``(..., m, m)`` (``right`` False: the estimate is ``operator @ blocks``) or, with fewer
        columns than rows, ``(..., n, n)`` (``right`` True: ``blocks @ operator``).

    Notes
    -----
    Forming the Gram matrix squares the condition number: its eigenvalues carry an absolute
    error of about ``eps * s_1^2``, so a singular value ``s_i`` is found to a relative error of
    about ``eps * (s_1 / s_i)^2``, not ``eps``. Only the values above the shrinker's bulk edge
    ``(1 + sqrt(beta)) sqrt(max(m, n))`` enter the estimate (the rest get a gain of 0 by either
    route), so the loss stays small: on the blocks of ``lowrank-smooth`` on a 41-marker take
    (``s_1`` up to ``1e5`` times that edge, the slow bands of the whole take) the two routes
    differed by at most ``3e-8`` in units of the noise, against estimates of up to ``5e4``.
    """
    m, n = blocks.shape[-2:]
    right = n < m
    blocks_t = np.swapaxes(blocks, -1, -2)
    s, vec = principal_directions(blocks_t if right else blocks)
    shrunk = optimal_shrink(s, (m, n))
    # A direction shrunk to 0 (the noise's, and any rounding-level eigenvalue) is never
    # divided by.
    gain = np.divide(shrunk, s, out=np.zeros_like(s), where=shrunk > 0.0)
    operator: Array = (vec * gain[..., None, :]) @ np.swapaxes(vec, -1, -2)
    return operator, right


def shrink_blocks(blocks: Array, n_rows: int | None = None) -> Array:
    """:func:`optimal_shrink` of every block of a stack (``(..., m, n)``), by
    :func:`shrink_operator`; only the first ``n_rows`` rows of each (default: all)."""
    k = blocks.shape[-2] if n_rows is None else int(n_rows)
    operator, right = shrink_operator(blocks)
    if right:
        return np.asarray(blocks[..., :k, :] @ operator, dtype=np.float64)
    return np.asarray(operator[..., :k, :] @ blocks, dtype=np.float64)


def frequency_bands(n: int, min_width: int, growth: float) -> list[tuple[int, int]]:
    """Consecutive ``(start, stop)`` bands of ``n`` DCT coefficients.

    A band starting at coefficient ``k`` is ``max(min_width, growth * k)`` wide: constant
    relative resolution at high frequencies, at least ``min_width`` coefficients everywhere.
    """
    out: list[tuple[int, int]] = []
    k = 0
    while k < n:
        w = max(int(min_width), int(growth * k), 1)
        out.append((k, min(n, k + w)))
        k += w
    return out


def band_shrink(z: Array, *, min_width: int = 8, growth: float = 0.15) -> Array:
    """Shrink the singular values of each frequency band of ``z`` (rows over time).

    Parameters
    ----------
    z
        ``(n_rows, n_frames)``, complete, with white noise of unit variance in every entry
        (whitened) and the row means removed; or a stack ``(..., n_rows, n_frames)`` of such
        matrices, each shrunk on its own.
    min_width, growth
        The band layout (:func:`frequency_bands`).

    Returns
    -------
    ndarray
        The estimate of the signal, ``z``'s shape.
    """
    c = dct(z, norm="ortho", axis=-1)
    out = np.zeros_like(c)
    for a, b in frequency_bands(z.shape[-1], min_width, growth):
        out[..., a:b] = shrink_blocks(c[..., a:b])
    return np.asarray(idct(out, norm="ortho", axis=-1), dtype=np.float64)


def windowed_band_shrink(
    z: Array, *, window: int = WINDOW, min_width: int = 8, growth: float = 0.25
) -> Array:
    """:func:`band_shrink` of overlapping windows of ``window`` frames, blended.

    A motion's fast directions change over a take (the arm in a serve, the legs in a jump): in
    a window of about two seconds each band's directions are those of that stretch. Windows
    overlap by half and are blended with ``sin^2`` weights, which sum to 1 wherever two
    windows overlap; a matrix no longer than ``window`` is one window.
    """
    n = z.shape[1]
    if n <= window:
        return band_shrink(z, min_width=min_width, growth=growth)
    hop = window // 2
    weight = np.sin(np.pi * (np.arange(window) + 0.5) / window) ** 2
    starts = list(range(0, n - window + 1, hop))
    if starts[-1] != n - window:
        starts.append(n - window)
    acc = np.zeros_like(z)
    total = np.zeros(n)
    # Many windows at once (one DCT and one batched eigendecomposition per band), as many as
    # keep the stacked copy within CHUNK_VALUES.
    per_chunk = max(1, CHUNK_VALUES // max(1, z.shape[0] * window))
    for first in range(0, len(starts), per_chunk):
        chunk = starts[first : first + per_chunk]
        frames = np.asarray(chunk)[:, None] + np.arange(window)
        parts = band_shrink(np.moveaxis(z[:, frames], 1, 0), min_width=min_width, growth=growth)
        for a, part in zip(chunk, parts, strict=True):  # in order: the overlaps sum as before
            acc[:, a : a + window] += part * weight
            total[a : a + window] += weight
    return np.asarray(acc / total, dtype=np.float64)


__all__ = [
    "DEFAULT_LAYOUTS",
    "MIX_WINDOWS",
    "WINDOW",
    "band_shrink",
    "frequency_bands",
    "optimal_shrink",
    "shrink_blocks",
    "shrink_operator",
    "windowed_band_shrink",
]
