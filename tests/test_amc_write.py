"""AMC writer: exact round trips, the ASF beside the output, angles solved from positions."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill import data
from rankfill.cli import app
from rankfill.errors import InputError, OutputError
from rankfill.io import asf_amc

MM = rankfill.units.conversion_factor("asf", "mm")


@pytest.fixture(scope="module")
def walk() -> rankfill.Motion:
    return rankfill.read(data.CMU_07_01_AMC)


def _moved_angles(motion: rankfill.Motion, frames: slice, size: float, seed: int) -> np.ndarray:
    """Positions of the take with every rotation DOF of ``frames`` moved by up to ``size`` rad."""
    src = motion.source
    rng = np.random.default_rng(seed)
    values = {k: v.copy() for k, v in src.frames.values.items()}
    for name, v in values.items():
        dofs = src.asf.root.order if name == "root" else src.asf.bone(name).dof
        rot = [i for i, d in enumerate(dofs) if d in ("rx", "ry", "rz")]
        block = v[frames]
        block[:, rot] += rng.uniform(-size, size, (len(block), len(rot)))
        v[frames] = block
    return np.asarray(asf_amc.forward_kinematics(src.asf, values) * src.scale)


def test_an_unchanged_motion_is_written_back_with_its_skeleton(
    walk: rankfill.Motion, tmp_path: Path
) -> None:
    out = rankfill.write(walk, tmp_path / "07_01_copy.amc")
    asf = tmp_path / "07.asf"
    assert asf.read_bytes() == data.CMU_07_ASF.read_bytes()
    again = rankfill.read(out)  # finds 07.asf beside it
    assert np.array_equal(again.positions, walk.positions)
    assert again.first_frame == walk.first_frame and again.point_names == walk.point_names
    # The angles read back are the file's to the bit (written in degrees, read as radians).
    for name, v in walk.source.frames.values.items():
        assert np.array_equal(again.source.frames.values[name], v), name
    # A second output of the same subject beside it shares the ASF; converted units go back.
    rankfill.write(walk.to_units("mm"), tmp_path / "07_01_mm.amc")
    np.testing.assert_allclose(rankfill.read(tmp_path / "07_01_mm.amc").positions, walk.positions)


def test_changed_frames_are_solved_from_their_positions(
    walk: rankfill.Motion, tmp_path: Path
) -> None:
    # Every joint turned by up to 10 degrees over frames 100-120: the knees and elbows turn
    # about one axis, so the thigh's and the upper arm's twist must be solved with them.
    target = _moved_angles(walk, slice(100, 120), np.deg2rad(10.0), 0)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        out = rankfill.write(walk.replace(positions=target), tmp_path / "07_01_moved.amc")
    got = rankfill.read(out)
    off = np.linalg.norm(got.positions - target, axis=2) * MM
    assert off.max() < 0.5, off.max()
    assert np.median(off[100:120]) < 1e-6
    # Frames whose positions did not change keep the file's values exactly.
    for name, v in walk.source.frames.values.items():
        assert np.array_equal(got.source.frames.values[name][:100], v[:100]), name
        assert np.array_equal(got.source.frames.values[name][120:], v[120:]), name


def test_positions_no_skeleton_can_take_are_reported(walk: rankfill.Motion, tmp_path: Path) -> None:
    target = walk.positions.copy()
    knee = walk.point_names.index("ltibia")
    target[50, knee] += 3.0  # 17 cm off the shin's length
    # (Frame numbers are the file's: its array index 50 is its frame 51.)
    with pytest.warns(UserWarning, match=r"degrees of freedom.*(ltibia|lfoot) at frame 51\)"):
        out = rankfill.write(walk.replace(positions=target), tmp_path / "07_01_bad.amc")
    got = rankfill.read(out)
    # The leg is written as near as the skeleton allows, the rest of the frame where it was.
    others = np.ones(walk.n_points, dtype=bool)
    others[[knee - 1, knee, knee + 1, knee + 2]] = False  # lfemur, ltibia, lfoot, ltoes
    np.testing.assert_allclose(got.positions[50, others], walk.positions[50, others], atol=1e-9)
    # A filled sample gives way to the measured ones: marked filled, the bad ankle no longer
    # pulls the measured knee (lfemur's end) off its place.
    flagged = walk.replace(positions=target)
    flagged.filled[50, knee] = True
    with pytest.warns(UserWarning, match="degrees of freedom"):
        out = rankfill.write(flagged, tmp_path / "07_01_flag.amc")
    kept = rankfill.read(out).positions[50, knee - 1]
    moved = got.positions[50, knee - 1]
    assert np.linalg.norm(kept - walk.positions[50, knee - 1]) * MM < 0.05
    assert np.linalg.norm(moved - walk.positions[50, knee - 1]) * MM > 2.0


def test_another_skeleton_beside_the_output_is_never_overwritten(
    walk: rankfill.Motion, tmp_path: Path
) -> None:
    other = tmp_path / "07.asf"
    other.write_text("# another subject's skeleton\n")
    with pytest.raises(
        OutputError, match=r"07\.asf: another skeleton.*delete it to write this one"
    ):
        rankfill.write(walk, tmp_path / "07_01.amc")
    assert other.read_text() == "# another subject's skeleton\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["07.asf"]


def test_only_a_motion_read_from_amc_is_written_as_amc(tmp_path: Path) -> None:
    serve = rankfill.read(data.TENNIS_C3D)
    with pytest.raises(InputError, match=r"x\.amc.*joint angles of an ASF skeleton"):
        rankfill.write(serve, tmp_path / "x.amc")
    code = CliRunner().invoke(app, ["fill", str(data.SAMPLE_C3D), "-o", str(tmp_path / "y.amc")])
    assert code.exit_code == 2 and "AMC output needs an input of that format" in code.output
    assert not list(tmp_path.iterdir())


def test_crops_and_filled_flags_come_back(walk: rankfill.Motion, tmp_path: Path) -> None:
    part = walk.select_frames(40, 90)
    flagged = part.copy()
    flagged.filled[5:9, 3] = True
    out = rankfill.write(flagged, tmp_path / "07_01_part.amc")
    back = rankfill.read(out)
    assert back.first_frame == walk.first_frame + 40 and back.n_frames == 50
    assert np.array_equal(back.positions, walk.positions[40:90])
    assert np.array_equal(back.filled, flagged.filled)


def test_the_cli_fills_an_amc_take_into_amc(tmp_path: Path) -> None:
    src = tmp_path / "in"
    src.mkdir()
    (src / "07.asf").write_bytes(data.CMU_07_ASF.read_bytes())
    (src / "07_01.amc").write_bytes(data.CMU_07_01_AMC.read_bytes())
    out = tmp_path / "out"
    out.mkdir()
    result = CliRunner().invoke(app, ["fill", str(src / "07_01.amc"), "-o", str(out / "07_01.amc")])
    assert result.exit_code == 0, result.output
    assert (out / "07.asf").is_file()
    got = rankfill.read(out / "07_01.amc")
    assert np.array_equal(got.positions, rankfill.read(src / "07_01.amc").positions)


def test_every_shared_amc_round_trips(shared_data: Path, tmp_path: Path) -> None:
    amcs = sorted((shared_data / "cmu" / "asf_amc").glob("*/*.amc"))
    if not amcs:
        pytest.skip("no CMU AMC files in the shared data")
    for i, path in enumerate(amcs[:: max(1, len(amcs) // 12)]):
        motion = rankfill.read(path)
        folder = tmp_path / str(i)
        folder.mkdir()
        back = rankfill.read(rankfill.write(motion, folder / path.name))
        assert np.array_equal(back.positions, motion.positions), path.name


ODD_ASF = """:version 1.10
:name odd
:units
  mass 1.0
  length 0.45
  angle rad
:root
  order RZ RY RX TX TY TZ
  axis ZYX
  position 1 2 3
  orientation 0.1 0.2 0.3
:bonedata
  begin
    id 1
    name a
    direction 0 1 0
    length 2
    axis 0 0 1.2 XYZ
    dof rx rz
    limits (-3 3)
    (-3 3)
  end
  begin
    id 2
    name b
    direction 1 0 0
    length 1
    axis 0.3 0 0 XYZ
    dof ry rx rz
    limits (-3 3)
    (-3 3)
    (-3 3)
  end
  begin
    id 3
    name c
    direction 0 0 1
    length 1.5
    axis 0 0 0 XYZ
    dof tx l
    limits (-1 1)
    (-1 1)
  end
  begin
    id 4
    name d
    direction 0 1 1
    length 0.5
    axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root a c
    a b
    b d
  end
"""


def test_an_odd_skeleton_round_trips_and_is_solved(tmp_path: Path) -> None:
    # Rotations before translations at the root, radians, a two-axis bone under the root, a
    # bone with a translation and a length DOF (kept as the file's), a bone without DOFs, and
    # a frame that leaves a bone out (not :FULLY-SPECIFIED: its DOFs are zero).
    (tmp_path / "odd.asf").write_text(ODD_ASF)
    rng = np.random.default_rng(0)
    lines = [":RADIANS"]
    for f in range(1, 9):
        lines.append(str(f))
        lines.append("root " + " ".join(f"{v:.6f}" for v in rng.uniform(-1, 1, 6)))
        lines.append("a " + " ".join(f"{v:.6f}" for v in rng.uniform(-1, 1, 2)))
        if f != 4:
            lines.append("b " + " ".join(f"{v:.6f}" for v in rng.uniform(-1, 1, 3)))
        lines.append("c " + " ".join(f"{v:.6f}" for v in rng.uniform(-0.5, 0.5, 2)))
    (tmp_path / "odd_1.amc").write_text("\n".join(lines) + "\n")
    motion = rankfill.read(tmp_path / "odd_1.amc")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    back = rankfill.read(rankfill.write(motion, out_dir / "odd_1.amc"))
    assert np.array_equal(back.positions, motion.positions)
    assert (out_dir / "odd.asf").read_text() == ODD_ASF
    values = {k: v.copy() for k, v in motion.source.frames.values.items()}
    values["root"][2:5, :3] += 0.2
    values["a"][2:5] -= 0.15
    values["b"][2:5] += 0.1
    target = asf_amc.forward_kinematics(motion.source.asf, values) * motion.source.scale
    moved = rankfill.read(rankfill.write(motion.replace(positions=target), out_dir / "odd_2.amc"))
    assert np.abs(moved.positions - target).max() < 1e-6


def test_blocks_of_frames_give_the_same_file(
    walk: rankfill.Motion, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rankfill.io import _amc_pose

    target = _moved_angles(walk, slice(30, 70), np.deg2rad(8.0), 2)
    moved = walk.replace(positions=target)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a few tenths of a mm off on the hands, both ways
        whole = rankfill.write(moved, tmp_path / "a" / "07_01.amc")
        monkeypatch.setattr(_amc_pose, "FRAME_BLOCK", 7)
        blocks = rankfill.write(moved, tmp_path / "b" / "07_01.amc")
    assert whole.read_text() == blocks.read_text()


def test_skeleton_names_the_reader_would_not_find_are_refused(
    walk: rankfill.Motion, tmp_path: Path
) -> None:
    # "_lead.amc" would get a skeleton named ".asf", which nothing finds again.
    with pytest.raises(OutputError, match="must start with its subject"):
        rankfill.write(walk, tmp_path / "_lead.amc")
    # The reader finds 07.ASF as well as 07.asf: another skeleton under either is refused.
    (tmp_path / "07.ASF").write_text("# another subject\n")
    with pytest.raises(OutputError, match=r"07\.ASF: another skeleton"):
        rankfill.write(walk, tmp_path / "07_x.amc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["07.ASF"]
    with pytest.raises(InputError, match="no frames"):
        rankfill.write(walk.select_frames(5, 5), tmp_path / "07_e.amc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["07.ASF"]


def test_a_skeleton_another_writer_put_there_first_is_never_replaced(
    walk: rankfill.Motion, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Two batch workers: both found no 07.asf, the other one wrote its skeleton first.
    monkeypatch.setattr(asf_amc, "skeleton_for", lambda m, p: (tmp_path / "07.asf", b"mine\n"))
    (tmp_path / "07.asf").write_bytes(b"theirs\n")
    with pytest.raises(OutputError, match="another skeleton"):
        rankfill.write(walk, tmp_path / "07_01.amc")
    assert (tmp_path / "07.asf").read_bytes() == b"theirs\n"
    assert not (tmp_path / "07_01.amc").exists()


def test_poses_from_elsewhere_in_the_take_are_reached(shared_data: Path, tmp_path: Path) -> None:
    # Each target is a pose the same skeleton holds (20 frames later in the take), so it can
    # be written exactly; from the file's own angles the upper arm's twist that the elbow's
    # one axis needs was out of reach of the local steps (105 mm at rhumerus).
    path = shared_data / "cmu" / "asf_amc" / "11" / "11_01.amc"
    if not path.is_file():
        pytest.skip("CMU 11_01 not in the shared data")
    motion = rankfill.read(path)
    target = motion.positions[20:].copy()
    part = motion.select_frames(0, motion.n_frames - 20)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = rankfill.read(rankfill.write(part.replace(positions=target), tmp_path / "11_01.amc"))
    assert np.linalg.norm(back.positions - target, axis=2).max() * MM < 2.0


def test_what_an_amc_cannot_hold_is_said(walk: rankfill.Motion, tmp_path: Path) -> None:
    # No frame rate in the format: another rate than CMU's is warned about, not dropped silently.
    with pytest.warns(UserWarning, match="store no frame rate; this motion's 60 Hz"):
        rankfill.write(walk.replace(frame_rate=60.0), tmp_path / "07_01.amc")


def test_the_solvers_derivatives_are_those_of_the_placement(walk: rankfill.Motion) -> None:
    # The angles' derivatives are computed in closed form (a turn about a world axis moves
    # what it carries by w x arm); central differences of the placement itself are the check,
    # on chains of one-, two- and three-axis bones with fixed ones below (a hand's thumb).
    from rankfill.io import _amc_pose

    asf = walk.source.asf
    rng = np.random.default_rng(3)
    frames = np.arange(30)
    values = {k: v[:30].copy() for k, v in walk.source.frames.values.items()}
    for name in ("root", "lfemur", "rhumerus", "lclavicle", "lowerneck"):
        group = [(name, -1)]
        for i, (above, _) in enumerate(group):
            group += [
                (c, i)
                for c in asf.hierarchy.get(above, [])
                if 0 < sum(d in ("rx", "ry", "rz") for d in asf.bone(c).dof) < 3
            ]
        links = [_amc_pose._link(asf, b, values, frames, i) for b, i in group]
        params = np.concatenate(
            [values[b][:, k.cols] for (b, _), k in zip(group, links, strict=True)], axis=1
        )
        params = params + rng.uniform(-0.5, 0.5, params.shape)
        points, _, jac = _amc_pose._placed(links, params, frames, jacobian=True)
        assert jac is not None and jac.shape == (*points.shape, params.shape[1])
        for col in range(params.shape[1]):
            e = np.zeros(params.shape[1])
            e[col] = 1e-6
            ahead = _amc_pose._placed(links, params + e, frames)[0]
            behind = _amc_pose._placed(links, params - e, frames)[0]
            np.testing.assert_allclose(
                jac[..., col], (ahead - behind) / 2e-6, atol=1e-7 * np.abs(points).max()
            )
