"""Leave-subjects-out tables for the animator applications on the shared CMU ASF/AMC takes.

    python benchmarks/animation.py [DATA] [sketch|whole|repair|time|figures ...]

For each CMU subject a prior is built from the other subjects (rankfill.experiments.animation)
and used on this subject's takes. Prints one table per regime and a summary line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import rankfill
from rankfill.experiments import animation as A


def table(title: str, rows: list[A.Row], keys: list[str]) -> None:
    print(f"\n## {title}\n")
    print(f"| subject | take | frames | {' | '.join(keys)} |")
    print("|---|---|---:|" + "---:|" * len(keys))
    for r in rows:
        print(
            f"| {r.subject} | {r.take} | {r.n_frames} | "
            + " | ".join(f"{r.values[k]:.3g}" for k in keys)
            + " |"
        )
    summ = A.summarise(rows)
    for stat in ("mean", "median", "subject_mean", "max"):
        print(f"| **{stat}** | | | " + " | ".join(f"{summ[k][stat]:.3g}" for k in keys) + " |")


def timing(lib: dict[str, list[rankfill.Motion]], tmp: Path) -> None:
    """complete_from, fill_with_prior, repair_edit on a 1000-frame take (prior loading included)."""
    from rankfill.prior import Prior, fill_with_prior

    subject = next(s for s, ms in lib.items() if max(m.n_frames for m in ms) >= 1000)
    take = next(m for m in lib[subject] if m.n_frames >= 1000).select_frames(0, 1000)
    Prior.build([m for s, ms in lib.items() if s != subject for m in ms]).save(tmp)
    # the timings are of the work, not of first imports
    import rankfill.fill
    import rankfill.solvers.auto

    print(
        f"\n## time for a 1000-frame take ({take.source_path.name if take.source_path else ''})\n"
    )
    print(
        "(wall seconds, and the CPU seconds of this process, which depend less on other jobs"
        " sharing the machine)\n"
    )
    print("| step | wall seconds | CPU seconds |\n|---|---:|---:|")

    def timed(label: str, work: Callable[[], object]) -> None:
        t0, c0 = time.perf_counter(), time.process_time()
        work()
        print(f"| {label} | {time.perf_counter() - t0:.2f} | {time.process_time() - c0:.2f} |")

    timed(
        "load prior + complete_from (6 joints)",
        lambda: rankfill.complete_from(take, list(A.SKETCH_KEEP), Prior.load(tmp)),
    )
    sketch = rankfill.complete_from(take, list(A.SKETCH_KEEP), Prior.load(tmp))
    if take.source_path is not None and take.source_path.suffix.lower() == ".amc":
        # every frame changed: the angles are solved for the sketch's positions
        timed("write the sketch as AMC", lambda: rankfill.write(sketch, tmp.with_suffix(".amc")))
    holed = take.copy()
    holed.positions[:, take.point_names.index("lhumerus")] = np.nan
    timed("load prior + fill_with_prior (1 joint)", lambda: fill_with_prior(holed, Prior.load(tmp)))
    edited, pins = A.make_edit(take, np.random.default_rng(0))
    timed("repair_edit (no prior)", lambda: rankfill.repair_edit(edited, pins))
    loadavg = Path("/proc/loadavg")
    if loadavg.exists():
        print(f"\nload average (1, 5, 15 min): {' '.join(loadavg.read_text().split()[:3])}")


def figures(lib: dict[str, list[rankfill.Motion]], out: Path) -> None:
    """Stick figures every 50 frames (docs/figures/animation_*.png)."""
    from rankfill.prior import Prior
    from rankfill.viz.strip import plot_strip

    subject = "07" if "07" in lib else next(iter(lib))
    take = lib[subject][0]
    prior = Prior.build([m for s, ms in lib.items() if s != subject for m in ms])
    got = rankfill.complete_from(take, list(A.SKETCH_KEEP), prior)
    keep = np.zeros(take.missing.shape, dtype=bool)
    keep[:, [take.point_names.index(n) for n in A.SKETCH_KEEP]] = True
    plot_strip(
        take,
        out / "animation_sketch.png",
        missing=~keep,
        recovered=got,
        label="captured",
        title=f"complete_from: 6 kept joints, prior from other subjects ({_name(take)})",
    )
    edited, pins = A.make_edit(take, np.random.default_rng(1))
    fixed = rankfill.repair_edit(edited, pins)
    plot_strip(
        take,
        out / "animation_repair.png",
        label="original",
        rows=[("edited", edited, "tab:red"), ("repaired", fixed, "tab:green")],
        title=f"repair_edit ({_name(take)})",
    )
    print(f"figures in {out}")


def _name(m: rankfill.Motion) -> str:
    return m.source_path.stem if m.source_path else "take"


def main(argv: list[str]) -> None:
    data = Path(argv[0]) if argv and not argv[0].isalpha() else Path("../shared/data")
    which = [a for a in argv if a.isalpha()] or ["sketch", "whole", "repair", "time"]
    lib = A.load_cmu(data / "cmu" / "asf_amc")
    print(f"{sum(len(v) for v in lib.values())} takes of {len(lib)} subjects")
    if "sketch" in which:
        table(
            "sketch: 6 kept joints, mean per-joint error of the 25 produced (mm)",
            A.sketch(lib),
            ["rankfill_mm", "no_local_mm", "ridge_mm", "5-NN_mm", "max_bone_error_mm", "seconds"],
        )
    if "whole" in which:
        table(
            "whole joint missing for the take: RMSE of that joint (mm)",
            A.whole_point(lib),
            ["rmse_mm", "seconds"],
        )
    if "repair" in which:
        rows = A.repair(lib)
        table(
            "edit repair: RMSE to the original (mm)",
            rows,
            [
                "edited_rmse_mm",
                "repaired_rmse_mm",
                "cut",
                "untouched_rmse_mm",
                "recall",
                "precision",
                "max_bone_error_mm",
                "pins_exact",
                "validity_before_mm",
                "validity_after_mm",
                "seconds",
            ],
        )
        cuts = np.array([r.values["cut"] for r in rows])
        print(
            f"\ncut (edited / repaired RMSE): median {np.median(cuts):.3g}, min {cuts.min():.3g},"
            f" max {cuts.max():.3g}; {int((cuts >= 3).sum())} of {cuts.size} takes at 3x or more"
        )
    if "time" in which:
        timing(lib, Path("/tmp/rankfill_bench.prior"))
    if "figures" in which:
        figures(lib, Path("docs/figures"))


if __name__ == "__main__":
    main(sys.argv[1:])
