"""Exact point-to-shape distances and the two-sided surface distances: against brute force and
trimesh.proximity on random and adversarial cases, the covering that makes the search exact, the
Hausdorff guarantee hausdorff <= H <= hausdorff + bound, and scale invariance."""
import numpy as np
import pytest
import trimesh
from conftest import face_plane_radius, icosphere, noisy, polygon
from scipy.spatial import cKDTree

from smoothcli.analysis import distance as D
from smoothcli.analysis import metrics as M
from smoothcli.errors import ParameterError
from smoothcli.mesh.geometry import bbox_diagonal
from smoothcli.mesh.shape import Shape


def brute_distance(P, V, F):
    """Distance from points to triangles by trimesh's closest point, triangle by triangle."""
    tri = V[F]
    best = np.full(len(P), np.inf)
    for t in range(len(tri)):
        cp = trimesh.triangles.closest_point(np.repeat(tri[t:t + 1], len(P), 0), P)
        best = np.minimum(best, np.linalg.norm(cp - P, axis=1))
    return best


def brute_ours(P, V, F):
    """The same by this module's own reference function, all pairs at once (any dimension)."""
    T = V[F]
    return D.point_triangle_distance(P[:, None], T[None, :, 0], T[None, :, 1], T[None, :, 2]).min(axis=1)


def test_point_triangle_distance_matches_trimesh():
    rng = np.random.default_rng(3)
    tri = rng.normal(size=(400, 3, 3))
    P = rng.normal(size=(400, 3)) * 2
    cp = trimesh.triangles.closest_point(tri, P)
    want = np.linalg.norm(cp - P, axis=1)
    got = D.point_triangle_distance(P, tri[:, 0], tri[:, 1], tri[:, 2])
    assert np.max(np.abs(got - want)) < 1e-12


def test_shape_index_exact_against_brute_force():
    rng = np.random.default_rng(1)
    V, F = icosphere(2)
    V = noisy(V, F, 0.3)
    # add one huge triangle and one degenerate one (a segment) so that every code path runs
    n = len(V)
    V = np.vstack([V, [[6, 0, 0], [0, 6, 0], [0, 0, 6], [2, 2, 2], [3, 3, 3]]])
    F = np.vstack([F, [[n, n + 1, n + 2], [n + 3, n + 4, n + 4]]])
    P = rng.normal(size=(500, 3)) * rng.uniform(0.1, 5, (500, 1))
    idx = D.ShapeIndex(V, F)
    got, ids = idx.nearest(P)
    assert np.max(np.abs(got - brute_distance(P, V, F))) < 1e-12
    assert np.array_equal(idx.pair_distance(P, ids), got)  # the id names a nearest primitive
    assert np.array_equal(idx.distance(P), got)


def test_seeded_search_gives_the_same_distances_as_an_unseeded_one():
    """A seed (a primitive per point, -1 for none) only bounds the search: the distances are the
    same bits, and the id returned still names a nearest primitive. Seeds that are far from the
    point (random ones) and slivers (whose triangle id is -1: measured by their sides) included."""
    rng = np.random.default_rng(7)
    V, F = icosphere(2)
    V = noisy(V, F, 0.3)
    n = len(V)
    V = np.vstack([V, [[2, 2, 2], [3, 3, 3]]])
    F = np.vstack([F, [[n, n + 1, n + 1]]])  # a sliver: measured by its sides
    idx = D.ShapeIndex(V, F)
    assert idx.triangle_ids[-1] == -1 and np.array_equal(idx.triangle_ids[:-1], np.arange(len(F) - 1))
    P = rng.normal(size=(400, 3)) * rng.uniform(0.1, 3, (400, 1))
    plain, _ = idx.nearest(P)
    n_prim = int(idx.offsets[-1])
    for seed in (rng.integers(0, n_prim, len(P)), np.where(rng.random(len(P)) < 0.5, -1, 0),
                 idx.nearest(P)[1]):
        got, ids = idx.nearest(P, seed=seed)
        assert np.array_equal(got, plain)
        assert np.array_equal(idx.pair_distance(P, ids), got)


def test_same_connectivity_seeds_change_no_figure():
    """compare() builds one Cells for a source and its smoothed output, which seeds the searches with
    the partner faces; every figure is the same bits as when the two are taken as unrelated shapes."""
    V, F = icosphere(3)
    ref = Shape(V, F)
    cand = Shape(noisy(V, F, 0.4, seed=3), F.copy())
    seeded = M.compare(ref, cand)
    import smoothcli.analysis.metrics as metrics_module

    original = metrics_module._same_connectivity
    try:
        metrics_module._same_connectivity = lambda a, b: False
        unrelated = M.compare(ref, cand)
    finally:
        metrics_module._same_connectivity = original
    assert seeded == unrelated
    assert seeded["hausdorff"] > 0 and seeded["hausdorff"] <= seeded["max_displacement"]


def test_shape_index_segments_and_points():
    rng = np.random.default_rng(2)
    V = rng.normal(size=(50, 3))
    seg = np.column_stack([np.arange(49), np.arange(1, 50)])
    P = rng.normal(size=(300, 3))
    want = D.point_triangle_distance(P[:, None], V[seg[:, 0]], V[seg[:, 1]], V[seg[:, 1]]).min(axis=1)
    assert np.max(np.abs(D.ShapeIndex(V, seg).distance(P) - want)) < 1e-13
    from scipy.spatial import cKDTree

    want = cKDTree(V).query(P)[0]
    assert np.max(np.abs(D.ShapeIndex(V).distance(P) - want)) < 1e-13
    with pytest.raises(ParameterError):
        D.ShapeIndex(V).distance(P[:, :2])


def test_quadrature_weights_and_budget():
    V, F = icosphere(3)
    for budget in (1280, 5000, 40000):
        Q, W = D.quadrature(V, F, budget)
        assert len(Q) <= budget and W.sum() == pytest.approx(M.area(V, F), rel=1e-12)
        # the midpoint rule integrates affine functions exactly: the first moment of the surface
        m = trimesh.Trimesh(V + [1, 2, 3], F)
        Q, W = D.quadrature(V + [1, 2, 3], F, budget)
        assert np.sum(W[:, None] * Q, axis=0) == pytest.approx(m.triangles_center.T @ m.area_faces, rel=1e-12)
    # fewer points than faces: the vertices, weighted by their areas
    Q, W = D.quadrature(V, F, 1000)
    assert len(Q) == len(V) and W.sum() == pytest.approx(M.area(V, F), rel=1e-12)
    Vc, lines = polygon(12)
    seg = Shape(Vc, lines=lines).segments()
    Q, W = D.quadrature(Vc, seg, 500)
    assert len(Q) <= 500 and W.sum() == pytest.approx(M.length(Vc, seg), rel=1e-13)


def test_one_sided_bounds_hold_against_dense_brute_force():
    # noisy sphere against the clean one: the supremum over the candidate surface lies in [max, upper]
    V, F = icosphere(2)
    W = noisy(V, F, 0.3, seed=5)
    idx = D.ShapeIndex(V, F)
    dense, _ = D.quadrature(W, F, 400000)  # about 1250 points per face
    truth_low = idx.distance(dense).max()
    gaps = []
    for budget in (0, 300, 3000, 30000):
        d = D.one_sided_distance(W, F, idx, samples=budget)
        assert d["max"] <= d["upper"]
        assert truth_low <= d["upper"] + 1e-12  # the upper bound is an upper bound
        gaps.append(d["upper"] - d["max"])
    assert gaps[-1] <= gaps[0] and gaps[-1] < 1e-3
    # the Lipschitz bound alone (no convexity: the other shape is far from every corner's primitive)
    # on a square against its rim, where the supremum (1, at the centre) is no vertex
    square = np.array([[0.0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]])
    rim = D.ShapeIndex(square, np.array([[0, 1], [1, 2], [2, 3], [3, 0]]))
    coarse = D.one_sided_distance(square, np.array([[0, 1, 2], [0, 2, 3]]), rim, samples=0)
    assert coarse["max"] == pytest.approx(2 / 3, rel=1e-15)  # vertices 0, face centroids 2/3
    assert coarse["upper"] >= 1.0
    fine = D.one_sided_distance(square, np.array([[0, 1, 2], [0, 2, 3]]), rim, samples=2000, tol=1e-6)
    assert fine["max"] == 1.0 and fine["upper"] - 1.0 < 1e-3


# --- surface distances ----------------------------------------------------------------------------


def test_hausdorff_sphere_against_larger_sphere():
    V, F = icosphere(3)
    for eps in (0.1, 0.01):
        d = D.surface_distances(V, F, (1 + eps) * V, F, samples=20000)
        # attained at the larger sphere's vertices (a sample); the bound holds in any case
        assert d["hausdorff"] == pytest.approx(eps, abs=1e-12)
        assert abs(d["hausdorff"] - eps) <= d["hausdorff_sampling_bound"] + 1e-15  # (rounding)
        assert d["hausdorff_relative"] == pytest.approx(eps / bbox_diagonal(V), rel=1e-12)
        assert eps * face_plane_radius(V, F) < d["mean_surface_distance"] < eps


def test_hausdorff_identical_is_zero():
    V, F = icosphere(3)
    d = D.surface_distances(V, F, V, F)
    assert d["hausdorff"] < 1e-12 and d["mean_surface_distance"] < 1e-12


def test_hausdorff_attained_between_samples_is_within_bound():
    # a square [0, 2]^2 against its own rim: the farthest surface point is the centre, at distance 1
    V = np.array([[0.0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    rim = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    bounds = []
    for budget in (0, 10, 37, 200, 5000):
        d = D.surface_distances(V, F, V, rim, samples=budget)
        assert d["hausdorff"] <= 1 + 1e-12
        assert 1 - d["hausdorff"] <= d["hausdorff_sampling_bound"]
        bounds.append(d["hausdorff_sampling_bound"])
    assert bounds == sorted(bounds, reverse=True)
    # enough budget: the refinement reaches the centre and stops at 1e-4 of the bounding-box diagonal
    assert d["hausdorff"] == 1.0 and d["hausdorff_sampling_bound"] <= 1e-4 * np.sqrt(8)
    # the mean distance to the rim over the square is 1/3 (mean of min(x, y, 2-x, 2-y)), rim to square 0
    d = D.surface_distances(V, F, V, rim, samples=400000)
    assert d["mean_surface_distance"] == pytest.approx(0.5 * (1 / 3 + 0.0), abs=1e-5)


def test_hausdorff_different_connectivity_bound_is_consistent():
    a = trimesh.creation.icosphere(subdivisions=2, radius=1.05)
    V, F = icosphere(3)
    lo = D.surface_distances(V, F, a.vertices, a.faces, samples=3000)
    hi = D.surface_distances(V, F, a.vertices, a.faces, samples=60000)
    # both are lower bounds of the true H, each within its own bound of it
    assert hi["hausdorff"] <= lo["hausdorff"] + lo["hausdorff_sampling_bound"]
    assert lo["hausdorff"] <= hi["hausdorff"] + hi["hausdorff_sampling_bound"]
    assert 0.04 < lo["hausdorff"] < 0.06 and hi["hausdorff_sampling_bound"] <= lo["hausdorff_sampling_bound"]
    assert lo["hausdorff_sampling_bound"] < 1e-3


def test_curve_distances():
    x = np.linspace(0, 1, 5)
    A = np.column_stack([x, np.zeros(5)])
    segA = np.column_stack([np.arange(4), np.arange(1, 5)])
    x2 = np.linspace(0, 1, 9)
    B = np.column_stack([x2, np.full(9, 0.5)])
    segB = np.column_stack([np.arange(8), np.arange(1, 9)])
    d = D.surface_distances(A, segA, B, segB)
    assert d["hausdorff"] == pytest.approx(0.5, abs=1e-15)
    assert d["mean_surface_distance"] == pytest.approx(0.5, abs=1e-15)
    # the same line with other vertices: distance 0
    d = D.surface_distances(A, segA, B - [0, 0.5], segB)
    assert d["hausdorff"] < 1e-15
    with pytest.raises(ParameterError):
        D.surface_distances(A, segA, np.zeros((3, 3)), None)


def test_point_sets():
    A = np.array([[0.0, 0], [1, 0]])
    B = np.array([[0.0, 0.25], [1, 0], [3, 0]])
    d = D.surface_distances(A, None, B, None)
    assert d["hausdorff"] == 2.0 and d["mean_surface_distance"] == pytest.approx(0.5 * (0.125 + 2.25 / 3))
    assert d["hausdorff_sampling_bound"] == 0.0  # a point set is measured exactly


# --- adversarial shapes and points ---------------------------------------------------------------


def fan(n, noise=0.0, seed=0):
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = np.vstack([[0, 0, 0.0], np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], 1)])
    F = np.stack([np.zeros(n, int), np.arange(1, n + 1), np.roll(np.arange(1, n + 1), -1)], 1)
    V[:, 2] += np.random.default_rng(seed).normal(0, noise, len(V)) if noise else 0.0
    return V, F


def test_points_on_vertices_and_edges_measure_zero():
    V, F = icosphere(2)
    V = noisy(V, F, 0.3, seed=1)
    idx = D.ShapeIndex(V, F)
    assert np.all(idx.distance(V) == 0.0)  # a corner is measured exactly
    rng = np.random.default_rng(4)
    E = F[:, [0, 1]]
    t = rng.uniform(size=(len(E), 1))
    on_edges = V[E[:, 0]] + t * (V[E[:, 1]] - V[E[:, 0]])
    assert idx.distance(on_edges).max() < 1e-15
    b = rng.dirichlet([1, 1, 1], len(F))
    inside = np.einsum("ij,ijk->ik", b, V[F])
    assert idx.distance(inside).max() < 1e-15


def test_random_triangle_soups_slivers_and_far_points_against_trimesh():
    rng = np.random.default_rng(7)
    # a soup of random triangles, slivers (one corner near the opposite side), needles (two
    # corners together), caps and huge ones, queried from near, far and exactly on corners
    T = rng.normal(size=(150, 3, 3))
    T[:30, 2] = T[:30, 0] + (T[:30, 1] - T[:30, 0]) * rng.uniform(size=(30, 1)) + 1e-7 * rng.normal(size=(30, 3))
    T[30:60, 1] = T[30:60, 0] + 1e-6 * rng.normal(size=(30, 3))
    T[60:70] *= 40
    V, F = T.reshape(-1, 3), np.arange(450).reshape(-1, 3)
    P = np.concatenate([rng.normal(size=(300, 3)) * 2, rng.normal(size=(50, 3)) * 1e4, V[::7]])
    got, ids = D.ShapeIndex(V, F).nearest(P)
    want = brute_distance(P, V, F)
    assert np.max(np.abs(got - want) / np.maximum(1.0, want)) < 1e-12
    assert np.max(np.abs(got - brute_ours(P, V, F))) <= 1e-12 * np.maximum(1.0, want).max()
    # trimesh's own nearest-point search agrees where it is reliable (away from degenerate faces);
    # it needs rtree, which only some environments have (the comparison above needs nothing more)
    pytest.importorskip("rtree", reason="trimesh.proximity needs rtree")
    tm = trimesh.Trimesh(V[450 - 240:], F[:80], process=False)
    near = rng.normal(size=(200, 3))
    _, dist, _ = trimesh.proximity.closest_point(tm, near)
    assert np.max(np.abs(D.distance_to_shape(near, tm.vertices, tm.faces) - dist)) < 1e-9


def test_high_valence_fan_is_exact_and_cheap():
    V, F = fan(3000, noise=1e-3)
    flat, _ = fan(3000)
    idx = D.ShapeIndex(flat, F)
    assert sum(t["m"] for t in idx.trees) < 100 * len(F)  # slivers: pieces along their length only
    rng = np.random.default_rng(2)
    P = np.concatenate([V, V[F].mean(axis=1)[::10], rng.normal(0, 0.02, (100, 3))])
    got = idx.distance(P)
    want = brute_ours(P, flat, F)
    assert np.max(np.abs(got - want)) < 1e-14
    d = D.surface_distances(flat, F, V, F, samples=2000)
    # the candidate's vertices sit over the reference's, so H is the largest |z| and the bound is tight
    assert d["hausdorff"] == pytest.approx(np.abs(V[:, 2]).max(), rel=1e-9)
    assert d["hausdorff_sampling_bound"] < 1e-9


def test_covering_pieces_cover_every_point_of_their_triangle():
    rng = np.random.default_rng(11)
    T = rng.normal(size=(60, 3, 3))
    T[:20, 2] = T[:20, 0] + 0.5 * (T[:20, 1] - T[:20, 0]) + 1e-3 * rng.normal(size=(20, 3))  # caps
    T[20:40, 1] = T[20:40, 0] + 1e-3 * rng.normal(size=(20, 3))  # needles
    limit = np.full(60, 0.05)
    pts, own, rad = D._triangle_pieces(T[:, 0], T[:, 1], T[:, 2], np.arange(60), limit)
    assert rad.max() <= 0.05 * (1 + 1e-12)
    tree = cKDTree(pts)
    b = rng.dirichlet([1, 1, 1], (60, 400))
    X = np.einsum("tsi,tij->tsj", b, T)
    for t in range(60):  # every point of triangle t lies within its radius of one of t's pieces
        mine = np.flatnonzero(own == t)
        d = np.linalg.norm(X[t][:, None] - pts[mine][None], axis=2) - rad[mine][None]
        assert d.min(axis=1).max() <= 1e-12
    assert len(tree.data) < 60 * 4096


def test_two_dimensional_shapes_segments_and_point_sets():
    rng = np.random.default_rng(5)
    V2 = rng.normal(size=(40, 2))
    F2 = np.array([[i, i + 1, i + 2] for i in range(0, 36, 3)])
    P2 = rng.normal(size=(200, 2)) * 3
    T = V2[F2]
    want = D.point_triangle_distance(P2[:, None], T[None, :, 0], T[None, :, 1], T[None, :, 2]).min(axis=1)
    got = D.ShapeIndex(V2, F2).distance(P2)
    assert np.max(np.abs(got - want)) < 1e-13
    # a point inside a 2D triangle is at distance 0
    assert D.ShapeIndex(V2, F2).distance(T.mean(axis=1)).max() == 0.0
    # segments in 4D and a point set in 5D
    V4 = rng.normal(size=(30, 4))
    seg = np.column_stack([np.arange(29), np.arange(1, 30)])
    P4 = rng.normal(size=(100, 4))
    want = D.point_triangle_distance(P4[:, None], V4[seg[:, 0]], V4[seg[:, 1]], V4[seg[:, 1]]).min(axis=1)
    assert np.max(np.abs(D.ShapeIndex(V4, seg).distance(P4) - want)) < 1e-13
    V5 = rng.normal(size=(50, 5))
    P5 = rng.normal(size=(80, 5))
    assert np.max(np.abs(D.ShapeIndex(V5).distance(P5) - cKDTree(V5).query(P5)[0])) < 1e-13


def test_distance_to_shape_is_scale_invariant_and_does_not_underflow():
    V, F = icosphere(2)
    P = np.random.default_rng(0).normal(size=(50, 3))
    base = D.distance_to_shape(P, V, F)
    for s in (1e-150, 1e-40, 1e40, 1e150):
        got = D.distance_to_shape(P * s, V * s, F) / s
        assert np.max(np.abs(got - base)) < 1e-13
    assert D.unit_scale(V * 2.0 ** -900) == 2.0 ** -899 == 2.0 ** -900 * D.unit_scale(V)  # half-extent 1: 2
    assert D.unit_scale(np.zeros((3, 3))) == 1.0 and D.unit_scale(np.array([[np.inf, 0, 0]])) == 1.0


def test_hausdorff_guarantee_holds_on_random_perturbations():
    # hausdorff <= H <= hausdorff + bound, with H bounded below by a dense exact sampling of both sides
    V, F = icosphere(2)
    for seed in range(3):
        W = noisy(V, F, 0.4, seed=seed)
        d = D.surface_distances(V, F, W, F, samples=2000)
        low = vertices = 0.0
        for X, idx in ((W, D.ShapeIndex(V, F)), (V, D.ShapeIndex(W, F))):
            dense, _ = D.quadrature(X, F, 200000)
            vertices = max(vertices, idx.distance(X).max())
            low = max(low, vertices, idx.distance(dense).max())
        assert vertices <= d["hausdorff"]  # the exact distances at the vertices are part of the search
        assert low <= d["hausdorff"] + d["hausdorff_sampling_bound"] + 1e-12
        assert d["hausdorff_sampling_bound"] <= 1e-4 * bbox_diagonal(V) * 1.0001
