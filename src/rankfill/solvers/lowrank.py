"""``lowrank``: fixed-rank iterative fill (hard impute) from a PCHIP start."""

from __future__ import annotations

import numbers

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import register
from ._auto_core import hard_impute, is_triplets, pchip_start
from .linalg import relative_residual
from .result import CompletionResult


@register("lowrank")
def solve(
    matrix: NDArray[np.float64],
    mask: NDArray[np.bool_],
    *,
    rank: int = 8,
    center: bool | None = None,
    max_iter: int = 500,
    tol: float = 1e-5,
    accelerate: bool = True,
) -> CompletionResult:
    """Fill the unobserved entries with a rank-``rank`` model, iterating to a fixed point.

    Starts from PCHIP over time (ends held), then repeats ``Z[miss] <- P_r(Z - c)[miss] + c``
    where ``P_r`` is the best rank-r approximation and ``c`` the per-frame centroid of the
    points (removed when rows are point triplets, so translation need not be low rank).

    Parameters
    ----------
    matrix, mask
        As validated by :func:`rankfill.complete` (True = observed).
    rank
        Rank of the model, >= 1 (clipped to the matrix size).
    center
        Remove the per-frame centroid; default: when ``n_rows % 3 == 0``.
    max_iter, tol
        Iteration cap and tolerance on the relative change of the filled entries.
    accelerate
        Over-relax the fixed-point update (fewer iterations, same fixed point).

    Returns
    -------
    CompletionResult
        Observed entries unchanged. ``residual`` is the rank-r model's relative misfit on the
        observed entries; ``history`` the relative change per iteration.
    """
    if isinstance(rank, bool) or not isinstance(rank, numbers.Integral) or rank < 1:
        raise InputError(f"rank must be an integer >= 1, got {rank!r}")
    asked = int(rank)
    rank = int(min(rank, min(matrix.shape)))
    if center is None:
        center = is_triplets(matrix.shape[0])
    elif center and not is_triplets(matrix.shape[0]):
        raise InputError(f"center=True needs point triplets; got {matrix.shape[0]} rows")
    z0 = pchip_start(matrix, mask)
    res = hard_impute(
        matrix, mask, rank, z0, center=center, max_iter=max_iter, tol=tol, accelerate=accelerate
    )
    out = np.where(mask, matrix, res.z)
    # A model as wide as the matrix is the matrix: nothing is inferred, the start stays.
    note = (
        f"; rank {asked} capped to {rank}, the matrix's smaller side: a full-rank model "
        "leaves the missing entries at their PCHIP start"
        if asked > rank
        else "; a full-rank model leaves the missing entries at their PCHIP start"
        if rank == min(matrix.shape) and not mask.all()
        else ""
    )
    return CompletionResult(
        matrix=out,
        rank=rank,
        n_iter=res.n_iter,
        converged=res.converged,
        residual=relative_residual(res.low, matrix, mask),
        history=np.asarray(res.history),
        params={
            "rank": rank,
            "center": bool(center),
            "max_iter": max_iter,
            "tol": tol,
            "accelerate": accelerate,
        },
        message=(
            f"converged in {res.n_iter} iterations"
            if res.converged
            else f"stopped at max_iter={max_iter} (last change {res.history[-1]:.2g})"
        )
        + note,
        info={"rank_requested": asked} if asked > rank else {},
    )
