"""A motion-library prior: what poses of one skeleton or marker set look like.

The paper's conclusion: a whole missing row or column "is impossible to recover" from one take
alone, "additional information (e.g. auxiliary data, physical constraints or training set)" is
needed. :class:`Prior` is that training set, learned from takes that share point names:

* every frame is put in a canonical frame: up axis detected (CMU ASF is y-up, lab data is
  usually z-up) and made ``z``; divided by the take's body size (the median RMS distance of its
  points to their centroid); heading (rotation about up) and position are left in, because
  which points define them depends on the points a later query observes;
* a low-rank pose subspace (PCA of the heading-aligned, centred poses) and the mean pose, which
  also serves as the heading reference.

A query that observes a subset ``O`` of the points (the joints an animator sketched, the markers
a take kept) re-normalises the library *with the same rule it can apply to itself*: position =
centroid of ``O``, heading = rotation about up that best aligns ``O`` to the mean pose's ``O``
(2-D Procrustes), size = median RMS of ``O`` about its centroid. It then fits, on the fly, a ridge
regression from ``O``'s canonical coordinates and pairwise distances to every other point
(:meth:`Prior.conditional`). Measured on the shared CMU data (leave-subjects-out, see
``docs/animation.md``) this beats a 5-nearest-neighbour pose lookup and local-linear kNN
models; a query normalised exactly like its training data is what makes it transfer across
subjects.

The file is one NPZ (``allow_pickle=False``): arrays plus a JSON metadata string.
"""

from __future__ import annotations

import functools
import json
import warnings
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import FormatError, InputError, OutputError
from .io.npz import load_arrays
from .motion import MAX_FRAME_RATE, MIN_FRAME_RATE, Motion, Skeleton, point_indices
from .smoothing import gaussian_smooth

Array = NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])

FORMAT = "rankfill-prior"
#: What a prior file may be called: it is an NPZ (arrays and JSON metadata, no pickle).
PRIOR_EXTENSIONS = (".prior", ".npz")
VERSION = 1
#: The arrays a prior file holds (others in the archive are not read).
_PRIOR_KEYS = frozenset(
    {"meta", "frames", "take_start", "reference", "components", "singular_values", "bone_ratio"}
)
#: Frames kept in a prior at most; longer libraries are subsampled evenly in time.
MAX_FRAMES = 40000
#: Pose-subspace dimensions stored.
N_COMPONENTS = 24
#: Ridge penalty, relative to the number of training frames (features are standardised).
RIDGE = 1e-4
#: Smallest spread of a standardised feature (canonical units; body size = 1).
SD_FLOOR = 0.02
#: Pairwise-distance features are added when at most this many points are observed.
MAX_DISTANCE_POINTS = 10
#: Temporal window of a sketch query (seconds before and after the frame): the observed points
#: at these offsets, in the frame's own canonical coordinates, join the regression inputs. A
#: pose's elbow or knee is ambiguous, its motion less so: measured leave-subjects-out on 4 CMU
#: subjects (6 kept joints) the ridge went from 41.7 mm to 38.0 (0.05 s), 37.1 (0.05, 0.125 s)
#: and 36.5 mm (0.05, 0.125, 0.25 s); adding 0.5 s gave 36.6.
SKETCH_WINDOW = (0.05, 0.125, 0.25)
#: A window is used only when the library has this many frames per regression input: the
#: window multiplies the inputs (141 for 6 points) and a small library would be overfitted
#: (a 200-frame prior: 17 mm with the window against 15 mm without).
MIN_FRAMES_PER_FEATURE = 20
#: Local correction of the ridge (``conditional(local=True)``, used by complete_from): the mean
#: ridge residual of the LOCAL_K library frames nearest to the query, in the top LOCAL_DIMS
#: principal directions of the standardised inputs, times LOCAL_WEIGHT, is added. Measured on
#: held-out CMU subjects 64, 02, 07 (prior from the 12 others; regression alone, before the
#: bone projection): 40.95 mm -> 38.76 mm (k 32, 16 directions, weight 0.5); k 16-64, 16 or 32
#: directions and weight 0.5-0.75 within 0.4 mm of it; weight 1 overshoots (07 alone: 33.7 ->
#: 30.7 mm at weight 1, 30.2 mm at 0.5); the neighbours' own targets (k-NN) 80 mm.
LOCAL_K = 32
LOCAL_DIMS = 16
LOCAL_WEIGHT = 0.75
#: (With mirror, tilt, skeleton size and retargeting, complete_from's whole pipeline, 4 held-out
#: subjects 07, 16, 64, 02 / 5 others 01, 05, 09, 49, 135: no correction 29.28 / 37.63 mm,
#: weight 0.5 27.52 / 34.96, 0.75 27.23 / 34.26, 1.0 - / 34.04 (09 and 135 gain, 01 and 49
#: lose); k 16 or 64, 32 directions within 0.05 mm.)
#: Neighbours are looked up approximately (within 1 + LOCAL_EPS of the true k-th distance): on
#: CMU 01_01 (1000 frames, 30 000 library frames) the exact lookup took 0.21 s, this 0.08 s,
#: with the same median nearest distance to 3 digits.
LOCAL_EPS = 0.5
#: Library frames the principal directions of the local correction are computed from, at most.
LOCAL_SVD_FRAMES = 2000
#: Library frames the residual spread of a conditional (``Conditional.spread``: how well the
#: regression places each point, which weighs complete_from's first bone pass) is measured on,
#: at most (evenly spaced).
SPREAD_FRAMES = 4000
#: Library frames a per-body (retargeted) or local sketch model is fitted on, at most.
RETARGET_FRAMES = 12000
#: Torso tilt of a sketch query's canonical frame (:func:`normalise`): the up axis leans this
#: fraction of the way from the vertical toward the kept root-to-head axis. Measured on 4
#: held-out CMU subjects (07, 16, 64, 02; mirror and skeleton size on; complete_from's
#: pipeline, bone projection included): 31.8 mm at 0, 30.8 at 0.5, 31.3 at 1 (without the
#: bone size: 31.4 at 0.3, 31.1 at 0.5, 31.0 at 0.7); the spine and neck gain most from 1,
#: the legs and toes lose from it. With the heading low-passed (SKETCH_HEADING_SMOOTH, wave 5;
#: held-out 07, 16, 64, 02 / the 9 other subjects): 0.3 26.89 / 33.71 mm, 0.5 26.60 / 33.68,
#: 0.7 26.45 / 33.61, 0.85 26.43 / 33.85, 1.0 26.60 / 34.07.
SKETCH_TILT = 0.7
#: A sketch query is trained on the library and its mirror image (left and right swapped):
#: the same 4 subjects, 34.1 mm -> 32.1 mm (torso tilt 0.5: 33.2 -> 31.1 mm).
SKETCH_MIRROR = True
#: A sketch query with bone lengths is fitted on the library rebuilt with its body's
#: proportions (:func:`retarget`): 4 held-out CMU subjects, 30.8 -> 29.4 mm.
SKETCH_RETARGET = True
#: A sketch query's heading (the rotation about up of its canonical frame) is low-passed over
#: time, Gaussian sigma this many seconds, in the library takes and the query alike: the
#: per-frame Procrustes heading of 6 kept joints turns with every arm swing, a body's facing
#: does not. Leave-one-subject-out (the default pipeline otherwise; held-out 07, 16, 64, 02 /
#: the 9 other subjects): none 27.23 / 33.91 mm, 0.05 s 27.18 / 33.80, 0.15 s 26.77 / 33.66,
#: 0.3 s 26.60 / 33.68, 0.6 s 26.53 / 34.03, 1.2 s 26.57 / 34.21.
SKETCH_HEADING_SMOOTH = 0.3
#: Per-take adaptation of a sketch query (wave 7, ``Conditional.predict(adapt=...)``, used by
#: complete_from): the ridge is refitted with every library take weighted by how near its
#: frames are to the query's (the mean over its frames of a Gaussian of each frame's distance
#: to the nearest query frame, in the local correction's directions, bandwidth SKETCH_ADAPT
#: times the median of those distances; scaled to 1 for the nearest take, plus ADAPT_FLOOR),
#: and the local correction uses that fit's residuals. The global ridge is one compromise over
#: every motion of the library; a take of one kind of motion is better served by the library
#: takes that look like it. Leave-one-subject-out, 57 CMU takes (held-out 07, 16, 64, 02 / the
#: 9 other subjects): none 25.70 / 31.70 mm; per-frame weights (each frame its own Gaussian,
#: floor 0.1) bandwidth 0.25 25.43 / -, 0.5 25.43 / 31.22, 1 25.50 / 31.42, 2 25.62 / -; per
#: take, floor 0.1: bandwidth 0.25 25.15 / -, 0.5 25.18 / 31.06, 1 25.47 / -, 2 25.63 / -;
#: bandwidth 0.5, floor 0 / 0.01 / 0.03 / 0.3: 25.11 / 25.11 / 25.12 / 25.35 (9 subjects at
#: 0.03: 31.01). See docs/animation.md, wave 7.
SKETCH_ADAPT = 0.5
#: Weight every library take keeps in the adapted fit (relative to the nearest take's, 1).
ADAPT_FLOOR = 0.03
#: Weight of the local correction on the adapted fit's residuals (LOCAL_WEIGHT on the one fit):
#: the adapted fit already follows the part of the library that looks like the take. Held-out
#: 07, 16, 64, 02 / the 9 others (adaptation per take, floor 0.03): 0.35 24.88 / -, 0.5 24.94 /
#: 30.85, 0.6 24.99 / 30.89, 0.75 25.12 / 31.01, 0.9 25.31 / - mm; the lower weights gain on
#: the golf swings (64: 58.6 mm at 0.75, 56.9 at 0.5) and lose on the walks (07: 19.5, 19.8).
ADAPT_LOCAL_WEIGHT = 0.5
#: The library frames' distances to the take are to every this-many-th frame of it.
ADAPT_STRIDE = 4
#: Name prefixes that tell left from right (each pair both ways; the left one first).
_MIRROR_PREFIXES = (
    ("l", "r"),
    ("r", "l"),
    ("L", "R"),
    ("R", "L"),
    ("left", "right"),
    ("right", "left"),
    ("Left", "Right"),
    ("Right", "Left"),
    ("LEFT", "RIGHT"),
    ("RIGHT", "LEFT"),
)
#: A point without a mirror partner must lie this close to the mean pose's mid-plane (in
#: body sizes) for the mirror image to be used.
MIRROR_MIDPLANE = 0.15


def single_blas_thread(func: F) -> F:
    """Run ``func`` with one BLAS thread: its matrices are small (a motion's 3P x 3P Gram,
    a ridge system of a few hundred features), and extra threads only spin against each other
    on a busy machine (see ``rankfill.solvers.linalg.blas_threads``)."""
    from .solvers.linalg import blas_threads

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with blas_threads(1):
            return func(*args, **kwargs)

    return cast(F, wrapper)


# ---------------------------------------------------------------------------- geometry
def up_axis(motion: Motion) -> int:
    """Index of the vertical axis: y for CMU ASF units, else the axis of largest body extent.

    A standing or walking body is taller than it is wide or deep, so the axis along which the
    points of a frame spread most (median over frames) is the vertical one.
    """
    if motion.units == "asf":
        return 1
    pos = motion.positions
    with np.errstate(all="ignore"):
        extent = np.nanmax(pos, axis=1) - np.nanmin(pos, axis=1)  # (F, 3)
        med = np.nanmedian(extent, axis=0)
    if not np.isfinite(med).all():
        return 2
    return int(np.argmax(med))


def to_z_up(positions: Array, up: int) -> Array:
    """Cyclic permutation of axes that puts ``up`` last (keeps the handedness)."""
    order = [(up + 1) % 3, (up + 2) % 3, up]
    return positions[..., order]


def from_z_up(positions: Array, up: int) -> Array:
    """Inverse of :func:`to_z_up`."""
    order = [(up + 1) % 3, (up + 2) % 3, up]
    out = np.empty_like(positions)
    out[..., order] = positions
    return out


def rotate_z(x: Array, theta: Array) -> Array:
    """Rotate ``(F, n, 3)`` points of each frame by ``theta[f]`` about z."""
    c = np.cos(theta)[:, None]
    s = np.sin(theta)[:, None]
    out = x.copy()
    out[..., 0] = c * x[..., 0] - s * x[..., 1]
    out[..., 1] = s * x[..., 0] + c * x[..., 1]
    return out


def heading(a: Array, ref: Array) -> Array:
    """Per-frame rotation about z taking centred ``ref`` (n, 3) onto centred ``a`` (F, n, 3).

    The 2-D orthogonal Procrustes solution: ``atan2(sum(b x a), sum(b . a))`` in the ground
    plane.
    """
    sin = a[..., 1] @ ref[:, 0] - a[..., 0] @ ref[:, 1]
    cos = a[..., 0] @ ref[:, 0] + a[..., 1] @ ref[:, 1]
    return np.asarray(np.arctan2(sin, cos))


def body_size(centred: Array) -> float:
    """Median over frames of the RMS distance of points to their centroid."""
    rms = np.sqrt(np.mean(np.sum(centred**2, axis=2), axis=1))
    rms = rms[np.isfinite(rms)]
    return float(np.median(rms)) if rms.size else float("nan")


@dataclass
class Frame:
    """How a set of observed points was normalised: undo with :meth:`to_world`."""

    centre: Array  # (F, 1, 3), z-up
    theta: Array  # (F,)
    size: float
    #: ``(F, 3, 3)``: rows are the canonical axes in world coordinates (a tilted frame, see
    #: :func:`normalise`); None: the rotation about z by ``theta``.
    axes: Array | None = None

    def to_canonical(self, x: Array) -> Array:
        """World z-up ``(F, n, 3)`` points in this frame's canonical coordinates."""
        if self.axes is None:
            return rotate_z(x - self.centre, -self.theta) / self.size
        return np.asarray(np.einsum("fij,fnj->fni", self.axes, x - self.centre) / self.size)

    def to_world(self, canonical: Array) -> Array:
        if self.axes is None:
            return rotate_z(canonical * self.size, self.theta) + self.centre
        return np.asarray(np.einsum("fji,fnj->fni", self.axes, canonical * self.size) + self.centre)


def normalise(
    x: Array,
    ref_obs: Array,
    *,
    size: float | None = None,
    tilt: float = 0.0,
    axis: tuple[int, int] | None = None,
    smooth: float = 0.0,
    at: NDArray[np.intp] | None = None,
) -> tuple[Array, Frame]:
    """Canonical ``(F, n, 3)`` coordinates of z-up points ``x`` observed as a whole.

    Position: their centroid; heading: Procrustes onto ``ref_obs`` (same points of the mean
    pose); size: :func:`body_size`, or ``size`` when given (a body size known otherwise, e.g.
    from the skeleton's bone lengths). With ``tilt`` > 0 and ``axis = (low, high)`` (two of the
    observed points, e.g. root and head), the canonical up axis leans from the vertical toward
    ``high - low`` by that fraction (1: the torso's own axis) and the heading axis is made
    orthogonal to it: a body bent forward keeps its upper body's coordinates. ``x`` must be
    finite.

    With ``smooth`` > 0, ``x`` is consecutive frames and the heading is low-passed over them
    (Gaussian, sigma ``smooth`` frames; see :data:`SKETCH_HEADING_SMOOTH`); with ``at`` too,
    only those frames of ``x`` are normalised (the heading still smoothed over all of ``x``).
    """
    ref = ref_obs - ref_obs.mean(axis=0)
    if smooth > 0 and len(x) > 1:
        whole = heading(x - x.mean(axis=1, keepdims=True), ref)
        theta = gaussian_smooth(np.unwrap(whole), smooth, mode="nearest")
    else:
        theta = None
    if at is not None:
        x = x[at]
        theta = None if theta is None else theta[at]
    centre = x.mean(axis=1, keepdims=True)
    a = x - centre
    if size is None:
        size = body_size(a)
    if not np.isfinite(size) or size <= 0:
        raise InputError("the observed points do not span a body (all at one place)")
    if theta is None:
        theta = heading(a, ref)
    if tilt <= 0 or axis is None:
        return rotate_z(a, -theta) / size, Frame(centre, theta, size)
    n = len(a)
    up = x[:, axis[1]] - x[:, axis[0]]
    up = up / np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-12)
    e3 = (1.0 - tilt) * np.array([0.0, 0.0, 1.0]) + tilt * up
    e3 /= np.maximum(np.linalg.norm(e3, axis=1, keepdims=True), 1e-12)
    h = np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=1)
    e1 = h - np.sum(h * e3, axis=1, keepdims=True) * e3
    # a torso leaning exactly along the heading would leave no heading axis: keep the level one
    degenerate = np.linalg.norm(e1, axis=1) < 1e-6
    e1[degenerate] = h[degenerate]
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(e3, e1)
    frame = Frame(centre, theta, float(size), np.stack([e1, e2, e3], axis=1))
    return frame.to_canonical(x), frame


def pair_distances(c: Array) -> Array:
    """Distances between every pair of points per frame, ``(F, n (n - 1) / 2)``."""
    i, j = np.triu_indices(c.shape[1], k=1)
    return np.asarray(np.linalg.norm(c[:, i] - c[:, j], axis=2))


def window_features(
    x_obs: Array, frame: Frame, offsets: Sequence[int], at: NDArray[np.intp] | None = None
) -> Array:
    """The observed points ``offsets`` frames away (clipped at the ends), ``(F, len * n * 3)``,
    in each frame's own canonical coordinates (its centre, heading and size).

    ``frame`` is of the frames ``at`` of ``x_obs`` (default: all of them, in order)."""
    at = np.arange(len(x_obs)) if at is None else at
    n = len(at)
    parts = [np.zeros((n, 0))]
    for d in offsets:
        idx = np.clip(at + int(d), 0, len(x_obs) - 1)
        parts.append(frame.to_canonical(x_obs[idx]).reshape(n, -1))
    return np.concatenate(parts, axis=1)


def window_offsets(seconds: Sequence[float], frame_rate: float) -> list[int]:
    """Frame offsets ``-s, +s`` for each window second, at ``frame_rate`` (0-offsets dropped)."""
    # Not deduplicated: a model fitted at 120 Hz has an input per window second, and a query
    # at 10 Hz, where 0.05 s and 0.125 s both round to one frame, must give it as many.
    steps = sorted(max(1, round(float(t) * frame_rate)) for t in seconds if t > 0)
    return [-k for k in reversed(steps)] + steps


def _features(canonical_obs: Array) -> Array:
    """Regression inputs: canonical coordinates, plus pairwise distances for a sparse subset.

    Distances carry what a linear map of coordinates cannot (how bent a limb is between two
    kept ends: 1.5 mm better for 6 kept CMU joints); with many points observed the coordinates
    already say it and the pairs would grow quadratically.
    """
    n = canonical_obs.shape[0]
    flat = canonical_obs.reshape(n, -1)
    if canonical_obs.shape[1] > MAX_DISTANCE_POINTS:
        return np.asarray(flat)
    return np.concatenate([flat, pair_distances(canonical_obs)], axis=1)


@dataclass
class _LocalCorrection:
    """The ridge's mean residual on the library frames nearest to a query (see LOCAL_K)."""

    directions: Array  # (inputs, LOCAL_DIMS): principal directions of the standardised inputs
    tree: Any  # scipy.spatial.cKDTree of the library's inputs in those directions
    residual: NDArray[np.float32]  # (library frames, outputs)
    k: int
    weight: float
    eps: float = LOCAL_EPS
    #: the library's standardised inputs and its targets the ridge was fitted on
    #: (``(frames, inputs)``, ``(frames, outputs)``), and the library take of each frame
    #: (``(frames,)``, 0 ...): what :meth:`adapted` refits on
    inputs: Array | None = None
    targets: Array | None = None
    takes: NDArray[np.intp] | None = None

    def __call__(self, fz: Array) -> Array:
        return self._mean_residual(fz @ self.directions, self.residual)

    def _mean_residual(
        self, projected: Array, residual: NDArray[Any], weight: float | None = None
    ) -> Array:
        _, nn = self.tree.query(projected, k=self.k, eps=self.eps)
        nn = np.asarray(nn).reshape(len(projected), -1)
        w = self.weight if weight is None else weight
        return np.asarray(w * residual[nn].mean(axis=1, dtype=np.float64))

    def adapted(self, fz: Array, bandwidth: float, floor: float = ADAPT_FLOOR) -> Array | None:
        """Prediction for the standardised query inputs ``fz`` (consecutive frames of one take)
        of a ridge refitted on the library weighted toward the query, plus this correction
        taken on that fit's residuals at :data:`ADAPT_LOCAL_WEIGHT` (see
        :data:`SKETCH_ADAPT`); None without the library's inputs."""
        if self.inputs is None or self.targets is None or self.takes is None or len(fz) == 0:
            return None
        from scipy.spatial import cKDTree

        query = fz @ self.directions
        # approximate like the neighbour search (within 1 + eps of the nearest), and to every
        # ADAPT_STRIDE-th frame of the take only: consecutive frames are near one another
        near, _ = cKDTree(query[::ADAPT_STRIDE]).query(self.tree.data, k=1, eps=self.eps)
        weights = _adapt_weights(np.asarray(near), self.takes, bandwidth, floor)
        coef, intercept = weighted_ridge(self.inputs, self.targets, weights, RIDGE)
        residual = self.targets - (self.inputs @ coef + intercept)
        correction = self._mean_residual(query, residual, ADAPT_LOCAL_WEIGHT)
        return np.asarray(fz @ coef + intercept + correction)


def _adapt_weights(
    distance: Array, takes: NDArray[np.intp], bandwidth: float, floor: float
) -> Array:
    """Library-frame weights of the adapted fit (see :data:`SKETCH_ADAPT`): each take's mean
    over its frames of a Gaussian of their ``distance`` to the query (bandwidth ``bandwidth``
    times the median distance), scaled to 1 for the nearest take, plus ``floor``; every frame
    gets its take's weight (``takes``: the take of each frame)."""
    h = bandwidth * float(np.median(distance))
    if not np.isfinite(h) or h <= 0:
        return np.ones_like(distance)
    near = np.exp(-0.5 * (distance / h) ** 2)
    per_take = np.bincount(takes, weights=near) / np.maximum(np.bincount(takes), 1)
    top = float(per_take.max())
    if top <= 0:  # every frame far beyond the bandwidth: no take to prefer
        return np.ones_like(distance)
    return np.asarray(floor + (1.0 - floor) * per_take[takes] / top)


def weighted_ridge(x: Array, y: Array, weights: Array, penalty: float) -> tuple[Array, Array]:
    """Ridge regression of ``y`` on ``x`` with per-row ``weights``: ``(coef, intercept)``.

    The penalty is relative to the total weight (as :data:`RIDGE` is to the number of frames),
    and the intercept is the weighted mean, so equal weights give the ordinary ridge on
    centred data.
    """
    total = float(weights.sum())
    mx = (weights @ x) / total
    my = (weights @ y) / total
    root = np.sqrt(weights)[:, None]
    xw = root * (x - mx)
    gram = xw.T @ xw + penalty * total * np.eye(x.shape[1])  # one symmetric product
    coef = np.linalg.solve(gram, xw.T @ (root * (y - my)))
    return np.asarray(coef, dtype=np.float64), np.asarray(my - mx @ coef, dtype=np.float64)


# ---------------------------------------------------------------------------- the prior
@dataclass
class Conditional:
    """A ridge regression from the observed points' canonical pose to the other points."""

    observed: list[int]
    predicted: list[int]
    ref_obs: Array
    scale: float  # observed-subset size of the library relative to its all-point size
    mu: Array
    sd: Array
    my: Array
    weights: Array
    window: tuple[float, ...] = ()  # seconds; see SKETCH_WINDOW
    local: _LocalCorrection | None = None  # see LOCAL_K
    tilt: float = 0.0  # see SKETCH_TILT
    axis: tuple[int, int] | None = None  # (low, high) positions in ``observed`` the tilt uses
    skeleton_size: bool = False  # body size = sum of bone lengths (see skeleton_size)
    mirrored: bool = False  # trained on the library and its mirror image too (see SKETCH_MIRROR)
    heading_smooth: float = 0.0  # seconds; see SKETCH_HEADING_SMOOTH
    #: ``(len(predicted),)``: RMS distance (canonical units) of the ridge's prediction of each
    #: point from the library's own, on its training frames (see SPREAD_FRAMES); None: unknown
    spread: Array | None = None

    def features(self, canonical_obs: Array) -> Array:
        return np.asarray((_features(canonical_obs) - self.mu) / self.sd)

    def predict(
        self,
        x_obs: Array,
        frame_rate: float | None = None,
        size: float | None = None,
        *,
        adapt: float = 0.0,
    ) -> tuple[Array, Frame]:
        """Predicted z-up world positions ``(F, len(predicted), 3)`` from observed ``x_obs``.

        With a temporal ``window``, ``x_obs`` must be consecutive frames at ``frame_rate``.
        A model with ``skeleton_size`` needs the body's ``size`` (:func:`skeleton_size`).
        With ``adapt`` > 0 and a local correction, ``x_obs`` is one take and the ridge is
        refitted on the library weighted toward it (bandwidth ``adapt``, see
        :data:`SKETCH_ADAPT`).
        """
        if self.skeleton_size and size is None:
            raise InputError("this conditional needs the body's size from its bone lengths")
        if (self.window or self.heading_smooth) and frame_rate is None:
            raise InputError("a windowed conditional needs the query's frame rate")
        c, frame = normalise(
            x_obs,
            self.ref_obs,
            size=size if self.skeleton_size else None,
            tilt=self.tilt,
            axis=self.axis,
            smooth=self.heading_smooth * frame_rate if frame_rate else 0.0,
        )
        f = _features(c)
        if self.window and frame_rate is not None:
            offs = window_offsets(self.window, frame_rate)
            f = np.concatenate([f, window_features(x_obs, frame, offs)], axis=1)
        fz = (f - self.mu) / self.sd
        y = None
        if adapt > 0 and self.local is not None:
            y = self.local.adapted(fz, adapt)
        if y is None:
            y = fz @ self.weights + self.my
            if self.local is not None:
                y = y + self.local(fz)
        canon = y.reshape(x_obs.shape[0], len(self.predicted), 3)
        return frame.to_world(canon), frame


@dataclass
class Prior:
    """Poses of one skeleton or marker set, learned from a library of takes.

    Build with :meth:`build`, store with :meth:`save`, read with :meth:`load`. Use with
    :func:`rankfill.complete_from` (a body from a few joints), :func:`fill_with_prior` (points
    missing for a whole take) and :func:`rankfill.repair_edit`.

    Attributes
    ----------
    point_names
        The points, in order.
    frames
        ``(N, P, 3)`` float32: library frames, z-up, each take divided by its body size and
        centred on its mean position (heading left in).
    take_start
        ``(T + 1,)`` start index of each take in ``frames``.
    reference
        ``(P, 3)``: the mean heading-aligned, centred pose (the heading reference).
    components
        ``(k, 3P)``: principal directions of the heading-aligned poses; ``singular_values``
        their scale.
    edges
        Skeleton segments shared by the library's takes (empty for marker sets without one);
        ``bone_ratio`` each segment's length relative to body size (median over the library).
    sources
        The files (or labels) the library came from.
    """

    point_names: list[str]
    frames: NDArray[np.float32]
    take_start: NDArray[np.int64]
    reference: Array
    components: Array
    singular_values: Array
    edges: list[tuple[int, int]] = field(default_factory=list)
    bone_ratio: Array = field(default_factory=lambda: np.zeros(0))
    sources: list[str] = field(default_factory=list)
    frame_rate: float | None = None  # of the stored frames (after subsampling); None: unknown
    _cache: dict[tuple[Any, ...], Conditional] = field(default_factory=dict, repr=False)

    def __repr__(self) -> str:
        # The dataclass's own repr prints every library frame: hundreds of lines in a REPL.
        takes = len(self.take_start) - 1
        return (
            f"Prior({len(self.point_names)} points, {len(self.frames)} frames from {takes} "
            f"take{'s' if takes != 1 else ''}, {len(self.components)} components, "
            f"{len(self.edges)} segments)"
        )

    # ------------------------------------------------------------------ building
    @classmethod
    @single_blas_thread
    def build(
        cls,
        motions: Sequence[Motion],
        *,
        max_frames: int = MAX_FRAMES,
        n_components: int = N_COMPONENTS,
    ) -> Prior:
        """Learn a prior from takes that share point names (their order may differ).

        Parameters
        ----------
        motions
            Takes of one skeleton or marker set. Points are matched by name: the prior keeps
            the names every take has (in the first take's order). Frames with a missing point
            are left out.
        max_frames
            Library frames kept at most (subsampled evenly in each take).
        n_components
            Dimensions of the stored pose subspace.

        Raises
        ------
        InputError
            No motions, fewer than 3 shared points, or no complete frame.
        """
        motions = list(motions)
        if not motions:
            raise InputError("Prior.build needs at least one motion")
        odd = next((m for m in motions if not isinstance(m, Motion)), None)
        if odd is not None:
            raise InputError(
                f"Prior.build takes Motions (rankfill.read), got a {type(odd).__name__}"
            )
        names = [n for n in motions[0].point_names if all(n in m.point_names for m in motions)]
        if len(set(names)) != len(names):
            raise InputError("the takes' point names are not unique")

        def label(m: Motion) -> str:
            return str(m.source_path) if m.source_path is not None else "a take"

        if len(names) < 3:
            first = set(motions[0].point_names)
            worst = min(motions[1:] or motions, key=lambda m: len(first & set(m.point_names)))
            raise InputError(
                f"the takes share {len(names)} point names; a prior needs at least 3 "
                f"(takes of one skeleton or marker set): {label(motions[0])} has "
                f"{', '.join(motions[0].point_names[:3])}, ..., {label(worst)} "
                f"{', '.join(worst.point_names[:3])}, ..."
            )
        union = list(dict.fromkeys(n for m in motions for n in m.point_names))
        left = [n for n in union if n not in names]
        if left:
            short = next(m for m in motions if set(left[:1]) - set(m.point_names))
            warnings.warn(
                f"the prior keeps the {len(names)} points every take has: {len(left)} others "
                f"are left out ({', '.join(left[:5])}{', ...' if len(left) > 5 else ''}; "
                f"{label(short)} lacks {left[0]!r})",
                stacklevel=2,
            )
        rates_given = sorted({round(m.frame_rate, 3) for m in motions if m.frame_rate > 0})
        if len(rates_given) > 1 and rates_given[-1] > 1.01 * rates_given[0]:
            warnings.warn(
                f"the takes are at {', '.join(f'{r:g}' for r in rates_given)} Hz: the prior's "
                "time windows are read at one rate (the median); resample the takes to one",
                stacklevel=2,
            )
        takes: list[Array] = []
        sources: list[str] = []
        unused: list[str] = []
        used_rates: list[float] = []
        for m in motions:
            idx = [m.point_names.index(n) for n in names]
            x = to_z_up(m.positions[:, idx], up_axis(m))
            x = x[np.isfinite(x).all(axis=(1, 2))]
            if len(x) < 2:
                unused.append(label(m))
                continue
            centred = x - x.mean(axis=1, keepdims=True)
            size = body_size(centred)
            if not np.isfinite(size) or size <= 0:
                unused.append(label(m))
                continue
            takes.append((x - x.mean(axis=(0, 1))) / size)
            if m.frame_rate and m.frame_rate > 0:
                used_rates.append(float(m.frame_rate))
            sources.append(str(m.source_path) if m.source_path is not None else f"take{len(takes)}")
        if not takes:
            raise InputError(
                "no take has 2 or more frames where every shared point is present (a prior "
                "learns from at least 2)"
            )
        if unused:
            warnings.warn(
                f"{len(unused)} take(s) left out of the prior (no frame where every shared point "
                f"is present): {', '.join(unused[:3])}{', ...' if len(unused) > 3 else ''}",
                stacklevel=2,
            )
        total = sum(len(t) for t in takes)
        stride = max(1, int(np.ceil(total / max(1, max_frames))))
        takes = [t[::stride] for t in takes]
        # The rate of the takes learned from (a take left out does not count).
        rate = float(np.median(used_rates)) / stride if used_rates else None
        frames = np.concatenate(takes).astype(np.float32)
        take_start = np.cumsum([0, *[len(t) for t in takes]]).astype(np.int64)

        # Heading reference: the mean pose, found by aligning every frame to it (a few rounds).
        x = frames.astype(np.float64)
        a = x - x.mean(axis=1, keepdims=True)
        ref = a[0].copy()
        for _ in range(3):
            aligned = rotate_z(a, -heading(a, ref))
            ref = aligned.mean(axis=0)
        flat = aligned.reshape(len(a), -1)
        centred = flat - ref.reshape(1, -1)
        k = int(min(n_components, *centred.shape))
        _, sv, vt = np.linalg.svd(centred[:: max(1, len(centred) // 20000)], full_matrices=False)

        edges: list[tuple[int, int]] = []
        ratio = np.zeros(0)
        skel = _shared_skeleton(motions, names)
        if skel is not None:
            edges = skel
            ends = np.asarray(edges)
            lengths = np.linalg.norm(a[:, ends[:, 0]] - a[:, ends[:, 1]], axis=2)
            ratio = np.median(lengths, axis=0)
        return cls(
            point_names=list(names),
            frames=frames,
            take_start=take_start,
            reference=ref,
            components=vt[:k],
            singular_values=sv[:k],
            edges=edges,
            bone_ratio=np.asarray(ratio, dtype=np.float64),
            sources=sources,
            frame_rate=rate,
        )

    # ------------------------------------------------------------------ the model
    @property
    def n_points(self) -> int:
        """Number of points."""
        return len(self.point_names)

    def indices(self, names: Sequence[str]) -> list[int]:
        """Indices of ``names`` in the prior; InputError naming the unknown ones."""
        return point_indices(self.point_names, names, "prior")

    @single_blas_thread
    def conditional(
        self,
        observed: Sequence[int],
        window: Sequence[float] = (),
        local: bool = False,
        *,
        tilt: float = 0.0,
        mirror: bool = False,
        skeleton_size: bool = False,
        lengths: ArrayLike | None = None,
        heading_smooth: float = 0.0,
    ) -> Conditional:
        """Ridge regression from the points ``observed`` (indices) to all the others.

        The library is normalised with the rule a query can apply to itself (see the module
        docstring), so training and use see the same coordinates. With ``window`` (seconds,
        e.g. :data:`SKETCH_WINDOW`) the observed points that long before and after each frame
        are inputs too (the query must then be whole, consecutive frames); it is ignored when
        the prior does not know its frame rate or has fewer than
        :data:`MIN_FRAMES_PER_FEATURE` frames per input (the returned model's ``window`` says
        what was used). With ``local``, the ridge's mean residual on the nearest library
        frames is added to each prediction (see :data:`LOCAL_K`).

        ``tilt`` leans the canonical up axis toward the observed body's own axis (see
        :func:`normalise` and :data:`SKETCH_TILT`; used when :func:`tilt_axis` finds one),
        ``mirror`` trains on the library's mirror image too (left and right swapped, when
        :meth:`mirror_permutation` finds the pairs), ``skeleton_size`` divides every take by
        the sum of its bone lengths instead of the spread of the observed points (the query
        must then pass its own, :func:`skeleton_size`; needs the prior's segments). With
        ``lengths`` too (the query body's bone lengths, in the order of the prior's segments,
        any unit: :func:`skeleton_lengths`), the library is first rebuilt with that body's
        proportions (:func:`retarget`, each take keeping its own overall size) and fitted on
        at most :data:`RETARGET_FRAMES` frames: a fit per body, which the cache keeps.
        ``heading_smooth`` (seconds, :data:`SKETCH_HEADING_SMOOTH`) low-passes the heading of
        each library take and of the query over time (ignored, like the window, when the prior
        does not know its frame rate). Cached per subset and options; the returned model says
        what was used.
        """
        obs = sorted({int(i) for i in observed})
        if len(obs) < 2:
            raise InputError("a prior needs at least 2 observed points to place a body")
        win = tuple(float(t) for t in window if t > 0) if self.frame_rate else ()
        hsmooth = max(0.0, float(heading_smooth)) if self.frame_rate else 0.0
        offs = window_offsets(win, self.frame_rate) if self.frame_rate and win else []
        axis = tilt_axis(self.reference, obs) if tilt > 0 else None
        tilt = float(tilt) if axis is not None else 0.0
        perm = self.mirror_permutation() if mirror else None
        by_skeleton = bool(skeleton_size and self.edges)
        shape = None
        if lengths is not None and by_skeleton and _tree_order(self.edges) is not None:
            given = np.asarray(lengths, dtype=np.float64)
            if given.shape != (len(self.edges),) or not (np.isfinite(given) & (given > 0)).all():
                raise InputError(f"lengths must be {len(self.edges)} positive bone lengths")
            shape = given / given.sum()
        shape_key = () if shape is None else tuple(np.round(shape, 9).tolist())
        key = (
            *obs,
            "window",
            *win,
            "local",
            local,
            tilt,
            perm is not None,
            by_skeleton,
            "heading",
            hsmooth,
            *shape_key,
        )
        if key in self._cache:
            return self._cache[key]
        pred = [i for i in range(self.n_points) if i not in set(obs)]
        x = self.frames.astype(np.float64)
        takes = [x[s:e] for s, e in zip(self.take_start[:-1], self.take_start[1:], strict=True)]
        if perm is not None:
            takes += [mirror_frames(t, perm) for t in takes]
        stride = 1
        # each take's size (the sum of its median segment lengths) when by_skeleton; a
        # retargeted take's is what its rebuilt segments were scaled to sum to
        sized: list[tuple[Array, float | None]] = [(t, None) for t in takes]
        if shape is not None:
            sized = [_retargeted(t, self.edges, shape) for t in takes]
            takes = [t for t, _ in sized]
        if shape is not None or local:
            # a fit per body or with a neighbour search: on a subsample (leave-subjects-out,
            # 4 CMU subjects, retargeted: 80 000, 20 000 and 10 000 frames within 0.02 mm)
            stride = max(1, int(np.ceil(sum(len(t) for t in takes) / RETARGET_FRAMES)))
        ref_obs = self.reference[obs]
        canon_obs: list[Array] = []
        canon_pred: list[Array] = []
        windows: list[Array] = []
        sizes: list[float] = []
        ends = np.asarray(self.edges, dtype=np.intp).reshape(-1, 2)
        for t, size in sized:
            if by_skeleton and size is None:
                seg = np.linalg.norm(t[:, ends[:, 0]] - t[:, ends[:, 1]], axis=2)
                size = float(np.median(seg, axis=0).sum())
            at = np.arange(0, len(t), stride)
            c, frame = normalise(
                t[:, obs],
                ref_obs,
                size=size,
                tilt=tilt,
                axis=axis,
                smooth=hsmooth * (self.frame_rate or 0.0),
                at=at,
            )
            canon_obs.append(c)
            windows.append(window_features(t[:, obs], frame, offs, at))
            canon_pred.append(frame.to_canonical(t[at][:, pred]))
            sizes.append(frame.size)
        co = np.concatenate(canon_obs)
        cp = np.concatenate(canon_pred)
        n = len(co)
        f = _features(co)
        if offs and n >= MIN_FRAMES_PER_FEATURE * (f.shape[1] + len(offs) * 3 * len(obs)):
            f = np.concatenate([f, np.concatenate(windows)], axis=1)
        else:
            win = ()
        mu = f.mean(axis=0)
        # A floor on the spread: a rigid pair's distance is constant in the library, and a new
        # body's slightly different length must not become a huge standardised feature.
        sd = np.maximum(f.std(axis=0), SD_FLOOR)
        fz = (f - mu) / sd
        y = cp.reshape(n, -1)
        my = y.mean(axis=0)
        gram = fz.T @ fz + RIDGE * n * np.eye(fz.shape[1])
        w = np.linalg.solve(gram, fz.T @ (y - my))
        correction = None
        every = max(1, n // SPREAD_FRAMES)
        if local and n > LOCAL_K:
            from scipy.spatial import cKDTree

            _, _, vt = np.linalg.svd(fz[:: max(1, n // LOCAL_SVD_FRAMES)], full_matrices=False)
            directions = np.ascontiguousarray(vt[:LOCAL_DIMS].T)
            residual = (y - (fz @ w + my)).astype(np.float32)
            tree = cKDTree(fz @ directions)
            correction = _LocalCorrection(
                directions,
                tree,
                residual,
                LOCAL_K,
                LOCAL_WEIGHT,
                inputs=fz,
                targets=y,
                takes=np.repeat(np.arange(len(canon_obs)), [len(c) for c in canon_obs]),
            )
            sample = residual[::every].astype(np.float64)
        else:
            sample = y[::every] - (fz[::every] @ w + my)
        spread = np.sqrt(np.mean(np.sum(sample.reshape(len(sample), len(pred), 3) ** 2, axis=2), 0))
        model = Conditional(
            obs,
            pred,
            ref_obs,
            float(np.median(sizes)),
            mu,
            sd,
            my,
            w,
            win,
            correction,
            tilt,
            axis,
            by_skeleton,
            perm is not None,
            hsmooth,
            spread,
        )
        self._cache[key] = model
        return model

    def mirror_permutation(self) -> list[int] | None:
        """The point each point becomes in the body's mirror image, or None when unknown.

        Left and right are told by name (``l``/``r``, ``L``/``R``, ``left``/``right`` prefixes
        of otherwise equal names: CMU ``lfemur``/``rfemur``, marker sets' ``LASI``/``RASI``).
        None when no pair is found, or when a point without a partner is off the body's
        mid-plane in the mean pose (a lone lateral marker: mirrored, it would sit on the
        wrong side).
        """
        names = self.point_names
        perm = list(range(len(names)))
        left: list[int] = []
        for i, name in enumerate(names):
            for a, b in _MIRROR_PREFIXES:
                if name.startswith(a) and b + name[len(a) :] in names:
                    perm[i] = names.index(b + name[len(a) :])
                    if (a, b) in _MIRROR_PREFIXES[::2]:
                        left.append(i)
                    break
        if not left or any(perm[perm[i]] != i for i in range(len(names))):
            return None
        ref = self.reference - self.reference.mean(axis=0)
        lateral = np.mean([ref[i, :2] - ref[perm[i], :2] for i in left], axis=0)
        norm = float(np.linalg.norm(lateral))
        if norm <= 0:
            return None
        side = ref[:, :2] @ (lateral / norm)
        lone = [i for i in range(len(names)) if perm[i] == i]
        if any(abs(side[i]) > MIRROR_MIDPLANE for i in lone):
            return None
        return perm

    def pose_basis(self) -> tuple[Array, Array]:
        """The mean pose ``(3P,)`` and the principal directions ``(k, 3P)``."""
        return self.reference.reshape(-1), self.components

    # ------------------------------------------------------------------ file
    def save(self, path: str | Path) -> Path:
        """Write the prior as one NPZ (arrays + JSON metadata, no pickled objects), atomically."""
        from .io.atomic import atomic_path

        meta = {
            "format": FORMAT,
            "version": VERSION,
            "point_names": self.point_names,
            "edges": [list(e) for e in self.edges],
            "sources": self.sources,
            "up": "z (canonical)",
            "frame_rate": self.frame_rate,
        }
        out = Path(path)
        if out.suffix.lower() not in PRIOR_EXTENSIONS:
            raise OutputError(
                f"{out}: a prior is written as {' or '.join(PRIOR_EXTENSIONS)}, not"
                f" '{out.suffix or 'no extension'}'"
            )
        with atomic_path(out) as tmp, open(tmp, "wb") as fh:
            np.savez(
                fh,
                meta=np.array(json.dumps(meta)),
                frames=self.frames,
                take_start=self.take_start,
                reference=self.reference,
                components=self.components,
                singular_values=self.singular_values,
                bone_ratio=self.bone_ratio,
            )
        return out

    @classmethod
    def load(cls, path: str | Path) -> Prior:
        """Read a prior written by :meth:`save`.

        Raises
        ------
        FormatError
            Not an NPZ, pickled content, a missing or inconsistent array, wrong metadata.
        """
        p = Path(path)
        if not p.exists():
            raise InputError(f"{p}: no such file")
        if p.is_dir():
            raise InputError(f"{p}: is a folder, not a prior file")
        if not _npy_or_npz(p) or not zipfile.is_zipfile(p):
            raise FormatError(
                p,
                "not a rankfill prior (not an NPZ file, or one cut short; write one with "
                "rankfill prior build)",
            )
        # Only the prior's own arrays are decompressed, after their declared sizes are checked
        # against the memory limit.
        arrays = load_arrays(p, _PRIOR_KEYS)
        need = ("meta", "frames", "take_start", "reference", "components", "singular_values")
        missing = [k for k in need if k not in arrays]
        if missing:
            raise FormatError(p, f"not a rankfill prior: missing {', '.join(missing)}")
        try:
            meta = json.loads(str(arrays["meta"]))
        except (ValueError, TypeError) as exc:
            raise FormatError(p, f"prior metadata is not JSON: {exc}") from None
        except RecursionError:
            raise FormatError(p, "prior metadata is not JSON: nested too deeply") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise FormatError(p, "not a rankfill prior (no 'rankfill-prior' metadata)")
        version = meta.get("version")
        if type(version) is not int or version != VERSION:  # True == 1 in Python
            raise FormatError(p, f"prior version {version!r}; this rankfill reads 1")
        names = meta.get("point_names")
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise FormatError(p, "prior point_names must be a list of strings")
        n = len(names)
        frames = arrays["frames"]
        ts = arrays["take_start"]
        ref = arrays["reference"]
        comp = arrays["components"]
        sv = arrays["singular_values"]
        ratio = arrays.get("bone_ratio", np.zeros(0))
        edges_raw = meta.get("edges", [])
        rate = meta.get("frame_rate")  # absent in priors written before it was stored
        if rate is not None and (
            isinstance(rate, bool)
            or not isinstance(rate, int | float)
            or not MIN_FRAME_RATE <= rate <= MAX_FRAME_RATE
        ):
            raise FormatError(
                p, f"bad prior: frame_rate must be {MIN_FRAME_RATE:g} to {MAX_FRAME_RATE:g} Hz"
            )
        rate = None if rate is None else float(rate)
        sources = meta.get("sources", [])
        if not isinstance(sources, list) or not all(isinstance(x, str) for x in sources):
            raise FormatError(p, "bad prior: sources must be a list of strings")
        checks = [
            (frames.ndim == 3 and frames.shape[1:] == (n, 3), "frames must be (N, points, 3)"),
            (np.issubdtype(frames.dtype, np.floating), "frames must be floating point"),
            (ts.ndim == 1 and ts.size >= 2 and np.issubdtype(ts.dtype, np.integer), "take_start"),
            (len(frames) >= 2, "the library needs 2 frames or more (Prior.build's least)"),
            (ref.shape == (n, 3), "reference must be (points, 3)"),
            (
                comp.ndim == 2 and comp.shape[0] >= 1 and comp.shape[1] == 3 * n,
                "components must be (k >= 1, 3 points)",
            ),
            (sv.shape == (comp.shape[0],), "singular_values must match components"),
            (isinstance(edges_raw, list), "edges must be a list"),
        ]
        for ok, what in checks:
            if not ok:
                raise FormatError(p, f"bad prior: {what}")
        if ts[0] != 0 or ts[-1] != len(frames) or (np.diff(ts) < 1).any():
            raise FormatError(p, "bad prior: take_start must rise from 0 to the number of frames")
        # Library poses are kept in float32: a value finite in float64 may not be in float32.
        with np.errstate(over="ignore", invalid="ignore"):
            frames = frames.astype(np.float32)
        if not all(np.isfinite(a).all() for a in (frames, ref, comp, sv, ratio)):
            raise FormatError(p, "bad prior: non-finite values (or beyond float32's range)")
        try:
            edges = [(int(a), int(b)) for a, b in edges_raw]
        except (TypeError, ValueError):
            raise FormatError(p, "bad prior: edges must be pairs of point indices") from None
        if any(not (0 <= a < n and 0 <= b < n) or a == b for a, b in edges) or (
            edges and ratio.shape != (len(edges),)
        ):
            raise FormatError(p, "bad prior: edges or bone_ratio do not match the points")
        if not np.ptp(ref, axis=0).any():
            raise FormatError(p, "bad prior: the reference pose puts every point in one place")
        if (ratio < 0).any():
            # Zero is a length: CMU's BVH joins some joints by offsets of 0 (hips, shoulders).
            raise FormatError(p, "bad prior: bone_ratio must be >= 0 (segment lengths)")
        if len(set(names)) != n:
            twice = sorted({x for x in names if names.count(x) > 1})
            raise FormatError(p, f"bad prior: point name(s) {', '.join(map(repr, twice))} twice")
        return cls(
            point_names=names,
            frames=frames,
            take_start=ts.astype(np.int64),
            reference=ref.astype(np.float64),
            components=comp.astype(np.float64),
            singular_values=sv.astype(np.float64),
            edges=edges,
            bone_ratio=ratio.astype(np.float64),
            sources=list(sources),
            frame_rate=rate,
        )

    def summary(self) -> dict[str, Any]:
        """JSON-friendly description."""
        return {
            "n_points": self.n_points,
            "n_frames": len(self.frames),
            "n_takes": int(len(self.take_start) - 1),
            "n_components": len(self.components),
            "n_edges": len(self.edges),
            "point_names": self.point_names,
        }


def _shared_skeleton(motions: Sequence[Motion], names: list[str]) -> list[tuple[int, int]] | None:
    """Segments (by name) that every take's skeleton has, in prior indices; None without."""
    common: set[tuple[str, str]] | None = None
    for m in motions:
        if m.skeleton is None:
            return None
        pairs = {
            (m.point_names[a], m.point_names[b])
            for a, b in m.skeleton.edges
            if m.point_names[a] in names and m.point_names[b] in names
        }
        common = pairs if common is None else common & pairs
    if not common:
        return None
    first = motions[0]
    assert first.skeleton is not None
    order = [
        (first.point_names[a], first.point_names[b])
        for a, b in first.skeleton.edges
        if (first.point_names[a], first.point_names[b]) in common
    ]
    return [(names.index(a), names.index(b)) for a, b in order]


def mirror_frames(x: Array, perm: Sequence[int]) -> Array:
    """The mirror image of z-up frames ``(F, P, 3)``: reflected in a vertical plane (y -> -y),
    each point taking its partner's place (``perm``, :meth:`Prior.mirror_permutation`)."""
    out = np.array(x[:, list(perm)], dtype=np.float64)
    out[..., 1] *= -1
    return out


def tilt_axis(reference: Array, observed: Sequence[int]) -> tuple[int, int] | None:
    """The observed points that give a body's own up axis, as positions in ``observed``.

    Low: the observed point nearest the mean pose's centroid (a CMU root, a pelvis marker);
    high: the highest observed point (the head). None when that pair is not mostly vertical in
    the mean pose (more than 35 degrees off), where leaning toward it would tilt the frame
    for no body reason.
    """
    obs = list(observed)
    ref = reference - reference.mean(axis=0)
    low = int(np.argmin(np.linalg.norm(ref[obs], axis=1)))
    high = int(np.argmax(ref[obs, 2]))
    d = ref[obs[high]] - ref[obs[low]]
    length = float(np.linalg.norm(d))
    if low == high or length <= 0 or d[2] < np.cos(np.radians(35.0)) * length:
        return None
    return low, high


def skeleton_lengths(motion: Motion, prior: Prior) -> Array | None:
    """The motion's bone lengths of the prior's segments (matched by point names), in the
    prior's segment order; None when the motion lacks the length of any of them."""
    skel = motion.skeleton
    if not prior.edges or skel is None or skel.lengths is None:
        return None
    names = motion.point_names
    by_name = {
        (names[a], names[b]): length
        for (a, b), length in zip(skel.edges, skel.lengths, strict=True)
    }
    out = []
    for a, b in prior.edges:
        na, nb = prior.point_names[a], prior.point_names[b]
        length = by_name.get((na, nb), by_name.get((nb, na)))
        if length is None or not np.isfinite(length) or length <= 0:
            return None
        out.append(float(length))
    return np.asarray(out)


def skeleton_size(motion: Motion, prior: Prior) -> float | None:
    """Sum of the motion's bone lengths over the prior's segments (matched by point names).

    The body size of :meth:`Prior.conditional` with ``skeleton_size``: it does not change with
    the pose or the take, unlike the spread of a few kept joints. None when the motion has no
    skeleton lengths for every one of the prior's segments.
    """
    lengths = skeleton_lengths(motion, prior)
    return None if lengths is None else float(lengths.sum())


def _tree_order(edges: Sequence[tuple[int, int]]) -> list[int] | None:
    """Indices of ``edges`` (parent, child) with every parent placed before its children;
    None when they are not a forest (a point with two parents, or a cycle)."""
    children = [b for _, b in edges]
    if len(set(children)) != len(children):
        return None
    by_child = {b: k for k, (_, b) in enumerate(edges)}
    order: list[int] = []
    placed: set[int] = set()

    def place(k: int, depth: int) -> bool:
        if k in placed:
            return True
        if depth > len(edges):
            return False  # a cycle
        parent = edges[k][0]
        if parent in by_child and not place(by_child[parent], depth + 1):
            return False
        placed.add(k)
        order.append(k)
        return True

    return order if all(place(k, 0) for k in range(len(edges))) else None


def retarget(x: Array, edges: Sequence[tuple[int, int]], shape: Array) -> Array:
    """Frames ``(F, P, 3)`` of one body rebuilt with another body's proportions.

    Every segment keeps its direction in every frame and gets the length ``shape[k]`` (the
    other body's bone lengths, any scale) scaled so that the sum of the segments is this
    take's own (median over frames); each forest root stays where it is, and the points
    below it are placed down the chain. ``edges`` must be a forest (parent, child).
    """
    return _retargeted(x, edges, shape)[0]


def _retargeted(x: Array, edges: Sequence[tuple[int, int]], shape: Array) -> tuple[Array, float]:
    """:func:`retarget`'s frames and the take's own size, the sum of its median segment
    lengths, which the rebuilt segments are scaled to sum to (each of zero length stays so)."""
    order = _tree_order(edges)
    if order is None:
        raise InputError("retarget needs segments that form a tree")
    ends = np.asarray(edges, dtype=np.intp).reshape(-1, 2)
    # points first (each point's frames one contiguous block): a library is retargeted take
    # by take at query time, thousands of small steps
    pts = np.array(np.moveaxis(np.asarray(x, dtype=np.float64), 1, 0), order="C")
    seg = pts[ends[:, 1]] - pts[ends[:, 0]]
    length = np.sqrt(np.einsum("kfi,kfi->kf", seg, seg))
    target = np.asarray(shape, dtype=np.float64)
    total = float(np.median(length, axis=1).sum())
    target = target / target.sum() * total
    unit = seg / np.maximum(length, 1e-12)[..., None]
    for k in order:
        a, b = edges[k]
        pts[b] = pts[a] + unit[k] * target[k]
    return np.ascontiguousarray(np.moveaxis(pts, 0, 1)), total


def prior_skeleton(prior: Prior, size: float) -> Skeleton | None:
    """The prior's segments with rest lengths for a body of ``size``; None without segments."""
    if not prior.edges:
        return None
    return Skeleton(list(prior.edges), [float(r * size) for r in prior.bone_ratio])


def check_prior(what: str, prior: object, *, required: bool) -> None:
    """Refuse, by name, a ``prior`` that is not a :class:`Prior` (a path is read with
    :meth:`Prior.load`); None passes unless ``required``."""
    if (prior is not None or required) and not isinstance(prior, Prior):
        raise InputError(
            f"{what}: prior must be a rankfill.Prior (rankfill.Prior.load(path)), got "
            f"{type(prior).__name__}"
        )


# ---------------------------------------------------------------------------- fill
@single_blas_thread
def fill_with_prior(motion: Motion, prior: Prior, *, max_patterns: int = 32) -> Motion:
    """Fill the points of ``motion`` missing for the whole take from ``prior``.

    In every frame the points the frame observes (those the prior knows) condition a ridge
    regression learned from the library (:meth:`Prior.conditional`), which places the points
    never observed in the take (:func:`conditional_positions`). Observed samples are never
    changed; the filled ones are flagged in ``filled``.

    Parameters
    ----------
    motion
        A take whose point names overlap the prior's.
    prior
        The library prior.
    max_patterns
        Observation patterns fitted at most (each is one small regression).

    Returns
    -------
    Motion
        A copy with the whole-take-missing points filled where the frame observes at least 3
        points of the prior.
    """
    known = [i for i, n in enumerate(motion.point_names) if n in prior.point_names]
    miss = motion.missing
    never = [i for i in known if miss[:, i].all()]
    out = motion.copy()
    if not never:
        return out
    if sum(not miss[:, i].all() for i in known) < 3:
        raise InputError("the take observes fewer than 3 of the prior's points; nothing to go on")
    want = np.zeros(miss.shape, dtype=bool)
    want[:, never] = True
    placed = conditional_positions(
        motion.positions, motion.point_names, prior, want, up_axis(motion), max_patterns
    )
    got = want & np.isfinite(placed).all(axis=2)
    positions = out.positions.copy()
    positions[got] = placed[got]
    filled = out.filled | got
    has_own = motion.skeleton is not None and bool(motion.skeleton.edges)
    skeleton = motion.skeleton if has_own else take_segments(motion, prior)
    if skeleton is not None:
        # A regression places a bent limb's middle joint off its segments (measured: knees 35-170
        # mm off, elbows 2-9 mm); the segment lengths put it back on the sphere pair. A take
        # without a skeleton (a TRC or C3D of the same joints) gets the prior's segments.
        from .constraints import project_bone_lengths

        new_only = filled & ~motion.filled
        project_bone_lengths(positions, new_only, skeleton)
    return out.replace(positions=positions, filled=filled)


def take_segments(motion: Motion, prior: Prior) -> Skeleton | None:
    """The prior's segments on ``motion``'s points (matched by name), with this body's lengths.

    A segment whose two ends the take sees together gets its measured length (the median over
    those frames); another gets the prior's length ratio times the body's size, the median of
    measured length over ratio of the first kind. None when the take sees no segment's ends.
    """
    where = {n: i for i, n in enumerate(motion.point_names)}
    edges: list[tuple[int, int]] = []
    ratios: list[float] = []
    for (a, b), r in zip(prior.edges, prior.bone_ratio, strict=True):
        na, nb = prior.point_names[a], prior.point_names[b]
        if na in where and nb in where:
            edges.append((where[na], where[nb]))
            ratios.append(float(r))
    if not edges:
        return None
    from .constraints import rest_lengths

    measured = rest_lengths(motion.positions, ~motion.missing, Skeleton(edges))
    ratio = np.asarray(ratios)
    both = np.isfinite(measured) & (ratio > 0)
    if not both.any():
        return None
    size = float(np.median(measured[both] / ratio[both]))
    guessed = ~np.isfinite(measured)
    lengths = np.where(guessed, ratio * size, measured)
    # Two segments joined at a point must reach across the widest span the take shows between
    # their other ends (a straight knee between hip and ankle); guessed lengths too short for
    # it would leave no place for the point, and the projection would stretch the segments.
    for k1 in range(len(edges)):
        for k2 in range(k1 + 1, len(edges)):
            if not (guessed[k1] or guessed[k2]):
                continue
            shared = set(edges[k1]) & set(edges[k2])
            if len(shared) != 1:
                continue
            (x,) = shared
            u = edges[k1][0] if edges[k1][1] == x else edges[k1][1]
            v = edges[k2][0] if edges[k2][1] == x else edges[k2][1]
            d = np.linalg.norm(motion.positions[:, u] - motion.positions[:, v], axis=1)
            d = d[np.isfinite(d)]
            need = float(d.max()) if d.size else 0.0
            have = lengths[k1] + lengths[k2]
            if need > have > 0:
                fixed = sum(lengths[k] for k in (k1, k2) if not guessed[k])
                free = have - fixed
                if free > 0:
                    for k in (k1, k2):
                        if guessed[k]:
                            lengths[k] *= (need - fixed) / free
    return Skeleton(edges, [float(v) for v in lengths])


def conditional_positions(
    positions: Array,
    names: Sequence[str],
    prior: Prior,
    want: NDArray[np.bool_],
    up: int,
    max_patterns: int = 32,
) -> Array:
    """The prior's placement of the ``want`` samples of ``positions`` (``(F, P, 3)``, NaN
    where missing; ``want`` is ``(F, P)``), NaN elsewhere.

    In each frame the points the prior knows that are observed and not wanted condition the
    prior's ridge regression (:meth:`Prior.conditional`), which places the wanted ones. Frames
    are grouped by which points condition them; patterns seen in few frames (beyond the
    ``max_patterns`` most frequent) use the largest of those they contain, and frames with fewer
    than 3 conditioning points get nothing. ``up`` is the vertical axis (:func:`up_axis`).
    """
    out = np.full(positions.shape, np.nan)
    known = [i for i, n in enumerate(names) if n in prior.point_names]
    targets = [i for i in known if want[:, i].any()]
    if not targets:
        return out
    pidx = {i: prior.point_names.index(names[i]) for i in known}
    pos = to_z_up(positions, up)
    obs_mask = np.isfinite(pos[:, known]).all(axis=2) & ~want[:, known]  # (F, K)
    rows = np.flatnonzero(want[:, targets].any(axis=1))
    patterns, inverse, counts = np.unique(
        obs_mask[rows], axis=0, return_inverse=True, return_counts=True
    )
    inverse = inverse.reshape(-1)
    order = np.argsort(-counts)
    frequent = [int(k) for k in order[:max_patterns] if patterns[k].sum() >= 3]
    z_out = np.full(pos.shape, np.nan)
    for k in range(len(patterns)):
        frames = rows[inverse == k]
        pat = patterns[k]
        if k not in frequent:
            # the frequent pattern with the most points inside this one
            best = max(
                frequent,
                key=lambda q: (
                    int((patterns[q] & pat).sum()) if not (patterns[q] & ~pat).any() else -1
                ),
                default=None,
            )
            if best is None or (patterns[best] & ~pat).any():
                continue
            pat = patterns[best]
        obs = [known[j] for j in np.flatnonzero(pat)]
        if len(obs) < 3:
            continue
        model = prior.conditional([pidx[i] for i in obs])
        got, _ = model.predict(_ordered(pos[frames][:, obs], obs, pidx))
        for i in targets:
            if pidx[i] in model.predicted:
                rows_i = frames[want[frames, i]]
                sel = want[frames, i]
                z_out[rows_i, i] = got[sel, model.predicted.index(pidx[i])]
    out[...] = from_z_up(z_out, up)
    return out


def _ordered(x: Array, obs: list[int], pidx: dict[int, int]) -> Array:
    """Observed columns in the prior's (sorted) index order, as :class:`Conditional` expects."""
    order = np.argsort([pidx[i] for i in obs])
    return x[:, order]


def _npy_or_npz(path: Path) -> bool:
    """Whether ``path`` starts as an NPZ (a zip) or an NPY file does."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(6)
    except OSError:
        return False
    return head.startswith(b"PK\x03\x04") or head.startswith(b"\x93NUMPY")
