import numpy as np
import pytest
import scipy.sparse as sp
from conftest import CUBE_V, STAR_F, STAR_V, grid, icosphere, noisy, torus

from smoothcli.errors import ParameterError
from smoothcli.mesh.cells import as_cells
from smoothcli.operators import cotangent_matrix, edge_pattern, mass_matrix, normalise, smoothing_operator

CUBE_TRI = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                     [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])


@pytest.mark.parametrize("scale", [1.0, 1e8, 1e-8])
def test_libigl_cube_identities(scale):
    L = cotangent_matrix(CUBE_V * scale, CUBE_TRI)
    np.testing.assert_allclose(L.diagonal(), -3.0, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(L.sum(axis=1)).ravel(), 0.0, atol=1e-12)
    assert abs(L - L.T).max() == 0


def test_libigl_regular_tetrahedron_diagonal():
    V = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]])
    L = cotangent_matrix(V, np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]]))
    np.testing.assert_allclose(L.diagonal(), -np.sqrt(3), rtol=1e-14)


def test_cotangent_null_space_and_semidefinite():
    V = noisy(*icosphere(2))
    _, F = icosphere(2)
    L = cotangent_matrix(V, F)
    assert np.abs(L @ np.ones(len(V))).max() < 1e-12
    assert np.linalg.eigvalsh(L.toarray()).max() < 1e-10  # negative semi-definite on a good mesh


def test_cotangent_reproduces_linear_functions_on_flat_interior():
    # the cotangent Laplacian of a linear function vanishes at interior vertices of a planar mesh
    V, F = grid(6)
    rng = np.random.default_rng(1)
    V = V + np.c_[rng.uniform(-0.03, 0.03, (36, 2)), np.zeros(36)]
    L = cotangent_matrix(V, F)
    interior = np.setdiff1d(np.arange(36), as_cells(F, 36).boundary_edges().ravel())
    f = 2 * V[:, 0] - 3 * V[:, 1] + 1
    assert np.abs((L @ f)[interior]).max() < 1e-12


def test_mass_matrix_sums_to_area():
    V, F = icosphere(2)
    from smoothcli.mesh.geometry import surface_area

    assert mass_matrix(V, F).diagonal().sum() == pytest.approx(surface_area(V, F), rel=1e-14)


def test_edge_pattern_matches_scipy_adjacency(engine):
    V, F = torus(12, 8)
    indptr, indices, count = edge_pattern(as_cells(F, len(V)))
    ref = as_cells(F, len(V)).adjacency()
    assert np.array_equal(indptr, ref.indptr) and np.array_equal(indices, ref.indices)
    assert np.all(count == 2)


def test_edge_pattern_takes_every_form_of_cells(engine):
    # an array, a ragged list (a quad, a triangle and a segment) and Cells give one pattern
    ragged = [[0, 1, 2, 3], [2, 4, 3], [4, 5]]
    c = as_cells(ragged, 7)
    got = edge_pattern(ragged, 7)
    for a, b in zip(got, edge_pattern(c), strict=True):
        np.testing.assert_array_equal(a, b)
    indptr, indices, count = got
    row = lambda i: indices[indptr[i]:indptr[i + 1]].tolist()  # noqa: E731
    assert row(2) == [1, 3, 4] and row(4) == [2, 3, 5] and row(6) == []  # 6: isolated
    assert count[indptr[4]:indptr[5]].tolist() == [1, 1, 0]  # 4-5 is only a curve segment
    with pytest.raises(ValueError, match="n_vertices"):
        edge_pattern(ragged)
    with pytest.raises(ParameterError, match="out of range"):
        edge_pattern(np.array([[0, 1, 9]]), 4)


def test_normalise_makes_rows_stochastic_with_identity_rows():
    A = sp.csr_matrix(np.array([[0, 2.0, 6.0], [1.0, 0, 0], [0, 0, 0]]))
    A0 = A.copy()
    W = normalise(A, np.array([False, True, False]))
    np.testing.assert_array_equal(W.toarray(), [[0, 0.25, 0.75], [0, 1, 0], [0, 0, 1]])
    assert abs(A - A0).max() == 0 and W.indices.dtype == np.int32


@pytest.mark.parametrize("weights", ["uniform", "distance", "gaussian", "cotangent"])
@pytest.mark.parametrize("boundary", ["curve", "fixed", "free"])
def test_operator_is_row_stochastic_nonnegative(weights, boundary):
    V, F = grid(7)
    V = V + np.random.default_rng(2).normal(0, 0.02, V.shape)
    W = smoothing_operator(V, F, weights, boundary)
    assert np.allclose(np.asarray(W.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-14)
    assert W.data.min() >= 0 and np.isfinite(W.data).all()
    assert W.indices.dtype == np.int32 and W.has_sorted_indices
    k = np.linalg.eigvals(np.eye(len(V)) - W.toarray())
    assert k.real.min() > -1e-10 and k.real.max() < 2 + 1e-10 and np.abs(k.imag).max() < 1e-8


def test_uniform_weights_equal_umbrella():
    W = smoothing_operator(STAR_V, STAR_F, boundary="free").toarray()
    np.testing.assert_array_equal(W[0, 1:], 0.25)
    np.testing.assert_array_equal(W[1], [1 / 3, 0, 1 / 3, 0, 1 / 3])


def test_boundary_rules_on_grid():
    V, F = grid(5)
    bd = np.unique(as_cells(F, 25).boundary_edges())
    fixed = smoothing_operator(V, F, boundary="fixed").toarray()
    assert np.array_equal(fixed[bd], np.eye(25)[bd])
    curve = smoothing_operator(V, F, boundary="curve").toarray()
    # a boundary vertex only averages its two boundary-curve neighbours (corners included)
    for i in bd:
        nz = np.flatnonzero(curve[i])
        assert len(nz) == 2 and set(nz) <= set(bd)
    free = smoothing_operator(V, F, boundary="free").toarray()
    assert (free[bd] > 0).sum() > 2 * len(bd)


def test_curve_end_points_stay_unless_free():
    V = np.c_[np.linspace(0, 1, 6), np.zeros(6)]
    seg = np.c_[np.arange(5), np.arange(1, 6)]
    W = smoothing_operator(V, seg, boundary="curve").toarray()
    assert W[0, 0] == 1 and W[5, 5] == 1
    assert smoothing_operator(V, seg, boundary="free").toarray()[0, 1] == 1


def test_degenerate_and_isolated_rows_are_finite_identity():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 2, 0], [0.5, 0, 0], [0.5, 0, 0], [9, 9, 9.0]])
    F = np.array([[0, 1, 2], [1, 3, 2], [0, 5, 1], [5, 6, 1], [2, 3, 4]])
    for w in ["uniform", "distance", "gaussian", "cotangent"]:
        W = smoothing_operator(V, F, w, "free")
        assert np.isfinite(W.data).all()
        assert W[7, 7] == 1.0  # isolated vertex stays
    Wc = smoothing_operator(V, F, "cotangent", "free")
    assert Wc[6, 6] == 1.0  # duplicate vertex only in zero-area faces: row weight 0, stays
    assert np.isfinite(cotangent_matrix(V, F).data).all()


def test_obtuse_triangles_are_clamped_positive():
    # a flat mesh with a very obtuse triangle pair gives a negative raw cotangent weight
    V = np.array([[0, 0, 0], [2, 0, 0], [1, 0.05, 0], [1, -0.05, 0.0]])
    F = np.array([[0, 1, 2], [1, 0, 3]])
    assert cotangent_matrix(V, F)[0, 1] < 0
    W = smoothing_operator(V, F, "cotangent", "free")
    assert W[0, 1] > 0


def test_pins_and_bad_parameters():
    V, F = icosphere(1)
    W = smoothing_operator(V, F, pinned=[3, 7])
    assert W[3, 3] == 1 and W[7, 7] == 1 and W[3].nnz == 1
    with pytest.raises(ParameterError, match="out of range"):
        smoothing_operator(V, F, pinned=[len(V)])
    with pytest.raises(ParameterError, match="weights must be one of"):
        smoothing_operator(V, F, weights="nope")
    with pytest.raises(ParameterError, match="boundary must be one of"):
        smoothing_operator(V, F, boundary="nope")
    with pytest.raises(ParameterError, match="sigma must be > 0"):
        smoothing_operator(V, F, weights="gaussian", sigma=-1)


def test_operator_is_unit_free_and_does_not_mutate():
    V, F = icosphere(2)
    V = noisy(V, F)
    V0, F0 = V.copy(), F.copy()
    for w in ["distance", "gaussian", "cotangent"]:
        a = smoothing_operator(V, F, w)
        b = smoothing_operator(V * 1e6, F, w)
        assert abs(a - b).max() < 1e-12
    assert np.array_equal(V, V0) and np.array_equal(F, F0)
    assert sp.issparse(a)


@pytest.mark.parametrize("boundary", ["curve", "fixed", "free"])
def test_uniform_neighbour_lists_equal_the_csr_operator(boundary):
    from smoothcli.operators import uniform_operator

    V, F = grid(6)
    cases = [(V, F, None), (V, F, [7, 20]),
             (np.r_[V, [[5.0, 5, 5]]], F, [3]),  # an isolated vertex
             (np.c_[np.arange(6.0), np.zeros(6)], np.c_[np.arange(5), np.arange(1, 6)], None)]  # an open curve
    for V_, F_, pins in cases:
        csr = smoothing_operator(V_, F_, "uniform", boundary, pins).toarray()
        lists = uniform_operator(F_, len(V_), boundary, pins).tocsr().toarray()
        np.testing.assert_array_equal(lists, csr)


@pytest.mark.parametrize("case", ["sphere", "degenerate", "quads_2d", "damaged", "with_segments"])
def test_cotangent_weights_compiled_equal_numpy(case, engine):
    # the compiled build works row by row from each row's outgoing sides, in one or several row blocks;
    # on the scipy engine both builds are numpy and must agree exactly
    if case == "sphere":
        V, F = icosphere(2)
        V = noisy(V, F)
    elif case in ("damaged", "with_segments"):
        V, F = icosphere(2)
        V = noisy(V, F)
        F = np.concatenate([F[10:], F[:3]])  # holes, and three faces twice (four faces on their edges)
        F[20:30] = F[20:30, ::-1]  # flipped faces
        F[40] = [F[40, 0], F[40, 0], F[40, 1]]  # a degenerate triangle
        if case == "with_segments":
            F = list(F) + [[0, 1], [2, 100], [100, 101]]  # segments on a face side and off the faces
    elif case == "degenerate":
        V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 2, 0], [0.5, 0, 0], [0.5, 0, 0], [9, 9, 9.0]])
        F = np.array([[0, 1, 2], [1, 3, 2], [0, 5, 1], [5, 6, 1], [2, 3, 4]])
    else:
        V, F = grid(6, quads=True)
        V = V[:, :2] + np.random.default_rng(0).normal(0, 0.02, (36, 2))
    for boundary in ["curve", "free"]:
        a = smoothing_operator(V, F, "cotangent", boundary, backend=engine)
        b = smoothing_operator(V, F, "cotangent", boundary, backend="scipy")
        assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
        np.testing.assert_allclose(a.data, b.data, rtol=1e-13 if engine == "numba" else 0, atol=0)
