"""The viewer of ``fill --report`` and ``clean --report``: each gap's predicted error and fate,
the repairs of a clean marked, the overlay view; in the page's data and in a real browser."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill import data
from rankfill.cli import app
from rankfill.errors import InputError
from rankfill.fill import FillReport, GapReport
from rankfill.motion import find_gaps
from rankfill.viz.viewer import (
    FILLED,
    MISSING,
    TABLE_ROWS,
    decode_status,
    page_data,
    write_viewer,
)
from test_viewer import CHROMIUM, browser_page

FIRST = 500  # the file numbers its first frame 500: every frame shown must say so


@pytest.fixture(scope="module")
def sample() -> rankfill.Motion:
    return data.load_sample_c3d().replace(first_frame=FIRST)


@pytest.fixture(scope="module")
def filled(sample: rankfill.Motion) -> rankfill.Motion:
    # The safe defaults leave some of this take's gaps missing (predicted error too large).
    out = rankfill.fill(sample)
    assert any(not g.filled for g in out.fill_report.gaps)
    assert any(g.filled for g in out.fill_report.gaps)
    return out


@pytest.fixture(scope="module")
def damaged(sample: rankfill.Motion) -> rankfill.Motion:
    """The sample, a spike in LFT3 (array frame 40) and RAR2/RAR3 swapped in array frames 50-59."""
    pos = sample.positions.copy()
    names = list(sample.point_names)
    pos[40, names.index("LFT3")] += 80.0
    i, j = names.index("RAR2"), names.index("RAR3")
    pos[50:60, [i, j]] = pos[50:60, [j, i]]
    return sample.replace(positions=pos)


def _rows(text: str, cls: str) -> list[str]:
    return re.findall(rf"<tr class='{cls}[^']*'.*?</tr>", text)


def test_fill_page_has_every_gap_its_prediction_and_fate(
    tmp_path: Path, sample: rankfill.Motion, filled: rankfill.Motion
) -> None:
    out = write_viewer(filled, tmp_path / "f.html", compare=sample)
    d = page_data(out)
    gaps = filled.fill_report.gaps
    assert len(d["gaps"]) == len(gaps)
    status = decode_status(d["motions"][0])
    names = list(filled.point_names)
    for g, e in zip(gaps, d["gaps"], strict=True):
        p = names.index(g.point)
        assert e["p"] == p and (e["a"], e["b"]) == (g.start, g.stop)
        # Frames in the file's numbering: array index + the file's first frame number.
        assert (e["first"], e["last"]) == (FIRST + g.start, FIRST + g.stop - 1)
        # What the page says was done is what the samples show.
        want = FILLED if g.filled else MISSING
        assert (status[g.start : g.stop, p] == want).all(), g
        if g.predicted_rmse_mm is not None:
            assert e["pred"] == pytest.approx(g.predicted_rmse_mm, abs=0.006)
    text = out.read_text()
    rows = _rows(text, "rf-gap-row")
    assert len(rows) == len(gaps)
    left = [g for g in gaps if not g.filled]
    left_rows = _rows(text, "rf-gap-row rf-left")
    assert len(left_rows) == len(left)
    # Left-missing gaps head the table, each with its frames and its reason.
    assert rows[: len(left)] == left_rows
    for g in left:
        assert any(
            f">{g.point}<" in r and f">{g.first_frame}-{g.last_frame}<" in r and "LEFT MISSING" in r
            for r in left_rows
        )
        assert g.reason is not None and g.reason.split(" ")[0] in text
    # The point menu says how many gaps each point has and how many were left.
    point = left[0].point
    n_left = sum(g.point == point for g in left)
    option = re.search(rf"<option value=\"{names.index(point)}\"[^>]*>([^<]*)<", text)
    assert option is not None and f"{n_left} LEFT MISSING" in option.group(1)


def test_a_motion_without_a_fill_report_has_no_gap_table(
    tmp_path: Path, sample: rankfill.Motion
) -> None:
    out = write_viewer(sample, tmp_path / "in.html")
    assert page_data(out)["gaps"] == [] and "rf-gaps" not in out.read_text()


def test_many_gaps_keep_the_page_small(tmp_path: Path) -> None:
    # 60 s x 40 markers at 120 Hz with about 3000 gaps in its fill report.
    rng = np.random.default_rng(3)
    n, p = 7200, 40
    pos = rng.normal(0, 300, (p, 3))[None] + rng.normal(0, 5, (n, p, 3))
    hole = rng.random((n, p)) < 0.01
    pos[hole] = np.nan
    names = [f"M{i:02d}" for i in range(p)]
    m = rankfill.Motion(pos, names, 120.0, "mm")
    report = FillReport(method="test")
    for q in range(p):
        for a, b in find_gaps(hole[:, q]):
            report.gaps.append(
                GapReport(names[q], a, b, a, b - 1, (b - a) / 120, "pchip", 1.0, False, "test")
            )
    m.fill_report = report
    out = write_viewer(m, tmp_path / "many.html")
    assert len(report.gaps) > TABLE_ROWS
    assert out.stat().st_size <= 10_000_000
    text = out.read_text()
    assert len(_rows(text, "rf-gap-row")) == TABLE_ROWS
    assert f"and {len(report.gaps) - TABLE_ROWS} more" in text
    assert len(page_data(out)["gaps"]) == len(report.gaps)  # the bands: every gap


def test_clean_page_marks_its_repairs(tmp_path: Path, damaged: rankfill.Motion) -> None:
    res = rankfill.clean(damaged)
    events = [e.as_dict() for e in res.report.events]
    kinds = sorted(e["kind"] for e in events)
    assert kinds == ["spike", "swap"], events
    out = write_viewer(res, tmp_path / "c.html", compare=damaged, events=events)
    d = page_data(out)
    names = list(res.point_names)
    for e, mark in zip(events, d["events"], strict=True):
        assert mark["points"] == [names.index(n) for n in e["points"]]
        assert (mark["a"], mark["b"]) == (e["first_frame"] - FIRST, e["last_frame"] - FIRST + 1)
    spike = next(e for e in d["events"] if e["kind"] == "spike")
    assert (spike["a"], spike["points"]) == (40, [names.index("LFT3")])
    # The page opens on the first repair and its point.
    assert d["start"] == min(e["a"] for e in d["events"])
    assert d["point"] == d["events"][0]["points"][0]
    text = out.read_text()
    rows = _rows(text, "rf-event-row")
    assert len(rows) == 2 and any("RAR2, RAR3" in r and ">550-559<" in r for r in rows)
    # The spike's sample is rankfill's fill, not an interpolation of the input file.
    st = decode_status(d["motions"][0])
    assert st[40, names.index("LFT3")] == FILLED
    with pytest.raises(InputError, match="not in the motion"):
        write_viewer(res, tmp_path / "x.html", events=[{**events[0], "points": ["nope"]}])
    with pytest.raises(InputError, match="outside the take"):
        write_viewer(res, tmp_path / "x.html", events=[{**events[0], "first_frame": 1}])


def test_overlay_draws_both_in_one_scene(tmp_path: Path, sample: rankfill.Motion) -> None:
    filled = rankfill.fill(sample, method="pchip")
    side = page_data(write_viewer(filled, tmp_path / "s.html", compare=sample))
    over = page_data(write_viewer(filled, tmp_path / "o.html", compare=sample, overlay=True))
    assert "scene2" in side["layout3d"] and "scene2" not in over["layout3d"]
    assert over["overlay"] is True and len(over["motions"]) == 2
    with pytest.raises(InputError, match="overlay"):
        write_viewer(filled, tmp_path / "n.html", overlay=True)


def test_cli_clean_report_and_view_overlay(tmp_path: Path, damaged: rankfill.Motion) -> None:
    src = rankfill.write(damaged, tmp_path / "damaged.c3d")
    runner = CliRunner()
    res = runner.invoke(
        app,
        ["clean", str(src), "-o", str(tmp_path / "fixed.c3d"), "--report",
         str(tmp_path / "r.html")],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    d = page_data(tmp_path / "r.html")
    assert sorted(e["kind"] for e in d["events"]) == ["spike", "swap"]
    res = runner.invoke(
        app,
        ["view", str(tmp_path / "fixed.c3d"), "-c", str(src), "--overlay", "-o",
         str(tmp_path / "o.html"), "--quiet"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert page_data(tmp_path / "o.html")["overlay"] is True
    res = runner.invoke(app, ["view", str(src), "--overlay", "-o", str(tmp_path / "n.html")])
    assert res.exit_code == 2 and "--compare" in res.output


@pytest.mark.browser
def test_report_pages_in_a_real_browser(
    tmp_path: Path, sample: rankfill.Motion, filled: rankfill.Motion, damaged: rankfill.Motion
) -> None:
    if not CHROMIUM.exists():
        pytest.skip("needs Debian's chromium at /usr/bin/chromium")
    sync_api = pytest.importorskip("playwright.sync_api")
    from matplotlib.image import imread

    fill_page = write_viewer(filled, tmp_path / "fill.html", compare=sample)
    cleaned = rankfill.clean(damaged)
    events = [e.as_dict() for e in cleaned.report.events]
    clean_page = write_viewer(cleaned, tmp_path / "clean.html", compare=damaged, events=events)
    left = [g for g in filled.fill_report.gaps if not g.filled]
    names = list(filled.point_names)

    got: dict[str, object] = {}
    with browser_page(sync_api, 1900) as (page, errors):
        page.goto(fill_page.resolve().as_uri())
        page.wait_for_selector("#rankfill-trajectories .main-svg", timeout=30_000)
        got["gap_rows"] = page.locator("#rf-gaps tr.rf-gap-row").count()
        got["left_rows"] = page.locator("#rf-gaps tr.rf-left").count()
        # Click the first left-missing row: its point and first frame are shown.
        page.evaluate("() => document.querySelector('#rf-gaps tr.rf-left').click()")
        page.wait_for_timeout(500)
        got["point"] = page.evaluate("() => document.getElementById('rf-point').value")
        got["frame"] = page.evaluate("() => document.getElementById('rf-frame').value")
        got["label"] = page.evaluate("() => document.getElementById('rf-frame-label').textContent")
        got["notes"] = page.evaluate(
            "() => Array.from(document.querySelectorAll("
            "'#rankfill-trajectories .annotation-text')).map(n => n.textContent)"
        )
        page.screenshot(path=str(tmp_path / "fill.png"), full_page=True)
        got["fill_box"] = page.locator("#rankfill-trajectories").bounding_box()

        page.goto(clean_page.resolve().as_uri())
        page.wait_for_selector("#rankfill-trajectories .main-svg", timeout=30_000)
        page.wait_for_timeout(300)
        got["event_rows"] = page.locator("#rf-events tr.rf-event-row").count()
        got["clean_label"] = page.evaluate(
            "() => document.getElementById('rf-frame-label').textContent"
        )
        got["rings"] = page.evaluate(
            "() => document.getElementById('rankfill-3d').data"
            ".filter(t => t.name === 'spike' || t.name === 'swap')"
            ".reduce((n, t) => n + t.x.length, 0)"
        )
        page.screenshot(path=str(tmp_path / "clean.png"), full_page=True)
        got["clean_box"] = page.locator("#rankfill-trajectories").bounding_box()

    assert not errors, errors
    assert got["gap_rows"] == len(filled.fill_report.gaps)
    assert got["left_rows"] == len(left)
    first = max(left, key=lambda g: g.predicted_rmse_mm or 0.0)  # the table's first row
    assert got["point"] == str(names.index(first.point))
    assert got["frame"] == str(first.start)
    assert str(got["label"]).startswith(f"frame {first.first_frame} ")
    assert any(str(n).startswith("left") for n in got["notes"])  # type: ignore[attr-defined]
    assert got["event_rows"] == 2
    spike = next(e for e in events if e["kind"] == "spike")
    assert f"frame {spike['first_frame']} " in str(got["clean_label"])
    assert "spike of LFT3" in str(got["clean_label"])
    assert int(got["rings"]) >= 2  # type: ignore[call-overload]  # in both panels

    def colour_pixels(shot: str, box: object, rgb: tuple[int, int, int]) -> int:
        """Pixels showing ``rgb`` at some opacity (at least 0.1) over a light grey or white: the
        bands are translucent, and how a renderer stacks them over the grey missing-sample band
        changes with its version (plotly 7 drew none of them in the pure colour)."""
        full = imread(tmp_path / shot)
        assert isinstance(box, dict)
        x, y, w, h = (int(box[k]) for k in ("x", "y", "width", "height"))
        px = full[y : y + h, x : x + w, :3].reshape(-1, 3) * 255
        # Each pixel as alpha * rgb + k (k = (1 - alpha) * background, the same in every
        # channel): least squares for (alpha, k), then the fit and the background checked.
        design = np.stack([np.asarray(rgb, dtype=float), np.ones(3)], axis=1)
        coef, *_ = np.linalg.lstsq(design, px.T, rcond=None)
        alpha, k = coef
        fit = np.abs(design @ coef - px.T).max(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            background = np.where(alpha < 0.98, k / (1 - alpha), 255.0)
        return int(((fit < 8) & (alpha >= 0.1) & (alpha <= 1.05) & (background > 150)).sum())

    # Red bands over the gaps left missing; pink bands over the spike in both panels, and none
    # on the fill page, which has no spike (measured: 49 034 red and 3 670 pink pixels where
    # the bands are, 33 pink on the fill page).
    assert colour_pixels("fill.png", got["fill_box"], (224, 49, 49)) > 5000
    assert colour_pixels("clean.png", got["clean_box"], (214, 51, 108)) > 1000
    assert colour_pixels("fill.png", got["fill_box"], (214, 51, 108)) < 500
