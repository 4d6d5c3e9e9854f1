"""Constant bone lengths: the nearest positions, frame by frame, whose bones keep their length.

A skeleton's joints (CMU ASF/AMC, BVH) are joined by rigid segments: the distance between the
two ends of a bone is the same in every frame. A smoothed estimate does not know it; projecting
it onto that set removes the part of its error along each bone. :func:`project_lengths` solves,
for every frame, ``min ||x - x_hat||^2`` subject to ``|x_a - x_b| = L_ab`` for every bone by
Gauss-Newton steps on the constraints (each step the point nearest to ``x_hat`` on their
linearisation at the current point), all frames at once.

Only bones that are rigid in the estimate itself are used (:func:`rigid_edges`), so a "bone"
that is not one (an edge between two skin markers, say) is left alone.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: An edge is taken as rigid when the spread (standard deviation over frames) of its length in
#: the smoothed estimate is at most this many times the noise level of its two ends together
#: (``sqrt(s_a^2 + s_b^2)``). The smoothed length of a real bone varies by a fraction of that.
RIGID_SPREAD = 1.0
#: Gauss-Newton steps (each shrinks the distance to the nearest point by about the ratio of
#: the change to the bone's length: a few mm against hundreds, so 8 steps are plenty).
PROJECTION_STEPS = 8
#: A projected frame is accepted when every bone is within this share of the longest bone's
#: length of its target.
CONVERGED = 1e-6
#: Above this many bones the per-frame systems are solved as the sparse matrices they are (two
#: bones couple only where they share a joint): dense, a 5000-bone skeleton took 40 s and
#: gigabytes for two frames.
SPARSE_BONES = 200


def _positions(matrix: Array) -> Array:
    """``(3P, F)`` matrix as ``(F, P, 3)`` positions."""
    n_rows, n_frames = matrix.shape
    return matrix.reshape(n_rows // 3, 3, n_frames).transpose(2, 0, 1)


def rigid_edges(
    matrix: Array, edges: NDArray[np.intp], point_sigma: Array, *, spread: float = RIGID_SPREAD
) -> tuple[NDArray[np.intp], Array]:
    """The edges whose length varies little in ``matrix`` (a complete estimate), and their
    median lengths.

    Parameters
    ----------
    matrix
        ``(3P, F)`` estimate, complete.
    edges
        ``(B, 2)`` point index pairs.
    point_sigma
        ``(P,)`` noise level of each point.
    spread
        Largest standard deviation of an edge's length, in multiples of its ends' joint noise
        level.
    """
    if edges.size == 0:
        return edges.reshape(0, 2), np.zeros(0)
    pos = _positions(matrix)
    d = np.linalg.norm(pos[:, edges[:, 0]] - pos[:, edges[:, 1]], axis=2)
    level = np.sqrt(point_sigma[edges[:, 0]] ** 2 + point_sigma[edges[:, 1]] ** 2)
    med = np.median(d, axis=0)
    ok = (d.std(axis=0) <= spread * level) & (med > 0)
    return edges[ok], med[ok]


def project_lengths(
    matrix: Array, edges: NDArray[np.intp], lengths: Array, *, steps: int = PROJECTION_STEPS
) -> Array:
    """Nearest positions (per frame, Euclidean) whose ``edges`` have the given ``lengths``.

    Parameters
    ----------
    matrix
        ``(3P, F)`` positions in the layout of ``Motion.to_matrix()``, complete.
    edges
        ``(B, 2)`` point index pairs (a tree, or any set of compatible constraints).
    lengths
        ``(B,)`` target lengths, > 0.

    Returns
    -------
    ndarray
        The projected matrix, ``matrix``'s shape; a frame the steps do not bring onto the
        lengths (to :data:`CONVERGED`) is returned as given.
    """
    if edges.size == 0:
        return matrix.copy()
    n_rows, n_frames = matrix.shape
    x = _positions(matrix).copy()  # (F, P, 3)
    a, b = edges[:, 0], edges[:, 1]
    target = np.asarray(lengths, dtype=np.float64) ** 2
    if len(edges) > SPARSE_BONES:
        x = _sparse_steps(x, a, b, target, steps)
    else:
        x = _dense_steps(x, a, b, target, steps)
    # A frame the steps did not bring onto the lengths (degenerate bones: an end on top of the
    # other) keeps its estimate rather than a half-way point.
    d = x[:, a] - x[:, b]
    miss = np.abs(np.sqrt(np.einsum("fbk,fbk->fb", d, d)) - np.sqrt(target)).max(axis=1)
    bad = ~(miss <= CONVERGED * float(np.max(np.sqrt(target))))
    x[bad] = _positions(matrix)[bad]
    return np.ascontiguousarray(x.transpose(1, 2, 0).reshape(n_rows, n_frames))


def _dense_steps(
    x: Array, a: NDArray[np.intp], b: NDArray[np.intp], target: Array, steps: int
) -> Array:
    """:func:`project_lengths`'s Gauss-Newton steps with the bones' coupling as dense matrices."""
    n_points = x.shape[1]
    n_edges = len(a)
    incidence = np.zeros((n_edges, n_points))
    incidence[np.arange(n_edges), a] = 1.0
    incidence[np.arange(n_edges), b] = -1.0
    shared = incidence @ incidence.T  # +-1 where two bones share a joint, 2 on the diagonal
    ridge = 1e-12 * float(np.max(target)) * np.eye(n_edges)
    y = x.copy()
    for _ in range(steps):
        d = x[:, a] - x[:, b]  # (F, B, 3)
        # The nearest point to the data y on the constraints linearised at x:
        # x' = y - J^T (J J^T)^-1 (c(x) + J (y - x)); its fixed point is the KKT point of
        # min ||x - y||^2 subject to c(x) = 0 (x - y = -J^T mu, c = 0).
        off = y - x
        c = np.einsum("fbk,fbk->fb", d, d) - target
        c += 2.0 * np.einsum("fbk,fbk->fb", d, off[:, a] - off[:, b])
        # J = dc/dx: 2 d_e at x_a, -2 d_e at x_b; J J^T = 4 (d_e . d_f) * shared_ef.
        jjt = 4.0 * np.einsum("fek,fgk->feg", d, d) * shared + ridge
        mu = np.linalg.solve(jjt, c[:, :, None])[:, :, 0]  # (F, B)
        step = np.tensordot(mu[:, :, None] * d, incidence, axes=([1], [0]))  # (F, 3, P)
        x = y - 2.0 * step.transpose(0, 2, 1)
    return x


def _sparse_steps(
    x: Array, a: NDArray[np.intp], b: NDArray[np.intp], target: Array, steps: int
) -> Array:
    """The same steps as :func:`_dense_steps`, ``J J^T`` of each frame a sparse matrix."""
    from scipy.sparse import coo_matrix, csc_matrix
    from scipy.sparse.linalg import spsolve

    n_points = x.shape[1]
    n_edges = len(a)
    e = np.arange(n_edges)
    inc = coo_matrix(
        (np.r_[np.ones(n_edges), -np.ones(n_edges)], (np.r_[e, e], np.r_[a, b])),
        shape=(n_edges, n_points),
    ).tocsr()
    shared = (inc @ inc.T).tocoo()
    rows, cols, sign = shared.row, shared.col, shared.data
    ridge = np.where(rows == cols, 1e-12 * float(np.max(target)), 0.0)
    y = x.copy()
    for _ in range(steps):
        d = x[:, a] - x[:, b]
        off = y - x
        c = np.einsum("fbk,fbk->fb", d, d) - target
        c += 2.0 * np.einsum("fbk,fbk->fb", d, off[:, a] - off[:, b])
        vals = 4.0 * np.einsum("fpk,fpk->fp", d[:, rows], d[:, cols]) * sign + ridge
        mu = np.empty_like(c)
        for f in range(x.shape[0]):
            jjt = csc_matrix((vals[f], (rows, cols)), shape=(n_edges, n_edges))
            mu[f] = spsolve(jjt, c[f])
        w = np.swapaxes(mu[:, :, None] * d, 0, 1)  # (B, F, 3)
        step = np.zeros((n_points, *x.shape[:1], *x.shape[2:]))  # (P, F, 3)
        np.add.at(step, a, w)
        np.subtract.at(step, b, w)
        x = y - 2.0 * np.swapaxes(step, 0, 1)
    return x


__all__ = ["CONVERGED", "PROJECTION_STEPS", "RIGID_SPREAD", "project_lengths", "rigid_edges"]
