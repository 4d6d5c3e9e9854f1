"""Motion-level gap filling: what to fill, the solver, distance constraints, the report.

:func:`fill` decides which gaps to fill (the points and frames asked for, labelled markers only
by default, no long extrapolation at the ends of the take, nothing predicted to be worse than
``max_error``), calls the matrix-level solver window by window, holds the filled samples to the
distances the take keeps (:mod:`rankfill.constraints`), and reports every gap with its
predicted error (:mod:`rankfill.gap_validation`).
"""

from __future__ import annotations

import bisect
import numbers
import re
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from . import constraints as cons
from .errors import InputError
from .gap_validation import EXACT_MM, GapShape, predict
from .layout import matrix_to_positions, positions_to_matrix
from .motion import Motion, find_gaps
from .solvers import (
    SINGLE_THREAD_ENTRIES,
    check_option_values,
    check_options,
    complete,
    get_solver,
    require_kind,
    solver_spec,
)
from .solvers._donors import Rigidity
from .solvers.linalg import blas_threads
from .solvers.rigid import GapCluster, gap_clusters
from .solvers.segment import segment_clusters
from .threads import PROCESS_MIN_ENTRIES, ordered_map, resolve_workers
from .units import conversion_factor
from .windows import span_weights, windows

if TYPE_CHECKING:
    from .prior import Prior

#: Takes longer than this many frames are filled in overlapping windows, which bounds memory and
#: keeps time linear in the length of the take.
DEFAULT_WINDOW_FRAMES = 12_000
DEFAULT_OVERLAP_FRAMES = 600
#: Gaps predicted to be worse than this (mm) are left missing by default (see docs/method.md).
DEFAULT_MAX_ERROR_MM = 50.0
#: Gaps at the start or end of a take longer than this (s), or than this fraction of the take,
#: are extrapolations and are left missing by default.
DEFAULT_MAX_EDGE_SECONDS = 1.0
MAX_EDGE_FRACTION = 0.25
#: Validation rounds behind each predicted error (each is one more fill of the take).
DEFAULT_VALIDATION_ROUNDS = 2
CONSTRAINT_MODES = ("auto", "learned", "skeleton", "none")
#: A gap is filled by the rigid-body model (its point in the moving frame of 3 rigid donors seen
#: through the gap) instead of the method only when it is better on every one of its own hidden
#: runs (at least RIGID_MIN_CHECKS) and their errors have a geometric mean below this fraction
#: of the method's. With 0.7 and no "every run" rule, 14 of the 51 peer cases got worse
#: (a_35_01_s0 1.46 -> 6.81 mm) and the median / best peer went from 0.789 to 0.862.
#: Applied everywhere the model is much worse (peer cases: median / best peer 1.59); on single
#: long-gap skin markers of a rigid segment it halves the error (peer findings of helper i9p).
RIGID_MARGIN = 0.5
#: Validation fills only the frames within this many seconds (and at least twice the longest
#: gap) of a hidden run: a hidden run needs local context, not the whole take.
VALIDATION_CONTEXT_SECONDS = 5.0
#: Hidden runs (distinct) a model must win on all of to replace the method on a gap ...
RIGID_MIN_CHECKS = 2
#: ... unless it reproduced every run to within :data:`EXACT_MM` (mm, the same limit as the
#: predictions'): a cluster that is rigid to within any system's noise (CMU fingers on the
#: hand) needs no second run to be believed.
#: Interpolation over time (PCHIP) replaces the method on a gap under the same rule as the
#: rigid-body model, with this margin: short gaps of a marker the others cannot explain.
PCHIP_MARGIN = 0.5
#: ... and only on gaps of at most this many seconds.
PCHIP_MAX_SECONDS = 1.0
#: ... and on every one of those runs its error must be at most this fraction of the method's:
#: a model that only ties on some runs and wins the mean on a few disasters of the method (a
#: wrist at 145 mm) lost on 4 of the 5 peer-harness gaps where it replaced the method wrongly.
RUN_MARGIN = 0.8
#: A motion-library prior's placement replaces the method on a gap whose predicted error (from
#: the gap's own hidden runs, refilled both ways) is below this fraction of the method's, and
#: on a gap too long for any hidden run to fit in its take (no prediction either way): there,
#: on 2 s gaps of single CMU joints left out subject by subject, the method's error was 58.9 mm
#: on average and the prior's 18.8 (better on 119 of 132; docs/animation.md).
PRIOR_MARGIN = 0.8
#: ... and this fraction on a gap predicted from runs shorter than it: the prior places each
#: frame from the points seen then, so its error does not grow with the gap's length as the
#: method's does, and runs shorter than the gap understate its advantage (the same 215 gaps,
#: 0.8 / 1.0 / 1.5 / 2.0: mean 23.5 / 22.3 / 20.9 / 20.1 mm, worse than the method on 10 / 10 /
#: 11 / 13; docs/animation.md).
PRIOR_SHORTENED_MARGIN = 2.0

#: The rigid-body model replaces the method on a gap only when the cluster it fills the gap from
#: is as rigid as the one its hidden runs used (which see every donor): spread at most this
#: ratio of it plus this tolerance. A CMU upper back reproduced exactly from the thorax and the
#: clavicles on every run, and filled 5 mm off from the lower back while a clavicle was missing.
CLUSTER_RATIO = 1.5
CLUSTER_TOLERANCE_MM = 0.01

#: No model clearly better than the method on a gap (:data:`RIGID_MARGIN`), but a weighted
#: mean of the method's fill and one of these models' (:data:`BLEND_WEIGHTS`) beats the method
#: on every hidden run of the gap (at least :data:`RIGID_MIN_CHECKS`) and by this in geometric
#: mean: that mean is used. Two fills that err differently (a cluster's and the other points')
#: average out their errors.
BLEND_MODELS = ("rigid", "segment")
#: The donor models tried, in order, on a gap no hidden run could be placed for (``auto``).
UNVALIDATED_MODELS = ("segment", "rigid")
BLEND_MARGIN = 0.9
BLEND_SUFFIX = " blend"
#: ... with this many runs or more, it may lose on one of them, by at most this factor (the
#: method's runs vary by about 2x within a gap, and one run decided against blends that were
#: better on the rest: the 51 peer cases' geometric mean of errors 0.970x, median / best peer
#: 0.738 -> 0.657; docs/method.md, "Tenth round").
BLEND_ONE_LOSS_RUNS = 4
BLEND_LOSS_LIMIT = 1.3
#: The donor model's shares of a blend measured on the runs. A share other than the even one
#: is taken only where its prediction is below 1 / BLEND_UNEVEN_PENALTY of the best even
#: blend's: with no penalty, the three shares' winner's curse made 8 of the 51 peer cases worse
#: (a CMU lower back's 75 % share 2.9 -> 4.2 mm); with 1.25, 5 (by at most 9 %) and 15 better.
BLEND_WEIGHTS = (0.25, 0.5, 0.75)
BLEND_UNEVEN_PENALTY = 1.25
#: A consensus (:func:`_consensus`): the mean of the method's fill and the coordinate-wise
#: median of it and these models' fills, validated on the runs like a blend but only where it
#: beats the method on every run by CONSENSUS_MARGIN in geometric mean, and not on a gap that
#: overlaps in time a gap of a point it keeps a learned distance to (CMU 05_01 s2: an ankle's
#: consensus 4.4 -> 8.5 mm, and the knee's gap held to it 13.1 -> 20.0 mm, where the ankle's
#: runs, with the knee seen, had said better). Peer cases: worst / best peer 1.69 -> 1.22 (a
#: golf club marker's gap, 62.8 -> 31.7 mm), errors 0.983x; calibration bench 1.001x.
CONSENSUS = "consensus"
CONSENSUS_MODELS = ("rigid", "segment", "pchip")
CONSENSUS_MARGIN = 0.9
#: The segment model (:mod:`rankfill.solvers.segment`) only from donors each at a distance from
#: the point whose standard deviation is at most this (mm; the loose distance tier's bound):
#: CMU 05_01 (calibration bench), an ankle's 0.8 s gap while the knee was missing too, filled
#: from the foot, the toes and a clavicle (25 mm): 28 mm off where the method got 4.4 mm, after
#: two hidden runs of 6-7 mm had chosen it.
SEGMENT_MAX_SPREAD_MM = 10.0
#: A gap's predicted error from its hidden runs says how well the fill did elsewhere in the
#: take; how far other models' fills of the gap itself lie from the one it gets says how sure
#: the fill is there. The prediction is the runs' ``pred ** (1 - w) * (s * d) ** w`` with ``d``
#: the geometric mean of those distances (RMS over the gap, mm) for these models (the model
#: the gap gets left out), ``w`` DISAGREEMENT_WEIGHT and ``s`` DISAGREEMENT_SCALE, where the
#: runs predict more than EXACT_MM. Chosen on the 51 peer cases' gaps, the calibration bench's
#: and its 1.5-3 s gaps (docs/method.md, "Tenth round"): within 0.5-2x of the actual error
#: 69.5 -> 79.5 %, 69.5 -> 81.6 % and 65.5 -> 77.6 %; with all 13 CMU subjects and two more
#: seeds of masks, not used to choose, 68.7 -> 79.3 %. PCHIP as a fourth model: 75.7, 79.9,
#: 77.0 and 78.2 %.
DISAGREEMENT_MODELS = ("rigid", "segment", "pca")
DISAGREEMENT_WEIGHT = 0.7
DISAGREEMENT_SCALE = 0.7
#: ... on takes shorter than this (frames): the extra fills of a long take double its cost
#: (100 markers x 100 000 frames, with four of them: 33 -> 71 s, peak 1.63 -> 1.86 GB), and
#: there the runs' predictions are kept.
TEMPER_MAX_FRAMES = 24_000
#: The second pass (MocapRecovery's "recursive filling", here for all gaps at once): a gap that
#: overlaps another point's gap in time is filled again with every other gap at its first
#: fill, which then informs it as measured samples would (a marker whose neighbours are
#: missing with it is otherwise filled from the far ones: peer case Dance with the real
#: occlusions of 03_rolling, a 2 s gap 49.9 mm off, 19.1 mm with the second pass). Where the
#: second fill's predicted error is lower, the gap takes the mean of the two fills, or the second
#: alone where it is below SECOND_PASS_REPLACE times the first's. Measured on 136 peer cases
#: (docs/method.md, "Eleventh round"); on takes shorter than TEMPER_MAX_FRAMES.
SECOND_PASS_REPLACE = 0.5
#: ... and only while its refill calls hold at most this many samples in all (calls x frames x
#: points: the 136 peer cases need at most 1.1 million; a 100-point, 20 000-frame take's dozens
#: of calls took 407 s against the first pass's 16).
SECOND_PASS_MAX_SAMPLES = 1_500_000
#: ... and in at most this many refill calls, those holding the gaps of largest predicted error
#: first (the peer cases need at most 5; c3d.org's 4.7 s Plug-in Gait sample09, 54 points
#: with 157 gaps, needed 50, 13 of its 14 s).
SECOND_PASS_MAX_CALLS = 16
#: A second fill's runs take the other gaps' first fills for measurements: a gap that takes it
#: alone is predicted its runs' error with this share of theirs (RMS over the frames they
#: overlap it; for a rigid-body or segment fill, of its donors' gaps only) in quadrature, at
#: most the first fill's prediction; a gap that takes the mean keeps the first fill's (the
#: errors of the mean spread about it as widely: docs/method.md, "Eleventh round"). 0.5 until
#: an audit's heads and feet hidden whole were predicted 2.3-3.6 x below their errors
#: (docs/method.md, "Twenty-eighth round").
SECOND_PASS_NEIGHBOURS = 1.0
#: Models that take ``wanted=`` (the samples a caller will read) and fill only the gaps holding
#: them, each exactly as without it: validation reads a refill at its hidden runs only.
WANTED_MODELS = frozenset({"rigid", "segment"})

#: Unlabelled trajectories: Vicon/Nexus ``*12``, ``Subject:*12``, QTM/Motive ``Unlabeled 12``.
UNLABELLED = re.compile(r"^(.*:)?\*\d*$|^\s*unlab(el{1,2}ed)?[\s_\-:]*\d*\s*$|^\s*$", re.I)


def is_unlabelled(name: str) -> bool:
    """Whether a point name is that of an unlabelled trajectory (``*12``, ``Unlabeled 3``)."""
    return bool(UNLABELLED.match(name))


@dataclass
class GapReport:
    """One gap of one point: where it is, what was done, and its predicted error.

    ``start``/``stop`` are 0-based array indices (``stop`` exclusive); ``first_frame`` and
    ``last_frame`` are the file's own frame numbers of its first and last missing frame.
    ``predicted_rmse_mm`` is the expected RMS Euclidean error (mm): from observed runs of the
    same point and length hidden and filled the same way (``checks_mm``), tempered by how far
    other models' fills of the gap lie from its own (:data:`DISAGREEMENT_WEIGHT`); ``None``
    when not predicted.
    """

    point: str
    start: int
    stop: int
    first_frame: int
    last_frame: int
    seconds: float
    method: str
    predicted_rmse_mm: float | None
    filled: bool
    reason: str | None = None
    kind: str = "interior"  # "interior", "start", "end" (of the take) or "whole"
    constrained: bool = False  # held to the distance constraints (not when another model took it)
    n_checks: int = 0  # hidden runs of this very gap behind the prediction
    checks_mm: list[float] = field(default_factory=list)  # their errors
    #: Frames of each of those runs: the gap's own length, or less when no stretch of the
    #: point's observed samples holds it (the prediction then carries them to the gap's).
    check_frames: int = 0
    #: 0-based index of the point in the motion: a file may label two points alike.
    point_index: int = -1
    #: What :func:`fill`'s second pass did to the gap: ``None`` (not refilled), ``"kept"``
    #: (refilled, the first fill kept), ``"mean"`` or ``"second"``.
    second_pass: str | None = None
    #: The first fill's prediction where the second pass took its own fill (``"second"``):
    #: ``max_error`` is judged on the larger of the two (:func:`fill`).
    first_pass_predicted_rmse_mm: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        pred = self.predicted_rmse_mm
        return {
            "point": self.point,
            "point_index": self.point_index,
            "start": self.start,
            "stop": self.stop,
            "first_frame": self.first_frame,
            "last_frame": self.last_frame,
            "seconds": self.seconds,
            "kind": self.kind,
            "method": self.method,
            "predicted_rmse_mm": None if pred is None or not np.isfinite(pred) else pred,
            "constrained": self.constrained,
            "n_checks": self.n_checks,
            "checks_mm": [round(e, 3) if np.isfinite(e) else None for e in self.checks_mm],
            "check_frames": self.check_frames,
            "filled": self.filled,
            "reason": self.reason,
            "second_pass": self.second_pass,
            "first_pass_predicted_rmse_mm": self.first_pass_predicted_rmse_mm,
        }


@dataclass
class UnfilledGap:
    """A run of missing samples of one point that was deliberately left missing.

    ``start``/``stop`` are 0-based array indices (``stop`` exclusive), as in
    :class:`GapReport`; ``first_frame`` and ``last_frame`` are the file's own frame numbers of
    its first and last missing frame."""

    point: str
    start: int
    stop: int  # exclusive
    reason: str
    #: 0-based index of the point in the motion: a file may label two points alike.
    point_index: int = -1
    first_frame: int = 0
    last_frame: int = 0
    #: Samples of it missing in the result: fewer than its frames where an earlier fill's
    #: samples inside it are given back (None: all of them).
    n_missing: int | None = None

    @property
    def n_frames(self) -> int:
        """Length of the gap in frames."""
        return self.stop - self.start

    @property
    def start_frame(self) -> int:
        """Deprecated name of :attr:`start` (a 0-based index, not the file's numbering)."""
        return self.start

    @property
    def stop_frame(self) -> int:
        """Deprecated name of :attr:`stop`."""
        return self.stop


@dataclass
class FillReport:
    """What :func:`fill` did to a motion (``fill_report`` of its result).

    Attributes
    ----------
    method
        The method asked for (``"auto"``, ``"pchip"``, ...).
    n_filled_samples
        Samples (point x frame) this fill produced.
    filled_points
        Names of the points with at least one filled sample.
    longest_gap_filled_frames, longest_gap_filled_seconds
        The longest gap filled, in frames and in seconds.
    unfilled
        The runs left missing on purpose (:class:`UnfilledGap`, each with its ``reason``).
    gaps
        Every gap, filled or not: one :class:`GapReport` each, with its predicted error.
    constraints
        The distances the filled samples were held to (how many, learned or skeleton).
    settings
        The options the fill ran with.
    solver
        What the solver reported, one dict per window.
    prior
        Points missing for the whole take that a motion-library prior placed, and their samples.
    second_pass
        What the second pass did (``second_pass=``): of the gaps filled, those refilled and
        those changed (each gap's ``second_pass`` says which), refill calls, or why it was
        not run.
    seconds
        Wall time of the fill.
    """

    method: str
    n_filled_samples: int = 0
    filled_points: list[str] = field(default_factory=list)
    longest_gap_filled_frames: int = 0
    longest_gap_filled_seconds: float = 0.0
    unfilled: list[UnfilledGap] = field(default_factory=list)
    gaps: list[GapReport] = field(default_factory=list)
    constraints: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    solver: list[dict[str, Any]] = field(default_factory=list)
    #: Points missing for the whole take that a motion-library prior placed, and their samples.
    prior: dict[str, Any] = field(default_factory=dict)
    #: What the second pass did (:func:`fill`'s ``second_pass``): of the gaps filled, those
    #: refilled and those changed (each gap's ``second_pass`` says which), refill calls, or
    #: why it was not run.
    second_pass: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "method": self.method,
            "n_filled_samples": self.n_filled_samples,
            "n_filled_points": len(self.filled_points),
            "filled_points": self.filled_points,
            "longest_gap_filled_frames": self.longest_gap_filled_frames,
            "longest_gap_filled_seconds": self.longest_gap_filled_seconds,
            "n_unfilled_samples": sum(
                g.n_frames if g.n_missing is None else g.n_missing for g in self.unfilled
            ),
            "unfilled": [
                {
                    "point": g.point,
                    "point_index": g.point_index,
                    "start": g.start,
                    "stop": g.stop,
                    "first_frame": g.first_frame,
                    "last_frame": g.last_frame,
                    "reason": g.reason,
                }
                for g in self.unfilled
            ],
            "gaps": [g.as_dict() for g in self.gaps],
            "constraints": self.constraints,
            "settings": self.settings,
            "second_pass": self.second_pass,
            "solver": self.solver,
            "prior": self.prior,
            "seconds": self.seconds,
        }


ProgressCallback = Callable[[int, int], None]


def fill(
    motion: Motion,
    method: str = "auto",
    *,
    max_gap: float | None = None,
    max_error: float | None = DEFAULT_MAX_ERROR_MM,
    max_edge_gap: float | None = DEFAULT_MAX_EDGE_SECONDS,
    points: Sequence[str] | None = None,
    exclude: Sequence[str] | None = None,
    frames: tuple[int, int] | None = None,
    include_unlabelled: bool = False,
    constraints: str = "auto",
    validation_rounds: int = DEFAULT_VALIDATION_ROUNDS,
    seed: int = 0,
    prior: Prior | None = None,
    window_frames: int | None = None,
    overlap_frames: int | None = None,
    progress: ProgressCallback | None = None,
    workers: int | None = None,
    second_pass: bool = True,
    **options: Any,
) -> Motion:
    """Fill the gaps of a motion, each with its predicted error.

    Parameters
    ----------
    motion
        The motion; NaN samples are gaps. It is not modified.
    method
        A registered completion method (see :func:`rankfill.available_methods`); ``"auto"`` is
        rankfill's own default.
    max_gap
        Gaps longer than this many seconds are left missing.
    max_error
        Gaps whose predicted RMS error exceeds this many millimetres are left missing (the
        default, 50 mm, is justified in ``docs/method.md``), and so are gaps whose error
        cannot be predicted (no observed run of their point can be hidden like them; a gap
        the ``prior`` fills is kept); ``None`` fills everything fillable. Applies only when
        errors are predicted (``validation_rounds > 0``).
    max_edge_gap
        Gaps at the start or end of the take (extrapolations, measured on one side only) longer
        than this many seconds, or than a quarter of the take, are left missing; ``None`` fills
        them.
    points, exclude
        Point names to fill (default: every labelled point) and point names not to fill.
        Unknown names are an error. Every point still informs the fill of the others.
    frames
        ``(first, last)`` in the file's own frame numbering (``motion.first_frame`` is array
        frame 0), both inclusive: only samples in these frames are filled; a gap crossing the
        range is filled inside it only.
    include_unlabelled
        Also fill unlabelled trajectories (``*12``, ``Unlabeled 3``: see
        :func:`is_unlabelled`); by default they are left as they are.
    constraints
        ``"auto"`` (default): distances learned from the take plus the skeleton's segments, if
        any; ``"learned"``, ``"skeleton"`` or ``"none"``. Filled samples are held to them;
        measured samples never move.
    validation_rounds
        Fills of the take with observed runs hidden like each gap, to predict its error; 0
        skips the prediction (and ``max_error``).
    seed
        Seed of the hidden runs (the result is deterministic for a given seed).
    prior
        A motion-library :class:`~rankfill.prior.Prior`: points missing for the whole take,
        which no single take can recover, are first placed from it
        (:func:`rankfill.prior.fill_with_prior`) and then count as filled
        (``FillReport.prior`` says which). It is also one more model for every other gap of a
        point it knows (its pose regression from the points measured in the same frames,
        bridged to the gap's measured ends), used where the gap's predicted error with it is
        below :data:`PRIOR_MARGIN` times the method's (:data:`PRIOR_SHORTENED_MARGIN` when
        predicted from runs shorter than the gap), or where no prediction exists either way;
        the gap's ``method`` is then ``"prior"``.
    window_frames, overlap_frames
        Takes longer than ``window_frames`` are solved in windows that overlap by
        ``overlap_frames`` and are blended linearly, so memory stays bounded.
    progress
        Called as ``progress(done, total)`` after each window of the final fill.
    workers
        Threads or processes that solve the windows of a long take (and project its frames)
        at once: the same result as with 1, to the last bit. Default: the cores available, at
        most 2 (:data:`rankfill.threads.MAX_DEFAULT_WORKERS`); each holds one window's solve in
        memory. Windows and validation spans of at least
        :data:`rankfill.threads.PROCESS_MIN_ENTRIES` entries in all run on forked processes
        where :func:`rankfill.threads.can_fork` (Linux, called from the main thread), else on
        threads.
    second_pass
        With ``method="auto"`` and error prediction, on takes shorter than
        :data:`TEMPER_MAX_FRAMES`: fill again each gap that another point's gap overlaps in
        time, with the other gaps at their first fill, and keep the mean of the two fills (or
        the second) where the second predicts less error (:data:`SECOND_PASS_REPLACE`); the
        gap's ``method`` then says ``second pass``. About twice the time of one pass.
    **options
        Passed to the solver.

    Returns
    -------
    Motion
        A new motion; ``filled`` marks the samples this call produced and ``fill_report`` (and
        ``report``, as after :func:`rankfill.denoise` and :func:`rankfill.clean`) is a
        :class:`FillReport` whose ``gaps`` lists every gap, filled or not (with the reason).

    Notes
    -----
    Samples the input already marks as filled (an earlier fill, rankfill's or another tool's)
    are not taken as measurements: the gaps are filled, and their errors predicted, from the
    measured samples alone, so that filling a filled file again gives the same fills and
    leaves missing what was left missing. Those samples are given back as they were, except
    in a run of missing and filled samples together, which is filled again as one gap. A point
    marked filled wherever it is present (a C3D's virtual or model points, residual 0 in every
    frame) is taken as measured: its marks say how the file made it, not that gaps were
    filled.
    """
    # Checked here, once: a take with nothing to fill never reaches the solver, and a misspelt
    # option must not pass until the first take that has gaps.
    get_solver(method)
    require_kind(method, "completion")
    check_options(method, options)
    check_option_values(method, options)
    if prior is not None:
        from .prior import check_prior

        check_prior("fill", prior, required=False)
    given = motion
    flagged = motion.filled & ~motion.missing if isinstance(motion, Motion) else None
    if flagged is not None and flagged.any():
        # The fill sees measured samples only: earlier fills as gaps, the marks of points the
        # file made (virtual points) taken off, and put back on the result.
        earlier = _earlier_fills(motion)
        made = flagged & ~earlier
        motion = motion.replace(
            positions=np.where(earlier[..., None], np.nan, motion.positions),
            filled=np.zeros_like(flagged),
        )
    with Rigidity.sharing():
        out = _fill(
            motion,
            method,
            max_gap=max_gap,
            max_error=max_error,
            max_edge_gap=max_edge_gap,
            points=points,
            exclude=exclude,
            frames=frames,
            include_unlabelled=include_unlabelled,
            constraints=constraints,
            validation_rounds=validation_rounds,
            seed=seed,
            prior=prior,
            window_frames=window_frames,
            overlap_frames=overlap_frames,
            progress=progress,
            workers=workers,
            second_pass=second_pass,
            only=None,
            options=options,
        )
    if flagged is not None and flagged.any():
        if earlier.any():
            out = _with_earlier_fills(out, given, earlier)
        out.filled = out.filled | made
    # `report` is what the last call did, as after denoise and clean (a user reads `.report`).
    out.report = out.fill_report
    return out


def _fill(
    motion: Motion,
    method: str,
    *,
    max_gap: float | None,
    max_error: float | None,
    max_edge_gap: float | None,
    points: Sequence[str] | None,
    exclude: Sequence[str] | None,
    frames: tuple[int, int] | None,
    include_unlabelled: bool,
    constraints: str,
    validation_rounds: int,
    seed: int,
    prior: Prior | None,
    window_frames: int | None,
    overlap_frames: int | None,
    progress: ProgressCallback | None,
    workers: int | None,
    second_pass: bool,
    only: NDArray[np.bool_] | None,
    options: dict[str, Any],
    rigid: list[cons.Distance] | None = None,
) -> Motion:
    """:func:`fill`, with its second pass (:func:`_second_pass`) or without, and restricted to
    the gaps that start at an ``only`` sample (the second pass's own calls; the other gaps are
    left as they are, with a reason). ``rigid``: the skeleton's and learned distances to hold
    instead of learning them from ``motion`` (the second pass's calls, whose other gaps hold
    first fills that are not measurements)."""
    options = _with_units(method, options, motion.units)
    t0 = time.perf_counter()
    check_fill_arguments(
        max_gap=max_gap,
        max_error=max_error,
        max_edge_gap=max_edge_gap,
        constraints=constraints,
        validation_rounds=validation_rounds,
        seed=seed,
        frames=frames,
        points=points,
        exclude=exclude,
        include_unlabelled=include_unlabelled,
    )
    nw = resolve_workers(workers)
    placed: dict[str, Any] = {}
    up = 2
    skip = _point_choice(motion, points, exclude, include_unlabelled)
    in_range = _frame_range(motion, frames)
    placed_mask = np.zeros(motion.missing.shape, dtype=bool)
    if prior is not None:
        from .prior import fill_with_prior, up_axis

        if not set(motion.point_names) & set(prior.point_names):
            raise InputError(
                f"the prior knows none of this take's {motion.n_points} points (prior: "
                f"{', '.join(prior.point_names[:4])}, ...; take: "
                f"{', '.join(motion.point_names[:4])}, ...): a prior of another skeleton or "
                "marker set"
            )
        up = up_axis(motion)
        # Only the points and frames asked for are placed.
        with_prior = fill_with_prior(motion, prior)
        placed_mask = with_prior.filled & ~motion.filled
        placed_mask[:, sorted(skip)] = False
        placed_mask[~in_range] = False
        if placed_mask.any():
            positions = motion.positions.copy()
            positions[placed_mask] = with_prior.positions[placed_mask]
            motion = motion.replace(positions=positions, filled=motion.filled | placed_mask)
        placed = {
            "points": [motion.point_names[p] for p in np.flatnonzero(placed_mask.any(axis=0))],
            "n_samples": int(placed_mask.sum()),
        }
    win, ovl = _window_sizes(window_frames, overlap_frames)
    miss = motion.missing
    rate = motion.frame_rate
    report = FillReport(method=method, prior=placed)
    report.settings = {
        "max_gap": max_gap,
        "max_error_mm": max_error,
        "max_edge_gap": max_edge_gap,
        "points": None if points is None else list(points),
        "exclude": None if exclude is None else list(exclude),
        "frames": None if frames is None else [int(frames[0]), int(frames[1])],
        "include_unlabelled": include_unlabelled,
        "constraints": constraints,
        "validation_rounds": validation_rounds,
        "seed": seed,
    }
    never = np.asarray(miss.all(axis=0))
    empty = np.asarray(miss.all(axis=1))

    gaps, shapes = _plan_gaps(
        motion, miss, skip, in_range, never, empty, max_gap, max_edge_gap, method
    )
    if only is not None:
        for g in gaps:
            if g.reason is None and not only[g.start, g.point_index]:
                g.reason = "not refilled in this pass"
    todo = [g for g in gaps if g.reason is None]
    target = np.zeros_like(miss)
    for g in todo:
        target[g.start : g.stop, g.point_index] = True
    keep = np.flatnonzero(~never)
    if rigid is None:
        rigid = _rigid_distances(motion, miss, constraints)
    learned = _constraints_for(motion, miss, target, constraints, rigid)
    if method == "auto":
        # The distances are held here, at the Motion level (with the skeleton's and per gap,
        # checked on the hidden runs), not once more inside the solver.
        options = {**options, "constraints": False, "per_gap": False}
    fill_args = (keep, method, options, (win, ovl), learned, motion.units)
    for g in todo:
        g.constrained = bool(learned)

    alts = _alternatives(method, prior is not None)
    alt_gaps: dict[str, list[GapReport]] = {}
    alt_options: dict[str, dict[str, Any]] = {}
    first: Solved | None = None
    # Each validated gap's model (a variant's name, "constrained" for the method).
    picks: dict[int, str] = {}
    if todo and validation_rounds > 0:
        choice: dict[tuple[int, int], dict[str, Any]] = {}
        if method == "auto":
            # Solve first and let the validation fills average the models this fill chose in
            # the window around them, instead of choosing again (two of the three local-PCA
            # fits of each solve). The final fill takes this solve's values at the gaps still
            # wanted (Solved.narrowed).
            first = _solve_only(
                motion.positions, target, keep, method, options, (win, ovl), progress, nw
            )
            choice = _window_choice(first.summaries)
        unique = sorted(set(shapes.values()))
        # Each gap's run in ``unique`` (a list scan per gap grew with the square of the gaps).
        index_of = {run: i for i, run in enumerate(unique)}
        shape_list = [GapShape(p, a, b) for p, a, b in unique]

        longest = max((g.stop - g.start for g in todo), default=0)
        context = max(int(VALIDATION_CONTEXT_SECONDS * rate), 2 * longest, 10)
        # The rigid model's hidden runs are filled from the donors of the real gaps (else a run
        # measures whatever cluster is seen there, not the one the gap gets).
        # The same for the segment model, from its own clusters (the donors least varying in
        # distance to the point).
        # One measure of how rigidly the points move together, for both (the costly part).
        rigidity = Rigidity.shared(
            motion.positions, np.asarray(~np.isnan(motion.positions).any(axis=2))
        )
        clusters = (
            gap_clusters(motion.positions, unique, best=False, rigidity=rigidity)
            if "rigid" in alts
            else []
        )
        seg_clusters = (
            [
                GapCluster(d, c, b)
                for d, c, b in segment_clusters(
                    motion.positions, unique, rigidity=rigidity, best=False
                )
            ]
            if "segment" in alts
            else []
        )
        # Where a run's own donors are hidden too (another gap's run), the model's choice.
        if clusters:
            alt_options["rigid"] = {"donors": _donors_by_point(unique, clusters), "fallback": True}
        if seg_clusters:
            alt_options["segment"] = {
                "donors": _donors_by_point(unique, seg_clusters),
                "fallback": True,
                "max_spread": SEGMENT_MAX_SPREAD_MM / conversion_factor(motion.units, "mm"),
            }

        def fill_hidden(hidden: NDArray[np.bool_]) -> dict[str, NDArray[np.float64]]:
            given = motion.positions.copy()
            given[hidden] = np.nan
            want = target | hidden
            frames, points = np.nonzero(hidden)
            # Only the frames around the hidden runs: the real gaps elsewhere tell nothing.
            spans = _local_spans(hidden, context)
            # A long take's spans are each about one window, whose solve is serial: the spans
            # run on the threads instead (each span's numbers are its own, so the same bits;
            # not when a span's matrix would take several BLAS threads, as in _solve_values).
            outer = nw if len(spans) > 1 else 1
            if outer > 1 and any(
                _largest_matrix(_window_plans(given[a:b], keep, want[a:b], (win, ovl))[0])
                > SINGLE_THREAD_ENTRIES
                for a, b in spans
            ):
                outer = 1
            inner = 1 if outer > 1 else nw

            def solve_span(span: tuple[int, int]) -> list[tuple[str, NDArray[np.float64]]]:
                a, b = span
                inside = (frames >= a) & (frames < b)
                at = (frames[inside] - a, points[inside])
                parts: list[tuple[str, NDArray[np.float64]]] = []
                # One variant alive at a time: each is as large as the span (a long take's).
                for alt in alts:
                    if alt == "prior" and prior is not None:
                        values = _prior_values(
                            given[a:b], motion.filled[a:b], motion, prior, up, hidden[a:b]
                        )
                        parts.append((alt, values))
                        continue
                    # Only the hidden runs are read: a model that can skip the other gaps does.
                    parts.append(
                        (
                            alt,
                            _model_values(
                                given[a:b],
                                want[a:b],
                                keep,
                                (win, ovl),
                                alt,
                                hidden[a:b],
                                inner,
                                alt_options.get(alt),
                            ),
                        )
                    )
                # Each frame is projected on its own: only those holding hidden samples are read.
                read = np.zeros_like(want[a:b])
                read[hidden[a:b].any(axis=1)] = True
                # Last, in place: the other models have read this span as given.
                est, _, _, _ = _fill_positions(
                    given[a:b],
                    want[a:b],
                    *fill_args,
                    None,
                    movable=read,
                    window_options=_nearest_choice(choice, a) if choice else None,
                    workers=inner,
                    overwrite=True,
                )
                parts.append(("constrained", est[at]))
                # Each donor model's values averaged with the method's at each share
                # (MocapRecovery's model averaging, here one pair at a time, measured on the
                # runs like the others).
                held = dict(parts)
                for alt in BLEND_MODELS:
                    if alt in held and method == "auto":
                        parts.extend(
                            (_blend(alt, w), w * held[alt] + (1.0 - w) * est[at])
                            for w in BLEND_WEIGHTS
                        )
                if method == "auto":
                    parts.append(
                        (
                            CONSENSUS,
                            _consensus(est[at], [held[m] for m in CONSENSUS_MODELS if m in held]),
                        )
                    )
                return parts

            out: dict[str, NDArray[np.float64]] = {}
            if spans:
                out["constrained"] = np.full((frames.size, 3), np.nan)
            with blas_threads(1 if outer > 1 else None):
                work = 3 * keep.size * sum(b - a for a, b in spans)
                pieces = ordered_map(
                    solve_span, spans, outer, processes=work >= PROCESS_MIN_ENTRIES
                )
                for (a, b), parts in zip(spans, pieces, strict=True):
                    inside = (frames >= a) & (frames < b)
                    for name, part in parts:
                        out.setdefault(name, np.full((frames.size, 3), np.nan))[inside] = part
            return out

        # Hidden runs are taken from measured samples only (not from an earlier fill's).
        validation = predict(
            miss | motion.filled,
            shape_list,
            fill_hidden,
            motion.positions,
            conversion_factor(motion.units, "mm"),
            rounds=validation_rounds,
            seed=seed,
        )
        variants = validation.variants
        wins = {
            id(g): [
                alt
                for alt, margin in alts.items()
                if "constrained" in variants
                and (
                    _predicted_better(
                        variants,
                        alt,
                        "constrained",
                        index_of[shapes[id(g)]],
                        PRIOR_SHORTENED_MARGIN
                        if validation.shortened[index_of[shapes[id(g)]]]
                        else margin,
                    )
                    if alt == "prior"
                    else _clearly_better(
                        variants,
                        alt,
                        "constrained",
                        index_of[shapes[id(g)]],
                        margin,
                        exact_only=validation.shortened[index_of[shapes[id(g)]]],
                    )
                )
            ]
            for g in todo
        }
        for g in todo:
            # Interpolation over time across a long gap guesses what the body did meanwhile:
            # its few hidden runs do not make that safe (CMU 124, an ankle's 2 s gap: PCHIP
            # 18-19 mm on both runs, 364 mm on the gap, where the method got 62).
            if g.stop - g.start > PCHIP_MAX_SECONDS * rate:
                wins[id(g)] = [alt for alt in wins[id(g)] if alt != "pchip"]
        # The runs of a point's gaps draw their cluster from the donors of all its gaps: the
        # tightest of those clusters is what they measured.
        # A blend is a weaker rule than a clear win: the rigid-body model's half only from a
        # cluster as tight as the segment model's donors must be (CMU 05_01 s2, calibration
        # bench: an ankle blended with a fill from the foot, the toes and a clavicle, 28 mm of
        # spread, 9.5 mm against the method's 4.4, and the knee held to it 13 -> 24 mm).
        tight = SEGMENT_MAX_SPREAD_MM / conversion_factor(motion.units, "mm")
        rigid_spread = (
            {r: c.spread for r, c in zip(unique, clusters, strict=True)} if clusters else {}
        )

        def won_or_blends(model: str) -> list[tuple[int, int, int]]:
            """The gaps (as runs) where ``model`` won, or its blend with the method may be
            taken."""
            return [
                shapes[id(g)]
                for g in todo
                if model in wins[id(g)]
                or (
                    method == "auto"
                    and any(
                        _blend_better(
                            variants, _blend(model, w), "constrained", index_of[shapes[id(g)]]
                        )
                        for w in BLEND_WEIGHTS
                    )
                )
            ]

        loose = {
            "rigid": _loose_clusters(
                motion,
                rigidity,
                won_or_blends("rigid"),
                _tightest(unique, clusters),
            ),
            "segment": _looser(
                motion,
                rigidity,
                unique,
                seg_clusters,
                set(won_or_blends("segment")),
            ),
        }
        coupled = _coupled(learned, todo)
        for g in todo:
            k = index_of[shapes[id(g)]]
            # The constraints are always kept: dropping them for a gap whose hidden runs did
            # better without them made 16_01 (benchmarks/fill_calibration.py) twice worse.
            pick = "constrained"
            winners = [alt for alt in wins[id(g)] if shapes[id(g)] not in loose.get(alt, ())]
            # Several models beat the method: the one whose runs predict the least error.
            winners.sort(key=lambda alt: _prediction_key(variants, alt, k))
            unknown = "constrained" not in variants or variants["constrained"][0][k] is None
            if not winners and "prior" in alts and unknown:
                winners = ["prior"]
            if not winners and method == "auto" and unknown:
                # No run of its own to judge by (a point seen for a fifth of the take): the
                # model with the fewest free parameters, a hinge on its two least varying
                # donors, else a rigid body on three. On 264 gaps over 76-85 % of a take the
                # segment model was 8.0 mm off at the median, the rigid body 10.8, the local
                # PCA trained on the rest of the point's frames 18.5.
                winners = [alt for alt in UNVALIDATED_MODELS if alt in alts][:1]
            if not winners and method == "auto" and not validation.shortened[k]:
                # No model clearly better: a weighted mean of the method and a donor model
                # whose runs it beats, the one predicted best, an uneven share only by a
                # margin (a method the user named is kept).
                candidates = [
                    _blend(alt, w)
                    for alt in BLEND_MODELS
                    for w in BLEND_WEIGHTS
                    if alt in alts
                    and shapes[id(g)] not in loose.get(alt, ())
                    and not (alt == "rigid" and rigid_spread.get(shapes[id(g)], 0.0) > tight)
                    and _blend_better(variants, _blend(alt, w), "constrained", k)
                ]
                if (
                    first is not None
                    and not coupled(g)
                    and _consensus_better(variants, "constrained", k)
                ):
                    candidates.append(CONSENSUS)
                winners = sorted(
                    candidates,
                    key=lambda alt: (
                        _prediction_key(variants, alt, k)
                        * (1.0 if (_blend_of(alt) or ("", 0.5))[1] == 0.5 else BLEND_UNEVEN_PENALTY)
                    ),
                )
            if winners:
                pick = winners[0]
                # The prior, when it wins too, where its runs predict less.
                if "prior" in winners and pick != "prior":
                    theirs, mine = variants["prior"][0][k], variants[pick][0][k]
                    if theirs is not None and mine is not None and theirs < mine:
                        pick = "prior"
                # A blend keeps the method's share held to the distances.
                g.constrained = (_blend_of(pick) is not None or pick == CONSENSUS) and bool(learned)
                alt_gaps.setdefault(pick, []).append(g)
            if pick in variants:
                g.predicted_rmse_mm = variants[pick][0][k]
                g.checks_mm = variants[pick][1][k]
            g.n_checks = len(g.checks_mm)
            g.check_frames = validation.run_frames[k] if g.n_checks else 0
            picks[id(g)] = pick

    out = motion.replace()
    if target.any():
        movable = np.zeros_like(target)
        for g in gaps:
            if g.reason is None and g.constrained:
                movable[g.start : g.stop, g.point_index] = True
        # The first solve's values at the gaps still wanted (gaps are only ever left out since,
        # and each was missing in every window's matrix all along). A window that was widened
        # for a gap since left out keeps that context: solving it again without it gave no
        # better fill and cost a second solve of most of a long take.
        reuse = None if first is None else first.narrowed(target)
        # The other models' values first: the distance projection below must see them where
        # they will stand (a gap taken by the rigid-body model, left at the method's values
        # while its neighbours were projected, pulled them toward the method's error).
        preset = []
        picked = {alt: [g for g in alt_gaps[alt] if g.reason is None] for alt in alt_gaps}
        # Each donor model fills once, every sample any pick reads of it (a clear win, blends
        # and the consensus): its value at a gap does not depend on which other gaps are read
        # (each gap is filled from the measured samples alone), and each fill of a long take
        # costs about a second however few samples it reads.
        need: dict[str, NDArray[np.bool_]] = {}
        for alt, used in picked.items():
            blend = _blend_of(alt)
            models = (
                [m for m in CONSENSUS_MODELS if m in alts]
                if alt == CONSENSUS and first is not None
                else [alt if blend is None else blend[0]]
            )
            for m in models:
                if m == "prior":
                    continue
                at = need.setdefault(m, np.zeros_like(target))
                for g in used:
                    at[g.start : g.stop, g.point_index] = True
        solved_by = {
            m: (
                at,
                _model_values(
                    motion.positions, target, keep, (win, ovl), m, at, nw, alt_options.get(m)
                ),
            )
            for m, at in need.items()
        }
        del need

        def values_of(m: str, read: NDArray[np.bool_]) -> NDArray[np.float64]:
            """Model ``m``'s values at ``read`` (some of its samples), in their order."""
            at, values = solved_by[m]
            return values[read[at]]

        for alt, used in picked.items():
            if not used:
                continue
            # Each read sample's gap (a label per sample: a long take's copy would be 6 times
            # larger).
            label = np.full(target.shape, -1, dtype=np.int32)
            for k, g in enumerate(used):
                label[g.start : g.stop, g.point_index] = k
            read = label >= 0
            blend = _blend_of(alt)
            model = alt if blend is None else blend[0]
            if alt == "prior" and prior is not None:
                values = _prior_values(motion.positions, motion.filled, motion, prior, up, read)
            elif alt == CONSENSUS and first is not None:
                values = _consensus(
                    first.values[read[first.target]],
                    [values_of(m, read) for m in CONSENSUS_MODELS if m in alts],
                )
            else:
                values = values_of(model, read)
            of = label[read]
            # A gap the model could not fill (the rigid one: no cluster seen) keeps the method's.
            whole = np.bincount(of[~np.isfinite(values).all(axis=1)], minlength=len(used)) == 0
            take = whole[of]
            frames_read, points_read = np.nonzero(read)
            preset.append(
                (
                    frames_read[take],
                    points_read[take],
                    values[take],
                    1.0 if blend is None else blend[1],
                )
            )
            del label, read, values, of, take, frames_read, points_read
            dropped = {id(g) for g, ok in zip(used, whole, strict=True) if not ok}
            alt_gaps[alt] = [h for h in alt_gaps[alt] if id(h) not in dropped]
            for g, ok in zip(used, whole, strict=True):
                if (not ok or blend is not None or alt == CONSENSUS) and learned:
                    g.constrained = True
                    movable[g.start : g.stop, g.point_index] = True

        # Filled in place in the output's own copy of the take.
        _, blind, summaries, crep = _fill_positions(
            out.positions,
            target,
            *fill_args,
            progress,
            movable=movable & target,
            solved=reuse,
            workers=nw,
            overwrite=True,
            preset=preset,
        )
        first = reuse = None
        del preset
        report.solver = summaries
        report.constraints = crep
        bad = target & ~np.isfinite(out.positions).all(axis=2)
        if bad.any():
            out.positions[bad] = np.nan
            for g in gaps:
                p = g.point_index
                if g.reason is None and bad[g.start : g.stop, p].any():
                    g.reason = (
                        f"the point is not observed anywhere in a fill window of {win} frames"
                        " around this gap; raise window_frames to fill it"
                        if blind[g.start : g.stop, p].any()
                        else "the solver gave no value"
                    )
            target &= ~bad
    elif learned:
        report.constraints = {"mode": constraints, "n_learned": len(learned), "n_used": 0}

    refilled: dict[int, tuple[str, str]] = {}
    if not second_pass:
        report.second_pass = {"skipped": "second_pass=False"}
    elif method != "auto":
        report.second_pass = {"skipped": f"method {method!r} (the second pass is auto's)"}
    elif motion.n_frames >= TEMPER_MAX_FRAMES:
        report.second_pass = {
            "skipped": f"{motion.n_frames} frames (it runs below {TEMPER_MAX_FRAMES})"
        }
    elif not picks:
        report.second_pass = {"skipped": "no gap was validated (nothing to compare a refill to)"}
    if picks:
        if method == "auto" and motion.n_frames < TEMPER_MAX_FRAMES:
            _temper_predictions(
                motion, out.positions, (target, keep, (win, ovl), learned, nw), todo, picks
            )
        if second_pass and method == "auto" and motion.n_frames < TEMPER_MAX_FRAMES:
            refilled, report.second_pass = _second_pass(
                motion,
                out.positions,
                todo,
                picks,
                lambda m, batch: _fill(
                    m,
                    method,
                    max_gap=None,
                    max_error=None,
                    max_edge_gap=None,
                    points=None,
                    exclude=None,
                    frames=None,
                    include_unlabelled=True,
                    constraints=constraints,
                    validation_rounds=validation_rounds,
                    seed=seed,
                    prior=None,
                    window_frames=window_frames,
                    overlap_frames=overlap_frames,
                    progress=None,
                    workers=nw,
                    second_pass=False,
                    only=batch,
                    options=options,
                    rigid=rigid,
                ),
            )
        # Gaps whose predicted error is too large are left missing (after the fill, since how
        # far the other models' fills of a gap lie from its own is part of the prediction).
        for g in todo:
            pred = g.predicted_rmse_mm
            if g.reason is not None or max_error is None:
                continue
            before = g.first_pass_predicted_rmse_mm
            if pred is not None and before is not None and before > max_error >= pred:
                # The second fill's runs take the other gaps' first fills for measurements, so
                # its prediction is optimistic where a gap's neighbours are missing with it: an
                # audit's gaps written on such a prediction were 68-185 mm off (a whole head
                # missing: 36.5 mm predicted, 110 by the first fill, 185 actual).
                g.reason = (
                    f"predicted error {before:.3g} mm (first fill; {pred:.3g} mm after the "
                    f"second pass, whose refill leans on its neighbours' fills) is above "
                    f"max_error {max_error:g} mm"
                )
            elif pred is not None and pred > max_error:
                g.reason = (
                    f"predicted error {pred:.3g} mm is above max_error {max_error:g} mm"
                    if np.isfinite(pred)
                    else "the fill of observed runs like this gap failed"
                )
            elif pred is None and picks.get(id(g)) != "prior":
                # Nothing measured says how good this fill would be: not written by default.
                g.reason = (
                    "no observed run of this point could be hidden like this gap to predict "
                    "its error (max_error=None fills it)"
                )
            else:
                continue
            target[g.start : g.stop, g.point_index] = False
            out.positions[g.start : g.stop, g.point_index] = np.nan

    # The blends, consensus and second pass average fills, which leaves segments off the
    # skeleton's lengths: the filled samples are settled onto them once more.
    cons.settle_segments(out.positions, target, rigid)
    by_alt = {id(g): alt for alt, those in alt_gaps.items() for g in those}
    for g in gaps:
        g.filled = g.reason is None
        if g.filled:
            own = _method_label(method, report.solver, g)
            other = by_alt.get(id(g))
            g.method = (
                own
                if other is None
                else f"{_blend_label(other)} + {own}"
                if _blend_of(other) is not None or other == CONSENSUS
                else other
            )
            if id(g) in refilled:
                how, second = refilled[id(g)]
                g.method = (
                    f"{g.method} + second pass" if how == "mean" else f"second pass: {second}"
                )
    gaps.extend(_prior_gaps(motion, placed_mask))
    gaps.sort(key=lambda g: (g.point_index, g.start))
    report.gaps = gaps
    _count_second_pass(report)
    report.unfilled = sorted(
        (
            UnfilledGap(
                g.point, g.start, g.stop, g.reason, g.point_index, g.first_frame, g.last_frame
            )
            for g in gaps
            if g.reason is not None
        ),
        key=lambda u: (u.point, u.point_index, u.start),
    )
    report.n_filled_samples = int(target.sum() + placed_mask.sum())
    report.filled_points = [
        motion.point_names[p] for p in np.flatnonzero((target | placed_mask).any(axis=0))
    ]
    longest = max((g.stop - g.start for g in gaps if g.filled), default=0)
    report.longest_gap_filled_frames = int(longest)
    report.longest_gap_filled_seconds = longest / rate
    report.seconds = time.perf_counter() - t0
    out.filled = motion.filled | target
    out.fill_report = report
    return out


def _earlier_fills(motion: Motion) -> NDArray[np.bool_]:
    """Samples an earlier fill produced: marked filled, of points that are also measured (a
    point marked filled in every frame it is present is made that way, see :func:`fill`)."""
    flagged = motion.filled & ~motion.missing
    made = flagged.sum(axis=0) == (~motion.missing).sum(axis=0)
    return np.asarray(flagged & ~made[None, :])


def _count_second_pass(report: FillReport) -> None:
    """The second pass's counts in ``report``, of its filled gaps: those it refilled and those
    it changed (gaps later left missing, or given back as earlier fills, are not counted)."""
    if "gaps" in report.second_pass:
        passed = [g for g in report.gaps if g.filled and g.second_pass is not None]
        report.second_pass["gaps"] = len(passed)
        report.second_pass["changed"] = sum(g.second_pass != "kept" for g in passed)


def _with_earlier_fills(out: Motion, motion: Motion, earlier: NDArray[np.bool_]) -> Motion:
    """``out``, the fill of ``motion`` without its ``earlier`` filled samples, with those given
    back where nothing new was filled in their run, and its report about the new fills only."""
    missing = motion.missing
    report = out.fill_report
    assert isinstance(report, FillReport)

    def new(g: GapReport | UnfilledGap) -> bool:
        return bool(missing[g.start : g.stop, g.point_index].any())

    # A run that held missing samples was filled (or left) as one gap; the others get their
    # earlier fills back.
    redone = np.zeros_like(earlier)
    for g in report.gaps:
        if g.filled and new(g):
            redone[g.start : g.stop, g.point_index] = True
    back = earlier & ~redone
    pos = out.positions.copy()
    pos[back] = motion.positions[back]
    result = out.replace(positions=pos, filled=out.filled | back)
    report.gaps = [g for g in report.gaps if new(g)]
    report.unfilled = [u for u in report.unfilled if new(u)]
    for u in report.unfilled:  # the earlier fills given back inside it are not missing
        u.n_missing = int(np.isnan(pos[u.start : u.stop, u.point_index]).any(axis=1).sum())
    _count_second_pass(report)
    fresh = result.filled & missing
    report.n_filled_samples = int(fresh.sum())
    report.filled_points = [motion.point_names[p] for p in np.flatnonzero(fresh.any(axis=0))]
    longest = max((g.stop - g.start for g in report.gaps if g.filled), default=0)
    report.longest_gap_filled_frames = int(longest)
    report.longest_gap_filled_seconds = longest / motion.frame_rate
    report.settings["earlier_filled_samples"] = int(earlier.sum())
    report.settings["earlier_filled_refilled"] = int((earlier & redone).sum())
    result.fill_report = report
    return result


def _prior_gaps(motion: Motion, placed: NDArray[np.bool_]) -> list[GapReport]:
    """One filled gap (method ``"prior"``, kind ``"whole"``, no prediction) per run of frames
    where a motion-library prior placed a point the take never observes."""
    out = []
    for p in np.flatnonzero(placed.any(axis=0)):
        col = np.concatenate([[False], placed[:, p], [False]])
        edges = np.flatnonzero(col[1:] != col[:-1])
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            out.append(
                GapReport(
                    point=motion.point_names[p],
                    start=int(a),
                    stop=int(b),
                    first_frame=motion.first_frame + int(a),
                    last_frame=motion.first_frame + int(b) - 1,
                    seconds=(int(b) - int(a)) / motion.frame_rate,
                    method="prior",
                    predicted_rmse_mm=None,
                    filled=True,
                    kind="whole",
                    point_index=int(p),
                )
            )
    return out


#: Extra solver options for the window solved over frames ``lo:hi``.
WindowOptions = Callable[[int, int], dict[str, Any]]
#: Where a window is solved and from which points: ``(lo, hi, points)``, None: not solved.
Plan = tuple[int, int, NDArray[np.intp]] | None


@dataclass
class Solved:
    """A solve of the take's ``target`` samples, before the distance constraints.

    ``values`` are the blended values at ``target`` (in the order of ``np.nonzero(target)``),
    ``blind`` the samples no window could support, ``summaries`` the solved windows' reports.
    """

    target: NDArray[np.bool_]
    values: NDArray[np.float64]
    blind: NDArray[np.bool_]
    summaries: list[dict[str, Any]]

    def narrowed(self, target: NDArray[np.bool_]) -> Solved:
        """The same solve at ``target``, some of its own samples (its values there)."""
        if (target & ~self.target).any():
            raise ValueError("a narrowed solve needs a subset of the solved samples")
        if np.array_equal(target, self.target):
            return self
        return Solved(target.copy(), self.values[target[self.target]], self.blind, self.summaries)


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_fill_arguments(**kwargs: Any) -> None:
    """Refuse, by name, values of :func:`fill`'s keywords that it cannot use (a number given
    as text, a fractional seed, a bare string for ``points``), before any work (also
    :func:`rankfill.batch`'s check of its options)."""
    for name in ("max_gap", "max_edge_gap"):
        value = kwargs.get(name)
        if value is not None and not (_is_number(value) and value >= 0):
            raise InputError(f"{name} must be a number >= 0 seconds (or None), got {value!r}")
    value = kwargs.get("max_error")
    if value is not None and not (_is_number(value) and value > 0):
        raise InputError(f"max_error must be a number > 0 mm (or None), got {value!r}")
    if "constraints" in kwargs and kwargs["constraints"] not in CONSTRAINT_MODES:
        raise InputError(
            f"constraints must be one of {', '.join(CONSTRAINT_MODES)}, got"
            f" {kwargs['constraints']!r}"
        )
    for name in ("validation_rounds", "seed"):
        if name not in kwargs:
            continue
        value = kwargs[name]
        if not (isinstance(value, numbers.Integral) and not isinstance(value, bool)):
            raise InputError(f"{name} must be an integer, got {value!r}")
        if name == "validation_rounds" and value < 0:
            raise InputError(f"validation_rounds must be an integer >= 0, got {value}")
    frames = kwargs.get("frames")
    if frames is not None and not (
        isinstance(frames, Sequence)
        and not isinstance(frames, str)
        and len(frames) == 2
        and all(isinstance(f, numbers.Integral) and not isinstance(f, bool) for f in frames)
    ):
        raise InputError(f"frames must be (first, last) file frame numbers, got {frames!r}")
    for name in ("points", "exclude"):
        names = kwargs.get(name)
        if names is not None and (
            isinstance(names, str)
            or not isinstance(names, Sequence)
            or not all(isinstance(n, str) for n in names)
        ):
            raise InputError(f"{name} must be a list of point names, got {names!r}")
    asked = kwargs.get("points")
    if asked and set(asked) <= set(kwargs.get("exclude") or ()):
        # exclude takes points away from those asked for: all of them leaves nothing to do
        raise InputError(
            f"exclude names every point that points asks for ({', '.join(map(repr, asked[:5]))}):"
            " nothing would be filled"
        )
    for name in ("include_unlabelled",):
        if name in kwargs and not isinstance(kwargs[name], bool | np.bool_):
            raise InputError(f"{name} must be True or False, got {kwargs[name]!r}")


def check_fill_options(method: str, options: dict[str, Any]) -> None:
    """Refuse, by name, what :func:`fill` with ``method`` and the keywords ``options`` would
    refuse: options the method does not take, values its keywords cannot use, and ``progress``
    (the caller's own; :func:`rankfill.batch` and fill plans check their options with this)."""
    import inspect

    if "progress" in options:
        raise InputError("progress is the caller's own argument, not a fill option")
    params = inspect.signature(fill).parameters
    keywords = {n for n, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY}
    check_options(method, [k for k in options if k not in keywords])
    check_fill_arguments(**{k: v for k, v in options.items() if k in keywords})


def _point_choice(
    motion: Motion,
    points: Sequence[str] | None,
    exclude: Sequence[str] | None,
    include_unlabelled: bool,
) -> dict[int, str]:
    """Points not to fill, with the reason."""
    names = motion.point_names
    # A label a file holds twice names both of its points.
    where: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        where.setdefault(n, []).append(i)
    for label, given in (("points", points), ("exclude", exclude)):
        if given is not None and not list(given):
            raise InputError(f"{label}: no point names given (an empty list)")
        unknown = [n for n in (given or []) if n not in where]
        if unknown:
            raise InputError(
                f"{label}: no point named {', '.join(map(repr, unknown[:5]))} in this motion"
                f" ({len(names)} points, e.g. {', '.join(names[:3])})"
            )
    skip: dict[int, str] = {}
    if points is not None:
        chosen = {i for n in points for i in where[n]}
        skip.update(
            {i: "not among the points asked for" for i in range(len(names)) if i not in chosen}
        )
    for n in exclude or []:
        for i in where[n]:
            skip[i] = "excluded"
    if not include_unlabelled:
        asked = set(points or [])
        for i, n in enumerate(names):
            if i not in skip and is_unlabelled(n) and n not in asked:
                skip[i] = "unlabelled trajectory (include_unlabelled to fill it)"
    return skip


def _frame_range(motion: Motion, frames: tuple[int, int] | None) -> NDArray[np.bool_]:
    n = motion.n_frames
    inside = np.ones(n, dtype=bool)
    if frames is None:
        return inside
    first, last = int(frames[0]), int(frames[1])
    lo, hi = first - motion.first_frame, last - motion.first_frame + 1
    if first > last:
        raise InputError(f"frames {first}:{last} are reversed (FIRST:LAST, FIRST <= LAST)")
    if hi <= 0 or lo >= n:
        f0, f1 = motion.first_frame, motion.first_frame + n - 1
        raise InputError(f"frames {first}:{last} are not within the take's frames {f0}:{f1}")
    inside[:] = False
    inside[max(0, lo) : min(n, hi)] = True
    return inside


def _plan_gaps(
    motion: Motion,
    miss: NDArray[np.bool_],
    skip: dict[int, str],
    in_range: NDArray[np.bool_],
    never: NDArray[np.bool_],
    empty: NDArray[np.bool_],
    max_gap: float | None,
    max_edge_gap: float | None,
    method: str,
) -> tuple[list[GapReport], dict[int, tuple[int, int, int]]]:
    """Every gap, split where no point is seen or the frame range ends, with the reason not to
    fill it (``None`` for the ones to fill); and for those, the whole run each belongs to."""
    n, rate = motion.n_frames, motion.frame_rate
    names = motion.point_names
    gaps: list[GapReport] = []
    shapes: dict[int, tuple[int, int, int]] = {}

    def entry(p: int, a: int, b: int, kind: str, reason: str | None) -> GapReport:
        g = GapReport(
            names[p],
            a,
            b,
            motion.first_frame + a,
            motion.first_frame + b - 1,
            (b - a) / rate,
            method,
            None,
            False,
            reason,
            kind,
            point_index=p,
        )
        gaps.append(g)
        return g

    # Frames where no point is seen are no part of an extrapolation, nor of the take's length.
    content = int((~empty).sum()) or n
    # Frames before each frame where no point is seen, and outside the frames asked for.
    n_empty = np.concatenate([[0], np.cumsum(empty)]).tolist()
    n_out = np.concatenate([[0], np.cumsum(~in_range)]).tolist()
    for p in range(motion.n_points):
        if never[p]:
            entry(p, 0, n, "whole", "point never observed in the take")
            continue
        for a, b in find_gaps(miss[:, p]):
            kind = "start" if a == 0 else "end" if b == n else "interior"
            length = b - a
            reason = skip.get(p)
            if reason is None and max_gap is not None and length > max_gap * rate + 1e-9:
                reason = f"gap of {length / rate:.3g} s is longer than max_gap {max_gap:g} s"
            if reason is None and kind != "interior" and max_edge_gap is not None:
                reason = _edge_reason(kind, int((~empty[a:b]).sum()), content, rate, max_edge_gap)
            if n_empty[b] == n_empty[a] and n_out[b] == n_out[a]:
                # The usual gap, whole (a long take has tens of thousands: three searches of
                # runs each were a second of its fill).
                parts = [(0, length)]
            else:
                for lo, hi in find_gaps(empty[a:b]):
                    entry(p, a + lo, a + hi, kind, "no point is observed in these frames")
                for lo, hi in find_gaps(~empty[a:b] & ~in_range[a:b]):
                    entry(p, a + lo, a + hi, kind, "outside the frames asked for")
                parts = find_gaps(~empty[a:b] & in_range[a:b])
            for lo, hi in parts:
                g = entry(p, a + lo, a + hi, kind, reason)
                if reason is None:
                    shapes[id(g)] = (p, a, b)
    gaps.sort(key=lambda g: (g.point_index, g.start))
    return gaps, shapes


def _edge_reason(
    kind: str, frames: int, content: int, rate: float, max_edge_gap: float
) -> str | None:
    """Why an extrapolation of ``frames`` (those where some point is seen) at the ``kind``
    end of a take of ``content`` such frames is not made by default, or None."""
    if frames > max_edge_gap * rate + 1e-9:
        return (
            f"extrapolation of {frames / rate:.3g} s at the {kind} of the take is longer than "
            f"max_edge_gap {max_edge_gap:g} s"
        )
    if frames > MAX_EDGE_FRACTION * content:
        return (
            f"extrapolation of {frames / rate:.3g} s at the {kind} of the take is longer than "
            f"{MAX_EDGE_FRACTION:g} of the take's {content / rate:.3g} s"
        )
    return None


def _rigid_distances(motion: Motion, miss: NDArray[np.bool_], mode: str) -> list[cons.Distance]:
    """The skeleton's segments and the learned near-constant distances of ``motion``."""
    measured = ~miss & ~motion.filled
    skel: list[cons.Distance] = []
    learned: list[cons.Distance] = []
    if mode in ("auto", "skeleton") and motion.skeleton is not None:
        skel = cons.skeleton_distances(motion.positions, measured, motion.skeleton)
    if mode in ("auto", "learned"):
        learned = cons.learn_distances(motion.positions, measured, units=motion.units)
        # A segment the take holds to rounding at its length is held as the take's own
        # distance, and in the same order: a joint take is filled the same with its skeleton
        # as without (with the segments settled apart, CMU 49_20's ankle went 0.12 -> 0.71
        # mm, a blend chosen on hidden runs settled otherwise).
        held = cons.merge(cons.confirmed(learned, skel), skel, learned)
        return sorted(held, key=lambda c: (c.a, c.b))
    return cons.merge(skel, learned, [])


def _constraints_for(
    motion: Motion,
    miss: NDArray[np.bool_],
    target: NDArray[np.bool_],
    mode: str,
    rigid: list[cons.Distance],
) -> list[cons.Distance]:
    """``rigid`` and the distances banded around the ``target`` gaps."""
    bands: list[cons.Distance] = []
    if mode in ("auto", "learned"):
        measured = ~miss & ~motion.filled
        bands = cons.band_distances(motion.positions, measured, target, units=motion.units)
    return cons.merge(rigid, [], bands)


def _fill_positions(
    positions: NDArray[np.float64],
    target: NDArray[np.bool_],
    keep: NDArray[np.intp],
    method: str,
    options: dict[str, Any],
    sizes: tuple[int, int],
    distances: list[cons.Distance],
    units: str,
    progress: ProgressCallback | None,
    movable: NDArray[np.bool_] | None = None,
    window_options: WindowOptions | None = None,
    solved: Solved | None = None,
    workers: int = 1,
    overwrite: bool = False,
    preset: list[tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], float]]
    | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], list[dict[str, Any]], dict[str, Any]]:
    """Fill ``target`` of ``positions`` (not modified, unless ``overwrite``: then filled in
    place and returned, which saves a copy of the take): solver, then distance constraints.
    ``preset``: ``(frames, points, values, weight)``: the solver's values there moved to
    ``weight * values + (1 - weight) * own`` (1: replaced) before the constraints (other
    models' fills, which the projection holds its movable samples to).

    Only ``movable`` filled samples (default: all of ``target``) are projected. ``solved``: the
    solver's output for this ``target`` (:func:`_solve_only`), which is then not solved again.
    ``workers``: threads or processes for the windows, threads for the projection (the same
    numbers as one).
    Returns the filled positions (NaN where the solver gave nothing), the samples no window
    could support, the solver summaries and the constraints report.
    """
    est = positions if overwrite else positions.copy()
    if solved is None:
        summaries: list[dict[str, Any]] = []
        found, blind = _solve_values(
            positions,
            keep,
            target,
            method,
            options,
            summaries,
            sizes,
            progress,
            window_options,
            workers=workers,
        )
        est[target] = found
    else:
        blind, summaries = solved.blind, solved.summaries
        est[target] = solved.values
    for frames, points, values, weight in preset or ():
        if weight == 1.0:
            est[frames, points] = values
        else:
            est[frames, points] = weight * values + (1.0 - weight) * est[frames, points]
    ok = target & np.isfinite(est).all(axis=2)
    est[target & ~ok] = np.nan
    report: dict[str, Any] = {}
    if distances:
        rep = cons.project_distances(
            est, ok if movable is None else ok & movable, distances, units=units, workers=workers
        )
        report = rep.as_dict()
        report["n_learned"] = sum(c.source not in ("skeleton", "confirmed") for c in distances)
        report["n_skeleton"] = sum(c.source in ("skeleton", "confirmed") for c in distances)
        report["n_confirmed"] = sum(c.source == "confirmed" for c in distances)
        report["n_band"] = sum(c.source == "band" for c in distances)
        report.pop("mode")
    return est, blind, summaries, report


def _solve_only(
    positions: NDArray[np.float64],
    target: NDArray[np.bool_],
    keep: NDArray[np.intp],
    method: str,
    options: dict[str, Any],
    sizes: tuple[int, int],
    progress: ProgressCallback | None,
    workers: int = 1,
) -> Solved:
    """The solver's values at ``target`` (before the distance constraints), the blind samples
    and the window summaries: what :func:`_fill_positions` takes as ``solved``."""
    summaries: list[dict[str, Any]] = []
    values, blind = _solve_values(
        positions, keep, target, method, options, summaries, sizes, progress, workers=workers
    )
    return Solved(target.copy(), values, blind, summaries)


def _window_choice(summaries: list[dict[str, Any]]) -> dict[tuple[int, int], dict[str, Any]]:
    """``auto``'s model choice per solved window (keyed by its frames), as the options that make
    ``auto`` average the same models without choosing again."""
    out: dict[tuple[int, int], dict[str, Any]] = {}
    for s in summaries:
        info = s.get("info", {})
        if info.get("chosen") and "frames" in s:
            lo, hi = s["frames"]
            opts: dict[str, Any] = {"models": list(info["chosen"])}
            if info.get("chosen_edge"):
                opts["edge_models"] = list(info["chosen_edge"])
            out[(int(lo), int(hi))] = opts
    return out


def _nearest_choice(choice: dict[tuple[int, int], dict[str, Any]], offset: int) -> WindowOptions:
    """Window options for a fill of frames ``offset:``: the choice of the solved window that
    overlaps the most (none: ``auto`` chooses itself)."""

    def pick(lo: int, hi: int) -> dict[str, Any]:
        lo, hi = lo + offset, hi + offset
        best, found = 0, {}
        for (a, b), opts in choice.items():
            common = min(b, hi) - max(a, lo)
            if common > best:
                best, found = common, opts
        return found

    return pick


def _local_spans(want: NDArray[np.bool_], context: int) -> list[tuple[int, int]]:
    """Frame ranges holding every frame within ``context`` of a ``want`` sample, merged."""
    rows = np.asarray(want.any(axis=1), dtype=np.float64)
    n = rows.size
    c = np.concatenate([[0.0], np.cumsum(rows)])
    idx = np.arange(n)
    near = c[np.minimum(n, idx + context + 1)] - c[np.maximum(0, idx - context)] > 0
    return [(int(a), int(b)) for a, b in find_gaps(near)]


def _alternatives(method: str, with_prior: bool = False) -> dict[str, float]:
    """The models that may replace ``method`` on a gap, with their margins: the rigid-body and
    the segment models (:mod:`rankfill.solvers.segment`) for any other method; interpolation
    over time only for ``auto`` (a user who names a method gets it, unless a cluster of donors
    refills the gap far better); a motion-library prior's placement (:func:`_prior_values`)
    when one is given."""
    out = {m: RIGID_MARGIN for m in ("rigid", "segment") if m != method}
    if method == "auto":
        out["pchip"] = PCHIP_MARGIN
    if with_prior:
        out["prior"] = PRIOR_MARGIN
    return out


def _prior_values(
    positions: NDArray[np.float64],
    filled: NDArray[np.bool_],
    motion: Motion,
    prior: Prior,
    up: int,
    read: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """The ``read`` samples (``(n_read, 3)``, in the order of ``np.nonzero(read)``) placed by
    the prior from the points measured in the same frame (:func:`rankfill.prior.
    conditional_positions`), each run of a point's read samples bridged to its measured ends.

    The regression knows poses, not this body's own offsets from them: its error at the
    measured sample just before a run and just after it is added back across the run, blended
    linearly (one end: held). NaN where the frame has too little measured to go on. Filled
    samples (``filled``: an earlier fill's, such as the prior's whole-take points) do not
    condition anything.
    """
    from .prior import conditional_positions

    measured = np.isfinite(positions).all(axis=2) & ~filled
    given = np.where(measured[..., None], positions, np.nan)
    # The measured samples next to each run, placed too (the point is left out there as well).
    ends = np.zeros_like(read)
    ends[:-1] |= read[1:] & ~read[:-1]
    ends[1:] |= read[:-1] & ~read[1:]
    ends &= measured & ~read
    est = conditional_positions(given, motion.point_names, prior, read | ends, up)
    for p in np.flatnonzero(read.any(axis=0)):
        step = np.diff(np.concatenate([[0], read[:, p].astype(np.int8), [0]]))
        for a, b in zip(np.flatnonzero(step == 1), np.flatnonzero(step == -1), strict=True):
            off = [
                given[f, p] - est[f, p]
                for f in (a - 1, b)
                if 0 <= f < len(read) and ends[f, p] and np.isfinite(est[f, p]).all()
            ]
            if len(off) == 2:
                w = (np.arange(1, b - a + 1) / (b - a + 1))[:, None]
                est[a:b, p] += (1 - w) * off[0] + w * off[1]
            elif off:
                est[a:b, p] += off[0]
    return np.asarray(est[read])


def _geometric_ratio(r: NDArray[np.float64], m: NDArray[np.float64]) -> float:
    """The geometric mean over the runs of ``r / m`` (errors below 1e-6 count as 1e-6).

    Parameters
    ----------
    r, m
        Two models' errors on the same runs.

    Returns
    -------
    float
        Below 1 where ``r``'s model did better on the whole.
    """
    return float(np.exp(np.mean(np.log(np.maximum(r, 1e-6)) - np.log(np.maximum(m, 1e-6)))))


def _paired_runs(
    variants: dict[str, tuple[list[float | None], list[list[float]]]], a: str, b: str, k: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Gap ``k``'s run errors under the variants ``a`` and ``b``, where they can be compared.

    Parameters
    ----------
    variants
        Per validation variant: the gaps' predictions and their runs' errors.
    a, b
        The variants compared.
    k
        The gap.

    Returns
    -------
    tuple of two arrays, or None
        The errors of ``a`` and of ``b``; None where either variant is missing, or they have
        not the same number of runs, at least :data:`RIGID_MIN_CHECKS`, all finite.
    """
    if a not in variants or b not in variants:
        return None
    r, m = np.asarray(variants[a][1][k]), np.asarray(variants[b][1][k])
    if r.size < RIGID_MIN_CHECKS or r.size != m.size:
        return None
    if not (np.isfinite(r).all() and np.isfinite(m).all()):
        return None
    return r, m


def _clearly_better(
    variants: dict[str, tuple[list[float | None], list[list[float]]]],
    challenger: str,
    pick: str,
    k: int,
    margin: float,
    *,
    exact_only: bool = False,
) -> bool:
    """Whether ``challenger`` is clearly better than ``pick`` on gap ``k``'s own runs: on every
    run (at least :data:`RIGID_MIN_CHECKS`, or one reproduced to :data:`EXACT_MM`) by
    :data:`RUN_MARGIN` or reproduced to :data:`EXACT_MM`, and by ``margin`` in geometric mean.
    ``exact_only`` (the gap's runs are shorter than it): only a challenger that reproduced
    every run to :data:`EXACT_MM` is believed."""
    if challenger not in variants:
        return False
    mine = variants[pick][1][k]
    other = variants[challenger][1][k]
    if not other or len(other) != len(mine):
        return False
    r, m = np.asarray(other), np.asarray(mine)
    if not (np.isfinite(r).all() and np.isfinite(m).all()):
        return False
    # A model that wins on runs shorter than the gap may not on the gap (interpolation over
    # time, a rigid-body fill from a cluster that deforms: peer case golf swing s0, a marker's
    # 1.23 s gap, rigid 1.7 and 4.0 mm on its shorter runs, 43.6 mm on the gap against the
    # method's 19.9); a fill exact on every run is exact at any length.
    if exact_only and not (r <= EXACT_MM).all():
        return False
    if len(other) < RIGID_MIN_CHECKS and not (r <= EXACT_MM).all():
        return False
    ratio = _geometric_ratio(r, m)
    return bool(ratio < margin and ((r < RUN_MARGIN * m) | (r <= EXACT_MM) & (r < m)).all())


def _blend(model: str, weight: float) -> str:
    """The name of the validation variant that is ``weight`` of ``model``'s fill and the rest
    the method's."""
    return f"{model}{BLEND_SUFFIX} {weight:g}"


def _blend_of(name: str) -> tuple[str, float] | None:
    """``(model, weight)`` of a blend's variant name (:func:`_blend`), None for any other."""
    model, sep, weight = name.partition(BLEND_SUFFIX + " ")
    return (model, float(weight)) if sep else None


def _coupled(distances: list[cons.Distance], gaps: list[GapReport]) -> Callable[[GapReport], bool]:
    """Whether a gap overlaps in time a gap of a point it keeps one of ``distances`` to (the
    projection then holds each fill to the other's)."""
    partners: dict[int, set[int]] = {}
    for d in distances:
        partners.setdefault(d.a, set()).add(d.b)
        partners.setdefault(d.b, set()).add(d.a)
    by_point: dict[int, list[GapReport]] = {}
    for h in gaps:
        by_point.setdefault(h.point_index, []).append(h)
    # A point's gaps are disjoint: ordered by start, their stops are ordered too, and the one
    # gap that may overlap ``start:stop`` is the first to stop after ``start`` (a long take's
    # hundreds of gaps per partner were each compared with every gap).
    spans: dict[int, tuple[list[int], list[int]]] = {}
    for q, hs in by_point.items():
        hs = sorted(hs, key=lambda h: h.start)
        spans[q] = ([h.start for h in hs], [h.stop for h in hs])

    def overlaps(q: int, start: int, stop: int) -> bool:
        if q not in spans:
            return False
        starts, stops = spans[q]
        k = bisect.bisect_right(stops, start)
        return k < len(starts) and starts[k] < stop

    def coupled(g: GapReport) -> bool:
        return any(overlaps(q, g.start, g.stop) for q in partners.get(g.point_index, ()))

    return coupled


def _consensus(own: NDArray[np.float64], others: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    """The mean of ``own`` (the method's values, ``(n, 3)``) and the coordinate-wise median of
    it and ``others`` (other models' values at the same samples; NaN where one gave none)."""
    stack = np.stack([own, *others])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a sample no other model filled
        median = np.nanmedian(stack, axis=0)
    return 0.5 * own + 0.5 * np.where(np.isfinite(median), median, own)


def _consensus_better(
    variants: dict[str, tuple[list[float | None], list[list[float]]]], pick: str, k: int
) -> bool:
    """Whether :data:`CONSENSUS` beats ``pick`` on every run of gap ``k`` (at least
    :data:`RIGID_MIN_CHECKS`) and by :data:`CONSENSUS_MARGIN` in geometric mean."""
    runs = _paired_runs(variants, CONSENSUS, pick, k)
    if runs is None:
        return False
    r, m = runs
    ratio = _geometric_ratio(r, m)
    return bool(ratio < CONSENSUS_MARGIN and (r < m).all())


def _blend_label(name: str) -> str:
    """How a gap's report names a blend's donor model: ``segment`` for the even mean,
    ``segment 25%`` for another share."""
    model, weight = _blend_of(name) or (name, 0.5)
    return model if weight == 0.5 else f"{model} {100 * weight:.0f}%"


def _blend_better(
    variants: dict[str, tuple[list[float | None], list[list[float]]]],
    blend: str,
    pick: str,
    k: int,
) -> bool:
    """Whether the ``blend`` beats ``pick`` on gap ``k``'s runs (at least
    :data:`RIGID_MIN_CHECKS`): on every one, or on all but one when there are
    :data:`BLEND_ONE_LOSS_RUNS` or more, never worse than :data:`BLEND_LOSS_LIMIT` times
    ``pick``, and by :data:`BLEND_MARGIN` in geometric mean."""
    runs = _paired_runs(variants, blend, pick, k)
    if runs is None:
        return False
    r, m = runs
    ratio = _geometric_ratio(r, m)
    losses = int(np.sum(r >= m))
    allowed = 1 if r.size >= BLEND_ONE_LOSS_RUNS else 0
    return bool(ratio < BLEND_MARGIN and losses <= allowed and (r <= BLEND_LOSS_LIMIT * m).all())


def _prediction_key(
    variants: dict[str, tuple[list[float | None], list[list[float]]]], alt: str, k: int
) -> float:
    """``alt``'s predicted error for gap ``k`` (inf when it has none), to rank winners by;
    predictions below :data:`EXACT_MM` tie (the order of :func:`_alternatives` decides: the
    rigid-body model before the segment's, whose ridge leaves thousandths of a mm on a cluster
    rigid to rounding, where the rigid fill is exact)."""
    pred = variants[alt][0][k] if alt in variants else None
    return max(float(pred), EXACT_MM) if pred is not None and np.isfinite(pred) else np.inf


def _predicted_better(
    variants: dict[str, tuple[list[float | None], list[list[float]]]],
    challenger: str,
    pick: str,
    k: int,
    margin: float,
) -> bool:
    """Whether ``challenger``'s predicted error for gap ``k`` is below ``margin`` times
    ``pick``'s (both known)."""
    if challenger not in variants:
        return False
    theirs, mine = variants[challenger][0][k], variants[pick][0][k]
    return bool(
        theirs is not None
        and mine is not None
        and np.isfinite(theirs)
        and np.isfinite(mine)
        and theirs < margin * mine
    )


def _loose_clusters(
    motion: Motion,
    rigidity: Rigidity,
    runs: list[tuple[int, int, int]],
    tightest: dict[int, float] | None = None,
) -> set[tuple[int, int, int]]:
    """The gap runs ``(point, start, stop)`` whose donor cluster is looser than the best the
    point has (a donor is missing during the gap): spread above :data:`CLUSTER_RATIO` times
    that, plus :data:`CLUSTER_TOLERANCE_MM`. The best is that of the points seen at the gap's
    anchors, or ``tightest[point]`` when lower: the cluster of another gap of the point, which
    its hidden runs (filled from the donors of all its gaps) used. CMU 16_01 s1 (peer case): a
    clavicle's gap inside the upper back's, filled from a cluster without the upper back
    (9.99 mm, the method 1.38) after runs filled with it."""
    if not runs:
        return set()
    tol = CLUSTER_TOLERANCE_MM / conversion_factor(motion.units, "mm")
    distinct = sorted(set(runs))
    found = gap_clusters(motion.positions, distinct, rigidity=rigidity)
    best = tightest or {}
    return {
        r
        for r, c in zip(distinct, found, strict=True)
        if c.spread > CLUSTER_RATIO * min(c.best_spread, best.get(r[0], np.inf)) + tol
    }


def _tightest(runs: list[tuple[int, int, int]], clusters: list[GapCluster]) -> dict[int, float]:
    """Each point's least cluster spread over its gaps ``runs`` (none without ``clusters``)."""
    out: dict[int, float] = {}
    if not clusters:
        return out
    for (p, _, _), c in zip(runs, clusters, strict=True):
        out[p] = min(out.get(p, np.inf), c.spread)
    return out


def _looser(
    motion: Motion,
    rigidity: Rigidity,
    runs: list[tuple[int, int, int]],
    clusters: list[GapCluster],
    asked: set[tuple[int, int, int]],
) -> set[tuple[int, int, int]]:
    """The gaps of ``asked`` (some of ``runs``, whose segment-model ``clusters`` these are)
    whose cluster is looser (:data:`CLUSTER_RATIO`, :data:`CLUSTER_TOLERANCE_MM`) than the
    best the point has at the gap's anchors, or than the tightest of its point's gaps, which
    their hidden runs used (as :func:`_loose_clusters` for the rigid-body model)."""
    if not clusters or not asked:
        return set()
    tol = CLUSTER_TOLERANCE_MM / conversion_factor(motion.units, "mm")
    tightest = _tightest(runs, clusters)
    spread = dict(zip(runs, (c.spread for c in clusters), strict=True))
    distinct = sorted(asked)
    found = segment_clusters(motion.positions, distinct, rigidity=rigidity)
    return {
        r
        for r, (_, _, best) in zip(distinct, found, strict=True)
        if spread[r] > CLUSTER_RATIO * min(tightest[r[0]], best) + tol
    }


def _donors_by_point(
    runs: list[tuple[int, int, int]], clusters: list[GapCluster]
) -> dict[int, list[int]]:
    """Each point's donors: those of the clusters of its gaps (motion point indices)."""
    out: dict[int, set[int]] = {}
    for (p, _, _), c in zip(runs, clusters, strict=True):
        if c.donors is not None:
            out.setdefault(p, set()).update(c.donors)
    return {p: sorted(d) for p, d in out.items()}


def _model_values(
    positions: NDArray[np.float64],
    target: NDArray[np.bool_],
    keep: NDArray[np.intp],
    sizes: tuple[int, int],
    model: str,
    read: NDArray[np.bool_],
    workers: int = 1,
    options: dict[str, Any] | None = None,
) -> NDArray[np.float64]:
    """The ``read`` samples (some of ``target``, ``(n_read, 3)`` in the order of
    ``np.nonzero(read)``) when ``target`` of ``positions`` is filled by another registered
    method, window by window like the method, with the solver ``options`` (a ``donors`` table in
    motion point indices). NaN where it gives nothing (the rigid-body model without a cluster).

    Only the windows holding ``read`` samples are solved (a sample's value comes from the
    windows over its frame alone), and a model that fills only what is read
    (:data:`WANTED_MODELS`) is told so; the others solve the whole of each such window (so
    the values are what a whole fill gives).
    """
    values, _ = _solve_values(
        positions,
        keep,
        target,
        model,
        options or {},
        [],
        sizes,
        None,
        wanted=read,
        tell_solver=model in WANTED_MODELS,
        workers=workers,
    )
    return values[read[target]]


def _with_units(method: str, options: dict[str, Any], units: str) -> dict[str, Any]:
    """``options`` with the motion's ``units`` for a solver that takes them and was not told:
    the PCA's distance weights are 200 mm, which a take in metres read as 200 m (its fill of
    the bundled Vicon trial 420 mm off the same take in mm)."""
    if "units" in solver_spec(method).options and "units" not in options:
        return {**options, "units": units}
    return options


def _temper_predictions(
    motion: Motion,
    filled: NDArray[np.float64],
    solve: tuple[NDArray[np.bool_], NDArray[np.intp], tuple[int, int], list[cons.Distance], int],
    gaps: list[GapReport],
    picks: dict[int, str],
) -> None:
    """Temper each gap's predicted error (from its hidden runs) by how far the fills of
    :data:`DISAGREEMENT_MODELS` lie from ``filled`` on the gap itself (see
    :data:`DISAGREEMENT_WEIGHT`); in place. Each model fills ``solve``'s target (with its
    ``keep``, window sizes, distances and workers) as ``fill`` with that method would; the
    model a gap was filled by is left out of its own. Predictions at or below
    :data:`~rankfill.gap_validation.EXACT_MM`, and the prior's, stay as they are."""
    target, keep, sizes, distances, workers = solve
    todo = [
        g
        for g in gaps
        if g.reason is None
        and g.predicted_rmse_mm is not None
        and g.predicted_rmse_mm > EXACT_MM
        and picks.get(id(g), "prior") != "prior"
    ]
    if not todo:
        return
    read = np.zeros_like(target)
    for g in todo:
        read[g.start : g.stop, g.point_index] = True
    at = np.cumsum(read.ravel()).reshape(read.shape) - 1  # each read sample's row
    references = {}
    for m in DISAGREEMENT_MODELS:
        est, _, _, _ = _fill_positions(
            motion.positions,
            target,
            keep,
            m,
            _with_units(m, {}, motion.units),
            sizes,
            distances,
            motion.units,
            None,
            workers=workers,
        )
        references[m] = est[read]
        del est
    to_mm = conversion_factor(motion.units, "mm")
    for g in todo:
        rows = at[g.start : g.stop, g.point_index]
        chosen = filled[g.start : g.stop, g.point_index]
        pick = picks[id(g)]
        dis = [
            float(np.sqrt(np.mean(np.sum((v[rows] - chosen) ** 2, axis=1))))
            for m, v in references.items()
            if m != pick and np.isfinite(v[rows]).all()
        ]
        if not dis or not np.isfinite(chosen).all():
            continue
        spread = float(np.exp(np.mean(np.log(np.maximum(dis, 1e-9))))) * to_mm
        pred = float(g.predicted_rmse_mm)  # type: ignore[arg-type]
        g.predicted_rmse_mm = float(
            np.exp(
                (1.0 - DISAGREEMENT_WEIGHT) * np.log(pred)
                + DISAGREEMENT_WEIGHT * np.log(DISAGREEMENT_SCALE * max(spread, 1e-9))
            )
        )


def _second_pass(
    motion: Motion,
    positions: NDArray[np.float64],
    todo: list[GapReport],
    picks: dict[int, str],
    refill: Callable[[Motion, NDArray[np.bool_]], Motion],
) -> tuple[dict[int, tuple[str, str]], dict[str, Any]]:
    """Fill again, in ``positions``, each gap of ``todo`` that another point's gap overlaps in
    time, with every other gap at its first fill (``positions``) given as filled samples;
    ``refill(motion, only)`` fills the gaps starting at the ``only`` samples. Gaps that do not
    overlap in time (and are of different points) are refilled in one call. A gap whose second
    fill predicts less error takes the mean of its two fills (and keeps its prediction), or the
    second fill where that is below :data:`SECOND_PASS_REPLACE` times the first's (see
    :data:`SECOND_PASS_NEIGHBOURS` for its prediction). Not run when the calls would hold more
    than :data:`SECOND_PASS_MAX_SAMPLES` samples. Returns what was done to each gap changed
    (``("mean" | "second", the second fill's method)``) and a summary for the report."""
    busy = np.zeros(motion.missing.shape, dtype=bool)
    for g in todo:
        busy[g.start : g.stop, g.point_index] = True
    chosen = []
    for g in todo:
        pred = g.predicted_rmse_mm
        if pred is None or not np.isfinite(pred) or picks.get(id(g)) == "prior":
            continue
        others = busy[g.start : g.stop].copy()
        others[:, g.point_index] = False
        if others.any():
            chosen.append(g)
    batches: list[list[GapReport]] = []
    for g in sorted(chosen, key=lambda g: (g.start, g.point_index)):
        for batch in batches:
            if all(
                h.point_index != g.point_index and (h.stop <= g.start or g.stop <= h.start)
                for h in batch
            ):
                batch.append(g)
                break
        else:
            batches.append([g])
    if len(batches) > SECOND_PASS_MAX_CALLS:
        batches.sort(key=lambda b: -max(float(g.predicted_rmse_mm or 0.0) for g in b))
        left = batches[SECOND_PASS_MAX_CALLS:]
        batches = batches[:SECOND_PASS_MAX_CALLS]
        chosen = [g for b in batches for g in b]
    else:
        left = []
    info: dict[str, Any] = {"gaps": len(chosen), "calls": len(batches), "changed": 0}
    if left:
        info["not_refilled"] = (
            f"{sum(len(b) for b in left)} gaps of smaller predicted error beyond"
            f" {SECOND_PASS_MAX_CALLS} refill calls"
        )
    samples = len(batches) * motion.n_frames * motion.n_points
    if samples > SECOND_PASS_MAX_SAMPLES:
        info["skipped"] = (
            f"{len(batches)} refills of {motion.n_frames} frames x {motion.n_points} points is"
            f" above {SECOND_PASS_MAX_SAMPLES} samples"
        )
        return {}, info
    first = positions.copy()
    preds = [(g, g.predicted_rmse_mm) for g in todo]
    done: dict[int, tuple[str, str]] = {}
    for batch in batches:
        given = first.copy()
        only = np.zeros_like(busy)
        for g in batch:
            given[g.start : g.stop, g.point_index] = np.nan
            only[g.start, g.point_index] = True
        seen = ~np.isnan(given).any(axis=2)
        again = refill(motion.replace(positions=given, filled=motion.filled & seen), only)
        assert again.fill_report is not None
        second = {(h.point_index, h.start): h for h in again.fill_report.gaps if h.filled}
        for g in batch:
            g.second_pass = "kept"
            h = second.get((g.point_index, g.start))
            p1 = g.predicted_rmse_mm
            p2 = None if h is None else h.predicted_rmse_mm
            if h is None or p1 is None or p2 is None or not p2 < p1:
                continue
            rows, p = slice(g.start, g.stop), g.point_index
            if p2 < SECOND_PASS_REPLACE * p1:
                positions[rows, p] = again.positions[rows, p]
                done[id(g)] = ("second", h.method)
            else:
                positions[rows, p] = 0.5 * (first[rows, p] + again.positions[rows, p])
                done[id(g)] = ("mean", h.method)
            g.second_pass = done[id(g)][0]
            # What the other gaps' fills, taken as measured, bring to it.
            donors = _model_donors(given, g, h.method)
            overlap = [
                (min(g.stop, o.stop) - max(g.start, o.start), pred)
                for o, pred in preds
                if o.point_index != p
                and (donors is None or o.point_index in donors)
                and min(g.stop, o.stop) > max(g.start, o.start)
            ]
            frames = sum(n for n, _ in overlap)
            known = [(n, float(q)) for n, q in overlap if q is not None and np.isfinite(q)]
            if len(known) < len(overlap):
                # A fill it leans on whose error nothing measured: neither is this one's.
                theirs = np.inf
            else:
                theirs = np.sqrt(sum(n * q * q for n, q in known) / frames) if frames else 0.0
            if done[id(g)][0] == "second":
                g.first_pass_predicted_rmse_mm = float(p1)
                g.predicted_rmse_mm = float(min(p1, np.hypot(p2, SECOND_PASS_NEIGHBOURS * theirs)))
    info["changed"] = len(done)
    return done, info


def _model_donors(positions: NDArray[np.float64], gap: GapReport, method: str) -> set[int] | None:
    """The points a rigid-body or segment fill of ``gap`` in ``positions`` is made from (the
    only ones whose errors reach it); None for any other fill, which may use every point."""
    span = [(gap.point_index, gap.start, gap.stop)]
    if method == "rigid":
        donors = gap_clusters(positions, span, best=False)[0].donors
    elif method == "segment":
        donors = segment_clusters(positions, span, best=False)[0][0]
    else:
        return None
    return None if donors is None else set(donors)


def _method_label(method: str, summaries: list[dict[str, Any]], gap: GapReport) -> str:
    """The method, and for ``auto`` the models it averaged in the window holding the gap."""
    if method != "auto":
        return method
    for s in summaries:
        lo, hi = s.get("frames", [0, 0])
        if lo <= gap.start < hi:
            found = s.get("info", {})
            key = "chosen_edge" if gap.kind in ("start", "end") else "chosen"
            chosen = found.get(key) or found.get("chosen")
            if chosen:
                return f"auto ({' + '.join(chosen)})"
    return method


def _window_sizes(window_frames: int | None, overlap_frames: int | None) -> tuple[int, int]:
    win = DEFAULT_WINDOW_FRAMES if window_frames is None else int(window_frames)
    ovl = DEFAULT_OVERLAP_FRAMES if overlap_frames is None else int(overlap_frames)
    if win <= 0 or ovl < 0 or ovl >= win:
        raise InputError(f"need 0 <= overlap_frames < window_frames, got {ovl} and {win}")
    return win, ovl


def _solve_values(
    positions: NDArray[np.float64],
    keep: NDArray[np.intp],
    target: NDArray[np.bool_],
    method: str,
    options: dict[str, Any],
    report: list[dict[str, Any]],
    sizes: tuple[int, int],
    progress: ProgressCallback | None,
    window_options: WindowOptions | None = None,
    *,
    wanted: NDArray[np.bool_] | None = None,
    tell_solver: bool = True,
    workers: int = 1,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Solve ``positions`` window by window: the blended values at the ``target`` samples.

    ``positions`` (the input) is ``(F, P, 3)``; the values are ``(n_target, 3)`` in the order
    of ``np.nonzero(target)`` (a long take's gaps hold a few percent of its samples: no copy of
    the take is made). Only the points of ``keep`` that are observed somewhere in a window enter
    that window's matrix, so the matrix a solver sees is at most ``3 P x window_frames``.
    Overlapping windows are blended with linear ramps, normalised by the summed weight of each
    frame. ``window_options(lo, hi)``, if given, adds options for the window solved over frames
    ``lo:hi``. ``wanted`` (``(F, P)``) are the samples that will be read: a window without any
    is not solved (nor its blind samples marked), and the samples of ``target`` outside
    ``wanted`` come back NaN; with ``tell_solver`` it is passed on, window by window, to a
    method that takes the option (the rigid-body model). ``workers > 1`` solves that many
    windows at once on threads (the same numbers: each window's result is blended in the same
    order); when a window is too large for one BLAS thread, which ``complete`` then gives every
    thread, the windows are solved one at a time.

    Returns
    -------
    values, blind
        The values, and ``(F, P)``: samples lying in a window in which their point is never
        observed. Their value is NaN: a window without support for a point must not make one
        up.
    """
    source = positions
    n_frames, n_points = source.shape[:2]
    spans = windows(n_frames, *sizes)
    weight = np.zeros(n_frames)
    # The target samples of frames a:b are the values cum[a]:cum[b] (row-major order).
    sample_frame = np.nonzero(target)[0]
    cum = np.zeros(n_frames + 1, dtype=np.intp)
    np.cumsum(target.sum(axis=1), out=cum[1:])
    values = np.zeros((sample_frame.size, 3))
    plans, blind = _window_plans(source, keep, target, sizes, wanted)
    if _largest_matrix(plans) > SINGLE_THREAD_ENTRIES:
        workers = 1

    def solve(i: int) -> tuple[NDArray[np.float64], dict[str, Any]] | None:
        """Window ``i``'s own values at the target samples of its frames, and its summary."""
        plan = plans[i]
        if plan is None or not plan[2].size:
            return None
        (a, b), (lo, hi, pts) = spans[i], plan
        tgt = target[a:b]
        chunk = source[lo:hi] if pts.size == n_points else source[lo:hi, pts, :]
        sub = positions_to_matrix(chunk)
        extra = {} if window_options is None else window_options(lo, hi)
        if wanted is not None and tell_solver:
            extra = {**extra, "wanted": np.repeat(wanted[lo:hi, pts].T, 3, axis=0)}
        opts = {**options, **extra}
        if isinstance(opts.get("donors"), dict):
            opts["donors"] = _window_donors(opts["donors"], pts)
        res = complete(sub, np.isfinite(sub), method=method, **opts)
        full = np.full((b - a, n_points, 3), np.nan)
        full[:, pts, :] = matrix_to_positions(res.matrix[:, a - lo : b - lo])
        summary = res.summary()
        summary["frames"] = [lo, hi]
        return full[tgt], summary

    with blas_threads(1 if workers > 1 else None):
        # One BLAS thread throughout when windows run at once: each ``complete`` sets and
        # restores the limit, which must not undo another thread's.
        work = sum(3 * p[2].size * (p[1] - p[0]) for p in plans if p is not None)
        pieces = ordered_map(
            solve, range(len(spans)), workers, processes=work >= PROCESS_MIN_ENTRIES
        )
        for i, solved in enumerate(pieces):
            a, b = spans[i]
            w = span_weights(spans, i)
            weight[a:b] += w
            plan = plans[i]
            if plan is not None:
                if solved is None:
                    own = np.full((cum[b] - cum[a], 3), np.nan)
                else:
                    own = solved[0]
                    report.append(solved[1])
                # NaN in a block survives the sum, so a sample that some window could not fill
                # stays missing instead of being blended towards 0.
                values[cum[a] : cum[b]] += own * w[sample_frame[cum[a] : cum[b]] - a, None]
            if progress is not None:
                progress(i + 1, len(spans))
    values /= weight[sample_frame][:, None]
    if wanted is not None:
        values[~wanted[target]] = np.nan
    return values, blind


def _window_plans(
    source: NDArray[np.float64],
    keep: NDArray[np.intp],
    target: NDArray[np.bool_],
    sizes: tuple[int, int],
    wanted: NDArray[np.bool_] | None = None,
) -> tuple[list[Plan], NDArray[np.bool_]]:
    """Where each window of :func:`_solve_values` is solved and from which points (cheap, so
    that the workers only solve): ``(lo, hi, points)`` per window (None: nothing to solve), and
    the blind samples. A window is widened to the observed samples around the gaps that cross
    its edges (at most window_frames more on each side), so a gap cut by a window edge is
    interpolated from both sides rather than extrapolated from one."""
    n_frames = source.shape[0]
    blind = np.zeros(target.shape, dtype=bool)
    plans: list[Plan] = []
    for a, b in windows(n_frames, *sizes):
        if not target[a:b].any() or (wanted is not None and not wanted[a:b].any()):
            plans.append(None)
            continue
        lo = _reach_back(source, target[a], a, sizes)
        hi = n_frames - _reach_back(source[::-1], target[b - 1], n_frames - b, sizes)
        seen = np.asarray(~np.isnan(source[lo:hi, :, 0]).all(axis=0))
        blind[a:b, keep[~seen[keep]]] = True
        plans.append((lo, hi, keep[seen[keep]]))
    return plans, blind


def _largest_matrix(plans: list[Plan]) -> int:
    """Entries of the largest window matrix of ``plans``."""
    return max((3 * p[2].size * (p[1] - p[0]) for p in plans if p is not None), default=0)


def _window_donors(donors: dict[int, list[int]], pts: NDArray[np.intp]) -> dict[int, list[int]]:
    """A ``donors`` table in motion point indices as the indices of a window's matrix, which
    holds the points ``pts`` only."""
    at = {int(q): i for i, q in enumerate(pts)}
    return {at[p]: [at[q] for q in qs if q in at] for p, qs in donors.items() if p in at}


def _reach_back(
    source: NDArray[np.float64], gap_at_edge: NDArray[np.bool_], edge: int, sizes: tuple[int, int]
) -> int:
    """First frame a window starting at ``edge`` should be solved from.

    For the points whose gap crosses ``edge`` (``gap_at_edge``), go back to their last observed
    frame before ``edge`` and ``overlap_frames`` (at least 10) further for context, but never more
    than ``window_frames`` before ``edge``. Also used on a reversed view for the far edge.
    """
    win, ovl = sizes
    if edge == 0 or not gap_at_edge.any():
        return edge
    lo = max(0, edge - win)
    seen = ~np.isnan(source[lo:edge, gap_at_edge, 0])
    if not seen.any(axis=0).all():
        return lo
    last = lo + (edge - lo - 1) - np.argmax(seen[::-1], axis=0)
    return max(lo, int(last.min()) - max(ovl, 10))
