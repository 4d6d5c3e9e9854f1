"""``auto``: rankfill's own gap filler.

Motion is low-rank across points *and* smooth in time; neither alone is enough. ``auto`` builds
a few models that use both, scores each on observed samples it hides in runs shaped like the
real gaps, and averages the best ones:

- **whole points missing** (occluded markers, the usual case): local PCA after Gløersen &
  Federolf (2016) -- each gapped marker is predicted in every frame from the markers near it,
  weighted by distance with a width of ``w`` x the median marker distance (so it is unit-free),
  with its error on the frames beside the gap interpolated across the gap and removed, so the
  fill meets the measured trajectory at both ends (``pca-w``, several widths); and PCHIP over
  time, which wins on very short gaps.
- **scattered entries** (single coordinates missing, the paper's experiment): low rank bridged
  over time (``smooth-r``) -- the running fill is projected onto its top ``r`` principal
  directions and the projection's error on the observed samples is interpolated across each
  gap and added back, a few times; several ranks; and linear interpolation.

The validation split, the width or rank and the number of models averaged are chosen from the
data; ``CompletionResult.info`` reports every validation score and the choice. See
``docs/method.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..units import conversion_factor
from . import register, settings_and_findings
from ._auto_core import edge_runs, is_triplets, make_edge_holdout, make_holdout, pchip_start
from .linalg import relative_residual
from .pca import pca_fills
from .result import CompletionResult

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]
Model = Callable[[Array, Mask, Array, "LinearRows"], Array]

DEFAULT_RANKS = (2, 4, 8, 16)
DEFAULT_PCA_WIDTHS = (0.35, 0.5, 0.7, 1.0)
#: The local PCA width used when nothing can be hidden to validate the models.
FALLBACK_PCA_WIDTH = 0.5
#: Complete frames each local PCA learns from, at most (bounds the cost of long takes).
PCA_TRAIN = 1500
#: Other markers each local PCA learns from, at most: the nearest (bounds the cost of dense
#: marker sets; the weights of farther markers are negligible on bodies of up to ~50 markers).
PCA_MARKERS = 60
#: Points the body's length scale is measured on, at most (evenly spaced).
SCALE_POINTS = 400
#: Separate bodies: spanning-tree edges longer than this many times its 90th-percentile edge
#: part them, and a body has at least this many points (see :func:`_bodies`).
BODY_GAP = 4.0
BODY_MIN_POINTS = 4
#: A body whose points lie at a median distance below this many units is guessed in metres
#: (the smallest marker sets in mm, a hand or a face, are tens of mm across).
METRE_GUESS = 12.0
#: Iterations of the bridged low-rank model; it settles in 2-4 (measured on CMU walks).
HYBRID_ITERATIONS = 4
#: Power steps refining the bridged model's directions after its first iteration.
REFINE_STEPS = 1
#: Models whose validation error is within this fraction of the best one's are averaged in.
AVERAGE_BAND = 0.35
#: Scattered entries: relative validation gain an extra model must bring to be averaged in.
AVERAGE_GAIN = 0.03
#: Interpolation over time is chosen only when its validation error is below this fraction of
#: the best model that uses the other markers (the 10-marker take of issue 9: pchip 36 mm
#: chosen over pca's 5.6 mm on a noisy validation).
INTERPOLATION_MARGIN = 0.7
INTERPOLATION = frozenset({"pchip", "linear"})
#: Single models that read only the matrix and the mask, not the linear start (a fold must not
#: be given the start of the whole mask, which saw its hidden samples).
MASK_ONLY_MODELS = frozenset({"pchip"})


def _triplet_gaps(mask: Mask) -> bool:
    """Whether x, y, z of each point are always missing together."""
    if not is_triplets(mask.shape[0]):
        return False
    m = mask.reshape(-1, 3, mask.shape[1])
    return bool((m == m[:, :1, :]).all())


class LinearRows:
    """Linear interpolation over time of every row at once, holding the end values.

    The index work depends only on the mask, so it is done once and reused for every call (the
    models interpolate a new residual at each iteration): each missing entry is a fixed blend of
    the observed entries on either side of it in its row (the same one at both sides when it lies
    beyond the row's first or last observation, which holds the end value). A row with no
    observed entry gets 0.
    """

    def __init__(self, mask: Mask) -> None:
        f = mask.shape[1]
        self.mask = mask
        # Rows laid end to end: each entry's nearest observed entry at or before it and at or
        # after it, as flat indices, by running extrema over the whole matrix (1-D, branch
        # free: on a random mask the 2-D searches and selections cost ten times more).
        seen = np.ascontiguousarray(mask).reshape(-1)
        n = seen.size
        idx = np.arange(n)
        before = np.maximum.accumulate((idx + 1) * seen - 1)
        after = np.minimum.accumulate((n + (idx - n) * seen)[::-1])[::-1]
        missing = np.flatnonzero(~seen)
        row_start = missing - missing % f if f else missing
        lo, hi = before[missing], after[missing]
        lo_in, hi_in = lo >= row_start, hi < row_start + f
        # A row never observed has no anchor on either side: the interpolation gives it 0.
        keep = lo_in | hi_in
        self.blind_flat = missing[~keep]
        self.n_obs = n - int(missing.size)
        # Beyond the row's first or last observation the end value is held: both sides are it.
        lo, hi, lo_in, hi_in = lo[keep], hi[keep], lo_in[keep], hi_in[keep]
        lo, hi = np.where(lo_in, lo, hi), np.where(hi_in, hi, lo)
        self.miss_flat = missing[keep]
        exact = lo == hi
        span = (hi - lo).astype(np.float64)
        self.t = np.where(exact, 0.0, (self.miss_flat - lo) / np.where(exact, 1.0, span))
        # Flat indices into the matrix: one gather per side and one scatter per call.
        self.left = lo
        self.right = hi

    def bridge(self, x: Array, low: Array, left: Array, right: Array) -> None:
        """Set the missing entries of ``x`` to ``low`` plus the interpolated residual: the same
        bits as ``where(mask, matrix, low + self(matrix - low))`` when ``x`` (C-ordered) holds
        the matrix at its observed entries and ``left``, ``right`` are the matrix's values at
        :attr:`left`, :attr:`right`. Only the entries the gaps read and the gaps themselves
        are touched: a model iterates this, and the observed entries never change."""
        base = np.ascontiguousarray(low).reshape(-1)
        flat = x.reshape(-1)
        if self.t.size:
            a = left - base.take(self.left)
            b = right - base.take(self.right)
            flat[self.miss_flat] = base.take(self.miss_flat) + (a + self.t * (b - a))
        if self.blind_flat.size:
            flat[self.blind_flat] = base.take(self.blind_flat) + 0.0

    def __call__(self, values: Array) -> Array:
        # C order, so that the flat view below is the array itself: ``ravel()`` of a
        # Fortran-ordered array is a copy, and writing into it silently left every gap at 0.
        out = np.ascontiguousarray(np.where(self.mask, values, 0.0))
        if self.t.size and self.n_obs:
            flat = values.ravel()
            a = flat.take(self.left)
            out.reshape(-1)[self.miss_flat] = a + self.t * (flat.take(self.right) - a)
        return out


def _top_subspace(x: Array, rank: int) -> Array:
    _, u = np.linalg.eigh(x @ x.T)
    return np.ascontiguousarray(u[:, ::-1][:, :rank])


def _refine_subspace(x: Array, u: Array) -> Array:
    """One block power step of ``x x^T`` from ``u``: the top subspace of a matrix that changed a
    little since ``u`` was exact, without a new eigendecomposition."""
    for _ in range(REFINE_STEPS):
        u, _ = np.linalg.qr(x @ (x.T @ u))
    return np.asarray(u)


def hybrid(
    matrix: Array,
    mask: Mask,
    start: Array,
    rank: int,
    interp: LinearRows | None = None,
    directions: Array | None = None,
) -> Array:
    """Low rank bridged over time, at a fixed rank (``smooth-r``; see the module docstring).

    Each iteration projects the running fill onto its top ``rank`` principal directions and
    adds back the projection's error on the observed samples, interpolated across each gap.
    The first iteration finds the directions exactly; the later ones, whose fill has moved only
    by a bridged residual, refine the previous directions by one power step. ``directions``,
    when given, are the principal directions of ``start`` (leading columns first), shared by
    the models of several ranks.
    """
    rank = max(1, min(rank, matrix.shape[0] - 1, matrix.shape[1] - 1))
    if interp is None:
        interp = LinearRows(mask)
    # Updated in place at the gaps only: its observed entries are the matrix's throughout.
    x = np.ascontiguousarray(np.where(mask, matrix, start))
    values = matrix.ravel()
    left, right = values.take(interp.left), values.take(interp.right)
    u: Array | None = None if directions is None else directions[:, :rank]
    for it in range(HYBRID_ITERATIONS):
        mean = x.mean(axis=1, keepdims=True)
        xc = x - mean
        if u is None:
            u = _top_subspace(xc, rank)
        elif it > 0:
            u = _refine_subspace(xc, u)
        low = mean + u @ (u.T @ xc)
        # Bridge: the model's error on observed samples, interpolated across each gap.
        interp.bridge(x, low, left, right)
    return x


def _median_distance(start: Array) -> float:
    """Median over point pairs of their mean distance: the body's own length scale.

    A take with several bodies (two actors, or the scale test's stacked takes) would give the
    distance between the bodies; when :func:`_bodies` finds several, only the pairs within a
    body count.
    """
    pts = start.reshape(-1, 3, start.shape[1])
    if pts.shape[0] > SCALE_POINTS:
        pts = pts[np.linspace(0, pts.shape[0] - 1, SCALE_POINTS).astype(np.intp)]
    centre = pts.mean(axis=2)
    d = np.linalg.norm(centre[:, None, :] - centre[None, :, :], axis=2)
    iu = np.triu_indices(d.shape[0], 1)
    upper = d[iu]
    # Coincident markers (most pairs at distance 0) give a median of 0, which is no length
    # scale: the distances that are not 0 give one; none at all, any positive number does.
    apart = upper[upper > 0]
    if not apart.size:
        return 1.0
    groups = _bodies(d)
    if groups is not None:
        same = groups[iu[0]] == groups[iu[1]]
        upper = upper[same]
        apart = upper[upper > 0]
        if not apart.size:
            return 1.0
    med = float(np.median(upper))
    return med if med > 0 else float(np.median(apart))


def _bodies(d: Array) -> NDArray[np.intp] | None:
    """Group labels of points that form separate bodies, or None when there is one body.

    The minimum spanning tree of the distances ``d`` links each body's points by short edges
    (a segment at most); bodies apart are joined by edges far longer. Edges longer than
    :data:`BODY_GAP` times the tree's 90th-percentile edge are cut; the result counts as several
    bodies when at least two groups hold :data:`BODY_MIN_POINTS` points or more.
    """
    n = d.shape[0]
    if n < 2 * BODY_MIN_POINTS:
        return None
    from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

    # A zero distance is no edge to the sparse routines: coincident points get a tiny one.
    scale = float(d.max())
    if not scale > 0:
        return None
    tree = minimum_spanning_tree(d + 1e-9 * scale * (1.0 - np.eye(n))).tocoo()
    edges = tree.data
    if not edges.size:
        return None
    keep = edges <= BODY_GAP * float(np.percentile(edges, 90))
    if keep.all():
        return None
    from scipy.sparse import coo_matrix

    linked = coo_matrix((edges[keep], (tree.row[keep], tree.col[keep])), shape=(n, n))
    _, labels = connected_components(linked, directed=False)
    sizes = np.bincount(labels)
    if int((sizes >= BODY_MIN_POINTS).sum()) < 2:
        return None
    return np.asarray(labels, dtype=np.intp)


def _linear_model(m: Array, k: Mask, start: Array, interp: LinearRows) -> Array:
    return start


def _pchip_model(m: Array, k: Mask, start: Array, interp: LinearRows) -> Array:
    return pchip_start(m, k)


def _pca_family(sigmas: dict[str, float]) -> Callable[[Array, Mask, list[str]], dict[str, Array]]:
    """The local PCA models (``pca-w``) as one call, which shares the work that does not depend
    on the width (:func:`rankfill.solvers.pca.pca_fills`)."""

    def run(m: Array, k: Mask, names: list[str]) -> dict[str, Array]:
        outs, _ = pca_fills(
            m,
            k,
            [sigmas[n] for n in names],
            bridge=True,
            max_train_frames=PCA_TRAIN,
            max_markers=PCA_MARKERS,
        )
        if outs is None:
            return {n: m.copy() for n in names}
        return dict(zip(names, outs, strict=True))

    return run


class _Models:
    """The candidate models: each named model alone, the ``smooth-r`` family from one
    eigendecomposition of the start, the ``pca-w`` family in one call."""

    def __init__(
        self, single: dict[str, Model], ranks: dict[str, int], sigmas: dict[str, float]
    ) -> None:
        self.single = single
        self.ranks = ranks
        self.sigmas = sigmas
        self.family = _pca_family(sigmas)

    @property
    def names(self) -> list[str]:
        return [*self.ranks, *self.single, *self.sigmas]

    @property
    def needs_start(self) -> bool:
        """Whether any model reads the linear start (local PCA and PCHIP do not)."""
        return bool(self.ranks) or any(n not in MASK_ONLY_MODELS for n in self.single)

    def run(
        self, names: list[str], m: Array, k: Mask, start: Array, interp: LinearRows
    ) -> dict[str, Array]:
        out: dict[str, Array] = {}
        smooth = [n for n in names if n in self.ranks]
        if smooth:
            top = max(self.ranks[n] for n in smooth)
            top = max(1, min(top, m.shape[0] - 1, m.shape[1] - 1))
            directions = _top_subspace(start - start.mean(axis=1, keepdims=True), top)
            for n in smooth:
                out[n] = hybrid(m, k, start, self.ranks[n], interp, directions)
        out.update({n: self.single[n](m, k, start, interp) for n in names if n in self.single})
        family = [n for n in names if n in self.sigmas]
        if family:
            out.update(self.family(m, k, family))
        return out


def _candidates(
    start: Array, ranks: tuple[int, ...], widths: tuple[float, ...], triplets: bool
) -> _Models:
    """The models validation chooses from, by the kind of gaps.

    Scattered entries: every frame keeps most coordinates, so the running fill is already close
    and the low-rank projection of it (``smooth-r``) is what helps; linear interpolation is the
    reference. Whole points missing: the best predictor of a hidden marker is the markers near
    it in the same frames (local PCA); on the benchmark the global low-rank models never beat it
    there and only misled the selection, so they are left out.
    """
    if not triplets:
        return _Models({"linear": _linear_model}, {f"smooth-{r}": r for r in ranks}, {})
    scale = _median_distance(start)
    return _Models({"pchip": _pchip_model}, {}, {f"pca-{w:g}": w * scale for w in widths})


def _select(
    preds: dict[str, Array],
    target: Array,
    which: NDArray[np.bool_],
    max_models: int,
    hedge: bool = True,
) -> tuple[list[str], dict[str, float], float | None]:
    """The models to average, chosen on the hidden entries ``which``.

    Validation on a few hidden runs is noisy, so with ``hedge`` (whole points missing) every
    model within :data:`AVERAGE_BAND` of the best score is averaged (at most ``max_models``);
    without (scattered entries) another model is averaged in only when it lowers the validation
    error by :data:`AVERAGE_GAIN`. Pure
    interpolation over time (``pchip``, ``linear``), which knows nothing of the other markers
    and fails badly on long gaps, is chosen only when it beats the best model that uses them by
    :data:`INTERPOLATION_MARGIN`. Returns the chosen names, every score and the chosen average's.
    """
    if not which.any():
        return [], {}, None
    t = target[which]
    sub = {name: p[which] for name, p in preds.items()}
    scores = {name: _rmse(p, t) for name, p in sub.items()}
    ranked = sorted(scores, key=lambda n: (not np.isfinite(scores[n]), scores[n]))
    structural = [n for n in ranked if n not in INTERPOLATION and np.isfinite(scores[n])]
    best_name = ranked[0]
    if best_name in INTERPOLATION and structural:
        if not scores[best_name] < INTERPOLATION_MARGIN * scores[structural[0]]:
            best_name = structural[0]
    pool = [best_name]
    if best_name not in INTERPOLATION and hedge:
        top = scores[best_name]
        pool += [
            n for n in structural if n != best_name and scores[n] <= (1.0 + AVERAGE_BAND) * top
        ][: max_models - 1]
    elif best_name not in INTERPOLATION:
        # Scattered entries: thousands of hidden entries make validation reliable; another
        # model must lower its error by AVERAGE_GAIN to be averaged in.
        best = scores[best_name]
        for n in [m for m in structural if m != best_name][: max_models - 1]:
            score = _rmse(np.mean([sub[m] for m in [*pool, n]], axis=0), t)
            if score < (1.0 - AVERAGE_GAIN) * best:
                pool.append(n)
                best = score
    score = _rmse(np.mean([sub[n] for n in pool], axis=0), t)
    return pool, {n: round(scores[n], 6) for n in ranked}, round(score, 6)


def _given_models(
    models: tuple[str, ...] | list[str] | None,
    edge_models: tuple[str, ...] | list[str] | None,
    names: list[str],
) -> tuple[list[str], list[str]] | None:
    """The models to average without validation (interior, edge), checked against the
    candidates ``names``; None when none are given."""
    if models is None:
        if edge_models is not None:
            raise InputError("edge_models needs models")
        return None
    inner = [str(n) for n in models]
    edge = inner if edge_models is None else [str(n) for n in edge_models]
    unknown = sorted({*inner, *edge} - set(names))
    if not inner or not edge or unknown:
        raise InputError(
            f"models must name some of the candidates {', '.join(names)}"
            + (f"; unknown: {', '.join(unknown)}" if unknown else "")
        )
    return inner, edge


def _mean_of(arrays: list[Array]) -> Array:
    """``np.mean(arrays, axis=0)`` without stacking them: the same sums in the same order
    (first + second + ..., then divided by the count), one array of memory instead of all."""
    total = arrays[0].copy()
    for a in arrays[1:]:
        total += a
    total /= len(arrays)
    return total


#: Frames per second assumed for a motion's matrix given without one (``frame_rate=``).
DEFAULT_FRAME_RATE = 100.0


def _per_gap(
    matrix: Array,
    mask: Mask,
    params: dict[str, Any],
    constraints: bool,
    units: str | None,
    frame_rate: float | None,
) -> CompletionResult:
    """``auto`` on a motion's matrix through :func:`rankfill.fill` (the ``per_gap`` option)."""
    # Imported here: rankfill.fill and rankfill.motion import the solvers.
    from ..fill import fill
    from ..layout import matrix_to_positions, positions_to_matrix
    from ..motion import Motion

    rate = DEFAULT_FRAME_RATE if frame_rate is None else float(frame_rate)
    guess = LinearRows(mask)(matrix)
    unit = units or ("m" if _median_distance(guess) < METRE_GUESS else "mm")
    del guess
    positions = matrix_to_positions(np.where(mask, matrix, np.nan))
    motion = Motion(positions, [f"p{i}" for i in range(positions.shape[1])], rate, units=unit)
    inner = {k: params[k] for k in ("ranks", "pca_widths", "max_models", "holdout_fraction")}
    if params["n_folds"] != 2:
        inner["n_folds"] = params["n_folds"]
    filled = fill(
        motion,
        "auto",
        max_error=None,
        max_edge_gap=None,
        include_unlabelled=True,
        constraints="auto" if constraints else "none",
        seed=int(params["seed"]),
        **inner,
    )
    report = filled.fill_report
    out = positions_to_matrix(filled.positions)
    if not np.isfinite(out).all():
        # Points never observed in some window (``fill`` leaves them, with the reason): the
        # validated average's finite guess there.
        rest = solve(matrix, mask, per_gap=False, constraints=False, units=unit, **inner)
        out = np.where(np.isfinite(out), out, rest.matrix)
    np.copyto(out, matrix, where=mask)
    windows = [s.get("info", {}) for s in report.solver]
    # What the first window's validated average chose and scored (a short take has one).
    for key in (
        "chosen",
        "validation_rmse",
        "validation_rmse_chosen",
        "n_holdout",
        "chosen_edge",
        "validation_rmse_edge",
        "validation_rmse_edge_chosen",
    ):
        if windows and key in windows[0]:
            params[key] = windows[0][key]
    params.update(
        units_used=unit,
        frame_rate_used=rate,
        windows=len(windows),
        gap_fills=[
            {
                "point": g.point_index,
                "start": g.start,
                "stop": g.stop,
                "method": g.method,
                "predicted_rmse": None
                if g.predicted_rmse_mm is None
                else g.predicted_rmse_mm / conversion_factor(unit, "mm"),
            }
            for g in report.gaps
        ],
        constraints_held=report.constraints,
    )
    settings, found = settings_and_findings("auto", params)
    models = sorted({g["method"] for g in params["gap_fills"]})
    return CompletionResult(
        matrix=np.ascontiguousarray(out),
        rank=None,
        n_iter=1,
        converged=True,
        residual=relative_residual(out, matrix, mask),
        params=settings,
        info=found,
        message=f"{len(report.gaps)} gaps filled per gap by {', '.join(models)}",
    )


def _rmse(a: Array, b: Array) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2))) if a.size else float("nan")


@register("auto")
def solve(
    matrix: Array,
    mask: Mask,
    *,
    ranks: tuple[int, ...] | list[int] | None = None,
    pca_widths: tuple[float, ...] | list[float] | None = None,
    max_models: int = 3,
    holdout_fraction: float = 0.1,
    n_folds: int | None = None,
    seed: int = 0,
    constraints: bool = True,
    units: str | None = None,
    models: tuple[str, ...] | list[str] | None = None,
    edge_models: tuple[str, ...] | list[str] | None = None,
    per_gap: bool = True,
    frame_rate: float | None = None,
) -> CompletionResult:
    """rankfill's default gap filler: validated low rank + temporal smoothness.

    Parameters
    ----------
    matrix, mask
        ``(n_rows, n_frames)`` and True where observed; for motions the layout of
        :meth:`rankfill.Motion.to_matrix` (3 rows per point).
    ranks
        Ranks of the bridged low-rank models (default 2, 4, 8, 16; capped by the matrix size).
    pca_widths
        Widths of the local-PCA distance weights, in median marker distances (default 0.5, 1).
        Used only when rows are point triplets missing together.
    max_models
        At most this many of the best models are averaged; how many is chosen on validation.
    holdout_fraction
        Fraction of the observed samples hidden for validation (in each fold).
    n_folds
        Validation splits: 2 for per-point gaps, 1 for per-entry gaps by default.
    seed
        Seed of the validation splits (the result is deterministic for a given seed).
    constraints
        When rows are point triplets missing together: hold the filled points to the distances
        their observed frames keep (:func:`rankfill.constraints.hold_learned`, as
        :func:`rankfill.fill` does; ``fill`` turns this off and applies its own).
    units
        Length unit of the matrix, for the constraints' tolerances (given in mm). ``None``
        (default) guesses between ``"mm"`` and ``"m"`` from the body's size (a median distance
        between points below :data:`METRE_GUESS` units reads as metres, which holds every
        marker set measured in mm; other units must be named: a guess of metres only makes the
        constraints stricter). ``info["units_used"]`` says which.
    models, edge_models
        Average these candidate models (names as in ``chosen`` and ``chosen_edge`` of an
        earlier result) instead of choosing them on validation splits; ``edge_models`` (default
        ``models``) for the runs at the start or end of the matrix. :func:`rankfill.fill` passes
        its fill's choice to the fills of its validation, which then skip the splits.
    per_gap
        When rows are point triplets missing together (a motion's matrix): fill it as
        :func:`rankfill.fill` fills a Motion, everything filled (``max_error=None``,
        ``max_edge_gap=None``, unlabelled points included): the models above, then per gap
        the rigid-body, segment or PCHIP model where the gap's own hidden runs say it is
        clearly better, and the learned distances held (``constraints``).
        ``info["gap_fills"]`` gives each gap's point, frames, model and predicted error (in
        ``units``). False: the
        validated average of the models alone (what ``fill`` itself runs per window).
    frame_rate
        Frames per second of a motion's matrix, for the per-gap fill's limits in seconds
        (interpolation over time only on gaps up to 1 s, the context of a hidden run); default
        100 (``info["frame_rate_used"]``).

    Returns
    -------
    CompletionResult
        ``params`` holds ``chosen`` (the averaged models), ``validation_rmse`` of every model
        (in the matrix's units), ``n_holdout`` and the settings.
    """
    n_rows, n_frames = matrix.shape
    if max_models < 1:
        raise InputError(f"max_models must be >= 1, got {max_models}")
    if not 0 < holdout_fraction < 0.5:
        raise InputError(f"holdout_fraction must be in (0, 0.5), got {holdout_fraction}")
    rank_grid = tuple(sorted({int(r) for r in (ranks or DEFAULT_RANKS) if int(r) >= 1}))
    if not rank_grid:
        raise InputError("ranks must hold at least one rank >= 1")
    cap = max(1, min(n_rows, n_frames) - 1)
    rank_grid = tuple(sorted({min(r, cap) for r in rank_grid}))
    widths = tuple(float(w) for w in (DEFAULT_PCA_WIDTHS if pca_widths is None else pca_widths))
    triplets = _triplet_gaps(mask)
    unit_rows = 3 if triplets else 1
    folds = n_folds if n_folds is not None else (2 if triplets else 1)
    params: dict[str, Any] = {
        "ranks": list(rank_grid),
        "pca_widths": list(widths),
        "max_models": max_models,
        "holdout_fraction": holdout_fraction,
        "n_folds": folds,
        "seed": seed,
        "units": units,
        "gaps": "per point" if triplets else "per entry",
    }
    if mask.all():
        settings, found = settings_and_findings("auto", params)
        return CompletionResult(
            matrix.copy(), None, 0, True, 0.0, params=settings, info=found, message="no gaps"
        )

    if not isinstance(per_gap, bool):
        raise InputError(f"per_gap must be True or False, got {per_gap!r}")
    if frame_rate is not None and not (
        isinstance(frame_rate, int | float | np.floating)
        and not isinstance(frame_rate, bool)
        and np.isfinite(frame_rate)
        and frame_rate > 0
    ):
        raise InputError(f"frame_rate must be a positive number, got {frame_rate!r}")
    params["per_gap"] = per_gap
    params["frame_rate"] = frame_rate
    if per_gap and triplets and models is None and edge_models is None:
        return _per_gap(matrix, mask, params, constraints, units, frame_rate)
    interp = LinearRows(mask)
    start = interp(matrix)
    cands = _candidates(start, rank_grid, widths, triplets)
    rng = np.random.default_rng(seed)
    # Edge gaps get their own judgement when whole points are missing (a marker not yet seen
    # at the start of a take); scattered entries at the edges are as short as the others.
    real_edge = edge_runs(~mask)[0] if triplets else np.zeros_like(mask)
    # Per hidden entry: the model predictions, the truth, and whether it sits in an edge run.
    errors: dict[str, list[Array]] = {name: [] for name in cands.names}
    truth: list[Array] = []
    at_edge: list[Mask] = []
    given = _given_models(models, edge_models, cands.names)
    for _ in range(0 if given else max(1, folds)):
        hide = make_holdout(mask, unit_rows, rng, max_fraction=holdout_fraction)
        hide_edge = (
            make_edge_holdout(mask, unit_rows, rng, exclude=hide, max_fraction=holdout_fraction / 2)
            if real_edge.any()
            else np.zeros_like(hide)
        )
        hide |= hide_edge
        if not hide.any():
            continue
        fold_mask = mask & ~hide
        # The linear start of the fold, only for the models that read it (building the
        # interpolation is a pass over every missing entry of the matrix).
        fold_interp = LinearRows(fold_mask) if cands.needs_start else interp
        fold_start = fold_interp(matrix) if cands.needs_start else start
        truth.append(matrix[hide])
        at_edge.append(hide_edge[hide])
        preds_fold = cands.run(cands.names, matrix, fold_mask, fold_start, fold_interp)
        for name, pred in preds_fold.items():
            errors[name].append(pred[hide])
        # Only the hidden entries are kept: the models' whole matrices go before the next fold.
        del preds_fold, fold_start, fold_interp

    # Nothing could be hidden (one gap over most of the take): with whole points missing, the
    # local PCA of middle width, not interpolation over time, which on a gap over 76-85 % of a
    # take was 98 mm off at the median of 264 such gaps against that model's 18.5.
    local = [n for n in cands.names if n.startswith("pca-")]
    fallback = (
        [f"smooth-{rank_grid[0]}"]
        if not triplets
        else [min(local, key=lambda n: abs(float(n[4:]) - FALLBACK_PCA_WIDTH))]
        if local
        else ["pchip"]
    )
    target = np.concatenate(truth) if truth else np.zeros(0)
    edge_hidden: Mask = np.concatenate(at_edge) if at_edge else np.zeros(0, dtype=bool)
    preds = {name: np.concatenate(v) if v else np.zeros(0) for name, v in errors.items()}
    params["n_holdout"] = int(target.size)
    chosen, scores, best = (
        (given[0], {}, None)
        if given
        else _select(preds, target, ~edge_hidden, max_models, triplets)
    )
    params["validation_rmse"] = scores
    params["validation_rmse_chosen"] = best
    chosen = chosen or fallback
    params["chosen"] = chosen
    chosen_edge = chosen
    if real_edge.any():
        # Gaps at the start or end of the take are judged on hidden edge runs alone: there,
        # interpolation can only hold a value, and what wins between measurements may not.
        picked, edge_scores, edge_best = (
            (given[1], {}, None)
            if given
            else _select(preds, target, edge_hidden, max_models, triplets)
        )
        chosen_edge = picked or chosen
        params["validation_rmse_edge"] = edge_scores
        params["validation_rmse_edge_chosen"] = edge_best
        params["chosen_edge"] = chosen_edge

    used = [n for n in cands.names if n in {*chosen, *chosen_edge}]
    fits = cands.run(used, matrix, mask, start, interp)
    out = _mean_of([fits[name] for name in chosen])
    if chosen_edge != chosen:
        out = np.where(real_edge, _mean_of([fits[name] for name in chosen_edge]), out)
    del fits
    np.copyto(out, matrix, where=mask)
    if not np.isfinite(out).all():
        # Rows no model could reach (never observed): PCHIP's documented finite guess.
        out = np.where(np.isfinite(out), out, pchip_start(matrix, mask))
    params["constraints"] = constraints
    if constraints and triplets:
        # Imported here: rankfill.constraints reaches the Motion module, which imports solvers.
        from ..constraints import hold_learned

        unit = units or ("m" if _median_distance(start) < METRE_GUESS else "mm")
        params["units_used"] = unit
        params["constraints_held"] = hold_learned(out, mask, units=unit)
    ranks_used = [int(n.split("-")[1]) for n in used if n.startswith("smooth-")]
    rank = max(ranks_used) if ranks_used else None
    settings, found = settings_and_findings("auto", params)
    return CompletionResult(
        matrix=np.ascontiguousarray(out),
        rank=rank,
        n_iter=HYBRID_ITERATIONS if ranks_used else 1,
        converged=True,
        residual=relative_residual(out, matrix, mask),
        params=settings,
        info=found,
        message=f"average of {', '.join(chosen)} (chosen on {params['n_holdout']} hidden entries)",
    )
