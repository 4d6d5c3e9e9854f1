"""The in-memory motion: the one type that crosses module borders besides plain arrays."""

from __future__ import annotations

import copy as _copy
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError
from .layout import find_gaps as find_gaps  # re-exported: motion.find_gaps is public
from .layout import matrix_to_positions, positions_to_matrix
from .limits import beyond_volume
from .units import conversion_factor


@dataclass
class Skeleton:
    """Rigid segments joining points of a :class:`Motion`.

    Parameters
    ----------
    edges
        Pairs ``(i, j)`` of point indices joined by a rigid segment (a bone).
    lengths
        Optional rest length of each edge, in the motion's units (same order as ``edges``).
    name
        Free text, e.g. the ASF ``:name``.
    """

    edges: list[tuple[int, int]]
    lengths: list[float] | None = None
    name: str = ""

    def __post_init__(self) -> None:
        self.edges = [(int(a), int(b)) for a, b in self.edges]
        if self.lengths is not None:
            self.lengths = [float(v) for v in self.lengths]
            if len(self.lengths) != len(self.edges):
                raise InputError(
                    f"skeleton has {len(self.edges)} edges but {len(self.lengths)} lengths"
                )

    def validate(self, n_points: int) -> None:
        """Raise :class:`InputError` when an edge names a point index outside ``n_points``."""
        for a, b in self.edges:
            if not (0 <= a < n_points and 0 <= b < n_points) or a == b:
                raise InputError(f"skeleton edge ({a}, {b}) is invalid for {n_points} points")

    def edge_lengths(self, positions: NDArray[np.float64]) -> NDArray[np.float64]:
        """Length of each edge per frame, ``(n_frames, n_edges)``; NaN where an end is missing."""
        if not self.edges:
            return np.zeros((positions.shape[0], 0))
        idx = np.asarray(self.edges)
        d = positions[:, idx[:, 0], :] - positions[:, idx[:, 1], :]
        return np.asarray(np.linalg.norm(d, axis=2), dtype=np.float64)


#: Lowest and highest frame rates a Motion accepts, in Hz (one frame in 1000 s to a megahertz).
MIN_FRAME_RATE = 1e-3
MAX_FRAME_RATE = 1e6


class Motion:
    """Trajectories of points over frames, NaN where a sample is missing.

    Parameters
    ----------
    positions
        Array ``(n_frames, n_points, 3)``; NaN where a sample is missing. Copied to float64.
    point_names
        One name per point.
    frame_rate
        Frames per second (Hz), > 0.
    units
        Length unit of ``positions``: ``"mm"``, ``"m"``, ``"cm"``, ``"in"`` or ``"asf"``.
    skeleton
        Rigid segments between points, if known.
    filled
        Boolean ``(n_frames, n_points)``: samples a fill produced. All False when omitted.
    source
        Whatever a writer needs to give back the rest of the source file (e.g. the C3D it came
        from). Opaque to everything but that format's writer.
    source_path
        The file this motion was read from, if any (writers refuse to overwrite it).
    first_frame
        The file's own number of frame 0 of ``positions`` (a C3D header's first frame, a TRC's
        first ``Frame#``, an AMC's first frame line); reports and the CLI show frames in this
        numbering so that they match what other mocap software shows. When omitted, the
        ``first_frame`` of ``source`` if it has one (a text file's time base), else 0.
    """

    def __init__(
        self,
        positions: ArrayLike,
        point_names: Sequence[str],
        frame_rate: float,
        units: str = "mm",
        skeleton: Skeleton | None = None,
        *,
        filled: ArrayLike | None = None,
        source: Any = None,
        source_path: str | Path | None = None,
        first_frame: int | None = None,
    ) -> None:
        if np.iscomplexobj(positions):
            raise InputError("positions must be real numbers, got complex values")
        try:
            pos = np.array(positions, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as exc:
            raise InputError(f"positions must be numbers: {exc}") from None
        if pos.ndim != 3 or pos.shape[2] != 3:
            raise InputError(f"positions must be (n_frames, n_points, 3), got shape {pos.shape}")
        if np.isinf(pos).any():
            raise InputError("positions contain infinite values; use NaN for missing samples")
        if isinstance(point_names, str):
            # A string is a sequence of letters: "ab" would name two points "a" and "b".
            raise InputError(f"point_names must be a list of names, got the string {point_names!r}")
        names = [str(n) for n in point_names]
        if len(names) != pos.shape[1]:
            raise InputError(f"{len(names)} point names for {pos.shape[1]} points")
        if isinstance(frame_rate, bool) or not isinstance(frame_rate, numbers.Real):
            raise InputError(f"frame_rate must be a positive number of Hz, got {frame_rate!r}")
        rate = float(frame_rate)
        if not np.isfinite(rate) or rate <= 0:
            raise InputError(f"frame_rate must be a positive number of Hz, got {frame_rate!r}")
        if not MIN_FRAME_RATE <= rate <= MAX_FRAME_RATE:
            # A subnormal rate makes every time stamp inf in the written file; no capture
            # system is outside these bounds.
            raise InputError(
                f"frame_rate {rate:g} Hz is outside {MIN_FRAME_RATE:g} to {MAX_FRAME_RATE:g} Hz"
            )
        if not isinstance(units, str):
            raise InputError(f"units must be a unit name such as 'mm', got {units!r}")
        conversion_factor(units, "m")  # validates the unit name
        if skeleton is not None:
            if not isinstance(skeleton, Skeleton):
                raise InputError(
                    f"skeleton must be a rankfill.Skeleton (e.g. Skeleton(edges=...)), got"
                    f" {type(skeleton).__name__}"
                )
            skeleton.validate(pos.shape[1])
        if filled is None:
            fill_mask = np.zeros(pos.shape[:2], dtype=bool)
        else:
            fill_mask = np.array(filled, dtype=bool, copy=True)
            if fill_mask.shape != pos.shape[:2]:
                raise InputError(f"filled must be {pos.shape[:2]}, got {fill_mask.shape}")
        # A sample is missing as a whole: a NaN in one coordinate hides the other two as well.
        pos[np.isnan(pos).any(axis=2)] = np.nan
        self.positions: NDArray[np.float64] = pos
        self.point_names: list[str] = names
        self.frame_rate: float = rate
        self.units: str = units
        self.skeleton: Skeleton | None = skeleton
        self.filled: NDArray[np.bool_] = fill_mask
        self.source: Any = source
        self.source_path: Path | None = None if source_path is None else Path(source_path)
        if first_frame is None:  # a source that records a numbering (a text time base) gives it
            first_frame = getattr(source, "first_frame", 0)
        if isinstance(first_frame, bool) or not isinstance(first_frame, numbers.Integral):
            raise InputError(f"first_frame must be an integer frame number, got {first_frame!r}")
        self.first_frame: int = int(first_frame)
        beyond = beyond_volume(pos, names, self.first_frame, units)
        if beyond is not None:
            raise InputError(f"frame {beyond[1]}, {beyond[0]}")
        #: Set by :func:`rankfill.fill`: what was filled, how, and what was left missing and why.
        self.fill_report: Any = None
        #: Set by :func:`rankfill.fill`, :func:`rankfill.denoise` and :func:`rankfill.clean`:
        #: what the call did (after ``fill``, its ``fill_report``).
        self.report: Any = None

    # ------------------------------------------------------------------ shape
    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.positions.shape[0])

    @property
    def n_points(self) -> int:
        """Number of points (markers or joints)."""
        return int(self.positions.shape[1])

    @property
    def missing(self) -> NDArray[np.bool_]:
        """Boolean ``(n_frames, n_points)``: True where a sample is missing (NaN)."""
        return np.asarray(np.isnan(self.positions).any(axis=2))

    @property
    def duration(self) -> float:
        """Length of the take in seconds (``n_frames / frame_rate``)."""
        return self.n_frames / self.frame_rate

    @property
    def times(self) -> NDArray[np.float64]:
        """Time of each frame in seconds, starting at 0."""
        return np.arange(self.n_frames) / self.frame_rate

    def __repr__(self) -> str:
        miss = self.missing
        return (
            f"Motion({self.n_frames} frames x {self.n_points} points @ {self.frame_rate:g} Hz, "
            f"units={self.units!r}, missing={miss.mean() if miss.size else 0.0:.1%}, "
            f"filled={int(self.filled.sum())})"
        )

    # ------------------------------------------------------------------ matrix layout
    def to_matrix(self) -> NDArray[np.float64]:
        """Paper layout ``(3 * n_points, n_frames)``: rows x1, y1, z1, x2, ...; NaN missing."""
        return positions_to_matrix(self.positions)

    @classmethod
    def from_matrix(
        cls, matrix: ArrayLike, like: Motion, *, filled: ArrayLike | None = None
    ) -> Motion:
        """Build a Motion from a ``(3 * n_points, n_frames)`` matrix, taking the rest from ``like``.

        Parameters
        ----------
        matrix
            Matrix in the layout of :meth:`to_matrix`.
        like
            Motion whose names, rate, units, skeleton and source are copied.
        filled
            Mask of filled samples; ``like.filled`` when omitted.
        """
        mat = np.asarray(matrix, dtype=np.float64)
        if mat.ndim != 2 or mat.shape[0] % 3 != 0:
            raise InputError(f"matrix must be (3 * n_points, n_frames), got shape {mat.shape}")
        n_points = mat.shape[0] // 3
        if n_points != like.n_points:
            raise InputError(f"matrix has {n_points} points, the template motion {like.n_points}")
        positions = matrix_to_positions(mat)
        if filled is not None:
            fill_mask = np.asarray(filled, dtype=bool)
            if fill_mask.shape != positions.shape[:2]:
                raise InputError(
                    f"filled must be (n_frames, n_points) = {positions.shape[:2]}, got shape"
                    f" {fill_mask.shape}"
                )
            return like.replace(positions=positions, filled=fill_mask)
        if like.filled.shape != positions.shape[:2]:
            # Another number of frames than the template's: its flags do not apply.
            return like.replace(positions=positions, filled=None)
        return like.replace(positions=positions, filled=like.filled)

    # ------------------------------------------------------------------ copies
    def replace(self, **changes: Any) -> Motion:
        """A copy with some constructor arguments changed (``positions``, ``units``, ...)."""
        args: dict[str, Any] = {
            "positions": self.positions,
            "point_names": self.point_names,
            "frame_rate": self.frame_rate,
            "units": self.units,
            "skeleton": self.skeleton,
            "filled": self.filled,
            "source": self.source,
            "source_path": self.source_path,
            "first_frame": self.first_frame,
        }
        unknown = set(changes) - set(args)
        if unknown:
            raise InputError(f"Motion.replace got unknown fields {sorted(unknown)}")
        if "filled" not in changes and "positions" in changes:
            args["filled"] = self._filled_for(changes["positions"], changes.get("point_names"))
        args.update(changes)
        out = Motion(**args)
        out.fill_report = self.fill_report
        out.report = self.report
        return out

    def _filled_for(self, positions: ArrayLike, names: Sequence[str] | None) -> Any:
        """The fill mask that goes with new ``positions`` when the caller gave none.

        The same shape keeps the mask; a subset of points (same frames, names all known and
        unique) takes those points' columns; any other reshaping has no fill marks (all False),
        since nothing says which old sample a new one is.
        """
        shape = np.shape(positions)[:2]
        if shape == self.filled.shape:
            return self.filled
        if names is not None and len(shape) == 2 and shape[0] == self.n_frames:
            where = {n: i for i, n in enumerate(self.point_names)}
            wanted = [str(n) for n in names]
            if len(where) == self.n_points and all(n in where for n in wanted):
                return self.filled[:, [where[n] for n in wanted]]
        return None

    def copy(self) -> Motion:
        """A deep copy (the opaque ``source`` included)."""
        out = self.replace(source=_copy.deepcopy(self.source))
        out.fill_report = _copy.deepcopy(self.fill_report)
        out.report = (
            out.fill_report if self.report is self.fill_report else _copy.deepcopy(self.report)
        )
        return out

    def to_units(self, units: str) -> Motion:
        """A copy with positions (and skeleton lengths) converted to ``units``."""
        factor = conversion_factor(self.units, units)
        skel = self.skeleton
        if skel is not None and skel.lengths is not None:
            skel = Skeleton(skel.edges, [v * factor for v in skel.lengths], skel.name)
        return self.replace(positions=self.positions * factor, units=units, skeleton=skel)

    def select_frames(self, start: int, stop: int) -> Motion:
        """Frames ``start:stop`` (array indices, Python slice rules) as a new Motion.

        ``first_frame`` moves with the crop. A source payload that knows how to crop itself
        (a C3D's analog samples, force plates and header; a text file's time base) is cropped to
        the same frames, so that writing the result keeps what the file held for those frames;
        any other source is dropped.
        """
        kept = range(self.n_frames)[start:stop]
        a, b = kept.start, max(kept.start, kept.stop)
        crop = getattr(self.source, "select_frames", None)
        return self.replace(
            positions=self.positions[a:b],
            filled=self.filled[a:b],
            source=crop(a, b) if callable(crop) else None,
            first_frame=self.first_frame + a,
        )


@dataclass
class GapInfo:
    """One run of consecutive missing frames of one point."""

    point: int
    start: int
    stop: int  # exclusive

    @property
    def length(self) -> int:
        """Number of missing frames."""
        return self.stop - self.start


@dataclass
class GapTable:
    """Per-point gap statistics of a motion (what ``rankfill info`` prints).

    Made by :meth:`GapTable.of`; :meth:`per_point` gives one row per point.

    Attributes
    ----------
    point_names
        The motion's point names, in order.
    frame_rate
        Frames per second.
    n_frames
        Frames in the motion.
    gaps
        Every run of consecutive missing frames of one point (``GapInfo``: 0-based ``point``
        index, ``start``, ``stop`` exclusive).
    """

    point_names: list[str]
    frame_rate: float
    n_frames: int
    gaps: list[GapInfo] = field(default_factory=list)

    @classmethod
    def of(cls, motion: Motion) -> GapTable:
        """Gap statistics of ``motion``."""
        miss = motion.missing
        gaps = [GapInfo(p, a, b) for p in range(motion.n_points) for a, b in find_gaps(miss[:, p])]
        return cls(list(motion.point_names), motion.frame_rate, motion.n_frames, gaps)

    def per_point(self) -> list[dict[str, Any]]:
        """One dict per point: name, n_gaps, missing_frames, longest gap in frames and seconds."""
        # One pass over the gaps: filtering them per point is points x gaps (35 s for 20 000
        # points).
        n = len(self.point_names)
        count, missing, longest = [0] * n, [0] * n, [0] * n
        for g in self.gaps:
            count[g.point] += 1
            missing[g.point] += g.length
            longest[g.point] = max(longest[g.point], g.length)
        return [
            {
                "point": name,
                "n_gaps": count[p],
                "missing_frames": int(missing[p]),
                "longest_gap_frames": int(longest[p]),
                "longest_gap_seconds": longest[p] / self.frame_rate,
                "never_observed": missing[p] == self.n_frames,
            }
            for p, name in enumerate(self.point_names)
        ]


def point_indices(point_names: Sequence[str], names: Sequence[str], owner: str) -> list[int]:
    """The indices of ``names`` among ``point_names``.

    Parameters
    ----------
    point_names
        The points there are, in order.
    names
        The points wanted.
    owner
        What holds the points ("motion", "prior"), for the error message.

    Returns
    -------
    list of int
        One index per name, in the order of ``names``.

    Raises
    ------
    InputError
        Naming the unknown names and the first points there are.
    """
    unknown = [n for n in names if n not in point_names]
    if unknown:
        raise InputError(
            f"the {owner} has no point {', '.join(map(repr, unknown))} "
            f"(it has {', '.join(point_names[:12])}"
            f"{', ...' if len(point_names) > 12 else ''})"
        )
    return [point_names.index(n) for n in names]


def describe_gaps(motion: Motion) -> list[dict[str, Any]]:
    """Every gap of every point, with what is seen around it (what ``rankfill gaps`` lists).

    Frames are in the file's own numbering (``motion.first_frame`` + array index).

    Returns
    -------
    list of dict
        One per gap, in point order then time order: ``point``, ``point_index``,
        ``first_frame`` and ``last_frame`` (inclusive), ``n_frames``, ``seconds``,
        ``start_seconds`` (time of the first missing frame from the take's start),
        ``touches_start`` / ``touches_end`` (the gap reaches the take's first / last frame, so
        a fill can only extrapolate there), ``seen_before`` / ``seen_after`` (consecutive
        observed frames of the point just before / after the gap), ``others_seen_all`` (other
        points observed in every frame of the gap: the possible donors of a pattern or rigid
        fill) and ``others_seen_mean`` (mean count of other points observed per gap frame).
    """
    miss = motion.missing
    seen = ~miss
    n = motion.n_frames
    rows: list[dict[str, Any]] = []
    for p, name in enumerate(motion.point_names):
        runs = find_gaps(miss[:, p])
        observed = find_gaps(seen[:, p])
        ends = {b: b - a for a, b in observed}
        starts = {a: b - a for a, b in observed}
        for a, b in runs:
            others = np.delete(seen[a:b], p, axis=1)
            rows.append(
                {
                    "point": name,
                    "point_index": p,
                    "first_frame": motion.first_frame + a,
                    "last_frame": motion.first_frame + b - 1,
                    "n_frames": b - a,
                    "seconds": (b - a) / motion.frame_rate,
                    "start_seconds": a / motion.frame_rate,
                    "touches_start": a == 0,
                    "touches_end": b == n,
                    "seen_before": int(ends.get(a, 0)),
                    "seen_after": int(starts.get(b, 0)),
                    "others_seen_all": int(others.all(axis=0).sum()) if others.size else 0,
                    "others_seen_mean": float(others.sum(axis=1).mean()) if others.size else 0.0,
                }
            )
    return rows
