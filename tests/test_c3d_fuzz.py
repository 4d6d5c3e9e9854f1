"""Byte-mutation fuzzing of the C3D reader: only FormatError escapes, or a valid Motion."""

from __future__ import annotations

import struct
import tempfile
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rankfill.data import SAMPLE_C3D
from rankfill.errors import FormatError, OutputError
from rankfill.io import c3d
from rankfill.motion import Motion

GOOD = SAMPLE_C3D.read_bytes()
#: Header + parameter section of the sample (data starts at block 13): where lies do harm.
META = 12 * 512
_DIR = Path(tempfile.mkdtemp(prefix="rankfill-c3d-fuzz-"))

_SETTINGS = settings(
    max_examples=60,
    deadline=2000,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)


def _check(data: bytes, name: str) -> None:
    path = _DIR / name
    path.write_bytes(data)
    try:
        with warnings.catch_warnings():
            # A lying count or scale may be read with a warning naming the file: also allowed.
            warnings.simplefilter("ignore", UserWarning)
            m = c3d.read(path)
    except FormatError as err:
        assert err.path == path
        return
    assert isinstance(m, Motion) and m.n_frames > 0 and m.n_points > 0
    assert not np.isinf(m.positions).any()
    # Whatever read must also write and read back.
    out = _DIR / f"out-{name}"
    try:
        c3d.write(m, out)
    except OutputError:
        return
    back = c3d.read(out)
    assert back.n_frames == m.n_frames and back.n_points == m.n_points


@_SETTINGS
@given(st.integers(0, len(GOOD)))
def test_truncated(cut: int) -> None:
    _check(GOOD[:cut], "cut.c3d")


@_SETTINGS
@given(
    st.lists(st.tuples(st.integers(0, META - 1), st.integers(0, 255)), min_size=1, max_size=12),
    st.lists(st.tuples(st.integers(0, len(GOOD) - 1), st.integers(0, 255)), max_size=4),
)
def test_mutated_bytes(meta: list[tuple[int, int]], anywhere: list[tuple[int, int]]) -> None:
    data = bytearray(GOOD)
    for i, v in meta + anywhere:
        data[i] = v
    _check(bytes(data), "mut.c3d")


@_SETTINGS
@given(st.sampled_from([2, 3, 4, 6, 8, 16, 18]), st.integers(0, 65535))
def test_lying_header_word(offset: int, value: int) -> None:
    # Point count, analog count, first/last frame, data start, analog ratio.
    data = bytearray(GOOD)
    struct.pack_into("<H", data, offset, value)
    _check(bytes(data), "lie.c3d")


@_SETTINGS
@given(st.binary(min_size=0, max_size=3000), st.booleans())
def test_garbage(blob: bytes, magic: bool) -> None:
    data = bytearray(blob)
    if magic and len(data) > 1:
        data[0], data[1] = 2, 0x50
    _check(bytes(data), "garbage.c3d")


def test_a_header_frame_range_that_lies_low_loses_no_frame(tmp_path: Path) -> None:
    # 15 frames of 2 points (less than a block of data): a header saying frames 1-10 used to
    # read 10 frames silently; POINT:FRAMES and the data section say 15.
    rng = np.random.default_rng(0)
    m = Motion(rng.normal(500.0, 50.0, (15, 2, 3)), ["A", "B"], 100.0, "mm")
    good = tmp_path / "good.c3d"
    c3d.write(m, good)
    data = bytearray(good.read_bytes())
    first = struct.unpack_from("<H", data, 6)[0]
    struct.pack_into("<H", data, 8, first + 9)  # header's last frame
    lying = tmp_path / "lying.c3d"
    lying.write_bytes(bytes(data))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        back = c3d.read(lying)
    assert back.n_frames == 15
    np.testing.assert_allclose(back.positions, m.positions, rtol=1e-6)
    assert any("POINT:FRAMES" in str(w.message) for w in caught)
    # A valid file is read as it is, with no such warning.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert c3d.read(good).n_frames == 15
    assert not caught
