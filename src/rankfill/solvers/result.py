"""The record every solver returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..jsonable import to_jsonable

#: Arrays up to this many entries are listed in :meth:`CompletionResult.summary`.
_SUMMARY_ARRAY = 64


@dataclass
class CompletionResult:
    """What a completion or denoising solver did (cf. ``scipy.optimize.OptimizeResult``).

    Attributes
    ----------
    matrix
        The completed matrix, same shape as the input.
    rank
        Numerical rank of ``matrix`` (or of the low-rank part the method used); None where rank
        does not apply (interpolation, per-gap regressions).
    n_iter
        Iterations run (0 for direct methods such as interpolation).
    converged
        Whether the stopping criterion was met before the iteration cap.
    residual
        Final relative residual on the observed entries,
        ``||P_Omega(X - M)||_F / ||P_Omega(M)||_F``.
    history
        Residual per iteration.
    seconds
        Wall time of the solve.
    method
        Registered name of the method.
    params
        The settings used: every option of the method that shaped the result, with its default
        or data-derived default resolved (keys are option names of the method, see
        :func:`rankfill.solvers.solver_spec`).
    message
        One line on how it stopped.
    info
        What the solver found or chose on the data (e.g. the iteration it started at, a
        validation score, the models it picked, a KKT check); never a setting.
    """

    matrix: NDArray[np.float64]
    rank: int | None
    n_iter: int
    converged: bool
    residual: float
    history: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    seconds: float = 0.0
    method: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    message: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The scalar fields as a JSON-friendly dict (no matrix, no history)."""
        return {
            "method": self.method,
            "rank": None if self.rank is None else int(self.rank),
            "n_iter": int(self.n_iter),
            "converged": bool(self.converged),
            "residual": float(self.residual),
            "seconds": float(self.seconds),
            "message": self.message,
            "params": to_jsonable(self.params, max_array=_SUMMARY_ARRAY),
            "info": to_jsonable(self.info, max_array=_SUMMARY_ARRAY),
        }

    def __repr__(self) -> str:
        return (
            f"CompletionResult(method={self.method!r}, shape={self.matrix.shape}, "
            f"rank={self.rank}, "
            f"n_iter={self.n_iter}, converged={self.converged}, residual={self.residual:.3g}, "
            f"seconds={self.seconds:.3g})"
        )


def direct_result(
    matrix: NDArray[np.float64],
    info: dict[str, Any],
    message: str,
    params: dict[str, Any] | None = None,
) -> CompletionResult:
    """The record of a direct (non-iterative) fill that keeps the observed entries.

    Parameters
    ----------
    matrix
        The filled matrix (observed entries unchanged, so the residual is 0).
    info
        What the fill found on the data.
    message
        One line on what it did.
    params
        The options that shaped it, defaults resolved.

    Returns
    -------
    CompletionResult
        With no rank, no iterations, converged and a zero residual.
    """
    return CompletionResult(
        matrix=matrix,
        rank=None,
        n_iter=0,
        converged=True,
        residual=0.0,
        params=dict(params or {}),
        info=info,
        message=message,
    )
