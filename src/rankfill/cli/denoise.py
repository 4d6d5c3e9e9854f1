"""``rankfill denoise``: remove noise from a motion file."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from . import app
from ._shared import (
    JSON_OPT,
    QUIET_OPT,
    READ_HELP,
    SKELETON_OPT,
    UNITS_OPT,
    WRITE_HELP,
    ZEROS_OPT,
    check_method,
    check_output,
    read_motion,
    step,
    summary_table,
    warn_not_converged,
    writing,
)
from .common import console, handle_errors, print_json, progress_bar

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from ..motion import Motion


def load_mask(path: Path, motion: Motion, key: str = "confident") -> NDArray[np.bool_]:
    """Read a ``--confident`` mask file (``repair --pin``'s too, ``key="pins"``): True where a
    sample is known to be clean (pinned).

    Formats
    -------
    ``.npy``
        One boolean (or 0/1) array.
    ``.npz``
        The array named ``key`` (``confident``), or the only array in the file.
    ``.csv`` / ``.txt``
        One row per frame, one column per point, values ``1``/``0`` or ``true``/``false``,
        comma-separated. An optional first row of point names puts columns in any order.

    The array is ``(n_frames, n_points)`` (a sample is trusted with its three coordinates) or
    ``(3 * n_points, n_frames)`` (the matrix layout of ``Motion.to_matrix``, per coordinate).
    """
    import numpy as np

    from ..errors import FormatError, InputError

    if not path.exists():
        raise InputError(f"{path}: no such file")
    ext = path.suffix.lower()
    try:
        if ext == ".npy":
            arr = np.load(path, allow_pickle=False)
        elif ext == ".npz":
            with np.load(path, allow_pickle=False) as z:
                keys = list(z.keys())
                if key in keys:
                    arr = z[key]
                elif len(keys) == 1:
                    arr = z[keys[0]]
                else:
                    raise FormatError(
                        path, f"holds {len(keys)} arrays ({', '.join(keys)}); name one {key!r}"
                    )
        elif ext in (".csv", ".txt"):
            arr = _mask_from_csv(path, motion)
        else:
            raise FormatError(path, f"mask files are .npy, .npz or .csv, not '{ext or 'none'}'")
    except (OSError, ValueError, EOFError) as exc:
        raise FormatError(path, f"cannot read the mask: {exc}") from exc
    if arr.dtype != bool:
        values = np.unique(arr)
        if arr.dtype.kind not in "iuf" or not np.isin(values, (0, 1)).all():
            raise FormatError(path, "a mask holds only true/false or 1/0")
        arr = arr.astype(bool)
    shapes = ((motion.n_frames, motion.n_points), (3 * motion.n_points, motion.n_frames))
    if arr.shape not in shapes:
        raise FormatError(
            path,
            f"mask has shape {arr.shape}; this motion needs {shapes[0]} (frames x points) or "
            f"{shapes[1]} (x, y, z rows per point x frames)",
        )
    return np.asarray(arr, dtype=bool)


def _mask_from_csv(path: Path, motion: Motion) -> NDArray[np.bool_]:
    import csv

    import numpy as np

    from ..errors import FormatError

    truth = {"1": True, "0": False, "true": True, "false": False, "1.0": True, "0.0": False}
    with path.open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    if not rows:
        raise FormatError(path, "the mask file is empty")
    order: list[int] | None = None
    first = [c.strip() for c in rows[0]]
    if any(c.lower() not in truth for c in first):
        index = {n: i for i, n in enumerate(motion.point_names)}
        unknown = [c for c in first if c not in index]
        if unknown:
            raise FormatError(
                path, f"unknown point names in the header: {', '.join(unknown[:5])}", line=1
            )
        order = [index[c] for c in first]
        rows = rows[1:]
        start_line = 2
    else:
        start_line = 1
    out = np.zeros((len(rows), len(first)), dtype=bool)
    for i, row in enumerate(rows):
        if len(row) != len(first):
            raise FormatError(
                path, f"{len(row)} values, expected {len(first)}", line=start_line + i
            )
        for j, cell in enumerate(row):
            key = cell.strip().lower()
            if key not in truth:
                raise FormatError(path, f"{cell!r} is not 1/0 or true/false", line=start_line + i)
            out[i, j] = truth[key]
    if order is None:
        return out
    if len(set(order)) != len(order) or len(order) != motion.n_points:
        raise FormatError(
            path, f"the header must name each of the {motion.n_points} points once", line=1
        )
    full = np.zeros((out.shape[0], motion.n_points), dtype=bool)
    full[:, order] = out
    return full


@app.command(
    epilog="Examples:\n\n"
    "  rankfill denoise noisy.c3d -o clean.c3d                 # auto: noise level estimated\n\n"
    "  rankfill denoise noisy.trc -o clean.trc --method butterworth   # Winter's cutoff\n\n"
    "  rankfill denoise noisy.c3d -o clean.c3d --sigma-mm 2    # a known noise level\n\n"
    "  rankfill denoise noisy.c3d -o clean.c3d --method svt-box --sigma-hat 6 "
    "--confident clean_samples.npy\n\n"
    "Methods: auto (default; low rank across points and smoothness in time, guarded: no point's"
    " RMS change exceeds twice its noise level, gaps stay gaps), butterworth, gcvspl, savgol,"
    " tsvd-denoise, svt-box (the paper's). MASKFILE (svt-box): a boolean frames x points array"
    " of samples known to be clean (kept exactly): .npy, .npz (array 'confident'), or .csv with"
    " one row per frame and one 1/0 column per point (an optional header row of point names).",
)
@handle_errors
def denoise(
    file: Path = typer.Argument(..., help=f"Noisy motion ({READ_HELP})."),
    output: Path = typer.Option(..., "--output", "-o", help=f"Output file ({WRITE_HELP})."),
    method: str | None = typer.Option(
        None,
        "--method",
        "-m",
        help="auto (the default), butterworth, gcvspl, savgol, tsvd-denoise, svt-box.",
    ),
    sigma_mm: float | None = typer.Option(
        None,
        "--sigma-mm",
        help="Known noise level (standard deviation, > 0) in mm, for auto and tsvd-denoise "
        "(default: estimated from the data).",
    ),
    sigma: float | None = typer.Option(
        None,
        "--sigma",
        help="The same in the motion's units: the file's, or those of --units when given.",
    ),
    sigma_hat: float | None = typer.Option(
        None,
        "--sigma-hat",
        help="svt-box: guessed noise level in the motion's units (the file's, or --units); "
        "every sample that may be noisy "
        "stays within +- this of its value (the paper uses twice the noise's standard deviation). "
        "Given alone it selects svt-box.",
        min=0.0,
    ),
    confident: Path | None = typer.Option(
        None,
        "--confident",
        help="svt-box: MASKFILE of samples known to be clean, kept exactly (.npy, .npz or .csv; "
        "frames x points, true = clean).",
    ),
    skeleton: Path | None = SKELETON_OPT,
    units: str | None = UNITS_OPT,
    zeros_missing: bool = ZEROS_OPT,
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Remove noise (default: rankfill's guarded low-rank + smooth denoiser).

    Gaps stay gaps, with every method (rankfill fill fills them).
    """
    from .. import io
    from ..denoise import denoise as denoise_motion
    from ..errors import InputError

    if method is None:
        # The paper's usage, `--sigma-hat 6` alone, selects svt-box.
        method = "svt-box" if sigma_hat is not None else "auto"
    elif method == "auto" and sigma_hat is not None:
        raise InputError(
            "--sigma-hat is svt-box's box width; -m auto estimates the noise itself (give a "
            "known level with --sigma or --sigma-mm)"
        )
    if method == "svt-box" and sigma_hat is None:
        raise InputError("--method svt-box needs --sigma-hat (in the file's units)")
    if method != "svt-box" and (sigma_hat is not None or confident is not None):
        raise InputError("--sigma-hat and --confident apply to --method svt-box only")
    if method != "auto":
        check_method(method, "denoiser")
    check_output(output, [file] + ([confident] if confident else []), io.WRITABLE_EXTENSIONS)
    t0 = time.perf_counter()
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {file.name}"):
            motion = read_motion(file, skeleton, units, zeros_missing)
            mask = None if confident is None else load_mask(confident, motion)
        with step(prog, f"denoising ({method})", total=None):
            kwargs: dict[str, Any] = {"sigma": sigma, "sigma_mm": sigma_mm}
            if method == "svt-box":
                kwargs = {"sigma_hat": sigma_hat, "confident": mask}
            result = denoise_motion(motion, method=method, **kwargs)
        with writing(prog, output):
            io.write(result, output)
    rep = result.report.as_dict()
    summary: dict[str, Any] = rep["solver"]
    out = {
        "input": str(file),
        "output": str(output),
        "method": method,
        "units": motion.units,
        "sigma_hat": sigma_hat,
        "confident_samples": None if mask is None else int(mask.sum()),
        "noise_level": rep["noise_level"],
        "noise_level_mm": rep["noise_level_mm"],
        "rms_change": rep["rms_change"],
        "rms_change_mm": rep["rms_change_mm"],
        "max_change": rep["max_change"],
        "guarded_points": rep["guarded_points"],
        "filled_samples": rep["filled_samples"],
        "rank": summary.get("rank"),
        "n_iter": summary.get("n_iter"),
        "converged": summary.get("converged"),
        "seconds": time.perf_counter() - t0,
        "solver": summary,
    }
    if as_json:
        print_json(out)
        return
    if out["converged"] is False:
        warn_not_converged([summary])
    if quiet:
        return
    table = summary_table("denoise summary")
    table.add_row("method", method)
    if out["noise_level_mm"] is not None:
        table.add_row("noise level (mm)", f"{out['noise_level_mm']:.3g}")
    table.add_row(f"RMS change ({motion.units})", f"{out['rms_change']:.4g}")
    table.add_row(f"largest change ({motion.units})", f"{out['max_change']:.4g}")
    if out["guarded_points"]:
        table.add_row("points held back by the guard", str(len(out["guarded_points"])))
    if method == "svt-box":
        table.add_row("rank of the result", str(out["rank"]))
        table.add_row(
            "iterations",
            f"{out['n_iter']} ({'converged' if out['converged'] else 'NOT converged'})",
        )
    if mask is not None:
        table.add_row("samples kept exactly", str(out["confident_samples"]))
    if out["filled_samples"]:
        table.add_row("missing samples filled", str(out["filled_samples"]))
    table.add_row("seconds", f"{out['seconds']:.2f}")
    console.print(table)
    console.print(f"wrote {output}", highlight=False)
