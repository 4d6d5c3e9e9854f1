"""Gram-based SVD helpers agree with LAPACK's SVD."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rankfill.errors import InputError
from rankfill.solvers import complete, validate
from rankfill.solvers.linalg import shrink_singular_values, thin_svd, truncate


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 12), st.integers(2, 60), st.integers(0, 10**6), st.floats(0.0, 5.0))
def test_shrink_matches_svd(m: int, n: int, seed: int, tau: float) -> None:
    x = np.random.default_rng(seed).standard_normal((m, n))
    u, s, vt = np.linalg.svd(x, full_matrices=False)
    k = int((s > tau).sum())
    expected = (u[:, :k] * (s[:k] - tau)) @ vt[:k]
    got, rank, sv = shrink_singular_values(x, tau)
    assert rank == k
    np.testing.assert_allclose(got, expected, atol=1e-8)
    np.testing.assert_allclose(sv[: len(s)], s, atol=1e-8)


@pytest.mark.parametrize("shape", [(6, 40), (40, 6), (10, 12)])
def test_truncate_and_thin_svd(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(1)
    x = rng.standard_normal((shape[0], 3)) @ rng.standard_normal((3, shape[1]))
    np.testing.assert_allclose(truncate(x, 3), x, atol=1e-9)
    u, s, vt = thin_svd(x)
    np.testing.assert_allclose((u * s) @ vt, x, atol=1e-9)
    assert np.all(np.diff(s) <= 1e-12)


def test_validate_rejects_bad_matrices() -> None:
    with pytest.raises(InputError, match="2-D"):
        validate(np.zeros(3), None)
    with pytest.raises(InputError, match="shape"):
        validate(np.zeros((2, 2)), np.ones((3, 2), bool))
    with pytest.raises(InputError, match="observed entries are NaN"):
        validate(np.array([[np.nan, 1.0]]), np.ones((1, 2), bool))
    with pytest.raises(InputError, match="no observed"):
        validate(np.full((2, 2), np.nan), None)
    m, obs = validate(np.array([[np.nan, 1.0]]), None)
    assert m.tolist() == [[0.0, 1.0]] and obs.tolist() == [[False, True]]


def test_unknown_method_lists_the_known_ones() -> None:
    with pytest.raises(InputError, match="available"):
        complete(np.ones((2, 2)), method="no-such-method")


def test_blas_threads_limits_every_blas_library_and_restores_them() -> None:
    """Against threadpoolctl's own fresh scan: every BLAS it finds is at the limit inside the
    context (the controller is kept between calls) and back to its own count after."""
    import scipy.linalg  # noqa: F401  (its own OpenBLAS, loaded after rankfill's first calls)
    from threadpoolctl import threadpool_info

    from rankfill.solvers.linalg import blas_threads

    def counts() -> dict[str, int]:
        return {
            i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"
        }

    before = counts()
    assert before
    for _ in range(2):
        with blas_threads(1):
            assert set(counts().values()) == {1}
        assert counts() == before
