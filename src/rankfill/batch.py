"""Fill many takes at once: one task per file, resumable, never losing data, never an open door.

Each task runs the same ``read -> fill -> write`` path as ``rankfill fill``
(:func:`rankfill.read`, :func:`rankfill.fill`, :func:`rankfill.write`, the last writing
atomically). Outputs mirror the input tree below each pattern's fixed prefix (the folders before
the first glob character), in the input's format (an AMC with its ASF beside it); a QTM
``.tsv``, which rankfill cannot write, as ``.npz``, which keeps positions, names, rate, units,
skeleton and filled flags losslessly.
Every output lands inside the output folder; a pattern's ``..`` is resolved before
matching. A report, ``OUT_DIR/rankfill-batch.json``, is rewritten atomically as files finish,
so a killed run still leaves one.

Patterns are matched by rankfill itself: ``**`` recurses but never follows a symbolic link to a
folder (a link loop cannot multiply the paths), ``*`` and ``?`` do not match a leading dot, and
the extension matches in any letter case (``*.c3d`` matches ``TAKE.C3D``). A path that exists as
written is taken literally even if it contains ``[``.

Re-running skips a file only when its output is up to date: the record the batch wrote beside it
(``.<name>.rankfill.json``) names the same settings (method and fill options) and the same input
(size, modification and status-change times; for AMC also its ASF), and the output is still the
file it wrote (size, modification time, inode). Anything else, an input replaced by an older file
or a re-run with another ``method`` or ``max_gap`` included, is filled again.

Local runs use a pool of worker processes that talk to this process over pipes only: nothing
listens on a network port, so no other user or process can submit work. ``scheduler=`` uses a
running Dask cluster instead; a Dask scheduler runs whatever its clients send, so secure it
(TLS and a private network, see the README).

On a Dask cluster a task writes its output in a private folder beside it and publishes it (a
rename, then its record) only after asking the scheduler, under a lock, that the batch has not
been stopped. Dask cannot stop a task it has started, so this is what makes an interrupted batch
final: once it has raised its flag, no task of it writes an output. A task that cannot reach the
scheduler does not publish either. Files whose results a lost scheduler took with it are
reported ``"pending"`` (not failed) and filled by a re-run.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Generator, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import InputError, OutputError, RankfillError

if TYPE_CHECKING:
    from .motion import Motion

#: Name of the report written in the output folder.
REPORT_NAME = "rankfill-batch.json"
#: Outputs of formats rankfill cannot write get this extension.
FALLBACK_EXTENSION = ".npz"
#: Suffix of the hidden record beside each output (``.<name>.rankfill.json``): how it was made.
SIDECAR_SUFFIX = ".rankfill.json"
#: The report is rewritten at most this often while files complete (and always at the end).
REPORT_INTERVAL_SECONDS = 1.0

_MAGIC = re.compile(r"[*?\[]")


@dataclass
class FileRecord:
    """What happened to one input file.

    ``status`` is ``"done"``, ``"skipped"`` (output up to date), ``"failed"`` (``error`` says
    why, naming the file) or ``"pending"``: not filled by this run through no fault of the file
    (the Dask scheduler or its workers were lost before its result came back; ``error`` says
    so), so that a re-run fills it. A task that finds its batch interrupted when its output is
    ready discards it and returns ``"interrupted"``; the batch, gone by then, never reports it.
    ``seconds`` is the wall time of the task on its worker.
    """

    input: str
    output: str
    status: str
    error: str | None = None
    samples_filled: int = 0
    samples_unfilled: int = 0
    frames: int = 0
    points: int = 0
    seconds: float = 0.0
    #: What the output was made from and with (see :func:`input_fingerprint`); a re-run skips
    #: the file only when both are unchanged and ``output_stat`` still describes the output.
    input_fingerprint: dict[str, Any] | None = None
    settings: dict[str, Any] | None = None
    output_stat: list[int] | None = None
    #: What the reader or the fill warned about (e.g. a guessed BVH unit), one line each.
    warnings: list[str] = field(default_factory=list)


@dataclass
class BatchReport:
    """What :func:`batch` did.

    Attributes
    ----------
    done, skipped
        Input files filled in this run, and those whose output was already up to date.
    failed
        ``(file, error message)`` for each input that could not be filled.
    pending
        ``(file, reason)`` for each input this run did not fill through no fault of its own (a
        lost Dask scheduler); a re-run fills them.
    samples_filled
        Samples filled over all files done in this run.
    seconds
        Wall time of the whole run.
    files
        One :class:`FileRecord` per input, in input order.
    status
        ``"finished"`` (every file done, skipped or failed), ``"incomplete"`` (the run ended
        with files pending), ``"interrupted"`` or ``"error"`` (the run stopped early), or
        ``"running"`` in the report written while it runs.
    """

    done: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    pending: list[tuple[str, str]] = field(default_factory=list)
    samples_filled: int = 0
    seconds: float = 0.0
    files: list[FileRecord] = field(default_factory=list)
    out_dir: str = ""
    method: str = ""
    settings: dict[str, Any] = field(default_factory=dict)
    patterns: list[str] = field(default_factory=list)
    unmatched_patterns: list[str] = field(default_factory=list)
    status: str = "running"

    @property
    def ok(self) -> bool:
        """True when every file was done or skipped (none failed, none left pending)."""
        return not self.failed and not self.pending

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form (what ``rankfill-batch.json`` holds)."""
        return {
            "status": self.status,
            "out_dir": self.out_dir,
            "method": self.method,
            "settings": self.settings,
            "patterns": self.patterns,
            "unmatched_patterns": self.unmatched_patterns,
            "n_files": len(self.files),
            "n_done": len(self.done),
            "n_skipped": len(self.skipped),
            "n_failed": len(self.failed),
            "n_pending": len(self.pending),
            "samples_filled": self.samples_filled,
            "seconds": self.seconds,
            "failed": [{"file": f, "error": e} for f, e in self.failed],
            "pending": [{"file": f, "reason": e} for f, e in self.pending],
            "files": [asdict(r) for r in self.files],
        }


#: ``progress(done, total, record)`` after each file (skipped ones included).
BatchProgress = Callable[[int, int, FileRecord], None]


# --------------------------------------------------------------------------- planning
def output_extension(ext: str) -> str:
    """Extension an output gets for an input with extension ``ext`` (same format if writable)."""
    from .io import WRITABLE_EXTENSIONS

    low = ext.lower()
    return ext if low in WRITABLE_EXTENSIONS else FALLBACK_EXTENSION


def fixed_prefix(pattern: str) -> Path:
    """The folder part of ``pattern`` before its first glob character (``*``, ``?``, ``[``).

    ``takes/**/*.c3d`` -> ``takes``; ``*.c3d`` -> ``.``; a plain file path -> its folder; a plain
    folder -> itself.
    """
    parts = Path(pattern).parts
    fixed: list[str] = []
    for part in parts:
        if _MAGIC.search(part):
            return Path(*fixed) if fixed else Path(".")
        fixed.append(part)
    p = Path(pattern)
    return p if p.is_dir() else p.parent


def _translate(part: str, *, any_case_extension: bool) -> str:
    """A regex for one path component of a glob pattern (``*``, ``?``, ``[...]``)."""
    out = [] if part.startswith(".") else [r"(?!\.)"]  # like glob: * does not match a leading dot
    dot = part.rfind(".")
    ext = part[dot + 1 :] if dot >= 0 else ""
    literal_ext = bool(ext) and any_case_extension and not _MAGIC.search(ext)
    body = part[: dot + 1] if literal_ext else part
    i = 0
    while i < len(body):
        c = body[i]
        if c == "*":
            out.append("[^/]*")
        elif c == "?":
            out.append("[^/]")
        elif c == "[":
            j = body.find("]", i + 2 if body[i + 1 : i + 2] in ("!", "]") else i + 1)
            if j < 0:
                out.append(re.escape(c))
            else:
                inner = body[i + 1 : j]
                neg = inner.startswith("!")
                inner = inner[1:] if neg else inner
                out.append("[" + ("^" if neg else "") + inner.replace("\\", "\\\\") + "]")
                i = j
        else:
            out.append(re.escape(c))
        i += 1
    if literal_ext:
        out.append(f"(?i:{re.escape(ext)})")
    return "".join(out)


def _expand(pattern: str) -> list[Path]:
    """Entries (files, folders, links, anything) below the pattern's fixed prefix that match.

    Walks without following links to folders, and only as deep as the pattern reaches unless it
    has ``**``.
    """
    norm = os.path.normpath(pattern)
    parts = Path(norm).parts
    k = 0
    while k < len(parts) and not _MAGIC.search(parts[k]):
        k += 1
    root = Path(*parts[:k]) if k else Path(".")
    rest = parts[k:]
    if not rest:
        return [root] if os.path.lexists(root) else []
    regex = []
    for n, part in enumerate(rest):
        last = n == len(rest) - 1
        if part == "**":
            regex.append(r"(?:(?!\.)[^/]+/)*" if not last else r"(?:(?!\.)[^/]+/)*(?!\.)[^/]+")
        else:
            regex.append(_translate(part, any_case_extension=last) + ("" if last else "/"))
    rx = re.compile("".join(regex) + r"\Z", re.DOTALL)
    max_depth = None if "**" in rest else len(rest)
    found: list[Path] = []
    for folder, dirs, files in os.walk(root, followlinks=False):
        rel_folder = os.path.relpath(folder, root)
        depth = 0 if rel_folder == "." else rel_folder.count(os.sep) + 1
        for name in dirs + files:
            rel = name if rel_folder == "." else f"{rel_folder}/{name}".replace(os.sep, "/")
            if rx.match(rel):
                found.append(Path(folder) / name)
        if max_depth is not None and depth + 1 >= max_depth:
            dirs[:] = []
    return sorted(found)


def _walk_all(root: Path) -> list[Path]:
    """Every entry below ``root`` but folders, without following links to folders."""
    found: list[Path] = []
    for folder, _dirs, files in os.walk(root, followlinks=False):
        found.extend(Path(folder) / name for name in files)
        # Links to folders are listed in _dirs and not walked; a link named x.c3d still counts.
        found.extend(Path(folder) / d for d in _dirs if os.path.islink(os.path.join(folder, d)))
    return sorted(found)


def plan(patterns: Sequence[str], out_dir: str | Path) -> tuple[list[tuple[Path, Path]], list[str]]:
    """Expand ``patterns`` and pair each input with its output path.

    Patterns are expanded by rankfill itself (see the module docstring), so they work quoted and
    on every shell. Wildcards keep only names with an extension rankfill reads (in any case); a
    folder stands for every readable file below it. Files inside ``out_dir`` are never inputs (a
    re-run must not fill its own outputs), nor is any earlier batch's output (a file with its
    record beside it, :func:`sidecar_path`: another output folder inside the input tree). A
    matching name that is not a regular file (a FIFO, a folder called ``x.c3d``, a dangling
    link) is kept, so that the batch reports it as failed instead of ignoring it.

    Returns
    -------
    (pairs, unmatched)
        ``(input, output)`` pairs in a stable order, and the patterns that matched nothing.
        Every output lies inside ``out_dir``.

    Raises
    ------
    InputError
        When a plain path does not exist or is not a readable format, or nothing matches at all.
    """
    from .io import READABLE_EXTENSIONS

    out = Path(out_dir).resolve()
    pairs: list[tuple[Path, Path]] = []
    seen: dict[Path, Path] = {}  # each file by its real path, as first matched
    inside_out = 0
    earlier_outputs = 0
    unmatched: list[str] = []
    for pattern in patterns:
        literal = Path(pattern)
        if os.path.lexists(literal) and not literal.is_dir():
            if literal.suffix.lower() not in READABLE_EXTENSIONS:
                raise InputError(
                    f"{literal}: rankfill does not read '{literal.suffix or 'no extension'}' "
                    f"files ({', '.join(READABLE_EXTENSIONS)})"
                )
            prefix, found = literal.parent, [literal]
        elif literal.is_dir():
            prefix = Path(os.path.normpath(literal))
            found = _walk_all(prefix)
        elif _MAGIC.search(pattern):
            prefix = fixed_prefix(os.path.normpath(pattern))
            found = _expand(pattern)
        else:
            raise InputError(f"{literal}: no such file")
        n_before = len(pairs)
        already = 0
        for src in found:
            if src.suffix.lower() not in READABLE_EXTENSIONS:
                continue
            real = src.resolve()
            # An earlier batch's output (its record beside it, in this output folder or in
            # another one inside the input tree) is never an input: re-runs would fill their
            # own outputs again, and the tree would grow with every run.
            if real.is_relative_to(out):
                inside_out += 1
                continue
            if sidecar_path(src).is_file():
                earlier_outputs += 1
                continue
            if real in seen:
                already += 1  # an earlier pattern's file: matched, not new
                first = seen[real]
                if os.path.abspath(first) != os.path.abspath(src):
                    # A link to a file already matched: said, not dropped without a word.
                    warnings.warn(
                        f"{src}: the same file as {first} (a link): filled once, as {first}",
                        stacklevel=2,
                    )
                continue
            seen[real] = src
            norm = Path(os.path.normpath(src))
            rel = norm.relative_to(prefix) if norm.is_relative_to(prefix) else Path(src.name)
            if ".." in rel.parts or rel.is_absolute():
                rel = Path(src.name)
            dst = Path(out_dir) / rel.with_suffix(output_extension(src.suffix))
            pairs.append((src, dst))
        if len(pairs) == n_before and not already:
            unmatched.append(pattern)
    if not pairs:
        # Each reason says what would help: another output folder does not make an earlier
        # batch's outputs inputs (their records beside them do that).
        why = []
        if inside_out:
            why.append(
                f"{inside_out} inside the output folder {out_dir}, never inputs: choose another"
                " output folder"
            )
        if earlier_outputs:
            why.append(
                f"{earlier_outputs} written by an earlier batch (a .NAME{SIDECAR_SUFFIX} record"
                " beside each), never inputs: batch their inputs again, or copy them elsewhere"
                " without the records"
            )
        raise InputError(
            f"no motion files match {' '.join(repr(p) for p in patterns)}"
            + (f" ({'; '.join(why)})" if why else "")
        )
    return pairs, unmatched


def inside(path: Path, folder: Path) -> bool:
    """True when ``path`` (resolving the links of the part that exists) lies inside ``folder``."""
    return path.resolve().is_relative_to(folder.resolve())


def settings_of(method: str, options: dict[str, Any]) -> dict[str, Any]:
    """What a batch fills with: the method and the fill options (recorded per file)."""
    return {"method": method, "options": json.loads(json.dumps(options, sort_keys=True))}


def input_fingerprint(src: Path) -> dict[str, Any] | None:
    """Size, modification and status-change times of ``src`` (and of an AMC's ASF).

    The status-change time moves whenever the file is replaced or rewritten, even by one with an
    older modification time. None when the input cannot be examined.
    """
    try:
        st = src.stat()
    except OSError:
        return None
    fp: dict[str, Any] = {
        "size": st.st_size,
        "mtime_ns": st.st_mtime_ns,
        "ctime_ns": st.st_ctime_ns,
    }
    if src.suffix.lower() == ".amc":
        from .io.asf_amc import find_asf

        try:
            asf = find_asf(src)
            ast = asf.stat()
        except (RankfillError, OSError):
            fp["asf"] = None
        else:
            fp["asf"] = [asf.name, ast.st_size, ast.st_mtime_ns, ast.st_ctime_ns]
    return fp


def _output_stat(dst: Path) -> list[int] | None:
    try:
        st = dst.stat()
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns, st.st_ino]


def is_up_to_date(
    src: Path, dst: Path, previous: FileRecord | None = None, settings: dict[str, Any] | None = None
) -> bool:
    """True when the record ``previous`` (:func:`read_sidecar`) shows ``dst`` was made from this
    very ``src`` with these ``settings``, and ``dst`` is still the file it wrote.

    Without a record nothing is known about how an existing output was made, so it is not up to
    date (a newer modification time alone says nothing about the method or a replaced input).
    """
    if previous is None or previous.status not in ("done", "skipped"):
        return False
    if previous.settings != settings or previous.input_fingerprint is None:
        return False
    out = _output_stat(dst)
    if out is None or out[0] == 0 or previous.output_stat != out:
        return False
    return previous.input_fingerprint == input_fingerprint(src)


def sidecar_path(dst: Path) -> Path:
    """Where the batch records how ``dst`` was made: ``.<name>.rankfill.json`` beside it."""
    return dst.with_name(f".{dst.name}{SIDECAR_SUFFIX}")


def read_sidecar(dst: Path) -> FileRecord | None:
    """The record a batch left beside ``dst`` (None when absent or unreadable)."""
    try:
        item = json.loads(sidecar_path(dst).read_text(encoding="utf-8"))
        names = {f.name for f in fields(FileRecord)}
        return FileRecord(**{k: v for k, v in item.items() if k in names})
    except (OSError, ValueError, TypeError, AttributeError):
        return None


def _write_sidecar(rec: FileRecord, dst: Path) -> None:
    from .io.atomic import atomic_path

    with contextlib.suppress(OSError, RankfillError), atomic_path(sidecar_path(dst)) as tmp:
        tmp.write_text(json.dumps(asdict(rec), indent=1) + "\n", encoding="utf-8")


# --------------------------------------------------------------------------- one file
def fill_file(
    src: str | Path, dst: str | Path, method: str = "auto", **fill_options: Any
) -> FileRecord:
    """Read, fill and write one take: the task each worker runs.

    Never raises for a bad take: the error is returned in the record, so one broken file cannot
    stop a batch. The output folder is created if needed; the write is atomic.
    """
    rec, _ = _fill_file(src, dst, method, fill_options, stage=False)
    return rec


@dataclass
class _Staged:
    """An output written in a private folder beside its final place, not published yet."""

    folder: Path
    output: Path
    #: What was written: its filled flags say whether the output has a side file.
    motion: Motion

    @property
    def file(self) -> Path:
        return self.folder / self.output.name


def _fill_file(
    src: str | Path, dst: str | Path, method: str, options: dict[str, Any], *, stage: bool
) -> tuple[FileRecord, _Staged | None]:
    """:func:`fill_file`; with ``stage``, a take that fills is written in a private folder
    beside ``dst`` (its record says ``"staged"``), for :func:`_publish` to move into place."""
    from .fill import fill
    from .io import read, write
    from .solvers.linalg import blas_threads
    from .warning_capture import record_warnings

    t0 = time.perf_counter()
    rec = FileRecord(input=str(src), output=str(dst), status="failed")
    staged: _Staged | None = None
    aside = ""  # the staged file's name, which the writer's messages give
    # Parallelism comes from the workers, one file each: several BLAS threads per task would
    # only fight over the same cores (and small eigh calls get 10x slower that way).
    # A worker's warnings would reach the terminal as Python's two-line traces from another
    # process: they go in the record, which the CLI prints as one line each. Recorded per
    # thread, not with catch_warnings: a Dask worker runs several tasks on threads of one process.
    with blas_threads(1), record_warnings() as caught:
        try:
            motion = read(src)
            rec.frames, rec.points = motion.n_frames, motion.n_points
            # One thread per take too, unless asked: the pool's processes use the cores.
            filled = fill(motion, method, **{"workers": 1, **options})
            Path(dst).parent.mkdir(parents=True, exist_ok=True)
            if stage:
                if Path(dst).suffix.lower() == ".amc":
                    # The ASF goes beside the published AMC: another skeleton there is refused
                    # now, as a direct write would.
                    from .io.asf_amc import skeleton_for

                    skeleton_for(filled, dst)
                staged = _Staged(_make_stage(Path(dst)), Path(dst), filled)
                aside = str(staged.file)
                # The same name as the output: writers that name the file inside it (a side
                # file's header) write what the published output will be called.
                write(filled, staged.file)
                rec.status = "staged"
            else:
                write(filled, dst)
                rec.output_stat = _output_stat(Path(dst))
                rec.status = "done"
            rep = filled.fill_report
            rec.samples_filled = int(rep.n_filled_samples)
            rec.samples_unfilled = int(sum(g.n_frames for g in rep.unfilled))
        except RankfillError as exc:
            rec.error = str(exc)
        except MemoryError:
            rec.error = f"{src}: out of memory"
        except OSError as exc:
            rec.error = f"{src}: {exc.strerror or exc}" + (
                f" ({exc.filename})" if exc.filename else ""
            )
        except Exception as exc:  # a reader bug must not stop the batch; record it instead
            rec.error = f"{src}: {type(exc).__name__}: {exc}"
        finally:
            if staged is not None and rec.status != "staged":
                shutil.rmtree(staged.folder, ignore_errors=True)
                staged = None
    messages = [str(w.message) for w in caught]
    if aside:  # the writer named the staged file; the user knows the output
        messages = [m.replace(aside, str(dst)) for m in messages]
        rec.error = rec.error and rec.error.replace(aside, str(dst))
    rec.warnings = list(dict.fromkeys(messages))
    rec.seconds = time.perf_counter() - t0
    return rec, staged


#: A staging folder's name ends so; the rest is :func:`rankfill.io.atomic.part_name`'s.
STAGE_SUFFIX = ".stage"


def _make_stage(dst: Path) -> Path:
    """Create a private folder beside ``dst`` (same file system: the move is a rename), named
    after its writer's host and process like a temporary file, so that a later run can tell
    whether a folder left behind is stale (:func:`_sweep_stale_stages`)."""
    from .io.atomic import part_name

    folder = dst.parent / (part_name(dst).removesuffix(".part") + STAGE_SUFFIX)
    folder.mkdir()
    return folder


def _sweep_stale_stages(folder: Path) -> None:
    """Remove the staging folders that killed Dask workers left in ``folder``, by the rule
    :func:`rankfill.io.atomic.sweep_stale_parts` applies to temporary files."""
    # The same rule as for temporary files, from the same helpers: a folder of a live writer
    # (another batch into this folder) is left alone.
    from .io.atomic import stale

    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    now = time.time()
    for entry in entries:
        name = entry.name
        if not (name.startswith(".") and name.endswith(STAGE_SUFFIX)):
            continue
        try:
            if not entry.is_dir(follow_symlinks=False):
                continue
            mtime = entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if stale(name.removesuffix(STAGE_SUFFIX) + ".part", mtime, now):
            shutil.rmtree(entry.path, ignore_errors=True)


def _task(
    src: str,
    dst: str,
    method: str,
    options: dict[str, Any],
    fingerprint: dict[str, Any] | None,
    settings: dict[str, Any],
    max_mb: float,
    gate: str | None = None,
) -> FileRecord:
    """What a worker runs: :func:`fill_file` under the batch's memory limit, then the record
    beside the output (right after it, so a kill leaves at most one output unrecorded: that one
    is filled again by the next run).

    ``gate`` (Dask tasks): the name of the batch's stop flag and lock on the cluster. The output
    is then written aside and published only while the batch has not been stopped
    (:func:`_publish`), since Dask cannot stop a task it has started.
    """
    from .limits import max_memory

    with max_memory(max_mb):
        rec, staged = _fill_file(src, dst, method, options, stage=gate is not None)
    rec.input_fingerprint = fingerprint
    rec.settings = settings
    if staged is not None:
        assert gate is not None
        try:
            _publish(staged, rec, gate)
        finally:
            shutil.rmtree(staged.folder, ignore_errors=True)
    elif rec.status == "done":
        _write_sidecar(rec, Path(dst))
    return rec


#: Seconds a Dask task waits for its turn to publish its output (other tasks publishing, or the
#: client stopping the batch, hold the lock for milliseconds).
PUBLISH_TIMEOUT_SECONDS = 60.0
#: Seconds an interrupted batch waits for tasks in the middle of publishing before it stops.
STOP_TIMEOUT_SECONDS = 10.0


def _distributed() -> Any:
    """The ``distributed`` package (untyped: its calls are Any here, as the client's are)."""
    import distributed

    return distributed


def _stop_flag(gate: str) -> str:
    return f"{gate}-stopped"


def _publish_lock(gate: str) -> str:
    return f"{gate}-publish"


def _publish(staged: _Staged, rec: FileRecord, gate: str) -> None:
    """Move a staged output into place, then write its record, unless the batch was stopped.

    Sets ``rec.status``: ``"done"``; ``"interrupted"`` when the batch's stop flag is set (the
    staged output is left for the caller to remove, the old output stays as it was);
    ``"pending"`` when the flag cannot be read (a lost scheduler: the batch cannot be told
    apart from an interrupted one, so nothing is published); ``"failed"`` when the move fails.
    """
    dask = _distributed()
    # The check and the move are one step under the batch's lock, which the client also takes
    # to set the flag: once it has, no task is between a check that let it through and its
    # move. (The lock's lease expires if its holder goes silent for the scheduler's
    # locks.lease-timeout, 30 s by default; this step takes milliseconds.)
    try:
        lock = dask.Lock(_publish_lock(gate))
        if not lock.acquire(timeout=PUBLISH_TIMEOUT_SECONDS):
            _not_published(rec, f"no turn to publish within {PUBLISH_TIMEOUT_SECONDS:g} s")
            return
    except Exception as exc:
        _not_published(rec, type(exc).__name__)
        return
    try:
        try:
            # Asked over this worker's own connection to the scheduler, as the lock is:
            # Event(name).is_set() would take the process's default client, which on a
            # cluster in the batch's own process (LocalCluster(processes=False)) is the
            # batch's, closed as soon as the batch stops.
            worker = dask.get_worker()
            flag = worker.scheduler.event_is_set
            stopped = bool(dask.utils.sync(worker.loop, flag, name=_stop_flag(gate)))
        except Exception as exc:
            _not_published(rec, type(exc).__name__)
            return
        if stopped:
            rec.status = "interrupted"
            rec.error = f"{rec.input}: not written: the batch was interrupted"
            return
        try:
            _move_into_place(staged, Path(rec.input))
        except (OSError, RankfillError) as exc:
            rec.status = "failed"
            text = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            rec.error = f"{rec.input}: cannot publish {staged.output} ({text})"
            return
        rec.output_stat = _output_stat(staged.output)
        rec.status = "done"
        _write_sidecar(rec, staged.output)
    finally:
        with contextlib.suppress(Exception):
            lock.release()


def _not_published(rec: FileRecord, why: str) -> None:
    """The record of a task that could not learn whether its batch still runs."""
    # Without an answer the batch may have been interrupted: publishing is not safe.
    rec.status = "pending"
    rec.error = (
        f"{rec.input}: not written: the Dask scheduler could not say whether the batch still "
        f"runs ({why}); a re-run fills it"
    )


def _move_into_place(staged: _Staged, src: Path) -> None:
    """Rename the staged output (then its side file) onto the output, as
    :func:`rankfill.io.write` would have left them."""
    from .io.atomic import check_not_input, create_or_match
    from .io.filled_flags import SIDE_FILE_FORMATS, side_path, write_side_file

    dst = staged.output
    check_not_input(dst, [src])
    if dst.suffix.lower() == ".amc":
        from .io.asf_amc import skeleton_path

        # The skeleton first (a published AMC must find it); one another task of the same
        # subject put there already is the same file.
        asf = skeleton_path(staged.file)
        if asf.exists():
            # Linked, never renamed over: another worker may have put another skeleton there.
            create_or_match(skeleton_path(dst), asf.read_bytes(), "skeleton")
    os.replace(staged.file, dst)
    side = side_path(staged.file)
    if side.exists():
        os.replace(side, side_path(dst))
    elif dst.suffix.lower() in SIDE_FILE_FORMATS:
        # No filled samples: write_side_file removes the side file an older output left.
        write_side_file(staged.motion, dst)


# --------------------------------------------------------------------------- the batch
def batch(
    patterns: str | Sequence[str],
    out_dir: str | Path,
    *,
    method: str = "auto",
    scheduler: str | None = None,
    workers: int | None = None,
    progress: BatchProgress | None = None,
    force: bool = False,
    max_mb: float | None = None,
    **fill_options: Any,
) -> BatchReport:
    """Fill every take matching ``patterns`` into ``out_dir``, one task per file.

    Parameters
    ----------
    patterns
        Glob patterns (``**`` recursive, extensions in any case), file paths or folders,
        expanded by rankfill (see the module docstring).
    out_dir
        Output folder (created). Outputs mirror the inputs below each pattern's fixed prefix;
        nothing is written outside it.
    method
        Completion method passed to :func:`rankfill.fill`.
    scheduler
        Address of a running Dask scheduler (``tcp://host:8786``, or ``tls://`` with the
        security of the Dask configuration). When omitted, ``workers`` local processes (default:
        one per core) fill the files; they talk to this process over pipes, with no network port.
    workers
        Number of local worker processes; only without ``scheduler``.
    progress
        Called as ``progress(done, total, record)`` after each file.
    force
        Refill files whose output is already up to date.
    max_mb
        Memory limit per input in MiB (:mod:`rankfill.limits`; default: ``RANKFILL_MAX_MB`` or
        4096). Inputs whose motion would exceed it fail with one line saying what they need.
    **fill_options
        Passed to :func:`rankfill.fill` (``max_gap=``, solver parameters). Part of the settings a
        re-run compares: changing them refills every file.

    Returns
    -------
    BatchReport
        Also written to ``out_dir/rankfill-batch.json``, updated as files finish.

    Raises
    ------
    InputError
        Bad patterns, method, options or scheduler address (nothing is filled).
    OutputError
        ``out_dir`` cannot be created.

    Notes
    -----
    Local workers are started with multiprocessing's "spawn": a script that calls ``batch``
    must do so under ``if __name__ == "__main__":``, as with any process pool.
    """
    from .io.atomic import sweep_stale_parts
    from .limits import max_mb as current_max_mb
    from .limits import max_memory
    from .solvers import get_solver

    t0 = time.perf_counter()
    pats = [patterns] if isinstance(patterns, str) else list(patterns)
    if not pats:
        raise InputError("no input patterns given")
    get_solver(method)  # an unknown method is a usage error, before any worker starts
    _check_options(method, fill_options)
    if workers is not None and workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if workers is not None and scheduler is not None:
        raise InputError(
            "workers sets the size of the local pool; it cannot be combined with scheduler"
        )
    with max_memory(max_mb):
        limit_mb = current_max_mb()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    # Planned first: a run refused for its inputs leaves no empty output folder behind.
    pairs, unmatched = plan(pats, out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    if not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    settings = settings_of(method, fill_options)

    report = BatchReport(
        out_dir=str(out),
        method=method,
        settings=settings,
        patterns=pats,
        unmatched_patterns=unmatched,
    )
    records: list[FileRecord | None] = [None] * len(pairs)
    writer = _ReportWriter(out / REPORT_NAME, report, records, [str(src) for src, _ in pairs])
    todo: list[int] = []
    owner: dict[Path, Path] = {}
    fingerprints: dict[int, dict[str, Any] | None] = {}
    folders: set[Path] = set()
    n_seen = 0
    for i, (src, dst) in enumerate(pairs):
        key = dst.resolve()
        prev = None if force else read_sidecar(dst)
        if not inside(dst, out):
            # plan() keeps outputs below out_dir; a link inside out_dir may still lead away.
            records[i] = FileRecord(
                str(src), str(dst), "failed", error=f"{src}: output {dst} lies outside {out}"
            )
        elif key in owner:
            records[i] = FileRecord(
                str(src),
                str(dst),
                "failed",
                error=f"{src}: output {dst} would also be written from {owner[key]}; "
                "rename one of them",
            )
        elif not force and is_up_to_date(src, dst, prev, settings):
            assert prev is not None
            records[i] = FileRecord(
                str(src),
                str(dst),
                "skipped",
                samples_filled=prev.samples_filled,
                samples_unfilled=prev.samples_unfilled,
                frames=prev.frames,
                points=prev.points,
                input_fingerprint=prev.input_fingerprint,
                settings=settings,
                output_stat=prev.output_stat,
            )
        else:
            todo.append(i)
            fingerprints[i] = input_fingerprint(src)
            folders.add(dst.parent)
        owner.setdefault(key, src)
        rec = records[i]
        if rec is not None:
            n_seen += 1
            if progress is not None:
                progress(n_seen, len(pairs), rec)
    for folder in folders:  # what killed runs left; live writers' parts are kept
        sweep_stale_parts(folder)
        _sweep_stale_stages(folder)
    writer.write()

    jobs = [
        (
            i,
            (
                str(pairs[i][0]),
                str(pairs[i][1]),
                method,
                fill_options,
                fingerprints[i],
                settings,
                limit_mb,
            ),
        )
        for i in todo
    ]
    results = _run(jobs, scheduler, workers) if todo else iter(())
    try:
        for i, rec in results:
            records[i] = rec
            n_seen += 1
            if progress is not None:
                progress(n_seen, len(pairs), rec)
            writer.write(throttle=True)
        pending = any(r is not None and r.status == "pending" for r in records)
        report.status = "incomplete" if pending else "finished"
    except (KeyboardInterrupt, SystemExit):
        report.status = "interrupted"
        raise
    except BaseException:
        # The batch could not go on (a scheduler that does not answer, a full disk): not an
        # interruption by the user.
        report.status = "error"
        raise
    finally:
        # Stops the workers (the generator's cleanup) before the last report is written.
        if isinstance(results, Generator):
            results.close()
        report.seconds = time.perf_counter() - t0
        writer.write()
    return report


def _check_options(method: str, options: dict[str, Any]) -> None:
    """Refuse, before any worker starts, options :func:`rankfill.fill` or the method would
    refuse on every file, and values that cannot travel to a worker."""
    from .fill import check_fill_options

    try:
        json.dumps(options)
    except (TypeError, ValueError) as exc:
        raise InputError(f"fill options must be plain values to reach the workers: {exc}") from None
    if "progress" in options:
        raise InputError("progress is the batch's own argument, not a fill option")
    check_fill_options(method, options)


_Job = tuple[int, tuple[Any, ...]]


def _failed(args: tuple[Any, ...], why: str) -> FileRecord:
    return FileRecord(str(args[0]), str(args[1]), "failed", error=f"{args[0]}: {why}")


def _run(
    jobs: list[_Job], scheduler: str | None, workers: int | None
) -> Generator[tuple[int, FileRecord], None, None]:
    """Run :func:`_task` on each job's arguments; yield ``(index, record)`` as tasks finish."""
    if scheduler is None:
        yield from _run_local(jobs, workers)
    else:
        yield from _run_dask(jobs, scheduler)


def _pool(n: int) -> Any:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn: fresh interpreters joined to this process by pipes only (no listening socket, no
    # inherited threads or locks of this process).
    return ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))


def _stop_pool(pool: Any) -> None:
    """Stop the workers now; a worker in the middle of a long fill would otherwise run on after
    an interrupt (its temporary file is swept by the next run)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)


def _run_local(
    jobs: list[_Job], workers: int | None
) -> Generator[tuple[int, FileRecord], None, None]:
    """Local worker processes. A worker that dies (killed, crashed) breaks the whole pool; the
    files it left unfinished are then retried one per fresh process, so only the culprit fails."""
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    n = min(workers or os.cpu_count() or 1, len(jobs))
    suspects: list[_Job] = []
    pool = _pool(n)
    try:
        index = {pool.submit(_task, *args): (i, args) for i, args in jobs}
        for fut in as_completed(index):
            i, args = index[fut]
            try:
                rec = fut.result()
            except BrokenProcessPool:
                suspects.append((i, args))
                continue
            except Exception as exc:
                rec = _failed(args, repr(exc))
            yield i, rec
    finally:
        _stop_pool(pool)
    for i, args in sorted(suspects, key=lambda job: job[0]):
        pool = _pool(1)
        try:
            rec = pool.submit(_task, *args).result()
        except BrokenProcessPool:
            rec = _failed(args, "the worker process died (killed, or out of memory?)")
        finally:
            _stop_pool(pool)
        yield i, rec


#: Seconds to wait for a Dask scheduler's handshake: an HTTP server on that port accepts the
#: connection and then says nothing, and the client waited for ever.
SCHEDULER_TIMEOUT_SECONDS = 20.0


def _connect(client_class: Any, scheduler: str) -> Any:
    """A Dask client of ``scheduler``, or an InputError saying why not (in bounded time)."""
    got: dict[str, Any] = {}

    def connect() -> None:
        try:
            got["client"] = client_class(scheduler, timeout="10s")
        # Anything answering on that address that is not a Dask scheduler can make the client
        # fail in any way, a MemoryError on a garbage frame length included.
        except Exception as exc:
            got["error"] = exc

    worker = threading.Thread(target=connect, daemon=True, name="rankfill-dask-connect")
    worker.start()
    worker.join(SCHEDULER_TIMEOUT_SECONDS)
    if worker.is_alive():
        raise InputError(
            f"no Dask scheduler answered at {scheduler} within {SCHEDULER_TIMEOUT_SECONDS:g} s "
            "(something else listens there?)"
        )
    if "error" in got:
        exc = got["error"]
        text = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        if isinstance(exc, MemoryError) or "allocate" in text:
            text = "it does not speak Dask's protocol (is it a Dask scheduler?)"
        raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {text}")
    return got["client"]


def _run_dask(jobs: list[_Job], scheduler: str) -> Generator[tuple[int, FileRecord], None, None]:
    """Tasks on a running Dask cluster, with the security of the Dask configuration."""
    import logging

    from dask.distributed import Client, as_completed

    # A lost scheduler makes distributed log tracebacks on stderr (its loggers have levels of
    # their own from Dask's configuration); the records say what failed.
    names = ["distributed"] + [
        n for n in logging.root.manager.loggerDict if n.startswith("distributed.")
    ]
    levels = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL)
    try:
        yield from _run_on(_connect(Client, scheduler), as_completed, jobs)
    finally:
        for n, level in levels.items():
            logging.getLogger(n).setLevel(level)


def _run_on(
    client: Any, as_completed: Any, jobs: list[_Job]
) -> Generator[tuple[int, FileRecord], None, None]:
    """:func:`_run_dask`'s tasks on a connected ``client``."""
    # This batch's stop flag and publishing lock on the cluster (see _publish).
    gate = f"rankfill-batch-{uuid.uuid4().hex}"
    futures: list[Any] = []
    pending = False
    try:
        index = {}
        for i, args in jobs:
            fut = client.submit(
                _task, *args, gate, key=f"rankfill-fill-{i}-{Path(args[0]).name}", pure=False
            )
            index[fut.key] = (i, args)
            futures.append(fut)
        for fut in as_completed(futures):
            i, args = index[fut.key]
            try:
                rec = fut.result()
            except Exception as exc:
                rec = _lost_or_failed(args, exc)
            if rec.status not in ("done", "failed"):
                # "pending" from a task that could not reach the scheduler to publish (or,
                # were the flag ever set while this loop runs, "interrupted"): not filled.
                rec.status = "pending"
                pending = True
            yield i, rec
    except BaseException:
        # Interrupted (Ctrl-C, SIGTERM) or stopped: the tasks not started yet are cancelled.
        # Dask cannot stop a task a worker is running: the flag tells it to discard its output
        # instead of publishing it.
        running = [f for f in futures if f.status == "pending"]
        with contextlib.suppress(Exception):
            client.cancel(futures, force=True)
        stopped = _stop_publishing(client, gate)
        if running:
            # A program that turns warnings into errors must still see the interrupt.
            with contextlib.suppress(Warning):
                warnings.warn(_stop_message(len(running), stopped), stacklevel=2)
        raise
    else:
        if pending:
            # A task whose result was lost may still run somewhere: a file the report calls
            # pending gets no output from it (best effort: the scheduler is usually gone).
            _stop_publishing(client, gate, timeout=1.0)
        else:
            with contextlib.suppress(Exception), client.as_current():
                _distributed().Lock(_publish_lock(gate)).close()  # no task is left to publish
    finally:
        with contextlib.suppress(Exception):
            client.close()


def _lost_or_failed(args: tuple[Any, ...], exc: Exception) -> FileRecord:
    """The record of a task whose future ended in ``exc``: pending when the cluster lost it (a
    re-run fills the file), failed when the task itself failed."""
    # A scheduler that goes away cancels every future it held, started or not ("scheduler-
    # connection-lost"); a worker that dies has its tasks moved to another one, and a task that
    # kills every worker it runs on ends in KilledWorker: a failure of that file.
    name = type(exc).__name__
    if "Cancelled" in name or "CommClosed" in name:
        reason = getattr(exc, "reason", None)
        detail = f"{name}: {reason}" if isinstance(reason, str) and reason else name
        return FileRecord(
            str(args[0]),
            str(args[1]),
            "pending",
            error=f"{args[0]}: the Dask scheduler or its workers were lost before its "
            f"result came back ({detail}); a re-run fills it",
        )
    return _failed(args, f"worker failed: {exc!r}")


def _stop_publishing(client: Any, gate: str, timeout: float = STOP_TIMEOUT_SECONDS) -> bool:
    """Set the batch's stop flag on the cluster, under its publishing lock.

    Returns True when the flag is set and the lock was held meanwhile: from then on no task of
    this batch publishes an output. False when the scheduler could not be reached or a task held
    the lock past ``timeout`` (the flag is still set if it could be).
    """
    if getattr(client, "status", None) != "running":
        # Lost the scheduler (reconnecting, or closed): each call would wait for the client's
        # reconnection timeout, in vain. Tasks that cannot reach it do not publish either.
        return False
    dask = _distributed()
    held = False
    try:
        with client.as_current():
            lock = dask.Lock(_publish_lock(gate))
            held = bool(lock.acquire(timeout=timeout))
            try:
                dask.Event(_stop_flag(gate), client=client).set()
            finally:
                if held:
                    lock.release()
    except Exception:
        return False
    return held


def _stop_message(n_running: int, stopped: bool) -> str:
    """What an interrupted cluster batch says about the tasks it had sent."""
    if stopped:
        return (
            f"{n_running} task(s) sent to the Dask cluster were cancelled; any already running "
            "there goes on until its fill ends, then discards its output: none is written after "
            "this point"
        )
    # What the flag cannot cover: the scheduler did not answer (or a task held the publishing
    # lock too long), so a task that still reaches the scheduler may publish. A client killed
    # outright (SIGKILL) sets no flag at all and says nothing: its running tasks publish.
    return (
        "could not tell the Dask cluster to stop publishing: up to "
        f"{n_running} task(s) already running there may still write their outputs (each "
        "complete, with its record); a later run skips those that did"
    )


class _ReportWriter:
    """Keeps the report's lists in step with the records and writes it atomically."""

    def __init__(
        self,
        path: Path,
        report: BatchReport,
        records: list[FileRecord | None],
        inputs: list[str],
    ) -> None:
        self.path = path
        self.report = report
        self.records = records
        self.inputs = inputs
        self.last = 0.0

    def write(self, *, throttle: bool = False) -> None:
        now = time.perf_counter()
        if throttle and now - self.last < REPORT_INTERVAL_SECONDS:
            return
        self.last = now
        rep = self.report
        rep.files = [r for r in self.records if r is not None]
        rep.done = [r.input for r in rep.files if r.status == "done"]
        rep.skipped = [r.input for r in rep.files if r.status == "skipped"]
        rep.failed = [(r.input, r.error or "") for r in rep.files if r.status == "failed"]
        rep.pending = [(r.input, r.error or "") for r in rep.files if r.status == "pending"]
        # Files not reported yet are pending too, by name: the counts add up to n_files, and
        # after an interruption the report says which files a re-run still has to fill.
        why = {
            "interrupted": "the batch was interrupted before it (a re-run fills it)",
            "error": "the batch stopped before it (a re-run fills it)",
        }.get(rep.status, "not run yet")
        rep.pending += [
            (f, why) for f, r in zip(self.inputs, self.records, strict=True) if r is None
        ]
        rep.samples_filled = sum(r.samples_filled for r in rep.files if r.status == "done")
        data = rep.as_dict()
        data["n_files"] = len(self.records)  # every matched input, pending ones included
        from .io.atomic import atomic_path

        with atomic_path(self.path) as tmp:
            tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
