"""Biovision BVH reader: skeleton hierarchy plus per-frame channels, turned into joint positions.

BVH has no unit field. Given ``units=``, :func:`read` labels the numbers with it. Without it, the
figure's height decides (:func:`guess_units`): centimetres, what most exporters write
(MotionBuilder, Mixamo, Blender's default), when that makes a plausible human height
(:data:`PLAUSIBLE_HEIGHT_M`); else the first of the ASF unit (files converted from CMU ASF/AMC,
whose subjects are about 25-30 units tall), inches, millimetres and metres that does, with a
warning naming the choice; else centimetres with a warning. The values themselves are never
rescaled.

Kinematics (the usual reading of the format, e.g. Meredith & Maddock, "Motion capture file
formats explained", 2001):

* A joint's rotation channels compose in the order listed, each about the joint's own (rotating)
  axes: ``CHANNELS 3 Zrotation Xrotation Yrotation`` gives ``R = Rz @ Rx @ Ry`` on column
  vectors. Angles are in degrees.
* ``global_R = parent_R @ R`` and ``position = parent_position + parent_R @ translation``, where
  the translation is the OFFSET for a joint without position channels. On the root, position
  channels are added to the OFFSET (as the format description says; root offsets are nearly
  always zero). Below the root, exporters that write position channels on every joint repeat the
  OFFSET in them, so there the channels replace the OFFSET.
* An ``End Site`` is a point at its OFFSET from its joint, named ``"<joint>_end"``.

:func:`write` gives a motion read from a BVH file back as BVH: its hierarchy as read, the
channel values of every frame whose positions are the file's own unchanged, and those of the
frames that changed solved from the positions (:mod:`rankfill.io._bvh_pose`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError, InputError
from ..limits import check_motion
from ..motion import Motion, Skeleton
from ..units import conversion_factor, metres_per_unit
from ._bvh_pose import solve_channels
from ._kinematics import MAX_ANGLE_DEGREES, axis_rotation, report_departures
from ._text import check_frame_rate, parse_number, read_text

_CHANNELS = ("xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation")
#: Frame number of a BVH's first frame (the format does not number its frames).
DEFAULT_FIRST_FRAME = 0


@dataclass
class BvhJoint:
    """One ``ROOT``, ``JOINT`` or ``End Site`` of a BVH hierarchy.

    Attributes
    ----------
    name
        Joint name (``"<parent>_end"`` for an End Site).
    parent
        Index of the parent joint, -1 for a root.
    offset
        OFFSET from the parent, shape ``(3,)``.
    channels
        Channel names in file order, e.g. ``("Xposition", "Zrotation", ...)``.
    channel_start
        Column of the first channel in a MOTION frame line.
    end_site
        True for an End Site (no channels).
    """

    name: str
    parent: int
    offset: NDArray[np.float64]
    channels: tuple[str, ...] = ()
    channel_start: int = 0
    end_site: bool = False
    line: int = 0
    children: list[int] = field(default_factory=list)


@dataclass
class BvhFile:
    """A parsed BVH file: hierarchy and the MOTION channel matrix."""

    joints: list[BvhJoint]
    frame_time: float
    frame_time_text: str
    values: NDArray[np.float64]  # (n_frames, n_channels)
    path: Path | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.values.shape[0])


@dataclass
class BvhSource:
    """What :func:`write` needs to give a BVH file back (set as :attr:`Motion.source`).

    Attributes
    ----------
    bvh
        The parsed file (hierarchy and channel values).
    units
        The unit the motion was read in (the values are in it).
    """

    bvh: BvhFile
    units: str

    def select_frames(self, start: int, stop: int) -> BvhSource:
        """The file cropped to frames ``start:stop`` (what :meth:`Motion.select_frames` calls)."""
        b = self.bvh
        cropped = BvhFile(b.joints, b.frame_time, b.frame_time_text, b.values[start:stop], b.path)
        return BvhSource(cropped, self.units)


# ---------------------------------------------------------------------------------- parsing
class _Lines:
    """Non-blank lines with their 1-based numbers."""

    def __init__(self, text: str, path: Path) -> None:
        self.path = path
        self.items = [
            (i, ln.strip()) for i, ln in enumerate(text.splitlines(), start=1) if ln.strip()
        ]
        self.pos = 0
        self.last_line = len(text.splitlines())

    def next(self, expecting: str) -> tuple[int, str]:
        if self.pos >= len(self.items):
            raise FormatError(
                self.path,
                f"file ends where {expecting} was expected (truncated file?)",
                line=self.last_line,
            )
        item = self.items[self.pos]
        self.pos += 1
        return item

    def peek(self) -> tuple[int, str] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None


def parse(path: str | Path) -> BvhFile:
    """Parse a BVH file without computing positions.

    Raises
    ------
    FormatError
        When the file is not valid BVH; names the line.
    """
    p = Path(path)
    return _parse(read_text(p), p)


def _parse(text: str, path: Path) -> BvhFile:
    lines = _Lines(text, path)
    if not lines.items:
        raise FormatError(path, "empty BVH file")
    lineno, content = lines.next("HIERARCHY")
    if content.upper() != "HIERARCHY":
        raise FormatError(
            path, f"a BVH file starts with HIERARCHY, not {content[:40]!r}", line=lineno
        )
    joints: list[BvhJoint] = []
    n_channels = 0
    while True:
        peeked = lines.peek()
        if peeked is None:
            raise FormatError(path, "no MOTION section (truncated file?)", line=lines.last_line)
        lineno, content = peeked
        head = content.split()[0].upper()
        if head == "MOTION":
            lines.next("MOTION")
            if len(content.split()) != 1:
                raise FormatError(path, "unexpected text after MOTION", line=lineno)
            break
        if head != "ROOT":
            raise FormatError(path, f"expected ROOT or MOTION, got {content[:40]!r}", line=lineno)
        try:
            n_channels = _parse_joint(lines, joints, -1, n_channels, path)
        except RecursionError:
            raise FormatError(path, "joints nested too deeply", line=lineno) from None
    if not joints:
        raise FormatError(path, "HIERARCHY has no ROOT", line=lineno)

    names: dict[str, int] = {}
    for j in joints:
        if j.end_site:
            continue
        if j.name in names:
            raise FormatError(path, f"joint name {j.name!r} is used twice", line=j.line)
        names[j.name] = 1
    # The next suffix to try per base name: probing from 2 each time is quadratic in the number
    # of End Sites sharing a name.
    next_suffix: dict[str, int] = {}
    for j in joints:
        if j.end_site:
            base = j.name
            k = next_suffix.get(base, 2)
            while j.name in names:
                j.name = f"{base}{k}"
                k += 1
            next_suffix[base] = k
            names[j.name] = 1

    lineno, content = lines.next("'Frames:'")
    key, _, rest = content.partition(":")
    if key.strip().lower() != "frames" or not rest.strip():
        raise FormatError(path, f"expected 'Frames: N', got {content[:40]!r}", line=lineno)
    try:
        n_frames = int(rest.strip())
    except ValueError:
        raise FormatError(
            path, f"frame count {rest.strip()!r} is not an integer", line=lineno
        ) from None
    if n_frames < 0:
        raise FormatError(path, f"negative frame count {n_frames}", line=lineno)
    lineno, content = lines.next("'Frame Time:'")
    key, _, rest = content.partition(":")
    if " ".join(key.lower().split()) != "frame time" or not rest.strip():
        raise FormatError(
            path, f"expected 'Frame Time: seconds', got {content[:40]!r}", line=lineno
        )
    frame_time_text = rest.strip()
    frame_time = parse_number(frame_time_text, path, lineno, "Frame Time", missing_ok=False)
    if frame_time <= 0:
        raise FormatError(path, f"Frame Time must be positive, got {frame_time_text}", line=lineno)
    check_frame_rate(1.0 / frame_time, path, f"Frame Time {frame_time_text} s", line=lineno)

    data = lines.items[lines.pos :]
    if len(data) < n_frames:
        last = data[-1][0] if data else lineno
        raise FormatError(
            path,
            f"'Frames: {n_frames}' but only {len(data)} frame lines (truncated file?)",
            line=last,
        )
    if len(data) > n_frames:
        raise FormatError(
            path, f"'Frames: {n_frames}' but the file has more frame lines", line=data[n_frames][0]
        )
    values = np.empty((n_frames, n_channels))
    for row, (ln, content) in enumerate(data):
        tokens = content.split()
        if len(tokens) != n_channels:
            raise FormatError(
                path,
                f"frame line has {len(tokens)} values, the hierarchy "
                f"declares {n_channels} channels",
                line=ln,
                frame=row,
            )
        try:
            if "_" in content or not content.isascii():
                raise ValueError
            values[row] = np.array(tokens, dtype=np.float64)
        except ValueError:
            for t in tokens:
                parse_number(t, path, ln, "channel value", missing_ok=False)
            raise FormatError(
                path, "non-numeric channel value", line=ln
            ) from None  # pragma: no cover
    if not np.isfinite(values).all():
        row = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
        raise FormatError(
            path, "channel value is not a finite number", line=data[row][0], frame=row
        )
    turns = [
        (j.channel_start + k, f"{j.name} {c}")
        for j in joints
        for k, c in enumerate(j.channels)
        if c.lower().endswith("rotation")
    ]
    if turns:
        cols = np.array([c for c, _ in turns], dtype=np.intp)
        far = np.abs(values[:, cols]) > MAX_ANGLE_DEGREES
        if far.any():
            row, k = (int(i[0]) for i in np.nonzero(far))
            raise FormatError(
                path,
                f"{turns[k][1]} = {values[row, cols[k]]:g} degrees: more than "
                f"{MAX_ANGLE_DEGREES:g} degrees (a stray value, not a rotation a capture makes)",
                line=data[row][0],
                frame=row,
            )
    return BvhFile(joints, frame_time, frame_time_text, values, path)


def _parse_offset(lines: _Lines, path: Path) -> tuple[NDArray[np.float64], int]:
    lineno, content = lines.next("OFFSET")
    tokens = content.split()
    if tokens[0].upper() != "OFFSET":
        raise FormatError(path, f"expected OFFSET, got {content[:40]!r}", line=lineno)
    if len(tokens) != 4:
        raise FormatError(path, f"OFFSET needs 3 values, got {len(tokens) - 1}", line=lineno)
    return np.array(
        [parse_number(t, path, lineno, "OFFSET", missing_ok=False) for t in tokens[1:]]
    ), lineno


def _expect(lines: _Lines, token: str, path: Path) -> None:
    lineno, content = lines.next(f"'{token}'")
    if content != token:
        raise FormatError(path, f"expected '{token}', got {content[:40]!r}", line=lineno)


def _parse_joint(
    lines: _Lines, joints: list[BvhJoint], parent: int, n_channels: int, path: Path
) -> int:
    """Parse ``ROOT name`` / ``JOINT name`` and its block; returns the channel count so far."""
    lineno, content = lines.next("a joint")
    tokens = content.split()
    if len(tokens) < 2:
        raise FormatError(path, f"{tokens[0]} needs a name", line=lineno)
    name = " ".join(tokens[1:])
    joint_line = lineno
    _expect(lines, "{", path)
    offset, _ = _parse_offset(lines, path)
    channels: tuple[str, ...] = ()
    peeked = lines.peek()
    if peeked is not None and peeked[1].split()[0].upper() == "CHANNELS":
        lineno, content = lines.next("CHANNELS")
        ctoks = content.split()
        if len(ctoks) < 2:
            raise FormatError(path, "CHANNELS needs a count", line=lineno)
        try:
            count = int(ctoks[1])
        except ValueError:
            raise FormatError(
                path, f"channel count {ctoks[1]!r} is not an integer", line=lineno
            ) from None
        if count != len(ctoks) - 2:
            raise FormatError(
                path, f"CHANNELS says {count} but lists {len(ctoks) - 2}", line=lineno
            )
        channels = tuple(ctoks[2:])
        lowered = [c.lower() for c in channels]
        for c in lowered:
            if c not in _CHANNELS:
                raise FormatError(path, f"unknown channel {c!r}", line=lineno)
        if len(set(lowered)) != len(lowered):
            raise FormatError(path, "a channel is listed twice", line=lineno)
    me = len(joints)
    joints.append(BvhJoint(name, parent, offset, channels, n_channels, line=joint_line))
    if parent >= 0:
        joints[parent].children.append(me)
    n_channels += len(channels)
    while True:
        lineno, content = lines.next("'}' or a child joint")
        tokens = content.split()
        head = tokens[0].upper()
        if content == "}":
            return n_channels
        if head == "JOINT":
            lines.pos -= 1
            n_channels = _parse_joint(lines, joints, me, n_channels, path)
        elif head == "END" and len(tokens) == 2 and tokens[1].upper() == "SITE":
            _expect(lines, "{", path)
            end_offset, _ = _parse_offset(lines, path)
            _expect(lines, "}", path)
            end_idx = len(joints)
            joints.append(
                BvhJoint(f"{name}_end", me, end_offset, (), n_channels, end_site=True, line=lineno)
            )
            joints[me].children.append(end_idx)
        else:
            raise FormatError(
                path, f"expected JOINT, End Site or '}}', got {content[:40]!r}", line=lineno
            )


# ---------------------------------------------------------------------------------- FK
def forward_kinematics(bvh: BvhFile) -> NDArray[np.float64]:
    """Global position of every joint and End Site, ``(n_frames, n_joints, 3)``, in file units."""
    n_frames = bvh.n_frames
    n = len(bvh.joints)
    positions = np.zeros((n_frames, n, 3))
    # Global rotations are kept only for joints with children, and shared with the parent when
    # a joint does not rotate: one (frames, 3, 3) array per joint would be 3x the positions.
    rotations: list[NDArray[np.float64] | None] = [None] * n
    for idx, joint in enumerate(bvh.joints):  # parents always come before their children
        rot: NDArray[np.float64] | None = None
        trans = np.broadcast_to(joint.offset, (n_frames, 3)).copy()
        replaced = False
        for k, ch in enumerate(joint.channels):
            col = bvh.values[:, joint.channel_start + k]
            axis = "xyz".index(ch[0].lower())
            if ch.lower().endswith("rotation"):
                step = axis_rotation(axis, np.deg2rad(col))
                rot = step if rot is None else rot @ step
            else:
                if joint.parent >= 0 and not replaced:
                    trans[:] = 0.0
                    replaced = True
                trans[:, axis] += col
        if joint.parent < 0:
            positions[:, idx] = trans
            glob = rot
        else:
            r_parent = rotations[joint.parent]
            if r_parent is None:
                positions[:, idx] = positions[:, joint.parent] + trans
            else:
                positions[:, idx] = positions[:, joint.parent] + np.einsum(
                    "fij,fj->fi", r_parent, trans
                )
            glob = r_parent if rot is None else rot if r_parent is None else r_parent @ rot
        if joint.children:
            rotations[idx] = glob
    return positions


def _frame_rate(frame_time: float, text: str) -> float:
    """``1 / frame_time``, snapped to a whole rate when the file's rounding hides it.

    ``Frame Time: .0083333`` is 1/120 s written with 7 decimals; 1/0.0083333 = 120.0005 Hz would
    make every later time stamp drift.
    """
    rate = 1.0 / frame_time
    if not math.isfinite(rate):
        return rate
    whole = round(rate)
    if whole <= 0 or "e" in text.lower() or "." not in text:
        return rate
    decimals = len(text.split(".", 1)[1])
    if round(1.0 / whole, decimals) == round(frame_time, decimals):
        return float(whole)
    return rate


#: Standing heights (m) a figure read in the guessed unit must have (children to tall adults).
PLAUSIBLE_HEIGHT_M = (0.9, 2.3)
#: Units tried, in order, when a BVH file's unit is guessed from the figure's height.
_GUESS_ORDER = ("cm", "asf", "in", "mm", "m")


def figure_height(positions: NDArray[np.float64]) -> float:
    """Height of a figure in file units: the median over frames of its tallest extent.

    The up axis is the one with the largest mean within-frame extent (a standing or walking body
    is taller than wide); NaN when no frame has two finite points.
    """
    # A joint that never moves while the body does (Bandai-Namco's joint_Root at the origin,
    # the body walking 8 m away from it) is a reference, not part of the figure.
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        still = (
            np.nan_to_num(np.nanmax(positions, axis=0) - np.nanmin(positions, axis=0)).max(axis=1)
            == 0
        )
    if 2 <= int((~still).sum()) < positions.shape[1]:
        positions = positions[:, ~still]
    ok = np.isfinite(positions).all(axis=2).sum(axis=1) >= 2
    if not ok.any():
        return math.nan
    pos = positions[ok]
    extent = np.nanmax(pos, axis=1) - np.nanmin(pos, axis=1)
    up = int(np.argmax(np.nanmean(extent, axis=0)))
    return float(np.nanmedian(extent[:, up]))


def guess_units(height: float) -> tuple[str, bool]:
    """The unit that makes a figure ``height`` file units tall a plausible human height.

    Returns the unit and whether it is plausible (``("cm", False)`` when no unit is).
    """
    lo, hi = PLAUSIBLE_HEIGHT_M
    if math.isfinite(height) and height > 0:
        for unit in _GUESS_ORDER:
            if lo <= height * metres_per_unit(unit) <= hi:
                return unit, True
    return "cm", False


def read(path: str | Path, *, units: str | None = None, frame_rate: float | None = None) -> Motion:
    """Read a BVH file as joint positions.

    Parameters
    ----------
    path
        The ``.bvh`` file.
    units
        The length unit the file's numbers are in (BVH does not say): ``"cm"``, ``"asf"`` for
        conversions of CMU ASF/AMC files, ``"in"``, ``"mm"``, ``"m"``. When omitted it is
        guessed from the figure's height (module docstring; a :class:`UserWarning` says when the
        guess is not centimetres or is implausible). Values are not rescaled; use
        :meth:`Motion.to_units` for that.
    frame_rate
        Overrides ``1 / Frame Time`` (which is snapped to a whole rate when the written frame
        time is that rate rounded, e.g. ``.0083333`` -> 120 Hz).

    Returns
    -------
    Motion
        One point per joint and End Site in file order; skeleton edges from the hierarchy with
        OFFSET lengths (no lengths when a joint below the root has position channels).

    Raises
    ------
    FormatError
        When the file is not valid BVH (names the file and line).
    """
    p = Path(path)
    unit_name = None if units is None else units.strip().lower()
    if unit_name is not None:
        metres_per_unit(unit_name)  # validates the unit
    bvh = parse(p)
    check_motion(p, bvh.n_frames, len(bvh.joints))
    if frame_rate is None:
        rate = _frame_rate(bvh.frame_time, bvh.frame_time_text)
    else:
        try:
            rate = float(frame_rate)
        except (TypeError, ValueError):
            raise InputError(f"frame_rate must be a number, got {frame_rate!r}") from None
        if not math.isfinite(rate) or rate <= 0:
            raise InputError(f"frame_rate must be a positive number of Hz, got {frame_rate!r}")
    if not math.isfinite(rate):
        raise FormatError(p, f"Frame Time {bvh.frame_time_text} is too small")
    with np.errstate(over="ignore", invalid="ignore"):
        positions = forward_kinematics(bvh)
    if not np.isfinite(positions).all():
        bad = int(np.flatnonzero(~np.isfinite(positions).all(axis=(1, 2)))[0])
        raise FormatError(p, "values too large: joint positions overflow", frame=bad)
    edges = [(j.parent, i) for i, j in enumerate(bvh.joints) if j.parent >= 0]
    rigid = not any(
        c.lower().endswith("position") for j in bvh.joints if j.parent >= 0 for c in j.channels
    )
    lengths = [float(np.linalg.norm(bvh.joints[i].offset)) for _, i in edges] if rigid else None
    if unit_name is None and bvh.n_frames == 0:
        unit_name = "cm"  # no pose to measure (and nothing to warn about: read refuses it)
    if unit_name is None:
        height = figure_height(positions)
        unit_name, plausible = guess_units(height)
        lo, hi = PLAUSIBLE_HEIGHT_M
        if not plausible:
            warnings.warn(
                f"{p}: BVH has no units and no unit makes this figure ({height:.4g} units tall) "
                f"{lo:g}-{hi:g} m tall; read as cm (pass units= / --units to say)",
                stacklevel=2,
            )
        elif unit_name != "cm":
            warnings.warn(
                f"{p}: BVH has no units; as cm this figure would be {height / 100:.2f} m tall, so "
                f"it is read as {unit_name} ({height * metres_per_unit(unit_name):.2f} m; pass "
                "units= / --units to say otherwise)",
                stacklevel=2,
            )
    return Motion(
        positions,
        [j.name for j in bvh.joints],
        rate,
        units=unit_name,
        skeleton=Skeleton(edges, lengths, name=bvh.joints[0].name),
        source=BvhSource(bvh, unit_name),
        source_path=p,
    )


def write(motion: Motion, path: str | Path) -> None:
    """Write a motion read from a BVH file as BVH (see the module docstring).

    Parameters
    ----------
    motion
        A motion whose ``source`` is the :class:`BvhSource` of the BVH it was read from, with
        all its joints and End Sites in the file's order (filled, denoised or cropped).
    path
        Output path (``rankfill.io.write`` passes a temporary file beside the target).

    Raises
    ------
    InputError
        When the motion does not come from a BVH file or no longer has its joints: BVH stores
        rotations of a hierarchy, which positions alone do not give.
    """
    src = motion.source if isinstance(motion.source, BvhSource) else None
    if src is None:
        raise InputError(
            "BVH stores the rotations of a joint hierarchy, which only a motion read from a BVH"
            " file carries; write this one as .c3d, .trc, .csv or .npz"
        )
    bvh = src.bvh
    names = [j.name for j in bvh.joints]
    if motion.n_frames == 0:
        raise InputError("the motion has no frames: a BVH file needs at least one")
    if motion.point_names != names or motion.n_frames != bvh.n_frames:
        raise InputError(
            "the motion no longer has the joints of the BVH it was read from "
            f"({motion.n_frames} frames x {motion.n_points} points against {bvh.n_frames} x "
            f"{len(names)}); write it as .c3d, .trc, .csv or .npz"
        )
    target = motion.positions * conversion_factor(motion.units, src.units)
    with np.errstate(over="ignore", invalid="ignore"):
        own = forward_kinematics(bvh)
    scale = 1.0 + float(np.max(np.abs(own))) if own.size else 1.0
    with np.errstate(invalid="ignore"):
        moved = np.abs(target - own) > 1e-9 * scale
    frames = np.flatnonzero(moved.any(axis=(1, 2)))
    values = solve_channels(bvh, target, frames, ~motion.filled & ~motion.missing)
    written = BvhFile(bvh.joints, bvh.frame_time, bvh.frame_time_text, values, bvh.path)
    with np.errstate(over="ignore", invalid="ignore"):
        got = forward_kinematics(written)[frames]
    report_departures(
        path,
        "BVH",
        motion.point_names,
        motion.missing,
        motion.first_frame,
        frames,
        got,
        target,
        conversion_factor(src.units, "mm"),
        "the fixed lengths of the file's OFFSETs",
    )
    # The file's own rate, not the one it was read at (frame_rate= may have overridden it).
    file_rate = _frame_rate(bvh.frame_time, bvh.frame_time_text)
    if abs(motion.frame_rate - file_rate) <= 1e-12 * file_rate:
        frame_time = bvh.frame_time_text
    else:
        frame_time = repr(1.0 / motion.frame_rate)
    lines = ["HIERARCHY"]
    for i, joint in enumerate(bvh.joints):
        if joint.parent < 0:
            _hierarchy_lines(bvh.joints, i, 0, lines)
    lines += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {frame_time}"]
    # repr: the shortest text that reads back as the same float
    lines += [" ".join(map(repr, row)) for row in values.tolist()]
    # UTF-8, as the reader takes it (joint names in any script).
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _hierarchy_lines(joints: list[BvhJoint], i: int, depth: int, out: list[str]) -> None:
    joint = joints[i]
    pad = "\t" * depth
    offset = " ".join(repr(float(v)) for v in joint.offset)
    if joint.end_site:
        out += [f"{pad}End Site", f"{pad}{{", f"{pad}\tOFFSET {offset}", f"{pad}}}"]
        return
    out += [f"{pad}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}", f"{pad}{{"]
    out.append(f"{pad}\tOFFSET {offset}")
    if joint.channels:
        out.append(f"{pad}\tCHANNELS {len(joint.channels)} {' '.join(joint.channels)}")
    for c in joint.children:
        _hierarchy_lines(joints, c, depth + 1, out)
    out.append(f"{pad}}}")


__all__ = [
    "PLAUSIBLE_HEIGHT_M",
    "BvhFile",
    "BvhJoint",
    "BvhSource",
    "figure_height",
    "forward_kinematics",
    "guess_units",
    "parse",
    "read",
    "write",
]
