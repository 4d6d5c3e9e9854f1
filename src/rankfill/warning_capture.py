"""The warnings of one thread, recorded while the process's other threads warn as usual.

``warnings.catch_warnings(record=True)`` swaps process-wide state (``warnings.filters``,
``warnings.showwarning``, the function behind it) and puts it back on exit. Several threads
doing so at once (batch tasks on a Dask worker with several threads) race: a thread records
another's warnings or loses its own, and the last one out can leave the filters changed for
good. :func:`record_warnings` changes that state only while at least one thread records, and in
a way that depends on the thread: one hook, installed by the first thread in and removed by the
last one out (a count, under a lock), sends the warnings of a recording thread to that thread's
list and every other warning to the handler it replaced.

Known limit: code that itself swaps the process-wide state while threads record (a
``catch_warnings`` block on another thread) still takes what is raised meanwhile, as it would
take any other thread's warnings.
"""

from __future__ import annotations

import contextlib
import threading
import warnings
from collections.abc import Callable, Iterator
from typing import Any, Protocol, TextIO, TypeVar, cast

T = TypeVar("T")
R = TypeVar("R")


class _ShowWarning(Protocol):
    """The signature of ``warnings.showwarning``."""

    def __call__(
        self,
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None: ...


_lock = threading.Lock()
#: ``log``: the list the current thread records into (absent or None: not recording).
_local = threading.local()
#: Threads inside :func:`record_warnings` now (the hook is installed while this is > 0).
_users = 0
#: The handler the hook replaced; kept after the hook is removed, so that a copy of the hook
#: that other code puts back later (restoring what it saved) still passes warnings on.
_previous: _ShowWarning | None = None


def _filters() -> list[Any]:
    """``warnings.filters``, looked up each time: ``catch_warnings`` replaces the list."""
    return cast(list[Any], warnings.filters)


def _log() -> list[warnings.WarningMessage] | None:
    log: list[warnings.WarningMessage] | None = getattr(_local, "log", None)
    return log


class _Recording:
    """The message pattern of the hook's filter: matches any text, on recording threads only.

    The warnings machinery calls ``.match(text)`` on a filter's message pattern (the C and the
    Python implementation alike), so this one filter says "always" on a recording thread, as
    ``simplefilter("always")`` did, and lets the process's own filters decide everywhere else.
    """

    def match(self, text: str) -> bool:
        return _log() is not None

    def __repr__(self) -> str:
        return "<rankfill: a thread recording its warnings>"


#: Placed first in ``warnings.filters`` while threads record (found again by identity).
_FILTER = ("always", _Recording(), Warning, None, 0)


def _show(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """The hook: a recording thread's warning goes in its list, any other to the old handler."""
    log = _log()
    if log is not None:
        log.append(warnings.WarningMessage(message, category, filename, lineno, file, line))
    elif _previous is not None:
        _previous(message, category, filename, lineno, file, line)


def _registries_stale() -> None:
    """Make every module's "already warned here" registry stale (cleared at its next use).

    The registry of the module a warning is raised from is consulted before the filters: a
    warning that a thread not recording already raised from the same line, with the same text,
    under an action that remembers it ("default", "once", "module", "ignore"), would be hidden
    from a recording thread whatever its filter says. Bumping the filters' version (what
    ``catch_warnings`` and ``simplefilter`` do) makes each registry clear itself when next
    used. It is bumped as each thread starts recording; recording threads never fill a
    registry themselves ("always" does not), so two takes warning from the same line both get
    the warning. Cost: a "default" warning of other code may show once more afterwards, as
    after any ``catch_warnings``.
    """
    # Private hooks, looked up: 3.11 to 3.13 have the first, 3.14 the second (under its lock).
    bump: Callable[[], None] | None = getattr(warnings, "_filters_mutated", None)
    if bump is not None:
        bump()
        return
    held: Callable[[], None] | None = getattr(warnings, "_filters_mutated_lock_held", None)
    lock: contextlib.AbstractContextManager[object] | None = getattr(warnings, "_lock", None)
    if held is not None and lock is not None:
        with lock:
            held()


@contextlib.contextmanager
def record_warnings() -> Iterator[list[warnings.WarningMessage]]:
    """Record every warning this thread raises inside the block, and only those.

    Like ``catch_warnings(record=True)`` with ``simplefilter("always")``, but other threads'
    warnings still reach the process's handler under its filters, and several threads may
    record at once; ``warnings.filters`` and ``warnings.showwarning`` are as before once the
    last of them is out. Blocks nest (the inner one records).

    Yields
    ------
    list of warnings.WarningMessage
        Filled as the thread warns, in order, duplicates included.
    """
    global _users, _previous
    log: list[warnings.WarningMessage] = []
    with _lock:
        if _users == 0:
            if warnings.showwarning is not _show:  # else a restored copy: do not chain to it
                _previous = warnings.showwarning
                warnings.showwarning = _show
            if not any(f is _FILTER for f in _filters()):
                _filters().insert(0, _FILTER)
        _users += 1
    _registries_stale()
    outer = _log()
    _local.log = log
    try:
        yield log
    finally:
        _local.log = outer
        with _lock:
            _users -= 1
            if _users == 0:
                # Other code may have replaced the hook since: its handler is then kept.
                if warnings.showwarning is _show and _previous is not None:
                    warnings.showwarning = _previous
                filters = _filters()
                for i, f in enumerate(filters):
                    if f is _FILTER:
                        del filters[i]
                        break


def carry_warnings(func: Callable[[T], R]) -> Callable[[T], R]:
    """``func``, such that its warnings go where this thread's go when it runs on another
    thread (a piece of the fill on a worker thread of :func:`rankfill.threads.ordered_map`).

    ``func`` itself when this thread is not recording.
    """
    log = _log()
    if log is None:
        return func

    def run(item: T) -> R:
        outer = _log()
        _local.log = log
        try:
            return func(item)
        finally:
            _local.log = outer

    return run


__all__ = ["carry_warnings", "record_warnings"]
