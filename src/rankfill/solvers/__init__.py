"""Matrix completion solvers, registered by name; :func:`complete` looks the name up.

A solver is a function ``(matrix, mask, **params) -> CompletionResult``. It receives a float64
matrix whose unobserved entries are 0 and a boolean mask (True = observed) that
:func:`complete` has validated; it must not modify either.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import inspect
import math
import numbers
import pkgutil
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..limits import MAX_COORDINATE, first_beyond
from .linalg import blas_threads
from .result import CompletionResult

Solver = Callable[..., CompletionResult]
Kind = Literal["completion", "denoiser"]


@dataclass(frozen=True)
class SolverSpec:
    """What a registered method is and accepts, declared at registration.

    Attributes
    ----------
    name
        Registered name.
    func
        ``(matrix, mask, **options) -> CompletionResult``.
    kind
        ``"completion"`` fills unobserved entries and keeps the observed ones (exactly, or to
        the relative ``residual`` it reports, for SVT-type iterates). ``"denoiser"`` changes
        observed entries; an unobserved entry comes back either NaN (left missing) or finite
        (filled by the same model), never as the 0 placeholder it was given.
    options
        Names of the keyword options the method accepts; anything else is refused by name.
    required
        The options without a default (a subset of ``options``); :func:`complete` refuses a
        call without them, by name.
    uses_constraints
        Whether the method takes distance constraints (``edges=``, ``lengths=``) between points.
    """

    name: str
    func: Solver
    kind: Kind = "completion"
    options: frozenset[str] = frozenset()
    uses_constraints: bool = False
    required: frozenset[str] = frozenset()


_REGISTRY: dict[str, SolverSpec] = {}
#: modules in this package that hold helpers, not solvers
_NOT_SOLVERS = {"result", "linalg"}
_loaded = False


def register(
    name: str,
    *,
    kind: Kind = "completion",
    options: Iterable[str] | None = None,
    uses_constraints: bool = False,
    required: Iterable[str] = (),
) -> Callable[[Solver], Solver]:
    """Decorator: register ``func`` as the method called ``name``.

    ``options`` names the keyword options the method accepts; when omitted they are the
    keyword-only or defaulted parameters of ``func`` after ``(matrix, mask)``. ``required``
    names those a call must give (see :class:`SolverSpec`).
    """

    def deco(func: Solver) -> Solver:
        opts = _declared_options(func) if options is None else frozenset(options)
        need = frozenset(required)
        if not need <= opts:
            raise ValueError(f"{name}: required options {sorted(need - opts)} are not options")
        _REGISTRY[name] = SolverSpec(name, func, kind, opts, uses_constraints, need)
        return func

    return deco


def _declared_options(func: Solver) -> frozenset[str]:
    import inspect

    params = list(inspect.signature(func).parameters.values())[2:]
    return frozenset(p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))


def _load_all() -> None:
    global _loaded
    if _loaded:
        return
    # Every public module here registers its solvers on import.
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_") and info.name not in _NOT_SOLVERS:
            importlib.import_module(f"{__name__}.{info.name}")
    _loaded = True


def available_methods(kind: Kind | None = None) -> list[str]:
    """Names of the registered methods, of one ``kind`` when given.

    Parameters
    ----------
    kind
        ``"completion"`` (gap fillers, for :func:`complete` and :func:`rankfill.fill`) or
        ``"denoiser"`` (for :func:`rankfill.denoise`); None for every method.

    Returns
    -------
    list of str
        The names, sorted.
    """
    _load_all()
    return sorted(n for n, s in _REGISTRY.items() if kind is None or s.kind == kind)


def solver_spec(method: str) -> SolverSpec:
    """What ``method`` is and accepts; :class:`InputError` listing the known methods otherwise."""
    _load_all()
    if method not in _REGISTRY:
        raise InputError(f"unknown method {method!r}; available: {', '.join(available_methods())}")
    return _REGISTRY[method]


def get_solver(method: str) -> Solver:
    """The function registered as ``method`` (see :func:`solver_spec`)."""
    return solver_spec(method).func


_KIND_USE = {
    "completion": "gap-filling method (use rankfill.fill)",
    "denoiser": "denoiser (use rankfill.denoise)",
}


def require_kind(method: str, kind: Kind, *, allow: Iterable[str] = ()) -> SolverSpec:
    """``method``'s spec when it is of ``kind`` (or among ``allow``); otherwise
    :class:`InputError` saying what it is and listing the methods of ``kind``.

    A denoiser given to ``fill`` would change observed samples and leave every gap unfilled; a
    completion method given to ``denoise`` would return the input unchanged.
    """
    spec = solver_spec(method)
    if spec.kind != kind and method not in set(allow):
        names = ", ".join(sorted({*available_methods(kind), *allow}))
        raise InputError(f"{method!r} is a {_KIND_USE[spec.kind]}; {kind} methods: {names}")
    return spec


def settings_and_findings(
    method: str, values: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split what a method used and found: its declared options (the record's ``params``) and
    everything else (the record's ``info``)."""
    options = solver_spec(method).options
    return (
        {k: v for k, v in values.items() if k in options},
        {k: v for k, v in values.items() if k not in options},
    )


def check_options(method: str, options: Iterable[str]) -> None:
    """Refuse, by name, options that ``method`` does not accept and required ones left out."""
    spec = solver_spec(method)
    given = set(options)
    unknown = sorted(given - spec.options)
    if unknown:
        accepted = ", ".join(sorted(spec.options)) or "none"
        raise InputError(
            f"method {method!r} does not take option(s) {', '.join(unknown)}; "
            f"it accepts: {accepted}"
        )
    missing = sorted(spec.required - given)
    if missing:
        raise InputError(f"method {method!r} needs option(s) {', '.join(missing)}")


def _whole(low: int, high: int) -> Callable[[Any], bool]:
    return lambda v: (
        isinstance(v, numbers.Integral) and not isinstance(v, bool) and low <= int(v) <= high
    )


def _real(low: float, high: float = math.inf, *, open_low: bool = False) -> Callable[[Any], bool]:
    def ok(v: Any) -> bool:
        if not isinstance(v, numbers.Real) or isinstance(v, bool):
            return False
        x = float(v)
        return math.isfinite(x) and (x > low if open_low else x >= low) and x <= high

    return ok


def _listed(item: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, list | tuple) and len(v) > 0 and all(item(x) for x in v)


def _fit_range(v: Any) -> bool:
    # Shares of the frame rate between the grid's 0.005 and 0.45: at least two cutoffs inside.
    fraction = _real(0.005, 0.45)
    return isinstance(v, list | tuple) and len(v) == 2 and all(map(fraction, v)) and v[0] < v[1]


def _flag(v: Any) -> bool:
    return isinstance(v, bool | np.bool_)


def _levels(v: Any) -> bool:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return a.ndim <= 1 and a.size > 0 and bool(np.isfinite(a).all() and (a > 0).all())


def _bounds(v: Any) -> bool:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return a.size > 0 and bool(np.isfinite(a).all() and (a >= 0).all())


def _unit(v: Any) -> bool:
    from ..units import conversion_factor

    try:
        conversion_factor(v, "m")
    except (InputError, TypeError, AttributeError):
        return False
    return isinstance(v, str)


#: What an option of that name must be, whichever method takes it (a solver may check more):
#: values checked once here, so that 0 iterations, a NaN tolerance or 1e9 folds are one named
#: error and not an AssertionError, a ZeroDivisionError or an endless loop deep in a solver.
OPTION_RULES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "max_iter": ("a whole number from 1 to 10000000", _whole(1, 10_000_000)),
    "n_folds": ("a whole number from 1 to 1000", _whole(1, 1000)),
    "n_lambdas": ("a whole number from 1 to 10000", _whole(1, 10_000)),
    "max_models": ("a whole number from 1 to 100", _whole(1, 100)),
    "max_train_frames": ("a whole number >= 1", _whole(1, 2**62)),
    "max_markers": ("a whole number >= 1", _whole(1, 2**62)),
    "seed": ("a whole number >= 0", _whole(0, 2**63 - 1)),
    "tol": ("a finite number > 0", _real(0.0, open_low=True)),
    "lam": ("a finite number >= 0", _real(0.0)),
    "lam_min_ratio": ("a number in (0, 1]", _real(0.0, 1.0, open_low=True)),
    "holdout_fraction": ("a fraction in (0, 1)", _real(0.0, 1.0 - 1e-12, open_low=True)),
    "validation_fraction": ("a fraction in (0, 1)", _real(0.0, 1.0 - 1e-12, open_low=True)),
    "mm_weight": ("a finite number > 0", _real(0.0, open_low=True)),
    "weight_scale": ("a finite number > 0", _real(0.0, open_low=True)),
    "guard": ("a finite number > 0", _real(0.0, open_low=True)),
    "center": ("True or False", _flag),
    "accelerate": ("True or False", _flag),
    "kick": ("True or False", _flag),
    "constraints": ("True or False", _flag),
    "bands": ("True or False", _flag),
    "local": ("True or False", _flag),
    "wiener": ("True or False", _flag),
    "bridge": ("True or False", _flag),
    "per_gap": ("True or False", _flag),
    "fallback": ("True or False", _flag),
    "order": ("a whole number from 1 to 10", _whole(1, 10)),
    "polyorder": ("a whole number from 0 to 10", _whole(0, 10)),
    "window": ("a whole number of frames >= 3", _whole(3, 2**62)),
    "dims": ("a whole number >= 1", _whole(1, 2**62)),
    "cutoff": ("a finite number of Hz > 0", _real(0.0, open_low=True)),
    "frame_rate": ("a finite number of Hz > 0", _real(0.0, open_low=True)),
    "tau": ("a finite number > 0", _real(0.0, open_low=True)),
    "delta": ("a finite number > 0", _real(0.0, open_low=True)),
    "distal_threshold": ("a finite number >= 0", _real(0.0)),
    "min_cum_sv": ("a number in (0, 1]", _real(0.0, 1.0, open_low=True)),
    "sigma": ("a finite number > 0, or one per row", _levels),
    "rank": ("a whole number >= 1", _whole(1, 2**62)),
    "energy": ("a share in (0, 1]", _real(0.0, 1.0, open_low=True)),
    "eps": ("a finite number >= 0, or an array of them", _bounds),
    "units": ("a length unit such as 'mm'", _unit),
    "callback": ("a function", callable),
    "models": ("a list of model names", _listed(lambda x: isinstance(x, str))),
    "edge_models": ("a list of model names", _listed(lambda x: isinstance(x, str))),
    "ranks": ("a list of whole numbers >= 1", _listed(_whole(1, 10**6))),
    "pca_widths": ("a list of numbers > 0", _listed(_real(0.0, open_low=True))),
    "fit_range": (
        "a pair (low, high) of shares of the frame rate, 0.005 <= low < high <= 0.45",
        _fit_range,
    ),
}


def check_option_values(method: str, options: dict[str, Any]) -> None:
    """Refuse, by name, option values that :data:`OPTION_RULES` says no method can use; None
    stands for the method's default where that default is None."""
    defaults = _option_defaults(method)
    for name, value in options.items():
        rule = OPTION_RULES.get(name)
        if rule is None or (value is None and defaults.get(name, 0) is None):
            continue
        what, ok = rule
        if not ok(value):
            raise InputError(f"method {method!r}: {name} must be {what}, got {value!r}")


@functools.cache
def _option_defaults(method: str) -> dict[str, Any]:
    fn = get_solver(method)
    return {
        k: p.default
        for k, p in inspect.signature(fn).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


def validate(
    matrix: ArrayLike, mask: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Check a matrix and observation mask once, at the boundary.

    ``mask`` True means observed. When ``mask`` is None it is derived from the NaNs of
    ``matrix``. Observed entries must be finite (an infinity is refused, also where ``mask``
    is None), and complex numbers are refused. Returns a float64 copy with unobserved entries
    set to 0 and a boolean mask.
    """
    # C order: solvers index flat copies of the matrix, and a transposed input (the natural
    # ``positions.reshape(F, -1).T``) must give what its contiguous copy gives.
    if np.iscomplexobj(matrix):
        raise InputError("matrix must hold real numbers, not complex ones")
    try:
        m = np.array(matrix, dtype=np.float64, order="C", copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"matrix must hold numbers: {exc}") from None
    if m.ndim != 2:
        raise InputError(f"matrix must be 2-D, got shape {m.shape}")
    if m.size == 0:
        raise InputError("matrix is empty")
    if mask is None:
        # NaN is missing; an infinity is refused below, as a Motion refuses it.
        obs = ~np.isnan(m)
    else:
        given = np.asarray(mask)
        if given.dtype != bool and not (
            np.issubdtype(given.dtype, np.number) and np.isin(given, (0, 1)).all()
        ):
            # 0.5 or 2 would be "observed" to numpy; a mask says observed or not.
            raise InputError("mask must be boolean (True where observed), or of 0s and 1s")
        obs = np.array(given, dtype=bool, order="C", copy=True)
        if obs.shape != m.shape:
            raise InputError(f"mask shape {obs.shape} differs from matrix shape {m.shape}")
    bad = obs & ~np.isfinite(m)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputError(
            f"{int(bad.sum())} observed entries are NaN or infinite (first at row {r}, column {c})"
        )
    if not obs.any():
        raise InputError("no observed entries: nothing to complete from")
    m[~obs] = 0.0
    far = first_beyond(m)
    if far is not None:
        r, c = far
        raise InputError(
            f"entry at row {r}, column {c} is {m[r, c]:g}: beyond any capture volume "
            f"(|value| > {MAX_COORDINATE:g}); a stray value: mark it missing (NaN)"
        )
    return m, obs


#: Matrices up to this many entries are solved with one BLAS thread.
SINGLE_THREAD_ENTRIES = 4_000_000


def _blas_threads(n_entries: int) -> contextlib.AbstractContextManager[object]:
    """One BLAS thread for motion-sized matrices.

    Their products and eigendecompositions are small: extra BLAS threads barely help, and on a
    busy machine they spin against each other (measured: a 93 x 316 SVD 10-30x slower with two
    threads on two loaded cores).
    """
    return blas_threads(None if n_entries > SINGLE_THREAD_ENTRIES else 1)


def complete(
    matrix: ArrayLike, mask: ArrayLike | None = None, method: str = "auto", **params: Any
) -> CompletionResult:
    """Complete a partially observed matrix.

    Parameters
    ----------
    matrix
        ``(n_rows, n_cols)``; for motions the layout of :meth:`Motion.to_matrix` (3 rows per point,
        one column per frame). Unobserved entries may hold anything (NaN included).
    mask
        Boolean, True on observed entries. Derived from the NaNs of ``matrix`` when omitted.
    method
        Registered name: ``"auto"`` (rankfill's default), ``"svt"`` (the paper's faithful SVT),
        ``"tsvd"``, ``"linear"``, ``"pchip"``, ``"spline"``, ``"pca"`` (Gløersen & Federolf),
        ``"softimpute"``, ... see :func:`available_methods`.
    **params
        Method parameters; every default is overridable.

    Returns
    -------
    CompletionResult
        The completed matrix and what the solver did. Gap-filling methods return observed
        entries as given; SVT-type methods return their iterate, which only approximates them
        (to the reported ``residual``).
    """
    check_options(method, params)
    check_option_values(method, params)
    solver = get_solver(method)
    m, obs = validate(matrix, mask)
    t0 = time.perf_counter()
    with _blas_threads(m.size):
        result = solver(m, obs, **params)
    result.seconds = time.perf_counter() - t0
    result.method = method
    return result


__all__ = [
    "OPTION_RULES",
    "CompletionResult",
    "SolverSpec",
    "available_methods",
    "check_option_values",
    "check_options",
    "complete",
    "get_solver",
    "register",
    "require_kind",
    "settings_and_findings",
    "solver_spec",
    "validate",
]
