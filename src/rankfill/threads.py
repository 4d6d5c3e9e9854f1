"""Independent pieces of one fill run on a few threads, their results used in order.

The windows of a long take's fill and the frame chunks of the distance projection do not read
each other's results; their work is numpy and BLAS, which release the GIL, so two threads use
two cores. Each result is taken in the order of the pieces, so what is built from them (sums,
reports) is the same, to the last bit, as with one thread.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import sys
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar, cast

from .errors import InputError
from .warning_capture import carry_warnings

T = TypeVar("T")
R = TypeVar("R")

#: Threads a fill uses by default, at most: each holds one window's solver in memory (a few
#: hundred MB for a 100-marker window of 12 000 frames), so more cores would cost memory for
#: little (the rest of a fill is serial).
MAX_DEFAULT_WORKERS = 2


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def resolve_workers(workers: int | None) -> int:
    """``workers`` checked (a whole number >= 1), or the default: the available cores, at most
    :data:`MAX_DEFAULT_WORKERS`."""
    if workers is None:
        return min(MAX_DEFAULT_WORKERS, available_cores())
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers must be a whole number >= 1 (or None), got {workers!r}")
    return workers


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, looked up once (None elsewhere)."""
    name = ctypes.util.find_library("c") if sys.platform.startswith("linux") else None
    if not name:
        return None
    try:
        func = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):
        return None
    func.argtypes = [ctypes.c_size_t]
    func.restype = ctypes.c_int
    return cast(Callable[[int], int], func)


def _trim_heap() -> None:
    """Give the memory the worker threads freed back to the system (glibc only; elsewhere
    nothing): each thread allocates from its own heap, whose freed blocks another thread does
    not reuse, so without this a long fill's resident memory grows by a window's solve per
    thread and phase."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


def ordered_map(func: Callable[[T], R], items: Iterable[T], workers: int) -> Iterator[R]:
    """``func`` of each item, yielded in the order of ``items``.

    With ``workers > 1`` the calls run on that many threads, at most ``workers`` ahead of the
    result being used (so at most ``2 * workers`` results are held at once); with 1 they run
    here, one after the other.
    """
    if workers <= 1:
        for item in items:
            yield func(item)
        return
    # The pieces' warnings belong to whoever runs the fill (a batch task records its own).
    func = carry_warnings(func)
    pending: deque[Future[R]] = deque()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        source = iter(items)
        try:
            for item in source:
                pending.append(pool.submit(func, item))
                if len(pending) >= workers:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            # A failure (or a consumer that stops early) leaves no call running on.
            for f in pending:
                f.cancel()
    _trim_heap()


__all__ = ["MAX_DEFAULT_WORKERS", "available_cores", "ordered_map", "resolve_workers"]
