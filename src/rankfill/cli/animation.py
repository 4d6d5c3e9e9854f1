"""``rankfill prior build``, ``rankfill sketch``, ``rankfill repair``: the animator commands."""

from __future__ import annotations

import glob
import time
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from ..errors import FormatError, InputError
from . import app
from ._shared import (
    JSON_OPT,
    QUIET_OPT,
    READ_HELP,
    SKELETON_OPT,
    WRITE_HELP,
    check_output,
    read_motion,
    step,
    writing,
)
from .common import console, handle_errors, print_json, progress_bar

prior_app = typer.Typer(
    help="Motion-library priors (what poses of one skeleton or marker set look like).",
    no_args_is_help=True,
)
app.add_typer(prior_app, name="prior")

DEFAULT_KEEP = "root,head,lhand,rhand,lfoot,rfoot"


def _expand(patterns: list[str]) -> list[Path]:
    from ..errors import InputError

    files: list[Path] = []
    for pat in patterns:
        hits = sorted(glob.glob(pat, recursive=True)) if glob.has_magic(pat) else [pat]
        files.extend(Path(h) for h in hits)
    files = [f for f in dict.fromkeys(files) if f.suffix.lower() != ".asf"]
    if not files:
        raise InputError(f"no motion files match {' '.join(patterns)}")
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise InputError(f"no such file: {missing[0]}")
    return files


def _asf_for(path: Path, skeleton: Path | None) -> Path | None:
    """The ASF for an AMC: ``--skeleton``, a same-named .asf, or the only .asf in its folder."""
    if path.suffix.lower() != ".amc" or skeleton is not None:
        return skeleton
    same = path.with_suffix(".asf")
    if same.is_file():
        return same
    subject = path.parent / (path.stem.split("_")[0] + ".asf")
    if subject.is_file():
        return subject
    found = sorted(path.parent.glob("*.asf"))
    return found[0] if len(found) == 1 else None


@prior_app.command(
    "build",
    epilog="Examples:\n\n"
    '  rankfill prior build "lib/**/*.amc" -o walk.prior\n\n'
    "  rankfill prior build a.c3d b.c3d c.c3d -o lab.prior\n\n"
    "Takes must share point names (one skeleton or marker set); an AMC is read with the .asf"
    " of its subject (07_01.amc -> 07.asf) or the only .asf in its folder.",
)
@handle_errors
def prior_build(
    files: list[str] = typer.Argument(..., help=f"Motion files or glob patterns ({READ_HELP})."),
    output: Path = typer.Option(..., "--output", "-o", help="Prior file to write (NPZ)."),
    skeleton: Path | None = SKELETON_OPT,
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Learn a pose prior from a library of takes and write it as one portable file."""
    from ..prior import PRIOR_EXTENSIONS, Prior

    paths = _expand(files)
    check_output(output, list(paths), PRIOR_EXTENSIONS)
    t0 = time.perf_counter()
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {len(paths)} takes", total=len(paths)) as task:
            motions = []
            for p in paths:
                motions.append(read_motion(p, _asf_for(p, skeleton)))
                prog.advance(task)
        with step(prog, "building the prior"):
            prior = Prior.build(motions)
        with writing(prog, output):
            prior.save(output)
    out: dict[str, Any] = {"output": str(output), "n_files": len(paths), **prior.summary()}
    out["seconds"] = time.perf_counter() - t0
    if as_json:
        print_json(out)
    elif not quiet:
        console.print(
            f"prior: {out['n_points']} points, {out['n_frames']} frames from {out['n_takes']} "
            f"takes, {out['n_edges']} segments -> {output} ({out['seconds']:.1f} s)"
        )


@prior_app.command(
    "info",
    epilog="Examples:\n\n  rankfill prior info walk.prior\n\n"
    "  rankfill prior info walk.prior --json",
)
@handle_errors
def prior_info(
    file: Path = typer.Argument(..., help="A prior file (rankfill prior build)."),
    as_json: bool = JSON_OPT,
) -> None:
    """Show what a prior holds: points, segments, library frames and takes, frame rate."""
    from ..prior import Prior

    prior = Prior.load(file)
    out: dict[str, Any] = {
        "file": str(file),
        **prior.summary(),
        "frame_rate": prior.frame_rate,
        "segments": [[prior.point_names[a], prior.point_names[b]] for a, b in prior.edges],
        "sources": prior.sources,
    }
    if as_json:
        print_json(out)
        return
    table = Table(title=f"prior {file.name}", title_justify="left", show_header=False)
    table.add_column("what")
    table.add_column("value")
    rate = "unknown" if prior.frame_rate is None else f"{prior.frame_rate:g} Hz"
    table.add_row("points", f"{out['n_points']}: {', '.join(prior.point_names)}")
    table.add_row("segments", str(out["n_edges"]))
    table.add_row("library", f"{out['n_frames']} frames from {out['n_takes']} takes ({rate})")
    table.add_row("pose components", str(out["n_components"]))
    if prior.sources:
        more = f", ... ({len(prior.sources)})" if len(prior.sources) > 3 else ""
        table.add_row("takes", ", ".join(Path(s).name for s in prior.sources[:3]) + more)
    console.print(table)


@app.command(
    epilog="Examples:\n\n"
    f"  rankfill sketch take.amc --keep {DEFAULT_KEEP} --prior walk.prior -o full.npz\n\n"
    "  rankfill sketch sketch.c3d --keep LASI,RASI,LFHD,LWRA,RWRA,LTOE,RTOE --prior lab.prior"
    " -o full.c3d\n\n"
    "The kept points must be present in every frame; every other point of the prior is"
    " produced (bone lengths from the file's skeleton when it has one).",
)
@handle_errors
def sketch(
    file: Path = typer.Argument(..., help=f"Motion with the kept joints ({READ_HELP})."),
    output: Path = typer.Option(..., "--output", "-o", help=f"Output file ({WRITE_HELP})."),
    prior_path: Path = typer.Option(
        ..., "--prior", "-p", help="Prior file (rankfill prior build)."
    ),
    keep: str = typer.Option(DEFAULT_KEEP, "--keep", "-k", help="Comma-separated kept joints."),
    skeleton: Path | None = SKELETON_OPT,
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Complete a whole body from a few sketched joints with a motion-library prior."""
    from .. import io
    from ..animation import complete_from
    from ..prior import Prior

    check_output(output, [file, prior_path], io.WRITABLE_EXTENSIONS)
    names = list(dict.fromkeys(k.strip() for k in keep.split(",") if k.strip()))
    t0 = time.perf_counter()
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {file.name}"):
            motion = read_motion(file, _asf_for(file, skeleton))
            prior = Prior.load(prior_path)
        with step(prog, "completing from the kept joints"):
            result = complete_from(motion, names, prior)
        with writing(prog, output):
            io.write(result, output)
    produced = [n for n in result.point_names if n not in names]
    out: dict[str, Any] = {
        "input": str(file),
        "output": str(output),
        "kept": names,
        "produced": produced,
        "n_frames": result.n_frames,
        "seconds": time.perf_counter() - t0,
    }
    if as_json:
        print_json(out)
    elif not quiet:
        console.print(
            f"kept {len(names)} joints, produced {len(produced)} over {result.n_frames} "
            f"frames -> {output} ({out['seconds']:.2f} s)"
        )


#: A ``--pin`` ending so is a mask file; anything else is a SPEC.
PIN_EXTENSIONS = (".npy", ".npz", ".csv", ".txt")


def load_pins(spec: str, motion: Any) -> Any:
    """``--pin``: a mask file (.npy/.npz/.csv as ``denoise --confident``) or a SPEC string."""
    import numpy as np

    from ..animation import parse_pins

    path = Path(spec)
    if path.suffix.lower() in PIN_EXTENSIONS and not path.exists():
        raise InputError(f"{spec}: no such pin file (a SPEC is NAME:RANGES items)")
    if path.suffix.lower() in PIN_EXTENSIONS:
        from .denoise import load_mask

        mask = load_mask(path, motion, key="pins")
        if mask.shape != (motion.n_frames, motion.n_points):
            # matrix layout: a pin is a sample, its three coordinates together
            rows = mask.reshape(motion.n_points, 3, motion.n_frames)
            part = rows.any(axis=1) & ~rows.all(axis=1)
            if part.any():
                point, frame = (int(v[0]) for v in np.nonzero(part))
                raise FormatError(
                    path,
                    f"pins {int(part.sum())} sample(s) in some coordinates only (first:"
                    f" {motion.point_names[point]} at frame {motion.first_frame + frame}); a pin"
                    " holds a sample's three coordinates",
                )
            return np.asarray(rows.all(axis=1).T)
        return np.asarray(mask, dtype=bool)
    return parse_pins(spec, motion)


@app.command(
    epilog="Examples:\n\n"
    "  rankfill repair edited.amc -o repaired.amc --pin lhand:100-200,head:*\n\n"
    "  rankfill repair edited.amc -o repaired.npz --pin pins.npy --prior walk.prior\n\n"
    "SPEC: NAME:RANGES items joined by commas; RANGES is * (every frame) or A-B / A frame"
    " numbers (the file's own, as fill --frames; inclusive) joined by +, e.g."
    " lhand:100-200+250,head:*; a name with ':' is split at its last ':' (Male:LFWT:300-360)."
    " FILE: a boolean"
    " frames x points mask (.npy, .npz, or .csv with 1/0 columns and an optional header of"
    " point names), true = pinned.",
)
@handle_errors
def repair(
    file: Path = typer.Argument(..., help=f"Edited motion ({READ_HELP})."),
    output: Path = typer.Option(..., "--output", "-o", help=f"Output file ({WRITE_HELP})."),
    pin: str = typer.Option(..., "--pin", help="Pinned samples: a FILE or a SPEC (see below)."),
    prior_path: Path | None = typer.Option(None, "--prior", "-p", help="Optional prior file."),
    skeleton: Path | None = SKELETON_OPT,
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Repair an edited motion: pins kept exactly, the rest made low-rank, smooth and rigid."""
    from .. import io
    from ..animation import repair_edit
    from ..prior import Prior

    pin_file = [Path(pin)] if Path(pin).suffix.lower() in PIN_EXTENSIONS else []
    inputs = [file, *pin_file, *([prior_path] if prior_path else [])]
    check_output(output, inputs, io.WRITABLE_EXTENSIONS)
    t0 = time.perf_counter()
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, f"reading {file.name}"):
            motion = read_motion(file, _asf_for(file, skeleton))
            pins = load_pins(pin, motion)
            prior = None if prior_path is None else Prior.load(prior_path)
        with step(prog, "repairing"):
            result = repair_edit(motion, pins, prior=prior)
        with writing(prog, output):
            io.write(result, output)
    report = result.fill_report.as_dict()
    out = {"input": str(file), "output": str(output), "units": motion.units, **report}
    out["seconds"] = time.perf_counter() - t0
    if as_json:
        print_json(out)
    elif not quiet:
        table = Table(title="validity (mm; 0 = exactly valid)")
        for col in ("", "score", "low rank", "roughness", "bone error"):
            table.add_column(col)
        for label in ("before", "after"):
            v = report[f"{label}_mm"]
            table.add_row(
                label,
                *(f"{v[k]:.3g}" for k in ("score", "lowrank", "roughness", "bone_error")),
            )
        console.print(table)
        console.print(
            f"{report['n_pinned']} pinned samples kept, {report['n_released']} re-made, "
            f"{report['n_adjusted']} moved to restore the lengths -> {output} "
            f"({out['seconds']:.2f} s)"
        )
