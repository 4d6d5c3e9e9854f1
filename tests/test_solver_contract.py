"""The contract every registered method keeps, checked over ``available_methods()``.

Only the registration spec is used (kind, options, required), so a method added later is
checked as soon as it registers. The data is a motion-shaped matrix (3 rows per point, one
column per frame): rank 4, smooth in time, with per-point gaps inside the take.
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from rankfill import complete
from rankfill.errors import InputError
from rankfill.solvers import CompletionResult, available_methods, solver_spec, validate
from rankfill.solvers.linalg import relative_residual

N_POINTS, N_FRAMES = 8, 160
NOISE = 0.5  # standard deviation of the noise the denoisers get


def _truth() -> np.ndarray:
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 2.0, N_FRAMES)
    temporal = np.stack([np.sin(2 * np.pi * f * t + p) for f, p in [(0.5, 0), (1, 1), (1.5, 2)]])
    loadings = rng.normal(scale=40.0, size=(3 * N_POINTS, 3))
    offsets = rng.normal(scale=300.0, size=(3 * N_POINTS, 1))  # mm-like marker positions
    return loadings @ temporal + offsets


def _gaps() -> np.ndarray:
    """Observed mask: three points lose all three coordinates for runs inside the take."""
    obs = np.ones((3 * N_POINTS, N_FRAMES), dtype=bool)
    for point, start, stop in [(1, 30, 45), (4, 70, 95), (6, 120, 128), (1, 100, 104)]:
        obs[3 * point : 3 * point + 3, start:stop] = False
    return obs


TRUTH = _truth()
OBSERVED = _gaps()
NOISY = TRUTH + np.random.default_rng(8).normal(scale=NOISE, size=TRUTH.shape)

#: Values for options a method requires, by option name; a method requiring another option
#: fails :func:`_required` with a message saying what to add here.
REQUIRED_VALUES = {"eps": 2 * NOISE}

#: Methods whose ``params`` still carry findings (owned by other sessions, migrating to
#: ``info``). Strict: when one is migrated its xfail turns into a failure, so the name is
#: removed here.
_PARAMS_NOT_YET_SETTINGS: set[str] = set()


def _required(method: str) -> dict[str, object]:
    spec = solver_spec(method)
    unknown = spec.required - set(REQUIRED_VALUES)
    assert not unknown, f"{method} requires {sorted(unknown)}: add test values to REQUIRED_VALUES"
    return {k: REQUIRED_VALUES[k] for k in spec.required}


def _inputs(method: str) -> tuple[np.ndarray, np.ndarray]:
    """The problem a method of this kind solves: gaps to fill, or noise to remove."""
    if solver_spec(method).kind == "denoiser":
        return NOISY, np.ones_like(OBSERVED)
    return TRUTH, OBSERVED


METHODS = available_methods()


COMPLETIONS = [m for m in METHODS if solver_spec(m).kind == "completion"]
DENOISERS = [m for m in METHODS if solver_spec(m).kind == "denoiser"]


@functools.cache
def _solve(method: str) -> CompletionResult:
    """Each method's result on its problem, solved once for the tests that read it."""
    matrix, mask = _inputs(method)
    return complete(np.where(mask, matrix, np.nan), mask, method=method, **_required(method))


@pytest.fixture(params=METHODS)
def solved(request: pytest.FixtureRequest) -> tuple[str, CompletionResult]:
    return request.param, _solve(request.param)


def test_every_method_declares_a_kind_and_its_options() -> None:
    assert METHODS, "no method registered"
    for method in METHODS:
        spec = solver_spec(method)
        assert spec.kind in ("completion", "denoiser")
        assert spec.required <= spec.options
        assert available_methods(kind=spec.kind).count(method) == 1


def test_shape_finite_and_a_json_summary(solved: tuple[str, CompletionResult]) -> None:
    method, res = solved
    assert res.method == method
    assert res.matrix.shape == TRUTH.shape and res.matrix.dtype == np.float64
    assert np.isfinite(res.matrix).all(), f"{method} left non-finite entries"
    assert np.isfinite(res.residual) and res.residual >= 0
    assert res.rank is None or (isinstance(res.rank, int) and 0 <= res.rank <= min(TRUTH.shape))
    assert res.n_iter >= 0 and res.seconds >= 0
    json.dumps(res.summary())  # raises on anything JSON cannot write


def test_params_are_settings(
    solved: tuple[str, CompletionResult], request: pytest.FixtureRequest
) -> None:
    method, res = solved
    if method in _PARAMS_NOT_YET_SETTINGS:
        reason = f"{method} still reports findings in params"
        request.applymarker(pytest.mark.xfail(reason=reason, strict=True))
    spec = solver_spec(method)
    assert set(res.params) <= spec.options, (
        f"{method}: params {sorted(set(res.params) - spec.options)} are not options "
        "(findings belong in info)"
    )


@pytest.mark.parametrize("method", COMPLETIONS)
def test_completion_keeps_observed_entries_and_fills_gaps(method: str) -> None:
    res = _solve(method)
    # Exact methods report residual 0 and must return the observations as given; SVT-type
    # iterates match them to the relative residual they report.
    misfit = relative_residual(res.matrix, TRUTH, OBSERVED)
    assert misfit <= res.residual * (1 + 1e-9) + 1e-12, (method, misfit, res.residual)
    if res.residual == 0:
        assert np.array_equal(res.matrix[OBSERVED], TRUTH[OBSERVED])
    # The gaps are filled, not handed back as the 0 placeholders the solver was given (how
    # well is the benchmark's question: the faithful SVT, say, fills these gaps poorly).
    assert not (res.matrix[~OBSERVED] == 0).any(), method


@pytest.mark.parametrize("method", DENOISERS)
def test_denoiser_stays_close_to_the_data(method: str) -> None:
    res = _solve(method)
    change = np.sqrt(np.mean((res.matrix - NOISY) ** 2))
    spread = np.sqrt(np.mean((NOISY - NOISY.mean(axis=1, keepdims=True)) ** 2))
    assert 0 < change < 0.1 * spread, (method, change, spread)


@pytest.mark.parametrize("method", DENOISERS)
def test_denoiser_leaves_gaps_missing_or_fills_them(method: str) -> None:
    """An unobserved entry comes back NaN or as an estimate, never as its 0 placeholder."""
    res = complete(np.where(OBSERVED, NOISY, np.nan), OBSERVED, method=method, **_required(method))
    assert np.isfinite(res.matrix[OBSERVED]).all()
    gap = res.matrix[~OBSERVED]
    assert not np.isinf(gap).any() and not (gap == 0).any(), method


@pytest.mark.parametrize("method", METHODS)
def test_inputs_not_modified(method: str) -> None:
    matrix, mask = _inputs(method)
    m, obs = validate(np.where(mask, matrix, np.nan), mask)
    m0, obs0 = m.copy(), obs.copy()
    solver_spec(method).func(m, obs, **_required(method))
    assert np.array_equal(m, m0) and np.array_equal(obs, obs0), f"{method} modified its input"


@pytest.mark.parametrize("method", METHODS)
def test_deterministic(method: str) -> None:
    matrix, mask = _inputs(method)
    data = np.where(mask, matrix, np.nan)
    opts = _required(method)
    if "seed" in solver_spec(method).options:
        opts["seed"] = 3
    a = complete(data, mask, method=method, **opts).matrix
    b = complete(data, mask, method=method, **opts).matrix
    assert np.array_equal(a, b), f"{method} gave two answers for one seed"


@pytest.mark.parametrize("method", METHODS)
def test_unknown_option_refused_by_name(method: str) -> None:
    matrix, mask = _inputs(method)
    with pytest.raises(InputError) as err:
        complete(matrix, mask, method=method, no_such_option=1, **_required(method))
    msg = str(err.value)
    assert repr(method) in msg and "no_such_option" in msg
    for option in solver_spec(method).options:
        assert option in msg, f"{method}: message does not list accepted option {option}"


@pytest.mark.parametrize("method", [m for m in METHODS if solver_spec(m).required])
def test_required_option_refused_when_missing(method: str) -> None:
    matrix, mask = _inputs(method)
    with pytest.raises(InputError, match="needs option"):
        complete(matrix, mask, method=method)


def test_option_values_no_method_can_use_are_refused_by_name() -> None:
    # Names were checked, values not: max_iter=0 gave an AssertionError, n_folds=10**9 ran
    # without end, lam=nan a rank-0 fill, center="no" centring on.
    from rankfill.solvers import OPTION_RULES

    m = np.arange(60, dtype=float).reshape(6, 10) + np.random.default_rng(0).normal(size=(6, 10))
    m[2, 3] = np.nan
    checked = 0
    for method in available_methods():
        for name in sorted(solver_spec(method).options & set(OPTION_RULES)):
            extra = {"eps": 1.0} if method == "svt-box" and name != "eps" else {}
            with pytest.raises(InputError, match=f"{name} must be"):
                complete(m, method=method, **extra, **{name: "x"})
            checked += 1
    assert checked > 40
    for bad in ({"max_iter": 0}, {"tol": float("nan")}, {"center": "no"}):
        with pytest.raises(InputError, match="must be"):
            complete(m, method="lowrank", **bad)
    with pytest.raises(InputError, match="n_folds must be"):
        complete(m, method="auto", n_folds=10**9)


def test_donor_fills_record_their_settings() -> None:
    # Their params were empty although n_donors, fallback, max_spread shape the fill.
    m = np.arange(120, dtype=float).reshape(12, 10) + np.random.default_rng(1).normal(size=(12, 10))
    m[0:3, 4:6] = np.nan
    for method in ("rigid", "segment", "pattern"):
        res = complete(m, method=method)
        assert set(res.params) == solver_spec(method).options, method
    assert complete(m, method="rigid", n_donors=4).params["n_donors"] == 4


def test_a_noise_level_per_row_of_the_wrong_length_is_refused() -> None:
    m = np.random.default_rng(2).normal(size=(6, 50))
    for method in ("lowrank-smooth", "tsvd-denoise"):
        with pytest.raises(InputError, match="sigma gives 2 levels for a matrix of 6 rows"):
            complete(m, method=method, sigma=[1.0, 2.0])  # was an IndexError
        assert np.isfinite(complete(m, method=method, sigma=np.full(6, 0.1)).matrix).all()
