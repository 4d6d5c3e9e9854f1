"""Exact segment lengths for a skeleton with some points held: analytic two-bone IK and
FABRIK chains, vectorised over frames.

:func:`complete_from` produces the joints a sketch does not give by regression; the
regression knows nothing of bone lengths. :func:`solve_skeleton` moves the produced points so
that every segment has its length exactly (where the held points allow it), keeping each
limb's bend where the regression put it:

* a chain of produced points between two held ones (root ... foot, thorax ... hand) is
  solved by FABRIK (forward and backward reaching, Aristidou & Lasenby 2011) and its last
  joint by the analytic two-bone solution, so that every segment ends exact;
* a produced point with nothing held below it (toes, fingers) keeps its direction from its
  parent at the segment's length.

:func:`weighted_lengths` comes first: a few rounds that pull every segment toward its length,
each end moving in proportion to how uncertain its guess is (its inverse mass), so that the
exact solve starts from a guess whose well-placed joints (hips beside the kept root) have not
been dragged by the poorly placed ones (knees, elbows).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: FABRIK rounds per chain; the chain's last joint is then placed exactly by two_bone.
FABRIK_ROUNDS = 12
#: Rounds of :func:`weighted_lengths` before complete_from's exact solve. Leave-one-subject-out
#: sketch bench (57 CMU takes, inverse masses = the regression's squared residual spread per
#: joint): mean error 30.25 mm without it; 1 round 29.16, 2 29.01, 3 28.98, 5 28.97,
#: 10 28.97, 20 28.98, 40 28.98 mm.
WEIGHTED_ROUNDS = 5


def _unit(v: Array) -> Array:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.asarray(v / np.maximum(n, 1e-12))


def two_bone(start: Array, end: Array, a: float, b: float, pole: Array) -> Array:
    """The middle joint of a two-segment limb, ``(F, 3)``, analytically.

    The joint is ``a`` from ``start`` (a shoulder, a hip) and ``b`` from ``end`` (a wrist, an
    ankle): a circle about the start-end line; the point of the circle on the side of
    ``pole`` (the joint's guessed position, which fixes the swivel angle) is returned. Where
    the ends are too far apart (or too close) for the segments, the joint is put on the line
    at the reachable limit (the segments then cannot both be exact).
    """
    d = end - start
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / np.maximum(dist, 1e-12)
    reach = np.clip(dist, abs(a - b), a + b)
    along = (a * a - b * b + reach * reach) / (2.0 * np.maximum(reach, 1e-12))
    radius = np.sqrt(np.maximum(a * a - along * along, 0.0))
    p = pole - start
    side = p - np.sum(p * u, axis=-1, keepdims=True) * u
    norm = np.linalg.norm(side, axis=-1, keepdims=True)
    # a pole on the line leaves the swivel open: any perpendicular will do
    fallback = np.cross(u, np.array([0.0, 0.0, 1.0]))
    fallback = np.where(
        np.linalg.norm(fallback, axis=-1, keepdims=True) < 1e-6,
        np.cross(u, np.array([1.0, 0.0, 0.0])),
        fallback,
    )
    side = np.where(norm > 1e-12, side / np.maximum(norm, 1e-12), _unit(fallback))
    return np.asarray(start + along * u + radius * side)


def swivel(start: Array, end: Array, middle: Array, reference: Array) -> Array:
    """Swivel angle (radians) of ``middle`` about the start-end line, measured from the
    direction of ``reference`` projected on the circle's plane (for tests and diagnostics)."""
    u = _unit(end - start)

    def perp(x: Array) -> Array:
        p = x - start
        return _unit(p - np.sum(p * u, axis=-1, keepdims=True) * u)

    m, r = perp(middle), perp(reference)
    return np.asarray(np.arctan2(np.sum(np.cross(r, m) * u, axis=-1), np.sum(r * m, axis=-1)))


def fabrik(chain: Array, lengths: Sequence[float], rounds: int = FABRIK_ROUNDS) -> Array:
    """A chain ``(F, n + 1, 3)`` with both ends held, its inner points moved (a copy).

    FABRIK rounds from the current positions (which keeps the chain's bend), then the last
    inner joint by :func:`two_bone` between its predecessor and the held end: every segment
    ends at its length exactly when the ends are reachable. Where the ends are further apart
    than the chain is long, the chain is laid straight toward the far end.
    """
    x = np.array(chain, dtype=np.float64)
    n = x.shape[1] - 1
    ell = np.asarray(lengths, dtype=np.float64)
    if n < 2:
        return x
    base = x[:, 0].copy()
    target = x[:, n].copy()
    for _ in range(rounds if n > 2 else 0):
        x[:, n] = target
        for i in range(n - 1, -1, -1):
            x[:, i] = x[:, i + 1] + ell[i] * _unit(x[:, i] - x[:, i + 1])
        x[:, 0] = base
        for i in range(1, n + 1):
            x[:, i] = x[:, i - 1] + ell[i - 1] * _unit(x[:, i] - x[:, i - 1])
    x[:, n] = target
    x[:, n - 1] = two_bone(x[:, n - 2], target, ell[n - 2], ell[n - 1], x[:, n - 1])
    return x


def weighted_lengths(
    positions: Array,
    inverse_mass: Array,
    edges: Sequence[tuple[int, int]],
    lengths: Sequence[float],
    rounds: int = WEIGHTED_ROUNDS,
) -> Array:
    """Segments pulled toward their lengths, each end moving by its share of the correction.

    Position-based dynamics (Gauss-Seidel over ``edges`` in their order, ``rounds`` times):
    a segment ``(a, b)`` whose length is ``n`` instead of ``L`` moves ``a`` by
    ``m_a / (m_a + m_b)`` and ``b`` by ``m_b / (m_a + m_b)`` of the ``n - L`` gap along it,
    ``m`` = ``inverse_mass`` (``(P,)``; 0: a point that never moves, e.g. a kept joint). With
    inverse masses proportional to the variance of each point's guess this approximates the
    weighted least-squares move onto the lengths: the better-known end moves less. Segments
    whose two ends have no mass are skipped; a copy is returned. Not exact after a few rounds:
    :func:`solve_skeleton` finishes the job.
    """
    mass = np.asarray(inverse_mass, dtype=np.float64)
    ell = np.asarray(lengths, dtype=np.float64)
    # points first, so that each point's frames are one contiguous block (the rounds are
    # thousands of small steps: the settling of complete_from runs 100 over 30 segments)
    out = np.array(np.moveaxis(np.asarray(positions, dtype=np.float64), 1, 0), order="C")
    steps = []
    for k, (a, b) in enumerate(edges):
        total = mass[a] + mass[b]
        if total > 0:
            steps.append((a, b, ell[k], mass[a] / total, mass[b] / total))
    for _ in range(rounds):
        for a, b, length, share_a, share_b in steps:
            d = out[b] - out[a]
            norm = np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
            corr = (norm - length) / np.maximum(norm, 1e-12) * d
            if share_a > 0:
                out[a] += share_a * corr
            if share_b > 0:
                out[b] -= share_b * corr
    return np.ascontiguousarray(np.moveaxis(out, 0, 1))


def solve_skeleton(
    positions: Array,
    held: Sequence[int],
    edges: Sequence[tuple[int, int]],
    lengths: Sequence[float],
) -> Array | None:
    """Produced points of ``positions`` ``(F, P, 3)`` moved to exact segment lengths (a copy).

    ``held`` points never move; ``edges`` (parent, child) must form a tree that contains a
    held point. The tree is rooted at the first held point; for every other held point (nearest
    first), the path up to the first point already fixed is solved by :func:`fabrik`; what
    hangs below a fixed point with nothing held under it follows its parent at the segment's
    length, in its regression direction. Points in no edge are left as they are. Returns None
    when the edges are not a tree containing a held point (the caller keeps its own answer).
    """
    n_points = positions.shape[1]
    held = list(dict.fromkeys(int(h) for h in held))
    neighbours: dict[int, list[tuple[int, float]]] = {}
    for (a, b), length in zip(edges, lengths, strict=True):
        neighbours.setdefault(a, []).append((b, float(length)))
        neighbours.setdefault(b, []).append((a, float(length)))
    roots = [h for h in held if h in neighbours]
    if not roots:
        return None
    root = roots[0]
    parent: dict[int, tuple[int, float]] = {}
    order = [root]
    seen = {root}
    for p in order:  # breadth-first over the tree
        for q, length in neighbours.get(p, []):
            if q in seen:
                if parent.get(p, (None,))[0] != q:
                    return None  # a cycle
                continue
            seen.add(q)
            parent[q] = (p, length)
            order.append(q)
    if len(seen) != len(neighbours):
        return None  # more than one tree: the held root does not reach every segment
    out = np.array(positions, dtype=np.float64)
    fixed = np.zeros(n_points, dtype=bool)
    fixed[[h for h in held if h in seen]] = True
    placed = {root}
    depth = {q: i for i, q in enumerate(order)}
    for h in sorted((h for h in held if h in seen and h != root), key=depth.__getitem__):
        path = [h]
        seg: list[float] = []
        while path[-1] not in placed:
            up, length = parent[path[-1]]
            seg.append(length)
            path.append(up)
            if fixed[up] and up != h:
                break
        path.reverse()
        seg.reverse()
        if len(path) > 2:
            out[:, path] = fabrik(out[:, path], seg)
        placed.update(path)
        fixed[path] = True
    for q in order[1:]:
        if q in placed:
            continue
        up, length = parent[q]
        out[:, q] = out[:, up] + length * _unit(out[:, q] - out[:, up])
        placed.add(q)
    return out
