"""Joint positions back to BVH channel values (the inverse of :func:`bvh.forward_kinematics`).

A BVH file stores rotations; rankfill works on positions. Writing a motion whose positions were
filled, denoised or sketched back to BVH needs, for every frame that changed, the channel values
whose forward kinematics put the joints there. Frames whose positions are the file's own keep
their values exactly. In a changed frame the joints are solved from the root down, each from
the positions already realised above it:

* a position channel takes the coordinate that puts its joint at the target (the root's position
  is its OFFSET plus its channels; below the root, channels replace the OFFSET);
* a joint's rotation turns its children's OFFSETs onto the directions to their targets: with one
  child (or children in one line) the smallest rotation that does it, applied to the file's own
  rotation, so that the twist about the bone, which positions do not fix, stays the file's; with
  children in more than one direction the best rotation in the least-squares sense (Kabsch);
* the rotation is written as the joint's own Euler angles in its channel order, the one of the
  two equivalent triples that is nearest the file's value for that frame, each angle moved by
  whole turns to the file's value, so that curves stay continuous in an animation editor.

A child whose target is missing does not steer its parent, and a joint whose children are all
missing keeps the file's rotation. A joint with fewer than three rotation channels keeps the
file's values (its few degrees of freedom cannot follow an arbitrary direction). BVH bones have
fixed lengths, so a motion whose joint-to-joint distances changed is written at the directions
it gives, with the OFFSET lengths; the caller measures how far the result is from the targets.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ._kinematics import axis_rotation

if TYPE_CHECKING:
    from .bvh import BvhFile, BvhJoint

Array = NDArray[np.float64]

#: Children whose OFFSETs are shorter than this fraction of the longest do not steer a rotation.
_SHORT_OFFSET = 1e-9


def _rotation_channels(joint: BvhJoint) -> list[tuple[int, int]]:
    """(column offset within the joint's channels, axis) of each rotation channel, in order."""
    return [
        (k, "xyz".index(ch[0].lower()))
        for k, ch in enumerate(joint.channels)
        if ch.lower().endswith("rotation")
    ]


def local_rotation(joint: BvhJoint, values: Array) -> Array | None:
    """The joint's rotation ``(frames, 3, 3)`` from its channel values, None without rotations."""
    rot: Array | None = None
    for k, axis in _rotation_channels(joint):
        step = axis_rotation(axis, np.deg2rad(values[:, joint.channel_start + k]))
        rot = step if rot is None else rot @ step
    return rot


def euler_degrees(rotation: Array, axes: tuple[int, int, int], reference: Array) -> Array:
    """Angles (degrees) ``(a, b, c)`` with ``R_axes[0](a) @ R_axes[1](b) @ R_axes[2](c) = R``.

    ``axes`` are three distinct axes (0 = x); of the two triples that give each rotation, the one
    nearest ``reference`` (``(frames, 3)`` degrees) after moving each angle by whole turns.
    """
    from scipy.spatial.transform import Rotation

    seq = "".join("XYZ"[a] for a in axes)  # upper case: intrinsic, as BVH composes them
    first = Rotation.from_matrix(rotation).as_euler(seq, degrees=True)
    # (a + 180, 180 - b, c + 180) is the same rotation for any three distinct axes.
    second = np.stack([first[:, 0] + 180.0, 180.0 - first[:, 1], first[:, 2] + 180.0], axis=1)
    near = [c + 360.0 * np.round((reference - c) / 360.0) for c in (first, second)]
    cost = [np.abs(n - reference).sum(axis=1) for n in near]
    return np.asarray(np.where((cost[1] < cost[0])[:, None], near[1], near[0]), dtype=np.float64)


def _smallest_rotation(a: Array, b: Array) -> Array:
    """Rotations ``(n, 3, 3)`` taking unit vectors ``a`` onto unit vectors ``b`` (rows) by the
    smallest angle; a half turn about a perpendicular axis where ``b = -a``."""
    v = np.cross(a, b)
    c = np.einsum("ij,ij->i", a, b)
    k = np.zeros((len(a), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    opposite = c < -1.0 + 1e-12
    scale = np.where(opposite, 0.0, 1.0 / np.where(opposite, 1.0, 1.0 + c))
    out = np.eye(3) + k + (k @ k) * scale[:, None, None]
    if opposite.any():
        # Any axis perpendicular to a: a half turn about it is 2 u u^T - I.
        aa = a[opposite]
        helper = np.where(np.abs(aa[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        u = np.cross(aa, helper)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        out[opposite] = 2.0 * np.einsum("ni,nj->nij", u, u) - np.eye(3)
    return out


def _unit(v: Array) -> tuple[Array, Array]:
    norm = np.linalg.norm(v, axis=-1)
    return v / np.where(norm > 0, norm, 1.0)[..., None], norm


def _fit_rotation(
    offsets: Array, targets: Array, present: NDArray[np.bool_], original: Array
) -> Array:
    """Per frame, the rotation turning ``offsets`` ``(k, 3)`` toward ``targets`` ``(n, k, 3)``.

    Only children ``present`` ``(n, k)`` count; a frame with none keeps ``original``.
    """
    out = original.copy()
    dirs, lengths = _unit(offsets)
    spread = np.linalg.matrix_rank(dirs) if len(dirs) > 1 else 1
    n_present = present.sum(axis=1)
    if spread >= 2:
        # Kabsch on unit directions, every frame at once; frames with one present child (or all
        # present children in one line) get the smallest rotation below instead.
        t_dirs, t_len = _unit(targets)
        w = (present & (t_len > 0)).astype(float)
        m = np.einsum("nk,nki,kj->nij", w, t_dirs, dirs)
        u, s, vt = np.linalg.svd(m)
        d = np.sign(np.linalg.det(u @ vt))
        u[:, :, 2] *= d[:, None]
        kabsch = u @ vt
        full = (s[:, 1] > 1e-9 * np.maximum(s[:, 0], 1e-300)) & (n_present >= 2)
        out[full] = kabsch[full]
        single = (n_present >= 1) & ~full
    else:
        single = n_present >= 1
    if single.any():
        idx = np.flatnonzero(single)
        # The longest present child steers: its direction now against where it should point.
        order = np.where(present[idx], lengths[None, :], -1.0)
        child = np.argmax(order, axis=1)
        now = np.einsum("nij,nj->ni", original[idx], dirs[child])
        goal, glen = _unit(targets[idx, child])
        ok = glen > 0
        turn = _smallest_rotation(now[ok], goal[ok])
        out[idx[ok]] = turn @ original[idx[ok]]
    return out


def solve_channels(bvh: BvhFile, targets: Array, frames: NDArray[np.intp]) -> Array:
    """Channel values ``(n_frames, n_channels)``: the file's, with ``frames`` solved for
    ``targets`` ``(n_frames, n_joints, 3)`` (file units; NaN where a joint is missing)."""
    values = bvh.values.copy()
    if len(frames) == 0:
        return values
    joints = bvh.joints
    sub = values[frames]
    tgt = targets[frames]
    n = len(frames)
    realised = np.zeros((n, len(joints), 3))
    glob: list[Array | None] = [None] * len(joints)
    for idx, joint in enumerate(joints):
        parent_rot = glob[joint.parent] if joint.parent >= 0 else None
        here = tgt[:, idx]
        seen = np.isfinite(here).all(axis=1)
        trans = np.broadcast_to(joint.offset, (n, 3)).copy()
        pos_channels = [
            (k, "xyz".index(ch[0].lower()))
            for k, ch in enumerate(joint.channels)
            if ch.lower().endswith("position")
        ]
        if pos_channels:
            if joint.parent < 0:
                want = here - joint.offset
            else:
                trans[:] = 0.0
                rel = here - realised[:, joint.parent]
                want = rel if parent_rot is None else np.einsum("nji,nj->ni", parent_rot, rel)
            for k, axis in pos_channels:
                col = joint.channel_start + k
                sub[seen, col] = want[seen, axis]
                trans[:, axis] += sub[:, col]
        if joint.parent < 0:
            realised[:, idx] = trans
        elif parent_rot is None:
            realised[:, idx] = realised[:, joint.parent] + trans
        else:
            realised[:, idx] = realised[:, joint.parent] + np.einsum(
                "nij,nj->ni", parent_rot, trans
            )
        rot_channels = _rotation_channels(joint)
        original = local_rotation(joint, sub)
        if original is None:
            glob[idx] = parent_rot
            continue
        steering = [
            c
            for c in joint.children
            if not any(ch.lower().endswith("position") for ch in joints[c].channels)
        ]
        offsets = np.array([joints[c].offset for c in steering]).reshape(-1, 3)
        longest = float(np.linalg.norm(offsets, axis=1).max()) if len(offsets) else 0.0
        keep = [
            i for i, o in enumerate(offsets) if np.linalg.norm(o) > _SHORT_OFFSET * max(longest, 1)
        ]
        rot = original
        if len(rot_channels) == 3 and keep:
            kids = [steering[i] for i in keep]
            rel = tgt[:, kids] - realised[:, idx, None, :]
            if parent_rot is not None:
                rel = np.einsum("nji,nkj->nki", parent_rot, rel)
            present: NDArray[np.bool_] = np.asarray(np.isfinite(rel).all(axis=2))
            rel = np.where(present[:, :, None], rel, 0.0)
            fitted = _fit_rotation(offsets[keep], rel, present, original)
            cols = [joint.channel_start + k for k, _ in rot_channels]
            axes = (rot_channels[0][1], rot_channels[1][1], rot_channels[2][1])
            sub[:, cols] = euler_degrees(fitted, axes, sub[:, cols])
            # From the written angles, so that the joints below follow what the file will say.
            solved = local_rotation(joint, sub)
            assert solved is not None
            rot = solved
        glob[idx] = rot if parent_rot is None else parent_rot @ rot
    values[frames] = sub
    return values


__all__ = ["euler_degrees", "local_rotation", "solve_channels"]
