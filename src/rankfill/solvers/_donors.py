"""What the donor-based fills (``pattern``, ``rigid``, ``segment``) share: points from matrix
rows, the gaps of a point, the donors that may serve a gap, the checks of their options, and how
rigidly two points move together."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..layout import find_gaps, matrix_to_positions, positions_to_matrix

Array = NDArray[np.float64]


def as_points(matrix: Array, mask: NDArray[np.bool_]) -> tuple[Array, NDArray[np.bool_]]:
    """``(F, P, 3)`` positions (NaN where unobserved) and ``(F, P)`` seen (all 3 rows observed)."""
    n_rows, n_cols = matrix.shape
    if n_rows % 3:
        raise InputError(f"donor fills need 3 rows per point (x, y, z); got {n_rows} rows")
    pos = matrix_to_positions(np.where(mask, matrix, np.nan))
    seen: NDArray[np.bool_] = np.asarray(mask.reshape(n_rows // 3, 3, n_cols).all(axis=1).T)
    return np.asarray(pos, dtype=np.float64), seen


def to_matrix(pos: Array) -> Array:
    """Back to the ``(3P, F)`` layout."""
    return positions_to_matrix(pos)


@dataclass
class Gap:
    """A run ``start:stop`` of unseen frames of point ``point``, with its observed neighbours."""

    point: int
    start: int
    stop: int
    n_frames: int

    @property
    def anchors(self) -> list[int]:
        """The observed frames just before and just after the gap (those inside the take)."""
        out = [self.start - 1] if self.start > 0 else []
        return out + ([self.stop] if self.stop < self.n_frames else [])

    @property
    def span(self) -> slice:
        """The gap with its anchors."""
        return slice(max(0, self.start - 1), min(self.n_frames, self.stop + 1))


def gaps(seen: NDArray[np.bool_]) -> Iterator[Gap]:
    """Every gap of every point that is seen somewhere."""
    n_frames = seen.shape[0]
    for p in range(seen.shape[1]):
        if seen[:, p].any():
            for a, b in find_gaps(~seen[:, p]):
                yield Gap(p, a, b, n_frames)


def donor_table(option: Any, n_points: int, name: str) -> dict[int, list[int]] | list[int] | None:
    """Check a ``donors=`` option: None, a list of point indices (candidates for every point), or
    a dict ``{target: donor or [donors]}``; indices are matrix points (row // 3)."""
    if option is None:
        return None

    def index(v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 <= v < n_points:
            raise InputError(f"{name}: donors must be point indices 0..{n_points - 1}, got {v!r}")
        return int(v)

    if isinstance(option, dict):
        table: dict[int, list[int]] = {}
        for k, v in option.items():
            vals = [v] if isinstance(v, int | np.integer) else list(v)
            table[index(k)] = [index(x) for x in vals]
        return table
    if isinstance(option, list | tuple | np.ndarray):
        return [index(x) for x in option]
    raise InputError(f"{name}: donors must be a list of point indices or a dict, got {option!r}")


def cluster_options(n_donors: Any, fallback: Any, name: str) -> None:
    """Check the ``n_donors`` and ``fallback`` options of a cluster fill.

    Parameters
    ----------
    n_donors
        The most donors a cluster may have: a whole number >= 3.
    fallback
        Whether a gap the named donors cannot serve is served from every point: a bool.
    name
        The method's name, which starts the error messages.

    Raises
    ------
    InputError
        Where either option is off.
    """
    if isinstance(n_donors, bool) or not isinstance(n_donors, int | np.integer) or n_donors < 3:
        raise InputError(f"{name}: n_donors must be a whole number >= 3, got {n_donors!r}")
    if not isinstance(fallback, bool):
        raise InputError(f"{name}: fallback must be True or False, got {fallback!r}")


def wanted_points(wanted: Any, shape: tuple[int, ...], name: str) -> NDArray[np.bool_] | None:
    """The ``(F, P)`` points wanted by a ``wanted=`` option of a matrix of ``shape``.

    Parameters
    ----------
    wanted
        None (every gap), or a boolean array of the matrix's shape.
    shape
        The matrix's shape ``(3P, F)``.
    name
        The method's name, which starts the error message.

    Returns
    -------
    NDArray[np.bool_] or None
        Per frame and point, whether any of the point's coordinates is wanted (its rows fill
        together); None for ``wanted=None``.

    Raises
    ------
    InputError
        Where ``wanted`` has not the matrix's shape.
    """
    if wanted is None:
        return None
    wanted = np.asarray(wanted, dtype=bool)
    if wanted.shape != shape:
        raise InputError(f"{name}: wanted must have the matrix's shape {shape}, got {wanted.shape}")
    return np.asarray(wanted.reshape(-1, 3, shape[1]).any(axis=1).T)


def candidates(
    table: dict[int, list[int]] | list[int] | None, gap: Gap, seen: NDArray[np.bool_]
) -> list[int]:
    """Donors that may serve ``gap``: seen on every frame of the gap and at its anchors."""
    n_points = seen.shape[1]
    ok = np.asarray(seen[gap.span].all(axis=0))
    ok[gap.point] = False
    if table is None:
        return [int(q) for q in np.flatnonzero(ok)]
    if isinstance(table, dict):
        pool = table.get(gap.point, list(range(n_points)) if not table else [])
    else:
        pool = table
    return [q for q in pool if ok[q]]


_Found = TypeVar("_Found")


def serve(
    choose: Callable[[Array, Rigidity, Gap, list[int], int], _Found | None],
    pos: Array,
    rigidity: Rigidity,
    gap: Gap,
    seen: NDArray[np.bool_],
    table: dict[int, list[int]] | list[int] | None,
    n_donors: int,
    fallback: bool,
) -> _Found | None:
    """The donors ``choose`` picks for ``gap`` among its :func:`candidates`.

    Parameters
    ----------
    choose
        ``(pos, rigidity, gap, pool, n_donors)``: picks the donors from ``pool``, None where
        the pool cannot serve the gap.
    pos, rigidity, gap, n_donors
        Passed on to ``choose``.
    seen
        ``(F, P)``: whether each point is seen at each frame.
    table
        The checked ``donors=`` option (:func:`donor_table`).
    fallback
        Whether a gap the named donors cannot serve is served from every point.

    Returns
    -------
    object or None
        What ``choose`` returned; None where no pool could serve.
    """
    found = choose(pos, rigidity, gap, candidates(table, gap, seen), n_donors)
    if found is None and fallback and table is not None:
        found = choose(pos, rigidity, gap, candidates(None, gap, seen), n_donors)
    return found


#: The rigidity of a pair is measured over at most this many frames, evenly spaced.
RIGIDITY_FRAMES = 3000
#: Within :meth:`Rigidity.sharing` (one :func:`rankfill.fill`), :meth:`Rigidity.shared` keeps
#: the spreads of this many recent takes (or windows), and of fewer when their arrays exceed
#: SHARED_BYTES: one fill asks for the same observed data's spreads many times (the rigid and
#: segment models, their validation runs, the disagreement models and the second pass): on 300
#: markers x 6000 frames, 17 times for 3 distinct data, and the pairs computed again were 13 %
#: of the fill's time. They are let go when the last fill ends.
SHARED_TAKES = 4
SHARED_BYTES = 256 * 2**20


class Rigidity:
    """How far each point is from moving rigidly with a point ``p``: the standard deviation of
    their distance over the frames where both are seen (inf with fewer than 2 such frames); in a
    take longer than :data:`RIGIDITY_FRAMES`, over evenly spaced frames only.

    Computed for a ``p`` when first asked (it does not depend on the gap) and kept; a pair's
    value is the same from either end (the same squared differences, summed in the same order),
    so a later point only computes the pairs not met yet.
    """

    def __init__(self, pos: Array, seen: NDArray[np.bool_]) -> None:
        if seen.shape[0] > RIGIDITY_FRAMES:
            # A long take: the spread of a distance over evenly spaced frames is as good.
            step = int(np.ceil(seen.shape[0] / RIGIDITY_FRAMES))
            pos, seen = pos[::step], seen[::step]
        n_points = seen.shape[1]
        # Points x frames, one contiguous array per coordinate: each distance is then one
        # contiguous pass, with the same sums in the same order as the norm over the (F, P, 3)
        # view and np.nanstd over its frames.
        self._coords = [np.ascontiguousarray(pos[:, :, c].T) for c in range(pos.shape[2])]
        self._seen = np.ascontiguousarray(seen.T)
        self._spread = np.full((n_points, n_points), np.inf)
        self._known = np.eye(n_points, dtype=bool)  # a point is not its own donor: inf
        self._done = np.zeros(n_points, dtype=bool)
        self._order: dict[int, NDArray[np.intp]] = {}
        #: Results of callers that depend only on these spreads, kept for the next gap.
        self.memo: dict[Any, Any] = {}

    _cache: ClassVar[OrderedDict[bytes, Rigidity]] = OrderedDict()
    _cache_lock: ClassVar[threading.Lock] = threading.Lock()
    _sharers: ClassVar[int] = 0

    @classmethod
    @contextmanager
    def sharing(cls) -> Iterator[None]:
        """While inside (in any thread), :meth:`shared` keeps what it makes for the next
        caller; when the last one leaves, everything kept is let go."""
        with cls._cache_lock:
            cls._sharers += 1
        try:
            yield
        finally:
            with cls._cache_lock:
                cls._sharers -= 1
                if cls._sharers == 0:
                    cls._cache.clear()

    @classmethod
    def shared(cls, pos: Array, seen: NDArray[np.bool_]) -> Rigidity:
        """The spreads of this observed data: within :meth:`sharing`, the one already made for
        the same ``pos`` and ``seen`` (equal bytes, unseen values aside) if it is among the
        recent ones, else a new one, kept; outside, a new one.

        The spreads are a function of the data alone, so every caller may share them (and
        the memo of results that depend only on them); pairs are computed when first asked,
        by whichever caller asks first.
        """
        if not cls._sharers:
            return cls(pos, seen)
        if seen.shape[0] > RIGIDITY_FRAMES:
            step = int(np.ceil(seen.shape[0] / RIGIDITY_FRAMES))
            pos, seen = pos[::step], seen[::step]
        digest = hashlib.blake2b(digest_size=16)
        digest.update(repr((pos.shape, seen.shape)).encode())
        digest.update(np.ascontiguousarray(seen).tobytes())
        digest.update(np.ascontiguousarray(np.where(seen[:, :, None], pos, 0.0)).tobytes())
        key = digest.digest()
        with cls._cache_lock:
            got = cls._cache.get(key)
            if got is not None:
                cls._cache.move_to_end(key)
                return got
        made = cls(pos, seen)
        with cls._cache_lock:
            if not cls._sharers:
                return made
            cls._cache[key] = made
            total = sum(r.nbytes for r in cls._cache.values())
            while len(cls._cache) > 1 and (len(cls._cache) > SHARED_TAKES or total > SHARED_BYTES):
                _, old = cls._cache.popitem(last=False)
                total -= old.nbytes
        return made

    @property
    def nbytes(self) -> int:
        """Memory held by the coordinates and the spreads."""
        return (
            sum(c.nbytes for c in self._coords)
            + self._seen.nbytes
            + self._spread.nbytes
            + self._known.nbytes
        )

    def __call__(self, p: int, others: list[int]) -> Array:
        return np.asarray(self.row(p)[others])

    def row(self, p: int) -> Array:
        """The spread of ``p`` against every point (inf for ``p`` itself); read only."""
        if not self._done[p]:
            todo = np.flatnonzero(~self._known[p])
            if todo.size:
                spread = self._pairs(p, todo)
                self._spread[p, todo] = spread
                self._spread[todo, p] = spread
                self._known[p, todo] = True
                self._known[todo, p] = True
            self._done[p] = True
        return np.asarray(self._spread[p])

    def order(self, p: int) -> NDArray[np.intp]:
        """Every point by its spread against ``p`` (stable: ties by index), ``p`` last."""
        got = self._order.get(p)
        if got is None:
            got = np.argsort(self.row(p), kind="stable")
            self._order[p] = got
        return got

    def _pairs(self, p: int, todo: NDArray[np.intp]) -> Array:
        """The spread of the distances from ``p`` to each of ``todo``."""
        whole = todo.size == self._seen.shape[0]
        seen = self._seen if whole else self._seen[todo]
        both = self._seen[p][None, :] & seen
        sq = np.zeros(both.shape)
        for x in self._coords:
            diff = (x if whole else x[todo]) - x[p][None, :]
            diff *= diff
            sq += diff
        with np.errstate(invalid="ignore"):
            dist = np.where(both, np.sqrt(sq), 0.0)
        # The standard deviation over the frames where both are seen, as np.nanstd computes
        # it with the others NaN: sum, mean, squared deviations, sum.
        n = both.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = dist.sum(axis=1, keepdims=True) / n[:, None]
            dev = np.where(both, dist - mean, 0.0)
            std = np.sqrt((dev * dev).sum(axis=1) / n)
        return np.asarray(np.where(n >= 2, std, np.inf))


def ramp(gap: Gap) -> Array:
    """Weight of the "after" anchor across the gap frames: 0 at the frame before, 1 after."""
    return (np.arange(gap.start, gap.stop) - (gap.start - 1)) / (gap.stop - gap.start + 1)
