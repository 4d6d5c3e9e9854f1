"""The ``rankfill`` command line: thin typer commands over the public API.

Commands live in submodules, each registering on :data:`app`; nothing outside ``rankfill.cli``
imports this package.
"""

from __future__ import annotations

import importlib

import typer

from .. import __version__
from .common import MAX_MEMORY_OPT

app = typer.Typer(
    name="rankfill",
    help="Fill gaps and remove noise in motion-capture data (C3D, ASF/AMC, BVH, TRC, CSV) with "
    "low-rank matrix completion.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"rankfill {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    ctx: typer.Context,
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
    max_memory: float | None = MAX_MEMORY_OPT,
) -> None:
    """Fill gaps and remove noise in motion-capture data with low-rank matrix completion."""
    if max_memory is not None:
        from ..limits import set_max_mb

        set_max_mb(max_memory)
        ctx.call_on_close(lambda: set_max_mb(None))  # one command's limit, not the process's


# Each module adds its commands to `app` when imported.
_COMMAND_MODULES = (
    "info",
    "gaps",
    "fill",
    "denoise",
    "clean",
    "view",
    "demo",
    "paper",
    "bench",
    "batch",
    "animation",
)
for _name in _COMMAND_MODULES:
    try:
        importlib.import_module(f"{__name__}.{_name}")
    except ModuleNotFoundError as _exc:
        if _exc.name != f"{__name__}.{_name}":
            raise


#: Width of the tables when the output goes to a file or a pipe (a terminal's own width
#: otherwise, or $COLUMNS): at rich's 80 columns `gaps` headers were cut to "poi…".
REDIRECTED_WIDTH = 160


def main() -> None:
    """Console-script entry point.

    A mistyped option or a missing argument gets one line on stderr and exit status 2, like
    every other bad input (click's own report is a usage block and a framed box).
    """
    import os
    import sys

    try:  # typer >= 0.22 carries its own copy of click
        from typer._click import exceptions as click_errors
    except ImportError:
        from click import exceptions as click_errors  # type: ignore[no-redef]

    from .common import console

    if not console.is_terminal and "COLUMNS" not in os.environ:
        console.width = REDIRECTED_WIDTH
    no_args_help = getattr(click_errors, "NoArgsIsHelpError", ())
    try:
        status = app(standalone_mode=False)
    except no_args_help as exc:  # the help is the message: shown as click shows it
        exc.show()
        sys.exit(exc.exit_code)
    except click_errors.UsageError as exc:
        where = exc.ctx.command_path if exc.ctx is not None else "rankfill"
        message = " ".join(exc.format_message().split())
        print(f"error: {where}: {message} (see '{where} -h')", file=sys.stderr)
        sys.exit(exc.exit_code)
    except click_errors.ClickException as exc:
        print(f"error: {' '.join(exc.format_message().split())}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        print("Aborted.", file=sys.stderr)
        sys.exit(130)
    sys.exit(status if isinstance(status, int) else 0)
