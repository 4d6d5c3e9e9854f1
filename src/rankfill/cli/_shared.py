"""Helpers and options shared by the everyday commands (reading inputs, checking outputs)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.progress import Progress
from rich.table import Table
from rich.text import Text

from ..errors import InputError
from .common import err_console, visible

if TYPE_CHECKING:
    from ..motion import Motion
    from ..solvers import Kind

READ_HELP = "C3D, ASF/AMC, BVH, TRC, CSV (also Vicon Nexus exports), QTM TSV or NPZ"
WRITE_HELP = "C3D, TRC, CSV or NPZ; BVH or AMC for an input of that format"

SKELETON_OPT = typer.Option(
    None,
    "--skeleton",
    "-s",
    help="ASF skeleton for an AMC file (default: the .asf beside it).",
    dir_okay=False,
)
JSON_OPT = typer.Option(False, "--json", help="Print one JSON object on stdout instead of tables.")
QUIET_OPT = typer.Option(False, "--quiet", "-q", help="No progress bars and no tables.")
UNITS_OPT = typer.Option(
    None,
    "--units",
    help="Length unit of the input's numbers, for files that do not say (BVH, CSV without its "
    "comment line): mm, cm, m, in, asf. A C3D says its unit: it is converted to this one for the"
    " work and for text outputs, and a C3D output keeps the input's unit.",
)


ZEROS_OPT = typer.Option(
    False,
    "--zeros-missing",
    help="TRC: read a sample at exactly (0, 0, 0) as missing (some exporters write a lost marker"
    " so). A C3D's zeros are missing already; other formats are read as they are.",
)

INCLUDE_UNLABELLED_OPT = typer.Option(
    False, "--include-unlabelled", help="Also fill unlabelled trajectories (*12, ...)."
)


def read_motion(
    path: Path,
    skeleton: Path | None = None,
    units: str | None = None,
    zeros_missing: bool = False,
) -> Motion:
    """Read a motion for the CLI: any failure of a reader becomes one line naming the file.

    Readers raise :class:`~rankfill.errors.FormatError` for the problems they know; a file they
    do not expect at all (random bytes, a truncated binary) may trip a parsing library instead,
    and a user must still get one line that names the file rather than a traceback.
    """
    from .. import io
    from ..errors import FormatError, OutputError, RankfillError

    try:
        with warnings_as_lines():
            options: dict[str, object] = {} if units is None else {"units": units}
            if zeros_missing and path.suffix.lower() == ".trc":  # a C3D's zeros are missing already
                options["zeros_missing"] = True
            return io.read(path, skeleton=skeleton, **options)
    except (FormatError, OutputError):
        raise
    except RankfillError as exc:
        # e.g. the Motion a reader builds refusing a value of the file (a frame rate of 1e-320
        # Hz): the user must still learn which file said it.
        if str(path) in str(exc) or path.name in str(exc):
            raise
        raise FormatError(path, str(exc)) from exc
    except Exception as exc:  # a third-party parser's own error on a file it cannot parse
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise FormatError(path, f"cannot read this file: {detail}") from exc


#: What an HTML viewer or report may be named: a viewer written as ``take.c3d`` would pass for
#: motion data.
HTML_EXTENSIONS = (".html", ".htm")


def parse_frames(text: str | None) -> tuple[int, int] | None:
    """``--frames FIRST:LAST`` (the file's frame numbers, both included), or None."""
    if text is None:
        return None
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise InputError(f"--frames wants FIRST:LAST (file frame numbers), got {text!r}") from None


def check_output(
    out: Path,
    inputs: list[Path],
    writable: tuple[str, ...] | None,
    outputs: tuple[Path, ...] = (),
) -> None:
    """Refuse a bad output before any work: the input itself, another output of the same
    command, an unknown format, no folder."""
    from ..errors import OutputError, UnsupportedFormatError
    from ..io.atomic import check_not_input, probe_writable, same_file

    check_not_input(out, inputs)
    for other in outputs:
        if same_file(out, other):
            raise OutputError(f"{out}: is also the output file (-o); give the report another name")
    if writable is not None and out.suffix.lower() not in writable:
        raise UnsupportedFormatError(
            out,
            f"cannot write '{out.suffix or 'no extension'}' files ({', '.join(writable)})",
        )
    kind = out.suffix.lower()
    if kind in (".bvh", ".amc") and inputs and inputs[0].suffix.lower() != kind:
        # Known before any work: BVH and AMC hold the rotations of a skeleton only an input of
        # that format brings.
        raise UnsupportedFormatError(
            out,
            f"{kind[1:].upper()} output needs an input of that format (it keeps the input's"
            f" skeleton and its angles); write this {inputs[0].suffix.lower() or 'input'} as "
            f"{', '.join(w for w in (writable or ()) if w not in ('.bvh', '.amc'))}",
        )
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{out}: output folder {folder} does not exist")
    if out.is_dir():
        raise OutputError(f"{out}: is a folder; give a file name to write")
    probe_writable(out)


def check_method(method: str, kind: Kind | None = None) -> str:
    """``method`` when registered (and of ``kind`` when given); otherwise
    :class:`~rankfill.errors.InputError` listing them.

    Checked before any file is read, so a typo costs nothing.
    """
    from ..solvers import get_solver, require_kind

    get_solver(method)
    if kind is not None:
        require_kind(method, kind)
    return method


@contextmanager
def output_errors(out: Path) -> Iterator[None]:
    """An ``OSError`` while writing ``out`` (full disk, quota, a file too large) becomes an
    :class:`~rankfill.errors.OutputError` naming ``out``: the writer's own error often names
    no file, or only its temporary one."""
    from ..errors import OutputError

    try:
        yield
    except OSError as exc:
        raise OutputError(f"{out}: cannot write ({exc.strerror or exc})") from None


@contextmanager
def writing(prog: Progress, out: Path) -> Iterator[None]:
    """The progress step that writes ``out``, its errors named after it (:func:`output_errors`)."""
    with step(prog, f"writing {out.name}"), output_errors(out), warnings_as_lines():
        yield


@contextmanager
def warnings_as_lines() -> Iterator[None]:
    """The warnings of the block (a reader's guessed unit, a writer's renamed point) printed
    after it, one ``warning:`` line each, not as Python's traces of the line that warned."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        err_console.print(Text.assemble(("warning: ", "yellow"), visible(str(w.message))))


@contextmanager
def discard_on_failure(written: Path) -> Iterator[None]:
    """Remove ``written`` (an output this command just wrote) when the block fails: a command
    that exits with an error leaves no output behind (a companion file such as --report that
    cannot be written fails the command)."""
    import contextlib
    import os

    try:
        yield
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(written)
        raise


@contextmanager
def step(prog: Progress, text: str, total: float | None = 1) -> Iterator[Any]:
    """One progress line for one step; completed when the block ends."""
    task = prog.add_task(text, total=total)
    yield task
    end = next(t.total for t in prog.tasks if t.id == task) or 1
    prog.update(task, completed=end, total=end)


def motion_summary(motion: Motion) -> dict[str, Any]:
    from ..motion import GapTable

    table = GapTable.of(motion)
    rows = table.per_point()
    miss = motion.missing
    longest = max((r["longest_gap_frames"] for r in rows), default=0)
    return {
        "file": None if motion.source_path is None else str(motion.source_path),
        "format": None if motion.source_path is None else motion.source_path.suffix.lstrip("."),
        "n_points": motion.n_points,
        "n_frames": motion.n_frames,
        "first_frame": motion.first_frame,
        "last_frame": motion.first_frame + motion.n_frames - 1,
        "frame_rate": motion.frame_rate,
        "units": motion.units,
        "duration_seconds": motion.duration,
        "skeleton_edges": 0 if motion.skeleton is None else len(motion.skeleton.edges),
        "totals": {
            "n_gaps": len(table.gaps),
            "missing_samples": int(miss.sum()),
            "missing_fraction": float(miss.mean()) if miss.size else 0.0,
            "points_with_gaps": sum(1 for r in rows if r["n_gaps"]),
            "points_never_observed": sum(1 for r in rows if r["never_observed"]),
            "longest_gap_frames": int(longest),
            "longest_gap_seconds": longest / motion.frame_rate,
            "filled_samples": int(motion.filled.sum()),
        },
        "points": rows,
    }


def summary_table(title: str) -> Table:
    """The two-column table (what, value) a command's summary is printed in.

    Parameters
    ----------
    title
        The table's title, shown above it on the left.

    Returns
    -------
    Table
        With no header and its values right-aligned; rows are added by the caller.
    """
    table = Table(title=title, title_justify="left", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    return table


def warn_not_converged(solves: list[dict[str, Any]]) -> None:
    """One warning line when a solver stopped before its criterion was met (shown with --quiet)."""
    bad = [s for s in solves if s.get("converged") is False]
    if bad:
        err_console.print(
            Text.assemble(
                ("warning: ", "yellow"),
                visible(
                    f"the solver did not converge ({len(bad)} of {len(solves)} solves): "
                    f"{bad[0].get('message', '')}"
                ),
            ),
            highlight=False,
        )


def check_fill_limits(max_error: float | None, fill_all: bool, given: dict[str, bool]) -> None:
    """Refuse a ``--max-error`` that is not a number of mm above 0, and a limit (``given``:
    option name -> whether it was given) beside ``--fill-all``, which lifts it (it was dropped
    without a word)."""
    if max_error is not None and not max_error > 0:  # NaN too
        raise InputError(f"--max-error must be a number of mm > 0, got {max_error}")
    limits = [name for name, was in given.items() if was]
    if fill_all and limits:
        raise InputError(f"--fill-all lifts {' and '.join(limits)}: give one or the other")
