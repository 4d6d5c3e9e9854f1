"""Joint positions back to AMC DOF values (the inverse of :func:`asf_amc.forward_kinematics`).

As for BVH (:mod:`rankfill.io._bvh_pose`), frames whose positions are the file's keep their
values, and the others are solved from the root down, each bone from the positions already
realised above it. A bone turns about its start; what its rotation must place is its own end,
the ends of the bones below it that have no DOF of their own (CMU's hip joints below the root,
a thumb's fixed tip), and, when a bone below it turns about fewer than three axes (a CMU knee
about one), that bone's end too, since the hinge's axis turns with this bone: a femur's twist
decides where the ankle can go. With three rotation DOFs the starting rotation is the one
:func:`rankfill.io._kinematics.fit_rotation` gives (the file's twist kept where the vectors do
not fix it); with hinges below, or fewer DOFs, Gauss-Newton steps on the placed points' offsets
from their targets refine the angles, from the file's. The angles are written as the bone's DOF
values, nearest the file's. Translation and length DOFs keep the file's values; the root's
translation is solved.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ._kinematics import euler_degrees, fit_rotation, order_rotation

if TYPE_CHECKING:
    from .asf_amc import AsfSkeleton

Array = NDArray[np.float64]

_ROT = ("rx", "ry", "rz")
_TRANS = ("tx", "ty", "tz")
#: Levenberg-Marquardt steps of a bone's angles at most.
_STEPS = 20
#: Bones solved together at most: one and the chains of fewer-axis bones below it.
MAX_GROUP = 6
#: Changed frames solved at once.
FRAME_BLOCK = 4096
#: Weight of a measured point against a filled one where the skeleton cannot place both.
MEASURED_WEIGHT = 1e4
#: Twists about its end's direction a bone with hinges below starts from, and the steps each
#: start gets before the best one per frame goes on.
TWISTS = 8
TWIST_STEPS = 6
#: Of the frames that search the twists, every this-th does; the others start from the
#: nearer searched frame's solution (a sketch's writes 25-50 % faster, the same misfit).
ANCHOR_STEP = 8
#: A frame whose points are each placed within this share of its group's size by the file's
#: twist gets no other start.
TWIST_TOLERANCE = 1e-3


def _apply(rot: Array, v: Array) -> Array:
    """Each rotation ``(n, 3, 3)`` applied to its vector ``(n, 3)`` (a batched product, faster
    than ``einsum`` on these small matrices)."""
    return np.asarray((rot @ v[:, :, None])[:, :, 0])


def _cross(a: Array, b: Array) -> Array:
    """``np.cross`` of broadcast vectors on the last axis, by its own formula without its
    axis handling (a tenth of a sketch's write went to that, on these small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _about(u: Array, angles: Array) -> Array:
    """Rotations ``(n, 3, 3)`` by ``angles`` about the unit axis ``u`` (Rodrigues)."""
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    c = np.cos(angles)[:, None, None]
    s = np.sin(angles)[:, None, None]
    return np.asarray(c * np.eye(3) + s * k + (1.0 - c) * np.outer(u, u))


def _fixed_below(
    asf: AsfSkeleton, name: str, values: dict[str, Array], n: int
) -> list[tuple[int, Array]]:
    """The bones below ``name`` that do not rotate on their own, and those below them, each
    with its end's vector from ``name``'s end in ``name``'s frame, per frame (a translation or
    length DOF, kept as the file's, moves it): ``(point index, (n, 3))``."""
    out: list[tuple[int, Array]] = []
    for child in asf.hierarchy.get(name, []):
        bone = asf.bone(child)
        if any(d in _ROT for d in bone.dof):
            continue
        v = np.broadcast_to(bone.direction * bone.length, (n, 3)).copy()
        vals = values.get(child)
        if vals is not None and vals.shape[1]:
            ch = {d: vals[:, k] for k, d in enumerate(bone.dof)}
            if "l" in ch:
                v += bone.direction[None, :] * ch["l"][:, None]
            if any(d in ch for d in _TRANS):
                t = np.stack([ch.get(d, np.zeros(n)) for d in _TRANS], axis=1)
                v += t @ order_rotation(bone.axis, bone.axis_order).T
        out.append((asf.bones.index(bone) + 1, v))
        out.extend((i, v + w) for i, w in _fixed_below(asf, child, values, n))
    return out


@dataclass
class _Link:
    """A bone of one solve: its frame ``c``, its rotation DOFs (columns in its values, axes),
    its end's vector from its start (``own``, per frame; zero for the root), the points it
    places (its end when ``point`` is set, then its fixed bones, by vectors from its end), and
    the link whose end it starts at (-1: the pivot)."""

    c: Array
    cols: list[int]
    axes: list[int]
    own: Array
    point: int | None
    fixed: list[tuple[int, Array]]
    parent: int

    def local(self, angles: Array) -> Array:
        """``C @ M @ C.T``: each DOF turns about its axis as the bone frame carries it."""
        return self.local_and_partials(angles)[0]

    def local_and_partials(self, angles: Array) -> tuple[Array, list[Array]]:
        """:meth:`local` and the products of its first 1, 2, ... steps."""
        rot: Array | None = None
        partial: list[Array] = []
        for k, axis in enumerate(self.axes):
            step = _about(self.c[:, axis], angles[:, k])
            rot = step if rot is None else step @ rot
            partial.append(rot)
        if rot is None:
            return np.broadcast_to(np.eye(3), (len(angles), 3, 3)), partial
        return rot, partial

    @property
    def points(self) -> list[int]:
        return ([self.point] if self.point is not None else []) + [i for i, _ in self.fixed]


def _link(
    asf: AsfSkeleton, name: str, sub: dict[str, Array], rows: NDArray[np.intp], parent: int
) -> _Link:
    """Bone ``name`` (or the root) in the frames ``rows`` of the DOF values ``sub``."""
    from .asf_amc import AsfBone

    values = sub[name][rows]
    if name == "root":
        dofs, c = asf.root.order, order_rotation(asf.root.orientation, asf.root.axis_order)
        own, point = np.zeros((len(values), 3)), None
    else:
        bone: AsfBone = asf.bone(name)
        dofs, c = bone.dof, order_rotation(bone.axis, bone.axis_order)
        ch = {d: values[:, k] for k, d in enumerate(dofs)}
        length = bone.length + ch["l"] if "l" in ch else np.full(len(values), bone.length)
        own, point = bone.direction[None, :] * length[:, None], asf.bones.index(bone) + 1
    cols = [k for k, d in enumerate(dofs) if d in _ROT]
    fixed = _fixed_below(asf, name, {k: v[rows] for k, v in sub.items()}, len(rows))
    return _Link(c, cols, [_ROT.index(dofs[k]) for k in cols], own, point, fixed, parent)


def _placed(
    links: list[_Link], params: Array, rows: NDArray[np.intp], jacobian: bool = False
) -> tuple[Array, Array, Array | None]:
    """The points a group's angles ``params`` ``(n, all DOFs)`` place in its frames ``rows``,
    relative to the pivot in the parent's frame, ``(n, points, 3)``, the first link's rotation
    ``(n, 3, 3)`` and, with ``jacobian``, the points' derivatives by each angle ``(n, points,
    3, all DOFs)``: a turn about a world axis ``w`` at a joint ``s`` moves every point ``p``
    it carries by ``w x (p - s)`` per radian (exact, where finite differences cost one more
    placement per angle)."""
    rots: list[Array] = []
    ends: list[Array] = []
    out: list[Array] = []
    owner: list[int] = []
    # Per angle: its link and the world axis it turns about.
    turns: list[tuple[int, Array]] = []
    starts: list[Array] = []
    at = 0
    for li, link in enumerate(links):
        k = len(link.cols)
        local, partial = link.local_and_partials(params[:, at : at + k])
        at += k
        rot = local if link.parent < 0 else rots[link.parent] @ local
        own = link.own[rows]
        start = np.zeros_like(own) if link.parent < 0 else ends[link.parent]
        end = start + _apply(rot, own)
        if jacobian:
            # Angle j turns about rot @ P_j^T u_j, P_j the product of the link's first j+1
            # steps (its axis u_j is carried by the later steps only).
            for j, axis in enumerate(link.axes):
                u = link.c[:, axis]
                turns.append((li, _apply(rot, u @ partial[j])))
            starts.append(start)
        rots.append(rot)
        ends.append(end)
        if link.point is not None:
            out.append(end)
            owner.append(li)
        for _, v in link.fixed:
            out.append(end + _apply(rot, v[rows]))
            owner.append(li)
    points = np.stack(out, axis=1)
    if not jacobian:
        return points, rots[0], None
    below = [{li} for li in range(len(links))]
    for li, link in enumerate(links):
        up = link.parent
        while up >= 0:
            below[up].add(li)
            up = links[up].parent
    jac = np.zeros((*points.shape, len(turns)))
    for col, (li, w) in enumerate(turns):
        carried = np.asarray([o in below[li] for o in owner])
        arm = points[:, carried] - starts[li][:, None, :]
        jac[..., col][:, carried] = _cross(w[:, None, :], arm)
    return points, rots[0], jac


def _about_each(u: Array, angle: float) -> Array:
    """Rotations ``(n, 3, 3)`` by ``angle`` about each unit axis ``u`` ``(n, 3)`` (Rodrigues)."""
    k = np.zeros((len(u), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = u[:, 2], -u[:, 1], u[:, 0]
    return np.asarray(
        np.cos(angle) * np.eye(3)
        + np.sin(angle) * k
        + (1.0 - np.cos(angle)) * np.einsum("ni,nj->nij", u, u)
    )


def _solve(
    links: list[_Link],
    values: list[Array],
    targets: Array,
    present: NDArray[np.bool_],
    weight: Array,
) -> Array:
    """The first link's angles ``(n, k)`` that place the group's points nearest ``targets``
    (``weight`` ``(n, points)`` in the least squares)."""
    params = np.concatenate(
        [v[:, link.cols] for link, v in zip(links, values, strict=True)], axis=1
    )
    first = links[0]
    k0 = len(first.cols)
    starts = [params]
    if k0 == 3:
        # The rigid start: the first link's own points turned onto theirs, twist kept.
        base = first.own[0]
        vectors = [base] if first.point is not None else []
        vectors += [base + v[0] for _, v in first.fixed]
        varying = np.ptp(first.own, axis=0).max() > 0 or any(
            np.ptp(v, axis=0).max() > 0 for _, v in first.fixed
        )
        if vectors and (np.linalg.norm(vectors, axis=1) > 1e-12).any():
            k_own = len(vectors)
            start = first.local(params[:, :3])
            fitted = fit_rotation(
                np.stack(vectors), targets[:, :k_own], present[:, :k_own], start, weight[:, :k_own]
            )
            rev = (first.axes[2], first.axes[1], first.axes[0])
            ref = np.rad2deg(params[:, 2::-1])

            def angles_of(rot: Array) -> Array:
                m = np.einsum("ji,njk,kl->nil", first.c, rot, first.c)
                # C^T L C is the motion rotation R_3 R_2 R_1: intrinsic about the axes reversed.
                return np.deg2rad(euler_degrees(m, rev, ref))[:, ::-1]

            params[:, :3] = angles_of(fitted)
            if len(links) > 1 and first.point is not None:
                # The twist about the bone that a hinge below needs is not the file's after a
                # large change (a pose from elsewhere in the take): starts at TWISTS turns of
                # the bone about its own end's direction, each refined, the best kept per frame.
                axis = targets[:, 0] / np.maximum(
                    np.linalg.norm(targets[:, 0], axis=1, keepdims=True), 1e-300
                )
                for psi in np.linspace(0.0, 2.0 * np.pi, TWISTS, endpoint=False)[1:]:
                    other = params.copy()
                    other[:, :3] = angles_of(_about_each(axis, float(psi)) @ fitted)
                    starts.append(other)
        if len(links) == 1 and not varying:
            return params[:, :3]
    mask = np.asarray(present[:, :, None] * np.sqrt(weight)[:, :, None], dtype=np.float64)
    goal = np.where(present[:, :, None], targets, 0.0)
    params, cost = _refine(links, params, goal, mask, _STEPS)
    if len(starts) > 1:
        # The other twists only where the file's does not reach: a frame placed within
        # TWIST_TOLERANCE of its group's size needs no other start, and the twist search (8
        # starts) was three quarters of the write of a sketch.
        size = np.abs(goal).reshape(len(goal), -1).max(axis=1)
        # Every point within the tolerance: the misfit below the least weight's share of it.
        least = np.where(present, mask[:, :, 0] ** 2, np.inf).min(axis=1)
        reach = least * (TWIST_TOLERANCE * size) ** 2
        far_all = np.flatnonzero(cost > reach)
        far = far_all[::ANCHOR_STEP] if ANCHOR_STEP > 1 else far_all
        if len(far):
            # Frames are solved independently, so every start is one more block of frames.
            many = len(starts) - 1
            sub = [_taken(link, far, many) for link in links]
            tried, costs = _refine(
                sub,
                np.concatenate([s[far] for s in starts[1:]]),
                np.tile(goal[far], (many, 1, 1)),
                np.tile(mask[far], (many, 1, 1)),
                TWIST_STEPS,
            )
            best = np.argmin(costs.reshape(many, -1), axis=0)
            other = tried.reshape(many, len(far), -1)[best, np.arange(len(far))]
            other, other_cost = _refine(
                [_taken(link, far, 1) for link in links],
                other,
                goal[far],
                mask[far],
                _STEPS,
            )
            better = other_cost < cost[far]
            params[far[better]] = other[better]
            cost[far[better]] = other_cost[better]
            rest = np.setdiff1d(far_all, far)
            if len(rest):
                # A frame between two searched ones starts from the nearer one's solution:
                # poses change little from frame to frame.
                at = np.searchsorted(far, rest)
                lo, hi = far[np.maximum(at - 1, 0)], far[np.minimum(at, len(far) - 1)]
                near = np.where(rest - lo <= hi - rest, lo, hi)
                moved, moved_cost = _refine(
                    [_taken(link, rest, 1) for link in links],
                    params[near].copy(),
                    goal[rest],
                    mask[rest],
                    TWIST_STEPS + _STEPS,
                )
                better = moved_cost < cost[rest]
                params[rest[better]] = moved[better]
    return params[:, :k0]


def _taken(link: _Link, rows: NDArray[np.intp], times: int) -> _Link:
    """``link`` in the frames ``rows`` only, its per-frame vectors repeated ``times`` over (for
    stacked starts)."""
    return replace(
        link,
        own=np.tile(link.own[rows], (times, 1)),
        fixed=[(i, np.tile(v[rows], (times, 1))) for i, v in link.fixed],
    )


def _refine(
    links: list[_Link], params: Array, goal: Array, mask: Array, steps: int
) -> tuple[Array, Array]:
    """Levenberg-Marquardt steps from ``params``: the angles and each frame's misfit."""

    def misfit(p: Array, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        """The residuals ``(n, 3 points)`` and their derivatives ``(n, 3 points, DOFs)``."""
        got, _, jac = _placed(links, p, rows, jacobian=True)
        assert jac is not None
        w = mask[rows]
        return (
            np.asarray(((got - goal[rows]) * w).reshape(len(rows), -1)),
            np.asarray((jac * w[..., None]).reshape(len(rows), -1, p.shape[1])),
        )

    # Per frame: a step that does not lower the frame's misfit is undone and the damping
    # raised, so that no frame ends farther than it started; a frame leaves the loop once its
    # steps stop changing it. Each placement gives the derivatives too: a step taken needs
    # them at its end.
    every = np.arange(len(params))
    r, jac = misfit(params, every)
    cost = np.einsum("nr,nr->n", r, r)
    # Each frame's own scale: a frame's solve must not depend on the others in its block.
    size = np.abs(goal).reshape(len(goal), -1).max(axis=1, initial=0.0) + 1e-300
    damping = np.full(len(params), 1e-6)
    active = every[cost > (1e-12 * size) ** 2]
    eye = np.eye(params.shape[1])
    for _ in range(steps):
        if not len(active):
            break
        p, ra, ja = params[active], r[active], jac[active]
        jt = np.swapaxes(ja, 1, 2)
        jtj = jt @ ja
        scale = np.trace(jtj, axis1=1, axis2=2) / len(eye) + 1e-300
        jtj = jtj + (damping[active] * scale)[:, None, None] * eye
        step = np.linalg.solve(jtj, -(jt @ ra[..., None]))[..., 0]
        r_trial, j_trial = misfit(p + step, active)
        cost_trial = np.einsum("nr,nr->n", r_trial, r_trial)
        before = cost[active]
        better = cost_trial < before
        take = active[better]
        params[take] = p[better] + step[better]
        r[take] = r_trial[better]
        jac[take] = j_trial[better]
        cost[take] = cost_trial[better]
        damping[active] = np.where(better, damping[active] / 3.0, damping[active] * 10.0)
        # Done: a step below a millionth of a degree, or a misfit that no longer shrinks (the
        # positions the skeleton cannot take), or no step found.
        gain = (before - cost[active]) > 1e-9 * before
        moving = np.where(better, (np.abs(step).max(axis=1) > 1e-8) & gain, damping[active] < 1e6)
        active = active[moving & (cost[active] > (1e-12 * size[active]) ** 2)]
    return params, cost


def solve_values(
    asf: AsfSkeleton,
    values: dict[str, Array],
    targets: Array,
    frames: NDArray[np.intp],
    measured: NDArray[np.bool_] | None = None,
) -> dict[str, Array]:
    """DOF values (``"root"`` and each bone -> ``(n_frames, n_dof)``, radians and file units):
    the file's, with ``frames`` solved for ``targets`` ``(n_frames, 1 + n_bones, 3)`` (file
    length units, NaN where a point is missing). Where the skeleton cannot place every point,
    the ``measured`` ones ``(n_frames, 1 + n_bones)`` (not filled) are placed first
    (:data:`MEASURED_WEIGHT`)."""
    out = {k: v.copy() for k, v in values.items()}
    # Frames are solved independently: in blocks, so that the solver's per-frame arrays stay
    # small on a long take.
    weight = np.ones(targets.shape[:2])
    if measured is not None:
        weight[measured] = MEASURED_WEIGHT
    for part in np.array_split(frames, -(-len(frames) // FRAME_BLOCK)) if len(frames) else []:
        _solve_frames(asf, out, targets, weight, part)
    return out


def _solve_frames(
    asf: AsfSkeleton,
    out: dict[str, Array],
    targets: Array,
    weight: Array,
    frames: NDArray[np.intp],
) -> None:
    """:func:`solve_values` for the frames ``frames``, in place in ``out``."""
    tgt = targets[frames]
    wgt = weight[frames]
    n = len(frames)
    realised = np.zeros((n, 1 + len(asf.bones), 3))
    glob: list[Array | None] = [None] * (1 + len(asf.bones))
    point_of = {name: i for i, name in enumerate(asf.point_names)}
    sub = {k: v[frames] for k, v in out.items()}

    root = asf.root
    rv = sub["root"]
    here = tgt[:, 0]
    seen = np.isfinite(here).all(axis=1)
    trans = np.zeros((n, 3))
    for k, d in enumerate(root.order):
        if d in _TRANS:
            axis = _TRANS.index(d)
            rv[seen, k] = here[seen, axis] - root.position[axis]
            trans[:, axis] = rv[:, k]
    realised[:, 0] = root.position + trans
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    every = np.arange(n)

    def turn(name: str, pivot: Array, parent_rot: Array) -> Array:
        """Solve ``name``'s rotation DOFs in ``sub`` and return its global rotation."""
        first = _link(asf, name, sub, every, -1)
        if not first.cols:
            return parent_rot
        # The bones below that turn about fewer than three axes, down each chain of them (a
        # CMU forearm, wrist and hand): where their ends can go turns with this bone.
        group: list[tuple[str, int]] = [(name, -1)]
        for i, (above, _) in enumerate(group):
            if len(group) >= MAX_GROUP:
                break
            group += [
                (c, i)
                for c in asf.hierarchy.get(above, [])
                if 0 < sum(d in _ROT for d in asf.bone(c).dof) < 3
                and not any(d in _TRANS or d == "l" for d in asf.bone(c).dof)
            ][: MAX_GROUP - len(group)]
        points = [p for b, i in group for p in _link(asf, b, sub, every, i).points]
        if points:
            rel = np.einsum("nji,nkj->nki", parent_rot, tgt[:, points] - pivot[:, None, :])
            present = np.isfinite(rel).all(axis=2)
            solved = present.any(axis=1)
            if solved.any():
                idx = np.flatnonzero(solved)
                links = [_link(asf, b, sub, idx, i) for b, i in group]
                angles = _solve(
                    links,
                    [sub[b][idx] for b, _ in group],
                    np.where(present[:, :, None], rel, 0.0)[idx],
                    present[idx],
                    wgt[np.ix_(idx, np.asarray(points, dtype=np.intp))],
                )
                sub[name][np.ix_(solved, first.cols)] = angles
        return np.asarray(parent_rot @ first.local(sub[name][:, first.cols]))

    glob[0] = turn("root", realised[:, 0], eye)
    for b_idx in asf.fk_order():
        bone = asf.bones[b_idx]
        me = b_idx + 1
        parent = point_of[bone.parent]
        r_parent = glob[parent]
        assert r_parent is not None
        start = realised[:, parent].copy()
        bv = sub.get(bone.name, np.zeros((n, 0)))
        ch = {d: bv[:, k] for k, d in enumerate(bone.dof)}
        if any(d in ch for d in _TRANS):
            c = order_rotation(bone.axis, bone.axis_order)
            t = np.stack([ch.get(d, np.zeros(n)) for d in _TRANS], axis=1)
            start = start + np.einsum("nij,nj->ni", r_parent, t @ c.T)
        rot = turn(bone.name, start, r_parent) if bone.name in sub else r_parent
        glob[me] = rot
        link = _link(asf, bone.name, sub, every, -1)
        realised[:, me] = start + np.einsum("nij,nj->ni", rot, link.own)
    for name, v in sub.items():
        out[name][frames] = v


__all__ = ["solve_values"]
