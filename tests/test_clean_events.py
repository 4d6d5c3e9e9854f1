"""rankfill.clean on the hard cases: fast movement at low frame rates, swaps whose rigid
neighbours are swapped too, three markers close together, and the known-gap reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rankfill
from rankfill import data
from rankfill.clean import detect_spikes, detect_swaps
from rankfill.experiments.bench import Take, find_takes, load_take
from rankfill.experiments.denoise_bench import add_noise, event_case, inject_spikes, inject_swaps

#: The right hand's markers of the bundled tennis serve (50 Hz), and array frames where the
#: hand moves fastest (150-270 mm a frame: the serve itself).
HAND = ("Derrick:RFIN", "Derrick:RWRA", "Derrick:RWRB")
FAST_FRAMES = (381, 382, 383, 384, 556, 557, 558)


@pytest.fixture(scope="module")
def serve() -> rankfill.Motion:
    return add_noise(rankfill.read(data.TENNIS_C3D).to_units("mm"), 0.5, 1)


def _shared_take(shared_data: Path, name: str) -> Take:
    amcs, c3ds = find_takes(shared_data, n_cmu=3)
    paths = [p for p in [*amcs, *c3ds] if name in p.name]
    if not paths:
        pytest.skip(f"{name} not in the shared data")
    return load_take(paths[0], 10.0)


def test_swaps_found_while_the_hand_moves_fastest(serve: rankfill.Motion) -> None:
    names = serve.point_names
    assert np.nanmax(np.linalg.norm(np.diff(serve.positions, axis=0), axis=2)) > 250
    assert detect_swaps(serve) == []  # the take itself has no swap
    exact = tried = 0
    for i, first in enumerate(HAND):
        for second in HAND[i + 1 :]:
            a, b = sorted((names.index(first), names.index(second)))
            for start in FAST_FRAMES:
                pos = serve.positions.copy()
                pos[start : start + 40, [a, b]] = pos[start : start + 40, [b, a]]
                found = detect_swaps(serve.replace(positions=pos))
                tried += 1
                # Whatever is found is this swap: nothing else, and never a wrong stretch.
                assert all(f[:4] == (a, b, start, start + 40) for f in found), found
                exact += len(found) == 1
    # Scored on each marker's own continuity, 2 of these 21 were found (the markers move
    # 30 times farther in a frame than their offset changes).
    assert exact >= tried - 1, (exact, tried)


def test_swap_repaired_exactly_while_moving_fast(serve: rankfill.Motion) -> None:
    a, b = (serve.point_names.index(n) for n in HAND[:2])
    pos = serve.positions.copy()
    pos[383:423, [a, b]] = pos[383:423, [b, a]]
    out = rankfill.clean(serve.replace(positions=pos), spikes=False)
    assert out.report.n_swaps == 1
    ev = out.report.events[0]
    assert (ev.first_frame, ev.last_frame) == (serve.first_frame + 383, serve.first_frame + 422)
    assert np.array_equal(out.positions, serve.positions)


def test_swaps_whose_neighbours_are_swapped_too(shared_data: Path) -> None:
    # Golf swing, the bench's seed: markers 17 and 23 swap over frames 123-281 while three of
    # their rigid neighbours are in swaps of their own; their distances only fit once those
    # are undone.
    take = _shared_take(shared_data, "golfswing")
    bad, injected = inject_swaps(add_noise(take.motion, 0.5, 8), 6, 8)
    found = {f[:4] for f in detect_swaps(bad)}
    assert {(*e.points, e.start, e.stop) for e in injected} == found


def test_swap_between_three_close_markers_goes_to_the_right_pair(shared_data: Path) -> None:
    # CMU 03_01: joints 27 and 29 swap while 28 is close to 29; the boundary fits (27, 29).
    take = _shared_take(shared_data, "03_01")
    bad, injected = inject_swaps(add_noise(take.motion, 0.5, 102), 6, 102)
    assert ((27, 29), 288, 379) in {(e.points, e.start, e.stop) for e in injected}
    found = {f[:4] for f in detect_swaps(bad)}
    assert {(*e.points, e.start, e.stop) for e in injected} == found


def test_spike_on_a_golf_club_at_200_mm_a_frame(shared_data: Path) -> None:
    # Marker 19 moves 220 mm a frame at 107 Hz when a 50 mm, 3-frame spike hits it: its
    # per-coordinate velocity turns faster than the spike's share of it, and the plain running
    # median of the steps takes the spike in.
    take = _shared_take(shared_data, "golfswing")
    noisy = add_noise(take.motion, 0.5, 108)
    bad, injected = inject_spikes(noisy, 20, 108)
    assert any((e.points, e.start, e.stop) == ((19,), 321, 324) for e in injected)
    mask = detect_spikes(bad)
    truth = np.zeros_like(mask)
    for e in injected:
        truth[e.start : e.stop, e.points[0]] = True
    for e in injected:
        if e.size >= 20:
            assert mask[e.start : e.stop, e.points[0]].all(), e
    assert not (mask & ~truth).any()  # the take has no spike of its own


def test_swap_reference_defined_on_c3d_takes() -> None:
    # The known-gap reference fills every injected sample: with the fill's default max_error
    # it left long swapped stretches of this take missing, and the ratio undefined (the
    # bench's take and seed).
    take = load_take(Path(data.TENNIS_C3D), 10.0)
    r = event_case(take, "swap", 6, 6)
    assert np.isfinite(r["known_gap_rmse_mm"]) and r["ratio_to_known_gaps"] < 0.2, r
    assert r["recall_target"] == 1.0 and r["precision_target"] == 1.0, r


def test_spike_to_the_other_markers_mirror_image_is_no_swap() -> None:
    # A joint that jumps for 3 frames to its reflection through a nearby joint flips the
    # pair's difference exactly as a swap would; only one of them moved, so it is a spike.
    walk = add_noise(rankfill.read(data.CMU_07_01_AMC).to_units("mm"), 0.5, 5)
    pos = walk.positions
    d = np.linalg.norm(pos[200][:, None] - pos[200][None], axis=2)
    a, b = (int(i) for i in np.argwhere((d > 40) & (d < 80))[0])
    bad = pos.copy()
    bad[200:203, b] = 2 * pos[200:203, a] - pos[200:203, b]
    out = rankfill.clean(walk.replace(positions=bad), fill=False)
    assert out.report.n_swaps == 0, out.report.events
    names, f0 = walk.point_names, walk.first_frame
    assert any(
        e.kind == "spike"
        and e.points == [names[b]]
        and (e.first_frame - f0, e.last_frame - f0) == (200, 202)
        for e in out.report.events
    ), out.report.events


def test_events_name_the_columns_of_points_that_share_a_label(serve: rankfill.Motion) -> None:
    # Real files repeat labels (c3d.org's sample21 and btk's Gait.c3d have two RKNE): an event
    # must say which of them, and the bench must score it on the columns. Before, every swap of
    # such a pair counted as missed and as a false positive.
    names = list(serve.point_names)
    a, b = (names.index(n) for n in HAND[:2])
    names[a] = names[b] = "RHAND"
    twin = serve.replace(point_names=names)
    pos = twin.positions.copy()
    pos[383:423, [a, b]] = pos[383:423, [b, a]]
    pos[200:202, a] += 60.0
    out = rankfill.clean(twin.replace(positions=pos))
    f0 = out.first_frame
    swaps = [e for e in out.report.events if e.kind == "swap"]
    spikes = [e for e in out.report.events if e.kind == "spike" and e.first_frame == f0 + 200]
    assert [sorted(e.point_indices) for e in swaps] == [sorted((a, b))]
    assert [e.point_indices for e in spikes] == [[a]]
    assert spikes[0].as_dict()["point_indices"] == [a]
    take = Take("twin", twin)
    row = event_case(take, "swap", 3, 4)
    assert row["n_injected"] == row["n_detected"] > 0
    assert row["recall"] == row["precision"] == 1.0
    # The viewer marks the right columns too.
    from rankfill.viz.viewer import _event_entries

    marks = _event_entries(twin, [e.as_dict() for e in swaps])
    assert sorted(marks[0]["points"]) == sorted((a, b))


def test_two_swaps_of_one_pair_are_the_swaps_not_the_stretch_between(
    serve: rankfill.Motion,
) -> None:
    # Labels alternate at each boundary: of the stretches between a pair's boundaries every
    # other one is crossed. With few markers (no rigid neighbour to tell), the stretch between
    # two swaps of one pair was taken for the swap (c3d.org sample04's ten markers: the repair
    # crossed 65 right frames and left 84 crossed ones; 2.8 x the known-gap error).
    names = serve.point_names
    keep = [names.index(n) for n in ("Derrick:RFIN", "Derrick:RWRA", "Derrick:LSHO")]
    keep += [names.index(n) for n in ("Derrick:LASI", "Derrick:RKNE", "Derrick:LANK")]
    small = serve.replace(
        positions=serve.positions[:, keep], point_names=[names[k] for k in keep], skeleton=None
    )
    for s1, e1, s2, e2 in [(400, 470, 520, 530), (100, 180, 230, 240), (50, 140, 170, 176)]:
        pos = small.positions.copy()
        pos[s1:e1, [0, 1]] = pos[s1:e1, [1, 0]]
        pos[s2:e2, [0, 1]] = pos[s2:e2, [1, 0]]
        found = [f[:4] for f in detect_swaps(small.replace(positions=pos))]
        assert found == [(0, 1, s1, e1), (0, 1, s2, e2)]
