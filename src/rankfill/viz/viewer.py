"""The interactive viewer: one self-contained HTML page per motion (``rankfill view``).

The page has a 3-D stick-figure animation (play/pause, a frame slider over every frame, numbered
as the file numbers its frames) and, below it, per-point trajectory plots (x, y, z over the
frames) with gaps shaded and filled spans highlighted; a menu picks the point. With ``compare`` a
second motion of the same frames and points (e.g. the input of a fill) is shown side by side.

Size: plotly.js (about 4.8 MB) is embedded once, so the page works offline; the motion itself is
embedded once too, as 16-bit integers per coordinate (each axis quantised to 1/65534 of the
take's extent along it: 0.15 mm over 10 m) plus one status byte per sample, and the page's
script draws frames and trajectories from it. A 60 s, 40-marker take at 120 Hz is about 7 MB.
No frame is dropped, so every filled sample can be seen in the 3-D view (playback skips frames
only to keep real time; the slider and the arrow keys reach each one).

Samples are told apart: observed, filled by rankfill, and marked interpolated by the input file
itself (a C3D residual word of 0, QTM "Gap-filled"): see :func:`sample_status`.
"""

from __future__ import annotations

import base64
import html
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..io.atomic import atomic_path
from ..motion import Motion, find_gaps
from .plots import FILLED_COLOUR
from .plots import OBSERVED_COLOURS as AXIS_COLOURS

OBSERVED_COLOUR = AXIS_COLOURS[0]
#: Samples the input file itself marks as interpolated (not filled by rankfill).
INTERPOLATED_COLOUR = "#9c36b5"
BONE_COLOUR = "#7f7f7f"
GAP_SHADE = "rgba(120, 120, 120, 0.22)"
FILLED_SHADE = "rgba(232, 89, 12, 0.18)"
INTERPOLATED_SHADE = "rgba(156, 54, 181, 0.16)"
#: Gaps the fill left missing (a safe default refused them): red, not the plain missing grey.
UNFILLED_COLOUR = "#e03131"
UNFILLED_SHADE = "rgba(224, 49, 49, 0.30)"
#: Repairs of ``rankfill clean``: spikes and label swaps.
EVENT_COLOURS = {"spike": "#d6336c", "swap": "#0c8599"}
EVENT_SHADES = {"spike": "rgba(214, 51, 108, 0.22)", "swap": "rgba(12, 133, 153, 0.20)"}
#: Rows shown in the page's gap and event tables (the rest are counted; ``--json`` has all).
TABLE_ROWS = 500

#: Values of :func:`sample_status`.
MISSING, OBSERVED, FILLED, INTERPOLATED = 0, 1, 2, 3


# ---------------------------------------------------------------------- geometry helpers
def neighbour_edges(motion: Motion, *, n_reference_frames: int = 10) -> list[tuple[int, int]]:
    """Stick-figure edges for bare markers: a minimum spanning tree of marker distances.

    The tree contains every marker's nearest neighbour and joins the markers into one figure.
    Distances come from the mean positions over the first ``n_reference_frames`` frames in which
    the most markers are observed. A marker missing from all of those but seen elsewhere is
    joined to its nearest neighbour in the frame where it is seen with the most other markers.

    Parameters
    ----------
    motion
        The motion; only its positions are used.
    n_reference_frames
        How many of the best-observed frames (the first ones) to average.

    Returns
    -------
    list of (int, int)
        Sorted point index pairs ``(i, j)`` with ``i < j``; markers never observed get no edge.
    """
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial.distance import pdist, squareform

    observed = ~motion.missing
    counts = observed.sum(axis=1)
    if motion.n_frames == 0 or counts.max() < 2:
        return []
    ref = np.flatnonzero(counts == counts.max())[:n_reference_frames]
    with warnings.catch_warnings():
        # A marker missing in every reference frame gives an all-NaN slice: handled below.
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(np.where(observed[ref, :, None], motion.positions[ref], np.nan), axis=0)
    seen = np.flatnonzero(np.isfinite(mean).all(axis=1))
    dist = squareform(pdist(mean[seen]))
    # Coincident markers would read as "no edge" (0) in the sparse graph; nudge them.
    dist[(dist == 0) & ~np.eye(seen.size, dtype=bool)] = 1e-12
    tree = minimum_spanning_tree(dist).tocoo()
    edges = {
        (int(min(seen[a], seen[b])), int(max(seen[a], seen[b])))
        for a, b in zip(tree.row, tree.col, strict=True)
    }
    late = np.setdiff1d(np.flatnonzero(observed.any(axis=0)), seen)
    for p in late:
        frames = np.flatnonzero(observed[:, p])
        f = int(frames[np.argmax(counts[frames])])
        others = np.flatnonzero(observed[f])
        others = others[others != p]
        if others.size:
            d = np.linalg.norm(motion.positions[f, others] - motion.positions[f, p], axis=1)
            q = int(others[np.argmin(d)])
            edges.add((min(int(p), q), max(int(p), q)))
    return sorted(edges)


def figure_edges(motion: Motion) -> list[tuple[int, int]]:
    """The skeleton's edges when the motion has one, else :func:`neighbour_edges`."""
    if motion.skeleton is not None and motion.skeleton.edges:
        return list(motion.skeleton.edges)
    return neighbour_edges(motion)


def vertical_axis(motion: Motion) -> int:
    """Index (0=x, 1=y, 2=z) of the up axis: the one along which the figure is tallest.

    A standing or walking body is taller than it is wide or deep, so the axis with the largest
    mean within-frame extent is taken as up (C3D files are usually z-up, ASF/AMC and BVH y-up).
    """
    pos = motion.positions
    ok = np.isfinite(pos).all(axis=2).sum(axis=1) >= 2
    if not ok.any():
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        extent = np.nanmax(pos[ok], axis=1) - np.nanmin(pos[ok], axis=1)
    return int(np.argmax(np.nanmean(extent, axis=0)))


def _scene_layout(motions: list[Motion]) -> dict[str, Any]:
    allpos = np.concatenate([m.positions.reshape(-1, 3) for m in motions])
    allpos = allpos[np.isfinite(allpos).all(axis=1)]
    if allpos.size == 0:
        lo, hi = np.zeros(3), np.ones(3)
    else:
        lo, hi = allpos.min(axis=0), allpos.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    pad = 0.05 * span.max()
    lo, hi = lo - pad, hi + pad
    ratio = (hi - lo) / (hi - lo).max()
    up = vertical_axis(motions[0])
    up_vec = {"x": 0.0, "y": 0.0, "z": 0.0}
    up_vec["xyz"[up]] = 1.0
    # Look from the side: along the horizontal axis with the smallest extent of the take.
    horiz = [a for a in range(3) if a != up]
    side = min(horiz, key=lambda a: span[a])
    eye = {"x": 0.0, "y": 0.0, "z": 0.0}
    eye["xyz"[side]] = 1.5
    eye["xyz"[3 - up - side]] = 0.45
    eye["xyz"[up]] = 0.35
    unit = motions[0].units
    axes = {
        f"{c}axis": {
            "range": [float(lo[i]), float(hi[i])],
            "title": {"text": f"{c} ({unit})"},
            "autorange": False,
        }
        for i, c in enumerate("xyz")
    }
    return {
        **axes,
        "aspectmode": "manual",
        "aspectratio": {c: float(ratio[i]) for i, c in enumerate("xyz")},
        "camera": {"up": up_vec, "eye": eye},
    }


# ---------------------------------------------------------------------- what each sample is
def _written_by_rankfill(motion: Motion) -> bool:
    """True when the motion's fill marks are rankfill's own (a rankfill C3D or side file)."""
    from ..io.c3d import PROVENANCE_GROUP, C3DSource
    from ..io.filled_flags import side_path

    src = motion.source
    if isinstance(src, C3DSource):
        prm = src.raw.param(PROVENANCE_GROUP, "METHOD")
        return prm is not None and bool(prm.strings()) and prm.strings()[0] not in ("", "none")
    path = motion.source_path
    return path is not None and side_path(path).is_file()


def sample_status(motion: Motion, compare: Motion | None = None) -> NDArray[np.uint8]:
    """``(F, P)`` status of each sample: :data:`MISSING`, :data:`OBSERVED`, :data:`FILLED` (by
    rankfill) or :data:`INTERPOLATED` (marked so by the input file itself).

    A filled mark is the file's own (a C3D residual word of 0 written by the capture software, a
    QTM "Gap-filled" sample) unless the motion comes from :func:`rankfill.fill`,
    :func:`rankfill.clean` or :func:`rankfill.denoise` (it has a ``fill_report`` or a
    ``report``) or from a file rankfill wrote (``RANKFILL`` C3D group, TRC/CSV side file);
    with ``compare`` (the input of a fill, same points and frames), samples already marked in it
    are the file's too.
    """
    filled = motion.filled & ~motion.missing
    # A result of rankfill's fill, clean or denoise carries its report; a file rankfill wrote
    # says so itself.
    made = motion.fill_report is not None or motion.report is not None
    ours = made or _written_by_rankfill(motion)
    marks = np.zeros_like(filled) if ours else filled.copy()
    if compare is not None and compare.filled.shape == filled.shape:
        marks |= filled & compare.filled
    status = np.full(filled.shape, OBSERVED, dtype=np.uint8)
    status[filled] = FILLED
    status[marks] = INTERPOLATED
    status[motion.missing] = MISSING
    return status


def comparable(motion: Motion, compare: Motion) -> Motion:
    """``compare`` in ``motion``'s units; :class:`InputError` unless it is the same take.

    The viewer shows both side by side frame by frame, so both need the same frames, rate and
    points; another unit is converted.
    """
    same = (
        compare.n_frames == motion.n_frames
        and compare.frame_rate == motion.frame_rate
        and list(compare.point_names) == list(motion.point_names)
    )
    if not same:
        a, b = list(motion.point_names), list(compare.point_names)
        if compare.n_frames != motion.n_frames or compare.frame_rate != motion.frame_rate:
            differs = "the frames or the rate differ"
        elif sorted(a) == sorted(b):
            differs = "the same points in another order"
        else:
            only = [n for n in a if n not in b][:3] or [n for n in b if n not in a][:3]
            differs = f"other points ({', '.join(map(repr, only))}, ...)"
        raise InputError(
            f"cannot compare {_shape(motion)} with {_shape(compare)}: {differs}; the viewer "
            "compares two versions of one take (same frames, rate and points, in one order)"
        )
    return compare if compare.units == motion.units else compare.to_units(motion.units)


def _shape(m: Motion) -> str:
    name = m.source_path.name if m.source_path is not None else "a motion"
    return f"{name} ({m.n_frames} frames x {m.n_points} points @ {m.frame_rate:g} Hz)"


# ---------------------------------------------------------------------- the page
def _script_json(value: object) -> str:
    """``value`` as JSON safe inside a ``<script>`` element: every ``<``, ``>`` and ``&`` as a
    JSON escape, so no name can close the element or open a comment in it (``</script>``,
    ``<!--<script>``: an audit's name left the page blank)."""
    text = json.dumps(value, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def write_viewer(
    motion: Motion,
    path: str | Path,
    *,
    compare: Motion | None = None,
    title: str | None = None,
    labels: Sequence[str] | None = None,
    events: Sequence[dict[str, Any]] | None = None,
    overlay: bool = False,
) -> Path:
    """Write a self-contained interactive HTML viewer of ``motion``.

    Parameters
    ----------
    motion
        The motion to show. Samples marked in ``motion.filled`` are drawn in a distinct colour
        (one for rankfill's fills, another for samples the input file marks as interpolated, see
        :func:`sample_status`); missing (NaN) samples are absent.
    path
        Output ``.html`` file, written atomically.
    compare
        A second version of the same take shown side by side (``rankfill fill --report`` passes
        the input): same frames, rate and points, else :class:`InputError`; another unit is
        converted.
    title
        Page title; the source file name by default.
    labels
        Captions of the two panels; ``("result", "input")`` with ``compare``, else the title.
    events
        Repairs to mark (``rankfill clean --report`` passes its report's events): dicts with
        ``kind`` ("spike", "swap"), ``points`` (names), ``first_frame`` and ``last_frame`` (the
        file's numbering, inclusive), ``action`` and optionally ``size_mm``. Their frames are
        banded in the trajectories of their points, their points ringed in the 3-D view, and an
        events table lists them. Unknown point names or frames outside the take are an
        :class:`InputError`.
    overlay
        With ``compare``: draw both in one 3-D scene (``compare`` pale) instead of side by side.

    When ``motion`` comes from :func:`rankfill.fill` (it has a ``fill_report`` with ``gaps``),
    each gap's predicted error and what was done (filled, or left missing and why) is shown: in
    the point menu, as labels over the trajectories, as red bands over gaps left missing, and in
    a gap table (frames in the file's numbering).

    Returns
    -------
    Path
        The written file.

    Examples
    --------
    >>> import rankfill
    >>> from rankfill.viz.viewer import write_viewer
    >>> m = rankfill.data.load_sample_c3d()
    >>> write_viewer(rankfill.fill(m), "filled.html", compare=m)  # doctest: +SKIP
    """
    from plotly.offline import get_plotlyjs

    out = Path(path)
    if motion.n_frames == 0 or motion.n_points == 0:
        raise InputError(f"{out}: nothing to show: the motion has no frames or no points")
    if compare is not None:
        compare = comparable(motion, compare)
    motions = [motion] if compare is None else [motion, compare]
    if title is None:
        src = motion.source_path
        title = src.name if src is not None else "rankfill motion"
    if labels is None:
        labels = ["result", "input"] if compare is not None else [title]
    if len(labels) < len(motions):
        raise InputError(f"need {len(motions)} labels, got {len(labels)}")
    if overlay and compare is None:
        raise InputError("overlay needs a second motion to compare with")
    statuses = [sample_status(motion, compare)] + ([sample_status(compare)] if compare else [])
    seen = statuses[0] != MISSING
    # Open on the first frame where something is seen (frame 0 may hold no marker at all), or
    # on the first repair when there are some.
    start = int(np.argmax(seen.any(axis=1))) if seen.any() else 0
    gaps = _gap_entries(motion)
    marks = _event_entries(motion, events or [])
    if marks:
        start = min(e["a"] for e in marks)
    blob = {
        "motions": [
            _encode(m, st, lbl) for m, st, lbl in zip(motions, statuses, labels, strict=False)
        ],
        "start": start,
        "point": _first_point(motion, statuses[0], marks),
        "layout3d": _layout3d(motions, list(labels), overlay=overlay),
        "overlay": overlay,
        "gaps": gaps,
        "events": marks,
        "layoutTraj": _trajectory_layout(motions, list(labels)),
        "colours": {
            "observed": OBSERVED_COLOUR,
            "filled": FILLED_COLOUR,
            "interpolated": INTERPOLATED_COLOUR,
            "bone": BONE_COLOUR,
            "axes": list(AXIS_COLOURS),
            "gapShade": GAP_SHADE,
            "filledShade": FILLED_SHADE,
            "interpolatedShade": INTERPOLATED_SHADE,
            "unfilled": UNFILLED_COLOUR,
            "unfilledShade": UNFILLED_SHADE,
            "event": EVENT_COLOURS,
            "eventShade": EVENT_SHADES,
        },
    }
    options = "".join(
        f'<option value="{p}"{" selected" if p == blob["point"] else ""}>'
        f"{html.escape(_caption(motion, statuses[0], p, gaps))}</option>"
        for p in range(motion.n_points)
    )
    page = _PAGE.format(
        title=html.escape(title),
        plotlyjs=get_plotlyjs(),
        summary=_summary_html(motions, list(labels), statuses),
        n_last=motion.n_frames - 1,
        start=start,
        options=options,
        gap_table=_gap_table_html(motion, gaps),
        event_table=_event_table_html(motion, marks),
        data=_script_json(blob),
        player=_PLAYER_JS,
    )
    with atomic_path(out, protect=[m.source_path for m in motions]) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return out


def _b64(a: NDArray[Any]) -> str:
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode("ascii")


def _encode(m: Motion, status: NDArray[np.uint8], label: str) -> dict[str, Any]:
    """The motion as the page's script reads it: 16-bit coordinates and one status byte each.

    Each axis is quantised to 65534 steps between its smallest and largest value in the take
    (``value = lo + (q + 32767) * step``); -32768 marks a missing sample.
    """
    pos = m.positions
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lo = np.nan_to_num(np.nanmin(pos.reshape(-1, 3), axis=0))
        hi = np.nan_to_num(np.nanmax(pos.reshape(-1, 3), axis=0))
    step = np.where(hi > lo, (hi - lo) / 65534.0, 1.0)
    q = np.rint((pos - lo) / step) - 32767
    q = np.where(np.isnan(pos), -32768, np.clip(np.nan_to_num(q), -32767, 32767))
    return {
        "label": label,
        "names": list(m.point_names),
        "firstFrame": int(m.first_frame),
        "rate": float(m.frame_rate),
        "units": m.units,
        "lo": [float(v) for v in lo],
        "step": [float(v) for v in step],
        "pos": _b64(q.astype("<i2")),
        "status": _b64(status.astype(np.uint8)),
        "edges": [list(e) for e in figure_edges(m)],
    }


def decode_positions(entry: dict[str, Any]) -> NDArray[np.float64]:
    """Positions ``(F, P, 3)`` from one motion of :func:`page_data` (NaN where missing)."""
    q = np.frombuffer(base64.b64decode(entry["pos"]), dtype="<i2").astype(np.float64)
    n_points = len(entry["names"])
    q = q.reshape(-1, n_points, 3)
    out = np.asarray(entry["lo"]) + (q + 32767) * np.asarray(entry["step"])
    out[q == -32768] = np.nan
    return np.asarray(out, dtype=np.float64)


def decode_status(entry: dict[str, Any]) -> NDArray[np.uint8]:
    """Sample status ``(F, P)`` (see :func:`sample_status`) from one motion of :func:`page_data`."""
    raw = np.frombuffer(base64.b64decode(entry["status"]), dtype=np.uint8)
    return raw.reshape(-1, len(entry["names"]))


def page_data(path: str | Path) -> dict[str, Any]:
    """The data blob embedded in a viewer page, for tests and tools (not for round trips)."""
    text = Path(path).read_text(encoding="utf-8")
    tag = '<script type="application/json" id="rankfill-data">'
    start = text.index(tag) + len(tag)
    end = text.index("</script>", start)
    data: dict[str, Any] = json.loads(text[start:end])
    return data


def _first_point(m: Motion, status: NDArray[np.uint8], events: list[dict[str, Any]]) -> int:
    """The point shown first: the first repair's, else :func:`_default_point` (gaps left
    missing are a click away in the gap table)."""
    for e in events:
        if e["points"]:
            return int(e["points"][0])
    return _default_point(m, status)


def _default_point(m: Motion, status: NDArray[np.uint8]) -> int:
    """The point worth looking at first: most filled samples, else most missing, else the first."""
    filled = (status >= FILLED).sum(axis=0)
    if filled.max() > 0:
        return int(np.argmax(filled))
    missing = (status == MISSING).sum(axis=0)
    observed_any = (status != MISSING).any(axis=0)
    if (missing * observed_any).max() > 0:
        return int(np.argmax(missing * observed_any))
    return 0


def _caption(
    m: Motion, status: NDArray[np.uint8], p: int, gaps: list[dict[str, Any]] | None = None
) -> str:
    mine = [g for g in gaps or [] if g["p"] == p]
    theirs = int((status[:, p] == INTERPOLATED).sum())
    extra = f", {theirs} interpolated in the file" if theirs else ""
    if not mine:
        n_gaps = len(find_gaps(status[:, p] != OBSERVED))
        ours = int((status[:, p] == FILLED).sum())
        return f"{m.point_names[p]} ({n_gaps} gaps, {ours} filled{extra})"
    done = [g for g in mine if g["filled"]]
    left = len(mine) - len(done)
    preds = [g["pred"] for g in done if g["pred"] is not None]
    worst = f", worst predicted {max(preds):.1f} mm" if preds else ""
    unfilled = f", {left} LEFT MISSING" if left else ""
    return f"{m.point_names[p]} ({len(mine)} gaps: {len(done)} filled{worst}{unfilled}{extra})"


def _gap_entries(m: Motion) -> list[dict[str, Any]]:
    """The fill report's gaps as the page uses them (array indices, point index), or ``[]``."""
    rep = m.fill_report
    index = {n: i for i, n in enumerate(m.point_names)}
    out = []
    for g in getattr(rep, "gaps", None) or []:
        p = index.get(g.point)
        if p is None or g.stop <= 0 or g.start >= m.n_frames:
            continue  # a gap of another selection of the take: nothing of it to draw here
        pred = g.predicted_rmse_mm
        out.append(
            {
                "p": p,
                "a": max(int(g.start), 0),
                "b": min(int(g.stop), m.n_frames),
                "first": int(g.first_frame),
                "last": int(g.last_frame),
                "s": float(g.seconds),
                "method": str(g.method),
                # Unrounded: the table rounds once (56.346 was shown 56.4, its reason 56.3).
                "pred": None if pred is None or not np.isfinite(pred) else float(pred),
                "filled": bool(g.filled),
                "reason": g.reason,
            }
        )
    return out


def _event_entries(m: Motion, events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Events (file frame numbers, point names) as the page uses them (array indices)."""
    index = {n: i for i, n in enumerate(m.point_names)}
    last = m.first_frame + m.n_frames - 1
    out = []
    for e in events:
        unknown = [n for n in e["points"] if n not in index]
        if unknown:
            raise InputError(f"event {e['kind']} names points not in the motion: {unknown}")
        cols = e.get("point_indices") or []
        # The columns say which of two points sharing a label (real files repeat labels).
        by_column = len(cols) == len(e["points"]) and all(
            0 <= int(c) < m.n_points and m.point_names[int(c)] == n
            for c, n in zip(cols, e["points"], strict=True)
        )
        f0, f1 = int(e["first_frame"]), int(e["last_frame"])
        if not m.first_frame <= f0 <= f1 <= last:
            raise InputError(
                f"event {e['kind']} at frames {f0}-{f1} is outside the take ({m.first_frame}-"
                f"{last})"
            )
        size = e.get("size_mm")
        out.append(
            {
                "kind": str(e["kind"]),
                "points": [int(c) for c in cols] if by_column else [index[n] for n in e["points"]],
                "a": f0 - m.first_frame,
                "b": f1 - m.first_frame + 1,
                "first": f0,
                "last": f1,
                "size": None if size is None else round(float(size), 2),
                "action": str(e.get("action", "")),
            }
        )
    return out


def _frames_text(first: int, last: int) -> str:
    return str(first) if first == last else f"{first}-{last}"


def _more_row(n: int, n_cols: int) -> str:
    if n <= TABLE_ROWS:
        return ""
    return (
        f"<tr><td colspan='{n_cols}'>... and {n - TABLE_ROWS} more (the report's JSON lists "
        "all)</td></tr>"
    )


def _gap_table_html(m: Motion, gaps: list[dict[str, Any]]) -> str:
    """The gap table: gaps left missing first, then by predicted error, worst first."""
    if not gaps:
        return ""
    order = sorted(
        range(len(gaps)),
        key=lambda i: (gaps[i]["filled"], -(gaps[i]["pred"] or 0.0), gaps[i]["p"], gaps[i]["a"]),
    )
    rows = []
    for i in order[:TABLE_ROWS]:
        g = gaps[i]
        pred = "-" if g["pred"] is None else f"{g['pred']:.1f}"
        if g["filled"]:
            result = "filled"
        else:
            result = "LEFT MISSING" + (f": {html.escape(g['reason'])}" if g["reason"] else "")
        rows.append(
            f"<tr class='rf-gap-row {'rf-filled' if g['filled'] else 'rf-left'}' "
            f"data-point='{g['p']}' data-frame='{g['a']}'>"
            f"<td>{html.escape(m.point_names[g['p']])}</td>"
            f"<td>{_frames_text(g['first'], g['last'])}</td><td>{g['b'] - g['a']}</td>"
            f"<td>{g['s']:.3f}</td><td>{html.escape(g['method'])}</td><td>{pred}</td>"
            f"<td class='rf-result'>{result}</td></tr>"
        )
    n_left = sum(not g["filled"] for g in gaps)
    return (
        f"<h2>Gaps ({len(gaps)}: {len(gaps) - n_left} filled, {n_left} left missing)</h2>"
        "<p>Predicted error: RMS error (mm) of observed stretches of the same point and length "
        "hidden and filled the same way. Click a row to show its point and frame.</p>"
        "<div class='rf-scroll'><table id='rf-gaps'><tr><th>point</th><th>frames</th>"
        "<th>length (frames)</th><th>length (s)</th><th>method</th>"
        "<th>predicted error (mm)</th><th>result</th></tr>"
        + "".join(rows)
        + _more_row(len(gaps), 7)
        + "</table></div>"
    )


def _event_table_html(m: Motion, events: list[dict[str, Any]]) -> str:
    if not events:
        return ""
    rows = []
    for e in events[:TABLE_ROWS]:
        size = "-" if e["size"] is None else f"{e['size']:.1f}"
        names = ", ".join(m.point_names[p] for p in e["points"])
        rows.append(
            f"<tr class='rf-event-row rf-{html.escape(e['kind'])}' "
            f"data-point='{e['points'][0] if e['points'] else 0}' data-frame='{e['a']}'>"
            f"<td><span class='key' style='background:{EVENT_COLOURS.get(e['kind'], '#444')}'>"
            f"</span>{html.escape(e['kind'])}</td><td>{html.escape(names)}</td>"
            f"<td>{_frames_text(e['first'], e['last'])}</td><td>{size}</td>"
            f"<td>{html.escape(e['action'])}</td></tr>"
        )
    kinds = sorted({e["kind"] for e in events})
    counts = ", ".join(
        f"{n} {k}{'s' if n != 1 else ''}"
        for k in kinds
        for n in [sum(e["kind"] == k for e in events)]
    )
    return (
        f"<h2>Repairs ({counts})</h2><p>Their frames are banded in the trajectories of their "
        "points and their points ringed in the 3-D view. Click a row to show it.</p>"
        "<div class='rf-scroll'><table id='rf-events'><tr><th>kind</th><th>points</th>"
        "<th>frames</th><th>size (mm)</th><th>what was done</th></tr>"
        + "".join(rows)
        + _more_row(len(events), 5)
        + "</table></div>"
    )


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="rankfill">
<title>{title}</title>
<style>
body {{ font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 1em 2em;
       color: #222; background: #fff; }}
h1 {{ font-size: 1.3em; margin: 0.2em 0; }}
p, li {{ font-size: 0.92em; }}
.key {{ display: inline-block; width: 0.9em; height: 0.9em; vertical-align: middle;
        border-radius: 50%; margin: 0 0.25em; }}
table {{ border-collapse: collapse; font-size: 0.88em; margin: 0.4em 0; }}
td, th {{ border: 1px solid #ccc; padding: 0.15em 0.6em; text-align: right; }}
th {{ background: #f3f3f3; }}
.controls {{ margin: 0.5em 0; }}
.controls button, .controls select {{ font-size: 0.95em; padding: 0.25em 0.8em;
  margin-right: 0.4em; }}
#rf-frame {{ width: 60%; vertical-align: middle; }}
td:first-child, th:first-child {{ text-align: left; }}
h2 {{ font-size: 1.05em; margin: 0.8em 0 0.2em; }}
.rf-scroll {{ max-height: 16em; overflow-y: auto; display: inline-block; }}
tr.rf-gap-row, tr.rf-event-row {{ cursor: pointer; }}
tr.rf-gap-row:hover, tr.rf-event-row:hover {{ background: #eef4ff; }}
tr.rf-left td {{ background: #ffe3e3; }}
td.rf-result {{ text-align: left; }}
</style>
<script type="text/javascript">{plotlyjs}</script>
</head>
<body>
<h1>{title}</h1>
{summary}
{gap_table}
{event_table}
<div class="controls"><button id="rf-play" type="button">&#9654; Play</button>
<button id="rf-pause" type="button">&#10074;&#10074; Pause</button>
<label>speed <select id="rf-speed"><option value="0.25">0.25x</option>
<option value="0.5">0.5x</option><option value="1" selected>1x</option>
<option value="2">2x</option></select></label>
<input id="rf-frame" type="range" min="0" max="{n_last}" step="1" value="{start}"
 aria-label="frame"> <span id="rf-frame-label"></span></div>
<div id="rankfill-3d" style="height:560px"></div>
<div class="controls"><label>point <select id="rf-point">{options}</select></label></div>
<p>Grey bands: samples missing; red bands: gaps the fill left missing (see the gap table);
orange bands and dots: samples filled by rankfill (the label above a gap: its predicted error);
purple: samples the input file itself marks as interpolated; pink and teal bands: spikes and
label swaps repaired.</p>
<div id="rankfill-trajectories" style="height:620px"></div>
<script type="application/json" id="rankfill-data">{data}</script>
<script type="text/javascript">{player}</script>
</body>
</html>
"""

_PLAYER_JS = """
(function () {
  var D = JSON.parse(document.getElementById("rankfill-data").textContent);
  var C = D.colours;
  function bytes(b64) {
    var s = atob(b64), out = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) { out[i] = s.charCodeAt(i); }
    return out;
  }
  D.motions.forEach(function (m) {
    var q = new Int16Array(bytes(m.pos).buffer), f = new Float32Array(q.length);
    for (var i = 0; i < q.length; i++) {
      var a = i % 3;
      f[i] = q[i] === -32768 ? NaN : m.lo[a] + (q[i] + 32767) * m.step[a];
    }
    m.xyz = f; m.st = bytes(m.status); m.P = m.names.length; m.F = m.st.length / m.P;
  });
  var main = D.motions[0], F = main.F;
  var cfg = {responsive: true, displaylogo: false};

  // ---- 3-D view: per motion, bones, observed, filled by rankfill, interpolated in the file
  function frameData(m, k, rings) {
    var g = [0, 1, 2, 3, 4, 5].map(function () { return {x: [], y: [], z: [], t: []}; });
    var base = k * m.P;
    function put(tr, p) {
      var o = (base + p) * 3;
      tr.x.push(m.xyz[o]); tr.y.push(m.xyz[o + 1]); tr.z.push(m.xyz[o + 2]);
      tr.t.push(m.names[p]);
    }
    for (var p = 0; p < m.P; p++) {
      var s = m.st[base + p];
      if (s !== 0) { put(g[s], p); }
    }
    m.edges.forEach(function (e) {
      if (m.st[base + e[0]] !== 0 && m.st[base + e[1]] !== 0) {
        put(g[0], e[0]); put(g[0], e[1]);
        g[0].x.push(null); g[0].y.push(null); g[0].z.push(null); g[0].t.push("");
      }
    });
    // Points of the repairs at this frame: ringed, pink for spikes, teal for swaps.
    if (rings) {
      eventsAt(k).forEach(function (e) {
        e.points.forEach(function (p0) {
          var p = m.names.indexOf(main.names[p0]);
          if (p >= 0 && m.st[base + p] !== 0) { put(g[e.kind === "swap" ? 5 : 4], p); }
        });
      });
    }
    return g;
  }
  var styles = [
    {mode: "lines", name: "bones", line: {color: C.bone, width: 4}, hoverinfo: "skip"},
    {mode: "markers", name: "observed", marker: {color: C.observed, size: 3.5},
     hovertemplate: "%{text}<extra>observed</extra>"},
    {mode: "markers", name: "filled", marker: {color: C.filled, size: 5},
     hovertemplate: "%{text}<extra>filled by rankfill</extra>"},
    {mode: "markers", name: "interpolated", marker: {color: C.interpolated, size: 5},
     hovertemplate: "%{text}<extra>interpolated in the input file</extra>"},
    {mode: "markers", name: "spike", marker: {color: C.event.spike, size: 11,
     symbol: "circle-open"}, hovertemplate: "%{text}<extra>spike repaired</extra>"},
    {mode: "markers", name: "swap", marker: {color: C.event.swap, size: 11,
     symbol: "circle-open"}, hovertemplate: "%{text}<extra>swap repaired</extra>"}
  ];
  // The second motion drawn in the same scene (overlay): pale, so the first stands out.
  var ghost = styles.map(function (st, j) {
    var o = JSON.parse(JSON.stringify(st));
    if (j === 0) { o.line = {color: "#c8c8c8", width: 3}; }
    else if (o.marker) { o.marker.color = "#a9a9a9"; }
    o.name = "compared " + o.name;
    return o;
  });
  function eventsAt(k) {
    return D.events.filter(function (e) { return e.a <= k && k < e.b; });
  }
  function traces3d(k) {
    var out = [];
    D.motions.forEach(function (m, i) {
      var scene = (i && !D.overlay) ? "scene" + (i + 1) : "scene";
      frameData(m, k, !(D.overlay && i)).forEach(function (d, j) {
        var tr = Object.assign({type: "scatter3d", scene: scene, showlegend: false,
                                x: d.x, y: d.y, z: d.z, text: d.t},
                               (D.overlay && i) ? ghost[j] : styles[j]);
        out.push(tr);
      });
    });
    return out;
  }
  var gd = document.getElementById("rankfill-3d");
  var slider = document.getElementById("rf-frame");
  var label = document.getElementById("rf-frame-label");
  var idx = D.start, busy = false, pending = null;
  function caption(k) {
    var ev = eventsAt(k).map(function (e) {
      return e.kind + " of " + e.points.map(function (p) { return main.names[p]; }).join(", ") +
        (e.action ? " (" + e.action + ")" : "");
    });
    label.textContent = "frame " + (main.firstFrame + k) + " (" + (k / main.rate).toFixed(3) +
      " s) of " + main.firstFrame + "-" + (main.firstFrame + F - 1) +
      (ev.length ? " | " + ev.join("; ") : "");
  }
  function draw(k) {
    if (busy) { pending = k; return; }
    busy = true;
    var t = traces3d(k), upd = {x: [], y: [], z: [], text: []};
    t.forEach(function (tr) { upd.x.push(tr.x); upd.y.push(tr.y); upd.z.push(tr.z);
                              upd.text.push(tr.text); });
    Plotly.restyle(gd, upd, t.map(function (_, i) { return i; })).then(done, done);
  }
  function done() {
    busy = false;
    if (pending !== null) { var k = pending; pending = null; draw(k); }
  }
  function show(k) { idx = k; slider.value = String(k); caption(k); draw(k); }
  Plotly.newPlot(gd, traces3d(idx), D.layout3d, cfg);
  caption(idx);
  slider.addEventListener("input", function () { stop(); show(parseInt(slider.value, 10)); });

  // ---- playback in real time: frames the browser cannot draw in time are skipped
  var playing = false, timer = null, t0 = 0, i0 = 0;
  var speed = document.getElementById("rf-speed");
  function stop() {
    playing = false;
    if (timer !== null) { clearTimeout(timer); timer = null; }
  }
  function tick() {
    if (!playing) { return; }
    var k = i0 + Math.floor((performance.now() - t0) / 1000 * main.rate *
                            parseFloat(speed.value));
    if (k >= F) { t0 = performance.now(); i0 = 0; k = 0; }
    if (k !== idx) { show(k); }
    timer = setTimeout(tick, Math.max(10, 1000 / main.rate));
  }
  document.getElementById("rf-play").addEventListener("click", function () {
    if (!playing) { playing = true; t0 = performance.now(); i0 = idx; tick(); }
  });
  document.getElementById("rf-pause").addEventListener("click", stop);
  speed.addEventListener("change", function () { t0 = performance.now(); i0 = idx; });

  // ---- trajectories of one point, every frame, numbered as the file numbers them
  var gt = document.getElementById("rankfill-trajectories");
  var n = D.motions.length;
  function runs(st, q, P, want) {
    var out = [], a = -1;
    for (var k = 0; k <= st.length / P; k++) {
      var hit = k < st.length / P && want(st[k * P + q]);
      if (hit && a < 0) { a = k; }
      if (!hit && a >= 0) { out.push([a, k]); a = -1; }
    }
    return out;
  }
  function band(xa, ya, a, b, fill, edge) {
    return {type: "rect", xref: xa, yref: ya + " domain", layer: "below",
            x0: main.firstFrame + a - 0.5, x1: main.firstFrame + b - 0.5, y0: 0, y1: 1,
            fillcolor: fill, line: edge ? {width: 1, color: edge} : {width: 0}};
  }
  function showPoint(p) {
    var name = main.names[p], traces = [], shapes = [], notes = [];
    var gaps = D.gaps.filter(function (g) { return g.p === p; });
    var evs = D.events.filter(function (e) { return e.points.indexOf(p) >= 0; });
    D.motions.forEach(function (m, col) {
      var q = m.names.indexOf(name);
      if (q < 0) { return; }
      var xs = new Float64Array(m.F);
      for (var k = 0; k < m.F; k++) { xs[k] = m.firstFrame + k; }
      for (var c = 0; c < 3; c++) {
        var axis = c * n + col + 1, xa = axis === 1 ? "x" : "x" + axis;
        var ya = axis === 1 ? "y" : "y" + axis;
        var obs = new Float64Array(m.F), fil = new Float64Array(m.F), col2 = [], txt = [];
        for (var k2 = 0; k2 < m.F; k2++) {
          var s = m.st[k2 * m.P + q], v = m.xyz[(k2 * m.P + q) * 3 + c];
          obs[k2] = s === 1 ? v : NaN;
          fil[k2] = s >= 2 ? v : NaN;
          col2.push(s === 3 ? C.interpolated : C.filled);
          txt.push(s === 3 ? "interpolated in the input file" : "filled by rankfill");
        }
        traces.push({type: "scatter", mode: "lines", x: xs, y: obs, xaxis: xa, yaxis: ya,
                     visible: true, showlegend: false, name: name + " " + "xyz"[c],
                     connectgaps: false, line: {color: C.axes[c], width: 1.5},
                     hovertemplate: "frame %{x}: %{y:.1f}<extra>observed</extra>"});
        traces.push({type: "scatter", mode: "lines+markers", x: xs, y: fil, xaxis: xa,
                     yaxis: ya, visible: true, showlegend: false,
                     name: name + " " + "xyz"[c] + " filled", connectgaps: false,
                     line: {color: C.filled, width: 1.5}, marker: {color: col2, size: 3},
                     text: txt, hovertemplate: "frame %{x}: %{y:.1f}<extra>%{text}</extra>"});
        [[0, C.gapShade], [2, C.filledShade], [3, C.interpolatedShade]].forEach(function (w) {
          runs(m.st, q, m.P, function (s) { return s === w[0]; }).forEach(function (r) {
            shapes.push({type: "rect", xref: xa, yref: ya + " domain", layer: "below",
                         x0: m.firstFrame + r[0] - 0.5, x1: m.firstFrame + r[1] - 0.5,
                         y0: 0, y1: 1, fillcolor: w[1], line: {width: 0}});
          });
        });
        evs.forEach(function (e) {
          shapes.push(band(xa, ya, e.a, e.b, C.eventShade[e.kind] || C.gapShade,
                           C.event[e.kind] || "#444"));
        });
        if (col === 0) {
          // The fill's gaps of this point: left missing in red; each labelled on the top row
          // with its predicted error (or "left"), the reason on hover.
          gaps.forEach(function (g, gi) {
            if (!g.filled) { shapes.push(band(xa, ya, g.a, g.b, C.unfilledShade, C.unfilled)); }
            if (c === 0 && gi < 60) {
              var pred = g.pred === null ? "?" : g.pred.toFixed(1) + " mm";
              notes.push({x: main.firstFrame + (g.a + g.b - 1) / 2, y: 1, xref: xa,
                          yref: ya + " domain", yanchor: "bottom", showarrow: false,
                          font: {size: 10, color: g.filled ? C.filled : C.unfilled},
                          text: g.filled ? "\u2248" + pred : "left (" + pred + ")",
                          hovertext: "frames " + g.first + "-" + g.last + ", " + g.method +
                            ": " + (g.filled ? "filled, predicted error " + pred
                                    : "LEFT MISSING: " + (g.reason || ""))});
            }
          });
        }
      }
    });
    var layout = JSON.parse(JSON.stringify(D.layoutTraj));
    layout.shapes = shapes;
    layout.annotations = layout.annotations.concat(notes);
    layout.title = {text: "Trajectories of " + name, x: 0.5};
    Plotly.react(gt, traces, layout, cfg);
  }
  var pick = document.getElementById("rf-point");
  pick.addEventListener("change", function () { showPoint(parseInt(pick.value, 10)); });
  showPoint(D.point);
  // A row of the gap or event table shows its point and its first frame.
  document.querySelectorAll("tr.rf-gap-row, tr.rf-event-row").forEach(function (row) {
    row.addEventListener("click", function () {
      stop();
      pick.value = row.dataset.point;
      showPoint(parseInt(row.dataset.point, 10));
      show(parseInt(row.dataset.frame, 10));
    });
  });
})();
"""


def _summary_html(
    motions: list[Motion], labels: list[str], statuses: list[NDArray[np.uint8]]
) -> str:
    rows = []
    for m, label, st in zip(motions, labels, statuses, strict=False):
        miss = m.missing
        rows.append(
            "<tr>"
            f"<td>{html.escape(label)}</td><td>{m.n_points}</td><td>{m.n_frames}</td>"
            f"<td>{m.first_frame}-{m.first_frame + m.n_frames - 1}</td>"
            f"<td>{m.frame_rate:g}</td><td>{m.duration:.2f}</td><td>{html.escape(m.units)}</td>"
            f"<td>{int(miss.sum())} ({miss.mean():.1%})</td><td>{int((st == FILLED).sum())}</td>"
            f"<td>{int((st == INTERPOLATED).sum())}</td>"
            "</tr>"
        )
    report = ""
    rep = motions[0].fill_report
    if rep is not None and hasattr(rep, "as_dict"):
        d = rep.as_dict()
        report = (
            "<p>Fill: method <b>{method}</b>, {n} samples filled in {pts} points, longest gap "
            "filled {lf} frames ({ls:.3g} s), {nu} samples left missing, {sec:.2f} s.</p>"
        ).format(
            method=html.escape(str(d["method"])),
            n=d["n_filled_samples"],
            pts=d["n_filled_points"],
            lf=d["longest_gap_filled_frames"],
            ls=d["longest_gap_filled_seconds"],
            nu=d["n_unfilled_samples"],
            sec=d["seconds"],
        )
    return (
        "<table><tr><th></th><th>points</th><th>frames</th><th>frame numbers</th>"
        "<th>rate (Hz)</th><th>duration (s)</th><th>units</th><th>missing samples</th>"
        "<th>filled by rankfill</th><th>interpolated in the file</th></tr>"
        + "".join(rows)
        + "</table>"
        + report
        + f"<p><span class='key' style='background:{OBSERVED_COLOUR}'></span>observed "
        f"<span class='key' style='background:{FILLED_COLOUR}'></span>filled by rankfill "
        f"<span class='key' style='background:{INTERPOLATED_COLOUR}'></span>interpolated in the "
        "input file; missing samples are not drawn. Press Play or drag the slider (arrow keys "
        "step one frame); drag the figure to turn it. The page holds every frame: playback "
        "skips frames only to keep real time.</p>"
    )


def _column_label(text: str, x: float, size: int) -> dict[str, Any]:
    """A plotly annotation naming the column of the figure centred at ``x``.

    Parameters
    ----------
    text
        The column's label (a file name: escaped, not read as markup).
    x
        The column's centre, in paper coordinates.
    size
        The font size.

    Returns
    -------
    dict
        The annotation, just above the plots.
    """
    return {
        "text": html.escape(text),
        "showarrow": False,
        "xref": "paper",
        "yref": "paper",
        "x": x,
        "y": 1.0,
        "yanchor": "bottom",
        "font": {"size": size},
    }


def _layout3d(motions: list[Motion], labels: list[str], *, overlay: bool = False) -> dict[str, Any]:
    n = 1 if overlay else len(motions)
    if overlay:
        labels = [f"{labels[0]} (colours) over {labels[1]} (grey)"]
    gap = 0.04
    width = (1.0 - gap * (n - 1)) / n
    layout: dict[str, Any] = {
        "height": 560,
        "margin": {"l": 10, "r": 10, "t": 40, "b": 10},
        "paper_bgcolor": "white",
        "showlegend": False,
        "annotations": [
            _column_label(lbl, k * (width + gap) + width / 2, 14)
            for k, lbl in enumerate(labels[:n])
        ],
    }
    scene = _scene_layout(motions)
    for k in range(n):
        x0 = k * (width + gap)
        key = "scene" if k == 0 else f"scene{k + 1}"
        layout[key] = {**scene, "domain": {"x": [x0, x0 + width], "y": [0.0, 1.0]}}
    return layout


def _trajectory_layout(motions: list[Motion], labels: list[str]) -> dict[str, Any]:
    n_cols = len(motions)
    layout: dict[str, Any] = {
        "height": 620,
        "margin": {"l": 60, "r": 20, "t": 60, "b": 50},
        "paper_bgcolor": "white",
        "plot_bgcolor": "white",
        "annotations": [],
    }
    gap = 0.06
    width = (1.0 - gap * (n_cols - 1)) / n_cols
    row_h = 0.3
    for c in range(3):
        y0 = 1.0 - (c + 1) * row_h - c * 0.05
        for col in range(n_cols):
            axis = c * n_cols + col + 1
            key = "" if axis == 1 else str(axis)
            x0 = col * (width + gap)
            layout[f"xaxis{key}"] = {
                "domain": [x0, x0 + width],
                "anchor": f"y{key}",
                "matches": "x",
                "showgrid": True,
                "gridcolor": "#eee",
                "zeroline": False,
                "title": {"text": "frame"} if c == 2 else {},
                "linecolor": "#999",
                "mirror": True,
            }
            layout[f"yaxis{key}"] = {
                "domain": [y0, y0 + row_h],
                "anchor": f"x{key}",
                "showgrid": True,
                "gridcolor": "#eee",
                "zeroline": False,
                "linecolor": "#999",
                "mirror": True,
                "title": {"text": f"{'xyz'[c]} ({motions[col].units})"},
            }
    if n_cols > 1:
        for col, lbl in enumerate(labels[:n_cols]):
            layout["annotations"].append(_column_label(lbl, col * (width + gap) + width / 2, 13))
    return layout
