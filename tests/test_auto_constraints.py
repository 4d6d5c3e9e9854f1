"""``complete(method="auto")`` holds filled points to the distances their take keeps."""

from __future__ import annotations

import numpy as np

import rankfill
from rankfill.solvers.auto import solve


def _take(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A rigid 4-marker cluster that turns and travels, and 6 loosely related markers (mm)."""
    rng = np.random.default_rng(seed)
    n = 600
    t = np.arange(n) / 120.0
    body = np.array([[0, 0, 0], [120, 0, 0], [0, 90, 0], [40, 30, 110]], dtype=float)
    pos = np.zeros((n, 10, 3))
    for f in range(n):
        a, b = 1.3 * np.sin(1.7 * t[f]), 0.8 * np.cos(1.1 * t[f])
        rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
        pos[f, :4] = body @ (rz @ rx).T + [300 * t[f], 50 * np.sin(t[f]), 900]
    for j in range(4, 10):
        phase = rng.uniform(0, 2 * np.pi, 3)
        pos[:, j] = pos[:, j % 4] + 250 * np.sin(2.3 * t[:, None] + phase) + 400
    gapped = pos.copy()
    gapped[200:330, 3] = np.nan  # a cluster marker, about a second
    gapped[50:90, 6] = np.nan
    return pos, gapped


def _matrix(p: np.ndarray) -> np.ndarray:
    return p.transpose(1, 2, 0).reshape(-1, p.shape[0])


def _positions(x: np.ndarray, n_points: int) -> np.ndarray:
    return x.reshape(n_points, 3, -1).transpose(2, 0, 1)


def test_auto_holds_the_distances_of_a_rigid_cluster() -> None:
    truth, gapped = _take()
    x = _matrix(gapped)
    # The validated average alone (per_gap=False): its own projection, which fill replaces.
    held = solve(x, np.isfinite(x), per_gap=False)
    free = solve(x, np.isfinite(x), constraints=False, per_gap=False)
    assert held.params["constraints"] is True and free.params["constraints"] is False
    assert held.info["constraints_held"]["n_used"] >= 1
    ph, pf = _positions(held.matrix, 10), _positions(free.matrix, 10)
    gap = slice(200, 330)
    for q in range(3):  # the filled marker's distances to its partners, against the truth's
        true_d = np.linalg.norm(truth[gap, 3] - truth[gap, q], axis=1)
        err_h = np.abs(np.linalg.norm(ph[gap, 3] - ph[gap, q], axis=1) - true_d).max()
        err_f = np.abs(np.linalg.norm(pf[gap, 3] - pf[gap, q], axis=1) - true_d).max()
        assert err_h < 1.0 < err_f

    def rmse(p: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((p[gap, 3] - truth[gap, 3]) ** 2, axis=1))))

    assert rmse(ph) < rmse(pf)
    # Measured samples never move.
    obs = np.isfinite(x)
    assert np.array_equal(held.matrix[obs], x[obs])


def test_fill_applies_its_own_constraints_not_the_solvers() -> None:
    """``fill(constraints="none")`` is auto without constraints, not auto's own projection."""
    _, gapped = _take(1)
    m = rankfill.Motion(gapped, [f"m{i}" for i in range(10)], 120.0, units="mm")
    out = rankfill.fill(m, constraints="none", validation_rounds=0, max_edge_gap=None)
    x = m.to_matrix()
    free = rankfill.complete(x, method="auto", constraints=False, per_gap=False)
    held = rankfill.complete(x, method="auto", per_gap=False)
    gaps = np.isnan(gapped)
    assert np.allclose(out.positions[gaps], _positions(free.matrix, 10)[gaps], atol=1e-9)
    assert not np.allclose(out.positions[gaps], _positions(held.matrix, 10)[gaps], atol=1e-3)


def test_units_scale_the_tolerances() -> None:
    """The same take in metres, told so, is held the same way."""
    _, gapped = _take(2)
    x = _matrix(gapped)
    mm = solve(x, np.isfinite(x))
    m = solve(x / 1000.0, np.isfinite(x), units="m")
    assert np.allclose(m.matrix * 1000.0, mm.matrix, atol=1e-6)
    # Not told: metres are recognised from the body's size, millimetres too.
    guessed = solve(x / 1000.0, np.isfinite(x))
    assert guessed.info["units_used"] == "m" and mm.info["units_used"] == "mm"
    assert np.allclose(guessed.matrix * 1000.0, mm.matrix, atol=1e-6)


def test_fill_and_auto_hold_the_same_distances() -> None:
    """One rule, two doors: the Motion-level fill and the matrix-level auto agree."""
    _, gapped = _take(3)
    m = rankfill.Motion(gapped, [f"m{i}" for i in range(10)], 120.0, units="mm")
    out = rankfill.fill(m, constraints="learned", validation_rounds=0, max_edge_gap=None)
    held = rankfill.complete(m.to_matrix(), method="auto", per_gap=False)
    gaps = np.isnan(gapped)
    assert out.fill_report.constraints["n_used"] >= 1
    assert np.allclose(out.positions[gaps], _positions(held.matrix, 10)[gaps], atol=1e-6)


def test_filled_joints_take_their_skeletons_segment_lengths() -> None:
    """Two joints of a chain missing together (elbow and wrist; knee and ankle) on CMU 07_01,
    whose segments are exact: every segment with a filled end ends within 1e-3 of its length.
    The Jacobi rounds of the distance projection alone stalled at 1.5 % (2.8 mm), and the
    blends and the second pass, which average fills, moved segments off again."""
    from rankfill import data

    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    assert walk.skeleton is not None and walk.skeleton.lengths is not None
    edges = np.asarray(walk.skeleton.edges)
    lengths = np.asarray(walk.skeleton.lengths)
    for pair in (["rhumerus", "rradius"], ["lfemur", "ltibia"]):
        pos = walk.positions.copy()
        pos[100:160, [walk.point_names.index(p) for p in pair]] = np.nan
        out = rankfill.fill(walk.replace(positions=pos), max_error=None)
        missing = np.isnan(pos[..., 0])
        touched = missing[:, edges[:, 0]] | missing[:, edges[:, 1]]
        off = np.abs(walk.skeleton.edge_lengths(out.positions) - lengths) / lengths
        assert touched.any() and off[touched].max() <= 1.5e-3, (pair, off[touched].max())


def test_filled_joints_keep_the_rigid_distances_no_segment_holds() -> None:
    """CMU 07_01's hip joints are rigid with each other (the pelvis), though no bone joins
    them. A hip joint filled and settled onto its two segments alone (root, knee) slid along
    the circle they allow, 0.57 mm off the other hip; the learned distance settled with the
    segments holds it within 0.1 mm, the segments still exact."""
    from rankfill import data

    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    assert walk.skeleton is not None and walk.skeleton.lengths is not None
    names = walk.point_names
    j, k = names.index("lhipjoint"), names.index("rhipjoint")
    pos = walk.positions.copy()
    pos[100:220, j] = np.nan
    out = rankfill.fill(walk.replace(positions=pos), max_error=None)
    truth = np.linalg.norm(walk.positions[:, j] - walk.positions[:, k], axis=1)
    assert truth.std() < 1e-9
    held = np.linalg.norm(out.positions[100:220, j] - out.positions[100:220, k], axis=1)
    assert np.abs(held - truth[0]).max() < 0.1
    edges = np.asarray(walk.skeleton.edges)
    lengths = np.asarray(walk.skeleton.lengths)
    touched = (edges == j).any(axis=1)
    off = np.abs(walk.skeleton.edge_lengths(out.positions[100:220]) - lengths) / lengths
    assert off[:, touched].max() <= 1.5e-3


def test_a_joint_take_without_its_skeleton_keeps_its_rigid_distances() -> None:
    """CMU 07_01 read without its skeleton (a matrix of joint positions): the distances
    learned rigid to rounding (its bones, the pelvis) are its segments. The knee and ankle
    filled together end within 1e-3 of every such distance to a joint next to them; the
    Jacobi rounds alone left them up to 1.5 % off."""
    from rankfill import data

    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    names = walk.point_names
    gap = [names.index("lfemur"), names.index("ltibia")]
    pos = walk.positions.copy()
    pos[100:160, gap] = np.nan
    out = rankfill.fill(walk.replace(positions=pos, skeleton=None), max_error=None)
    truth = walk.positions
    worst = 0.0
    for j in gap:
        for k in range(walk.n_points):
            d = np.linalg.norm(truth[:, j] - truth[:, k], axis=1)
            if k == j or d.std() > 1e-9 * d.mean() or d.mean() > 400:
                continue
            held = np.linalg.norm(out.positions[100:160, j] - out.positions[100:160, k], axis=1)
            worst = max(worst, float(np.abs(held - d[0]).max() / d[0]))
    assert 0.0 < worst <= 1.5e-3, worst


def test_a_joint_take_fills_the_same_with_its_skeleton_or_without() -> None:
    """CMU 07_01's bones are exact in its joint positions, so its skeleton says nothing the
    take does not: the segments it confirms are held as the take's own distances, and the fill
    is the same with the skeleton as without (the segments settled on their own after the
    distances no bone holds made one case 6x worse with the skeleton). A skeleton whose stated
    lengths the take does not hold still has the last word."""
    from rankfill import data

    walk = rankfill.read(data.CMU_07_01_AMC).to_units("mm")
    assert walk.skeleton is not None and walk.skeleton.lengths is not None
    names = walk.point_names
    pos = walk.positions.copy()
    for name, a, b in (
        ("rhumerus", 40, 90),
        ("rradius", 60, 120),
        ("lfemur", 150, 210),
        ("ltibia", 170, 240),
        ("lowerback", 100, 160),
        ("rhipjoint", 20, 70),
    ):
        pos[a:b, names.index(name)] = np.nan
    gapped = walk.replace(positions=pos)
    with_skeleton = rankfill.fill(gapped, max_error=None)
    without = rankfill.fill(gapped.replace(skeleton=None), max_error=None)
    missing = np.isnan(pos[..., 0])
    assert np.isfinite(with_skeleton.positions[missing]).all()
    np.testing.assert_array_equal(with_skeleton.positions, without.positions)

    # Stated lengths 4 % longer than the take's (within the 10 % the projection accepts).
    stretched = np.asarray(walk.skeleton.lengths) * 1.04
    skeleton = type(walk.skeleton)(walk.skeleton.edges, stretched)
    out = rankfill.fill(gapped.replace(skeleton=skeleton), max_error=None)
    edges = np.asarray(walk.skeleton.edges)
    touched = missing[:, edges[:, 0]] ^ missing[:, edges[:, 1]]
    off = np.abs(skeleton.edge_lengths(out.positions) - stretched) / stretched
    assert touched.any() and off[touched].max() <= 1.5e-3, off[touched].max()
