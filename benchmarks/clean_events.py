"""Spike and swap repair over several seeds per take; ``clean`` on a long take (docs/denoise.md).

    python benchmarks/clean_events.py [--data ../shared/data] [--cmu 3] [--seconds 10]
        [--seeds 3] [--regimes spikes,swaps] [--long] [--json out.json]

For each take and seed, :func:`rankfill.experiments.denoise_bench.event_case` (0.5 mm of
noise, then 20 spikes of 10-100 mm lasting 1-5 frames, or 6 swaps of markers 20-150 mm apart
lasting 0.1-2 s): precision and recall at the target sizes (spikes >= 20 mm, swaps >= 5
frames) and the repaired samples' RMSE over that of the same samples filled as known gaps.
The table gives, per take and regime, the worst over seeds.

``--long`` times :func:`rankfill.clean` on a 40-marker, 10 000-frame take: numediart 85_02
(its first 40 of 41 markers) played forwards and backwards until 10 000 frames, 0.5 mm of
noise, 100 spikes and 20 swaps injected; the time of each stage and of the whole call, and
what was found. ``_cpu_s`` is the process's CPU time (all threads), steadier than the wall
time on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rankfill import read
from rankfill.clean import clean, detect_spikes, detect_swaps
from rankfill.experiments.bench import find_takes, load_take
from rankfill.experiments.denoise_bench import add_noise, event_case, inject_spikes, inject_swaps

LONG_TAKE = "c3d/numediart_mocaprecovery/85_02.c3d"


def seeds_table(
    data: Path, n_cmu: int, seconds: float, n_seeds: int, regimes: list[str]
) -> list[dict[str, Any]]:
    """One row per take, regime and seed (the seed of take ``i``'s ``s``-th run: ``i + 100 s``)."""
    amcs, c3ds = find_takes(data, n_cmu=n_cmu)
    rows = []
    for i, path in enumerate([*amcs, *c3ds]):
        take = load_take(path, seconds)
        if not np.isfinite(take.motion.positions).all():
            continue
        print(f"[{i + 1}] {take.name}", file=sys.stderr, flush=True)
        for s in range(n_seeds):
            for regime in regimes:
                kind, n = ("spike", 20) if regime == "spikes" else ("swap", 6)
                rows.append({**event_case(take, kind, i + 100 * s, n), "seed": i + 100 * s})
    return rows


def long_take(data: Path, n_frames: int = 10_000, n_points: int = 40) -> dict[str, Any]:
    """:func:`clean` on 85_02 (its first ``n_points`` markers) played forwards and backwards
    to ``n_frames`` frames."""
    motion = read(data / LONG_TAKE).to_units("mm")
    pos = motion.positions
    pos = pos[: int(np.flatnonzero(np.isfinite(pos).all(axis=(1, 2)))[-1]) + 1]
    loop = np.concatenate([pos, pos[::-1]])
    reps = -(-n_frames // loop.shape[0])
    long = motion.replace(
        positions=np.concatenate([loop] * reps)[:n_frames, :n_points],
        point_names=motion.point_names[:n_points],
        filled=None,
    )
    noisy = add_noise(long, 0.5, 0)
    bad, spikes = inject_spikes(noisy, 100, 1)
    bad, swaps = inject_swaps(bad, 20, 2)
    out: dict[str, Any] = {
        "n_points": bad.n_points,
        "n_frames": bad.n_frames,
        "missing_samples": int(bad.missing.sum()),
    }
    t0, c0 = time.perf_counter(), time.process_time()
    found = detect_swaps(bad)
    out["detect_swaps_s"] = time.perf_counter() - t0
    out["detect_swaps_cpu_s"] = time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    mask = detect_spikes(bad)
    out["detect_spikes_s"] = time.perf_counter() - t0
    out["detect_spikes_cpu_s"] = time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    res = clean(bad)
    out["clean_s"] = time.perf_counter() - t0
    out["clean_cpu_s"] = time.process_time() - c0
    rep = res.report
    got_sw = {(a, b, s, t) for a, b, s, t, _ in found}
    out["swaps_injected"] = len(swaps)
    out["swaps_found_exactly"] = sum((*e.points, e.start, e.stop) in got_sw for e in swaps)
    out["swaps_reported"] = rep.n_swaps
    out["spikes_injected"] = len(spikes)
    out["spikes_found"] = sum(bool(mask[e.start : e.stop, e.points[0]].all()) for e in spikes)
    out["spikes_reported"] = rep.n_spikes
    err = np.sqrt(np.nanmean((res.positions - long.positions) ** 2))
    out["rmse_to_truth_mm"] = float(err)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data"))
    ap.add_argument("--cmu", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--regimes", default="spikes,swaps")
    ap.add_argument("--long", action="store_true", help="only time clean on the long take")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.long:
        result: Any = long_take(args.data)
        for k, v in result.items():
            print(f"{k}: {v:.2f}" if isinstance(v, float) else f"{k}: {v}")
    else:
        result = seeds_table(args.data, args.cmu, args.seconds, args.seeds, args.regimes.split(","))
        print(
            "| take | regime | min precision | min recall | max repaired / known-gap RMSE "
            "| median ratio | max seconds |\n|---|---|---|---|---|---|---|"
        )
        keys = sorted({(r["take"], r["regime"]) for r in result}, key=lambda k: (k[1], k[0]))
        for take, regime in keys:
            rs = [r for r in result if r["take"] == take and r["regime"] == regime]
            ratio = [r["ratio_to_known_gaps"] for r in rs]
            print(
                f"| {take} | {regime} | {np.nanmin([r['precision_target'] for r in rs]):.3f} | "
                f"{np.nanmin([r['recall_target'] for r in rs]):.3f} | {np.nanmax(ratio):.3f} | "
                f"{np.nanmedian(ratio):.3f} | {max(r['seconds'] for r in rs):.2f} |"
            )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
