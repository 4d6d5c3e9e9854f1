"""Scores of the bench rows: per case, per regime and method, and the checked claims."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...metrics import matrix_scores
from .config import (
    BASELINE,
    CHECK_AUTO_SECONDS,
    CHECK_HINDSIGHT_FRACTION,
    CHECK_PCHIP_RATIO,
    CHECK_SVT_SLOWDOWN,
    HINDSIGHT,
    HINDSIGHT_REGIMES,
    PAPER_E1_SHAPE,
    PCA_REGIMES,
    REAL_REGIME,
    REGIMES,
    SVT_PAPER,
)


def _score(
    truth: NDArray[np.float64], est: NDArray[np.float64], miss: NDArray[np.bool_]
) -> dict[str, float]:
    got = matrix_scores(truth, est, miss)  # the bench's matrices are in mm
    return {
        "rmse_mm": got["rmse"],
        "rmse_euclidean_mm": got["rmse_euclidean"],
        "coverage": got["coverage"],
    }


def _quantiles(values: list[float]) -> tuple[float, float, float]:
    v = np.asarray([x for x in values if np.isfinite(x)])
    if v.size == 0:
        return math.nan, math.nan, math.nan
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return float(med), float(q1), float(q3)


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per regime and method: median and IQR of RMSE (mm) and seconds, ratio to PCHIP."""
    base: dict[tuple[str, str, int], float] = {
        (r["take"], r["regime"], r["repeat"]): r["rmse_mm"] for r in rows if r["method"] == BASELINE
    }
    out = []
    keys = sorted({(r["regime"], r["method"]) for r in rows}, key=_summary_order)
    for regime, method in keys:
        mine = [r for r in rows if r["regime"] == regime and r["method"] == method]
        med, q1, q3 = _quantiles([r["rmse_mm"] for r in mine])
        smed, sq1, sq3 = _quantiles([r["seconds"] for r in mine])
        ratios = []
        for r in mine:
            b = base.get((r["take"], r["regime"], r["repeat"]), math.nan)
            if np.isfinite(b) and b > 0 and np.isfinite(r["rmse_mm"]):
                ratios.append(r["rmse_mm"] / b)
        rmed = _quantiles(ratios)[0] if ratios else math.nan
        out.append(
            {
                "regime": regime,
                "method": method,
                "n_cases": len(mine),
                "rmse_mm_median": med,
                "rmse_mm_q1": q1,
                "rmse_mm_q3": q3,
                "seconds_median": smed,
                "seconds_q1": sq1,
                "seconds_q3": sq3,
                "ratio_to_pchip": rmed,
                "coverage_min": float(min(r["coverage"] for r in mine)),
                "n_errors": sum(1 for r in mine if "error" in r),
                "n_unconverged": sum(1 for r in mine if r.get("converged") is False),
            }
        )
    return out


def _pairs(
    rows: list[dict[str, Any]], a: str, b: str, regimes: Sequence[str], key: str = "rmse_mm"
) -> list[tuple[float, float, str]]:
    """``(a's value, b's value, regime)`` for every case both methods scored (finite)."""
    look = {(r["take"], r["regime"], r["repeat"], r["method"]): r for r in rows}
    out = []
    for (take, regime, rep, method), ra in look.items():
        if method != a or regime not in regimes:
            continue
        rb = look.get((take, regime, rep, b))
        if rb is None:
            continue
        va, vb = float(ra[key]), float(rb[key])
        if np.isfinite(va) and np.isfinite(vb):
            out.append((va, vb, regime))
    return out


def _head_to_head(pairs: list[tuple[float, float, str]]) -> dict[str, Any]:
    """Wins of the first method (strictly lower value) and the median ratio first/second."""
    n = len(pairs)
    wins = sum(1 for va, vb, _ in pairs if va < vb)
    ratios = [va / vb for va, vb, _ in pairs if vb > 0]
    return {
        "n_cases": n,
        "wins": wins,
        "fraction": wins / n if n else math.nan,
        "median_ratio": float(np.median(ratios)) if ratios else math.nan,
    }


def _by_regime(pairs: list[tuple[float, float, str]]) -> dict[str, dict[str, Any]]:
    regimes = list(dict.fromkeys(p[2] for p in pairs))
    return {g: _head_to_head([p for p in pairs if p[2] == g]) for g in regimes}


def _holds(value: float, ok: bool) -> bool | None:
    return bool(ok) if np.isfinite(value) else None


def compute_checks(
    rows: list[dict[str, Any]], takes: list[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """The claims the docs make about the bench, checked case by case from its rows.

    Returns a dict with ``auto_vs_pchip_gaps`` (median over ``gaps`` cases of auto/PCHIP RMSE,
    bound <= :data:`CHECK_PCHIP_RATIO`), ``auto_vs_hindsight`` (cases of
    :data:`HINDSIGHT_REGIMES` where auto's RMSE is strictly below the best fixed rank in
    hindsight, bound >= :data:`CHECK_HINDSIGHT_FRACTION` of them), ``auto_vs_pca`` (median
    auto/pca ratio and auto's wins over :data:`PCA_REGIMES`) and ``random50_seconds`` (median
    seconds of auto and svt on ``random50``, their ratio, bound svt >=
    :data:`CHECK_SVT_SLOWDOWN` x slower). Each entry has ``holds`` (None when not measurable,
    e.g. a method was not run) and per-regime breakdowns where several regimes count.
    """
    gaps = _head_to_head(_pairs(rows, "auto", BASELINE, ["gaps"]))
    ratio = gaps["median_ratio"]
    gaps.update(bound=CHECK_PCHIP_RATIO, holds=_holds(ratio, ratio <= CHECK_PCHIP_RATIO))

    hs_pairs = _pairs(rows, "auto", HINDSIGHT, HINDSIGHT_REGIMES)
    hs = _head_to_head(hs_pairs)
    frac = hs["fraction"]
    hs.update(
        bound=CHECK_HINDSIGHT_FRACTION,
        holds=_holds(frac, frac >= CHECK_HINDSIGHT_FRACTION),
        by_regime=_by_regime(hs_pairs),
    )
    ranks = [int(r["rank"]) for r in rows if r["method"] == HINDSIGHT and "rank" in r]
    hs["best_ranks"] = {str(k): ranks.count(k) for k in sorted(set(ranks))}

    pca_pairs = _pairs(rows, "auto", "pca", PCA_REGIMES)
    pca_t = _head_to_head(pca_pairs)
    pca_t["by_regime"] = _by_regime(pca_pairs)

    def med_seconds(method: str) -> float:
        v = [r["seconds"] for r in rows if r["regime"] == "random50" and r["method"] == method]
        return float(np.median(v)) if v else math.nan

    paper_ran = any(r["method"] == SVT_PAPER for r in rows)

    def svt_timing(name: str) -> dict[str, Any]:
        sec_auto, sec_svt = med_seconds("auto"), med_seconds(name)
        slow = sec_svt / sec_auto if sec_auto > 0 else math.nan
        per_case = _pairs(rows, name, "auto", ["random50"], key="seconds")
        case_ratios = [a / b for a, b, _ in per_case if b > 0]
        svt_rows = [r for r in rows if r["regime"] == "random50" and r["method"] == name]
        iters = [int(r["n_iter"]) for r in svt_rows if "n_iter" in r]
        return {
            "method": name,
            "svt_median_s": sec_svt,
            "svt_over_auto": slow,
            "svt_over_auto_median_case": (
                float(np.median(case_ratios)) if case_ratios else math.nan
            ),
            "n_cases": len(per_case),
            "svt_converged": sum(1 for r in svt_rows if r.get("converged") is True),
            "svt_n_iter_median": float(np.median(iters)) if iters else math.nan,
            "svt_rmse_mm_median": float(np.median([r["rmse_mm"] for r in svt_rows]))
            if svt_rows
            else math.nan,
            # The claim is the paper's SVT's: in mm its tau diverges within ~40 iterations
            # (SVT_PAPER), so that row's time is reported, not judged.
            "holds": None
            if paper_ran and name != SVT_PAPER
            else _holds(slow, slow >= CHECK_SVT_SLOWDOWN),
        }

    shapes = [(3 * int(t["points"]), int(t["frames"])) for t in (takes or [])]
    svts = [svt_timing(n) for n in ("svt", SVT_PAPER) if any(r["method"] == n for r in rows)]
    main = svts[-1] if svts else svt_timing("svt")
    timing: dict[str, Any] = {
        "auto_median_s": med_seconds("auto"),
        **main,
        "svt_rows": svts,
        "bound_ratio": CHECK_SVT_SLOWDOWN,
        "auto_bound_s": CHECK_AUTO_SECONDS,
        "paper_shape": list(PAPER_E1_SHAPE),
        "median_shape": (
            [int(np.median([a for a, _ in shapes])), int(np.median([b for _, b in shapes]))]
            if shapes
            else None
        ),
    }
    return {
        "auto_vs_pchip_gaps": gaps,
        "auto_vs_hindsight": hs,
        "auto_vs_pca": pca_t,
        "random50_seconds": timing,
    }


def _summary_order(key: tuple[str, str]) -> tuple[int, str]:
    order = [*REGIMES, REAL_REGIME]
    return (order.index(key[0]) if key[0] in order else len(order), key[1])
