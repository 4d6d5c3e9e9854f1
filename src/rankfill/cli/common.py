"""Pieces every CLI command shares: consoles, error handling, progress bars, JSON output."""

from __future__ import annotations

import functools
import re
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from ..errors import MESSAGE_LIMIT, InputError, RankfillError, bounded
from ..jsonable import dumps

#: Exit status for bad input or usage (typer/click also use 2 for usage errors).
EXIT_BAD_INPUT = 2
#: Exit status for "ran, but some items failed" (batch).
EXIT_SOME_FAILED = 1

#: ``--max-memory`` of the root command and of ``batch`` (which passes it to every file's fill).
MAX_MEMORY_OPT = typer.Option(
    None,
    "--max-memory",
    help="Refuse inputs whose motion would need more than this many MiB (default: "
    "$RANKFILL_MAX_MB or 4096).",
    min=1.0,
)

# Characters a terminal acts on (ESC starts sequences that recolour, retitle or rewrite the
# screen); tab and newline are layout. A marker name or path read from a file is shown, not obeyed.
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def visible(text: str) -> str:
    """``text`` with its control characters written as ``\\xNN`` escapes."""
    return _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", text)


class PlainConsole(Console):
    """A console that prints text as it is: markup only where a call asks for it
    (``markup=True``), and control characters made visible.

    Marker names, labels and paths come from the files being read: with markup on by default, a
    name like ``M2[/x]`` made rich raise (a traceback from ``info``, ``gaps`` and ``fill``) and
    ``take[foo].trc`` was shown as ``take.trc``; raw escape sequences reached the terminal.
    """

    def render_str(self, text: str, **kwargs: Any) -> Text:
        return super().render_str(visible(text), **kwargs)


console = PlainConsole(markup=False)
# Errors must stay on one line whatever the terminal width, so scripts can grep them.
err_console = PlainConsole(stderr=True, soft_wrap=True, markup=False)

F = TypeVar("F", bound=Callable[..., Any])


def handle_errors(func: F) -> F:
    """Turn a :class:`RankfillError`, ``MemoryError`` or ``OSError`` into one line on stderr and
    exit status 2 (never a traceback); a closed stdout (a pipe into ``head``) exits 1 quietly."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        _terminate_as_interrupt()
        try:
            with _warnings_as_lines():
                return func(*args, **kwargs)
        except RankfillError as exc:
            # Any message, not only a reader's, is kept to a line a terminal can show.
            message = _targets_named(bounded(str(exc), 2 * MESSAGE_LIMIT))
            given = kwargs.get("file")
            if (
                given is not None
                and isinstance(exc, InputError)
                and str(given) not in message
                and Path(str(given)).is_file()
            ):
                # What went wrong with the one input a command was given: say which it was.
                message = f"{given}: {message}"
            # The message is printed as plain text: a path with "[" must not be read as markup.
            err_console.print(
                Text.assemble(("error: ", "bold red"), visible(message)), highlight=False
            )
            raise typer.Exit(EXIT_BAD_INPUT) from None
        except MemoryError:
            # Inputs over the limit are refused before allocating (rankfill.limits); this is
            # what is left: a method's working memory, several times the motion's, on a
            # motion under the limit. Lowering the limit would only refuse the input.
            given = kwargs.get("file")
            where = f"{given}: " if given is not None else ""
            err_console.print(
                Text.assemble(
                    ("error: ", "bold red"),
                    visible(
                        f"{where}out of memory: the method's working memory is several times "
                        "the motion's (--max-memory MiB limits the motion only); try fewer "
                        "frames or points, or another --method"
                    ),
                ),
                highlight=False,
            )
            raise typer.Exit(EXIT_BAD_INPUT) from None
        except BrokenPipeError:
            # stdout closed by its reader (`rankfill gaps take.c3d --csv | head`): not an
            # error of the input. Click silences the stream and exits 1, as it does for the
            # commands whose output fails outside this wrapper.
            raise
        except OSError as exc:
            # An output that cannot be written (read-only folder, full disk) after the work.
            where = f"{_target_of(exc.filename)}: " if exc.filename else ""
            err_console.print(
                Text.assemble(("error: ", "bold red"), visible(f"{where}{exc.strerror or exc}")),
                highlight=False,
            )
            raise typer.Exit(EXIT_BAD_INPUT) from None
        except KeyboardInterrupt:
            err_console.print("[bold red]interrupted[/]", markup=True)
            raise typer.Exit(130) from None
        except Terminated:
            err_console.print("[bold red]terminated[/]", markup=True)
            raise typer.Exit(143) from None

    return wrapper  # type: ignore[return-value]


@contextmanager
def _warnings_as_lines() -> Iterator[None]:
    """A command's warnings as ``warning:`` lines once it ends, each message once, and the
    numeric libraries' (overflow, an empty slice: values far from a motion's scale) as one
    line; never Python's trace of the source line that warned."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            yield
        finally:
            said: dict[str, None] = {}
            numeric: dict[str, None] = {}
            for w in caught:
                text = str(w.message)
                if issubclass(w.category, RuntimeWarning):  # rankfill's own are UserWarnings
                    numeric[text] = None
                else:
                    said[text] = None
            for text in said:
                line = bounded(text, 2 * MESSAGE_LIMIT)
                err_console.print(Text.assemble(("warning: ", "yellow"), visible(line)))
            if numeric:
                err_console.print(
                    Text.assemble(
                        ("warning: ", "yellow"),
                        visible(
                            "numerical warnings in the computation ("
                            + "; ".join(list(numeric)[:3])
                            + "): are the input's values real positions?"
                        ),
                    )
                )


def _targets_named(message: str) -> str:
    """``message`` with each writer's temporary file replaced by the output it stands for."""
    return re.sub(r"(^|[/\\\s])\.([^/\\\s]+?)\.\w+\.part\b", r"\1\2", message)


def _target_of(filename: Any) -> str:
    """The output a writer's temporary file stands for (``.out.c3d.<word>.part`` -> out.c3d):
    the user named the output, not the temporary file."""
    import re
    from pathlib import Path

    path = Path(str(filename))
    m = re.fullmatch(r"\.(.+)\.\w+\.part", path.name)
    return str(path.with_name(m.group(1))) if m else str(filename)


class Terminated(BaseException):
    """SIGTERM, raised like Ctrl-C so that ``finally`` blocks (temporary files) still run."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated


def _terminate_as_interrupt() -> None:
    """Route SIGTERM through :class:`Terminated` (main thread only; signals go there)."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout (no colour, no wrapping), for scripting."""
    sys.stdout.write(dumps(obj, indent=2) + "\n")
    sys.stdout.flush()


@contextmanager
def progress_bar(quiet: bool = False, transient: bool = True) -> Iterator[Progress]:
    """A rich progress bar on stderr; disabled (but still usable) when ``quiet``."""
    prog = Progress(
        SpinnerColumn(),
        # Descriptions hold file names: plain text, not markup.
        TextColumn("{task.description}", style="progress.description", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=transient,
        # Off a terminal rich draws nothing but a blank line at the end, which put an empty
        # line before every one-line error and warning.
        disable=quiet or not err_console.is_terminal,
    )
    with prog:
        yield prog
