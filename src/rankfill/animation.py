"""Animator applications of the paper (section 3): a body from a few sketched joints, an edit
repaired back into a valid motion.

* :func:`complete_from` - "the animator sketches the positions of some joints, the computer then
  automatically completes the rest": the kept joints condition a regression learned by a
  :class:`~rankfill.prior.Prior` from a motion library (retargeted onto the take's own
  proportions, with its mirror image); the produced joints are smoothed in time and placed on
  the skeleton's exact bone lengths (:func:`rankfill.ik.solve_skeleton`), the kept joints
  never move.
* :func:`repair_edit` - "a novice animator modifies (nearly randomly) an originally smooth
  motion ... the computer discovers that the low-rank structure is destroyed": the paper's
  formulation (2)-(3) with zero-width boxes at the pins. Entries the animator pinned are
  equalities; the others may move, and those that broke the motion's rigidity (stretched
  segments, or pairs of near-constant distance) are released (an infinite box) and filled
  from the rest of the take by :func:`rankfill.fill`, then segment lengths are restored.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .constraints import (
    ITERATIONS,
    MAX_SPREAD_MM,
    Distance,
    learn_distances,
    project_bone_lengths,
    project_distances,
    rest_lengths,
)
from .errors import InputError
from .ik import solve_skeleton, weighted_lengths
from .motion import Motion, Skeleton, find_gaps, point_indices
from .prior import (
    SKETCH_ADAPT,
    SKETCH_HEADING_SMOOTH,
    SKETCH_MIRROR,
    SKETCH_RETARGET,
    SKETCH_TILT,
    SKETCH_WINDOW,
    Prior,
    from_z_up,
    prior_skeleton,
    single_blas_thread,
    skeleton_lengths,
    to_z_up,
    up_axis,
)
from .smoothing import gaussian_smooth
from .solvers.linalg import truncate
from .units import conversion_factor

Array = NDArray[np.float64]

#: Ratios of the skeleton's bone lengths to an edited motion's within which :func:`repair_edit`
#: and :func:`validity` hold the motion to the skeleton's: an edit breaks its bones (22 of 31
#: CMU joints each moved 80 mm for a whole take measured 0.80 x the skeleton's, and the
#: default band of 10 % had dropped them for the edit's own), a skeleton in other units is
#: 10 x or more off.
EDIT_LENGTHS = (0.5, 2.0)
#: A frame whose segments end further than this (fraction of the median segment) off their
#: lengths after the exact solve gets SETTLE_ROUNDS more rounds (see :func:`_settle`).
SETTLE_TOL = 2e-3
#: Gauss-Seidel rounds of rankfill.ik.weighted_lengths for those frames (wave 6; they replaced
#: 8 * ITERATIONS Jacobi rounds of the bone projection). Leave-one-subject-out bench, 57 CMU
#: takes, mean error / mean of each take's largest segment error / largest: the Jacobi rounds
#: 28.97 / 0.29 / 1.57 mm; 40 rounds 28.98 / 0.42 / 3.06; 100 rounds 28.96 / 0.25 / 1.42.
SETTLE_ROUNDS = 100
#: complete_from places the produced joints by the exact solve (rankfill.ik.solve_skeleton),
#: then settles the frames still off (a hand out of the arm's reach from the produced
#: thorax). Measured in wave 4 on 4 held-out CMU subjects (07, 16, 64, 02), mean error /
#: largest segment error / CPU seconds of their 26 takes: the Jacobi projection of every frame
#: (160 rounds, then the settling rounds) 29.38 mm / 1.03 mm / 8.1 s; the exact solve alone
#: 29.29 / 12 / 0.5; the exact solve then 320 Jacobi settling rounds 29.28 / 0.70 / 1.0; 160
#: Jacobi rounds before both 29.38 / 4.8 / 4.5.
#: Temporal smoothing of produced joints (Gaussian sigma, seconds): removes the frame-to-frame
#: jitter of a per-frame regression without lagging the motion. Wave 5 (smoothed heading, tilt
#: 0.7; held-out 07, 16, 64, 02 / the 9 other subjects): none 26.33 / 33.54 mm, 0.01 s
#: 26.34 / 33.53, 0.02 s 26.45 / 33.61, 0.03 s 26.76 / 33.89; mean second difference of the
#: produced joints on the 4 subjects 2.10 / 1.15 / 1.06 mm per frame^2 at none / 0.01 / 0.02 s
#: against 1.75 for the captured joints: 0.01 s is no more jittery than the real motion.
SMOOTH_SECONDS = 0.01
#: A segment counts as stretched by an edit beyond this fraction of the median segment length.
#: Leave-subject-out edit bench (57 CMU takes, seed 0), median RMSE cut: 0.02 -> 6.9x,
#: 0.01 -> 9.4x, 0.005 -> 12.2x (50 takes at 3x or more), 0.0025 -> 13.5x (49), 0.001 -> 13.1x
#: (48): below 0.005 the gain is within noise and real skeletons' rounding would count.
BONE_TOL = 0.005
#: A sample the repair moved by more than this (mm) is flagged as re-made.
MOVED_MM = 0.01
#: Pins holding a segment's two ends this far (mm) off its length are warned about.
PINNED_OFF_MM = 1.0
#: A pair learned from the take (not a bone) left this far (mm) beyond its band after the
#: repair, with no pin at its ends, is warned about as a pin out of reach (a learned pair's
#: band is an estimate: a clean CMU edit left rhumerus-rthumb 1.6 mm beyond it).
LEARNED_OFF_MM = 10.0
#: A learned pair (no skeleton) counts as stretched beyond this many robust spreads of its
#: length (plus BONE_TOL): its own 2-spread band is crossed by real motion in a few % of frames.
RELEASE_SPREADS = 6.0
#: After the re-made samples took the segment corrections, frames with a segment still off by
#: more than this fraction of the median segment are projected again moving any unpinned end.
SETTLE_EDIT = 1e-4
#: Jacobi rounds of the bone stage of :func:`validity`'s projection: 20 give the score of 160
#: to 0.5 % (CMU 01_01, 1000 frames) in an eighth of the time.
VALIDITY_BONE_ITERATIONS = 20
#: Rank of the valid structure in repair_edit: the whole-take energy rule picks 3 or so on CMU
#: takes (translation dominates), which cannot re-make a limb; 12 holds a walk's coordination.
REPAIR_RANK = 12
#: Frames released on each side of a sample found off the valid structure.
DILATE_FRAMES = 3
#: A learned pair whose length varies by more than this (robust spread, mm) is of skin markers.
SOFT_SPREAD_MM = 0.05
#: Options of the ``auto`` fill that re-makes released samples: one validation split instead of
#: two. Edit bench (57 CMU takes, seed 0): median cut 13.2x -> 13.0x, takes at 3x or more
#: 50 -> 49; CPU time for a 1000-frame take (CMU 01_01) 0.84 s -> 0.60 s (best of 3).
REPAIR_FILL_OPTIONS: dict[str, Any] = {"n_folds": 1}
#: A released run takes the segment model's fill where ``auto``'s is this many times farther
#: from the edited samples (:func:`_keep_nearer_hinges`). 42 edits of 7 CMU takes (3 joints
#: each, 2 seeds): 3 changed, all better (135_06 11.63 -> 2.33 and 6.01 -> 1.98 mm, 05_02
#: 0.83 -> 0.50); cut by 3x or more on 40 instead of 38.
HINGE_NEARER = 2.0


def _point_index(motion: Motion, names: Sequence[str]) -> list[int]:
    return point_indices(motion.point_names, names, "motion")


@single_blas_thread
def complete_from(
    motion: Motion,
    keep: Sequence[str],
    prior: Prior,
    *,
    smooth_seconds: float = SMOOTH_SECONDS,
    bones: bool = True,
    window: Sequence[float] = SKETCH_WINDOW,
    local: bool = True,
    tilt: float = SKETCH_TILT,
    mirror: bool = SKETCH_MIRROR,
    retarget: bool = SKETCH_RETARGET,
    heading_smooth: float = SKETCH_HEADING_SMOOTH,
    weighted: bool = True,
    adapt: float = SKETCH_ADAPT,
) -> Motion:
    """Produce every point of ``prior`` from the trajectories of the ``keep`` points.

    Parameters
    ----------
    motion
        A take that has at least the ``keep`` points, observed in every frame (other points
        are ignored: they are what the prior produces).
    keep
        Names of the given joints, e.g. ``["root", "head", "lhand", "rhand", "lfoot", "rfoot"]``.
    prior
        A :class:`~rankfill.prior.Prior` of the same skeleton or marker set.
    smooth_seconds
        Gaussian smoothing (sigma, seconds) of the produced joints; 0 turns it off.
    bones
        Place the produced joints on bone lengths (exactly where the kept joints allow it:
        :func:`rankfill.ik.solve_skeleton`): the motion's skeleton lengths when it has the
        prior's points and a skeleton, else the prior's segments scaled to this body.
    window
        Seconds before and after each frame at which the kept joints are regression inputs
        too (their motion tells what their pose alone does not); ``()`` for per-frame inputs.
    local
        Add to the regression its mean error on the library frames nearest to each frame
        (see :data:`rankfill.prior.LOCAL_K`): on the leave-subject-out bench 33.3 -> 30.9 mm
        for about 0.05 s of CPU on a 1000-frame take (see ``docs/animation.md``).
    tilt
        How far the regression's canonical up axis leans toward the kept body's own axis
        (root to head): see :data:`rankfill.prior.SKETCH_TILT`; 0 for the vertical.
    mirror
        Train the regression on the library's mirror image too (left and right swapped by
        name): see :data:`rankfill.prior.SKETCH_MIRROR`.
    retarget
        When the motion has a skeleton with the lengths of the prior's segments: fit the
        regression on the library rebuilt with this body's proportions
        (:func:`rankfill.prior.retarget`; a fit per body, cached on the prior). See
        :data:`rankfill.prior.SKETCH_RETARGET`.
    heading_smooth
        Gaussian low-pass (sigma, seconds) of the regression frame's heading over time, in the
        library and the take alike: see :data:`rankfill.prior.SKETCH_HEADING_SMOOTH`; 0 for
        the per-frame heading.
    weighted
        Before the exact solve, pull the segments toward their lengths moving each produced
        joint by its share, the variance of the regression's error on it in the library
        (:func:`rankfill.ik.weighted_lengths`, inverse masses ``Conditional.spread ** 2``): the
        hips, which the regression places within a few cm of the kept root, are then not
        dragged toward the knees. Leave-one-subject-out bench: 30.25 -> 28.97 mm.
    adapt
        With ``local``: refit the ridge on the library weighted toward this take's frames
        (bandwidth, relative to the median distance of a library frame to the nearest frame
        of the take; see :data:`rankfill.prior.SKETCH_ADAPT`), each library take weighted as a
        whole, and take the local correction on that fit; 0 for the one fit over the whole
        library. Leave-one-subject-out bench (57 CMU takes): 28.96 -> 28.15 mm.

    When the motion has a skeleton with the lengths of the prior's segments, the body is
    normalised by the sum of its bone lengths (:func:`rankfill.prior.skeleton_size`), which
    does not depend on the pose, instead of by the spread of the kept joints.

    Returns
    -------
    Motion
        The prior's points in the prior's order, the kept ones bit-for-bit as given, the others
        produced (flagged in ``filled``).
    """
    _check_arguments("complete_from", motion, prior, required=True)
    if isinstance(keep, str):
        raise InputError(f"keep must be a list of joint names, got the string {keep!r}")
    keep = list(dict.fromkeys(keep))
    src = _point_index(motion, keep)  # an unknown name is named first
    # The same set in any order is the same sketch (the skeleton solve visits kept joints in
    # this order: reversed, the produced joints differed by up to 2.4 mm).
    src = sorted(src)
    keep = [motion.point_names[i] for i in src]
    if len(keep) < 2:
        raise InputError("keep at least 2 joints (e.g. root,head,lhand,rhand,lfoot,rfoot)")
    if smooth_seconds < 0:
        raise InputError(f"smooth_seconds must be >= 0, got {smooth_seconds}")
    pk = prior.indices(keep)
    unknown = [n for n in motion.point_names if n not in set(prior.point_names)]
    if unknown:
        warnings.warn(
            f"{len(unknown)} point(s) of the take are not in the prior and are left out of the "
            f"result ({', '.join(unknown[:5])}{', ...' if len(unknown) > 5 else ''}); the "
            "result has the prior's points",
            stacklevel=2,
        )
    given = motion.positions[:, src]
    if not np.isfinite(given).all():
        bad = [keep[j] for j in range(len(keep)) if not np.isfinite(given[:, j]).all()]
        raise InputError(f"kept joints must be present in every frame; missing in: {bad}")
    lengths = skeleton_lengths(motion, prior)
    size = None if lengths is None else float(lengths.sum())
    model = prior.conditional(
        pk,
        window=window,
        local=local,
        tilt=tilt,
        mirror=mirror,
        skeleton_size=size is not None,
        lengths=lengths if retarget else None,
        heading_smooth=heading_smooth,
    )
    order = np.argsort(pk)
    up = up_axis(motion)
    z = to_z_up(given, up)[:, order]  # sorted prior order, as the model expects
    produced, frame = model.predict(z, motion.frame_rate, size, adapt=adapt)
    if smooth_seconds > 0 and motion.n_frames > 3:
        produced = gaussian_smooth(produced, smooth_seconds * motion.frame_rate, axis=0)
    out_z = np.empty((motion.n_frames, prior.n_points, 3))
    out_z[:, model.observed] = z
    out_z[:, model.predicted] = produced
    positions = from_z_up(out_z, up)
    positions[:, pk] = given  # bit-exact: the permutations above are not arithmetic, but be sure
    filled = np.ones((motion.n_frames, prior.n_points), dtype=bool)
    filled[:, pk] = False
    skeleton = _skeleton_for(motion, prior, frame.size / model.scale)
    if bones and skeleton is not None:
        if skeleton.lengths is None:
            project_bone_lengths(positions, filled, skeleton)
        else:
            # The distances the skeleton fixes without a bone (CMU's hip joints: the pelvis
            # is rigid) join the pulls; the exact solve takes the tree of bones only.
            pairs, pair_lengths = _fixed_pairs(motion, prior)
            if weighted and model.spread is not None:
                inverse_mass = np.zeros(prior.n_points)
                inverse_mass[model.predicted] = model.spread**2
                positions = weighted_lengths(
                    positions,
                    inverse_mass,
                    [*skeleton.edges, *pairs],
                    [*skeleton.lengths, *pair_lengths],
                )
            exact = solve_skeleton(positions, pk, skeleton.edges, skeleton.lengths)
            if exact is not None:
                positions = exact
            else:  # not a tree through a kept joint: the Jacobi projection alone
                project_bone_lengths(positions, filled, skeleton)
            _settle(positions, filled, skeleton, pairs, pair_lengths)
        positions[:, pk] = given
    same_points = list(prior.point_names) == list(motion.point_names)
    return Motion(
        positions,
        prior.point_names,
        motion.frame_rate,
        motion.units,
        skeleton,
        filled=filled,
        # The take's own points: its file's writer can give the rest back (a BVH's hierarchy
        # and rotations, a C3D's analog channels and parameters).
        source=motion.source if same_points else None,
        source_path=motion.source_path,
        first_frame=motion.first_frame,
    )


def _settle(
    positions: Array,
    filled: NDArray[np.bool_],
    skeleton: Skeleton,
    pairs: Sequence[tuple[int, int]] = (),
    pair_lengths: Sequence[float] = (),
) -> None:
    """Frames whose segments the exact solve left off get SETTLE_ROUNDS more rounds (in place).

    Where a kept hand is out of the arm's reach no placement makes every segment exact; the
    frames off by more than SETTLE_TOL get Gauss-Seidel rounds of
    :func:`rankfill.ik.weighted_lengths` moving the produced points alike (the kept ones
    never). Against the former SETTLE_ITERATIONS Jacobi rounds of the bone projection
    (leave-one-subject-out bench, 57 CMU takes): mean error 28.97 -> 28.96 mm, largest segment
    error per take mean 0.29 -> 0.25 mm, at most 1.57 -> 1.42 mm, and about 0.1 s less CPU on
    a 1000-frame take. ``pairs`` (with ``pair_lengths``) are held too:
    :func:`_fixed_pairs`.
    """
    assert skeleton.lengths is not None
    rest = np.asarray(skeleton.lengths)
    off = np.abs(skeleton.edge_lengths(positions) - rest[None]).max(axis=1)
    bad = np.flatnonzero(off > SETTLE_TOL * float(np.median(rest)))
    if bad.size == 0:
        return
    movable = np.asarray(filled[bad].any(axis=0), dtype=np.float64)
    positions[bad] = weighted_lengths(
        positions[bad],
        movable,
        [*skeleton.edges, *pairs],
        [*skeleton.lengths, *pair_lengths],
        SETTLE_ROUNDS,
    )


def _fixed_pairs(motion: Motion, prior: Prior) -> tuple[list[tuple[int, int]], list[float]]:
    """Pairs of the prior's points (with their lengths in the motion's units) that the
    motion's ASF holds at a fixed distance without a bone between them
    (:meth:`rankfill.io.asf_amc.AsfSkeleton.rigid_pairs`); none for other takes.

    Left to the bones alone, the sketch of CMU 01_01's first 1000 frames put the hip joints
    173.6 mm apart on average where the skeleton has them at 150.6 mm. Held to it,
    leave-one-subject-out over the 57 CMU takes: mean error 28.15 -> 27.99 mm, the hip joints'
    20.1 -> 18.5 mm.
    """
    from .io.asf_amc import AmcSource

    src = motion.source
    if not isinstance(src, AmcSource) or motion.skeleton is None:
        return [], []
    if motion.skeleton.lengths is None:  # translation or length DOFs: nothing is rigid
        return [], []
    names = src.asf.point_names
    to_motion = src.scale * conversion_factor(src.units, motion.units)
    where = {n: i for i, n in enumerate(prior.point_names)}
    pairs: list[tuple[int, int]] = []
    lengths: list[float] = []
    for i, j, d in src.asf.rigid_pairs():
        if names[i] in where and names[j] in where:
            pairs.append((where[names[i]], where[names[j]]))
            lengths.append(d * to_motion)
    return pairs, lengths


def _skeleton_for(motion: Motion, prior: Prior, size: float) -> Skeleton | None:
    """The motion's own skeleton (re-indexed to the prior) when it has one, else the prior's."""
    if motion.skeleton is not None and all(n in motion.point_names for n in prior.point_names):
        names = motion.point_names
        lengths = motion.skeleton.lengths
        edges: list[tuple[int, int]] = []
        kept_lengths: list[float] = []
        for k, (a, b) in enumerate(motion.skeleton.edges):
            na, nb = names[a], names[b]
            if na in prior.point_names and nb in prior.point_names:
                edges.append((prior.point_names.index(na), prior.point_names.index(nb)))
                if lengths is not None:
                    kept_lengths.append(lengths[k])
        if edges:
            if lengths is None:
                meas = rest_lengths(
                    motion.positions, ~motion.missing, Skeleton(list(motion.skeleton.edges))
                )
                kept_lengths = [
                    float(meas[k])
                    for k, (a, b) in enumerate(motion.skeleton.edges)
                    if names[a] in prior.point_names and names[b] in prior.point_names
                ]
            return Skeleton(edges, kept_lengths, name=motion.skeleton.name)
    return prior_skeleton(prior, size)


# ---------------------------------------------------------------------------- edit repair
@dataclass
class Validity:
    """How far a motion is from a valid one (its low-rank, smooth, bone-consistent projection)."""

    score: float  # RMS distance of all samples to the projection, in the motion's units
    lowrank: float  # RMS of the residual off the rank-r subspace
    roughness: float  # RMS of the residual off a temporal low-pass
    bone_error: float  # RMS deviation of segment lengths from rest lengths
    rank: int

    def as_dict(self) -> dict[str, float | int]:
        """JSON-friendly form."""
        return {
            "score": self.score,
            "lowrank": self.lowrank,
            "roughness": self.roughness,
            "bone_error": self.bone_error,
            "rank": self.rank,
        }


@dataclass
class RepairReport:
    """What :func:`repair_edit` did."""

    before: Validity
    after: Validity
    n_pinned: int
    n_released: int  # samples found off the valid structure and re-made from it
    method: str  # the fill method that re-made the released samples
    #: Other unpinned samples moved (by more than :data:`MOVED_MM`) to restore the lengths: an
    #: arm follows the hand an animator pinned away from it.
    n_adjusted: int = 0
    #: The validity scores' units (the motion's); ``as_dict`` gives them in mm as well.
    units: str = "mm"

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form (``before_mm``/``after_mm``: the scores in millimetres)."""
        to_mm = conversion_factor(self.units, "mm")

        def in_mm(v: Validity) -> dict[str, float | int]:
            return {k: (x if k == "rank" else x * to_mm) for k, x in v.as_dict().items()}

        return {
            "units": self.units,
            "before": self.before.as_dict(),
            "after": self.after.as_dict(),
            "before_mm": in_mm(self.before),
            "after_mm": in_mm(self.after),
            "n_pinned": self.n_pinned,
            "n_released": self.n_released,
            "n_adjusted": self.n_adjusted,
            "method": self.method,
        }


def _smooth(x: Array, sigma_frames: float) -> Array:
    if sigma_frames <= 0 or x.shape[0] < 4:
        return x
    return gaussian_smooth(x, sigma_frames, axis=0, mode="nearest")


def _lowrank(x: Array, rank: int) -> Array:
    """Rank-``rank`` approximation of the centred ``(F, P, 3)`` motion (the paper's P2)."""
    f, p, _ = x.shape
    mat = x.reshape(f, 3 * p)
    mean = mat.mean(axis=0)
    # (3P, F) is wide: truncate() goes through the small Gram matrix, far cheaper than an SVD.
    low = truncate(np.ascontiguousarray((mat - mean).T), min(rank, 3 * p, f)).T
    return np.asarray((low + mean).reshape(f, p, 3))


@single_blas_thread
def validity(motion: Motion, *, rank: int | None = None, smooth_seconds: float = 0.02) -> Validity:
    """Distance of ``motion`` from its low-rank, smooth, bone-consistent projection.

    The projection: rank-``rank`` SVD (default :data:`REPAIR_RANK`), then a
    Gaussian low-pass in time (``smooth_seconds``), then the skeleton's bone lengths. A captured
    motion scores a few millimetres; an edit that breaks coordination scores more.
    """
    x = motion.positions
    if not np.isfinite(x).all():
        raise InputError("validity needs a motion without missing samples")
    r = REPAIR_RANK if rank is None else int(rank)
    low = _lowrank(x, r)
    smooth = _smooth(low, smooth_seconds * motion.frame_rate)
    proj = smooth.copy()
    bone_err = 0.0
    if motion.skeleton is not None and motion.skeleton.edges:
        rest = rest_lengths(x, np.ones(x.shape[:2], dtype=bool), motion.skeleton, EDIT_LENGTHS)
        ell = motion.skeleton.edge_lengths(x)
        bone_err = float(np.sqrt(np.nanmean((ell - rest[None]) ** 2)))
        project_bone_lengths(
            proj,
            np.ones(x.shape[:2], dtype=bool),
            Skeleton(motion.skeleton.edges, list(rest)),
            iterations=VALIDITY_BONE_ITERATIONS,
        )

    def rms(d: NDArray[np.float64]) -> float:
        return float(np.sqrt(np.mean(np.sum(d**2, axis=-1))))

    return Validity(rms(x - proj), rms(x - low), rms(low - smooth), bone_err, r)


def parse_pins(spec: str, motion: Motion) -> NDArray[np.bool_]:
    """Pins from a text spec: ``NAME:RANGES`` items joined by commas.

    ``RANGES`` is ``*`` (every frame) or ``A-B`` / ``A`` frame numbers (the file's own
    numbering, ``motion.first_frame`` for its first frame, as ``rankfill fill --frames``;
    inclusive ranges) joined by ``+``; e.g. ``lhand:100-200,head:*,rfoot:1-10+50``. A bare
    ``NAME`` pins every frame. A name holding ``:`` (Vicon's ``Subject:Marker``) is split at its
    last ``:``, e.g. ``Male:LFWT:300-360``.
    """
    pins = np.zeros((motion.n_frames, motion.n_points), dtype=bool)
    first, last = motion.first_frame, motion.first_frame + motion.n_frames - 1
    names = set(motion.point_names)
    items = [s.strip() for s in spec.split(",") if s.strip()]
    if not items:
        raise InputError(f"pin spec {spec!r} names no point (e.g. lhand:100-200,head:*)")
    for item in items:
        name, colon, ranges = (item, "", "") if item in names else item.rpartition(":")
        if not name:
            name, ranges = ranges, ""
        elif colon and not ranges.strip():
            raise InputError(
                f"pin {item!r} has no frames after ':' (say {name}:A-B, or {name}:* for every "
                "frame)"
            )
        (idx,) = _point_index(motion, [name.strip()])
        ranges = ranges.strip() or "*"
        for part in ranges.split("+"):
            part = part.strip()
            if part == "*":
                pins[:, idx] = True
                continue
            a, dash, b = part.partition("-")
            try:
                if dash and not b.strip():
                    raise ValueError  # "5-" was frame 5 alone: say A-B
                lo = int(a)
                hi = int(b) if b else lo
            except ValueError:
                raise InputError(f"pin range {part!r} in {item!r} is not A-B, A or *") from None
            if hi < lo:
                raise InputError(f"pin range {part!r} for {name!r} is reversed ({lo} > {hi})")
            if lo < first or hi > last:
                raise InputError(
                    f"pin range {part!r} for {name!r} is outside the take's frames {first}-{last}"
                )
            pins[lo - first : hi - first + 1, idx] = True
    return pins


@single_blas_thread
def _check_arguments(what: str, motion: Any, prior: Any, *, required: bool) -> None:
    """Refuse, by name, a motion that is not a :class:`Motion` and a prior that is not a
    :class:`~rankfill.prior.Prior` (a path is loaded with ``Prior.load``), at the boundary."""
    from .prior import check_prior

    if not isinstance(motion, Motion):
        raise InputError(
            f"{what} takes a rankfill.Motion (rankfill.read(path)), got {type(motion).__name__}"
        )
    check_prior(what, prior, required=required)


def repair_edit(
    edited: Motion,
    pins: ArrayLike,
    prior: Prior | None = None,
    *,
    rank: int | None = None,
    bone_tolerance: float = BONE_TOL,
    method: str = "auto",
) -> Motion:
    """Move an edited motion as little as needed to make it valid again, keeping the pins.

    The paper's (2)-(3) with zero-width boxes at the pins: pinned samples are equalities;
    every other sample keeps its edited value (a zero-width box too) unless it is found to break
    the motion's structure, which opens its box. What tells an edit is rigidity: the
    skeleton's segments, or without a skeleton the point pairs that keep a near-constant
    distance over the take (:func:`rankfill.constraints.learn_distances`). An edit moves a
    point and stretches all its pairs, its neighbours only the one they share with it, so in
    each frame the released points are a smallest set that explains every stretched pair (see
    :func:`_stretched`). Released samples (a few frames around each, as edits rise and fall
    smoothly) are gaps filled by :func:`rankfill.fill` from every other sample, pins included
    (they are measured samples there), then the pairs' lengths are restored with the pins held.

    Parameters
    ----------
    edited
        The edited motion, complete (no missing samples).
    pins
        Boolean ``(n_frames, n_points)``: True where the edited position is what the animator
        meant. Kept exactly.
    prior
        Optional library prior: a point released in every frame (nothing of it left to fill
        from) is placed from it (see :func:`rankfill.fill`).
    rank
        Rank of the valid structure of the validity score (default :data:`REPAIR_RANK`).
    bone_tolerance
        A pair counts as stretched when its length is outside its band (the rest length of a
        segment; median +- 2 robust spreads of a learned pair) by more than this fraction of
        the median pair length.
    method
        The :func:`rankfill.fill` method that fills the released samples.

    Returns
    -------
    Motion
        The repaired motion; ``filled`` flags the samples that were re-made, and
        ``fill_report`` holds a :class:`RepairReport` (validity before and after).

    Raises
    ------
    InputError
        Missing samples, pins of the wrong shape, or nothing rigid to tell an edit by (no
        skeleton and no point pair of near-constant distance).
    """
    _check_arguments("repair_edit", edited, prior, required=False)
    if prior is not None and not set(prior.point_names) & set(edited.point_names):
        # It would be used only where a point is released in every frame: say it now.
        raise InputError(
            f"the prior's points ({', '.join(prior.point_names[:4])}, ...) are not this "
            "motion's: a prior of another skeleton or marker set"
        )
    if rank is not None and not (
        isinstance(rank, numbers.Integral) and not isinstance(rank, bool) and rank >= 1
    ):
        raise InputError(f"rank must be a whole number >= 1 (or None), got {rank!r}")
    if not (isinstance(bone_tolerance, numbers.Real) and 0 < float(bone_tolerance) < 1):
        raise InputError(f"bone_tolerance must be a fraction in (0, 1), got {bone_tolerance!r}")
    x0 = edited.positions
    if not np.isfinite(x0).all():
        raise InputError("repair_edit needs an edited motion without missing samples")
    try:
        given = np.asarray(pins)
    except ValueError:
        raise InputError(
            f"pins must be a boolean array of shape (n_frames, n_points) = {x0.shape[:2]}; "
            "got rows of different lengths"
        ) from None
    if given.dtype != bool and not (
        np.issubdtype(given.dtype, np.number) and np.isin(given, (0, 1)).all()
    ):
        # 0.5 or NaN would be "pinned" to numpy: a pin is kept exactly or not at all.
        raise InputError("pins must be boolean (True where kept), or of 0s and 1s")
    pin = np.asarray(given, dtype=bool)
    if pin.shape != x0.shape[:2]:
        raise InputError(f"pins must be (n_frames, n_points) = {x0.shape[:2]}, got {pin.shape}")
    pairs = _rigid_pairs(edited)
    if not pairs:
        raise InputError(
            "nothing tells what the edit broke: the motion has no skeleton and no point pair "
            f"keeps its distance within {MAX_SPREAD_MM:g} mm over the take (skin markers "
            "slide; give a skeleton, e.g. --skeleton for AMC, or a take with rigid clusters)"
        )
    before = validity(edited, rank=rank)
    r = REPAIR_RANK if rank is None else int(rank)
    scale = float(np.median([c.length for c in pairs]))
    found = _stretched(x0, pairs, bone_tolerance * scale)
    # An edit rises and falls smoothly: release a few frames around what was caught.
    released = _dilate(found & ~pin, DILATE_FRAMES) & ~pin
    current = _rebuild(edited, released, prior, method, r)
    current[pin] = x0[pin]
    # Re-made samples take the length corrections first; what is left (a pair between two kept
    # samples an edit stretched below the tolerance) is shared by every unpinned end. Only the
    # frames that need it are projected: the others are valid already.
    _project_frames(current, released, pairs, np.flatnonzero(released.any(axis=1)), edited.units)
    # Kept samples move only for what the release test calls stretched: a learned pair's
    # length varies in real motion, and its own band is crossed in a few % of frames.
    loose = [_widened(c) for c in pairs]
    off = np.asarray(_pair_violation(current, loose) > SETTLE_EDIT * scale)
    # Pairs of skin markers leave even their widened bands in frames nobody edited: those are
    # settled only around what the edit changed, so that measured samples elsewhere stay as
    # they are (an unedited take came back moved by up to 1.3 mm). Bones and exact pairs
    # (joints) are settled wherever they are off.
    soft = np.array(
        [c.spread > SOFT_SPREAD_MM * conversion_factor("mm", edited.units) for c in pairs],
        dtype=bool,
    )
    if soft.any():
        near = np.asarray(_dilate(released, 2 * DILATE_FRAMES).any(axis=1))
        off[:, soft] &= near[:, None]
    _project_frames(current, ~pin, loose, np.flatnonzero(off.any(axis=1)), edited.units)
    current[pin] = x0[pin]
    # Every sample the repair moved is one it made: the released ones and those the lengths'
    # restoration carried along.
    moved = np.linalg.norm(current - x0, axis=2) > MOVED_MM * conversion_factor("mm", edited.units)
    adjusted = moved & ~released & ~pin
    # Lengths between two pinned samples are the animator's to keep: say when they are off.
    ends = np.array([[c.a, c.b] for c in pairs], dtype=np.intp)
    both = pin[:, ends[:, 0]] & pin[:, ends[:, 1]]
    held = np.where(both, _pair_violation(current, pairs), 0.0) * conversion_factor(
        edited.units, "mm"
    )
    if held.max(initial=0.0) > PINNED_OFF_MM:
        warnings.warn(
            f"{int((held > PINNED_OFF_MM).any(axis=1).sum())} frames pin both ends of a segment "
            f"or rigid pair whose length is off by up to {held.max():.3g} mm: the pins are "
            "kept, so those lengths stay as the edit made them",
            stacklevel=2,
        )
    # Pins the body cannot reach (a hand pinned beyond its arm) leave a segment off with no
    # pin at either end: the table's RMS over the take hides one frame 80 mm off.
    limit = np.array([PINNED_OFF_MM if c.spread <= 0 else LEARNED_OFF_MM for c in pairs])
    rest_off = np.where(both, 0.0, _pair_violation(current, pairs)) * conversion_factor(
        edited.units, "mm"
    )
    rest_off = np.where(rest_off > limit, rest_off, 0.0)
    if rest_off.any():
        frame, pair = (int(v) for v in np.unravel_index(np.argmax(rest_off), rest_off.shape))
        names = f"{edited.point_names[pairs[pair].a]}-{edited.point_names[pairs[pair].b]}"
        warnings.warn(
            f"{int(rest_off.any(axis=1).sum())} frame(s) keep a segment or rigid pair off "
            f"its length by more than {PINNED_OFF_MM:g} mm (a bone; {LEARNED_OFF_MM:g} mm a "
            "pair learned from the take; up to "
            f"{rest_off.max():.3g} mm, {names} at frame {edited.first_frame + frame}): the "
            "pins there ask for more than the body reaches",
            stacklevel=2,
        )
    if not found.any() and not adjusted.any():
        # Said, not left to a table whose two rows agree: an edit made through joint angles
        # (an AMC or BVH edit) keeps every bone's length, and nothing breaks rigidity.
        warnings.warn(
            f"no sample breaks the motion's {len(pairs)} segment(s) or rigid pair(s): nothing "
            "was repaired (an edit through joint angles keeps every length; repair_edit "
            "repairs what stretches them)",
            stacklevel=2,
        )
    out = edited.replace(positions=current, filled=released | adjusted)
    after = validity(out, rank=rank)
    out.fill_report = RepairReport(
        before,
        after,
        int(pin.sum()),
        int(released.sum()),
        method,
        n_adjusted=int(adjusted.sum()),
        units=edited.units,
    )
    return out


def _rigid_pairs(motion: Motion) -> list[Distance]:
    """The skeleton's segments at their rest lengths, else the take's near-rigid point pairs."""
    x = motion.positions
    everything = np.ones(x.shape[:2], dtype=bool)
    skel = motion.skeleton
    if skel is not None and skel.edges:
        rest = rest_lengths(x, everything, skel, EDIT_LENGTHS)
        return [
            Distance(int(a), int(b), float(length), 0.0, x.shape[0], "skeleton")
            for (a, b), length in zip(skel.edges, rest, strict=True)
            if np.isfinite(length) and length > 0
        ]
    # The edited frames are what breaks the pairs: robust to them, not to be tested on them.
    return learn_distances(x, everything, max_stray_fraction=1.0, units=motion.units)


def _widened(pair: Distance) -> Distance:
    """The pair with its band widened to RELEASE_SPREADS robust spreads (a bone: unchanged)."""
    if pair.spread <= 0:
        return pair
    half = RELEASE_SPREADS * pair.spread
    band = (max(0.0, pair.length - half), pair.length + half)
    return Distance(pair.a, pair.b, pair.length, pair.spread, pair.n_frames, pair.source, band)


def _pair_violation(x: Array, pairs: list[Distance], spreads: float | None = None) -> Array:
    """``(frames, pairs)``: how far each pair's length is outside its band (its own limits, or
    its median +- ``spreads`` robust spreads)."""
    a = np.array([c.a for c in pairs], dtype=np.intp)
    b = np.array([c.b for c in pairs], dtype=np.intp)
    if spreads is None:
        lo = np.array([c.limits[0] for c in pairs])
        hi = np.array([c.limits[1] for c in pairs])
    else:
        lo = np.array([c.length - spreads * c.spread for c in pairs])
        hi = np.array([c.length + spreads * c.spread for c in pairs])
    d = np.linalg.norm(x[:, b] - x[:, a], axis=2)
    return np.asarray(np.abs(d - np.clip(d, lo, hi)))


def _rebuild(
    edited: Motion, released: NDArray[np.bool_], prior: Prior | None, method: str, rank: int
) -> Array:
    """Released samples as gaps, filled from everything else (pins are measured samples).

    The fill is asked for every gap (no error limit, no edge limit, no error prediction: the
    released samples must be re-made, and their validation rounds would double the time);
    anything it still leaves missing is completed by a rank-``rank`` hard-impute.
    """
    from .fill import fill

    x0 = edited.positions
    if not released.any():
        return x0.copy()
    holed = edited.replace(positions=np.where(released[..., None], np.nan, x0))

    def refill(how: str, options: dict[str, Any]) -> Array:
        with warnings.catch_warnings():
            # the fill's advice on what to leave unfilled does not apply: all is asked for
            warnings.simplefilter("ignore")
            got = fill(
                holed,
                how,
                max_error=None,
                max_edge_gap=None,
                validation_rounds=0,
                prior=prior,
                **options,
            )
        return np.array(got.positions, dtype=np.float64)

    current = refill(method, REPAIR_FILL_OPTIONS if method == "auto" else {})
    if method == "auto":
        _keep_nearer_hinges(current, refill("segment", {}), x0, released)
    left: NDArray[np.bool_] = np.asarray(~np.isfinite(current).all(axis=2))
    if left.any():
        current = np.where(left[..., None], x0, current)
        current = _impute_lowrank(current, left, rank, start=current)
    return current


def _keep_nearer_hinges(
    current: Array, hinge: Array, x0: Array, released: NDArray[np.bool_]
) -> None:
    """Per released run of a point, the segment model's fill where the ``auto`` fill lands
    more than :data:`HINGE_NEARER` times as far from the edited samples (in place).

    Without validation rounds nothing tells ``auto`` that its local PCA, trained on frames
    unlike the released ones, has put a knee on the wrong side of the hip-ankle line (CMU
    135_06, a kick: 632 mm off, where the edit had moved it by 86 mm at most). An edit moves a
    point by tens of millimetres; a fill far from what the animator left is the one to doubt,
    and the repair's own aim is to move the edited motion as little as validity needs.
    """
    for p in np.flatnonzero(released.any(axis=0)):
        for a, b in find_gaps(released[:, p]):
            ours, theirs = current[a:b, p], hinge[a:b, p]
            if not np.isfinite(theirs).all():
                continue
            far = float(np.sqrt(np.mean(np.sum((ours - x0[a:b, p]) ** 2, axis=1))))
            near = float(np.sqrt(np.mean(np.sum((theirs - x0[a:b, p]) ** 2, axis=1))))
            if far > HINGE_NEARER * near:
                current[a:b, p] = theirs


def _project_frames(
    positions: Array,
    movable: NDArray[np.bool_],
    pairs: list[Distance],
    frames: NDArray[np.intp],
    units: str,
) -> None:
    """Pairs back into their bands on ``frames`` only, moving ``movable`` samples (in place)."""
    if frames.size == 0:
        return
    sub = positions[frames]
    project_distances(sub, movable[frames], pairs, units=units, iterations=4 * ITERATIONS)
    positions[frames] = sub


def _stretched(x: Array, pairs: list[Distance], tol: float) -> NDArray[np.bool_]:
    """Samples an edit moved, as told by rigid pairs that changed length (beyond ``tol``).

    A moved point stretches all its pairs, its unmoved neighbours only the one they share
    with it. Per frame, the stretched pairs form a graph over the points (a forest for a
    skeleton) and the edited points are a smallest set that touches every one of them (a
    vertex cover; on a forest, taking the inner end of every pair that hangs from a leaf of
    the forest, repeatedly, is optimal): an edited knee between an unedited hip and ankle is
    the inner point of two stretched segments, and two edited hips explain the segments of the
    root between them, which stays. Where the hanging end has all its pairs stretched and the
    inner end keeps one intact, the hanging end is taken instead (an edited hand and thumb
    stretch the wrist's two pairs to them, not its forearm: the wrist stays). A lone stretched
    pair is ambiguous; it is given to its end that has no other pair (a fingertip or toe of a
    skeleton) and otherwise left: releasing both ends re-made unedited joints (measured: median
    cut 12x -> 7x on the edit bench).
    """
    stretched = _pair_violation(x, pairs, RELEASE_SPREADS) > tol
    n = x.shape[1]
    a = np.array([c.a for c in pairs], dtype=np.intp)
    b = np.array([c.b for c in pairs], dtype=np.intp)
    flag = np.zeros(x.shape[:2], dtype=bool)
    left = stretched.copy()

    def degree(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
        count = np.zeros(x.shape[:2], dtype=np.int64)
        np.add.at(count.T, a, mask.T)
        np.add.at(count.T, b, mask.T)
        return count

    full = np.bincount(np.concatenate([a, b]), minlength=n)
    hit = degree(stretched)
    # a point with every pair stretched (a thumb whose one segment is) against one that keeps
    # a pair intact (the wrist it hangs from, whose forearm did not change)
    whole = (hit == full[None]) & (full[None] > 0)
    intact = hit < full[None]
    for _ in range(n):  # a forest of n points peels in fewer rounds
        d = degree(left)
        leaf_a = left & (d[:, a] == 1) & (d[:, b] > 1)
        leaf_b = left & (d[:, b] == 1) & (d[:, a] > 1)
        # the hanging end itself when it is wholly stretched and the inner end is not
        keep_a = whole[:, a] & intact[:, b]
        keep_b = whole[:, b] & intact[:, a]
        take_b = (leaf_a & ~keep_a) | (leaf_b & keep_b)
        take_a = (leaf_b & ~keep_b) | (leaf_a & keep_a)
        if not (take_a.any() or take_b.any()):
            break
        np.logical_or.at(flag.T, b, take_b.T)
        np.logical_or.at(flag.T, a, take_a.T)
        left &= ~(flag[:, a] | flag[:, b])
    # a pair whose two ends have no other pair (two markers of a learned pair alone) says
    # nothing of which moved: neither is released
    leaf = np.bincount(np.concatenate([a, b]), minlength=n) == 1
    only_b = leaf[b] & ~leaf[a]
    np.logical_or.at(flag.T, b[only_b], left[:, only_b].T)
    only_a = leaf[a] & ~leaf[b]
    np.logical_or.at(flag.T, a[only_a], left[:, only_a].T)
    return flag


def _impute_lowrank(
    x0: Array, missing: NDArray[np.bool_], rank: int, start: Array, iters: int = 30
) -> Array:
    """Hard-impute: ``missing`` samples from the rank-``rank`` fit of the others, iterated."""
    if not missing.any():
        return x0.copy()
    cur = np.where(missing[..., None], start, x0)
    for _ in range(iters):
        cur = np.where(missing[..., None], _lowrank(cur, rank), x0)
    return np.asarray(cur)


def _dilate(mask: NDArray[np.bool_], frames: int) -> NDArray[np.bool_]:
    """Grow True runs of each column by ``frames`` on both sides."""
    if frames <= 0:
        return mask
    f = mask.shape[0]
    c = np.concatenate([np.zeros((1, mask.shape[1])), np.cumsum(mask, axis=0)])
    lo = np.clip(np.arange(f) - frames, 0, f)
    hi = np.clip(np.arange(f) + frames + 1, 0, f)
    return np.asarray((c[hi] - c[lo]) > 0)
