"""rankfill's .npz format: lossless round trips and validation of every array."""

from __future__ import annotations

import io
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import rankfill
from rankfill.errors import FormatError, InputError
from rankfill.io import npz
from rankfill.io.csv import TimeBase
from rankfill.limits import MAX_COORDINATE
from rankfill.motion import Motion, Skeleton

#: The bundled gait trial's analog channels, events and force plates stay behind in text formats
#: (rankfill.io.write warns; tests/test_c3d_roundtrip.py checks the warning).
pytestmark = pytest.mark.filterwarnings("ignore:.*holds the points only:UserWarning")


@st.composite
def motions(draw: st.DrawFn) -> Motion:
    n_frames = draw(st.integers(0, 6))
    n_points = draw(st.integers(0, 5))
    # Any coordinate a Motion holds (rankfill.limits.MAX_COORDINATE), to the last digit.
    values = st.floats(-MAX_COORDINATE, MAX_COORDINATE, width=64) | st.just(math.nan)
    pos = draw(arrays(np.float64, (n_frames, n_points, 3), elements=values))
    filled = draw(arrays(np.bool_, (n_frames, n_points)))
    name = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=6).filter(
        lambda s: s.strip() != "" and "\x00" not in s
    )
    names = draw(st.lists(name, min_size=n_points, max_size=n_points, unique=True))
    skeleton = None
    if n_points >= 2 and draw(st.booleans()):
        pair = st.tuples(st.integers(0, n_points - 1), st.integers(0, n_points - 1)).filter(
            lambda e: e[0] != e[1]
        )
        edges = draw(st.lists(pair, max_size=6))
        lengths = draw(
            st.none() | st.lists(st.floats(0, 1e4), min_size=len(edges), max_size=len(edges))
        )
        skeleton = Skeleton(edges, lengths, draw(st.text(max_size=5)))
    units = draw(st.sampled_from(["mm", "cm", "m", "in", "asf"]))
    source = draw(st.none() | st.builds(TimeBase, st.integers(-5, 10**6), st.floats(-1e6, 1e6)))
    return Motion(
        pos, names, draw(st.floats(1e-3, 1e6)), units, skeleton, filled=filled, source=source
    )


@settings(max_examples=60, deadline=2000)
@given(motion=motions(), compress=st.booleans())
def test_round_trip_keeps_everything(
    tmp_path_factory: pytest.TempPathFactory, motion: Motion, compress: bool
) -> None:
    # A name without the .npz extension: NumPy must not append one.
    path = tmp_path_factory.mktemp("npz") / ".out.npz.abc123.part"
    npz.write(motion, path, compress=compress)
    assert path.exists()
    back = npz.read(path)
    np.testing.assert_array_equal(back.positions, motion.positions)
    np.testing.assert_array_equal(back.filled, motion.filled)
    assert back.point_names == motion.point_names
    assert back.frame_rate == motion.frame_rate
    assert back.units == motion.units
    assert back.skeleton == motion.skeleton
    assert back.source == motion.source


def test_through_rankfill_read_and_write(tmp_path: Path) -> None:
    m = rankfill.data.load_cmu_07_01()
    out = rankfill.write(m, tmp_path / "cmu.npz")
    back = rankfill.read(out)
    assert back.skeleton == m.skeleton and back.units == "asf"
    np.testing.assert_array_equal(back.positions, m.positions)


def test_real_gappy_c3d_keeps_its_filled_mask(tmp_path: Path) -> None:
    src = rankfill.data.load_sample_c3d()
    back = rankfill.read(rankfill.write(src, tmp_path / "s.npz"))
    np.testing.assert_array_equal(back.positions, src.positions)
    np.testing.assert_array_equal(back.filled, src.filled)


def _good() -> dict[str, Any]:
    return {
        "positions": np.zeros((4, 2, 3)),
        "point_names": np.array(["a", "b"]),
        "frame_rate": np.array(100.0),
        "units": np.array("mm"),
        "filled": np.zeros((4, 2), dtype=bool),
        "skeleton_edges": np.array([[0, 1]]),
        "skeleton_lengths": np.array([1.5]),
        "skeleton_name": np.array("s"),
    }


def _save(tmp_path: Path, **changes: Any) -> Path:
    arrays = _good()
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    path = tmp_path / "t.npz"
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def test_hand_built_file_reads(tmp_path: Path) -> None:
    m = npz.read(_save(tmp_path, filled=None, skeleton_name=None))
    assert m.skeleton == Skeleton([(0, 1)], [1.5], "")
    assert not m.filled.any()
    # Integer positions and float32 rates are fine; unknown keys are ignored.
    m = npz.read(
        _save(tmp_path, positions=np.ones((1, 2, 3), dtype=np.int16), filled=None, extra=[1])
    )
    assert m.positions.dtype == np.float64 and m.frame_rate == 100.0


BAD = [
    ({"positions": None}, "missing array(s) positions"),
    ({"units": None, "frame_rate": None}, "frame_rate, units"),
    ({"positions": np.zeros((4, 2))}, "shape (frames, points, 3)"),
    ({"positions": np.zeros((4, 2, 3), dtype=complex)}, "must be numbers"),
    ({"positions": np.zeros((4, 2, 3), dtype=bool)}, "must be numbers"),
    ({"positions": np.full((4, 2, 3), np.inf)}, "infinite"),
    ({"point_names": np.array(["a"])}, "must be 2 strings"),
    ({"point_names": np.array([b"a", b"b"])}, "dtype |S1"),
    ({"point_names": np.array([["a", "b"]])}, "must be 2 strings"),
    ({"point_names": np.array(["a", "a"])}, "twice"),
    ({"point_names": np.array(["a", " "])}, "empty name"),
    ({"frame_rate": np.array(-1.0)}, "positive"),
    ({"frame_rate": np.array(np.nan)}, "positive"),
    ({"frame_rate": np.array([1.0, 2.0])}, "single value"),
    ({"frame_rate": np.array("fast")}, "single value"),
    ({"units": np.array("parsec")}, "unknown length unit"),
    ({"units": np.array(3)}, "single value"),
    ({"filled": np.zeros((4, 2))}, "filled must be bool"),
    ({"filled": np.zeros((4, 3), dtype=bool)}, "filled must be bool"),
    ({"skeleton_edges": np.array([[0, 2]])}, "invalid for 2 points"),
    ({"skeleton_edges": np.array([[1, 1]])}, "invalid"),
    ({"skeleton_edges": np.array([[-1, 0]])}, "invalid"),
    ({"skeleton_edges": np.array([0, 1])}, "shape (E, 2)"),
    ({"skeleton_edges": np.array([[0.0, 1.0]])}, "must be integers"),
    ({"skeleton_edges": None}, "without skeleton_edges"),
    ({"skeleton_lengths": np.array([1.0, 2.0])}, "must be 1 numbers"),
    ({"skeleton_lengths": np.array([np.nan])}, "finite"),
    ({"skeleton_name": np.array(["a", "b"])}, "single value"),
    ({"format_version": np.array(99)}, "newer"),
    ({"format_version": np.array(1.5)}, "single value"),
    ({"first_frame": np.array(1.5)}, "single value"),
    ({"start_time": np.array(np.inf)}, "not finite"),
    ({"positions": np.array([None, 1], dtype=object)}, "pickle"),
]


@pytest.mark.parametrize(("changes", "fragment"), BAD)
def test_bad_arrays_are_named(tmp_path: Path, changes: dict[str, Any], fragment: str) -> None:
    path = _save(tmp_path, **changes)
    with pytest.raises(FormatError) as info:
        npz.read(path)
    assert fragment in info.value.message
    assert info.value.path == path


def test_not_a_zip_empty_and_damaged_files(tmp_path: Path) -> None:
    path = tmp_path / "x.npz"
    path.write_bytes(b"")
    with pytest.raises(FormatError, match="empty"):
        npz.read(path)
    path.write_bytes(b"\x93NUMPY\x01\x00 not an archive")
    with pytest.raises(FormatError, match=r"not an \.npz"):
        npz.read(path)
    good = _save(tmp_path)
    data = good.read_bytes()
    for cut in (10, len(data) // 2, len(data) - 30):
        path.write_bytes(data[:cut])
        with pytest.raises(FormatError):
            npz.read(path)
    # Flip bytes inside the first member's data: a CRC or header error, never a crash.
    corrupt = bytearray(data)
    for k in range(60, 140):
        corrupt[k] ^= 0xFF
    path.write_bytes(bytes(corrupt))
    with pytest.raises(FormatError):
        npz.read(path)


def test_a_zip_that_is_not_numpy(tmp_path: Path) -> None:
    path = tmp_path / "z.npz"
    with zipfile.ZipFile(path, "w") as zf:
        for key, value in _good().items():
            if key == "positions":
                continue
            buf = io.BytesIO()
            np.save(buf, value)
            zf.writestr(f"{key}.npy", buf.getvalue())
        zf.writestr("positions.npy", b"definitely not npy")
    # Every member's .npy header is read before any data (issue 14: sizes are checked first).
    with pytest.raises(FormatError, match=r"positions: not a \.npy array"):
        npz.read(path)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("positions.npy", b"\x93NUMPY\x01\x00\x10\x00{'descr': '<f8'}    ")
    with pytest.raises(FormatError, match=r"positions: not a \.npy array"):
        npz.read(path)


def test_unwritable_names(tmp_path: Path) -> None:
    for names in (["a", "a"], ["a", ""], ["a", "b\x00"]):
        with pytest.raises(InputError):
            npz.write(Motion(np.zeros((1, 2, 3)), names, 1.0), tmp_path / "x.npz")


def test_names_that_contradict_positions_are_refused_before_inflating(tmp_path: Path) -> None:
    # Fuzzing: a 30 kB archive of zeros declaring 20 000 x 60 positions beside 6 names was
    # inflated (and copied) in full before the names were found wrong.
    import tracemalloc

    path = tmp_path / "bomb.npz"
    positions = np.zeros((20_000, 60, 3))
    np.savez_compressed(
        path,
        positions=positions,
        point_names=np.array([f"p{i}" for i in range(6)]),
        frame_rate=np.array(100.0),
        units=np.array("mm"),
    )
    assert path.stat().st_size < positions.nbytes // 100
    tracemalloc.start()
    try:
        with pytest.raises(FormatError, match="point_names must be 60 strings") as info:
            npz.read(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert info.value.path == path
    assert peak < positions.nbytes // 10
