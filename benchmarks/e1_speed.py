"""Paper E1 on its own matrix (CMU 07_01, 93 x 316, ASF units, 50 % of entries missing):
seconds and MSE of auto, the faithful SVT with CCS's literal defaults (LAPACK and Gram routes)
and PCHIP, side by side in one run. Each method runs ``REPEATS`` times per seed (the SVTs,
seconds each, once); the table gives the median over all runs."""

from __future__ import annotations

import numpy as np

import rankfill
from rankfill import gaps
from rankfill.data import load_cmu_07_01

#: Runs per seed of the methods that take milliseconds (timings on a shared machine are noisy).
REPEATS = 5

RUNS = {
    "auto": ("auto", {}),
    "svt (CCS defaults, LAPACK SVD)": ("svt", {}),
    "svt (CCS defaults, Gram)": ("svt", {"svd": "gram"}),
    "pchip": ("pchip", {}),
}


def main(seeds: int = 5) -> None:
    truth = load_cmu_07_01().to_matrix()
    seconds: dict[str, list[float]] = {name: [] for name in RUNS}
    mse: dict[str, list[float]] = {name: [] for name in RUNS}
    for seed in range(seeds):
        miss = gaps.random_entries(truth.shape, 0.5, seed=seed)
        given = np.where(miss, np.nan, truth)
        for name, (method, params) in RUNS.items():
            for _ in range(1 if method == "svt" else REPEATS):
                res = rankfill.complete(given, ~miss, method=method, **params)
                seconds[name].append(res.seconds)
            mse[name].append(float(np.mean((res.matrix - truth)[miss] ** 2)))
    auto = float(np.median(seconds["auto"]))
    print(f"{'method':32s} {'median s':>9s} {'x auto':>7s} {'median MSE':>11s}")
    for name in RUNS:
        s = float(np.median(seconds[name]))
        print(f"{name:32s} {s:9.4f} {s / auto:7.1f} {np.median(mse[name]):11.5f}")


if __name__ == "__main__":
    main()
