"""``woltring``: Woltring's quintic spline fill, the spline fill of Vicon Nexus.

Woltring (1986, "A Fortran package for generalized, cross-validatory spline smoothing and
differentiation", Adv. Eng. Software 8:104-113; the GCVSPL package) fits natural splines of odd
degree ``2m - 1``; biomechanics uses ``m = 3``, the *quintic* spline, which minimises the
integral of the squared third derivative (jerk). Nexus fills gaps with it. With no smoothing
(the fill case: observed samples are kept), the minimiser among all functions passing through
the observed samples is the *natural* quintic spline: a piecewise quintic polynomial, continuous
up to its fourth derivative, with knots at the observed frames and third and fourth derivatives
zero at both ends.

This method fits that spline, per matrix row, through every observed sample of the row
(scipy's ``make_interp_spline``, degree 5, natural end conditions) and evaluates it in the gaps.
As with the other interpolations (:mod:`rankfill.solvers.interp`), observed entries are returned
unchanged, the nearest observed value is held before the first and after the last observed
sample, and rows with no observed sample stay NaN.

Smoothing of observed samples (Woltring's GCV mode) is a denoiser's job, not a fill's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline, make_interp_spline

from . import register
from .interp import interpolate_rows
from .result import CompletionResult, direct_result

Array = NDArray[np.float64]


def natural_quintic(t: Array, y: Array, tq: Array) -> Array:
    """The natural quintic spline through ``(t, y)`` (``y``: ``(n, rows)``), evaluated at ``tq``.

    Natural end conditions of a quintic: third and fourth derivatives zero at both ends.
    """
    if t.size == 2:
        # Two samples do not fix a quintic (its natural end conditions leave a family of
        # curves, and the collocation came out singular for some spacings): the line.
        return np.asarray(y[0] + (y[1] - y[0]) * ((tq - t[0]) / (t[1] - t[0]))[:, None])
    zero = np.zeros(y.shape[1:])
    ends = [(3, zero), (4, zero)]
    try:
        spline = make_interp_spline(t, y, k=5, bc_type=(ends, ends), axis=0)
    except np.linalg.LinAlgError:
        # A collocation few samples leave singular: the natural cubic through them.
        return np.asarray(CubicSpline(t, y, axis=0, bc_type="natural")(tq))
    return np.asarray(spline(tq))


@register("woltring", options=[])
def woltring(matrix: Array, mask: NDArray[np.bool_], **params: Any) -> CompletionResult:
    """Woltring's quintic spline fill (natural quintic spline through each row's observed samples).

    Takes no options.
    """
    if params:
        from ..errors import InputError

        raise InputError(f"method 'woltring' takes no parameters, got {sorted(params)}")
    filled, unfilled = interpolate_rows(matrix, mask, natural_quintic)
    msg = "Woltring natural quintic spline over time per row"
    if unfilled:
        msg += f"; {unfilled} entries left NaN (rows with no observed entry)"
    return direct_result(
        filled,
        {
            "degree": 5,
            "end_conditions": "natural (3rd and 4th derivatives zero)",
            "extrapolation": "hold nearest observed value",
            "n_unfilled": unfilled,
        },
        msg,
    )
