"""Denoising: :func:`denoise` for motions (a new Motion and a report), :func:`denoise_matrix`
for matrices (a :class:`CompletionResult`).

``denoise(motion)`` runs rankfill's default denoiser (``method="auto"``, the registered
``lowrank-smooth``): the noise level is estimated from the data, the motion is smoothed in time
along its principal components across points and shrunk band by band of frequencies, a
skeleton's bones keep their length, and no point's RMS change exceeds twice its noise level;
gaps stay gaps. The baselines a biomechanist uses are methods too (``butterworth`` with
Winter's cutoff, ``gcvspl``, ``savgol``, ``tsvd-denoise``), as is the paper's ``svt-box``.

``denoise_matrix`` is the paper's problem (2)-(3): given a noisy observation ``M``, a guess
``sigma_hat`` of the noise level and the set of entries that may be noisy, find the lowest-rank
``X`` (approximated, as SVT does, by ``tau ||X||_* + 1/2 ||X||_F^2``) with

    |X_ij - M_ij| <= sigma_hat     where noise may be (the paper's Omega, constraint (2))
     X_ij = M_ij                   on the trusted entries (Omega^c, constraint (3)).

The trusted entries are named by ``confident``: True means "this entry is clean, keep it"
(Omega^c); False means "this entry may be noisy, keep it within ``+- sigma_hat``" (Omega).
Without ``confident`` every entry may be noisy.
"""

from __future__ import annotations

import numbers
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError
from .motion import Motion
from .solvers import complete, solver_spec, validate
from .solvers.result import CompletionResult
from .units import conversion_factor
from .windows import span_weights, windows

#: What ``method="auto"`` runs.
AUTO_DENOISER = "lowrank-smooth"
#: The default denoiser's working memory grows with points x frames (a dozen candidate
#: estimates of the whole matrix and their probes: 3 GB for 100 markers x 20 000 frames, 15 GB
#: for 100 000). A longer take is denoised in windows of about this many point-frames (at
#: least :data:`MIN_WINDOW_FRAMES` frames), overlapping by :data:`WINDOW_OVERLAP_FRAMES` and
#: blended linearly (:mod:`rankfill.windows`), so that memory is bounded by the window.
WINDOW_SAMPLES = 600_000
MIN_WINDOW_FRAMES = 2_000
WINDOW_OVERLAP_FRAMES = 300
#: ``svt-box`` refuses a ``sigma_hat`` above this share of the data's spread (the standard
#: deviation of all observed coordinates): a box that wide says the units are wrong (e.g. a
#: ``sigma_hat`` meant in mm on a file in metres), and SVT then shrinks the motion to zero.
MAX_SIGMA_HAT_SPREAD = 0.5
#: A noise level (standard deviation) above this many mm is warned about: marker and joint
#: jitter is 0.1-5 mm, so such a level is most likely meant in other units (``sigma_hat``,
#: a box of about two standard deviations, is warned about above twice this).
PLAUSIBLE_NOISE_MM = 20.0


@dataclass
class DenoiseReport:
    """What :func:`denoise` did to a motion (``motion.report`` of its result).

    Lengths are in the motion's ``units``; ``*_mm`` fields in millimetres. ``noise_level`` is
    the median over coordinates of the estimated (or given) noise standard deviation;
    ``noise_level_per_point`` the RMS of each point's three coordinates' estimates, keyed by
    name (a name the motion uses twice: the repeats as ``NAME_2``, ... as the text writers name
    them). ``rms_change`` is per coordinate (as the noise levels) over the samples observed
    before and after; ``max_change`` the largest 3-D distance a sample moved, in memory (a C3D
    written with integer storage rounds it again to its scale). ``guarded_points`` are the
    points whose RMS change the guard pulled back to twice their noise level.

    Attributes
    ----------
    method
        The method that ran (``"lowrank-smooth"`` for ``auto``, ``"butterworth"``, ...).
    units
        The motion's length unit.
    noise_level, noise_level_mm
        Median estimated (or given) noise standard deviation, in ``units`` and in mm; None
        for methods that use none.
    noise_level_per_point
        Each point's noise level (RMS of its coordinates' estimates), keyed by name.
    rms_change, rms_change_mm
        RMS change per coordinate over the samples observed before and after.
    max_change
        Largest 3-D distance a sample moved, in ``units``.
    changed_samples, filled_samples
        Samples that changed; samples filled (0: gaps stay gaps).
    guarded_points
        Points the guard pulled back.
    solver
        What the solver reported.
    seconds
        Wall time.
    """

    method: str
    units: str
    noise_level: float | None = None
    noise_level_mm: float | None = None
    noise_level_per_point: dict[str, float] = field(default_factory=dict)
    rms_change: float = 0.0
    rms_change_mm: float = 0.0
    max_change: float = 0.0
    changed_samples: int = 0
    filled_samples: int = 0
    guarded_points: list[str] = field(default_factory=list)
    solver: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "method": self.method,
            "units": self.units,
            "noise_level": self.noise_level,
            "noise_level_mm": self.noise_level_mm,
            "noise_level_per_point": self.noise_level_per_point,
            "rms_change": self.rms_change,
            "rms_change_mm": self.rms_change_mm,
            "max_change": self.max_change,
            "changed_samples": self.changed_samples,
            "filled_samples": self.filled_samples,
            "guarded_points": self.guarded_points,
            "solver": self.solver,
            "seconds": self.seconds,
        }


def _matrix_mask(mask: ArrayLike, motion: Motion, what: str) -> NDArray[np.bool_]:
    """A per-sample ``(n_frames, n_points)`` or matrix-shaped ``(3P, F)`` mask as a matrix."""
    m = np.asarray(mask)
    if m.dtype != bool:
        raise InputError(f"{what} must be a boolean mask, got dtype {m.dtype}")
    per_sample = (motion.n_frames, motion.n_points)
    mat_shape = (3 * motion.n_points, motion.n_frames)
    if m.shape == per_sample:
        return np.ascontiguousarray(np.repeat(m.T, 3, axis=0))
    if m.shape == mat_shape:
        return m.copy()
    raise InputError(
        f"{what} must have shape {per_sample} (frames x points) or {mat_shape} (the matrix "
        f"layout of Motion.to_matrix()), got {m.shape}"
    )


def _matrix_values(value: ArrayLike, motion: Motion, what: str) -> NDArray[np.float64] | float:
    v = np.asarray(value, dtype=np.float64)
    if v.ndim == 0:
        return float(v)
    per_sample = (motion.n_frames, motion.n_points)
    if v.shape == per_sample:
        return np.ascontiguousarray(np.repeat(v.T, 3, axis=0))
    if v.shape == (3 * motion.n_points, motion.n_frames):
        return v
    raise InputError(f"{what} must be a number or have shape {per_sample}, got {v.shape}")


def check_sigma_hat(
    sigma_hat: ArrayLike, matrix: ArrayLike, units: str | None = None, *, name: str = "sigma_hat"
) -> None:
    """Refuse a ``sigma_hat`` (or, with ``name``, another noise level such as ``sigma``) that
    cannot be a noise level of this data (negative, or wider than
    :data:`MAX_SIGMA_HAT_SPREAD` of the data's spread)."""
    try:
        eps = np.asarray(sigma_hat, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(
            f"{name} must be a number or an array of numbers, got {sigma_hat!r}"
        ) from None
    if not np.isfinite(eps).all() or (eps < 0).any():
        raise InputError(f"{name} must be finite and >= 0")
    m = np.asarray(matrix, dtype=np.float64)
    vals = m[np.isfinite(m)]
    spread = float(np.std(vals)) if vals.size else 0.0
    top = float(eps.max()) if eps.size else 0.0
    if spread > 0 and top > MAX_SIGMA_HAT_SPREAD * spread:
        unit = f" {units}" if units else ""
        effect = (
            "svt-box would shrink the motion towards zero"
            if name == "sigma_hat"
            else "a denoiser told so would move every point by about that much"
        )
        raise InputError(
            f"{name} {top:g}{unit} is larger than {MAX_SIGMA_HAT_SPREAD:g} x the data's spread "
            f"({spread:.3g}{unit}): it cannot be a noise level of this data (wrong units?); "
            + effect
        )


def _warn_implausible(motion: Motion, level: ArrayLike | None, name: str, boxes: float) -> None:
    """Warn when a noise level (``boxes`` standard deviations wide) is more mm than any
    capture system's jitter (:data:`PLAUSIBLE_NOISE_MM`): other units than meant, most likely."""
    if level is None:
        return
    try:
        top = float(np.max(np.asarray(level, dtype=np.float64)))
    except (TypeError, ValueError):
        return  # refused by name where it is checked
    mm = top * (1.0 if name == "sigma_mm" else conversion_factor(motion.units, "mm"))
    if np.isfinite(mm) and mm > boxes * PLAUSIBLE_NOISE_MM:
        shown = f"{top:g} mm" if name == "sigma_mm" else f"{top:g} {motion.units} = {mm:.3g} mm"
        warnings.warn(
            f"{name} {shown} is far above the jitter of any capture system (0.1-5 mm): is it "
            f"meant in other units? (the motion is in {motion.units}; sigma_mm= takes mm)",
            stacklevel=3,
        )


def denoise_matrix(
    matrix: ArrayLike,
    sigma_hat: ArrayLike | None = None,
    *,
    confident: ArrayLike | None = None,
    method: str = "svt-box",
    **params: Any,
) -> CompletionResult:
    """Remove noise from a matrix: the paper's box-constrained SVT, or any registered method.

    Parameters
    ----------
    matrix
        ``(n1, n2)``; NaN entries are missing: they carry no constraint (``svt-box`` gives its
        iterate there, which for a long run or a whole missing column shrinks towards 0).
    sigma_hat
        ``svt-box`` only (required there): every entry that may be noisy is kept within
        ``+- sigma_hat`` of its value (the paper uses twice the noise's standard deviation). A
        number or an array of the matrix's shape. Refused when larger than half the data's
        spread (:func:`check_sigma_hat`).
    confident
        ``svt-box`` only: boolean mask of the entries known to be clean, matched exactly (the
        paper's Omega^c). Default: every entry is boxed.
    method
        ``"svt-box"``, a denoiser (``lowrank-smooth``, ``butterworth``, ``gcvspl``, ``savgol``,
        ``tsvd-denoise``) or a completion method such as ``"tsvd"`` with ``rank=3`` (the paper's
        truncated-SVD baseline).
    **params
        Passed to the method (``tau``, ``delta``, ``tol``, ``max_iter`` for ``"svt-box"``).

    Returns
    -------
    CompletionResult
        The method's record; for ``"svt-box"`` ``info["kkt"]`` holds the constraint check.
    """
    if isinstance(matrix, Motion):
        raise InputError("denoise_matrix takes a matrix; for a Motion use rankfill.denoise")
    m = np.array(matrix, dtype=np.float64, copy=True)
    if m.ndim != 2:
        raise InputError(f"denoise_matrix needs a 2-D matrix, got shape {m.shape}")
    observed = np.isfinite(m)
    if method != "svt-box":
        if sigma_hat is not None or confident is not None:
            raise InputError(
                f"method {method!r} takes no constraints; sigma_hat and confident apply to "
                "'svt-box'"
            )
        return complete(m, observed, method=method, **params)
    if sigma_hat is None:
        raise InputError("method 'svt-box' needs sigma_hat, the guessed noise level")
    taken = sorted({"eps", "box"} & set(params))
    if taken:
        raise InputError(
            f"denoise_matrix sets svt-box's {' and '.join(taken)} from sigma_hat and confident; "
            "give those (or call rankfill.complete(method='svt-box', eps=..., box=...))"
        )
    validate(m, observed)  # before the data's spread is taken
    check_sigma_hat(sigma_hat, m)
    if confident is None:
        trusted = np.zeros_like(observed)
    else:
        trusted = np.asarray(confident)
        if trusted.dtype != bool or trusted.shape != m.shape:
            raise InputError(
                f"confident must be a boolean mask of shape {m.shape}, got "
                f"{trusted.dtype} {trusted.shape}"
            )
    eps = np.asarray(sigma_hat, dtype=np.float64)
    return complete(m, observed, method=method, eps=eps, box=~trusted, **params)


def denoise(
    motion: Motion,
    method: str = "auto",
    *,
    sigma: float | None = None,
    sigma_mm: float | None = None,
    sigma_hat: ArrayLike | None = None,
    confident: ArrayLike | None = None,
    **options: Any,
) -> Motion:
    """Remove noise from a motion.

    Parameters
    ----------
    motion
        The motion; NaN samples are gaps and stay gaps, with every method (``svt-box``'s
        iterate would put a long gap near the origin: :func:`rankfill.fill` fills them).
    method
        ``"auto"`` (rankfill's ``lowrank-smooth``), ``"butterworth"`` (zero-lag, Winter's
        cutoff; the motion's frame rate is passed), ``"gcvspl"``, ``"savgol"``,
        ``"tsvd-denoise"`` or ``"svt-box"`` (the paper's).
    sigma, sigma_mm
        Noise level (standard deviation) in the motion's units or in millimetres, for the
        methods that use one (``auto``, ``lowrank-smooth``, ``tsvd-denoise``). Default:
        estimated from the data.
    sigma_hat, confident
        ``svt-box`` only: the box half-width in the motion's units and the samples known to be
        clean (``(n_frames, n_points)`` or matrix-shaped), as in :func:`denoise_matrix`.
    **options
        Passed to the method (e.g. ``cutoff=6.0`` for ``butterworth``).

    Returns
    -------
    Motion
        A new motion; ``report`` is a :class:`DenoiseReport`.
    """
    if not isinstance(motion, Motion):
        raise InputError(
            "rankfill.denoise takes a Motion; for a matrix use rankfill.denoise_matrix"
        )
    t0 = time.perf_counter()
    name = AUTO_DENOISER if method == "auto" else method
    spec = solver_spec(name)
    if spec.kind != "denoiser":
        raise InputError(
            f"{method!r} is a gap-filling method (use rankfill.fill); denoisers: auto, "
            "lowrank-smooth, butterworth, gcvspl, savgol, tsvd-denoise, svt-box"
        )
    if sigma is not None and sigma_mm is not None:
        raise InputError("give the noise level once: sigma (the motion's units) or sigma_mm")
    for label, value in (("sigma", sigma), ("sigma_mm", sigma_mm)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
            raise InputError(f"{label} must be a number, got {value!r}")
    level = sigma if sigma_mm is None else sigma_mm * conversion_factor("mm", motion.units)
    matrix = motion.to_matrix()
    observed = np.isfinite(matrix)
    if not observed.any():
        raise InputError("no point is observed in any frame: nothing to denoise")
    opts = dict(options)
    if "frame_rate" in spec.options:
        opts.setdefault("frame_rate", motion.frame_rate)
    if "units" in spec.options:
        # The gaps' completion before denoising holds distances to a tolerance in mm: a
        # guess from the matrix alone takes a take in cm or inches for mm.
        opts.setdefault("units", motion.units)
    if (
        spec.uses_constraints
        and motion.skeleton is not None
        and motion.skeleton.edges
        and "edges" not in opts
    ):
        # A skeleton's bones keep their length: the denoiser projects onto that (auto).
        opts["edges"] = [tuple(e) for e in motion.skeleton.edges]
        known = _stated_lengths(motion)
        if known is not None and "lengths" not in opts:
            opts["edges"], opts["lengths"] = known
    if level is not None:
        if "sigma" not in spec.options:
            raise InputError(f"method {method!r} takes no noise level (sigma / sigma_mm)")
        if not level > 0:
            raise InputError(f"the noise level must be > 0, got {level!r}")
        given = "sigma" if sigma_mm is None else "sigma_mm"
        check_sigma_hat(
            level if sigma_mm is None else sigma_mm,
            matrix if sigma_mm is None else matrix * conversion_factor(motion.units, "mm"),
            motion.units if sigma_mm is None else "mm",
            name=given,
        )
        opts["sigma"] = float(level)
        _warn_implausible(motion, level if sigma_mm is None else sigma_mm, given, 1.0)
    if name == "svt-box" and sigma_hat is not None:
        check_sigma_hat(sigma_hat, matrix, motion.units)  # a refusal comes without a warning
        _warn_implausible(motion, sigma_hat, "sigma_hat", 2.0)
    if name == "svt-box":
        return _svt_box(motion, matrix, observed, sigma_hat, confident, opts, t0)
    if sigma_hat is not None or confident is not None:
        raise InputError(f"sigma_hat and confident apply to 'svt-box', not {method!r}")
    try:
        result = _solve(matrix, observed, name, opts)
    except np.linalg.LinAlgError as exc:
        # Finite but astronomically large values (1e300) overflow the decompositions.
        big = float(np.nanmax(np.abs(matrix))) if observed.any() else 0.0
        raise InputError(
            f"{method} could not decompose this motion ({exc}; largest |value| {big:.3g}"
            f" {motion.units}): are the coordinates real positions?"
        ) from None
    values = np.where(observed, result.matrix, np.nan)
    _refuse_collapse(values, matrix, observed, method)
    out = Motion.from_matrix(values, motion)
    out.report = _report(method, motion, out, result, level, t0)
    return out


def _solve(
    matrix: NDArray[np.float64], observed: NDArray[np.bool_], name: str, opts: dict[str, Any]
) -> CompletionResult:
    """``complete(matrix, observed, method=name, **opts)``, by windows of frames for the default
    denoiser on a long take (:data:`WINDOW_SAMPLES`); the windows' reports are merged."""
    n_points, n_frames = max(1, matrix.shape[0] // 3), matrix.shape[1]
    win = max(MIN_WINDOW_FRAMES, WINDOW_SAMPLES // n_points)
    if name != AUTO_DENOISER or n_frames <= win + WINDOW_OVERLAP_FRAMES:
        return complete(matrix, observed, method=name, **opts)
    spans = windows(n_frames, win, WINDOW_OVERLAP_FRAMES)
    total = np.zeros(matrix.shape)
    weight = np.zeros(n_frames)
    parts = []
    for i, (a, b) in enumerate(spans):
        res = complete(matrix[:, a:b], observed[:, a:b], method=name, **opts)
        w = span_weights(spans, i)
        # Only observed samples are kept: a row a window never sees is NaN there, unused.
        total[:, a:b] += np.nan_to_num(res.matrix) * w
        weight[a:b] += w
        parts.append(res)
    first = parts[0]
    sigmas = [np.asarray(p.info.get("point_sigma", []), dtype=np.float64) for p in parts]
    info = {
        **first.info,
        "windows": [[a, b] for a, b in spans],
        "sigma_median": float(np.median([p.info.get("sigma_median", np.nan) for p in parts])),
        "guarded_groups": sorted({int(g) for p in parts for g in p.info.get("guarded_groups", [])}),
    }
    if all(s.shape == sigmas[0].shape for s in sigmas):
        # Over the windows that saw each point (0: a window where it was never observed).
        sq = np.where(np.array(sigmas) > 0, np.square(sigmas), np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a point no window saw: NaN
            info["point_sigma"] = np.nan_to_num(np.sqrt(np.nanmean(sq, axis=0))).tolist()
    return CompletionResult(
        matrix=total / weight,
        rank=max((p.rank for p in parts if p.rank is not None), default=None),
        n_iter=sum(p.n_iter for p in parts),
        converged=all(p.converged for p in parts),
        residual=max(p.residual for p in parts),
        seconds=sum(p.seconds for p in parts),
        method=first.method,
        params=first.params,
        message=f"{first.message} (first of {len(spans)} windows of about {win} frames)",
        info=info,
    )


def _refuse_collapse(
    values: NDArray[np.float64],
    matrix: NDArray[np.float64],
    observed: NDArray[np.bool_],
    method: str,
) -> None:
    """Never hand back a motion a solver shrank to (nearly) nothing."""
    data = np.abs(matrix[observed])
    res = np.abs(values[observed])
    if (
        data.size
        and data.max() > 0
        and not (np.isfinite(res).all() and res.max() > 1e-6 * data.max())
    ):
        raise InputError(
            f"{method} shrank the motion to zero (rank 0): nothing written; the noise level or "
            "the threshold is far too large for this data's scale"
        )


def _report(
    method: str,
    before: Motion,
    after: Motion,
    result: CompletionResult,
    level: float | None,
    t0: float,
) -> DenoiseReport:
    from .io import unique_names
    from .solvers.filters import noise_level

    units = before.units
    to_mm = conversion_factor(units, "mm")
    both = ~before.missing & ~after.missing
    diff = (after.positions - before.positions)[both]
    dist = np.linalg.norm(diff, axis=1)
    per_row = noise_level(before.to_matrix())
    with warnings.catch_warnings():
        # Points too short to estimate a noise level give NaN, said as "not estimated".
        warnings.simplefilter("ignore", RuntimeWarning)
        per_point = np.sqrt(np.nanmean(per_row.reshape(-1, 3) ** 2, axis=1))
        used = (
            level
            if level is not None
            else result.info.get("sigma_median", float(np.nanmedian(per_point)))
        )
    if len(result.info.get("point_sigma", ())) == before.n_points:
        # The levels the guard held each point to (the estimates, floored for a point whose
        # own is 0): the report says what the denoiser used.
        used_levels = np.asarray(result.info["point_sigma"], dtype=np.float64)
        per_point = np.where(np.isfinite(per_point), used_levels, np.nan)
    names = unique_names(before.point_names)  # a name used twice is two points
    guarded = [names[int(i)] for i in result.info.get("guarded_groups", [])]
    rms = float(np.sqrt(np.mean(diff**2))) if diff.size else 0.0
    return DenoiseReport(
        method=method,
        units=units,
        noise_level=None if used is None or not np.isfinite(used) else float(used),
        noise_level_mm=None if used is None or not np.isfinite(used) else float(used) * to_mm,
        noise_level_per_point={
            n: float(v) for n, v in zip(names, per_point, strict=True) if np.isfinite(v)
        },
        rms_change=rms,
        rms_change_mm=rms * to_mm,
        max_change=float(dist.max()) if dist.size else 0.0,
        changed_samples=int(np.count_nonzero(dist > 0)),
        filled_samples=int((after.filled & ~before.filled).sum()),
        guarded_points=guarded,
        solver=result.summary(),
        seconds=time.perf_counter() - t0,
    )


def _svt_box(
    motion: Motion,
    matrix: NDArray[np.float64],
    observed: NDArray[np.bool_],
    sigma_hat: ArrayLike | None,
    confident: ArrayLike | None,
    opts: dict[str, Any],
    t0: float,
) -> Motion:
    if sigma_hat is None:
        raise InputError("method 'svt-box' needs sigma_hat, the guessed noise level")
    eps: Any = _matrix_values(sigma_hat, motion, "sigma_hat")
    check_sigma_hat(eps, matrix, motion.units)
    trusted = (
        np.zeros_like(observed)
        if confident is None
        else _matrix_mask(confident, motion, "confident")
    )
    result = complete(matrix, observed, method="svt-box", eps=eps, box=~trusted, **opts)
    values = result.matrix
    _refuse_collapse(values, matrix, observed, "svt-box")
    # The solver meets the boxes to its relative tolerance only; a user asked that no sample
    # moves by more than sigma_hat and that trusted samples stay, so project onto that.
    lo = np.where(trusted, matrix, matrix - eps)
    hi = np.where(trusted, matrix, matrix + eps)
    projected = np.where(observed, np.clip(values, lo, hi), values)
    moved = np.abs(projected - values)[observed]
    result.info["projected_entries"] = int(np.count_nonzero(moved > 0))
    result.info["max_projection"] = float(moved.max()) if moved.size else 0.0
    # The input's gaps stay gaps: nothing boxes them, and the SVT iterate of the uncentred
    # matrix shrinks them towards 0 (a frame missing for every point came back at the origin,
    # a 20-frame gap 1.8 m off); `rankfill.fill` fills them, with an error predicted for each.
    projected[~observed] = np.nan
    out = Motion.from_matrix(projected, motion, filled=motion.filled & ~motion.missing)
    out.report = _report("svt-box", motion, out, result, None, t0)
    return out


def _stated_lengths(motion: Motion) -> tuple[list[tuple[int, int]], list[float]] | None:
    """The skeleton's bones of non-zero length and their stated lengths, when the motion's
    samples have those lengths (ASF and BVH skeletons, whose positions come from them); None
    otherwise, and the denoiser takes each bone's median length in its estimate.

    A stated length that is not the data's (a skeleton given by hand) would pull every frame
    onto it, so the lengths are used only when every bone's measured median is within 1e-6 of
    its stated length. A bone of length 0 (BVH joints placed on their parent) has no direction
    to hold and is left to the smoothing.
    """
    skel = motion.skeleton
    if skel is None or skel.lengths is None:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a bone never seen whole
        measured = np.nanmedian(skel.edge_lengths(motion.positions), axis=0)
    stated = np.asarray(skel.lengths, dtype=np.float64)
    seen = np.isfinite(measured)
    off = np.abs(measured[seen] - stated[seen]) > 1e-6 * np.maximum(stated[seen], 1e-300)
    if not seen.any() or off.any():
        return None
    keep = np.flatnonzero(stated > 0)
    edges = [(int(skel.edges[i][0]), int(skel.edges[i][1])) for i in keep]
    return edges, [float(stated[i]) for i in keep]


__all__ = ["AUTO_DENOISER", "DenoiseReport", "check_sigma_hat", "denoise", "denoise_matrix"]
