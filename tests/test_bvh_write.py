"""BVH writer: exact round trips, positions solved back into channel values, refusals."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rankfill
from rankfill.errors import InputError
from rankfill.io import bvh
from rankfill.io._kinematics import axis_rotation, euler_degrees

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]


def _channels(order: str) -> str:
    return " ".join(f"{a}rotation" for a in order)


def _figure(orders: list[str], frames: int, rng: np.random.Generator) -> str:
    """A body-like hierarchy: a root with three children (legs and spine), a chain of single
    children, a joint with position channels below the root, End Sites; random angles."""
    o = iter(orders)
    text = f"""HIERARCHY
ROOT hips
{{
  OFFSET 1.5 0 -2
  CHANNELS 6 Xposition Yposition Zposition {_channels(next(o))}
  JOINT lthigh
  {{
    OFFSET 9.25 -1 0.5
    CHANNELS 3 {_channels(next(o))}
    JOINT lshin
    {{
      OFFSET 0 -40 1
      CHANNELS 3 {_channels(next(o))}
      End Site
      {{
        OFFSET 0 -38 0.25
      }}
    }}
  }}
  JOINT rthigh
  {{
    OFFSET -9.25 -1 0.5
    CHANNELS 3 {_channels(next(o))}
    End Site
    {{
      OFFSET 0.5 -40 0
    }}
  }}
  JOINT spine
  {{
    OFFSET 0 12 -0.5
    CHANNELS 3 {_channels(next(o))}
    JOINT head
    {{
      OFFSET 0 30 2
      CHANNELS 6 Xposition Yposition Zposition {_channels(next(o))}
      End Site
      {{
        OFFSET 0 10 3
      }}
    }}
    JOINT arm
    {{
      OFFSET 15 25 0
      CHANNELS 3 {_channels(next(o))}
      End Site
      {{
        OFFSET 30 0 0
      }}
    }}
  }}
}}
MOTION
Frames: {frames}
Frame Time: 0.0083333
"""
    rows = []
    for _ in range(frames):
        values = [*rng.uniform(-50, 50, 3), *rng.uniform(-80, 80, 12)]
        values += [*rng.uniform(-2, 2, 3), 0.0, 30.0, 2.0, *rng.uniform(-80, 80, 3)]
        values += [*rng.uniform(-80, 80, 3)]
        rows.append(" ".join(f"{v:.6f}" for v in values))
    return text + "\n".join(rows) + "\n"


def _read(path: Path) -> rankfill.Motion:
    return rankfill.read(path, units="cm")


def _values(path: Path) -> np.ndarray:
    return bvh.parse(path).values


def test_euler_angles_compose_back_to_the_rotation_and_follow_the_reference() -> None:
    rng = np.random.default_rng(0)
    for order in ORDERS:
        axes = tuple("XYZ".index(a) for a in order)
        true = np.column_stack(
            [rng.uniform(-170, 170, 200), rng.uniform(-80, 80, 200), rng.uniform(-170, 170, 200)]
        )
        rot = np.eye(3)
        rot = (
            axis_rotation(axes[0], np.deg2rad(true[:, 0]))
            @ axis_rotation(axes[1], np.deg2rad(true[:, 1]))
            @ axis_rotation(axes[2], np.deg2rad(true[:, 2]))
        )
        # The reference is the truth moved by whole turns: the angles must land on it.
        turns = 360.0 * rng.integers(-2, 3, true.shape)
        got = euler_degrees(rot, axes, true + turns + rng.uniform(-5, 5, true.shape))
        np.testing.assert_allclose(got, true + turns, atol=1e-7)
        # The other triple of the same rotation is taken when the reference is near it.
        other = np.column_stack([true[:, 0] + 180, 180 - true[:, 1], true[:, 2] + 180])
        np.testing.assert_allclose(euler_degrees(rot, axes, other), other, atol=1e-7)


def test_an_unchanged_motion_is_written_back_to_the_same_numbers(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 40, np.random.default_rng(1)))
    motion = _read(src)
    out = rankfill.write(motion, tmp_path / "out.bvh")
    again = _read(out)
    assert np.array_equal(_values(out), _values(src))
    assert np.array_equal(again.positions, motion.positions)
    assert again.point_names == motion.point_names and again.frame_rate == 120.0
    # A motion converted to other units on the way is written back in the file's.
    rankfill.write(motion.to_units("m"), tmp_path / "m.bvh")
    np.testing.assert_allclose(_values(tmp_path / "m.bvh"), _values(src), atol=1e-9)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    orders=st.lists(st.sampled_from(ORDERS), min_size=7, max_size=7),
    seed=st.integers(0, 2**31 - 1),
)
def test_changed_frames_are_solved_back_to_their_positions(
    tmp_path: Path, orders: list[str], seed: int
) -> None:
    rng = np.random.default_rng(seed)
    src = tmp_path / "in.bvh"
    src.write_text(_figure(orders, 12, rng))
    motion = _read(src)
    parsed = bvh.parse(src)
    # The target: the same figure at other angles and positions in frames 3-8 (what a fill or
    # an edit that keeps the bones gives).
    moved = parsed.values.copy()
    moved[3:9] += rng.uniform(-25, 25, moved[3:9].shape)
    target = bvh.forward_kinematics(
        bvh.BvhFile(parsed.joints, parsed.frame_time, parsed.frame_time_text, moved)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no departures to report: the bones are the file's
        out = rankfill.write(motion.replace(positions=target), tmp_path / "out.bvh")
    got = _read(out)
    np.testing.assert_allclose(got.positions, target, atol=1e-9)
    written = _values(out)
    # Frames whose positions did not change keep the file's numbers.
    assert np.array_equal(written[:3], parsed.values[:3])
    assert np.array_equal(written[9:], parsed.values[9:])


def test_the_twist_positions_do_not_fix_stays_the_files(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 5, rng))
    motion = _read(src)
    shin = motion.point_names.index("lshin")
    foot = motion.point_names.index("lshin_end")
    # Nudge the foot a little about the knee (keeping the shin's length): the shin's new
    # rotation is the file's, turned by the smallest rotation that does it.
    target = motion.positions.copy()
    knee = target[2, shin]
    v = target[2, foot] - knee
    turn = axis_rotation(0, np.deg2rad(np.array(2.0)))
    target[2, foot] = knee + turn @ v
    out = rankfill.write(motion.replace(positions=target), tmp_path / "out.bvh")
    got = _read(out)
    np.testing.assert_allclose(got.positions, target, atol=1e-9)
    parsed = bvh.parse(src)
    joint = parsed.joints[shin]
    cols = slice(joint.channel_start, joint.channel_start + 3)
    change = np.abs(_values(out)[2, cols] - parsed.values[2, cols])
    assert change.max() < 5.0  # a 2 degree turn, not another of the many rotations that fit
    # The other joints of that frame are untouched.
    others = np.ones(parsed.values.shape[1], dtype=bool)
    others[cols] = False
    np.testing.assert_allclose(_values(out)[2, others], parsed.values[2, others], atol=1e-9)


def test_positions_off_the_bones_are_written_along_them_with_a_warning(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 6, np.random.default_rng(4)))
    motion = _read(src)
    target = motion.positions.copy()
    foot = motion.point_names.index("lshin_end")
    knee = motion.point_names.index("lshin")
    target[2, foot] += 0.5 * (target[2, foot] - target[2, knee])  # the shin 50 % longer
    with pytest.warns(UserWarning, match="fixed lengths.*lshin_end at frame 2"):
        out = rankfill.write(motion.replace(positions=target), tmp_path / "out.bvh")
    got = _read(out)
    # Written along the asked direction, at the file's length.
    want = target[2, foot] - target[2, knee]
    have = got.positions[2, foot] - got.positions[2, knee]
    np.testing.assert_allclose(have / np.linalg.norm(have), want / np.linalg.norm(want), atol=1e-9)
    assert np.linalg.norm(have) == pytest.approx(np.linalg.norm(want) / 1.5)


def test_missing_samples_keep_the_files_rotations_with_a_warning(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 6, np.random.default_rng(5)))
    motion = _read(src)
    holed = motion.copy()
    holed.positions[1:3, motion.point_names.index("arm_end")] = np.nan
    with pytest.warns(UserWarning, match="cannot mark a sample missing; 2 missing samples of 1"):
        out = rankfill.write(holed, tmp_path / "out.bvh")
    assert np.array_equal(_values(out), _values(src))


def test_filled_flags_and_crops_come_back(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 30, np.random.default_rng(6)))
    motion = _read(src)
    flagged = motion.copy()
    flagged.filled[4:9, 2] = True
    out = rankfill.write(flagged, tmp_path / "out.bvh")
    assert (tmp_path / "out.bvh.filled").is_file()
    assert np.array_equal(_read(out).filled, flagged.filled)
    part = motion.select_frames(10, 20)
    cropped = _read(rankfill.write(part, tmp_path / "crop.bvh"))
    assert cropped.n_frames == 10
    assert np.array_equal(cropped.positions, motion.positions[10:20])
    # Another frame rate is written as its frame time.
    faster = _read(rankfill.write(motion.replace(frame_rate=240.0), tmp_path / "fast.bvh"))
    assert faster.frame_rate == 240.0


def test_only_a_motion_with_its_bvh_hierarchy_is_written_as_bvh(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 5, np.random.default_rng(7)))
    motion = _read(src)
    plain = rankfill.Motion(motion.positions, motion.point_names, 120.0, units="cm")
    with pytest.raises(InputError, match=r"out\.bvh.*rotations of a joint hierarchy"):
        rankfill.write(plain, tmp_path / "out.bvh")
    fewer = motion.replace(
        positions=motion.positions[:, :3], point_names=motion.point_names[:3], skeleton=None
    )
    with pytest.raises(InputError, match=r"no longer has the joints"):
        rankfill.write(fewer, tmp_path / "out.bvh")
    assert not (tmp_path / "out.bvh").exists()


def test_shared_bvh_files_round_trip_and_denoise(shared_data: Path, tmp_path: Path) -> None:
    for rel in ["bvh/lawrennd_mocap/11_01.bvh", "bvh/mocap_data_utilities/07_01.bvh"]:
        path = shared_data / rel
        if not path.is_file():
            pytest.skip(f"{rel} not in the shared data")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the unit guess
            motion = rankfill.read(path)
            mm = rankfill.units.conversion_factor(motion.units, "mm")
            out = rankfill.write(motion, tmp_path / "same.bvh")
            assert np.array_equal(rankfill.read(out).positions, motion.positions)
            # Forward kinematics carries no noise, and the denoiser leaves such a take as it is
            # (its bones' distances show none): noise is added for something to remove.
            clean = motion.select_frames(0, 200)
            shake = np.random.default_rng(0).normal(0, 1.0, clean.positions.shape)
            noisy = clean.replace(positions=clean.positions + shake / mm)
            smooth = rankfill.denoise(noisy)
            back = rankfill.read(rankfill.write(smooth, tmp_path / "smooth.bvh"))
        # The bones come out at their lengths; what the file cannot hold (a change of the angle
        # between a joint's children, which no bone joins) loses none of the denoising: the
        # angles written are as near the noiseless take as the denoised positions (measured
        # 0.398 and 0.506 mm against 0.407 and 0.506, the noisy take 1.0).
        lengths = back.skeleton.edge_lengths(back.positions)
        np.testing.assert_allclose(lengths, np.broadcast_to(motion.skeleton.lengths, lengths.shape))
        back_err, smooth_err, noisy_err = (
            float(np.sqrt(np.mean((m.positions - clean.positions) ** 2)) * mm)
            for m in (back, smooth, noisy)
        )
        assert back_err < 1.05 * smooth_err and smooth_err < 0.6 * noisy_err


def _random_figure(rng: np.random.Generator) -> str:
    """A random hierarchy as exporters write them: three rotation channels per joint in any
    order, the root's three positions, all three or no position channels below it, some
    OFFSETs of zero, End Sites at the leaves; random angles."""
    lines = ["HIERARCHY"]
    count = 0

    def joint(name: str, depth: int, indent: str) -> None:
        nonlocal count
        rot = [f"{a}rotation" for a in rng.permutation(list("XYZ"))]
        pos = [f"{a}position" for a in "XYZ"] if depth == 0 or rng.random() < 0.2 else []
        chans = pos + rot if rng.random() < 0.5 else rot + pos
        off = rng.normal(0, 10, 3) * (rng.random() > 0.15)
        lines.extend([f"{indent}{'ROOT' if depth == 0 else 'JOINT'} {name}", indent + "{"])
        lines.append(f"{indent}  OFFSET {off[0]:.4f} {off[1]:.4f} {off[2]:.4f}")
        lines.append(f"{indent}  CHANNELS {len(chans)} {' '.join(chans)}")
        count += len(chans)
        kids = int(rng.integers(0, 4)) if depth < 3 else 0
        if kids == 0:
            e = rng.normal(0, 5, 3)
            lines.extend([f"{indent}  End Site", indent + "  {"])
            lines.extend([f"{indent}    OFFSET {e[0]:.3f} {e[1]:.3f} {e[2]:.3f}", indent + "  }"])
        for k in range(kids):
            joint(f"{name}_{k}", depth + 1, indent + "  ")
        lines.append(indent + "}")

    joint("r", 0, "")
    frames = int(rng.integers(1, 8))
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.01"]
    values = rng.uniform(-90, 90, (frames, count))
    lines += [" ".join(f"{v:.5f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**31 - 1))
def test_any_hierarchy_round_trips_and_is_solved_back(tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(seed)
    src = tmp_path / "in.bvh"
    src.write_text(_random_figure(rng))
    motion = _read(src)
    again = _read(rankfill.write(motion, tmp_path / "same.bvh"))
    assert np.array_equal(again.positions, motion.positions)
    parsed = bvh.parse(src)
    moved = parsed.values + rng.uniform(-10, 10, parsed.values.shape)
    target = bvh.forward_kinematics(
        bvh.BvhFile(parsed.joints, parsed.frame_time, parsed.frame_time_text, moved)
    )
    out = _read(rankfill.write(motion.replace(positions=target), tmp_path / "moved.bvh"))
    scale = 1.0 + np.abs(target).max()
    assert np.abs(out.positions - target).max() < 1e-9 * scale


def test_blocks_of_frames_give_the_same_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rankfill.io import _bvh_pose

    rng = np.random.default_rng(9)
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 30, rng))
    motion = _read(src)
    parsed = bvh.parse(src)
    moved = parsed.values + rng.uniform(-15, 15, parsed.values.shape)
    target = bvh.forward_kinematics(
        bvh.BvhFile(parsed.joints, parsed.frame_time, parsed.frame_time_text, moved)
    )
    whole = rankfill.write(motion.replace(positions=target), tmp_path / "whole.bvh")
    monkeypatch.setattr(_bvh_pose, "FRAME_BLOCK", 4)
    blocks = rankfill.write(motion.replace(positions=target), tmp_path / "blocks.bvh")
    assert whole.read_text() == blocks.read_text()


def test_crops_rates_names_and_empty_motions(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_text(_figure(ORDERS + ORDERS[:1], 30, np.random.default_rng(11)))
    motion = _read(src)
    # A crop is read back from frame 0 (BVH numbers no frames): its filled flags with it.
    part = motion.select_frames(20, 30)
    part.filled[2:5, 1] = True
    back = _read(rankfill.write(part, tmp_path / "crop.bvh"))
    assert back.first_frame == 0 and np.array_equal(back.filled, part.filled)
    # A rate given when reading is the one written.
    slow = rankfill.read(src, units="cm", frame_rate=60.0)
    assert _read(rankfill.write(slow, tmp_path / "slow.bvh")).frame_rate == 60.0
    # Joint names in any script are written as read (UTF-8).
    text = src.read_text().replace("JOINT spine", "JOINT Rücken")
    (tmp_path / "uni.bvh").write_text(text, encoding="utf-8")
    uni = _read(tmp_path / "uni.bvh")
    moved = uni.replace(positions=uni.positions + 0.0)
    moved.positions[3] = uni.positions[4]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = _read(rankfill.write(moved, tmp_path / "uni_out.bvh"))
    assert "Rücken" in out.point_names
    with pytest.raises(InputError, match="no frames"):
        rankfill.write(motion.select_frames(5, 5), tmp_path / "empty.bvh")
