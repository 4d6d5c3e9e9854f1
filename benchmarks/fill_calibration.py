"""Is ``rankfill.fill``'s predicted error per gap calibrated, and do its constraints help?

On shared CMU ASF/AMC takes (one per subject, in mm) and complete C3D takes, cropped to
``--seconds``: 5 markers x 2 gaps of 0.2-1.0 s inside the take plus one gap of 0.1-0.5 s at
its start or end, ``--seeds`` seeds. Each case is filled by ``rankfill.fill`` with
``max_error=None`` (everything filled) and by ``complete(method="auto", per_gap=False)`` on
the matrix (the validated average of the models alone: ``complete(method="auto")`` on a
motion's matrix is ``fill`` itself since the ninth round); the actual RMS Euclidean error of
every gap is compared with its ``predicted_rmse_mm``.

    python benchmarks/fill_calibration.py [DATA] [--seconds 10] [--seeds 1] [--subjects 8]
        [--constraints auto,none] [--no-skeleton]

Prints one row per case, then: Spearman(predicted, actual) over all gaps, the share of gaps
whose actual error lies within 0.5-2x of the prediction, and per constraints mode the median
ratio of fill's case RMSE to the validated average's ("auto" in the table).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

import rankfill
from rankfill import gaps

C3D = [
    "c3d/numediart_mocaprecovery/85_02.c3d",
    "c3d/numediart_mocaprecovery/135_02.c3d",
    "c3d/numediart_mocaprecovery/HDM_mm_01-02_03_120.c3d",
    "c3d/btkdata/c3d.org_sample13_golfswing.c3d",
    "c3d/kineticstoolkit/kinematics_tennis_serve.c3d",
    "c3d/cmu_mocap_data_utilities/05_13.c3d",
]


DUMP = None


def takes(data: Path, n_subjects: int, seconds: float) -> list[tuple[str, rankfill.Motion]]:
    """(name, complete motion in mm) for CMU subjects and the complete C3D takes."""
    out = []
    subs = sorted(p for p in (data / "cmu" / "asf_amc").iterdir() if p.is_dir())
    for sub in subs[:n_subjects]:
        amcs = sorted(sub.glob("*.amc"))
        if amcs and list(sub.glob("*.asf")):
            out.append((amcs[0].stem, rankfill.read(amcs[0]).to_units("mm")))
    for rel in C3D:
        if (data / rel).exists():
            m = rankfill.read(data / rel).to_units("mm")
            full = ~m.missing.any(axis=0)
            m = m.replace(
                positions=m.positions[:, full],
                point_names=[n for n, f in zip(m.point_names, full, strict=True) if f],
                skeleton=None,
                filled=None,
            )
            if m.n_points > 60:  # a dense set: the first 60 markers
                m = m.replace(
                    positions=m.positions[:, :60], point_names=m.point_names[:60], filled=None
                )
            out.append((Path(rel).stem, m))
    cropped = []
    for name, m in out:
        n = min(m.n_frames, int(seconds * m.frame_rate))
        m = m.select_frames(0, n)
        if not m.missing.any():
            cropped.append((name, m.replace(source=None, source_path=None)))
    return cropped


def case_mask(
    m: rankfill.Motion, seed: int, length_s: tuple[float, float] = (0.2, 1.0)
) -> np.ndarray:
    miss = gaps.marker_gaps(
        m.n_frames, m.n_points, frame_rate=m.frame_rate, length_s=length_s, seed=seed
    )
    rng = np.random.default_rng(seed + 1000)
    p = int(rng.choice(np.flatnonzero(~miss.any(axis=0))))
    ell = int(rng.integers(int(0.1 * m.frame_rate), int(0.5 * m.frame_rate) + 1))
    if rng.random() < 0.5:
        miss[:ell, p] = True
    else:
        miss[-ell:, p] = True
    return miss


def gap_errors(est: np.ndarray, truth: np.ndarray, report: list) -> list[tuple[float, float, str]]:
    """(predicted, actual, kind) per gap; a gap without a prediction has ``nan`` predicted."""
    rows = []
    for g in report:
        p = g.point_index
        d = est[g.start : g.stop, p] - truth[g.start : g.stop, p]
        actual = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
        pred = np.nan if g.predicted_rmse_mm is None else g.predicted_rmse_mm
        rows.append((pred, actual, g.kind))
        if DUMP is not None:
            print(
                json.dumps(
                    {
                        "pred": g.predicted_rmse_mm,
                        "actual": actual,
                        "kind": g.kind,
                        "frames": g.stop - g.start,
                        "method": g.method,
                        "check_frames": g.check_frames,
                        "checks": g.checks_mm,
                    }
                ),
                file=DUMP,
            )
    return rows


def rmse(est: np.ndarray, truth: np.ndarray, miss: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((est - truth) ** 2, axis=2)[miss])))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="../shared/data")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--subjects", type=int, default=8)
    ap.add_argument("--constraints", default="auto,none")
    ap.add_argument("--no-skeleton", action="store_true")
    ap.add_argument("--rounds", type=int, default=None, help="validation_rounds of fill")
    ap.add_argument("--dump", default=None, help="write one JSON line per gap to this file")
    ap.add_argument(
        "--gap-seconds",
        default="0.2,1.0",
        help="range of the interior gaps' lengths, e.g. 1.5,3 for gaps longer than most of "
        "the take's observed stretches",
    )
    args = ap.parse_args()
    global DUMP
    DUMP = open(args.dump, "w") if args.dump else None
    extra = {} if args.rounds is None else {"validation_rounds": args.rounds}
    modes = args.constraints.split(",")
    lo_s, hi_s = (float(v) for v in args.gap_seconds.split(","))
    length_s = (lo_s, hi_s)
    pairs: list[tuple[float, float, str]] = []
    ratios: dict[str, list[float]] = {m: [] for m in modes}
    print(f"{'case':28s} {'auto mm':>8s} " + " ".join(f"{'fill/' + m:>12s}" for m in modes))
    for name, truth in takes(Path(args.data), args.subjects, args.seconds):
        if args.no_skeleton:
            truth = truth.replace(skeleton=None)
        for seed in range(1, args.seeds + 1):
            try:
                miss = case_mask(truth, seed, length_s)
            except rankfill.RankfillError:
                continue
            gapped = gaps.apply_mask(truth, miss)
            x = gapped.to_matrix()
            res = rankfill.complete(x, np.isfinite(x), method="auto", per_gap=False)
            auto = rankfill.Motion.from_matrix(res.matrix, gapped).positions
            a = rmse(auto, truth.positions, miss)
            cells = []
            for mode in modes:
                t0 = time.perf_counter()
                out = rankfill.fill(
                    gapped,
                    max_error=None,
                    max_edge_gap=None,
                    include_unlabelled=True,
                    constraints=mode,
                    **extra,
                )
                sec = time.perf_counter() - t0
                f = rmse(out.positions, truth.positions, miss)
                ratios[mode].append(f / a)
                cells.append(f"{f / a:7.3f} {sec:4.1f}s")
                if mode == modes[0]:
                    pairs += gap_errors(out.positions, truth.positions, out.fill_report.gaps)
            print(f"{name + ' s' + str(seed):28s} {a:8.2f} " + " ".join(cells), flush=True)
    pred = np.array([p for p, _, _ in pairs])
    act = np.array([a for _, a, _ in pairs])
    none = ~np.isfinite(pred)
    if none.any():
        print(
            f"\ngaps without a prediction: {none.sum()} of {pred.size} "
            f"(actual RMSE median {np.median(act[none]):.2f} mm, max {act[none].max():.2f} mm); "
            "the figures below are over the others"
        )
    pairs = [row for row, n in zip(pairs, none, strict=True) if not n]
    pred, act = pred[~none], act[~none]
    within = (act >= 0.5 * pred) & (act <= 2.0 * pred)
    rho = spearmanr(pred, act).statistic
    print(
        f"\ngaps: {pred.size}; Spearman(predicted, actual) = {rho:.3f}; "
        f"actual within 0.5-2x of predicted: {within.mean():.1%}; "
        f"median actual/predicted = {np.median(act / pred):.2f}"
    )
    for kind in ("interior", "start", "end"):
        k = np.array([kk == kind for _, _, kk in pairs])
        if k.any():
            print(
                f"  {kind:8s}: {k.sum():3d} gaps, within 0.5-2x {within[k].mean():.1%}, "
                f"median actual/predicted {np.median(act[k] / pred[k]):.2f}"
            )
    for mode in modes:
        r = np.array(ratios[mode])
        print(
            f"constraints={mode}: median fill/auto {np.median(r):.3f}, worst {r.max():.3f}, "
            f"fill better on {(r < 1).mean():.0%} of {r.size} cases"
        )


if __name__ == "__main__":
    main()
