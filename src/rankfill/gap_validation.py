"""Expected error of each gap, from observed runs hidden in its image.

For every real gap (a point, a length, interior or at one end of the take), observed samples of
the *same point* are hidden in runs of the *same length*: for interior gaps, flanked runs among
the places where about as many other points are missing as during the real gap, nearest to it
in time first; for gaps at the start or end of the take (which a fill can only extrapolate), the
same edge extended and the other edge mirrored.
The motion is then filled with everything else as it is, and the error on each hidden run, in mm,
predicts the error on the gap it imitates, corrected for how much the body moves during the gap
against during each run (:func:`activity`: what the neighbouring markers, which are measured
then, do beyond a straight line). :func:`rankfill.fill` uses it to report a
``predicted_rmse_mm`` per gap and to leave missing what is predicted to be worse than
``max_error``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: Hidden runs per gap and round (within the budgets below).
RUNS_PER_ROUND = 3
#: Takes of at least this many frames get their interior gaps' runs of every round in the
#: first round (see :func:`predict`).
MERGED_ROUNDS_FRAMES = 24_000
#: At most this fraction of a point's observed samples, and of all observed samples, is hidden.
MAX_POINT_FRACTION = 0.8
MAX_TOTAL_FRACTION = 0.15
#: Interior runs are placed among the places whose count of other points missing is in this
#: lowest quantile of distance to the real gap's, nearest in time first.
CONTEXT_QUANTILE = 0.5
#: The hidden runs are harder than the real gaps (more is missing at once: the real gaps stay
#: missing and the runs of every gap are hidden together). Over 389 gaps of two benchmarks
#: (benchmarks/fill_calibration.py and the 51 peer cases) the median actual / geometric mean of
#: the runs was 0.56-0.76; predictions are scaled by this factor.
PREDICTION_SCALE = 0.7
#: Interior gaps: the prediction is ``ACTIVITY_SCALE * exp(a + ACTIVITY_EXPONENT * log(act))``
#: with ``act`` the gap's :func:`activity` and ``a`` the mean over its runs of ``log(error) -
#: ACTIVITY_EXPONENT * log(run activity)``, shrunk toward the take's median of the same over
#: every run by the weight of ``TAKE_PRIOR_RUNS`` runs. Fitted on the 416 gaps of the 51 peer
#: cases (docs/method.md): Spearman 0.80 -> 0.89; the exponent 0.5 beat 0, 0.25, 0.75 and 1.
ACTIVITY_EXPONENT = 0.5
ACTIVITY_SCALE = 0.85
TAKE_PRIOR_RUNS = 1.0
#: Points whose motion measures the activity around a gap: the nearest ones, at the frame
#: before it, among those measured throughout it.
ACTIVITY_NEIGHBOURS = 6
#: Activities below this (mm) count as this: a still body is not infinitely easier.
ACTIVITY_FLOOR_MM = 0.01
#: A gap whose own hidden runs were all reproduced to within this (mm) is predicted by their
#: geometric mean as it is: the motion around it and the take's other runs (the activity
#: correction and the shrinkage above) say nothing about a fill that is exact (a rigid cluster,
#: CMU fingers on the hand). On the 373 gaps of benchmarks/fill_calibration.py, 90 such gaps
#: went from 19 % to 96 % within 0.5-2x of their actual error.
EXACT_MM = 0.05
#: A gap longer than every stretch its point is seen for (a long gap in a short take) gets
#: hidden runs of the longest of these fractions of its length that fits, at least
#: MIN_RUN_FRAMES long. The activity correction carries their errors to the gap's length (the
#: neighbours' departure from a straight line grows with the length): on 165 gaps of 1.5-3 s
#: (benchmarks/fill_calibration.py --gap-seconds 1.5,3), a further factor of (gap length /
#: run length) ** 0.25 or 0.5 moved the median actual / predicted from 1.03 to 0.93 and 0.78
#: and the share within 0.5-2x from 70.7 % to 70.7 % and 67.3 %.
SHORT_RUN_FACTORS = (0.75, 0.5, 0.35, 0.25)
MIN_RUN_FRAMES = 3
#: Errors below this (mm) count as this in a geometric mean of reproduced runs (log of 0).
ZERO_MM = 1e-15
#: Gaps pooled as "alike" when one has no hidden run of its own: same kind, length within x2
#: (the same point's first, when it has any).
POOL_LENGTH_RATIO = 2.0
#: A take with more gaps than this has hidden runs for a sample of them only: one gap of each
#: point and length class (powers of 2 in frames) in turn, in random order, until this many
#: are chosen; the others borrow the runs of alike gaps. This bounds the cost of validating a
#: long take (each round fills the frames around every hidden run).
MAX_VALIDATED_GAPS = 400


@dataclass
class GapShape:
    """A real gap as validation sees it: the whole missing run of a point."""

    point: int
    start: int
    stop: int  # exclusive

    def kind(self, n_frames: int) -> str:
        """``"start"``, ``"end"`` or ``"interior"``."""
        if self.start == 0:
            return "start"
        if self.stop == n_frames:
            return "end"
        return "interior"


@dataclass
class Validation:
    """What :func:`predict` measured: by variant of the fill, each gap's predicted RMSE (mm, or
    ``None``) and the errors (mm) of its own hidden runs; and which gaps' own runs are shorter
    than the gap (:data:`SHORT_RUN_FACTORS`)."""

    variants: dict[str, tuple[list[float | None], list[list[float]]]]
    #: Length (frames) of each gap's own hidden runs (0: none).
    run_frames: list[int]
    shortened: list[bool]


@dataclass
class Hidden:
    """An observed run hidden to imitate gap ``gap``."""

    gap: int
    point: int
    start: int
    stop: int


def _window_sum(x: Array, length: int) -> Array:
    """Sums of ``x`` over every window of ``length`` frames (index = window start)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    return np.asarray(c[length:] - c[:-length])


def _count_sums(
    x: NDArray[np.bool_] | NDArray[np.integer], starts: NDArray[np.intp], length: int
) -> NDArray[np.int64]:
    """Sums of the counts ``x`` over the windows of ``length`` frames at ``starts``: whole
    numbers, so the same as :func:`_window_sum`'s at those starts, but without its pass over
    every start (a long take has a hundred thousand)."""
    c = np.zeros(x.size + 1, dtype=np.int64)
    np.cumsum(x, out=c[1:])
    return np.asarray(c[starts + length] - c[starts], dtype=np.int64)


def _interior_starts(obs: Mask, length: int) -> NDArray[np.intp]:
    """Starts ``s`` with ``s-1 .. s+length`` all observed (a flanked run)."""
    n = obs.size
    if length + 2 > n:
        return np.zeros(0, dtype=np.intp)
    c = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(obs, out=c[1:])
    ok = c[length + 2 :] - c[: -(length + 2)] == length + 2
    return np.asarray(np.flatnonzero(ok) + 1, dtype=np.intp)


def _flanked_starts(free: Mask, seen_others: Mask, length: int) -> NDArray[np.intp]:
    """Starts of flanked runs of ``length`` frames in ``free`` (:func:`_interior_starts`) with
    another point seen in every frame of the run."""
    starts = _interior_starts(free, length)
    if starts.size:
        starts = starts[_count_sums(seen_others, starts, length) == length]
    return starts


def _longest_stretch(mask: Mask) -> int:
    """The length of the longest run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], mask, [False]]).astype(np.int8)))
    return int((edges[1::2] - edges[::2]).max()) if edges.size else 0


def _run_starts(
    free: Mask, seen_others: Mask, longest: int, length: int
) -> tuple[int, NDArray[np.intp]]:
    """The run length for a gap of ``length`` frames and the starts of runs of it in ``free``
    (:func:`_flanked_starts`): ``length`` itself unless the point's longest observed stretch
    (``longest`` frames) cannot hold a flanked run of it, then the longest of ``length`` times
    :data:`SHORT_RUN_FACTORS` that it can (at least :data:`MIN_RUN_FRAMES`). Runs hidden for
    other gaps that leave no room do not shorten it: the gap then gets no run (and borrows
    alike gaps' runs, as before)."""
    ell = length
    if length + 2 > longest:
        fits = [int(length * f) for f in SHORT_RUN_FACTORS if int(length * f) + 2 <= longest]
        if fits and fits[0] >= MIN_RUN_FRAMES:
            ell = fits[0]
    return ell, _flanked_starts(free, seen_others, ell)


def validated_sample(
    shapes: list[GapShape], rng: np.random.Generator, limit: int = MAX_VALIDATED_GAPS
) -> list[int]:
    """Indices of the gaps that get hidden runs of their own (see :data:`MAX_VALIDATED_GAPS`):
    all of them up to ``limit``, else a sample spread over points and length classes."""
    if len(shapes) <= limit:
        return list(range(len(shapes)))
    strata: dict[tuple[int, int], list[int]] = {}
    for i in rng.permutation(len(shapes)):
        sh = shapes[int(i)]
        key = (sh.point, int(np.log2(max(1, sh.stop - sh.start))))
        strata.setdefault(key, []).append(int(i))
    queues = [strata[k] for k in sorted(strata)]
    picked: list[int] = []
    depth = 0
    while len(picked) < limit:
        layer = [q[depth] for q in queues if depth < len(q)]
        if not layer:
            break
        picked.extend(layer[: limit - len(picked)])
        depth += 1
    return sorted(picked)


def place_hidden(
    missing: Mask,
    shapes: list[GapShape],
    round_index: int,
    rng: np.random.Generator,
    active: list[int] | None = None,
    *,
    per: int = RUNS_PER_ROUND,
    interior: bool = True,
) -> tuple[Mask, list[Hidden]]:
    """One round of hidden runs imitating ``shapes`` (see the module docstring).

    Only the gaps ``active`` (default all) get runs: ``per`` runs for each interior gap (none
    when not ``interior``) and one for each gap at an edge. Returns the hidden mask ``(F, P)``
    (a subset of the observed samples) and the runs.
    """
    n_frames, n_points = missing.shape
    obs = ~missing
    # One row per point (a point's frames contiguous: each gap reads its point's whole row).
    obs_rows = np.ascontiguousarray(obs.T)
    hidden_rows = np.zeros_like(obs_rows)
    runs: list[Hidden] = []
    cap_point = (MAX_POINT_FRACTION * obs.sum(axis=0)).astype(np.int64)
    budget = int(MAX_TOTAL_FRACTION * obs.sum())
    used = np.zeros(n_points, dtype=np.int64)
    total = 0
    others_missing = missing.sum(axis=1).astype(np.float64)
    missing_count = missing.sum(axis=1)
    # Per-frame counts of observed and of hidden samples, kept up to date as runs are hidden
    # (a long take has too many frames to count them again for every gap).
    obs_count = obs.sum(axis=1)
    hidden_count = np.zeros(n_frames, dtype=obs_count.dtype)
    # Each point's longest observed stretch, found when first needed.
    longest = np.full(n_points, -1, dtype=np.int64)
    order = rng.permutation(len(shapes))
    if active is not None:
        keep = set(active)
        order = np.array([g for g in order if int(g) in keep], dtype=np.intp)
    for g in order:
        shape = shapes[int(g)]
        p, ell = shape.point, shape.stop - shape.start
        kind = shape.kind(n_frames)
        free = obs_rows[p] & ~hidden_rows[p]
        # Frames must keep some other point observed, or the hidden run is no longer a gap of
        # one marker but a frame nobody saw.
        seen_others = obs_count - hidden_count - obs_rows[p]
        if kind == "interior":
            if not interior:
                continue
            # A gap longer than every stretch its point is seen for gets shorter runs (the
            # activity correction carries their errors to its length).
            if longest[p] < 0:
                longest[p] = _longest_stretch(obs_rows[p])
            ell, starts = _run_starts(free, seen_others >= 1, int(longest[p]), ell)
            if starts.size == 0:
                continue
            # Context: about as many other points missing as during the real gap.
            real = float(others_missing[shape.start : shape.stop].mean()) - 1.0
            ctx = _count_sums(missing_count + hidden_count, starts, ell) / ell
            diff = np.abs(ctx - real)
            near = starts[diff <= np.quantile(diff, CONTEXT_QUANTILE) + 1e-9]
            # Motion is most alike close in time: the nearest places first, either side.
            centre = 0.5 * (shape.start + shape.stop - ell)
            jitter = rng.uniform(0.0, 1.0, near.size)
            got = 0
            for s in _nearest_first(near, np.abs(near - centre) + jitter):
                if got >= per or used[p] + ell > cap_point[p] or total + ell > budget:
                    break
                if hidden_rows[p, max(0, s - 1) : s + ell + 1].any():
                    continue
                hidden_rows[p, s : s + ell] = True
                hidden_count[s : s + ell] += 1
                runs.append(Hidden(int(g), p, s, s + ell))
                used[p] += ell
                total += ell
                got += 1
        else:
            # Round 0 extends the real edge gap; round 1 mirrors it at the other end.
            at_start = (kind == "start") == (round_index % 2 == 0)
            if round_index > 1:
                continue
            if kind == "start" and round_index % 2 == 0:
                s = shape.stop
            elif kind == "end" and round_index % 2 == 0:
                s = shape.start - ell
            else:
                s = 0 if at_start else n_frames - ell
            lo, hi = s, s + ell
            # The run must be observed and leave observed samples beyond it to extrapolate from.
            beyond = (
                slice(hi, min(n_frames, hi + max(ell, 5)))
                if at_start
                else slice(max(0, lo - max(ell, 5)), lo)
            )
            if lo < 0 or hi > n_frames or not free[lo:hi].all() or not free[beyond].any():
                continue
            if used[p] + ell > cap_point[p] or total + ell > budget:
                continue
            if (seen_others[lo:hi] < 1).any():
                continue
            hidden_rows[p, lo:hi] = True
            hidden_count[lo:hi] += 1
            runs.append(Hidden(int(g), p, lo, hi))
            used[p] += ell
            total += ell
    return np.ascontiguousarray(hidden_rows.T), runs


def _nearest_first(places: NDArray[np.intp], key: Array, first: int = 64) -> Iterator[int]:
    """``places`` in the order of a stable sort by ``key``, sorting only the ``first`` smallest
    (with their ties) unless more are asked for: a run is usually placed among the first few
    of tens of thousands of places."""
    if places.size > 4 * first:
        cut = np.partition(key, first - 1)[first - 1]
        head = np.flatnonzero(key <= cut)
        order = head[np.argsort(key[head], kind="stable")]
        yield from places[order].tolist()
        done = order.size
    else:
        done = 0
    yield from places[np.argsort(key, kind="stable")[done:]].tolist()


def predict(
    missing: Mask,
    shapes: list[GapShape],
    fill_hidden: Callable[[Mask], dict[str, Array]],
    truth: Array,
    to_mm: float,
    *,
    rounds: int = 2,
    seed: int = 0,
) -> Validation:
    """Predicted RMSE in mm of each gap in ``shapes``, and the errors (mm) of its own hidden
    runs, for each variant of the fill (:class:`Validation`).

    ``fill_hidden(hidden)`` must return, by variant name (e.g. with and without constraints),
    the positions filled with ``hidden`` also missing *at the hidden samples only*, shape
    ``(n_hidden, 3)`` in the order of ``np.nonzero(hidden)`` (so that a long take's variants
    cost what its hidden runs hold, not copies of the take); ``truth`` holds the observed
    positions. The prediction is :data:`PREDICTION_SCALE` times the geometric mean of the
    Euclidean RMSE over the gap's own hidden runs; a gap that got none borrows the runs of gaps of
    the same kind and a length within :data:`POOL_LENGTH_RATIO` of it (``None`` when there are
    none either).
    """
    rng = np.random.default_rng(seed)
    active = validated_sample(shapes, rng)
    observed = ~missing
    by_variant: dict[str, list[list[float]]] = {}
    run_activity: list[list[float]] = [[] for _ in shapes]
    run_frames = [0] * len(shapes)
    measured: set[tuple[int, int, int]] = set()
    # A long take's rounds each fill nearly all of it again (its hidden runs are everywhere):
    # its interior gaps get every round's runs at once in the first, and the later rounds
    # hold only the mirrored edge runs, which are filled around those runs alone.
    merged = missing.shape[0] >= MERGED_ROUNDS_FRAMES
    for r in range(max(1, rounds)):
        if merged and r > 1:
            break
        hidden, runs = place_hidden(
            missing,
            shapes,
            r,
            rng,
            active,
            per=RUNS_PER_ROUND * max(1, rounds) if merged else RUNS_PER_ROUND,
            interior=not (merged and r > 0),
        )
        # A run hidden again in a later round is the same check: counted once (it was 19 % of
        # the runs of the 51 peer cases, and let two "checks" of one run decide a model).
        runs = [h for h in runs if (h.gap, h.start, h.stop) not in measured]
        measured.update((h.gap, h.start, h.stop) for h in runs)
        if not runs:
            continue
        # Same order as every variant's errors below.
        for h in runs:
            run_activity[h.gap].append(activity(truth, observed, h.point, h.start, h.stop, to_mm))
            run_frames[h.gap] = h.stop - h.start
        # Row of each hidden sample in the variants' (n_hidden, 3) arrays.
        where = np.full(hidden.shape, -1, dtype=np.int64)
        where[hidden] = np.arange(int(hidden.sum()))
        for name, est in fill_hidden(hidden).items():
            errors = by_variant.setdefault(name, [[] for _ in shapes])
            for h in runs:
                d = est[where[h.start : h.stop, h.point]] - truth[h.start : h.stop, h.point]
                sq = np.sum(d**2, axis=1)
                e = float(np.sqrt(np.mean(sq))) * to_mm if np.isfinite(sq).all() else np.inf
                errors[h.gap].append(e)
    gap_activity = [
        activity(truth, observed, sh.point, sh.start, sh.stop, to_mm)
        if sh.kind(missing.shape[0]) == "interior"
        else float("nan")
        for sh in shapes
    ]
    out = {
        name: (
            _predictions(shapes, errors, missing.shape[0], gap_activity, run_activity),
            errors,
        )
        for name, errors in by_variant.items()
    }
    shortened = [0 < f < sh.stop - sh.start for f, sh in zip(run_frames, shapes, strict=True)]
    return Validation(out, run_frames, shortened)


def activity(
    positions: Array, observed: Mask, point: int, start: int, stop: int, to_mm: float
) -> float:
    """How much the body moves around ``point`` during frames ``start:stop``, in mm.

    The RMS distance of the :data:`ACTIVITY_NEIGHBOURS` points nearest to ``point`` at frame
    ``start - 1``, among those measured from ``start - 1`` to ``stop``, from the straight line
    between their positions at those two frames: what a fill must follow that the measured
    ends do not tell. ``nan`` when the run touches an end of the take or no other point is
    measured throughout it (or ``point`` is not measured at ``start - 1``).
    """
    a, b = start - 1, stop
    if a < 0 or b >= positions.shape[0] or not observed[a, point]:
        return float("nan")
    seen = np.asarray(observed[a : b + 1].all(axis=0))
    seen[point] = False
    cand = np.flatnonzero(seen)
    if cand.size == 0:
        return float("nan")
    if cand.size > ACTIVITY_NEIGHBOURS:
        d = np.sum((positions[a, cand] - positions[a, point]) ** 2, axis=1)
        cand = cand[np.argpartition(d, ACTIVITY_NEIGHBOURS - 1)[:ACTIVITY_NEIGHBOURS]]
    x = positions[a : b + 1, cand]
    t = np.linspace(0.0, 1.0, b - a + 1)[:, None, None]
    dev = x - (x[0] + t * (x[-1] - x[0]))
    rms = float(np.sqrt(np.mean(np.sum(dev**2, axis=-1)))) * to_mm
    return max(rms, ACTIVITY_FLOOR_MM)


def _predictions(
    shapes: list[GapShape],
    errors: list[list[float]],
    n_frames: int,
    gap_activity: list[float] | None = None,
    run_activity: list[list[float]] | None = None,
) -> list[float | None]:
    """Each gap's prediction from its runs' errors (see :data:`ACTIVITY_EXPONENT`; without
    activities, :data:`PREDICTION_SCALE` times their geometric mean)."""
    beta = ACTIVITY_EXPONENT
    acts = run_activity if run_activity is not None else [[np.nan] * len(e) for e in errors]
    residual = [
        [float(np.log(max(e, 1e-6)) - beta * np.log(a)) for e, a in zip(es, xs, strict=True)]
        for es, xs in zip(errors, acts, strict=True)
    ]
    pooled = [r for rs in residual for r in rs if np.isfinite(r)]
    take = float(np.median(pooled)) if pooled else float("nan")
    kinds = [shape.kind(n_frames) for shape in shapes]
    kind_of = np.array(kinds)
    lengths = np.array([shape.stop - shape.start for shape in shapes], dtype=np.int64)
    points = np.array([shape.point for shape in shapes], dtype=np.int64)
    with_runs = np.array([bool(e) for e in errors], dtype=bool)
    # The gaps alike to a gap depend only on its kind and length (a long take has thousands of
    # gaps without runs of their own and few lengths): found, and their runs summed, once per
    # kind and length.
    alike_of: dict[tuple[str, int], NDArray[np.intp]] = {}
    summed: dict[tuple[str, int], tuple[float, float, int]] = {}
    # And a point's own gaps among them, once per point too (None: it has none).
    own_of: dict[tuple[str, int, int], tuple[float, float, int] | None] = {}

    def summary(source: list[int] | NDArray[np.intp]) -> tuple[float, float, int]:
        """(geometric-mean prediction, sum of residuals, count) of the runs of ``source``."""
        mine = [e for j in source for e in errors[j]]
        if not mine:
            return np.nan, np.nan, 0
        res = [r for j in source for r in residual[j]]
        ok = bool(np.isfinite(mine).all() and np.isfinite(res).all())
        return PREDICTION_SCALE * _geomean(mine), float(sum(res)) if ok else np.nan, len(mine)

    out: list[float | None] = [None] * len(shapes)
    # The gaps predicted from their activity, done at once after the loop (a long take has
    # tens of thousands): their index, and the log of the prediction before the activity.
    scaled: list[int] = []
    logs: list[float] = []
    for i, shape in enumerate(shapes):
        if errors[i]:
            plain, res_sum, n = summary([i])
        else:
            key = (kinds[i], int(lengths[i]))
            alike = alike_of.get(key)
            if alike is None:
                ell = lengths[i]
                near = np.maximum(lengths, ell) <= POOL_LENGTH_RATIO * np.minimum(lengths, ell)
                alike = np.flatnonzero((kind_of == kinds[i]) & near & with_runs)
                alike_of[key] = alike
            point_key = (kinds[i], int(lengths[i]), int(shape.point))
            if point_key not in own_of:
                own = alike[points[alike] == shape.point]
                own_of[point_key] = summary(own) if own.size else None
            mine = own_of[point_key]
            if mine is not None:
                plain, res_sum, n = mine
            else:
                if key not in summed:
                    summed[key] = summary(alike)
                plain, res_sum, n = summed[key]
        if n == 0:
            continue
        runs = errors[i]
        if runs and np.isfinite(runs).all() and max(runs) <= EXACT_MM:
            out[i] = float(np.exp(np.mean(np.log(np.maximum(runs, ZERO_MM)))))
            continue
        act = gap_activity[i] if gap_activity is not None else float("nan")
        if all(math.isfinite(v) for v in (plain, act, res_sum, take)):
            scaled.append(i)
            logs.append((res_sum + TAKE_PRIOR_RUNS * take) / (n + TAKE_PRIOR_RUNS))
        else:
            out[i] = plain
    if scaled:
        assert gap_activity is not None  # the activity is finite for every gap of ``scaled``
        acts_of = np.array([gap_activity[i] for i in scaled])
        values = ACTIVITY_SCALE * np.exp(np.array(logs) + beta * np.log(acts_of))
        for i, v in zip(scaled, values.tolist(), strict=True):
            out[i] = v
    return out


def _geomean(values: list[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    if not np.isfinite(v).all():
        return float("inf")
    return float(np.exp(np.mean(np.log(np.maximum(v, 1e-6)))))
