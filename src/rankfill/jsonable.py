"""Turn results into what :mod:`json` can write: the one coercion every report uses."""

from __future__ import annotations

import json
import math
from pathlib import PurePath
from typing import Any

import numpy as np


def to_jsonable(value: Any, *, max_array: int | None = None) -> Any:
    """``value`` with numpy scalars, arrays, paths, tuples and nested dicts made JSON-friendly.

    Parameters
    ----------
    value
        Anything; what has no JSON form becomes its ``repr``.
    max_array
        Arrays with more entries are summarised as ``"<array (shape)>"`` instead of listed
        (a result's diagnostics should not drown its summary); None lists every entry.
    """
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        if max_array is not None and value.size > max_array:
            return f"<array {value.shape}>"
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): to_jsonable(x, max_array=max_array) for k, x in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(x, max_array=max_array) for x in value]
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return repr(value)


def strict(value: Any) -> Any:
    """``value`` with every NaN or infinite float (numpy's too, in arrays as well) made ``None``:
    JSON has no such numbers, and ``NaN`` tokens break strict parsers (jq, ``JSON.parse``).
    Anything else is left for :func:`json_default`."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.floating):
        value = float(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict(x) for k, x in value.items()}
    if isinstance(value, list | tuple):
        return [strict(x) for x in value]
    return value


def dumps(value: Any, **options: Any) -> str:
    """Strict JSON of ``value`` (:func:`strict`, :func:`json_default`): what every JSON output
    of rankfill is written with."""
    return json.dumps(strict(value), allow_nan=False, default=json_default, **options)


def json_default(obj: Any) -> Any:
    """``default=`` hook for :func:`json.dumps`: numpy scalars and arrays, paths.

    Raises :class:`TypeError` for anything else, as :mod:`json` expects, so that an object with
    no faithful JSON form is a bug found rather than a ``repr`` written.
    """
    if isinstance(obj, np.generic | np.ndarray | PurePath):
        return to_jsonable(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


__all__ = ["dumps", "json_default", "strict", "to_jsonable"]
