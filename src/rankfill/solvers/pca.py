"""``pca``: PCA gap filling from marker intercorrelations (Gløersen & Federolf 2016).

Gløersen Ø., Federolf P. (2016) Predicting missing marker trajectories in human motion data using
marker intercorrelations. PLoS ONE 11(3): e0152616, building on Federolf P. (2013) PLoS ONE
8(10): e78689. This module follows the published algorithm (its MATLAB supplement,
``PredictMissingMarkers``) step by step; the matrix here is rankfill's ``(3P, F)`` layout, the
transpose of the paper's frames-by-coordinates matrix.

1. **Moving reference.** The mean x, y and z trajectory of the markers that have no gap is
   subtracted from every marker (a coordinate system that moves with the subject) and added back
   at the end.
2. **Weights.** For a marker with gaps, the distance to every other marker is averaged over the
   frames where both are observed; marker ``j`` gets weight ``exp(-d_j**2 / (2 sigma**2))``
   (``sigma = weight_scale``, 200 mm in the paper) and the marker being reconstructed gets the
   small weight ``mm_weight`` (0.02), so that it hardly shapes the principal components.
3. **Normalisation.** Each coordinate is centred by its mean and divided by its standard
   deviation (population, ``ddof=0``) over the *complete* frames, then multiplied by its marker's
   weight. The same centring and scale are applied to ``M_zeros`` (all frames, gapped columns set
   to 0) and ``N_zeros`` (complete frames, gapped columns 0), whose gapped columns therefore stay
   0 after centring by ``mean(N_zeros)``.
4. **Reconstruction** (Federolf 2013, eq. 1). Principal components ``V`` of the complete frames
   and ``V0`` of the zeroed complete frames (SVD of the data / sqrt(n - 1)); the number of
   components kept is the smallest ``k`` whose cumulative sum of singular values reaches
   ``min_cum_sv`` (0.99) of the total, the larger of the two counts. Then
   ``R = M_zeros @ V0 @ (V.T @ V0) @ V.T``: project onto the zeroed basis, map into the full
   basis, back to coordinates. The normalisation is undone (``mean + R * std / weight``) and R
   replaces the gapped entries. The product pairs the i-th component of ``V0`` with the i-th
   of ``V``, so it depends on their signs, which an eigensolver leaves arbitrary; here each
   component of ``V0`` is given the sign that makes it point along its twin in ``V`` (the
   published code takes whatever MATLAB's ``svd`` returns).
5. **Strategy R2** (the paper's default, ``algorithm=2``): every marker with gaps is
   reconstructed on its own. Markers farther than ``distal_threshold`` (0.5) times the mean
   distance from it *and* having gaps are zeroed, as are markers whose gaps overlap its gaps; the
   training frames are the frames left complete. ``algorithm=1`` (R1) reconstructs all gapped
   markers at once with weights from the minimum distance to any gapped marker; it needs frames
   in which every marker is observed.

Generalisations (documented, the paper assumes whole markers missing in gait data):

- Any matrix works: rows are grouped into points of ``dims`` coordinates (3 when the row count
  is a multiple of 3, else 1). A point "has a gap in a frame" when any of its coordinates is
  unobserved; only the unobserved entries are replaced.
- When every marker has a gap (no gap-free marker for the moving reference), the reference is the
  mean over markers of the PCHIP-interpolated trajectories (any smooth reference works, as it is
  subtracted and added back).
- In a frame where every other useful marker is also missing, the reconstruction is the
  marker's training mean (relative to the moving reference), which is what the paper's code
  gives. Entries of a marker with no complete training frame at all cannot be reconstructed;
  they are filled by PCHIP over time and counted in ``info["n_fallback"]``.
- ``weight_scale`` is in the matrix's length units as given by ``units`` (default ``"mm"``, so
  200 means 200 mm as in the paper); pass ``units="m"`` for a matrix in metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..units import conversion_factor
from . import _glitch, register, settings_and_findings
from .interp import pchip_rows
from .result import CompletionResult

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Markers weighted below this are left out of a marker's reconstruction (R2).
NEGLIGIBLE_WEIGHT = 1e-6


def _pca(y: Array, gram: Array | None) -> tuple[Array, Array]:
    """Principal component vectors (columns) and singular values of ``y`` (already divided by
    ``sqrt(n - 1)``), from its Gram matrix ``y.T @ y`` when given."""
    if gram is None:
        # Fewer frames than coordinates (a short take, many markers): the thin SVD costs
        # O(n^2 d) where the d x d eigenproblem would cost O(d^3).
        _, s, vt = np.linalg.svd(y, full_matrices=False)
        return vt.T, s
    # The right singular vectors of the tall y are the eigenvectors of the small y^T y: the same
    # components as the paper's SVD, several times faster for long takes.
    w, v = np.linalg.eigh(gram)
    order = np.argsort(w)[::-1]
    return v[:, order], np.sqrt(np.clip(w[order], 0.0, None))


def _n_components(s: Array, min_cum_sv: float) -> int:
    total = s.sum()
    if total <= 0:
        return 1
    return int(np.searchsorted(np.cumsum(s), min_cum_sv * total - 1e-12 * total) + 1)


#: Singular values below this fraction of the largest are rounding: the Gram matrix's
#: eigenvalues are accurate to about 1e-16 of the largest, so its null directions come out
#: with singular values up to about 1e-8 of the largest.
RANK_TOLERANCE = 1e-6


def _rank(s: Array) -> int:
    """Components of ``s`` (descending singular values) above rounding, at least 1."""
    if s.size == 0 or s[0] <= 0:
        return 1
    return max(1, int(np.count_nonzero(s > RANK_TOLERANCE * s[0])))


def _mean_distances(pos: Array, obs_pt: BoolArray, markers: NDArray[np.intp]) -> Array:
    """Mean over frames (both observed) of the distance from each of ``markers`` to every point.

    ``pos`` is ``(F, P, dims)`` with NaN where unobserved; returns ``(len(markers), P)``.
    """
    n_frames, n_pts = obs_pt.shape
    tot = np.zeros((markers.size, n_pts))
    # Frames both points are observed in: an exact count, as one product of 0/1 matrices.
    o = obs_pt.astype(np.float64)
    cnt = o[:, markers].T @ o
    # One coordinate at a time, frames x points contiguous: the squared differences are summed
    # in the order x, y, z, as a sum over a trailing axis of 3 would, without its strides.
    coords = [np.where(obs_pt, pos[:, :, c], 0.0) for c in range(pos.shape[2])]
    # The distances are summed over frames in blocks (one sum per block of ``step`` frames, in
    # frame order) and computed a few frames at a time, so that the several passes over them
    # stay within the cache.
    step = max(1, 2_000_000 // max(1, markers.size * n_pts))
    few = max(1, min(step, 131_072 // max(1, markers.size * n_pts)))
    d = np.empty((min(few, n_frames), markers.size, n_pts))
    diff = np.empty_like(d)
    for block in range(0, n_frames, step):
        acc = np.zeros((markers.size, n_pts))
        for a in range(block, min(block + step, n_frames), few):
            n = min(few, block + step - a, n_frames - a)
            dd, df = d[:n], diff[:n]
            for c, x in enumerate(coords):
                part = x[a : a + n]
                np.subtract(part[:, markers, None], part[:, None, :], out=df)
                if c == 0:
                    np.multiply(df, df, out=dd)
                else:
                    df *= df
                    dd += df
            np.sqrt(dd, out=dd)
            # Both observed: the distances of the others are not counted.
            oo = o[a : a + n]
            dd *= oo[:, markers, None]
            dd *= oo[:, None, :]
            for frame in dd:
                acc += frame
        tot += acc
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.inf)


class _Reconstruction:
    """Federolf's reconstruction of the NaN columns ``gap_cols`` of ``data`` (frames x coords),
    prepared once for any marker weights.

    The training frames are the rows of ``data`` without NaN; they are centred and scaled by
    their standard deviation here, so that a weighting only multiplies columns: the weighted
    Gram matrix is the unweighted one times ``w w^T``, and the zeroed copy's (the paper's
    ``N_zeros``, gapped columns 0 after centring) is the same matrix with the gapped rows and
    columns set to 0. Only the rows ``want`` and the gapped columns are reconstructed: that is
    all a fill uses.
    """

    def __init__(self, data: Array, gap_cols: BoolArray, want: NDArray[np.intp]) -> None:
        complete = ~np.isnan(data).any(axis=1)
        self.ok = bool(complete.any())
        if not self.ok:
            return
        train = data[complete]
        n = train.shape[0]
        self.mean = train.mean(axis=0)
        std = train.std(axis=0)
        std[std == 0] = 1.0
        self.std = std
        self.gap_cols = gap_cols
        self.z = (train - self.mean) / std / np.sqrt(max(n - 1, 1))
        self.gram = self.z.T @ self.z if n >= train.shape[1] else None
        # M_zeros at the wanted rows: the gapped columns are 0 after centring.
        self.z_want = np.where(gap_cols[None, :], 0.0, (data[want] - self.mean) / std)

    def fill(self, weights_pt: Array, dims: int, min_cum_sv: float) -> Array:
        """The gapped columns at the wanted rows, for these point weights."""
        w = np.repeat(weights_pt, dims)
        gap = self.gap_cols
        if self.gram is not None:
            g = self.gram * np.outer(w, w)
            g0 = g.copy()
            g0[gap, :] = 0.0
            g0[:, gap] = 0.0
            v_full, s_full = _pca(self.z, g)
            v_zero, s_zero = _pca(self.z, g0)
        else:
            y = self.z * w
            y0 = y.copy()
            y0[:, gap] = 0.0
            v_full, s_full = _pca(y, None)
            v_zero, s_zero = _pca(y0, None)
        k = max(_n_components(s_full, min_cum_sv), _n_components(s_zero, min_cum_sv))
        # Never past either basis's rank: a component of zero variance (donors that move as
        # one, a zeroed gap's axes) is any vector of a null space, which rounding picks; on
        # c3d.org's sample28 a change of 1e-15 in the input moved a fill by 189 mm that way.
        k = min(k, _rank(s_full), _rank(s_zero))
        v_full, v_zero = v_full[:, :k], v_zero[:, :k]
        # Federolf's product pairs the i-th zeroed component with the i-th full one, so it
        # depends on their signs, which an eigensolver picks at random: a change of 1e-15 in
        # the input flipped one and moved a fill by 48 mm. Each zeroed component takes the
        # sign that points it along its full twin (the pairing the formula means).
        twin = np.einsum("ij,ij->j", v_full, v_zero)
        v_zero = v_zero * np.where(twin < 0, -1.0, 1.0)
        rec = (self.z_want * w) @ v_zero @ (v_full.T @ v_zero) @ v_full[gap].T
        return np.asarray(self.mean[gap] + rec * self.std[gap] / w[gap])


@dataclass
class _BridgeRows:
    """The frames a marker's bridge reads: ``anchors`` (sorted), every frame whose error it
    reads (``read``, sorted) and, per anchor, the complete frames at -k..k places from it in the
    complete frames' order (``around``, -1 beyond the ends)."""

    anchors: NDArray[np.intp]
    read: NDArray[np.intp]
    around: NDArray[np.intp]


def _rows_around(anchors: NDArray[np.intp], rows: NDArray[np.intp], k: int) -> NDArray[np.intp]:
    """For each anchor (an entry of ``rows``, sorted), the entries of ``rows`` at -k..k places
    from it: ``(anchors, 2k + 1)``, -1 beyond the ends."""
    at = np.searchsorted(rows, anchors)[:, None] + np.arange(-k, k + 1)[None, :]
    inside = (at >= 0) & (at < rows.size)
    return np.where(inside, rows[np.clip(at, 0, max(rows.size - 1, 0))], -1).astype(np.intp)


class _AnchorErrors:
    """The reconstruction error to bridge at each anchor of a marker's gaps ``gap``: the
    anchor's own, or where the samples next to the gap are glitches
    (:mod:`rankfill.solvers._glitch`), that of the first steady frame outward.

    What does not depend on the weights of the reconstruction (the frames read around each
    anchor, and where the observed trajectory ``obs`` (dims x ``rows.read``) breaks) is found
    once per marker and drop set, for every weight width.
    """

    def __init__(self, obs: Array, rows: _BridgeRows, gap: NDArray[np.intp]) -> None:
        anchors, around = rows.anchors, rows.around
        self.obs = obs
        self.own_at = np.searchsorted(rows.read, anchors)
        k = (around.shape[1] - 1) // 2
        self.long_gap: NDArray[np.bool_] | None = None
        self.obs_breaks: NDArray[np.bool_] | None = None
        if not anchors.size or k < 2:
            return
        # Outward: away from the nearer gap frame.
        nxt = np.searchsorted(gap, anchors)
        after = np.where(nxt < gap.size, gap[np.minimum(nxt, gap.size - 1)] - anchors, np.inf)
        before = np.where(nxt > 0, anchors - gap[np.maximum(nxt - 1, 0)], np.inf)
        step = np.where(after < before, -1, 1)
        # Only beside a gap long enough that a glitch's error would run far into it: a short
        # gap's fill is its anchors (a spike's, which clean confirms by it).
        cut = np.flatnonzero(np.diff(gap) != 1)
        starts = gap[np.concatenate([[0], cut + 1])]
        stops = gap[np.concatenate([cut, [gap.size - 1]])] + 1
        run = np.clip(
            np.searchsorted(starts, anchors, side="right") - (step > 0), 0, starts.size - 1
        )
        long_gap = (stops[run] - starts[run]) >= _glitch.MIN_GAP
        if not long_gap.any():
            return
        self.long_gap = long_gap
        cols = k + step[:, None] * np.arange(k + 1)[None, :]  # places 0, 1, ..., k outward
        self.chain = np.take_along_axis(around, cols, axis=1)  # (anchors, k + 1) frames
        self.inward = np.take_along_axis(
            around, k - step[:, None] * np.arange(k + 1)[None, :], axis=1
        )
        self.where_out = np.searchsorted(
            rows.read, np.where(self.chain >= 0, self.chain, rows.read[0])
        )
        self.where_in = np.searchsorted(
            rows.read, np.where(self.inward >= 0, self.inward, rows.read[0])
        )

    def _breaks(self, x: Array) -> NDArray[np.bool_]:
        """Where ``x`` (dims x read) breaks at each anchor, place by place outward; the
        spread is read on both sides of the anchor (row by row: each anchor's own)."""
        out_d2 = _glitch.second_differences(x[:, self.where_out], self.chain)
        in_d2 = _glitch.second_differences(x[:, self.where_in], self.inward)
        return _glitch.breaks(out_d2, np.concatenate([out_d2, in_d2], axis=1))

    def __call__(self, err: Array) -> Array:
        """The errors to bridge (dims x anchors), from the errors ``err`` at the read rows."""
        own = err[:, self.own_at]
        if self.long_gap is None:
            return own
        # A glitch of the marker's own samples breaks both its trajectory's course and the
        # reconstruction error's; fast movement or a donor's glitch only one of them.
        glitch = self._breaks(err) & self.long_gap[:, None]
        hit = np.flatnonzero(glitch[:, 0])
        if not hit.size:
            return own
        if self.obs_breaks is None:
            self.obs_breaks = self._breaks(self.obs)
        shift = np.zeros(self.own_at.size, dtype=np.intp)
        shift[hit] = _glitch.shifts(glitch[hit] & self.obs_breaks[hit])
        pick = err[:, self.where_out[np.arange(self.own_at.size), shift]]
        return np.where((shift > 0)[None, :], pick, own)


def _bridge_rows(frames: NDArray[np.intp], seen: NDArray[np.intp]) -> NDArray[np.intp]:
    """The rows of ``seen`` that linear interpolation at ``frames`` reads: each frame's nearest
    seen row on either side (the end rows where a frame lies beyond them)."""
    if not seen.size:
        return seen
    at = np.searchsorted(seen, frames)
    last = seen.size - 1
    near = np.concatenate([seen[np.clip(at - 1, 0, last)], seen[np.clip(at, 0, last)]])
    return np.unique(near)


@register("pca")
def pca(
    matrix: Array,
    mask: BoolArray,
    *,
    algorithm: int = 2,
    weight_scale: float = 200.0,
    units: str = "mm",
    mm_weight: float = 0.02,
    distal_threshold: float = 0.5,
    min_cum_sv: float = 0.99,
    dims: int | None = None,
    bridge: bool = False,
    max_train_frames: int | None = None,
    max_markers: int | None = None,
) -> CompletionResult:
    """Gløersen & Federolf (2016) PCA gap filling; see the module docstring for every step.

    Parameters
    ----------
    matrix, mask
        ``(n_rows, n_frames)`` and True where observed; rows in groups of ``dims`` per point.
    algorithm
        2 (strategy R2, the paper's default: one marker at a time) or 1 (R1: all at once).
    weight_scale
        ``sigma`` of the distance weights, in ``units`` (200 mm in the paper).
    units
        Length unit of ``matrix``, used only to convert ``weight_scale``.
    mm_weight
        Weight of the marker being reconstructed.
    distal_threshold
        R2: gapped markers farther than this times the mean distance are left out.
    min_cum_sv
        Fraction of the cumulative singular-value sum the kept components must reach.
    dims
        Coordinates per point; 3 when the row count is a multiple of 3, else 1.
    bridge
        Not in the paper (rankfill's extension, off by default): R2 only. The reconstruction's
        error on the observed frames of the marker is interpolated linearly across each gap
        and removed, so the fill meets the measured trajectory at both ends of the gap.
    max_markers
        Not in the paper (off by default): R2 only. Reconstruct each marker from at most this
        many other markers, the nearest ones, which bounds the cost on dense marker sets.
    max_train_frames
        Not in the paper (off by default): R2 only. Learn each marker's components from at most
        this many complete frames, evenly spaced (plus the frames flanking its gaps), which
        bounds the cost on long takes.
    """
    n_rows, n_frames = matrix.shape
    if dims is None:
        dims = 3 if n_rows % 3 == 0 else 1
    if dims < 1 or n_rows % dims:
        raise InputError(f"dims={dims} does not divide the {n_rows} rows of the matrix")
    if algorithm not in (1, 2):
        raise InputError(f"algorithm must be 1 (R1) or 2 (R2), got {algorithm!r}")
    if not 0 < min_cum_sv <= 1:
        raise InputError(f"min_cum_sv must be in (0, 1], got {min_cum_sv}")
    if mm_weight <= 0 or weight_scale <= 0:
        raise InputError("mm_weight and weight_scale must be > 0")
    sigma = weight_scale * conversion_factor("mm", units) if units != "mm" else weight_scale
    params: dict[str, Any] = {
        "algorithm": algorithm,
        "weight_scale": weight_scale,
        "units": units,
        "mm_weight": mm_weight,
        "distal_threshold": distal_threshold,
        "min_cum_sv": min_cum_sv,
        "dims": dims,
        "bridge": bridge,
        "max_train_frames": max_train_frames,
        "max_markers": max_markers,
    }
    outs, n_fallback = pca_fills(
        matrix,
        mask,
        [sigma],
        algorithm=algorithm,
        mm_weight=mm_weight,
        distal_threshold=distal_threshold,
        min_cum_sv=min_cum_sv,
        dims=dims,
        bridge=bridge,
        max_train_frames=max_train_frames,
        max_markers=max_markers,
    )
    if outs is None:
        settings, found = settings_and_findings("pca", params)
        return CompletionResult(
            matrix.copy(), None, 0, True, 0.0, params=settings, info=found, message="no gaps"
        )
    complete_pts = np.asarray(mask.reshape(-1, dims, n_frames).all(axis=1))
    n_gapped = int((~complete_pts.all(axis=1)).sum())
    params["n_fallback"] = n_fallback[0]
    msg = f"Gløersen-Federolf PCA, strategy R{algorithm}"
    if n_fallback[0]:
        msg += f"; {n_fallback[0]} entries without a complete training frame filled by PCHIP"
    settings, found = settings_and_findings("pca", params)
    return CompletionResult(
        matrix=np.ascontiguousarray(outs[0]),
        rank=None,
        n_iter=n_gapped if algorithm == 2 else 1,
        converged=True,
        residual=0.0,
        params=settings,
        info=found,
        message=msg,
    )


def pca_fills(
    matrix: Array,
    mask: BoolArray,
    sigmas: Sequence[float],
    *,
    algorithm: int = 2,
    mm_weight: float = 0.02,
    distal_threshold: float = 0.5,
    min_cum_sv: float = 0.99,
    dims: int = 3,
    bridge: bool = False,
    max_train_frames: int | None = None,
    max_markers: int | None = None,
) -> tuple[list[Array] | None, list[int]]:
    """:func:`pca`'s fill for each weight width in ``sigmas`` (in the matrix's units), sharing
    the work that does not depend on the width: the markers' mean distances, and for each
    marker its training frames and their Gram matrix. Options as :func:`pca` (checked there).

    Returns the filled matrices (``None`` when nothing is missing) and, per width, the number
    of entries that had no complete training frame and were filled by PCHIP.
    """
    n_rows, n_frames = matrix.shape
    n_pts = n_rows // dims
    seen_pt = mask.reshape(n_pts, dims, n_frames).all(axis=1)  # (P, F)
    obs_pt: BoolArray = np.asarray(seen_pt.T)  # (F, P)
    gapped = np.flatnonzero(~obs_pt.all(axis=0))
    if gapped.size == 0:
        return None, [0] * len(sigmas)
    # Frames x coordinates, NaN where unobserved (the paper's orientation); a point counts as
    # unobserved in a frame as a whole, as in the paper.
    # (Built and centred in place: a long take's window holds millions of entries, and this
    # runs on several windows at once.)
    data = matrix.T.copy()
    data[~np.repeat(seen_pt, dims, axis=0).T] = np.nan

    # 1. moving reference
    clean = np.flatnonzero(obs_pt.all(axis=0))
    pos = data.reshape(n_frames, n_pts, dims)
    if clean.size:
        ref = pos[:, clean, :].mean(axis=1)  # (F, dims)
    else:
        interp = pchip_rows(matrix, mask)
        ref = np.nanmean(interp.reshape(n_pts, dims, n_frames), axis=0).T
        ref = np.where(np.isfinite(ref), ref, 0.0)
    if max_train_frames is not None and n_frames > max_train_frames:
        # A mean distance over evenly spaced frames is as good and bounds the cost.
        step = int(np.ceil(n_frames / max_train_frames))
        dist = _mean_distances(pos[::step], obs_pt[::step], gapped)
    else:
        dist = _mean_distances(pos, obs_pt, gapped)  # (n_gapped, P)
    pos -= ref[:, None, :]
    centred = data
    del pos

    def weights_for(d: Array, sigma: float, target: NDArray[np.intp]) -> Array:
        w = np.exp(-(d**2) / (2.0 * sigma**2))
        w[~np.isfinite(d)] = 0.0
        w[target] = mm_weight
        # A zero weight would divide by zero when undoing the normalisation.
        return np.maximum(w, 1e-12)

    results: list[Array] = []
    if algorithm == 1:
        filled = [centred.copy() for _ in sigmas]
        gap_cols = np.repeat(~obs_pt.all(axis=0), dims)
        rec = _Reconstruction(centred, gap_cols, np.arange(n_frames))
        if rec.ok:
            nan = np.isnan(centred[:, gap_cols])
            for out, sigma in zip(filled, sigmas, strict=True):
                values = rec.fill(weights_for(dist.min(axis=0), sigma, gapped), dims, min_cum_sv)
                block = out[:, gap_cols]
                block[nan] = values[nan]
                out[:, gap_cols] = block
        for f in filled:
            out = (f.reshape(n_frames, n_pts, dims) + ref[:, None, :]).reshape(n_frames, n_rows).T
            results.append(np.where(mask, matrix, out))
    else:
        # The outputs in the matrix's layout, NaN where unobserved until reconstructed (the
        # moving reference added back), observed entries restored at the end.
        first = np.where(mask, matrix, np.nan)
        results = [first.copy() if k else first for k in range(len(sigmas))]
        has_gap = ~obs_pt.all(axis=0)
        for k, i in enumerate(gapped):
            d = dist[k]
            finite = np.isfinite(d)
            thresh = distal_threshold * (d[finite].mean() if finite.any() else 0.0)
            gap_i = ~obs_pt[:, i]
            base = (d > thresh) & has_gap
            # Markers missing in any frame where marker i is missing cannot help there.
            base |= (~obs_pt[gap_i]).any(axis=0)
            base[i] = False
            prepared: dict[
                bytes, tuple[_Reconstruction, NDArray[np.intp], _BridgeRows, _AnchorErrors | None]
            ]
            prepared = {}
            for out, sigma in zip(results, sigmas, strict=True):
                w = weights_for(d, sigma, np.array([i]))
                # Markers whose weight is negligible change nothing but the cost: leave them
                # out (the paper zeroes the dropped ones, which is the same as leaving them out).
                drop = base | (w < NEGLIGIBLE_WEIGHT)
                drop[i] = False
                if max_markers is not None and int((~drop).sum()) > max_markers + 1:
                    order = np.argsort(np.where(drop, np.inf, d), kind="stable")
                    far = np.ones(n_pts, dtype=bool)
                    far[order[: max_markers + 1]] = False
                    drop |= far
                    drop[i] = False
                key = drop.tobytes()
                if key not in prepared:
                    rec, frames, seen = _prepare(
                        centred, obs_pt, gap_i, drop, int(i), dims, max_train_frames, bridge
                    )
                    anchor_errors = (
                        _AnchorErrors(centred[seen.read, i * dims : (i + 1) * dims].T, seen, frames)
                        if bridge and seen.anchors.size
                        else None
                    )
                    prepared[key] = (rec, frames, seen, anchor_errors)
                rec, frames, seen, anchor_errors = prepared[key]
                if not rec.ok:
                    continue
                values = rec.fill(w[~drop], dims, min_cum_sv)
                cols = slice(i * dims, (i + 1) * dims)
                # In the matrix's layout (coordinates x gap frames): bridge, then reference.
                block = values[: frames.size].T.copy()
                if anchor_errors is not None:
                    err = (centred[seen.read, cols] - values[frames.size :]).T
                    at = anchor_errors(err)
                    for c in range(dims):
                        block[c] += np.interp(frames, seen.anchors, at[c])
                block += ref[frames].T
                out[cols, frames] = block
        for out in results:
            np.copyto(out, matrix, where=mask)
    lefts = [~np.isfinite(out) for out in results]
    rows = np.flatnonzero(np.any([left.any(axis=1) for left in lefts], axis=0))
    if rows.size:
        # Rows are interpolated on their own: only the rows some width left unfilled.
        fb = np.full((n_rows, n_frames), np.nan)
        fb[rows] = pchip_rows(matrix[rows], mask[rows])
        for out, left in zip(results, lefts, strict=True):
            out[left] = fb[left]
    fallbacks = [int(left.sum()) for left in lefts]
    return results, fallbacks


def _prepare(
    centred: Array,
    obs_pt: BoolArray,
    gap_i: BoolArray,
    drop: BoolArray,
    i: int,
    dims: int,
    max_train_frames: int | None,
    bridge: bool,
) -> tuple[_Reconstruction, NDArray[np.intp], _BridgeRows]:
    """Strategy R2 for marker ``i`` with the markers ``drop`` left out: its reconstruction,
    the gap frames and the frames the bridge reads."""
    n_frames = centred.shape[0]
    kept = np.flatnonzero(~drop)
    kept_cols = (kept[:, None] * dims + np.arange(dims)).ravel()
    # A frame is complete when every kept point is observed in it (``centred`` is NaN exactly
    # where a point is not): read from the points' mask, and only the rows used are copied.
    complete = np.asarray(obs_pt[:, kept].all(axis=1))
    if max_train_frames is not None and complete.sum() > max_train_frames:
        keep = np.zeros(n_frames, dtype=bool)
        idx = np.flatnonzero(complete)
        keep[idx[np.linspace(0, idx.size - 1, max_train_frames).astype(np.intp)]] = True
        # The frames beside each gap stay in: the bridge is anchored on them.
        edge = np.zeros(n_frames, dtype=bool)
        edge[:-1] |= gap_i[1:]
        edge[1:] |= gap_i[:-1]
        complete &= keep | edge
    me = int(np.searchsorted(kept, i))
    gap_cols = np.zeros(kept_cols.size, dtype=bool)
    gap_cols[me * dims : (me + 1) * dims] = True
    frames = np.flatnonzero(gap_i)
    seen_rows = np.flatnonzero(complete & ~gap_i)
    anchors = _bridge_rows(frames, seen_rows) if bridge else frames[:0]
    # The bridge reads its anchors and, to tell a glitch from the error's own course, the
    # complete frames around them.
    around = _rows_around(anchors, seen_rows, _glitch.ROWS)
    read = np.unique(np.concatenate([anchors, around[around >= 0]]))
    # Training rows are the complete ones; the reconstruction is wanted at the gap frames and
    # at the frames the bridge reads.
    order = np.flatnonzero(complete | gap_i)
    # One gather of exactly the rows and columns used (taking the rows first copied every
    # column of them: a whole window's matrix when the gap is long).
    train = centred[np.ix_(order, kept_cols)]
    want = np.searchsorted(order, np.concatenate([frames, read]))
    rec = _Reconstruction(train, gap_cols, want)
    return rec, frames, _BridgeRows(anchors, read, around)
