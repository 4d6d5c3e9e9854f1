"""Long takes: time and peak memory of :func:`rankfill.fill` against the length of a take.

Real long takes of 100 markers are rare in public data, so the inputs are built from real ones:
complete CMU and HDM05 marker takes from the shared data (``135_02.c3d``, 41 markers, 5202
frames; ``HDM_mm_01-02_03_120.c3d``, 44 markers, 3990 frames; ``85_02.c3d``, 41 markers, 810
frames, all 120 Hz, mm) are stacked side by side (each take moved 3 m along x so the bodies do
not overlap) until there are ``n_points`` markers, and each is looped forwards-then-backwards
(which keeps trajectories continuous at the seams) from its own start frame until there are
``frames`` frames. Without the shared data, the bundled tennis-serve and CMU 07_01 takes are used
the same way. Gaps are then cut the way occlusions look: per marker about one gap every 10 s,
lengths log-normal (median 0.25 s, at most 2 s); the removed samples are kept to score the fill.

Each size runs in a fresh Python process so that its peak resident memory (``ru_maxrss``) is its
own: ``peak_mb`` is the whole process (Python, numpy, the built input and the fill), which is what
a user's machine must hold; ``input_mb`` is the same measure just before the fill starts.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

#: Takes from the shared data used to build long inputs (complete, no gaps).
SHARED_TAKES = (
    "c3d/numediart_mocaprecovery/135_02.c3d",
    "c3d/numediart_mocaprecovery/HDM_mm_01-02_03_120.c3d",
    "c3d/numediart_mocaprecovery/85_02.c3d",
)
#: Spacing between stacked takes along x, in mm.
STACK_OFFSET_MM = 3000.0
#: Mean gaps per marker per second, median and longest gap in seconds.
GAP_RATE_HZ = 0.1
GAP_MEDIAN_S = 0.25
GAP_MAX_S = 2.0


def shared_data_dir() -> Path | None:
    """``$RANKFILL_SHARED_DATA``, else ``shared/data`` beside the checkout, when it exists."""
    env = os.environ.get("RANKFILL_SHARED_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parents[4] / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None


def _source_takes(data_dir: Path | None) -> tuple[list[NDArray[np.float64]], float, list[str]]:
    """Complete takes as (F, P, 3) arrays in mm, their common frame rate, and their names."""
    from .. import data, io
    from ..units import conversion_factor

    paths: list[Path] = []
    if data_dir is not None:
        paths = [data_dir / t for t in SHARED_TAKES if (data_dir / t).is_file()]
    if not paths:
        paths = [data.TENNIS_C3D]
    takes, names, rates = [], [], []
    for p in paths:
        m = io.read(p)
        keep = ~m.missing.any(axis=0)  # only markers seen in every frame carry ground truth
        takes.append(m.positions[:, keep, :] * conversion_factor(m.units, "mm"))
        names.append(p.name)
        rates.append(m.frame_rate)
    if data_dir is None or len(paths) == 1:
        amc = data.load_cmu_07_01(units="mm")
        takes.append(amc.positions)
        names.append(data.CMU_07_01_AMC.name)
        rates.append(amc.frame_rate)
    # Frame rates differ between fallbacks; the built take just uses the first one's.
    return takes, float(rates[0]), names


def build_long_take(
    frames: int, n_points: int = 100, seed: int = 0, data_dir: Path | None = None
) -> tuple[NDArray[np.float64], float, list[str]]:
    """A ``(frames, n_points, 3)`` complete take in mm built from real takes (see module doc).

    Returns the positions, the frame rate and the names of the takes used.
    """
    if frames < 2 or n_points < 1:
        raise InputError(f"need frames >= 2 and n_points >= 1, got {frames} and {n_points}")
    rng = np.random.default_rng(seed)
    takes, rate, names = _source_takes(data_dir)
    out = np.empty((frames, n_points, 3))
    col, k = 0, 0
    while col < n_points:
        take = takes[k % len(takes)]
        width = min(take.shape[1], n_points - col)
        loop = np.concatenate([take, take[::-1]], axis=0)
        idx = (int(rng.integers(loop.shape[0])) + np.arange(frames)) % loop.shape[0]
        out[:, col : col + width, :] = loop[idx, :width, :]
        out[:, col : col + width, 0] += STACK_OFFSET_MM * k
        col += width
        k += 1
    return out, rate, names


def cut_gaps(
    positions: NDArray[np.float64], frame_rate: float, seed: int = 0
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Blank occlusion-like gaps in ``positions`` in place (see module doc).

    Returns the frame and point indices of the removed samples and their true values, so the
    fill can be scored without keeping a second full copy of the take.
    """
    rng = np.random.default_rng(seed + 1)
    n_frames, n_points = positions.shape[:2]
    missing = np.zeros((n_frames, n_points), dtype=bool)
    duration = n_frames / frame_rate
    longest = max(1, int(GAP_MAX_S * frame_rate))
    for p in range(n_points):
        for _ in range(rng.poisson(GAP_RATE_HZ * duration)):
            length = int(np.clip(rng.lognormal(np.log(GAP_MEDIAN_S * frame_rate), 0.8), 1, longest))
            start = int(rng.integers(0, max(1, n_frames - length)))
            missing[start : start + length, p] = True
    f_idx, p_idx = np.nonzero(missing)
    truth = positions[f_idx, p_idx, :].copy()
    positions[f_idx, p_idx, :] = np.nan
    return f_idx, p_idx, truth


def measure(
    frames: int,
    n_points: int = 100,
    method: str = "auto",
    seed: int = 0,
    data_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Build one long take, fill it in this process and measure it (one row of the table)."""
    from ..fill import fill
    from ..motion import Motion

    ddir = None if data_dir is None else Path(data_dir)
    pos, rate, names = build_long_take(frames, n_points, seed, ddir)
    f_idx, p_idx, truth = cut_gaps(pos, rate, seed)
    motion = Motion(pos, [f"m{i:03d}" for i in range(n_points)], rate, units="mm")
    del pos
    input_mb = _peak_rss_mb()
    t0, c0 = time.perf_counter(), time.process_time()
    filled = fill(motion, method, max_error=None)
    seconds = time.perf_counter() - t0
    # CPU seconds of this process: on a shared machine the wall time also counts the others.
    cpu_seconds = time.process_time() - c0
    est = filled.positions[f_idx, p_idx, :]
    ok = np.isfinite(est).all(axis=1)
    err = np.linalg.norm(est[ok] - truth[ok], axis=1)
    report = filled.fill_report
    return {
        "frames": frames,
        "points": n_points,
        "method": method,
        "seconds": seconds,
        "cpu_seconds": cpu_seconds,
        "peak_mb": _peak_rss_mb(),
        "input_mb": input_mb,
        "rmse_mm": float(np.sqrt(np.mean(err**2))) if err.size else None,
        "missing_fraction": f_idx.size / (frames * n_points),
        "filled_samples": int(report.n_filled_samples),
        "unfilled_samples": int(f_idx.size - ok.sum()),
        "windows": len(report.solver),
        "takes": names,
    }


def run_scale(
    frames: Sequence[int] = (10_000, 30_000, 100_000),
    n_points: int = 100,
    method: str = "auto",
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    *,
    data_dir: str | Path | None = None,
    timeout_s: float | None = None,
) -> list[dict[str, Any]]:
    """Time and peak memory of filling takes of ``n_points`` markers and each length in ``frames``.

    Every size runs in its own Python process (see module doc).

    Parameters
    ----------
    frames
        Take lengths to measure.
    n_points
        Markers per take.
    method
        Completion method given to :func:`rankfill.fill`.
    seed
        Seed of the take building and of the gaps.
    progress
        Called as ``progress(done, total)`` after each size.
    data_dir
        The shared data folder (default: :func:`shared_data_dir`; bundled takes without it).
    timeout_s
        Give up on a size after this many seconds (a row with ``error``).

    Returns
    -------
    list of dict
        One row per size: ``frames, points, method, seconds`` (fill only, wall clock),
        ``cpu_seconds`` (the same, CPU time of the process), ``peak_mb`` (peak
        resident memory of the process), ``input_mb``, ``rmse_mm`` (on the cut samples),
        ``missing_fraction``, ``filled_samples``, ``unfilled_samples``, ``windows``, ``takes``.
    """
    from ..solvers import get_solver

    get_solver(method)
    ddir = shared_data_dir() if data_dir is None else Path(data_dir)
    rows: list[dict[str, Any]] = []
    for i, n in enumerate(frames):
        args = json.dumps(
            [int(n), int(n_points), method, int(seed), None if ddir is None else str(ddir)]
        )
        code = (
            "import json, sys; from rankfill.experiments.scale import measure; "
            "print(json.dumps(measure(*json.loads(sys.argv[1]))))"
        )
        try:
            proc = subprocess.run(
                [sys.executable, "-c", code, args],
                capture_output=True,
                text=True,
                timeout=timeout_s,
                check=False,
            )
        except subprocess.TimeoutExpired:
            rows.append(
                {
                    "frames": int(n),
                    "points": n_points,
                    "method": method,
                    "error": f"timed out after {timeout_s} s",
                }
            )
        else:
            if proc.returncode == 0:
                rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
            else:
                tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
                rows.append(
                    {
                        "frames": int(n),
                        "points": n_points,
                        "method": method,
                        "error": f"exit status {proc.returncode}: {tail}",
                    }
                )
        if progress is not None:
            progress(i + 1, len(frames))
    return rows


def _peak_rss_mb() -> float:
    # ru_maxrss is in KiB on Linux and in bytes on macOS.
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024 * 1024) if sys.platform == "darwin" else rss / 1024


__all__ = ["build_long_take", "cut_gaps", "measure", "run_scale", "shared_data_dir"]
