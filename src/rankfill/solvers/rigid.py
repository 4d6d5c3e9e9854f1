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
every point or a dict ``{target: [candidates]}``; ``n_donors`` (default 3) of them are used: those
seen over the gap and its anchors whose distance to ``p`` varies least over the take, with more
added while the chosen ones are (nearly) collinear. A gap with fewer than 3 usable donors is left
NaN (``info["n_unfilled"]`` counts its entries).

Option ``wanted`` (a boolean array of the matrix's shape, default all) fills only the gaps that
hold a True entry of it and leaves the others NaN: a gap's fill reads the observed samples only,
never another gap's fill, so the gaps filled are exactly as without it (a caller who reads a
few gaps, such as :func:`rankfill.fill`'s validation at its hidden runs, skips the rest).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import register
from ._donors import Array, Gap, Rigidity, as_points, candidates, donor_table, gaps, ramp, to_matrix
from .result import CompletionResult

#: Clusters whose second singular value is below this fraction of the first are collinear.
COLLINEAR = 1e-3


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


def rigid_fill(pos: Array, gap: Gap, cluster: list[int]) -> Array:
    """The rigid-body fill of ``gap`` from ``cluster`` (module docstring), ``(gap frames, 3)``."""
    cur = pos[gap.start : gap.stop][:, cluster]  # (n, k, 3)
    preds = []
    for r in gap.anchors:
        rot, c_ref, c_cur = kabsch(pos[r, cluster], cur)
        rel = pos[r, gap.point] - c_ref
        preds.append(np.einsum("nij,j->ni", rot, rel) + c_cur)
    if len(preds) == 1:
        return np.asarray(preds[0], dtype=np.float64)
    w = ramp(gap)[:, None]
    return np.asarray((1 - w) * preds[0] + w * preds[1], dtype=np.float64)


def _not_collinear(pos: Array, frame: int, cluster: list[int]) -> bool:
    pts = pos[frame, cluster]
    s = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    return bool(s[0] > 0 and s[1] > COLLINEAR * s[0])


def choose_cluster(
    pos: Array, rigidity: Rigidity, gap: Gap, pool: list[int], n_donors: int
) -> list[int] | None:
    """The ``n_donors`` most rigid donors (more while collinear), or None when under 3 remain."""
    if len(pool) < 3:
        return None
    order = [pool[i] for i in np.argsort(rigidity(gap.point, pool), kind="stable")]
    cluster = order[:n_donors]
    extra = order[n_donors:]
    frame = gap.anchors[0]
    while not _not_collinear(pos, frame, cluster):
        if not extra:
            return None
        cluster.append(extra.pop(0))
    return cluster


@register("rigid", options=["donors", "n_donors", "wanted"])
def rigid(
    matrix: Array,
    mask: NDArray[np.bool_],
    *,
    donors: Any = None,
    n_donors: int = 3,
    wanted: NDArray[np.bool_] | None = None,
    **_: Any,
) -> CompletionResult:
    """Rigid-body fill from a cluster of >= 3 donor points; see the module docstring."""
    if isinstance(n_donors, bool) or not isinstance(n_donors, int | np.integer) or n_donors < 3:
        raise InputError(f"rigid: n_donors must be a whole number >= 3, got {n_donors!r}")
    pos, seen = as_points(matrix, mask)
    wanted_pt = None
    if wanted is not None:
        wanted = np.asarray(wanted, dtype=bool)
        if wanted.shape != matrix.shape:
            raise InputError(
                f"rigid: wanted must have the matrix's shape {matrix.shape}, got {wanted.shape}"
            )
        # A point's gap is wanted when any of its coordinates is (its rows fill together).
        wanted_pt = np.asarray(wanted.reshape(-1, 3, matrix.shape[1]).any(axis=1).T)
    table = donor_table(donors, pos.shape[1], "rigid")
    out = pos.copy()
    used: dict[str, list[int]] = {}
    n_gaps = 0
    rigidity = Rigidity(pos, seen)
    for gap in gaps(seen):
        n_gaps += 1
        if wanted_pt is not None and not wanted_pt[gap.start : gap.stop, gap.point].any():
            continue
        cluster = choose_cluster(pos, rigidity, gap, candidates(table, gap, seen), int(n_donors))
        if cluster is None:
            continue
        out[gap.start : gap.stop, gap.point] = rigid_fill(pos, gap, cluster)
        used[f"{gap.point}:{gap.start}"] = cluster
    filled = np.where(mask, matrix, to_matrix(out))
    unfilled = int(np.isnan(filled).sum())
    return CompletionResult(
        matrix=filled,
        rank=None,
        n_iter=0,
        converged=True,
        residual=0.0,
        info={"clusters_used": used, "n_gaps": n_gaps, "n_unfilled": unfilled},
        message=f"rigid-body fill: {len(used)} of {n_gaps} gaps from a cluster"
        + (
            f"; {unfilled} entries left NaN (no rigid cluster seen over the gap)"
            if unfilled
            else ""
        ),
    )
