"""scikit-learn compatible imputers built on rankfill's matrix completion.

Layout: ``X`` is ``(n_samples, n_features)`` with NaN where missing, the scikit-learn
convention. For motion data a sample is a **frame** and a feature a **coordinate**, so ``X`` is
the transpose of :meth:`Motion.to_matrix`: ``X = motion.to_matrix().T`` (columns x1, y1, z1,
x2, ...). The imputers transpose ``X`` before calling :func:`rankfill.complete`, so the solver
sees the same ``(3P, F)`` layout as everywhere else in rankfill.

Fitting and transforming: matrix completion is transductive (it has no model to apply to new
rows), so ``fit(X)`` completes ``X`` and keeps its rows and that solve (``result_``);
``transform(X2)`` completes ``X2`` stacked under the stored rows (``joint=True``, the default:
the stored frames inform the low-rank structure) and returns the rows of ``X2``, or completes
``X2`` alone (``joint=False``). ``transform`` of the very rows seen in ``fit`` reuses the fit's
solve, so ``fit_transform(X)`` solves once. ``transform`` never changes the imputer. Observed
entries are returned unchanged.

The method is looked up when ``fit`` runs, not at import time, and the imputer's settings are
checked against it there (:func:`rankfill.solvers.check_options`). scikit-learn is not needed
to use them: they implement ``get_params``/``set_params``/``fit``/``transform``/
``fit_transform`` themselves, following its conventions, and pass
``sklearn.utils.estimator_checks.check_estimator`` (the test suite runs it). Errors are
:class:`~rankfill.InputError`, a :class:`ValueError` as scikit-learn expects.
"""

from __future__ import annotations

import inspect
import warnings
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError
from .solvers.result import CompletionResult

Array = NDArray[np.float64]


class NotNumericError(InputError, TypeError):
    """``X`` holds values that are not numbers (a :class:`TypeError` too, as numpy raises)."""


class _CompletionImputer:
    """Shared machinery; subclasses set :attr:`method`, list their parameters in ``__init__``
    (which only stores them, as scikit-learn requires) and map them to solver options."""

    #: registered completion method this imputer calls
    method: ClassVar[str] = ""
    joint: bool = True

    # ------------------------------------------------------------------ sklearn protocol
    @classmethod
    def _get_param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return sorted(p.name for p in sig.parameters.values() if p.name != "self")

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters by name (``deep`` is accepted for compatibility)."""
        return {name: getattr(self, name) for name in self._get_param_names()}

    def set_params(self, **params: Any) -> _CompletionImputer:
        """Set constructor parameters; unknown names raise :class:`ValueError` like sklearn."""
        valid = set(self._get_param_names())
        for key, value in params.items():
            if key not in valid:
                raise ValueError(
                    f"invalid parameter {key!r} for {type(self).__name__}; valid: {sorted(valid)}"
                )
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def __sklearn_tags__(self) -> Any:
        # Only scikit-learn calls this, so importing it here keeps it an optional dependency.
        from sklearn.utils import InputTags, Tags, TargetTags, TransformerTags

        return Tags(
            estimator_type=None,
            target_tags=TargetTags(required=False),
            transformer_tags=TransformerTags(),
            input_tags=InputTags(allow_nan=True),
        )

    # ------------------------------------------------------------------ work
    def _solver_options(self) -> dict[str, Any]:
        """The solver options this imputer's parameters stand for (None = solver default)."""
        raise NotImplementedError

    def _check_X(self, X: ArrayLike, *, fitting: bool) -> Array:
        """``X`` as a float64 copy, checked once (as ``sklearn.utils.check_array`` would)."""
        from scipy import sparse

        if sparse.issparse(X):
            raise InputError("sparse input is not supported: pass a dense array with NaN gaps")
        if not fitting and not hasattr(self, "X_fit_"):
            raise InputError(f"this {type(self).__name__} is not fitted yet; call fit first")
        try:
            raw = np.asarray(X)
            if raw.dtype.kind == "c":
                raise InputError("Complex data not supported")
            arr = np.array(raw, dtype=np.float64, copy=True)
        except TypeError as exc:
            raise NotNumericError(f"X must be numeric: {exc}") from None
        except ValueError as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"X must be numeric: {exc}") from None
        if arr.ndim != 2:
            raise InputError(
                f"Expected a 2-D array (n_samples, n_features), got shape {arr.shape}. "
                "Reshape your data with X.reshape(-1, 1) for a single feature or "
                "X.reshape(1, -1) for a single sample"
            )
        for axis, what in ((0, "sample"), (1, "feature")):
            if arr.shape[axis] == 0:
                raise InputError(
                    f"Found array with 0 {what}(s) (shape={arr.shape}) while a minimum of 1 is "
                    "required."
                )
        if np.isinf(arr).any():
            raise InputError("X contains infinite values; use NaN for missing entries")
        if not fitting and arr.shape[1] != self.n_features_in_:
            raise InputError(
                f"X has {arr.shape[1]} features, but {type(self).__name__} is expecting "
                f"{self.n_features_in_} features as input"
            )
        return arr

    def _solve(self, arr: Array) -> CompletionResult:
        from .solvers import complete

        opts = {k: v for k, v in self._solver_options().items() if v is not None}
        result = complete(arr.T, np.isfinite(arr.T), method=self.method, **opts)
        if not result.converged and result.message.startswith("diverged"):
            # A diverged SVT moved observed entries by 1e8 and the imputer said nothing (its
            # other stops, the iteration cap, are in result_ as scikit-learn's n_iter_ is).
            warnings.warn(
                f"{type(self).__name__}: the {self.method} solve {result.message}",
                UserWarning,
                stacklevel=3,
            )
        return result

    def fit(self, X: ArrayLike, y: Any = None) -> _CompletionImputer:
        """Check ``X``, complete it and keep its rows for :meth:`transform`."""
        from .solvers import check_options

        opts = {k: v for k, v in self._solver_options().items() if v is not None}
        check_options(self.method, opts)  # the method exists and takes these settings
        arr = self._check_X(X, fitting=True)
        if not np.isfinite(arr).any():
            raise InputError("X has no observed entries")
        empty = np.flatnonzero(~np.isfinite(arr).any(axis=0))
        if empty.size:
            # Nothing of them was seen: their values are the model's guess alone.
            warnings.warn(
                f"{type(self).__name__}: feature(s) {empty[:10].tolist()} have no observed "
                "value; they are imputed from the other features alone",
                UserWarning,
                stacklevel=2,
            )
        self.result_ = self._solve(arr)
        self.X_fit_ = arr
        self.n_features_in_ = arr.shape[1]
        self.n_iter_ = max(1, int(self.result_.n_iter))
        return self

    def transform(self, X: ArrayLike) -> Array:
        """``X`` with its NaN entries completed; see the module docstring for ``joint``."""
        arr = self._check_X(X, fitting=False)
        observed = np.isfinite(arr)
        if observed.all():
            return arr
        if arr.shape == self.X_fit_.shape and np.array_equal(arr, self.X_fit_, equal_nan=True):
            return np.where(observed, arr, self.result_.matrix.T)
        if not self.joint:
            return np.where(observed, arr, self._solve(arr).matrix.T)
        stacked = self._solve(np.vstack([self.X_fit_, arr])).matrix.T
        return np.where(observed, arr, stacked[self.X_fit_.shape[0] :])

    def fit_transform(self, X: ArrayLike, y: Any = None) -> Array:
        """Fit on ``X`` and return it completed (one solve)."""
        return self.fit(X).transform(X)


class SVTImputer(_CompletionImputer):
    """Impute NaN entries with the paper's SVT (the ``"svt"`` method).

    Parameters
    ----------
    tau, delta, tol, max_iter
        Passed to the ``svt`` solver when not None (its defaults otherwise).
    joint
        Complete the rows given to :meth:`transform` together with those seen in :meth:`fit`.

    Attributes
    ----------
    X_fit_
        The rows seen in :meth:`fit`.
    n_features_in_
        Number of features seen in :meth:`fit`.
    result_
        The :class:`~rankfill.CompletionResult` of the fit's solve.
    n_iter_
        Iterations of that solve (at least 1).
    """

    method = "svt"

    def __init__(
        self,
        tau: float | None = None,
        delta: float | None = None,
        tol: float | None = None,
        max_iter: int | None = None,
        joint: bool = True,
    ) -> None:
        self.tau = tau
        self.delta = delta
        self.tol = tol
        self.max_iter = max_iter
        self.joint = joint

    def _solver_options(self) -> dict[str, Any]:
        return {"tau": self.tau, "delta": self.delta, "tol": self.tol, "max_iter": self.max_iter}


class LowRankImputer(_CompletionImputer):
    """Impute NaN entries with a fixed-rank model (the ``"lowrank"`` method, hard impute).

    For rankfill's validated default on motion data, ``rankfill.complete(X.T, method="auto")``;
    this imputer is what its name says, one rank-``rank`` model, predictable in a pipeline.

    Parameters
    ----------
    rank, center, max_iter, tol
        Passed to the ``lowrank`` solver when not None (its defaults otherwise: rank 8,
        centring when the features are point triplets).
    joint
        Complete the rows given to :meth:`transform` together with those seen in :meth:`fit`.

    Attributes
    ----------
    X_fit_, n_features_in_, result_, n_iter_
        As for :class:`SVTImputer`.
    """

    method = "lowrank"

    def __init__(
        self,
        rank: int | None = None,
        center: bool | None = None,
        max_iter: int | None = None,
        tol: float | None = None,
        joint: bool = True,
    ) -> None:
        self.rank = rank
        self.center = center
        self.max_iter = max_iter
        self.tol = tol
        self.joint = joint

    def _solver_options(self) -> dict[str, Any]:
        return {
            "rank": self.rank,
            "center": self.center,
            "max_iter": self.max_iter,
            "tol": self.tol,
        }


__all__ = ["LowRankImputer", "SVTImputer"]
