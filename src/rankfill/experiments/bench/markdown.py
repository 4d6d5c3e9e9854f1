"""The benchmark as markdown: one table per regime, then the checked claims."""

from __future__ import annotations

from typing import Any

import numpy as np

from .config import (
    HINDSIGHT_RANKS,
    HINDSIGHT_REGIMES,
    PCA_REGIMES,
    REAL_REGIME,
    REGIMES,
    SVT_PAPER,
    VARIANTS,
)


def _yes(holds: bool | None) -> str:
    return "—" if holds is None else ("**yes**" if holds else "**no**")


def _wins(t: dict[str, Any]) -> str:
    if not t["n_cases"]:
        return "—"
    return f"{t['wins']}/{t['n_cases']} ({t['fraction']:.0%})"


def checks_markdown(checks: dict[str, Any]) -> str:
    """The ``Checks`` section: one row per claim, with the measured value and whether it holds."""
    g = checks["auto_vs_pchip_gaps"]
    h = checks["auto_vs_hindsight"]
    p = checks["auto_vs_pca"]
    t = checks["random50_seconds"]
    hs_regimes = "; ".join(f"{k} {_wins(v)}" for k, v in h["by_regime"].items())
    pca_regimes = "; ".join(
        f"{k} {_wins(v)}, × {_fmt(v['median_ratio'])}" for k, v in p["by_regime"].items()
    )
    shape = t["median_shape"]
    size = f"{shape[0]} x {shape[1]}" if shape else "—"
    ps = t["paper_shape"]
    lines = [
        "### Checks",
        "",
        "| claim | measured | bound | holds |",
        "|---|---|---|---|",
        f"| `gaps`: median over cases of auto RMSE / PCHIP RMSE | {_fmt(g['median_ratio'])} "
        f"({g['n_cases']} cases) | ≤ {g['bound']:g} | {_yes(g['holds'])} |",
        f"| {', '.join(f'`{r}`' for r in HINDSIGHT_REGIMES)}: cases where auto beats the best "
        f"fixed rank in hindsight | {_wins(h)} ({hs_regimes or '—'}); median auto / oracle "
        f"{_fmt(h['median_ratio'])} | ≥ {h['bound']:.0%} of cases | {_yes(h['holds'])} |",
        f"| {', '.join(f'`{r}`' for r in PCA_REGIMES)}: auto vs `pca` (Gløersen-Federolf) | "
        f"auto wins {_wins(p)}, median auto / pca {_fmt(p['median_ratio'])} "
        f"({pca_regimes or '—'}) | report | — |",
        *(
            f"| `random50`: median seconds, `{v['method']}` / auto (same run) | "
            f"{_fmt(v['svt_median_s'], 3)} s vs {_fmt(t['auto_median_s'], 3)} s: "
            f"{_fmt(v['svt_over_auto'])}x (median per case "
            f"{_fmt(v['svt_over_auto_median_case'])}x; converged in "
            f"{v['svt_converged']}/{v['n_cases']} cases, median "
            f"{_fmt(v['svt_n_iter_median'])} iterations, RMSE {_fmt(v['svt_rmse_mm_median'])} mm)"
            f" | {_svt_bound(v, t['bound_ratio'])} | {_yes(v['holds'])} |"
            for v in t["svt_rows"]
        ),
        f"| `random50`: auto median seconds | {_fmt(t['auto_median_s'], 3)} s on matrices of "
        f"median {size} (rows x frames) | ≤ {t['auto_bound_s'] * 1000:g} ms on the paper's "
        f"{ps[0]} x {ps[1]} 07_01 | not comparable: the bench's crops are bigger |",
        "",
        f"The oracle runs `lowrank` at ranks {', '.join(map(str, HINDSIGHT_RANKS))} (capped by "
        "the matrix size) and keeps each case's lowest RMSE, which needs the truth; best ranks "
        f"chosen: {', '.join(f'{k}: {v}' for k, v in h['best_ranks'].items()) or '—'}. "
        "*Beats* means a strictly lower RMSE on the same case.",
    ]
    return "\n".join(lines) + "\n"


def _svt_bound(row: dict[str, Any], bound: float) -> str:
    if row["holds"] is None and row["method"] != SVT_PAPER:
        return "report: CCS's tau is not scale-free and diverges in mm (the bound is the paper's)"
    return f"≥ {bound:g}x"


def _fmt(x: float, digits: int = 3) -> str:
    if not np.isfinite(x):
        return "—"
    return f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:.0f}"


def _iqr(q1: float, q3: float) -> str:
    return "—" if not np.isfinite(q1) else f"{_fmt(q1)}–{_fmt(q3)}"


def to_markdown(result: dict[str, Any]) -> str:
    """The benchmark tables as markdown: one table per regime, methods sorted by RMSE."""
    s = result["settings"]
    lines = [
        "| regime | method | RMSE mm (median) | IQR | × PCHIP | seconds (median) | IQR s "
        "| cases | coverage |",
        "|---|---|---:|---|---:|---:|---|---:|---:|",
    ]
    by_regime: dict[str, list[dict[str, Any]]] = {}
    for row in result["summary"]:
        by_regime.setdefault(row["regime"], []).append(row)
    for regime, items in by_regime.items():
        items.sort(key=lambda r: (not np.isfinite(r["rmse_mm_median"]), r["rmse_mm_median"]))
        for r in items:
            lines.append(
                f"| {regime} | {r['method']} | {_fmt(r['rmse_mm_median'])} | "
                f"{_iqr(r['rmse_mm_q1'], r['rmse_mm_q3'])} | {_fmt(r['ratio_to_pchip'])} | "
                f"{_fmt(r['seconds_median'], 2)} | {_fmt(r['seconds_q1'], 2)}–"
                f"{_fmt(r['seconds_q3'], 2)} | {r['n_cases']} | {r['coverage_min']:.0%} |"
            )
    desc = [f"- `{k}`: {v[0]}" for k, v in REGIMES.items() if k in s["regimes"]]
    desc.append(f"- `{REAL_REGIME}`: Kinetics Toolkit tennis serve, real blanked marker vs truth")
    for m, regs in s.get("method_regimes", {}).items():
        if m in result["methods"]:
            desc.append(
                f"- `{m}` runs only in {', '.join(f'`{r}`' for r in regs)} (slow; "
                "`random50` is the paper's experiment)"
            )
    for v in s.get("variants", []):
        method, factor, regs = VARIANTS[v]
        desc.append(
            f"- `{v}`: `{method}` on the matrix in ASF length units (the paper's 07_01 units, "
            f"x {factor:.4g} per mm; SVT's default threshold is not scale-free), errors back "
            f"in mm; in {', '.join(f'`{r}`' for r in regs)}"
        )
    takes = ", ".join(t["take"] for t in result["takes"])
    head = [
        f"Takes ({len(result['takes'])}): {takes}. Cropped to {s['max_seconds']:g} s, "
        f"{s['repeats']} repeat(s) per take and regime, seed {s['seed']}, "
        f"{'quick' if s['quick'] else 'full'} run, {s['wall_seconds']:.0f} s wall.",
        "",
        "RMSE per coordinate over the removed entries, in mm; `× PCHIP` is the median over cases "
        "of the ratio to PCHIP's RMSE on the same case; `—` where a method left removed entries "
        "unfilled (coverage < 100%).",
        "",
        *desc,
        "",
    ]
    seen: dict[tuple[str, str, str], int] = {}
    for sk in result.get("skipped", []):
        key = (sk["regime"], sk["take"], sk["reason"])
        seen[key] = seen.get(key, 0) + 1
    for (regime, take, reason), n in seen.items():
        times = f" ({n} repeats)" if n > 1 else ""
        head.insert(-1, f"- skipped `{regime}` on {take}{times}: {reason}")
    text = "\n".join([*head, *lines]) + "\n"
    if "checks" in result:
        text += "\n" + checks_markdown(result["checks"])
    return text
