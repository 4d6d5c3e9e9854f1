"""Linear-algebra helpers shared by the solvers: thin SVDs of wide matrices and shrinkage."""

from __future__ import annotations

import contextlib
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def thin_svd(x: Array) -> tuple[Array, Array, Array]:
    """Thin SVD ``x = U @ diag(s) @ Vt`` with singular values in decreasing order.

    Motion matrices are wide (3P rows << F frames): for those the eigendecomposition of the small
    Gram matrix ``x @ x.T`` is several times cheaper than LAPACK's SVD of ``x``. Directions whose
    singular value is below ``sqrt(eps) * s_max`` are recovered less accurately by the Gram route,
    so they are recomputed from the residual with a QR step when they matter (callers that
    threshold at a positive tau never use them).
    """
    m, n = x.shape
    if m * 2 > n:
        u, s, vt = np.linalg.svd(x, full_matrices=False)
        return u, s, vt
    s, u = gram_eigh(x)
    tiny = s <= (s[0] if s.size else 0.0) * 1e-7
    vt = np.zeros((m, n))
    keep = ~tiny
    vt[keep] = (u[:, keep].T @ x) / s[keep, None]
    if tiny.any() and keep.any():
        # Orthonormal completion of V for the null directions, so U S Vt stays exact.
        q, _ = np.linalg.qr(vt[keep].T, mode="complete")
        vt[tiny] = q[:, keep.sum() : keep.sum() + tiny.sum()].T
        s[tiny] = 0.0
    return u, s, vt


def gram_eigh(x: Array) -> tuple[Array, Array]:
    """Singular values and left singular vectors of ``x`` from its Gram matrix ``x @ x.T``.

    The one eigendecomposition route for wide matrices (3P rows << F frames): ``(s, u)`` with
    ``s`` decreasing (``sqrt`` of the clipped eigenvalues) and ``u[:, k]`` the matching
    direction. Directions with ``s`` below ``sqrt(eps) * s_max`` are only as accurate as the
    Gram matrix allows (see :func:`thin_svd`).
    """
    w, u = np.linalg.eigh(x @ x.T)
    return np.sqrt(np.clip(w[::-1], 0.0, None)), u[:, ::-1]


def dominant_subspace(x: Array, rank: int) -> Array:
    """Orthonormal basis ``(n_rows, rank)`` of the span of ``x``'s top ``rank`` left singular
    vectors: from the Gram matrix when ``x`` is at least twice as wide as tall, else a thin SVD.
    """
    m, n = x.shape
    if m * 2 <= n:
        return np.ascontiguousarray(gram_eigh(x)[1][:, :rank])
    u, _, _ = np.linalg.svd(x, full_matrices=False)
    return np.ascontiguousarray(u[:, :rank])


def shrink_singular_values(x: Array, tau: float, *, svd: str = "auto") -> tuple[Array, int, Array]:
    """Singular value soft-thresholding ``D_tau(x) = U diag(max(s - tau, 0)) Vt``.

    Parameters
    ----------
    x, tau
        Matrix and threshold.
    svd
        ``"auto"``: from the small Gram matrix when ``x`` is at least twice as wide as tall (or
        tall), exact and several times cheaper; ``"lapack"``: a thin LAPACK SVD of ``x`` every
        time, the textbook way.

    Returns
    -------
    (matrix, rank, singular values of x)
    """
    m, n = x.shape
    if svd == "lapack":
        u, s, vt = np.linalg.svd(x, full_matrices=False)
        k = int(np.count_nonzero(s > tau))
        return (u[:, :k] * (s[:k] - tau)) @ vt[:k], k, s
    if m * 2 <= n:
        # Wide: only U and s from the Gram matrix; V is never formed.
        s, u = gram_eigh(x)
        k = int(np.count_nonzero(s > tau))
        if k == 0:
            return np.zeros_like(x), 0, s
        # U_k diag((s-tau)/s) U_k^T x  ==  U_k diag(s - tau) V_k^T
        scale = (s[:k] - tau) / s[:k]
        return (u[:, :k] * scale) @ (u[:, :k].T @ x), k, s
    if n * 2 <= m:
        out, k, s = shrink_singular_values(x.T, tau)
        return out.T, k, s
    u, s, vt = np.linalg.svd(x, full_matrices=False)
    k = int(np.count_nonzero(s > tau))
    return (u[:, :k] * (s[:k] - tau)) @ vt[:k], k, s


def truncate(x: Array, rank: int) -> Array:
    """Best rank-``rank`` approximation of ``x`` (Eckart-Young)."""
    if rank <= 0:
        return np.zeros_like(x)
    m, n = x.shape
    if m * 2 <= n:
        uk = dominant_subspace(x, rank)
        return uk @ (uk.T @ x)
    if n * 2 <= m:
        return truncate(x.T, rank).T
    u, s, vt = np.linalg.svd(x, full_matrices=False)
    out: Array = (u[:, :rank] * s[:rank]) @ vt[:rank]
    return out


def numerical_rank(s: Array, rtol: float = 1e-6) -> int:
    """Number of singular values above ``rtol * s_max``."""
    if s.size == 0 or s[0] <= 0:
        return 0
    return int(np.count_nonzero(s > rtol * s[0]))


def relative_residual(x: Array, m: Array, mask: NDArray[np.bool_]) -> float:
    """``||P_Omega(x - m)||_F / ||P_Omega(m)||_F``; 0/0 counts as 0."""
    num = float(np.linalg.norm((x - m)[mask]))
    den = float(np.linalg.norm(m[mask]))
    return num / den if den > 0 else num


def blas_threads(limit: int | None) -> contextlib.AbstractContextManager[object]:
    """Context in which BLAS uses at most ``limit`` threads; None leaves BLAS as it is.

    The one place rankfill limits BLAS threads: small products and eigendecompositions get
    slower, not faster, when threads fight over busy cores, and parallel workers (batch,
    benchmark) should not each start a full thread pool.
    """
    if limit is None:
        return contextlib.nullcontext()
    limits: contextlib.AbstractContextManager[object] = _controller().limit(
        limits=limit, user_api="blas"
    )
    return limits


#: The BLAS libraries found, and how many modules were imported when they were looked for.
_FOUND: tuple[int, Any] | None = None


def _controller() -> Any:
    """A threadpoolctl controller over the loaded BLAS libraries, looked for again only when
    modules were imported since (a library is loaded by importing an extension). Finding them
    walks every loaded shared object: 2.3 ms, 8 % of the paper's E1 when done at every call."""
    global _FOUND
    n = len(sys.modules)
    if _FOUND is None or _FOUND[0] != n:
        from threadpoolctl import ThreadpoolController

        _FOUND = (n, ThreadpoolController())
    return _FOUND[1]
