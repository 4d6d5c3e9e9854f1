"""Distance constraints on filled samples: segments learned from the take, or a skeleton's bones.

Markers on one body segment (a cluster, a rigid plate, the ends of a bone) keep a near-constant
distance. :func:`learn_distances` finds those pairs in the observed frames and records the
distribution of each distance (median and a robust spread, 1.4826 x the median absolute
deviation); :func:`skeleton_distances` adds a known skeleton's segments with its rest lengths.
After a fill, :func:`project_distances` moves filled samples, as little as possible, until each
constrained distance lies within ``median +- TOLERANCE_SPREADS x spread`` (exactly the rest
length for a bone); measured samples never move. The projection is position-based (Müller et al.
2007) in its Jacobi form: every violated pair is corrected along its own direction, the
correction going to whichever ends were filled (split evenly when both were), and each sample
moves by the mean of its corrections, a few dozen times.

This works at the Motion level (``(n_frames, n_points, 3)`` positions), so it applies to every
fill method alike; matrix-level solvers never see it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .motion import Skeleton
from .threads import ordered_map
from .units import conversion_factor

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: A pair is rigid when the robust spread of its distance is at most this fraction of it and
#: at most MAX_SPREAD_MM (long pairs across the body vary little relatively, but by centimetres).
MAX_RELATIVE_SPREAD = 0.005
MAX_SPREAD_MM = 0.5
#: ... and at most this fraction of those frames strays from the median by more than
#: TAIL_SPREADS times the allowed spread: the robust spread alone passes a pair that is
#: constant in most frames and not in the rest (CMU 16_01's knee to upper back, 0.3 mm in
#: median and 14 mm at the 95th percentile, 113 mm off in the frames of its gap).
TAIL_FRACTION = 0.05
TAIL_SPREADS = 4.0
#: ... and the two markers are seen together in at least this many frames (and this fraction).
MIN_FRAMES = 30
MIN_FRAME_FRACTION = 0.2
#: The loose tier: per gapped point, this many partners of distance std below BAND_MAX_STD_MM,
#: held within the BAND_QUANTILE and 1 - BAND_QUANTILE quantiles of their observed distances.
BAND_PARTNERS = 3
BAND_MAX_STD_MM = 10.0
BAND_QUANTILE = 0.01
#: Filled samples are projected into median +- this many spreads (the observed band).
TOLERANCE_SPREADS = 2.0
#: Frames used to learn the distributions, at most (evenly spaced).
LEARN_FRAMES = 1000
#: Above this many points, candidate pairs are the nearest neighbours only.
ALL_PAIRS_POINTS = 200
NEIGHBOURS = 12
#: Jacobi iterations of the projection.
ITERATIONS = 40
#: After them, the frames where a skeleton segment with a filled end is still off its length
#: by more than this share of it get Gauss-Seidel rounds over the skeleton's segments alone
#: (:func:`settle_segments`; the Jacobi mean of corrections stalls on a nearly collinear
#: wrist-hand-fingers chain: CMU 01_14's hand and fingers filled together were 12 mm off).
SEGMENT_TOLERANCE = 1e-3
SEGMENT_ROUNDS = 60
#: Frames projected at once (bounds memory).
CHUNK_FRAMES = 2000
#: Frames the settling's rounds take at a time (their arrays then stay in the cache: the
#: 100 x 100 000 take's first settling, 31 224 frames, 6.5-7.5 -> 4.7-5.4 s of CPU).
SWEEP_FRAMES = 1024


@dataclass
class Distance:
    """A pair of points whose distance a fill must respect."""

    a: int
    b: int
    length: float  # median (or the skeleton's rest length), in the motion's units
    spread: float  # 1.4826 x MAD over frames where both are measured (0 for a bone)
    n_frames: int  # frames where both are measured
    source: str  # "learned", "band", "skeleton" or "confirmed" (a segment the take holds)
    band: tuple[float, float] | None = None  # explicit [low, high] (the "band" tier)

    @property
    def tolerance(self) -> float:
        """Half-width of the band filled samples are held to."""
        return TOLERANCE_SPREADS * self.spread

    @property
    def limits(self) -> tuple[float, float]:
        """The distances filled samples are held between."""
        if self.band is not None:
            return self.band
        return max(0.0, self.length - self.tolerance), self.length + self.tolerance


@dataclass
class ConstraintReport:
    """What the constraints step of :func:`rankfill.fill` learned and did."""

    mode: str
    n_learned: int = 0
    n_skeleton: int = 0
    n_used: int = 0
    n_samples_moved: int = 0
    violation_before_mm: float = 0.0  # RMS distance outside the band, over filled pair samples
    violation_after_mm: float = 0.0
    pairs: list[dict[str, object]] | None = None

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly form."""
        return {
            "mode": self.mode,
            "n_learned": self.n_learned,
            "n_skeleton": self.n_skeleton,
            "n_used": self.n_used,
            "n_samples_moved": self.n_samples_moved,
            "violation_before_mm": self.violation_before_mm,
            "violation_after_mm": self.violation_after_mm,
            "pairs": self.pairs or [],
        }


def _learn_frames(measured: Mask) -> NDArray[np.intp]:
    n = measured.shape[0]
    if n <= LEARN_FRAMES:
        return np.arange(n)
    return np.linspace(0, n - 1, LEARN_FRAMES).astype(np.intp)


def _candidate_pairs(pos: Array, seen: Mask) -> NDArray[np.intp]:
    """``(n, 2)`` point pairs ``a < b`` worth testing."""
    n_points = pos.shape[1]
    if n_points <= ALL_PAIRS_POINTS:
        a, b = np.triu_indices(n_points, 1)
        return np.stack([a, b], axis=1)
    # Rigid partners are near each other: the nearest neighbours in a few frames.
    from scipy.spatial import cKDTree  # 0.2 s to import: only takes of many points need it

    found: set[tuple[int, int]] = set()
    for f in np.linspace(0, pos.shape[0] - 1, 5).astype(np.intp):
        idx = np.flatnonzero(seen[f])
        if idx.size < 2:
            continue
        k = min(NEIGHBOURS + 1, idx.size)
        _, nb = cKDTree(pos[f, idx]).query(pos[f, idx], k=k)
        for i, row in enumerate(np.atleast_2d(nb)):
            for j in row[1:]:
                p, q = int(idx[i]), int(idx[int(j)])
                found.add((min(p, q), max(p, q)))
    return np.array(sorted(found), dtype=np.intp).reshape(-1, 2)


def learn_distances(
    positions: Array,
    measured: Mask,
    *,
    max_relative_spread: float = MAX_RELATIVE_SPREAD,
    max_spread_mm: float = MAX_SPREAD_MM,
    max_stray_fraction: float = TAIL_FRACTION,
    units: str = "mm",
) -> list[Distance]:
    """Point pairs keeping a near-constant distance over the frames where both are measured.

    Parameters
    ----------
    positions
        ``(n_frames, n_points, 3)``.
    measured
        ``(n_frames, n_points)``: the samples to learn from (filled ones must be excluded).
    max_relative_spread
        A pair is kept when ``1.4826 * MAD(distance) <= max_relative_spread * median``
    max_spread_mm
        ... and ``1.4826 * MAD(distance) <= max_spread_mm`` (converted from mm to ``units``).
    max_stray_fraction
        ... and at most this fraction of the frames is farther than :data:`TAIL_SPREADS` times
        the allowed spread from the median (1 keeps a pair that only some frames break: an
        edit to repair).
    units
        Length unit of ``positions``.
    """
    max_spread = max_spread_mm * conversion_factor("mm", units)
    frames = _learn_frames(measured)
    pos = positions[frames]
    seen = measured[frames] & np.isfinite(pos).all(axis=2)
    pairs = _candidate_pairs(pos, seen)
    need = max(MIN_FRAMES, int(MIN_FRAME_FRACTION * frames.size))
    out: list[Distance] = []
    scale = frames.size / max(1, measured.shape[0])
    for start in range(0, pairs.shape[0], 4000):
        chunk = pairs[start : start + 4000]
        a, b = chunk[:, 0], chunk[:, 1]
        both = seen[:, a] & seen[:, b]  # (F, n)
        count = both.sum(axis=0)
        ok = count >= need
        if not ok.any():
            continue
        a, b, both, count = a[ok], b[ok], both[:, ok], count[ok]
        d = np.linalg.norm(pos[:, b] - pos[:, a], axis=2)
        d = np.where(both, d, np.nan)
        med = np.nanmedian(d, axis=0)
        spread = 1.4826 * np.nanmedian(np.abs(d - med), axis=0)
        allowed = np.minimum(max_relative_spread * med, max_spread)
        with np.errstate(invalid="ignore"):
            stray = np.abs(d - med) > TAIL_SPREADS * allowed
        keep = (
            (med > 0)
            & (spread <= allowed)
            & (stray.sum(axis=0) <= max_stray_fraction * both.sum(axis=0))
        )
        for i in np.flatnonzero(keep):
            out.append(
                Distance(
                    int(a[i]),
                    int(b[i]),
                    float(med[i]),
                    float(spread[i]),
                    round(count[i] / scale),
                    "learned",
                )
            )
    return out


def band_distances(
    positions: Array,
    measured: Mask,
    gapped: Mask,
    *,
    units: str = "mm",
    n_partners: int = BAND_PARTNERS,
    max_std_mm: float = BAND_MAX_STD_MM,
) -> list[Distance]:
    """The loose tier (after MocapRecovery, Tits et al. 2018): for each point with gaps, its
    ``n_partners`` partners of smallest distance standard deviation (below ``max_std_mm``) among
    the points measured in every frame of its gaps, each with the band of distances it kept
    (quantiles 1 % and 99 % over the frames where both are measured).

    ``gapped`` is ``(n_frames, n_points)``: the samples that will be filled.
    """
    max_std = max_std_mm * conversion_factor("mm", units)
    frames = _learn_frames(measured)
    out: list[Distance] = []
    for j in np.flatnonzero(gapped.any(axis=0)):
        during = gapped[:, j]
        cand = np.flatnonzero(measured[during].all(axis=0))
        cand = cand[cand != j]
        if cand.size == 0:
            continue
        both = measured[frames][:, cand] & measured[frames, j][:, None]
        d = np.linalg.norm(positions[frames][:, cand] - positions[frames, j][:, None], axis=2)
        d = np.where(both, d, np.nan)
        count = both.sum(axis=0)
        ok = count >= max(MIN_FRAMES, int(MIN_FRAME_FRACTION * frames.size))
        if not ok.any():
            continue
        with np.errstate(invalid="ignore"):
            std = np.where(ok, np.nanstd(np.where(ok[None, :], d, 0.0), axis=0), np.inf)
        for i in np.argsort(std, kind="stable")[:n_partners]:
            if not std[i] < max_std:
                break
            lo, hi = np.nanquantile(d[:, i], [BAND_QUANTILE, 1.0 - BAND_QUANTILE])
            k, jj = int(cand[i]), int(j)
            out.append(
                Distance(
                    min(jj, k),
                    max(jj, k),
                    float(np.nanmedian(d[:, i])),
                    float(std[i]),
                    int(count[i]),
                    "band",
                    (float(lo), float(hi)),
                )
            )
    return out


def skeleton_distances(positions: Array, measured: Mask, skeleton: Skeleton) -> list[Distance]:
    """A skeleton's segments, with its rest lengths (else the median over measured frames)."""
    lengths = rest_lengths(positions, measured, skeleton)
    out = []
    for (a, b), ell in zip(skeleton.edges, lengths, strict=True):
        if np.isfinite(ell) and ell > 0:
            n = int((measured[:, a] & measured[:, b]).sum())
            out.append(Distance(min(a, b), max(a, b), float(ell), 0.0, n, "skeleton"))
    return out


#: Ratios of stated to measured bone lengths :func:`rest_lengths` takes the stated ones within.
STATED_LENGTH_BAND = (0.9, 1.1)


def rest_lengths(
    positions: Array,
    measured: Mask,
    skeleton: Skeleton,
    band: tuple[float, float] = STATED_LENGTH_BAND,
) -> Array:
    """Rest length of each segment: the skeleton's, or the median over frames where both ends
    were measured (NaN when there is no such frame).

    Stated lengths whose median ratio to the measured ones is outside ``band`` (by default
    more than 10 % off: a skeleton in other units than its motion, or of another subject) are
    not used: the measured medians are, with a warning, since projecting onto wrong lengths
    would drag every filled sample off its trajectory.
    """
    out = np.full(len(skeleton.edges), np.nan)
    for k, (a, b) in enumerate(skeleton.edges):
        both = measured[:, a] & measured[:, b]
        if both.any():
            out[k] = float(
                np.median(np.linalg.norm(positions[both, a] - positions[both, b], axis=1))
            )
    if skeleton.lengths is None:
        return out
    stated = np.asarray(skeleton.lengths, dtype=np.float64)
    ok = np.isfinite(out) & (out > 0) & np.isfinite(stated) & (stated > 0)
    if ok.any():
        ratio = float(np.median(stated[ok] / out[ok]))
        if not band[0] <= ratio <= band[1]:
            warnings.warn(
                f"the skeleton's bone lengths are {ratio:.3g} x those measured in the motion "
                "(other units?); filled samples are held to the measured lengths instead",
                stacklevel=2,
            )
            return out
    return stated


def merge(*tiers: list[Distance]) -> list[Distance]:
    """Tiers in order of trust (skeleton, exact learned, bands); a pair already given by an
    earlier tier is dropped."""
    have: set[tuple[int, int]] = set()
    out: list[Distance] = []
    for tier in tiers:
        for c in tier:
            if (c.a, c.b) not in have:
                have.add((c.a, c.b))
                out.append(c)
    return out


def confirmed(learned: list[Distance], segments: list[Distance]) -> list[Distance]:
    """The distances of ``learned`` that confirm one of a skeleton's ``segments`` (the same
    pair, a spread of at most :data:`EXACT_SPREAD` and a length within
    :data:`SEGMENT_TOLERANCE` of the segment's), as the source ``"confirmed"``: held as the
    take's own distances, they settle as they would without the skeleton."""
    stated = {(c.a, c.b): c.length for c in segments}
    return [
        replace(c, source="confirmed")
        for c in learned
        if (c.a, c.b) in stated
        and c.spread <= EXACT_SPREAD * c.length
        and abs(c.length - stated[(c.a, c.b)]) <= SEGMENT_TOLERANCE * stated[(c.a, c.b)]
    ]


def _violation(d: Array, lo: Array, hi: Array) -> Array:
    norm = np.linalg.norm(d, axis=-1)
    return np.asarray(norm - np.clip(norm, lo, hi))


def project_distances(
    positions: Array,
    filled: Mask,
    constraints: list[Distance],
    *,
    units: str = "mm",
    iterations: int = ITERATIONS,
    workers: int = 1,
) -> ConstraintReport:
    """Move filled samples (in place) into the distance bands of ``constraints``.

    Parameters
    ----------
    positions
        ``(n_frames, n_points, 3)``, modified in place at ``filled`` samples only.
    filled
        ``(n_frames, n_points)``: the samples that may move.
    constraints
        Pairs and their bands (see :class:`Distance`).
    units
        Length unit of ``positions`` (the report is in mm).
    iterations
        Jacobi iterations.
    workers
        Threads projecting chunks of frames at once (each chunk is on its own; the same
        numbers as one thread).
    """
    report = ConstraintReport(mode="")
    cons = [c for c in constraints if filled[:, c.a].any() or filled[:, c.b].any()]
    report.n_used = len(cons)
    if not cons:
        return report
    n_points = positions.shape[1]
    a = np.array([c.a for c in cons], dtype=np.intp)
    b = np.array([c.b for c in cons], dtype=np.intp)
    lo = np.array([c.limits[0] for c in cons])
    hi = np.array([c.limits[1] for c in cons])
    rows = np.flatnonzero((filled[:, a] | filled[:, b]).any(axis=1))
    to_mm = conversion_factor(units, "mm")

    def chunk(s: int) -> tuple[Array, float, float, int, int]:
        fr = rows[s : s + CHUNK_FRAMES]
        sub = positions[fr]
        fl = filled[fr]
        fa, fb = fl[:, a], fl[:, b]
        active = (fa | fb) & np.isfinite(sub[:, a, 0]) & np.isfinite(sub[:, b, 0])
        # Only the (frame, pair) terms with a filled end do anything: work on those alone, the
        # samples flattened to frame * n_points + point.
        t_frame, t_pair = np.nonzero(active)
        ia = t_frame * n_points + a[t_pair]
        ib = t_frame * n_points + b[t_pair]
        both = fa[t_frame, t_pair] & fb[t_frame, t_pair]
        wa = np.where(both, 0.5, fa[t_frame, t_pair].astype(np.float64))
        wb = np.where(both, 0.5, fb[t_frame, t_pair].astype(np.float64))
        tlo, thi = lo[t_pair], hi[t_pair]
        full = np.where(np.isfinite(sub), sub, 0.0).reshape(fr.size * n_points, 3)
        # The iterations touch the samples of the terms alone: renumbered to those, each
        # round costs what the terms hold, not the chunk's every sample (the same sums, in
        # the same order, so the same bits).
        used, inverse = np.unique(np.concatenate([ia, ib]), return_inverse=True)
        ia, ib = inverse[: ia.size], inverse[ia.size :]
        n_samples = used.size
        work = full[used]
        v0 = _violation(work[ib] - work[ia], tlo, thi)
        # The terms of the frames still moving: a frame stops when none of its pairs is out of
        # its band (its samples then stay as they are), so each frame's result is its own,
        # whatever else is projected with it.
        live = np.arange(t_frame.size)
        for _ in range(iterations):
            la, lb = ia[live], ib[live]
            d = work[lb] - work[la]  # (terms, 3)
            norm = np.linalg.norm(d, axis=1)
            target = np.clip(norm, tlo[live], thi[live])
            with np.errstate(invalid="ignore", divide="ignore"):
                factor = np.where(norm > 1e-12, (norm - target) / norm, 0.0)
            viol = np.abs(factor) > 1e-9
            moving = np.zeros(fr.size, dtype=bool)
            moving[t_frame[live[viol]]] = True
            keep = moving[t_frame[live]]
            if not keep.any():
                break
            if not keep.all():
                live, la, lb = live[keep], la[keep], lb[keep]
                d, factor, viol = d[keep], factor[keep], viol[keep]
            lwa, lwb = wa[live], wb[live]
            corr = factor[:, None] * d
            # Each sample moves by the mean of the corrections of its *violated* pairs: pairs
            # already in their band must not slow the others down.
            count = np.bincount(la[viol & (lwa > 0)], minlength=n_samples) + np.bincount(
                lb[viol & (lwb > 0)], minlength=n_samples
            )
            count = np.maximum(count, 1.0)
            delta = np.stack(
                [
                    np.bincount(la, lwa * corr[:, c], n_samples)
                    - np.bincount(lb, lwb * corr[:, c], n_samples)
                    for c in range(3)
                ],
                axis=1,
            )
            work += delta / count[:, None]
        v1 = _violation(work[ib] - work[ia], tlo, thi)
        full[used] = work
        new = np.where(fl[:, :, None] & np.isfinite(sub), full.reshape(sub.shape), sub)
        # (A missing sample left NaN is not moved: NaN != NaN.)
        moved = int(np.count_nonzero(np.any(new != sub, axis=2) & fl))
        return new, float(np.sum(v0**2)), float(np.sum(v1**2)), int(v0.size), moved

    sq_before = sq_after = 0.0
    n_terms = 0
    moved = 0
    starts = range(0, rows.size, CHUNK_FRAMES)
    before = positions[rows].copy() if SETTLE_SEGMENTS else None
    # In chunk order: the sums below are those of one thread.
    for s, (new, sq0, sq1, terms, n_moved) in zip(
        starts, ordered_map(chunk, starts, workers), strict=True
    ):
        sq_before += sq0
        sq_after += sq1
        n_terms += terms
        moved += n_moved
        positions[rows[s : s + CHUNK_FRAMES]] = new
    if before is not None and settle_segments(positions, filled, cons):
        # Recounted over every term: the settled frames' distances changed.
        sub = positions[rows]
        d = sub[:, b] - sub[:, a]
        live = (filled[rows][:, a] | filled[rows][:, b]) & np.isfinite(d).all(axis=2)
        sq_after = float(np.sum(_violation(d, lo, hi)[live] ** 2))
        changed = np.any(sub != before, axis=2) & filled[rows] & np.isfinite(sub).all(axis=2)
        moved = int(np.count_nonzero(changed))
    if n_terms:
        report.violation_before_mm = float(np.sqrt(sq_before / n_terms)) * to_mm
        report.violation_after_mm = float(np.sqrt(sq_after / n_terms)) * to_mm
    report.n_samples_moved = moved
    return report


#: Whether :func:`project_distances` settles the skeleton's segments after its rounds.
SETTLE_SEGMENTS = True
#: A learned distance whose spread is at most this fraction of it is fixed by the skeleton (no
#: degree of freedom between its ends, or none the take moves): :func:`settle_segments` holds
#: it with the segments.
EXACT_SPREAD = 1e-4
#: Rounds over the segments and those distances, in multiples of the segments' own.
EXACT_ROUNDS = 4
#: Gauss-Seidel rounds stop in a frame whose worst violation 10 rounds cut by less than this.
STALL = 0.97


def settle_segments(
    positions: Array, movable: Mask, constraints: list[Distance], rounds: int = SEGMENT_ROUNDS
) -> int:
    """Gauss-Seidel rounds (in place) in the frames where a skeleton segment among
    ``constraints`` (without a skeleton: a distance learned rigid to rounding, see
    :func:`_exact_pairs`) with a ``movable`` end is off its length by more than
    :data:`SEGMENT_TOLERANCE` of it: over the segments and the distances learned rigid to
    rounding, then over the segments alone. Each pair
    in turn moves its movable ends along it by the gap (halves when both may move), as
    :func:`rankfill.ik.weighted_lengths` does per point. Returns the number of frames
    settled."""
    segs = [c for c in constraints if c.source == "skeleton" and c.length > 0]
    exact = _exact_pairs(positions, movable, constraints)
    # Without a skeleton, the distances learned rigid to rounding are its segments (a joint
    # take's bones, a model's rigid points).
    segs = segs or exact
    if not segs:
        return 0
    a = np.array([c.a for c in segs], dtype=np.intp)
    b = np.array([c.b for c in segs], dtype=np.intp)
    length = np.array([c.length for c in segs])
    seen: Mask = np.asarray(np.isfinite(positions).all(axis=2))
    mv: Mask = np.asarray(movable & seen)
    with np.errstate(invalid="ignore"):
        norm = np.linalg.norm(positions[:, b] - positions[:, a], axis=2)
        off = (np.abs(norm - length) > SEGMENT_TOLERANCE * length) & (mv[:, a] | mv[:, b])
    frames = np.flatnonzero((off & seen[:, a] & seen[:, b]).any(axis=1))
    if not frames.size:
        return 0
    # The distances learned rigid to rounding (:data:`EXACT_SPREAD`) take part first: moved
    # along the segments alone, a joint slid off the distances no bone holds (CMU 05_02's
    # shoulder, rigid with the upper back: 0.9 mm off it after the settling, its gap's error
    # 1.6 -> 2.1 mm). Looser learned distances are not held exactly: a band is of the frames
    # seen, which a gap's pose may leave (135_04's root to its upper back: 238.4-239.3 mm
    # seen, 235.5-237.4 in a gap; pulled into the band, the root went 0.0 -> 1.5 mm off). The
    # segments alone then settle again.
    sub = np.where(seen[frames][:, :, None], positions[frames], 0.0)
    m = mv[frames]
    every = segs + [c for c in exact if c not in segs]
    # (More pairs, more rounds: at 60, CMU 01_01's segments were still 1.9e-3 off and its
    # filled joints 0.35 mm off where 240 rounds leave 0.31.)
    _gauss_seidel(sub, m, seen[frames], every, EXACT_ROUNDS * rounds)
    if len(every) > len(segs):
        # Where those distances and the segments disagree (a skeleton's stated lengths against
        # the take's), the segments have the last word.
        with np.errstate(invalid="ignore"):
            norm = np.linalg.norm(sub[:, b] - sub[:, a], axis=2)
        still = (
            (np.abs(norm - length) > SEGMENT_TOLERANCE * length)
            & (m[:, a] | m[:, b])
            & seen[frames][:, a]
            & seen[frames][:, b]
        )
        redo = np.flatnonzero(still.any(axis=1))
        if redo.size:
            part = sub[redo]
            _gauss_seidel(part, m[redo], seen[frames][redo], segs, rounds)
            sub[redo] = part
    positions[frames] = np.where(m[:, :, None], sub, positions[frames])
    return int(frames.size)


def _exact_pairs(positions: Array, movable: Mask, constraints: list[Distance]) -> list[Distance]:
    """The learned distances of ``constraints`` rigid to rounding: spread at most
    :data:`EXACT_SPREAD` of the distance, and in every frame where both ends are seen and not
    ``movable`` within :data:`SEGMENT_TOLERANCE` of it (a degree of freedom the take moves in a
    few frames only passes the spread)."""
    cand = [
        c
        for c in constraints
        if c.source in ("learned", "confirmed")
        and c.length > 0
        and c.spread <= EXACT_SPREAD * c.length
    ]
    if not cand:
        return []
    a = np.array([c.a for c in cand], dtype=np.intp)
    b = np.array([c.b for c in cand], dtype=np.intp)
    length = np.array([c.length for c in cand])
    fixed = np.isfinite(positions).all(axis=2) & ~movable
    with np.errstate(invalid="ignore"):
        off = np.abs(np.linalg.norm(positions[:, b] - positions[:, a], axis=2) - length)
    off = np.where(fixed[:, a] & fixed[:, b], off, 0.0)
    ok = off.max(axis=0) <= SEGMENT_TOLERANCE * length
    return [c for c, keep in zip(cand, ok, strict=True) if keep]


def _gauss_seidel(
    sub: Array, movable: Mask, seen: Mask, pairs: list[Distance], rounds: int
) -> None:
    """Gauss-Seidel rounds (in place) over ``pairs`` in the frames of ``sub``: each pair in
    turn moves its ``movable`` ends along it into its band (halves when both may move)."""
    a = np.array([c.a for c in pairs], dtype=np.intp)
    b = np.array([c.b for c in pairs], dtype=np.intp)
    lo = np.array([c.limits[0] for c in pairs])
    hi = np.array([c.limits[1] for c in pairs])
    both = seen[:, a] & seen[:, b]
    share_a = np.where(movable[:, a] & movable[:, b], 0.5, movable[:, a].astype(np.float64))
    share_b = np.where(movable[:, a] & movable[:, b], 0.5, movable[:, b].astype(np.float64))
    share_a, share_b = share_a * both, share_b * both
    # The rounds work on the pairs' points alone, laid out (point, coordinate, frame): a
    # pair's ends are then contiguous rows over the frames, not 3 values in every frame's
    # row of all points (4.5 x faster on the 100 x 100 000 take's 31 224 frames, the same
    # numbers to rounding).
    points = np.unique(np.concatenate([a, b]))
    ia, ib = np.searchsorted(points, a), np.searchsorted(points, b)
    # Each frame is on its own: every 10 rounds the frames whose pairs are all in their bands
    # (to a tenth of the tolerance) leave, and only the pairs with a movable end in the
    # frames left move anything.
    live = np.flatnonzero((share_a + share_b).any(axis=1))
    # Gathered once: the frames that leave keep their values in ``work`` (columns ``cols`` of
    # it are the frames still going), written back at the end.
    work_all = np.ascontiguousarray(sub[live][:, points].transpose(1, 2, 0))
    sa_all, sb_all = np.ascontiguousarray(share_a[live].T), np.ascontiguousarray(share_b[live].T)
    cols = np.arange(live.size)
    last = np.full(live.size, np.inf)
    done = 0
    while cols.size and done < rounds:
        whole = cols.size == live.size
        work = work_all if whole else np.ascontiguousarray(work_all[:, :, cols])
        sa, sb = (sa_all, sb_all) if whole else (sa_all[:, cols], sb_all[:, cols])
        active = np.flatnonzero((sa + sb).any(axis=1))
        # Pairs of one class share no point: each class is one step of the sweep.
        classes = [active[k] for k in _disjoint_classes(a[active], b[active])]
        # Each frame's steps are its own: the rounds run block by block of frames, whose
        # arrays stay in the cache through them. (Blocks on two threads were slower.)
        for f in range(0, cols.size, SWEEP_FRAMES):
            part = slice(f, f + SWEEP_FRAMES)
            block = np.ascontiguousarray(work[:, :, part])
            _sweep(
                block,
                sa[:, part],
                sb[:, part],
                classes,
                ia,
                ib,
                lo,
                hi,
                min(10, int(rounds) - done),
            )
            work[:, :, part] = block
        done += 10
        if not whole:
            work_all[:, :, cols] = work
        d = work[ib[active]] - work[ia[active]]
        n = np.sqrt(np.einsum("kcn,kcn->kn", d, d))
        band = np.clip(n, lo[active, None], hi[active, None])
        off = np.abs(n - band) * (sa + sb)[active]
        worst = (off / (0.1 * SEGMENT_TOLERANCE * hi[active, None])).max(axis=0, initial=0.0)
        # A frame also leaves when its 10 rounds cut its worst violation by less than
        # 1 - STALL: pairs that cannot all be met there (a 100 x 20 000 take kept 1881 of
        # 2762 frames going for all 240 rounds).
        going = (worst > 1.0) & (worst < STALL * last)
        cols, last = cols[going], worst[going]
    if live.size:
        frames = sub[live]
        frames[:, points] = work_all.transpose(2, 0, 1)
        sub[live] = frames


def _sweep(
    work: Array,
    sa: Array,
    sb: Array,
    classes: list[NDArray[np.intp]],
    ia: NDArray[np.intp],
    ib: NDArray[np.intp],
    lo: Array,
    hi: Array,
    rounds: int,
) -> None:
    """:func:`_gauss_seidel`'s ``rounds`` over its pair ``classes`` in a block of frames, in
    place: ``work`` laid out (point, coordinate, frame), the shares ``sa``, ``sb`` (pair,
    frame)."""
    for _ in range(rounds):
        for k in classes:
            pa, pb = ia[k], ib[k]
            # A class's points are distinct: each end is read once and written once.
            ends_a, ends_b = np.take(work, pa, axis=0), np.take(work, pb, axis=0)
            d = ends_b - ends_a
            n = np.sqrt(np.einsum("kcn,kcn->kn", d, d))
            f = (n - np.clip(n, lo[k, None], hi[k, None])) / np.maximum(n, 1e-12)
            corr = f[:, None, :] * d
            ends_a += sa[k, None, :] * corr
            ends_b -= sb[k, None, :] * corr
            work[pa], work[pb] = ends_a, ends_b


def _disjoint_classes(a: NDArray[np.intp], b: NDArray[np.intp]) -> list[NDArray[np.intp]]:
    """The pairs ``(a[i], b[i])`` in classes of pairs that share no point (greedy, in order:
    each pair takes the first class neither of its points is in yet)."""
    used: dict[int, set[int]] = {}
    classes: list[list[int]] = []
    for i, (p, q) in enumerate(zip(a.tolist(), b.tolist(), strict=True)):
        taken = used.setdefault(p, set()) | used.setdefault(q, set())
        c = next(c for c in range(len(classes) + 1) if c not in taken)
        if c == len(classes):
            classes.append([])
        classes[c].append(i)
        used[p].add(c)
        used[q].add(c)
    return [np.asarray(c, dtype=np.intp) for c in classes]


@dataclass
class BoneReport:
    """What :func:`project_bone_lengths` did."""

    n_edges: int
    n_samples_moved: int
    length_error_before: float  # RMS over filled segment samples, in the motion's units
    length_error_after: float

    def as_dict(self) -> dict[str, float | int]:
        """JSON-friendly form."""
        return {
            "n_edges": self.n_edges,
            "n_samples_moved": self.n_samples_moved,
            "length_error_before": self.length_error_before,
            "length_error_after": self.length_error_after,
        }


def project_bone_lengths(
    positions: Array, filled: Mask, skeleton: Skeleton, iterations: int = 4 * ITERATIONS
) -> BoneReport:
    """Move filled samples (in place) so that a skeleton's segments keep their rest lengths.

    The skeleton-only form of :func:`project_distances` (lengths in the positions' units).
    """
    measured = ~filled & np.isfinite(positions).all(axis=2)
    cons = skeleton_distances(positions, measured, skeleton)
    rep = project_distances(positions, filled, cons, units="mm", iterations=iterations)
    return BoneReport(
        rep.n_used, rep.n_samples_moved, rep.violation_before_mm, rep.violation_after_mm
    )


def hold_learned(
    matrix: Array, observed: NDArray[np.bool_], *, units: str = "mm"
) -> dict[str, float]:
    """Hold the unobserved points of a ``(3P, F)`` motion matrix to the distances learned from
    its observed ones (in place): what :func:`rankfill.fill` does at the Motion level, for a
    caller of the matrix API (``complete(method="auto")``) who has no Motion.

    ``observed`` is the matrix's mask; a point counts as measured in a frame when its three
    rows are. Returns ``n_learned``, ``n_used`` and the RMS violations before and after, in mm.
    """
    n_rows, n_frames = matrix.shape
    n_points = n_rows // 3
    pos = np.ascontiguousarray(matrix.reshape(n_points, 3, n_frames).transpose(2, 0, 1))
    measured = np.asarray(observed.reshape(n_points, 3, n_frames).all(axis=1)).T
    seen = np.where(measured[..., None], pos, np.nan)
    gapped = ~measured
    found = merge(
        learn_distances(seen, measured, units=units),
        band_distances(seen, measured, gapped, units=units),
    )
    out: dict[str, float] = {"n_learned": float(len(found)), "n_used": 0.0}
    if not found:
        return out
    rep = project_distances(pos, gapped & np.isfinite(pos).all(axis=2), found, units=units)
    matrix[...] = pos.transpose(1, 2, 0).reshape(n_rows, n_frames)
    out.update(
        n_used=float(rep.n_used),
        n_samples_moved=float(rep.n_samples_moved),
        violation_before_mm=float(rep.violation_before_mm),
        violation_after_mm=float(rep.violation_after_mm),
    )
    return out
