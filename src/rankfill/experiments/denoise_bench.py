"""Benchmark of denoising and of spike/swap repair on complete real takes.

Regimes (:func:`run_denoise_bench`), each on every take with its own seed:

- ``noise``: white Gaussian noise of 0.5, 1 and 3 mm on every coordinate. Each denoiser's RMSE
  to the truth (per coordinate, mm), next to the noisy input's and to the best zero-lag
  Butterworth with the cutoff chosen in hindsight (the cutoff, on a 0.5 Hz grid, with the lowest
  error against the truth: an oracle).
- ``spikes``: spikes of 10-100 mm lasting 1-5 frames (:func:`inject_spikes`). Precision and
  recall of :func:`rankfill.clean`'s events (a detected event matches an injected one on the
  same point with overlapping frames), for all spikes and for those >= 20 mm; RMSE of the
  repaired samples, next to the same samples filled as known gaps.
- ``swaps``: two markers within 150 mm of each other exchange labels for 0.1-2 s
  (:func:`inject_swaps`). Precision and recall as for spikes (same pair, overlapping frames),
  for all swaps and those >= 5 frames; RMSE of the swapped samples after repair.

Takes: the CMU ASF/AMC trials and complete C3D takes of
:func:`rankfill.experiments.bench.find_takes`, in mm, cropped to their middle ``max_seconds``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..clean import clean
from ..denoise import denoise
from ..errors import InputError
from ..motion import Motion
from ..solvers import complete
from .bench import Take, find_takes, load_take

#: Noise levels of the ``noise`` regime (mm).
NOISE_MM = (0.5, 1.0, 3.0)
#: Denoisers compared (names for :func:`rankfill.denoise`).
DENOISERS = ("auto", "butterworth", "gcvspl", "savgol", "tsvd-denoise")
#: The default with one of its parts switched off: label -> options for :func:`rankfill.denoise`
#: (``bands=False``: the per-component smoother alone, no SURE mix; ``local=False``: without
#: the estimates from each point's rigid partners; ``wiener=False``: without the second stage
#: (the empirical Wiener filters with the first mix as pilot); ``edges=[]``: no
#: bone-length projection, which only takes with a skeleton have).
ABLATIONS: dict[str, dict[str, Any]] = {
    "auto without the mix": {"bands": False},
    "auto without the local estimates": {"local": False},
    "auto without the Wiener stage": {"wiener": False},
    "auto without bones": {"edges": []},
}
HINDSIGHT = "butterworth (best cutoff in hindsight)"
#: Spike sizes (mm) and lengths (frames), swap distance (mm) and durations (s).
SPIKE_MM = (10.0, 100.0)
SPIKE_FRAMES = (1, 5)
SWAP_DISTANCE_MM = 150.0
#: Swaps are injected between markers at least this far apart (closer ones coincide).
SWAP_MIN_DISTANCE_MM = 20.0
SWAP_SECONDS = (0.1, 2.0)
#: Sizes the issue's targets are stated for.
TARGET_SPIKE_MM = 20.0
TARGET_SWAP_FRAMES = 5

Array = NDArray[np.float64]
Progress = Callable[[int, int, str], None]


@dataclass
class Injected:
    """One injected event: ``points`` (indices), frames ``start:stop``, ``size`` (mm or frames)."""

    kind: str
    points: tuple[int, ...]
    start: int
    stop: int
    size: float


def add_noise(motion: Motion, sigma_mm: float, seed: int) -> Motion:
    """``motion`` (in mm) with white Gaussian noise of ``sigma_mm`` on every coordinate."""
    rng = np.random.default_rng(seed)
    return motion.replace(
        positions=motion.positions + rng.normal(0, sigma_mm, motion.positions.shape)
    )


def inject_spikes(
    motion: Motion,
    n: int,
    seed: int,
    *,
    size_mm: tuple[float, float] = SPIKE_MM,
    frames: tuple[int, int] = SPIKE_FRAMES,
) -> tuple[Motion, list[Injected]]:
    """Add ``n`` spikes: a point offset by a random vector of ``size_mm`` for ``frames`` frames.

    Spikes keep 20 frames apart on one point and stay 20 frames from the ends. ``motion`` in mm.
    """
    rng = np.random.default_rng(seed)
    pos = motion.positions.copy()
    busy = np.zeros(motion.missing.shape, dtype=bool)
    events: list[Injected] = []
    tries = 0
    while len(events) < n and tries < 100 * n:
        tries += 1
        p = int(rng.integers(motion.n_points))
        length = int(rng.integers(frames[0], frames[1] + 1))
        a = int(rng.integers(20, motion.n_frames - 20 - length))
        if busy[a - 20 : a + length + 20, p].any() or motion.missing[a : a + length, p].any():
            continue
        size = float(rng.uniform(*size_mm))
        d = rng.normal(size=3)
        pos[a : a + length, p] += size * d / np.linalg.norm(d)
        busy[a : a + length, p] = True
        events.append(Injected("spike", (p,), a, a + length, size))
    return motion.replace(positions=pos), events


def inject_swaps(
    motion: Motion,
    n: int,
    seed: int,
    *,
    max_distance_mm: float = SWAP_DISTANCE_MM,
    seconds: tuple[float, float] = SWAP_SECONDS,
) -> tuple[Motion, list[Injected]]:
    """Swap the labels of ``n`` pairs of points that are within ``max_distance_mm`` (and more
    than :data:`SWAP_MIN_DISTANCE_MM`) of each other at the swap's first frame, for
    ``seconds``. Swaps do not share points' frames."""
    rng = np.random.default_rng(seed)
    pos = motion.positions.copy()
    busy = np.zeros(motion.missing.shape, dtype=bool)
    events: list[Injected] = []
    tries = 0
    lo, hi = (max(2, round(s * motion.frame_rate)) for s in seconds)
    while len(events) < n and tries < 200 * n:
        tries += 1
        length = int(rng.integers(lo, hi + 1))
        if motion.n_frames - 20 - length <= 20:
            break
        a = int(rng.integers(20, motion.n_frames - 20 - length))
        d = np.linalg.norm(motion.positions[a] - motion.positions[a][:, None], axis=2)
        np.fill_diagonal(d, np.inf)
        # Markers that (nearly) coincide cannot be told apart: exchanging them is no error.
        close = np.argwhere((d < max_distance_mm) & (d > SWAP_MIN_DISTANCE_MM))
        if close.size == 0:
            continue
        p, q = (int(v) for v in close[rng.integers(len(close))])
        span = slice(a - 10, a + length + 10)
        if busy[span, p].any() or busy[span, q].any():
            continue
        if motion.missing[a : a + length, [p, q]].any():
            continue
        pos[a : a + length, [p, q]] = pos[a : a + length, [q, p]]
        busy[a : a + length, [p, q]] = True
        events.append(Injected("swap", (min(p, q), max(p, q)), a, a + length, float(length)))
    return motion.replace(positions=pos), events


def _match(
    detected: list[tuple[tuple[int, ...], int, int, float]], injected: list[Injected]
) -> tuple[list[bool], list[bool]]:
    """Which detected events match an injected one (same points, overlapping frames), and which
    injected ones were found."""
    hit_det = [False] * len(detected)
    hit_inj = [False] * len(injected)
    for i, (pts, a, b, _size) in enumerate(detected):
        for j, ev in enumerate(injected):
            if tuple(sorted(pts)) == ev.points and a < ev.stop and ev.start < b:
                hit_det[i] = True
                hit_inj[j] = True
    return hit_det, hit_inj


def _detected(out: Motion, kind: str) -> list[tuple[tuple[int, ...], int, int, float]]:
    """Events of ``kind`` in ``out.report`` as ``(points, start, stop, size)`` in array frames;
    ``size`` is mm for spikes and frames for swaps (the units the targets are stated in)."""
    f0 = out.first_frame
    return [
        (
            tuple(e.point_indices),
            e.first_frame - f0,
            e.last_frame - f0 + 1,
            e.size_mm if kind == "spike" else float(e.last_frame - e.first_frame + 1),
        )
        for e in out.report.events
        if e.kind == kind
    ]


def _rmse(a: Array, b: Array) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2))) if a.size else float("nan")


def best_butterworth(noisy: Motion, truth: Motion) -> tuple[float, float]:
    """Lowest RMSE (mm) of a zero-lag Butterworth over cutoffs on a 0.5 Hz grid, and its cutoff."""
    x = noisy.to_matrix()
    t = truth.to_matrix()
    best = (float("inf"), 0.0)
    for fc in np.arange(1.0, 0.45 * noisy.frame_rate, 0.5):
        res = complete(x, method="butterworth", frame_rate=noisy.frame_rate, cutoff=float(fc))
        err = _rmse(res.matrix, t)
        if err < best[0]:
            best = (err, float(fc))
    return best


def noise_cases(take: Take, seed: int, levels: Sequence[float] = NOISE_MM) -> list[dict[str, Any]]:
    """One row per noise level and denoiser (plus the noisy input and the hindsight oracle)."""
    rows: list[dict[str, Any]] = []
    truth = take.motion
    for k, sigma in enumerate(levels):
        noisy = add_noise(truth, sigma, seed + 1000 * k)
        base = {"take": take.name, "regime": f"noise {sigma:g} mm", "sigma_mm": sigma}
        noisy_rmse = _rmse(noisy.positions, truth.positions)
        rows.append({**base, "method": "noisy input", "rmse_mm": noisy_rmse, "seconds": 0.0})
        bw, fc = best_butterworth(noisy, truth)
        rows.append({**base, "method": HINDSIGHT, "rmse_mm": bw, "cutoff_hz": fc, "seconds": 0.0})
        runs: list[tuple[str, str, dict[str, Any]]] = [(m, m, {}) for m in DENOISERS]
        runs += [(label, "auto", opts) for label, opts in ABLATIONS.items()]
        for method, name, opts in runs:
            t0 = time.perf_counter()
            out = denoise(noisy, method=name, **opts)
            sec = time.perf_counter() - t0
            err = _rmse(out.positions, truth.positions)
            rows.append(
                {
                    **base,
                    "method": method,
                    "rmse_mm": err,
                    "ratio_to_hindsight": err / bw,
                    "ratio_to_noisy": err / noisy_rmse,
                    "seconds": sec,
                }
            )
    return rows


def event_case(take: Take, kind: str, seed: int, n_events: int) -> dict[str, Any]:
    """Inject ``n_events`` spikes or swaps, run :func:`clean`, score detection and repair."""
    truth = take.motion
    noisy = add_noise(truth, 0.5, seed)  # real markers jitter; clean must not take it for spikes
    if kind == "spike":
        bad, injected = inject_spikes(noisy, n_events, seed)
        big = [e.size >= TARGET_SPIKE_MM for e in injected]
    elif kind == "swap":
        bad, injected = inject_swaps(noisy, n_events, seed)
        big = [e.size >= TARGET_SWAP_FRAMES for e in injected]
    else:
        raise InputError(f"unknown event kind {kind!r}")
    target = TARGET_SPIKE_MM if kind == "spike" else TARGET_SWAP_FRAMES
    # Events clean finds in the take before anything is injected are the take's own (the
    # bundled tennis serve has a one-frame label error, CMU joints have glitches): they are
    # reported, and neither true nor false positives of the injected ones.
    base = clean(noisy, fill=False)
    own = [
        Injected(
            e.kind,
            tuple(sorted(e.point_indices)),
            e.first_frame - bad.first_frame,
            e.last_frame - bad.first_frame + 1,
            0.0,
        )
        for e in base.report.events
    ]
    t0 = time.perf_counter()
    out = clean(bad, spikes=True, swaps=True)
    sec = time.perf_counter() - t0
    found = [*_detected(out, "spike"), *_detected(out, "swap")]
    found_kind = ["spike"] * len(_detected(out, "spike")) + ["swap"] * len(_detected(out, "swap"))
    is_own, _ = _match(found, own)
    det = [d for d, k, o in zip(found, found_kind, is_own, strict=True) if k == kind]
    _, hit_inj = _match(det, injected)
    scored = [d for d, o in zip(found, is_own, strict=True) if not o]
    hit_scored, _ = _match(scored, injected)
    big_scored = [h for d, h in zip(scored, hit_scored, strict=True) if d[3] >= target]
    # Repair is scored on the events of the target sizes (smaller ones may go undetected).
    sel = np.zeros(truth.missing.shape, dtype=bool)
    for ev, b in zip(injected, big, strict=True):
        if b:
            sel[ev.start : ev.stop, list(ev.points)] = True
    rep = _rmse(out.positions[sel], truth.positions[sel])
    # The reference knows every injected event (of any size) as a gap, as a perfect detector
    # would, and fills them all (no max_error; unlabelled trajectories too, as clean does). A
    # perfect detector removes the take's own spikes too (a real 82 mm one-frame glitch of
    # 135_02's RWRB beside an injected one): they are gaps of the reference as well, so that
    # both fill the same samples from the same data.
    every = np.zeros(truth.missing.shape, dtype=bool)
    for ev in [*injected, *(e for e in own if e.kind == "spike")]:
        every[ev.start : ev.stop, list(ev.points)] = True
    known = bad.replace(positions=np.where(every[:, :, None], np.nan, bad.positions))
    from ..fill import fill

    ref = fill(known, max_error=None, include_unlabelled=True)
    ref_rmse = _rmse(ref.positions[sel], truth.positions[sel])
    big_hits = [h for h, b in zip(hit_inj, big, strict=True) if b]
    nan = float("nan")
    return {
        "take": take.name,
        "regime": f"{kind}s",
        "n_injected": len(injected),
        "n_detected": len(scored),
        "n_own_events": len(own),
        "recall": float(np.mean(hit_inj)) if injected else nan,
        "precision": float(np.mean(hit_scored)) if scored else nan,
        "recall_target": float(np.mean(big_hits)) if big_hits else nan,
        "precision_target": float(np.mean(big_scored)) if big_scored else nan,
        "repaired_rmse_mm": rep,
        "known_gap_rmse_mm": ref_rmse,
        "ratio_to_known_gaps": rep / ref_rmse if ref_rmse > 0 else nan,
        "seconds": sec,
    }


def run_denoise_bench(
    data_dir: Path,
    *,
    n_cmu: int | None = 6,
    max_seconds: float = 20.0,
    seed: int = 0,
    n_spikes: int = 20,
    n_swaps: int = 6,
    regimes: Sequence[str] = ("noise", "spikes", "swaps"),
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Run the regimes on every take under ``data_dir``; rows and per-regime summaries."""
    if not data_dir.is_dir():
        raise InputError(
            f"{data_dir}: data folder not found (pass the folder holding cmu/ and c3d/)"
        )
    amcs, c3ds = find_takes(data_dir, n_cmu=n_cmu)
    paths = [*amcs, *c3ds]
    if not paths:
        raise InputError(f"{data_dir}: no CMU ASF/AMC or complete C3D takes found")
    noise_rows: list[dict[str, Any]] = []
    event_rows: list[dict[str, Any]] = []
    for i, path in enumerate(paths):
        take = load_take(path, max_seconds)
        if not np.isfinite(take.motion.positions).all():
            continue
        if progress is not None:
            progress(i, len(paths), take.name)
        if "noise" in regimes:
            noise_rows.extend(noise_cases(take, seed + i))
        if "spikes" in regimes:
            event_rows.append(event_case(take, "spike", seed + i, n_spikes))
        if "swaps" in regimes:
            event_rows.append(event_case(take, "swap", seed + i, n_swaps))
    return {"noise": noise_rows, "events": event_rows, "summary": summarize(noise_rows, event_rows)}


def summarize(noise_rows: list[dict[str, Any]], event_rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians per regime and method; the issue's targets checked."""
    out: dict[str, Any] = {"noise": [], "events": []}
    for regime in sorted({r["regime"] for r in noise_rows}):
        for method in ["noisy input", HINDSIGHT, *DENOISERS, *ABLATIONS]:
            rows = [r for r in noise_rows if r["regime"] == regime and r["method"] == method]
            if not rows:
                continue
            item = {
                "regime": regime,
                "method": method,
                "median_rmse_mm": float(np.median([r["rmse_mm"] for r in rows])),
                "n_cases": len(rows),
            }
            if "ratio_to_hindsight" in rows[0]:
                item["median_ratio_to_hindsight"] = float(
                    np.median([r["ratio_to_hindsight"] for r in rows])
                )
                item["worst_ratio_to_noisy"] = float(max(r["ratio_to_noisy"] for r in rows))
            out["noise"].append(item)
    auto = [r for r in noise_rows if r["method"] == "auto"]
    if auto:
        out["targets"] = {
            "auto_median_ratio_to_hindsight": float(
                np.median([r["ratio_to_hindsight"] for r in auto])
            ),
            "auto_below_noisy_every_case": all(r["ratio_to_noisy"] < 1 for r in auto),
            "auto_per_case": [
                {
                    "take": r["take"],
                    "regime": r["regime"],
                    "ratio_to_hindsight": r["ratio_to_hindsight"],
                    "ratio_to_noisy": r["ratio_to_noisy"],
                    "seconds": r["seconds"],
                }
                for r in auto
            ],
        }
    for regime in sorted({r["regime"] for r in event_rows}):
        rows = [r for r in event_rows if r["regime"] == regime]
        keys = (
            "precision",
            "recall",
            "precision_target",
            "recall_target",
            "ratio_to_known_gaps",
            "seconds",
        )
        out["events"].append(
            {
                "regime": regime,
                **{k: float(np.nanmedian([r[k] for r in rows])) for k in keys},
                "own_events": float(sum(r["n_own_events"] for r in rows)),
                "min_recall_target": float(np.nanmin([r["recall_target"] for r in rows])),
                "min_precision_target": float(np.nanmin([r["precision_target"] for r in rows])),
                "n_takes": len(rows),
            }
        )
    return out


def _f(x: float | None) -> str:
    return "" if x is None else f"{x:.3f}"


def to_markdown(result: dict[str, Any]) -> str:
    """Tables of :func:`run_denoise_bench`'s summary."""
    s = result["summary"]
    lines = [
        "| regime | method | median RMSE (mm) | median ratio to best Butterworth "
        "| worst ratio to noisy |",
        "|---|---|---|---|---|",
    ]
    for r in s["noise"]:
        lines.append(
            f"| {r['regime']} | {r['method']} | {r['median_rmse_mm']:.3f} | "
            f"{_f(r.get('median_ratio_to_hindsight'))} | {_f(r.get('worst_ratio_to_noisy'))} |"
        )
    if s["events"]:
        lines += [
            "",
            "| regime | precision | recall | precision (target sizes) | recall (target sizes) | "
            "min precision / recall (target) | repaired / known-gap RMSE (target) | take's own "
            "events | seconds |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in s["events"]:
            lines.append(
                f"| {r['regime']} | {_f(r['precision'])} | {_f(r['recall'])} | "
                f"{_f(r['precision_target'])} | {_f(r['recall_target'])} | "
                f"{_f(r['min_precision_target'])} / {_f(r['min_recall_target'])} | "
                f"{_f(r['ratio_to_known_gaps'])} | {r['own_events']:.0f} | {r['seconds']:.2f} |"
            )
    if "targets" in s:
        t = s["targets"]
        lines += [
            "",
            "auto: median ratio to the best Butterworth in hindsight "
            f"{t['auto_median_ratio_to_hindsight']:.3f}; below the noisy input in every case: "
            f"{t['auto_below_noisy_every_case']}",
        ]
        cases = t.get("auto_per_case", [])
        regimes = sorted({c["regime"] for c in cases}, key=lambda r: float(r.split()[1]))
        if cases:
            lines += [
                "",
                "| take | "
                + " | ".join(f"{r}: ratio to best BW / to noisy" for r in regimes)
                + " |",
                "|---|" + "---|" * len(regimes),
            ]
            for take in dict.fromkeys(c["take"] for c in cases):
                cells = []
                for r in regimes:
                    c = next((c for c in cases if c["take"] == take and c["regime"] == r), None)
                    cells.append(
                        ""
                        if c is None
                        else f"{c['ratio_to_hindsight']:.3f} / {c['ratio_to_noisy']:.3f}"
                    )
                lines.append(f"| {take} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = [
    "ABLATIONS",
    "Injected",
    "add_noise",
    "best_butterworth",
    "event_case",
    "inject_spikes",
    "inject_swaps",
    "noise_cases",
    "run_denoise_bench",
    "summarize",
    "to_markdown",
]
