"""Building blocks shared by the ``lowrank`` and ``auto`` solvers.

Everything here works on a motion-style matrix ``(n_rows, n_frames)`` whose unobserved entries
hold anything (they are never read) and a boolean mask (True = observed). When ``n_rows`` is a
multiple of 3 the rows are taken as point triplets ``(x, y, z)`` in the layout of
:meth:`rankfill.Motion.to_matrix`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PchipInterpolator

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]


def is_triplets(n_rows: int) -> bool:
    """Whether rows can be read as point triplets."""
    return n_rows >= 3 and n_rows % 3 == 0


def pchip_start(matrix: Array, mask: Mask) -> Array:
    """Fill each row over time with PCHIP through its observed samples, holding the end values.

    Rows with one observed sample are held at it. Rows with none get a finite guess: for point
    triplets the per-frame mean of the other points' same coordinate (the body centroid), else
    the mean of all observed values. No matrix-level method can do better for such a row
    (any value is consistent with the data); :func:`rankfill.fill` never passes one.
    """
    out = np.array(matrix, dtype=np.float64, copy=True)
    n_rows = out.shape[0]
    rows = np.flatnonzero(~mask.all(axis=1))
    if rows.size == 0:
        return out
    # Rows sharing a mask (the x, y, z of one point) share one interpolator call.
    groups: dict[bytes, list[int]] = {}
    for i in rows:
        groups.setdefault(np.packbits(mask[i]).tobytes(), []).append(int(i))
    empty: list[int] = []
    for group in groups.values():
        members = np.asarray(group, dtype=np.intp)
        obs = np.flatnonzero(mask[members[0]])
        if obs.size == 0:
            empty.extend(group)
            continue
        miss = np.flatnonzero(~mask[members[0]])
        if obs.size == 1:
            out[np.ix_(members, miss)] = out[members, obs[0]][:, None]
            continue
        tq = np.clip(miss, obs[0], obs[-1]).astype(np.float64)
        if obs.size == 2:
            y = out[np.ix_(members, obs)]
            w = (tq - obs[0]) / (obs[1] - obs[0])
            out[np.ix_(members, miss)] = y[:, :1] * (1 - w) + y[:, 1:] * w
        else:
            knots = local_knots(obs, tq)
            y = out[np.ix_(members, obs[knots])]
            out[np.ix_(members, miss)] = PchipInterpolator(obs[knots], y, axis=1)(tq)
    if empty:
        full = np.setdiff1d(np.arange(n_rows), empty)
        if is_triplets(n_rows):
            for j in empty:
                same = full[full % 3 == j % 3]
                out[j] = out[same].mean(axis=0) if same.size else float(matrix[mask].mean())
        else:
            out[empty] = float(matrix[mask].mean())
    return out


def local_knots(t: NDArray[Any], tq: NDArray[Any]) -> NDArray[np.intp]:
    """The knots of ``t`` (sorted, at least 3) that PCHIP at the times ``tq`` (within
    ``t[0] .. t[-1]``) reads: the two ends of each query's interval and one more on either side.

    A PCHIP piece depends on its two knots and on their slopes, and the slope at a knot on its
    two neighbours (at an end of ``t``, on the two next knots); every other formula is
    elementwise. Interpolating through these knots only therefore gives the same numbers as
    through all of them, at a cost that grows with the gaps rather than with the take.
    """
    n = t.size
    k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, n - 2)
    need = np.zeros(n, dtype=bool)
    for offset in (-1, 0, 1, 2):
        need[np.clip(k + offset, 0, n - 1)] = True
    return np.flatnonzero(need)


def local_pchip(t: Array, y: Array, tq: Array) -> Array:
    """PCHIP through ``(t, y)`` (``y`` is ``(n_obs, n_rows)``) at ``tq`` strictly within ``t``:
    :func:`rankfill.solvers.interp.interpolate_rows`'s ``"pchip"`` through
    :func:`local_knots` only (the same numbers)."""
    if t.size < 3:
        return np.asarray(PchipInterpolator(t, y, axis=0, extrapolate=False)(tq))
    knots = local_knots(t, tq)
    return np.asarray(PchipInterpolator(t[knots], y[knots], axis=0, extrapolate=False)(tq))


def frame_centroid(z: Array) -> Array:
    """Per-frame mean over points of each coordinate, ``(3, n_frames)``."""
    return np.asarray(z.reshape(-1, 3, z.shape[1]).mean(axis=0), dtype=np.float64)


def _remove(z: Array, c: Array) -> Array:
    return (z.reshape(-1, 3, z.shape[1]) - c).reshape(z.shape)


def _add(z: Array, c: Array) -> Array:
    return (z.reshape(-1, 3, z.shape[1]) + c).reshape(z.shape)


def top_subspace(x: Array, rank: int, u0: Array | None = None) -> Array:
    """Orthonormal basis ``(n_rows, rank)`` of the dominant left singular subspace of ``x``.

    With a warm start ``u0`` one block power step is taken (cost ``O(n_rows n_cols rank)``);
    without one, the eigenvectors of the small Gram matrix ``x x^T`` (motion matrices are wide)
    or a thin SVD when the matrix is not wide.
    """
    m, n = x.shape
    if u0 is not None and u0.shape[1] == rank:
        q, _ = np.linalg.qr(x @ (x.T @ u0))
        return q
    if m <= n:
        _, u = np.linalg.eigh(x @ x.T)
        return u[:, ::-1][:, :rank].copy()
    u, _, _ = np.linalg.svd(x, full_matrices=False)
    return u[:, :rank].copy()


@dataclass
class ImputeResult:
    """State of a hard-impute run (see :func:`hard_impute`)."""

    z: Array  # observed entries as given, missing ones the current estimate
    low: Array  # the rank-r model (translation added back)
    u: Array  # basis of the model's (centred) column space
    n_iter: int
    converged: bool
    history: list[float] = field(default_factory=list)


def hard_impute(
    matrix: Array,
    mask: Mask,
    rank: int,
    z0: Array,
    *,
    center: bool,
    max_iter: int = 200,
    tol: float = 1e-4,
    u0: Array | None = None,
    accelerate: bool = True,
) -> ImputeResult:
    """Iterative rank-``rank`` fill: ``Z[miss] <- P_r(Z - c)[miss] + c`` until it settles.

    ``c`` is the per-frame centroid of the points when ``center`` (translation is not low rank
    across a whole take). The rank-r projection uses a warm-started block power step per
    iteration instead of a full SVD, which is what makes hundreds of iterations on
    ``300 x 12000`` windows affordable. With ``accelerate`` the update of the missing entries is
    over-relaxed (factor up to 1.9, reset whenever a step makes the change grow), a standard
    speed-up of EM-type fixed-point iterations.

    Stops when the relative change of the missing entries, ``||dZ|| / ||Z_miss||`` measured on
    the centred data's scale, falls below ``tol``.
    """
    z = np.array(z0, dtype=np.float64, copy=True)
    miss = ~mask
    z[mask] = matrix[mask]
    rank = max(1, min(rank, min(z.shape)))
    scale = float(np.linalg.norm(_remove(z, frame_centroid(z)) if center else z))
    scale = scale * np.sqrt(max(miss.sum(), 1) / z.size) + 1e-300
    u = u0
    history: list[float] = []
    omega = 1.0
    prev = np.inf
    converged = False
    low = z
    n_iter = 0
    for it in range(1, max_iter + 1):
        n_iter = it
        c = frame_centroid(z) if center else None
        zc = _remove(z, c) if c is not None else z
        u = top_subspace(zc, rank, u)
        low = u @ (u.T @ zc)
        if c is not None:
            low = _add(low, c)
        if not miss.any():
            converged = True
            break
        d = low[miss] - z[miss]
        change = float(np.linalg.norm(d)) / scale
        history.append(change)
        if accelerate:
            omega = min(omega * 1.15, 1.9) if change < prev else 1.0
        prev = change
        z[miss] += omega * d
        if change < tol:
            converged = True
            break
    assert u is not None
    return ImputeResult(z=z, low=low, u=u, n_iter=n_iter, converged=converged, history=history)


def make_holdout(
    mask: Mask,
    unit_rows: int,
    rng: np.random.Generator,
    *,
    max_fraction: float = 0.1,
    min_runs: int = 8,
) -> Mask:
    """Hide observed samples in runs shaped like the real gaps, for validation.

    Parameters
    ----------
    mask
        Observation mask ``(n_rows, n_frames)``.
    unit_rows
        3 when the gaps are per point (whole triplets missing together), else 1 (per entry).
    rng
        Random generator.
    max_fraction
        At most this fraction of the observed samples is hidden.
    min_runs
        At least this many runs are attempted even when the data has fewer gaps.

    Returns
    -------
    Boolean mask of the hidden samples (a subset of ``mask``). Each hidden run is flanked by
    observed samples of its unit, lies in frames where other units stay observed, and no unit
    loses more than half of its observed samples.
    """
    n_frames = mask.shape[1]
    units = mask.reshape(-1, unit_rows, n_frames)[:, 0, :]
    pad = np.zeros((units.shape[0], 1), dtype=np.int8)
    edges = np.diff(np.hstack([pad, (~units).astype(np.int8), pad]), axis=1)
    # The frame of each edge, ordered by frame then unit (as np.nonzero of ``edges.T``): 1-D
    # searches of the flattened array, several times faster than 2-D ones on scattered gaps.
    across = np.ascontiguousarray(edges.T)
    n_units = across.shape[1]
    lengths = (
        np.flatnonzero(across == -1) // n_units - np.flatnonzero(across == 1) // n_units
    ).astype(np.int64)
    budget = int(max_fraction * units.sum())
    if lengths.size == 0 or budget < 1 or n_frames < 3:
        return np.zeros_like(mask)
    # Observed runs of each unit, in row-major order (unit, then start): a start a is valid for
    # a hidden run of ell frames when samples a-1 .. a+ell are observed (flanked like a real
    # gap), i.e. a-1 lies in the first L - ell - 1 samples of a run of L.
    step = np.diff(np.hstack([pad, units.astype(np.int8), pad]), axis=1)
    width = step.shape[1]
    run_unit, run_start = np.divmod(np.flatnonzero(step == 1), width)
    run_len = np.flatnonzero(step == -1) % width - run_start
    # Hide runs in the units that have gaps: those are the ones whose fill is judged, and
    # hiding runs in the others would leave every unit with a gap, which a real take does not
    # (local PCA, for one, then loses the complete markers it learns from).
    gapped: Mask = np.asarray((~units).any(axis=1))
    if gapped.any() and not gapped.all():
        chosen = gapped[run_unit]
        run_unit, run_start, run_len = run_unit[chosen], run_start[chosen], run_len[chosen]
    # Python rows and lists for the checks of each candidate run: most runs are a few frames
    # (scattered entries: 1-3), where numpy's per-call cost was most of the work.
    per_frame: list[int] = units.sum(axis=0).tolist()
    cap_unit: list[int] = (units.sum(axis=1) // 2).tolist()
    used = [0] * units.shape[0]
    hidden = [bytearray(n_frames) for _ in range(units.shape[0])]
    n_target = max(min_runs, lengths.size)
    sampled = rng.choice(np.minimum(lengths, max(1, n_frames // 4)), size=n_target)
    total = 0
    for ell in rng.permutation(np.unique(sampled)):
        ell = int(ell)
        want = int((sampled == ell).sum())
        count = np.maximum(run_len - ell - 1, 0)
        n_starts = int(count.sum())
        if n_starts == 0:
            continue
        # A sample of the starts, not a permutation of all of them (long takes have millions),
        # numbered in row-major order and found by their run.
        pick = rng.choice(n_starts, size=min(n_starts, 3 * want), replace=False)
        ends = np.cumsum(count)
        run = np.searchsorted(ends, pick, side="right")
        pick_unit = run_unit[run]
        pick_start = run_start[run] + pick - (ends[run] - count[run]) + 1
        got = 0
        for u, a in zip(pick_unit.tolist(), pick_start.tolist(), strict=True):
            b = a + ell
            if got >= want or total + ell > budget:
                break
            if (
                any(hidden[u][a - 1 : b + 1])
                or used[u] + ell > cap_unit[u]
                or min(per_frame[a:b]) < 2
            ):
                continue
            hidden[u][a:b] = b"\x01" * ell
            per_frame[a:b] = [v - 1 for v in per_frame[a:b]]
            used[u] += ell
            total += ell
            got += 1
    hide = np.frombuffer(b"".join(hidden), dtype=np.uint8).reshape(units.shape).astype(bool)
    return np.repeat(hide, unit_rows, axis=0) if unit_rows > 1 else hide


def edge_runs(missing: Mask) -> tuple[Mask, NDArray[np.int64], NDArray[np.int64]]:
    """Gaps that touch the start or the end of the take (no measurement on one side).

    Returns the mask of missing entries in such runs and the lengths of the leading and of the
    trailing runs (rows missing everywhere are not counted: nothing is known about them).
    """
    n_frames = missing.shape[1]
    seen = ~missing
    has = np.asarray(seen.any(axis=1))
    lead = np.where(has, seen.argmax(axis=1), 0)
    trail = np.where(has, seen[:, ::-1].argmax(axis=1), 0)
    cols = np.arange(n_frames)
    edge = has[:, None] & (
        (cols[None, :] < lead[:, None]) | (cols[None, :] >= n_frames - trail[:, None])
    )
    return edge & missing, lead[lead > 0].astype(np.int64), trail[trail > 0].astype(np.int64)


def make_edge_holdout(
    mask: Mask,
    unit_rows: int,
    rng: np.random.Generator,
    *,
    exclude: Mask,
    max_fraction: float = 0.05,
    min_runs: int = 4,
) -> Mask:
    """Hide observed samples at the start or end of the take, like the real edge gaps.

    Interpolation can only hold a value across such a gap, so models must be judged on them
    apart from gaps measured on both sides. Lengths are drawn from the real leading and trailing
    gaps; a unit keeps at least half of its samples; ``exclude`` (already hidden) is not touched.
    Returns an empty mask when the real gaps never touch an edge.
    """
    n_frames = mask.shape[1]
    units = mask.reshape(-1, unit_rows, n_frames)[:, 0, :]
    taken = exclude.reshape(-1, unit_rows, n_frames)[:, 0, :]
    _, lead, trail = edge_runs(~units)
    hide = np.zeros_like(units)
    if lead.size + trail.size == 0 or n_frames < 8:
        return np.zeros_like(mask)
    free = units & ~taken
    budget = int(max_fraction * units.sum())
    cap = max(1, n_frames // 4)
    sides = np.array([0] * lead.size + [1] * trail.size)
    lengths = np.minimum(np.concatenate([lead, trail]), cap)
    total = 0
    for k in rng.permutation(max(min_runs, sides.size)):
        side, ell = int(sides[k % sides.size]), int(lengths[k % sides.size])
        span = slice(0, ell + 1) if side == 0 else slice(n_frames - ell - 1, n_frames)
        ok = np.flatnonzero(free[:, span].all(axis=1) & (units.sum(axis=1) >= 2 * (ell + 1)))
        if ok.size == 0 or total + ell > budget:
            continue
        u = int(rng.choice(ok))
        cut = slice(0, ell) if side == 0 else slice(n_frames - ell, n_frames)
        hide[u, cut] = True
        free[u, span] = False
        total += ell
    return np.repeat(hide, unit_rows, axis=0) if unit_rows > 1 else hide
