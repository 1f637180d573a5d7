"""The compiled kernels of ShapeIndex (analysis/_distance_numba.py) against the numpy form: the KD-tree
search's compiled refinement gives the same distances and nearest triangles bit for bit, the blocked
scan of small meshes the same distances (and the smallest id among nearest triangles), all exact
against brute force; and the rules that choose between them."""
import subprocess
import sys

import numpy as np
import pytest
from conftest import NEEDS_NUMBA, icosphere, noisy
from test_distance import brute_ours, fan

from smoothcli.analysis import distance as D
from smoothcli.analysis.metrics import compare
from smoothcli.mesh.shape import Shape


def soup(seed=7):
    """Random triangles with slivers, needles and huge ones (as in test_distance), and far points."""
    rng = np.random.default_rng(seed)
    T = rng.normal(size=(150, 3, 3))
    T[:30, 2] = T[:30, 0] + (T[:30, 1] - T[:30, 0]) * rng.uniform(size=(30, 1)) + 1e-7 * rng.normal(size=(30, 3))
    T[30:60, 1] = T[30:60, 0] + 1e-6 * rng.normal(size=(30, 3))
    T[60:70] *= 40
    V, F = T.reshape(-1, 3), np.arange(450).reshape(-1, 3)
    P = np.concatenate([rng.normal(size=(300, 3)) * 2, rng.normal(size=(50, 3)) * 1e4, V[::7]])
    return V, F, P


def sphere():
    V, F = icosphere(3)
    W = noisy(V, F, 0.3, seed=4)
    rng = np.random.default_rng(5)
    return V, F, np.concatenate([W, W * 1.5, rng.normal(size=(300, 3)) * rng.uniform(0.01, 4, (300, 1))])


def valence_fan():
    V, F = fan(3000, noise=1e-3)
    flat, _ = fan(3000)
    return flat, F, np.concatenate([V, V[F].mean(axis=1)[::10]])


def index(V, F, compiled):
    """A KD-tree index (no blocked scan) with the compiled refinement or the numpy one."""
    saved, D.BLOCKED_UP_TO = D.BLOCKED_UP_TO, -1
    try:
        idx = D.ShapeIndex(V, F)
    finally:
        D.BLOCKED_UP_TO = saved
    assert idx.blocks is None
    if compiled:
        from smoothcli.analysis._distance_numba import measure_triangles

        idx.compiled = measure_triangles
    else:
        idx.compiled = False
    return idx


@NEEDS_NUMBA
@pytest.mark.parametrize("shape", [soup, sphere, valence_fan])
def test_compiled_refinement_equals_numpy_bit_for_bit_and_brute_force(shape):
    V, F, P = shape()
    fast, ids_fast = index(V, F, True).nearest(P)
    slow, ids_slow = index(V, F, False).nearest(P)
    assert np.array_equal(fast, slow)
    assert np.array_equal(ids_fast, ids_slow)
    want = brute_ours(P, V, F)
    scale = want + np.linalg.norm(V.max(axis=0) - V.min(axis=0))  # rounding of coordinates of this size
    assert np.max(np.abs(fast - want) / scale) < 1e-15
    # the nearest triangle named is one at the distance found
    assert np.array_equal(index(V, F, False).pair_distance(P, ids_fast), fast)


def smallest_nearest_id(P, V, F):
    """Brute force: per point, the least squared distance to any triangle (numpy form) and the
    smallest id attaining it."""
    idx = index(V, F, False)
    d2 = np.stack([idx._pair_dist2(P, np.full(len(P), t)) for t in range(len(F))], axis=1)
    low = d2.min(axis=1)
    return low, np.argmax(d2 == low[:, None], axis=1)


@NEEDS_NUMBA
@pytest.mark.parametrize("shape", [soup, sphere])
def test_the_blocked_scan_gives_the_kd_search_distances_and_the_smallest_nearest_id(shape):
    V, F, P = shape()
    import smoothcli.analysis._distance_numba  # noqa: F401  (numba loaded: small meshes take the scan)

    scan = D.ShapeIndex(V, F)
    if shape is soup:  # slivers are measured by their sides (segments): the trees search them
        assert scan.blocks is None
        return
    assert scan.blocks is not None and scan.trees == []
    d, ids = scan.nearest(P)
    kd, _ = index(V, F, False).nearest(P)
    assert np.array_equal(d, kd)
    low, first = smallest_nearest_id(P, V, F)
    assert np.array_equal(d, np.sqrt(low))
    assert np.array_equal(ids, first)  # ties (a point on an edge, a vertex) go to the smallest id
    # a seed (good, bad or none) changes neither the distance nor the id
    rng = np.random.default_rng(1)
    for seed in (rng.integers(0, len(F), len(P)), np.where(rng.uniform(size=len(P)) < 0.5, -1, ids)):
        ds, ids_s = scan.nearest(P, seed=seed)
        assert np.array_equal(ds, d) and np.array_equal(ids_s, ids)


@NEEDS_NUMBA
def test_the_blocked_scan_is_exact_on_its_own_vertices_edges_and_far_points(monkeypatch):
    import smoothcli.analysis._distance_numba  # noqa: F401

    V, F = icosphere(4)  # 5120 triangles: over the limit, so the limit is raised for this test
    monkeypatch.setattr(D, "BLOCKED_UP_TO", 10**6)
    scan = D.ShapeIndex(V, F)
    monkeypatch.undo()
    assert scan.blocks is not None
    E = V[F[:, [0, 1]]].mean(axis=1)  # edge midpoints: at distance 0 of two triangles
    P = np.concatenate([V, E, V * 3.0, V * 1e-3])
    d, ids = scan.nearest(P)
    kd, _ = index(V, F, True).nearest(P)
    assert np.array_equal(d, kd)
    assert np.all(d[:len(V) + len(E)] < 1e-15)
    want = brute_ours(P, V, F)
    assert np.max(np.abs(d - want)) < 1e-14


@pytest.mark.parametrize("blocked", [pytest.param(True, marks=NEEDS_NUMBA), False])
def test_points_that_are_not_finite_are_refused_by_either_search(blocked, monkeypatch):
    from smoothcli.errors import ParameterError

    V, F = icosphere(1)
    if blocked:
        import smoothcli.analysis._distance_numba  # noqa: F401  (numba loaded: the blocked scan)
    else:
        monkeypatch.setattr(D, "BLOCKED_UP_TO", -1)
    idx = D.ShapeIndex(V, F)
    assert (idx.blocks is not None) is blocked
    for bad in (np.nan, np.inf):
        with pytest.raises(ParameterError, match="NaN or infinite"):
            idx.nearest(np.array([[0.0, 0, 0], [bad, 0, 0]]))


def test_a_batch_of_small_meshes_imports_no_kd_tree():
    code = ("import sys, numpy as np\n"
            "from smoothcli.analysis import distance as D\n"
            "from smoothcli.backend import policy\n"
            "D.preload(10**6, largest=1000)\n"
            "V = np.random.default_rng(0).normal(size=(300, 3)); F = np.arange(300).reshape(-1, 3)\n"
            "D.ShapeIndex(V, F).distance(V + 0.1)\n"
            "print(policy.numba_available() and policy.mode() != 'scipy', 'scipy.spatial' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    compiled, spatial = (x == "True" for x in out)
    assert spatial is (not compiled)  # with numba: the blocked scan, and no scipy.spatial; without, the trees


@NEEDS_NUMBA
def test_compare_gives_the_same_figures_with_either_refinement(monkeypatch):
    V, F = icosphere(3)
    a, b = Shape(V, F), Shape(noisy(V, F, 0.3, seed=2), F)
    monkeypatch.setattr(D, "COMPILED_FROM", 0)  # every search compiled
    fast = compare(a, b)
    monkeypatch.setattr(D, "COMPILED_FROM", 10**18)
    monkeypatch.setitem(__import__("sys").modules, "numba", None)  # as if numba were not loaded
    monkeypatch.setattr(D.policy, "numba_available", lambda: False)
    slow = compare(a, b)
    assert fast == slow


def test_choice_of_refinement(monkeypatch):
    V, F = icosphere(2)
    monkeypatch.setenv("SMOOTHCLI_BACKEND", "scipy")
    idx = D.ShapeIndex(V, F)
    idx.distance(V)
    assert idx.compiled is False  # the numpy form when the scipy back end is asked for
    monkeypatch.setattr(D.policy, "numba_available", lambda: False)
    monkeypatch.setenv("SMOOTHCLI_BACKEND", "auto")
    idx = D.ShapeIndex(V, F)
    idx.distance(V)
    assert idx.compiled is False  # and without numba
    segs = D.ShapeIndex(V[:, :2], np.array([[0, 1], [1, 2]]))
    assert segs._kernel(segs.groups[0]) is None  # segments stay on numpy


@NEEDS_NUMBA
@pytest.mark.parametrize("above", [-1.0, 0.02, 0.05])
def test_compiled_leaf_bounds_equal_numpy_bit_for_bit(above):
    # above = -1: every leaf takes all three bounds (the centroid's triangle, then its corners')
    V, F = icosphere(3)
    W = noisy(V, F, 0.3, seed=8)
    fast, slow = index(W, F, True), index(W, F, False)
    X = V[F]
    dv, av = fast.nearest(V)
    dc, rc = fast.nearest(X.mean(axis=1))
    L = np.max(np.linalg.norm(X - np.roll(X, 1, axis=1), axis=2), axis=1)
    args = (X, dv[F], av[F], L)
    assert fast.compiled_triangles() is not None and slow.compiled_triangles() is None
    got = D._leaf_bounds(*args, fast, above, (dc, rc))
    want = D._leaf_bounds(*args, slow, above, (dc, rc))
    assert np.array_equal(got, want)
    # and they are upper bounds: no point of a leaf (corners, centroid) is farther
    assert np.all(got >= np.maximum(dv[F].max(axis=1), dc))


@NEEDS_NUMBA
def test_the_blocked_scan_hierarchy_holds_every_triangle_in_its_boxes_and_sphere():
    from smoothcli.analysis._distance_numba import block_hierarchy

    V, F, _ = soup()
    V = V[F[60:]].reshape(-1, 3)  # no slivers: one group of triangles (some of them huge)
    F = np.arange(len(V)).reshape(-1, 3)
    idx = D.ShapeIndex(V, F)
    assert idx.blocks is not None
    a, b, c = (V[F[:, j]] for j in range(3))
    sstart, bstart, members, slo, shi, blo, bhi, tc, tr = block_hierarchy(a, b - a, c - a, 8)
    assert np.array_equal(np.sort(members), np.arange(len(F)))
    assert bstart[0] == 0 and bstart[-1] == len(F) and np.all(np.diff(bstart)[:-1] == 8)
    assert sstart[-1] == len(bstart) - 1
    T = V[F]
    for j in range(len(bstart) - 1):
        own = members[bstart[j]:bstart[j + 1]]
        assert np.all(T[own].min(axis=1) >= blo[j]) and np.all(T[own].max(axis=1) <= bhi[j])
    for s in range(len(sstart) - 1):
        assert np.all(blo[sstart[s]:sstart[s + 1]] >= slo[s]) and np.all(bhi[sstart[s]:sstart[s + 1]] <= shi[s])
    assert np.all(np.linalg.norm(T - tc[:, None], axis=2).max(axis=1) <= tr * (1 + 1e-15))


def test_unit_normals_are_nps_cross_product_bit_for_bit():
    # the normal's length is an einsum, whose sums follow the memory layout: the cross product must
    # be laid out as np.cross lays it out (C order), or the normals (and distances) move in the last bit
    V, F = icosphere(3)
    W = noisy(V, F, 0.3, seed=3)
    g = D.ShapeIndex(W, F).groups[0]
    e0, e1 = W[F[:, 1]] - W[F[:, 0]], W[F[:, 2]] - W[F[:, 0]]
    n = np.cross(e0, e1)
    n = n / np.sqrt(np.einsum("...i,...i->...", n, n))[:, None]
    assert all(np.array_equal(g["normal"][j], n[:, j]) for j in range(3))
