"""Text-format helpers shared by the readers: decoding a file and parsing numbers strictly."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError
from ..motion import MAX_FRAME_RATE, MIN_FRAME_RATE

_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NAN_WORDS = frozenset({"nan", "+nan", "-nan"})
_INF_WORDS = frozenset({"inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"})
# Fields made only of these characters can go through float() directly: no underscores, no
# non-ASCII digits, no embedded NUL (all of which float() would accept or choke on oddly).
_PLAIN_CHARS = re.compile(r"[0-9eE+\-.naNA \t,;]*", re.ASCII)


def read_text(path: str | Path) -> str:
    """Decode a text file, normalising CRLF and CR line ends to LF.

    UTF-8 (with or without BOM) and UTF-16 with a BOM are decoded as such; other bytes fall back
    to Latin-1 (old Windows exports). NUL bytes outside UTF-16 mean a binary file.

    Raises
    ------
    InputError
        When the file cannot be opened.
    FormatError
        When the file is empty or binary.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from exc
    if not data:
        raise FormatError(p, "file is empty", line=1)
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            text = data.decode("utf-16")
        except UnicodeDecodeError as exc:
            raise FormatError(p, f"broken UTF-16 text ({exc.reason})") from exc
    else:
        nul = data.find(b"\x00")
        if nul >= 0:
            line = data.count(b"\n", 0, nul) + 1
            raise FormatError(p, "binary data (NUL byte) in a text file", line=line)
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError:
            text = data.decode("latin-1")
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    if "\x00" in text:
        raise FormatError(p, "binary data (NUL character) in a text file")
    if not text.strip():
        raise FormatError(p, "file is empty: no text, only blank space", line=1)
    return text


def parse_number(token: str, path: Path, line: int, what: str, *, missing_ok: bool) -> float:
    """Parse one stripped text field as a float64.

    An empty field or ``nan`` is a missing value (NaN) when ``missing_ok``; ``inf``, overflowing
    numbers and anything that is not a plain decimal number raise :class:`FormatError`.
    """
    if not token or token.lower() in _NAN_WORDS:
        if missing_ok:
            return math.nan
        if token:
            raise FormatError(
                path, f"{what} is missing: {token!r} is not a finite number", line=line
            )
        raise FormatError(path, f"{what} is missing", line=line)
    if _NUMBER.fullmatch(token):
        value = float(token)
        if math.isinf(value):
            raise FormatError(
                path,
                f"{what}: {token!r} is not a finite number (out of the float64 range)",
                line=line,
            )
        return value
    if token.lower() in _INF_WORDS:
        hint = "; leave the field empty for a missing sample" if missing_ok else ""
        raise FormatError(
            path, f"{what}: infinite value {token!r} is not a finite number{hint}", line=line
        )
    shown = token if len(token) <= 40 else token[:37] + "..."
    raise FormatError(path, f"{what}: {shown!r} is not a number", line=line)


def parse_numbers(
    tokens: Sequence[str], path: Path, line: int, what: Sequence[str] | str
) -> list[float]:
    """Parse coordinate fields (empty / ``nan`` = missing); ``what`` names them in errors."""
    joined = "".join(tokens)
    if _PLAIN_CHARS.fullmatch(joined):
        try:
            values = [float(t) if t else math.nan for t in tokens]
        except ValueError:
            values = []
        if values and not any(math.isinf(v) for v in values):
            return values
    out = []
    for i, tok in enumerate(tokens):
        label = what if isinstance(what, str) else what[i]
        out.append(parse_number(tok, path, line, label, missing_ok=True))
    return out


def check_frame_rate(rate: float, path: Path, what: str, *, line: int | None = None) -> float:
    """``rate`` (Hz) when it is one a capture can have, else :class:`FormatError` naming ``what``
    (the field that gave it: ``"DataRate"``, ``"POINT:RATE"``).

    The same bounds as :class:`~rankfill.motion.Motion`, checked here so that the error names
    the file, the field and the line instead of surfacing from the constructor without them.
    """
    if not (math.isfinite(rate) and MIN_FRAME_RATE <= rate <= MAX_FRAME_RATE):
        raise FormatError(
            path,
            f"{what}: {rate:g} Hz is outside {MIN_FRAME_RATE:g} to {MAX_FRAME_RATE:g} Hz",
            line=line,
        )
    return rate


def check_frame_numbers(tokens: Sequence[str], lines: Sequence[int], path: Path) -> int:
    """Parse a frame-number column and return its first number.

    The numbers must be integers, each one more than the last: a repeated, missing or
    out-of-order frame means rows were duplicated, lost or shuffled, and reading them in file
    order would silently give the wrong motion.

    Raises
    ------
    FormatError
        Naming the line of the first number that is not an integer or does not follow.
    """
    previous: int | None = None
    first = 0
    for k, (tok, ln) in enumerate(zip(tokens, lines, strict=True)):
        value = parse_number(tok, path, ln, "frame number", missing_ok=False)
        if value != int(value):
            raise FormatError(path, f"frame number {tok!r} is not an integer", line=ln)
        frame = int(value)
        if k == 0:
            first = frame
        elif frame != previous + 1:  # type: ignore[operator]
            raise FormatError(
                path,
                f"frame {frame} follows frame {previous}; frames must be consecutive",
                line=ln,
            )
        previous = frame
    return first


def steady_rate(times: Sequence[float]) -> float | None:
    """The rate a time column samples at when 95 % of its steps are equal (to 1 % of a step,
    which a column printed with few decimals keeps; opensim-core's std_walking2_markers.trc
    ends on a shorter step), else None."""
    t = np.asarray(times, dtype=np.float64)
    if t.size < 3 or not np.isfinite(t).all():
        return None
    steps = np.diff(t)
    step = float(np.median(steps))
    if not step > 0 or np.mean(np.abs(steps - step) <= 0.01 * step) < 0.95:
        return None
    return 1.0 / step


def check_times(
    times: Sequence[float], rate: float, path: Path, lines: Sequence[int], what: str
) -> None:
    """Warn when a time column disagrees with the frame rate a reader takes the rows at: a time
    more than half a frame from ``times[0] + k / rate`` (a row out of order, a dropped frame, a
    wrong rate). The rows are read in order at ``rate`` either way; the times are not used."""
    import warnings

    t = np.asarray(times, dtype=np.float64)
    if t.size < 2:
        return
    expect = t[0] + np.arange(t.size) / rate
    off = np.flatnonzero(
        ~(np.abs(t - expect) <= 0.5 / rate + 1e-9 * np.maximum(1.0, np.abs(expect)))
    )
    if off.size:
        k = int(off[0])
        warnings.warn(
            f"{path}:{lines[k]}: time {t[k]:.6g} s, where {what} {rate:g} Hz puts this row at "
            f"{expect[k]:.6g} s; the rows are read in file order at {rate:g} Hz",
            stacklevel=3,
        )


def check_triples(tokens: Sequence[str], names: Sequence[str], path: Path, line: int) -> None:
    """Refuse a row whose fields stop inside a marker's x, y, z or leave some of them empty.

    ``tokens`` are the row's coordinate fields as written (before padding a short row); a
    marker is missing as a whole, so a partial triple is a damaged row (a cut line, a lost
    separator), not a gap.
    """
    partial = len(tokens) % 3
    if partial and any(tokens[len(tokens) - partial :]):
        raise FormatError(
            path,
            f"row ends inside the coordinates of marker {names[len(tokens) // 3]!r}",
            line=line,
        )
    for k in range(0, len(tokens) - partial, 3):
        empty = (not tokens[k], not tokens[k + 1], not tokens[k + 2])
        if any(empty) and not all(empty):
            raise FormatError(
                path,
                f"marker {names[k // 3]!r} has {3 - sum(empty)} of its 3 coordinates",
                line=line,
            )
