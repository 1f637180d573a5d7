"""Operator builds on every back end: the edge pattern against np.unique, cotangent weights, row
normalisation and clamping."""
import numpy as np
import pytest
from conftest import icosphere

from smoothcli.backend import build, policy
from smoothcli.backend.arrays import kernel_array


def reference_pattern(groups, segments, n):
    """Edge pattern by np.unique on packed directed keys: (indptr, indices, faces per edge)."""
    keys, weights = [], []
    for cells, w in [(g, 1) for g in groups] + ([(segments, 0)] if segments is not None else []):
        a = cells.ravel() if cells.shape[1] > 2 else cells[:, 0]
        b = np.roll(cells, -1, axis=1).ravel() if cells.shape[1] > 2 else cells[:, 1]
        keep = a != b
        keys += [a[keep] * n + b[keep], b[keep] * n + a[keep]]
        weights += [np.full(2 * keep.sum(), w)]
    keys, weights = np.concatenate(keys), np.concatenate(weights)
    uniq, inverse = np.unique(keys, return_inverse=True)
    counts = np.bincount(inverse, weights=weights, minlength=len(uniq)).astype(np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(uniq // n, minlength=n))])
    return indptr, uniq % n, counts


def mixed_cells():
    V, F = icosphere(2)
    quads = np.array([[0, 1, 2, 3], [3, 2, 4, 5], [5, 4, 4, 6]])  # one with a repeated corner
    tri = np.concatenate([F, [[7, 7, 8]]])  # a degenerate triangle: only its side 7-8 is an edge
    segments = np.array([[0, 1], [40, 41], [41, 42], [42, 42], [len(V), len(V) + 1]])  # on faces, off faces
    return [tri, quads], segments, len(V) + 3  # the last vertex is isolated


def assert_pattern(got, groups, segments, n):
    for g, r in zip(got, reference_pattern(groups, segments, n), strict=True):
        np.testing.assert_array_equal(g, r)


def test_edge_pattern_matches_np_unique(engine):
    groups, segments, n = mixed_cells()
    got = build.pattern_arrays(groups, segments, n)
    assert [g.dtype for g in got] == [np.int32, np.int32, np.int32]
    assert_pattern(got, groups, segments, n)
    indptr, indices, counts = got
    assert indptr[-1] == indptr[-2]  # the isolated vertex has an empty row
    V, F = icosphere(2)
    ip, ix, ct = build.pattern_arrays([F], None, len(V))
    assert set(ct.tolist()) == {2}  # a closed manifold: every edge on two faces
    assert np.array_equal(ip, reference_pattern([F], None, len(V))[0])


@pytest.mark.parametrize("scipy_rows", [0, 10**9])
def test_numpy_build_with_and_without_scipy(monkeypatch, scipy_rows):
    # Without numba, big meshes add the transpose with scipy (its import pays off), small ones with
    # numpy alone: the same arrays.
    monkeypatch.setattr(build, "SCIPY_ROWS", scipy_rows)
    groups, segments, n = mixed_cells()
    assert_pattern(build.pattern_arrays(groups, segments, n, backend="scipy"), groups, segments, n)


def test_edge_pattern_on_damaged_manifolds(engine):
    # The compiled build takes a shortcut on rows whose outgoing and incoming half-edges are the same
    # ring (a closed, consistently oriented manifold) and merges the others: mix both kinds of rows.
    V, F = icosphere(3)
    rng = np.random.default_rng(5)
    F = F[rng.permutation(len(F))]
    damaged = np.concatenate([F[40:], F[:5]])  # 40 faces gone (holes), 5 listed twice (4 faces per edge)
    damaged[100:120] = damaged[100:120, ::-1]  # 20 faces flipped (inconsistent orientation)
    damaged[200] = [damaged[200, 0], damaged[200, 0], damaged[200, 1]]  # a degenerate side
    segments = np.array([[0, 1], [1, 0], [3, 600], [600, 3]])  # on faces both ways, and an off-face edge
    n = len(V)
    for groups, seg in [([F], None), ([damaged], None), ([damaged], segments), ([damaged[:, ::-1]], None)]:
        assert_pattern(build.pattern_arrays(groups, seg, n), groups, seg, n)


@pytest.mark.parametrize("bad", [-1, 7])
def test_edge_pattern_refuses_indices_out_of_range(engine, bad):
    with pytest.raises(ValueError, match=r"must be in \[0, 7\)"):
        build.pattern_arrays([np.array([[0, 1, 2], [2, 3, bad]])], None, 7)
    with pytest.raises(ValueError, match=r"must be in \[0, 7\)"):
        build.pattern_arrays([np.array([[0, 1, 2]])], np.array([[4, bad]]), 7)


def test_edge_pattern_high_degree_rows_are_sorted(engine):
    # a fan of 200 triangles around vertex 0, listed in a shuffled order (row 0 has 200 neighbours)
    rng = np.random.default_rng(0)
    rim = rng.permutation(np.arange(1, 201))
    F = np.stack([np.zeros(200, int), rim, np.roll(rim, -1)], 1)
    assert_pattern(build.pattern_arrays([F], None, 201), [F], None, 201)


@pytest.mark.parametrize("arity", [2, 3, 4])
def test_edge_pattern_matches_trimesh_edges(engine, arity):
    import trimesh

    V, F = icosphere(3)
    if arity == 4:  # 4-gons made of consecutive triangles' corners: only the graph matters here
        F = np.concatenate([F[0::2], F[1::2, :1]], axis=1)[: len(F) // 2]
    cells = F if arity > 2 else trimesh.Trimesh(V, F, process=False).edges_unique
    sides = np.stack([cells.ravel(), np.roll(cells, -1, axis=1).ravel()], 1) if arity > 2 else cells
    expect = set(map(tuple, np.sort(sides, axis=1)))
    indptr, indices, _ = build.pattern_arrays([cells] if arity > 2 else [], None if arity > 2 else cells, len(V))
    rows = np.repeat(np.arange(len(V)), np.diff(indptr))
    got = set(zip(rows.tolist(), indices.tolist(), strict=True))
    assert got == expect | {(j, i) for i, j in expect}
    assert len(got) == len(indices)  # no duplicates


def test_edge_pattern_drops_self_edges_and_keeps_isolated_rows(engine):
    indptr, indices, counts = build.pattern_arrays([], np.array([[0, 1], [1, 1], [1, 0]]), 4)
    np.testing.assert_array_equal(np.diff(indptr), [1, 1, 0, 0])
    np.testing.assert_array_equal(counts, [0, 0])  # segments: on no face


@pytest.mark.parametrize("k", [5, 8, 9, 20, 64, 70])
def test_edge_pattern_and_cotangent_weights_at_high_valence(compiled, k):
    # A closed bipyramid: its two apexes have valence k, so their rows take each path of the ring check
    # (unrolled up to 8, the general rank count, and the sort beyond 63 / 32 entries).
    from smoothcli.operators import smoothing_operator

    ring = np.arange(k)
    F = np.concatenate([np.stack([ring, np.roll(ring, -1), np.full(k, k)], 1),
                        np.stack([np.roll(ring, -1), ring, np.full(k, k + 1)], 1)])
    assert_pattern(build.pattern_arrays([F], None, k + 2), [F], None, k + 2)
    t = 2 * np.pi * ring / k
    V = np.concatenate([np.stack([np.cos(t), np.sin(t), 0.1 * np.sin(3 * t)], 1), [[0, 0, 1.3], [0, 0, -0.7]]])
    a = smoothing_operator(V, F, "cotangent", backend="numba")
    b = smoothing_operator(V, F, "cotangent", backend="scipy")
    assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
    np.testing.assert_allclose(a.data, b.data, rtol=1e-13, atol=0)


def test_read_only_inputs_reuse_the_compiled_kernels(compiled):
    # numba compiles a separate version of a kernel for read-only arrays (seconds, the first time):
    # read-only faces, positions and operators are copied to writeable ones instead, same result.
    V, F = icosphere(3)
    ref = build.pattern_arrays([F], None, len(V), backend="numba")
    Fr = F.copy()
    Fr.setflags(write=False)
    got = build.pattern_arrays([Fr], None, len(V), backend="numba")
    assert all(np.array_equal(a, b) for a, b in zip(got, ref, strict=True))
    Vr = np.array(V)
    Vr.setflags(write=False)
    a = build.cotangent_pattern(Vr, Fr, None, len(V), 1e-12, backend="numba")
    b = build.cotangent_pattern(np.array(V), F, None, len(V), 1e-12, backend="numba")
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    k = policy.kernels()
    used = [sig for f in ("pattern_count_rows", "pattern_scatter_rows") for sig in getattr(k, f).signatures]
    from numba import types

    arrays = [t for sig in used for t in sig if isinstance(t, types.Array)]
    assert arrays and all(t.mutable for t in arrays)  # no read-only version was ever compiled
    assert np.shares_memory(kernel_array(F, F.dtype), F)  # writeable input: no copy


def test_cotangent_pattern_is_none_without_the_compiled_build():
    V, F = icosphere(1)
    assert build.cotangent_pattern(V, F, None, len(V), 1e-12, backend="scipy") is None


def random_rows(seed=3, n=3000):
    rng = np.random.default_rng(seed)
    deg = rng.integers(0, 9, n)
    indptr = np.concatenate([[0], np.cumsum(deg)])
    data = rng.uniform(-0.2, 1.0, indptr[-1])  # some rows sum to <= 0, some are empty
    stay = rng.random(n) < 0.05
    return deg, indptr, data, stay


def test_normalise_rows(engine):
    deg, indptr, data, stay = random_rows()
    n = len(deg)
    got, got_stay = build.normalise_rows(indptr, data, stay, backend=engine)
    rows = np.repeat(np.arange(n), deg)
    sums = np.bincount(rows, weights=data, minlength=n)
    assert np.array_equal(got_stay, stay | ~(sums > 0)) and not np.array_equal(got_stay, stay)
    live = ~got_stay[rows]
    np.testing.assert_allclose(np.bincount(rows[live], weights=got[live], minlength=n)[~got_stay], 1.0, rtol=1e-14)
    assert not got[~live].any()
    if engine == "numba":  # left-to-right sums and 1 / sum in both: the same bits
        ref, ref_stay = build.normalise_rows(indptr, data, stay, backend="scipy")
        assert np.array_equal(got, ref) and np.array_equal(got_stay, ref_stay)


@pytest.mark.parametrize("masked", [False, True])
def test_clamp_negative(engine, masked):
    rng = np.random.default_rng(4)
    w = rng.normal(0.5, 1.0, 5000)
    on_face = rng.random(5000) < 0.8 if masked else None
    got = w.copy()
    floor = build.clamp_negative(got, on_face, 1e-3, backend=engine)
    keep = np.ones(5000, bool) if on_face is None else on_face
    assert floor == pytest.approx(1e-3 * w[keep & (w > 0)].mean(), rel=1e-13)
    neg = keep & (w < 0)
    assert np.array_equal(got[neg], np.full(np.count_nonzero(neg), floor))
    assert np.array_equal(got[~neg], w[~neg])  # nothing else moves
