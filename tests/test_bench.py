"""The benchmark on a tiny subset of the real data (the full run is `rankfill bench`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill.errors import InputError
from rankfill.experiments import bench


def test_run_bench_reduced(shared_data: Path, tmp_path: Path) -> None:
    meths = ["linear", "pchip", "pca", "lowrank", "auto"]
    res = bench.run_bench(
        shared_data, methods=meths, out_dir=tmp_path, n_cmu=1,
        c3d=("numediart_mocaprecovery/85_02.c3d",), repeats=1, max_seconds=3.0, seed=1,
    )  # fmt: skip
    assert [t["take"] for t in res["takes"]][1] == "85_02"
    assert res["takes"][0]["take"].startswith("cmu_")
    assert all(t["frames"] <= 360 for t in res["takes"])  # cropped to 3 s at 120 Hz
    cases = {(r["take"], r["regime"]) for r in res["rows"] if r["regime"] != "tennis_real"}
    assert len(cases) == 2 * len(bench.REGIMES) - len(res["skipped"])
    # The oracle only in the per-point regimes; the methods everywhere.
    per_case = {
        c: {r["method"] for r in res["rows"] if (r["take"], r["regime"]) == c} for c in cases
    }
    for (_, regime), got in per_case.items():
        want = set(meths)
        if regime in bench.HINDSIGHT_REGIMES:
            want.add(bench.HINDSIGHT)
        assert got == want, regime
    real = {r["method"]: r["rmse_mm"] for r in res["rows"] if r["regime"] == "tennis_real"}
    assert set(real) == set(meths)
    by = {(r["regime"], r["method"]): r for r in res["summary"]}
    assert by[("gaps", "pchip")]["ratio_to_pchip"] == pytest.approx(1.0)
    # Interpolation cannot fill a marker that is never observed: unscored, coverage 0.
    wm = by[("whole_marker", "pchip")]
    assert np.isnan(wm["rmse_mm_median"]) and wm["coverage_min"] == 0.0
    # PCA exploits the other markers: far better than PCHIP on long gaps in the real pair.
    assert real["pca"] < 0.5 * real["pchip"]
    assert all(np.isfinite(r["seconds"]) for r in res["rows"])

    # The oracle: the minimum over its ranks, never worse than lowrank's default rank 8.
    look = {(r["take"], r["regime"], r["method"]): r for r in res["rows"]}
    oracle = [r for r in res["rows"] if r["method"] == bench.HINDSIGHT]
    assert len(oracle) == sum(1 for c in cases if c[1] in bench.HINDSIGHT_REGIMES) > 0
    for r in oracle:
        by_rank = r["rmse_by_rank"]
        assert [int(k) for k in by_rank] == list(bench.HINDSIGHT_RANKS[: len(by_rank)])
        assert r["rmse_mm"] == min(by_rank.values()) == by_rank[str(r["rank"])]
        assert r["rmse_mm"] <= look[(r["take"], r["regime"], "lowrank")]["rmse_mm"]

    # The checks, recomputed here from the rows.
    t = res["checks"]
    auto_pp = [look[(r["take"], r["regime"], "auto")]["rmse_mm"] for r in oracle]
    wins = sum(a < r["rmse_mm"] for a, r in zip(auto_pp, oracle, strict=True))
    hs = t["auto_vs_hindsight"]
    assert (hs["wins"], hs["n_cases"]) == (wins, len(oracle))
    assert hs["holds"] == (wins / len(oracle) >= 0.5)
    gaps = [(r["take"], "gaps") for r in oracle if r["regime"] == "gaps"]
    ratio = np.median(
        [look[(*c, "auto")]["rmse_mm"] / look[(*c, "pchip")]["rmse_mm"] for c in gaps]
    )
    assert t["auto_vs_pchip_gaps"]["median_ratio"] == pytest.approx(ratio)
    assert t["auto_vs_pca"]["n_cases"] == len(oracle) + 1  # + the tennis pair
    assert t["random50_seconds"]["holds"] is None  # svt did not run
    md = res["markdown"]
    assert "### Checks" in md and f"| gaps | {bench.HINDSIGHT} |" in md
    assert f"{wins}/{len(oracle)}" in md

    for name in ("benchmark.md", "benchmark.json", "benchmark.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "benchmark.png").read_bytes()[:4] == b"\x89PNG"
    assert "| gaps | pca |" in md
    loaded = json.loads((tmp_path / "benchmark.json").read_text())
    assert len(loaded["rows"]) == len(res["rows"])
    assert loaded["checks"]["auto_vs_hindsight"]["wins"] == wins
    # Seeded: the same call gives the same errors; method_regimes={} lifts the restriction.
    again = bench.run_bench(
        shared_data, methods=["pchip", "svt"], n_cmu=1, c3d=(), repeats=1, max_seconds=3.0,
        seed=1, real_pair=False, regimes=["gaps"], method_regimes={}, hindsight=False,
    )  # fmt: skip
    assert [r["method"] for r in again["rows"]] == ["pchip", "svt"]
    assert again["rows"][0]["rmse_mm"] == pytest.approx(
        look[(gaps[0][0], "gaps", "pchip")]["rmse_mm"]
    )
    assert again["checks"]["auto_vs_hindsight"]["holds"] is None  # not measurable here


def test_hindsight_oracle(shared_data: Path) -> None:
    amcs, _ = bench.find_takes(shared_data, n_cmu=1, c3d=())
    take = bench.load_take(amcs[0], 2.0)
    truth = take.motion.to_matrix()
    miss = bench.regime_mask(take, "gaps", 3)
    given = np.where(miss, np.nan, truth)
    out = bench.best_rank_in_hindsight(truth, given, miss, ranks=(1, 3, 6))
    errs = {}
    for r in (1, 3, 6):
        res = rankfill.complete(given, np.isfinite(given), method="lowrank", rank=r)
        errs[r] = float(np.sqrt(np.mean((res.matrix[miss] - truth[miss]) ** 2)))
    best = min(errs, key=errs.__getitem__)
    assert out["rank"] == best and out["rmse_mm"] == pytest.approx(errs[best])
    assert out["rmse_by_rank"] == pytest.approx({str(r): e for r, e in errs.items()})
    # Capped by the matrix size, duplicates dropped.
    assert bench.hindsight_ranks((9, 500)) == [1, 2, 3, 4, 6, 8]
    assert bench.hindsight_ranks((93, 2400)) == list(bench.HINDSIGHT_RANKS)


def test_bench_input_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        bench.run_bench(tmp_path / "nope")
    with pytest.raises(InputError, match="needs its data folder"):
        bench.run_bench(None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="no CMU"):
        bench.run_bench(tmp_path, methods=["pchip"])
    with pytest.raises(InputError, match="unknown method"):
        bench.bench_methods(["pchip", "nope"])
    assert "svt-box" not in bench.bench_methods()
    with pytest.raises(InputError, match="'butterworth' is a denoiser"):
        bench.bench_methods(["pchip", "butterworth"])  # it fills nothing: every error NaN


def test_bench_json_is_strict_json(tmp_path: Path) -> None:
    # Methods not measured in a regime (or a take too short for one) have no error: null in the
    # JSON, not the bare NaN that jq and JSON.parse refuse.
    from rankfill.cli import app

    sub = tmp_path / "cmu" / "asf_amc" / "07"
    sub.mkdir(parents=True)
    for f in (rankfill.data.CMU_07_ASF, rankfill.data.CMU_07_01_AMC):
        (sub / f.name).write_bytes(f.read_bytes())
    res = CliRunner().invoke(
        app, ["bench", "--data", str(tmp_path), "--quick", "--methods", "pchip,linear", "--json"]
    )
    assert res.exit_code == 0, res.output

    def refuse(token: str) -> None:
        raise ValueError(token)

    payload = json.loads(res.stdout, parse_constant=refuse)
    assert payload["checks"]["auto_vs_pchip_gaps"]["median_ratio"] is None  # auto not run


def test_bench_cli(shared_data: Path, tmp_path: Path) -> None:
    from rankfill.cli import app

    # A data folder holding one CMU subject and one C3D take (links to the shared data).
    data = tmp_path / "data"
    sub = sorted((shared_data / "cmu" / "asf_amc").iterdir())[0]
    (data / "cmu" / "asf_amc").mkdir(parents=True)
    (data / "cmu" / "asf_amc" / sub.name).symlink_to(sub, target_is_directory=True)
    rel = "numediart_mocaprecovery/85_02.c3d"
    (data / "c3d" / rel).parent.mkdir(parents=True)
    (data / "c3d" / rel).symlink_to(shared_data / "c3d" / rel)
    out = CliRunner().invoke(
        app, ["bench", "--data", str(data), "--methods", "pchip,auto", "--regimes",
              "gaps,whole_marker", "--max-seconds", "2.5", "--repeats", "1", "--quiet",
              "--out", str(tmp_path / "out")],
    )  # fmt: skip
    assert out.exit_code == 0, out.output
    assert "### Checks" in out.stdout
    payload = json.loads((tmp_path / "out" / "benchmark.json").read_text())
    assert payload["settings"]["regimes"] == ["gaps", "whole_marker"]
    assert payload["settings"]["max_seconds"] == 2.5 and payload["settings"]["repeats"] == 1
    assert [t["take"] for t in payload["takes"]][1:] == ["85_02"]
    assert {r["method"] for r in payload["summary"]} == {"pchip", "auto", bench.HINDSIGHT}
    assert {r["regime"] for r in payload["rows"] if r["method"] == bench.HINDSIGHT} == {"gaps"}
    assert payload["checks"]["random50_seconds"]["holds"] is None  # random50 not run
    bad = CliRunner().invoke(app, ["bench", "--quiet"])  # no default folder beside the checkout
    assert bad.exit_code == 2 and "needs --data DIR" in bad.output
    bad = CliRunner().invoke(app, ["bench", "--data", "/no/such/dir", "--quiet"])
    assert bad.exit_code == 2 and "not found" in bad.output
    bad = CliRunner().invoke(app, ["bench", "--data", str(data), "--regimes", "nope"])
    assert bad.exit_code == 2 and "unknown regime" in bad.output


def test_bench_svt_timing(shared_data: Path) -> None:
    # svt (slow) runs only in random50, plus its run in the paper's units; 1 s crops keep it short.
    res = bench.run_bench(
        shared_data, methods=["pchip", "auto", "svt"], n_cmu=1, c3d=(), repeats=1,
        max_seconds=1.0, regimes=["random50", "whole_marker"], real_pair=False,
    )  # fmt: skip
    got = {(r["regime"], r["method"]) for r in res["rows"]}
    assert got == {
        ("random50", "pchip"), ("random50", "auto"), ("random50", "svt"),
        ("random50", bench.SVT_PAPER), ("whole_marker", "pchip"), ("whole_marker", "auto"),
    }  # fmt: skip
    r50 = {r["method"]: r for r in res["rows"] if r["regime"] == "random50"}
    # The same solver on the matrix in ASF units iterates further and fits better (errors in mm).
    assert r50[bench.SVT_PAPER]["n_iter"] > r50["svt"]["n_iter"]
    assert r50[bench.SVT_PAPER]["rmse_mm"] < r50["svt"]["rmse_mm"]
    sec = res["checks"]["random50_seconds"]
    assert [v["method"] for v in sec["svt_rows"]] == ["svt", bench.SVT_PAPER]
    ratio = r50[bench.SVT_PAPER]["seconds"] / r50["auto"]["seconds"]
    assert sec["svt_over_auto"] == pytest.approx(ratio)
    assert sec["holds"] == (ratio >= 100)
    # In mm, CCS's tau diverges within ~40 iterations: that row's time is reported, not judged
    # (it read "no" against a claim about the paper's SVT).
    assert sec["svt_rows"][0]["holds"] is None
    md = res["markdown"]
    assert "`svt` runs only in `random50`" in md and f"`{bench.SVT_PAPER}` / auto" in md
    assert "report: CCS's tau is not scale-free" in md


def test_bench_help_states_the_quick_runs_settings(shared_data: Path) -> None:
    # `--max-seconds` said "(default 20)" while `--quick` crops to 5 s.
    from rankfill.cli import app

    res = bench.run_bench(shared_data, methods=["linear"], regimes=["whole_marker"], quick=True)
    s = res["settings"]
    n_cmu = sum(t["take"].startswith("cmu_") for t in res["takes"])
    out = CliRunner().invoke(app, ["bench", "--help"], env={"COLUMNS": "300"}).stdout
    text = " ".join(out.replace("│", " ").split())
    assert (n_cmu, len(res["takes"]) - n_cmu, s["max_seconds"], s["repeats"]) == (6, 2, 5.0, 1)
    assert "6 CMU trials and 2 C3D takes of 5 s, 1 repeat" in text
    assert "(default 20; 5 with --quick)" in text and "(default 2; 1 with --quick)" in text
