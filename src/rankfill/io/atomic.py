"""Atomic outputs: an interrupted run never leaves a half file, and inputs stay untouched."""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import signal
import socket
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from ..errors import OutputError

#: Temporary files of writers whose process is gone are swept after this long even when their
#: owner cannot be checked (written on another host of a cluster).
STALE_PART_SECONDS = 24 * 3600
_HOST = re.sub(r"\W", "_", socket.gethostname(), flags=re.ASCII) or "host"


def part_name(target: Path) -> str:
    """Name of a temporary file for ``target``: ``.<name>.<host>_<pid>_<random>.part``.

    Host and process id tell a later run whether the writer may still be at work (see
    :func:`sweep_stale_parts`); the middle part is one word of ``[A-Za-z0-9_]``, as writers that
    recover the final name from a temporary one expect.
    """
    return f".{target.name}.{_HOST}_{os.getpid()}_{secrets.token_hex(4)}.part"


def _owner(part: str) -> tuple[str, int] | None:
    """``(host, pid)`` from a :func:`part_name`, None for other names."""
    word = part[: -len(".part")].rpartition(".")[2]
    fields = word.rsplit("_", 2)
    if len(fields) != 3 or not fields[0] or not fields[1].isdigit() or not fields[2]:
        return None
    return fields[0], int(fields[1])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: alive as far as we can tell
        return True
    return True


def stale(part: str, mtime: float, now: float) -> bool:
    """Whether a temporary entry named like :func:`part_name` was left by a writer that is gone:
    a process of this host that no longer runs, an entry older than :data:`STALE_PART_SECONDS`,
    or a name :func:`part_name` does not make (older rankfill versions)."""
    owner = _owner(part)
    if owner is None or now - mtime > STALE_PART_SECONDS:
        return True
    host, pid = owner
    return host == _HOST and pid != os.getpid() and not _alive(pid)


def sweep_stale_parts(folder: str | Path, names: Iterable[str] | None = None) -> list[Path]:
    """Delete temporary files that killed writers left in ``folder``; return what was deleted.

    A part file is stale when its writer is a process of this host that no longer runs, when it
    is older than :data:`STALE_PART_SECONDS`, or when its name is not one :func:`part_name`
    makes (older rankfill versions). Parts of live writers, another batch into the same folder
    included, are left alone. ``names`` limits the sweep to the parts of those output names.
    """
    wanted = None if names is None else {f".{n}." for n in names}
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        name = entry.name
        if not (name.startswith(".") and name.endswith(".part")):
            continue
        if wanted is not None and not any(name.startswith(w) for w in wanted):
            continue
        try:
            if not stale(name, entry.stat(follow_symlinks=False).st_mtime, now):
                continue
        except OSError:
            continue
        with contextlib.suppress(OSError):
            os.unlink(entry.path)
            removed.append(Path(entry.path))
    return removed


def same_file(a: str | Path, b: str | Path) -> bool:
    """True when two paths name the same file (after resolving links), existing or not."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.exists() and pb.exists():
            return os.path.samefile(pa, pb)
    except OSError:
        pass
    return pa.resolve() == pb.resolve()


def check_not_input(out: str | Path, inputs: Iterable[str | Path | None]) -> None:
    """Raise :class:`OutputError` when ``out`` is one of ``inputs`` (never overwrite inputs)."""
    for src in inputs:
        if src is not None and same_file(out, src):
            raise OutputError(f"{out}: refusing to overwrite the input file; choose another output")


@contextlib.contextmanager
def atomic_path(path: str | Path, *, protect: Iterable[str | Path | None] = ()) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary file lives in the target folder so the final ``os.replace`` is atomic: readers
    see either the old output or the complete new one. On any exception (Ctrl-C included) the
    temporary file is removed and the old output, if any, is left as it was; one that a killed
    writer of the same output left is removed first.

    Parameters
    ----------
    path
        Final output path.
    protect
        Paths that must not be overwritten (the inputs).
    """
    target = Path(path)
    check_not_input(target, protect)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{target}: output folder {folder} does not exist")
    # A writer of this output killed before it could clean up (SIGKILL, a power cut) left its
    # temporary file: swept now (only those of writers that are gone, see sweep_stale_parts).
    sweep_stale_parts(folder, [target.name])
    tmp = folder / part_name(target)
    # A SIGTERM or Ctrl-C between creating the file and entering the block that removes it
    # would leave it behind: it is held until that block is entered. (Blocking the signals in
    # this thread is not enough: the kernel then hands them to another thread, a BLAS worker,
    # and Python runs the handler in this one at its next instruction, wherever that falls.)
    held = _HeldSignals()
    try:
        _create(tmp, target)
        try:
            held.release()
            yield tmp
            if not tmp.exists() or tmp.stat().st_size == 0:
                raise OutputError(f"{target}: writer produced no data")
            os.replace(tmp, target)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
    finally:
        held.release()


def create_or_match(path: str | Path, data: bytes, what: str = "file") -> None:
    """Create ``path`` holding ``data``, atomically and only if no file has that name; one that
    is there must hold ``data`` already (another writer of the same file: a batch's workers
    writing one subject's skeleton). Raises :class:`OutputError` when it holds something else.

    The file is written under a temporary name and linked onto ``path`` (a link, unlike a
    rename, never replaces what another process put there meanwhile).
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    tmp = folder / part_name(target)
    held = _HeldSignals()
    try:
        _create(tmp, target)
        try:
            held.release()
            tmp.write_bytes(data)
            try:
                os.link(tmp, target)
            except FileExistsError:
                try:
                    same = target.read_bytes() == data
                except OSError as exc:
                    raise OutputError(f"{target}: cannot read the {what} there ({exc})") from None
                if not same:
                    raise OutputError(f"{target}: another {what} is already there") from None
            except OSError as exc:
                raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
        finally:
            with contextlib.suppress(OSError):
                tmp.unlink()
    finally:
        held.release()


def probe_writable(target: str | Path) -> None:
    """Create and remove a temporary file beside ``target``, so that a folder (or file system)
    that refuses it is reported (:class:`OutputError`) before the work rather than after it.
    Permission bits alone do not tell (root ignores them; a read-only mount keeps them). An
    interrupt meanwhile comes once the probe is gone."""
    target = Path(target)
    tmp = (target.parent if str(target.parent) else Path(".")) / part_name(target)
    held = _HeldSignals()
    try:
        _create(tmp, target)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    finally:
        held.release()


def _create(tmp: Path, target: Path) -> None:
    """Create the empty file ``tmp`` (never an existing one) for ``target``."""
    # Created 0o666 and left to the kernel's umask: the mode a plain open() gives, without
    # reading the umask (os.umask sets it, which races with files other threads create).
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise OutputError(
            f"{target}: cannot write in {tmp.parent} ({exc.strerror or exc})"
        ) from None
    os.close(fd)


class _HeldSignals:
    """SIGTERM and SIGINT noted instead of handled until :meth:`release`, which restores the
    handlers and hands them what came meanwhile (the handler's exception is raised there).

    Python runs signal handlers in the main thread only, so elsewhere there is nothing to hold.
    """

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self) -> None:
        self.pending: list[int] = []
        self.saved: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self.saved[sig] = signal.getsignal(sig)
                signal.signal(sig, self._note)

    def _note(self, signum: int, frame: Any) -> None:
        self.pending.append(signum)

    def release(self) -> None:
        saved, self.saved = self.saved, {}
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        pending, self.pending = self.pending, []
        for sig in pending:
            handler = saved.get(sig)
            if callable(handler):
                handler(sig, None)
            else:  # the default action (or ignored): as if it came now
                signal.raise_signal(sig)
