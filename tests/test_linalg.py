"""Gram-based SVD helpers agree with LAPACK's SVD, and find weak directions to relative accuracy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rankfill.errors import InputError
from rankfill.solvers import complete, validate
from rankfill.solvers.linalg import (
    gram_eigh,
    principal_directions,
    shrink_singular_values,
    thin_svd,
    truncate,
)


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


def _spread_matrix(m: int, n: int, seed: int, decades: float) -> tuple:
    """``U diag(s) V^T`` with known factors and singular values spread over ``decades``, the
    weakest ones in close pairs (relative gaps of 1e-3, the directions hardest to pin)."""
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.standard_normal((m, m)))
    v, _ = np.linalg.qr(rng.standard_normal((n, m)))
    s = 10.0 ** np.linspace(decades, 0.0, m)
    s[-2] = s[-1] * 1.001
    return (u * s) @ v.T, u, s, v


@pytest.mark.parametrize("decades", [1.0, 4.0, 8.0])
def test_principal_directions_are_accurate_relative_to_each_value(decades: float) -> None:
    """Against the matrix's known factors: every singular value to 1e-8 of itself and every
    direction's cosine to 1e-10 of 1, the weakest pair too (the matrix's own rounding, about
    ``eps s_1``, bounds what any route can find). The single Gram route loses the weak pair
    entirely once the values span 8 decades (its error grows as ``(s_1 / s_k)^2``)."""
    x, u, s, _ = _spread_matrix(10, 400, 3, decades)
    got_s, got_u = principal_directions(x)
    np.testing.assert_allclose(got_s, s, rtol=1e-8)
    np.testing.assert_allclose(np.abs(np.sum(got_u * u, axis=0)), 1.0, atol=1e-10)
    np.testing.assert_allclose(got_u.T @ got_u, np.eye(10), atol=1e-12)
    if decades == 8.0:
        gram_u = gram_eigh(x)[1]
        assert np.abs(np.sum(gram_u * u, axis=0)).min() < 0.9


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.integers(0, 10**6), st.floats(0.0, 9.0))
def test_principal_directions_agree_with_lapack(m: int, seed: int, decades: float) -> None:
    """Rows scaled over up to 9 decades (a whitened take with noise-free rows): the values
    agree with LAPACK's SVD to its own accuracy (``eps s_1``), the basis is orthonormal and
    each direction is an eigenvector of the Gram matrix to that accuracy."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((m, 3 * m + 5)) * 10.0 ** rng.uniform(0.0, decades, (m, 1))
    s, u = principal_directions(x)
    ref = np.linalg.svd(x, compute_uv=False)
    np.testing.assert_allclose(s, ref, rtol=1e-9, atol=1e-12 * ref[0])
    assert np.all(np.diff(s) <= 1e-9 * ref[0])
    np.testing.assert_allclose(u.T @ u, np.eye(m), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(u.T @ x, axis=1), s, rtol=1e-9, atol=1e-12 * s[0])


def test_principal_directions_of_a_batch_are_those_of_each_matrix() -> None:
    xs = np.stack([_spread_matrix(6, 50, seed, d)[0] for seed, d in ((0, 1.0), (1, 9.0))])
    s, u = principal_directions(xs)
    for x, si, ui in zip(xs, s, u, strict=True):
        s1, u1 = principal_directions(x)
        np.testing.assert_allclose(si, s1, rtol=1e-12)
        np.testing.assert_allclose(np.abs(np.sum(ui * u1, axis=0)), 1.0, atol=1e-9)


def test_principal_directions_of_a_rank_deficient_matrix_complete_the_basis() -> None:
    x, *_ = _spread_matrix(8, 60, 2, 6.0)
    x[5:] = 0.0  # rank 5, rows 5..7 null
    s, u = principal_directions(x)
    assert np.count_nonzero(s) == 5
    np.testing.assert_allclose(u.T @ u, np.eye(8), atol=1e-12)
    uu, ss, vt = thin_svd(x)
    np.testing.assert_allclose((uu * ss) @ vt, x, atol=1e-9 * np.abs(x).max())


@pytest.mark.parametrize("shape", [(0, 4), (4, 0), (0, 0), (2, 0, 5), (3, 1, 4)])
def test_principal_directions_of_empty_and_tiny_matrices(shape: tuple[int, ...]) -> None:
    x = np.random.default_rng(0).standard_normal(shape)
    s, u = principal_directions(x)
    assert s.shape == shape[:-1] and u.shape == (*shape[:-1], shape[-2])
    if x.size:
        np.testing.assert_allclose(s[..., 0], np.linalg.norm(x, axis=-1)[..., 0], rtol=1e-12)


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
