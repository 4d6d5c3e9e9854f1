"""The HTML viewer: its geometry helpers, the page it writes, and the page in a real browser."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

import rankfill
from rankfill import data
from rankfill.errors import InputError
from rankfill.viz.viewer import (
    FILLED,
    INTERPOLATED,
    MISSING,
    OBSERVED,
    decode_positions,
    decode_status,
    neighbour_edges,
    page_data,
    vertical_axis,
    write_viewer,
)

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-quic",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
]


@contextmanager
def browser_page(sync_api: Any, height: int) -> Iterator[tuple[Any, list[str]]]:
    """A page of headless Chromium, 1300 px wide, and the list its script and console errors
    go to (a viewer that draws but threw must fail its test); closed after the block."""
    errors: list[str] = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1300, "height": height})
            page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
            page.on(
                "console",
                lambda m: errors.append(f"console: {m.text}") if m.type == "error" else None,
            )
            yield page, errors
        finally:
            browser.close()


def _markers(n_frames: int = 30, n_points: int = 12, seed: int = 0) -> rankfill.Motion:
    rng = np.random.default_rng(seed)
    base = rng.normal(0, 300, (n_points, 3))
    pos = base[None] + rng.normal(0, 1, (n_frames, n_points, 3))
    return rankfill.Motion(pos, [f"M{i}" for i in range(n_points)], 100.0, "mm")


def test_neighbour_edges_join_every_marker_to_its_nearest() -> None:
    m = _markers()
    edges = neighbour_edges(m)
    n = m.n_points
    assert len(edges) == n - 1
    graph = coo_matrix((np.ones(len(edges)), np.asarray(edges).T), shape=(n, n))
    assert connected_components(graph, directed=False)[0] == 1
    mean = m.positions.mean(axis=0)
    dist = np.linalg.norm(mean[:, None] - mean[None], axis=2) + np.eye(n) * 1e9
    for p in range(n):
        q = int(np.argmin(dist[p]))
        assert (min(p, q), max(p, q)) in edges


def test_neighbour_edges_use_frames_where_markers_are_seen() -> None:
    m = _markers()
    pos = m.positions.copy()
    pos[:10, 3] = np.nan  # marker 3 appears late; frames 10.. are the reference
    pos[:, 7] = np.nan  # marker 7 is never seen
    edges = neighbour_edges(m.replace(positions=pos))
    touched = {p for e in edges for p in e}
    assert 3 in touched and 7 not in touched
    assert len(edges) == m.n_points - 2


def test_vertical_axis_of_real_takes() -> None:
    assert vertical_axis(data.load_cmu_07_01()) == 1  # ASF/AMC: y up
    assert vertical_axis(data.load_sample_c3d()) == 2  # Vicon C3D: z up


def _plotly_copies(text: str) -> int:
    from plotly.offline import get_plotlyjs

    return text.count(get_plotlyjs()[:60])


def test_long_take_page_holds_every_frame_and_stays_small(tmp_path: Path) -> None:
    # 60 s, 40 markers, 120 Hz, with gaps filled all over the take.
    rng = np.random.default_rng(5)
    n, p = 7200, 40
    t = np.arange(n) / 120
    base = rng.normal(0, 300, (p, 3)) + np.array([0.0, 0.0, 1000.0])
    pos = base[None] + 200 * np.sin(2 * np.pi * 0.5 * t)[:, None, None] * rng.normal(0, 1, (p, 3))
    filled = np.zeros((n, p), bool)
    for _ in range(300):  # 300 short gaps, filled
        a, q = int(rng.integers(0, n - 30)), int(rng.integers(0, p))
        filled[a : a + int(rng.integers(1, 30)), q] = True
    pos[rng.random((n, p)) < 0.01] = np.nan  # and some left missing
    filled &= ~np.isnan(pos).any(axis=2)
    m = rankfill.Motion(pos, [f"M{i:02d}" for i in range(p)], 120.0, "mm", filled=filled)
    m.fill_report = object()  # made by a fill: its marks are rankfill's
    out = write_viewer(m, tmp_path / "long.html", title="long")
    text = out.read_text()
    assert out.stat().st_size <= 10_000_000
    assert _plotly_copies(text) == 1
    d = page_data(out)["motions"][0]
    status = decode_status(d)
    assert status.shape == (n, p)  # every frame is in the page
    assert np.array_equal(status == FILLED, filled)  # every filled sample, drawn as filled
    back = decode_positions(d)
    extent = np.nanmax(pos, axis=(0, 1)) - np.nanmin(pos, axis=(0, 1))
    assert np.array_equal(np.isnan(back).any(axis=2), m.missing)
    assert np.nanmax(np.abs(back - pos) / extent) <= 1.0 / 65534
    with pytest.raises(rankfill.OutputError):  # never over its own input
        write_viewer(rankfill.read(data.TENNIS_NAN_C3D), data.TENNIS_NAN_C3D)


def test_opens_on_a_frame_where_something_is_seen(tmp_path: Path) -> None:
    m = _markers(40)
    pos = m.positions.copy()
    pos[:7] = np.nan
    out = write_viewer(m.replace(positions=pos), tmp_path / "late.html")
    assert page_data(out)["start"] == 7
    assert 'value="7"' in out.read_text()


def test_compare_must_be_the_same_take(tmp_path: Path) -> None:
    m = _markers(30)
    with pytest.raises(InputError, match="same frames"):
        write_viewer(m, tmp_path / "a.html", compare=m.select_frames(0, 20))
    other = m.replace(point_names=[f"N{i}" for i in range(m.n_points)])
    with pytest.raises(InputError, match="points"):
        write_viewer(m, tmp_path / "b.html", compare=other)
    # Another unit is converted, not drawn at 1/1000 of the size.
    out = write_viewer(m, tmp_path / "c.html", compare=m.to_units("m"))
    both = page_data(out)["motions"]
    np.testing.assert_allclose(decode_positions(both[1]), decode_positions(both[0]), atol=0.02)
    assert both[1]["units"] == "mm"


def test_file_interpolated_samples_are_not_called_rankfill_fills(tmp_path: Path) -> None:
    motion = data.load_sample_c3d()  # its C3D marks 3 samples interpolated (residual word 0)
    assert motion.filled.sum() == 3
    d = page_data(write_viewer(motion, tmp_path / "in.html"))["motions"][0]
    st = decode_status(d)
    assert (st == INTERPOLATED).sum() == 3 and not (st == FILLED).any()
    filled = rankfill.fill(motion, method="pchip")
    page = write_viewer(filled, tmp_path / "out.html", compare=motion)
    res, inp = (decode_status(x) for x in page_data(page)["motions"])
    assert np.array_equal(res == INTERPOLATED, motion.filled)
    assert np.array_equal(res == FILLED, filled.filled & ~motion.filled)
    assert np.array_equal(inp == MISSING, motion.missing) and (inp == OBSERVED).sum() > 0
    # A C3D rankfill wrote says who filled it: read back, its fills are still rankfill's.
    back = rankfill.read(rankfill.write(filled, tmp_path / "filled.c3d"))
    st2 = decode_status(page_data(write_viewer(back, tmp_path / "back.html"))["motions"][0])
    assert (st2 == FILLED).sum() == int(filled.filled.sum())


def test_frames_numbered_as_the_file_numbers_them(tmp_path: Path) -> None:
    m = _markers(30).replace(first_frame=695)
    out = write_viewer(m, tmp_path / "n.html")
    assert page_data(out)["motions"][0]["firstFrame"] == 695
    assert "695-724" in out.read_text()


def test_no_point_name_can_end_or_comment_out_the_data_block(tmp_path: Path) -> None:
    """Only ``</`` was escaped: a name holding ``<!--<script>`` put the HTML parser into an
    escaped state, the data block never closed, and the page was blank (an audit)."""
    names = ["<!--<script>", "</script><b>x</b>", "a & b > c", *[f"M{i}" for i in range(9)]]
    m = _markers(30).replace(point_names=names)
    out = write_viewer(m, tmp_path / "hostile.html")
    text = out.read_text()
    tag = '<script type="application/json" id="rankfill-data">'
    block = text[text.index(tag) + len(tag) : text.index("</script>", text.index(tag))]
    assert not any(c in block for c in "<>&")
    assert page_data(out)["motions"][0]["names"][:3] == names[:3]


@pytest.mark.browser
def test_viewer_in_a_real_browser(tmp_path: Path) -> None:
    if not CHROMIUM.exists():
        pytest.skip("needs Debian's chromium at /usr/bin/chromium")
    sync_api = pytest.importorskip("playwright.sync_api")
    from matplotlib.image import imread

    motion = data.load_sample_c3d()
    filled = rankfill.fill(motion, method="pchip")
    page_path = write_viewer(filled, tmp_path / "view.html", compare=motion)

    with browser_page(sync_api, 1500) as (page, errors):
        page.goto(page_path.resolve().as_uri())
        page.wait_for_selector("#rankfill-3d .main-svg", timeout=30_000)
        page.wait_for_selector("#rankfill-trajectories .main-svg", timeout=30_000)
        page.wait_for_timeout(300)
        shot = tmp_path / "view.png"
        page.screenshot(path=str(shot), full_page=True)
        boxes = {
            div: page.locator(f"#{div}").bounding_box()
            for div in ("rankfill-3d", "rankfill-trajectories")
        }
        visible = page.evaluate(
            "() => document.getElementById('rankfill-trajectories').data"
            ".filter(t => t.visible === true).length"
        )
        # Clicks through the DOM: no actionability waits on a page busy with WebGL frames.
        page.evaluate("() => document.getElementById('rf-play').click()")
        page.wait_for_timeout(800)
        page.evaluate("() => document.getElementById('rf-pause').click()")
        active = page.evaluate("() => parseInt(document.getElementById('rf-frame').value)")
        shown = page.evaluate(
            "() => document.getElementById('rankfill-3d').data"
            ".reduce((n, t) => n + (t.x ? t.x.length : 0), 0)"
        )

    assert not errors, errors
    full = imread(shot)
    assert full.std() > 0.05, "the page screenshot is blank"

    def colour_pixels(div: str, rgb: tuple[int, int, int]) -> int:
        box = boxes[div]
        assert box is not None
        x, y, w, h = (int(box[k]) for k in ("x", "y", "width", "height"))
        region = full[y : y + h, x : x + w, :3] * 255
        return int((np.abs(region - np.asarray(rgb)).max(axis=2) < 40).sum())

    # The WebGL scenes drew blue observed markers; the trajectories show orange filled samples.
    assert colour_pixels("rankfill-3d", (31, 119, 180)) > 50
    assert colour_pixels("rankfill-trajectories", (232, 89, 12)) > 50
    assert visible == 12  # x, y, z x (observed, filled) x two motions, for one point
    assert active > 0, "Play did not advance the animation"
    assert shown > 0
