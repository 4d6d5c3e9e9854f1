"""rankfill batch: each take's warnings, captured on threads running several takes at once.

A Dask worker runs tasks on several threads of one process; ``warnings.catch_warnings`` swaps
process-wide state, so there a take could get another's warnings, lose its own, or leave the
process's filters changed. These tests run takes that warn, with every task in flight at once.
"""

from __future__ import annotations

import sys
import threading
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

import rankfill
from rankfill.batch import FileRecord, fill_file

N_TAKES = 6
#: Raised by every take from the same line with the same text: the "once per location" registry
#: must not hide it from the second take (nor from a take after the main thread raised it).
SHARED = "the same warning, at the same line, for every take"


def _shared_warning() -> None:
    warnings.warn(SHARED, UserWarning, stacklevel=1)


def _bvh(path: Path) -> Path:
    """A tiny BVH without units whose figure no unit makes human-sized: the reader warns,
    naming the file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    joints = "ROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
    joints += "Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 2 0\n  }\n}\n"
    frames = "".join(f"{i} 0 0 0 0 {i}\n" for i in range(5))
    path.write_text(f"HIERARCHY\n{joints}MOTION\nFrames: 5\nFrame Time: 0.04\n{frames}")
    return path


def _overlapping_fill(monkeypatch: pytest.MonkeyPatch, meet: Callable[[], object]) -> None:
    """Make each take's fill warn (with its take's name, and :data:`SHARED`) before and after
    ``meet()``, a wait for every other take to reach its fill: all are in flight together."""
    fill_module = sys.modules["rankfill.fill"]
    real_fill = fill_module.fill

    def fill(motion: rankfill.Motion, method: str, **options: Any) -> rankfill.Motion:
        name = Path(motion.source_path or "?").name
        warnings.warn(f"{name}: fill starts", UserWarning, stacklevel=1)
        _shared_warning()
        meet()
        warnings.warn(f"{name}: fill ends", UserWarning, stacklevel=1)
        return real_fill(motion, method, **options)

    monkeypatch.setattr(fill_module, "fill", fill)


def _expected(src: Path) -> set[str]:
    return {f"{src.name}: fill starts", f"{src.name}: fill ends", SHARED}


def _check_own(rec: FileRecord, src: Path) -> None:
    assert rec.status == "done", rec.error
    read_warnings = [w for w in rec.warnings if "BVH has no units" in w]
    assert len(read_warnings) == 1 and str(src) in read_warnings[0]
    assert set(rec.warnings) - set(read_warnings) == _expected(src)
    assert len(rec.warnings) == len(set(rec.warnings))  # deduplicated


def test_concurrent_takes_on_threads_keep_their_own_warnings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    srcs = [_bvh(tmp_path / "in" / f"take{i}.bvh") for i in range(N_TAKES)]
    # The takes and this thread meet twice: once all takes are inside their fill (this thread
    # then warns, as does a thread of its own, outside any task), once more to let them finish.
    started = threading.Barrier(N_TAKES + 1, timeout=60)
    released = threading.Barrier(N_TAKES + 1, timeout=60)

    def meet() -> None:
        started.wait()
        released.wait()

    # A first fill imports what it needs, and some imports add warning filters: done before
    # the filters are compared (run alone, this test saw numpy's matrix filter appear).
    fill_file(srcs[0], tmp_path / "warm" / "take.npz", "pchip")
    _overlapping_fill(monkeypatch, meet)
    with warnings.catch_warnings(record=True) as outside:
        warnings.simplefilter("default")
        _shared_warning()  # once here: the registry now holds SHARED's line
        filters = list(warnings.filters)
        show = warnings.showwarning
        with ThreadPoolExecutor(max_workers=N_TAKES) as pool:
            futures = [
                pool.submit(fill_file, src, tmp_path / "out" / f"{src.stem}.npz", "pchip")
                for src in srcs
            ]
            started.wait()
            warnings.warn("outside a task, on the main thread", UserWarning, stacklevel=1)
            other = threading.Thread(
                target=warnings.warn, args=("outside a task, on another thread", UserWarning)
            )
            other.start()
            other.join()
            released.wait()
            records = [f.result(timeout=120) for f in futures]
        # Nothing of the tasks is left in the process's warning machinery.
        assert warnings.filters == filters
        assert all(a is b for a, b in zip(warnings.filters, filters, strict=True))
        assert warnings.showwarning is show
    for rec, src in zip(records, srcs, strict=True):
        _check_own(rec, src)
    # What was raised outside the tasks reached the normal handler, and nothing else did.
    assert sorted(str(w.message) for w in outside) == [
        "outside a task, on another thread",
        "outside a task, on the main thread",
        SHARED,
    ]


def test_the_same_take_twice_records_its_warnings_twice(tmp_path: Path) -> None:
    src = _bvh(tmp_path / "in" / "tiny.bvh")
    first = fill_file(src, tmp_path / "out" / "a.npz", "pchip")
    second = fill_file(src, tmp_path / "out" / "b.npz", "pchip")
    assert first.warnings == second.warnings and len(first.warnings) == 1


def test_a_fills_worker_threads_warn_into_the_takes_record() -> None:
    from rankfill.threads import ordered_map
    from rankfill.warning_capture import record_warnings

    def piece(i: int) -> int:
        warnings.warn(f"piece {i}", UserWarning, stacklevel=1)
        return i

    with record_warnings() as log:
        assert list(ordered_map(piece, range(6), workers=3)) == list(range(6))
    assert sorted(str(w.message) for w in log) == [f"piece {i}" for i in range(6)]


def test_dask_threads_keep_each_takes_warnings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    distributed = pytest.importorskip("distributed")
    n = 4
    srcs = [_bvh(tmp_path / "in" / f"take{i}.bvh") for i in range(n)]
    _overlapping_fill(monkeypatch, threading.Barrier(n, timeout=60).wait)
    filters = list(warnings.filters)
    show = warnings.showwarning
    with distributed.LocalCluster(
        # A free port for the scheduler's HTTP server: with none it takes 8787, and another
        # cluster on the machine holding that made the cluster fail to start.
        processes=False,
        n_workers=1,
        threads_per_worker=n,
        dashboard_address=":0",
    ) as cluster:
        report = rankfill.batch(
            str(tmp_path / "in"),
            tmp_path / "out",
            method="pchip",
            scheduler=cluster.scheduler_address,
        )
    assert report.ok and len(report.files) == n
    for rec, src in zip(report.files, srcs, strict=True):
        assert Path(rec.input) == src
        _check_own(rec, src)
    assert warnings.filters == filters and warnings.showwarning is show
