"""Denoisers: the filters a biomechanist uses, and rankfill's own low-rank + smooth denoiser.

Every method here is registered with ``kind="denoiser"``: it changes observed entries and leaves
unobserved ones unobserved (NaN in the result). Filters over time process each observed run of a
row separately, so a gap is never bridged and its edges are filtered as the ends of a signal.

- ``butterworth``: zero-lag Butterworth low-pass (``scipy.signal.sosfiltfilt``; a 2nd-order
  filter run forwards and backwards, i.e. 4th order zero-lag, as Winter recommends). The cutoff
  is Winter's residual analysis unless given (:func:`winter_cutoff`).
- ``gcvspl``: Woltring's GCVSPL idea, a quintic smoothing spline with generalized
  cross-validation. Implemented as the discrete quintic smoothing spline: the Whittaker smoother
  ``minimize ||y - x||^2 + lam ||D_3 x||^2`` with third differences ``D_3`` (the discrete form of
  the quintic spline's ``int (x''')^2`` penalty at equally spaced frames), ``lam`` chosen per row
  by minimising ``GCV(lam) = n RSS / (n - tr H)^2`` (:func:`whittaker`).
- ``savgol``: Savitzky-Golay (``scipy.signal.savgol_filter``, ``mode="interp"``), window chosen
  per row by GCV with ``tr H = n h_0`` (``h_0`` the centre weight) unless given.
- ``tsvd-denoise``: truncated SVD of the row-centred matrix, rank from the estimated noise
  level (Gavish & Donoho's optimal hard threshold on the noise-whitened matrix) unless given.
- ``lowrank-smooth``: rankfill's default denoiser (what ``rankfill.denoise(method="auto")``
  runs). It whitens each row by its estimated noise level, rotates the matrix onto its principal
  components across rows (the low rank across markers), smooths each component over time with
  the Whittaker smoother, its weight and difference order (2-4) per component minimising
  Mallows' C_p with the known unit noise level (strong components keep their detail,
  noise-only ones are flattened: a per-component Wiener filter), rotates back, mixes that by
  Stein's unbiased risk with band-wise shrinkers, each row smoothed alone and the same kinds of
  estimate made from each point and its rigid partners (:mod:`._localpca`), mixes that again
  with empirical Wiener filters that take the mix as their pilot (:mod:`._wiener`), and is
  guarded: a point whose RMS change exceeds ``guard`` times its noise level is pulled back
  towards its observed values.

The noise level is estimated from the data (:func:`noise_level`): the robust spread (MAD) of the
``k``-th differences over time, which for a smooth signal sampled fast are noise only; where the
rows are points, ``lowrank-smooth`` holds it to what their distances to rigid partners carry
(:func:`distance_noise`), which fast motion does not reach.
"""

from __future__ import annotations

import math
import warnings
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.fft import dct
from scipy.linalg import eig_banded, solveh_banded

from ..errors import InputError
from ..layout import find_gaps
from . import register
from ._bandsvd import DEFAULT_LAYOUTS as BAND_LAYOUTS
from ._bandsvd import MIX_WINDOWS, band_shrink, windowed_band_shrink
from ._lengths import project_lengths, rigid_edges
from ._localpca import (
    LOCAL_WINDOWS,
    local_band_shrink,
    local_pca_smooth,
    rigid_clusters,
    rigid_partners,
)
from ._sure import sure_mix
from ._wiener import local_wiener, pca_wiener
from .linalg import numerical_rank, relative_residual, thin_svd
from .result import CompletionResult


def _signal() -> Any:
    """``scipy.signal``, imported when a filter first needs it: importing it takes 0.8 s (it
    imports ``scipy.stats``), which every first fill of a process paid when the solvers were
    registered."""
    import scipy.signal

    return scipy.signal


Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: Difference orders tried by :func:`noise_level`; the smallest estimate wins (signal only ever
#: adds to a difference's spread, and higher orders suppress smooth signal more).
NOISE_DIFF_ORDERS = (2, 3, 4, 5)
#: A row is on a grid (:func:`_grid_step`) when it holds this many distinct values, all whole
#: numbers of the step to within this share of it, the step being at least this share of the
#: row's range (float data's smallest gaps are far below it).
GRID_MIN_VALUES = 8
GRID_TOLERANCE = 1e-3
GRID_FINEST = 1e-6
#: MAD of a standard normal: 1 / Phi^-1(3/4).
MAD_TO_SIGMA = 1.482602218505602
#: Runs shorter than this many frames are left as observed by the temporal filters.
MIN_RUN = 8
#: ``log10(lam)`` grid of the Whittaker GCV search (order 3: lam = 1e12 is a half-power cutoff
#: of ~0.0016 cycles per frame, 0.2 Hz at 120 Hz; beyond it the system is ill-conditioned).
LOG_LAM_GRID = np.arange(-3.0, 12.01, 0.25)
#: Rows of at most this many frames get the exact trace of the smoother matrix; longer rows use
#: the cosine approximation of the penalty's eigenvalues (error in tr H below 0.1).
EXACT_TRACE_FRAMES = 2000
#: Difference orders ``lowrank-smooth`` chooses among per component (by Mallows' C_p) unless
#: ``order=`` fixes one: 2 is the discrete cubic spline, 3 the quintic, 4 the septic. Measured
#: on CMU 01_01, the tennis serve and numediart 85_02 at 0.5 / 1 / 3 mm, choosing per component
#: lowered the error on 8 of the 9 cases (by up to about 2 %) against order 3 alone.
AUTO_ORDERS = (2, 3, 4)
#: Default of the ``lowrank-smooth`` guard: a point may move by at most this many times its
#: noise level (RMS over its observed coordinates).
DEFAULT_GUARD = 2.0
#: ``lowrank-smooth`` holds a point's estimated noise level to at most this many times the
#: noise of its distances to its rigid partners (:func:`distance_noise`). White noise of level
#: ``sigma`` on both ends gives a distance ``sqrt(2) sigma``, so the bound leaves white and
#: unequal noise alone (measured on 5 takes: distance noise 1.15-1.3 x the differences'
#: estimate) and binds only where the differences took fast motion for noise (a run at 20-33
#: Hz: the distances' level was 0.16-0.36 x the differences').
DISTANCE_BOUND = 1.5
#: ... where a partner is not the point's copy: their offset varies by at least this share of
#: the point's own level (a trajectory listed twice, or shifted by a constant, shares its
#: noise: both copies were left noisy, an audit).
COPY_SHARE = 1e-3


# ---------------------------------------------------------------------- shared helpers
def _observed_runs(mask_row: Mask) -> list[tuple[int, int]]:
    """Runs of observed entries of one row as ``(start, stop)``."""
    return find_gaps(mask_row)


def _result(
    out: Array,
    matrix: Array,
    mask: Mask,
    *,
    method: str,
    params: dict[str, Any],
    message: str,
    rank: int | None = None,
) -> CompletionResult:
    """The record of a denoiser: unobserved entries NaN, residual against the observed data.

    ``params`` holds what the method used and found; the method's declared options go to the
    record's ``params`` (settings), everything else to ``info`` (findings).
    """
    from . import solver_spec

    options = solver_spec(method).options
    out = np.where(mask, out, np.nan)
    filled = np.where(mask, out, 0.0)
    if rank is None:
        rank = numerical_rank(thin_svd(filled)[1]) if filled.any() else 0
    return CompletionResult(
        matrix=out,
        rank=int(rank),
        n_iter=0,
        converged=True,
        residual=relative_residual(filled, matrix, mask),
        params={k: v for k, v in params.items() if k in options},
        info={k: v for k, v in params.items() if k not in options},
        message=message,
    )


def noise_level(matrix: ArrayLike, mask: ArrayLike | None = None) -> Array:
    """Estimated standard deviation of white noise in each row, from its differences over time.

    For each row the ``k``-th differences inside observed runs are taken for each ``k`` of
    :data:`NOISE_DIFF_ORDERS`; white noise of standard deviation ``sigma`` gives them standard
    deviation ``sigma sqrt(C(2k, k))``, smooth motion sampled fast adds little. The robust
    spread (``1.4826 * median |d - median d|``) is scaled by that factor and the smallest over
    ``k`` is returned, so spikes and fast movements barely move it.

    Parameters
    ----------
    matrix
        ``(n_rows, n_frames)``; entries outside ``mask`` (or NaN) are ignored.
    mask
        True on observed entries; derived from the NaNs of ``matrix`` when omitted.

    Returns
    -------
    ndarray
        ``(n_rows,)`` in the matrix's units; NaN for a row with too few observed samples.
    """
    m = np.asarray(matrix, dtype=np.float64)
    obs = np.isfinite(m) if mask is None else np.asarray(mask, dtype=bool) & np.isfinite(m)
    if m.ndim != 2 or obs.shape != m.shape:
        raise InputError(f"noise_level needs a matrix and a mask of its shape, got {m.shape}")
    out = np.full(m.shape[0], np.nan)
    full_rows = obs.all(axis=1)
    best = np.full(m.shape[0], np.inf)
    for k in NOISE_DIFF_ORDERS:
        scale = math.sqrt(math.comb(2 * k, k))
        if full_rows.any() and m.shape[1] > k + 4:
            d = np.diff(m[full_rows], k, axis=1)
            mad = np.median(np.abs(d - np.median(d, axis=1, keepdims=True)), axis=1)
            best[full_rows] = np.minimum(best[full_rows], MAD_TO_SIGMA * mad / scale)
        for r in np.flatnonzero(~full_rows):
            parts = [np.diff(m[r, a:b], k) for a, b in _observed_runs(obs[r]) if b - a > k + 4]
            if parts:
                dr = np.concatenate(parts)
                mad_r = float(np.median(np.abs(dr - np.median(dr))))
                best[r] = min(best[r], MAD_TO_SIGMA * mad_r / scale)
    # Values on a grid (rounded on export, or integers of a C3D scaled by a coarse factor) err
    # by up to half a step: uniform noise of a step over sqrt(12), which the differences'
    # median misses where most of them are 0 (every 1 mm rounded take came out at 3e-4 mm).
    for r in np.flatnonzero(np.isfinite(best)):
        step = _grid_step(m[r, obs[r]])
        if step > 0:
            best[r] = max(best[r], step / math.sqrt(12.0))
    ok = np.isfinite(best)
    out[ok] = best[ok]
    return out


def distance_noise(
    matrix: Array, mask: Mask, partners: NDArray[np.intp], levels: Array | None = None
) -> Array:
    """Per point, the least noise level of its distances to its rigid partners.

    A distance does not see the motion of the segment that carries both points (translation
    and rotation), only its ends' noise and the skin's slow movement, so its differences'
    spread (:func:`noise_level`) bounds the noise of each end even where the motion is too fast
    for the frame rate to tell from noise. A partner that is the point's copy (the same
    trajectory, or shifted by a constant) shares its noise, which cancels in their distance:
    with the points' own ``levels`` given, a partner whose offset to the point varies by less
    than :data:`COPY_SHARE` of the point's level is not used.

    Parameters
    ----------
    matrix, mask
        ``(3P, F)``, three rows per point, and True on observed entries.
    partners
        ``(P, 1 + k)`` from :func:`~rankfill.solvers._localpca.rigid_partners` (the point first).
    levels
        ``(P,)``: each point's own estimated level (:func:`noise_level`, RMS of its rows).

    Returns
    -------
    ndarray
        ``(P,)`` in the matrix's units; ``inf`` for a point with no distance long enough.
    """
    n_points = matrix.shape[0] // 3
    pos = matrix.reshape(n_points, 3, -1)
    seen: Mask = np.asarray(mask.reshape(n_points, 3, -1).all(axis=1))
    best = np.full(n_points, np.inf)
    for other in partners[:, 1:].T:
        offset = pos - pos[other]
        both = seen & seen[other]
        level = noise_level(np.linalg.norm(offset, axis=1), both)
        if levels is not None:
            # How much the offset moves over the take (its spread about its mean, RMS over
            # the three coordinates): a copy's does not move at all.
            shown = np.where(both[:, None, :], offset, np.nan)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a pair never seen together
                spread = np.sqrt(np.nanmean(np.nanvar(shown, axis=2), axis=1))
            level = np.where(spread < COPY_SHARE * levels, np.inf, level)
        best = np.fmin(best, level)
    return best


def _grid_step(values: Array) -> float:
    """The step of the grid ``values`` lie on (0 when they lie on none): the smallest gap between
    distinct values, when every value is a whole number of it from the smallest to within
    :data:`GRID_TOLERANCE` of a step, and the row holds at least :data:`GRID_MIN_VALUES` of them."""
    u = np.unique(values)
    if u.size < GRID_MIN_VALUES:
        return 0.0
    step = float(np.min(np.diff(u)))
    if not step > GRID_FINEST * (u[-1] - u[0]):
        return 0.0
    k = (u - u[0]) / step
    return step if float(np.max(np.abs(k - np.round(k)))) < GRID_TOLERANCE else 0.0


def _check_frame_rate(frame_rate: float) -> float:
    rate = float(frame_rate)
    if not math.isfinite(rate) or rate <= 0:
        raise InputError(f"frame_rate must be a positive number of Hz, got {frame_rate!r}")
    return rate


# ---------------------------------------------------------------------- Butterworth (Winter)
def _sos(cutoff: float, frame_rate: float, order: int) -> Array:
    nyq = frame_rate / 2.0
    if not 0 < cutoff < nyq:
        raise InputError(f"cutoff must be in (0, {nyq:g}) Hz (half the frame rate), got {cutoff!r}")
    return np.asarray(_signal().butter(order, cutoff / nyq, output="sos"))


def _filtfilt_runs(values: Array, mask_row: Mask, sos: Array) -> Array:
    """Zero-lag filter of each observed run of one row (runs shorter than MIN_RUN kept as is)."""
    out = values.copy()
    for a, b in _observed_runs(mask_row):
        if b - a >= MIN_RUN:
            out[a:b] = _signal().sosfiltfilt(
                sos, values[a:b], padlen=min(3 * (2 * len(sos) + 1), b - a - 1)
            )
    return out


def _butter_matrix(matrix: Array, mask: Mask, sos: Array) -> Array:
    out = matrix.copy()
    full = mask.all(axis=1)
    n = matrix.shape[1]
    if full.any() and n >= MIN_RUN:
        out[full] = _signal().sosfiltfilt(
            sos, matrix[full], axis=1, padlen=min(3 * (2 * len(sos) + 1), n - 1)
        )
    for r in np.flatnonzero(~full):
        out[r] = _filtfilt_runs(matrix[r], mask[r], sos)
    return out


def winter_cutoff(
    matrix: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    frame_rate: float = 1.0,
    order: int = 2,
    fit_range: tuple[float, float] = (0.2, 0.4),
    n_cutoffs: int = 60,
) -> tuple[Array, dict[str, Array]]:
    """Winter's residual analysis: a Butterworth cutoff per row.

    The residual ``R(fc) = RMS(x - filtfilt_fc(x))`` is computed over a grid of cutoffs. At high
    cutoffs it is noise only and falls on a straight line; the line's intercept at ``fc = 0`` is
    the noise's RMS, and the cutoff chosen is the lowest at which ``R(fc)`` drops to it
    (Winter, *Biomechanics and Motor Control of Human Movement*, section 3.4.4.3).

    Parameters
    ----------
    matrix, mask
        Rows are signals over time; unobserved entries (mask False) are skipped, each observed
        run is filtered separately.
    frame_rate
        Samples per second; cutoffs are in Hz at this rate.
    order
        Order of the Butterworth filter run each way.
    fit_range
        The straight-line fit uses cutoffs between these fractions of the frame rate.
    n_cutoffs
        Size of the cutoff grid, from 0.5 % to 45 % of the frame rate.

    Returns
    -------
    cutoffs, curves
        ``(n_rows,)`` cutoffs in Hz, and ``{"fc": grid, "residual": (n_rows, n_grid)}``.
    """
    m = np.asarray(matrix, dtype=np.float64)
    obs = np.isfinite(m) if mask is None else np.asarray(mask, dtype=bool)
    rate = _check_frame_rate(frame_rate)
    grid = np.linspace(0.005, 0.45, n_cutoffs) * rate
    x = np.where(obs, m, 0.0)
    counts = np.maximum(obs.sum(axis=1), 1)
    res = np.empty((m.shape[0], grid.size))
    for i, fc in enumerate(grid):
        y = _butter_matrix(x, obs, _sos(fc, rate, order))
        res[:, i] = np.sqrt(np.where(obs, (x - y) ** 2, 0.0).sum(axis=1) / counts)
    sel = (grid >= fit_range[0] * rate) & (grid <= fit_range[1] * rate)
    slope, intercept = np.polyfit(grid[sel], res[:, sel].T, 1)
    del slope
    intercept = np.maximum(intercept, 0.0)
    below = res <= intercept[:, None]
    first = np.where(below.any(axis=1), np.argmax(below, axis=1), grid.size - 1)
    return grid[first], {"fc": grid, "residual": res}


@register("butterworth", kind="denoiser", options=["frame_rate", "cutoff", "order", "fit_range"])
def butterworth(
    matrix: Array,
    mask: Mask,
    *,
    frame_rate: float = 1.0,
    cutoff: float | None = None,
    order: int = 2,
    fit_range: tuple[float, float] = (0.2, 0.4),
) -> CompletionResult:
    """Zero-lag Butterworth low-pass over time, each observed run of each row separately.

    Parameters
    ----------
    matrix, mask
        As :func:`rankfill.complete` passes them (unobserved entries 0, mask True = observed).
    frame_rate
        Frames per second; ``cutoff`` is in Hz at this rate (with the default 1.0, in cycles
        per frame).
    cutoff
        Cutoff frequency in Hz. Default: per row, Winter's residual analysis
        (:func:`winter_cutoff`).
    order
        Order of the filter run each way (2: Winter's 4th-order zero-lag filter).
    fit_range
        Winter's straight-line fit range, as fractions of the frame rate.
    """
    rate = _check_frame_rate(frame_rate)
    if int(order) != order or not 1 <= order <= 8:
        raise InputError(f"butterworth order must be an integer in 1..8, got {order!r}")
    order = int(order)
    if cutoff is None:
        cutoffs, _ = winter_cutoff(matrix, mask, frame_rate=rate, order=order, fit_range=fit_range)
        out = matrix.copy()
        for fc in np.unique(cutoffs):
            rows = cutoffs == fc
            out[rows] = _butter_matrix(matrix[rows], mask[rows], _sos(float(fc), rate, order))
        chosen: Any = cutoffs
        how = "cutoff per row by Winter's residual analysis"
    else:
        out = _butter_matrix(matrix, mask, _sos(float(cutoff), rate, order))
        chosen = float(cutoff)
        how = f"cutoff {float(cutoff):g} Hz"
    params = {
        "frame_rate": rate,
        "order": order,
        "cutoff": chosen if cutoff is None else float(cutoff),
        "median_cutoff": float(np.median(chosen)),
    }
    return _result(
        out,
        matrix,
        mask,
        method="butterworth",
        params=params,
        message=f"zero-lag Butterworth, {how}",
    )


# ---------------------------------------------------------------------- Whittaker / GCVSPL
def _penalty_band(n: int, order: int) -> Array:
    """Upper banded form (``solveh_banded`` layout) of ``D_order^T D_order`` for ``n`` frames."""
    d = np.diff(np.eye(2 * order + 1), order, axis=0)  # rows: the difference stencil, shifted
    stencil = d[0, : order + 1]
    band = np.zeros((order + 1, n))
    # P[i, i+k] = sum over difference rows j that touch both i and i+k.
    for j in range(n - order):
        for a in range(order + 1):
            for b in range(a, order + 1):
                band[order - (b - a), j + b] += stencil[a] * stencil[b]
    return band


@lru_cache(maxsize=64)
def _penalty(n: int, order: int) -> tuple[Array, Array]:
    """Banded penalty and its eigenvalues (exact up to EXACT_TRACE_FRAMES, else approximated)."""
    band = _penalty_band(n, order) if n <= 4 * EXACT_TRACE_FRAMES else _penalty_band_fast(n, order)
    if n <= EXACT_TRACE_FRAMES:
        mu = np.clip(eig_banded(band, eigvals_only=True), 0.0, None)
    else:
        i = np.arange(n)
        mu = (2.0 * np.sin(np.pi * i / (2.0 * n))) ** (2 * order)
        mu[:order] = 0.0  # the null space of D_order: polynomials of degree < order
    return band, np.sort(mu)


def _penalty_band_fast(n: int, order: int) -> Array:
    """:func:`_penalty_band` for long rows: interior diagonals are constant, only ends differ."""
    small = _penalty_band(4 * order + 2, order)
    band = np.zeros((order + 1, n))
    mid = 2 * order + 1
    for r in range(order + 1):
        band[r, :] = small[r, mid]
        band[r, : 2 * order + 1] = small[r, : 2 * order + 1]
        band[r, n - (2 * order + 1) :] = small[r, -(2 * order + 1) :]
    return band


def _smooth(band: Array, lam: float, y: Array) -> Array:
    """``(I + lam P)^-1 y`` for the columns of ``y`` (frames along axis 0)."""
    a = band * lam
    a[-1] += 1.0
    return np.asarray(solveh_banded(a, y, check_finite=False))


def whittaker(
    y: ArrayLike, *, order: int = 3, lam: float | None = None, sigma: float | None = None
) -> tuple[Array, Array, Array]:
    """Whittaker smoother of each row of ``y``, ``lam`` by GCV per row unless given.

    ``x = argmin ||y - x||^2 + lam ||D_order x||^2``; ``order=3`` is the discrete quintic
    smoothing spline. GCV: ``n RSS(lam) / (n - tr H(lam))^2``, minimised over
    :data:`LOG_LAM_GRID` and refined by a parabola through the best grid point and its
    neighbours (in ``log lam``). With a known noise level ``sigma`` the criterion is Mallows'
    ``C_p`` (Stein's unbiased risk), ``RSS + 2 sigma^2 tr H``, instead: the expected squared
    error itself, up to a constant, so no row is made worse on average than left alone.

    Returns
    -------
    smoothed, lam, edf
        ``(n_rows, n)`` smoothed rows, the ``lam`` of each row and its equivalent degrees of
        freedom ``tr H``.
    """
    yy = np.atleast_2d(np.asarray(y, dtype=np.float64))
    n_rows, n = yy.shape
    if n <= order + 1:
        return yy.copy(), np.zeros(n_rows), np.full(n_rows, float(n))
    band, mu = _penalty(n, order)
    if lam is not None:
        lam_f = float(lam)
        if not lam_f >= 0:
            raise InputError(f"lam must be >= 0, got {lam!r}")
        out = _smooth(band, lam_f, yy.T).T
        return out, np.full(n_rows, lam_f), np.full(n_rows, float(np.sum(1.0 / (1.0 + lam_f * mu))))
    grid = LOG_LAM_GRID
    gcv = np.empty((n_rows, grid.size))
    # Beyond EXACT_TRACE_FRAMES the trace already comes from the cosine approximation of the
    # penalty's eigenvalues, whose eigenvectors are the DCT's: the residual is taken from the
    # DCT coefficients too (one pass per weight, no banded solve; the ends, where the two
    # differ, weigh little in a long row). The fit itself is the exact banded solve.
    c2 = dct(yy, norm="ortho", axis=1) ** 2 if n > EXACT_TRACE_FRAMES else None
    for i, g in enumerate(grid):
        lam_i = 10.0**g
        tr = float(np.sum(1.0 / (1.0 + lam_i * mu)))
        if c2 is None:
            fit = _smooth(band, lam_i, yy.T).T
            rss = np.sum((yy - fit) ** 2, axis=1)
        else:
            rss = c2 @ (lam_i * mu / (1.0 + lam_i * mu)) ** 2
        if sigma is None:
            gcv[:, i] = n * rss / max(n - tr, 1e-9) ** 2
        else:
            gcv[:, i] = rss + 2.0 * float(sigma) ** 2 * tr
    best = np.argmin(gcv, axis=1)
    log_lam = grid[best].astype(np.float64)
    inner = (best > 0) & (best < grid.size - 1)
    if inner.any():
        rows = np.flatnonzero(inner)
        b = best[rows]
        # log GCV is smoother than GCV; a parabola through three grid points.
        g0, g1, g2 = (
            np.log(np.maximum(gcv[rows, b + k], 1e-300)) if sigma is None else gcv[rows, b + k]
            for k in (-1, 0, 1)
        )
        denom = g0 - 2 * g1 + g2
        step = grid[1] - grid[0]
        shift = np.where(denom > 0, 0.5 * (g0 - g2) / np.where(denom > 0, denom, 1.0), 0.0)
        log_lam[rows] = grid[b] + np.clip(shift, -1.0, 1.0) * step
    lams = 10.0**log_lam
    out = np.empty_like(yy)
    for val in np.unique(lams):
        rows = lams == val
        out[rows] = _smooth(band, float(val), yy[rows].T).T
    edf = np.array([float(np.sum(1.0 / (1.0 + v * mu))) for v in lams])
    return out, lams, edf


def weighted_whittaker(y: ArrayLike, weights: ArrayLike, lam: float, *, order: int = 3) -> Array:
    """``argmin sum_t w_t (y_t - x_t)^2 + lam ||D_order x||^2`` for each row of ``y``.

    Samples of weight 0 are interpolated by the smoother (a robust fit gives outliers weight 0).
    """
    yy = np.atleast_2d(np.asarray(y, dtype=np.float64))
    ww = np.broadcast_to(np.asarray(weights, dtype=np.float64), yy.shape)
    n = yy.shape[1]
    if n <= order + 1:
        return yy.copy()
    band, _ = _penalty(n, order)
    out = np.empty_like(yy)
    for r in range(yy.shape[0]):
        a = band * float(lam)
        a[-1] += ww[r]
        out[r] = solveh_banded(a, ww[r] * np.nan_to_num(yy[r]), check_finite=False)
    return out


def _whittaker_runs(
    matrix: Array, mask: Mask, order: int, lam: float | None
) -> tuple[Array, list[float]]:
    """:func:`whittaker` on each observed run of each row (complete rows all at once)."""
    out = matrix.copy()
    lams: list[float] = []
    full = mask.all(axis=1)
    if full.any():
        out[full], lam_full, _ = whittaker(matrix[full], order=order, lam=lam)
        lams.extend(lam_full.tolist())
    for r in np.flatnonzero(~full):
        for a, b in _observed_runs(mask[r]):
            if b - a >= MIN_RUN:
                sm, lam_r, _ = whittaker(matrix[r, a:b], order=order, lam=lam)
                out[r, a:b] = sm[0]
                lams.append(float(lam_r[0]))
    return out, lams


@register("gcvspl", kind="denoiser", options=["lam", "order"])
def gcvspl(
    matrix: Array, mask: Mask, *, lam: float | None = None, order: int = 3
) -> CompletionResult:
    """Woltring-style GCV spline: the discrete quintic smoothing spline with GCV per row.

    Parameters
    ----------
    lam
        Smoothing weight (frames are the unit of time). Default: chosen per row (per observed
        run) by generalized cross-validation.
    order
        Order of the differences penalised: 3 is the quintic spline (GCVSPL's usual mode
        ``m = 3``), 2 the cubic.
    """
    if int(order) != order or not 1 <= order <= 5:
        raise InputError(f"gcvspl order must be an integer in 1..5, got {order!r}")
    out, lams = _whittaker_runs(matrix, mask, int(order), lam)
    params: dict[str, Any] = {
        "order": int(order),
        "lam": lam,
        "median_lam": float(np.median(lams)) if lams else None,
    }
    how = "GCV per row" if lam is None else f"lam {float(lam):g}"
    return _result(
        out,
        matrix,
        mask,
        method="gcvspl",
        params=params,
        message=f"order-{order} Whittaker spline, {how}",
    )


# ---------------------------------------------------------------------- Savitzky-Golay
def _savgol_windows(n: int, polyorder: int) -> list[int]:
    top = n if n % 2 else n - 1
    cands = {
        int(w) | 1 for w in np.unique(np.geomspace(polyorder + 2, max(polyorder + 2, 301), 24))
    }
    return sorted(w for w in cands if polyorder + 2 <= w <= top)


def _savgol_gcv(y: Array, polyorder: int) -> tuple[Array, Array]:
    """Savitzky-Golay of each row with the window of least GCV (``tr H ~ n h_0``)."""
    n = y.shape[1]
    windows = _savgol_windows(n, polyorder)
    if not windows:
        return y.copy(), np.zeros(y.shape[0], dtype=int)
    best = np.full(y.shape[0], np.inf)
    out = y.copy()
    chosen = np.zeros(y.shape[0], dtype=int)
    for w in windows:
        fit = _signal().savgol_filter(y, w, polyorder, axis=1, mode="interp")
        h0 = float(_signal().savgol_coeffs(w, polyorder)[w // 2])
        score = np.sum((y - fit) ** 2, axis=1) / max(1.0 - h0, 1e-9) ** 2
        better = score < best
        best[better] = score[better]
        out[better] = fit[better]
        chosen[better] = w
    return out, chosen


@register("savgol", kind="denoiser", options=["window", "polyorder"])
def savgol(
    matrix: Array, mask: Mask, *, window: int | None = None, polyorder: int = 3
) -> CompletionResult:
    """Savitzky-Golay smoothing over time, each observed run of each row separately.

    Parameters
    ----------
    window
        Odd window length in frames. Default: per row (per run) the window of least GCV.
    polyorder
        Degree of the local polynomial.
    """
    if int(polyorder) != polyorder or not 0 <= polyorder <= 8:
        raise InputError(f"savgol polyorder must be an integer in 0..8, got {polyorder!r}")
    p = int(polyorder)
    if window is not None and (int(window) != window or window % 2 == 0 or window <= p):
        raise InputError(f"savgol window must be an odd integer > polyorder {p}, got {window!r}")
    out = matrix.copy()
    chosen: list[int] = []
    full = mask.all(axis=1)
    n = matrix.shape[1]
    if full.any() and n >= max(MIN_RUN, p + 2):
        # Complete rows in one call per window.
        if window is None:
            out[full], w_full = _savgol_gcv(matrix[full], p)
            chosen.extend(int(w) for w in w_full)
        elif n >= int(window):
            out[full] = _signal().savgol_filter(matrix[full], int(window), p, axis=1, mode="interp")
            chosen.extend([int(window)] * int(full.sum()))
    for r in np.flatnonzero(~full):
        for a, b in _observed_runs(mask[r]):
            seg = matrix[r : r + 1, a:b]
            if window is None:
                if b - a >= max(MIN_RUN, p + 2):
                    fit, w = _savgol_gcv(seg, p)
                    out[r, a:b] = fit[0]
                    chosen.append(int(w[0]))
            elif b - a >= int(window):
                out[r, a:b] = _signal().savgol_filter(seg[0], int(window), p, mode="interp")
                chosen.append(int(window))
    params: dict[str, Any] = {
        "window": window,
        "polyorder": p,
        "median_window": float(np.median(chosen)) if chosen else None,
    }
    how = "window per row by GCV" if window is None else f"window {window}"
    return _result(
        out, matrix, mask, method="savgol", params=params, message=f"Savitzky-Golay, {how}"
    )


# ---------------------------------------------------------------------- low rank
def gavish_donoho_rank(s: Array, shape: tuple[int, int], sigma: float = 1.0) -> int:
    """Rank kept by Gavish & Donoho's optimal hard threshold for a known noise level.

    ``tau = lambda(beta) sqrt(n) sigma`` with ``beta = m / n <= 1`` the aspect ratio (2014,
    "The optimal hard threshold for singular values is 4/sqrt(3)").
    """
    m, n = sorted(shape)
    beta = m / n
    lam = math.sqrt(2 * (beta + 1) + 8 * beta / ((beta + 1) + math.sqrt(beta**2 + 14 * beta + 1)))
    return int(np.count_nonzero(s > lam * math.sqrt(n) * sigma))


def _given_rows(sigma: ArrayLike | None, rows: NDArray[np.bool_]) -> ArrayLike | None:
    """A given noise level for the rows ``rows`` keeps: a number as it is, one per row taken
    at those rows (a list of another length was an IndexError)."""
    if sigma is None or not np.ndim(sigma):
        return sigma
    levels = np.asarray(sigma, dtype=np.float64)
    if levels.shape != rows.shape:
        raise InputError(
            f"sigma gives {levels.size} levels for a matrix of {rows.size} rows: give one "
            "number, or one per row"
        )
    return levels[rows]


def _row_sigma(
    matrix: Array, mask: Mask, sigma: ArrayLike | None, partners: NDArray[np.intp] | None = None
) -> Array:
    """Per-row noise level: given, or estimated, floored so that whitening stays finite.

    An estimate for rows that are points with rigid ``partners`` is held to
    :data:`DISTANCE_BOUND` times the noise of their distances (:func:`distance_noise`), each
    point's three levels scaled alike (their ratio is the shape of its noise)."""
    n_rows = matrix.shape[0]
    if sigma is None:
        s = noise_level(matrix, mask)
        if partners is not None:
            held = np.sqrt(np.mean(s.reshape(-1, 3) ** 2, axis=1))
            bound = DISTANCE_BOUND * distance_noise(matrix, mask, partners, held)
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(held > bound, bound / held, 1.0)
            s = s * np.repeat(scale, 3)
    else:
        s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n_rows,)).copy()
        if (s < 0).any() or not np.isfinite(s).all():
            raise InputError("sigma must be finite and >= 0")
    good = np.isfinite(s) & (s > 0)
    ref = float(np.median(s[good])) if good.any() else 0.0
    if ref <= 0:
        spread = float(np.std(matrix[mask])) if mask.any() else 1.0
        ref = max(spread, 1.0) * 1e-9
    # A row whose own estimate is 0 (a constant, quantised or synthetic row) borrows a small
    # share of the others' level rather than being whitened to infinity.
    return np.where(good, np.maximum(s, 1e-3 * ref), 1e-3 * ref)


def _prefill(matrix: Array, mask: Mask, units: str | None = None) -> Array:
    """Observed entries as given, unobserved ones completed by rankfill's default fill (in
    ``units``, which sets the tolerance of the distances it holds; default: guessed by
    ``auto``, mm or m)."""
    if mask.all():
        return matrix.copy()
    from . import complete

    unit = {} if units is None else {"units": units}
    return np.where(
        mask, matrix, complete(matrix, mask, method="auto", per_gap=False, **unit).matrix
    )


@register("tsvd-denoise", kind="denoiser", options=["rank", "sigma", "units"])
def tsvd_denoise(
    matrix: Array,
    mask: Mask,
    *,
    rank: int | None = None,
    sigma: ArrayLike | None = None,
    units: str | None = None,
) -> CompletionResult:
    """Truncated SVD of the row-centred matrix (gaps completed first, then left as gaps).

    Parameters
    ----------
    rank
        Rank kept. Default: Gavish & Donoho's optimal hard threshold on the matrix whitened by
        each row's noise level (at least 1).
    sigma
        Noise level, a number or one per row, in the matrix's units. Default: estimated
        (:func:`noise_level`).
    units
        Length unit of the matrix, for the completion of its gaps (``auto``'s ``units``);
        ``rankfill.denoise`` passes the motion's. Default: guessed, mm or m.
    """
    rows = mask.any(axis=1)
    sub, sub_mask = matrix[rows], mask[rows]
    x = _prefill(sub, sub_mask, units)
    mean = x.mean(axis=1, keepdims=True)
    sig = _row_sigma(
        sub,
        sub_mask,
        _given_rows(sigma, np.asarray(rows)),
    )
    z = (x - mean) / sig[:, None]
    u, s, vt = thin_svd(z)
    if rank is None:
        r = max(1, gavish_donoho_rank(s, z.shape))
    else:
        if int(rank) != rank or not 1 <= rank <= s.size:
            raise InputError(f"tsvd-denoise rank must be an integer in 1..{s.size}, got {rank!r}")
        r = int(rank)
    low = (u[:, :r] * s[:r]) @ vt[:r]
    out = matrix.copy()
    out[rows] = mean + low * sig[:, None]
    params = {"rank": rank, "chosen_rank": r, "sigma_median": float(np.median(sig))}
    return _result(
        out,
        matrix,
        mask,
        method="tsvd-denoise",
        params=params,
        message=f"rank-{r} truncation of the centred matrix",
        rank=r,
    )


def _whittaker_cp(comps: Array, orders: tuple[int, ...]) -> tuple[Array, Array, Array, Array]:
    """:func:`whittaker` of unit-noise rows with ``lam`` and the order chosen per row by C_p.

    With the noise level known (1 after whitening), ``RSS + 2 tr H`` estimates each fit's
    expected squared error up to the same constant for every order, so the orders compete on it.

    Returns
    -------
    smoothed, lam, edf, order
        Per row: the fit, its ``lam``, its degrees of freedom and the order chosen.
    """
    best: tuple[Array, Array, Array, Array, Array] | None = None
    for o in orders:
        fit, lam, edf = whittaker(comps, order=o, sigma=1.0)
        cp = np.sum((comps - fit) ** 2, axis=1) + 2.0 * edf
        if best is None:
            best = (cp, fit, lam, edf, np.full(comps.shape[0], o))
            continue
        win = cp < best[0]
        best = (
            np.where(win, cp, best[0]),
            np.where(win[:, None], fit, best[1]),
            np.where(win, lam, best[2]),
            np.where(win, edf, best[3]),
            np.where(win, o, best[4]),
        )
    assert best is not None
    return best[1], best[2], best[3], best[4]


def _whittaker_fixed(rows: Array, lams: Array, orders: Array) -> Array:
    """Each row smoothed with its own given ``lam`` and difference order."""
    out = rows.copy()
    n = rows.shape[1]
    for o in np.unique(orders):
        if n <= int(o) + 1:
            continue
        band, _ = _penalty(n, int(o))
        for lam in np.unique(lams[orders == o]):
            sel = (orders == o) & (lams == lam)
            out[sel] = _smooth(band, float(lam), rows[sel].T).T
    return out


def _group_size(n_rows: int) -> int:
    """Rows per point: 3 when the rows are triplets, else 1 (a plain matrix)."""
    return 3 if n_rows >= 3 and n_rows % 3 == 0 else 1


def guard_levels(sigma_rows: Array) -> Array:
    """The noise level of each point (row triplet; each row when rows are not triplets) that
    :func:`guard_change` holds its change to: the RMS of its rows' levels."""
    size = _group_size(sigma_rows.shape[0])
    return np.asarray(np.sqrt(np.mean(sigma_rows.reshape(-1, size) ** 2, axis=1)))


def guard_change(
    estimate: Array, matrix: Array, mask: Mask, sigma_rows: Array, guard: float
) -> tuple[Array, NDArray[np.intp]]:
    """Pull each point (row triplet; a row when rows are not triplets) back towards the data.

    A point whose RMS change over its observed entries exceeds ``guard`` times its noise level
    (the RMS of its rows' levels) is moved back along the change until it does not.

    Returns
    -------
    guarded, pulled
        The guarded estimate and the indices of the groups that were pulled back.
    """
    n_rows = matrix.shape[0]
    size = _group_size(n_rows)
    groups = n_rows // size
    change = np.where(mask, estimate - matrix, 0.0).reshape(groups, size, -1)
    count = np.maximum(mask.reshape(groups, size, -1).sum(axis=(1, 2)), 1)
    rms = np.sqrt((change**2).sum(axis=(1, 2)) / count)
    allowed = guard * guard_levels(sigma_rows)
    pulled = np.flatnonzero(rms > allowed)
    scale = np.ones(groups)
    scale[pulled] = allowed[pulled] / rms[pulled]
    out = matrix + (change * scale[:, None, None]).reshape(n_rows, -1)
    return np.where(mask, out, estimate), pulled


def _bones(
    edges: ArrayLike | None, lengths: ArrayLike | None, rows: Mask, n_rows: int
) -> tuple[NDArray[np.intp], Array | None]:
    """Checked ``edges`` (those whose two ends are observed somewhere) and their ``lengths``."""
    if edges is None:
        if lengths is not None:
            raise InputError("lengths= needs edges= (the bones they belong to)")
        return np.zeros((0, 2), dtype=np.intp), None
    e = np.asarray(edges)
    if e.size == 0:
        return np.zeros((0, 2), dtype=np.intp), None
    n_points = n_rows // 3
    if (
        n_rows % 3
        or e.ndim != 2
        or e.shape[1] != 2
        or not np.issubdtype(e.dtype, np.integer)
        or (e < 0).any()
        or (e >= n_points).any()
        or (e[:, 0] == e[:, 1]).any()
    ):
        raise InputError(
            f"edges must be (i, j) pairs of distinct point indices below {n_points} on a matrix "
            "of 3 rows per point"
        )
    e = e.astype(np.intp)
    lens = None
    if lengths is not None:
        lens = np.asarray(lengths, dtype=np.float64)
        if lens.shape != (len(e),) or not (np.isfinite(lens) & (lens > 0)).all():
            raise InputError(f"lengths must be {len(e)} positive numbers, one per edge")
    seen = np.asarray(rows.reshape(n_points, 3).all(axis=1))
    keep = seen[e[:, 0]] & seen[e[:, 1]]
    return e[keep], None if lens is None else lens[keep]


def _point_groups(x: Array, rows: Mask) -> NDArray[np.intp] | None:
    """Each point of the observed rows ``x`` with its rigid partners, or None where the rows
    are not whole points (three rows each) or there are fewer than two points."""
    n_rows = rows.size
    if n_rows % 3:
        return None
    per_point = rows.reshape(-1, 3)
    if (per_point.any(axis=1) != per_point.all(axis=1)).any() or x.shape[0] < 6:
        return None
    return rigid_partners(x)


def _edge_index(edges: NDArray[np.intp], chosen: NDArray[np.intp]) -> NDArray[np.intp]:
    """Positions in ``edges`` of the rows of ``chosen`` (a subset of them)."""
    pos = {(int(a), int(b)): i for i, (a, b) in enumerate(edges)}
    return np.array([pos[(int(a), int(b))] for a, b in chosen], dtype=np.intp)


@register(
    "lowrank-smooth",
    kind="denoiser",
    options=["sigma", "guard", "order", "bands", "local", "wiener", "edges", "lengths", "units"],
    uses_constraints=True,
)
def lowrank_smooth(
    matrix: Array,
    mask: Mask,
    *,
    sigma: ArrayLike | None = None,
    guard: float = DEFAULT_GUARD,
    order: int | None = None,
    bands: bool = True,
    local: bool = True,
    wiener: bool = True,
    edges: ArrayLike | None = None,
    lengths: ArrayLike | None = None,
    units: str | None = None,
) -> CompletionResult:
    """rankfill's default denoiser: smooth in time along the principal components across rows.

    Steps: complete the gaps (for the rotation only; they stay gaps in the result), whiten each
    row by its noise level, rotate onto the principal components of the row-centred matrix,
    smooth each component over time with the Whittaker smoother (each its own ``lam`` and, unless
    ``order`` is given, its own difference order, both minimising Mallows' C_p), rotate back;
    mix that with the band-wise singular-value shrinkage of the whitened matrix
    (:func:`rankfill.solvers._bandsvd.band_shrink`, over the whole take and in windows of
    time)
    and with each row smoothed alone (C_p, no rotation), and (``local``) with the same kinds
    of estimate made from each point and its rigid partners alone, the weights minimising
    Stein's unbiased risk (:func:`rankfill.solvers._sure.sure_mix`; ``bands=False`` skips
    this); (``wiener``) mix again with two empirical Wiener filters that take that mix as
    their pilot (:mod:`rankfill.solvers._wiener`: windowed DCTs along the pilot's directions
    of each point's group and of the whole matrix), that second mix's weights chosen again per
    cluster of rigid partners (:func:`rankfill.solvers._localpca.rigid_clusters`; each
    cluster moves half-way to its own, :data:`rankfill.solvers._sure.GROUP_SHARE`); un-whiten;
    where ``edges`` (bones) are given, project every frame onto the bones' constant lengths
    (those bones that are rigid in the estimate,
    :mod:`rankfill.solvers._lengths`); and pull every point whose RMS change exceeds ``guard``
    times its noise level back towards its observed values (:func:`guard_change`).

    Parameters
    ----------
    sigma
        Noise level in the matrix's units, a number or one per row. Default: estimated from the
        data (:func:`noise_level`).
    guard
        Largest RMS change of a point, in multiples of its noise level (> 0).
    order
        Difference order of the temporal smoother (3: discrete quintic spline). Default: chosen
        per component among :data:`AUTO_ORDERS` by C_p (the unbiased risk, comparable across
        orders because the noise level is known).
    bands
        Mix the component smoother with the band-wise shrinkers and the per-row smoother
        (default); ``False``: the component smoother alone.
    local
        Where the rows are points (three each), add to the mix three estimates from each
        point's group of rigid partners (:mod:`rankfill.solvers._localpca`): its principal
        components smoothed by C_p, and its band-wise shrinkage over the whole take and in
        windows of :data:`~rankfill.solvers._localpca.LOCAL_WINDOWS` frames (default);
        ``False``: without them.
    wiener
        The second stage (with ``bands``): the empirical Wiener filters with the first mix as
        pilot, mixed with the first stage's estimates by the same risk, with weights per
        cluster of rigid partners where the rows are points and ``local`` (default); ``False``:
        the first mix alone.
    edges
        ``(i, j)`` point pairs joined by a bone (rows ``3i..3i+2`` and ``3j..3j+2``):
        ``rankfill.denoise`` passes a motion's skeleton. Default: none.
    lengths
        The bones' lengths in the matrix's units. Default: each bone's median length in the
        estimate (no units to get wrong); a bone whose length varies in the estimate by more
        than its ends' noise level is not projected either way.
    units
        Length unit of the matrix, for the completion of its gaps before the rotation
        (``auto``'s ``units``: the tolerance of the distances it holds); ``rankfill.denoise``
        passes the motion's. Default: guessed, mm or m.

    Returns
    -------
    CompletionResult
        ``params`` holds ``sigma_median`` (the noise level used), ``effective_rank`` (the sum
        over components of the share of each kept by its smoother: its degrees of freedom per
        frame), ``components_kept`` (components keeping more than half of their energy),
        ``mix_clusters`` (clusters with their own second-mix weights) and ``guarded_groups``
        (points pulled back by the guard).
    """
    if not guard > 0:
        raise InputError(f"guard must be > 0, got {guard!r}")
    if order is not None and (int(order) != order or not 1 <= order <= 5):
        raise InputError(f"order must be an integer in 1..5, got {order!r}")
    rows = mask.any(axis=1)
    sub, sub_mask = matrix[rows], mask[rows]
    x = _prefill(sub, sub_mask, units)
    partners = _point_groups(x, np.asarray(rows))
    sig = _row_sigma(sub, sub_mask, _given_rows(sigma, np.asarray(rows)), partners)
    mean = x.mean(axis=1, keepdims=True)
    z = (x - mean) / sig[:, None]
    orders_tried = AUTO_ORDERS if order is None else (int(order),)
    u, s, vt = thin_svd(z)
    comps = s[:, None] * vt
    # Whitened, every component carries noise of level 1: C_p (unbiased risk) with sigma = 1.
    # (GCV, which needs no level, over-smooths the leading components of fast takes: measured on
    # the tennis serve with 0.5 mm noise it ends above the noisy input, C_p well below.)
    smooth, lams, edf, orders = _whittaker_cp(comps, orders_tried)
    kept = np.sum(smooth**2, axis=1) / np.maximum(np.sum(comps**2, axis=1), 1e-300)
    zhat = u @ smooth
    weights: list[float] = [1.0]
    n_clusters = 0
    if bands:
        # Estimates with different errors: one rotation for all time scales, smoothed per
        # component; one rotation per band of frequencies (over the whole take, and per
        # window of time, two window lengths); each row smoothed alone. Mixed with the weights
        # of least estimated risk (SURE); on the denoising bench the mix beat the component
        # smoother alone on every case (docs/denoise.md).
        row_fit, row_lam, _, row_order = _whittaker_cp(z, orders_tried)  # each row alone
        # Low rank near each point (its rigid partners' components), where rows are points.
        groups = partners if local else None
        local_fit: Array | None = None
        local_chosen: list[tuple[Array, Array]] = []
        if groups is not None:
            local_fit, local_chosen = local_pca_smooth(z, groups, orders_tried)

        def estimators(y: Array) -> list[Array]:
            if y is z:
                first, rows_alone = zhat, row_fit
            else:
                # The probe of SURE's divergence: smoothing weights and orders as chosen on
                # the data (the divergence of C_p's choice itself is neglected, as C_p does).
                uy, sy, vty = thin_svd(y)
                first = np.asarray(uy @ _whittaker_fixed(sy[:, None] * vty, lams, orders))
                rows_alone = _whittaker_fixed(y, row_lam, row_order)
            near: list[Array] = []
            if groups is not None:
                near = [
                    local_fit
                    if y is z and local_fit is not None
                    else local_pca_smooth(y, groups, orders_tried, local_chosen)[0],
                    local_band_shrink(y, groups),
                    *(local_band_shrink(y, groups, window=w) for w in LOCAL_WINDOWS),
                ]
            return [
                first,
                *(band_shrink(y, min_width=w, growth=g) for w, g in BAND_LAYOUTS),
                *(windowed_band_shrink(y, window=w) for w in MIX_WINDOWS),
                rows_alone,
                *near,
            ]

        def refine(y: Array, pilot: Array) -> list[Array]:
            # The second stage: empirical Wiener filters with the first mix as the pilot, in
            # short windows of time along the pilot's directions (each point's group, and the
            # whole matrix's); mixed again with the first stage's estimates.
            near = [] if groups is None else [local_wiener(y, pilot, groups)]
            return [*near, pca_wiener(y, pilot)]

        # The second mix's weights are chosen again per cluster of rigid partners (docs/denoise.md:
        # on the bench the best mix differs between segments, e.g. a golf club and the trunk).
        clusters = [] if groups is None else rigid_clusters(groups)
        cluster_rows = [(3 * c[:, None] + np.arange(3)).ravel() for c in clusters]
        zhat, mix, _ = sure_mix(
            z, estimators, refine=refine if wiener else None, row_groups=cluster_rows
        )
        weights = [float(w) for w in mix]
        n_clusters = len(clusters)
    est = mean + zhat * sig[:, None]
    full_sig = np.zeros(matrix.shape[0])
    full_sig[rows] = sig
    out = matrix.copy()
    out[rows] = est
    bone_edges, bone_lengths = _bones(edges, lengths, np.asarray(rows), matrix.shape[0])
    n_projected = 0
    if bone_edges.size:
        point_sig = np.sqrt(np.mean(full_sig.reshape(-1, 3) ** 2, axis=1))
        rigid, med = rigid_edges(out, bone_edges, point_sig)
        target = med if bone_lengths is None else bone_lengths[_edge_index(bone_edges, rigid)]
        out = project_lengths(out, rigid, target)
        n_projected = len(rigid)
    out, pulled = guard_change(out, matrix, mask, full_sig, float(guard))
    n_frames = matrix.shape[1]
    params = {
        "sigma": sigma,
        "guard": float(guard),
        "order": order,
        "orders_chosen": {int(o): int(np.count_nonzero(orders == o)) for o in np.unique(orders)},
        "sigma_median": float(np.median(sig)),
        "effective_rank": float(np.sum(edf) / n_frames),
        "components_kept": int(np.count_nonzero(kept > 0.5)),
        "guarded_groups": pulled.tolist(),
        "point_sigma": guard_levels(full_sig).tolist(),
        "bands": bool(bands),
        "local": bool(local),
        "wiener": bool(wiener and bands),
        "mix_weights": weights,
        "mix_clusters": n_clusters if wiener and bands else 0,
        "edges": None if edges is None else int(bone_edges.shape[0]),
        "lengths": lengths,
        "edges_projected": n_projected,
        "median_lam_top": float(lams[0]) if lams.size else None,
    }
    return _result(
        out,
        matrix,
        mask,
        method="lowrank-smooth",
        params=params,
        message=(
            f"C_p smoothing of {s.size} principal components (noise level "
            f"{params['sigma_median']:.3g}; {len(pulled)} point(s) guarded)"
        ),
        rank=max(1, int(np.count_nonzero(kept > 0.5))),
    )


__all__ = [
    "butterworth",
    "gavish_donoho_rank",
    "gcvspl",
    "guard_change",
    "lowrank_smooth",
    "noise_level",
    "savgol",
    "tsvd_denoise",
    "weighted_whittaker",
    "whittaker",
    "winter_cutoff",
]
