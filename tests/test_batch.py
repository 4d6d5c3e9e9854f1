"""rankfill batch: real files on local and external Dask clusters; failures, resume, no loss."""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import rankfill
from rankfill import data
from rankfill.batch import REPORT_NAME, fixed_prefix, is_up_to_date, plan
from rankfill.cli import app
from rankfill.errors import InputError

# The console script of the environment running the tests.
RANKFILL = str(Path(sys.executable).parent / "rankfill")


def _cli(*args: str) -> list[str]:
    return [RANKFILL, *args]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _tree(root: Path, shared: Path | None, corrupt: bool = True) -> dict[str, Path]:
    """A small tree of real takes (bundled + shared data) and, optionally, one corrupt C3D."""
    files = {
        "a/sample02.c3d": data.SAMPLE_C3D,
        "a/b/tennis_nan.c3d": data.TENNIS_NAN_C3D,
        "cmu/07_01.amc": data.CMU_07_01_AMC,
        "cmu/07.asf": data.CMU_07_ASF,
    }
    if shared is not None:
        files["shared/85_02.c3d"] = shared / "c3d/numediart_mocaprecovery/85_02.c3d"
        files["shared/11_01.bvh"] = shared / "bvh/lawrennd_mocap/11_01.bvh"
    made = {}
    for rel, src in files.items():
        dst = root / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)
        made[rel] = dst
    if corrupt:
        bad = root / "a/b/broken.c3d"
        bad.write_bytes(data.SAMPLE_C3D.read_bytes()[:3000])  # cut inside the parameter section
        made["a/b/broken.c3d"] = bad
    return made


def test_fixed_prefix_and_plan(tmp_path: Path) -> None:
    assert fixed_prefix("takes/**/*.c3d") == Path("takes")
    assert fixed_prefix("*.c3d") == Path(".")
    assert fixed_prefix("/x/y/t[0-9].trc") == Path("/x/y")
    made = _tree(tmp_path / "in", None)
    out = tmp_path / "in" / "out"  # inside the input tree: its files must never become inputs
    out.mkdir()
    (out / "old.c3d").write_bytes(b"x")
    pairs, unmatched = plan([f"{tmp_path}/in/**/*", f"{tmp_path}/none/*.trc"], out)
    rel = {str(s.relative_to(tmp_path / "in")): str(d.relative_to(out)) for s, d in pairs}
    assert rel == {
        "a/sample02.c3d": "a/sample02.c3d",
        "a/b/tennis_nan.c3d": "a/b/tennis_nan.c3d",
        "a/b/broken.c3d": "a/b/broken.c3d",
        "cmu/07_01.amc": "cmu/07_01.amc",
    }
    assert unmatched == [f"{tmp_path}/none/*.trc"]
    # Without the last run's record nothing says how an existing output was made.
    assert not is_up_to_date(made["a/sample02.c3d"], made["a/sample02.c3d"])
    assert not is_up_to_date(made["a/sample02.c3d"], out / "missing.c3d")


def test_output_folders_inside_the_input_tree_are_never_inputs(tmp_path: Path) -> None:
    # Two batches into two folders inside the tree they read: neither takes the other's
    # outputs as takes (they did, and the tree grew with every run: filled/out2/filled/...).
    _tree(tmp_path / "in", None, corrupt=False)
    first = rankfill.batch(str(tmp_path / "in"), tmp_path / "in" / "filled", method="pchip")
    second = rankfill.batch(str(tmp_path / "in"), tmp_path / "in" / "out2", method="pchip")
    third = rankfill.batch(str(tmp_path / "in"), tmp_path / "in" / "filled", method="pchip")
    assert len(first.files) == len(second.files) == len(third.files) == 3
    assert not any("out2" in str(r.input) or "filled" in str(r.input) for r in third.files)
    assert not list((tmp_path / "in" / "filled").rglob("out2"))


def test_batch_with_a_corrupt_file_then_resume(tmp_path: Path, shared_data: Path) -> None:
    made = _tree(tmp_path / "in", shared_data)
    before = {k: _digest(v) for k, v in made.items()}
    out = tmp_path / "out"
    seen: list[tuple[int, int, str]] = []
    rep = rankfill.batch(
        str(tmp_path / "in" / "**" / "*"),
        out,
        method="pchip",
        workers=1,
        progress=lambda d, t, r: seen.append((d, t, r.status)),
    )
    assert len(rep.done) == 5 and not rep.skipped
    assert [Path(f).name for f, _ in rep.failed] == ["broken.c3d"]
    assert "broken.c3d" in rep.failed[0][1]
    assert [d for d, _, _ in seen] == [1, 2, 3, 4, 5, 6] and seen[-1][1] == 6
    assert {k: _digest(v) for k, v in made.items()} == before  # inputs untouched
    for rel in ("a/sample02.c3d", "a/b/tennis_nan.c3d", "shared/85_02.c3d"):
        filled = rankfill.read(out / rel)
        src = rankfill.read(made[rel])
        assert filled.n_frames == src.n_frames and filled.n_points == src.n_points
        assert not filled.missing.any() or filled.missing.sum() < src.missing.sum()
    assert (out / "cmu/07_01.amc").is_file() and (out / "shared/11_01.bvh").is_file()
    assert (out / "cmu/07.asf").read_bytes() == data.CMU_07_ASF.read_bytes()
    assert rep.samples_filled == sum(r.samples_filled for r in rep.files) > 0
    on_disk = json.loads((out / REPORT_NAME).read_text())
    assert on_disk["status"] == "finished" and on_disk["n_failed"] == 1 and on_disk["n_done"] == 5
    assert on_disk["failed"][0]["file"].endswith("broken.c3d")

    mtimes = {
        p: p.stat().st_mtime_ns for p in out.rglob("*") if p.suffix in (".c3d", ".npz", ".amc")
    }
    made["a/b/broken.c3d"].unlink()  # with nothing to do no cluster starts: a quick re-run
    again = rankfill.batch(str(tmp_path / "in" / "**" / "*"), out, method="pchip", workers=1)
    assert len(again.skipped) == 5 and not again.done and not again.failed
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes  # nothing rewritten


def test_an_amc_without_its_skeleton_says_what_batch_needs(tmp_path: Path) -> None:
    """batch has no --skeleton: its message for an AMC with no ASF beside it says where the
    skeleton must be (beside the AMC, named after the subject), and that is enough."""
    src = tmp_path / "in"
    src.mkdir()
    shutil.copyfile(data.CMU_07_01_AMC, src / "07_01.amc")
    rep = rankfill.batch(str(src / "*.amc"), tmp_path / "out", method="pchip", workers=1)
    assert not rep.done and len(rep.failed) == 1
    assert "for rankfill batch, put it beside the AMC as 07.asf" in rep.failed[0][1]
    shutil.copyfile(data.CMU_07_ASF, src / "07.asf")
    again = rankfill.batch(str(src / "*.amc"), tmp_path / "out", method="pchip", workers=1)
    assert len(again.done) == 1 and not again.failed


def test_cli_usage_errors_exit_2(tmp_path: Path) -> None:
    runner = CliRunner()
    src = tmp_path / "t.c3d"
    shutil.copyfile(data.SAMPLE_C3D, src)
    cases = [
        [str(src), "-o", str(tmp_path / "o"), "--method", "no-such-method"],
        [str(tmp_path / "nothing" / "*.c3d"), "-o", str(tmp_path / "o"), "--method", "pchip"],
        [str(tmp_path / "absent.c3d"), "-o", str(tmp_path / "o"), "--method", "pchip"],
        [str(src), "-o", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1", "-w", "2"],
        [str(src)],  # no -o
    ]
    for args in cases:
        res = runner.invoke(app, ["batch", *args])
        assert res.exit_code == 2, (args, res.output)
        # A refused run leaves no empty output folder behind (it made one before).
        assert not (tmp_path / "o").exists(), args


def test_a_link_to_a_file_already_matched_is_said(tmp_path: Path) -> None:
    """The link and its file are one file, filled once; the link was dropped without a word
    (it was in no list of the report)."""
    srcs = _takes(tmp_path / "in" / "a", 1)
    (tmp_path / "in" / "c3d").mkdir()
    link = tmp_path / "in" / "c3d" / "link.c3d"
    link.symlink_to(srcs[0])
    with pytest.warns(UserWarning, match="link.c3d: the same file as .*take0.c3d"):
        rep = rankfill.batch(str(tmp_path / "in"), tmp_path / "out", method="pchip", workers=1)
    assert rep.done == [str(srcs[0])]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the same path matched by two patterns is no link
        rankfill.batch(
            [str(srcs[0]), str(tmp_path / "in" / "a")], tmp_path / "out2", method="pchip", workers=1
        )


def test_an_interrupted_batch_names_the_files_it_did_not_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C after the first file: the report lists the other two as pending, by name (it
    counted them, with an empty list, so a user could not tell which a re-run would fill)."""
    batch_mod = importlib.import_module("rankfill.batch")
    srcs = _takes(tmp_path / "in", 3)
    real = batch_mod._run

    def run(jobs: Any, scheduler: Any, workers: Any) -> Any:
        results = real(jobs, scheduler, workers)
        try:
            yield next(results)
            raise KeyboardInterrupt
        finally:
            results.close()

    monkeypatch.setattr(batch_mod, "_run", run)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        rankfill.batch(str(tmp_path / "in"), out, method="pchip", workers=1)
    rep = json.loads((out / REPORT_NAME).read_text())
    assert rep["status"] == "interrupted" and rep["n_done"] == 1 and rep["n_pending"] == 2
    done = Path(rep["files"][0]["input"])
    assert sorted(p["file"] for p in rep["pending"]) == sorted(str(s) for s in srcs if s != done)
    assert all("interrupted" in p["reason"] for p in rep["pending"])


def _wait_for(cond, timeout: float = 60.0, step: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step)
    return False


def test_killed_batch_resumes_without_rewriting(tmp_path: Path) -> None:
    src_dir = tmp_path / "in"
    src_dir.mkdir()
    for i in range(20):
        shutil.copyfile(data.TENNIS_NAN_C3D, src_dir / f"take{i:02d}.c3d")
    (src_dir / "zz_broken.c3d").write_bytes(b"\x02P" + os.urandom(2000))
    out = tmp_path / "out"
    args = _cli("batch", str(src_dir / "*.c3d"), "-o", str(out), "-m", "pchip", "-w", "1", "-q")
    proc = subprocess.Popen(args, start_new_session=True, stderr=subprocess.PIPE)
    try:
        assert _wait_for(lambda: len(list(out.glob("take*.c3d"))) >= 2), "batch made no output"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if proc.stderr is not None:  # else the killed child's pipe leaks (ResourceWarning)
            proc.stderr.close()
    first = {p.name: p.stat().st_mtime_ns for p in out.glob("take*.c3d")}
    assert 2 <= len(first) < 20, "the batch finished before it could be killed"
    for name in first:  # whatever a kill leaves is complete, never a partial file
        assert rankfill.read(out / name).n_frames == 1092

    # A temporary file as a kill mid-write leaves it, beside an output still to be written.
    pending = sorted({f"take{i:02d}.c3d" for i in range(20)} - set(first))[0]
    (out / f".{pending}.k1ll3d.part").write_bytes(b"half a file")

    res = subprocess.run([*args, "--json"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 1, res.stderr  # the broken file: "some failed", not a usage error
    assert not list(out.glob(".*.part")), "stale temporary files are cleaned up"
    rep = json.loads(res.stdout)
    skipped = {Path(r["input"]).name for r in rep["files"] if r["status"] == "skipped"}
    # A worker records each output right after writing it: a kill in between leaves at most
    # one output of each worker unrecorded, and that one is filled again.
    assert skipped <= set(first) and len(skipped) >= len(first) - 1
    assert {Path(r["input"]).name for r in rep["files"] if r["status"] == "done"} == (
        {f"take{i:02d}.c3d" for i in range(20)} - skipped
    )
    assert rep["n_files"] == 21 and rep["n_failed"] == 1
    assert {n: (out / n).stat().st_mtime_ns for n in skipped} == {n: first[n] for n in skipped}
    assert json.loads((out / REPORT_NAME).read_text())["status"] == "finished"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("greeting", [b"", b"SSH-2.0-OpenSSH_9.6\r\n"])
def test_a_scheduler_address_where_no_dask_answers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, greeting: bytes
) -> None:
    # Something that accepts the connection and then says nothing (an HTTP server: the batch
    # waited for ever) or a banner (read as a frame length: "Unable to allocate 2.82 EiB").
    import threading

    pytest.importorskip("distributed")
    monkeypatch.setattr(sys.modules["rankfill.batch"], "SCHEDULER_TIMEOUT_SECONDS", 3.0)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    held: list[socket.socket] = []

    def serve() -> None:
        with contextlib.suppress(OSError):
            while True:
                conn, _ = server.accept()
                held.append(conn)
                if greeting:
                    conn.sendall(greeting)

    threading.Thread(target=serve, daemon=True).start()
    try:
        _tree(tmp_path / "in", None, corrupt=False)
        t0 = time.perf_counter()
        with pytest.raises(InputError, match="Dask") as err:
            rankfill.batch(
                str(tmp_path / "in"),
                tmp_path / "out",
                method="pchip",
                scheduler=f"tcp://127.0.0.1:{server.getsockname()[1]}",
            )
        assert time.perf_counter() - t0 < 30
        assert "EiB" not in str(err.value) and "allocate" not in str(err.value)
        # The report says the batch stopped on an error (not "interrupted"), and counts the
        # files it matched (it said 0 files beside 3 pending).
        rep = json.loads((tmp_path / "out" / REPORT_NAME).read_text())
        assert rep["status"] == "error" and rep["n_files"] == rep["n_pending"] == 3
    finally:
        server.close()
        for conn in held:
            conn.close()


def test_external_dask_cluster(tmp_path: Path) -> None:
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    str(port),
                    "--no-dashboard",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    addr,
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                    "--no-nanny",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
        src_dir = tmp_path / "in"
        src_dir.mkdir()
        shutil.copyfile(data.SAMPLE_C3D, src_dir / "s.c3d")
        shutil.copyfile(data.TENNIS_NAN_C3D, src_dir / "t.c3d")
        out = tmp_path / "out"
        res = subprocess.run(
            _cli(
                "batch", str(src_dir), "-o", str(out), "-m", "pchip", "--scheduler", addr, "--json"
            ),
            capture_output=True,
            text=True,
            timeout=90,
        )
        assert res.returncode == 0, res.stderr
        rep = json.loads(res.stdout)
        assert rep["n_done"] == 2 and rep["samples_filled"] > 0
        # The same as fill with the same method (whose defaults may leave some gaps missing).
        expect = rankfill.fill(rankfill.read(src_dir / "t.c3d"), "pchip").missing.sum()
        assert rankfill.read(out / "t.c3d").missing.sum() == expect
    finally:
        for p in reversed(procs):
            _stop(p)


def _stop(p: subprocess.Popen[bytes]) -> None:
    try:
        os.killpg(p.pid, signal.SIGTERM)
        p.wait(timeout=10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()


_WRITER = """
import sys, numpy as np, rankfill
rng = np.random.default_rng(1)
m = rankfill.Motion(rng.normal(size=(40000, 40, 3)), [f"p{i}" for i in range(40)], 100.0)
while True:
    rankfill.write(m, sys.argv[1])
"""


def test_kill_mid_write_leaves_old_or_new_output(tmp_path: Path) -> None:
    target = tmp_path / "take.csv"
    old = rankfill.Motion(np.ones((5, 2, 3)), ["a", "b"], 100.0)
    rankfill.write(old, target)
    old_bytes = target.read_bytes()
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(target)])
    try:
        assert _wait_for(lambda: any(tmp_path.glob(".take.csv.*.part")), timeout=60)
        time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    if target.read_bytes() != old_bytes:
        back = rankfill.read(target)
        assert back.positions.shape == (40000, 40, 3)
    else:
        assert rankfill.read(target).n_frames == 5


def test_a_readers_warning_is_in_the_record_and_printed_once(tmp_path: Path) -> None:
    # A BVH without units whose figure no unit makes human-sized: the reader warns. In a batch
    # the warning must come back in the file's record (and as one CLI line), not as a Python
    # warning trace printed by a worker process.
    from rankfill.batch import fill_file

    src = tmp_path / "in" / "tiny.bvh"
    src.parent.mkdir()
    joints = "ROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
    joints += "Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 2 0\n  }\n}\n"
    frames = "".join(f"{i} 0 0 0 0 {i}\n" for i in range(5))
    src.write_text(f"HIERARCHY\n{joints}MOTION\nFrames: 5\nFrame Time: 0.04\n{frames}")
    rec = fill_file(src, tmp_path / "out" / "tiny.npz", method="pchip")
    assert rec.status == "done", rec.error
    assert len(rec.warnings) == 1 and "BVH has no units" in rec.warnings[0]
    assert str(src) in rec.warnings[0]
    result = CliRunner().invoke(app, ["batch", str(src), "-o", str(tmp_path / "cli"), "-w", "1"])
    assert result.exit_code == 0, result.output
    lines = [line for line in result.output.splitlines() if "BVH has no units" in line]
    assert len(lines) == 1 and lines[0].startswith("warning: ")
    assert "UserWarning" not in result.output


# --------------------------------------------------------------------------- Dask: loss, interrupt
def _takes(folder: Path, n: int) -> list[Path]:
    folder.mkdir(parents=True)
    srcs = [folder / f"take{i}.c3d" for i in range(n)]
    for src in srcs:
        shutil.copyfile(data.SAMPLE_C3D, src)
    return srcs


def _hold_second_fill(monkeypatch: pytest.MonkeyPatch) -> tuple[threading.Event, threading.Event]:
    """Make the second take to reach its fill wait there until released (after the first is
    filled, whatever order the scheduler picks).

    Returns ``(started, release)``. The workers of a ``processes=False`` cluster are threads of
    this process: they run the patched fill.
    """
    fill_module = importlib.import_module("rankfill.fill")
    real_fill = fill_module.fill
    started, release = threading.Event(), threading.Event()
    calls: list[str] = []
    lock = threading.Lock()

    def fill(motion: rankfill.Motion, method: str, **options: Any) -> rankfill.Motion:
        with lock:
            calls.append(str(motion.source_path))
            hold = len(calls) == 2
        if hold:
            started.set()
            assert release.wait(60), "never released"
        return real_fill(motion, method, **options)

    monkeypatch.setattr(fill_module, "fill", fill)
    return started, release


def _watch_publishing(
    monkeypatch: pytest.MonkeyPatch, n: int
) -> tuple[dict[str, str], threading.Event]:
    """Note what each Dask task decided once its output was ready (a task cut off from its
    batch returns a record nobody receives): ``({take: status}, set once n have decided)``."""
    batch_module = importlib.import_module("rankfill.batch")
    real_publish = getattr(batch_module, "_publish", None)  # absent before the fix
    decided: dict[str, str] = {}
    all_decided = threading.Event()

    def publish(staged: Any, rec: Any, gate: str) -> None:
        assert real_publish is not None
        try:
            real_publish(staged, rec, gate)
        finally:
            decided[Path(rec.input).name] = rec.status
            if len(decided) >= n:
                all_decided.set()

    monkeypatch.setattr(batch_module, "_publish", publish, raising=False)
    return decided, all_decided


def _cluster() -> Any:
    import distributed

    # A free port for the dashboard: another cluster on the machine may hold 8787.
    return distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    )


def test_a_lost_scheduler_leaves_files_pending_and_a_rerun_fills_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The scheduler goes away with one file filled, one on the worker and two queued: none of
    # the last three failed, none was filled; the report said "failed" for all three.
    pytest.importorskip("distributed")
    import dask

    srcs = _takes(tmp_path / "in", 4)
    out = tmp_path / "out"
    started, release = _hold_second_fill(monkeypatch)
    decided, both_decided = _watch_publishing(monkeypatch, 2)
    reported = threading.Event()  # the client has the first file's record
    batch_module = importlib.import_module("rankfill.batch")
    real_batch = batch_module.batch

    def batch(*args: Any, progress: Any = None, **kwargs: Any) -> Any:
        def on_file(done: int, total: int, rec: Any) -> None:
            if progress is not None:
                progress(done, total, rec)
            if rec.status == "done":
                reported.set()

        return real_batch(*args, progress=on_file, **kwargs)

    monkeypatch.setattr(batch_module, "batch", batch)  # what the CLI calls, its own hook kept
    runner = CliRunner()
    # A lost scheduler is tried again for the connect timeout (30 s by default) by the task
    # left running, to learn whether it may publish, and by the worker and cluster closing.
    with dask.config.set({"distributed.comm.timeouts.connect": "3s"}), _cluster() as cluster:

        def lose_scheduler() -> None:
            if started.wait(60) and reported.wait(60):
                cluster.sync(cluster.scheduler.close)
            release.set()

        killer = threading.Thread(target=lose_scheduler, daemon=True)
        killer.start()
        args = ["batch", str(tmp_path / "in"), "-o", str(out), "-m", "pchip"]
        res = runner.invoke(app, [*args, "--scheduler", cluster.scheduler_address])
        killer.join(60)
        rep = json.loads((out / REPORT_NAME).read_text())
        status = {Path(r["input"]).name: r["status"] for r in rep["files"]}
        done = [n for n, s in status.items() if s == "done"]
        assert sorted(status.values()) == ["done", "pending", "pending", "pending"]
        # The task that was running fills its take, then cannot learn from the scheduler
        # whether its batch still runs: it does not publish (the report says "pending").
        assert both_decided.wait(60)
        assert sorted(decided.values()) == ["done", "pending"] and decided[done[0]] == "done"
    assert res.exit_code == 1, res.output  # not all filled: not a success
    assert rep["n_failed"] == 0 and not rep["failed"]
    assert rep["n_done"] == 1 and rep["n_pending"] == 3 and rep["n_files"] == 4
    assert rep["n_done"] + rep["n_skipped"] + rep["n_failed"] + rep["n_pending"] == rep["n_files"]
    assert rep["status"] == "incomplete"
    assert len(rep["pending"]) == 3 and all("scheduler" in p["reason"] for p in rep["pending"])
    assert res.output.count("not run: ") == 3 and "failed: " not in res.output
    assert sorted(p.name for p in out.glob("*.c3d")) == done

    # The same command again fills the three and keeps the one done.
    kept = (out / done[0]).stat().st_mtime_ns
    with _cluster() as cluster:
        res = runner.invoke(app, [*args, "--scheduler", cluster.scheduler_address, "--json"])
    assert res.exit_code == 0, res.output
    again = json.loads(res.stdout)
    assert again["n_done"] == 3 and again["n_skipped"] == 1 and again["n_pending"] == 0
    assert [r["status"] for r in again["files"] if Path(r["input"]).name == done[0]] == ["skipped"]
    assert (out / done[0]).stat().st_mtime_ns == kept
    assert sorted(p.name for p in out.glob("*.c3d")) == [s.name for s in srcs]


def test_an_interrupted_cluster_batch_publishes_nothing_after_it_stops(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Ctrl-C while a take is being filled on the cluster: that task runs on (Dask cannot stop
    # it), and it wrote its output after the batch had stopped. It must discard it instead.
    pytest.importorskip("distributed")
    import warnings

    import dask.distributed

    srcs = _takes(tmp_path / "in", 2)
    out = tmp_path / "out"
    out.mkdir()
    olds = {}
    for src in srcs:  # outputs of an earlier run without records: both are filled again
        olds[src.name] = f"an earlier output of {src.name}".encode()
        (out / src.name).write_bytes(olds[src.name])
    started, release = _hold_second_fill(monkeypatch)
    decided, _ = _watch_publishing(monkeypatch, 2)
    io_module = importlib.import_module("rankfill.io")
    real_write = io_module.write
    writes: list[threading.Event] = [threading.Event(), threading.Event()]

    def write(motion: rankfill.Motion, path: Any, **options: Any) -> Path:
        try:
            return real_write(motion, path, **options)
        finally:
            next(e for e in writes if not e.is_set()).set()

    monkeypatch.setattr(io_module, "write", write)
    real_as_completed = dask.distributed.as_completed

    def interrupted(futures: Any, *args: Any, **kwargs: Any) -> Any:
        # The client's loop as the user presses Ctrl-C: once the first file has been filled
        # and published and the second is being filled.
        for fut in real_as_completed(futures, *args, **kwargs):
            assert started.wait(60)
            yield fut
            raise KeyboardInterrupt

    monkeypatch.setattr(dask.distributed, "as_completed", interrupted)
    with _cluster() as cluster, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(KeyboardInterrupt):
            rankfill.batch(
                str(tmp_path / "in"), out, method="pchip", scheduler=cluster.scheduler_address
            )
        release.set()  # the held task now fills and writes
        assert writes[1].wait(60)
        # ... and decides, after its write, whether to publish: its staging folder goes then.
        assert _wait_for(
            lambda: not [p for p in out.iterdir() if p.name.endswith((".stage", ".part"))],
            timeout=30,
        )
    rep = json.loads((out / REPORT_NAME).read_text())
    assert rep["status"] == "interrupted" and rep["n_done"] == 1 and rep["n_pending"] == 1
    first = Path(rep["files"][0]["input"]).name
    second = next(s.name for s in srcs if s.name != first)
    assert rankfill.read(out / first).n_frames > 0  # published before the interrupt
    assert (out / second).read_bytes() == olds[second]  # untouched, not replaced after it
    assert not (out / f".{second}.rankfill.json").exists()
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [first, second, f".{first}.rankfill.json", REPORT_NAME]
    )
    assert decided == {first: "done", second: "interrupted"}
    messages = [str(w.message) for w in caught if "Dask cluster" in str(w.message)]
    assert len(messages) == 1 and "none is written after this point" in messages[0], messages


def test_a_cluster_task_publishes_what_a_direct_write_leaves(tmp_path: Path) -> None:
    # Dask tasks write in a staging folder and move the result into place: the output and its
    # side file (TRC: the filled samples, named after the output) must be what writing the
    # output directly leaves, also when a refill with nothing filled removes the side file.
    pytest.importorskip("distributed")
    from rankfill.batch import fill_file

    src = tmp_path / "in" / "t.trc"
    src.parent.mkdir()
    rankfill.write(rankfill.read(data.TENNIS_NAN_C3D), src)
    out, direct = tmp_path / "out", tmp_path / "direct"
    with _cluster() as cluster:
        for options in ({}, {"max_gap": 0.0}):
            rep = rankfill.batch(
                str(src), out, method="pchip", scheduler=cluster.scheduler_address, **options
            )
            rec = fill_file(src, direct / "t.trc", method="pchip", **options)
            assert rep.ok and rep.files[0].status == rec.status == "done"
            assert rep.files[0].samples_filled == rec.samples_filled
            assert sorted(p.name for p in out.iterdir() if p.name.startswith("t.")) == sorted(
                p.name for p in direct.iterdir()
            )
            for p in direct.iterdir():
                assert (out / p.name).read_bytes() == p.read_bytes(), p.name
            assert ("t.trc.filled" in {p.name for p in direct.iterdir()}) == (not options)
    assert sorted(p.name for p in out.iterdir()) == [".t.trc.rankfill.json", REPORT_NAME, "t.trc"]


def test_a_cluster_task_publishes_an_amc_with_its_skeleton(tmp_path: Path) -> None:
    # An AMC output is read with the ASF beside it: a staged task must publish that too, and
    # refuse, as a direct write does, a folder where another skeleton has its name.
    pytest.importorskip("distributed")
    src = tmp_path / "in"
    src.mkdir()
    shutil.copyfile(data.CMU_07_01_AMC, src / "07_01.amc")
    shutil.copyfile(data.CMU_07_ASF, src / "07.asf")
    out = tmp_path / "out"
    with _cluster() as cluster:
        rep = rankfill.batch(
            str(src / "*.amc"), out, method="pchip", scheduler=cluster.scheduler_address
        )
        assert rep.ok and rep.files[0].status == "done"
        assert (out / "07.asf").read_bytes() == data.CMU_07_ASF.read_bytes()
        assert not [p for p in out.iterdir() if p.name.endswith(".stage")]
        back = rankfill.read(out / "07_01.amc")
        assert np.array_equal(back.positions, rankfill.read(src / "07_01.amc").positions)
        other = tmp_path / "other"
        other.mkdir()
        (other / "07.asf").write_text("# someone else\n")
        rep = rankfill.batch(
            str(src / "*.amc"), other, method="pchip", scheduler=cluster.scheduler_address
        )
        assert rep.files[0].status == "failed" and "another skeleton" in rep.files[0].error
        assert (other / "07.asf").read_text() == "# someone else\n"
        assert not (other / "07_01.amc").exists()


def test_staging_folders_of_dead_writers_are_swept(tmp_path: Path) -> None:
    # A Dask worker killed between writing aside and publishing leaves its staging folder; the
    # next batch into that folder removes it, and leaves those of live writers alone.
    from rankfill.batch import _make_stage, _sweep_stale_stages
    from rankfill.io.atomic import _HOST

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        check=True,
        capture_output=True,
        text=True,
    )
    dead_pid = int(dead.stdout)
    live = _make_stage(tmp_path / "a.c3d")  # this process's: a live writer
    stale = tmp_path / f".b.c3d.{_HOST}_{dead_pid}_0123abcd.stage"
    (stale / "half").mkdir(parents=True)
    (stale / "half" / "b.c3d").write_bytes(b"half a file")
    other = tmp_path / f".c.c3d.{_HOST}_{dead_pid}_0123abcd.stage.txt"  # not a stage
    other.write_text("x")
    _sweep_stale_stages(tmp_path)
    assert live.is_dir() and not stale.exists() and other.exists()


def test_cli_passes_the_trust_options_to_fill(tmp_path: Path) -> None:
    # --max-error, --fill-all and --include-unlabelled reach rankfill.fill as in `rankfill fill`:
    # each file's samples filled and left are the library's for the same options.
    src = tmp_path / "in" / "tennis_nan.c3d"
    src.parent.mkdir()
    shutil.copyfile(data.TENNIS_NAN_C3D, src)
    motion = rankfill.read(src)
    runner = CliRunner()
    for args, options in (
        (["--max-error", "0.5"], {"max_error": 0.5}),
        (["--fill-all", "--include-unlabelled"], {"max_error": None, "max_edge_gap": None}),
    ):
        out = tmp_path / args[0].strip("-")
        res = runner.invoke(
            app, ["batch", str(src), "-o", str(out), "-w", "1", "-m", "pchip", *args]
        )
        assert res.exit_code == 0, res.output
        rec = json.loads((out / REPORT_NAME).read_text())["files"][0]
        want = rankfill.fill(motion, "pchip", **options)  # type: ignore[arg-type]
        assert rec["samples_filled"] == int((want.filled & motion.missing).sum())
        assert rec["samples_unfilled"] == int(want.missing.sum())
        assert rec["settings"]["options"] == {
            "max_error": options["max_error"],
            **(
                {"max_edge_gap": None, "include_unlabelled": True}
                if "max_edge_gap" in options
                else {}
            ),
        }
    assert rankfill.fill(motion, "pchip", max_error=0.5).missing.sum() > 0  # some left at 0.5 mm


def test_quiet_batch_still_names_the_files_that_failed(tmp_path: Path) -> None:
    # --quiet drops the table; the failures must still be said (they were not, while the
    # warnings were): exit status 1 alone does not say which take to look at.
    src = tmp_path / "in"
    src.mkdir()
    shutil.copyfile(data.SAMPLE_C3D, src / "good.c3d")
    (src / "cut.c3d").write_bytes(data.SAMPLE_C3D.read_bytes()[:3000])
    (src / "bad.bvh").write_text("not a bvh\n")
    res = subprocess.run(
        _cli("batch", str(src), "-o", str(tmp_path / "out"), "-m", "pchip", "-w", "1", "-q"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 1, res.stderr
    assert res.stdout == ""  # no table
    failed = [line for line in res.stderr.splitlines() if line.startswith("failed: ")]
    report = json.loads((tmp_path / "out" / "rankfill-batch.json").read_text())
    assert len(failed) == report["n_failed"] == 2
    assert any(str(src / "cut.c3d") in line for line in failed)
    assert any(str(src / "bad.bvh") in line for line in failed)
    assert "Traceback" not in res.stderr


def test_nothing_to_do_says_what_would_help(tmp_path: Path) -> None:
    # Outputs of an earlier batch are refused as inputs by the record beside them, in whatever
    # output folder: "choose another output folder" (the only advice given) did not help.
    first = tmp_path / "filled"
    rankfill.batch(str(data.SAMPLE_C3D), first, method="pchip", workers=1)
    outputs = f"{first}/*.c3d"
    with pytest.raises(InputError) as err:
        plan([outputs], tmp_path / "again")
    assert "1 written by an earlier batch" in str(err.value)
    assert "choose another output folder" not in str(err.value)
    # Copied without its record, the output is a take like any other.
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copyfile(first / data.SAMPLE_C3D.name, copy / data.SAMPLE_C3D.name)
    pairs, _ = plan([f"{copy}/*.c3d"], tmp_path / "again")
    assert [s.name for s, _ in pairs] == [data.SAMPLE_C3D.name]
    # Files inside the output folder itself: there another folder is the answer.
    with pytest.raises(InputError, match=r"1 inside the output folder .*choose another"):
        plan([outputs], first)


def test_a_rerun_skips_by_the_record_beside_each_output(tmp_path: Path) -> None:
    # `batch --help` said a re-run skips a file when "the last report" shows it up to date; the
    # record beside each output decides, with or without OUT_DIR/rankfill-batch.json.
    from rankfill.cli import app

    src = tmp_path / "takes"
    src.mkdir()
    shutil.copy(data.SAMPLE_C3D, src / "a.c3d")
    out = tmp_path / "out"
    args = ["batch", str(src), "-o", str(out), "--workers", "1", "--method", "pchip", "--json"]
    assert json.loads(CliRunner().invoke(app, args).stdout)["n_done"] == 1
    assert (out / ".a.c3d.rankfill.json").is_file()
    (out / "rankfill-batch.json").unlink()
    again = json.loads(CliRunner().invoke(app, args).stdout)
    assert (again["n_done"], again["n_skipped"]) == (0, 1)
    help_text = CliRunner().invoke(app, ["batch", "--help"], env={"COLUMNS": "300"}).stdout
    assert "the record beside its output" in " ".join(help_text.replace("│", " ").split())
