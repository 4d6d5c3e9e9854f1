"""Low rank near each point: the principal components of a point and its most rigid partners.

The principal components of the whole take mix every segment: a weak component carries a
little of many markers' movement and much noise, and the component smoother keeps or drops it
for all of them at once. Markers on one segment move together (a rigid body's few degrees of
freedom, plus skin movement they share), so the components of a point and the few points
whose distance to it varies least (its *rigid partners*) describe that point's movement in
fewer, stronger directions. :func:`local_pca_smooth` takes, for every point, the principal
components of its own and its partners' coordinates, smooths each over time with a Whittaker
smoother whose weight and difference order minimise Mallows' C_p (unit noise, as after
whitening), and keeps the point's own three rows of the result.

The smoother here works on the orthonormal DCT of each component: the penalty
``||D_o x||^2`` is (nearly) diagonal there with eigenvalues ``(2 sin(pi k / 2n))^(2 o)`` (the
cosine approximation :mod:`rankfill.solvers.filters` also uses for long rows), so the gain of
every coefficient, the fit's residual and its degrees of freedom for every weight on the grid
cost one pass over the coefficients, no banded solve. Its ends behave as an even reflection of
the signal, not as the banded smoother's free ends; ``lowrank-smooth`` mixes this estimate with
its others by Stein's unbiased risk, which weighs that.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray
from scipy.fft import dct, idct

from ._bandsvd import DEFAULT_LAYOUTS, frequency_bands, shrink_operator
from .linalg import thin_svd

Array = NDArray[np.float64]

#: Partners per point (besides itself): the points whose distance to it varies least.
#: Measured on the denoising bench (9 takes x 3 noise levels, the median ratio to the best
#: Butterworth): 3 partners 0.762, 5 partners 0.757, 8 partners 0.763 (0.779 without).
LOCAL_PARTNERS = 5
#: Windows (frames) of the windowed local band shrinkage (:func:`local_band_shrink`) that
#: ``lowrank-smooth`` mixes.
LOCAL_WINDOWS: tuple[int, ...] = (64, 128)
#: Band layout inside each window (that of :func:`rankfill.solvers._bandsvd.windowed_band_shrink`).
WINDOW_LAYOUT = (32, 0.4)
#: Frames used to rank the partners, at most (evenly spaced).
PARTNER_FRAMES = 1000
#: ``log10(lam)`` grid of the C_p search (that of the banded smoothers).
LOG_LAM_GRID = np.arange(-3.0, 12.01, 0.25)
#: Rows smoothed at once (bounds the memory of long takes).
CHUNK_VALUES = 4_000_000
#: Smallest cluster of :func:`rigid_clusters`: the second SURE mix of ``lowrank-smooth`` sets
#: its weights per cluster, and one point's three rows are too few for them (per-point weights
#: made a synthetic take of rigid clusters 1.17 x worse; docs/denoise.md).
MIN_CLUSTER = 3

#: ``(lam, order)`` of every row of every point's components, as chosen on the data.
Chosen = list[tuple[Array, Array]]


#: Distance spreads at or below this fraction of the median distance are rounding (a pair
#: rigid to 1e-9 of the body's size moves as one in any mocap system).
TIE_SPREAD = 1e-9


def rigid_partners(positions: Array, n_partners: int = LOCAL_PARTNERS) -> NDArray[np.intp]:
    """Each point and the ``n_partners`` points whose distance to it varies least.

    Parameters
    ----------
    positions
        ``(3P, F)`` complete matrix, three rows per point.
    n_partners
        Partners per point (at most ``P - 1``).

    Returns
    -------
    ndarray
        ``(P, n_partners + 1)`` point indices, the point itself first.
    """
    n_rows, n_frames = positions.shape
    n_points = n_rows // 3
    k = min(int(n_partners), n_points - 1)
    frames = np.unique(np.linspace(0, n_frames - 1, min(n_frames, PARTNER_FRAMES)).astype(int))
    pos = positions[:, frames].reshape(n_points, 3, -1)
    spread = np.empty((n_points, n_points))
    mean = np.empty((n_points, n_points))
    for p in range(n_points):
        dist = np.linalg.norm(pos - pos[p], axis=1)
        spread[p] = dist.std(axis=1)
        mean[p] = dist.mean(axis=1)
    # Pairs rigid to rounding (forward-kinematics joints) tie, in index order: their spreads
    # are rounding noise, which changed with the unit and chose other partners (CMU 07_01 in m
    # denoised 0.05 mm off its mm twin).
    scale = float(np.median(mean)) if mean.size else 0.0
    spread[spread <= TIE_SPREAD * scale] = 0.0
    np.fill_diagonal(spread, -1.0)  # the point itself sorts first
    return np.argsort(spread, axis=1, kind="stable")[:, : k + 1]


def rigid_clusters(groups: NDArray[np.intp], min_size: int = MIN_CLUSTER) -> list[NDArray[np.intp]]:
    """Disjoint clusters of points from their rigid partners.

    Each point not yet in a cluster, in order, starts one with those of its partners
    (``groups[p]``, from :func:`rigid_partners`) not yet in one; a point left in a cluster of
    fewer than ``min_size`` points then joins the cluster of its most rigid partner in one of at
    least ``min_size`` (where it has such a partner).

    Parameters
    ----------
    groups
        ``(P, m)`` point indices, each point first, then its partners, most rigid first.
    min_size
        Smallest cluster wanted (a point without a partner in a large enough cluster stays in
        a smaller one).

    Returns
    -------
    list of ndarray
        The clusters' point indices (sorted); every point is in exactly one.
    """
    n_points = groups.shape[0]
    label = np.full(n_points, -1, dtype=np.intp)
    n_labels = 0
    for p in range(n_points):
        if label[p] >= 0:
            continue
        members = [int(q) for q in groups[p] if label[q] < 0]
        label[members] = n_labels
        n_labels += 1
    size = np.bincount(label, minlength=n_labels)
    moved = label.copy()
    for p in range(n_points):
        if size[label[p]] >= min_size:
            continue
        for q in groups[p, 1:]:
            if size[label[q]] >= min_size:
                moved[p] = label[q]
                break
    return [np.flatnonzero(moved == k) for k in np.unique(moved)]


def _eigen(n: int, order: int) -> Array:
    """The cosine approximation of the eigenvalues of ``D_order^T D_order`` (DCT order)."""
    mu: Array = (2.0 * np.sin(np.pi * np.arange(n) / (2.0 * n))) ** (2 * order)
    return mu


def dct_cp(rows: Array, orders: tuple[int, ...]) -> tuple[Array, Array, Array]:
    """DCT-domain Whittaker smoothing of unit-noise rows, weight and order per row by C_p.

    Returns
    -------
    smoothed, lam, order
        The fits (``rows``' shape) and each row's ``lam`` and difference order.
    """
    n_rows, n = rows.shape
    c = dct(rows, norm="ortho", axis=1)
    c2 = c**2
    best_cp = np.full(n_rows, np.inf)
    best_lam = np.zeros(n_rows)
    best_order = np.full(n_rows, orders[0])
    for o in orders:
        mu = _eigen(n, o)
        for g in LOG_LAM_GRID:
            lam = 10.0**g
            gain = 1.0 / (1.0 + lam * mu)
            # C_p = RSS + 2 tr H with unit noise: the expected squared error up to a constant.
            cp = c2 @ ((1.0 - gain) ** 2) + 2.0 * float(gain.sum())
            win = cp < best_cp
            best_cp[win], best_lam[win], best_order[win] = cp[win], lam, o
    return _apply(c, best_lam, best_order), best_lam, best_order


def dct_fixed(rows: Array, lams: Array, orders: Array) -> Array:
    """Rows smoothed with given ``lam`` and order each (the DCT-domain smoother)."""
    return _apply(dct(rows, norm="ortho", axis=1), lams, orders)


def _apply(c: Array, lams: Array, orders: Array) -> Array:
    n = c.shape[1]
    out = np.empty_like(c)
    for o in np.unique(orders):
        sel = orders == o
        out[sel] = c[sel] / (1.0 + lams[sel, None] * _eigen(n, int(o))[None, :])
    return np.asarray(idct(out, norm="ortho", axis=1), dtype=np.float64)


def local_pca_smooth(
    z: Array,
    groups: NDArray[np.intp],
    orders: tuple[int, ...],
    chosen: Chosen | None = None,
) -> tuple[Array, Chosen]:
    """Each point's rows from the C_p-smoothed principal components of its group.

    Parameters
    ----------
    z
        ``(3P, F)`` whitened (unit noise), row-centred, complete.
    groups
        ``(P, m)`` point indices (:func:`rigid_partners`), the point itself first.
    orders
        Difference orders the C_p choice ranges over.
    chosen
        The weights and orders to use instead of choosing them (Stein's divergence probe
        holds them at the values chosen on the data).

    Returns
    -------
    estimate, chosen
        ``z``'s shape, and the weights and orders used (per point).
    """
    m = groups.shape[1]
    n_frames = z.shape[1]
    out = np.empty_like(z)
    # One set of components per distinct set of points (distinct_groups): a group in another
    # order has the same components (up to sign, which the smoother ignores), so its points
    # share the components and their weights, each point taking its own rows of the basis.
    sets, owner, own = distinct_groups(groups)
    first_point = np.unique(owner, return_index=True)[1]  # a point of each set
    per_set: Chosen = []
    per_chunk = max(1, CHUNK_VALUES // max(1, 3 * m * n_frames))
    for start in range(0, len(sets), per_chunk):
        chunk = range(start, min(len(sets), start + per_chunk))
        bases, comps = [], []
        for j in chunk:
            rows = (3 * sets[j][:, None] + np.arange(3)).ravel()
            u, s, vt = thin_svd(z[rows])
            bases.append(u)
            comps.append(s[:, None] * vt)
        sizes = [c.shape[0] for c in comps]
        bounds = np.cumsum([0, *sizes])
        stacked = np.concatenate(comps)
        if chosen is None:
            smooth, lams, ords = dct_cp(stacked, orders)
            per_set.extend((lams[a:b], ords[a:b]) for a, b in itertools.pairwise(bounds))
        else:
            lams = np.concatenate([chosen[first_point[j]][0] for j in chunk])
            ords = np.concatenate([chosen[first_point[j]][1] for j in chunk])
            smooth = dct_fixed(stacked, lams, ords)
        for p in np.flatnonzero((owner >= chunk.start) & (owner < chunk.stop)):
            j = owner[p] - chunk.start
            out[3 * p : 3 * p + 3] = bases[j][own[p]] @ smooth[bounds[j] : bounds[j + 1]]
    used: Chosen = [per_set[j] for j in owner] if chosen is None else chosen
    return out, used


def distinct_groups(
    groups: NDArray[np.intp],
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """The distinct sets of points among the groups, each point's set and its rows in the set.

    Points of one rigid body are often each other's partners: their groups hold the same
    points in another order (24 sets for 41 markers of numediart 85_02). The estimates made
    from a group (its band shrinkage, its smoothed components, its Wiener filter) commute with
    reordering the group's rows, so one estimate per set serves all its points.

    Returns
    -------
    sets, owner, own
        ``(S, m)`` sorted point indices, ``(P,)`` the set of each point, ``(P, 3)`` the rows
        of the point's coordinates in its set's ``3 m`` rows.
    """
    sets, owner = np.unique(np.sort(groups, axis=1), axis=0, return_inverse=True)
    owner = owner.reshape(-1)  # numpy 2.0.0 gave the inverse the input's shape
    pos = np.argmax(sets[owner] == np.arange(len(groups))[:, None], axis=1)
    return sets, owner, 3 * pos[:, None] + np.arange(3)


def _shrink_own_rows(
    g: Array, owner: NDArray[np.intp], own: NDArray[np.intp], min_width: int, growth: float
) -> Array:
    """Band-wise shrinkage of a stack of groups, the rows of each point from its group's.

    :func:`rankfill.solvers._bandsvd.band_shrink` of every block of ``g`` (``(S, W, m, n)``:
    sets of points, windows of time) at once (one batched eigendecomposition per band); point
    ``p`` gets rows ``own[p]`` of the estimate of set ``owner[p]``: ``(P, W, 3, n)``.
    """
    c = dct(g, norm="ortho", axis=-1)
    windows = np.arange(g.shape[1])[None, :, None]
    pick = (owner[:, None, None], windows, own[:, None, :])  # -> (P, W, 3)
    out = np.zeros((len(owner), g.shape[1], own.shape[1], g.shape[-1]))
    for a, b in frequency_bands(g.shape[-1], min_width, growth):
        block = c[..., a:b]
        operator, right = shrink_operator(block)
        # Every row of each set's estimate (a few small products) and then each point's own:
        # gathering the operator's rows per point instead would copy the blocks per point.
        est = block @ operator if right else operator @ block
        out[..., a:b] = est[pick]
    return np.asarray(idct(out, norm="ortho", axis=-1), dtype=np.float64)


def local_band_shrink(z: Array, groups: NDArray[np.intp], *, window: int | None = None) -> Array:
    """Each point's rows from the band-wise singular-value shrinkage of its group's rows.

    :func:`rankfill.solvers._bandsvd.band_shrink` (the whole take, the layout
    ``lowrank-smooth`` mixes) or, with ``window``, its windowed form
    (:func:`rankfill.solvers._bandsvd.windowed_band_shrink`: windows overlapping by half,
    blended by ``sin^2`` weights) of the point's and its partners' coordinates: each band of
    frequencies keeps the directions of that small group in which it carries signal above the
    noise.
    """
    m = groups.shape[1]
    n = z.shape[1]
    if window is None or n <= window:
        width, growth = DEFAULT_LAYOUTS[0] if window is None else WINDOW_LAYOUT
        starts, length = [0], n
        weight = np.ones(n)
    else:
        width, growth = WINDOW_LAYOUT
        hop = window // 2
        starts = list(range(0, n - window + 1, hop))
        if starts[-1] != n - window:
            starts.append(n - window)
        length = window
        weight = np.sin(np.pi * (np.arange(window) + 0.5) / window) ** 2
    total = np.zeros(n)
    for a in starts:
        total[a : a + length] += weight
    # Every window of every set at once: one DCT and one batched eigendecomposition per band
    # for the whole chunk, not one per window.
    frames = (np.asarray(starts)[:, None] + np.arange(length))[None, :, None, :]
    sets, owner, own = distinct_groups(groups)
    out = np.empty_like(z)
    per_chunk = max(1, CHUNK_VALUES // max(1, 3 * m * len(starts) * length))
    for first in range(0, len(sets), per_chunk):
        chunk = sets[first : first + per_chunk]
        points = np.flatnonzero((owner >= first) & (owner < first + len(chunk)))
        rows = (3 * chunk[:, :, None] + np.arange(3)).reshape(len(chunk), 1, -1, 1)
        part = _shrink_own_rows(z[rows, frames], owner[points] - first, own[points], width, growth)
        acc = np.zeros((len(points), 3, n))
        for i, a in enumerate(starts):  # in order: the sums of the overlaps as before
            acc[:, :, a : a + length] += part[:, i] * weight
        out[(3 * points[:, None] + np.arange(3)).ravel()] = (acc / total).reshape(-1, n)
    return out


__all__ = [
    "LOCAL_PARTNERS",
    "dct_cp",
    "dct_fixed",
    "distinct_groups",
    "local_band_shrink",
    "local_pca_smooth",
    "rigid_clusters",
    "rigid_partners",
]
