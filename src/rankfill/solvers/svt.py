"""Singular Value Thresholding (Cai, Candès & Shen 2010), the paper's completion algorithm.

SVT solves ``min tau * ||X||_* + 1/2 ||X||_F^2  s.t.  P_Omega(X) = P_Omega(M)`` by Uzawa's
iteration on the dual::

    Y^0 = k0 * delta * P_Omega(M),        k0 = ceil(tau / (delta * ||P_Omega(M)||_2))
    X^k = D_tau(Y^{k-1})                  (singular value soft-thresholding)
    Y^k = Y^{k-1} + delta * P_Omega(M - X^k)

stopping when ``||P_Omega(X^k - M)||_F / ||P_Omega(M)||_F <= tol`` (CCS Algorithm 1, eq. 5.5).
The defaults are CCS's: ``tau = 5 sqrt(n1 n2)``, ``delta = 1.2 n1 n2 / |Omega|``, ``tol = 1e-4``.

CCS compute ``D_tau`` with a partial SVD (PROPACK) whose size grows by an increment ``l`` until a
singular value below ``tau`` shows up; that is only a way to get the singular values above
``tau`` cheaply. By default (``svd="lapack"``) ``D_tau`` is a thin LAPACK SVD of ``Y`` each
iteration, the faithful cost against which rankfill's own method is timed. Motion matrices have
few rows (3 per point), so ``svd="gram"`` computes the very same iterates exactly from the small
Gram matrix (:func:`~rankfill.solvers.linalg.shrink_singular_values`), several times faster.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import register
from .linalg import shrink_singular_values
from .result import CompletionResult

Array = NDArray[np.float64]

#: CCS's defaults for the threshold and the step: tau = TAU_FACTOR * sqrt(n1 n2),
#: delta = DELTA_FACTOR * n1 n2 / |Omega|.
TAU_FACTOR = 5.0
DELTA_FACTOR = 1.2
DEFAULT_TOL = 1e-4
DEFAULT_MAX_ITER = 1000

#: Stop as diverged when the residual exceeds this (a step ``delta`` >= 2 / p diverges).
_DIVERGED = 1e6


def default_tau(shape: tuple[int, int]) -> float:
    """CCS's threshold ``5 sqrt(n1 n2)`` (``5 n`` for a square ``n x n`` matrix)."""
    return TAU_FACTOR * math.sqrt(shape[0] * shape[1])


def default_delta(shape: tuple[int, int], n_observed: int) -> float:
    """CCS's step ``1.2 / p`` with ``p = |Omega| / (n1 n2)`` the fraction observed."""
    return DELTA_FACTOR * shape[0] * shape[1] / max(n_observed, 1)


def far_fills(matrix: Array, mask: NDArray[np.bool_], x: Array) -> int:
    """How many unobserved entries of ``x`` lie outside their row's observed range by more than
    that range's span (a row observed nowhere has no range and is not counted).

    SVT's residual is relative to ``||P_Omega(M)||``: on data far from the origin (a take
    recorded a kilometre from the lab's origin, a row's large mean) it is met while the
    unobserved entries are still near 0, and "converged" would hide fills that far off.
    """
    has = mask.any(axis=1) & (~mask).any(axis=1)
    if not has.any():
        return 0
    obs = np.where(mask[has], matrix[has], np.nan)
    lo = np.nanmin(obs, axis=1, keepdims=True)
    hi = np.nanmax(obs, axis=1, keepdims=True)
    span = hi - lo
    xs = x[has]
    far = ~mask[has] & ((xs < lo - span) | (xs > hi + span))
    return int(far.sum())


def _check_positive(name: str, value: float) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"SVT parameter {name} must be a positive number, got {value!r}")
    return v


def _check_iter(value: int) -> int:
    if int(value) != value or value < 1:
        raise InputError(f"SVT parameter max_iter must be a positive integer, got {value!r}")
    return int(value)


def svt_result(
    x: Array,
    rank: int,
    history: list[float],
    converged: bool,
    params: dict[str, Any],
    info: dict[str, Any],
    message: str,
) -> CompletionResult:
    """The record of an SVT-type run (``svt``, ``svt-box``) that stopped at iterate ``x``.

    Parameters
    ----------
    x
        The last iterate.
    rank
        Its rank.
    history
        The relative residual (or violation) of each iteration; empty when none ran.
    converged
        Whether the stopping criterion was met.
    params, info
        The settings used and what the run found.
    message
        How it stopped.

    Returns
    -------
    CompletionResult
        With one iteration per entry of ``history`` and its last value as the residual (0
        when none ran).
    """
    return CompletionResult(
        matrix=x,
        rank=int(rank),
        n_iter=len(history),
        converged=converged,
        residual=history[-1] if history else 0.0,
        history=np.asarray(history),
        params=params,
        info=info,
        message=message,
    )


@register("svt", options=("tau", "delta", "tol", "max_iter", "kick", "svd", "callback"))
def solve(
    matrix: Array,
    mask: NDArray[np.bool_],
    *,
    tau: float | None = None,
    delta: float | None = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    kick: bool = True,
    svd: str = "lapack",
    callback: Callable[[int, Array, float], None] | None = None,
) -> CompletionResult:
    """Complete ``matrix`` from the entries where ``mask`` is True with SVT.

    Parameters
    ----------
    matrix
        ``(n1, n2)`` float64 with unobserved entries 0 (as :func:`rankfill.complete` passes it).
    mask
        True on observed entries (the set Omega).
    tau
        Threshold of ``D_tau``; default ``5 sqrt(n1 n2)``. Larger tau gives lower-rank iterates
        and slower convergence; the solution tends to the minimum-nuclear-norm completion as
        tau grows.
    delta
        Step size; default ``1.2 n1 n2 / |Omega|``. CCS prove convergence for ``0 < delta < 2``
        with respect to the normalised operator, i.e. ``delta < 2 n1 n2 / |Omega|`` here in
        practice; larger steps diverge.
    tol
        Stop when ``||P_Omega(X - M)||_F / ||P_Omega(M)||_F <= tol``.
    max_iter
        Iteration cap; reaching it gives ``converged=False`` and says so in ``message``.
    kick
        Start from CCS's "kicking device" ``Y^0 = k0 delta P_Omega(M)``, which skips the first
        ``k0 - 1`` iterations whose iterate ``X`` would be 0; ``False`` starts from ``Y^0 = 0``
        (the same sequence of non-zero iterates, ``k0 - 1`` iterations later).
    svd
        How ``D_tau`` is computed: ``"lapack"`` (default, the faithful cost: a thin SVD of
        ``Y`` every iteration, as in CCS's and the paper's Matlab) or ``"gram"`` (the same
        iterates from the small Gram matrix, several times faster on wide motion matrices).
    callback
        Called as ``callback(k, X, residual)`` after each iteration.

    Returns
    -------
    CompletionResult
        ``matrix`` is the last iterate ``X^k`` (it matches the observed entries only to
        ``residual``); ``history`` holds the relative residual of each iteration; ``params``
        the settings used (defaults resolved); ``info`` the kick's ``k0``, ``n_observed`` and
        the rank at each iteration (``rank_history``).
    """
    n1, n2 = matrix.shape
    n_obs = int(mask.sum())
    tau_v = _check_positive("tau", default_tau((n1, n2)) if tau is None else tau)
    delta_v = _check_positive("delta", default_delta((n1, n2), n_obs) if delta is None else delta)
    tol_v = _check_positive("tol", tol)
    cap = _check_iter(max_iter)
    if svd not in ("lapack", "gram"):
        raise InputError(f"SVT parameter svd must be 'lapack' or 'gram', got {svd!r}")
    mode = "lapack" if svd == "lapack" else "auto"

    m_obs = np.where(mask, matrix, 0.0)
    norm_obs = float(np.linalg.norm(m_obs))
    params: dict[str, Any] = {
        "tau": tau_v,
        "delta": delta_v,
        "tol": tol_v,
        "max_iter": cap,
        "kick": bool(kick),
        "svd": svd,
    }
    info: dict[str, Any] = {"n_observed": n_obs}
    if norm_obs == 0.0:
        # X = 0 is the exact (and minimum-norm) completion of all-zero observations.
        info["k0"] = 0
        info["rank_history"] = np.zeros(0, dtype=int)
        return svt_result(
            np.zeros_like(matrix),
            0,
            [],
            True,
            params,
            info,
            "all observed entries are 0; the completion is 0",
        )

    if kick:
        spec = float(np.linalg.norm(m_obs, 2))
        k0 = max(1, math.ceil(tau_v / (delta_v * spec)))
        y = (k0 * delta_v) * m_obs
    else:
        k0 = 0
        y = np.zeros_like(m_obs)
    info["k0"] = k0

    history: list[float] = []
    ranks: list[int] = []
    x = np.zeros_like(m_obs)
    rank = 0
    converged = False
    message = ""
    for k in range(1, cap + 1):
        x, rank, _ = shrink_singular_values(y, tau_v, svd=mode)
        err = np.where(mask, m_obs - x, 0.0)
        res = float(np.linalg.norm(err)) / norm_obs
        history.append(res)
        ranks.append(rank)
        if callback is not None:
            callback(k, x, res)
        if not np.isfinite(res) or res > _DIVERGED:
            message = (
                f"diverged at iteration {k} (residual {res:.3g}); use a smaller delta "
                f"(was {delta_v:.4g})"
            )
            break
        if res <= tol_v:
            converged = True
            message = f"converged in {k} iterations (residual {res:.3g} <= tol {tol_v:g})"
            n_far = far_fills(m_obs, mask, x)
            info["n_far_fills"] = n_far
            if n_far:
                converged = False
                message = (
                    f"residual {res:.3g} <= tol {tol_v:g} after {k} iterations, but {n_far} of "
                    f"{mask.size - n_obs} filled entries lie more than their row's observed span "
                    "outside its observed range: SVT shrinks toward 0 and the tolerance is "
                    "relative, so data far from the origin is filled toward it (use auto, or "
                    "centre the rows)"
                )
            break
        y += delta_v * err
    else:
        message = (
            f"stopped at the iteration cap max_iter={cap} with residual {history[-1]:.3g} "
            f"> tol {tol_v:g}"
        )
    info["rank_history"] = np.asarray(ranks, dtype=int)
    return svt_result(x, rank, history, converged, params, info, message)


__all__ = [
    "DEFAULT_MAX_ITER",
    "DEFAULT_TOL",
    "default_delta",
    "default_tau",
    "far_fills",
    "solve",
]
