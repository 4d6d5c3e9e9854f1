"""``segment``: fill a marker in the moving frame of its segment's donors, from how it sits there
as the segment deforms (a rigid-body fill that learns its cluster's flex from the take).

The rigid-body fill (:mod:`rankfill.solvers.rigid`) holds the point where it was, relative to
its donors, at the gap's anchors. A cluster is rarely rigid: an ankle among the knee, the ball
of the foot and the toes moves on its circle about the knee-to-ball axis as the toes flex; skin
markers slide. Here, for a gap of point ``p`` and a cluster ``C`` of donors seen through it:

1. every frame ``t`` where ``p`` and the cluster are seen is put in the cluster's own frame (the
   Kabsch rotation ``R_t`` and centroid ``c_t`` taking the cluster at the first anchor onto the
   cluster at ``t``): the point's local coordinates ``y_t = R_t^T (p_t - c_t)`` and the
   cluster's shape ``z_t = R_t^T (C_t - c_t)`` (its deformation);
2. a ridge regression ``y ~ b + W z`` is fitted over those frames on the shape's principal
   components (at most ``3k - 6`` for ``k`` donors, those holding any variance; none for a rigid
   cluster, which leaves the rigid-body fill);
3. across the gap, ``p_t = c_t + R_t (ŷ_t + e_t)``, ``e_t`` the regression's error at the two
   anchors blended linearly (one anchor at the take's edges), so the fill meets both ends.

On a CMU ankle's 1.3 s gap (peer case a_03_01_s0, knee, ball and toes as donors) the rigid-body
fill is 8 mm off, local PCA 9.4 mm, this 1.4 mm (``docs/method.md``).

Donors: the options are the rigid-body model's (``donors``, ``n_donors``, ``fallback``,
``wanted``), but the cluster is chosen for this model (:func:`choose_donors`): the donors
whose distances to the point vary least, whether or not they are rigid with each other (the
regression follows how they move against each other; the rigid-body fill's cluster, rigid in
itself, held a CMU ankle from the hip, the knee and the lower back at 343 mm off on a hidden
run, where knee, ball and toes give 4 mm).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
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
from .rigid import kabsch, not_collinear, outward_frames

#: Frames the regression of a gap is fitted on, at most (evenly spaced over those seen).
TRAIN_FRAMES = 500
#: Fewer frames than this where the point and its cluster are seen: the rigid-body fill.
MIN_TRAIN_FRAMES = 20
#: Ridge penalty per frame on the standardised shape components.
RIDGE = 1e-6
#: Shape components whose spread is below this fraction of the cluster's size are noise.
MIN_COMPONENT = 1e-4
CLAMP = False


def choose_donors(
    pos: Array, rigidity: Rigidity, gap: Gap, pool: list[int], n_donors: int
) -> tuple[list[int], float] | None:
    """The ``n_donors`` of ``pool`` whose distances to the point vary least (more while they
    are collinear at the first anchor), and the largest of those spreads; None when no 3 that
    are not collinear remain."""
    if len(pool) < 3:
        return None
    pool_a = np.asarray(pool, dtype=np.intp)
    spread = rigidity.row(gap.point)[pool_a]
    ranked = np.argsort(spread, kind="stable")
    order = pool_a[ranked[np.isfinite(spread[ranked])]].tolist()
    if len(order) < 3:
        return None
    cluster = order[:n_donors]
    rest = order[n_donors:]
    while not not_collinear(pos, gap.anchors[0], cluster):
        if not rest:
            return None
        cluster.append(rest.pop(0))
    return cluster, float(np.max(rigidity.row(gap.point)[cluster]))


def segment_clusters(
    positions: Array,
    gaps: list[tuple[int, int, int]],
    n_donors: int = 3,
    rigidity: Rigidity | None = None,
    best: bool = True,
) -> list[tuple[list[int] | None, float, float]]:
    """For each gap ``(point, start, stop)`` of ``positions`` (``(F, P, 3)``, NaN unseen): the
    donors the model fills it from, their largest spread to the point (None, inf: none), and
    that spread if every point seen at the gap's anchors were seen through it (a donor missing
    during the gap makes the cluster looser than the point's best; ``best=False``: not
    sought, inf). ``rigidity``: the take's :class:`Rigidity`, when the caller has it."""
    seen = np.asarray(~np.isnan(positions).any(axis=2))
    if rigidity is None:
        rigidity = Rigidity.shared(positions, seen)
    out: list[tuple[list[int] | None, float, float]] = []
    for p, a, b in gaps:
        gap = Gap(p, a, b, seen.shape[0])
        found = choose_donors(positions, rigidity, gap, candidates(None, gap, seen), n_donors)
        top = None
        if best:
            at_anchors = np.asarray(seen[gap.anchors].all(axis=0))
            at_anchors[p] = False
            loose = [int(q) for q in np.flatnonzero(at_anchors)]
            top = choose_donors(positions, rigidity, gap, loose, n_donors)
        out.append(
            (
                None if found is None else found[0],
                np.inf if found is None else found[1],
                np.inf if top is None else top[1],
            )
        )
    return out


@dataclass
class SegmentFit:
    """The regression of a point on its cluster's shape (module docstring, steps 1-2), in the
    frame of the cluster at ``ref``."""

    ref: Array  # (k, 3): the cluster at the first frame fitted on
    mean: Array  # (3k,): the mean shape
    basis: Array  # (c, 3k): the shape components kept, each divided by its spread
    coef: Array  # (1 + c, 3): intercept and weights


def fit_segment(pos: Array, seen: NDArray[np.bool_], p: int, cluster: list[int]) -> SegmentFit:
    """Fit point ``p`` on ``cluster`` over the frames where both are seen (at most
    :data:`TRAIN_FRAMES`, evenly spaced; at least one: a gap's anchors). Every gap of the point
    filled from this cluster shares it: the gaps are unseen frames, never fitted on, and a
    linear fit is the same in any fixed reference frame."""
    train = np.flatnonzero(seen[:, p] & seen[:, cluster].all(axis=1))
    if train.size > TRAIN_FRAMES:
        train = train[np.linspace(0, train.size - 1, TRAIN_FRAMES).astype(np.intp)]
    ref = pos[train[0], cluster]
    local, shape, _, _ = _in_cluster_frame(pos, train, p, cluster, ref)
    mean = shape.mean(axis=0)
    basis = np.zeros((0, shape.shape[1]))
    if train.size >= MIN_TRAIN_FRAMES:
        _, sv, vt = np.linalg.svd(shape - mean, full_matrices=False)
        size = float(np.sqrt(np.mean(np.sum((ref - ref.mean(axis=0)) ** 2, axis=1))))
        spread = sv / np.sqrt(train.size)
        keep = spread > MIN_COMPONENT * max(size, 1e-12)
        keep[max(0, 3 * len(cluster) - 6) :] = False
        basis = vt[keep] / spread[keep, None]
    design = _design(shape, mean, basis)
    penalty = RIDGE * train.size * np.eye(design.shape[1])
    penalty[0, 0] = 0.0
    coef = np.linalg.solve(design.T @ design + penalty, design.T @ local)
    return SegmentFit(ref, mean, basis, np.asarray(coef, dtype=np.float64))


def _in_cluster_frame(
    pos: Array, frames: NDArray[np.intp], p: int, cluster: list[int], ref: Array
) -> tuple[Array, Array, Array, Array]:
    """The point's coordinates and the cluster's shape in the cluster's frame at ``frames``,
    and that frame (rotations, centroids)."""
    # Only the cluster's and the point's samples (a copy of every point's would cost the most).
    donors = pos[frames[:, None], np.asarray(cluster)[None, :]]
    rot, _, centre = kabsch(ref, donors)
    # R^T (x - c), as row vectors: (x - c) @ R.
    local = ((pos[frames, p] - centre)[:, None, :] @ rot)[:, 0, :]
    shape = ((donors - centre[:, None, :]) @ rot).reshape(frames.size, -1)
    return local, shape, rot, centre


def _design(shape: Array, mean: Array, basis: Array) -> Array:
    return np.concatenate([np.ones((shape.shape[0], 1)), (shape - mean) @ basis.T], axis=1)


def segment_fill(
    pos: Array,
    seen: NDArray[np.bool_],
    gap: Gap,
    cluster: list[int],
    fit: SegmentFit | None = None,
) -> Array:
    """The fill of ``gap`` (module docstring), ``(gap frames, 3)``; ``fit``: the point's
    :func:`fit_segment` on ``cluster``, when already made."""
    if fit is None:
        fit = fit_segment(pos, seen, gap.point, cluster)
    frames = np.concatenate([np.arange(gap.start, gap.stop), gap.anchors]).astype(np.intp)
    local, shape, rot, centre = _in_cluster_frame(pos, frames, gap.point, cluster, fit.ref)
    est = _design(shape, fit.mean, fit.basis) @ fit.coef
    n_gap = gap.stop - gap.start
    err = local[n_gap:] - est[n_gap:]
    for k, anchor in enumerate(gap.anchors):
        # Glitches next to the gap (rankfill.solvers._glitch): the regression's error there
        # and the point's trajectory both break their course; the first steady frame's error.
        idx = outward_frames(pos, gap, cluster, anchor)
        if idx.size > _glitch.MIN_SAMPLES + 1:
            loc, shp, _, _ = _in_cluster_frame(pos, idx, gap.point, cluster, fit.ref)
            res = loc - _design(shp, fit.mean, fit.basis) @ fit.coef
            j = _glitch.steady_place(res, pos[idx, gap.point])
            if j:
                err[k] = res[j]
    inside = est[:n_gap]
    if len(gap.anchors) == 2:
        w = ramp(gap)[:, None]
        inside = inside + (1 - w) * err[0] + w * err[1]
    else:
        inside = inside + err[0]
    return np.asarray((rot[:n_gap] @ inside[:, :, None])[:, :, 0] + centre[:n_gap])


@register("segment", options=["donors", "n_donors", "fallback", "wanted", "max_spread"])
def segment(
    matrix: Array,
    mask: NDArray[np.bool_],
    *,
    donors: Any = None,
    n_donors: int = 3,
    fallback: bool = False,
    wanted: NDArray[np.bool_] | None = None,
    max_spread: float | None = None,
    **_: Any,
) -> CompletionResult:
    """Deformable-segment fill from a cluster of >= 3 donor points; see the module docstring.

    The options are :func:`rankfill.solvers.rigid.rigid`'s, and ``max_spread`` (in the
    matrix's units, default no limit): a gap whose donors include one whose distance to the
    point varies by more than this (standard deviation over the take) is left NaN. A far
    donor that does not move with the point's segment (an ankle's gap filled from the foot,
    the toes and a clavicle while the knee was missing too) makes the regression fit that
    donor's coordination with the point, which the gap need not share.
    """
    if max_spread is not None and not (
        isinstance(max_spread, int | float | np.floating)
        and not isinstance(max_spread, bool)
        and max_spread >= 0
    ):
        raise InputError(f"segment: max_spread must be a number >= 0, got {max_spread!r}")
    cluster_options(n_donors, fallback, "segment")
    pos, seen = as_points(matrix, mask)
    wanted_pt = wanted_points(wanted, matrix.shape, "segment")
    table = donor_table(donors, pos.shape[1], "segment")
    out = pos.copy()
    used: dict[str, list[int]] = {}
    n_gaps = loose = 0
    rigidity = Rigidity.shared(pos, seen)
    fits: dict[tuple[int, tuple[int, ...]], SegmentFit] = {}
    for gap in gaps(seen):
        n_gaps += 1
        if wanted_pt is not None and not wanted_pt[gap.start : gap.stop, gap.point].any():
            continue
        found = serve(choose_donors, pos, rigidity, gap, seen, table, int(n_donors), fallback)
        if found is None:
            continue
        cluster, to_point = found
        if max_spread is not None and not to_point <= max_spread:
            loose += 1
            continue
        key = (gap.point, tuple(cluster))
        if key not in fits:
            fits[key] = fit_segment(pos, seen, gap.point, cluster)
        out[gap.start : gap.stop, gap.point] = segment_fill(pos, seen, gap, cluster, fits[key])
        used[f"{gap.point}:{gap.start}"] = cluster
    filled = np.where(mask, matrix, to_matrix(out))
    unfilled = int(np.isnan(filled).sum())
    return direct_result(
        filled,
        {
            "clusters_used": used,
            "n_gaps": n_gaps,
            "n_loose": loose,
            "n_unfilled": unfilled,
        },
        f"segment fill: {len(used)} of {n_gaps} gaps from a cluster"
        + (
            f"; {unfilled} entries left NaN (no cluster seen over the gap, or one looser "
            "than max_spread)"
            if unfilled
            else ""
        ),
        {
            "donors": donors,
            "n_donors": int(n_donors),
            "fallback": fallback,
            "max_spread": max_spread,
            "wanted": None if wanted is None else int(np.count_nonzero(wanted)),
        },
    )
