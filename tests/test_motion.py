"""The Motion model, its matrix layout, gap statistics and atomic writes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import rankfill
from rankfill.errors import InputError, OutputError
from rankfill.io.atomic import atomic_path
from rankfill.motion import GapTable, Motion, Skeleton, find_gaps


def _motion(n_frames: int = 5, n_points: int = 2) -> Motion:
    pos = np.arange(n_frames * n_points * 3, dtype=float).reshape(n_frames, n_points, 3)
    return Motion(pos, [f"p{i}" for i in range(n_points)], 100.0)


def test_matrix_layout_is_the_papers() -> None:
    m = _motion(4, 2)
    mat = m.to_matrix()
    assert mat.shape == (6, 4)
    # rows x1, y1, z1, x2, y2, z2; one column per frame
    np.testing.assert_array_equal(mat[0], m.positions[:, 0, 0])
    np.testing.assert_array_equal(mat[2], m.positions[:, 0, 2])
    np.testing.assert_array_equal(mat[3], m.positions[:, 1, 0])
    np.testing.assert_array_equal(mat[:, 2], m.positions[2].reshape(-1))


@settings(max_examples=40, deadline=None)
@given(
    arrays(
        np.float64,
        st.tuples(st.integers(1, 6), st.integers(1, 5), st.just(3)),
        elements=st.floats(-1e6, 1e6) | st.just(np.nan),
    )
)
def test_matrix_round_trip(pos: np.ndarray) -> None:
    m = Motion(pos, [str(i) for i in range(pos.shape[1])], 120.0)
    back = Motion.from_matrix(m.to_matrix(), like=m)
    np.testing.assert_array_equal(back.positions, m.positions)
    assert back.point_names == m.point_names
    np.testing.assert_array_equal(back.missing, np.isnan(pos).any(axis=2))


def test_partial_nan_sample_is_missing_as_a_whole() -> None:
    pos = np.zeros((3, 1, 3))
    pos[1, 0, 2] = np.nan
    m = Motion(pos, ["a"], 50.0)
    assert m.missing.tolist() == [[False], [True], [False]]
    assert np.isnan(m.positions[1, 0]).all()
    assert not m.filled.any()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"positions": np.zeros((3, 2))},
        {"point_names": ["only-one"]},
        {"frame_rate": 0.0},
        {"frame_rate": float("nan")},
        {"units": "furlong"},
        {"positions": np.full((2, 2, 3), np.inf)},
        {"skeleton": Skeleton([(0, 5)])},
    ],
)
def test_bad_construction_raises_input_error(kwargs: dict) -> None:
    args = {"positions": np.zeros((2, 2, 3)), "point_names": ["a", "b"], "frame_rate": 100.0}
    args.update(kwargs)
    with pytest.raises(InputError):
        Motion(**args)


def test_units_conversion_scales_positions_and_skeleton() -> None:
    m = Motion(
        np.ones((2, 2, 3)), ["a", "b"], 100.0, units="m", skeleton=Skeleton([(0, 1)], lengths=[0.5])
    )
    mm = m.to_units("mm")
    np.testing.assert_allclose(mm.positions, 1000.0)
    assert mm.skeleton is not None and mm.skeleton.lengths == [500.0]
    asf = rankfill.Motion(np.ones((1, 1, 3)), ["r"], 120.0, units="asf").to_units("mm")
    np.testing.assert_allclose(asf.positions, 56.444444, rtol=1e-6)


def test_find_gaps_and_gap_table() -> None:
    assert find_gaps(np.array([0, 1, 1, 0, 1], dtype=bool)) == [(1, 3), (4, 5)]
    assert find_gaps(np.zeros(0, dtype=bool)) == []
    pos = np.zeros((10, 2, 3))
    pos[2:5, 0] = np.nan
    pos[:, 1] = np.nan
    rows = GapTable.of(Motion(pos, ["a", "b"], 10.0)).per_point()
    assert rows[0]["n_gaps"] == 1 and rows[0]["longest_gap_frames"] == 3
    assert rows[0]["longest_gap_seconds"] == pytest.approx(0.3)
    assert rows[1]["never_observed"] and not rows[0]["never_observed"]


def test_atomic_path_keeps_old_output_on_failure(tmp_path) -> None:
    out = tmp_path / "out.txt"
    out.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(out) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    with atomic_path(out) as tmp:
        tmp.write_text("new")
    assert out.read_text() == "new"


def test_atomic_path_refuses_to_overwrite_an_input(tmp_path) -> None:
    src = tmp_path / "in.c3d"
    src.write_bytes(b"data")
    with pytest.raises(OutputError), atomic_path(tmp_path / "." / "in.c3d", protect=[src]):
        pass
    assert src.read_bytes() == b"data"


def test_read_reports_missing_and_unsupported_files(tmp_path) -> None:
    with pytest.raises(rankfill.RankfillError, match="no such file"):
        rankfill.read(tmp_path / "nothing.c3d")
    odd = tmp_path / "take.xyz"
    odd.write_text("1 2 3")
    with pytest.raises(rankfill.FormatError, match="cannot read"):
        rankfill.read(odd)


def test_an_interrupt_while_a_temporary_file_is_made_comes_once_it_is_covered(
    tmp_path, monkeypatch
) -> None:
    """A SIGTERM that arrives between creating a temporary file and the block that removes it
    (here: raised from inside ``os.open``) is handed to its handler only after: the write
    probe's file is gone, and ``atomic_path``'s is removed by its own cleanup."""
    import os
    import signal

    from rankfill.io import atomic

    class Stop(BaseException):
        pass

    def handler(signum, frame):
        raise Stop

    real_open = os.open

    def open_then_signal(*args, **kwargs):
        fd = real_open(*args, **kwargs)
        signal.raise_signal(signal.SIGTERM)
        return fd

    old = signal.signal(signal.SIGTERM, handler)
    try:
        monkeypatch.setattr(atomic.os, "open", open_then_signal)
        with pytest.raises(Stop):
            atomic.probe_writable(tmp_path / "out.csv")
        assert list(tmp_path.iterdir()) == []
        with pytest.raises(Stop), atomic_path(tmp_path / "out.csv") as tmp:
            tmp.write_text("never reached")
        assert list(tmp_path.iterdir()) == []
    finally:
        signal.signal(signal.SIGTERM, old)
    assert signal.getsignal(signal.SIGTERM) is old


@pytest.mark.parametrize(
    "bad",
    [
        {"frame_rate": "fast"},
        {"frame_rate": None},
        {"units": None},
        {"skeleton": [(0, 1)]},
        {"point_names": "ab"},
        {"first_frame": 1.7},
        {"positions": np.zeros((4, 2, 3)) + 1j},
    ],
)
def test_motion_refuses_values_of_the_wrong_kind(bad: dict[str, object]) -> None:
    args: dict[str, object] = {
        "positions": np.zeros((4, 2, 3)),
        "point_names": ["a", "b"],
        "frame_rate": 100.0,
    }
    args.update(bad)
    with pytest.raises(InputError):
        Motion(**args)  # type: ignore[arg-type]
