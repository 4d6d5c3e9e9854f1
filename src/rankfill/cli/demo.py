"""``rankfill demo``: rankfill on its bundled data."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.table import Table

from ..experiments.paper import run_e1
from . import app
from ._shared import JSON_OPT, QUIET_OPT, check_method, motion_summary, read_motion, step
from .common import console, handle_errors, print_json, progress_bar

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from ..motion import Motion

#: The paper's E1 mean square error (Figure 2: 50% of joints missing, recovered by SVT).
PAPER_E1_MSE = 0.0253
#: The paper's E1 rank of the recovered motion.
PAPER_E1_RANK = 16


def _rmse_mm(result: Motion, truth: Motion, where: NDArray[np.bool_]) -> float:
    import numpy as np

    a = result.to_units("mm").positions
    b = truth.to_units("mm").positions
    ok = where & np.isfinite(a).all(axis=2) & np.isfinite(b).all(axis=2)
    if not ok.any():
        return float("nan")
    err = np.linalg.norm(a[ok] - b[ok], axis=1)
    return float(np.sqrt(np.mean(err**2)))


@app.command(
    epilog="Example:\n\n  rankfill demo --out rankfill-demo\n\n"
    "Then open rankfill-demo/sample02_filled.html in a browser.",
)
@handle_errors
def demo(
    out: Path = typer.Option(
        Path("rankfill-demo"), "--out", "-o", help="Folder for the demo's outputs (created)."
    ),
    method: str = typer.Option("auto", "--method", "-m", help="Completion method to show."),
    as_json: bool = JSON_OPT,
    quiet: bool = QUIET_OPT,
) -> None:
    """Try rankfill on its bundled data: gap table, fills, denoising, RMSE against truth, E1.

    Reads the bundled CMU walk (ASF/AMC), a Vicon C3D with real gaps and a tennis serve with a
    marker blanked in 10 segments; fills the C3D (writing the filled C3D and an HTML viewer) and
    the tennis serve (reporting the error against the complete recording in mm); denoises the
    complete tennis serve with 2 mm of added noise (auto beside Butterworth and GCV spline); and
    runs the paper's first experiment once.
    """
    from .. import data, io
    from ..errors import OutputError
    from ..fill import fill as fill_motion
    from ..viz.viewer import write_viewer

    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    method_used = check_method(method)
    result: dict[str, Any] = {"out": str(out), "method": method_used}
    t_all = time.perf_counter()
    with progress_bar(quiet=quiet or as_json) as prog:
        with step(prog, "reading bundled data", total=4) as task:
            files = [
                ("CMU 07_01 walk", data.CMU_07_01_AMC),
                ("sample02 gait", data.SAMPLE_C3D),
                ("tennis, gaps", data.TENNIS_NAN_C3D),
                ("tennis, truth", data.TENNIS_C3D),
            ]
            motions = []
            for k, (_label, path) in enumerate(files):
                skel = data.CMU_07_ASF if path.suffix == ".amc" else None
                motions.append(read_motion(path, skel))
                prog.update(task, completed=k + 1)
        result["files"] = [
            {
                "name": label,
                "file": p.name,
                **motion_summary(m)["totals"],
                "n_points": m.n_points,
                "n_frames": m.n_frames,
                "frame_rate": m.frame_rate,
            }
            for (label, p), m in zip(files, motions, strict=True)
        ]
        sample, tennis_nan, tennis = motions[1], motions[2], motions[3]

        with step(prog, f"filling sample02 ({method_used})"):
            sample_filled = fill_motion(sample, method=method_used)
        c3d_out = out / "sample02_filled.c3d"
        html_out = out / "sample02_filled.html"
        with step(prog, f"writing {c3d_out.name} and {html_out.name}"):
            io.write(sample_filled, c3d_out)
            write_viewer(sample_filled, html_out, compare=sample, title="sample02 filled")
        result["sample02"] = {
            "output": str(c3d_out),
            "viewer": str(html_out),
            **{
                k: v
                for k, v in sample_filled.fill_report.as_dict().items()
                if k not in ("unfilled", "solver", "filled_points")
            },
        }

        with step(prog, f"filling the tennis serve ({method_used})"):
            tennis_filled = fill_motion(tennis_nan, method=method_used, max_error=None)
        where = tennis_filled.filled & ~tennis_nan.filled
        result["tennis"] = {
            "filled_samples": int(where.sum()),
            "rmse_mm": _rmse_mm(tennis_filled, tennis, where),
            "seconds": tennis_filled.fill_report.seconds,
        }
        from ..solvers import available_methods

        if "pchip" in available_methods() and method_used != "pchip":
            with step(prog, "filling the tennis serve (pchip, for comparison)"):
                # Plain interpolation: no per-gap rigid-body alternative, no distances.
                base = fill_motion(
                    tennis_nan,
                    method="pchip",
                    max_error=None,
                    validation_rounds=0,
                    constraints="none",
                )
            result["tennis"]["pchip_rmse_mm"] = _rmse_mm(base, tennis, base.filled & where)

        with step(prog, "denoising the tennis serve (2 mm of added noise)", total=None):
            result["denoise"] = _denoise_demo(tennis)

        with step(prog, "the paper's E1 (SVT, 50% of entries missing)", total=None):
            e1 = run_e1(seeds=1, out_dir=out)
        result["e1"] = {**e1, "paper_mse": PAPER_E1_MSE, "paper_rank": PAPER_E1_RANK}
        with step(prog, "E1 with rankfill's default method", total=None):
            result["e1_auto"] = run_e1(seeds=1, method="auto")
    result["seconds"] = time.perf_counter() - t_all
    if as_json:
        print_json(result)
        return
    if quiet:
        return
    _print_demo(result)


#: Noise added to the tennis serve for the denoising demo (mm).
DEMO_NOISE_MM = 2.0


def _denoise_demo(truth: Motion) -> dict[str, Any]:
    """Gaussian noise on the complete tennis serve, removed by auto and by the baselines."""
    import numpy as np

    from ..denoise import denoise
    from ..units import conversion_factor

    to_units = conversion_factor("mm", truth.units)
    rng = np.random.default_rng(0)
    noisy = truth.replace(
        positions=truth.positions + rng.normal(0, DEMO_NOISE_MM * to_units, truth.positions.shape)
    )
    every = np.ones(truth.missing.shape, dtype=bool)
    out: dict[str, Any] = {
        "noise_mm": DEMO_NOISE_MM,
        "noisy_rmse_mm": float(_rmse_mm(noisy, truth, every) / np.sqrt(3)),
    }
    for method in ("auto", "butterworth", "gcvspl"):
        t0 = time.perf_counter()
        den = denoise(noisy, method=method)
        out[method] = {
            "rmse_mm": float(_rmse_mm(den, truth, every) / np.sqrt(3)),
            "seconds": time.perf_counter() - t0,
        }
        if method == "auto":
            out["estimated_noise_mm"] = den.report.noise_level_mm
    return out


def _print_demo(r: dict[str, Any]) -> None:
    table = Table(title="bundled data", title_justify="left")
    table.add_column("take", no_wrap=True)
    table.add_column("format")
    for col in ("points", "frames", "rate (Hz)", "gaps", "missing"):
        table.add_column(col, justify="right")
    for f in r["files"]:
        table.add_row(
            f["name"],
            Path(f["file"]).suffix.lstrip("."),
            str(f["n_points"]),
            str(f["n_frames"]),
            f"{f['frame_rate']:g}",
            str(f["n_gaps"]),
            f"{f['missing_samples']} ({f['missing_fraction']:.1%})",
        )
    console.print(table)
    s = r["sample02"]
    console.print(
        f"[bold]sample02[/] ({r['method']}): filled {s['n_filled_samples']} samples in "
        f"{s['n_filled_points']} points, longest gap {s['longest_gap_filled_frames']} frames "
        f"({s['longest_gap_filled_seconds']:.2f} s), {s['n_unfilled_samples']} left missing, "
        f"{s['seconds']:.2f} s",
        highlight=False,
        markup=True,
    )
    t = r["tennis"]
    line = (
        f"[bold]tennis serve[/] ({r['method']}): {t['filled_samples']} samples filled, RMSE vs "
        f"the complete recording {t['rmse_mm']:.2f} mm"
    )
    if "pchip_rmse_mm" in t:
        line += f" (pchip interpolation: {t['pchip_rmse_mm']:.2f} mm)"
    console.print(line, highlight=False, markup=True)
    d = r["denoise"]
    console.print(
        f"[bold]denoising[/] the tennis serve with {d['noise_mm']:g} mm of noise (RMSE per "
        f"coordinate {d['noisy_rmse_mm']:.2f} mm; auto estimated {d['estimated_noise_mm']:.2f} "
        f"mm): auto {d['auto']['rmse_mm']:.2f} mm, zero-lag Butterworth at Winter's cutoff "
        f"{d['butterworth']['rmse_mm']:.2f} mm, GCV quintic spline {d['gcvspl']['rmse_mm']:.2f} mm",
        highlight=False,
        markup=True,
    )
    e = r["e1"]
    console.print(
        f"[bold]paper E1[/] (CMU 07_01, 50% of entries missing, faithful SVT): MSE "
        f"{e['mse']:.4f} (paper {e['paper_mse']}), rank {e['rank']} (paper {e['paper_rank']}), "
        f"{e['n_iter']} iterations, {'converged' if e['converged'] else 'NOT converged'}, "
        f"{e['seconds']:.1f} s",
        highlight=False,
        markup=True,
    )
    a = r["e1_auto"]
    console.print(
        f"[bold]same E1, rankfill default (auto)[/]: MSE {a['mse']:.5f}, {a['seconds']:.3f} s "
        f"({e['seconds'] / max(a['seconds'], 1e-9):.0f}x faster, "
        f"{e['mse'] / max(a['mse'], 1e-12):.0f}x lower error than SVT)",
        highlight=False,
        markup=True,
    )
    console.print(
        f"wrote {s['output']}, {s['viewer']}"
        + (f", {e['figure']}" if e.get("figure") else "")
        + f"  ({r['seconds']:.1f} s in all)",
        highlight=False,
    )
