"""Pure-Python (numpy) decoding and encoding of the C3D binary format.

Private to :mod:`rankfill.io.c3d`. Everything here works on ``bytes`` already in memory and
checks every size and pointer against the buffer before using it, so malformed input raises
:class:`~rankfill.errors.FormatError` and never reads out of bounds, loops forever or crashes
(the reason rankfill does not hand untrusted files to a C++ reader).

Layout (C3D user guide, c3d.org): a 512-byte header block; a parameter section starting at the
block named by header byte 0, whose 4-byte prefix gives the block count and the processor type
(84 Intel, 85 DEC, 86 MIPS); then the data section at ``POINT:DATA_START``, one record per frame
of ``4 * POINT:USED`` point words followed by ``ANALOG:USED * ratio`` analog words. The sign of
``POINT:SCALE`` selects the word type: negative = 32-bit floats, positive = 16-bit integers
multiplied by the scale.
"""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError
from ..limits import check_motion
from ..motion import MAX_FRAME_RATE, MIN_FRAME_RATE

BLOCK = 512
PROC_INTEL, PROC_DEC, PROC_MIPS = 84, 85, 86
PARAM_MAGIC = 0x50
_TYPE_SIZES = {-1: 1, 1: 1, 2: 2, 4: 4}
#: Upper bound on parameter records: a parameter section has at most 255 blocks of 512 bytes and
#: each record takes at least 5 bytes, so more records than this means the pointers are garbage.
_MAX_RECORDS = 255 * BLOCK // 5 + 1


# --------------------------------------------------------------------------- number formats
def dec_to_float(buf: bytes | NDArray[np.uint8]) -> NDArray[np.float64]:
    """Decode DEC (VAX F_floating) 32-bit floats, exactly, to float64.

    A DEC float is stored as two little-endian 16-bit words, the first holding sign, 8-bit
    exponent (bias 128) and the top 7 mantissa bits, with an implicit leading ``0.1`` binary
    fraction; exponent 0 means zero.
    """
    words = np.frombuffer(bytes(buf), dtype="<u2").reshape(-1, 2).astype(np.uint32)
    bits = (words[:, 0] << 16) | words[:, 1]
    sign = np.where(bits >> 31, -1.0, 1.0)
    exponent = ((bits >> 23) & 0xFF).astype(np.int64)
    mantissa = (bits & 0x7FFFFF).astype(np.float64)
    value = sign * (0.5 + mantissa / 2.0**24) * np.exp2(exponent - 128.0)
    return np.where(exponent == 0, 0.0, value)


def _floats(buf: bytes, proc: int) -> NDArray[np.float64]:
    if proc == PROC_DEC:
        return dec_to_float(buf)
    return np.frombuffer(buf, dtype=">f4" if proc == PROC_MIPS else "<f4").astype(np.float64)


def _ints(buf: bytes, proc: int, dtype: str) -> NDArray[np.int64]:
    endian = ">" if proc == PROC_MIPS else "<"
    return np.frombuffer(buf, dtype=endian + dtype).astype(np.int64)


# --------------------------------------------------------------------------- parameters
@dataclass
class Param:
    """One parameter record, with its data decoded to numbers (type -1, 1, 2: int; 4: float).

    ``values`` is flat, in file order (the first dimension varies fastest, Fortran style).
    """

    name: str
    group_id: int
    type: int
    dims: tuple[int, ...]
    values: NDArray[np.float64] | NDArray[np.int64]
    description: str = ""
    locked: bool = False

    def strings(self) -> list[str]:
        """Character data as stripped strings (one per column of a 2-D array)."""
        raw = bytes(np.asarray(self.values, dtype=np.int64).astype(np.uint8).tobytes())
        if self.type != -1:
            return []
        if len(self.dims) <= 1:
            return [_decode(raw)]
        width = self.dims[0]
        if width == 0:
            # Strings of no characters: the other dimensions may claim 255**6 of them while the
            # file holds not one byte; every one would be empty anyway.
            return []
        count = len(raw) // width  # == prod(dims[1:]): the parser checked the data is there
        return [_decode(raw[i * width : (i + 1) * width]) for i in range(count)]

    def number(self, default: float | None = None) -> float | None:
        """The first value as a number (None/default when there is none or it is text)."""
        if self.type == -1 or len(self.values) == 0:
            return default
        return float(self.values[0])

    def unsigned(self) -> int | None:
        """The first value as an unsigned 16-bit count (C3D stores some counts that way)."""
        if self.type == -1 or len(self.values) == 0:
            return None
        v = float(self.values[0])
        if not np.isfinite(v):
            return None
        if self.type == 2 and v < 0:
            return int(v) + 65536
        if self.type == 1 and v < 0:
            return int(v) + 256
        return int(v)


def _decode(raw: bytes) -> str:
    return _text(raw.split(b"\x00", 1)[0]).strip()


def _text(raw: bytes) -> str:
    """C3D text as a string. The format names no encoding: UTF-8 is what rankfill writes and
    ezc3d reads; bytes that are not valid UTF-8 are read as Latin-1 (older files from Windows
    tools), which decodes any byte."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _encode_text(text: str, limit: int | None = None) -> bytes:
    """``text`` as UTF-8 (every label survives, where Latin-1 turned the rest into ``?``), cut
    to ``limit`` bytes on a character boundary so the cut text still reads back as UTF-8."""
    raw = text.encode("utf-8")
    if limit is not None and len(raw) > limit:
        raw = raw[:limit].decode("utf-8", "ignore").encode("utf-8")
    return raw


@dataclass
class Group:
    """A parameter group; ``params`` keeps the file's order."""

    id: int
    name: str
    description: str = ""
    locked: bool = False
    params: dict[str, Param] = field(default_factory=dict)


@dataclass
class Header:
    """The fields of the 512-byte header block that rankfill uses or gives back."""

    param_block: int
    n_points: int
    analog_per_frame: int
    first_frame: int
    last_frame: int
    max_gap: int
    scale: float
    data_block: int
    analog_ratio: int
    frame_rate: float
    event_labels_flag: int = 0
    event_times: list[float] = field(default_factory=list)
    event_display: list[int] = field(default_factory=list)
    event_labels: list[bytes] = field(default_factory=list)
    #: Header word 10 as the file stated it (None for a file made here): with no analog
    #: channel it counts nothing, and a rewrite gives it back as it was.
    ratio_word: int | None = None
    #: The whole header block of an Intel file: the words rankfill does not use (a label
    #: range key, reserved words, unused event slots) are written back as they were.
    block: bytes | None = field(default=None, repr=False)


#: The stored point and analog numbers (:class:`RawC3D`).
Stored = NDArray[np.floating[Any]]


@dataclass
class RawC3D:
    """A decoded C3D file: header, parameters and data, all in native numbers.

    ``points`` is ``(frames, points, 4)``: x, y, z in POINT:UNITS (integer files already
    multiplied by the scale) and the fourth word as stored (the signed residual word; for
    float files the float value). ``analog`` is ``(frames, ratio, channels)`` raw stored values
    (ANALOG:SCALE/OFFSET not applied). Both are float32 for Intel and MIPS float files (the
    stored numbers, exactly), float64 for integer files (scaled) and DEC ones.
    """

    header: Header
    groups: dict[str, Group]
    processor: int
    is_float: bool
    points: Stored
    analog: Stored

    def param(self, group: str, name: str) -> Param | None:
        g = self.groups.get(group.upper())
        return None if g is None else g.params.get(name.upper())


def _fail(path: Path | None, message: str, frame: int | None = None) -> FormatError:
    return FormatError(path, message, frame=frame)


def parse_header(data: bytes, path: Path | None) -> tuple[Header, int]:
    """Decode the header block; returns it and the processor type of the parameter section."""
    if len(data) == 0:
        raise _fail(path, "empty file, not a C3D file")
    if len(data) < BLOCK:
        raise _fail(path, f"only {len(data)} bytes; a C3D file has a 512-byte header at least")
    param_block = data[0]
    if data[1] != PARAM_MAGIC:
        raise _fail(path, f"not a C3D file (header byte 2 is {data[1]}, expected 80)")
    if param_block < 2:
        raise _fail(path, f"header points the parameter section at block {param_block}")
    pstart = (param_block - 1) * BLOCK
    if pstart + 4 > len(data):
        raise _fail(path, f"parameter section (block {param_block}) lies past the end of the file")
    proc = data[pstart + 3]
    if proc not in (PROC_INTEL, PROC_DEC, PROC_MIPS):
        # Some old writers leave the processor byte unset; they were all Intel.
        proc = PROC_INTEL if proc in (0, 1, 83) else proc
        if proc not in (PROC_INTEL, PROC_DEC, PROC_MIPS):
            raise _fail(path, f"unknown processor type {data[pstart + 3]} in the parameter section")
    e = ">" if proc == PROC_MIPS else "<"
    w = struct.unpack(e + "10H", data[:20])
    scale = float(_floats(data[12:16], proc)[0])
    rate = float(_floats(data[20:24], proc)[0])
    hdr = Header(
        param_block=param_block,
        n_points=w[1],
        analog_per_frame=w[2],
        first_frame=w[3],
        last_frame=w[4],
        max_gap=w[5],
        scale=scale,
        data_block=w[8],
        analog_ratio=w[9],
        frame_rate=rate,
        ratio_word=w[9],
    )
    # Events (words 150-198): kept so a rewrite gives them back.
    key = struct.unpack(e + "H", data[298:300])[0]
    n_events = struct.unpack(e + "H", data[300:302])[0]
    if key == 12345 and 0 < n_events <= 18:
        hdr.event_labels_flag = key
        hdr.event_times = [float(v) for v in _floats(data[304 : 304 + 4 * n_events], proc)]
        hdr.event_display = list(data[376 : 376 + n_events])
        hdr.event_labels = [data[396 + 4 * i : 400 + 4 * i] for i in range(n_events)]
    if proc == PROC_INTEL:
        hdr.block = bytes(data[:BLOCK])
    return hdr, proc


def parse_parameters(
    data: bytes, path: Path | None, param_block: int, proc: int
) -> dict[str, Group]:
    """Decode the parameter section into groups keyed by upper-case name."""
    start = (param_block - 1) * BLOCK
    pos = start + 4
    end = len(data)
    # The section's own length (its third byte, in blocks): a record whose offset points past
    # it is followed at its own end instead (c3d.org's SGI samples have a POINT:LABELS
    # offset of 16129 in an 11-block section).
    section_end = min(end, start + data[start + 2] * BLOCK) if data[start + 2] else end
    by_id: dict[int, Group] = {}
    orphans: list[Param] = []
    overruns: list[tuple[Param, tuple[int, ...]]] = []
    for _ in range(_MAX_RECORDS):
        if pos + 2 > end:
            break
        name_len = struct.unpack("b", data[pos : pos + 1])[0]
        gid = struct.unpack("b", data[pos + 1 : pos + 2])[0]
        n = abs(name_len)
        if n == 0 or gid == 0:
            break
        if pos + 2 + n + 2 > end:
            raise _fail(path, f"parameter record at byte {pos} runs past the end of the file")
        # Looked up in upper case; the stored case is given back on writing.
        name = _text(data[pos + 2 : pos + 2 + n]).strip()
        optr = pos + 2 + n
        offset = struct.unpack(">H" if proc == PROC_MIPS else "<H", data[optr : optr + 2])[0]
        body = optr + 2
        nxt = optr + offset if offset else end
        own_end: int | None = None
        if gid < 0:
            if body + 1 > end:
                raise _fail(path, f"group {name!r} is cut off by the end of the file")
            dlen = data[body]
            own_end = body + 1 + dlen
            desc = _text(data[body + 1 : body + 1 + dlen])  # as stored: written back so
            grp = by_id.get(-gid)
            if grp is None:
                by_id[-gid] = Group(-gid, name, desc, name_len < 0)
            else:  # a parameter came before its group record
                grp.name, grp.description, grp.locked = name, desc, name_len < 0
        else:
            if body + 2 > end:
                raise _fail(path, f"parameter {name!r} is cut off by the end of the file")
            ptype = struct.unpack("b", data[body : body + 1])[0]
            if ptype not in _TYPE_SIZES:
                raise _fail(path, f"parameter {name!r} has unknown data type {ptype}")
            ndims = data[body + 1]
            if ndims > 7 or body + 2 + ndims > end:
                raise _fail(path, f"parameter {name!r} has a bad dimension count ({ndims})")
            dims = tuple(data[body + 2 : body + 2 + ndims])
            count = int(np.prod(dims)) if ndims else 1
            dstart = body + 2 + ndims
            dend = dstart + count * _TYPE_SIZES[ptype]
            if dend + 1 > end:
                raise _fail(path, f"parameter {name!r} data runs past the end of the file")
            declared = dims
            if offset and nxt < section_end and dend > nxt:
                # Its dimensions claim more bytes than its record holds: read as declared, the
                # values would come from the records after it. Cut to what the record holds
                # (below: refused where rankfill reads the parameter).
                dims = _dims_within(dims, nxt - dstart, _TYPE_SIZES[ptype])
                count = int(np.prod(dims)) if dims else 1
                dend = dstart + count * _TYPE_SIZES[ptype]
            raw = data[dstart:dend]
            values: NDArray[np.float64] | NDArray[np.int64]
            if ptype == -1:
                values = np.frombuffer(raw, dtype=np.uint8).astype(np.int64)
            elif ptype == 1:
                values = np.frombuffer(raw, dtype=np.int8).astype(np.int64)
            elif ptype == 2:
                values = _ints(raw, proc, "i2")
            else:
                values = _floats(raw, proc)
            dlen = data[dend]
            own_end = dend + 1 + dlen
            desc = _text(data[dend + 1 : dend + 1 + dlen])
            param = Param(name, gid, ptype, dims, values, desc, name_len < 0)
            if dims != declared:
                overruns.append((param, declared))
            grp = by_id.get(gid)
            if grp is None:
                orphans.append(param)
            else:
                grp.params.setdefault(name.upper(), param)
        if offset and nxt >= section_end and own_end is not None and own_end < section_end:
            nxt = own_end
        if offset == 0 or nxt <= pos:
            break
        pos = nxt
    for p in orphans:
        grp = by_id.get(p.group_id)
        if grp is None:
            grp = by_id[p.group_id] = Group(p.group_id, f"GROUP{p.group_id}")
        grp.params.setdefault(p.name.upper(), p)
    groups: dict[str, Group] = {}
    for g in by_id.values():
        groups.setdefault(g.name.upper(), g)
    for prm, declared in overruns:
        group = by_id[prm.group_id].name.upper()
        what = (
            f"parameter {group}:{prm.name} declares dimensions {'x'.join(map(str, declared))}, "
            f"more than its record holds"
        )
        key = prm.name.upper().rstrip("0123456789")
        if key in _READ_PARAMS.get(group, ()):
            raise _fail(path, what)
        warnings.warn(
            f"{path if path is not None else 'C3D'}: {what}; cut to "
            f"{'x'.join(map(str, prm.dims)) or 'none'}",
            stacklevel=3,
        )
    return groups


#: The parameters rankfill reads from (a numbered continuation, ``LABELS2``, as its first).
_READ_PARAMS = {
    "POINT": {
        *("USED", "FRAMES", "LONG_FRAMES", "DATA_START", "SCALE", "RATE", "UNITS", "LABELS"),
        # the model outputs' labels (Vicon), which say what is not a marker
        *("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS"),
    },
    "ANALOG": {"USED", "RATE", "SCALE", "GEN_SCALE", "OFFSET", "FORMAT", "LABELS"},
    "TRIAL": {"ACTUAL_START_FIELD", "ACTUAL_END_FIELD"},
}


def _dims_within(dims: tuple[int, ...], n_bytes: int, size: int) -> tuple[int, ...]:
    """``dims`` with the last one cut so that the values fit in ``n_bytes``."""
    if not dims:
        return dims
    inner = int(np.prod(dims[:-1])) * size
    return (*dims[:-1], max(0, n_bytes) // inner if inner else 0)


def parse(data: bytes, path: Path | None = None) -> RawC3D:
    """Decode a whole C3D file held in ``data``.

    Raises
    ------
    FormatError
        For anything that does not follow the format, naming ``path`` (and the frame where the
        data section ends too early).
    """
    hdr, proc = parse_header(data, path)
    groups = parse_parameters(data, path, hdr.param_block, proc)

    def param(g: str, n: str) -> Param | None:
        grp = groups.get(g)
        return None if grp is None else grp.params.get(n)

    if not groups and hdr.n_points and data[(hdr.param_block - 1) * BLOCK + 2] == 0:
        # A parameter section of no blocks (c3d.org's PhaseSpace sample): the header alone says
        # how many points, their scale, rate and where the data start; labels are numbered. A
        # section that says it has blocks but holds no group is damaged, and refused below.
        groups["POINT"] = Group(1, "POINT")
        warnings.warn(
            f"{path}: the parameter section is empty (0 blocks): points, scale, rate and data"
            " start are the header's; labels are numbered (POINT1, ...), units taken as mm",
            stacklevel=2,
        )
    if "POINT" not in groups:
        raise _fail(path, "no POINT group in the parameter section")
    p_used = param("POINT", "USED")
    n_points = p_used.unsigned() if p_used is not None else None
    if n_points is None:
        n_points = hdr.n_points
    p_scale = param("POINT", "SCALE")
    scale = p_scale.number() if p_scale is not None else None
    if scale is None or not np.isfinite(scale) or scale == 0:
        scale = hdr.scale
    if not np.isfinite(scale) or scale == 0:
        raise _fail(path, f"POINT:SCALE is {scale!r}; cannot tell integer from float data")
    is_float = scale < 0
    rate = _frame_rate(param("POINT", "RATE"), hdr.frame_rate)
    if rate is None:
        p_rate = param("POINT", "RATE")
        given = p_rate.number() if p_rate is not None else None
        raise _fail(
            path,
            f"no usable frame rate (POINT:RATE {given!r}, header {hdr.frame_rate!r}; a rate is "
            f"{MIN_FRAME_RATE:g} to {MAX_FRAME_RATE:g} Hz)",
        )
    hdr.frame_rate = rate

    a_used = param("ANALOG", "USED")
    n_channels = (a_used.unsigned() or 0) if a_used is not None else 0
    analog_rate = _positive(param("ANALOG", "RATE"), None)
    if n_channels:
        ratio = hdr.analog_ratio
        if ratio <= 0 and analog_rate:
            ratio = round(analog_rate / rate)
        if ratio <= 0 and hdr.analog_per_frame % n_channels == 0:
            ratio = hdr.analog_per_frame // n_channels
        if ratio <= 0:
            raise _fail(path, "analog channels present but no analog samples per frame")
    else:
        ratio = 0
    hdr.analog_ratio = ratio

    n_frames = hdr.last_frame - hdr.first_frame + 1
    p_frames = param("POINT", "FRAMES")
    pf = p_frames.unsigned() if p_frames is not None else None
    if p_frames is not None and p_frames.type == 4:
        pf = int(p_frames.number() or 0)
    long_frames = param("POINT", "LONG_FRAMES")
    if hdr.last_frame == 65535 and pf is not None and pf > n_frames:
        # The header's 16-bit frame numbers overflow for long takes; the parameter knows.
        n_frames = pf
    if long_frames is not None and (long_frames.number() or 0) > 65535:
        declared = float(long_frames.number() or 0)
        if not np.isfinite(declared) or declared != int(declared):
            raise _fail(path, f"POINT:LONG_FRAMES is {declared!r}, not a frame count")
        n_frames = int(declared)
    if n_frames < 0:
        raise _fail(path, f"header frame range {hdr.first_frame}-{hdr.last_frame} is reversed")
    start_field = trial_field(groups, "ACTUAL_START_FIELD")
    if hdr.first_frame == 65535 and start_field is not None and start_field > 65535:
        # A first frame number beyond the header's 16 bits (the header says 65535).
        hdr.first_frame = start_field

    p_start = param("POINT", "DATA_START")
    data_block = (p_start.unsigned() if p_start is not None else None) or hdr.data_block
    if data_block < 2 or data_block <= hdr.param_block:
        data_block = hdr.data_block
    if data_block < 2 or data_block <= hdr.param_block:
        raise _fail(path, f"data section start block {data_block} overlaps the header/parameters")
    hdr.data_block = data_block

    frame_words = 4 * n_points + ratio * n_channels
    start = (data_block - 1) * BLOCK
    available = max(0, len(data) - start)
    if np.isfinite(hdr.scale) and hdr.scale != 0 and (hdr.scale < 0) != is_float:
        is_float = _float_by_size(is_float, n_frames * frame_words, available, path)
        if is_float != (scale < 0):
            scale = hdr.scale
    word = 4 if is_float else 2
    frame_bytes = frame_words * word
    # The counts disagree (header points vs POINT:USED, header frames vs POINT:FRAMES) and the
    # one used leaves data unread (or too little) where the other reads all of it, the rest of
    # the last block being zeros (padding).
    alternatives = []
    if p_used is not None and 0 < hdr.n_points != n_points:
        alternatives.append((hdr.n_points, n_frames, "the header's point count"))
    if pf is not None and 0 < pf != n_frames:
        alternatives.append((n_points, pf, "POINT:FRAMES"))
    used = n_frames * frame_bytes
    if frame_bytes and (used > available or available - used >= frame_bytes):
        for pts, frs, which in alternatives:
            fb = (4 * pts + ratio * n_channels) * word
            need = frs * fb
            if not (0 < need <= available and available - need < BLOCK):
                continue
            if any(data[start + need : start + available]):
                continue  # not padding after the alternative's last frame
            if need > used and not any(data[start + used : start + need]):
                continue  # what the alternative reads more is padding too

            warnings.warn(
                f"{path}: {frs} frames of {pts} points read ({which}), which fill the data "
                f"section, not {n_frames} frames of {n_points} points",
                stacklevel=3,
            )
            n_points, n_frames, frame_words, frame_bytes = pts, frs, fb // word, fb
            break
    if frame_bytes == 0:
        n_frames = n_frames if n_points == 0 else 0
    elif available < n_frames * frame_bytes:
        got = available // frame_bytes
        raise _fail(
            path,
            f"the file ends in this frame (0-based): {got} whole frames of the {n_frames}"
            f" declared are there ({available} data bytes, frames of {frame_bytes} bytes)",
            frame=got,
        )
    _warn_unused_data(path, n_frames, frame_bytes, available)
    check_motion(path, n_frames, n_points)
    buf = data[start : start + n_frames * frame_bytes]
    words: Stored
    if is_float and proc != PROC_DEC:
        # Kept in float32, the file's own numbers (exactly): a long take's data section is the
        # largest thing held while it is filled, and float64 doubled it.
        words = np.frombuffer(buf, dtype=">f4" if proc == PROC_MIPS else "<f4")
    elif is_float:
        words = dec_to_float(buf)
    else:
        words = _ints(buf, proc, "i2").astype(np.float64)
    words = words.reshape(n_frames, frame_words)
    points = _native(words[:, : 4 * n_points].reshape(n_frames, n_points, 4))
    if not is_float:
        points[:, :, :3] *= scale
    analog = _native(words[:, 4 * n_points :].reshape(n_frames, ratio, n_channels))
    if not is_float and n_channels:
        fmt = param("ANALOG", "FORMAT")
        if fmt is not None and fmt.strings() and fmt.strings()[0].upper().startswith("UNSIGNED"):
            analog[analog < 0] += 65536.0
    hdr.n_points = n_points
    hdr.scale = float(scale)
    return RawC3D(hdr, groups, proc, is_float, points, analog)


def _warn_unused_data(path: Path | None, n_frames: int, frame_bytes: int, available: int) -> None:
    """Warn when the data section holds much more than the counts that size it use.

    A header frame range or point count that lies low reads a part of the data as the whole
    take (one frame of 89, or the frames' bytes cut into one-point frames) without an error;
    valid files leave less than a block after their last frame (all 19 shared C3D files do).
    POINT:FRAMES is no check: two valid files of c3d.org's samples count one frame more there.
    """

    where = f"{path}: " if path is not None else ""
    unused = available - n_frames * frame_bytes
    if frame_bytes and unused >= max(BLOCK, frame_bytes):
        warnings.warn(
            f"{where}the data section holds {unused} bytes (about {unused // frame_bytes} "
            f"frames) more than {n_frames} frames of {frame_bytes} bytes use: the header's "
            "frame range or POINT:USED may be wrong",
            stacklevel=4,
        )


def _float_by_size(param_float: bool, words: int, available: int, path: Path | None) -> bool:
    """Integer or float data, when POINT:SCALE and the header's scale disagree on it.

    The signs of the two scales say integer (positive) or float (negative) data; one of them is
    damaged. The data section's size tells them apart: float frames take twice the bytes, so a
    float file read as integers would leave at least a block unused, and an integer file read as
    floats would run past its end. When the size cannot tell (a take shorter than a block), the
    parameter wins, as the format says. Either way a warning names the file.
    """

    if words * 4 > available:
        chosen = False
    elif available - words * 2 >= BLOCK:
        chosen = True
    else:
        chosen = param_float
    where = f"{path}: " if path is not None else ""
    warnings.warn(
        f"{where}POINT:SCALE and the header's scale disagree on integer or float data; read as "
        f"{'float' if chosen else 'integer'} data, which the data section's size supports",
        stacklevel=3,
    )
    return chosen


def _native(words: Stored) -> Stored:
    """A native-endian copy of ``words``, float32 when they are 4-byte floats."""
    if words.dtype.itemsize == 4:
        return words.astype(np.float32)
    return words.astype(np.float64)


def _frame_rate(p: Param | None, header: float) -> float | None:
    """POINT:RATE when it is a rate a capture can have, else the header's, else None.

    A rate outside :data:`~rankfill.motion.MIN_FRAME_RATE` .. ``MAX_FRAME_RATE`` (a lying
    parameter, or bytes read with the wrong processor type) is as unusable as a missing one.
    """
    for v in (p.number() if p is not None else None, header):
        if v is not None and np.isfinite(v) and MIN_FRAME_RATE <= v <= MAX_FRAME_RATE:
            return float(v)
    return None


def _positive(p: Param | None, default: float | None) -> float | None:
    v = p.number() if p is not None else None
    if v is not None and np.isfinite(v) and v > 0:
        return float(v)
    if default is not None and np.isfinite(default) and default > 0:
        return float(default)
    return None


# --------------------------------------------------------------------------- encoding
def set_param(group: Group, name: str, values: object, *, description: str = "") -> Param:
    """Set ``group``'s parameter ``name`` to ``values`` (:func:`make_param`); one the group had
    keeps its description, lock flag and stored name (only its values are the writer's)."""
    old = group.params.get(name.upper())
    width = old.dims[0] if old is not None and old.type == -1 and len(old.dims) == 2 else 0
    new = make_param(name, group.id, values, description=description, width=width)
    if old is not None:
        new.name, new.description, new.locked = old.name, old.description, old.locked
    group.params[name.upper()] = new
    return new


def make_param(
    name: str, group_id: int, values: object, *, description: str = "", width: int = 0
) -> Param:
    """A parameter from Python values: ``str``/list of ``str`` (char), int(s) or float(s); a
    list of ``str`` is padded to the longest, or to ``width`` when that is longer."""
    if isinstance(values, str):
        raw = _encode_text(values)
        return Param(
            name,
            group_id,
            -1,
            (len(raw),),
            np.frombuffer(raw, np.uint8).astype(np.int64),
            description,
        )
    if isinstance(values, list) and values and all(isinstance(v, str) for v in values):
        enc = [_encode_text(v) for v in values]
        width = max(1, width, *(len(v) for v in enc))
        raw = b"".join(v.ljust(width, b" ") for v in enc)
        return Param(
            name,
            group_id,
            -1,
            (width, len(enc)),
            np.frombuffer(raw, np.uint8).astype(np.int64),
            description,
        )
    arr = np.atleast_1d(np.asarray(values))
    dims: tuple[int, ...] = () if np.ndim(np.asarray(values)) == 0 else (arr.size,)
    if np.issubdtype(arr.dtype, np.integer):
        return Param(name, group_id, 2, dims, arr.astype(np.int64).ravel(), description)
    return Param(name, group_id, 4, dims, arr.astype(np.float64).ravel(), description)


def _encode_param(p: Param, group_id: int) -> bytes:
    name = _encode_text(p.name, 127)
    desc = _encode_text(p.description, 255)
    vals = p.values
    if p.type in (-1, 1):
        data = np.asarray(vals, dtype=np.int64).astype(np.uint8 if p.type == -1 else np.int8)
        payload = data.tobytes()
    elif p.type == 2:
        iv = np.asarray(vals, dtype=np.int64)
        payload = np.where(iv > 32767, iv - 65536, iv).astype("<i2").tobytes()
    else:
        payload = np.asarray(vals, dtype=np.float64).astype("<f4").tobytes()
    body = (
        struct.pack("<bB", p.type, len(p.dims))
        + bytes(p.dims)
        + payload
        + bytes([len(desc)])
        + desc
    )
    nlen = -len(name) if p.locked else len(name)
    return struct.pack("<bb", nlen, group_id) + name + struct.pack("<H", len(body) + 2) + body


def _encode_group(g: Group) -> bytes:
    name = _encode_text(g.name, 127)
    desc = _encode_text(g.description, 255)
    body = bytes([len(desc)]) + desc
    nlen = -len(name) if g.locked else len(name)
    return struct.pack("<bb", nlen, -g.id) + name + struct.pack("<H", len(body) + 2) + body


def integer_words(raw: RawC3D) -> NDArray[np.int16] | None:
    """The point data of ``raw`` as the 16-bit words of an integer C3D at its scale
    (``(frames, points, 4)``: coordinates divided by ``raw.header.scale`` and rounded, the fourth
    word as given); None when a coordinate or a word does not fit 16 bits."""
    scale = abs(raw.header.scale)
    words = np.empty(raw.points.shape, dtype=np.float64)
    np.divide(raw.points[..., :3], scale, out=words[..., :3])
    np.rint(words[..., :3], out=words[..., :3])
    words[..., 3] = np.rint(raw.points[..., 3])
    if not (np.isfinite(words).all() and np.abs(words).max(initial=0) <= 32767):
        return None
    return words.astype(np.int16)


def set_trial_fields(raw: RawC3D, first: int, n_frames: int) -> None:
    """Vicon's ``TRIAL:ACTUAL_START_FIELD``/``ACTUAL_END_FIELD`` set to frames ``first`` to
    ``first + n_frames - 1`` (each number in two unsigned 16-bit words, the low one first).

    A file that has them keeps them in step with its frames; a take whose last frame number
    does not fit the header's 16 bits gets them (and a TRIAL group when it has none).
    """
    last = first + n_frames - 1
    trial = raw.groups.get("TRIAL")
    if trial is None:
        if last <= 65535:
            return
        used = {g.id for g in raw.groups.values()}
        gid = next(i for i in range(1, 128) if i not in used)
        trial = raw.groups["TRIAL"] = Group(gid, "TRIAL", "Trial information")
    for key, value in (("ACTUAL_START_FIELD", first), ("ACTUAL_END_FIELD", last)):
        prm = trial.params.get(key)
        if (prm is None and last > 65535) or (
            prm is not None and prm.type == 2 and prm.dims == (2,)
        ):
            set_param(trial, key, [value & 0xFFFF, value >> 16], description="Frame number")


def _whole_words(values: NDArray[np.float64] | NDArray[np.int64]) -> bool:
    """Whether ``values`` are whole numbers that a signed 16-bit word holds."""
    v = np.asarray(values, dtype=np.float64)
    return bool(np.isfinite(v).all() and (v == np.round(v)).all() and (np.abs(v) <= 32767).all())


def trial_field(groups: dict[str, Group], key: str) -> int | None:
    """``TRIAL:<key>`` as the 32-bit frame number its two unsigned words hold, or None."""
    trial = groups.get("TRIAL")
    prm = trial.params.get(key) if trial is not None else None
    if prm is None or prm.type != 2 or prm.dims != (2,):
        return None
    lo, hi = (int(v) + 65536 if v < 0 else int(v) for v in prm.values[:2])
    return lo | hi << 16


def encode(raw: RawC3D) -> bytearray:
    """Encode ``raw`` as an Intel C3D file, floating point or, when ``raw.is_float`` is False,
    integer (16-bit words at ``raw.header.scale``, as the file it was read from: its measured
    samples are then the same words).

    The header and the POINT counts/pointers are taken from ``raw.header`` / ``raw.points``;
    every parameter in ``raw.groups`` is written (POINT:DATA_START, USED, FRAMES and SCALE are
    set here). Point coordinates and the fourth word are written as given, analog values as
    given (raw, unscaled). Raises ValueError when integer point data does not fit 16 bits
    (:func:`integer_words`).
    """
    ints = None if raw.is_float else integer_words(raw)
    if not raw.is_float and ints is None:
        raise ValueError(f"a coordinate does not fit 16 bits at POINT:SCALE {raw.header.scale:g}")
    # The scale's sign says the storage: negative for floats.
    scale = float(abs(raw.header.scale) if ints is not None else -abs(raw.header.scale))
    n_frames, n_points = raw.points.shape[:2]
    n_ratio, n_channels = raw.analog.shape[1:]
    hdr = raw.header
    point = raw.groups["POINT"]
    set_param(point, "USED", n_points, description="Number of points")
    # POINT:FRAMES is an integer (ezc3d refuses a float one); a longer take says 65535 there and
    # its count in POINT:LONG_FRAMES, its frame numbers in TRIAL (C3D.org's convention).
    set_param(point, "FRAMES", min(n_frames, 65535), description="Number of frames")
    if n_frames > 65535 or "LONG_FRAMES" in point.params:
        set_param(point, "LONG_FRAMES", float(n_frames), description="Number of frames")
    set_trial_fields(raw, hdr.first_frame, n_frames)
    analog_params = raw.groups["ANALOG"].params if "ANALOG" in raw.groups else {}
    for key in ("OFFSET", "GAIN"):
        prm = analog_params.get(key)
        # The standard's are integers; c3d.org's sample13 stores them as floats (0.0, 1.0),
        # which py-c3d misreads and ezc3d refuses. Whole values are written as the integers.
        if prm is not None and prm.type == 4 and _whole_words(prm.values):
            analog_params[key] = replace(prm, type=2, values=prm.values.astype(np.int64))
    set_param(point, "SCALE", scale, description="3D scale factor")
    set_param(point, "RATE", float(hdr.frame_rate), description="3D frame rate")
    # DATA_START depends on the parameter section's size, which it is part of: a placeholder of
    # the same size first, then the real value.
    set_param(point, "DATA_START", 0, description="Data start block")

    def section() -> bytes:
        out = bytearray()
        for g in raw.groups.values():
            out += _encode_group(g)
            for p in g.params.values():
                out += _encode_param(p, g.id)
        out += b"\x00" * 2  # a zero name length ends the section
        return bytes(out)

    params = section()
    n_blocks = (4 + len(params) + BLOCK - 1) // BLOCK
    if n_blocks > 255:
        raise ValueError("parameter section would exceed 255 blocks")
    data_block = 2 + n_blocks
    data_start = data_block if data_block <= 32767 else data_block - 65536
    set_param(point, "DATA_START", data_start, description="Data start block")
    params = section()

    # Header word 10 is the analog samples per frame even without channels: readers check it
    # against ANALOG:RATE / POINT:RATE (py-c3d refused files that said 0 beside a rate).
    ratio_word = n_ratio
    if n_channels == 0 and hdr.ratio_word is not None:
        ratio_word = hdr.ratio_word
    elif n_channels == 0:
        a_rate = raw.groups["ANALOG"].params.get("RATE") if "ANALOG" in raw.groups else None
        value = a_rate.number() if a_rate is not None else None
        ratio_word = 1
        if value is not None and np.isfinite(value) and value >= 0:
            ratio_word = min(round(value / hdr.frame_rate), 65535)
    header = bytearray(hdr.block) if hdr.block is not None else bytearray(BLOCK)
    # Some writers (Kinetics Toolkit) number frames from 0: the count, not the number, matters.
    first = max(0, min(hdr.first_frame, 65535))
    last = first + n_frames - 1
    struct.pack_into(
        "<BBHHHHHfHHf",
        header,
        0,
        2,
        PARAM_MAGIC,
        n_points,
        n_ratio * n_channels,
        first,
        max(0, min(last, 65535)),
        min(hdr.max_gap, 65535),
        scale,
        min(data_block, 65535),
        min(ratio_word, 65535),
        hdr.frame_rate,
    )
    if hdr.event_times:
        n_ev = len(hdr.event_times)
        struct.pack_into("<HH", header, 298, 12345, n_ev)
        struct.pack_into(f"<{n_ev}f", header, 304, *hdr.event_times)
        header[376 : 376 + n_ev] = bytes(hdr.event_display[:n_ev]).ljust(n_ev, b"\x00")
        for i, lab in enumerate(hdr.event_labels[:n_ev]):
            header[396 + 4 * i : 400 + 4 * i] = lab[:4].ljust(4, b" ")
    psec = bytearray(n_blocks * BLOCK)
    psec[:4] = bytes([1, PARAM_MAGIC, n_blocks, PROC_INTEL])
    psec[4 : 4 + len(params)] = params
    # The file is built in one buffer, the frames cast to float32 straight into it: a long
    # take's data section is its size, and each copy of it (in float64 first, then as bytes)
    # was another.
    n_values = n_frames * (4 * n_points + n_ratio * n_channels)
    size = 4 if ints is None else 2
    start = len(header) + len(psec)
    out = bytearray(start + size * n_values + (-size * n_values) % BLOCK)
    out[: len(header)] = header
    out[len(header) : start] = psec
    kind = "<f4" if ints is None else "<i2"
    body = np.frombuffer(out, dtype=kind, count=n_values, offset=start).reshape(n_frames, -1)
    body[:, : 4 * n_points] = (raw.points if ints is None else ints).reshape(n_frames, -1)
    analog = raw.analog.reshape(n_frames, -1)
    # Unsigned analog words were read as 0..65535: the same 16 bits again.
    body[:, 4 * n_points :] = analog if ints is None else np.mod(analog + 32768, 65536) - 32768
    return out
