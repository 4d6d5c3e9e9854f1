"""SVT with box (interval) constraints on some entries and equality on others.

This is the paper's denoising problem (2)-(3) solved as Cai, Candès & Shen (2010, section 3.2)
solve SVT under general convex constraints: Uzawa's iteration on

    minimize    tau * ||X||_* + 1/2 ||X||_F^2
    subject to  |X_ij - M_ij| <= E_ij    for (i, j) in B      (the paper's (2), on its Omega)
                 X_ij = M_ij             for (i, j) in Q      (the paper's (3), on Omega^c)

where ``B`` (``box``) and ``Q`` are disjoint subsets of the observed entries; unobserved entries
are unconstrained (and so completed). Each box constraint ``-E <= X - M <= E`` is a pair of
linear inequalities with two non-negative multipliers ``s`` (for ``M - X <= E``) and ``y`` (for
``X - M <= E``); each equality has a free multiplier ``w``. With ``Y = P_Q(w) + P_B(s - y)``::

    X^k = D_tau(Y^{k-1})
    w^k = w^{k-1} + delta * P_Q(M - X^k)
    s^k = [s^{k-1} + delta * (P_B(M - X^k) - E)]_+
    y^k = [y^{k-1} + delta * (P_B(X^k - M) - E)]_+

The "kicking device" carries over exactly: while ``X = 0`` the updates are linear in ``k``, so
``Y^{k0} = k0 * delta * G`` with ``G = P_Q(M) + P_B(sign(M) (|M| - E)_+)`` and
``k0 = ceil(tau / (delta ||G||_2))``.

It stops when the constraint violation ``||V(X)||_F / ||P_Omega(M)||_F`` (``V`` = the part of
``X - M`` outside the boxes and off the equalities) is at most ``tol`` and the iterate has
settled (``||X^k - X^{k-1}||_F / ||X^k||_F <= tol``): a feasible iterate is not yet optimal,
the multipliers of the box constraints are still moving. The KKT conditions at the end are
reported in ``info["kkt"]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from . import register
from .linalg import shrink_singular_values
from .result import CompletionResult
from .svt import (
    _DIVERGED,
    DEFAULT_MAX_ITER,
    DEFAULT_TOL,
    _check_iter,
    _check_positive,
    default_tau,
    svt_result,
)

Array = NDArray[np.float64]

#: Step for the box problem: delta = DELTA_FACTOR * n1 n2 / |B u Q| (CCS's 1.2 / p).
DELTA_FACTOR = 1.2
#: ... but the box multipliers' step stays below 1: each box is two inequalities on the same
#: entry, so A stacks P_B twice and Uzawa's bound 2 / ||A||^2 halves there (CCS, section 3.2);
#: the equality multipliers keep CCS's step. Larger box steps oscillate or diverge on real
#: marker data (seen on c3d.org sample02 at delta 1.3).
BOX_DELTA_MAX = 0.95


def _as_box(box: ArrayLike | None, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    if box is None:
        return mask.copy()
    b = np.asarray(box)
    if b.shape != mask.shape:
        raise InputError(f"box mask shape {b.shape} differs from matrix shape {mask.shape}")
    if b.dtype != bool:
        raise InputError(f"box must be a boolean mask, got dtype {b.dtype}")
    return np.asarray(b & mask, dtype=bool)


def _as_eps(eps: ArrayLike | None, shape: tuple[int, int]) -> Array:
    if eps is None:
        raise InputError("svt-box needs eps, the half-width of each box (e.g. sigma_hat)")
    e = np.asarray(eps, dtype=np.float64)
    try:
        e = np.broadcast_to(e, shape).astype(np.float64, copy=True)
    except ValueError:
        raise InputError(
            f"eps must be a number or an array of the matrix shape {shape}, got shape {e.shape}"
        ) from None
    if not np.isfinite(e).all() or (e < 0).any():
        raise InputError("eps (the box half-widths) must be finite and >= 0")
    return e


def violation(
    x: Array, matrix: Array, box: NDArray[np.bool_], equal: NDArray[np.bool_], eps: Array
) -> Array:
    """Signed amount by which ``x`` breaks each constraint (0 where it holds).

    On ``equal`` it is ``x - matrix``; on ``box`` the part of ``x - matrix`` beyond ``+-eps``;
    elsewhere 0.
    """
    d = x - matrix
    out = np.zeros_like(d)
    out[equal] = d[equal]
    db = d[box]
    eb = eps[box]
    out[box] = np.sign(db) * np.maximum(np.abs(db) - eb, 0.0)
    return out


@register(
    "svt-box",
    kind="denoiser",
    options=("eps", "box", "tau", "delta", "tol", "max_iter", "callback"),
    required=("eps",),
)
def solve(
    matrix: Array,
    mask: NDArray[np.bool_],
    *,
    eps: ArrayLike | None = None,
    box: ArrayLike | None = None,
    tau: float | None = None,
    delta: float | None = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    callback: Callable[[int, Array, float], None] | None = None,
) -> CompletionResult:
    """SVT under ``|X - M| <= eps`` on ``box`` and ``X = M`` on the other observed entries.

    Parameters
    ----------
    matrix
        ``(n1, n2)`` float64, unobserved entries 0 (as :func:`rankfill.complete` passes it).
    mask
        True on observed entries. Unobserved entries carry no constraint.
    eps
        Half-width of each box: a number or an ``(n1, n2)`` array, >= 0 (the paper's
        ``sigma_hat``). ``eps = 0`` everywhere is plain SVT.
    box
        Boolean ``(n1, n2)``: True where the box constraint applies (the paper's Omega, the
        entries that may be noisy). Observed entries outside ``box`` must be matched exactly.
        Default: every observed entry is boxed.
    tau
        Threshold; default ``5 sqrt(n1 n2)`` as for SVT.
    delta
        Step; default ``1.2 n1 n2 / |observed|``.
    tol
        Tolerance of the relative constraint violation and of the relative change of ``X``.
    max_iter
        Iteration cap; reaching it gives ``converged=False`` and says so in ``message``.
    callback
        Called as ``callback(k, X, violation)`` after each iteration.

    Returns
    -------
    CompletionResult
        ``residual`` and ``history`` are the relative constraint violation; ``params`` the
        settings used; ``info`` the step of the box multipliers (``delta_box``), ``k0``, the
        counts of boxed and equal entries, and ``info["kkt"]`` the final KKT check:
        ``max_violation`` (largest absolute violation, in the
        matrix's units), ``violation`` (relative), ``complementarity`` (relative size of
        ``<s, E - (M - X)> + <y, E - (X - M)>``, 0 at an optimum) and ``dual_min`` (>= 0).
    """
    n1, n2 = matrix.shape
    in_box = _as_box(box, mask)
    equal = mask & ~in_box
    e = _as_eps(eps, (n1, n2))
    n_obs = int(mask.sum())
    tau_v = _check_positive("tau", default_tau((n1, n2)) if tau is None else tau)
    delta_default = DELTA_FACTOR * n1 * n2 / max(n_obs, 1)
    delta_v = _check_positive("delta", delta_default if delta is None else delta)
    # A given delta is used as given; the default box step keeps under the box bound.
    delta_b = min(delta_v, BOX_DELTA_MAX) if delta is None else delta_v
    tol_v = _check_positive("tol", tol)
    cap = _check_iter(max_iter)

    m = np.where(mask, matrix, 0.0)
    norm_obs = float(np.linalg.norm(m))
    params: dict[str, Any] = {
        "tau": tau_v,
        "delta": delta_v,
        "tol": tol_v,
        "max_iter": cap,
    }
    info: dict[str, Any] = {
        "delta_box": delta_b,
        "n_observed": n_obs,
        "n_box": int(in_box.sum()),
        "n_equal": int(equal.sum()),
        "eps_mean": float(e[in_box].mean()) if in_box.any() else 0.0,
    }

    # The kick: the dual after k0 steps at X = 0, in closed form.
    g = np.where(equal, m, 0.0)
    g[in_box] = np.sign(m[in_box]) * np.maximum(np.abs(m[in_box]) - e[in_box], 0.0)
    g_norm = float(np.linalg.norm(g, 2)) if g.any() else 0.0
    if g_norm == 0.0:
        # X = 0 satisfies every constraint and minimises the objective.
        info["k0"] = 0
        info["kkt"] = {"max_violation": 0.0, "violation": 0.0, "complementarity": 0.0}
        return svt_result(
            np.zeros_like(m),
            0,
            [],
            True,
            params,
            info,
            "X = 0 is feasible (every observation lies within its box of 0)",
        )
    k0 = max(1, math.ceil(tau_v / (delta_v * g_norm)))
    info["k0"] = k0
    kd = k0 * delta_v
    w = np.where(equal, kd * m, 0.0)
    # A smaller box step only keeps Y smaller, so X stays 0 for every k < k0 as before.
    kb = k0 * delta_b
    s = np.where(in_box, kb * np.maximum(m - e, 0.0), 0.0)
    y = np.where(in_box, kb * np.maximum(-m - e, 0.0), 0.0)

    history: list[float] = []
    x_prev = np.zeros_like(m)
    x = x_prev
    rank = 0
    converged = False
    message = ""
    change = math.inf
    for k in range(1, cap + 1):
        x, rank, _ = shrink_singular_values(w + s - y, tau_v)
        viol = violation(x, m, in_box, equal, e)
        res = float(np.linalg.norm(viol)) / norm_obs
        x_norm = float(np.linalg.norm(x))
        change = float(np.linalg.norm(x - x_prev)) / x_norm if x_norm > 0 else math.inf
        x_prev = x
        history.append(res)
        if callback is not None:
            callback(k, x, res)
        if not np.isfinite(res) or res > _DIVERGED:
            message = (
                f"diverged at iteration {k} (violation {res:.3g}); use a smaller delta "
                f"(was {delta_v:.4g})"
            )
            break
        if res <= tol_v and change <= tol_v:
            converged = True
            message = (
                f"converged in {k} iterations (violation {res:.3g}, change {change:.3g} "
                f"<= tol {tol_v:g})"
            )
            break
        r = m - x
        w[equal] += delta_v * r[equal]
        s[in_box] = np.maximum(s[in_box] + delta_b * (r[in_box] - e[in_box]), 0.0)
        y[in_box] = np.maximum(y[in_box] + delta_b * (-r[in_box] - e[in_box]), 0.0)
    else:
        message = (
            f"stopped at the iteration cap max_iter={cap} with violation {history[-1]:.3g}, "
            f"change {change:.3g} (tol {tol_v:g})"
        )
    info["kkt"] = kkt_report(x, m, in_box, equal, e, s, y, norm_obs)
    return svt_result(x, rank, history, converged, params, info, message)


def kkt_report(
    x: Array,
    m: Array,
    box: NDArray[np.bool_],
    equal: NDArray[np.bool_],
    eps: Array,
    s: Array,
    y: Array,
    norm_obs: float,
) -> dict[str, float]:
    """KKT residuals of the box problem at ``x`` with multipliers ``s, y`` (``w`` is free).

    Stationarity ``X = D_tau(Y)`` holds by construction, so what is left to check is primal
    feasibility and complementary slackness of the box multipliers.
    """
    viol = violation(x, m, box, equal, eps)
    r = m - x
    slack_lo = np.where(box, eps - r, 0.0)  # >= 0 when M - X <= E holds
    slack_hi = np.where(box, eps + r, 0.0)  # >= 0 when X - M <= E holds
    comp = float(np.sum(s * slack_lo) + np.sum(y * slack_hi))
    scale = float(np.sum((s + y) * eps))
    return {
        "max_violation": float(np.max(np.abs(viol))) if viol.size else 0.0,
        "violation": float(np.linalg.norm(viol)) / norm_obs if norm_obs > 0 else 0.0,
        "complementarity": abs(comp) / scale if scale > 0 else abs(comp),
        "dual_min": float(min(s.min(initial=0.0), y.min(initial=0.0))),
    }


__all__ = ["kkt_report", "solve", "violation"]
