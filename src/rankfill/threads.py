"""Independent pieces of one fill run on a few threads or processes, their results used in
order.

The windows of a long take's fill and the frame chunks of the distance projection do not read
each other's results. Their work is numpy and BLAS, which release the GIL, but a window's
solve is also thousands of small numpy calls whose Python between them holds it: on two cores
two threads filled a 100-marker, 20 000-frame take only 8 % faster than one, for 26 % more
CPU. Large pieces therefore run on forked processes (:func:`ordered_map` with
``processes=True``), which share the parent's arrays copy-on-write and send back only their
results. Each result is taken in the order of the pieces, so what is built from them (sums,
reports) is the same, to the last bit, as with one thread.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool, ProcessPoolExecutor
from typing import Any, TypeVar, cast

from .errors import InputError
from .warning_capture import carry_warnings

T = TypeVar("T")
R = TypeVar("R")

#: Threads a fill uses by default, at most: each holds one window's solver in memory (a few
#: hundred MB for a 100-marker window of 12 000 frames), so more cores would cost memory for
#: little (the rest of a fill is serial).
MAX_DEFAULT_WORKERS = 2

#: Work (entries of the matrices solved, summed over the pieces) from which the pieces of one
#: call run on processes rather than threads: starting two forked workers costs tens of
#: milliseconds, a few percent of solving a million entries.
PROCESS_MIN_ENTRIES = 2_000_000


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


def ordered_map(
    func: Callable[[T], R], items: Iterable[T], workers: int, *, processes: bool = False
) -> Iterator[R]:
    """``func`` of each item, yielded in the order of ``items``.

    With ``workers > 1`` the calls run on that many threads, at most ``workers`` ahead of the
    result being used (so at most ``2 * workers`` results are held at once); with 1 they run
    here, one after the other. With ``processes`` they run on that many forked processes
    instead where :func:`can_fork` and there are several items (else on threads): ``func``
    and the items are inherited, not sent, and the results and their warnings come back.
    """
    if workers <= 1:
        for item in items:
            yield func(item)
        return
    if processes and can_fork():
        pieces = list(items)
        if len(pieces) > 1:
            yield from _forked_map(func, pieces, workers)
            return
        # One piece: here, where what it learns (the shared rigidity spreads) stays for later.
        items = pieces
    yield from _threaded_map(func, items, workers)


def _threaded_map(func: Callable[[T], R], items: Iterable[T], workers: int) -> Iterator[R]:
    """:func:`ordered_map` on ``workers`` threads."""
    # The pieces' warnings belong to whoever runs the fill (a batch task records its own).
    func = carry_warnings(func)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        yield from _in_order(lambda item: pool.submit(func, item), items, workers)
    _trim_heap()


def _in_order(submit: Callable[[T], Future[R]], items: Iterable[T], workers: int) -> Iterator[R]:
    """The results of ``submit(item)`` in the order of ``items``, at most ``workers`` ahead."""
    pending: deque[Future[R]] = deque()
    try:
        for item in items:
            pending.append(submit(item))
            if len(pending) >= workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    finally:
        # A failure (or a consumer that stops early) leaves no call running on.
        for f in pending:
            f.cancel()


def can_fork() -> bool:
    """Whether pieces may run on forked processes here: on Linux (macOS's system libraries
    are not safe to fork), from the main thread (a library caller's worker thread is left
    alone), and not inside a daemonic process (multiprocessing's pool workers may not have
    children)."""
    return (
        sys.platform.startswith("linux")
        and "fork" in multiprocessing.get_all_start_methods()
        and threading.current_thread() is threading.main_thread()
        and not multiprocessing.current_process().daemon
    )


#: What the forked workers of each :func:`_forked_map` call run: its function and items,
#: inherited by the fork (a closure cannot be pickled), by call number.
_FORKED: dict[int, tuple[Callable[[Any], Any], list[Any]]] = {}
_calls = itertools.count()


def _forked_start() -> None:
    """A worker's set-up: an interrupt is the parent's to handle (it stops the workers),
    and a CLI's SIGTERM handler, inherited, must not raise in a worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _forked_piece(call: int, index: int) -> tuple[Any, list[tuple[Any, ...]]]:
    """Piece ``index`` of call ``call``, in a worker: its result and its warnings."""
    func, items = _FORKED[call]
    with warnings.catch_warnings(record=True) as log:
        warnings.simplefilter("always")
        result = func(items[index])
    return result, [(w.message, w.category, w.filename, w.lineno) for w in log]


#: The registry of the warnings the workers' pieces gave, shown again here: once per message
#: and line under the default filters, as the same warnings from threads are.
_REGISTRY: dict[Any, Any] = {}


def _forked_map(func: Callable[[T], R], items: list[T], workers: int) -> Iterator[R]:
    """:func:`ordered_map` on ``workers`` forked processes."""
    if not items:
        return
    call = next(_calls)
    _FORKED[call] = (func, items)
    try:
        with warnings.catch_warnings():
            # Python 3.12+ warns at every fork of a process with threads, which BLAS's idle
            # pool always has; the workers run only numpy and rankfill code, which take no
            # lock another thread may hold at the fork (glibc's malloc and the interpreter's
            # own locks are reset in the child).
            warnings.filterwarnings(
                "ignore", "This process .* is multi-threaded", DeprecationWarning
            )
            pool: ProcessPoolExecutor | None = None
            try:
                pool = ProcessPoolExecutor(
                    max_workers=min(workers, len(items)),
                    mp_context=multiprocessing.get_context("fork"),
                    initializer=_forked_start,
                )
                # The first submission forks every worker (with "fork", all at once).
                first = pool.submit(_forked_piece, call, 0)
            except OSError:
                # No fork to be had (memory a strict overcommit will not promise, too many
                # processes or open files): the pieces run on threads, as elsewhere.
                if pool is not None:
                    _stop(pool)
                pool = None
        if pool is None:
            yield from _threaded_map(func, items, workers)
            return

        # Every piece is submitted at once: a result is small (the values a piece fills), and
        # a worker must not wait for a slower piece before it to be taken.
        futures = [first, *(pool.submit(_forked_piece, call, i) for i in range(1, len(items)))]
        try:
            for future in futures:
                result, caught = future.result()
                for message, category, filename, lineno in caught:
                    warnings.warn_explicit(message, category, filename, lineno, registry=_REGISTRY)
                yield cast(R, result)
        except BrokenProcessPool as exc:
            _stop(pool)
            raise MemoryError(
                "a worker process of the fill stopped before its result came back (the system "
                "may have run out of memory; workers=1 fills in one process)"
            ) from exc
        except BaseException:
            # An interrupt, an error or a consumer that stops early: the workers stop now,
            # not after their pieces.
            _stop(pool)
            raise
        pool.shutdown(wait=True)
    finally:
        del _FORKED[call]


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop ``pool``'s workers without waiting for their pieces."""
    # Taken before the shutdown, which forgets them.
    procs = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join()
    if manager is not None:
        # It sees its workers gone and ends; bounded, not to hang a failing fill on it.
        manager.join(timeout=10)


__all__ = [
    "MAX_DEFAULT_WORKERS",
    "PROCESS_MIN_ENTRIES",
    "available_cores",
    "can_fork",
    "ordered_map",
    "resolve_workers",
]
