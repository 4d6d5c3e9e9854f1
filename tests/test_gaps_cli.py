"""``rankfill gaps`` and the file's own frame numbers in ``rankfill info``; ``--units``."""

from __future__ import annotations

import csv
import io
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill.cli import app
from rankfill.data import SAMPLE_C3D
from rankfill.motion import describe_gaps

#: The bundled gait trial's analog channels, events and force plates stay behind in text formats
#: (rankfill.io.write warns; tests/test_c3d_roundtrip.py checks the warning).
pytestmark = pytest.mark.filterwarnings("ignore:.*holds the points only:UserWarning")

runner = CliRunner()


def _sample_numbered_from(tmp_path: Path, first: int) -> Path:
    data = bytearray(SAMPLE_C3D.read_bytes())
    n = struct.unpack_from("<H", data, 8)[0] - struct.unpack_from("<H", data, 6)[0] + 1
    struct.pack_into("<HH", data, 6, first, first + n - 1)
    path = tmp_path / "numbered.c3d"
    path.write_bytes(bytes(data))
    return path


def _reference_gaps(missing: np.ndarray, first: int) -> list[tuple[int, int, int]]:
    """(point, first, last) by walking every sample: an independent count of the runs."""
    out = []
    for p in range(missing.shape[1]):
        f = 0
        while f < missing.shape[0]:
            if missing[f, p]:
                g = f
                while g + 1 < missing.shape[0] and missing[g + 1, p]:
                    g += 1
                out.append((p, first + f, first + g))
                f = g + 1
            else:
                f += 1
    return out


def test_gaps_json_lists_every_gap_in_file_numbering(tmp_path: Path) -> None:
    path = _sample_numbered_from(tmp_path, 695)
    res = runner.invoke(app, ["gaps", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    rows = json.loads(res.stdout)
    m = rankfill.read(path)
    ref = _reference_gaps(m.missing, 695)
    got = [(m.point_names.index(r["point"]), r["first_frame"], r["last_frame"]) for r in rows]
    assert got == ref and len(ref) > 0
    for r in rows:
        assert r["n_frames"] == r["last_frame"] - r["first_frame"] + 1
        assert r["seconds"] == r["n_frames"] / m.frame_rate
        assert r["touches_start"] == (r["first_frame"] == 695)
        assert r["touches_end"] == (r["last_frame"] == 695 + m.n_frames - 1)
        a = r["first_frame"] - 695
        p = m.point_names.index(r["point"])
        window = np.delete(~m.missing[a : a + r["n_frames"]], p, axis=1)
        assert r["others_seen_all"] == int(window.all(axis=0).sum())
        before = 0
        while a - before - 1 >= 0 and not m.missing[a - before - 1, p]:
            before += 1
        assert r["seen_before"] == before


def test_gaps_csv_and_table(tmp_path: Path) -> None:
    path = _sample_numbered_from(tmp_path, 695)
    res = runner.invoke(app, ["gaps", str(path), "--csv", "--min-frames", "10"])
    assert res.exit_code == 0
    rows = list(csv.DictReader(io.StringIO(res.stdout)))
    expected = [g for g in describe_gaps(rankfill.read(path)) if g["n_frames"] >= 10]
    assert len(rows) == len(expected) > 0
    assert all(int(r["n_frames"]) >= 10 for r in rows)
    assert [int(r["first_frame"]) for r in rows] == [g["first_frame"] for g in expected]
    table = runner.invoke(app, ["gaps", str(path)], env={"COLUMNS": "200"})
    assert (
        table.exit_code == 0 and f"{len(describe_gaps(rankfill.read(path)))} gaps" in table.stdout
    )
    assert " 695 " in table.stdout  # a gap at the take's start, numbered as the file numbers it


def test_a_table_written_to_a_file_keeps_its_headers() -> None:
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    run = subprocess.run(
        [sys.executable, "-m", "rankfill", "gaps", str(SAMPLE_C3D)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    header = next(line for line in run.stdout.splitlines() if "point" in line)
    for name in ("first", "last", "frames", "seen before", "others seen"):
        assert name in header, header  # at 80 columns they read "fir…", "see…"
    assert "…" not in header


def test_gaps_predict_runs_without_per_gap_predictions(tmp_path: Path) -> None:
    res = runner.invoke(app, ["gaps", str(SAMPLE_C3D), "--json", "--predict"])
    assert res.exit_code == 0
    rows = json.loads(res.stdout)
    report = rankfill.fill(rankfill.read(SAMPLE_C3D)).fill_report
    if getattr(report, "gaps", None):
        assert any(r.get("predicted_rmse_mm") is not None for r in rows)
    else:
        assert all("predicted_rmse_mm" not in r for r in rows)


def test_gaps_predict_gives_a_gap_the_predictions_of_all_its_parts(tmp_path: Path) -> None:
    """The fill splits a gap where no point is seen; matched by first frame, a row got the
    prediction of its first part alone (an audit: 50 gaps of BTKData's sub_labels)."""
    t = np.arange(300) / 100.0
    rng = np.random.default_rng(0)
    base = rng.normal(0, 200, (8, 3))
    pos = base[None] + 50 * np.sin(2 * np.pi * 0.7 * t)[:, None, None] * rng.normal(size=(8, 3))
    pos[40:80, 0] = np.nan
    pos[48:52] = np.nan  # no point seen
    path = tmp_path / "split.npz"
    rankfill.write(rankfill.Motion(pos, [f"p{i}" for i in range(8)], 100.0, "mm"), path)
    res = runner.invoke(app, ["gaps", str(path), "--json", "--predict"])
    assert res.exit_code == 0, res.output
    row = next(r for r in json.loads(res.stdout) if r["point"] == "p0" and r["n_frames"] == 40)
    motion = rankfill.read(path)
    parts = [
        g
        for g in rankfill.fill(motion, max_error=None, max_edge_gap=None).fill_report.gaps
        if g.point == "p0" and g.predicted_rmse_mm is not None
    ]
    assert [(g.start, g.stop) for g in parts] == [(40, 48), (52, 80)]
    frames = np.array([g.stop - g.start for g in parts])
    preds = np.array([g.predicted_rmse_mm for g in parts])
    expected = float(np.sqrt(np.sum(frames * preds**2) / frames.sum()))
    assert row["predicted_rmse_mm"] == pytest.approx(expected, rel=1e-9)


def test_info_shows_file_frame_numbers(tmp_path: Path) -> None:
    path = _sample_numbered_from(tmp_path, 695)
    res = runner.invoke(app, ["info", str(path), "--json"])
    summary = json.loads(res.stdout)
    assert (summary["first_frame"], summary["last_frame"]) == (695, 783)
    text = runner.invoke(app, ["info", str(path)], env={"COLUMNS": "200"}).stdout
    assert "(695-783)" in text


def test_units_option(tmp_path: Path) -> None:
    m = rankfill.Motion(np.ones((4, 2, 3)) * 170.0, ["a", "b"], 10.0, "mm")
    path = rankfill.write(m, tmp_path / "m.npz")
    res = runner.invoke(app, ["info", str(path), "--json", "--units", "m"])
    assert json.loads(res.stdout)["units"] == "m"
    bad = runner.invoke(app, ["info", str(path), "--units", "furlong"])
    assert bad.exit_code == 2 and "furlong" in bad.stderr


def test_guessed_bvh_unit_is_one_warning_line(shared_data: Path) -> None:
    cmu = shared_data / "bvh/mocap_data_utilities/07_01.bvh"
    if not cmu.exists():
        pytest.skip("no shared BVH data")
    res = runner.invoke(app, ["info", str(cmu), "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout)["units"] == "asf"
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("warning:") and "asf" in lines[0]
    res = runner.invoke(app, ["info", str(cmu), "--json", "--units", "cm"])
    assert json.loads(res.stdout)["units"] == "cm" and not res.stderr.strip()


@pytest.mark.parametrize("ext", [".npz", ".trc", ".csv", ".c3d"])
def test_every_writer_keeps_the_file_numbering(tmp_path: Path, ext: str) -> None:
    m = rankfill.read(_sample_numbered_from(tmp_path, 695))
    back = rankfill.read(rankfill.write(m, tmp_path / f"out{ext}"))
    assert back.first_frame == 695
    crop = rankfill.read(rankfill.write(m.select_frames(5, 50), tmp_path / f"crop{ext}"))
    assert crop.first_frame == 700 and crop.n_frames == 45


def test_gaps_csv_cells_a_spreadsheet_would_run_are_text(tmp_path: Path) -> None:
    # A label from a file is the user's data, not a formula: "=HYPERLINK(...)" opened in a
    # spreadsheet would run. It gets a leading "'" (shown as text); numbers stay numbers.
    pos = np.ones((20, 2, 3))
    pos[5:9, 0] = np.nan
    pos[2:4, 1] = np.nan
    path = tmp_path / "odd.npz"
    rankfill.write(rankfill.Motion(pos, ['=HYPERLINK("http://x")', "RKNE"], 100.0), path)
    res = runner.invoke(app, ["gaps", str(path), "--csv"])
    assert res.exit_code == 0, res.output
    rows = {r["point"]: r for r in csv.DictReader(io.StringIO(res.stdout))}
    assert set(rows) == {'\'=HYPERLINK("http://x")', "RKNE"}
    assert rows["RKNE"]["first_frame"] == "2" and float(rows["RKNE"]["seconds"]) == 0.02
