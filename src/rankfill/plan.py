"""Fill plans: which points, in which frames, by which method, one row at a time.

A plan is a TOML file with ``[[fill]]`` tables or a CSV file with a header row; each row has

- ``points``: point names (a TOML list, or ``;``-separated in CSV); empty = every point;
- ``frames``: ``"FIRST:LAST"`` in the file's frame numbering, both included; empty = all;
- ``method``: a registered completion method (default ``auto``);
- ``prior``: a motion-library prior file (``rankfill prior build``), relative to the plan's
  folder;
- any other key: a :func:`rankfill.fill` keyword (``max_error``, ``max_gap``, ``constraints``,
  ``include_unlabelled``, ...) or a solver option; in CSV, numbers and ``true``/``false``/``none``
  are converted.

Every row is checked when the plan is read (an option its method does not take, a value a
keyword cannot use), so a bad row is one error naming the plan and the row before any fill.

:func:`apply_plan` calls :func:`rankfill.fill` once per row, each on the result of the previous
one, so a later row sees what an earlier one filled as data; only measured samples inform the
distances learned and the hidden runs behind the predicted errors.
"""

from __future__ import annotations

import csv
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import FormatError, InputError
from .fill import FillReport, check_fill_options, fill
from .motion import Motion

if TYPE_CHECKING:
    from .prior import Prior


@dataclass
class PlanRow:
    """One row of a plan."""

    points: list[str] | None = None
    frames: tuple[int, int] | None = None
    method: str = "auto"
    options: dict[str, Any] = field(default_factory=dict)


def _frames(text: Any, path: Path, where: str) -> tuple[int, int] | None:
    if text is None or text == "":
        return None
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise FormatError(path, f"{where}: frames must be FIRST:LAST, got {text!r}") from None


def _csv_value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text.strip()


def read_plan(path: str | Path) -> list[PlanRow]:
    """Read a ``.toml`` or ``.csv`` fill plan (see the module docstring)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read plan {p}: {exc.strerror or exc}") from None
    entries: list[tuple[str, dict[str, Any]]] = []
    if p.suffix.lower() == ".toml":
        try:
            doc = tomllib.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise FormatError(p, f"not a TOML plan: {exc}") from None
        tables = doc.get("fill")
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise FormatError(p, "a TOML plan needs [[fill]] tables")
        entries = [(f"[[fill]] #{i + 1}", dict(t)) for i, t in enumerate(tables)]
    elif p.suffix.lower() == ".csv":
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise FormatError(p, "a CSV plan must be UTF-8 text") from None
        reader = csv.DictReader(text.splitlines())
        for i, row in enumerate(reader):
            if None in row:
                raise FormatError(p, "more cells than header names", line=i + 2)
            cells = {k.strip(): v for k, v in row.items() if k and v is not None and v.strip()}
            if "points" in cells:
                cells["points"] = [n.strip() for n in cells["points"].split(";") if n.strip()]
            for k in list(cells):
                if k not in ("points", "frames", "method"):
                    cells[k] = _csv_value(cells[k])
            entries.append((f"line {i + 2}", cells))
    else:
        raise InputError(f"a fill plan is a .toml or .csv file, got {p.name}")
    if not entries:
        raise FormatError(p, "the plan has no rows")
    rows = []
    for where, cells in entries:
        pts = cells.pop("points", None)
        if isinstance(pts, str):
            pts = [pts]
        if pts is not None and not (isinstance(pts, list) and all(isinstance(n, str) for n in pts)):
            raise FormatError(p, f"{where}: points must be a list of names")
        frames = _frames(cells.pop("frames", None), p, where)
        method = str(cells.pop("method", "auto") or "auto")
        try:
            if cells.get("prior") is not None:
                cells["prior"] = _prior(cells["prior"], p)
            check_fill_options(method, cells)
        except InputError as exc:
            raise FormatError(p, f"{where}: {exc}") from None
        rows.append(PlanRow(pts or None, frames, method, cells))
    return rows


def _prior(value: Any, plan: Path) -> Prior:
    """A row's ``prior``: the file it names, relative to the plan's folder."""
    from .prior import Prior

    if not isinstance(value, str):
        raise InputError(f"prior must be the path of a prior file, got {value!r}")
    return Prior.load(plan.parent / value)


def apply_plan(motion: Motion, rows: list[PlanRow]) -> tuple[Motion, list[FillReport]]:
    """Fill ``motion`` row by row; return the result and each row's report.

    The result's ``filled`` marks every sample some row produced; its ``fill_report`` is the
    last row's.
    """
    current = motion
    reports: list[FillReport] = []
    for row in rows:
        out = fill(current, row.method, points=row.points, frames=row.frames, **row.options)
        reports.append(out.fill_report)
        current = out
    filled = current.filled | motion.filled
    if not np.array_equal(filled, current.filled):
        current.filled = filled
    return current, reports
