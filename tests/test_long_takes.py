"""The shortcuts that keep long takes affordable, each against an independent reference: a
plain definition (scipy's PCHIP through every knot, np.nanstd, a loop over frames and pairs),
the brute-force enumeration it replaces, or the full sort."""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time
import warnings
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PchipInterpolator
from scipy.spatial.transform import Rotation

from rankfill import Motion, fill, threads
from rankfill import constraints as cons
from rankfill import gap_validation as gv
from rankfill.errors import InputError
from rankfill.experiments.scale import build_long_take, cut_gaps
from rankfill.fill import _fill_positions, _model_values
from rankfill.layout import find_gaps, matrix_to_positions, positions_to_matrix
from rankfill.solvers import _donors, complete
from rankfill.solvers._auto_core import local_pchip, make_holdout, pchip_start
from rankfill.solvers.interp import interpolate_rows, pchip_rows
from rankfill.solvers.pca import _mean_distances
from rankfill.threads import (
    MAX_DEFAULT_WORKERS,
    available_cores,
    can_fork,
    ordered_map,
    resolve_workers,
)
from rankfill.warning_capture import record_warnings


def _gappy_rows(seed: int, n_rows: int, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    values = np.cumsum(rng.normal(size=(n_rows, n_frames)), axis=1)
    mask = np.ones_like(values, dtype=bool)
    for r in range(n_rows):
        for _ in range(int(rng.integers(1, 6))):
            a = int(rng.integers(0, n_frames - 1))
            mask[r, a : a + int(rng.integers(1, 20))] = False
    return values, mask


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_pchip_through_local_knots_is_pchip_through_all(seed: int) -> None:
    values, mask = _gappy_rows(seed, 4, 200)
    got = pchip_start(values, mask)
    for r in range(values.shape[0]):
        t = np.flatnonzero(mask[r])
        q = np.flatnonzero(~mask[r])
        if t.size < 3 or q.size == 0:
            continue
        ref = PchipInterpolator(t, values[r, t])(np.clip(q, t[0], t[-1]))
        np.testing.assert_allclose(got[r, q], ref, rtol=0, atol=1e-12)
        inside = q[(q > t[0]) & (q < t[-1])]
        if inside.size:
            local = local_pchip(t.astype(float), values[r, t][:, None], inside.astype(float))
            ref_in = PchipInterpolator(t, values[r, t])(inside)
            np.testing.assert_array_equal(local[:, 0], ref_in)


def _holdout_by_enumeration(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """make_holdout as first written: every valid start of every length enumerated."""
    n_frames = mask.shape[1]
    units = mask.reshape(-1, 3, n_frames)[:, 0, :]
    pad = np.zeros((units.shape[0], 1), dtype=np.int8)
    edges = np.diff(np.hstack([pad, (~units).astype(np.int8), pad]), axis=1)
    lengths = (np.nonzero(edges.T == -1)[0] - np.nonzero(edges.T == 1)[0]).astype(np.int64)
    budget = int(0.1 * units.sum())
    hide = np.zeros_like(units)
    frame = np.arange(n_frames)
    next_missing = np.minimum.accumulate(
        np.where(units, n_frames, frame[None, :])[:, ::-1], axis=1
    )[:, ::-1]
    run_from = np.where(units, next_missing - frame[None, :], 0)
    gapped = (~units).any(axis=1)
    if gapped.any() and not gapped.all():
        run_from[~gapped] = 0
    per_frame = units.sum(axis=0)
    cap_unit = units.sum(axis=1) // 2
    used = np.zeros(units.shape[0], dtype=np.int64)
    sampled = rng.choice(np.minimum(lengths, max(1, n_frames // 4)), size=max(8, lengths.size))
    total = 0
    for ell in rng.permutation(np.unique(sampled)):
        ell = int(ell)
        want = int((sampled == ell).sum())
        cu, ca = np.nonzero(run_from[:, : n_frames - ell - 1] >= ell + 2)
        if cu.size == 0:
            continue
        pick = rng.choice(cu.size, size=min(cu.size, 3 * want), replace=False)
        got = 0
        for k in pick:
            u, a = int(cu[k]), int(ca[k]) + 1
            b = a + ell
            if got >= want or total + ell > budget:
                break
            if hide[u, a - 1 : b + 1].any() or used[u] + ell > cap_unit[u]:
                continue
            if (per_frame[a:b] < 2).any():
                continue
            hide[u, a:b] = True
            per_frame[a:b] -= 1
            used[u] += ell
            total += ell
            got += 1
    return np.repeat(hide, 3, axis=0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_holdout_starts_from_runs_match_the_enumeration(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_points, n_frames = 8, 300
    seen = np.ones((n_points, n_frames), dtype=bool)
    for p in rng.choice(n_points, size=int(rng.integers(1, n_points + 1)), replace=False):
        for _ in range(int(rng.integers(1, 5))):
            a = int(rng.integers(0, n_frames - 5))
            seen[p, a : a + int(rng.integers(1, 40))] = False
    mask = np.repeat(seen, 3, axis=0)
    got = make_holdout(mask, 3, np.random.default_rng(seed))
    want = _holdout_by_enumeration(mask, np.random.default_rng(seed))
    np.testing.assert_array_equal(got, want)


def test_mean_distances_are_the_loop_over_frames() -> None:
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(40, 7, 3)) * 100
    obs = rng.random((40, 7)) > 0.3
    pos[~obs] = np.nan
    markers = np.array([0, 3, 6])
    got = _mean_distances(pos, obs, markers)
    for k, i in enumerate(markers):
        for j in range(7):
            both = obs[:, i] & obs[:, j]
            d = np.linalg.norm(pos[both, i] - pos[both, j], axis=1)
            assert got[k, j] == (pytest.approx(d.mean(), rel=1e-12) if both.any() else np.inf)


def test_rigidity_is_nanstd_of_the_distances() -> None:
    rng = np.random.default_rng(4)
    n_frames, n_points = 120, 6
    matrix = rng.normal(size=(3 * n_points, n_frames)) * 50
    mask = np.repeat(rng.random((n_points, n_frames)) > 0.2, 3, axis=0)
    mask[3:6, 2:] = False  # a point seen in 2 frames only: its spread is defined on those
    mask[6:9, 1:] = False  # one frame only: no spread (inf)
    pos, seen = _donors.as_points(matrix, mask)
    got = _donors.Rigidity(pos, seen)(0, list(range(n_points)))
    for q in range(n_points):
        both = seen[:, 0] & seen[:, q]
        d = np.linalg.norm(pos[both, 0] - pos[both, q], axis=1)
        want = np.inf if q == 0 or both.sum() < 2 else np.nanstd(d)
        assert got[q] == pytest.approx(want, rel=1e-12)


def test_rigidity_of_a_long_take_uses_evenly_spaced_frames() -> None:
    n_frames = 2 * _donors.RIGIDITY_FRAMES + 10
    t = np.arange(n_frames, dtype=float)
    # Point 1 keeps its distance to point 0; point 2 swings.
    x0 = np.stack([np.sin(t / 50), np.cos(t / 50), 0 * t])
    x1 = x0 + np.array([[10.0], [0.0], [0.0]])
    x2 = x0 + np.stack([10 * np.cos(t / 7), 0 * t, 0 * t])
    matrix = np.concatenate([x0, x1, x2])
    pos, seen = _donors.as_points(matrix, np.ones_like(matrix, dtype=bool))
    row = _donors.Rigidity(pos, seen)(0, [1, 2])
    step = int(np.ceil(n_frames / _donors.RIGIDITY_FRAMES))
    d2 = np.abs(10 * np.cos(t[::step] / 7))
    assert row[0] == pytest.approx(0.0, abs=1e-9)
    assert row[1] == pytest.approx(np.std(d2), rel=1e-9)


def test_nearest_first_is_the_stable_sort() -> None:
    rng = np.random.default_rng(5)
    places = np.arange(5000)
    key = np.round(rng.uniform(0, 50, places.size))  # many ties
    full = places[np.argsort(key, kind="stable")].tolist()
    assert list(gv._nearest_first(places, key)) == full
    head = gv._nearest_first(places, key)
    assert [next(head) for _ in range(10)] == full[:10]


def _pooled_by_definition(
    shapes: list[gv.GapShape], errors: list[list[float]], n_frames: int
) -> list[float | None]:
    out: list[float | None] = []
    for i, shape in enumerate(shapes):
        mine = errors[i]
        if not mine:
            ell = shape.stop - shape.start
            alike = [
                j
                for j, o in enumerate(shapes)
                if o.kind(n_frames) == shape.kind(n_frames)
                and max(ell, o.stop - o.start) <= 2.0 * min(ell, o.stop - o.start)
            ]
            own = [j for j in alike if shapes[j].point == shape.point and errors[j]]
            mine = [e for j in (own or alike) for e in errors[j]]
        out.append(gv.PREDICTION_SCALE * gv._geomean(mine) if mine else None)
    return out


def test_pooled_predictions_match_the_definition() -> None:
    rng = np.random.default_rng(6)
    n_frames = 2000
    shapes = []
    for _ in range(300):
        p = int(rng.integers(0, 12))
        a = int(rng.integers(0, n_frames - 60))
        shapes.append(gv.GapShape(p, a, a + int(rng.integers(1, 60))))
    shapes.append(gv.GapShape(0, 0, 7))
    shapes.append(gv.GapShape(1, n_frames - 9, n_frames))
    errors = [
        [] if rng.random() < 0.7 else list(rng.uniform(0.5, 20, int(rng.integers(1, 4))))
        for _ in shapes
    ]
    errors[5] = [float("inf")]
    got = gv._predictions(shapes, errors, n_frames)
    assert got == _pooled_by_definition(shapes, errors, n_frames)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_pca_pchip_rows_are_interpolate_rows(seed: int) -> None:
    values, mask = _gappy_rows(seed, 9, 150)
    mask[2] = False  # never observed: stays NaN
    mask[3] = False
    mask[3, 70] = True  # observed once: held
    mask[4, :] = mask[5, :]  # rows sharing a mask
    want, _ = interpolate_rows(values, mask, "pchip")
    np.testing.assert_array_equal(pchip_rows(values, mask), want)


def test_rigidity_asked_in_any_order_is_each_point_on_its_own() -> None:
    # A pair is computed once, from whichever end is asked first: the same bits as the row of
    # either point computed alone.
    rng = np.random.default_rng(6)
    n_frames, n_points = 300, 9
    matrix = np.cumsum(rng.normal(size=(3 * n_points, n_frames)), axis=1) * 20
    mask = np.repeat(rng.random((n_points, n_frames)) > 0.15, 3, axis=0)
    mask[6:9, 1:] = False
    pos, seen = _donors.as_points(matrix, mask)
    everyone = list(range(n_points))
    shared = _donors.Rigidity(pos, seen)
    for p in rng.permutation(n_points):
        alone = _donors.Rigidity(pos, seen)(int(p), everyone)
        np.testing.assert_array_equal(shared(int(p), everyone), alone)
        assert alone[p] == np.inf


def _rigid_cluster_take(seed: int, gaps: bool = True) -> np.ndarray:
    """Two rigid clusters of 5 points moving apart, gaps in several points (unless not
    ``gaps``)."""
    rng = np.random.default_rng(seed)
    n = 400
    rot = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.02, (n, 3)), axis=0))
    body = rng.normal(0, 80, (5, 3))
    pos = np.concatenate([rot[t].apply(body)[None] for t in range(n)]) + np.cumsum(
        rng.normal(0, 3, (n, 1, 3)), axis=0
    )
    other = pos[:, ::-1] + 500.0 + rng.normal(0, 2, (n, 5, 3))
    take = np.concatenate([pos, other], axis=1)
    for p in range(take.shape[1] if gaps else 0):
        for _ in range(3):
            a = int(rng.integers(1, n - 40))
            take[a : a + int(rng.integers(1, 30)), p] = np.nan
    return take


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
def test_rigid_fill_of_the_wanted_gaps_is_the_whole_fill_there(seed: int) -> None:
    take = _rigid_cluster_take(seed)
    matrix = positions_to_matrix(take)
    mask = np.isfinite(matrix)
    whole = complete(matrix, mask, method="rigid").matrix
    rng = np.random.default_rng(seed)
    wanted = ~mask & (rng.random(mask.shape[1]) < 0.05)[None, :]  # a few frames' samples
    got = complete(matrix, mask, method="rigid", wanted=wanted).matrix
    # Every gap holding a wanted sample is filled as without the option, in all its frames.
    pos_w = matrix_to_positions(wanted).any(axis=2)
    read = np.zeros_like(pos_w)
    for p in range(pos_w.shape[1]):
        for a, b in find_gaps(np.isnan(take[:, p, 0])):
            if pos_w[a:b, p].any():
                read[a:b, p] = True
    rows = positions_to_matrix(np.repeat(read[:, :, None], 3, axis=2)) > 0
    np.testing.assert_array_equal(got[rows], whole[rows])
    np.testing.assert_array_equal(got[mask], matrix[mask])
    assert np.isnan(got[~mask & ~rows]).all()


def test_rigid_wanted_must_have_the_matrix_shape() -> None:
    matrix = positions_to_matrix(_rigid_cluster_take(0))
    with pytest.raises(InputError, match="wanted"):
        complete(matrix, np.isfinite(matrix), method="rigid", wanted=np.ones((3, 3), bool))


def test_pchip_method_is_interpolate_rows() -> None:
    values, mask = _gappy_rows(7, 12, 300)
    mask[2] = False
    want, unfilled = interpolate_rows(values, mask, "pchip")
    res = complete(values, mask, method="pchip")
    np.testing.assert_array_equal(res.matrix, want)
    assert res.info["n_unfilled"] == unfilled == 300


def test_ordered_map_keeps_the_order_and_checks_workers() -> None:
    items = list(range(23))
    for workers in (1, 2, 5):
        assert list(ordered_map(lambda i: i * i, items, workers)) == [i * i for i in items]
    assert resolve_workers(None) == min(MAX_DEFAULT_WORKERS, available_cores())
    assert resolve_workers(3) == 3
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InputError, match="workers"):
            resolve_workers(bad)  # type: ignore[arg-type]


needs_fork = pytest.mark.skipif(not can_fork(), reason="forked workers need Linux")


@needs_fork
def test_ordered_map_on_processes_reads_the_parents_arrays_and_keeps_the_order() -> None:
    data = np.arange(40.0)
    parent = os.getpid()

    def piece(i: int) -> tuple[float, int]:
        data[i] = -1.0  # the worker's copy: the parent's array is not touched
        return float(data[i + 1] * 2), os.getpid()

    got = list(ordered_map(piece, range(25), 2, processes=True))
    assert [v for v, _ in got] == [2.0 * (i + 1) for i in range(25)]
    pids = {pid for _, pid in got}
    assert parent not in pids and 1 <= len(pids) <= 2
    np.testing.assert_array_equal(data, np.arange(40.0))
    assert not multiprocessing.active_children()
    # One worker, one piece, or a call from another thread than the main one: not forked.
    assert {pid for _, pid in ordered_map(piece, range(3), 1, processes=True)} == {parent}
    assert [pid for _, pid in ordered_map(piece, [0], 2, processes=True)] == [parent]
    box: list[set[int]] = []
    worker = threading.Thread(
        target=lambda: box.append({p for _, p in ordered_map(piece, range(4), 2, processes=True)})
    )
    worker.start()
    worker.join()
    assert box == [{parent}]


@needs_fork
def test_a_forked_pieces_warnings_and_errors_reach_the_caller() -> None:
    def piece(i: int) -> int:
        warnings.warn(f"piece {i}", UserWarning, stacklevel=1)
        if i == 5:
            raise InputError(f"bad piece {i}")
        return i

    with record_warnings() as log:
        assert list(ordered_map(piece, range(5), 2, processes=True)) == list(range(5))
    assert [str(w.message) for w in log] == [f"piece {i}" for i in range(5)]
    with record_warnings(), pytest.raises(InputError, match="bad piece 5"):
        list(ordered_map(piece, range(8), 2, processes=True))
    assert not multiprocessing.active_children()
    # A consumer that stops early stops the workers too.
    slow = ordered_map(lambda i: time.sleep(0.2 * i) or i, range(12), 2, processes=True)
    assert next(slow) == 0
    slow.close()
    assert not multiprocessing.active_children()


@needs_fork
def test_pieces_go_on_threads_when_no_worker_can_be_forked(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    class NoFork(threads.ProcessPoolExecutor):
        def submit(self, *args: Any, **kwargs: Any) -> Any:
            raise OSError(12, "Cannot allocate memory")

    monkeypatch.setattr(threads, "ProcessPoolExecutor", NoFork)
    got = list(ordered_map(lambda i: (i * 3, os.getpid()), range(9), 2, processes=True))
    assert got == [(i * 3, os.getpid()) for i in range(9)]
    assert not multiprocessing.active_children()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_coupled_gaps_are_those_overlapping_a_partners_gap(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_points, n_frames = 6, 400
    gappy = rng.random((n_frames, n_points)) < 0.02
    gappy = gappy | np.roll(gappy, 1, axis=0) | np.roll(gappy, 3, axis=0)
    gaps = [
        SimpleNamespace(point_index=p, start=a, stop=b)
        for p in rng.permutation(n_points)
        for a, b in find_gaps(gappy[:, p])
    ]
    pairs = [(a, b) for a in range(n_points) for b in range(a + 1, n_points) if rng.random() < 0.4]
    dist = [cons.Distance(a, b, 1.0, 0.0, n_frames, "learned") for a, b in pairs]
    coupled = sys.modules["rankfill.fill"]._coupled(dist, gaps)
    for g in gaps:
        partners = {b for a, b in pairs if a == g.point_index} | {
            a for a, b in pairs if b == g.point_index
        }
        brute = any(
            h.point_index in partners and h.start < g.stop and g.start < h.stop for h in gaps
        )
        assert coupled(g) == brute


def test_projection_on_threads_is_the_serial_projection(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cons, "CHUNK_FRAMES", 50)  # several chunks
    take = _rigid_cluster_take(1)
    gappy = np.isnan(take[..., 0])
    truth = _rigid_cluster_take(1, gaps=False)
    rng = np.random.default_rng(1)
    est = np.where(gappy[..., None], np.nan_to_num(take) + rng.normal(0, 30, take.shape), take)
    measured = ~gappy
    dist = cons.learn_distances(np.where(gappy[..., None], np.nan, truth), measured)
    assert dist
    runs = []
    for workers in (1, 2, 3):
        pos = est.copy()
        rep = cons.project_distances(pos, gappy, dist, workers=workers)
        runs.append((pos, rep.as_dict()))
    assert runs[0][1]["n_samples_moved"] > 0
    for pos, rep in runs[1:]:
        np.testing.assert_array_equal(pos, runs[0][0])
        assert rep == runs[0][1]


@pytest.mark.parametrize(
    ("context_seconds", "processes"),
    [(None, False), (0.5, False), pytest.param(None, True, marks=needs_fork)],
)
def test_fill_on_threads_is_the_serial_fill(
    monkeypatch: pytest.MonkeyPatch, context_seconds: float | None, processes: bool
) -> None:
    # Several windows, validation with the rigid-body refills, distances held: every sample,
    # prediction and choice the same to the last bit. With a short validation context the
    # hidden runs' spans are many, and they (not the windows) run on the threads. With
    # ``processes`` the windows and spans run on forked workers, as a long take's do.
    fill_module = sys.modules["rankfill.fill"]
    if processes:
        monkeypatch.setattr(fill_module, "PROCESS_MIN_ENTRIES", 0)
        forked: list[int] = []
        forked_map = threads._forked_map

        def counted_map(func: Any, items: list[Any], workers: int) -> Any:
            forked.append(len(items))
            return forked_map(func, items, workers)

        monkeypatch.setattr(threads, "_forked_map", counted_map)
    spans: list[int] = []
    local_spans = fill_module._local_spans

    def counted(want: np.ndarray, context: int) -> list[tuple[int, int]]:
        out = local_spans(want, context)
        spans.append(len(out))
        return out

    monkeypatch.setattr(fill_module, "_local_spans", counted)
    pos, rate, _ = build_long_take(3000, 24, 2, None)
    if context_seconds is None:
        f_idx, _, _ = cut_gaps(pos, rate, 2)
        assert f_idx.size
    else:
        monkeypatch.setattr(fill_module, "VALIDATION_CONTEXT_SECONDS", context_seconds)
        rng = np.random.default_rng(2)
        for start in rng.choice(np.arange(50, 2900, 100), 12, replace=False):
            pos[start : start + 8, rng.integers(pos.shape[1])] = np.nan
    motion = Motion(pos, [f"m{i}" for i in range(pos.shape[1])], rate, units="mm")
    runs = [
        fill(motion, max_error=None, window_frames=1000, overlap_frames=150, workers=w)
        for w in (1, 2)
    ]
    if context_seconds is not None:
        assert min(spans) > 2
    if processes:
        assert len(forked) > 2 and max(forked) > 1
    assert len(runs[0].fill_report.solver) > 2
    np.testing.assert_array_equal(runs[1].positions, runs[0].positions)
    np.testing.assert_array_equal(runs[1].filled, runs[0].filled)
    gaps = [
        [(g.point, g.start, g.method, g.predicted_rmse_mm, g.checks_mm) for g in r.fill_report.gaps]
        for r in runs
    ]
    assert gaps[1] == gaps[0]
    assert any(g[3] is not None for g in gaps[0])


def test_validation_refill_at_the_hidden_runs_is_the_whole_refill() -> None:
    pos, rate, _ = build_long_take(2500, 24, 3, None)
    cut_gaps(pos, rate, 3)
    target = np.isnan(pos[..., 0])
    keep = np.arange(pos.shape[1])
    hidden = np.zeros_like(target)
    hidden[::7] = target[::7]  # some samples read, many gaps not
    sizes = (900, 120)
    whole = _model_values(pos, target, keep, sizes, "rigid", target)
    some = _model_values(pos, target, keep, sizes, "rigid", hidden)
    assert some.shape == (hidden.sum(), 3)
    assert np.isfinite(some).any()
    np.testing.assert_array_equal(some, whole[hidden[target]])
    # A model without the option fills everything as before; its values are the fill's.
    m = positions_to_matrix(pos)
    filled = matrix_to_positions(complete(m, np.isfinite(m), method="pchip").matrix)
    np.testing.assert_array_equal(
        _model_values(pos, target, keep, (5000, 120), "pchip", hidden), filled[hidden]
    )
    # Only the windows holding a read sample are solved, for every model: the values read are
    # still the whole fill's (a sample's value comes from the windows over its frame), which
    # lets a fill read each model once for all the gaps that take it.
    first = np.zeros_like(target)
    first[:300] = target[:300]
    assert first.any() and target[1200:].any()
    for model in ("pchip", "segment", "rigid"):
        every = _model_values(pos, target, keep, sizes, model, target)
        np.testing.assert_array_equal(
            _model_values(pos, target, keep, sizes, model, first), every[first[target]]
        )


def _noisy_fills(
    n_frames: int, n_points: int, noise_mm: float, noise_seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.random.Generator]:
    """A long take (seed 0) with its gaps cut, the gaps' samples, the take with the truth plus
    noise at the gaps (a fill to project), and the noise's generator."""
    truth, rate, _ = build_long_take(n_frames, n_points, 0, None)
    pos = truth.copy()
    cut_gaps(pos, rate, 0)
    gappy = np.isnan(pos[..., 0])
    rng = np.random.default_rng(noise_seed)
    est = np.where(gappy[..., None], truth + rng.normal(0, noise_mm, truth.shape), pos)
    return pos, gappy, est, rng


def test_each_frame_is_projected_on_its_own(monkeypatch: pytest.MonkeyPatch) -> None:
    # What lets validation project only the frames it reads: a frame's result does not depend
    # on the frames projected with it (nor on the chunks they fall in). Before each frame
    # stopped on its own, a frame done early moved on by up to 1.6e-7 here while others in its
    # chunk were not done.
    pos, gappy, est, rng = _noisy_fills(1500, 24, 20.0, 0)
    dist = cons.merge(cons.learn_distances(pos, ~gappy), cons.band_distances(pos, ~gappy, gappy))
    every = est.copy()
    cons.project_distances(every, gappy, dist)
    assert not np.array_equal(every, est)
    frames = np.zeros(gappy.shape[0], dtype=bool)
    frames[rng.choice(gappy.shape[0], 300, replace=False)] = True
    monkeypatch.setattr(cons, "CHUNK_FRAMES", 7)
    some = est.copy()
    cons.project_distances(some, gappy & frames[:, None], dist)
    np.testing.assert_array_equal(some[frames], every[frames])
    np.testing.assert_array_equal(some[~frames], est[~frames])


def test_settling_block_by_block_is_the_settling_of_all_frames(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The settling's rounds run on blocks of frames (for the cache): each frame's steps are its
    # own, so blocks of any size give the same numbers, to the last bit. (The 100-point take
    # holds distances rigid to rounding, which the settling holds.)
    pos, gappy, est, _ = _noisy_fills(1200, 100, 5.0, 3)
    dist = cons.learn_distances(pos, ~gappy)
    runs = []
    for block in (100_000, 7):
        monkeypatch.setattr(cons, "SWEEP_FRAMES", block)
        got = est.copy()
        runs.append((cons.settle_segments(got, gappy, dist), got))
    assert runs[0][0] > 7  # frames settled, more than one block's worth
    assert not np.array_equal(runs[0][1], est)
    assert runs[1][0] == runs[0][0]
    np.testing.assert_array_equal(runs[1][1], runs[0][1])


def test_fill_positions_in_place_is_the_copy() -> None:
    pos, rate, _ = build_long_take(2000, 20, 4, None)
    cut_gaps(pos, rate, 4)
    target = np.isnan(pos[..., 0])
    keep = np.arange(pos.shape[1])
    dist = cons.learn_distances(pos, ~target)
    args = (target, keep, "auto", {"constraints": False}, (800, 100), dist, "mm", None)
    copy = _fill_positions(pos, *args)
    given = pos.copy()
    inplace = _fill_positions(given, *args, overwrite=True)
    assert inplace[0] is given
    np.testing.assert_array_equal(inplace[0], copy[0])
    np.testing.assert_array_equal(inplace[1], copy[1])
    assert np.isfinite(copy[0][target]).all()


def test_gaps_left_out_take_the_first_solve_without_solving_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Gaps predicted above max_error were missing in every window's matrix all along: the final
    # fill takes the first solve's values at the other gaps, even where a left-out gap crossed
    # a window edge (its window keeps the context it was widened to), and solves nothing again.
    fill_module = sys.modules["rankfill.fill"]
    pos, rate, _ = build_long_take(3000, 24, 4, None)
    cut_gaps(pos, rate, 4)
    motion = Motion(pos, [f"m{i}" for i in range(pos.shape[1])], rate, units="mm")
    how = {"window_frames": 800, "overlap_frames": 100, "constraints": "none"}
    edges = [e for a, b in fill_module.windows(3000, 800, 100) for e in (a, b)]
    calls = [0]
    solver = fill_module.complete

    def counted(*args: object, **kwargs: object) -> object:
        calls[0] += 1
        return solver(*args, **kwargs)

    monkeypatch.setattr(fill_module, "complete", counted)
    every = fill(motion, max_error=None, **how)
    all_calls = calls[0]
    crossing = [
        g.predicted_rmse_mm
        for g in every.fill_report.gaps
        if g.predicted_rmse_mm is not None and any(g.start < e < g.stop for e in edges)
    ]
    assert crossing
    calls[0] = 0
    some = fill(motion, max_error=max(crossing) * 0.999, **how)
    assert calls[0] == all_calls
    kept = [g for g in some.fill_report.gaps if g.filled and g.method.startswith("auto")]
    assert kept and any(not g.filled for g in some.fill_report.gaps)
    for g in kept:
        block = (slice(g.start, g.stop), g.point_index)
        np.testing.assert_array_equal(some.positions[block], every.positions[block])
    left = some.missing & ~motion.missing
    assert not left.any()
    assert np.isnan(some.positions[motion.missing & ~some.filled]).all()


def test_the_projection_holds_filled_samples_to_the_other_models_values() -> None:
    """``preset`` (another model's fill of a gap, not movable) is in place before the
    distances are held: the movable point ends at the pair's length from the preset values,
    not from the method's own fill of that gap (which the projection used to see)."""
    rng = np.random.default_rng(5)
    n = 200
    base = np.cumsum(rng.normal(size=(n, 3)), axis=0) * 5.0
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    other = base + 50.0 * rng.normal(size=3)
    pos = np.stack([base, base + 100.0 * direction, other], axis=1)
    truth = pos.copy()
    target = np.zeros((n, 3), dtype=bool)
    target[80:120, 0] = target[90:110, 1] = True
    pos[target] = np.nan
    dist = [cons.Distance(0, 1, 100.0, 0.0, n, "learned")]
    keep = np.arange(3)
    frames = np.arange(80, 120)
    preset = [(frames, np.zeros(frames.size, dtype=np.intp), truth[80:120, 0], 1.0)]
    movable = target.copy()
    movable[:, 0] = False
    args = (target, keep, "linear", {}, (800, 100), dist, "mm", None)
    est, *_ = _fill_positions(pos, *args, movable=movable, preset=preset)
    np.testing.assert_array_equal(est[80:120, 0], truth[80:120, 0])
    d = np.linalg.norm(est[90:110, 1] - truth[90:110, 0], axis=1)
    np.testing.assert_allclose(d, 100.0, atol=1e-6)
    # A weight below 1 (a blend): that share of the preset values, the rest the method's own.
    plain = (target, keep, "linear", {}, (800, 100), [], "mm", None)
    own, *_ = _fill_positions(pos, *plain)
    half = [(frames, np.zeros(frames.size, dtype=np.intp), truth[80:120, 0], 0.5)]
    mixed, *_ = _fill_positions(pos, *plain, preset=half)
    np.testing.assert_allclose(
        mixed[80:120, 0], 0.5 * truth[80:120, 0] + 0.5 * own[80:120, 0], atol=1e-12
    )
    assert not np.allclose(own[80:120, 0], truth[80:120, 0])
