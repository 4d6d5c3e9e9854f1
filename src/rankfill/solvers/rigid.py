"""``rigid``: fill a marker from a rigid cluster of three or more markers of the same segment
(Vicon Nexus "Rigid body fill", QTM "Rigid body" / virtual-marker fill).

Definition: for a gap of point ``p`` over frames ``a..b-1`` and a cluster ``C`` of donors seen on
all of ``a-1..b``: at an anchor frame ``r`` (``a-1`` or ``b``), where ``p`` is seen, the
least-squares rotation ``R_t`` and translation taking the cluster at ``r`` to the cluster at gap
frame ``t`` (Kabsch: SVD of the cross-covariance of the centred clusters, with the reflection
removed) moves ``p`` as if rigidly attached::

    p_r(t) = R_t (p(r) - c(r)) + c(t),   c = centroid of C

With both anchors the two predictions are blended linearly across the gap (weight of the anchor
after the gap rising from 0 to 1), so the fill meets both ends; at the take's edges the one anchor
is used. A truly rigid cluster refills ``p`` exactly.

Donors: option ``donors`` names point indices of the matrix (row // 3), a list of candidates for
every point or a dict ``{target: [candidates]}``; ``n_donors`` (default 3) of them are used: among
those seen over the gap and its anchors, the three whose distances to ``p`` and to each other vary
least over the take, then more (each the one that adds the least variation) up to ``n_donors`` and
while the chosen ones are (nearly) collinear (``info["cluster_spread"]``: the largest standard
deviation of a distance in the cluster; see :func:`choose_cluster`). A gap with fewer than 3
usable donors is left NaN (``info["n_unfilled"]`` counts its entries).

Option ``wanted`` (a boolean array of the matrix's shape, default all) fills only the gaps that
hold a True entry of it and leaves the others NaN: a gap's fill reads the observed samples only,
never another gap's fill, so the gaps filled are exactly as without it (a caller who reads a
few gaps, such as :func:`rankfill.fill`'s validation at its hidden runs, skips the rest).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _glitch, register
from ._donors import (
    Array,
    Gap,
    Rigidity,
    as_points,
    candidates,
    cluster_options,
    donor_table,
    gaps,
    ramp,
    serve,
    to_matrix,
    wanted_points,
)
from .result import CompletionResult, direct_result

#: Clusters whose second singular value is below this fraction of the first are collinear.
COLLINEAR = 1e-3
#: Clusters whose extent is below this fraction of their coordinates' size are one point
#: (rounding): 1e-9 of 10 m is 10 nm, below any marker cluster's extent.
ROUNDING_SPAN = 1e-9


def kabsch(ref: Array, cur: Array) -> tuple[Array, Array, Array]:
    """Rotation ``R`` (``(..., 3, 3)``) and centroids taking ``ref`` (``(k, 3)``) onto ``cur``
    (``(..., k, 3)``) in the least-squares sense: ``cur ~ (ref - c_ref) @ R.T + c_cur``."""
    c_ref = ref.mean(axis=0)
    c_cur = cur.mean(axis=-2)
    h = np.swapaxes(cur - c_cur[..., None, :], -1, -2) @ (ref - c_ref)  # (..., 3, 3)
    u, _, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(u @ vt))
    sign[sign == 0] = 1.0
    d = np.ones(h.shape[:-1])
    d[..., -1] = sign
    return (u * d[..., None, :]) @ vt, c_ref, c_cur


def outward_frames(pos: Array, gap: Gap, cluster: list[int], r: int) -> NDArray[np.intp]:
    """The frames from anchor ``r`` away from ``gap`` where the point and ``cluster`` are seen
    (:func:`rankfill.solvers._glitch.outward`)."""
    if gap.stop - gap.start < _glitch.MIN_GAP:
        return np.zeros(0, dtype=np.intp)
    # Only the frames within reach are looked at (a long take has thousands of gaps).
    lo, hi = max(0, r - _glitch.ROWS), min(pos.shape[0], r + _glitch.ROWS + 1)
    seen = np.asarray(np.isfinite(pos[lo:hi][:, [gap.point, *cluster]]).all(axis=(1, 2)))
    return np.asarray(lo + _glitch.outward(seen, gap.start - lo, gap.stop - lo, r - lo))


def steady_anchor(pos: Array, gap: Gap, cluster: list[int], r: int) -> int:
    """The frame to take the point's place in its cluster from, for anchor ``r``: ``r``, or
    where the samples next to the gap are glitches (:mod:`rankfill.solvers._glitch`: the
    point's trajectory and its place in the cluster's frame both break their course), the
    first steady frame outward."""
    idx = outward_frames(pos, gap, cluster, r)
    if idx.size <= _glitch.MIN_SAMPLES + 1:
        return r
    rot, c_ref, c_cur = kabsch(pos[r, cluster], pos[idx][:, cluster])
    # The point in the anchor's cluster pose: R^T (p - c) + c_ref, as row vectors.
    local = ((pos[idx, gap.point] - c_cur)[:, None, :] @ rot)[:, 0, :] + c_ref
    return int(idx[_glitch.steady_place(local, pos[idx, gap.point])])


def rigid_fill(pos: Array, gap: Gap, cluster: list[int]) -> Array:
    """The rigid-body fill of ``gap`` from ``cluster`` (module docstring), ``(gap frames, 3)``."""
    cur = pos[gap.start : gap.stop][:, cluster]  # (n, k, 3)
    preds = []
    for anchor in gap.anchors:
        r = steady_anchor(pos, gap, cluster, anchor)
        rot, c_ref, c_cur = kabsch(pos[r, cluster], cur)
        rel = pos[r, gap.point] - c_ref
        preds.append(np.einsum("nij,j->ni", rot, rel) + c_cur)
    if len(preds) == 1:
        return np.asarray(preds[0], dtype=np.float64)
    w = ramp(gap)[:, None]
    return np.asarray((1 - w) * preds[0] + w * preds[1], dtype=np.float64)


def not_collinear(pos: Array, frame: int, cluster: list[int]) -> bool:
    """Whether the points ``cluster`` at ``frame`` span a plane (a frame can be fitted).

    Points that coincide (a BVH hand, its finger base and its thumb at one place) spread only
    by rounding: their extent must exceed :data:`ROUNDING_SPAN` of their coordinates' size
    before its shape counts. Without it, a 1e-15 change of CMU 07_01 made three coincident
    joints a "plane" and moved the thumb's rigid-body fill by 76 mm."""
    pts = pos[frame, cluster]
    s = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    floor = ROUNDING_SPAN * float(np.abs(pts).max(initial=0.0))
    return bool(s[0] > floor and s[1] > COLLINEAR * s[0])


#: Candidates (the most rigid with the point) among which the best triple of donors is sought.
TRIPLE_POOL = 10


@cache
def _triples(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Indices ``a < b < c`` of every triple of ``n`` things, in lexicographic order."""
    a, b, c = np.array(list(combinations(range(n), 3)), dtype=np.intp).reshape(-1, 3).T
    return a, b, c


def choose_cluster(
    pos: Array, rigidity: Rigidity, gap: Gap, pool: list[int], n_donors: int
) -> tuple[list[int], float] | None:
    """The donors that move most rigidly with the point and with each other, and the cluster's
    spread; None when no 3 that are not collinear remain.

    The spread of a set is the largest standard deviation of a distance between two of its
    points (the target included) over the take. The triple of least spread is sought among the
    :data:`TRIPLE_POOL` candidates most rigid with the point, then donors are added one at a
    time (the one that raises the spread least) up to ``n_donors`` and while collinear. Three
    donors each at a constant distance from the point need not be a rigid body (CMU's lower
    back, root and thorax around the upper back), and the Kabsch fit assumes one.
    """
    if len(pool) < 3:
        return None
    pool_a = np.asarray(pool, dtype=np.intp)
    to_p = rigidity.row(gap.point)[pool_a]
    if np.all(pool_a[1:] > pool_a[:-1]):
        # An ascending pool: its stable order by spread is the point's own order, filtered.
        every = rigidity.order(gap.point)
        member = np.zeros(every.size, dtype=bool)
        member[pool_a] = True
        top = every[member[every]][:TRIPLE_POOL]
    else:
        top = pool_a[np.argsort(to_p, kind="stable")[:TRIPLE_POOL]]
    # The ranking of the triples depends only on the point and its top candidates, which most
    # gaps of a point share.
    key = ("triples", gap.point, top.tobytes())
    found = rigidity.memo.get(key)
    if found is None:
        near = rigidity.row(gap.point)[top]
        pair = np.array([rigidity.row(int(q))[top] for q in top])
        pair = np.maximum(pair, pair.T)
        ia, ib, ic = _triples(len(top))
        costs = np.max(
            [near[ia], near[ib], near[ic], pair[ia, ib], pair[ia, ic], pair[ib, ic]], axis=0
        )
        # Least spread first; ties in the order of the candidates (stable, like the pool).
        found = (costs, np.argsort(costs, kind="stable"))
        rigidity.memo[key] = found
    costs, ranked = found
    ia, ib, ic = _triples(len(top))
    frame = gap.anchors[0]
    pick, flat = int(ranked[0]), True
    for t in ranked:
        if not np.isfinite(costs[t]):
            break
        if not_collinear(pos, frame, [int(top[ia[t]]), int(top[ib[t]]), int(top[ic[t]])]):
            pick, flat = int(t), False
            break
    cluster = [int(top[ia[pick]]), int(top[ib[pick]]), int(top[ic[pick]])]
    spread = float(costs[pick])
    if n_donors <= 3 and not flat:
        return cluster, spread
    worst = np.maximum(to_p, 0.0)
    for q in cluster:
        worst = np.maximum(worst, rigidity.row(q)[pool_a])
    left = [int(i) for i in np.flatnonzero(~np.isin(pool_a, cluster))]
    while len(cluster) < n_donors or not not_collinear(pos, frame, cluster):
        if not left:
            return None
        i = min(left, key=lambda j: (worst[j], j))
        left.remove(i)
        cluster.append(pool[i])
        spread = max(spread, float(worst[i]))
        worst = np.maximum(worst, rigidity.row(pool[i])[pool_a])
    return cluster, spread


@dataclass
class GapCluster:
    """The rigid-body cluster of a gap (:func:`gap_clusters`)."""

    #: The donors the gap is filled from (None: no 3 usable donors).
    donors: list[int] | None
    #: Its spread (inf without donors).
    spread: float
    #: The spread of the cluster it would get if every point seen at the gap's anchors were
    #: seen over the whole gap.
    best_spread: float


def gap_clusters(
    positions: Array,
    gaps: list[tuple[int, int, int]],
    n_donors: int = 3,
    best: bool = True,
    rigidity: Rigidity | None = None,
) -> list[GapCluster]:
    """For each gap ``(point, start, stop)`` of ``positions`` (``(F, P, 3)``, NaN unseen): the
    cluster the rigid model fills it from, and how rigid it is against the best the point has.

    Validation hides runs of the point elsewhere, where other donors may be seen or missing;
    a fill that passes these donors (option ``donors``) to its validation runs measures the
    model the gap gets. When a donor is missing during the real gap (CMU's clavicle inside an
    upper-back gap), ``spread`` is above ``best_spread`` (``best=False``: not sought, inf).
    """
    seen = np.asarray(~np.isnan(positions).any(axis=2))
    if rigidity is None:
        rigidity = Rigidity.shared(positions, seen)
    n_frames = seen.shape[0]
    out = []
    for p, a, b in gaps:
        gap = Gap(p, a, b, n_frames)
        real = choose_cluster(positions, rigidity, gap, candidates(None, gap, seen), n_donors)
        top = None
        if best:
            at_anchors = np.asarray(seen[gap.anchors].all(axis=0))
            at_anchors[p] = False
            loose = [int(q) for q in np.flatnonzero(at_anchors)]
            top = choose_cluster(positions, rigidity, gap, loose, n_donors)
        out.append(
            GapCluster(
                None if real is None else real[0],
                np.inf if real is None else real[1],
                np.inf if top is None else top[1],
            )
        )
    return out


@register("rigid", options=["donors", "n_donors", "fallback", "wanted"])
def rigid(
    matrix: Array,
    mask: NDArray[np.bool_],
    *,
    donors: Any = None,
    n_donors: int = 3,
    fallback: bool = False,
    wanted: NDArray[np.bool_] | None = None,
    **_: Any,
) -> CompletionResult:
    """Rigid-body fill from a cluster of >= 3 donor points; see the module docstring.

    With ``fallback``, a gap the named ``donors`` cannot serve (fewer than 3 seen over it) is
    filled from a cluster chosen among every point, as without ``donors``.
    """
    cluster_options(n_donors, fallback, "rigid")
    pos, seen = as_points(matrix, mask)
    wanted_pt = wanted_points(wanted, matrix.shape, "rigid")
    table = donor_table(donors, pos.shape[1], "rigid")
    out = pos.copy()
    used: dict[str, list[int]] = {}
    spread: dict[str, float] = {}
    n_gaps = 0
    rigidity = Rigidity.shared(pos, seen)
    for gap in gaps(seen):
        n_gaps += 1
        if wanted_pt is not None and not wanted_pt[gap.start : gap.stop, gap.point].any():
            continue
        found = serve(choose_cluster, pos, rigidity, gap, seen, table, int(n_donors), fallback)
        if found is None:
            continue
        cluster, spread[f"{gap.point}:{gap.start}"] = found
        out[gap.start : gap.stop, gap.point] = rigid_fill(pos, gap, cluster)
        used[f"{gap.point}:{gap.start}"] = cluster
    filled = np.where(mask, matrix, to_matrix(out))
    unfilled = int(np.isnan(filled).sum())
    return direct_result(
        filled,
        {
            "clusters_used": used,
            "cluster_spread": spread,
            "n_gaps": n_gaps,
            "n_unfilled": unfilled,
        },
        f"rigid-body fill: {len(used)} of {n_gaps} gaps from a cluster"
        + (
            f"; {unfilled} entries left NaN (no rigid cluster seen over the gap)"
            if unfilled
            else ""
        ),
        {
            "donors": donors,
            "n_donors": int(n_donors),
            "fallback": fallback,
            "wanted": None if wanted is None else int(np.count_nonzero(wanted)),
        },
    )
