"""Exceptions raised by rankfill.

Every error a user can cause (a bad file, a bad option) is a :class:`RankfillError`, so that the
CLI can print one line and exit with status 2 instead of a traceback.
"""

from __future__ import annotations

from pathlib import Path

#: Longest message an error carries, in characters: a reader quotes the token or line it could
#: not read, and one line of a damaged file can hold megabytes (an audit's fuzzer got a 5 MB
#: line of error back from a 5 MB AMC).
MESSAGE_LIMIT = 400


def bounded(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """``text`` cut in the middle to at most ``limit`` characters: its start says what is
    wrong and where, its end any advice."""
    if len(text) <= limit:
        return text
    tail = limit // 4
    head = limit - tail
    return f"{text[:head]}…[{len(text) - head - tail} characters]…{text[-tail:]}"


class RankfillError(Exception):
    """Base class of every error rankfill raises on purpose."""


class FormatError(RankfillError):
    """A file cannot be parsed, or does not follow its format.

    Parameters
    ----------
    path
        The file that is wrong.
    message
        What is wrong, in words a user understands.
    line
        1-based line number for text formats, when known.
    frame
        0-based frame index (or 1-based frame number as the file counts it, see ``message``),
        when the problem is tied to one frame.
    """

    def __init__(
        self,
        path: str | Path | None,
        message: str,
        *,
        line: int | None = None,
        frame: int | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.message = bounded(message)
        self.line = line
        self.frame = frame
        super().__init__(str(self))

    def __str__(self) -> str:
        where = str(self.path) if self.path is not None else "<input>"
        if self.line is not None:
            where += f":{self.line}"
        if self.frame is not None:
            where += f": frame {self.frame}"
        return f"{where}: {self.message}"

    def __reduce__(self) -> tuple[object, tuple[object, ...]]:
        # Keep the keyword-only fields when the error crosses a process boundary (Dask workers).
        return (_rebuild_format_error, (self.path, self.message, self.line, self.frame))


def _rebuild_format_error(
    path: Path | None, message: str, line: int | None, frame: int | None
) -> FormatError:
    return FormatError(path, message, line=line, frame=frame)


class UnsupportedFormatError(FormatError):
    """The file extension is not one rankfill reads or writes."""


class InputError(RankfillError, ValueError):
    """Bad arguments or data handed to the API (wrong shape, unknown method, missing file).

    A :class:`ValueError` too, so that code written against Python's and scikit-learn's
    conventions (``except ValueError``) catches it.
    """


class OutputError(RankfillError):
    """An output cannot be written (it would overwrite an input, or the folder is not writable)."""
