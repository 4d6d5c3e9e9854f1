"""The structure the default denoiser uses beyond smoothing: low rank per frequency band
(solvers/_bandsvd.py) and constant bone lengths (solvers/_lengths.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.fft import dct, idct
from scipy.optimize import minimize
from scipy.signal import butter, sosfiltfilt

import rankfill
from rankfill import data
from rankfill.errors import InputError
from rankfill.solvers import complete
from rankfill.solvers._bandsvd import (
    band_shrink,
    frequency_bands,
    optimal_shrink,
    shrink_blocks,
    windowed_band_shrink,
)
from rankfill.solvers._lengths import project_lengths, rigid_edges
from rankfill.solvers._sure import sure_mix
from test_denoise_wiener import _box


def _low_rank(m: int, n: int, rank: int, strength: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = np.linalg.qr(rng.standard_normal((m, rank)))[0]
    v = np.linalg.qr(rng.standard_normal((n, rank)))[0]
    return strength * np.sqrt(n) * (u * np.linspace(2.0, 1.0, rank)) @ v.T


def test_optimal_shrinker_beats_truncation_and_kills_pure_noise() -> None:
    rng = np.random.default_rng(0)
    m, n = 200, 400
    signal = _low_rank(m, n, 4, 1.6, seed=1)
    y = signal + rng.standard_normal((m, n))
    u, s, vt = np.linalg.svd(y, full_matrices=False)
    shrunk = (u * optimal_shrink(s, (m, n))) @ vt
    truncated = (u[:, :4] * s[:4]) @ vt[:4]  # the best hard threshold could do: the true rank
    err = np.linalg.norm(shrunk - signal)
    assert err < np.linalg.norm(truncated - signal) < np.linalg.norm(y - signal)
    # Gavish & Donoho's limit for a spike x above the edge: eta(y) -> x * c * c_tilde, with
    # c^2 = (1 - b/x^4) / (1 + b/x^2), c_tilde^2 = (1 - b/x^4) / (1 + 1/x^2); b = m/n.
    b = m / n
    x = np.linalg.svd(signal, compute_uv=False)[:4] / np.sqrt(n)
    c = np.sqrt((1 - b / x**4) / (1 + b / x**2))
    ct = np.sqrt((1 - b / x**4) / (1 + 1 / x**2))
    got = optimal_shrink(s, (m, n))[:4] / np.sqrt(n)
    assert got[:3] == pytest.approx((x * c * ct)[:3], rel=0.05)  # the weakest is near the edge
    # Pure noise: everything at or below the bulk edge goes.
    _, s0, _ = np.linalg.svd(rng.standard_normal((m, n)), full_matrices=False)
    assert np.count_nonzero(optimal_shrink(s0, (m, n))) <= 2
    assert optimal_shrink(s0, (n, m)).sum() < 0.05 * s0.sum()


def _shrink_by_svd(block: np.ndarray) -> np.ndarray:
    """The definition: the SVD of one block, its singular values shrunk."""
    u, s, vt = np.linalg.svd(block, full_matrices=False)
    return np.asarray((u * optimal_shrink(s, block.shape)) @ vt)


@pytest.mark.parametrize("shape", [(18, 32), (18, 200), (18, 18), (18, 7), (6, 1), (1, 40)])
def test_shrink_blocks_is_the_svd_shrinkage_of_each_block(shape: tuple[int, int]) -> None:
    m, n = shape
    rng = np.random.default_rng(m * 1000 + n)
    blocks = []
    for rank in range(min(m, n, 4) + 1):
        for strength in (0.5, 2.0, 30.0):  # below, above and far above the bulk edge
            blocks.append(_low_rank(m, n, rank, strength, seed=len(blocks)))
            blocks[-1] = blocks[-1] + rng.standard_normal((m, n))
    # Rank-deficient without noise (zero singular values), zero, and a block whose first
    # direction is 1e4 times the bulk edge (the slow band of a whole take): the Gram matrix's
    # weakest case.
    blocks.append(_low_rank(m, n, min(m, n, 2), 5.0, seed=99))
    blocks.append(np.zeros((m, n)))
    strong = rng.standard_normal((m, n))
    strong[0] += 1e4 * 2.0 * np.sqrt(max(m, n)) * np.linspace(1.0, 2.0, n) / np.sqrt(n)
    blocks.append(strong)
    stack = np.stack(blocks)
    ref = np.stack([_shrink_by_svd(b) for b in blocks])
    # Errors relative to each block's largest singular value (rounding of the Gram matrix).
    scale = np.linalg.norm(stack, ord=2, axis=(1, 2))[:, None, None]
    tol = 1e-10 * np.maximum(scale, 1.0)
    got = shrink_blocks(stack)
    assert got.shape == ref.shape
    assert (np.abs(got - ref) <= tol).all()
    own = shrink_blocks(stack, 3)
    assert own.shape == (len(blocks), min(m, 3), n)
    assert (np.abs(own - ref[:, :3]) <= tol[:, :, :1]).all()
    # Any leading axes; and the cases are not all alike: some blocks go entirely, some not.
    four = shrink_blocks(stack[:4].reshape(2, 2, m, n)).reshape(4, m, n)
    np.testing.assert_allclose(four, got[:4], rtol=0, atol=1e-12 * float(scale.max()))
    gone = np.abs(ref).max(axis=(1, 2)) == 0.0
    assert 2 <= np.count_nonzero(gone) < len(blocks) - 2
    assert np.count_nonzero(got[gone]) == 0


def test_frequency_bands_partition_the_coefficients() -> None:
    for n, w, g in [(1200, 8, 0.15), (1200, 32, 0.4), (50, 8, 0.15), (7, 8, 0.15)]:
        bands = frequency_bands(n, w, g)
        assert bands[0][0] == 0 and bands[-1][1] == n
        assert all(a < b for a, b in bands)
        assert all(bands[i][1] == bands[i + 1][0] for i in range(len(bands) - 1))
        widths = [b - a for a, b in bands[:-1]]
        assert min(widths, default=w) >= w and widths == sorted(widths)


def test_band_shrink_finds_different_directions_at_different_frequencies() -> None:
    # Rows = 30 channels over 1000 frames: a slow movement along one direction and a fast one
    # along another. One rotation for all frequencies sees both as rank 2 everywhere; per band
    # each is rank 1 where it lives, and the noise elsewhere is removed.
    rng = np.random.default_rng(3)
    n, rows = 1000, 30
    coef = np.zeros((rows, n))
    a, b = np.linalg.qr(rng.standard_normal((rows, 2)))[0].T
    slow = np.zeros(n)
    slow[2:40] = rng.normal(0, 40, 38)
    fast = np.zeros(n)
    fast[300:360] = rng.normal(0, 15, 60)
    coef += np.outer(a, slow) + np.outer(b, fast)
    truth = idct(coef, norm="ortho", axis=1)
    noisy = truth + rng.standard_normal(truth.shape)
    est = band_shrink(noisy, min_width=8, growth=0.15)
    err = np.sqrt(np.mean((est - truth) ** 2))
    assert err < 0.2  # the noise is 1
    # Against the best rank-2 truncation of the whole matrix (what one rotation gives).
    u, s, vt = np.linalg.svd(noisy, full_matrices=False)
    assert err < 0.5 * np.sqrt(np.mean(((u[:, :2] * s[:2]) @ vt[:2] - truth) ** 2))
    # The transform is the orthonormal DCT: a band-limited estimate has no power elsewhere.
    power = (dct(est, norm="ortho", axis=1) ** 2).sum(axis=0)
    assert power[600:].sum() < 1e-3 * power.sum()


def test_windowed_band_shrink_follows_directions_that_change_over_time() -> None:
    # A fast movement along direction a in the first half of a take, along b in the second:
    # each window sees one direction, the whole take two.
    rng = np.random.default_rng(7)
    rows, n = 30, 1024
    a, b = np.linalg.qr(rng.standard_normal((rows, 2)))[0].T
    t = np.arange(n)
    burst = np.sin(2 * np.pi * t / 9.0) * 6.0
    truth = np.outer(a, burst * (t < n // 2)) + np.outer(b, burst * (t >= n // 2))
    noisy = truth + rng.standard_normal(truth.shape)
    local = windowed_band_shrink(noisy, window=256)
    whole = band_shrink(noisy, min_width=8, growth=0.25)
    err = np.sqrt(np.mean((local - truth) ** 2))
    assert err < np.sqrt(np.mean((whole - truth) ** 2)) and err < 0.5
    short = noisy[:, :200]
    assert np.allclose(windowed_band_shrink(short, window=256), band_shrink(short, growth=0.25))


def test_sure_mix_matches_the_exact_risk_of_linear_estimators() -> None:
    # Linear estimators have a known divergence (the trace of their matrix); the probe must
    # find it, and the weights must be the minimiser of the exact unbiased risk.
    rng = np.random.default_rng(8)
    truth = np.outer(rng.standard_normal(20), np.sin(np.arange(500) / 30.0)) * 3.0
    y = truth + rng.standard_normal(truth.shape)

    def estimators(v: np.ndarray) -> list[np.ndarray]:
        return [0.5 * v, _box(v, 9)]

    mix, w, div = sure_mix(y, estimators)
    exact = np.array([0.5 * y.size, y.size / 9.0])  # tr(0.5 I); the box's centre weight 1/9
    assert div == pytest.approx(exact, rel=0.03)
    fits = estimators(y)
    basis = np.stack([f.ravel() for f in fits], axis=1)
    grid = [(p, q) for p in np.linspace(0, 1.2, 121) for q in np.linspace(0, 1.2, 121)]
    risk = [np.sum((y.ravel() - basis @ np.array(g)) ** 2) + 2 * np.dot(g, exact) for g in grid]
    best = np.array(grid[int(np.argmin(risk))])
    assert np.abs(w - best).max() < 0.03
    assert np.mean((mix - truth) ** 2) < min(np.mean((f - truth) ** 2) for f in fits)
    # Two equal estimates (a singular Gram matrix): still a mix no riskier than either.
    mix2, w2, _ = sure_mix(y, lambda v: [_box(v, 9), _box(v, 9), 0.5 * v])
    assert np.isfinite(w2).all() and w2.sum() == pytest.approx(w.sum(), rel=0.05)
    assert np.allclose(mix2, mix, atol=1e-6 * np.abs(mix).max())


def test_sure_mix_does_not_amplify_an_estimate_whose_probe_says_negative_divergence() -> None:
    # Seen on the golf swing at 3 mm: in a band of 2 coefficients the probe gave an estimate of
    # almost nothing a negative divergence, its weight went to 7e12 and the mix was worse than
    # the noisy data by 1.6 x. An estimate that is tiny at the data and falls along the probe
    # (its divergence is -N) makes the unbounded risk minimum.
    rng = np.random.default_rng(3)
    truth = np.outer(rng.standard_normal(30), np.sin(np.arange(514) / 20.0)) * 3.0
    y = truth + rng.standard_normal(truth.shape)
    tiny = 1e-6 * rng.standard_normal(y.shape)

    def estimators(v: np.ndarray) -> list[np.ndarray]:
        return [_box(v, 9), 0.5 * v, tiny - (v - y)]

    for band_start in (None, 16):
        mix, _, div = sure_mix(y, estimators, refine=lambda v, p: [p], band_start=band_start)
        assert div[2] < 0
        assert np.mean((mix - truth) ** 2) < 0.5 * np.mean((y - truth) ** 2)


def test_bands_are_never_narrower_than_the_first() -> None:
    from rankfill.solvers._sure import _band_edges

    for n in range(1, 3000):
        edges = _band_edges(n, 16)
        assert edges[0] == 0 and edges[-1] == n and all(np.diff(edges) > 0)
        assert n < 16 or min(np.diff(edges)) >= 16


def _chain(n_frames: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 5-bone chain of 6 points moving rigidly bone by bone; (F, P, 3), edges, lengths."""
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(100, 400, 5)
    edges = np.array([(i, i + 1) for i in range(5)])
    t = np.linspace(0, 2 * np.pi, n_frames)
    pos = np.zeros((n_frames, 6, 3))
    pos[:, 0] = np.stack([50 * np.sin(t), 30 * np.cos(t), 1000 + 0 * t], axis=1)
    for k in range(5):
        th = 0.5 * k + np.sin(t * (k + 1))
        ph = 0.3 * k + 0.5 * np.cos(t * (k + 2))
        d = np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), np.sin(ph)], axis=1)
        pos[:, k + 1] = pos[:, k] + lengths[k] * d
    return pos, edges, lengths


def _matrix(pos: np.ndarray) -> np.ndarray:
    return pos.transpose(1, 2, 0).reshape(-1, pos.shape[0])


def test_project_lengths_is_the_nearest_frame_with_those_lengths() -> None:
    pos, edges, lengths = _chain(40, seed=4)
    rng = np.random.default_rng(5)
    noisy = pos + rng.normal(0, 5.0, pos.shape)
    proj = project_lengths(_matrix(noisy), edges, lengths)
    p = proj.reshape(6, 3, -1).transpose(2, 0, 1)
    got = np.linalg.norm(p[:, edges[:, 0]] - p[:, edges[:, 1]], axis=2)
    assert np.abs(got - lengths).max() < 1e-6 * lengths.max()
    # Closer to the truth than the data (the error along the bones is gone).
    assert np.sqrt(np.mean((p - pos) ** 2)) < np.sqrt(np.mean((noisy - pos) ** 2))
    # Each frame: no point with those lengths is nearer to the data (scipy's SLSQP, started
    # at the true positions, which have those lengths, as the independent reference).
    scale = 100.0  # SLSQP converges on numbers of order 1
    for f in (0, 17, 39):
        y = noisy[f].ravel() / scale

        def cons(x: np.ndarray, e: tuple[int, int], length: float) -> float:
            q = x.reshape(6, 3)
            return float(np.linalg.norm(q[e[0]] - q[e[1]]) - length / scale)

        ref = minimize(
            lambda x, y=y: float(np.sum((x - y) ** 2)),
            pos[f].ravel() / scale,
            method="SLSQP",
            constraints=[
                {"type": "eq", "fun": cons, "args": (tuple(e), ln)}
                for e, ln in zip(edges, lengths, strict=True)
            ],
            options={"ftol": 1e-14, "maxiter": 1000},
        )
        assert ref.success
        ours = float(np.sum((p[f].ravel() / scale - y) ** 2))
        assert ours == pytest.approx(ref.fun, rel=1e-6)
        assert np.abs(p[f].ravel() / scale - ref.x).max() < 1e-4


def test_project_lengths_of_a_big_skeleton_is_the_dense_solve_made_sparse(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A random tree of 300 bones (above SPARSE_BONES): the sparse per-frame systems give the
    # dense solve's projection.
    import rankfill.solvers._lengths as lengths_mod

    rng = np.random.default_rng(8)
    n = 301
    edges = np.array([(int(rng.integers(0, i)), i) for i in range(1, n)])
    pos = rng.normal(0, 100.0, (6, n, 3))
    lengths = np.linalg.norm(pos[0, edges[:, 0]] - pos[0, edges[:, 1]], axis=1)
    noisy = _matrix(pos + rng.normal(0, 3.0, pos.shape))
    assert len(edges) > lengths_mod.SPARSE_BONES
    sparse = project_lengths(noisy, edges, lengths)
    monkeypatch.setattr(lengths_mod, "SPARSE_BONES", 10**6)
    dense = project_lengths(noisy, edges, lengths)
    assert not np.array_equal(sparse, noisy)
    np.testing.assert_allclose(sparse, dense, atol=1e-8 * np.abs(dense).max())


def test_rigid_edges_keeps_bones_and_drops_what_stretches() -> None:
    pos, edges, lengths = _chain(200, seed=6)
    stretched = pos.copy()
    stretched[:, 5] += (
        (stretched[:, 5] - stretched[:, 4]) * 0.1 * np.sin(np.arange(200) / 9)[:, None]
    )
    kept, med = rigid_edges(_matrix(stretched), edges, np.full(6, 2.0))
    assert [tuple(e) for e in kept] == [tuple(e) for e in edges[:4]]
    assert med == pytest.approx(lengths[:4])


def _noisy_walk(sigma_mm: float, seed: int = 0) -> tuple[rankfill.Motion, rankfill.Motion]:
    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    rng = np.random.default_rng(seed)
    return walk, walk.replace(
        positions=walk.positions + rng.normal(0, sigma_mm, walk.positions.shape)
    )


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


@pytest.mark.parametrize("sigma_mm", [0.5, 2.0])
def test_default_denoiser_on_a_skeleton_beats_the_best_butterworth(sigma_mm: float) -> None:
    truth, noisy = _noisy_walk(sigma_mm)
    out = rankfill.denoise(noisy)
    assert out.report.solver["info"]["edges_projected"] == len(truth.skeleton.edges)
    # The bones keep their length (the AMC's are exactly constant).
    lengths = truth.skeleton.edge_lengths(out.positions)
    assert lengths.std(axis=0).max() < 1e-6 * lengths.max()
    err = _rmse(out.positions, truth.positions)
    # scipy's zero-lag Butterworth with the cutoff chosen in hindsight against the truth.
    best = min(
        _rmse(
            sosfiltfilt(butter(2, fc / 60.0, output="sos"), noisy.positions, axis=0),
            truth.positions,
        )
        for fc in np.arange(1.0, 30.0, 0.5)
    )
    assert err < 0.85 * best < sigma_mm
    # Each part pulls its weight on this take: without the bands, without the bones.
    no_bands = rankfill.denoise(noisy, bands=False)
    no_bones = rankfill.denoise(noisy, edges=[])
    assert err < _rmse(no_bands.positions, truth.positions)
    assert err < _rmse(no_bones.positions, truth.positions)
    assert no_bones.report.solver["info"]["edges_projected"] == 0


def test_bones_and_gaps() -> None:
    truth, noisy = _noisy_walk(1.0, seed=1)
    pos = noisy.positions.copy()
    pos[100:140, 4] = np.nan  # a gap at one end of a bone
    gappy = noisy.replace(positions=pos)
    out = rankfill.denoise(gappy)
    assert np.array_equal(out.missing, gappy.missing)
    assert _rmse(out.positions[~out.missing], truth.positions[~out.missing]) < 0.8


def test_bad_edges_refused() -> None:
    _, noisy = _noisy_walk(1.0)
    m = noisy.to_matrix()
    for bad in ([(0, 0)], [(0, 99)], [(0.5, 1.0)], [[0, 1, 2]]):
        with pytest.raises(InputError, match="edges"):
            complete(m, method="lowrank-smooth", edges=bad)
    with pytest.raises(InputError, match="lengths"):
        complete(m, method="lowrank-smooth", edges=[(0, 1)], lengths=[-1.0])
    with pytest.raises(InputError, match="edges"):
        complete(m, method="lowrank-smooth", lengths=[1.0])
    # Given lengths are used (those of the skeleton here: the result matches them).
    sk = noisy.skeleton
    lens = np.median(sk.edge_lengths(noisy.positions), axis=0)
    res = complete(m, method="lowrank-smooth", edges=sk.edges, lengths=lens)
    p = res.matrix.reshape(-1, 3, m.shape[1]).transpose(2, 0, 1)
    assert sk.edge_lengths(p).std(axis=0).max() < 1e-6 * lens.max()
    assert np.median(sk.edge_lengths(p), axis=0) == pytest.approx(lens)
