"""BVH reader: hierarchy, channel orders, forward kinematics, errors."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rankfill
from rankfill.errors import FormatError
from rankfill.io import bvh
from rankfill.units import metres_per_unit
from test_asf_amc import _mutations

TWO_JOINTS = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {order}
  JOINT chest
  {{
    OFFSET 0 2 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {{
      OFFSET 0 1 0
    }}
  }}
}}
MOTION
Frames: 3
Frame Time: 0.04
1 2 3 0 0 0 0 0 0
1 2 3 90 90 0 0 0 0
0 0 0 0 0 0 90 0 0
"""


def _write(tmp_path: Path, text: str, name: str = "t.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _two_joints(order: str) -> str:
    return TWO_JOINTS.replace("{order}", order).replace("{{", "{").replace("}}", "}")


def test_hand_computed_positions_and_channel_order(tmp_path: Path) -> None:
    zx = bvh.read(_write(tmp_path, _two_joints("Zrotation Xrotation Yrotation")), units="cm")
    assert zx.point_names == ["hips", "chest", "chest_end"]
    assert zx.frame_rate == 25.0 and zx.units == "cm" and zx.n_frames == 3
    assert zx.skeleton is not None
    assert zx.skeleton.edges == [(0, 1), (1, 2)]
    assert zx.skeleton.lengths == [2.0, 1.0]
    # Frame 0: rest pose moved by the root translation.
    np.testing.assert_allclose(zx.positions[0], [[1, 2, 3], [1, 4, 3], [1, 5, 3]], atol=1e-12)
    # Frame 1: R = Rz(90) @ Rx(90) turns the chest offset (0, 2, 0) into (0, 0, 2).
    np.testing.assert_allclose(zx.positions[1], [[1, 2, 3], [1, 2, 5], [1, 2, 6]], atol=1e-12)
    # Frame 2: chest Zrotation 90 turns its End Site offset (0, 1, 0) into (-1, 0, 0).
    np.testing.assert_allclose(zx.positions[2], [[0, 0, 0], [0, 2, 0], [-1, 2, 0]], atol=1e-12)
    # The other order, R = Rx(90) @ Rz(90), sends (0, 2, 0) to (-2, 0, 0).
    xz = bvh.read(_write(tmp_path, _two_joints("Xrotation Zrotation Yrotation")), units="cm")
    np.testing.assert_allclose(xz.positions[1, 1], [-1, 2, 3], atol=1e-12)


def test_position_channels(tmp_path: Path) -> None:
    text = """HIERARCHY
ROOT r
{
  OFFSET 10 0 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT j
  {
    OFFSET 0 5 0
    CHANNELS 3 Xposition Yposition Zposition
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.01
1 2 3 0 7 0
"""
    motion = bvh.read(_write(tmp_path, text), units="mm")
    # Root: OFFSET + channels; below the root the channels replace the OFFSET.
    np.testing.assert_allclose(motion.positions[0], [[11, 2, 3], [11, 9, 3], [11, 10, 3]])
    assert motion.units == "mm" and motion.frame_rate == 100.0
    assert motion.skeleton is not None and motion.skeleton.lengths is None


@pytest.mark.parametrize(
    ("text", "rate"),
    [(".0083333", 120.0), ("0.00833333", 120.0), ("0.033367", 1 / 0.033367), ("0.04", 25.0)],
)
def test_frame_rate(text: str, rate: float) -> None:
    assert bvh._frame_rate(float(text), text) == pytest.approx(rate, rel=1e-12)


def test_frame_rate_override(tmp_path: Path) -> None:
    path = _write(tmp_path, _two_joints("Zrotation Xrotation Yrotation"))
    assert rankfill.read(path, frame_rate=60, units="cm").frame_rate == 60.0


def test_crlf_equals_lf(tmp_path: Path) -> None:
    text = _two_joints("Zrotation Yrotation Xrotation")
    lf = bvh.read(_write(tmp_path, text, "lf.bvh"), units="cm")
    crlf_path = tmp_path / "crlf.bvh"
    crlf_path.write_bytes(text.replace("\n", "\r\n").encode())
    crlf = bvh.read(crlf_path, units="cm")
    np.testing.assert_array_equal(lf.positions, crlf.positions)
    assert lf.point_names == crlf.point_names


def test_cmu_conversion(shared_data: Path) -> None:
    path = shared_data / "bvh" / "mocap_data_utilities" / "07_01.bvh"
    if not path.exists():
        pytest.skip(f"{path} not in the shared data")
    motion = rankfill.read(path, units="asf")
    assert motion.n_frames == 317 and motion.frame_rate == 120.0
    # 31 joints and 7 End Sites (toes x2, head, index fingers x2, thumbs x2).
    assert motion.n_points == 38
    assert motion.point_names[:3] == ["Hips", "LHipJoint", "LeftUpLeg"]
    assert sum(n.endswith("_end") for n in motion.point_names) == 7
    assert motion.skeleton is not None and motion.skeleton.lengths is not None
    lengths = motion.skeleton.edge_lengths(motion.positions)
    np.testing.assert_allclose(
        lengths, np.broadcast_to(motion.skeleton.lengths, lengths.shape), atol=1e-9
    )
    # The lfemur offset, ASF direction * length (0.34202 -0.939693 0) * 6.92462.
    femur = motion.skeleton.lengths[motion.point_names.index("LeftLeg") - 1]
    assert femur == pytest.approx(6.92462, abs=1e-4)
    # First frame: the AMC's first root translation.
    np.testing.assert_allclose(motion.positions[0, 0], [8.8721, 15.7511, -31.7081])


def test_other_exporter(shared_data: Path) -> None:
    path = shared_data / "bvh" / "lawrennd_mocap" / "11_01.bvh"
    if not path.exists():
        pytest.skip(f"{path} not in the shared data")
    motion = bvh.read(path)
    assert motion.n_frames == 598 and motion.frame_rate == 120.0
    names = motion.point_names
    assert names[0] == "hip" and "lShin" in names and "rFoot_end" in names
    assert motion.skeleton is not None
    lengths = motion.skeleton.edge_lengths(motion.positions)
    assert np.ptp(lengths, axis=0).max() < 1e-9


# ---------------------------------------------------------------------------------- errors
def _error(tmp_path: Path, text: str) -> FormatError:
    path = _write(tmp_path, text, "bad.bvh")
    with pytest.raises(FormatError) as info:
        bvh.read(path)
    assert info.value.path == path
    return info.value


def test_errors(tmp_path: Path) -> None:
    good = _two_joints("Zrotation Xrotation Yrotation").splitlines()
    # lines: 1 HIERARCHY, 2 ROOT, 3 {, 4 OFFSET, 5 CHANNELS, 6 JOINT, 7 {, 8 OFFSET, 9 CHANNELS,
    # 10 End Site, 11 {, 12 OFFSET, 13 }, 14 }, 15 }, 16 MOTION, 17 Frames, 18 Frame Time, 19-21

    def err(lines: list[str]) -> FormatError:
        return _error(tmp_path, "\n".join(lines) + "\n")

    def with_line(i: int, text: str) -> list[str]:
        out = good.copy()
        out[i - 1] = text
        return out

    assert "empty" in _error(tmp_path, "\n\n").message
    assert err(good[1:]).line == 1
    e = err(with_line(20, "1 2 3 90 90 0 0 0"))
    assert e.line == 20 and "8 values" in e.message and "9 channels" in e.message
    e = err(with_line(20, "1 2 3 90 nan 0 0 0 0"))
    assert e.line == 20 and "finite" in e.message
    e = err(with_line(20, "1 2 3 90 x 0 0 0 0"))
    assert e.line == 20 and "'x'" in e.message
    e = err(with_line(9, "CHANNELS 3 Zrotation Xrotation Wrotation"))
    assert e.line == 9 and "wrotation" in e.message
    assert "says 3 but lists 2" in err(with_line(9, "CHANNELS 3 Zrotation Xrotation")).message
    assert err(with_line(8, "OFFSET 0 two 0")).line == 8
    assert "positive" in err(with_line(18, "Frame Time: 0")).message
    e = err(with_line(17, "Frames: 5"))
    assert "truncated" in e.message
    assert "more frame lines" in err(with_line(17, "Frames: 2")).message
    assert "twice" in err(with_line(6, "  JOINT hips")).message
    e = err(good[:12])
    assert "truncated" in e.message
    assert err(with_line(14, "  {")).line == 14
    assert "no MOTION" in err(good[:15]).message
    e = err(with_line(17, "Frames: three"))
    assert e.line == 17


def test_deep_nesting_is_a_format_error(tmp_path: Path) -> None:
    depth = 5000
    text = "HIERARCHY\n" + "".join(
        f"{'ROOT' if i == 0 else 'JOINT'} j{i}\n{{\nOFFSET 0 1 0\n" for i in range(depth)
    )
    text += "}\n" * depth + "MOTION\nFrames: 0\nFrame Time: 0.01\n"
    try:
        motion = bvh.read(_write(tmp_path, text))
    except FormatError as exc:
        assert "nested" in exc.message
    else:
        assert motion.n_points == depth


# ---------------------------------------------------------------------------------- fuzz
_ALPHABET = "0123456789.-+eE \n\r\t{}:_naifXYZrotpsiJOINTEndSite"
_BASE = _two_joints("Zrotation Xrotation Yrotation")
_EDITS = ("delete", "insert", "replace", "cut")


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz_bvh")


@settings(max_examples=100, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_mutations(_BASE, _ALPHABET, _EDITS), st.text(max_size=200)))
def test_fuzz_only_format_errors(fuzz_dir: Path, text: str) -> None:
    path = fuzz_dir / "f.bvh"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        motion = bvh.read(path, units="cm")
    except FormatError as exc:
        assert exc.path == path
    else:
        assert np.isfinite(motion.positions).all()


def test_units_guessed_from_the_figure_height(shared_data: Path) -> None:
    d = shared_data / "bvh"
    cmu = d / "mocap_data_utilities/07_01.bvh"
    if not cmu.exists():
        pytest.skip("no shared BVH data")
    # CMU's BVH conversions keep the ASF unit: 25 units is 0.25 m as cm, 1.41 m as ASF units.
    with pytest.warns(UserWarning, match="read as asf"):
        m = rankfill.read(cmu)
    height_m = bvh.figure_height(m.positions) * metres_per_unit(m.units)
    assert m.units == "asf" and bvh.PLAUSIBLE_HEIGHT_M[0] < height_m < bvh.PLAUSIBLE_HEIGHT_M[1]
    # The same joints as the CMU AMC of that take, in the same unit (the ASF's own).
    amc = rankfill.read(shared_data / "cmu/asf_amc/07/07_01.amc")
    amc_height = bvh.figure_height(amc.positions)
    assert amc.units == "asf" and bvh.figure_height(m.positions) == pytest.approx(
        amc_height, rel=0.1
    )
    # An explicit unit is taken as given, without a warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert rankfill.read(cmu, units="cm").units == "cm"
    # A file already plausible in cm stays cm.
    other = d / "lawrennd_mocap/11_01.bvh"
    if other.exists():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert rankfill.read(other).units == "cm"


def test_implausible_height_warns_and_keeps_cm() -> None:
    assert bvh.guess_units(170.0) == ("cm", True)
    assert bvh.guess_units(27.0) == ("asf", True)
    assert bvh.guess_units(1700.0) == ("mm", True)
    assert bvh.guess_units(1e6) == ("cm", False)
    assert bvh.guess_units(float("nan")) == ("cm", False)


@pytest.mark.parametrize("frame_time", ["1000000000", "1e-9"])
def test_frame_time_no_capture_has_names_file_and_line(tmp_path: Path, frame_time: str) -> None:
    # Fuzzing: such a Frame Time surfaced as Motion's InputError, with neither file nor line.
    text = _two_joints("Zrotation Xrotation Yrotation").replace("0.04", frame_time)
    path = _write(tmp_path, text)
    with pytest.raises(FormatError, match="is outside") as info:
        rankfill.read(path, units="cm")
    assert info.value.line == 18 and str(path) in str(info.value)


def test_no_frames_is_refused_by_read(tmp_path: Path) -> None:
    # A hierarchy with "Frames: 0" used to give an empty motion, and `fill` an empty output.
    text = _two_joints("Zrotation Xrotation Yrotation")
    text = text[: text.index("Frames:")] + "Frames: 0\nFrame Time: 0.04\n"
    path = _write(tmp_path, text)
    with pytest.raises(FormatError, match="no frames") as info:
        rankfill.read(path, units="cm")
    assert str(path) in str(info.value)


def test_a_joint_that_never_moves_is_not_part_of_the_figures_height() -> None:
    # Bandai-Namco's BVH files: ROOT joint_Root stays at the origin while Hips and the body
    # below it walk 8.5 m away: the figure's height was the distance walked, and a file in cm
    # was told that no unit makes it a human height.
    frames = 100
    body = np.array([[0.0, 90.0, 0.0], [0.0, 170.0, 0.0], [0.0, 5.0, 0.0], [20.0, 140.0, 0.0]])
    walk = np.linspace(0.0, 850.0, frames)
    pos = np.repeat(body[None], frames, axis=0)
    pos[:, :, 2] += walk[:, None]
    with_root = np.concatenate([np.zeros((frames, 1, 3)), pos], axis=1)
    assert bvh.figure_height(with_root) == pytest.approx(165.0)
    assert bvh.guess_units(bvh.figure_height(with_root)) == ("cm", True)
    # Without a reference joint nothing changes.
    assert bvh.figure_height(pos) == pytest.approx(165.0)


def test_a_rotation_no_capture_makes_is_refused_naming_the_line(tmp_path: Path) -> None:
    # 1e300 degrees is finite, so it was taken as a turn: the joint pointed anywhere. Unwrapped
    # angles past 360 (a spinning figure) still read.
    joints = "ROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
    joints += "Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 20 0\n  }\n}\n"
    frames = [f"{i} 0 0 {720 * i} 0 0" for i in range(5)]
    good = tmp_path / "spin.bvh"
    good.write_text(
        f"HIERARCHY\n{joints}MOTION\nFrames: 5\nFrame Time: 0.04\n" + "\n".join(frames) + "\n"
    )
    assert rankfill.read(good, units="cm").n_frames == 5
    frames[3] = "3 0 0 1e300 0 0"
    bad = tmp_path / "stray.bvh"
    bad.write_text(
        f"HIERARCHY\n{joints}MOTION\nFrames: 5\nFrame Time: 0.04\n" + "\n".join(frames) + "\n"
    )
    with pytest.raises(FormatError, match="hips Zrotation = 1e\\+300 degrees") as info:
        rankfill.read(bad, units="cm")
    assert info.value.line == 17 and bad.name in str(info.value)  # frame 3 of 0-4
