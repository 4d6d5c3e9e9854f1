"""Long gaps filled with and without a motion-library prior, leave one subject out, on the
shared CMU ASF/AMC takes.

    python benchmarks/prior_gaps.py [DATA] [--joints 1|5] [--seconds 2.0] [--seed 0]

For each subject a prior is built from the other subjects' takes. In each take, gaps of
``--seconds`` are cut at random frames in the joints below: one joint per fill (``--joints 1``)
or all five in one fill (``--joints 5``, their gaps overlapping at random). Each is filled by
``rankfill.fill(max_error=None)`` without and with the prior; the table gives the RMSE of the
cut samples (Euclidean, mm), split by whether the fill without the prior could predict the
gap's error (a gap too long for any hidden run to fit in its take has no prediction).
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import rankfill
from rankfill.experiments import animation as A
from rankfill.prior import Prior

JOINTS = ("lhumerus", "rfemur", "rtibia", "lradius", "head")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="../shared/data")
    ap.add_argument("--joints", type=int, choices=(1, 5), default=1)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    lib = A.load_cmu(Path(args.data) / "cmu" / "asf_amc")
    rng = np.random.default_rng(args.seed)
    rows: list[tuple[str, float, float, bool, bool]] = []
    cpu = [0.0, 0.0]
    for subject in lib:
        prior = Prior.build([m for s, ms in lib.items() if s != subject for m in ms])
        for m in lib[subject]:
            n = int(args.seconds * m.frame_rate)
            if m.n_frames < n + 40:
                continue
            groups = [list(JOINTS)] if args.joints == 5 else [[j] for j in JOINTS]
            for names in groups:
                gapped = m.copy()
                cut = []
                for name in names:
                    i = m.point_names.index(name)
                    a = int(rng.integers(20, m.n_frames - n - 20))
                    gapped.positions[a : a + n, i] = np.nan
                    cut.append((name, i, a, a + n))
                t = time.process_time()
                plain = rankfill.fill(gapped, max_error=None)
                cpu[0] += time.process_time() - t
                t = time.process_time()
                with_prior = rankfill.fill(gapped, max_error=None, prior=prior)
                cpu[1] += time.process_time() - t
                for name, i, a, b in cut:

                    def rmse(
                        out: rankfill.Motion,
                        truth: rankfill.Motion = m,
                        i: int = i,
                        a: int = a,
                        b: int = b,
                    ) -> float:
                        d = out.positions[a:b, i] - truth.positions[a:b, i]
                        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))) * A._mm(truth))

                    def gap(out: rankfill.Motion, i: int = i, a: int = a) -> object:
                        return next(
                            g
                            for g in out.fill_report.gaps
                            if g.point_index == i and g.start <= a and a < g.stop
                        )

                    rows.append(
                        (
                            name,
                            rmse(plain),
                            rmse(with_prior),
                            getattr(gap(with_prior), "method", "") == "prior",
                            getattr(gap(plain), "predicted_rmse_mm", None) is None,
                        )
                    )
    f = np.array([r[1] for r in rows])
    p = np.array([r[2] for r in rows])
    chosen = np.array([r[3] for r in rows])
    blind = np.array([r[4] for r in rows])
    print(
        f"{args.joints} joint(s) per fill, gaps of {args.seconds:g} s, {len(rows)} gaps; CPU of the"
        f" fills {cpu[0]:.0f} s without the prior, {cpu[1]:.0f} s with it"
    )
    print(
        "| gaps | n | without prior: mean / median mm | with prior: mean / median mm |"
        " prior chosen | better | worse | worst ratio |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for label, sel in (
        ("all", np.ones(len(rows), dtype=bool)),
        ("no prediction without the prior", blind),
        ("predicted", ~blind),
        *((f"`{j}`", np.array([r[0] == j for r in rows])) for j in JOINTS),
    ):
        if not sel.any():
            continue
        fs, ps = f[sel], p[sel]
        print(
            f"| {label} | {sel.sum()} | {fs.mean():.1f} / {np.median(fs):.1f} |"
            f" {ps.mean():.1f} / {np.median(ps):.1f} | {chosen[sel].sum()} |"
            f" {(ps < 0.999 * fs).sum()} | {(ps > 1.001 * fs).sum()} | {(ps / fs).max():.2f} |"
        )


if __name__ == "__main__":
    main()
