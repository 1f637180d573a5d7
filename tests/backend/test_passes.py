"""The pass engine on every back end: apply_passes against x + c (W x - x), combine against its formula."""
import numpy as np
import pytest
import scipy.sparse as sp
from conftest import icosphere, noisy

from smoothcli.backend import apply_passes, backend_info, combine, matvec, passes, policy
from smoothcli.errors import ParameterError
from smoothcli.operators import UniformOperator, edge_pattern, uniform_operator

TAUBIN = [0.5, -0.53] * 5
EPS = np.finfo(float).eps


def formula(W, x, coefficients):
    for c in coefficients:
        x = x + c * (W @ x - x)
    return x


def random_operator(n, seed=0):
    """Row-stochastic CSR with rows of 0 (zero row), 1 (identity), odd and even lengths, random weights."""
    rng = np.random.default_rng(seed)
    deg = rng.integers(2, 10, n)
    deg[::17] = 0
    deg[5::17] = 1
    rows = np.repeat(np.arange(n), deg)
    cols = rng.integers(0, n, len(rows))
    cols[np.repeat(deg == 1, deg)] = np.flatnonzero(deg == 1)
    W = sp.csr_matrix((rng.uniform(0.1, 1.0, len(rows)), (rows, cols)), shape=(n, n))
    s = np.asarray(W.sum(axis=1)).ravel()
    W = sp.csr_matrix(sp.diags(np.divide(1.0, s, out=np.zeros(n), where=s > 0)) @ W)
    W.sum_duplicates()  # canonical now: scipy would sort it in place later (abs(W) does), changing sums
    return W


def random_uniform(n, seed=0):
    """A UniformOperator with zero rows, identity rows and rows of 2 to 9 distinct neighbours."""
    W = random_operator(n, seed)
    W.data[:] = 1.0
    W.sum_duplicates()
    return UniformOperator(W.indptr, W.indices)


def uniform_icosphere(subdivisions=3):
    import trimesh

    V, F = icosphere(subdivisions)
    L = trimesh.smoothing.laplacian_calculation(trimesh.Trimesh(V, F, process=False))
    return noisy(V, F), F, sp.csr_matrix(L)


def scale(a):
    return np.abs(a).max()


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_passes_match_the_formula_on_random_csr(engine, d):
    W = random_operator(3000, seed=d)
    x = np.random.default_rng(d).normal(size=(3000, d))
    out = apply_passes(W, x, TAUBIN)
    ref = formula(W, x, TAUBIN)
    assert backend_info()["loaded"] or engine == "scipy"
    if engine == "scipy":
        assert np.array_equal(out, ref)  # the same operations in the same order
    else:
        assert np.abs(out - ref).max() <= 1e-13 * scale(ref)
    assert not np.array_equal(out, x)


def test_icosphere_taubin_matches_trimesh(engine):
    import trimesh

    V, F, L = uniform_icosphere(4)
    out = apply_passes(L, V, TAUBIN)
    m = trimesh.Trimesh(V.copy(), F, process=False)
    trimesh.smoothing.filter_taubin(m, lamb=0.5, nu=0.53, iterations=len(TAUBIN))
    assert np.abs(out - m.vertices).max() <= 1e-13 * scale(V)
    assert np.abs(out - V).max() > 1e-3  # it did smooth


@pytest.mark.parametrize("d", [2, 3, 5])
def test_uniform_operator_equals_its_csr(engine, d):
    V, F, L = uniform_icosphere(3)
    U = UniformOperator.from_csr(L)
    assert U is not None and U.nnz == L.nnz
    x = np.random.default_rng(d).normal(size=(len(V), d))
    ref = formula(L, x, TAUBIN)
    assert np.abs(apply_passes(U, x, TAUBIN) - ref).max() <= 1e-13 * scale(ref)


def test_uniform_operator_rows(engine):
    # row 0: two neighbours; row 1: identity (stays); row 2: empty (a zero row, as in CSR)
    U = UniformOperator(np.array([0, 2, 3, 3]), np.array([1, 2, 1]))
    np.testing.assert_array_equal(U.inv_degree, [0.5, 1.0, 0.0])
    np.testing.assert_array_equal(U.diagonal(), [0.0, 1.0, 0.0])
    x = np.array([[0.0, 0.0, 0.0], [2.0, 4.0, 6.0], [4.0, 2.0, 2.0]])
    np.testing.assert_array_equal(apply_passes(U, x, [0.5]), [[1.5, 1.5, 2.0], [2.0, 4.0, 6.0], [2.0, 1.0, 1.0]])
    assert UniformOperator.from_csr(sp.csr_matrix(np.array([[0.0, 1.0], [0.7, 0.3]]))) is None
    with pytest.raises(ValueError, match="indices must be in"):
        UniformOperator(np.array([0, 1]), np.array([3]))


def test_inputs_are_not_mutated(engine):
    W = random_operator(2000)
    x = np.random.default_rng(1).normal(size=(2000, 3))
    x0, d0, i0, p0 = x.copy(), W.data.copy(), W.indices.copy(), W.indptr.copy()
    out = apply_passes(W, x, TAUBIN)
    np.testing.assert_array_equal(x, x0)
    np.testing.assert_array_equal(W.data, d0)
    np.testing.assert_array_equal(W.indices, i0)
    np.testing.assert_array_equal(W.indptr, p0)
    assert out is not x and not np.shares_memory(out, x)
    x.setflags(write=False)  # read-only input (e.g. a memory-mapped file) works and gives the same
    np.testing.assert_array_equal(apply_passes(W, x, TAUBIN), out)


def test_zero_passes_returns_a_copy_and_shapes_are_kept(engine):
    W = random_operator(2500)
    x = np.random.default_rng(2).normal(size=2500)
    out0 = apply_passes(W, x, [])
    assert out0 is not x and np.array_equal(out0, x)
    out1 = apply_passes(W, x, [0.5, -0.53])
    assert out1.shape == (2500,)
    np.testing.assert_allclose(out1, formula(W, x, [0.5, -0.53]), rtol=0, atol=1e-13 * scale(x))
    with pytest.raises(ValueError, match="rows"):
        apply_passes(W, x[:10], [0.5])


def test_other_sparse_formats_and_int64_indices(engine):
    W = random_operator(2500, seed=3)
    x = np.random.default_rng(3).normal(size=(2500, 3))
    ref = formula(W, x, TAUBIN)
    W64 = sp.csr_matrix((W.data, W.indices.astype(np.int64), W.indptr.astype(np.int64)), shape=W.shape)
    for op in (W.tocoo(), W64):
        assert np.abs(apply_passes(op, x, TAUBIN) - ref).max() <= 1e-13 * scale(ref)


def test_callback_every(engine):
    W = random_operator(2500)
    x = np.zeros((2500, 3))
    seen = []
    apply_passes(W, x, [0.5, -0.53] * 3, callback=seen.append)
    assert seen == [0, 1, 2, 3, 4, 5]
    seen.clear()
    apply_passes(W, x, [0.5, -0.53] * 3, callback=seen.append, every=2)
    assert seen == [1, 3, 5]  # one call per lambda|mu pair
    seen.clear()
    apply_passes(W, x, [0.5] * 5, callback=seen.append, every=2)
    assert seen == [1, 3, 4]  # and one after the last pass
    for bad in (0, 1.0, None):
        with pytest.raises(ParameterError, match="every"):
            apply_passes(W, x, [0.5], every=bad)


def test_callback_error_propagates_and_leaves_no_thread(engine):
    import threading

    W = random_operator(2500)

    def stop(i):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        apply_passes(W, np.zeros((2500, 3)), [0.5, 0.5], callback=stop)
    assert backend_info()["error"] is None and policy.choose_backend(10**7, 100) == engine
    # the row-block threads ended with the call
    assert not any(th.name.startswith("smoothcli-block") for th in threading.enumerate())


def test_backend_parameter_wins_over_the_environment(monkeypatch):
    monkeypatch.setenv(policy.ENV_BACKEND, "numba")
    W = random_operator(3000, seed=9)
    x = np.random.default_rng(9).normal(size=(3000, 3))
    assert np.array_equal(apply_passes(W, x, TAUBIN, backend="scipy"), formula(W, x, TAUBIN))
    with pytest.raises(ParameterError, match="backend must be"):
        apply_passes(W, x, TAUBIN, backend="gpu")


def test_numpy_uniform_pass_leaves_very_long_rows_to_scipy(monkeypatch):
    # The numpy-only pass pads every row to the longest: a fan centre of degree 2000 among rows of
    # degree 3 would make each pass 300x the work, so such an operator goes to scipy's product.
    monkeypatch.setenv(policy.ENV_BACKEND, "scipy")
    m = 2000
    rim = np.arange(1, m + 1)
    F = np.stack([np.zeros(m, int), rim, np.roll(rim, -1)], 1)
    U = uniform_operator(F, m + 1, boundary="free")
    assert not passes._NumpyUniform.suits(U)
    V, F2, _ = uniform_icosphere(2)
    assert passes._NumpyUniform.suits(uniform_operator(F2, len(V), boundary="free"))
    x = np.random.default_rng(1).normal(size=(m + 1, 3))
    ref = formula(U.tocsr(), x, TAUBIN)
    assert np.abs(apply_passes(U, x, TAUBIN) - ref).max() <= 1e-13 * scale(ref)


@pytest.mark.parametrize("scipy_rows", [0, 10**9])
def test_scipy_and_numpy_only_products_agree(monkeypatch, scipy_rows):
    # Without numba, big operators use scipy's product and small ones numpy alone: both within a few
    # units in the last place of the CSR formula; an empty row stays a zero row.
    monkeypatch.setenv(policy.ENV_BACKEND, "scipy")
    monkeypatch.setattr(passes, "SCIPY_ROWS", scipy_rows)
    V, F, L = uniform_icosphere(3)
    U = UniformOperator.from_csr(L)
    x = np.random.default_rng(0).normal(size=(len(V), 3))
    ref = formula(L, x, TAUBIN)
    assert np.abs(apply_passes(U, x, TAUBIN) - ref).max() <= 1e-13 * scale(ref)
    empty = UniformOperator(np.array([0, 1, 1, 2]), np.array([2, 0]))
    np.testing.assert_array_equal(apply_passes(empty, np.ones((3, 2)), [0.5]), [[1, 1], [0.5, 0.5], [1, 1]])


def test_breadth_first_renumbering_gives_the_same_bits(compiled, monkeypatch):
    # Long runs on a UniformOperator whose rows gather from far apart are renumbered breadth-first
    # (gathers from nearby memory) and back: every row adds the same numbers in the same order, so the
    # result must be bit for bit the one in the original order. Scattered on purpose: a random
    # vertex order, two components, a hole, pins and an isolated vertex.
    V, F, _ = uniform_icosphere(3)
    n = len(V)
    perm = np.random.default_rng(2).permutation(n)
    rank = np.empty(n, int)
    rank[perm] = np.arange(n)
    F = rank[F[10:]]  # a hole
    F = np.concatenate([F, F[:50] + n])  # a second component
    X = np.concatenate([V[perm], V[perm] + 3.0, [[9.0, 9.0, 9.0]]])  # the last vertex is isolated
    W = uniform_operator(F, len(X), boundary="fixed", pinned=[0, 7, n + 3])
    calls = []
    window = passes._REORDER_WINDOW
    monkeypatch.setattr(passes, "_REORDER_ROWS", 0)
    monkeypatch.setattr(passes, "_REORDER_WINDOW", 16)  # "far" at the scale of this small mesh
    monkeypatch.setattr(passes, "_REORDER_PASSES", 10**9)
    plain = apply_passes(W, X, TAUBIN * 20, callback=calls.append)
    assert not passes.choose_path(W, 3, len(TAUBIN) * 20).reorder
    monkeypatch.setattr(passes, "_REORDER_PASSES", 4)
    assert passes.choose_path(W, 3, len(TAUBIN) * 20).reorder  # it does renumber this one
    calls_r = []
    got = apply_passes(W, X, TAUBIN * 20, callback=calls_r.append)
    assert np.array_equal(got, plain) and calls_r == calls
    assert not passes.choose_path(W, 3, 3).reorder  # too few passes
    assert not passes.choose_path(W.tocsr(), 3, 100).reorder  # a CSR matrix is run as it is
    monkeypatch.setattr(passes, "_REORDER_WINDOW", window)  # the real window: this mesh fits in it
    assert not passes.choose_path(W, 3, 100).reorder


# ------------------------------------------------------------------------------------------ combine


def abs_operator(W):
    return abs(W.tocsr() if isinstance(W, UniformOperator) else W)


def combine_formula(W, src, a, terms=()):
    """The plain formula with scipy: a (W src) + sum c_k X_k, and a bound of a few ulps of its terms."""
    Wc = W.tocsr() if isinstance(W, UniformOperator) else W
    ref = a * (Wc @ src)
    size = abs(a) * (abs_operator(W) @ np.abs(src))
    for c, X in terms:
        ref = ref + c * X
        size = size + abs(c) * np.abs(X)
    return ref, 8 * EPS * size


@pytest.mark.parametrize("kind", ["uniform", "weighted"])
@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_combine_matches_its_formula(engine, kind, d):
    n = 3000
    W = random_uniform(n, seed=d) if kind == "uniform" else random_operator(n, seed=d)
    assert np.any(W.tocsr().diagonal() == 1.0)  # identity rows among them
    rng = np.random.default_rng(d)
    src, X1, X2, X3 = (rng.normal(size=(n, d)) for _ in range(4))
    for a, terms in [(1.0, []), (-0.7, [(0.3, src)]), (0.25, [(-1.0, X1), (2.0, X2)]),
                     (-1.5, [(0.5, X1), (-0.25, X2), (1.0, X3)])]:
        ref, tol = combine_formula(W, src, a, terms)
        got = combine(W, src, a, terms)
        assert got.shape == (n, d) and np.all(np.abs(got - ref) <= tol)
        if engine == "scipy" and kind == "weighted":
            assert np.array_equal(got, ref)  # scipy's product, then the terms in order: the formula
        if d == 3:  # the compiled d = 3 sweep does per column what the general loop does
            columns = [combine(W, src[:, [q]], a, [(c, X[:, [q]]) for c, X in terms]) for q in range(3)]
            assert np.array_equal(got, np.hstack(columns))
        acc0 = rng.normal(size=(n, d))
        acc = acc0.copy()
        out = np.empty((n, d))
        assert combine(W, src, a, terms, out=out, accumulate=(acc, 0.5)) is out
        np.testing.assert_array_equal(out, got)
        np.testing.assert_allclose(acc, acc0 + 0.5 * got, rtol=0, atol=4 * EPS * (np.abs(acc0) + np.abs(got)).max())


def test_combine_runs_hc_and_chebyshev_steps(engine):
    # HC (Vollmer et al.): b = W q - (1 - alpha) q - alpha o, q' = -(1 - beta) W b + (1 - beta) b +
    # (1 - alpha) q + alpha o; windowed sinc: T_{i+1} = W T_i + T_i - T_{i-1}, sum c_{i+1} T_{i+1}.
    V, F, L = uniform_icosphere(3)
    W = UniformOperator.from_csr(L)
    o, q = V, V + 0.01
    alpha, beta = 0.1, 0.6
    b = combine(W, q, 1.0, [(-(1 - alpha), q), (-alpha, o)])
    q1 = combine(W, b, -(1 - beta), [(1 - beta, b), (1 - alpha, q), (alpha, o)])
    b_ref = L @ q - (1 - alpha) * q - alpha * o
    q1_ref = -(1 - beta) * (L @ b_ref) + (1 - beta) * b_ref + (1 - alpha) * q + alpha * o
    np.testing.assert_allclose(q1, q1_ref, rtol=0, atol=1e-14 * scale(q1_ref))
    # the recurrence with three buffers: T_{i+1} overwrites T_{i-1} (a term, read row by row first)
    coeffs = [0.5, 0.3, -0.2, 0.1, 0.05]
    prev, cur = V.copy(), L @ V
    acc = coeffs[0] * prev + coeffs[1] * cur
    acc_ref, p_ref, c_ref = acc.copy(), prev.copy(), cur.copy()
    for c in coeffs[2:]:
        nxt = combine(W, cur, 1.0, [(1.0, cur), (-1.0, prev)], out=prev, accumulate=(acc, c))
        assert nxt is prev
        prev, cur = cur, nxt
        p_ref, c_ref = c_ref, L @ c_ref + c_ref - p_ref
        acc_ref = acc_ref + c * c_ref
    np.testing.assert_allclose(cur, c_ref, rtol=0, atol=1e-13 * scale(c_ref))
    np.testing.assert_allclose(acc, acc_ref, rtol=0, atol=1e-13 * scale(acc_ref))


def test_combine_leaves_its_inputs_unchanged(engine):
    W = random_operator(2500, seed=4)
    rng = np.random.default_rng(4)
    src, X = rng.normal(size=(2500, 3)), rng.normal(size=(2500, 3))
    kept = [a.copy() for a in (src, X, W.data, W.indices, W.indptr)]
    src.setflags(write=False)  # read-only inputs work (copied for the kernel, never written)
    got = combine(W, src, 0.5, [(2.0, X)])
    for a, b in zip(kept, (src, X, W.data, W.indices, W.indptr), strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.shares_memory(got, src) and not np.shares_memory(got, X)
    product = matvec(W, src)  # combine(W, src, 1.0): W @ src
    if engine == "scipy":
        assert np.array_equal(product, W @ src)
    else:
        np.testing.assert_allclose(product, W @ src, rtol=0, atol=1e-14 * scale(src))


def test_combine_refuses_what_it_cannot_do():
    W = random_operator(100)
    x = np.ones((100, 3))
    with pytest.raises(ValueError, match="at most 3 terms"):
        combine(W, x, 1.0, [(1.0, x)] * 4)
    with pytest.raises(ValueError, match="shape of src"):
        combine(W, x, 1.0, [(1.0, np.ones((100, 2)))])
    with pytest.raises(ValueError, match="rows"):
        combine(W, np.ones((99, 3)), 1.0)
    with pytest.raises(ValueError, match="out must not overlap src"):
        combine(W, x, 1.0, out=x)
    y = np.ones((100, 3))
    with pytest.raises(ValueError, match="acc must not overlap"):
        combine(W, x, 1.0, [(1.0, y)], accumulate=(y, 1.0))
    base = np.ones((200, 3))
    with pytest.raises(ValueError, match="out must be one of the terms or apart"):
        combine(W, x, 1.0, [(1.0, base[::2])], out=base[:100])
    with pytest.raises(ValueError, match="C-contiguous float64"):
        combine(W, x, 1.0, out=np.ones((3, 100)).T)
    with pytest.raises(ParameterError, match="backend must be"):
        combine(W, x, 1.0, backend="cuda")


def test_edge_pattern_rows_drive_the_uniform_operator(engine):
    # the pattern a UniformOperator is built from is the one edge_pattern returns: a pass over it
    # averages exactly the neighbours trimesh lists
    import trimesh

    V, F = icosphere(2)
    indptr, indices, _ = edge_pattern(F, len(V))
    m = trimesh.Trimesh(V, F, process=False)
    for i in (0, 17, len(V) - 1):
        assert sorted(indices[indptr[i]:indptr[i + 1]].tolist()) == sorted(m.vertex_neighbors[i])
    U = UniformOperator(indptr, indices)
    got = apply_passes(U, V, [1.0])
    np.testing.assert_allclose(got[17], V[m.vertex_neighbors[17]].mean(axis=0), rtol=0, atol=1e-15)
