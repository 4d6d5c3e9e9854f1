"""Woltring, pattern and rigid-body fills, each against its definition."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import rankfill
from rankfill.errors import InputError
from rankfill.solvers import available_methods, complete, solver_spec


def _matrix(pos: np.ndarray) -> np.ndarray:
    return pos.transpose(1, 2, 0).reshape(-1, pos.shape[0])


def _points(mat: np.ndarray) -> np.ndarray:
    return mat.reshape(-1, 3, mat.shape[1]).transpose(2, 0, 1)


def test_registered_and_usable_through_fill() -> None:
    for name in ("woltring", "pattern", "rigid"):
        assert name in available_methods(kind="completion")
    assert solver_spec("pattern").options == {"donors"}
    assert solver_spec("rigid").options == {"donors", "n_donors", "wanted"}
    m = rankfill.data.load_sample_c3d()
    for name in ("woltring", "pattern", "rigid"):
        out = rankfill.fill(m, method=name)
        assert out.fill_report.method == name
        seen = ~m.missing
        assert np.array_equal(out.positions[seen], m.positions[seen])
        assert out.filled.sum() > 0
    with pytest.raises(InputError, match="does not take"):
        complete(np.ones((3, 5)), method="pattern", n_donors=3)


# ---------------------------------------------------------------------- Woltring
def test_woltring_is_the_natural_quintic_spline() -> None:
    t = np.arange(200.0)
    row = np.sin(t / 17) + 0.3 * np.cos(t / 11)
    mask = np.ones(t.size, bool)
    mask[60:75] = False
    mask[120:124] = False
    res = complete(row[None], mask[None], method="woltring")
    got = res.matrix[0]
    assert np.array_equal(got[mask], row[mask])
    # Independent reference: the minimiser of the summed squared third differences (discrete
    # jerk) through the observed samples, solved as a least-squares problem on the unknowns.
    d3 = np.diff(np.eye(t.size), 3, axis=0)
    unknown = ~mask
    a = d3[:, unknown]
    b = -d3[:, mask] @ row[mask]
    ref = row.copy()
    ref[unknown] = np.linalg.lstsq(a, b, rcond=None)[0]
    amplitude = np.ptp(row)
    assert np.max(np.abs(got[unknown] - ref[unknown])) < 1e-4 * amplitude
    # The cubic spline minimises the squared second derivative instead: 100x farther here.
    cubic = complete(row[None], mask[None], method="spline").matrix[0]
    err_quintic = np.max(np.abs(got[unknown] - ref[unknown]))
    assert np.max(np.abs(cubic[unknown] - ref[unknown])) > 10 * err_quintic
    # A quadratic has zero third and fourth derivatives: the natural quintic reproduces it.
    quad = 0.002 * (t - 80) ** 2 - 0.1 * t + 3
    q = complete(quad[None], mask[None], method="woltring").matrix[0]
    np.testing.assert_allclose(q, quad, atol=1e-8)


# ---------------------------------------------------------------------- pattern
def test_pattern_reproduces_the_donors_shape() -> None:
    rng = np.random.default_rng(2)
    n = 150
    t = np.arange(n)
    donor = np.stack([np.sin(t / 9) * 100, np.cos(t / 13) * 80, 0.5 * t], axis=1)
    drift = np.outer(t, [0.2, -0.1, 0.05])  # the offset moves linearly: still exact
    target = donor + np.array([30.0, -20.0, 5.0]) + drift
    noise = rng.normal(0, 50, (n, 3))  # an unrelated point
    pos = np.stack([target, donor, noise], axis=1)
    gap = slice(50, 90)
    pos[gap, 0] = np.nan
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="pattern")
    out = _points(res.matrix)
    np.testing.assert_allclose(out[gap, 0], target[gap], atol=1e-9)
    assert res.info["donors_used"] == {"0:50": 1}
    # Naming a donor forces it (here the unrelated point): its shape is copied, ends matched.
    forced = _points(complete(mat, np.isfinite(mat), method="pattern", donors={0: 2}).matrix)
    w = (np.arange(50, 90) - 49) / 41
    off0, off1 = target[49] - noise[49], target[90] - noise[90]
    expect = noise[gap] + (1 - w)[:, None] * off0 + w[:, None] * off1
    np.testing.assert_allclose(forced[gap, 0], expect, atol=1e-9)


def test_pattern_edge_gap_and_no_donor() -> None:
    n = 40
    t = np.arange(n, dtype=float)
    donor = np.stack([t, t**2 / 10, np.sin(t)], axis=1)
    pos = np.stack([donor + 5.0, donor], axis=1)
    pos[30:, 0] = np.nan  # reaches the end: one anchor, constant offset
    pos[10:15, 1] = np.nan  # the donor's own gap: point 0 is seen there, but not at 30.. (ok)
    mat = _matrix(pos)
    out = _points(complete(mat, np.isfinite(mat), method="pattern").matrix)
    np.testing.assert_allclose(out[30:, 0], donor[30:] + 5.0, atol=1e-9)
    np.testing.assert_allclose(out[10:15, 1], donor[10:15], atol=1e-9)
    lone = _matrix(np.where(np.arange(n)[:, None, None] < 20, pos[:, :1], np.nan))
    lone[:, 25:] = np.nan
    res = complete(lone, np.isfinite(lone), method="pattern")
    assert res.info["n_unfilled"] > 0


# ---------------------------------------------------------------------- rigid
def _rigid_take(n: int = 120, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    body = rng.normal(0, 60, (5, 3))  # 5 markers on one segment
    rots = Rotation.from_rotvec(np.outer(np.sin(np.arange(n) / 15), [0.3, 1.0, -0.4]))
    trans = np.stack(
        [np.arange(n) * 8.0, 300 * np.sin(np.arange(n) / 20), 900 + 0 * np.arange(n)], 1
    )
    seg = np.einsum("nij,kj->nki", rots.as_matrix(), body) + trans[:, None]
    other = rng.normal(0, 200, (n, 2, 3)).cumsum(axis=0)  # two unrelated markers
    return np.concatenate([seg, other], axis=1)


def test_rigid_cluster_refilled_exactly() -> None:
    truth = _rigid_take()
    pos = truth.copy()
    pos[40:80, 0] = np.nan
    pos[:10, 2] = np.nan  # at the take's start: one anchor
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="rigid")
    out = _points(res.matrix)
    np.testing.assert_allclose(out[40:80, 0], truth[40:80, 0], atol=1e-8)
    np.testing.assert_allclose(out[:10, 2], truth[:10, 2], atol=1e-8)
    # The automatic choice took markers of the same segment, not the unrelated ones.
    assert set(res.info["clusters_used"]["0:40"]) <= {1, 2, 3, 4}
    named = complete(mat, np.isfinite(mat), method="rigid", donors={0: [4, 3, 1]}, n_donors=3)
    np.testing.assert_allclose(_points(named.matrix)[40:80, 0], truth[40:80, 0], atol=1e-8)
    assert named.info["clusters_used"]["0:40"] == [4, 3, 1] or set(
        named.info["clusters_used"]["0:40"]
    ) == {1, 3, 4}


def test_rigid_needs_three_donors() -> None:
    truth = _rigid_take()
    pos = truth.copy()
    pos[40:80, 0] = np.nan
    mat = _matrix(pos)
    res = complete(mat, np.isfinite(mat), method="rigid", donors={0: [1, 2]})
    assert res.info["n_unfilled"] == 3 * 40
    with pytest.raises(InputError, match="n_donors"):
        complete(mat, np.isfinite(mat), method="rigid", n_donors=2)
    with pytest.raises(InputError, match="point indices"):
        complete(mat, np.isfinite(mat), method="rigid", donors=[99])
