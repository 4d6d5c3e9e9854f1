"""Interpolation baselines over time, one matrix row at a time: ``linear``, ``pchip``, ``spline``.

These are what motion-capture tools do by default and what every low-rank method has to beat:

- ``linear``: straight line between the observed samples on either side of a gap.
- ``pchip``: piecewise cubic Hermite (shape-preserving) interpolation, as MoCap Toolbox
  ``mcfillgaps`` does per coordinate.
- ``spline``: a *cubic* spline (not-a-knot end conditions) through all observed samples of the
  row, without smoothing, so it passes through the data. It is not the spline fill of Vicon
  Nexus, which is Woltring's quintic spline: that is the ``woltring`` method
  (:mod:`rankfill.solvers.woltring`).

Rules shared by all three (they treat any matrix alike; the motion layout's x/y/z triplets are
just rows here):

- Columns are equally spaced in time (frames); each row is interpolated over its own observed
  columns. Observed entries are returned unchanged.
- Before the first and after the last observed sample of a row, the nearest observed value is
  held (constant extrapolation): extrapolating a polynomial over a long edge gap runs away.
- A row with exactly one observed sample is constant at that value; a row with none stays NaN
  (nothing to interpolate from), and the result's ``info["n_unfilled"]`` counts those entries.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline, PchipInterpolator

from . import register
from ._auto_core import local_pchip
from .result import CompletionResult, direct_result

Array = NDArray[np.float64]
_Interp = Callable[[Array, Array, Array], Array]


def _linear(t: Array, y: Array, tq: Array) -> Array:
    # y is (n_obs, n_rows): np.interp is 1-D, so loop over the (few) rows of a mask group.
    return np.stack([np.interp(tq, t, y[:, j]) for j in range(y.shape[1])], axis=1)


def _pchip(t: Array, y: Array, tq: Array) -> Array:
    return np.asarray(PchipInterpolator(t, y, axis=0, extrapolate=False)(tq))


def _spline(t: Array, y: Array, tq: Array) -> Array:
    if t.size == 2:
        return _linear(t, y, tq)
    return np.asarray(CubicSpline(t, y, axis=0, bc_type="not-a-knot", extrapolate=False)(tq))


def interpolate_rows(
    matrix: Array, mask: NDArray[np.bool_], kind: str | _Interp = "pchip"
) -> tuple[Array, int]:
    """Fill the unobserved entries of each row by interpolation over the column index.

    Parameters
    ----------
    matrix
        ``(n_rows, n_cols)``; unobserved entries are ignored.
    mask
        True on observed entries.
    kind
        ``"linear"``, ``"pchip"`` or ``"spline"``, or a function ``(t, y, tq) -> values`` that
        interpolates the ``(n_obs, n_rows)`` samples ``y`` at times ``t`` to the times ``tq``.

    Returns
    -------
    (filled matrix, number of entries left NaN because their row has no observed entry)
    """
    funcs: dict[str, _Interp] = {"linear": _linear, "pchip": _pchip, "spline": _spline}
    func = funcs[kind] if isinstance(kind, str) else kind
    out = np.where(mask, matrix, np.nan).astype(np.float64)
    n_cols = matrix.shape[1]
    cols = np.arange(n_cols, dtype=np.float64)
    todo = np.flatnonzero(~mask.all(axis=1))
    # Rows with the same mask (the x, y, z of one marker) are interpolated in one call.
    groups: dict[bytes, list[int]] = {}
    for r in todo:
        groups.setdefault(np.packbits(mask[r]).tobytes(), []).append(int(r))
    unfilled = 0
    for rows in groups.values():
        obs = mask[rows[0]]
        t = cols[obs]
        if t.size == 0:
            unfilled += len(rows) * n_cols
            continue
        y = matrix[np.ix_(rows, obs)].T  # (n_obs, n_rows)
        block = np.empty((n_cols, len(rows)))
        if t.size == 1:
            block[:] = y[0]
        else:
            inside = (cols > t[0]) & (cols < t[-1]) & ~obs
            block[:] = np.nan
            if inside.any():
                block[inside] = func(t, y, cols[inside])
            block[cols <= t[0]] = y[0]
            block[cols >= t[-1]] = y[-1]
        missing = ~obs
        sub = out[rows]
        sub[:, missing] = block[missing].T
        out[rows] = sub
    return out, unfilled


def pchip_rows(matrix: Array, mask: NDArray[np.bool_]) -> Array:
    """:func:`interpolate_rows`'s ``"pchip"`` fill (ends held, NaN in a
    row never observed): the same numbers, with PCHIP through the knots near the gaps only and
    no pass over the whole row per group of rows."""
    out = np.where(mask, matrix, np.nan)
    groups: dict[bytes, list[int]] = {}
    for r in np.flatnonzero(~mask.all(axis=1)):
        groups.setdefault(np.packbits(mask[r]).tobytes(), []).append(int(r))
    for group in groups.values():
        rows = np.asarray(group, dtype=np.intp)
        obs = np.flatnonzero(mask[rows[0]])
        if obs.size == 0:
            continue
        miss = np.flatnonzero(~mask[rows[0]])
        y = matrix[np.ix_(rows, obs)]
        vals = np.empty((rows.size, miss.size))
        inside = (miss > obs[0]) & (miss < obs[-1])
        if inside.any():
            t = obs.astype(np.float64)
            vals[:, inside] = local_pchip(t, y.T, miss[inside].astype(np.float64)).T
        vals[:, miss < obs[0]] = y[:, :1]
        vals[:, miss > obs[-1]] = y[:, -1:]
        out[np.ix_(rows, miss)] = vals
    return out


def _result(matrix: Array, mask: NDArray[np.bool_], kind: str) -> CompletionResult:
    if kind == "pchip":
        # The same numbers as interpolate_rows, through the knots near the gaps only (a long
        # take's rows have tens of thousands of knots and a few short gaps).
        filled = pchip_rows(matrix, mask)
        unfilled = int((~mask.any(axis=1)).sum()) * matrix.shape[1]
    else:
        filled, unfilled = interpolate_rows(matrix, mask, kind)
    msg = f"{kind} interpolation over time per row"
    if unfilled:
        msg += f"; {unfilled} entries left NaN (rows with no observed entry)"
    return direct_result(
        filled, {"extrapolation": "hold nearest observed value", "n_unfilled": unfilled}, msg
    )


@register("linear", options=())
def linear(matrix: Array, mask: NDArray[np.bool_], **_: Any) -> CompletionResult:
    """Linear interpolation over time per row (nearest value held at the ends)."""
    return _result(matrix, mask, "linear")


@register("pchip", options=())
def pchip(matrix: Array, mask: NDArray[np.bool_], **_: Any) -> CompletionResult:
    """PCHIP interpolation over time per row, as MoCap Toolbox ``mcfillgaps``."""
    return _result(matrix, mask, "pchip")


@register("spline", options=())
def spline(matrix: Array, mask: NDArray[np.bool_], **_: Any) -> CompletionResult:
    """Cubic (not-a-knot) spline through the observed samples of each row (not Woltring's
    quintic spline of Vicon Nexus: that is ``woltring``)."""
    return _result(matrix, mask, "spline")
