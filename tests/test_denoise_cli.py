"""``rankfill denoise`` and ``rankfill clean`` from the command line: outputs and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

import rankfill
from rankfill import data
from rankfill.cli import app

runner = CliRunner()


def invoke(*args: str | Path) -> tuple[int, str, str]:
    res = runner.invoke(app, [str(a) for a in args])
    return res.exit_code, res.stdout, res.stderr


def _noisy_tennis(tmp_path: Path, sigma_mm: float = 2.0) -> tuple[Path, rankfill.Motion]:
    truth = rankfill.read(data.TENNIS_C3D).select_frames(0, 300)  # a file in metres
    rng = np.random.default_rng(0)
    noisy = truth.replace(
        positions=truth.positions + rng.normal(0, sigma_mm / 1000, truth.positions.shape),
        source=None,
    )
    path = tmp_path / "noisy.npz"
    rankfill.write(noisy, path)
    return path, truth


def test_denoise_default_is_auto_and_helps(tmp_path: Path) -> None:
    src, truth = _noisy_tennis(tmp_path)
    out = tmp_path / "clean.npz"
    code, stdout, err = invoke("denoise", src, "-o", out, "--json")
    assert code == 0, err
    rep = json.loads(stdout)
    assert rep["method"] == "auto" and abs(rep["noise_level_mm"] - 2.0) < 0.3
    before, after = rankfill.read(src), rankfill.read(out)
    rmse = lambda m: np.sqrt(np.mean((m.positions - truth.positions) ** 2))  # noqa: E731
    assert rmse(after) < 0.8 * rmse(before)
    code, stdout, err = invoke(
        "denoise", src, "-o", tmp_path / "bw.npz", "-m", "butterworth", "--quiet"
    )
    assert code == 0 and stdout == "", err


def test_denoise_refuses_implausible_sigma_hat_and_writes_nothing(tmp_path: Path) -> None:
    src, _ = _noisy_tennis(tmp_path)
    out = tmp_path / "zeros.npz"
    code, _, err = invoke("denoise", src, "-o", out, "--sigma-hat", "6")
    assert code == 2 and "spread" in err and "m" in err
    assert not out.exists()
    code, _, err = invoke("denoise", src, "-o", out, "--method", "svt-box")
    assert code == 2 and "--sigma-hat" in err
    code, _, err = invoke("denoise", src, "-o", out, "--method", "nope")
    assert code == 2 and "nope" in err
    code, _, err = invoke("denoise", src, "-o", out, "-m", "butterworth", "--sigma-mm", "1")
    assert code == 2 and "noise level" in err


def test_clean_cli_reports_events_and_writes_viewer(tmp_path: Path) -> None:
    from rankfill.experiments.denoise_bench import inject_spikes, inject_swaps

    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    bad, spikes = inject_spikes(walk, 4, 1, size_mm=(30.0, 60.0))
    bad, swaps = inject_swaps(bad, 2, 1)
    src = tmp_path / "bad.npz"
    rankfill.write(bad, src)
    out, html = tmp_path / "fixed.trc", tmp_path / "fixed.html"
    code, stdout, err = invoke("clean", src, "-o", out, "--report", html, "--json")
    assert code == 0, err
    rep = json.loads(stdout)
    assert rep["n_spikes"] >= len(spikes) and rep["n_swaps"] == len(swaps)
    assert {"kind", "points", "first_frame", "last_frame", "action"} <= set(rep["events"][0])
    assert out.stat().st_size > 0 and "Plotly.newPlot" in html.read_text()
    code, stdout, err = invoke("clean", src, "-o", tmp_path / "t.npz")
    assert code == 0 and "swaps repaired" in stdout, err
    code, _, err = invoke("clean", src, "-o", tmp_path / "x.bvh")
    assert code == 2 and "x.bvh" in err
    code, _, err = invoke("clean", src, "-o", tmp_path / "y.npz", "--fill-method", "nope")
    assert code == 2 and "nope" in err


def test_demo_denoising_helps_and_beats_the_baselines() -> None:
    from rankfill.cli.demo import _denoise_demo

    d = _denoise_demo(rankfill.read(data.TENNIS_C3D).select_frames(0, 500))
    assert abs(d["estimated_noise_mm"] - d["noise_mm"]) < 0.3
    assert d["auto"]["rmse_mm"] < 0.75 * d["noisy_rmse_mm"]
    assert d["auto"]["rmse_mm"] < d["butterworth"]["rmse_mm"]


def test_clean_and_denoise_help_have_examples() -> None:
    for cmd in ("clean", "denoise"):
        code, stdout, _ = invoke(cmd, "--help")
        assert code == 0 and "Examples" in stdout and "--json" in stdout


def test_auto_named_with_a_box_width_is_refused_not_turned_into_svt_box(tmp_path: Path) -> None:
    # `-m auto --sigma-hat 2` ran svt-box without a word; --sigma-hat alone still selects it.
    src, _ = _noisy_tennis(tmp_path)
    code, _, err = invoke(
        "denoise", src, "-o", tmp_path / "a.npz", "-m", "auto", "--sigma-hat", "0.004"
    )
    assert code == 2 and "--sigma-hat is svt-box's box width" in err
    code, stdout, err = invoke(
        "denoise", src, "-o", tmp_path / "b.npz", "--sigma-hat", "0.004", "--json", "-q"
    )
    assert code == 0, err
    assert json.loads(stdout)["method"] == "svt-box"
