"""Rotations shared by the skeleton formats: axis rotations (ASF/AMC and BVH forward kinematics),
Euler angles and the rotations that turn vectors onto targets (their writers' inverse)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


#: The largest rotation a BVH channel or AMC DOF may hold: a thousand turns (unwrapped angles
#: of a spinning figure pass 360; 1e300 is a stray value that turns a joint anywhere).
MAX_ANGLE_DEGREES = 360_000.0


def axis_rotation(axis: int, angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """Right-handed rotations about coordinate axis ``axis`` (0 = x) by ``angles`` radians.

    Returns an array of shape ``angles.shape + (3, 3)``.
    """
    c = np.cos(angles)
    s = np.sin(angles)
    out = np.zeros((*angles.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def order_rotation(angles: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    """Rotation applying ``angles`` (radians, indexed by X, Y, Z) about the axes of ``order``
    (e.g. ``"XYZ"``), first letter first: ``R = R_z @ R_y @ R_x`` (an ASF ``axis`` line)."""
    rot = np.eye(3)
    for letter in order:
        k = "xyz".index(letter.lower())
        rot = axis_rotation(k, np.asarray(angles[k], dtype=np.float64)) @ rot
    return rot


def euler_degrees(rotation: Array, axes: tuple[int, int, int], reference: Array) -> Array:
    """Angles (degrees) ``(a, b, c)`` with ``R_axes[0](a) @ R_axes[1](b) @ R_axes[2](c) = R``
    (intrinsic, as BVH composes channels; an ASF dof list is the same read backwards).

    ``axes`` are three distinct axes (0 = x); of the two triples that give each rotation, the one
    nearest ``reference`` (``(frames, 3)`` degrees) after moving each angle by whole turns.
    """
    from scipy.spatial.transform import Rotation

    seq = "".join("XYZ"[a] for a in axes)  # upper case: intrinsic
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


def fit_rotation(
    offsets: Array,
    targets: Array,
    present: NDArray[np.bool_],
    original: Array,
    weights: Array | None = None,
) -> Array:
    """Per frame, the rotation turning ``offsets`` ``(k, 3)`` toward ``targets`` ``(n, k, 3)``.

    With vectors in more than one direction, the best rotation of their directions in the
    least-squares sense (Kabsch); with one (or all in one line), the smallest rotation that
    turns the longest onto its target, applied to ``original`` ``(n, 3, 3)``, so that the twist
    about it, which the vectors do not fix, stays the original's. Only vectors ``present``
    ``(n, k)`` count; a frame with none keeps ``original``. ``weights`` ``(n, k)`` (default 1)
    weigh the vectors in the least squares, and the heaviest (times its length) steers alone.
    """
    weight = np.ones(present.shape) if weights is None else np.asarray(weights, dtype=float)
    out = original.copy()
    dirs, lengths = _unit(offsets)
    spread = np.linalg.matrix_rank(dirs) if len(dirs) > 1 else 1
    n_present = present.sum(axis=1)
    if spread >= 2:
        # Kabsch on unit directions, every frame at once; frames with one present child (or all
        # present children in one line) get the smallest rotation below instead.
        t_dirs, t_len = _unit(targets)
        w = (present & (t_len > 0)) * weight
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
        # The longest (heaviest) present vector steers: its direction now against its target's.
        order = np.where(present[idx], lengths[None, :] * weight[idx], -1.0)
        child = np.argmax(order, axis=1)
        now = np.einsum("nij,nj->ni", original[idx], dirs[child])
        goal, glen = _unit(targets[idx, child])
        ok = glen > 0
        turn = _smallest_rotation(now[ok], goal[ok])
        out[idx[ok]] = turn @ original[idx[ok]]
    return out


#: Written positions farther than this from the motion's (mm) are reported.
WRITE_TOLERANCE_MM = 0.01


def report_departures(
    path: object,
    fmt: str,
    names: list[str],
    missing: NDArray[np.bool_],
    first_frame: int,
    frames: NDArray[np.intp],
    got: Array,
    target: Array,
    mm: float,
    holds: str,
) -> None:
    """Warn (for the writer of ``path``, format ``fmt``) about missing samples, which the format
    cannot mark, and about written positions ``got`` (the changed ``frames``' forward
    kinematics) more than :data:`WRITE_TOLERANCE_MM` from ``target``; ``mm`` converts the
    file's units, ``holds`` says what the format's bones keep."""
    import warnings

    if missing.any():
        warnings.warn(
            f"{path}: {fmt} cannot mark a sample missing; {int(missing.sum())} missing samples "
            f"of {int(missing.any(axis=0).sum())} points are written where the file's own values"
            " put them",
            stacklevel=4,
        )
    if len(frames) == 0:
        return
    off = np.linalg.norm(got - target[frames], axis=2) * mm
    off = np.where(np.isfinite(off), off, 0.0)
    far = off > WRITE_TOLERANCE_MM
    if far.any():
        f, j = np.unravel_index(int(np.argmax(off)), off.shape)
        warnings.warn(
            f"{path}: {fmt} bones have {holds}; {int(far.sum())} samples are written up to "
            f"{off[f, j]:.3g} mm from the motion's positions (most: {names[j]} at frame "
            f"{first_frame + int(frames[f])})",
            stacklevel=4,
        )
