"""Issue 14: small hostile files end fast, in bounded memory, with one line when refused.

Each file comes from a generator in ``hostile_files.py`` at the size that reproduced the problem
(unless a smaller one shows the same growth). Commands run in child processes whose peak RSS is
measured; timeouts only guard against hangs.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import hostile_files as hf
import measure
import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill.errors import FormatError
from rankfill.limits import BYTES_PER_SAMPLE, format_bytes, motion_bytes
from rankfill.motion import GapTable, find_gaps

#: The bundled gait trial's analog channels, events and force plates stay behind in text formats
#: (rankfill.io.write warns; tests/test_c3d_roundtrip.py checks the warning).
pytestmark = pytest.mark.filterwarnings("ignore:.*holds the points only:UserWarning")

MB = 1024 * 1024


# ------------------------------------------------------------------------ 1. C3D parameter bomb
@pytest.mark.parametrize("which", ["labels", "units"])
def test_c3d_empty_string_bomb_reads_at_once(tmp_path: Path, which: str) -> None:
    kw = {"labels_dims": hf.BOMB_DIMS} if which == "labels" else {"units_dims": hf.BOMB_DIMS}
    path = hf.c3d_file(tmp_path / "bomb.c3d", **kw)
    assert path.stat().st_size <= 2048
    res = measure.cli("info", path, "--json", timeout=60)
    assert res.rc == 0, res.stderr
    assert res.maxrss_mb < 500
    motion = rankfill.read(path)
    assert motion.n_points == 2 and motion.n_frames == 4
    if which == "labels":  # no label bytes at all: the default names
        assert motion.point_names == ["POINT1", "POINT2"]
    else:
        assert motion.point_names == ["LHEE", "RHEE"] and motion.units == "mm"


# ------------------------------------------------------------------------ 2. text files
def test_bvh_siblings_over_the_limit_refused_in_one_line(tmp_path: Path) -> None:
    path = hf.bvh_siblings(tmp_path / "siblings.bvh")  # 10 000 joints x 10 000 frames
    assert path.stat().st_size < 400_000
    res = measure.cli("info", path, timeout=60, env={"RANKFILL_MAX_MB": "500"})
    assert res.rc == 2
    line = measure.one_line_error(res)
    assert "siblings.bvh" in line and "10,000 frames x 10,001 points" in line
    assert format_bytes(motion_bytes(10_000, 10_001)) in line and "500.0 MiB" in line
    assert res.maxrss_mb < 500


def _assert_linear(peak: int, frames: int, points: int, factor: float = 3.0) -> None:
    """Peak traced memory within ``factor`` times the motion itself (plus 8 MB of text).

    The floor is about 2.6x: the reader's array, plus ``Motion``'s own float64 copy and its
    missing-sample masks. Before issue 14 these readers peaked at 3.7x (TRC) to 5x (BVH, AMC).
    """
    held = frames * points * BYTES_PER_SAMPLE
    assert peak < factor * held + 8 * MB, (peak / MB, held / MB)


def test_bvh_siblings_read_in_memory_linear_in_the_motion(tmp_path: Path) -> None:
    path = hf.bvh_siblings(tmp_path / "siblings.bvh", n_joints=1500, n_frames=1500)
    peak, frames, points = measure.read_peak(path)
    assert (frames, points) == (1500, 1501)
    _assert_linear(peak, frames, points)


def test_bvh_siblings_positions_match_offsets(tmp_path: Path) -> None:
    """Every channel-less child sits at the root turned by the root's rotation (Z X Y)."""
    path = hf.bvh_siblings(tmp_path / "s.bvh", n_joints=3, n_frames=2)
    m = rankfill.read(path, units="cm")
    z, x, y = np.deg2rad([0.0, 1.0, 2.0])
    rz = np.array([[np.cos(z), -np.sin(z), 0], [np.sin(z), np.cos(z), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(x), -np.sin(x)], [0, np.sin(x), np.cos(x)]])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    expected = rz @ rx @ ry @ np.array([1.0, 0, 0])
    np.testing.assert_allclose(m.positions[:, 1:], np.broadcast_to(expected, (2, 3, 3)))
    np.testing.assert_allclose(m.positions[:, 0], 0.0)


def test_bvh_many_end_sites_renamed_in_linear_time(tmp_path: Path) -> None:
    path = hf.bvh_end_sites(tmp_path / "ends.bvh")  # 20 000 End Sites of one joint
    res = measure.cli("info", path, "--json", timeout=60)
    assert res.rc == 0, res.stderr[-500:]
    m = rankfill.read(path, units="cm")
    assert m.point_names[:3] == ["r", "r_end", "r_end2"] and m.point_names[-1] == "r_end20000"
    assert len(set(m.point_names)) == m.n_points == 20_001


def test_trc_short_rows_over_the_limit_refused(tmp_path: Path) -> None:
    path = hf.trc_short_rows(tmp_path / "short.trc")  # 2000 markers, 20 000 rows
    assert path.stat().st_size < 300_000
    res = measure.cli("info", path, timeout=60, env={"RANKFILL_MAX_MB": "200"})
    assert res.rc == 2
    line = measure.one_line_error(res)
    assert "20,000 frames x 2,000 points" in line
    assert format_bytes(motion_bytes(20_000, 2000)) in line
    assert res.maxrss_mb < 500


def test_trc_short_rows_read_in_memory_linear_in_the_motion(tmp_path: Path) -> None:
    path = hf.trc_short_rows(tmp_path / "short.trc", n_markers=400, n_rows=5000)
    peak, frames, points = measure.read_peak(path)
    assert (frames, points) == (5000, 400)
    _assert_linear(peak, frames, points)
    m = rankfill.read(path)
    assert m.missing.all()


def test_asf_amc_many_bones_read_in_memory_linear_in_the_motion(tmp_path: Path) -> None:
    amc = hf.asf_amc_many_bones(tmp_path, n_bones=1000, n_frames=1000)
    peak, frames, points = measure.read_peak(amc)
    assert (frames, points) == (1000, 1001)
    _assert_linear(peak, frames, points)


def test_long_amc_values_held_as_floats(tmp_path: Path) -> None:
    amc = hf.amc_repeated(tmp_path)  # 6320 frames, 4.9 MB
    size = amc.stat().st_size
    peak, frames, points = measure.read_peak(amc)
    assert (frames, points) == (6320, 31)
    # The text and its lines take about 5x the file; token strings added 7x more (71 MB here).
    assert peak < 6 * size + 3 * frames * points * BYTES_PER_SAMPLE, peak / MB
    np.testing.assert_allclose(
        rankfill.read(amc).positions[316:632], rankfill.read(rankfill.data.CMU_07_01_AMC).positions
    )


def test_asf_amc_many_bones_over_the_limit_refused(tmp_path: Path) -> None:
    amc = hf.asf_amc_many_bones(tmp_path)  # 5000 bones, 5000 frames
    res = measure.cli("info", amc, timeout=60, env={"RANKFILL_MAX_MB": "300"})
    assert res.rc == 2
    line = measure.one_line_error(res)
    assert "5,000 frames x 5,001 points" in line
    assert res.maxrss_mb < 500


def test_asf_amc_bones_without_dofs_follow_the_root(tmp_path: Path) -> None:
    """FK reference: a DOF-less bone of direction x hanging from a root turned about X only
    (rx = frame % 90 degrees) stays on the x axis at its length, whatever the frame."""
    amc = hf.asf_amc_many_bones(tmp_path, n_bones=2, n_frames=3)
    m = rankfill.read(amc, units="asf")
    length = 0.45  # 1 file unit at ASF length 1.0, in CMU ASF units (length 0.45)
    np.testing.assert_allclose(m.positions[:, 1:, 0], length, rtol=1e-12)
    np.testing.assert_allclose(m.positions[:, 1:, 1:], 0.0, atol=1e-12)


def test_amc_huge_frame_number_is_a_format_error_with_a_line(tmp_path: Path) -> None:
    amc = hf.asf_amc_many_bones(tmp_path, n_bones=1, n_frames=1)
    amc.write_text(":FULLY-SPECIFIED\n:DEGREES\n1" + "0" * 30 + "\nroot 0 0 0 0 0 0\n")
    with pytest.raises(FormatError) as info:
        rankfill.read(amc)
    assert info.value.line == 3 and "too large" in str(info.value)


# ------------------------------------------------------------------------ 3. NPZ bombs
def test_npz_positions_bomb_refused_before_inflating(tmp_path: Path) -> None:
    path = hf.npz_positions_bomb(tmp_path / "bomb.npz", n_frames=400_000)  # 586 MB of zeros
    assert path.stat().st_size < 5 * MB
    res = measure.cli("info", path, timeout=60, env={"RANKFILL_MAX_MB": "100"})
    assert res.rc == 2
    line = measure.one_line_error(res)
    assert "400,000 frames x 64 points" in line
    assert res.maxrss_mb < 200  # inflating it would take 586 MB


def test_npz_unknown_huge_key_never_inflated(tmp_path: Path) -> None:
    path = hf.npz_unknown_key_bomb(tmp_path / "extra.npz", n_bytes=768 * MB)
    res = measure.cli("info", path, "--json", timeout=60)
    assert res.rc == 0, res.stderr[-500:]
    assert res.maxrss_mb < 250  # the unknown key is 768 MB once inflated
    assert rankfill.read(path).n_frames == 10


def test_npz_duplicate_entries_refused(tmp_path: Path) -> None:
    path = hf.npz_duplicate_entries(tmp_path / "dup.npz")
    with pytest.raises(FormatError, match=r"'positions\.npy' twice"):
        rankfill.read(path)


def test_npz_valid_file_still_reads(tmp_path: Path) -> None:
    motion = rankfill.read(rankfill.data.SAMPLE_C3D)
    rankfill.write(motion, tmp_path / "ok.npz")
    back = rankfill.read(tmp_path / "ok.npz")
    np.testing.assert_array_equal(back.positions, motion.positions)
    assert back.point_names == motion.point_names


# ------------------------------------------------------------------------ 11. many points
def test_info_on_40000_points(tmp_path: Path) -> None:
    # Points x gaps took 35 s at 20 000 points; at twice that, four times as long.
    path = hf.csv_many_points(tmp_path / "wide.csv", n_points=40_000)
    res = measure.cli("info", path, "--json", timeout=60)
    assert res.rc == 0, res.stderr[-500:]
    assert res.maxrss_mb < 500
    assert len(json.loads(res.stdout)["points"]) == 40_000
    # The table lists the first points with gaps and says how many more there are.
    res = measure.cli("info", path, timeout=60)
    assert res.rc == 0, res.stderr[-500:]
    assert "39800 more" in res.stdout and "40000 of 40000 points have gaps" in res.stdout


def test_per_point_matches_its_definition() -> None:
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(50, 7, 3))
    pos[rng.random((50, 7)) < 0.2] = np.nan
    pos[:, 5] = np.nan
    m = rankfill.Motion(pos, [f"p{i}" for i in range(7)], 50.0)
    table = GapTable.of(m)
    for p, row in enumerate(table.per_point()):
        runs = find_gaps(np.isnan(pos[:, p, 0]))
        lengths = [b - a for a, b in runs]
        assert row["n_gaps"] == len(runs)
        assert row["missing_frames"] == int(np.isnan(pos[:, p, 0]).sum())
        assert row["longest_gap_frames"] == max(lengths, default=0)
        assert row["longest_gap_seconds"] == max(lengths, default=0) / 50.0
        assert row["never_observed"] == (p == 5)


# ------------------------------------------------------------------------ low: special files
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_and_device_inputs_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.c3d"
    os.mkfifo(fifo)
    for target in (fifo, Path("/dev/zero")):
        res = measure.cli("info", target, timeout=30)
        assert res.rc == 2, res.stderr
        line = measure.one_line_error(res)
        assert str(target) in line and "not a motion file" in line


def test_memory_error_is_one_line_and_exit_2() -> None:
    import typer

    from rankfill.cli.common import handle_errors

    app = typer.Typer()

    @app.command()
    @handle_errors
    def boom(file: str) -> None:
        raise MemoryError

    res = CliRunner().invoke(app, ["take.c3d"])
    assert res.exit_code == 2
    assert "out of memory" in res.output and "Traceback" not in res.output
    # It names the input, and does not send the user to lower a limit that bounds the input.
    assert (
        res.output.startswith("error: take.c3d: out of memory")
        and "limits the motion" in res.output
    )


# ------------------------------------------------------------------ low: outputs and signals
def test_folder_as_output_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "out.csv").mkdir()
    res = measure.cli("fill", rankfill.data.SAMPLE_C3D, "-o", tmp_path / "out.csv", "-m", "pchip")
    assert res.rc == 2
    assert "out.csv" in measure.one_line_error(res)
    assert not list(tmp_path.glob(".*.part"))


def test_root_max_memory_option(tmp_path: Path) -> None:
    path = hf.bvh_siblings(tmp_path / "s.bvh", n_joints=500, n_frames=500)  # 6 MB motion
    assert measure.cli("info", path).rc == 0
    res = measure.cli("--max-memory", "2", "info", path)
    assert res.rc == 2
    assert "over the limit of 2.0 MiB" in measure.one_line_error(res)


def test_sigterm_mid_write_leaves_no_temporary_file(tmp_path: Path) -> None:
    import signal
    import subprocess
    import time

    rng = np.random.default_rng(0)
    pos = rng.normal(size=(60_000, 40, 3))
    pos[100:110, 3] = np.nan
    rankfill.write(rankfill.Motion(pos, [f"p{i}" for i in range(40)], 100.0), tmp_path / "in.npz")
    out = tmp_path / "out.csv"
    proc = subprocess.Popen(
        [measure.RANKFILL, "fill", str(tmp_path / "in.npz"), "-o", str(out), "-m", "linear"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        end = time.monotonic() + 60
        while not list(tmp_path.glob(".out.csv.*.part")) and time.monotonic() < end:
            if proc.poll() is not None:
                pytest.skip("the fill ended before a temporary file could be seen")
            time.sleep(0.001)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    if proc.returncode == 0:
        pytest.skip("the write finished before the signal arrived")
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    assert not list(tmp_path.glob(".*.part"))
    if out.exists():
        # The signal came between the rename and the exit: the output is then whole.
        assert rankfill.read(out).n_frames == pos.shape[0]
