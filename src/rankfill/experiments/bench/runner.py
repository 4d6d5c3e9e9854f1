"""Running the benchmark: takes, gap masks, one solve per case, the hindsight oracle."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ... import gaps as gp
from ...errors import InputError, RankfillError
from ...io import read
from ...jsonable import dumps
from ...motion import Motion
from ...solvers import available_methods, complete, require_kind, solver_spec
from ...solvers.linalg import blas_threads
from .config import (
    C3D_TAKES,
    HINDSIGHT,
    HINDSIGHT_RANKS,
    HINDSIGHT_REGIMES,
    METHOD_REGIMES,
    NOT_COMPLETION,
    REAL_REGIME,
    REGIMES,
    TENNIS_PAIR,
    VARIANTS,
    Progress,
)
from .markdown import to_markdown
from .plot import plot
from .scoring import _score, compute_checks, summarize


@dataclass
class Take:
    """A complete take used as ground truth."""

    name: str
    motion: Motion  # in mm, cropped


def _crop(motion: Motion, max_seconds: float) -> Motion:
    n = round(max_seconds * motion.frame_rate)
    if motion.n_frames <= n:
        return motion
    start = (motion.n_frames - n) // 2
    return motion.select_frames(start, start + n)


def _amc_frames(path: Path) -> int:
    """Number of frames of an AMC file, counted from its frame-number lines (cheap, no parse)."""
    with path.open("rb") as fh:
        return sum(1 for line in fh if line[:1].isdigit() and line.strip().isdigit())


def _pick_trial(trials: list[Path], min_frames: int) -> Path:
    lengths = [_amc_frames(t) for t in trials]
    for t, n in zip(trials, lengths, strict=True):
        if n >= min_frames:
            return t
    return trials[int(np.argmax(lengths))]


def find_takes(
    data_dir: Path,
    *,
    n_cmu: int | None = None,
    c3d: Sequence[str] = C3D_TAKES,
    min_frames: int = 600,
) -> tuple[list[Path], list[Path]]:
    """The AMC files and the C3D takes that exist under ``data_dir``.

    One trial per CMU subject: the first (in name order) with at least ``min_frames`` frames,
    else the subject's longest. ``n_cmu`` limits the number of subjects.
    """
    cmu_root = data_dir / "cmu" / "asf_amc"
    amcs: list[Path] = []
    if cmu_root.is_dir():
        for sub in sorted(p for p in cmu_root.iterdir() if p.is_dir()):
            trials = sorted(sub.glob("*.amc"))
            if trials and list(sub.glob("*.asf")):
                amcs.append(_pick_trial(trials, min_frames))
    if n_cmu is not None:
        amcs = amcs[:n_cmu]
    c3ds = [data_dir / "c3d" / rel for rel in c3d if (data_dir / "c3d" / rel).is_file()]
    return amcs, c3ds


def load_take(path: Path, max_seconds: float) -> Take:
    """Read a take, convert it to mm and crop it to its middle ``max_seconds``."""
    motion = read(path).to_units("mm")
    name = path.stem if path.suffix.lower() != ".amc" else f"cmu_{path.stem}"
    return Take(name, _crop(motion, max_seconds))


def regime_mask(take: Take, regime: str, seed: int) -> NDArray[np.bool_]:
    """Matrix-layout ``(3P, F)`` missing mask for a regime, restricted to observed entries."""
    _, pattern, params = REGIMES[regime]
    mo = take.motion
    if pattern == "entries":
        miss = gp.random_entries((3 * mo.n_points, mo.n_frames), params["fraction"], seed=seed)
    else:
        miss = gp.to_matrix_mask(gp.make_gaps(mo, pattern, seed=seed, **params))
    return np.asarray(miss & np.isfinite(mo.to_matrix()))


def _takes_edges(method: str) -> bool:
    """Whether the method takes rigid segments (``edges``), as declared at registration."""
    return solver_spec(method).uses_constraints


def _run_case(
    method: str,
    truth: NDArray[np.float64],
    given: NDArray[np.float64],
    miss: NDArray[np.bool_],
    **params: Any,
) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        res = complete(given, np.isfinite(given), method=method, **params)
    except RankfillError as exc:
        return {
            "rmse_mm": math.nan,
            "rmse_euclidean_mm": math.nan,
            "coverage": 0.0,
            "seconds": time.perf_counter() - t0,
            "error": str(exc),
        }
    out: dict[str, Any] = dict(_score(truth, res.matrix, miss))
    out["seconds"] = float(res.seconds)
    out["rank"] = res.rank
    out["converged"] = bool(res.converged)
    out["n_iter"] = int(res.n_iter)
    if not res.converged:
        out["message"] = res.message
    return out


def _run_variant(
    name: str, truth: NDArray[np.float64], given: NDArray[np.float64], miss: NDArray[np.bool_]
) -> dict[str, Any]:
    """A :data:`VARIANTS` row: the method on the matrix in its units, errors back in mm."""
    method, factor, _ = VARIANTS[name]
    out = _run_case(method, truth * factor, given * factor, miss)
    for key in ("rmse_mm", "rmse_euclidean_mm"):
        out[key] = out[key] / factor
    out["units_factor"] = factor
    return out


def hindsight_ranks(shape: tuple[int, int], ranks: Sequence[int] = HINDSIGHT_RANKS) -> list[int]:
    """The ranks of the hindsight oracle for a matrix of ``shape``: capped, duplicates removed."""
    cap = max(1, min(shape) - 1)
    return sorted({min(int(r), cap) for r in ranks if int(r) >= 1})


def best_rank_in_hindsight(
    truth: NDArray[np.float64],
    given: NDArray[np.float64],
    miss: NDArray[np.bool_],
    ranks: Sequence[int] = HINDSIGHT_RANKS,
) -> dict[str, Any]:
    """``lowrank`` at every rank of ``ranks``; the case's lowest RMSE and the rank that gave it.

    Returns a bench row body: the best rank's scores, ``rank``, ``rmse_by_rank`` (rank -> RMSE
    mm) and ``seconds`` summed over all ranks (the oracle's cost).
    """
    per: dict[int, dict[str, Any]] = {}
    for r in hindsight_ranks(given.shape, ranks):
        per[r] = _run_case("lowrank", truth, given, miss, rank=r)
    finite = [r for r in per if np.isfinite(per[r]["rmse_mm"])]
    best = min(finite, key=lambda r: per[r]["rmse_mm"]) if finite else min(per)
    out = dict(per[best])
    out["rank"] = best
    out["seconds"] = float(sum(p["seconds"] for p in per.values()))
    out["rmse_by_rank"] = {str(r): p["rmse_mm"] for r, p in per.items()}
    return out


def bench_methods(methods: Sequence[str] | None = None) -> list[str]:
    """The methods to benchmark: ``methods`` checked against the registry, or all that fit."""
    known = available_methods()
    if methods is None:
        return [m for m in available_methods(kind="completion") if m not in NOT_COMPLETION]
    bad = [m for m in methods if m not in known]
    if bad:
        raise InputError(f"unknown method(s) {', '.join(bad)}; available: {', '.join(known)}")
    for m in methods:
        # A denoiser fills no gap: its every error would be NaN (as `fill -m` refuses it).
        require_kind(m, "completion")
    return list(methods)


def run_bench(
    data_dir: str | Path,
    *,
    quick: bool = False,
    methods: Sequence[str] | None = None,
    out_dir: str | Path | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    regimes: Sequence[str] | None = None,
    n_cmu: int | None = None,
    c3d: Sequence[str] | None = None,
    repeats: int | None = None,
    max_seconds: float | None = None,
    real_pair: bool = True,
    threads: int | None = 1,
    method_regimes: dict[str, Sequence[str]] | None = None,
    hindsight: bool = True,
    variants: bool = True,
) -> dict[str, Any]:
    """Run the benchmark (see the module docstring).

    Parameters
    ----------
    data_dir
        Folder with ``cmu/asf_amc`` and ``c3d`` (e.g. the project's shared data); required,
        since the real takes ship with no installation of rankfill.
    quick
        Six CMU subjects, two C3D takes, takes cropped to 5 s, one repeat (about a minute).
    methods
        Methods to run; all registered completion methods when None.
    out_dir
        When given, ``benchmark.md``, ``benchmark.png`` and ``benchmark.json`` are written there.
    seed
        Base seed; every (take, regime, repeat) gets its own seed derived from it.
    progress
        Called as ``progress(done, total, label)`` after each case.
    regimes, n_cmu, c3d, repeats, max_seconds, real_pair
        Override the quick/full defaults: regimes to run, CMU subjects, C3D takes (relative to
        ``<data>/c3d``), repeats per take and regime, crop length, whether to score the tennis
        pair.
    threads
        BLAS threads during the run (None: leave as is).
    method_regimes
        Method -> the only regimes it runs in (the real pair counts as regime
        ``tennis_real``); :data:`METHOD_REGIMES` when None, ``{}`` runs every method everywhere.
    hindsight
        Add the row ``lowrank (best rank in hindsight)`` in :data:`HINDSIGHT_REGIMES`.
    variants
        Add the rows of :data:`VARIANTS` (``svt (ASF units)`` in ``random50``) when their
        method runs.

    Returns
    -------
    dict
        ``rows`` (one per case and method), ``summary`` (per regime and method), ``checks``
        (:func:`~rankfill.experiments.bench.scoring.compute_checks`), ``markdown``, ``takes``,
        ``skipped``, ``methods``, ``settings`` and, when written, ``files``.
    """
    if data_dir is None or str(data_dir) == "":
        raise InputError(
            "the benchmark needs its data folder: pass --data DIR (a folder with cmu/asf_amc "
            "and c3d)"
        )
    data = Path(data_dir)
    if not data.is_dir():
        raise InputError(
            f"benchmark data folder {data} not found; pass --data DIR (a folder with "
            "cmu/asf_amc and c3d)"
        )
    meths = bench_methods(methods)
    regs = list(REGIMES) if regimes is None else list(regimes)
    unknown = [r for r in regs if r not in REGIMES]
    if unknown:
        raise InputError(f"unknown regime(s) {unknown}; known: {', '.join(REGIMES)}")
    if n_cmu is None:
        n_cmu = 6 if quick else None
    if c3d is None:
        c3d = C3D_TAKES[:2] if quick else C3D_TAKES
    reps = (1 if quick else 2) if repeats is None else int(repeats)
    crop = (5.0 if quick else 20.0) if max_seconds is None else float(max_seconds)
    amcs, c3ds = find_takes(data, n_cmu=n_cmu, c3d=c3d)
    if not amcs and not c3ds:
        raise InputError(f"no CMU ASF/AMC trials or C3D takes found under {data}")
    tennis = [data / "c3d" / rel for rel in TENNIS_PAIR]
    do_real = real_pair and all(p.is_file() for p in tennis)
    only = dict(METHOD_REGIMES) if method_regimes is None else dict(method_regimes)

    def runs_in(regime: str) -> list[str]:
        return [m for m in meths if m not in only or regime in only[m]]

    def jobs_for(regime: str) -> list[str]:
        jobs = runs_in(regime)
        if hindsight and regime in HINDSIGHT_REGIMES:
            jobs.append(HINDSIGHT)
        if variants:
            jobs += [v for v, (m, _, rs) in VARIANTS.items() if m in meths and regime in rs]
        return jobs

    def n_jobs(regime: str) -> int:
        return len(jobs_for(regime))

    rows: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    takes_info: list[dict[str, Any]] = []
    total = (len(amcs) + len(c3ds)) * reps * sum(n_jobs(r) for r in regs)
    total += len(runs_in(REAL_REGIME)) if do_real else 0
    done = 0
    t_start = time.perf_counter()
    with blas_threads(threads):
        for path in [*amcs, *c3ds]:
            take = load_take(path, crop)
            mo = take.motion
            takes_info.append(
                {
                    "take": take.name,
                    "frames": mo.n_frames,
                    "points": mo.n_points,
                    "frame_rate": mo.frame_rate,
                    "path": str(path),
                }
            )
            truth = mo.to_matrix()
            # As rankfill.fill does: solvers that take rigid segments get the take's skeleton.
            segments = mo.skeleton.edges if mo.skeleton is not None else None
            for regime in regs:
                r_i = list(REGIMES).index(regime)  # stable seed whatever regimes run
                for rep in range(reps):
                    case_seed = _case_seed(seed, take.name, r_i, rep)
                    try:
                        miss = regime_mask(take, regime, case_seed)
                    except InputError as exc:  # the gaps do not fit in a short take
                        skipped.append({"take": take.name, "regime": regime, "reason": str(exc)})
                        done += n_jobs(regime)
                        continue
                    given = np.where(miss, np.nan, truth)
                    for method in jobs_for(regime):
                        row = {
                            "take": take.name,
                            "regime": regime,
                            "repeat": rep,
                            "seed": case_seed,
                            "method": method,
                        }
                        if method == HINDSIGHT:
                            row.update(best_rank_in_hindsight(truth, given, miss))
                        elif method in VARIANTS:
                            row.update(_run_variant(method, truth, given, miss))
                        else:
                            extra = {"edges": segments} if segments and _takes_edges(method) else {}
                            row.update(_run_case(method, truth, given, miss, **extra))
                        rows.append(row)
                        done += 1
                        if progress is not None:
                            progress(done, total, f"{take.name} {regime} {method}")
        if do_real:
            gapped = read(tennis[0]).to_units("mm")
            full = read(tennis[1]).to_units("mm")
            given = gapped.to_matrix()
            truth = full.to_matrix()
            miss = ~np.isfinite(given) & np.isfinite(truth)
            for method in runs_in(REAL_REGIME):
                row = {
                    "take": "tennis_serve_nan",
                    "regime": REAL_REGIME,
                    "repeat": 0,
                    "seed": None,
                    "method": method,
                }
                row.update(_run_case(method, truth, given, miss))
                rows.append(row)
                done += 1
                if progress is not None:
                    progress(done, total, f"tennis_serve_nan {method}")

    summary = summarize(rows)
    settings = {
        "quick": quick,
        "seed": seed,
        "repeats": reps,
        "max_seconds": crop,
        "regimes": regs,
        "threads": threads,
        "method_regimes": {m: list(v) for m, v in only.items()},
        "hindsight_ranks": list(HINDSIGHT_RANKS) if hindsight else [],
        "variants": [v for v, (m, _, _) in VARIANTS.items() if variants and m in meths],
        "wall_seconds": time.perf_counter() - t_start,
    }
    result: dict[str, Any] = {
        "rows": rows,
        "summary": summary,
        "checks": compute_checks(rows, takes_info),
        "takes": takes_info,
        "skipped": skipped,
        "methods": meths,
        "settings": settings,
    }
    result["markdown"] = to_markdown(result)
    if out_dir is not None:
        result["files"] = write_outputs(result, Path(out_dir))
    return result


def _case_seed(seed: int, name: str, regime_index: int, rep: int) -> int:
    # Stable across runs and Python processes (no hash()), different per take/regime/repeat.
    digest = sum((i + 1) * ord(c) for i, c in enumerate(name))
    return int((seed * 1_000_003 + digest * 7919 + regime_index * 101 + rep) % (2**31))


def write_outputs(result: dict[str, Any], out_dir: Path) -> list[str]:
    """Write ``benchmark.md``, ``benchmark.json`` and ``benchmark.png`` into ``out_dir``."""

    from ...io import atomic_path

    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "benchmark.md"
    with atomic_path(md) as tmp:
        Path(tmp).write_text("# rankfill benchmark\n\n" + result["markdown"], encoding="utf-8")
    js = out_dir / "benchmark.json"
    with atomic_path(js) as tmp:
        payload = {k: v for k, v in result.items() if k != "markdown"}
        Path(tmp).write_text(dumps(payload, indent=1), "utf-8")
    png = out_dir / "benchmark.png"
    plot(result, png)
    return [str(md), str(js), str(png)]
