"""Mixing estimators by Stein's unbiased risk (SURE), for data with white noise of unit variance.

For ``y = x + z`` with ``z`` i.i.d. of unit variance and an estimate ``f(y)``, Stein's lemma
gives ``E||f(y) - x||^2 = E[||y - f(y)||^2 + 2 div f(y)] - N``: the risk of an estimate from the
data alone, with ``div f = sum_i d f_i / d y_i``. For a mix ``sum_k w_k f_k`` the risk is a
quadratic in ``w`` (the divergence is linear in ``w``), minimised here with ``w >= 0``.

The divergence of an estimator that is not linear (a rotation found from the data, a
singular-value shrinker, a smoothing weight chosen per row) is estimated by a random probe
(Ramani, Blu & Unser 2008, "Monte-Carlo SURE"): ``b . (f(y + eps b) - f(y)) / eps`` with ``b``
of independent +-1 entries, exact for linear ``f`` in expectation and with a relative
spread of about ``sqrt(2 / div)``, a few per cent on a motion. The same probe serves every
estimator, so their differences, which decide the weights, are better than that.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cholesky, solve_triangular
from scipy.optimize import nnls

Array = NDArray[np.float64]
Estimators = Callable[[Array], Sequence[Array]]
#: ``(data, pilot) -> [g_1, ...]``: second-stage estimates made with a pilot estimate.
Refiners = Callable[[Array, Array], Sequence[Array]]

#: Step of the probe, in units of the noise's standard deviation.
PROBE_STEP = 1e-3
#: Share of the way each group of ``row_groups`` moves from the whole matrix's second mix to
#: its own (docs/denoise.md: on the denoising bench 1 and 0.5 gained alike, but 1 lost on the
#: held-out takes and made synthetic takes of rigid clusters, where one mix is right for all
#: rows, up to 3 % worse; 0.5 at most 0.6 %).
GROUP_SHARE = 0.5
#: The second mix's weights are chosen per band of frequencies (the orthonormal DCT of each row
#: over time, bands of 16 coefficients, then doubling: 16-32, 32-64, ...): the estimates err
#: differently at different time scales (seventeenth round, docs/denoise.md). ``None``: one
#: set of weights for every frequency.
BAND_START: int | None = 16
#: Ridge of the mix's weights, a share of the estimates' mean squared norm (:func:`_mix`).
RIDGE = 1e-9
#: A mix whose weights sum to more than this is not a candidate (:func:`_mix`).
MAX_WEIGHT_SUM = 4.0


def sure_mix(
    y: Array,
    estimators: Estimators,
    *,
    seed: int = 0,
    step: float = PROBE_STEP,
    refine: Refiners | None = None,
    row_groups: Sequence[NDArray[np.intp]] | None = None,
    band_start: int | None = BAND_START,
) -> tuple[Array, Array, Array]:
    """The mix of ``estimators(y)`` with the least estimated risk.

    Parameters
    ----------
    y
        Data with white noise of unit variance in every entry.
    estimators
        ``y -> [f_1(y), ..., f_K(y)]``, each of ``y``'s shape; called twice (on ``y`` and on
        the probed ``y``).
    refine
        Second stage: ``(y, pilot) -> [g_1(y, pilot), ...]``, estimates that use the first
        mix as a pilot (e.g. an empirical Wiener filter). They join the first stage's
        estimates in a second mix; their divergence comes from the same probe, with the pilot
        of the probed ``y`` (the first mix's weights held, as the smoothers' are), so it
        counts the pilot's own dependence on the data.
    row_groups
        With ``refine``: disjoint groups of rows (e.g. each cluster of rigid partners' rows)
        whose second-mix weights are chosen again on their own rows, the whole matrix's
        second-mix weights a candidate of each; each group's rows move
        :data:`GROUP_SHARE` of the way from the whole matrix's mix to their own (rows in no
        group keep the whole matrix's). Default: one set of weights for all rows.
    band_start
        With ``refine``: the second mix is made again in each band of frequencies of the
        rows' orthonormal DCT over the columns (``0..band_start``, then bands doubling in
        width), the whole matrix's weights a candidate of each band. The transform is
        orthonormal and keeps the noise white, so each band's risk is estimated as the whole
        matrix's is. ``None``: one mix for all frequencies.
    seed
        Seed of the probe (the result is deterministic for a given seed).

    Returns
    -------
    mix, weights, divergence
        The mixed estimate, the weights (``>= 0``; the whole matrix's) and each estimator's
        estimated divergence (the ``K`` estimators, then the refiners' estimates).
    """
    fits = [np.asarray(f, dtype=np.float64) for f in estimators(y)]
    probe = np.random.default_rng(seed).choice([-1.0, 1.0], size=y.shape)
    probed = y + step * probe
    moved = [np.asarray(m, dtype=np.float64) for m in estimators(probed)]
    mix, weights, div = _mix(y, fits, moved, probe, step)
    if refine is None:
        return mix, weights, div
    pilot_moved = np.tensordot(weights, np.stack(moved), axes=1)
    fits += [np.asarray(g, dtype=np.float64) for g in refine(y, mix)]
    moved += [np.asarray(g, dtype=np.float64) for g in refine(probed, pilot_moved)]
    first = np.concatenate([weights, np.zeros(len(fits) - len(weights))])
    mix, weights, div = _mix(y, fits, moved, probe, step, first)
    edges = _band_edges(y.shape[1], band_start)
    if len(edges) > 2:
        # In the DCT's domain: every risk below is the same there (an orthonormal transform of
        # the rows), and each band's entries are a contiguous block of columns.
        y, probe = _dct(y), _dct(probe)
        for arrays in (fits, moved):  # one at a time: a long take's window holds a dozen
            for k, arr in enumerate(arrays):
                arrays[k] = _dct(arr)
        mix = np.empty_like(y)
        for a, b in itertools.pairwise(edges):
            band = slice(a, b)
            mix[:, band] = _mix(
                y[:, band],
                [f[:, band] for f in fits],
                [m[:, band] for m in moved],
                probe[:, band],
                step,
                weights,
            )[0]
    for rows in row_groups or ():
        # The best mix differs between segments (a golf club, the trunk), so each group
        # chooses its own weights on its own rows, the whole matrix's a candidate. A group's
        # risk comes from fewer entries and one probe, and the choice overfits it: the group
        # moves only GROUP_SHARE of the way from the whole matrix's mix to its own.
        own = _mix(
            y[rows], [f[rows] for f in fits], [m[rows] for m in moved], probe[rows], step, weights
        )[0]
        mix[rows] += GROUP_SHARE * (own - mix[rows])
    if len(edges) > 2:
        mix = _dct(mix, inverse=True)
    return mix, weights, div


def _band_edges(n: int, start: int | None) -> list[int]:
    """The bands of :func:`sure_mix`'s ``band_start`` over ``n`` coefficients: ``[0, start,
    2 start, 4 start, ..., n]`` (``[0, n]`` without bands); a last band narrower than ``start``
    joins the one before it."""
    edges = [0]
    if start is not None and start > 0:
        edge = start
        while edge < n:
            edges.append(edge)
            edge *= 2
        if len(edges) > 1 and n - edges[-1] < start:
            # A band of a few coefficients (514 frames: 512-514) has too few entries for the
            # weights of a dozen estimates: a probe's negative divergence there drove one
            # weight to 7e12 (the golf swing at 3 mm, worse than the noisy input by 1.6 x).
            edges.pop()
    return [*edges, n]


def _dct(a: Array, inverse: bool = False) -> Array:
    """The orthonormal DCT-II of each row (or its inverse)."""
    from scipy.fft import dct, idct

    return np.asarray((idct if inverse else dct)(a, type=2, norm="ortho", axis=1))


def _mix(
    y: Array,
    fits: list[Array],
    moved: list[Array],
    probe: Array,
    step: float,
    *also: Array,
) -> tuple[Array, Array, Array]:
    """The least-risk non-negative mix of ``fits`` (``moved``: the same on the probed data);
    ``also``: more candidate weights (the first stage's mix: the second is never riskier)."""
    div = np.array(
        [float(np.sum(probe * (m - f))) / step for m, f in zip(moved, fits, strict=True)]
    )
    basis = np.stack([f.ravel() for f in fits], axis=1)
    flat = y.ravel()

    def risk(w: Array) -> float:  # SURE up to the constant -N
        return float(np.sum((flat - basis @ w) ** 2) + 2.0 * float(div @ w))

    gram = basis.T @ basis
    # ||y - F w||^2 + 2 div . w + ridge ||w||^2  =  w^T G w - 2 b^T w + const, G = F^T F +
    # ridge I, b = F^T y - div; with G = R^T R that is ||R^-T b - R w||^2 + const, an NNLS
    # of k unknowns. The ridge makes the minimiser unique, so nearly equal estimates no
    # longer split their weight by rounding (the same take in m and in mm differed by up to
    # 0.2 mm, an audit).
    ridge = RIDGE * float(np.trace(gram)) / max(len(fits), 1) + np.finfo(float).tiny
    upper = cholesky(gram + ridge * np.eye(len(fits)))
    target = solve_triangular(upper, basis.T @ flat - div, trans="T")
    weights, _ = nnls(upper, target)
    # Nearly equal estimates make the Gram matrix ill-conditioned and the closed form
    # unreliable: it competes, on the risk itself, with each estimate alone and their mean.
    k = len(fits)
    # Estimates of one signal are averaged, not amplified: weights that sum far above 1 come
    # from a probe's error, not from the data (docs/denoise.md, twenty-sixth round).
    fitted = [weights] if weights.sum() <= MAX_WEIGHT_SUM else []
    candidates = [*fitted, *np.eye(k), np.full(k, 1.0 / k), *also]
    weights = min(candidates, key=risk)
    mix = (basis @ weights).reshape(y.shape)
    return mix, weights, div


__all__ = ["BAND_START", "GROUP_SHARE", "MAX_WEIGHT_SUM", "PROBE_STEP", "Refiners", "sure_mix"]
