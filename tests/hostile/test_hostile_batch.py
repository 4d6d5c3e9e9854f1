"""Issue 14 (items 6-10, 12 and the batch part of the low ones) and issue 11's batch items: a
batch matches what it should, redoes what changed, writes only inside -o, leaves other writers'
temporary files alone and accepts no one else's work."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import hostile_files as hf
import measure
import numpy as np
import psutil
import pytest

import rankfill
from rankfill import data
from rankfill.batch import REPORT_NAME, plan, sidecar_path
from rankfill.errors import InputError
from rankfill.io import atomic


def _take(folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    dst = folder / name
    shutil.copyfile(data.SAMPLE_C3D, dst)
    return dst


def _status(rep: rankfill.BatchReport) -> dict[str, str]:
    return {Path(r.input).name: r.status for r in rep.files}


# ------------------------------------------------------------------ matching (issue 11, 14.7)
def test_extension_matches_in_any_case(tmp_path: Path) -> None:
    _take(tmp_path / "in" / "a", "low.c3d")
    _take(tmp_path / "in" / "b", "UP.C3D")
    _take(tmp_path / "in", "Mixed.C3d")
    pairs, _ = plan([str(tmp_path / "in" / "**" / "*.c3d")], tmp_path / "out")
    assert sorted(s.name for s, _ in pairs) == ["Mixed.C3d", "UP.C3D", "low.c3d"]
    assert {d.relative_to(tmp_path / "out").as_posix() for _, d in pairs} == {
        "a/low.c3d",
        "b/UP.C3D",
        "Mixed.C3d",
    }


def test_double_star_never_follows_folder_links(tmp_path: Path) -> None:
    root = tmp_path / "in"
    deep = root / "a" / "b"
    _take(deep, "t.c3d")
    # Two links back up the tree: following them multiplies the paths by 2 per level.
    (deep / "up1").symlink_to("..", target_is_directory=True)
    (deep / "up2").symlink_to("../..", target_is_directory=True)
    (root / "a" / "loop").symlink_to("..", target_is_directory=True)
    t0 = time.monotonic()
    pairs, _ = plan([str(root / "**" / "*.c3d")], tmp_path / "out")
    assert time.monotonic() - t0 < 10
    assert [s for s, _ in pairs] == [deep / "t.c3d"]


def test_literal_path_with_bracket_is_not_a_pattern(tmp_path: Path) -> None:
    src = _take(tmp_path / "in", "take[1].c3d")
    _take(tmp_path / "in", "take1.c3d")  # what "take[1].c3d" would match as a pattern
    pairs, _ = plan([str(src)], tmp_path / "out")
    assert pairs == [(src, tmp_path / "out" / "take[1].c3d")]


def test_special_entries_are_reported_not_ignored(tmp_path: Path) -> None:
    root = tmp_path / "in"
    _take(root, "good.c3d")
    (root / "folder.c3d").mkdir()
    (root / "dangling.c3d").symlink_to(root / "nowhere.c3d")
    os.mkfifo(root / "pipe.c3d")
    rep = rankfill.batch(str(root / "*.c3d"), tmp_path / "out", method="pchip", workers=1)
    status = _status(rep)
    assert status == {
        "good.c3d": "done",
        "folder.c3d": "failed",
        "dangling.c3d": "failed",
        "pipe.c3d": "failed",
    }
    errors = dict((Path(f).name, e) for f, e in rep.failed)
    assert "is a folder" in errors["folder.c3d"]
    assert "no such file" in errors["dangling.c3d"]
    assert "FIFO" in errors["pipe.c3d"]


# ------------------------------------------------------------------ 14.8: nothing outside -o
def test_dotdot_pattern_writes_only_inside_the_output_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for sess in ("sess1", "sess2"):
        (tmp_path / "in" / sess).mkdir(parents=True)
    victim = tmp_path / "victim"
    victim.mkdir()
    shutil.copyfile(data.CMU_07_ASF, victim / "07.asf")
    shutil.copyfile(data.CMU_07_01_AMC, victim / "07_01.amc")
    (victim / "07_01.npz").write_bytes(b"precious")
    before = {p: p.read_bytes() for p in victim.iterdir()}
    rep = rankfill.batch("in/*/../../victim/*.amc", "out7", method="pchip", workers=1)
    assert {p: p.read_bytes() for p in victim.iterdir()} == before
    written = [p for p in tmp_path.rglob("*") if p.is_file() and p not in before]
    assert all(p.is_relative_to(tmp_path / "out7") for p in written), written
    assert rep.done and (tmp_path / "out7" / "07_01.amc").is_file()
    assert (tmp_path / "out7" / "07.asf").read_bytes() == data.CMU_07_ASF.read_bytes()


def test_a_link_inside_the_output_folder_cannot_lead_outside(tmp_path: Path) -> None:
    _take(tmp_path / "in" / "sub", "t.c3d")
    out = tmp_path / "out"
    out.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "sub").symlink_to(elsewhere, target_is_directory=True)
    rep = rankfill.batch(str(tmp_path / "in" / "**" / "*.c3d"), out, method="pchip", workers=1)
    assert not list(elsewhere.iterdir())
    assert rep.failed and "outside" in rep.failed[0][1]


# ------------------------------------------------------------------ 14.6 / issue 11: staleness
def test_new_settings_or_a_replaced_input_refill(tmp_path: Path) -> None:
    src = _take(tmp_path / "in", "t.c3d")
    other = _take(tmp_path / "in2", "t.c3d")  # another take, older than src below
    m = rankfill.read(other)
    positions = m.positions.copy()
    positions[10:20, 0] = np.nan
    rankfill.write(m.replace(positions=positions), tmp_path / "in2" / "gappy.c3d")
    pattern = str(tmp_path / "in" / "*.c3d")
    out = tmp_path / "out"

    first = rankfill.batch(pattern, out, method="pchip", workers=1)
    assert _status(first) == {"t.c3d": "done"}
    assert json.loads(sidecar_path(out / "t.c3d").read_text())["settings"]["method"] == "pchip"
    same = rankfill.batch(pattern, out, method="pchip", workers=1)
    assert _status(same) == {"t.c3d": "skipped"}

    other_method = rankfill.batch(pattern, out, method="linear", workers=1)
    assert _status(other_method) == {"t.c3d": "done"}
    assert json.loads((out / REPORT_NAME).read_text())["settings"]["method"] == "linear"
    other_gap = rankfill.batch(pattern, out, method="linear", workers=1, max_gap=0.05)
    assert _status(other_gap) == {"t.c3d": "done"}
    assert _status(rankfill.batch(pattern, out, method="linear", workers=1, max_gap=0.05)) == {
        "t.c3d": "skipped"
    }

    # Replace the input by another file with an older modification time.
    replacement = tmp_path / "in2" / "gappy.c3d"
    old = src.stat().st_mtime_ns - 3600 * 10**9
    os.utime(replacement, ns=(old, old))
    os.replace(replacement, src)
    redo = rankfill.batch(pattern, out, method="linear", workers=1, max_gap=0.05)
    assert _status(redo) == {"t.c3d": "done"}
    assert redo.samples_filled > 0  # the replacement's gap, filled


def test_cli_rerun_with_another_method_refills(tmp_path: Path) -> None:
    _take(tmp_path / "in", "t.c3d")
    pattern, out = str(tmp_path / "in" / "*.c3d"), str(tmp_path / "out")
    a = measure.cli("batch", pattern, "-o", out, "-m", "pchip", "-w", "1", "--json")
    b = measure.cli("batch", pattern, "-o", out, "-m", "linear", "-w", "1", "--json")
    assert a.rc == 0 and b.rc == 0, (a.stderr, b.stderr)
    rep = json.loads(b.stdout)
    assert rep["n_done"] == 1 and rep["n_skipped"] == 0 and rep["method"] == "linear"


# ------------------------------------------------------------------ 14.9: temporary files
def test_sweep_keeps_live_writers_parts(tmp_path: Path) -> None:
    target = tmp_path / "t.c3d"
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    try:
        host = atomic._HOST
        mine = tmp_path / atomic.part_name(target)  # this process: alive
        live_part = tmp_path / f".t.c3d.{host}_{live.pid}_0123abcd.part"
        dead_part = tmp_path / f".t.c3d.{host}_{dead.pid}_0123abcd.part"
        foreign_host = tmp_path / f".t.c3d.elsewhere_{dead.pid}_0123abcd.part"
        legacy = tmp_path / ".t.c3d.k1ll3d.part"
        for p in (mine, live_part, dead_part, foreign_host, legacy):
            p.write_bytes(b"x")
        removed = set(atomic.sweep_stale_parts(tmp_path))
        assert removed == {dead_part, legacy}
        assert mine.exists() and live_part.exists() and foreign_host.exists()
    finally:
        live.kill()
        live.wait()


def test_a_write_sweeps_what_a_killed_writer_of_that_output_left(tmp_path: Path) -> None:
    # `rankfill fill` killed by SIGKILL (no handler runs) leaves its temporary file; the next
    # write of the same output removes it, and leaves another output's alone.
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = atomic._HOST
    left = tmp_path / f".t.c3d.{host}_{dead.pid}_0123abcd.part"
    other = tmp_path / f".u.c3d.{host}_{dead.pid}_0123abcd.part"
    for p in (left, other):
        p.write_bytes(b"half a file")
    rankfill.write(rankfill.read(rankfill.data.TENNIS_C3D), tmp_path / "t.c3d")
    assert not left.exists() and other.exists() and (tmp_path / "t.c3d").is_file()


def test_two_batches_into_one_folder(tmp_path: Path) -> None:
    """B starts while A is writing: A's temporary file survives B's sweep, and both finish."""
    out = tmp_path / "out"
    for i in range(6):
        _take(tmp_path / "a", f"a{i}.c3d")
        _take(tmp_path / "b", f"b{i}.c3d")
    stop = threading.Event()
    seen_parts: list[Path] = []

    def watch() -> None:
        while not stop.is_set():
            seen_parts.extend(out.glob(".*.part"))
            time.sleep(0.001)

    watcher = threading.Thread(target=watch)
    watcher.start()
    a = subprocess.Popen(
        [measure.RANKFILL, "batch", str(tmp_path / "a"), "-o", str(out), "-m", "pchip", "-q"],
        stderr=subprocess.PIPE,
    )
    try:
        b = rankfill.batch(str(tmp_path / "b"), out, method="pchip", workers=1)
        a_err = a.communicate(timeout=120)[1]
    finally:
        stop.set()
        watcher.join()
        if a.poll() is None:
            a.kill()
    assert a.returncode == 0, a_err
    assert b.ok and len(b.done) == 6
    assert all(rankfill.read(out / f"a{i}.c3d").n_frames > 0 for i in range(6))


def test_atomic_write_never_touches_the_umask(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    mask = os.umask(0o027)
    os.umask(mask)  # restore; the test reads the mode the kernel applies below

    def no_umask(_: int) -> int:
        raise AssertionError("os.umask changes the mask of every thread")

    monkeypatch.setattr(os, "umask", no_umask)
    with atomic.atomic_path(tmp_path / "x.csv") as tmp:
        tmp.write_text("1")
    monkeypatch.undo()
    with open(tmp_path / "plain.csv", "w") as fh:
        fh.write("1")
    assert (tmp_path / "x.csv").stat().st_mode & 0o777 == (
        tmp_path / "plain.csv"
    ).stat().st_mode & 0o777


# ------------------------------------------------------------------ 14.12: no open door
def _listening(proc: psutil.Process) -> list[tuple[str, int]]:
    out = []
    for p in [proc, *proc.children(recursive=True)]:
        try:
            conns = p.net_connections(kind="all")
        except psutil.Error:
            continue
        out += [(str(c.laddr), p.pid) for c in conns if c.status == psutil.CONN_LISTEN]
    return out


def test_local_batch_listens_on_no_port(tmp_path: Path) -> None:
    for i in range(4):
        _take(tmp_path / "in", f"t{i}.c3d")
    me = psutil.Process()
    before = set(_listening(me))
    during: list[list[tuple[str, int]]] = []
    children: list[int] = []

    def probe(done: int, total: int, rec: object) -> None:
        children.append(len(me.children(recursive=True)))
        during.append([x for x in _listening(me) if x not in before])

    rep = rankfill.batch(
        str(tmp_path / "in"), tmp_path / "out", method="pchip", workers=2, progress=probe
    )
    assert rep.ok and len(rep.done) == 4
    assert max(children) >= 1  # the probes ran while the workers were alive
    assert during and all(not d for d in during), during
    # Nothing answers on Dask's default ports on our behalf either.
    for port in (8786, 8787):
        with socket.socket() as s:
            s.settimeout(1)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                owner = [
                    c.pid
                    for c in psutil.net_connections(kind="tcp")
                    if c.laddr and c.laddr.port == port and c.status == psutil.CONN_LISTEN
                ]
                assert os.getpid() not in owner and not set(owner) & set(children)


# ------------------------------------------------------------------ low items
def test_unknown_option_refused_before_any_worker(tmp_path: Path) -> None:
    _take(tmp_path / "in", "t.c3d")
    t0 = time.monotonic()
    with pytest.raises(InputError, match="bogus"):
        rankfill.batch(str(tmp_path / "in"), tmp_path / "out", method="pchip", bogus=1)
    assert time.monotonic() - t0 < 10
    assert not (tmp_path / "out" / "t.c3d").exists()


def test_fake_scheduler_is_one_line(tmp_path: Path) -> None:
    _take(tmp_path / "in", "t.c3d")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]

    def http() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            with conn:
                conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello" + b"\xff" * 64)

    threading.Thread(target=http, daemon=True).start()
    try:
        res = measure.cli(
            "batch",
            tmp_path / "in",
            "-o",
            tmp_path / "out",
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            timeout=60,
        )
    finally:
        server.close()
    assert res.rc == 2
    assert "Dask scheduler" in measure.one_line_error(res)


def test_batch_max_memory_fails_only_the_big_file(tmp_path: Path) -> None:
    _take(tmp_path / "in", "small.c3d")
    hf.bvh_siblings(tmp_path / "in" / "big.bvh", n_joints=2000, n_frames=2000)  # 95 MB motion
    res = measure.cli(
        "batch",
        tmp_path / "in",
        "-o",
        tmp_path / "out",
        "-m",
        "pchip",
        "-w",
        "1",
        "--max-memory",
        "50",
        "--json",
        timeout=120,
    )
    assert res.rc == 1, res.stderr
    rep = json.loads(res.stdout)
    assert rep["n_done"] == 1 and rep["n_failed"] == 1
    assert "would need" in rep["failed"][0]["error"] and "big.bvh" in rep["failed"][0]["error"]


def test_python_m_rankfill_batch(tmp_path: Path) -> None:
    """Spawned workers re-import the parent's main module; ``python -m rankfill`` must work."""
    _take(tmp_path / "in", "t.c3d")
    res = measure.run(
        [
            sys.executable,
            "-m",
            "rankfill",
            "batch",
            str(tmp_path / "in"),
            "-o",
            str(tmp_path / "out"),
            "-m",
            "pchip",
            "-w",
            "1",
            "--json",
        ],
        timeout=120,
    )
    assert res.rc == 0, res.stderr[-2000:]
    assert json.loads(res.stdout)["n_done"] == 1
