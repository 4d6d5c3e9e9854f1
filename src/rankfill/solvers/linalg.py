"""Linear-algebra helpers shared by the solvers: thin SVDs of wide matrices and shrinkage."""

from __future__ import annotations

import contextlib
import math
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


#: :func:`principal_directions` takes, at each pass, the directions whose singular value is at
#: least this share of the largest one left, and finds the rest again from the residual. The
#: Gram matrix's eigenvalues carry an absolute error of about ``eps * s_1^2``, so a direction
#: ``k`` with a relative gap ``g`` to its neighbours turns by about ``eps (s_1 / s_k)^2 / g``:
#: with this share at most ``1e8 eps / g`` within a pass. Without passes, on a whitened take
#: with noise-free rows (s_1 / s_k ~ 1e7, c3d.org's sample28) the directions near the noise
#: level turned by 0.01 rad when the input changed by 1e-15, and the denoised output by 0.8 mm;
#: with passes by 4e-5 mm (1e-2 and 1e-3: 2e-6 and 7e-6 mm, at up to 1.6 times the time).
DEFLATE = 1e-4
#: Singular values below this share of the largest are rounding: their directions complete
#: the basis (any orthonormal completion) and their values are 0.
ROUNDING = 1e-13


def principal_directions(x: Array) -> tuple[Array, Array]:
    """All singular values and left singular vectors of ``x``, each value found to about
    ``eps`` relative to itself, not to the largest.

    The one route for every direction of a wide matrix (denoisers rotate onto all of them): the
    Gram matrix's eigendecomposition, pass after pass on the residual of the directions found
    (:data:`DEFLATE`). In a pass, the directions found are held out of the residual's Gram
    matrix by adding them back with a weight above its largest eigenvalue, so the new ones
    come after them, orthogonal to them. A matrix whose values span less than
    ``1 / DEFLATE`` takes one pass, as :func:`gram_eigh`.

    Parameters
    ----------
    x
        ``(..., m, n)``; leading axes are a batch (each matrix on its own, in one batched
        eigendecomposition per pass).

    Returns
    -------
    s, u
        ``(..., m)`` decreasing singular values (those below :data:`ROUNDING` of the largest
        set to 0) and ``(..., m, m)`` orthonormal directions.
    """
    m, n = x.shape[-2:]
    flat = x.reshape(math.prod(x.shape[:-2]), m, n)
    w, vec = np.linalg.eigh(flat @ np.swapaxes(flat, 1, 2))
    s = np.sqrt(np.clip(w[:, ::-1], 0.0, None))
    u = np.ascontiguousarray(vec[:, :, ::-1])
    if m == 0:
        return s.reshape(x.shape[:-1]), u.reshape(*x.shape[:-1], m)
    floor = ROUNDING * s[:, 0]
    cols = np.arange(m)
    found = np.count_nonzero(s >= DEFLATE * s[:, :1], axis=1)
    while True:
        nxt = np.minimum(found, m - 1)
        todo = np.flatnonzero((found < m) & (s[np.arange(len(s)), nxt] > floor))
        if todo.size == 0:
            break
        held = cols[None, :] < found[todo, None]  # (b, m): the directions found so far
        basis = u[todo] * held[:, None, :]
        xb = flat[todo]
        r = xb - basis @ (np.swapaxes(basis, 1, 2) @ xb)
        g = r @ np.swapaxes(r, 1, 2)
        # A weight above the residual's largest eigenvalue (bounded by its largest row sum),
        # not above s_1^2, which would bring back the error the pass removes.
        weight = 2.0 * np.abs(g).sum(axis=2).max(axis=1) + np.finfo(float).tiny
        w, vec = np.linalg.eigh(g + weight[:, None, None] * (basis @ np.swapaxes(basis, 1, 2)))
        s_new = np.sqrt(np.clip(w[:, ::-1], 0.0, None))
        # The held directions come first (eigenvalue ~ weight); column j >= found of the new
        # decomposition is the residual's (j - found)-th direction, which goes at position j.
        u_new = np.where(held[:, None, :], u[todo], vec[:, :, ::-1])
        # The residual keeps rounding of the found directions (about eps s_1): orthogonalised
        # again (QR keeps the found columns, up to sign), so the basis stays orthonormal to
        # rounding, not to eps s_1 / s_k.
        q, tri = np.linalg.qr(u_new)
        u[todo] = q * np.where(np.diagonal(tri, axis1=1, axis2=2) < 0.0, -1.0, 1.0)[:, None, :]
        s[todo] = np.where(held, s[todo], s_new)
        top = s_new[np.arange(len(todo)), found[todo]]
        strong = ~held & (s_new >= DEFLATE * top[:, None]) & (top[:, None] > 0.0)
        # A residual with nothing left (top 0) is done: its remaining directions complete
        # the basis.
        found[todo] = np.where(top > 0.0, found[todo] + strong.sum(axis=1), m)
    s[s <= floor[:, None]] = 0.0
    return s.reshape(x.shape[:-1]), u.reshape(*x.shape[:-1], m)


def thin_svd(x: Array) -> tuple[Array, Array, Array]:
    """Thin SVD ``x = U @ diag(s) @ Vt`` with singular values in decreasing order.

    Motion matrices are wide (3P rows << F frames): for those :func:`principal_directions`
    (eigendecompositions of small Gram matrices) is several times cheaper than LAPACK's SVD of
    ``x``, and finds the weak directions of a matrix with a wide range of singular values more
    accurately. Directions whose singular value is rounding (:data:`ROUNDING`) get an
    orthonormal completion of V with a QR step, so ``U S Vt`` stays exact.
    """
    m, n = x.shape
    if m * 2 > n:
        u, s, vt = np.linalg.svd(x, full_matrices=False)
        return u, s, vt
    s, u = principal_directions(x)
    tiny = s <= 0.0
    vt = np.zeros((m, n))
    keep = ~tiny
    vt[keep] = (u[:, keep].T @ x) / s[keep, None]
    if tiny.any() and keep.any():
        q, _ = np.linalg.qr(vt[keep].T, mode="complete")
        vt[tiny] = q[:, keep.sum() : keep.sum() + tiny.sum()].T
    return u, s, vt


def gram_eigh(x: Array) -> tuple[Array, Array]:
    """Singular values and left singular vectors of ``x`` from its Gram matrix ``x @ x.T``.

    The one eigendecomposition of a wide matrix's Gram matrix (3P rows << F frames): ``(s, u)``
    with ``s`` decreasing (``sqrt`` of the clipped eigenvalues) and ``u[:, k]`` the matching
    direction. A value ``s_k`` is found to an absolute error of about ``eps * s_1^2 / s_k``:
    enough for thresholds and leading subspaces; :func:`principal_directions` when every
    direction matters.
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
