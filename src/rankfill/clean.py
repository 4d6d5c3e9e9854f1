"""Spikes and label swaps: find them, repair them, say what was done (:func:`clean`).

Real marker data has, besides jitter, two kinds of gross error:

- **spikes**: a marker is tens of mm off for a few frames (a ghost reflection, a wrong
  reconstruction). Found as a jump away and a jump back in the marker's steps, measured against
  their running median (plain, and detrended by the steps' local slope for fast turning
  movement), in the marker's own trajectory and in its offsets to its rigid neighbours
  (whichever shows the least: movement shared with the segment is no spike). Spikes become
  gaps, filled by :func:`rankfill.fill`.
- **label swaps**: two nearby markers exchange identities for a stretch of frames. Crossing
  two labels leaves the pair's mean in place and turns their difference ``d = a - b`` into
  ``-d``: at each end of the stretch ``d`` jumps to minus its extrapolation from the frames
  before (and after). Such boundaries are found for every pair of markers that come within
  ``max_distance_mm`` of each other, paired (on, off) within ``max_swap_seconds``, checked
  against the markers' distances to their rigid neighbours, and the stretch between them is
  swapped back.

:func:`clean` runs detect -> repair -> fill (-> optional :func:`rankfill.denoise`) and returns a
new Motion whose ``report`` is a :class:`CleanReport` listing each event with its points and its
first and last frame in the file's own numbering (``motion.first_frame``).
"""

from __future__ import annotations

import itertools
import math
import numbers
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError
from .motion import Motion, find_gaps
from .units import conversion_factor

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: Frames of the running median of velocity the jumps are measured against.
JUMP_MEDIAN_FRAMES = 7
#: A jump is large when it exceeds this many times its point's median jump (and the floor).
SPIKE_SCALE_FACTOR = 8.0
#: The jump back must cancel the jump away to within this share of their size.
SPIKE_RETURN = 0.5
#: Between the two jumps the point moves smoothly: no jump above this share of theirs.
SPIKE_INNER = 0.7
#: ... and at least this many mm (jitter and fast movement stay below it).
DEFAULT_SPIKE_MM = 10.0
#: Spikes found only against the detrended median must exceed this many times ``spike_mm``.
TREND_FLOOR = 2.0
#: Frames of the running median of the detrended jumps' sizes a spike must stand out from.
LOCAL_SCALE_FRAMES = 31
#: Frames around a large jump over which the offsets to rigid neighbours are looked at.
RELATIVE_MARGIN = 16
#: Longest spike in frames; a longer excursion is not a spike (and is left alone).
MAX_SPIKE_FRAMES = 5
#: Validation rounds of the fill of the spikes' samples (:func:`rankfill.fill`'s default):
#: without them `auto` fills without choosing per gap, and the repaired spikes ended up to 1.4
#: times the error of the same samples filled as known gaps (135_02); on a 40 x 10 000-frame
#: take `clean` takes 4.5 s with them, 1.8 s without (docs/denoise.md).
SPIKE_FILL_ROUNDS = 2
#: Rigid neighbours whose offsets a spike's offset is compared with.
RIGID_NEIGHBOURS = 3
#: Distances computed at a time (frames x points x points) when ranking rigid neighbours.
NEIGHBOUR_CHUNK = 4_000_000
#: A swap contradicted by its neighbours' distances by less than this share of the two
#: markers' distance is still repaired.
SWAP_NEIGHBOUR_TOLERANCE = 0.25
#: Pairs of markers that come closer than this are swap candidates.
DEFAULT_SWAP_DISTANCE_MM = 150.0
#: Smallest jump at a swap boundary that is acted on (mm).
DEFAULT_SWAP_JUMP_MM = 8.0
#: At a swap's boundary each marker jumps by at least this share of the pair's distance.
SWAP_BOTH_JUMP = 0.25
#: Passes of the neighbour check over the candidate swaps (each on the swaps found so far
#: undone).
MAX_SWAP_PASSES = 4
#: A stretch with one boundary seen (against a gap or an end of the take) is a swap only when
#: crossing its labels brings the misfit to one of its rigid neighbours below this share, and
#: by :data:`EDGE_SWAP_SHARE` of the pair's distance.
EDGE_SWAP_GAIN = 0.5
EDGE_SWAP_SHARE = 0.1
#: Searches for swaps: the second looks again at the pairs of the points the first repaired.
SWAP_ROUNDS = 2
#: Longest swap repaired (seconds).
DEFAULT_MAX_SWAP_SECONDS = 2.5
#: A spike whose fill lands this close to the samples it replaced (a share of the spike's
#: size) is not confirmed: the rest of the body, which the fill follows, says they were where
#: the marker was (a foot turning fast, virtual points of one segment). Given back, no event.
SPIKE_CONFIRM = 0.35
#: At most this many frames at either end of a take can be a reference pose (CMU's BVH
#: conversions start with one T-pose frame, 640-720 mm from the first frame of motion).
MAX_REFERENCE_FRAMES = 5
#: A reference pose is a step between two frames that most points make at this many times their
#: median step at 120 Hz (and by more than the spike threshold): no movement does that,
#: whole-body. At a lower rate a frame's median step is longer, so the factor is scaled by the
#: rate over 120 Hz (CMU 07_01's BVH at 60 Hz: its T-pose was taken for 7 spikes and moved by
#: up to 142 mm), down to REFERENCE_MIN_FACTOR.
REFERENCE_STEP_FACTOR = 20.0
REFERENCE_MIN_FACTOR = 5.0


@dataclass
class CleanEvent:
    """One spike or swap found by :func:`clean`.

    ``first_frame`` and ``last_frame`` (inclusive) are in the file's numbering
    (``motion.first_frame`` + array index); ``size_mm`` is a spike's largest offset from its
    prediction, or the jump at a swap's boundary. ``point_indices`` are the points' columns in
    the motion: real files repeat labels (two ``RKNE`` in c3d.org's sample21), and a name alone
    would not say which.
    """

    kind: str
    points: list[str]
    first_frame: int
    last_frame: int
    size_mm: float
    action: str
    point_indices: list[int] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "kind": self.kind,
            "points": self.points,
            "point_indices": self.point_indices,
            "first_frame": self.first_frame,
            "last_frame": self.last_frame,
            "n_frames": self.last_frame - self.first_frame + 1,
            "size_mm": self.size_mm,
            "action": self.action,
        }


@dataclass
class CleanReport:
    """What :func:`clean` did (``motion.report`` of its result).

    Attributes
    ----------
    events
        Every spike and swap found and repaired (:class:`CleanEvent`, in the file's frames).
    spike_samples, swapped_samples
        Samples removed as spikes, and samples whose labels were swapped back.
    filled_samples
        Samples filled where spikes were removed.
    fill, denoise
        The :func:`rankfill.fill` and :func:`rankfill.denoise` reports (``as_dict()``), or
        None when not run.
    seconds
        Wall time.
    reference_frames
        Frames (the file's numbering) at the start or end holding a reference pose (a T-pose),
        left as they are and not searched.
    unconfirmed_spikes
        Spikes found but not confirmed by their fill, left as they were.
    n_spikes, n_swaps
        Numbers of spike and swap events (properties).
    """

    events: list[CleanEvent] = field(default_factory=list)
    spike_samples: int = 0
    swapped_samples: int = 0
    filled_samples: int = 0
    fill: dict[str, Any] | None = None
    denoise: dict[str, Any] | None = None
    seconds: float = 0.0
    #: Frames (the file's numbering) at the start or end that hold a reference pose (a T-pose
    #: before the motion, :func:`reference_frames`): left as they are, not searched.
    reference_frames: list[int] = field(default_factory=list)
    #: Spikes found but not confirmed by their fill (:data:`SPIKE_CONFIRM`): left as they were.
    unconfirmed_spikes: int = 0

    @property
    def n_spikes(self) -> int:
        """Number of spike events."""
        return sum(e.kind == "spike" for e in self.events)

    @property
    def n_swaps(self) -> int:
        """Number of swap events."""
        return sum(e.kind == "swap" for e in self.events)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "n_spikes": self.n_spikes,
            "n_swaps": self.n_swaps,
            "spike_samples": self.spike_samples,
            "swapped_samples": self.swapped_samples,
            "filled_samples": self.filled_samples,
            "events": [e.as_dict() for e in self.events],
            "fill": self.fill,
            "denoise": self.denoise,
            "seconds": self.seconds,
            "reference_frames": self.reference_frames,
            "unconfirmed_spikes": self.unconfirmed_spikes,
        }


# ---------------------------------------------------------------------- spikes
def _interp_gaps(positions: Array) -> Array:
    """Each coordinate linearly interpolated over its gaps (ends held), for the detectors only."""
    out = positions.copy()
    n = positions.shape[0]
    t = np.arange(n)
    miss = np.isnan(positions[:, :, 0])
    for p in np.flatnonzero(miss.any(axis=0) & ~miss.all(axis=0)):
        ok = ~miss[:, p]
        for c in range(3):
            out[:, p, c] = np.interp(t, t[ok], positions[ok, p, c])
    return out


def _jumps(x: Array, miss: Mask, trend: bool = False, ends: bool = True) -> Array:
    """:func:`velocity_jumps` of trajectories ``x`` (frames first, coordinates last); with
    ``trend``, against the running median of the steps detrended by their local slope.
    ``ends=False``: the steps near the first and last frames against the plain running median
    (``x`` a window of a take, whose frames of interest lie away from its ends)."""
    out = np.zeros(x.shape)
    if x.shape[0] < 3:
        return out
    v = np.diff(x, axis=0)
    half = JUMP_MEDIAN_FRAMES // 2
    if trend:
        # The steps' local slope from steps 2k frames apart around t (k = 1, 2, 3): a spike's
        # two steps corrupt at most one of them, and the median of three drops it. A
        # coordinate whose velocity turns by more than a spike's share of it each frame (a
        # golf club, 200 mm a frame) keeps its steps monotone through the spike, and the
        # plain median takes the spike in.
        n = v.shape[0]
        offsets = np.arange(-half, half + 1)
        idx = np.clip(np.arange(n)[:, None] + offsets[None, :], 0, n - 1)
        win = np.moveaxis(v[idx], 1, -1)  # (steps, ..., window)
        s1, s2, s3 = ((win[..., half + k] - win[..., half - k]) / (2 * k) for k in (1, 2, 3))
        slope = np.maximum(np.minimum(s1, s2), np.minimum(np.maximum(s1, s2), s3))
        med = np.partition(win - offsets * slope[..., None], half, axis=-1)[..., half]
    else:
        from scipy.ndimage import median_filter

        med = median_filter(v, size=(JUMP_MEDIAN_FRAMES,) + (1,) * (x.ndim - 1), mode="nearest")
        # Near the ends the running median repeated the first step (mode "nearest"), which
        # made a spike on a take's second frame its own median, unseen. There the steps are
        # predicted by a robust line through the first (last) window of steps instead: a
        # spike's two steps do not move it, nor does a marker speeding up from the start.
        n = v.shape[0]
        width = JUMP_MEDIAN_FRAMES
        if ends and n >= width:
            head = _robust_line(v[:width])
            tail = _robust_line(v[n - width :])
            med[:half] = head[:half]
            med[n - half :] = tail[width - half :]
    out[1:] = v - med
    out[1:][miss[1:] | miss[:-1]] = np.nan
    return out


def _robust_line(steps: Array) -> Array:
    """The Theil-Sen line through ``steps`` (frames first), evaluated at each of its frames:
    the median of the pairwise slopes, and the median offset from it."""
    k = steps.shape[0]
    i, j = np.triu_indices(k, 1)
    shape = (-1,) + (1,) * (steps.ndim - 1)
    slopes = (steps[j] - steps[i]) / (j - i).reshape(shape).astype(np.float64)
    slope = np.median(slopes, axis=0)
    t = np.arange(k, dtype=np.float64).reshape(shape)
    offset = np.median(steps - slope * t, axis=0)
    return np.asarray(offset + slope * t)


def velocity_jumps(motion: Motion) -> Array:
    """``(n_frames, n_points, 3)``: at frame ``t``, the step ``x_t - x_{t-1}`` minus the running
    median of the steps over :data:`JUMP_MEDIAN_FRAMES` frames (NaN where either sample is
    missing; 0 at frame 0).

    The running median follows any smooth change of velocity (it is exact on a monotone run of
    steps), and ignores the two opposite steps a spike makes, which stand out here.
    """
    return _jumps(_interp_gaps(motion.positions), motion.missing)


def _span_jumps(x: Array, miss: Mask, spans: list[tuple[int, int]], trend: bool) -> Array:
    """:func:`_jumps` of ``x`` over the frames of ``spans`` only, in one call on the spans put
    end to end: ``(n_frames, ...)``, NaN outside the spans and within reach of the joins."""
    n = x.shape[0]
    idx = np.concatenate([np.arange(a, b) for a, b in spans])
    got = _jumps(x[idx], miss[idx], trend)
    # A step's running median reaches 2 * half steps either side: near a join it mixes spans.
    reach = 2 * (JUMP_MEDIAN_FRAMES // 2) + 2
    start = 0
    for a, b in spans:
        if a > 0:
            got[start : start + reach] = np.nan
        if b < n:
            got[start + b - a - reach : start + b - a] = np.nan
        start += b - a
    out = np.full(x.shape, np.nan)
    out[idx] = got
    return out


def relative_jumps(
    motion: Motion,
    neighbours: list[list[int]] | None = None,
    *,
    trend: bool = False,
    above: float | None = None,
    frames: Mask | None = None,
) -> Array:
    """:func:`velocity_jumps` of each point, taken at each frame from whichever is smallest of
    its own trajectory's and of its offsets to its rigid neighbours (``x_p - x_q``).

    A spike moves a point away from everything, so it is as large in all of them. Movement the
    point shares with its segment (a golf club at 200 mm a frame, whose per-coordinate
    velocity turns faster than a running median follows) vanishes in the offsets to the
    segment's other markers; a spike on a neighbour shows in one offset only, and the point's
    own trajectory does not have it. ``trend`` detrends the running median (see
    :func:`detect_spikes`). With ``above`` (motion units), the offsets are only looked at
    within :data:`RELATIVE_MARGIN` frames of a frame where some point's own jump exceeds it
    (elsewhere the smallest is below it anyway, and the own jump is returned): on a long take
    a small share of the frames. With ``frames`` (a mask over frames) and no ``above``, only
    the frames within :data:`RELATIVE_MARGIN` of those are computed, the others are NaN.
    """
    return _relative_jumps(motion, neighbours, trend, above, frames)[0]


def _relative_jumps(
    motion: Motion,
    neighbours: list[list[int]] | None,
    trend: bool,
    above: float | None,
    frames: Mask | None,
) -> tuple[Array, Array]:
    """:func:`relative_jumps`, and each point's median own jump size (NaN where not computed
    on the whole take): the scale spikes are measured against, the same whichever frames the
    offsets were looked at."""
    if neighbours is None:
        neighbours = rigid_neighbours(motion)
    pos = _interp_gaps(motion.positions)
    miss = motion.missing
    n, n_points = pos.shape[:2]
    scale = np.full(n_points, np.nan)
    if above is None and frames is None:
        best = _jumps(pos, miss, trend)
        best_size = np.nan_to_num(np.linalg.norm(best, axis=2), nan=np.inf)
        for j in range(max((len(nb) for nb in neighbours), default=0)):
            has = np.array([len(nb) > j for nb in neighbours])
            q = np.array([nb[j] if len(nb) > j else p for p, nb in enumerate(neighbours)])
            rel = _jumps(pos - pos[:, q], miss | miss[:, q], trend)
            size = np.nan_to_num(np.linalg.norm(rel, axis=2), nan=np.inf)
            better = (size < best_size) & has[None, :]
            best[better] = rel[better]
            best_size = np.where(better, size, best_size)
        return best, scale
    # Point by point, over the frames near the ones wanted for that point (a spike concerns
    # one point: on a long take with many spikes the others need nothing there).
    if above is None:
        best = np.full(pos.shape, np.nan)
        want = np.repeat(np.asarray(frames, dtype=bool)[:, None], n_points, axis=1)
    else:
        best = _jumps(pos, miss, trend)
        own = np.linalg.norm(best, axis=2)
        with np.errstate(all="ignore"):
            scale = np.nanmedian(own, axis=0)
        want = np.isfinite(own) & (own > above)
        if frames is not None:
            want |= np.asarray(frames, dtype=bool)[:, None]
    for p in np.flatnonzero(want.any(axis=0)):
        need = np.zeros(n, dtype=bool)
        for t in np.flatnonzero(want[:, p]):
            need[max(0, t - RELATIVE_MARGIN) : t + RELATIVE_MARGIN + 1] = True
        spans = find_gaps(need)
        if above is None:
            best[:, p] = _span_jumps(pos[:, p], miss[:, p], spans, trend)
        mine = best[:, p]
        mine_size = np.nan_to_num(np.linalg.norm(mine, axis=1), nan=np.inf)
        for other in neighbours[p]:
            rel = _span_jumps(pos[:, p] - pos[:, other], miss[:, p] | miss[:, other], spans, trend)
            size = np.nan_to_num(np.linalg.norm(rel, axis=1), nan=np.inf)
            better = size < mine_size
            mine[better] = rel[better]
            mine_size = np.where(better, size, mine_size)
    return best, scale


def detect_spikes(
    motion: Motion,
    *,
    threshold_mm: float = DEFAULT_SPIKE_MM,
    max_frames: int = MAX_SPIKE_FRAMES,
    neighbours: list[list[int]] | None = None,
) -> Mask:
    """``(n_frames, n_points)`` True on samples that belong to a spike.

    A spike is a jump away and a jump back: a pair of frames ``a < b``, ``b - a <= max_frames``,
    whose velocity jumps are nearly opposite vectors larger than both ``threshold_mm`` and
    :data:`SPIKE_SCALE_FACTOR` times the point's robust jump scale, with the frames between
    them moving smoothly (small jumps). Samples ``a .. b-1`` are flagged. The jumps are
    :func:`relative_jumps` (movement shared with the point's rigid neighbours does not count),
    against the plain running median of the steps and against the detrended one (fast turning
    movement); a spike found with either is a spike. ``neighbours``:
    :func:`rigid_neighbours` if already known.
    """
    if not _positive(threshold_mm):
        raise InputError(f"the spike threshold must be > 0 mm, got {threshold_mm!r}")
    if max_frames < 1:
        raise InputError(f"max_frames must be >= 1, got {max_frames!r}")
    if neighbours is None:
        neighbours = rigid_neighbours(motion)
    floor = threshold_mm * conversion_factor("mm", motion.units)
    jumps, scale = _relative_jumps(motion, neighbours, False, floor, None)
    pos = _interp_gaps(motion.positions)
    miss = motion.missing

    def in_every_frame(p: int, a: int, b: int, level: float) -> bool:
        # The jumps of a..b measured in one frame of reference each: the point's own
        # trajectory, and its offset to each rigid neighbour.
        lo, hi = max(0, a - RELATIVE_MARGIN), min(pos.shape[0], b + RELATIVE_MARGIN + 1)
        x, seen_not = pos[lo:hi], miss[lo:hi]
        ends = lo == 0 or hi == pos.shape[0]  # a window's own ends are not the take's
        own = _jumps(x[:, p], seen_not[:, p], ends=ends)
        offsets = [
            _jumps(x[:, p] - x[:, q], seen_not[:, p] | seen_not[:, q], ends=ends)
            for q in neighbours[p]
        ]
        # All but one: the neighbour with a spike of its own spoils its offset alone.
        agree = sum(_is_spike(o, a - lo, b - lo, level) for o in offsets)
        return _is_spike(own, a - lo, b - lo, level) and agree >= max(1, len(offsets) - 1)

    out = _spike_runs(
        jumps, scale, floor, max_frames, missing=motion.missing, recheck=in_every_frame
    )
    # The detrended median matters only where a coordinate's steps change by more than a
    # spike's share of them, and a spike's own ends change them by its size: it is only looked
    # at near frames whose second difference exceeds the floor (fast turning movement, or a
    # jump). It extrapolates the steps' slope, which noise and jerky movement (a serve at
    # 50 Hz) make rough, so it only adds spikes clearly above the floor and above the jumps
    # around them.
    turn = np.zeros(pos.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):
        turn[1:-1] = (np.linalg.norm(np.diff(pos, n=2, axis=0), axis=2) > floor).any(axis=1)
    if turn.any():
        detrended = relative_jumps(motion, neighbours, trend=True, frames=turn)
        out |= _spike_runs(detrended, scale, floor * TREND_FLOOR, max_frames, local=True)
    return out


def _spike_runs(
    jumps: Array,
    scale: Array,
    floor: float,
    max_frames: int,
    local: bool = False,
    missing: Mask | None = None,
    recheck: Callable[[int, int, int, float], bool] | None = None,
) -> Mask:
    """The samples of :func:`detect_spikes`'s spikes, found on ``jumps`` against each point's
    jump ``scale``; with ``local``, the jumps must also stand out from their running median
    over :data:`LOCAL_SCALE_FRAMES`. With ``missing``, also the one-sided spikes of
    :func:`_edge_spikes`. ``recheck(point, a, b, level)``: whether two big jumps that do not
    return in ``jumps`` are a spike after all.

    ``jumps`` takes each frame's jump from whichever frame of reference (the point's own
    trajectory, its offset to a rigid neighbour) shows it smallest, and two spikes on
    neighbouring markers, one starting where the other ends, spoil that choice at the frame
    they share: the offset between them mixes both jumps. Such a pair of jumps is a spike when
    it returns in the point's own trajectory and in its offsets to all its neighbours but one
    (movement shared with a segment, which the own trajectory alone would take for a spike,
    cancels in the offsets to it)."""
    size = np.linalg.norm(jumps, axis=2)
    n, n_points = size.shape
    scale = np.where(np.isfinite(scale), scale, 0.0)
    level = np.broadcast_to(np.maximum(floor, SPIKE_SCALE_FACTOR * scale), (n, n_points))
    if local:
        from scipy.ndimage import median_filter

        near = median_filter(np.nan_to_num(size), size=(LOCAL_SCALE_FRAMES, 1), mode="nearest")
        level = np.maximum(level, SPIKE_SCALE_FACTOR * near)
    big = np.nan_to_num(size, nan=0.0) > level
    out = np.zeros((n, n_points), dtype=bool)
    for p in np.flatnonzero(big.any(axis=0)):
        frames = np.flatnonzero(big[:, p])
        used: set[int] = set()
        for a in frames:
            if a in used:
                continue
            ja = jumps[a, p]
            best = None
            for b in frames[(frames > a) & (frames <= a + max_frames)]:
                if b in used:
                    continue
                jb = jumps[b, p]
                back = float(np.linalg.norm(ja + jb))
                if back < SPIKE_RETURN * min(size[a, p], size[b, p]) and (
                    best is None or back < best[1]
                ):
                    best = (int(b), back)
            if best is None and recheck is not None:
                best = next(
                    (
                        (int(b), 0.0)
                        for b in frames[(frames > a) & (frames <= a + max_frames)]
                        if b not in used and recheck(int(p), int(a), int(b), float(level[a, p]))
                    ),
                    None,
                )
                if best is not None:
                    out[a : best[0], p] = True
                    used.update((int(a), best[0]))
                    continue
            if best is None:
                continue
            b = best[0]
            inner = size[a + 1 : b, p]
            if inner.size and np.nanmax(inner) > SPIKE_INNER * min(size[a, p], size[b, p]):
                continue
            out[a:b, p] = True
            used.update((int(a), b))
        if missing is not None:
            # One jump is less evidence than two opposite ones: it must clear twice the level.
            strong = np.flatnonzero(np.nan_to_num(size[:, p]) > TREND_FLOOR * level[:, p])
            _edge_spikes(
                out[:, p], strong, np.nan_to_num(size[:, p]), used, missing[:, p], max_frames
            )
    return out


def _is_spike(jumps: Array, a: int, b: int, level: float) -> bool:
    """Whether ``jumps`` (frames first, one point) at ``a`` and ``b`` are a spike: both above
    ``level``, nearly opposite, and the jumps between them small (as :func:`_spike_runs`)."""
    ja, jb = jumps[a], jumps[b]
    if not (np.isfinite(ja).all() and np.isfinite(jb).all()):
        return False
    sa, sb = float(np.linalg.norm(ja)), float(np.linalg.norm(jb))
    if min(sa, sb) <= level or float(np.linalg.norm(ja + jb)) >= SPIKE_RETURN * min(sa, sb):
        return False
    inner = np.linalg.norm(jumps[a + 1 : b], axis=1)
    return not (inner.size and np.nanmax(inner) > SPIKE_INNER * min(sa, sb))


def _edge_spikes(
    out: Mask,
    strong: NDArray[np.intp],
    size: Array,
    used: set[int],
    missing: Mask,
    max_frames: int,
) -> None:
    """Spikes that touch a gap or an end of the take (``out`` of one point, in place).

    Their jump away (or back) falls where a sample is missing, so only the other one is seen:
    a ``strong`` jump at ``b`` with at most ``max_frames`` observed samples between it and the
    gap (or the take's first frame) before it, moving smoothly (no jump ``size`` there above
    :data:`SPIKE_INNER` of it, as for two-sided spikes), is a spike on those samples, as is a
    strong jump at ``a`` with at most ``max_frames`` smooth samples after it up to a gap or the
    last frame; the largest jumps are taken first. The samples of a marker coming back into view, or
    about to leave it, are where real recordings glitch most; the fill's confirmation
    (:func:`clean`) then keeps those whose fill does not move them.
    """
    n = missing.shape[0]
    seen = ~missing
    for t in sorted((int(t) for t in strong), key=lambda t: -size[t]):
        if t in used or out[t - 1] or out[t] or not (seen[t] and seen[t - 1]):
            continue
        inner = SPIKE_INNER * size[t]
        # Back from a run that starts at a gap (or the first frame) at most max_frames before.
        s = t - 1
        while s > 0 and seen[s - 1] and t - s < max_frames + 1:
            s -= 1
        if (
            (s == 0 or not seen[s - 1])
            and t - s <= max_frames
            and size[s + 1 : t].max(initial=0.0) <= inner
        ):
            out[s:t] = True
            used.add(t)
            continue
        # Away into a run that ends at a gap (or the last frame) at most max_frames after.
        e = t
        while e < n - 1 and seen[e + 1] and e - t < max_frames:
            e += 1
        if (
            (e == n - 1 or not seen[e + 1])
            and e - t < max_frames
            and size[t + 1 : e + 1].max(initial=0.0) <= inner
        ):
            out[t : e + 1] = True
            used.add(t)


def spike_sizes(
    motion: Motion, spikes: Mask, *, neighbours: list[list[int]] | None = None
) -> list[tuple[int, int, int, float]]:
    """Each run of ``spikes`` as ``(point, start, stop, size)``: ``size`` is the mean of the two
    jumps that bound it (the larger of the two kinds of :func:`detect_spikes`), in the
    motion's units. ``neighbours``: :func:`rigid_neighbours` if already known."""
    if neighbours is None:
        neighbours = rigid_neighbours(motion)
    n = spikes.shape[0]
    # The jumps bounding a spike are at its frames and the one after (within the margin).
    ends = np.asarray(spikes.any(axis=1), dtype=bool)
    variants = [relative_jumps(motion, neighbours, trend=t, frames=ends) for t in (False, True)]
    out = []
    for p in np.flatnonzero(spikes.any(axis=0)):
        for a, b in find_gaps(spikes[:, p]):
            sizes = []
            for jumps in variants:
                ja = jumps[a, p]
                jb = jumps[b, p] if b < n else np.full(3, np.nan)
                # A spike against a gap or an end of the take has one jump: it counts twice.
                if not np.isfinite(jb).all():
                    jb = -ja
                if not np.isfinite(ja).all() or a == 0:
                    ja = -jb
                sizes.append(float(np.linalg.norm(ja - jb) / 2))
            out.append((int(p), a, b, float(np.nanmax(sizes))))
    return out


def rigid_neighbours(motion: Motion, k: int = RIGID_NEIGHBOURS) -> list[list[int]]:
    """For each point the ``k`` points whose distance to it varies least over the take (robust
    spread of the distance, relative to nothing: mm of variation), seen together in at least
    half of the frames."""
    pos = motion.positions
    n_frames, n_points = pos.shape[:2]
    step = max(1, n_frames // 500)
    sub = pos[::step]
    spread = np.full((n_points, n_points), np.inf)
    # Rows of points at a time: all pairs at once held (frames, P, P, 3), 3.9 GB for CMU
    # 05_13's 330 markers.
    rows = max(1, NEIGHBOUR_CHUNK // max(1, sub.shape[0] * n_points))
    for first in range(0, n_points, rows):
        block = sub[:, first : first + rows]
        d = np.linalg.norm(block[:, :, None, :] - sub[:, None, :, :], axis=3)  # (f, rows, P)
        seen = np.isfinite(d).mean(axis=0)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            # A pair never seen together is an all-NaN slice (spread inf below), not news.
            warnings.simplefilter("ignore", RuntimeWarning)
            # nanpercentile is several times slower; most takes have no gap in the sample
            pct = np.percentile if seen.min() == 1.0 else np.nanpercentile
            q75, q25 = pct(d, [75, 25], axis=0)
        spread[first : first + rows] = np.where(seen >= 0.5, q75 - q25, np.inf)
    np.fill_diagonal(spread, np.inf)
    out = []
    for p in range(n_points):
        order = np.argsort(spread[p])[:k]
        out.append([int(q) for q in order if np.isfinite(spread[p, q])])
    return out


# ---------------------------------------------------------------------- swaps
def _candidate_pairs(pos: Array, limit: float) -> list[tuple[int, int]]:
    """Pairs of points that come closer than ``limit`` in at least one frame (of every third
    frame on long takes: markers that close stay close for more than a frame)."""
    n_points = pos.shape[1]
    sub = pos[:: max(1, pos.shape[0] // 3000)]
    pairs: list[tuple[int, int]] = []
    for a in range(n_points - 1):
        d = np.linalg.norm(sub[:, a + 1 :] - sub[:, a : a + 1], axis=2)
        with np.errstate(invalid="ignore"):
            close = (d < limit).any(axis=0)
        pairs.extend((a, a + 1 + int(j)) for j in np.flatnonzero(close))
    return pairs


def _boundary_scores(a: Array, b: Array) -> tuple[Array, Array]:
    """Per boundary between frames ``t-1`` and ``t`` (``t = 2 .. n-2``): the continuity cost
    as labelled and with the labels crossed from ``t`` on.

    Only the pair's difference ``d = a - b`` is scored: crossing the labels leaves the pair's
    mean where it is and turns ``d`` into ``-d``. The mean carries the movement the two
    markers share (a racket, a hand: 200 mm a frame at 50 Hz), which no extrapolation from two
    frames follows; the difference changes far more slowly when the markers are on one segment.
    The cost is ``d`` at ``t`` against its linear extrapolation from ``t-1, t-2``, plus ``d`` at
    ``t-1`` against the extrapolation back from ``t, t+1``; crossed, the future side is
    negated.
    """
    d = a - b
    fwd = 2 * d[1:-2] - d[:-3]  # d at t from t-1, t-2
    back = 2 * d[2:-1] - d[3:]  # d at t-1 from t, t+1
    now, before = d[2:-1], d[1:-2]
    norm = np.linalg.norm
    same = norm(now - fwd, axis=1) + norm(before - back, axis=1)
    cross = norm(now + fwd, axis=1) + norm(before + back, axis=1)
    return np.nan_to_num(same, nan=0.0), np.nan_to_num(cross, nan=np.inf)


def _alternate_stretches(
    bounds: list[tuple[int, float]], n_frames: int
) -> list[tuple[tuple[int, float], tuple[int, float]]]:
    """The stretches between a pair's boundaries that carry crossed labels.

    The labels alternate at each boundary, so of the stretches between consecutive boundaries
    every other one is crossed: the 1st, 3rd, ... when the take starts labelled right, the 2nd,
    4th, ... (and the take's start and end) when it starts crossed. The alternative that crosses
    fewer frames is the one taken: two swaps of one pair a second apart are the swaps, not the
    stretch between them.
    """
    if len(bounds) < 3:
        return list(itertools.pairwise(bounds))
    t = [b for b, _ in bounds]
    starts_right = sum(t[i + 1] - t[i] for i in range(0, len(t) - 1, 2))
    if len(t) % 2:
        starts_right += n_frames - t[-1]
    starts_crossed = t[0] + sum(t[i + 1] - t[i] for i in range(1, len(t) - 1, 2))
    if len(t) % 2 == 0:
        starts_crossed += n_frames - t[-1]
    first = 0 if starts_right <= starts_crossed else 1
    return [(bounds[i], bounds[i + 1]) for i in range(first, len(bounds) - 1, 2)]


def _swap_fits_neighbours(
    pos: Array,
    pa: int,
    pb: int,
    t1: int,
    t2: int,
    neighbours: list[list[int]],
    strict: bool = False,
) -> bool:
    """Whether crossing the labels of ``pa`` and ``pb`` over ``t1:t2`` brings their distances to
    their rigid neighbours closer to their usual values outside ``t1:t2`` (a true swap does;
    pairing the end of one swap with the start of the next would not). ``strict`` (a stretch
    with one boundary seen, :func:`_edge_stretches`): the neighbours must exist and crossing
    must halve their misfit, since nothing else tells which side of the boundary is crossed."""
    nbrs_a = [q for q in neighbours[pa] if q not in (pa, pb)]
    nbrs_b = [q for q in neighbours[pb] if q not in (pa, pb)]
    if not nbrs_a and not nbrs_b:
        return not strict
    outside = np.ones(pos.shape[0], dtype=bool)
    outside[t1:t2] = False
    if not outside.any():
        return True
    # The usual distances need a sample of the frames, not all of them.
    rest = np.flatnonzero(outside)
    rest = rest[:: max(1, rest.size // 1000)]
    seg = pos[t1:t2]

    def per_neighbour(x: Array, nbrs: list[int], owner: int) -> Array:
        if not nbrs:
            return np.zeros(0)
        usual = np.linalg.norm(pos[rest][:, nbrs] - pos[rest][:, owner : owner + 1], axis=2)
        with np.errstate(all="ignore"):
            ref = np.nanmedian(usual, axis=0)
        d = np.linalg.norm(seg[:, nbrs] - x[:, None], axis=2)
        with np.errstate(all="ignore"):
            return np.asarray(np.nanmean(np.abs(d - ref[None, :]), axis=0))

    def misfit(each: Array) -> float:
        # Median over neighbours: a neighbour caught in a swap of its own must not decide.
        return float(np.nanmedian(each)) if np.isfinite(each).any() else 0.0

    labelled_each = (per_neighbour(seg[:, pa], nbrs_a, pa), per_neighbour(seg[:, pb], nbrs_b, pb))
    crossed_each = (per_neighbour(seg[:, pb], nbrs_a, pa), per_neighbour(seg[:, pa], nbrs_b, pb))
    as_labelled = sum(misfit(e) for e in labelled_each)
    crossed = sum(misfit(e) for e in crossed_each)
    with np.errstate(all="ignore"):
        apart = float(np.nanmean(np.linalg.norm(seg[:, pa] - seg[:, pb], axis=1)))
    apart = apart if np.isfinite(apart) else 0.0
    if strict:
        # Skin markers' neighbours slide, and their median says little: one of them must fit
        # far better crossed, and the others not worse on the whole.
        lab, cro = np.concatenate(labelled_each), np.concatenate(crossed_each)
        ok = np.isfinite(lab) & np.isfinite(cro) & (lab > 0)
        if not ok.any() or crossed > as_labelled:
            return False
        lab, cro = lab[ok], cro[ok]
        return bool(np.any((cro < EDGE_SWAP_GAIN * lab) & (lab - cro > EDGE_SWAP_SHARE * apart)))
    # Neighbours that are not rigid with the pair say little either way; only a clear
    # contradiction (crossing costs a good share of the pair's distance) rejects the swap.
    return crossed < as_labelled + SWAP_NEIGHBOUR_TOLERANCE * apart


def _edge_stretches(
    bounds: list[tuple[int, float]], seen: Mask, max_len: int
) -> list[list[tuple[int, int, float]]]:
    """Stretches with one boundary seen: from the start of the take, or of the pair's last gap,
    to the first boundary after it, or from the last boundary before a gap (or the end of the
    take) to it, at most ``max_len`` frames: per boundary, its one or two sides, shorter
    first. A swap that begins before the take, or while one of the markers is hidden (and ends
    in view), has no boundary of its own at its start."""
    n = seen.shape[0]
    times = [t for t, _ in bounds]
    hidden = np.flatnonzero(~seen)  # once: a long take has many boundaries
    out = []
    for k, (t, g) in enumerate(bounds):
        i = int(np.searchsorted(hidden, t))  # hidden[:i] are before t, hidden[i:] from t on
        start = int(hidden[i - 1]) + 1 if i else 0
        stop = int(hidden[i]) if i < hidden.size else n
        sides = []
        if t - start <= max_len and t > start and not (k and times[k - 1] >= start):
            sides.append((start, t, g))
        if stop - t <= max_len and stop > t and not (k + 1 < len(times) and times[k + 1] < stop):
            sides.append((t, stop, g))
        if sides:
            out.append(sorted(sides, key=lambda c: c[1] - c[0]))
    return out


def _swap_keeps_bones(
    pos: Array, pa: int, pb: int, t1: int, t2: int, bones: list[tuple[int, int, float]]
) -> bool:
    """Whether crossing the labels of ``pa`` and ``pb`` over ``t1:t2`` brings the skeleton's
    segments that join one of them to another point closer to their lengths (``bones``: ``(i,
    j, length)``, motion units). A joint's segments are exact where the motion is a
    skeleton's: a real swap breaks them and crossing back restores them, while crossing two
    joints that never swapped (a hand and its fingers in a glitch of the solved angles) breaks
    them. True where no segment joins the pair to another point."""
    touching = [(i, j, length) for i, j, length in bones if (i in (pa, pb)) != (j in (pa, pb))]
    if not touching:
        return True
    seg = pos[t1:t2]
    crossed = seg.copy()
    crossed[:, [pa, pb]] = seg[:, [pb, pa]]

    def misfit(x: Array) -> float:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            off = [
                np.nanmean(np.abs(np.linalg.norm(x[:, i] - x[:, j], axis=1) - length))
                for i, j, length in touching
            ]
            return float(np.nanmean(off)) if np.isfinite(off).any() else 0.0

    return misfit(crossed) < misfit(seg)


def _bones(motion: Motion) -> list[tuple[int, int, float]]:
    """The skeleton's segments with their lengths (the given ones, else each segment's median
    over the take), motion units; none without a skeleton."""
    skeleton = motion.skeleton
    if skeleton is None or not skeleton.edges:
        return []
    if skeleton.lengths is not None:
        lengths = np.asarray(skeleton.lengths, dtype=np.float64)
    else:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            lengths = np.nanmedian(skeleton.edge_lengths(motion.positions), axis=0)
    return [
        (int(i), int(j), float(length))
        for (i, j), length in zip(skeleton.edges, lengths, strict=True)
        if np.isfinite(length)
    ]


def _positive(value: object) -> bool:
    """Whether ``value`` is a finite real number > 0 (not a bool)."""
    return (
        isinstance(value, numbers.Real)
        and not isinstance(value, bool)
        and math.isfinite(float(value))
        and float(value) > 0
    )


def _check_positive(**values: object) -> None:
    """Refuse, by name, a setting that is not a finite number > 0."""
    for name, value in values.items():
        if not _positive(value):
            raise InputError(f"{name} must be a finite number > 0, got {value!r}")


def detect_swaps(
    motion: Motion,
    *,
    max_distance_mm: float = DEFAULT_SWAP_DISTANCE_MM,
    min_jump_mm: float = DEFAULT_SWAP_JUMP_MM,
    max_seconds: float = DEFAULT_MAX_SWAP_SECONDS,
) -> list[tuple[int, int, int, int, float]]:
    """Label swaps as ``(point_a, point_b, start, stop, jump)``: frames ``start:stop`` of the two
    points carry each other's trajectory; ``jump`` (motion units) is the larger boundary jump.

    Candidate stretches (two consecutive boundaries of one pair) are checked against the rigid
    neighbours in passes: each pass checks them on the positions with the swaps found so far
    undone, so a swap whose neighbours were themselves swapped over its frames (and gave it
    wrong distances) is accepted once they are repaired. Then the pairs of the points found
    are searched again on the repaired positions (:data:`SWAP_ROUNDS`): three markers whose
    labels went round a ring are two swaps of pairs, the second seen once the first is undone.
    Applied in the order returned, the swaps repair the motion.
    """
    _check_positive(
        max_distance_mm=max_distance_mm, min_jump_mm=min_jump_mm, max_seconds=max_seconds
    )
    found: list[tuple[int, int, int, int, float]] = []
    current, only = motion, None
    for _ in range(SWAP_ROUNDS):
        more = _swap_round(current, max_distance_mm, min_jump_mm, max_seconds, only)
        if not more:
            break
        found += more
        pos = current.positions.copy()
        for pa, pb, a, b, _jump in more:
            pos[a:b, [pa, pb]] = pos[a:b, [pb, pa]]
        current = current.replace(positions=pos)
        only = {p for pa, pb, *_ in more for p in (pa, pb)}
    return found


def _swap_round(
    motion: Motion,
    max_distance_mm: float,
    min_jump_mm: float,
    max_seconds: float,
    only: set[int] | None,
) -> list[tuple[int, int, int, int, float]]:
    """One round of :func:`detect_swaps` (sorted by start frame), over the pairs with a point
    in ``only`` (every pair: ``None``)."""
    pos = motion.positions
    n = pos.shape[0]
    if n < 8:
        return []
    to_units = conversion_factor("mm", motion.units)
    pairs = _candidate_pairs(pos, max_distance_mm * to_units)
    if only is not None:
        pairs = [(pa, pb) for pa, pb in pairs if pa in only or pb in only]
    max_len = max(1, round(max_seconds * motion.frame_rate))
    bounds: dict[tuple[int, int], list[tuple[int, float]]] = {}
    for pa, pb in pairs:
        same, cross = _boundary_scores(pos[:, pa], pos[:, pb])
        gain = same - cross
        scale = float(np.median(same)) if same.size else 0.0
        margin = max(2 * min_jump_mm * to_units, 6.0 * scale)
        flag = (gain > margin) & (cross < 0.5 * same)
        if not flag.any():
            continue
        # One boundary per run of flagged frames: the one where crossing helps most.
        bounds[(pa, pb)] = [
            (a + int(np.argmax(gain[a:b])) + 2, float(gain[a + int(np.argmax(gain[a:b]))] / 2))
            for a, b in find_gaps(flag)
        ]
    found: list[tuple[int, int, int, int, float]] = []
    if not bounds:
        return found
    # The difference flips as well when one marker alone jumps to the other's mirror image (a
    # spike of twice their distance): at a swap *both* markers jump by about their distance,
    # against their rigid neighbours (movement they share with their segment cancels there).
    at = np.zeros(n, dtype=bool)
    for bs in bounds.values():
        at[[t for t, _ in bs]] = True
    nbrs = rigid_neighbours(motion)
    # Plain or detrended median, whichever shows the jump: in fast turning movement the plain
    # one takes part of it in (see detect_spikes).
    own = np.fmax(
        *(
            np.linalg.norm(relative_jumps(motion, nbrs, trend=trend, frames=at), axis=2)
            for trend in (False, True)
        )
    )
    for (pa, pb), bs in list(bounds.items()):
        apart = np.linalg.norm(
            pos[[t - 1 for t, _ in bs], pa] - pos[[t - 1 for t, _ in bs], pb], axis=1
        )
        both = np.minimum(own[[t for t, _ in bs], pa], own[[t for t, _ in bs], pb])
        keep = [b for b, ok in zip(bs, both > SWAP_BOTH_JUMP * apart, strict=True) if ok]
        if keep:
            bounds[(pa, pb)] = keep
        else:
            del bounds[(pa, pb)]
    # Every two consecutive boundaries of a pair are a candidate stretch; the clearest
    # (smaller boundary gain) are decided first, so that of two pairs sharing a marker and a
    # boundary (three markers close together) the one the jump fits best takes it.
    miss = motion.missing
    neighbours = rigid_neighbours(motion, k=RIGID_NEIGHBOURS + 2)
    one_sided: list[tuple[float, int, int, int, int, float, bool]] = []
    for (pa, pb), bs in bounds.items():
        for sides in _edge_stretches(bs, ~(miss[:, pa] | miss[:, pb]), max_len):
            # Of the two sides of one boundary, the one the neighbours say is crossed; when
            # both fit alike (each side's usual distances come from the other), the shorter:
            # the labels are taken as right on the longer, as for two boundaries.
            fit = [c for c in sides if _swap_fits_neighbours(pos, pa, pb, *c[:2], neighbours, True)]
            chosen = [fit[0]] if len(fit) == 1 else sides
            one_sided += [(g, pa, pb, t1, t2, g, True) for t1, t2, g in chosen]
    # The stretches with one boundary seen come after all those with two: a boundary that
    # closes a swap of its own must not be taken for the start of one running off the take.
    cands = sorted(
        (
            (min(g1, g2), pa, pb, t1, t2, max(g1, g2), False)
            for (pa, pb), bs in bounds.items()
            for (t1, g1), (t2, g2) in _alternate_stretches(bs, n)
            if t2 - t1 <= max_len
        ),
        reverse=True,
    ) + sorted(one_sided, key=lambda c: (-c[0], c[4] - c[3]))
    taken = np.zeros(pos.shape[:2], dtype=bool)
    used: set[tuple[int, int]] = set()
    bones = _bones(motion)
    fixed = pos.copy()
    for _ in range(MAX_SWAP_PASSES):
        left = []
        for cand in cands:
            _, pa, pb, t1, t2, g, edge = cand
            if {(pa, t1), (pb, t1), (pa, t2), (pb, t2)} & used or taken[t1:t2, [pa, pb]].any():
                continue
            # Checked again in the next pass: a neighbour or a segment's other end may be in
            # a swap of its own, undone by then.
            if not _swap_fits_neighbours(
                fixed, pa, pb, t1, t2, neighbours, strict=edge
            ) or not _swap_keeps_bones(fixed, pa, pb, t1, t2, bones):
                left.append(cand)
                continue
            found.append((pa, pb, t1, t2, g / 2))
            taken[t1:t2, [pa, pb]] = True
            used.update(((pa, t1), (pb, t1), (pa, t2), (pb, t2)))
            fixed[t1:t2, [pa, pb]] = fixed[t1:t2, [pb, pa]]
        if len(left) == len(cands):
            break
        cands = left
    found.sort(key=lambda f: (f[2], f[0], f[1]))
    return found


def _fill_spikes(work: Motion, spikes: Mask, method: str) -> tuple[Array, Mask]:
    """Positions with the spikes' samples filled by :func:`rankfill.fill`, and which were.

    The whole take is filled (its own gaps give the solver no trouble), but only the spikes'
    samples are kept: the input's own gaps are the user's to fill (``rankfill fill``). The fill
    validates its models per gap (:data:`SPIKE_FILL_ROUNDS`) as for known gaps; every spike is
    filled (no ``max_error``), and unlabelled trajectories are repaired like the others.
    """
    from .fill import fill as fill_motion

    filled = fill_motion(
        work,
        method=method,
        validation_rounds=SPIKE_FILL_ROUNDS,
        max_error=None,
        include_unlabelled=True,
    )
    done = spikes & ~filled.missing
    pos = work.positions.copy()
    pos[done] = filled.positions[done]
    return pos, done


# ---------------------------------------------------------------------- reference poses
def reference_frames(motion: Motion, *, threshold_mm: float = DEFAULT_SPIKE_MM) -> tuple[int, int]:
    """How many frames at the start and at the end of ``motion`` are a reference pose, not
    motion: ``(lead, trail)``, each at most :data:`MAX_REFERENCE_FRAMES`.

    A reference pose (the T-pose that CMU's BVH conversions put before the motion) is separated
    from the motion by a step that more than half of the points seen on both sides make, at
    :data:`REFERENCE_STEP_FACTOR` times their median step and by more than ``threshold_mm``.
    Taken as motion, its jump spoils the running medians the detectors measure steps against,
    and the first frames of the real motion look like spikes.
    """
    pos = motion.positions
    n = pos.shape[0]
    if n < 4 * MAX_REFERENCE_FRAMES + 2:
        return 0, 0
    with np.errstate(invalid="ignore"):
        steps = np.linalg.norm(np.diff(pos, axis=0), axis=2)  # (n - 1, points)
    # A point never seen in two frames running has no step (c3d.org's PhaseSpace sample).
    stepped = np.isfinite(steps).any(axis=0)
    if not stepped.any():
        return 0, 0
    typical = np.full(steps.shape[1], np.nan)
    typical[stepped] = np.nanmedian(steps[:, stepped], axis=0)
    floor = threshold_mm * conversion_factor("mm", motion.units)
    factor = max(REFERENCE_MIN_FACTOR, REFERENCE_STEP_FACTOR * min(1.0, motion.frame_rate / 120.0))
    level = np.maximum(factor * np.nan_to_num(typical, nan=np.inf), floor)

    def cut(i: int) -> bool:
        seen = np.isfinite(steps[i])
        if seen.sum() < 3:
            return False
        return bool(np.mean(steps[i][seen] > level[seen]) > 0.5)

    lead = max((i + 1 for i in range(MAX_REFERENCE_FRAMES) if cut(i)), default=0)
    trail = max((i + 1 for i in range(MAX_REFERENCE_FRAMES) if cut(n - 2 - i)), default=0)
    return lead, trail


# ---------------------------------------------------------------------- clean
def clean(
    motion: Motion,
    *,
    spikes: bool = True,
    swaps: bool = True,
    fill: bool = True,
    denoise: bool = False,
    spike_mm: float = DEFAULT_SPIKE_MM,
    swap_distance_mm: float = DEFAULT_SWAP_DISTANCE_MM,
    max_swap_seconds: float = DEFAULT_MAX_SWAP_SECONDS,
    fill_method: str = "auto",
    **unknown: Any,
) -> Motion:
    """Find and repair label swaps and spikes; fill the spikes' samples; optionally denoise.

    Parameters
    ----------
    motion
        The motion (gaps are fine: they are neither events nor filled here).
    spikes, swaps
        Which detectors to run (swaps first: a swap's boundaries would look like spikes).
    fill
        Fill the samples removed as spikes with :func:`rankfill.fill` (``fill_method``); other
        gaps of the input stay as they are.
    denoise
        Finish with :func:`rankfill.denoise` (its ``auto`` method).
    spike_mm
        Smallest spike acted on, in mm.
    swap_distance_mm
        Only markers that come this close are considered for swaps.
    max_swap_seconds
        Longest swap repaired.

    Returns
    -------
    Motion
        A new motion; ``report`` is a :class:`CleanReport`. Samples filled after a spike are
        marked in ``filled``.
    """
    if unknown:
        # An unknown keyword is the caller's input error, named, like the solvers' options.
        import inspect

        accepted = [
            n for n in inspect.signature(clean).parameters if n not in ("motion", "unknown")
        ]
        raise InputError(
            f"rankfill.clean does not take option(s) {', '.join(sorted(unknown))}; "
            f"it accepts: {', '.join(accepted)}"
        )
    if not isinstance(motion, Motion):
        raise InputError("rankfill.clean takes a Motion")
    # Once, here: NaN passed every "<= 0" test below and found nothing (or failed in a cast).
    _check_positive(
        spike_mm=spike_mm, swap_distance_mm=swap_distance_mm, max_swap_seconds=max_swap_seconds
    )
    t0 = time.perf_counter()
    report = CleanReport()
    n = motion.n_frames
    lead, trail = reference_frames(motion, threshold_mm=spike_mm)
    report.reference_frames = [motion.first_frame + t for t in [*range(lead), *range(n - trail, n)]]
    full = motion
    if lead or trail:  # the detectors and the fill see the motion alone
        motion = full.replace(
            positions=full.positions[lead : n - trail],
            filled=full.filled[lead : n - trail],
            source=None,
            first_frame=full.first_frame + lead,
        )
    pos = motion.positions.copy()
    flags = motion.filled.copy()
    names = motion.point_names
    to_mm = conversion_factor(motion.units, "mm")
    f0 = motion.first_frame
    if swaps:
        for pa, pb, a, b, jump in detect_swaps(
            motion, max_distance_mm=swap_distance_mm, max_seconds=max_swap_seconds
        ):
            # A sample's "filled" flag belongs to the sample: it goes back with it.
            pos[a:b, [pa, pb]] = pos[a:b, [pb, pa]]
            flags[a:b, [pa, pb]] = flags[a:b, [pb, pa]]
            report.swapped_samples += 2 * (b - a)
            report.events.append(
                CleanEvent(
                    "swap",
                    [names[pa], names[pb]],
                    f0 + a,
                    f0 + b - 1,
                    jump * to_mm,
                    "labels swapped back",
                    [int(pa), int(pb)],
                )
            )
    work = motion.replace(positions=pos, filled=flags)
    spike_mask = np.zeros(motion.missing.shape, dtype=bool)
    found: list[tuple[int, int, int, float]] = []
    before, flags_before = pos.copy(), flags.copy()  # after the swaps' repair
    if spikes:
        neighbours = rigid_neighbours(work)
        spike_mask = detect_spikes(work, threshold_mm=spike_mm, neighbours=neighbours)
        found = spike_sizes(work, spike_mask, neighbours=neighbours)
        pos[spike_mask] = np.nan
        flags &= ~spike_mask
        work = motion.replace(positions=pos, filled=flags)
    out = work
    if fill and spike_mask.any():
        keep_pos, keep = _fill_spikes(work, spike_mask, fill_method)
        confirmed = []
        for p, a, b, size in found:
            moved = np.linalg.norm(keep_pos[a:b, p] - before[a:b, p], axis=1)
            if keep[a:b, p].all() and np.nanmax(moved) < SPIKE_CONFIRM * size:
                keep_pos[a:b, p], keep[a:b, p] = before[a:b, p], False
                flags[a:b, p] = flags_before[a:b, p]
                spike_mask[a:b, p] = False
                report.unconfirmed_spikes += 1
            else:
                confirmed.append((p, a, b, size))
        found = confirmed
        out = work.replace(positions=keep_pos, filled=flags | keep)
        report.filled_samples = int(keep.sum())
        report.fill = {"method": fill_method, "filled_samples": int(keep.sum())}
    for p, a, b, size in found:
        report.events.append(
            CleanEvent(
                "spike",
                [names[p]],
                f0 + a,
                f0 + b - 1,
                size * to_mm,
                "removed and filled" if fill else "removed (left as a gap)",
                [int(p)],
            )
        )
    report.spike_samples = int(spike_mask.sum())
    if lead or trail:
        all_pos, all_flags = full.positions.copy(), full.filled.copy()
        all_pos[lead : n - trail], all_flags[lead : n - trail] = out.positions, out.filled
        out = full.replace(positions=all_pos, filled=all_flags)
    if denoise:
        from .denoise import denoise as denoise_motion

        den = denoise_motion(out)
        report.denoise = den.report.as_dict()
        out = den
    report.events.sort(key=lambda e: (e.first_frame, e.kind, e.points))
    report.seconds = time.perf_counter() - t0
    out.report = report
    return out


__all__ = [
    "CleanEvent",
    "CleanReport",
    "clean",
    "detect_spikes",
    "detect_swaps",
    "reference_frames",
    "relative_jumps",
    "rigid_neighbours",
    "spike_sizes",
    "velocity_jumps",
]
