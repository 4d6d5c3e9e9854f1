"""Acclaim ASF (skeleton) / AMC (motion) reader with forward kinematics.

The CMU motion-capture database ships motions as an ASF skeleton per subject plus one AMC file of
joint angles per trial. :func:`read` turns an AMC file into a :class:`~rankfill.motion.Motion` of
joint positions: one point for the root and one for the END of every bone (the point is named
after the bone), 31 points for CMU skeletons.

Conventions (Acclaim ASF/AMC specification, as implemented by the CMU ``mocapPlayer`` and by
Lawrence's ``acclaim2xyz``; checked against independent BVH conversions in the tests):

* Rotations act on column vectors, right-handed; an order string such as ``XYZ`` (or a dof list
  ``rx ry rz``) applies its first rotation first: ``R = Rz @ Ry @ Rx``.
* Each bone has a constant frame ``C`` built from ``axis a b c ORDER`` (angles in the ASF's angle
  unit). Its motion rotation ``M`` is composed from the AMC values in the order the ``dof`` line
  lists them, expressed in that frame: the bone's local rotation is ``L = C @ M @ C.T`` and its
  global rotation ``R = R_parent @ L``. The bone starts at its parent's end and ends at
  ``start + R @ (direction * length)``; translation dofs ``tx ty tz`` move the start by
  ``R_parent @ C @ t`` and ``l`` lengthens the bone.
* The root sits at ``position + (tx, ty, tz)`` (world axes); its rotation is
  ``C_root @ M_root @ C_root.T`` with ``C_root`` from ``orientation`` in the root ``axis`` order
  and ``M_root`` from the AMC root rotations in the root ``order``.
* Lengths: CMU files say ``:units length 0.45``, meaning a length written ``v`` in the file is
  ``v / 0.45`` inches. rankfill's ``"asf"`` unit is the CMU one (1/0.45 in = 0.056444 m, see
  :data:`rankfill.units.ASF_UNIT_M`), so CMU files read unchanged in ``units="asf"``; a file
  with another ``length`` factor ``L`` is rescaled by ``0.45 / L``.
* ASF ``direction`` is a unit vector by definition; files round it to six digits, so it is
  renormalised, which makes every segment exactly ``length`` long.

:func:`write` gives a motion read from an AMC file back as AMC, with its ASF beside it: the DOF
values of every frame whose positions are the file's unchanged (to the bit once read again),
those of the frames that changed solved from the positions (:mod:`rankfill.io._amc_pose`).
"""

from __future__ import annotations

import math
import re
from array import array
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError, InputError, OutputError
from ..limits import check_motion
from ..motion import Motion, Skeleton
from ..units import conversion_factor, metres_per_unit
from ._amc_pose import solve_values
from ._kinematics import MAX_ANGLE_DEGREES, axis_rotation, order_rotation, report_departures
from ._text import parse_number, read_text

#: Inches per file length unit is ``1 / length_factor`` (CMU convention, see module docstring).
_INCH_M = 0.0254
#: The ``:units length`` of CMU files, which defines rankfill's "asf" unit.
_CMU_LENGTH = 0.45
_ROT_DOFS = ("rx", "ry", "rz")
#: Frame number of an AMC written without a numbering of its own (CMU files count from 1).
DEFAULT_FIRST_FRAME = 1
#: The rate an AMC is read at unless told (CMU captured at 120 Hz; the format stores none).
CMU_FRAME_RATE = 120.0
_TRANS_DOFS = ("tx", "ty", "tz")
_BONE_DOFS = (*_ROT_DOFS, *_TRANS_DOFS, "l")
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
_LIMIT_RE = re.compile(r"\(\s*([^()\s]+)\s+([^()\s]+)\s*\)")


# ---------------------------------------------------------------------------------- data types
@dataclass(frozen=True)
class AsfUnits:
    """The ASF ``:units`` section.

    Attributes
    ----------
    mass
        Mass multiplier (``mass``), unused by the kinematics.
    length
        Length factor (``length``): a file length ``v`` is ``v / length`` inches (CMU).
    angle
        ``"deg"`` or ``"rad"``: the unit of ``axis``, ``orientation`` and rotation limits.
    """

    mass: float = 1.0
    length: float = 1.0
    angle: str = "deg"

    @property
    def metres_per_file_unit(self) -> float:
        """How many metres one length unit of the file is."""
        return _INCH_M / self.length


@dataclass(frozen=True)
class AsfRoot:
    """The ASF ``:root`` section; angles in radians, lengths in file units.

    Attributes
    ----------
    order
        The AMC root channels in file order, lower case: e.g. ``("tx", "ty", "tz", "rx", ...)``.
    axis_order
        Order of the ``orientation`` rotations, e.g. ``"XYZ"``.
    position
        Root position added to the AMC translations, shape ``(3,)``.
    orientation
        Root orientation angles about X, Y, Z in radians, shape ``(3,)``.
    """

    order: tuple[str, ...]
    axis_order: str
    position: NDArray[np.float64]
    orientation: NDArray[np.float64]


@dataclass(frozen=True)
class AsfBone:
    """One ``begin ... end`` block of ``:bonedata``; angles in radians, lengths in file units.

    Attributes
    ----------
    name
        Bone name (also the name of the point at its end).
    id
        The ``id`` the file gives, if any.
    direction
        Unit direction of the bone in world axes at rest, shape ``(3,)``.
    length
        Bone length in file units.
    axis
        Angles (radians) of the bone's local frame about X, Y, Z, shape ``(3,)``.
    axis_order
        Order of the ``axis`` rotations, e.g. ``"XYZ"``.
    dof
        Degrees of freedom in AMC order, lower case, among ``rx ry rz tx ty tz l``.
    limits
        ``(low, high)`` per dof (radians for rotations, file units otherwise; may be infinite).
    parent
        Name of the parent bone, or ``"root"``.
    """

    name: str
    id: int | None
    direction: NDArray[np.float64]
    length: float
    axis: NDArray[np.float64]
    axis_order: str
    dof: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]
    parent: str
    bodymass: float | None = None
    cofmass: float | None = None


@dataclass
class AsfSkeleton:
    """A parsed ASF file.

    Attributes
    ----------
    bones
        Bones in file order (the order of the output points after ``"root"``).
    hierarchy
        Parent name (``"root"`` or a bone) -> child bone names, as ``:hierarchy`` lists them.
    """

    name: str
    version: str
    units: AsfUnits
    documentation: str
    root: AsfRoot
    bones: list[AsfBone]
    hierarchy: dict[str, list[str]]
    path: Path | None = None
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._index = {b.name: i for i, b in enumerate(self.bones)}

    def bone(self, name: str) -> AsfBone:
        """The bone called ``name`` (``KeyError`` if absent)."""
        return self.bones[self._index[name]]

    @property
    def point_names(self) -> list[str]:
        """``"root"`` then one name per bone: the names of :func:`forward_kinematics` points."""
        return ["root", *(b.name for b in self.bones)]

    @property
    def edges(self) -> list[tuple[int, int]]:
        """Point index pairs ``(parent point, bone point)``, one per bone, in bone order."""
        pidx = {name: i for i, name in enumerate(self.point_names)}
        return [(pidx[b.parent], pidx[b.name]) for b in self.bones]

    def rigid_pairs(self) -> list[tuple[int, int, float]]:
        """Point pairs that no bone joins but whose distance the skeleton fixes: ``(i, j,
        distance in file units)``.

        A bone's end stays put in its parent's frame when the bone has no degrees of freedom
        (CMU's hip joints below the root) or turns only about its own direction (CMU's wrists:
        ``ry`` along the forearm), and so do the ends below it through bones without degrees
        of freedom. Those ends, the parent's end and the parent's start keep their rest
        distances from one another in every pose.
        """
        pidx = {name: i for i, name in enumerate(self.point_names)}
        joined = {frozenset(e) for e in self.edges}
        out: list[tuple[int, int, float]] = []
        for parent in ["root", *(b.name for b in self.bones)]:
            # Members of the parent's rigid frame: point index -> rest offset from its end.
            members: dict[int, NDArray[np.float64]] = {pidx[parent]: np.zeros(3)}
            if parent != "root":
                bone = self.bone(parent)
                members[pidx[bone.parent]] = -bone.direction * bone.length
            stack = [(c, np.zeros(3)) for c in self.hierarchy.get(parent, [])]
            while stack:
                name, base = stack.pop()
                child = self.bone(name)
                if child.dof and not _twists_only(child):
                    continue
                offset = base + child.direction * child.length
                members[pidx[name]] = offset
                if not child.dof:  # a twist turns what hangs below the bone's end
                    stack.extend((g, offset) for g in self.hierarchy.get(name, []))
            items = sorted(members.items())
            for k, (i, a) in enumerate(items):
                for j, b in items[k + 1 :]:
                    if frozenset((i, j)) not in joined:  # a bone, or a pair found already
                        joined.add(frozenset((i, j)))
                        out.append((i, j, float(np.linalg.norm(a - b))))
        return out

    def fk_order(self) -> list[int]:
        """Bone indices ordered so that every parent comes before its children."""
        order: list[int] = []
        stack = list(reversed(self.hierarchy.get("root", [])))
        while stack:
            name = stack.pop()
            order.append(self._index[name])
            stack.extend(reversed(self.hierarchy.get(name, [])))
        return order


@dataclass
class AmcFrames:
    """Per-frame DOF values of an AMC file.

    Attributes
    ----------
    frame_numbers
        The frame number each frame has in the file, shape ``(n_frames,)``.
    values
        ``"root"`` and each bone with DOFs -> array ``(n_frames, n_dof)`` in the order of the ASF
        root ``order`` / bone ``dof`` line. Rotations in radians, translations in file length
        units. Bones the file does not list keep zeros.
    angle_unit
        ``"deg"`` or ``"rad"``: what the file used (values here are always radians).
    fully_specified
        Whether the file declared ``:FULLY-SPECIFIED``.
    """

    frame_numbers: NDArray[np.int64]
    values: dict[str, NDArray[np.float64]]
    angle_unit: str
    fully_specified: bool
    path: Path | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.frame_numbers.shape[0])


@dataclass
class AmcSource:
    """What :func:`write` needs to give an AMC file back (set as :attr:`Motion.source`).

    Attributes
    ----------
    asf
        The skeleton.
    frames
        The file's DOF values.
    scale
        Motion units per file length unit (the reader's factor).
    units
        The unit the motion was read in.
    asf_bytes
        The ASF file as read (written beside an AMC output), None when the skeleton was given
        parsed.
    """

    asf: AsfSkeleton
    frames: AmcFrames
    scale: float
    units: str
    asf_bytes: bytes | None = None

    def select_frames(self, start: int, stop: int) -> AmcSource:
        """The file cropped to frames ``start:stop`` (what :meth:`Motion.select_frames` calls)."""
        f = self.frames
        cropped = AmcFrames(
            f.frame_numbers[start:stop],
            {k: v[start:stop] for k, v in f.values.items()},
            f.angle_unit,
            f.fully_specified,
            f.path,
        )
        return AmcSource(self.asf, cropped, self.scale, self.units, self.asf_bytes)


# ---------------------------------------------------------------------------------- helpers
def _twists_only(bone: AsfBone) -> bool:
    """Whether every DOF of ``bone`` is a rotation about its own direction (its end then stays
    where it is)."""
    if any(d not in ("rx", "ry", "rz") for d in bone.dof):
        return False
    frame = order_rotation(bone.axis, bone.axis_order)
    return all(
        np.linalg.norm(np.cross(frame[:, "xyz".index(d[1])], bone.direction)) < 1e-9
        for d in bone.dof
    )


def _limit(token: str, path: Path, line: int) -> float:
    """A limit value; ``inf``/``-inf`` are allowed (unlimited), NaN is not."""
    try:
        if "_" in token or not token.isascii():
            raise ValueError
        value = float(token)
    except ValueError:
        raise FormatError(path, f"limits: {token!r} is not a number", line=line) from None
    if math.isnan(value):
        raise FormatError(path, "limits: NaN is not a limit", line=line)
    return value


def _order(token: str, path: Path, line: int) -> str:
    order = token.upper()
    if len(order) != 3 or sorted(order) != ["X", "Y", "Z"]:
        raise FormatError(path, f"rotation order {token!r} must be a permutation of XYZ", line=line)
    return order


# ---------------------------------------------------------------------------------- ASF
class _BoneBuilder:
    def __init__(self, line: int) -> None:
        self.line = line
        self.name: str | None = None
        self.id: int | None = None
        self.direction: list[float] | None = None
        self.length: float | None = None
        self.axis: list[float] = [0.0, 0.0, 0.0]
        self.axis_order = "XYZ"
        self.dof: tuple[str, ...] = ()
        self.limits: list[tuple[float, float]] = []
        self.limits_line = line
        self.bodymass: float | None = None
        self.cofmass: float | None = None


def read_asf(path: str | Path) -> AsfSkeleton:
    """Parse an Acclaim ASF skeleton file.

    Parameters
    ----------
    path
        The ``.asf`` file.

    Returns
    -------
    AsfSkeleton
        Angles converted to radians; lengths kept in file units (see :class:`AsfUnits`).

    Raises
    ------
    FormatError
        When the file does not follow the ASF format; names the line.
    """
    p = Path(path)
    return _parse_asf(read_text(p), p)


def _parse_asf(text: str, path: Path) -> AsfSkeleton:
    lines = text.splitlines()
    if not any(ln.split("#", 1)[0].strip() for ln in lines):
        raise FormatError(path, "empty ASF file")

    version = ""
    name = ""
    documentation: list[str] = []
    unit_values: dict[str, str] = {}
    unit_lines: dict[str, int] = {}
    root_fields: dict[str, tuple[list[str], int]] = {}
    bones: list[_BoneBuilder] = []
    hierarchy: dict[str, list[str]] = {}
    hier_pairs: list[tuple[str, list[str], int]] = []
    seen_sections: set[str] = set()

    section: str | None = None
    bone: _BoneBuilder | None = None
    in_limits = False
    hier_state = "before"  # before begin, inside, after end

    for lineno, raw_line in enumerate(lines, start=1):
        content = raw_line.split("#", 1)[0].strip()
        if not content:
            continue
        tokens = content.split()
        head = tokens[0]

        if head.startswith(":"):
            if bone is not None:
                raise FormatError(
                    path, f"bone block opened at line {bone.line} has no 'end'", line=lineno
                )
            in_limits = False
            key = head[1:].lower()
            if key in seen_sections and key in {"root", "bonedata", "hierarchy", "units"}:
                raise FormatError(path, f"section :{key} appears twice", line=lineno)
            seen_sections.add(key)
            rest = content[len(head) :].strip()
            section = key
            if key == "version":
                version = rest
            elif key == "name":
                name = rest
            elif key == "documentation":
                if rest:
                    documentation.append(rest)
            elif key in {"units", "root", "bonedata", "hierarchy"}:
                if rest:
                    raise FormatError(path, f"unexpected text after :{key}", line=lineno)
            # Other sections (e.g. :skin) carry nothing the kinematics needs: skipped.
            continue

        if section is None:
            raise FormatError(path, f"text {head!r} before the first ASF section", line=lineno)
        if section == "documentation":
            documentation.append(content)
        elif section == "units":
            if len(tokens) != 2:
                raise FormatError(
                    path, f"units line must be 'name value', got {content!r}", line=lineno
                )
            unit_values[tokens[0].lower()] = tokens[1]
            unit_lines[tokens[0].lower()] = lineno
        elif section == "root":
            key = head.lower()
            if key not in {"order", "axis", "position", "orientation"}:
                raise FormatError(path, f"unknown :root keyword {head!r}", line=lineno)
            root_fields[key] = (tokens[1:], lineno)
        elif section == "bonedata":
            key = head.lower()
            if bone is None:
                if key != "begin" or len(tokens) != 1:
                    raise FormatError(
                        path, f"expected 'begin' in :bonedata, got {content!r}", line=lineno
                    )
                bone = _BoneBuilder(lineno)
                continue
            if in_limits and head.startswith("("):
                bone.limits.extend(_parse_limits(content, path, lineno))
                continue
            in_limits = False
            if key == "end":
                if len(tokens) != 1:
                    raise FormatError(
                        path, f"unexpected text after 'end': {content!r}", line=lineno
                    )
                bones.append(bone)
                bone = None
            elif key == "begin":
                raise FormatError(
                    path, f"bone block opened at line {bone.line} has no 'end'", line=lineno
                )
            else:
                _bone_field(bone, key, tokens, content, path, lineno)
                in_limits = key == "limits"
        elif section == "hierarchy":
            key = head.lower()
            if hier_state == "before":
                if key != "begin" or len(tokens) != 1:
                    raise FormatError(
                        path, f"expected 'begin' in :hierarchy, got {content!r}", line=lineno
                    )
                hier_state = "inside"
            elif hier_state == "inside":
                if key == "end" and len(tokens) == 1:
                    hier_state = "after"
                else:
                    hier_pairs.append((tokens[0], tokens[1:], lineno))
            else:
                raise FormatError(
                    path, f"text after the :hierarchy 'end': {content!r}", line=lineno
                )
        # lines of skipped sections are ignored

    n_lines = len(lines)
    if bone is not None:
        raise FormatError(
            path,
            f"bone block opened at line {bone.line} has no 'end' (truncated file?)",
            line=n_lines,
        )
    if "root" not in seen_sections:
        raise FormatError(path, "no :root section", line=n_lines)
    if "bonedata" not in seen_sections:
        raise FormatError(path, "no :bonedata section", line=n_lines)
    if bones and "hierarchy" not in seen_sections:
        raise FormatError(path, "no :hierarchy section", line=n_lines)
    if hier_state == "inside":
        raise FormatError(path, ":hierarchy has no 'end' (truncated file?)", line=n_lines)

    units = _parse_units(unit_values, unit_lines, path)
    to_rad = math.pi / 180.0 if units.angle == "deg" else 1.0
    root = _parse_root(root_fields, to_rad, path)

    # Bones
    names: dict[str, int] = {}
    for i, b in enumerate(bones):
        if b.name is None:
            raise FormatError(path, "bone has no 'name'", line=b.line)
        if b.name == "root" or b.name in names:
            raise FormatError(path, f"bone name {b.name!r} is used twice", line=b.line)
        if b.direction is None:
            raise FormatError(path, f"bone {b.name!r} has no 'direction'", line=b.line)
        if b.length is None:
            raise FormatError(path, f"bone {b.name!r} has no 'length'", line=b.line)
        if b.limits and len(b.limits) != len(b.dof):
            raise FormatError(
                path,
                f"bone {b.name!r} has {len(b.dof)} dof but {len(b.limits)} limits",
                line=b.limits_line,
            )
        names[b.name] = i

    # Hierarchy
    parents: dict[str, str] = {}
    for parent, children, lineno in hier_pairs:
        if parent != "root" and parent not in names:
            raise FormatError(path, f":hierarchy names unknown bone {parent!r}", line=lineno)
        if parent in hierarchy:
            raise FormatError(
                path, f":hierarchy lists the children of {parent!r} twice", line=lineno
            )
        for child in children:
            if child not in names:
                raise FormatError(path, f":hierarchy names unknown bone {child!r}", line=lineno)
            if child in parents:
                raise FormatError(
                    path, f"bone {child!r} has two parents in :hierarchy", line=lineno
                )
            parents[child] = parent
        hierarchy[parent] = list(children)
    # Every bone must hang from the root, without cycles.
    reached: set[str] = set()
    stack = list(hierarchy.get("root", []))
    while stack:
        bname = stack.pop()
        if bname in reached:  # pragma: no cover - two parents is rejected above
            continue
        reached.add(bname)
        stack.extend(hierarchy.get(bname, []))
    for b in bones:
        assert b.name is not None
        if b.name not in reached:
            raise FormatError(
                path, f"bone {b.name!r} is not connected to the root in :hierarchy", line=b.line
            )

    out_bones: list[AsfBone] = []
    for b in bones:
        assert b.name is not None and b.direction is not None and b.length is not None
        direction = np.array(b.direction, dtype=np.float64)
        biggest = float(np.abs(direction).max())
        if biggest > 0:
            direction = direction / biggest  # scaled first so that the norm cannot overflow
            direction = direction / float(np.linalg.norm(direction))
        elif b.length != 0:
            raise FormatError(path, f"bone {b.name!r} has a zero direction", line=b.line)
        limits = tuple(
            (lo * to_rad, hi * to_rad) if d in _ROT_DOFS else (lo, hi)
            for d, (lo, hi) in zip(b.dof, b.limits, strict=False)
        )
        out_bones.append(
            AsfBone(
                name=b.name,
                id=b.id,
                direction=direction,
                length=float(b.length),
                axis=np.array(b.axis, dtype=np.float64) * to_rad,
                axis_order=b.axis_order,
                dof=b.dof,
                limits=limits,
                parent=parents[b.name],
                bodymass=b.bodymass,
                cofmass=b.cofmass,
            )
        )
    return AsfSkeleton(
        name=name,
        version=version,
        units=units,
        documentation="\n".join(documentation),
        root=root,
        bones=out_bones,
        hierarchy=hierarchy,
        path=path,
    )


def _parse_limits(content: str, path: Path, lineno: int) -> list[tuple[float, float]]:
    stripped = _LIMIT_RE.sub("", content).strip()
    if stripped:
        raise FormatError(path, f"limits must be '(low high)' pairs, got {content!r}", line=lineno)
    pairs = [
        (_limit(a, path, lineno), _limit(b, path, lineno)) for a, b in _LIMIT_RE.findall(content)
    ]
    if not pairs:
        raise FormatError(path, "empty limits", line=lineno)
    return pairs


def _bone_field(
    bone: _BoneBuilder, key: str, tokens: list[str], content: str, path: Path, lineno: int
) -> None:
    args = tokens[1:]

    def need(n: int) -> None:
        if len(args) != n:
            raise FormatError(path, f"'{key}' needs {n} values, got {len(args)}", line=lineno)

    if key == "id":
        need(1)
        try:
            bone.id = int(args[0])
        except ValueError:
            raise FormatError(path, f"id {args[0]!r} is not an integer", line=lineno) from None
    elif key == "name":
        need(1)
        bone.name = args[0]
    elif key == "direction":
        need(3)
        bone.direction = [
            parse_number(t, path, lineno, "direction", missing_ok=False) for t in args
        ]
    elif key == "length":
        need(1)
        length = parse_number(args[0], path, lineno, "length", missing_ok=False)
        if length < 0:
            raise FormatError(path, f"negative bone length {length}", line=lineno)
        bone.length = length
    elif key == "axis":
        need(4)
        bone.axis = [parse_number(t, path, lineno, "axis", missing_ok=False) for t in args[:3]]
        bone.axis_order = _order(args[3], path, lineno)
    elif key == "dof":
        dofs = tuple(t.lower() for t in args)
        for d in dofs:
            if d not in _BONE_DOFS:
                raise FormatError(
                    path, f"unknown dof {d!r} (known: {' '.join(_BONE_DOFS)})", line=lineno
                )
        if len(set(dofs)) != len(dofs):
            raise FormatError(path, f"repeated dof in {content!r}", line=lineno)
        bone.dof = dofs
    elif key == "limits":
        bone.limits_line = lineno
        bone.limits = _parse_limits(content[len(tokens[0]) :], path, lineno)
    elif key in {"bodymass", "cofmass"}:
        need(1)
        setattr(bone, key, parse_number(args[0], path, lineno, key, missing_ok=False))
    else:
        raise FormatError(path, f"unknown bone keyword {tokens[0]!r}", line=lineno)


def _parse_units(values: dict[str, str], lines: dict[str, int], path: Path) -> AsfUnits:
    mass = 1.0
    length = 1.0
    angle = "deg"
    if "mass" in values:
        mass = parse_number(values["mass"], path, lines["mass"], "mass", missing_ok=False)
    if "length" in values:
        length = parse_number(values["length"], path, lines["length"], "length", missing_ok=False)
        if length <= 0:
            raise FormatError(path, "units length must be positive", line=lines["length"])
    if "angle" in values:
        angle = values["angle"].lower()
        if angle in {"degree", "degrees"}:
            angle = "deg"
        elif angle in {"radian", "radians"}:
            angle = "rad"
        if angle not in {"deg", "rad"}:
            raise FormatError(
                path,
                f"units angle must be deg or rad, got {values['angle']!r}",
                line=lines["angle"],
            )
    return AsfUnits(mass=mass, length=length, angle=angle)


def _parse_root(fields: dict[str, tuple[list[str], int]], to_rad: float, path: Path) -> AsfRoot:
    order: tuple[str, ...] = ()
    axis_order = "XYZ"
    position = np.zeros(3)
    orientation = np.zeros(3)
    if "order" in fields:
        args, lineno = fields["order"]
        order = tuple(t.lower() for t in args)
        for t in order:
            if t not in (*_TRANS_DOFS, *_ROT_DOFS):
                raise FormatError(path, f"unknown root channel {t!r}", line=lineno)
        if len(set(order)) != len(order):
            raise FormatError(path, "repeated root channel", line=lineno)
    if "axis" in fields:
        args, lineno = fields["axis"]
        if len(args) != 1:
            raise FormatError(path, "root axis needs one order such as XYZ", line=lineno)
        axis_order = _order(args[0], path, lineno)
    for key in ("position", "orientation"):
        if key in fields:
            args, lineno = fields[key]
            if len(args) != 3:
                raise FormatError(path, f"root {key} needs 3 values, got {len(args)}", line=lineno)
            vec = np.array(
                [parse_number(t, path, lineno, f"root {key}", missing_ok=False) for t in args]
            )
            if key == "position":
                position = vec
            else:
                orientation = vec * to_rad
    return AsfRoot(order=order, axis_order=axis_order, position=position, orientation=orientation)


# ---------------------------------------------------------------------------------- AMC
def read_amc(path: str | Path, asf: AsfSkeleton) -> AmcFrames:
    """Parse an AMC motion file against its skeleton.

    Parameters
    ----------
    path
        The ``.amc`` file.
    asf
        Its skeleton (:func:`read_asf`): gives each bone's DOF count and order.

    Returns
    -------
    AmcFrames
        Values per bone, rotations in radians. In a ``:FULLY-SPECIFIED`` file every frame must
        list every bone that has DOFs (a frame that does not is most likely a truncated file);
        otherwise a bone a frame leaves out keeps zero DOFs in that frame. Without
        ``:DEGREES``/``:RADIANS`` the angles are taken in the ASF's angle unit.

    Raises
    ------
    FormatError
        On anything that is not a valid AMC for ``asf``; names the line.
    """
    p = Path(path)
    return _parse_amc(read_text(p), p, asf)


def _parse_amc(text: str, path: Path, asf: AsfSkeleton) -> AmcFrames:
    lines = text.splitlines()
    if not any(ln.strip() for ln in lines):
        raise FormatError(path, "empty AMC file")

    expected: dict[str, int] = {"root": len(asf.root.order)}
    for b in asf.bones:
        expected[b.name] = len(b.dof)

    fully_specified = False
    angle_unit: str | None = None
    frame_numbers: list[int] = []
    frame_lines: list[int] = []
    # Values go straight into flat float64 buffers: lists of token strings took about 7 bytes of
    # memory per byte of file.
    rows: dict[str, array[float]] = {name: array("d") for name in expected}
    row_frames: dict[str, list[int]] = {name: [] for name in expected}
    row_lines: dict[str, list[int]] = {name: [] for name in expected}
    current = -1

    for lineno, raw_line in enumerate(lines, start=1):
        content = raw_line.split("#", 1)[0] if "#" in raw_line else raw_line
        tokens = content.split()
        if not tokens:
            continue
        head = tokens[0]
        if head.startswith(":"):
            if current >= 0:
                raise FormatError(path, f"keyword {head!r} after the first frame", line=lineno)
            key = head.upper()
            if len(tokens) != 1:
                raise FormatError(path, f"unexpected text after {head}", line=lineno)
            if key == ":FULLY-SPECIFIED":
                fully_specified = True
            elif key in {":DEGREES", ":RADIANS"}:
                unit = "deg" if key == ":DEGREES" else "rad"
                if angle_unit is not None and angle_unit != unit:
                    raise FormatError(path, "both :DEGREES and :RADIANS", line=lineno)
                angle_unit = unit
            else:
                raise FormatError(path, f"unknown AMC keyword {head!r}", line=lineno)
            continue
        if head.isascii() and head.isdigit():
            if len(tokens) != 1:
                raise FormatError(
                    path, f"frame number line has extra text: {content.strip()!r}", line=lineno
                )
            if len(head) > 18:  # beyond int64 (and Python's int() digit limit)
                raise FormatError(path, f"frame number {head[:20]}... is too large", line=lineno)
            number = int(head)
            if frame_numbers and number != frame_numbers[-1] + 1:
                raise FormatError(
                    path,
                    f"frame number {number} follows {frame_numbers[-1]}; "
                    "frames must be numbered consecutively",
                    line=lineno,
                )
            frame_numbers.append(number)
            frame_lines.append(lineno)
            current += 1
            continue
        if head not in expected:
            raise FormatError(path, f"unknown bone {head!r} (not in the ASF skeleton)", line=lineno)
        if current < 0:
            raise FormatError(
                path, f"bone line {head!r} before the first frame number", line=lineno
            )
        n = expected[head]
        if len(tokens) - 1 != n:
            raise FormatError(
                path,
                f"{head!r} has {len(tokens) - 1} values but the ASF gives it {n} dof",
                line=lineno,
                frame=frame_numbers[-1],
            )
        frames_of = row_frames[head]
        if frames_of and frames_of[-1] == current:
            raise FormatError(
                path, f"bone {head!r} appears twice in frame {frame_numbers[-1]}", line=lineno
            )
        if "_" in content or not content.isascii():
            raise FormatError(path, f"{head!r}: values must be plain ASCII numbers", line=lineno)
        try:
            rows[head].extend(map(float, tokens[1:]))
        except ValueError:
            _raise_bad_number([tokens[1:]], [lineno], path)
        frames_of.append(current)
        row_lines[head].append(lineno)

    if not frame_numbers:
        raise FormatError(path, "no frames in the AMC file", line=len(lines))
    n_frames = len(frame_numbers)
    if angle_unit is None:
        angle_unit = asf.units.angle
    to_rad = math.pi / 180.0 if angle_unit == "deg" else 1.0

    values: dict[str, NDArray[np.float64]] = {}
    for name, n in expected.items():
        dofs = asf.root.order if name == "root" else asf.bone(name).dof
        out = np.zeros((n_frames, n))
        idx = row_frames[name]
        if n and fully_specified and len(idx) != n_frames:
            seen = np.zeros(n_frames, dtype=bool)
            seen[idx] = True
            first = int(np.flatnonzero(~seen)[0])
            raise FormatError(
                path,
                f"frame {frame_numbers[first]} has no {name!r} line in a :FULLY-SPECIFIED file "
                "(truncated file?)",
                line=frame_lines[first],
                frame=frame_numbers[first],
            )
        if n and idx:
            arr = np.frombuffer(rows[name], dtype=np.float64).reshape(-1, n).copy()
            rows[name] = array("d")
            finite = np.isfinite(arr).all(axis=1)
            if not finite.all():  # nan, inf or an overflowing number: say which and where
                bad = int(np.flatnonzero(~finite)[0])
                line = row_lines[name][bad]
                _raise_bad_number([lines[line - 1].split("#", 1)[0].split()[1:]], [line], path)
            rot = np.array([d in _ROT_DOFS for d in dofs])
            far = np.abs(arr[:, rot]) * (to_rad * 180.0 / math.pi) > MAX_ANGLE_DEGREES
            if far.any():
                bad, k = (int(i[0]) for i in np.nonzero(far))
                dof = [d for d in dofs if d in _ROT_DOFS][k]
                raise FormatError(
                    path,
                    f"{name} {dof} = {arr[bad, rot][k]:g} {angle_unit}: more than "
                    f"{MAX_ANGLE_DEGREES:g} degrees (a stray value, not a rotation a capture "
                    "makes)",
                    line=row_lines[name][bad],
                )
            arr[:, rot] *= to_rad
            out[idx] = arr
        values[name] = out
    return AmcFrames(
        frame_numbers=np.asarray(frame_numbers, dtype=np.int64),
        values=values,
        angle_unit=angle_unit,
        fully_specified=fully_specified,
        path=path,
    )


def _raise_bad_number(rows: list[list[str]], lines: list[int], path: Path) -> NoReturn:
    for toks, lineno in zip(rows, lines, strict=True):
        for t in toks:
            parse_number(t, path, lineno, "value", missing_ok=False)
    # numpy rejected the block but each token is fine on its own (should not happen)
    raise FormatError(path, "non-numeric value", line=lines[0])  # pragma: no cover


# ---------------------------------------------------------------------------------- FK
def forward_kinematics(
    asf: AsfSkeleton, frames: AmcFrames | Mapping[str, NDArray[np.float64]]
) -> NDArray[np.float64]:
    """Positions of the root and of every bone end, per frame.

    Parameters
    ----------
    asf
        The skeleton.
    frames
        :class:`AmcFrames`, or a mapping ``"root"``/bone name -> ``(n_frames, n_dof)`` values in
        the ASF's dof order (radians, file length units); absent bones keep zero DOFs.

    Returns
    -------
    ndarray
        ``(n_frames, 1 + n_bones, 3)`` in file length units; point order as
        :attr:`AsfSkeleton.point_names`.
    """
    values = frames.values if isinstance(frames, AmcFrames) else dict(frames)
    n_frames = _frame_count(asf, values)

    def channels(name: str, dofs: tuple[str, ...]) -> dict[str, NDArray[np.float64]]:
        arr = values.get(name)
        if arr is None:
            return {}
        arr = np.asarray(arr, dtype=np.float64).reshape(n_frames, len(dofs))
        return {d: arr[:, k] for k, d in enumerate(dofs)}

    def motion_rotation(
        ch: dict[str, NDArray[np.float64]], dofs: tuple[str, ...]
    ) -> NDArray[np.float64]:
        rot = np.broadcast_to(np.eye(3), (n_frames, 3, 3))
        for d in dofs:
            if d in _ROT_DOFS and d in ch:
                rot = axis_rotation(_AXIS_INDEX[d[1]], ch[d]) @ rot
        return rot

    positions = np.zeros((n_frames, 1 + len(asf.bones), 3))
    rotations: list[NDArray[np.float64] | None] = [None] * (1 + len(asf.bones))

    root = asf.root
    rch = channels("root", root.order)
    c_root = order_rotation(root.orientation, root.axis_order)
    m_root = motion_rotation(rch, root.order)
    rotations[0] = c_root @ m_root @ c_root.T
    trans = np.stack([rch.get(d, np.zeros(n_frames)) for d in _TRANS_DOFS], axis=1)
    positions[:, 0] = root.position + trans

    point_of = {name: i for i, name in enumerate(asf.point_names)}
    # Global rotations are kept only for points that are parents, and shared with the parent
    # when a bone does not rotate: one (frames, 3, 3) array per bone would be 3x the positions.
    parents = {point_of[b.parent] for b in asf.bones}
    for b_idx in asf.fk_order():
        bone = asf.bones[b_idx]
        me = b_idx + 1
        parent = point_of[bone.parent]
        r_parent = rotations[parent]
        assert r_parent is not None
        ch = channels(bone.name, bone.dof)
        c = order_rotation(bone.axis, bone.axis_order)
        if any(d in _ROT_DOFS and d in ch for d in bone.dof):
            r_global = r_parent @ (c @ motion_rotation(ch, bone.dof) @ c.T)
        else:  # C I C^T = I: the bone turns with its parent
            r_global = r_parent
        if me in parents:
            rotations[me] = r_global
        start = positions[:, parent]
        if any(d in ch for d in _TRANS_DOFS):
            t = np.stack([ch.get(d, np.zeros(n_frames)) for d in _TRANS_DOFS], axis=1)
            start = start + np.einsum("fij,fj->fi", r_parent, t @ c.T)
        length = bone.length + ch["l"] if "l" in ch else np.full(n_frames, bone.length)
        vec = bone.direction[None, :] * length[:, None]
        positions[:, me] = start + np.einsum("fij,fj->fi", r_global, vec)
    return positions


def _frame_count(asf: AsfSkeleton, values: Mapping[str, NDArray[np.float64]]) -> int:
    counts = {np.asarray(v).shape[0] for v in values.values() if np.asarray(v).ndim >= 1}
    if len(counts) > 1:
        raise InputError(f"DOF arrays have different frame counts: {sorted(counts)}")
    known = {"root", *(b.name for b in asf.bones)}
    unknown = set(values) - known
    if unknown:
        raise InputError(f"values for bones not in the skeleton: {sorted(unknown)}")
    return counts.pop() if counts else 0


# ---------------------------------------------------------------------------------- read
def find_asf(amc_path: str | Path) -> Path:
    """The ASF skeleton that belongs to an AMC file, found beside it.

    ``07_01.amc`` -> ``07.asf`` (subject = name before the first ``_``, any letter case), else the
    only ``.asf`` in the folder.

    Raises
    ------
    InputError
        When no such file is found or the choice is ambiguous.
    """
    amc = Path(amc_path)
    folder = amc.parent
    subject = amc.stem.split("_", 1)[0].lower()
    try:
        candidates = sorted(
            f for f in folder.iterdir() if f.suffix.lower() == ".asf" and f.is_file()
        )
    except OSError:
        candidates = []
    for f in candidates:
        if f.stem.lower() == subject:
            return f
    if len(candidates) == 1:
        return candidates[0]
    if candidates:
        found = ", ".join(f.name for f in candidates)
        raise InputError(
            f"{amc}: several ASF skeletons beside it ({found}) and none is named "
            f"{subject}.asf; pass the one to use with --skeleton PATH (skeleton= in Python; "
            f"for rankfill batch, name it {subject}.asf)"
        )
    raise InputError(
        f"{amc}: no ASF skeleton found (looked for {subject}.asf in {folder}); an AMC file "
        "holds joint angles only, pass its subject's skeleton with --skeleton PATH.asf "
        f"(skeleton= in Python; for rankfill batch, put it beside the AMC as {subject}.asf)"
    )


def read(
    path: str | Path,
    *,
    skeleton: str | Path | AsfSkeleton | None = None,
    frame_rate: float = CMU_FRAME_RATE,
    units: str = "asf",
) -> Motion:
    """Read an AMC motion as joint positions through forward kinematics.

    Parameters
    ----------
    path
        The ``.amc`` file.
    skeleton
        Its ASF file, or an already parsed :class:`AsfSkeleton`. When None, the ASF beside the
        AMC is used (see :func:`find_asf`).
    frame_rate
        Frames per second; AMC files do not store it (CMU captured at 120 Hz).
    units
        Length unit of the result: ``"asf"`` (CMU ASF units, the numbers in the file for CMU),
        ``"m"``, ``"mm"``, or any unit :func:`rankfill.units.metres_per_unit` knows.

    Returns
    -------
    Motion
        ``1 + n_bones`` points (31 for CMU): ``"root"`` then one point per bone END named after
        the bone, in ASF order. Skeleton edges join each bone's parent point to its point, with
        the ASF bone lengths (no lengths when a bone has translation or length DOFs).

    Raises
    ------
    FormatError
        When the AMC or ASF is malformed (names the file and line).
    InputError
        When no skeleton is given or found, or an option is wrong.
    """
    p = Path(path)
    if isinstance(skeleton, AsfSkeleton):
        asf = skeleton
    elif skeleton is None:
        asf = read_asf(find_asf(p))
    elif isinstance(skeleton, str | Path):
        asf = read_asf(skeleton)
    else:
        raise InputError(
            f"{p}: skeleton for an AMC file must be the path of its ASF file, "
            f"not {type(skeleton).__name__}"
        )
    unit_name = units.strip().lower()
    if unit_name == "asf":
        # Exact for CMU files (length 0.45), so that "asf" positions are the file's numbers.
        scale = _CMU_LENGTH / asf.units.length
    else:
        scale = asf.units.metres_per_file_unit / metres_per_unit(unit_name)
    try:
        rate = float(frame_rate)
    except (TypeError, ValueError):
        raise InputError(f"frame_rate must be a number, got {frame_rate!r}") from None
    if not math.isfinite(rate) or rate <= 0:
        raise InputError(f"frame_rate must be a positive number of Hz, got {frame_rate!r}")

    frames = read_amc(p, asf)
    check_motion(p, len(frames.frame_numbers), 1 + len(asf.bones))
    with np.errstate(over="ignore", invalid="ignore"):
        positions = forward_kinematics(asf, frames)
        positions *= scale
    if not np.isfinite(positions).all():
        bad = int(np.flatnonzero(~np.isfinite(positions).all(axis=(1, 2)))[0])
        raise FormatError(
            p, "values too large: joint positions overflow", frame=int(frames.frame_numbers[bad])
        )

    rigid = not any(d in ("tx", "ty", "tz", "l") for b in asf.bones for d in b.dof)
    lengths = [b.length * scale for b in asf.bones] if rigid else None
    skel = Skeleton(asf.edges, lengths, name=asf.name)
    asf_bytes = None
    if asf.path is not None:
        try:
            asf_bytes = Path(asf.path).read_bytes()
        except OSError:
            asf_bytes = None
    return Motion(
        positions,
        asf.point_names,
        rate,
        units=unit_name,
        skeleton=skel,
        source=AmcSource(asf, frames, scale, unit_name, asf_bytes),
        source_path=p,
        first_frame=int(frames.frame_numbers[0]),
    )


def skeleton_path(amc_path: str | Path) -> Path:
    """Where an AMC output's ASF goes: ``<subject>.asf`` beside it, the name :func:`find_asf`
    looks for (``07_01_filled.amc`` -> ``07.asf``)."""
    amc = Path(amc_path)
    return amc.with_name(f"{amc.stem.split('_', 1)[0]}.asf")


def skeleton_for(motion: Motion, amc_path: str | Path) -> tuple[Path, bytes] | None:
    """The ASF file to write beside ``amc_path`` (path and bytes), None when the one there is
    already it or the skeleton was given parsed; refuses another skeleton under that name.

    Raises
    ------
    InputError
        When the motion cannot be written as AMC (see :func:`write`): checked before the
        skeleton is placed.
    OutputError
        When ``<subject>.asf`` beside the output holds another skeleton: the AMC would be read
        with it.
    """
    src = _checked_source(motion)
    if src.asf_bytes is None:
        return None
    amc = Path(amc_path)
    if not amc.stem.split("_", 1)[0]:
        raise OutputError(
            f"{amc}: an AMC output's name must start with its subject (07_01.amc finds 07.asf "
            "beside it); this one starts with '_'"
        )
    target = skeleton_path(amc)
    # The reader finds <subject>.asf in any letter case: so must this check.
    try:
        there = [f for f in target.parent.iterdir() if f.name.lower() == target.name.lower()]
    except OSError:
        there = []
    for f in there:
        try:
            same = f.read_bytes() == src.asf_bytes
        except OSError as exc:
            raise OutputError(f"{f}: cannot read the ASF already there ({exc})") from None
        if not same:
            raise OutputError(
                f"{f}: another skeleton is already there (an earlier output's, from another "
                f"ASF?), and {amc.name} would be read with it; delete it to write this one, or "
                "write the AMC to another folder"
            )
    return None if there else (target, src.asf_bytes)


def _checked_source(motion: Motion) -> AmcSource:
    """The motion's :class:`AmcSource`, if it can be written as AMC (else InputError)."""
    src = motion.source if isinstance(motion.source, AmcSource) else None
    if src is None:
        raise InputError(
            "AMC holds the joint angles of an ASF skeleton, which only a motion read from an"
            " AMC file carries; write this one as .c3d, .trc, .csv or .npz"
        )
    if motion.n_frames == 0:
        raise InputError("the motion has no frames: an AMC file needs at least one")
    if motion.point_names != src.asf.point_names or motion.n_frames != src.frames.n_frames:
        raise InputError(
            "the motion no longer has the points of the AMC it was read from "
            f"({motion.n_frames} frames x {motion.n_points} points against "
            f"{src.frames.n_frames} x {len(src.asf.point_names)}); write it as .c3d, .trc, .csv"
            " or .npz"
        )
    return src


def write(motion: Motion, path: str | Path) -> None:
    """Write a motion read from an AMC file as AMC (see the module docstring).

    Parameters
    ----------
    motion
        A motion whose ``source`` is the :class:`AmcSource` of the AMC it was read from, with
        its root and bones in the skeleton's order (filled, denoised, sketched, repaired or
        cropped).
    path
        Output path (``rankfill.io.write`` passes a temporary file beside the target and
        writes the ASF beside the output, :func:`skeleton_for`).

    Raises
    ------
    InputError
        When the motion does not come from an AMC file or no longer has its skeleton's points.
    """
    src = _checked_source(motion)
    asf, frames = src.asf, src.frames
    if motion.frame_rate != CMU_FRAME_RATE:
        import warnings

        warnings.warn(
            f"{path}: AMC files store no frame rate; this motion's {motion.frame_rate:g} Hz is "
            f"not written (read it back with rankfill.read(..., frame_rate={motion.frame_rate:g}))",
            stacklevel=2,
        )
    target = motion.positions * (conversion_factor(motion.units, src.units) / src.scale)
    with np.errstate(over="ignore", invalid="ignore"):
        own = forward_kinematics(asf, frames)
        scale = 1.0 + float(np.max(np.abs(own))) if own.size else 1.0
        moved = np.abs(target - own) > 1e-9 * scale
    changed = np.flatnonzero(moved.any(axis=(1, 2)))
    values = solve_values(asf, frames.values, target, changed, ~motion.filled & ~motion.missing)
    written = AmcFrames(
        frames.frame_numbers, values, frames.angle_unit, frames.fully_specified, frames.path
    )
    with np.errstate(over="ignore", invalid="ignore"):
        got = forward_kinematics(asf, written)[changed]
    report_departures(
        path,
        "AMC",
        motion.point_names,
        motion.missing,
        motion.first_frame,
        changed,
        got,
        target,
        src.scale * conversion_factor(src.units, "mm"),
        "the ASF's lengths and degrees of freedom",
    )
    to_file = math.pi / 180.0 if frames.angle_unit == "deg" else 1.0
    numbers = motion.first_frame + np.arange(motion.n_frames)
    head = [f"# written by rankfill from {frames.path.name if frames.path else 'an AMC file'}"]
    head += [":FULLY-SPECIFIED", ":DEGREES" if frames.angle_unit == "deg" else ":RADIANS"]
    names = ["root", *(b.name for b in asf.bones if b.dof)]
    columns = [_file_values(values[n], asf, n, to_file).tolist() for n in names]
    lines = head
    for f in range(motion.n_frames):
        lines.append(str(int(numbers[f])))
        for name, col in zip(names, columns, strict=True):
            lines.append(" ".join([name, *map(repr, col[f])]))
    Path(path).write_text("\n".join(lines) + "\n", encoding="ascii")


def _file_values(
    values: NDArray[np.float64], asf: AsfSkeleton, name: str, to_rad: float
) -> NDArray[np.float64]:
    """A bone's values as the file writes them: angles back in its unit, each the number that
    reads back as the same radians (so that a frame left as read is read again to the bit)."""
    dofs = asf.root.order if name == "root" else asf.bone(name).dof
    out = values.copy()
    rot = np.array([d in _ROT_DOFS for d in dofs], dtype=bool)
    if to_rad != 1.0 and rot.any():
        rad = values[:, rot]
        deg = rad / to_rad
        for _ in range(4):
            off = deg * to_rad != rad
            if not off.any():
                break
            up = deg * to_rad < rad
            deg = np.where(off, np.nextafter(deg, np.where(up, np.inf, -np.inf)), deg)
        out[:, rot] = deg
    return out
