"""``rankfill bench``: every completion method on real takes with seeded gaps (and ``--scale``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from . import app
from .common import console, err_console, handle_errors, print_json, progress_bar


@app.command(
    "bench",
    epilog="Examples:\n\n"
    "  rankfill bench --data ../shared/data --quick\n\n"
    "  rankfill bench --data DATA --methods pchip,auto --regimes gaps --out bench-out\n\n"
    "  rankfill bench --scale",
)
@handle_errors
def bench(
    data: Annotated[
        Path | None,
        typer.Option(
            "--data",
            help="Folder with cmu/asf_amc and c3d (required, e.g. the project's shared data).",
        ),
    ] = None,
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            help="Fewer, shorter takes: 6 CMU trials and 2 C3D takes of 5 s, 1 repeat (about two "
            "minutes on 2 cores).",
        ),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write benchmark.md, benchmark.json and benchmark.png here."),
    ] = None,
    methods: Annotated[
        str | None,
        typer.Option(
            "--methods", help="Comma-separated methods (default: every completion method)."
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Base seed of the gap patterns.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    scale: Annotated[
        bool,
        typer.Option(
            "--scale", help="Run the scaling experiment (time and memory vs take length)."
        ),
    ] = False,
    regimes: Annotated[
        str | None,
        typer.Option("--regimes", help="Comma-separated gap regimes (default: all of them)."),
    ] = None,
    repeats: Annotated[
        int | None,
        typer.Option(
            "--repeats", min=1, help="Repeats per take and regime (default 2; 1 with --quick)."
        ),
    ] = None,
    max_seconds: Annotated[
        float | None,
        typer.Option(
            "--max-seconds",
            min=0.1,
            help="Crop each take to its middle S seconds (default 20; 5 with --quick).",
        ),
    ] = None,
    slow_everywhere: Annotated[
        bool,
        typer.Option("--slow-everywhere", help="Run svt in every regime, not only random50."),
    ] = False,
) -> None:
    """Benchmark every registered completion method: RMSE (mm) and seconds per gap regime."""
    if scale:
        _scale(as_json, quiet)
        return
    from ..errors import InputError
    from ..experiments.bench import checks_markdown, run_bench

    if data is None:
        raise InputError(
            "rankfill bench needs --data DIR: a folder with cmu/asf_amc and c3d (the real takes "
            "are not part of rankfill)"
        )
    names = _split(methods)
    with progress_bar(quiet or as_json) as prog:
        task = prog.add_task("bench", total=None)

        def report(done: int, total: int, label: str) -> None:
            prog.update(task, completed=done, total=total, description=label[:40])

        result = run_bench(
            data,
            quick=quick,
            methods=names,
            out_dir=out,
            seed=seed,
            progress=report,
            regimes=_split(regimes),
            repeats=repeats,
            max_seconds=max_seconds,
            method_regimes={} if slow_everywhere else None,
        )
    if as_json:
        print_json({k: v for k, v in result.items() if k != "markdown"})
        return
    table = Table(title="rankfill bench: RMSE per coordinate over removed entries (mm)")
    for col in ("regime", "method", "RMSE mm", "IQR", "x PCHIP", "seconds", "cases"):
        table.add_column(col, justify="left" if col in ("regime", "method") else "right")
    for r in _sorted(result["summary"]):
        table.add_row(
            r["regime"],
            r["method"],
            _f(r["rmse_mm_median"]),
            f"{_f(r['rmse_mm_q1'])}-{_f(r['rmse_mm_q3'])}",
            _f(r["ratio_to_pchip"]),
            _f(r["seconds_median"], 2),
            str(r["n_cases"]),
        )
    console.print(table)
    console.print(checks_markdown(result["checks"]), markup=False, highlight=False)
    if result.get("files"):
        err_console.print("wrote " + ", ".join(result["files"]))


def _split(text: str | None) -> list[str] | None:
    return None if text is None else [m.strip() for m in text.split(",") if m.strip()]


def _sorted(summary: list[dict[str, Any]]) -> list[dict[str, Any]]:
    regimes = list(dict.fromkeys(r["regime"] for r in summary))
    key = lambda r: (  # noqa: E731
        regimes.index(r["regime"]),
        r["rmse_mm_median"] != r["rmse_mm_median"],  # NaN last
        r["rmse_mm_median"],
    )
    return sorted(summary, key=key)


def _f(x: float, digits: int = 3) -> str:
    if x != x:  # NaN
        return "-"
    return f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:.0f}"


def _scale(as_json: bool, quiet: bool) -> None:
    from ..experiments.scale import run_scale

    with progress_bar(quiet or as_json) as prog:
        task = prog.add_task("scale", total=None)
        rows = run_scale(progress=lambda d, t: prog.update(task, completed=d, total=t))
    if as_json:
        print_json(rows)
        return
    table = Table(title="rankfill bench --scale: fill time and peak memory vs take length")
    columns = [
        ("frames", "frames"),
        ("points", "points"),
        ("method", "method"),
        ("seconds", "fill s"),
        ("peak_mb", "peak MB"),
        ("input_mb", "input MB"),
        ("windows", "windows"),
        ("rmse_mm", "RMSE mm"),
        ("missing_fraction", "missing"),
    ]
    for _, title in columns:
        table.add_column(title, justify="right")
    for r in rows:
        table.add_row(*(_cell(r.get(key)) for key, _ in columns))
    console.print(table)
    takes = sorted({t for r in rows for t in r.get("takes", [])})
    if takes:
        console.print(f"built from: {', '.join(takes)}", highlight=False)


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return _f(v)
    if isinstance(v, list):
        return ", ".join(map(str, v))[:40]
    return "" if v is None else str(v)
