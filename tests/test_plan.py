"""Fill plans: rows of points, frames, method and options, applied in order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill import FormatError, InputError, Motion
from rankfill.cli import app
from rankfill.plan import apply_plan, read_plan


def _motion() -> Motion:
    t = np.arange(400)[:, None, None] / 100.0
    rng = np.random.default_rng(0)
    pos = 100 * np.sin(2 * np.pi * rng.uniform(0.2, 1, (1, 4, 3)) * t) + 30 * np.arange(4)[:, None]
    pos[50:60, 0] = np.nan
    pos[200:220, 1] = np.nan
    pos[300:310, 2] = np.nan
    return Motion(pos, ["A", "B", "C", "D"], 100.0, first_frame=1)


def test_toml_and_csv_plans_fill_row_by_row(tmp_path: Path) -> None:
    toml = tmp_path / "plan.toml"
    toml.write_text(
        '[[fill]]\npoints = ["A"]\nmethod = "linear"\nmax_error = 1000.0\n\n'
        '[[fill]]\npoints = ["B", "C"]\nframes = "1:250"\nmethod = "pchip"\nmax_error = 1000\n'
    )
    csv = tmp_path / "plan.csv"
    csv.write_text("points,frames,method,max_error\nA,,linear,1000\nB;C,1:250,pchip,1000\n")
    motion = _motion()
    before = motion.positions.copy()
    for path in (toml, csv):
        rows = read_plan(path)
        assert [r.method for r in rows] == ["linear", "pchip"]
        assert rows[1].points == ["B", "C"] and rows[1].frames == (1, 250)
        assert rows[0].options == {"max_error": 1000}
        out, reports = apply_plan(motion, rows)
        np.testing.assert_array_equal(motion.positions, before)
        # A by linear interpolation (checked against numpy's), B by the second row, C not at all
        # (its gap lies outside frames 1..250).
        t = np.arange(400)
        seen = ~np.isnan(before[:, 0, 0])
        expect = np.interp(t[50:60], t[seen], before[seen, 0, 0])
        np.testing.assert_allclose(out.positions[50:60, 0, 0], expect)
        assert out.filled[200:220, 1].all() and not out.filled[:, 2].any()
        assert out.filled.sum() == 30
        done = {g.point: g.method for r in reports for g in r.gaps if g.filled}
        assert done == {"A": "linear", "B": "pchip"}


def test_bad_plans_are_one_clear_error(tmp_path: Path) -> None:
    bad = {
        "a.toml": "[fill]\npoints = 3\n",
        "b.toml": "[[fill]]\nframes = 'x'\n",
        "c.csv": "points,frames\nA,1-3\n",
        "d.csv": "points\n",
    }
    for name, text in bad.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(FormatError):
            read_plan(tmp_path / name)
    with pytest.raises(InputError):
        read_plan(tmp_path / "plan.yaml")
    (tmp_path / "e.toml").write_text('[[fill]]\npoints = ["nope"]\n')
    with pytest.raises(InputError):
        apply_plan(_motion(), read_plan(tmp_path / "e.toml"))


def test_cli_plan(tmp_path: Path) -> None:
    src, out, plan = tmp_path / "m.npz", tmp_path / "o.npz", tmp_path / "p.csv"
    rankfill.write(_motion(), src)
    plan.write_text("points,method,max_error\nA;B;C,pchip,none\n")
    res = CliRunner().invoke(app, ["fill", str(src), "-o", str(out), "--plan", str(plan), "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.stdout)
    assert len(rep["plan"]) == 1 and rankfill.read(out).filled.sum() == 40
    res = CliRunner().invoke(
        app, ["fill", str(src), "-o", str(out), "--plan", str(plan), "--points", "A"]
    )
    assert res.exit_code == 2


def test_rows_are_checked_when_read_and_a_prior_is_a_path(tmp_path: Path) -> None:
    bad = {
        "progress.toml": "[[fill]]\nprogress = 5\n",  # the caller's callback, not a fill option
        "option.toml": '[[fill]]\nmethod = "pchip"\nlam = 3\n',  # pchip takes no options
        "value.csv": "points,max_error\nA,lots\n",
        "prior.toml": '[[fill]]\nprior = "nowhere.prior"\n',
    }
    for name, text in bad.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(FormatError, match=r"#1|line 2") as info:
            read_plan(tmp_path / name)
        assert name in str(info.value)
    walk = rankfill.read(rankfill.data.CMU_07_01_AMC)
    (tmp_path / "lib").mkdir()
    rankfill.Prior.build([walk]).save(tmp_path / "lib" / "walk.prior")
    (tmp_path / "p.toml").write_text('[[fill]]\nprior = "lib/walk.prior"\n')
    rows = read_plan(tmp_path / "p.toml")
    assert isinstance(rows[0].options["prior"], rankfill.Prior)
    # A joint missing for the whole take is placed from the plan's prior (not left missing).
    holed = walk.copy()
    holed.positions[:, walk.point_names.index("lradius")] = np.nan
    out, _ = apply_plan(holed, rows)
    assert not out.missing[:, walk.point_names.index("lradius")].any()


def test_cli_refuses_fill_options_beside_a_plan(tmp_path: Path) -> None:
    # They were silently ignored: --exclude A still filled A, --max-error 1 accepted any error.
    src, out, plan = tmp_path / "m.npz", tmp_path / "o.npz", tmp_path / "p.csv"
    rankfill.write(_motion(), src)
    plan.write_text("points,method\nA;B;C,pchip\n")
    for extra in (["--exclude", "A"], ["--max-error", "1"], ["-m", "pchip"], ["--fill-all"]):
        res = CliRunner().invoke(
            app, ["fill", str(src), "-o", str(out), "--plan", str(plan), *extra]
        )
        assert res.exit_code == 2 and not out.exists(), res.output
        shown = "--method" if extra[0] == "-m" else extra[0]
        assert shown in res.output and "Traceback" not in res.output
