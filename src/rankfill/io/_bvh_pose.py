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

from ._kinematics import axis_rotation, euler_degrees, fit_rotation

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


def solve_channels(
    bvh: BvhFile,
    targets: Array,
    frames: NDArray[np.intp],
    measured: NDArray[np.bool_] | None = None,
) -> Array:
    """Channel values ``(n_frames, n_channels)``: the file's, with ``frames`` solved for
    ``targets`` ``(n_frames, n_joints, 3)`` (file units; NaN where a joint is missing). Where
    the hierarchy cannot place every joint, the ``measured`` ones ``(n_frames, n_joints)`` (not
    filled) weigh :data:`MEASURED_WEIGHT` times more."""
    values = bvh.values.copy()
    # Frames are solved independently: in blocks, so that the per-frame arrays stay small on a
    # long take.
    weight = np.ones(targets.shape[:2])
    if measured is not None:
        weight[measured] = MEASURED_WEIGHT
    for part in np.array_split(frames, -(-len(frames) // FRAME_BLOCK)) if len(frames) else []:
        values[part] = _solve_frames(bvh, values[part], targets[part], weight[part])
    return values


#: Changed frames solved at once.
FRAME_BLOCK = 4096
#: Weight of a measured joint against a filled one where the hierarchy cannot place both.
MEASURED_WEIGHT = 1e4


def _solve_frames(bvh: BvhFile, sub: Array, tgt: Array, weight: Array) -> Array:
    """:func:`solve_channels` for one block: the block's channel values ``sub`` solved for
    its targets ``tgt``."""
    joints = bvh.joints
    sub = sub.copy()
    n = len(sub)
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
            fitted = fit_rotation(offsets[keep], rel, present, original, weight[:, kids])
            cols = [joint.channel_start + k for k, _ in rot_channels]
            axes = (rot_channels[0][1], rot_channels[1][1], rot_channels[2][1])
            sub[:, cols] = euler_degrees(fitted, axes, sub[:, cols])
            # From the written angles, so that the joints below follow what the file will say.
            solved = local_rotation(joint, sub)
            assert solved is not None
            rot = solved
        glob[idx] = rot if parent_rot is None else parent_rot @ rot
    return sub


__all__ = ["local_rotation", "solve_channels"]
