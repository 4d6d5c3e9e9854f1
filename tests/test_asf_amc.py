"""ASF/AMC reader and forward kinematics, on the bundled and shared CMU files."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rankfill
from rankfill.data import CMU_07_01_AMC, CMU_07_ASF, load_cmu_07_01
from rankfill.errors import FormatError, InputError
from rankfill.io import asf_amc, bvh
from rankfill.units import ASF_UNIT_M

CMU_BONES = [
    "lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes", "rhipjoint", "rfemur", "rtibia", "rfoot",
    "rtoes", "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head", "lclavicle",
    "lhumerus", "lradius", "lwrist", "lhand", "lfingers", "lthumb", "rclavicle", "rhumerus",
    "rradius", "rwrist", "rhand", "rfingers", "rthumb",
]  # fmt: skip


@pytest.fixture(scope="module")
def asf07() -> asf_amc.AsfSkeleton:
    return asf_amc.read_asf(CMU_07_ASF)


@pytest.fixture(scope="module")
def amc_text() -> str:
    return CMU_07_01_AMC.read_text()


def _first_frames(text: str, n: int) -> str:
    """The header and the first ``n`` frames of an AMC text."""
    out: list[str] = []
    count = 0
    for line in text.splitlines():
        if line.strip().isdigit():
            count += 1
            if count > n:
                break
        out.append(line)
    return "\n".join(out) + "\n"


def _assert_rigid(motion: rankfill.Motion, expected: list[float]) -> None:
    assert motion.skeleton is not None and motion.skeleton.lengths is not None
    lengths = motion.skeleton.edge_lengths(motion.positions)
    np.testing.assert_allclose(motion.skeleton.lengths, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lengths, np.broadcast_to(expected, lengths.shape), atol=1e-9)


# ---------------------------------------------------------------------------------- ASF
def test_read_asf_fields(asf07: asf_amc.AsfSkeleton) -> None:
    assert asf07.version == "1.10"
    assert asf07.name == "VICON"
    assert asf07.units == asf_amc.AsfUnits(mass=1.0, length=0.45, angle="deg")
    assert "BodyBuilder" in asf07.documentation
    assert asf07.root.order == ("tx", "ty", "tz", "rx", "ry", "rz")
    assert asf07.root.axis_order == "XYZ"
    assert [b.name for b in asf07.bones] == CMU_BONES
    assert [b.id for b in asf07.bones] == list(range(1, 31))
    femur = asf07.bone("lfemur")
    assert femur.length == pytest.approx(6.92462)
    np.testing.assert_allclose(femur.axis, [0, 0, math.radians(20)])
    assert femur.dof == ("rx", "ry", "rz")
    np.testing.assert_allclose(
        femur.limits, np.radians([(-160, 20), (-70, 70), (-60, 70)]), rtol=1e-12
    )
    np.testing.assert_allclose(np.linalg.norm(femur.direction), 1.0, rtol=1e-15)
    assert asf07.bone("lhipjoint").dof == ()
    assert asf07.hierarchy["root"] == ["lhipjoint", "rhipjoint", "lowerback"]
    assert asf07.hierarchy["thorax"] == ["lowerneck", "lclavicle", "rclavicle"]
    assert asf07.bone("lclavicle").parent == "thorax"
    assert asf07.bone("lowerback").parent == "root"


def test_rest_pose_is_sum_of_bone_vectors(asf07: asf_amc.AsfSkeleton) -> None:
    """With all DOFs zero, every bone end is its parent's end plus direction * length."""
    pos = asf_amc.forward_kinematics(asf07, {"root": np.zeros((2, 6))})
    assert pos.shape == (2, 31, 3)
    expected = {"root": np.zeros(3)}
    for b in asf07.bones:  # ASF lists parents before children
        expected[b.name] = expected[b.parent] + b.direction * b.length
    np.testing.assert_allclose(pos[1], [expected[n] for n in asf07.point_names], atol=1e-12)


def _constant_distances(asf: asf_amc.AsfSkeleton, n: int = 40) -> set[tuple[int, int]]:
    """Point pairs whose distance does not change over ``n`` random poses (by the definition:
    forward kinematics of random DOF values)."""
    rng = np.random.default_rng(7)
    values = {"root": np.concatenate([rng.normal(size=(n, 3)), rng.uniform(-3, 3, (n, 3))], 1)}
    for b in asf.bones:
        if b.dof:
            values[b.name] = rng.uniform(-np.pi, np.pi, (n, len(b.dof)))
    x = asf_amc.forward_kinematics(asf, values)
    d = np.linalg.norm(x[:, :, None] - x[:, None], axis=3)
    const = np.ptp(d, axis=0) < 1e-9 * (1.0 + d.max())
    return {(int(i), int(j)) for i, j in zip(*np.nonzero(np.triu(const, 1)), strict=True)}


def test_rigid_pairs_are_the_skeletons_fixed_distances_that_no_bone_holds(
    tmp_path: Path, asf07: asf_amc.AsfSkeleton
) -> None:
    """Every pair of points at a constant distance in random poses, less the bones, is listed
    with that distance, and nothing else is: CMU's hip joints, and each wrist's end against its
    elbow (the wrist turns about its own direction only); with a wrist and a hand without DOFs,
    the hand's end against the forearm's ends too."""
    text = CMU_07_ASF.read_text()
    # the left wrist and hand without DOFs: rigid with the forearm
    wrist = text.replace("    dof ry\n    limits (-180.0 0.0)\n", "", 1)
    wrist = wrist.replace(
        "    dof rx rz\n    limits (-90.0 90.0)\n           (-45.0 45.0)\n", "", 1
    )
    assert len(wrist) < len(text) - 90
    (tmp_path / "rigid_wrist.asf").write_text(wrist)
    for asf in (asf07, asf_amc.read_asf(tmp_path / "rigid_wrist.asf")):
        bones = {tuple(sorted(e)) for e in asf.edges}
        pairs = asf.rigid_pairs()
        assert {(i, j) for i, j, _ in pairs} == _constant_distances(asf) - bones
        assert len(pairs) == (3 if asf is asf07 else 5)
        x = asf_amc.forward_kinematics(asf, {"root": np.zeros((1, 6))})[0]
        for i, j, length in pairs:
            assert length == pytest.approx(float(np.linalg.norm(x[i] - x[j])), rel=1e-12)
    names = asf07.point_names
    assert [(names[i], names[j]) for i, j, _ in asf07.rigid_pairs()] == [
        ("lhipjoint", "rhipjoint"),
        ("lhumerus", "lwrist"),
        ("rhumerus", "rwrist"),
    ]


def test_single_rotation_by_hand() -> None:
    """A 90 degree AMC rx on a bone whose frame is turned by axis 0 0 90 (L = C M C^-1)."""
    text = """:version 1.10
:name test
:units
  mass 1.0
  length 0.45
  angle deg
:root
  order TX TY TZ RX RY RZ
  axis XYZ
  position 0 0 0
  orientation 0 0 0
:bonedata
  begin
    id 1
    name a
    direction 0 1 0
    length 2
    axis 0 0 90 XYZ
    dof rx
    limits (-180 180)
  end
  begin
    id 2
    name b
    direction 1 0 0
    length 1
    axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root a
    a b
  end
"""
    asf = asf_amc._parse_asf(text, Path("t.asf"))
    angle = np.array([[np.pi / 2]])
    pos = asf_amc.forward_kinematics(
        asf, {"root": np.array([[1.0, 2.0, 3.0, 0, 0, 0]]), "a": angle}
    )
    # C = Rz(90) maps local x to world y, so M = Rx(90) in that frame is a world Ry(90):
    # it leaves a's direction (0, 1, 0) alone and turns b's (1, 0, 0) into (0, 0, -1).
    np.testing.assert_allclose(pos[0], [[1, 2, 3], [1, 4, 3], [1, 4, 2]], atol=1e-12)


# ---------------------------------------------------------------------------------- read
def test_bundled_07_01() -> None:
    motion = load_cmu_07_01()
    assert motion.n_frames == 316 and motion.n_points == 31
    assert motion.to_matrix().shape == (93, 316)
    assert motion.units == "asf" and motion.frame_rate == 120.0
    assert motion.point_names == ["root", *CMU_BONES]
    assert not motion.missing.any()
    asf = asf_amc.read_asf(CMU_07_ASF)
    assert motion.skeleton is not None
    assert len(motion.skeleton.edges) == 30
    names = motion.point_names
    assert (names.index("root"), names.index("lowerback")) in motion.skeleton.edges
    assert (names.index("thorax"), names.index("lclavicle")) in motion.skeleton.edges
    _assert_rigid(motion, [b.length for b in asf.bones])
    # The root point follows the AMC root translation (first frame of 07_01.amc).
    np.testing.assert_allclose(motion.positions[0, 0], [8.87208, 15.7511, -31.7081])


def test_units_m_and_mm() -> None:
    asf_units = rankfill.read(CMU_07_01_AMC, skeleton=CMU_07_ASF)
    metres = rankfill.read(CMU_07_01_AMC, skeleton=CMU_07_ASF, units="m")
    mm = load_cmu_07_01("mm")
    assert metres.units == "m" and mm.units == "mm"
    np.testing.assert_allclose(metres.positions, asf_units.positions * ASF_UNIT_M, rtol=1e-12)
    np.testing.assert_allclose(mm.positions, metres.positions * 1000, rtol=1e-12)
    assert metres.skeleton is not None and asf_units.skeleton is not None
    assert metres.skeleton.lengths is not None and asf_units.skeleton.lengths is not None
    np.testing.assert_allclose(
        np.array(metres.skeleton.lengths),
        np.array(asf_units.skeleton.lengths) * ASF_UNIT_M,
        rtol=1e-12,
    )
    # A femur of a walking adult is 35-50 cm.
    femur = metres.skeleton.lengths[metres.point_names.index("lfemur") - 1]
    assert 0.35 < femur < 0.5


def test_length_factor_rescales(tmp_path: Path, amc_text: str) -> None:
    """``length 0.9`` means the file's numbers are half as long as with CMU's 0.45."""
    text = CMU_07_ASF.read_text().replace("length 0.45", "length 0.9")
    (tmp_path / "07.asf").write_text(text)
    (tmp_path / "07_01.amc").write_text(_first_frames(amc_text, 5))
    half = asf_amc.read(tmp_path / "07_01.amc", units="asf")
    full = asf_amc.read(tmp_path / "07_01.amc", skeleton=CMU_07_ASF)
    np.testing.assert_allclose(half.positions, full.positions * 0.5, rtol=1e-12)


def test_radians_equal_degrees(tmp_path: Path, amc_text: str, asf07: asf_amc.AsfSkeleton) -> None:
    lines = []
    for line in _first_frames(amc_text, 4).splitlines():
        tok = line.split()
        if line == ":DEGREES":
            line = ":RADIANS"
        elif tok and not tok[0].isdigit() and not line.startswith((":", "#")):
            vals = [float(v) for v in tok[1:]]
            first_rot = 3 if tok[0] == "root" else 0
            vals = vals[:first_rot] + [math.radians(v) for v in vals[first_rot:]]
            line = " ".join([tok[0], *(repr(v) for v in vals)])
        lines.append(line)
    (tmp_path / "rad.amc").write_text("\n".join(lines))
    (tmp_path / "deg.amc").write_text(_first_frames(amc_text, 4))
    rad = asf_amc.read(tmp_path / "rad.amc", skeleton=asf07)
    deg = asf_amc.read(tmp_path / "deg.amc", skeleton=asf07)
    assert asf_amc.read_amc(tmp_path / "rad.amc", asf07).angle_unit == "rad"
    np.testing.assert_allclose(rad.positions, deg.positions, atol=1e-9)


def test_crlf_equals_lf(tmp_path: Path) -> None:
    for src, name in ((CMU_07_ASF, "07.asf"), (CMU_07_01_AMC, "07_01.amc")):
        (tmp_path / name).write_bytes(
            src.read_bytes().replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
        )
    crlf = rankfill.read(tmp_path / "07_01.amc")
    lf = load_cmu_07_01()
    assert b"\r\n" in (tmp_path / "07_01.amc").read_bytes()
    np.testing.assert_array_equal(crlf.positions, lf.positions)
    assert crlf.point_names == lf.point_names


@pytest.mark.parametrize(
    ("subject", "trial"),
    [("01", "01_01"), ("35", "35_01"), ("49", "49_18"), ("05", "05_13"), ("124", "124_03")],
)
def test_shared_cmu_files(shared_data: Path, subject: str, trial: str) -> None:
    folder = shared_data / "cmu" / "asf_amc" / subject
    amc = folder / f"{trial}.amc"
    if not amc.exists():
        pytest.skip(f"{amc} not in the shared data")
    motion = rankfill.read(amc)  # finds <subject>.asf beside it
    asf = asf_amc.read_asf(folder / f"{subject}.asf")
    n_frames = sum(1 for ln in amc.read_text().splitlines() if ln.strip().isdigit())
    assert motion.n_frames == n_frames and motion.n_points == 31
    assert motion.point_names == ["root", *CMU_BONES]
    _assert_rigid(motion, [b.length for b in asf.bones])
    # A person stands on the ground: head well above the toes in every frame (Y is up).
    head = motion.positions[:, motion.point_names.index("head"), 1]
    toes = motion.positions[:, motion.point_names.index("ltoes"), 1]
    assert np.median(head - toes) > 20  # ASF units: about 1.1 m


def test_frame_numbers_not_starting_at_one(shared_data: Path) -> None:
    amc = shared_data / "cmu" / "asf_amc" / "124" / "124_03.amc"
    if not amc.exists():
        pytest.skip("124_03 not in the shared data")
    frames = asf_amc.read_amc(amc, asf_amc.read_asf(amc.with_name("124.asf")))
    assert frames.frame_numbers[0] == 700
    np.testing.assert_array_equal(np.diff(frames.frame_numbers), 1)


# ---------------------------------------------------------------------------------- finding the ASF
def test_find_sibling_asf(tmp_path: Path) -> None:
    shutil.copy(CMU_07_ASF, tmp_path / "07.ASF")
    shutil.copy(CMU_07_01_AMC, tmp_path / "07_01.amc")
    assert asf_amc.find_asf(tmp_path / "07_01.amc") == tmp_path / "07.ASF"
    np.testing.assert_array_equal(
        rankfill.read(tmp_path / "07_01.amc").positions, load_cmu_07_01().positions
    )
    # Another name, but the only ASF there.
    shutil.move(tmp_path / "07.ASF", tmp_path / "walker.asf")
    assert asf_amc.find_asf(tmp_path / "07_01.amc") == tmp_path / "walker.asf"
    # Two candidates, neither named after the subject: ambiguous.
    shutil.copy(CMU_07_ASF, tmp_path / "other.asf")
    with pytest.raises(InputError, match="--skeleton"):
        rankfill.read(tmp_path / "07_01.amc")


def test_amc_without_asf(tmp_path: Path) -> None:
    shutil.copy(CMU_07_01_AMC, tmp_path / "13_30.amc")
    with pytest.raises(InputError, match=r"13\.asf.*--skeleton"):
        rankfill.read(tmp_path / "13_30.amc")
    # ... and works once told which skeleton to use.
    assert rankfill.read(tmp_path / "13_30.amc", skeleton=CMU_07_ASF).n_points == 31


def test_skeleton_object_rejected() -> None:
    with pytest.raises(InputError, match="ASF"):
        asf_amc.read(CMU_07_01_AMC, skeleton=rankfill.Skeleton([(0, 1)]))  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------- BVH cross-check
def _structural_map(asf: asf_amc.AsfSkeleton, bf: bvh.BvhFile) -> dict[int, int]:
    """ASF point -> BVH point, walking both trees child by child.

    A BVH joint converted from an ASF bone sits at the bone's START, so the ASF point (the bone's
    END) is where that joint's children (or its End Site) start.
    """
    points = {n: i for i, n in enumerate(asf.point_names)}
    mapping = {0: 0}

    def walk(asf_name: str, joint: int) -> None:
        kids = asf.hierarchy.get(asf_name, [])
        bkids = [c for c in bf.joints[joint].children if not bf.joints[c].end_site]
        assert len(kids) == len(bkids), (asf_name, bf.joints[joint].name)
        for bone, child in zip(kids, bkids, strict=True):
            mapping[points[bone]] = bf.joints[child].children[0]
            walk(bone, child)

    walk("root", 0)
    return mapping


@pytest.mark.parametrize("trial", ["07_01", "35_01", "49_18"])
def test_fk_agrees_with_cmu_bvh_conversion(shared_data: Path, trial: str) -> None:
    """The BVH conversions in Mocap-Data-Utilities were made from these AMC files by other code.

    That converter keeps ASF units but gives branching bones (thorax, wrists) zero length; with
    those zeroed here the two FKs must agree to the BVH's 4-5 printed decimals in every frame.
    """
    subject = trial.split("_")[0]
    amc = shared_data / "cmu" / "asf_amc" / subject / f"{trial}.amc"
    bvh_path = shared_data / "bvh" / "mocap_data_utilities" / f"{trial}.bvh"
    if not (amc.exists() and bvh_path.exists()):
        pytest.skip(f"{trial} AMC/BVH pair not in the shared data")
    asf = asf_amc.read_asf(amc.with_name(f"{subject}.asf"))
    bf = bvh.parse(bvh_path)
    mapping = _structural_map(asf, bf)
    assert sorted(mapping) == list(range(31))
    zeroed = []
    bones = []
    for b in asf.bones:
        if np.linalg.norm(bf.joints[mapping[asf.point_names.index(b.name)]].offset) == 0:
            zeroed.append(b.name)
            b = dataclasses.replace(b, length=0.0)
        bones.append(b)
    assert zeroed == ["thorax", "lwrist", "rwrist"]
    ours = asf_amc.read(amc, skeleton=dataclasses.replace(asf, bones=bones))
    theirs = bvh.read(bvh_path, units="asf")
    assert theirs.n_frames == ours.n_frames + 1  # the BVH starts with a T-pose frame
    other = theirs.positions[1:, [mapping[i] for i in range(31)]]
    dist = np.linalg.norm(ours.positions - other, axis=2)
    assert np.sqrt(np.mean(dist**2)) < 1e-4  # ASF units (~6 micrometres)
    assert dist.max() < 5e-4
    # Points whose chain to the root has no zeroed bone agree with the true skeleton too.
    true = asf_amc.read(amc, skeleton=asf)
    legs = [asf.point_names.index(n) for n in ("ltoes", "rtoes", "upperback")]
    np.testing.assert_allclose(true.positions[:, legs], other[:, legs], atol=5e-4)


def _similarity_rms(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Scale and RMS residual of the best ``b ~ s R a + t`` (Umeyama)."""
    ma, mb = a.mean(0), b.mean(0)
    ac, bc = a - ma, b - mb
    u, s, vt = np.linalg.svd(bc.T @ ac)
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rot = u @ d @ vt
    scale = float((s * np.diag(d)).sum() / (ac**2).sum())
    fitted = scale * ac @ rot.T + mb
    return scale, float(np.sqrt(np.mean(np.sum((fitted - b) ** 2, axis=1))))


def test_fk_agrees_with_retargeted_bvh(shared_data: Path) -> None:
    """lawrennd's 11_01.bvh is a retarget onto another skeleton (other bone lengths and names):
    limb joints must still follow ours up to a similarity transform. (Applying the DOFs in reverse
    order gives 3x the residual, dropping the ASF axis frames 6x.)"""
    amc = shared_data / "cmu" / "asf_amc" / "11" / "11_01.amc"
    bvh_path = shared_data / "bvh" / "lawrennd_mocap" / "11_01.bvh"
    if not (amc.exists() and bvh_path.exists()):
        pytest.skip("11_01 AMC/BVH pair not in the shared data")
    ours = rankfill.read(amc)
    theirs = bvh.read(bvh_path)
    pairs = {
        "rhipjoint": "rThigh", "rfemur": "rShin", "rtibia": "rFoot",
        "lhipjoint": "lThigh", "lfemur": "lShin", "ltibia": "lFoot",
        "rclavicle": "rShldr", "rhumerus": "rForeArm", "rradius": "rHand",
        "lclavicle": "lShldr", "lhumerus": "lForeArm", "lradius": "lHand",
    }  # fmt: skip
    a = ours.positions[:, [ours.point_names.index(k) for k in pairs]]
    b = theirs.positions[1:, [theirs.point_names.index(v) for v in pairs.values()]]
    scale, rms = _similarity_rms(a.reshape(-1, 3), b.reshape(-1, 3))
    height = np.ptp(b[..., 1])
    assert 4.5 < scale < 6.5  # BVH in cm-like units, 1 ASF unit = 5.6 cm
    assert rms < 0.06 * height


# ---------------------------------------------------------------------------------- errors
def _amc_error(tmp_path: Path, text: str, asf: asf_amc.AsfSkeleton) -> FormatError:
    path = tmp_path / "bad.amc"
    path.write_text(text)
    with pytest.raises(FormatError) as info:
        asf_amc.read(path, skeleton=asf)
    assert info.value.path == path
    return info.value


def test_amc_errors(tmp_path: Path, amc_text: str, asf07: asf_amc.AsfSkeleton) -> None:
    base = _first_frames(amc_text, 3).splitlines()
    # base: 0 comment, 1 :FULLY-SPECIFIED, 2 :DEGREES, 3 "1", 4 root, 5 lowerback ...
    assert base[3] == "1" and base[4].startswith("root")

    def err(lines: list[str]) -> FormatError:
        return _amc_error(tmp_path, "\n".join(lines) + "\n", asf07)

    assert "empty" in str(_amc_error(tmp_path, "", asf07))
    assert "no frames" in str(err(base[:3]))
    bad = base.copy()
    bad[5] = "lowerback 1 abc 3"
    e = err(bad)
    assert e.line == 6 and "abc" in e.message
    for word in ("nan", "inf", "-Infinity", "1e999"):
        bad[5] = f"lowerback 1 {word} 3"
        e = err(bad)
        assert e.line == 6 and "finite" in e.message
    bad[5] = "lowerback 1 2"
    e = err(bad)
    assert e.line == 6 and "2 values" in e.message and "3 dof" in e.message
    bad[5] = "tail 1 2 3"
    e = err(bad)
    assert e.line == 6 and "unknown bone" in e.message
    bad = base.copy()
    bad.insert(3, "root 1 2 3 4 5 6")
    assert err(bad).line == 4
    bad = base.copy()
    bad[3] = "5"
    bad.insert(6, "4")
    e = err(bad)
    assert e.line == 7 and "follows" in e.message
    bad = [*base[:3], ":SPEED-UP", *base[3:]]
    assert "unknown AMC keyword" in err(bad).message
    bad = base.copy()
    bad.insert(6, base[5])
    assert "twice" in err(bad).message
    # Truncated mid-frame: the last frame lacks bones a :FULLY-SPECIFIED file must list.
    e = err(base[:-10])
    assert "truncated" in e.message and e.frame == 3
    # Truncated mid-line: too few values. (A cut inside the last number cannot be detected.)
    e = _amc_error(tmp_path, "\n".join(base).rsplit(" ", 1)[0], asf07)
    assert e.line == len(base) and "0 values" in e.message


def test_absent_bone_keeps_zero_without_fully_specified(
    tmp_path: Path, amc_text: str, asf07: asf_amc.AsfSkeleton
) -> None:
    lines = [ln for ln in _first_frames(amc_text, 2).splitlines() if ln != ":FULLY-SPECIFIED"]
    second = lines.index("2")
    head = next(i for i in range(second, len(lines)) if lines[i].startswith("head "))
    del lines[head]
    (tmp_path / "partial.amc").write_text("\n".join(lines))
    frames = asf_amc.read_amc(tmp_path / "partial.amc", asf07)
    assert not frames.fully_specified
    np.testing.assert_array_equal(frames.values["head"][1], [0.0, 0.0, 0.0])
    assert np.abs(frames.values["head"][0]).sum() > 0


def _asf_error(tmp_path: Path, text: str) -> FormatError:
    path = tmp_path / "bad.asf"
    path.write_text(text)
    with pytest.raises(FormatError) as info:
        asf_amc.read_asf(path)
    assert info.value.path == path
    return info.value


def test_asf_errors(tmp_path: Path) -> None:
    good = CMU_07_ASF.read_text().splitlines()
    line_of = {text.strip(): i for i, text in reversed(list(enumerate(good)))}

    def err(lines: list[str]) -> FormatError:
        return _asf_error(tmp_path, "\n".join(lines) + "\n")

    assert "empty" in str(_asf_error(tmp_path, "# only a comment\n"))
    k = line_of["length 6.92462"]
    bad = good.copy()
    bad[k] = "     length six"
    e = err(bad)
    assert e.line == k + 1 and "six" in e.message
    bad[k] = "     length nan"
    assert err(bad).line == k + 1
    bad[k] = "     colour red"
    assert "unknown bone keyword" in err(bad).message
    k = line_of["(-70.0 70.0)"]
    bad = good.copy()
    del bad[k]
    assert "limits" in err(bad).message
    bad = good.copy()
    bad[line_of["lhipjoint lfemur"]] = "    lhipjoint lfemr"
    assert "unknown bone 'lfemr'" in err(bad).message
    bad = good.copy()
    del bad[line_of["lhipjoint lfemur"]]
    assert "not connected" in err(bad).message
    assert "no :root" in err([ln for ln in good if not ln.startswith(":root")]).message
    truncated = err(good[: line_of["name rtibia"] + 2])
    assert "truncated" in truncated.message
    bad = good.copy()
    bad[line_of["axis 0 0 20  XYZ"]] = "     axis 0 0 20 XXY"
    assert "permutation" in err(bad).message
    assert "before the first" in err(["lhipjoint", *good]).message


# ---------------------------------------------------------------------------------- fuzz
_ALPHABET = "0123456789.-+eE \n\r\t:#()_naifrxyzXYZ"


@st.composite
def _mutations(
    draw: st.DrawFn,
    base: str,
    alphabet: str = _ALPHABET,
    ops: tuple[str, ...] = ("delete", "insert", "replace", "cut", "dup"),
) -> str:
    """``base`` after one to four edits of kinds ``ops``, new text drawn from ``alphabet``
    (``dup`` repeats the line at the edit)."""
    text = base
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, max(len(text) - 1, 0)))
        op = draw(st.sampled_from(list(ops)))
        chunk = draw(st.text(alphabet, min_size=1, max_size=6))
        if op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 12)) :]
        elif op == "insert":
            text = text[:i] + chunk + text[i:]
        elif op == "replace":
            text = text[:i] + chunk + text[i + len(chunk) :]
        elif op == "cut":
            text = text[:i]
        else:
            j = text.rfind("\n", 0, i) + 1
            k = text.find("\n", i)
            k = len(text) if k < 0 else k + 1
            text = text[:k] + text[j:k] + text[k:]
    return text


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz_amc")


_SMALL_AMC = _first_frames(CMU_07_01_AMC.read_text(), 2)
_ASF_TEXT = CMU_07_ASF.read_text()


@settings(max_examples=80, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_mutations(_SMALL_AMC), st.text(max_size=200)))
def test_fuzz_amc_only_format_errors(fuzz_dir: Path, text: str) -> None:
    path = fuzz_dir / "f.amc"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        motion = asf_amc.read(path, skeleton=_FUZZ_ASF)
    except FormatError as exc:
        assert exc.path == path
    else:
        assert motion.n_points == 31 and np.isfinite(motion.positions).all()


@settings(max_examples=60, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_mutations(_ASF_TEXT), st.text(max_size=200)))
def test_fuzz_asf_only_format_errors(fuzz_dir: Path, text: str) -> None:
    path = fuzz_dir / "f.asf"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        asf = asf_amc.read_asf(path)
    except FormatError as exc:
        assert exc.path == path
    else:
        assert len(asf.point_names) == len(asf.bones) + 1


_FUZZ_ASF = asf_amc.read_asf(CMU_07_ASF)


def test_an_angle_no_capture_makes_is_refused_naming_the_line(tmp_path: Path) -> None:
    # 1e300 degrees is finite: it was read as a turn that points the femur anywhere.
    lines = rankfill.data.CMU_07_01_AMC.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("lfemur ") and k > 40)
    tokens = lines[i].split()
    lines[i] = " ".join([tokens[0], "1e300", *tokens[2:]])
    shutil.copyfile(rankfill.data.CMU_07_ASF, tmp_path / "07.asf")
    (tmp_path / "07_01.amc").write_text("\n".join(lines) + "\n")
    with pytest.raises(FormatError, match=r"lfemur rx = 1e\+300 deg") as info:
        rankfill.read(tmp_path / "07_01.amc")
    assert info.value.line == i + 1
