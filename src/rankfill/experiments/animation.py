"""Leave-subjects-out evaluations of the animator applications on CMU ASF/AMC takes.

For each subject: a :class:`~rankfill.prior.Prior` is built from the *other* subjects' takes
and used on this subject's takes.

* ``sketch``: 6 joints kept (root, head, both hands, both feet), the other 25 produced by
  :func:`rankfill.complete_from`; side by side, a ridge regression from the kept joints'
  heading-normalised coordinates and a 5-nearest-neighbour pose lookup, both on the same
  library in the same normalisation. Mean per-joint position error of the produced joints (mm).
* ``whole_point``: one joint removed for the whole take, filled by
  :func:`rankfill.prior.fill_with_prior`; RMSE (mm) of the removed joint.
* ``repair``: X' = X + smooth random perturbations (20-100 mm) on a few joints over some
  frames, a few entries pinned to X; :func:`rankfill.repair_edit`; RMSE to X before/after and
  on the samples the edit left alone, how many edited samples were released (recall) and how
  many released samples were edited (precision), bone-length error, pins kept.
"""

from __future__ import annotations

import glob
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..motion import Motion
from ..prior import Prior, normalise, rotate_z, to_z_up, up_axis
from ..units import conversion_factor

Array = NDArray[np.float64]

SKETCH_KEEP = ("root", "head", "lhand", "rhand", "lfoot", "rfoot")
#: The edit bench's detection figures count a sample as edited beyond this (mm).
DETECT_MM = 5.0
CMU_DIR = Path("/work/shared/data/cmu/asf_amc")


def load_cmu(
    root: str | Path = CMU_DIR, max_takes_per_subject: int | None = None
) -> dict[str, list[Motion]]:
    """CMU takes by subject (the folder names), each read with its subject's ASF."""
    from .. import io

    out: dict[str, list[Motion]] = {}
    for asf in sorted(glob.glob(os.path.join(str(root), "*", "*.asf"))):
        folder = os.path.dirname(asf)
        amcs = sorted(glob.glob(os.path.join(folder, "*.amc")))[:max_takes_per_subject]
        if amcs:
            out[os.path.basename(folder)] = [io.read(a, skeleton=asf) for a in amcs]
    return out


def _mm(motion: Motion) -> float:
    return conversion_factor(motion.units, "mm")


def _baselines(prior: Prior, keep_idx: list[int], motion: Motion) -> dict[str, Array]:
    """Ridge (coordinates only) and 5-NN predictions of the other points, world z-up."""
    obs = sorted(keep_idx)
    pred = [i for i in range(prior.n_points) if i not in set(obs)]
    x = prior.frames.astype(np.float64)
    ref = prior.reference[obs]
    co, cp = [], []
    for s, e in zip(prior.take_start[:-1], prior.take_start[1:], strict=True):
        c, fr = normalise(x[s:e, obs], ref)
        co.append(c.reshape(len(c), -1))
        cp.append((rotate_z(x[s:e, pred] - fr.centre, -fr.theta) / fr.size).reshape(len(c), -1))
    f = np.concatenate(co)
    y = np.concatenate(cp)
    names = [prior.point_names[i] for i in obs]
    z = to_z_up(motion.positions[:, [motion.point_names.index(n) for n in names]], up_axis(motion))
    q, frame = normalise(z, ref)
    qf = q.reshape(len(q), -1)
    mu, my = f.mean(0), y.mean(0)
    fc = f - mu
    w = np.linalg.solve(fc.T @ fc + 1e-3 * len(f) * np.eye(f.shape[1]), fc.T @ (y - my))
    ridge = (qf - mu) @ w + my
    from scipy.spatial import cKDTree

    _, nn = cKDTree(f).query(qf, 5)
    knn = y[nn].mean(axis=1)
    out = {}
    for name, yy in (("ridge", ridge), ("5-NN", knn)):
        out[name] = frame.to_world(yy.reshape(len(q), len(pred), 3))
    return out


@dataclass
class Row:
    subject: str
    take: str
    n_frames: int
    values: dict[str, float]


def sketch(library: dict[str, list[Motion]], keep: Sequence[str] = SKETCH_KEEP) -> list[Row]:
    """Leave-one-subject-out sparse-control completion (see the module docstring)."""
    from ..animation import complete_from

    rows: list[Row] = []
    for subject, takes in library.items():
        others = [m for s, ms in library.items() if s != subject for m in ms]
        prior = Prior.build(others)
        kidx = prior.indices(list(keep))
        pred = [i for i in range(prior.n_points) if i not in set(kidx)]
        pred_names = [prior.point_names[i] for i in pred]
        for m in takes:
            truth = m.positions[:, [m.point_names.index(n) for n in pred_names]]
            mm = _mm(m)
            t0 = time.perf_counter()
            got = complete_from(m, keep, prior)
            secs = time.perf_counter() - t0
            vals = {
                "rankfill_mm": float(
                    np.linalg.norm(got.positions[:, pred] - truth, axis=2).mean() * mm
                ),
                "seconds": secs,
            }
            plain = complete_from(m, keep, prior, local=False)
            vals["no_local_mm"] = float(
                np.linalg.norm(plain.positions[:, pred] - truth, axis=2).mean() * mm
            )
            if got.skeleton is not None and got.skeleton.lengths is not None:
                dev = got.skeleton.edge_lengths(got.positions) - np.asarray(got.skeleton.lengths)
                vals["max_bone_error_mm"] = float(np.abs(dev).max() * mm)
            up = up_axis(m)
            truth_z = to_z_up(truth, up)
            for name, yz in _baselines(prior, kidx, m).items():
                vals[f"{name}_mm"] = float(np.linalg.norm(yz - truth_z, axis=2).mean() * mm)
            rows.append(Row(subject, _label(m), m.n_frames, vals))
    return rows


def whole_point(
    library: dict[str, list[Motion]],
    points: Sequence[str] = ("lhumerus", "rfemur", "thorax"),
) -> list[Row]:
    """Leave-one-subject-out: one point missing for the whole take, filled from the prior."""
    from ..prior import fill_with_prior

    rows: list[Row] = []
    for subject, takes in library.items():
        others = [m for s, ms in library.items() if s != subject for m in ms]
        prior = Prior.build(others)
        for m in takes:
            for name in points:
                i = m.point_names.index(name)
                holed = m.copy()
                holed.positions[:, i] = np.nan
                t0 = time.perf_counter()
                got = fill_with_prior(holed, prior)
                secs = time.perf_counter() - t0
                d = np.linalg.norm(got.positions[:, i] - m.positions[:, i], axis=1)
                rmse = float(np.sqrt(np.mean(d**2)) * _mm(m))
                rows.append(
                    Row(
                        subject,
                        f"{_label(m)}:{name}",
                        m.n_frames,
                        {"rmse_mm": rmse, "seconds": secs},
                    )
                )
    return rows


def make_edit(
    motion: Motion, rng: np.random.Generator, n_joints: int = 3, n_pins: int = 20
) -> tuple[Motion, NDArray[np.bool_]]:
    """X' = X + smooth perturbations of 20-100 mm on ``n_joints`` joints over a span of frames;
    pins at X's true values on ``n_pins`` random samples of the perturbed joints."""
    from scipy.ndimage import gaussian_filter1d

    x = motion.positions.copy()
    f, p, _ = x.shape
    per_mm = 1.0 / _mm(motion)
    joints = rng.choice(np.arange(1, p), size=n_joints, replace=False)
    pins = np.zeros((f, p), dtype=bool)
    for j in joints:
        length = int(rng.integers(max(10, f // 6), max(11, f // 2)))
        start = int(rng.integers(0, max(1, f - length)))
        amp = rng.uniform(20, 100) * per_mm
        bump = np.sin(np.linspace(0, np.pi, length)) ** 2  # smooth rise and fall
        direction = gaussian_filter1d(rng.standard_normal((length, 3)), length / 6, axis=0)
        direction /= np.linalg.norm(direction, axis=1, keepdims=True) + 1e-12
        x[start : start + length, j] += amp * bump[:, None] * direction
        frames = rng.choice(np.arange(f), size=n_pins, replace=False)
        pins[frames, j] = True
    x[pins] = motion.positions[pins]
    return motion.replace(positions=x), pins


def repair(library: dict[str, list[Motion]], seed: int = 0, use_prior: bool = False) -> list[Row]:
    """Edit repair on every take (leave-one-subject-out prior when ``use_prior``)."""
    from ..animation import repair_edit

    rng = np.random.default_rng(seed)
    rows: list[Row] = []
    for subject, takes in library.items():
        prior = None
        if use_prior:
            prior = Prior.build([m for s, ms in library.items() if s != subject for m in ms])
        for m in takes:
            edited, pins = make_edit(m, rng)
            mm = _mm(m)
            t0 = time.perf_counter()
            got = repair_edit(edited, pins, prior=prior)
            secs = time.perf_counter() - t0
            skel = m.skeleton
            assert skel is not None and skel.lengths is not None
            bone = float(
                np.abs(skel.edge_lengths(got.positions) - np.asarray(skel.lengths)[None]).max() * mm
            )
            rep = got.fill_report
            moved = np.linalg.norm(edited.positions - m.positions, axis=2) * mm
            touched = moved > 0
            big = moved > DETECT_MM
            released = got.filled
            edited_rmse = _rms_mm(edited.positions, m)
            repaired_rmse = _rms_mm(got.positions, m)
            rows.append(
                Row(
                    subject,
                    _label(m),
                    m.n_frames,
                    {
                        "edited_rmse_mm": edited_rmse,
                        "repaired_rmse_mm": repaired_rmse,
                        "cut": edited_rmse / max(repaired_rmse, 1e-12),
                        # the repair's own damage: error on the samples the edit left alone
                        "untouched_rmse_mm": _rms_mm(got.positions, m, ~touched),
                        # samples moved more than DETECT_MM that were released, and released
                        # samples that the edit had moved at all
                        "recall": float((released & big).sum() / max(int(big.sum()), 1)),
                        "precision": float(
                            (released & touched).sum() / max(int(released.sum()), 1)
                        ),
                        "max_bone_error_mm": bone,
                        "pins_exact": float(
                            np.array_equal(got.positions[pins], edited.positions[pins])
                        ),
                        "validity_before_mm": rep.before.score * mm,
                        "validity_after_mm": rep.after.score * mm,
                        "seconds": secs,
                    },
                )
            )
    return rows


def _rms_mm(a: Array, truth: Motion, where: NDArray[np.bool_] | None = None) -> float:
    d = np.sum((a - truth.positions) ** 2, axis=2)
    if where is not None:
        if not where.any():
            return 0.0
        d = d[where]
    return float(np.sqrt(np.mean(d)) * _mm(truth))


def _label(m: Motion) -> str:
    return m.source_path.stem if m.source_path is not None else "take"


def summarise(rows: list[Row]) -> dict[str, Any]:
    """Mean over takes, mean over subjects (of per-subject means), median over takes."""
    keys = list(rows[0].values) if rows else []
    subjects = sorted({r.subject for r in rows})
    out: dict[str, Any] = {}
    for k in keys:
        vals = np.array([r.values[k] for r in rows])
        per = [np.mean([r.values[k] for r in rows if r.subject == s]) for s in subjects]
        out[k] = {
            "mean": float(vals.mean()),
            "median": float(np.median(vals)),
            "subject_mean": float(np.mean(per)),
            "max": float(vals.max()),
        }
    return out
