"""rankfill.clean: spikes and label swaps injected in bundled real data are found and repaired."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import rankfill
from rankfill import data
from rankfill.clean import _swap_keeps_bones, detect_spikes, detect_swaps
from rankfill.errors import InputError
from rankfill.experiments.bench import Take
from rankfill.experiments.denoise_bench import add_noise, event_case, inject_spikes, inject_swaps


@pytest.fixture(scope="module")
def walk() -> rankfill.Motion:
    return rankfill.read(data.CMU_07_01_AMC).to_units("mm")


@pytest.fixture(scope="module")
def tennis() -> rankfill.Motion:
    return rankfill.read(data.TENNIS_C3D).to_units("mm").select_frames(200, 700)


def _events(motion: rankfill.Motion, kind: str) -> list[tuple[tuple[int, ...], int, int]]:
    idx = {n: i for i, n in enumerate(motion.point_names)}
    f0 = motion.first_frame
    return [
        (tuple(sorted(idx[n] for n in e.points)), e.first_frame - f0, e.last_frame - f0 + 1)
        for e in motion.report.events
        if e.kind == kind
    ]


def test_spikes_found_filled_and_reported_in_file_frames(tennis: rankfill.Motion) -> None:
    base = add_noise(tennis, 0.5, 3)
    own = set(map(tuple, np.argwhere(detect_spikes(base))))  # the take's own glitches
    bad, injected = inject_spikes(base, 10, 3, size_mm=(20.0, 100.0))
    mask = detect_spikes(bad)
    for ev in injected:
        assert mask[ev.start : ev.stop, ev.points[0]].all(), ev
    truth_mask = np.zeros_like(mask)
    for ev in injected:
        truth_mask[ev.start : ev.stop, ev.points[0]] = True
    extra = {tuple(x) for x in np.argwhere(mask & ~truth_mask)} - own
    assert len(extra) <= 1, extra
    out = rankfill.clean(bad.replace(first_frame=500), swaps=False)  # a file numbering from 500
    rep = out.report
    assert rep.n_spikes >= len(injected) and rep.filled_samples == rep.spike_samples
    found = _events(out, "spike")
    for ev in injected:
        assert any(p == ev.points and a == ev.start and b == ev.stop for p, a, b in found)
    assert min(e.first_frame for e in rep.events) >= 500
    assert out.filled[truth_mask].all() and not out.missing.any()
    err = np.linalg.norm(out.positions - tennis.positions, axis=2)[truth_mask]
    assert np.sqrt(np.mean(err**2)) < 5.0


def test_swaps_found_and_swapped_back(walk: rankfill.Motion) -> None:
    base = add_noise(walk, 0.5, 4)
    bad, injected = inject_swaps(base, 4, 4)
    assert len(injected) == 4
    found = detect_swaps(bad)
    got = {(a, b, s, t) for a, b, s, t, _ in found}
    for ev in injected:
        assert (*ev.points, ev.start, ev.stop) in got, (ev, got)
    out = rankfill.clean(bad, spikes=False)
    assert out.report.n_swaps == len(injected)
    assert np.abs(out.positions - base.positions).max() < 1e-9  # exactly undone


def test_event_case_meets_the_targets_on_bundled_data(walk: rankfill.Motion) -> None:
    take = Take("walk", walk)
    for kind, n in (("spike", 12), ("swap", 4)):
        r = event_case(take, kind, 0, n)
        assert r["recall_target"] >= 0.95 and r["precision_target"] >= 0.95, r
        assert r["ratio_to_known_gaps"] <= 1.2, r


def test_gaps_stay_gaps_and_denoise_option(walk: rankfill.Motion) -> None:
    pos = walk.positions.copy()
    pos[100:140, 5] = np.nan
    gappy = walk.replace(positions=pos)
    out = rankfill.clean(gappy, denoise=True)
    assert np.array_equal(out.missing, gappy.missing)
    assert out.report.denoise is not None and out.report.denoise["method"] == "auto"
    with pytest.raises(InputError):
        rankfill.clean(walk.to_matrix())  # type: ignore[arg-type]


def test_rigid_neighbours_by_blocks_of_points_is_the_all_pairs_ranking(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sys

    clean_mod = sys.modules["rankfill.clean"]
    m = rankfill.read(rankfill.data.TENNIS_NAN_C3D).select_frames(0, 400)
    sub = m.positions[:: max(1, m.n_frames // 500)]
    d = np.linalg.norm(sub[:, :, None, :] - sub[:, None, :, :], axis=3)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        q75, q25 = np.nanpercentile(d, [75, 25], axis=0)
    spread = np.where(np.isfinite(d).mean(axis=0) >= 0.5, q75 - q25, np.inf)
    np.fill_diagonal(spread, np.inf)
    reference = [
        [int(q) for q in np.argsort(row)[: clean_mod.RIGID_NEIGHBOURS] if np.isfinite(row[q])]
        for row in spread
    ]
    monkeypatch.setattr(clean_mod, "NEIGHBOUR_CHUNK", 1)  # one point's row at a time
    assert clean_mod.rigid_neighbours(m) == reference


def test_a_swap_must_bring_the_skeletons_segments_back_to_their_lengths() -> None:
    """On its definition: a wrist W, a hand H and fingers F on segments of 35 and 28 mm; H and
    F crossed over frames 10:20 break both segments and crossing them back restores them, while
    crossing the correct labels breaks them."""
    t = np.arange(40) / 10.0
    w = np.stack([100 * t, 20 * np.sin(t), 900 + 0 * t], axis=1)
    h = w + np.array([35.0, 0.0, 0.0])
    f = h + np.array([0.0, 28.0, 0.0])
    right = np.stack([w, h, f], axis=1)
    bones = [(0, 1, 35.0), (1, 2, 28.0)]
    crossed = right.copy()
    crossed[10:20, [1, 2]] = right[10:20, [2, 1]]
    assert _swap_keeps_bones(crossed, 1, 2, 10, 20, bones)
    assert not _swap_keeps_bones(right, 1, 2, 10, 20, bones)
    assert _swap_keeps_bones(right, 0, 2, 10, 20, [])  # no segment: nothing to object


def test_a_glitch_of_a_skeletons_joints_is_no_swap(shared_data: Path) -> None:
    """CMU 01_14, file frames 1963-1967: the right hand and its fingers jump together (a
    glitch of the solved wrist angles) and back. Their difference flips as a swap's does and
    their rigid neighbours, by their median, did not object, so ``clean`` crossed the labels
    and broke the wrist-hand segment (35.1 -> 63.3 mm) on data whose segments are exact. The
    skeleton now decides."""
    path = shared_data / "cmu" / "asf_amc" / "01" / "01_14.amc"
    if not path.exists():
        pytest.skip(f"{path} not in the shared data")
    take = rankfill.read(path).select_frames(1800, 2100)
    names = take.point_names
    found = {(names[a], names[b]) for a, b, *_ in detect_swaps(take)}
    assert ("rhand", "rfingers") not in found and ("rfingers", "rhand") not in found


def test_a_swap_repaired_takes_its_samples_filled_flags_with_it() -> None:
    m = rankfill.read(data.TENNIS_C3D).select_frames(100, 500)
    a, b = m.point_names.index("Derrick:RANK"), m.point_names.index("Derrick:RHEE")
    pos, flags = m.positions.copy(), m.filled.copy()
    pos[200:220, [a, b]] = pos[200:220, [b, a]]
    flags[:] = False
    flags[200:220, a] = True  # these samples (RHEE's, labelled RANK) were interpolated
    bad = m.replace(positions=pos, filled=flags)
    out = rankfill.clean(bad, spikes=False)
    assert any(e.kind == "swap" for e in out.report.events)
    np.testing.assert_allclose(out.positions[200:220, [a, b]], m.positions[200:220, [a, b]])
    assert out.filled[200:220, b].all() and not out.filled[200:220, a].any()


def _amc_with_rest_pose(tmp_path: Path) -> Path:
    """The bundled 07_01 with a frame 0 of zero joint angles before it (the root where it is
    at frame 1): the ASF rest pose, as CMU's BVH conversions put it before the motion."""
    lines = Path(data.CMU_07_01_AMC).read_text().splitlines()
    start, stop = lines.index("1"), lines.index("2")
    rest = []
    for line in lines[start + 1 : stop]:
        name, *values = line.split()
        keep = 3 if name == "root" else 0
        rest.append(" ".join([name, *values[:keep], *["0"] * (len(values) - keep)]))
    path = tmp_path / "07_01_rest.amc"
    path.write_text("\n".join([*lines[:start], "0", *rest, *lines[start:]]) + "\n")
    return path


def test_a_reference_pose_before_the_motion_is_left_alone_and_hides_no_spike(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    clean_mod = sys.modules["rankfill.clean"]
    posed = rankfill.read(_amc_with_rest_pose(tmp_path), skeleton=data.CMU_07_ASF)
    plain = rankfill.read(data.CMU_07_01_AMC, skeleton=data.CMU_07_ASF)
    assert posed.first_frame == 0 and plain.first_frame == 1
    assert clean_mod.reference_frames(posed) == (1, 0)
    assert clean_mod.reference_frames(plain) == (0, 0)
    out, ref = rankfill.clean(posed), rankfill.clean(plain)
    assert out.report.reference_frames == [0] and ref.report.reference_frames == []
    # The motion's events in the same file frames as without the pose; the pose untouched.
    assert [e.as_dict() for e in out.report.events] == [e.as_dict() for e in ref.report.events]
    assert np.array_equal(out.positions[0], posed.positions[0])
    assert np.allclose(out.positions[1:], ref.positions, atol=1e-9)
    # At the end of a take as well (the pose after the motion).
    tail = posed.replace(positions=posed.positions[::-1].copy(), source=None)
    assert clean_mod.reference_frames(tail) == (0, 1)
    # Taken as motion, the pose's jump made the first frame of the motion a spike on 11 joints.
    monkeypatch.setattr(clean_mod, "REFERENCE_STEP_FACTOR", np.inf)
    spoiled = rankfill.clean(posed).report.events
    # (now the pose itself, a one-frame spike against the take's start, on most joints)
    assert sum(e.first_frame in (0, 1) for e in spoiled) >= 5


def test_a_reference_pose_is_found_at_lower_frame_rates_too(tmp_path: Path) -> None:
    """A frame's median step is twice as long at 60 Hz: 20 times it hid CMU 07_01's BVH T-pose
    (an audit: taken for 7 spikes and moved by up to 142 mm)."""
    import sys

    clean_mod = sys.modules["rankfill.clean"]
    posed = rankfill.read(_amc_with_rest_pose(tmp_path), skeleton=data.CMU_07_ASF)
    for step in (2, 4):
        slow = posed.replace(
            positions=posed.positions[::step].copy(),
            frame_rate=posed.frame_rate / step,
            source=None,
        )
        assert clean_mod.reference_frames(slow) == (1, 0), step
        out = rankfill.clean(slow)
        assert np.array_equal(out.positions[0], slow.positions[0])


def test_a_spike_its_fill_does_not_confirm_is_left_as_it_was(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sys

    clean_mod = sys.modules["rankfill.clean"]
    # The serve's impact (frame 382, the wrist at 10 m/s at 50 Hz): RWRA's steps look like a
    # spike, but its distances to the wrist bar and the hand hold, and the fill from the rest of
    # the body puts it where it was. (The bar's glitch is RWRB's, a frame later.)
    serve = rankfill.read(data.TENNIS_C3D)
    p = serve.point_names.index("Derrick:RWRA")
    t = 382 - serve.first_frame
    assert detect_spikes(serve)[t, p]
    out = rankfill.clean(serve)
    assert not any(e.points == ["Derrick:RWRA"] for e in out.report.events)
    assert out.report.unconfirmed_spikes >= 1
    assert np.array_equal(out.positions[t, p], serve.positions[t, p]) and not out.filled[t, p]
    # Without the confirmation the impact frame was "repaired" (injected spikes, whose fills
    # land far from them, stay confirmed: the tests above).
    monkeypatch.setattr(clean_mod, "SPIKE_CONFIRM", 0.0)
    every = rankfill.clean(serve)
    assert any(e.points == ["Derrick:RWRA"] and e.first_frame == 382 for e in every.report.events)


@pytest.mark.parametrize("where", [1, 2, -3, -2])
def test_a_spike_next_to_either_end_of_a_take_is_found(walk: rankfill.Motion, where: int) -> None:
    # The running median repeated a take's first (last) step, which made a spike on its
    # second (second-to-last) frame its own median: a 50 mm spike there went unseen.
    take = add_noise(walk.select_frames(0, 200), 0.5, 6)
    t = where % take.n_frames
    j = take.point_names.index("lhumerus")
    pos = take.positions.copy()
    pos[t, j] += 50.0
    out = rankfill.clean(take.replace(positions=pos), swaps=False)
    assert any(
        e.points == ["lhumerus"] and e.first_frame - take.first_frame == t
        for e in out.report.events
    )
    assert np.linalg.norm(out.positions[t, j] - take.positions[t, j]) < 5.0


@pytest.fixture(scope="module")
def serve() -> rankfill.Motion:
    return rankfill.read(data.TENNIS_C3D).to_units("mm")


@pytest.mark.parametrize("where", ["after a gap", "first frames", "last frames"])
def test_a_spike_against_a_gap_or_an_end_of_the_take_is_found(
    serve: rankfill.Motion, where: str
) -> None:
    """Its jump away (or back) falls on a missing sample or outside the take, so only one jump
    is seen: such spikes were never found (an audit: 0 of 31 against a gap)."""
    pos = serve.positions.copy()
    n = serve.n_frames
    span = {"after a gap": (120, 122), "first frames": (0, 2), "last frames": (n - 2, n)}[where]
    if where == "after a gap":
        pos[100:120, 10] = np.nan
    p = 10 if where == "after a gap" else 20
    pos[span[0] : span[1], p, 1] += 50.0
    out = rankfill.clean(serve.replace(positions=pos), swaps=False)
    assert ((p,), *span) in _events(out, "spike")
    size = next(
        e.size_mm for e in out.report.events if e.first_frame - serve.first_frame == span[0]
    )
    assert 40 < size < 60
    fixed = np.linalg.norm(
        out.positions[span[0] : span[1], p] - serve.positions[span[0] : span[1], p], axis=1
    )
    assert fixed.max() < 10.0
    assert np.isnan(out.positions[100:120, 10]).all() == (where == "after a gap")


@pytest.mark.parametrize("where", ["start", "end"])
def test_a_swap_running_off_either_end_of_the_take_is_found(
    serve: rankfill.Motion, where: str
) -> None:
    """A swap that begins before the capture (or ends after it) has one boundary in the take;
    which side of it is crossed, the rigid neighbours tell. Such swaps were never found."""
    i, j = 19, 27  # the serve's closest pair, 89 mm apart
    n = serve.n_frames
    a, b = (0, 40) if where == "start" else (n - 40, n)
    pos = serve.positions.copy()
    pos[a:b, [i, j]] = serve.positions[a:b, [j, i]]
    out = rankfill.clean(serve.replace(positions=pos), spikes=False)
    assert _events(out, "swap") == [((i, j), a, b)]
    assert np.array_equal(out.positions[a:b, [i, j]], serve.positions[a:b, [i, j]])


def test_a_swap_from_the_start_of_a_short_take_is_put_back_on_its_own_side(
    serve: rankfill.Motion,
) -> None:
    """In a take of 150 frames both sides of the one boundary are short enough to be a swap,
    and each fits the neighbours as well as the other (each side's usual distances come from
    the other): the swapped labels were put on the 110 right frames instead (an audit's seed:
    3 of 24 such swaps, up to 88 mm moved)."""
    i, j = 19, 27
    short = serve.select_frames(serve.first_frame, serve.first_frame + 149)
    pos = short.positions.copy()
    pos[0:40, [i, j]] = short.positions[0:40, [j, i]]
    out = rankfill.clean(short.replace(positions=pos), spikes=False)
    assert _events(out, "swap") == [((i, j), 0, 40)]
    assert np.array_equal(out.positions[:, [i, j]], short.positions[:, [i, j]])


def test_three_markers_whose_labels_went_round_a_ring_are_all_put_back(
    serve: rankfill.Motion,
) -> None:
    """Two swaps of pairs over the same frames; the second is seen once the first is undone
    (only one pair was swapped back before, and two markers stayed 72 mm off)."""
    i, j, k = 19, 27, 32
    pos = serve.positions.copy()
    pos[300:330, [i, j, k]] = serve.positions[300:330, [j, k, i]]
    out = rankfill.clean(serve.replace(positions=pos), spikes=False)
    assert len(_events(out, "swap")) == 2
    assert np.array_equal(out.positions[300:330, [i, j, k]], serve.positions[300:330, [i, j, k]])


def test_spikes_on_neighbouring_markers_one_after_the_other_are_both_found(
    serve: rankfill.Motion,
) -> None:
    """A 60 mm spike on a marker, and one on its most rigid neighbour starting where the first
    ends: at the frame they share, the offset between the two mixes both jumps, and the jumps
    taken from it did not return (an audit: 10 of 96 such spikes missed). 16 random layouts
    on the serve: 23 of the 32 spikes found before, 31 now."""
    from rankfill.clean import rigid_neighbours

    nb = rigid_neighbours(serve)
    rng = np.random.default_rng(0)
    found = 0
    for _ in range(16):
        p = int(rng.integers(serve.n_points))
        q = nb[p][0]
        t, k1, k2 = int(rng.integers(450, 700)), int(rng.integers(1, 4)), int(rng.integers(1, 4))
        d1, d2 = rng.normal(size=3), rng.normal(size=3)
        pos = serve.positions.copy()
        pos[t : t + k1, p] += 60 * d1 / np.linalg.norm(d1)
        pos[t + k1 : t + k1 + k2, q] += 60 * d2 / np.linalg.norm(d2)
        mask = detect_spikes(serve.replace(positions=pos))
        found += int(mask[t : t + k1, p].all()) + int(mask[t + k1 : t + k1 + k2, q].all())
    assert found >= 30


def test_a_point_never_seen_in_two_frames_running_is_no_numerical_warning() -> None:
    # c3d.org's PhaseSpace sample: a marker seen only in isolated frames has no step; clean
    # said "numerical warnings in the computation (All-NaN slice encountered): are the input's
    # values real positions?" (pytest turns the RuntimeWarning into a failure).
    m = rankfill.data.load_cmu_07_01("mm")
    pos = m.positions.copy()
    pos[1::2, 4] = np.nan  # seen in every second frame only
    out = rankfill.clean(m.replace(positions=pos))
    assert out.report is not None
    np.testing.assert_array_equal(np.isnan(out.positions[:, 4]), np.isnan(pos[:, 4]))


@pytest.mark.parametrize(
    "bad",
    [
        {"spike_mm": float("nan")},
        {"max_swap_seconds": float("nan")},
        {"swap_distance_mm": float("inf")},
        {"spike_mm": True},
    ],
)
def test_clean_refuses_settings_that_are_not_finite_positive_numbers(bad: dict) -> None:
    # NaN passed the "<= 0" tests: spike_mm=nan found no spike (a 300 mm one left in), and
    # max_swap_seconds=nan failed in an integer cast with a bare ValueError.
    m = rankfill.read(data.TENNIS_C3D).select_frames(0, 100)
    with pytest.raises(InputError, match=next(iter(bad))):
        rankfill.clean(m, **bad)
    with pytest.raises(InputError, match="threshold"):
        detect_spikes(m, threshold_mm=float("nan"))
    with pytest.raises(InputError, match="max_seconds"):
        detect_swaps(m, max_seconds=float("nan"))
