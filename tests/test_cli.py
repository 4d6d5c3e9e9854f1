"""The everyday command line, through typer's CliRunner and through a real ``python -m rankfill``.

Fills use ``--method pchip`` (fast) except where the default method is the point; the data are
the files bundled in :mod:`rankfill.data`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill import data
from rankfill.cli import app
from rankfill.cli.denoise import load_mask

#: The bundled gait trial's analog channels, events and force plates stay behind in text formats
#: (rankfill.io.write warns; tests/test_c3d_roundtrip.py checks the warning).
pytestmark = pytest.mark.filterwarnings("ignore:.*holds the points only:UserWarning")

runner = CliRunner()


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def invoke(*args: str | Path) -> tuple[int, str, str]:
    res = runner.invoke(app, [str(a) for a in args])
    return res.exit_code, res.stdout, res.stderr


def python_m(*args: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-m", "rankfill", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=120,
    )


@pytest.fixture
def garbage_c3d(tmp_path: Path) -> Path:
    p = tmp_path / "garbage.c3d"
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    return p


# ---------------------------------------------------------------------- info
def test_info_json_matches_the_gap_table() -> None:
    code, out, _ = invoke("info", data.SAMPLE_C3D, "--json")
    assert code == 0
    got = json.loads(out)
    motion = rankfill.read(data.SAMPLE_C3D)
    assert (got["n_points"], got["n_frames"]) == (motion.n_points, motion.n_frames)
    assert got["frame_rate"] == pytest.approx(50.0)
    assert got["totals"]["missing_samples"] == int(motion.missing.sum())
    per_point = {r["point"]: r for r in got["points"]}
    for p, name in enumerate(motion.point_names):
        column = motion.missing[:, p]
        assert per_point[name]["missing_frames"] == int(column.sum())
    longest = max(r["longest_gap_frames"] for r in got["points"])
    assert got["totals"]["longest_gap_seconds"] == pytest.approx(longest / 50.0)


def test_info_table_and_skeleton() -> None:
    code, out, _ = invoke("info", data.CMU_07_01_AMC, "--skeleton", data.CMU_07_ASF)
    assert code == 0
    out = " ".join(out.split())  # rich wraps at the terminal width
    assert "31 points" in out and "316 frames" in out and "120 Hz" in out
    assert "30 bones" in out
    code, out, _ = invoke("info", data.TENNIS_NAN_C3D)
    assert code == 0
    assert "Derrick:RSHO" in out and "145" in out


@pytest.mark.parametrize("kind", ["missing", "extension", "garbage", "folder"])
def test_bad_input_is_one_line_and_exit_2(kind: str, tmp_path: Path, garbage_c3d: Path) -> None:
    path = {
        "missing": tmp_path / "nope.c3d",
        "extension": tmp_path / "take.xyz",
        "garbage": garbage_c3d,
        "folder": tmp_path,
    }[kind]
    if kind == "extension":
        path.write_text("1 2 3\n")
    code, out, err = invoke("info", path)
    assert code == 2
    assert err.strip().count("\n") == 0, err
    assert str(path) in err and "Traceback" not in err
    assert out == ""


# ---------------------------------------------------------------------- fill
def test_fill_c3d_to_c3d(tmp_path: Path) -> None:
    src = data.SAMPLE_C3D
    before = sha(src)
    out = tmp_path / "filled.c3d"
    code, stdout, _ = invoke("fill", src, "-o", out, "--method", "pchip", "--json")
    assert code == 0
    rep = json.loads(stdout)
    assert sha(src) == before
    assert out.exists()
    motion = rankfill.read(src)
    filled = rankfill.read(out)
    assert filled.n_frames == motion.n_frames and filled.point_names == motion.point_names
    # Every gap between observed samples is filled; samples the file had stay as they were.
    assert int(filled.missing.sum()) == rep["n_unfilled_samples"] < int(motion.missing.sum())
    obs = ~motion.missing
    np.testing.assert_allclose(filled.positions[obs], motion.positions[obs], atol=1e-3)
    assert rep["method"] == "pchip" and rep["n_filled_samples"] > 0


def test_fill_max_gap_leaves_long_gaps_and_lists_them(tmp_path: Path) -> None:
    out = tmp_path / "filled.csv"
    code, stdout, _ = invoke(
        "fill", data.SAMPLE_C3D, "-o", out, "--method", "pchip", "--max-gap", "0.3", "--json"
    )
    assert code == 0
    rep = json.loads(stdout)
    motion = rankfill.read(data.SAMPLE_C3D)
    long_gaps = [g for g in rankfill.GapTable.of(motion).gaps if g.length > 0.3 * 50]
    assert long_gaps, "the sample must have gaps longer than 0.3 s for this test"
    listed = {(g["point"], g["start"], g["stop"]) for g in rep["unfilled"]}
    for g in long_gaps:
        assert (motion.point_names[g.point], g.start, g.stop) in listed
    result = rankfill.read(out)
    for g in long_gaps:
        assert result.missing[g.start : g.stop, g.point].all()
    assert rep["longest_gap_filled_seconds"] <= 0.3 + 1e-9


def test_fill_reasons_fold_on_a_narrow_terminal(tmp_path: Path) -> None:
    m = rankfill.read(data.SAMPLE_C3D)
    names = list(m.point_names)
    j = int(np.flatnonzero(m.missing.any(axis=0))[0])
    names[j] = "*12"  # an unlabelled trajectory with a gap
    src = tmp_path / "unlabelled.npz"
    rankfill.write(m.replace(point_names=names), src)
    run = subprocess.run(
        [sys.executable, "-m", "rankfill", "fill", str(src), "-o", str(tmp_path / "o.npz")],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "80"},
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert "unlabel" in run.stdout and "…" not in run.stdout  # folded, not cut


def test_fill_table_and_report(tmp_path: Path) -> None:
    src, out, html = tmp_path / "short.npz", tmp_path / "f.npz", tmp_path / "f.html"
    rankfill.write(rankfill.read(data.SAMPLE_C3D).select_frames(0, 45), src)
    # The default method, whatever this build calls it.
    code, stdout, _ = invoke("fill", src, "-o", out, "--report", html)
    assert code == 0
    for label in ("points filled", "samples filled", "longest gap filled", "method", "seconds"):
        assert label in stdout
    assert out.exists() and html.exists()
    assert "<script src=" not in html.read_text()


def test_fill_leaves_unpredictable_gaps_missing_unless_asked(tmp_path: Path) -> None:
    # A gap longer than four times every stretch its point is seen for: no run can be hidden
    # like it, so its error is unknown. Left missing by default, with the reason; --fill-all
    # fills it and the summary counts it rather than quoting only the predicted gaps' worst.
    motion = data.load_cmu_07_01()
    j = motion.point_names.index("lhumerus")
    motion.positions[60:300, j] = np.nan
    src = tmp_path / "long.npz"
    rankfill.write(motion, src)
    code, stdout, _ = invoke("fill", src, "-o", tmp_path / "f.npz", "--json")
    assert code == 0, stdout
    (gap,) = [g for g in json.loads(stdout)["gaps"] if g["point"] == "lhumerus"]
    assert not gap["filled"] and gap["predicted_rmse_mm"] is None
    assert gap["reason"].startswith("no observed run of this point")
    assert np.isnan(rankfill.read(tmp_path / "f.npz").positions[60:300, j]).all()
    # The printed table names this command's options, not the library's keywords.
    for extra, says in (((), "--fill-all fills it"), (("--max-gap", "0.1"), "--max-gap 0.1 s")):
        run = python_m("fill", src, "-o", tmp_path / "f2.npz", *extra)
        assert run.returncode == 0 and says in run.stdout, run.stdout
        assert "max_error" not in run.stdout and "max_gap" not in run.stdout
    code, stdout, _ = invoke("fill", src, "-o", tmp_path / "g.npz", "--fill-all")
    assert code == 0, stdout
    row = [line for line in stdout.splitlines() if "without a predicted error" in line]
    assert len(row) == 1 and row[0].split("│")[2].strip() == "1"
    assert np.isfinite(rankfill.read(tmp_path / "g.npz").positions[60:300, j]).all()
    code, stdout, _ = invoke("fill", data.SAMPLE_C3D, "-o", tmp_path / "h.npz")
    assert code == 0 and "without a predicted error" not in stdout


def test_fill_second_pass_flag_reaches_the_fill(tmp_path: Path) -> None:
    """``--no-second-pass`` gives what ``fill(second_pass=False)`` gives; by default the JSON
    says what the second pass did (two overlapping gaps of neighbouring markers)."""
    serve = data.load_tennis_serve()[0].to_units("mm")
    motion = serve.replace(positions=serve.positions[:300].copy())
    motion.positions[100:160, 5] = np.nan
    motion.positions[120:180, 6] = np.nan
    src = tmp_path / "two.npz"
    rankfill.write(motion, src)
    code, stdout, _ = invoke("fill", src, "-o", tmp_path / "a.npz", "--json")
    assert code == 0, stdout
    done = json.loads(stdout)["second_pass"]
    assert done["gaps"] >= 2 and done["calls"] >= 2  # (the take has a gap of its own too)
    code, stdout, _ = invoke("fill", src, "-o", tmp_path / "b.npz", "--json", "--no-second-pass")
    assert code == 0, stdout
    assert json.loads(stdout)["second_pass"] == {"skipped": "second_pass=False"}
    plain = rankfill.fill(rankfill.read(src), second_pass=False)
    np.testing.assert_array_equal(rankfill.read(tmp_path / "b.npz").positions, plain.positions)


def test_fill_gap_report_and_selection_options(tmp_path: Path) -> None:
    from rankfill.cli import fill as cli_fill
    from rankfill.fill import DEFAULT_MAX_EDGE_SECONDS, DEFAULT_MAX_ERROR_MM

    assert (cli_fill.DEFAULT_MAX_ERROR_MM, cli_fill.DEFAULT_MAX_EDGE_SECONDS) == (
        DEFAULT_MAX_ERROR_MM,
        DEFAULT_MAX_EDGE_SECONDS,
    )
    motion = rankfill.read(data.SAMPLE_C3D)
    out = tmp_path / "f.npz"
    name = motion.point_names[int(np.flatnonzero(motion.missing.any(axis=0))[0])]
    code, stdout, _ = invoke(
        "fill", data.SAMPLE_C3D, "-o", out, "--method", "pchip", "--exclude", name, "--json"
    )
    assert code == 0, stdout
    rep = json.loads(stdout)
    mine = [g for g in rep["gaps"] if g["point"] == name]
    assert mine and all(not g["filled"] and g["reason"] == "excluded" for g in mine)
    filled = [g for g in rep["gaps"] if g["filled"]]
    assert filled and all(g["predicted_rmse_mm"] is not None for g in filled)
    for g in rep["gaps"]:
        assert g["last_frame"] - g["first_frame"] == g["stop"] - g["start"] - 1
        if g["filled"]:
            assert g["predicted_rmse_mm"] <= DEFAULT_MAX_ERROR_MM
    code, stdout, _ = invoke("fill", data.SAMPLE_C3D, "-o", out, "-m", "pchip", "--fill-all")
    assert code == 0 and "gaps (" in stdout and "predicted" in stdout
    # a limit beside --fill-all, which lifts it, was dropped without a word
    code, _, err = invoke(
        "fill", data.SAMPLE_C3D, "-o", out, "-m", "pchip", "--fill-all", "--max-error", "1"
    )
    assert code == 2 and "--fill-all lifts --max-error" in err
    for bad in ("0", "nan"):  # named as the option, not as the library's max_error
        code, _, err = invoke("fill", data.SAMPLE_C3D, "-o", out, "--max-error", bad)
        assert code == 2 and "--max-error must be a number of mm > 0" in err
    for bad in (["--frames", "1-3"], ["--points", "NOPE"]):
        code, _, err = invoke("fill", data.SAMPLE_C3D, "-o", out, "-m", "pchip", *bad)
        assert code == 2 and err.strip().count("\n") == 0 and "Traceback" not in err


def test_fill_unknown_method() -> None:
    code, _, err = invoke("fill", data.SAMPLE_C3D, "-o", "unused.c3d", "--method", "nope")
    assert code == 2 and "unknown method 'nope'" in err and "pchip" in err
    assert not Path("unused.c3d").exists()


def test_fill_refuses_to_overwrite_the_input(tmp_path: Path) -> None:
    src = tmp_path / "take.c3d"
    src.write_bytes(data.SAMPLE_C3D.read_bytes())
    before = sha(src)
    for target in (src, tmp_path / "." / "take.c3d"):
        code, _, err = invoke("fill", src, "-o", target, "--method", "pchip")
        assert code == 2
        assert "refusing to overwrite the input" in err
        assert err.strip().count("\n") == 0
    assert sha(src) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.c3d"]


def test_fill_unwritable_extension(tmp_path: Path) -> None:
    code, _, err = invoke("fill", data.SAMPLE_C3D, "-o", tmp_path / "x.tsv")
    assert code == 2 and "x.tsv" in err and ".c3d" in err


def test_bvh_output_needs_a_bvh_input(tmp_path: Path) -> None:
    # Refused before any work: only a BVH input brings the hierarchy and rotations BVH holds.
    code, out, err = invoke("fill", data.SAMPLE_C3D, "-o", tmp_path / "x.bvh")
    assert (
        code == 2
        and "x.bvh" in err
        and "BVH output needs an input of that format" in err
        and ".trc" in err
    )
    assert err.strip().count("\n") == 0 and not out.strip()
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------- denoise
def test_denoise_keeps_within_sigma_hat_and_confident_samples(tmp_path: Path) -> None:
    motion = rankfill.read(data.SAMPLE_C3D).select_frames(0, 40)
    src = tmp_path / "noisy.npz"
    noisy = motion.positions + np.random.default_rng(1).normal(0, 1.0, motion.positions.shape)
    rankfill.write(motion.replace(positions=noisy, source=None), src)
    mask = np.zeros((motion.n_frames, motion.n_points), dtype=bool)
    mask[:, :5] = True  # the first five markers are trusted
    np.save(tmp_path / "clean.npy", mask)
    out = tmp_path / "clean.npz"
    code, stdout, err = invoke(
        "denoise",
        src,
        "-o",
        out,
        "--sigma-hat",
        "2",
        "--confident",
        tmp_path / "clean.npy",
        "--json",
    )
    assert code == 0, err
    rep = json.loads(stdout)
    before, after = rankfill.read(src), rankfill.read(out)
    both = ~before.missing & ~after.missing
    diff = np.abs(after.positions - before.positions)[both]
    # The box is +- sigma_hat per coordinate, met to the solver's tolerance.
    assert diff.max() <= 2.0 * 1.05, rep["solver"].get("message")
    trusted = both & mask
    assert np.abs(after.positions - before.positions)[trusted].max() <= 0.05
    assert rep["confident_samples"] == int(mask.sum()) and rep["rank"] >= 1


def test_mask_files(tmp_path: Path) -> None:
    motion = rankfill.read(data.SAMPLE_C3D)
    f, p = motion.n_frames, motion.n_points
    # CSV with a header in another order than the file's points.
    order = list(reversed(motion.point_names))
    rows = [",".join(order)] + [",".join(["1", "0"] * (p // 2)) for _ in range(f)]
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    m = load_mask(tmp_path / "m.csv", motion)
    assert m.shape == (f, p)
    assert m[:, p - 1].all() and not m[:, p - 2].any()
    np.savez(tmp_path / "m.npz", confident=np.ones((3 * p, f), dtype=np.int8))
    assert load_mask(tmp_path / "m.npz", motion).all()
    np.save(tmp_path / "bad.npy", np.ones((f, p + 1), dtype=bool))
    with pytest.raises(rankfill.FormatError, match=r"bad\.npy.*shape"):
        load_mask(tmp_path / "bad.npy", motion)
    (tmp_path / "bad.csv").write_text("1,0,x\n")
    with pytest.raises(rankfill.FormatError, match=r"bad\.csv:1"):
        load_mask(tmp_path / "bad.csv", motion)
    np.save(tmp_path / "twos.npy", np.full((f, p), 2))
    code, _, err = invoke(
        "denoise",
        data.SAMPLE_C3D,
        "-o",
        tmp_path / "o.c3d",
        "--sigma-hat",
        "1",
        "--confident",
        tmp_path / "twos.npy",
    )
    assert code == 2 and "twos.npy" in err and "1/0" in err


# ---------------------------------------------------------------------- view and plot
def test_view_writes_a_self_contained_page(tmp_path: Path) -> None:
    out = tmp_path / "v.html"
    code, stdout, _ = invoke("view", data.CMU_07_01_AMC, "-o", out, "--json")
    assert code == 0
    info = json.loads(stdout)
    assert info["animation_frames"] == info["n_frames"] == 316  # every frame is in the page
    text = out.read_text()
    assert "<script src=" not in text and "Plotly.newPlot" in text
    assert "holds every frame" in text


def test_view_frames_and_a_large_page(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    out = tmp_path / "part.html"
    code, stdout, _ = invoke("view", data.SAMPLE_C3D, "--frames", "10:40", "-o", out, "--json")
    assert code == 0
    info = json.loads(stdout)
    assert info["animation_frames"] == info["n_frames"] == 31
    # A span running past the take shows the part the take has, as `fill --frames` fills it.
    code, stdout, err = invoke("view", data.SAMPLE_C3D, "--frames", "80:400", "-o", out, "--json")
    assert code == 0 and json.loads(stdout)["n_frames"] == 10
    assert "showing 80-89" in err  # said, as written (it printed the range asked for)
    code, stdout, _ = invoke("view", data.SAMPLE_C3D, "--frames", "80:400", "-o", out)
    assert "10 frames 80-89" in stdout
    code, _, err = invoke("view", data.SAMPLE_C3D, "--frames", "100:400", "-o", out)
    assert code == 2 and "outside the take's frames 1-89" in err
    monkeypatch.setattr(sys.modules["rankfill.cli.view"], "LARGE_PAGE_BYTES", 1000)
    code, _, err = invoke("view", data.SAMPLE_C3D, "-o", tmp_path / "all.html")
    assert code == 0 and "browsers open slowly" in err and "--frames" in err


def test_view_compare_refuses_another_take(tmp_path: Path) -> None:
    code, _, err = invoke(
        "view", data.SAMPLE_C3D, "--compare", data.TENNIS_C3D, "-o", tmp_path / "x.html"
    )
    assert code == 2 and "cannot compare" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.html").exists()


@pytest.mark.parametrize("kind", ["gaps", "trajectories"])
def test_plot_kinds(kind: str, tmp_path: Path) -> None:
    out = tmp_path / f"{kind}.png"
    code, _, err = invoke("plot", data.SAMPLE_C3D, "--kind", kind, "-o", out, "-p", "LAR1,RFT1")
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_strip(tmp_path: Path) -> None:
    pytest.importorskip("rankfill.viz.strip")
    out = tmp_path / "strip.png"
    code, _, err = invoke("plot", data.CMU_07_01_AMC, "--kind", "strip", "-o", out)
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_bad_options(tmp_path: Path) -> None:
    code, _, err = invoke("plot", data.SAMPLE_C3D, "--kind", "pie", "-o", tmp_path / "a.png")
    assert code == 2 and "pie" in err
    code, _, err = invoke("plot", data.SAMPLE_C3D, "-p", "NOSE", "-o", tmp_path / "a.png")
    assert code == 2 and "NOSE" in err


def test_every_command_has_an_example_in_help() -> None:
    for cmd in ("info", "fill", "denoise", "view", "plot", "demo"):
        code, out, _ = invoke(cmd, "--help")
        assert code == 0
        assert f"rankfill {cmd} " in out, cmd


# ---------------------------------------------------------------------- demo
def test_demo(tmp_path: Path) -> None:
    code, stdout, err = invoke("demo", "--out", tmp_path / "demo", "--json", "--method", "pchip")
    assert code == 0, err
    r = json.loads(stdout)
    assert (tmp_path / "demo" / "sample02_filled.c3d").exists()
    assert (tmp_path / "demo" / "sample02_filled.html").exists()
    assert [f["n_frames"] for f in r["files"]] == [316, 89, 1092, 1092]
    assert r["tennis"]["filled_samples"] == 145
    # The RMSE is over the filled samples only, in mm although the tennis files are in metres.
    nan, truth = data.load_tennis_serve()
    assert truth.units == "m"
    filled = rankfill.fill(nan, method="pchip", max_error=None)
    where = filled.filled & ~nan.filled
    err_mm = 1000 * np.linalg.norm(filled.positions[where] - truth.positions[where], axis=1)
    assert r["tennis"]["rmse_mm"] == pytest.approx(np.sqrt(np.mean(err_mm**2)), rel=1e-6)
    assert "pchip_rmse_mm" not in r["tennis"]  # the comparison is skipped when pchip is shown
    if importlib.util.find_spec("rankfill.experiments.paper") is not None:
        assert r["e1"]["paper_mse"] == 0.0253 and r["e1"]["mse"] > 0


# ---------------------------------------------------------------------- a real process
def test_python_m_rankfill(tmp_path: Path, garbage_c3d: Path) -> None:
    src = tmp_path / "take.c3d"
    src.write_bytes(data.SAMPLE_C3D.read_bytes())
    before = sha(src)

    ok = python_m("info", src)
    assert ok.returncode == 0 and "36 points" in ok.stdout

    filled = python_m("fill", src, "-o", "out.trc", "--method", "pchip", "--quiet", cwd=tmp_path)
    assert filled.returncode == 0, filled.stderr
    assert (tmp_path / "out.trc").exists() and filled.stdout == ""

    same = python_m("fill", "take.c3d", "-o", src, cwd=tmp_path)
    assert same.returncode == 2
    assert same.stderr.strip().count("\n") == 0 and "refusing to overwrite" in same.stderr

    res = python_m("info", garbage_c3d)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and garbage_c3d.name in res.stderr
    assert sha(src) == before


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["fill", "{take}", "-o", "out.c3d", "--bogus"], "No such option: --bogus"),
        (["fill"], "Missing argument 'file'"),
        (["fill", "{take}", "-o", "out.c3d", "--max-error", "abc"], "'--max-error'"),
        (["nosuchcommand"], "No such command 'nosuchcommand'"),
        (["prior", "build"], "Missing argument 'files'"),
    ],
)
def test_usage_errors_are_one_line_and_exit_2(args: list[str], said: str, tmp_path: Path) -> None:
    """A mistyped option is bad input like any other: one line on stderr, exit 2, nothing on
    stdout (click's own report was a usage block and a framed box of six lines)."""
    src = tmp_path / "take.c3d"
    src.write_bytes(data.SAMPLE_C3D.read_bytes())
    res = python_m(*[a.replace("{take}", str(src)) for a in args], cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stdout == ""
    assert res.stderr.endswith("\n") and res.stderr.count("\n") == 1, res.stderr
    assert res.stderr.startswith("error: ") and "rankfill" in res.stderr and said in res.stderr
    assert not (tmp_path / "out.c3d").exists()


def test_an_error_quoting_a_huge_line_of_the_file_stays_short(tmp_path: Path) -> None:
    """A reader quotes what it could not read; a damaged line can hold megabytes (a fuzzer's
    AMC gave a 5 MB line of error). The quote is cut, the file and line still named."""
    shutil.copyfile(data.CMU_07_ASF, tmp_path / "07.asf")
    lines = data.CMU_07_01_AMC.read_text().splitlines()
    lines[1] = ":" + "Z" * 200_000
    amc = tmp_path / "07_01.amc"
    amc.write_text("\n".join(lines) + "\n")
    res = python_m("info", amc)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and len(res.stderr) < 1000, len(res.stderr)
    assert f"{amc}:2:" in res.stderr and "characters]" in res.stderr


def test_an_error_during_the_work_has_no_blank_line_before_it(
    tmp_path: Path, garbage_c3d: Path
) -> None:
    """Off a terminal the progress bar drew only an empty line when it stopped, so the one-line
    error of a file that failed to read came after a blank line."""
    res = python_m("fill", garbage_c3d, "-o", tmp_path / "out.c3d")
    assert res.returncode == 2
    assert res.stderr.startswith("error: ") and res.stderr.count("\n") == 1, res.stderr
    ok = python_m("fill", data.SAMPLE_C3D, "-o", tmp_path / "out.c3d", "--method", "pchip")
    assert ok.returncode == 0 and ok.stderr == "", ok.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["view", "{take}", "-o", "{out}/viewer.c3d"],
        ["fill", "{take}", "-o", "{out}/filled.c3d", "--report", "{out}/report.trc"],
        ["clean", "{take}", "-o", "{out}/clean.c3d", "--report", "{out}/report.c3d"],
    ],
)
def test_html_outputs_must_be_named_html(tmp_path: Path, args: list[str]) -> None:
    """A viewer written under a motion file's name would pass for data: refused, in one line,
    before any work, and nothing is written."""
    take = data.DATA_DIR / "sample02_pc_real.c3d"
    argv = [a.format(take=take, out=tmp_path) for a in args]
    code, _, err = invoke(*argv)
    assert code == 2 and "cannot write" in err and ".html" in err
    assert list(tmp_path.iterdir()) == []


# A marker name is data from the file: "M2[/x]" made rich raise MarkupError (a traceback, exit 1,
# from info, gaps and fill), "[bold red]M3[/]" was shown as "M3", and escape sequences in a name
# reached the terminal raw. Found by fuzzing (docs/benchmark.md).
HOSTILE_NAMES = ["M2[/bad]", "E\x1b]0;title\x07\x1b[31m", "[bold red]M3[/]", "M0"]


def _trc_with_names(path: Path) -> Path:
    t = np.arange(40) / 40.0
    pos = np.stack(
        [
            np.stack([np.sin(2 * np.pi * (t + k / 5)), np.cos(t) + k, t + 9.0 * k], -1)
            for k in range(4)
        ],
        1,
    )
    pos[10:15, :3] = np.nan  # every hostile name has a gap, so every table lists it
    rankfill.write(rankfill.Motion(pos * 100, HOSTILE_NAMES, 40.0, "mm"), path)
    return path


@pytest.mark.parametrize("command", ["info", "gaps", "fill"])
def test_marker_names_are_shown_as_written(tmp_path: Path, command: str) -> None:
    path = _trc_with_names(tmp_path / "take[foo].trc")
    args = [command, str(path)] + (["-o", str(tmp_path / "out.trc")] if command == "fill" else [])
    res = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    assert res.exit_code == 0, res.output
    assert res.exception is None
    assert "M2[/bad]" in res.output and "[bold red]M3[/]" in res.output
    assert "\x1b" not in res.output and "\x07" not in res.output
    assert "E\\x1b]0;title\\x07\\x1b[31m" in res.output
    if command == "info":
        assert "take[foo].trc" in res.output


def test_error_lines_show_control_characters_escaped(tmp_path: Path) -> None:
    path = _trc_with_names(tmp_path / "take.trc")
    res = CliRunner().invoke(
        app, ["fill", str(path), "-o", str(tmp_path / "o.trc"), "--points", "nosuch"]
    )
    assert res.exit_code == 2 and "Traceback" not in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "\x1b" not in errors[0] and "E\\x1b]0;title" in errors[0]


def test_zeros_missing_reads_a_trcs_zero_samples_as_gaps_and_fills_them(tmp_path: Path) -> None:
    # OpenSim's MATLAB-written TRC files mark a lost marker 0 0 0 (opensim-core
    # temp_trc_file.trc: 10 455 such samples in gaps); by default they are positions, told.
    m = data.load_cmu_07_01("mm")
    pos = m.positions[:120, :8].copy()
    pos[40:60, 3] = 0.0
    src = tmp_path / "zeros.trc"
    rankfill.write(rankfill.Motion(pos, m.point_names[:8], m.frame_rate, units="mm"), src)
    code, out, err = invoke("info", src, "--json")
    assert (
        code == 0
        and json.loads(out)["totals"]["missing_samples"] == 0
        and "exactly (0, 0, 0)" in err
    )
    code, out, _ = invoke("info", src, "--json", "--zeros-missing")
    assert code == 0 and json.loads(out)["totals"]["missing_samples"] == 20
    dest = tmp_path / "filled.trc"
    code, _, _ = invoke("fill", src, "-o", dest, "--zeros-missing", "--quiet")
    assert code == 0
    filled = rankfill.read(dest).positions
    assert np.isfinite(filled).all() and (np.abs(filled[40:60, 3]).sum(axis=1) > 0).all()
    # A C3D's zeros are missing already: the flag changes nothing there.
    c3d_src = data.SAMPLE_C3D
    plain, flagged = (
        invoke("info", c3d_src, "--json"),
        invoke("info", c3d_src, "--json", "--zeros-missing"),
    )
    assert plain[0] == flagged[0] == 0 and json.loads(plain[1]) == json.loads(flagged[1])


def test_view_compare_says_what_differs(tmp_path: Path) -> None:
    # Same frames and rate, the points in another order: the message said only the shapes,
    # which were the same.
    take = rankfill.read(data.SAMPLE_C3D)
    order = list(range(take.n_points))[::-1]
    flipped = take.replace(
        positions=take.positions[:, order], point_names=[take.point_names[i] for i in order]
    )
    rankfill.write(flipped, tmp_path / "rev.npz")
    code, _, err = invoke(
        "view", data.SAMPLE_C3D, "--compare", tmp_path / "rev.npz", "-o", tmp_path / "x.html"
    )
    assert code == 2 and "the same points in another order" in err


@pytest.mark.parametrize("fmt", ["--csv", "--json"])
def test_a_closed_output_pipe_is_not_reported_as_bad_input(fmt: str) -> None:
    # `rankfill gaps take.c3d --csv | head -1`: the reader closes the pipe. That printed
    # "error: Broken pipe" and exit status 2 (bad input); now quiet, status 1 (as click's).
    with subprocess.Popen(
        [sys.executable, "-m", "rankfill", "gaps", str(data.SAMPLE_C3D), fmt],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "COLUMNS": "200"},
    ) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()  # before the command writes anything: every write meets EPIPE
        err = proc.stderr.read().decode()
        status = proc.wait(timeout=120)
    assert status == 1
    assert "error" not in err and "Traceback" not in err
