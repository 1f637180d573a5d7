"""smoothcli.analysis.noise: determinism, the size and law of the displacement, and its direction."""
import numpy as np
import pytest
import trimesh

from smoothcli.analysis.noise import _curve_tangents, add_noise, noise_scale, noise_shape
from smoothcli.errors import ParameterError
from smoothcli.mesh.geometry import mean_edge_length, vertex_normals
from smoothcli.mesh.shape import Shape
from smoothcli.samples import ellipse, helix, icosphere, torus_grid


@pytest.fixture(scope="module")
def sphere():
    return icosphere(5)  # 10242 vertices: tight statistics


@pytest.fixture(scope="module")
def small():
    return icosphere(3)


@pytest.mark.parametrize("distribution", ["gaussian", "uniform", "impulsive"])
@pytest.mark.parametrize("direction", ["normal", "random"])
def test_same_seed_same_bits_other_seed_differs(small, distribution, direction):
    V, F = small
    a = add_noise(V, F, distribution=distribution, direction=direction, seed=11)
    b = add_noise(V, F, distribution=distribution, direction=direction, seed=11)
    c = add_noise(V, F, distribution=distribution, direction=direction, seed=12)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    assert np.isfinite(a).all() and a.shape == V.shape


def test_inputs_unchanged(small):
    V, F = small
    V0, F0 = V.copy(), F.copy()
    for direction in ("normal", "random"):
        out = add_noise(V, F, sigma=0.5, direction=direction, seed=0)
        assert out is not V
    assert np.array_equal(V, V0) and np.array_equal(F, F0)


def _along_normal(V, F, D):
    N = vertex_normals(V, F)
    s = np.einsum("ij,ij->i", D, N)
    return s, np.linalg.norm(np.cross(D, N), axis=1)


def test_gaussian_std_and_normal_direction(sphere):
    V, F = sphere
    h = mean_edge_length(V, F)
    D = add_noise(V, F, sigma=0.2, seed=5) - V
    s, perp = _along_normal(V, F, D)
    assert perp.max() < 1e-12 * np.abs(s).max()  # parallel to the vertex normals
    assert abs(s.std() / (0.2 * h) - 1) < 0.05
    assert abs(s.mean()) < 0.05 * 0.2 * h
    # Gaussian: about 31.7% of |s| exceed one sigma
    assert abs(np.mean(np.abs(s) > 0.2 * h) - 0.3173) < 0.02


def test_uniform_std_and_bounds(sphere):
    V, F = sphere
    h = mean_edge_length(V, F)
    D = add_noise(V, F, sigma=0.3, distribution="uniform", seed=6) - V
    s, perp = _along_normal(V, F, D)
    assert perp.max() < 1e-12 * np.abs(s).max()
    assert abs(s.std() / (0.3 * h) - 1) < 0.05
    assert np.abs(s).max() <= 0.3 * h * np.sqrt(3) * (1 + 1e-12)
    assert np.abs(s).max() > 0.95 * 0.3 * h * np.sqrt(3)  # the range is used up to its end


@pytest.mark.parametrize("fraction,expected", [(0.05, 32), (0.5, 321), (1.0, 642)])
def test_impulsive_moves_round_fraction_by_exactly_sigma(small, fraction, expected):
    V, F = small
    h = mean_edge_length(V, F)
    D = add_noise(V, F, sigma=2.0, distribution="impulsive", fraction=fraction, seed=9) - V
    norm = np.linalg.norm(D, axis=1)
    moved = norm > 0
    assert moved.sum() == expected == round(fraction * len(V))
    np.testing.assert_allclose(norm[moved], 2.0 * h, rtol=1e-12)
    s, perp = _along_normal(V, F, D)
    assert perp.max() < 1e-12 * 2.0 * h
    # signs are random: both occur
    assert (s[moved] > 0).any() and (s[moved] < 0).any()


def test_impulsive_moves_at_least_one_vertex():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0]])
    F = np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3]])
    D = add_noise(V, F, sigma=0.1, distribution="impulsive", fraction=0.05, seed=1) - V
    assert (np.linalg.norm(D, axis=1) > 0).sum() == 1


def test_random_direction_is_isotropic(sphere):
    V, F = sphere
    h = mean_edge_length(V, F)
    D = add_noise(V, F, sigma=0.2, direction="random", seed=3) - V
    # E[D D^T] = (sigma h)^2 I / 3 for a scalar N(0, sigma h) times a uniform unit direction
    C = D.T @ D / len(D) / (0.2 * h) ** 2
    np.testing.assert_allclose(np.diag(C), 1 / 3, rtol=0.06)
    assert np.abs(C - np.diag(np.diag(C))).max() < 0.02
    # not along the normals: the mean |cos| to the normal is 1/2 for isotropic directions
    N = vertex_normals(V, F)
    cos = np.abs(np.einsum("ij,ij->i", D, N)) / np.linalg.norm(D, axis=1)
    assert abs(cos.mean() - 0.5) < 0.02


def test_absolute_sigma(sphere):
    V, F = sphere
    D = add_noise(V, F, sigma=0.01, absolute=True, seed=4) - V
    s, _ = _along_normal(V, F, D)
    assert abs(s.std() / 0.01 - 1) < 0.05


def test_zero_sigma_is_identity(small):
    V, F = small
    assert np.array_equal(add_noise(V, F, sigma=0.0, seed=1), V)


def test_quad_mesh_normal_noise_follows_vertex_normals():
    V, Q = torus_grid(np.linspace(0, 2 * np.pi, 40, endpoint=False), 20, quads=True)
    D = add_noise(V, Q, sigma=0.2, seed=2) - V
    s, perp = _along_normal(V, Q, D)
    assert perp.max() < 1e-12 * np.abs(s).max()
    assert abs(s.std() / (0.2 * mean_edge_length(V, Q)) - 1) < 0.15  # 800 vertices


def test_3d_curve_normal_noise_is_perpendicular_to_the_tangent():
    P, line = helix(2001, turns=10)
    seg = np.stack([line[:-1], line[1:]], axis=1)
    D = add_noise(P, seg, sigma=0.2, seed=8) - P
    chord = np.zeros_like(P)
    chord[1:-1] = P[2:] - P[:-2]  # the tangent of a uniform helix at an inner vertex
    chord[0], chord[-1] = P[1] - P[0], P[-1] - P[-2]
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    dn = np.linalg.norm(D, axis=1)
    assert np.abs(np.einsum("ij,ij->i", D, chord)).max() < 1e-12 * dn.max()
    assert abs(np.sqrt(np.mean(dn**2)) / (0.2 * mean_edge_length(P, seg)) - 1) < 0.05
    # the direction within the normal plane is random: its angle to the principal normal
    # (pointing at the axis) is uniform, so |cos| < 1/2 for about a third of the vertices
    principal = -np.stack([P[:, 0], P[:, 1], np.zeros(len(P))], axis=1)
    cos = np.abs(np.einsum("ij,ij->i", D, principal)) / dn / np.linalg.norm(principal, axis=1)
    assert abs(np.mean(cos < 0.5) - 1 / 3) < 0.04


def test_curve_orientation_does_not_matter():
    P, line = helix(50)
    seg = np.stack([line[:-1], line[1:]], axis=1)
    flipped = seg.copy()
    flipped[::2] = flipped[::2, ::-1]  # every other segment reversed
    a = add_noise(P, seg, seed=1) - P
    b = add_noise(P, flipped, seed=1) - P
    np.testing.assert_allclose(a, b, atol=1e-15)


def _principal_axis(t):
    """The eigenvector of the largest eigenvalue of sum(t t^T) of unit directions t (the old definition)."""
    return np.linalg.eigh(np.einsum("ki,kj->ij", t, t))[1][:, -1]


@pytest.mark.parametrize("d", [2, 3])
def test_curve_tangent_of_two_segments_is_their_principal_axis(d):
    rng = np.random.default_rng(5)
    for _ in range(50):
        V = rng.normal(size=(3, d))
        T = _curve_tangents(V, np.array([[0, 1], [1, 2]]))
        t = np.array([V[1] - V[0], V[2] - V[1]])
        axis = _principal_axis(t / np.linalg.norm(t, axis=1, keepdims=True))
        assert abs(abs(T[1] @ axis) - 1) < 1e-12  # the same line, either sign
        assert np.allclose(np.abs(T[0]), np.abs(t[0]) / np.linalg.norm(t[0]))  # an end: its one segment


def test_curve_tangent_ignores_orientation_order_and_points_given_twice():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0.1, 0], [1, 1, 0.3], [1, 0, 0]])  # 4 lies on 1
    seg = np.array([[0, 1], [1, 2], [1, 3], [4, 1]])  # a junction at 1, and a segment of length 0
    T = _curve_tangents(V, seg)
    for other in (seg[::-1], seg[:, ::-1], seg[[2, 0, 3, 1]]):
        assert np.allclose(np.abs(_curve_tangents(V, other)), np.abs(T), atol=1e-15)
    assert np.all(T[4] == 0)  # no direction at a point whose one segment has no length
    line = _curve_tangents(V[:3], np.array([[2, 1], [0, 1]]))  # the zero segment does not change 1's tangent
    assert np.allclose(np.abs(_curve_tangents(V[[0, 1, 2, 1]], np.array([[3, 1], [0, 1], [1, 2]]))[1]),
                       np.abs(line[1]), atol=1e-15)


def test_curve_noise_needs_no_eigen_solver(monkeypatch):
    """Elementwise arithmetic only: LAPACK's eigen-solvers give different last bits on other CPUs, and
    the committed samples must regenerate byte for byte everywhere."""
    P, line = helix(60)
    seg = np.stack([line[:-1], line[1:]], axis=1)
    expected = add_noise(P, seg, seed=3)

    def refuse(*args, **kwargs):
        raise AssertionError("the curve noise called an eigen-solver")

    monkeypatch.setattr(np.linalg, "eigh", refuse)
    monkeypatch.setattr(np.linalg, "eig", refuse)
    assert np.array_equal(add_noise(P, seg, seed=3), expected)


def test_2d_curve_normal_noise_is_in_plane_normal():
    P, line = ellipse(400)
    seg = np.stack([line[:-1], line[1:]], axis=1)
    D = add_noise(P, seg, sigma=0.3, seed=2) - P
    # the tangent at a vertex bisects its two unit segment directions
    t_out = np.roll(P, -1, axis=0) - P
    t_in = P - np.roll(P, 1, axis=0)
    chord = t_out / np.linalg.norm(t_out, axis=1, keepdims=True)
    chord += t_in / np.linalg.norm(t_in, axis=1, keepdims=True)
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    dn = np.linalg.norm(D, axis=1)
    assert D.shape == (400, 2)
    assert np.abs(np.einsum("ij,ij->i", D, chord)).max() < 1e-12 * dn.max()
    assert abs(np.sqrt(np.mean(dn**2)) / (0.3 * mean_edge_length(P, seg)) - 1) < 0.1


def test_points_need_random_direction_and_use_nearest_neighbour_scale():
    g = np.arange(30) * 0.5
    P = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)  # grid spacing 0.5
    assert noise_scale(P) == pytest.approx(0.5, rel=1e-12)
    with pytest.raises(ParameterError, match="random"):
        add_noise(P, None, seed=1)
    D = add_noise(P, None, sigma=0.2, direction="random", seed=1) - P
    assert abs(np.sqrt(np.mean(np.sum(D**2, axis=1))) / (0.2 * 0.5) - 1) < 0.05


def test_single_point_needs_absolute_sigma():
    with pytest.raises(ParameterError, match="absolute"):
        add_noise(np.zeros((1, 3)), None, direction="random", seed=0)
    out = add_noise(np.zeros((1, 3)), None, direction="random", absolute=True, sigma=1.0, seed=0)
    assert out.shape == (1, 3) and np.isfinite(out).all()


def test_isolated_vertices_move_randomly(small):
    V, F = small
    V2 = np.concatenate([V, [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]]])
    D = add_noise(V2, F, sigma=0.2, seed=1) - V2
    assert np.isfinite(D).all()
    assert (np.linalg.norm(D[-2:], axis=1) > 0).all()
    # the mesh vertices still move along their normals
    s, perp = _along_normal(V2[:-2], F, D[:-2])
    assert perp.max() < 1e-12 * np.abs(s).max()


def test_shape_wrapper_keeps_connectivity():
    V, F = icosphere(1)
    s = Shape(V, F, vertex_data={"quality": np.arange(len(V), dtype=float)})
    out = noise_shape(s, sigma=0.1, seed=2)
    assert out.faces is s.faces and out.vertex_data is s.vertex_data
    assert np.array_equal(out.vertices, add_noise(V, F, sigma=0.1, seed=2))
    pts = Shape(V)
    assert noise_shape(pts, direction="random", seed=1).vertices.shape == V.shape


def test_direction_is_trimesh_area_weighted_normal():
    V, F = icosphere(3)
    V = V * (1 + 0.1 * np.sin(5 * V[:, :1]))  # a bumpy sphere: area and angle weights differ
    m = trimesh.Trimesh(V, F, process=False)
    area_weighted = trimesh.geometry.mean_vertex_normals(len(V), F, m.face_normals * m.area_faces[:, None])
    D = add_noise(V, F, sigma=0.2, seed=1) - V
    assert np.linalg.norm(np.cross(D, area_weighted), axis=1).max() < 1e-12 * np.abs(D).max()


@pytest.mark.parametrize("kw", [{"sigma": -0.1}, {"sigma": float("nan")}, {"sigma": float("inf")},
                                {"fraction": 0.0}, {"fraction": 1.5}, {"distribution": "poisson"},
                                {"direction": "tangent"}])
def test_bad_parameters(small, kw):
    V, F = small
    with pytest.raises(ParameterError):
        add_noise(V, F, **kw)


def test_normal_on_a_2d_surface_is_refused():
    V = np.array([[0.0, 0], [1, 0], [0, 1]])
    with pytest.raises(ParameterError, match="random"):
        add_noise(V, np.array([[0, 1, 2]]), seed=0)
    assert add_noise(V, np.array([[0, 1, 2]]), direction="random", seed=0).shape == (3, 2)


def test_mesh_with_a_polyline():
    # vertices in faces move along the surface normal, vertices only on the curve perpendicular to it
    V, F = icosphere(2)
    n = len(V)
    P, line = helix(30, turns=1.0)
    V2 = np.concatenate([V, P + 3.0])
    seg = np.stack([line[:-1], line[1:]], axis=1) + n
    cells = list(F) + list(seg)
    D = add_noise(V2, cells, sigma=0.2, seed=4) - V2
    s, perp = _along_normal(V, F, D[:n])
    assert perp.max() < 1e-12 * np.abs(s).max()
    chord = np.zeros((30, 3))
    chord[1:-1] = P[2:] - P[:-2]
    chord[0], chord[-1] = P[1] - P[0], P[-1] - P[-2]
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    assert np.abs(np.einsum("ij,ij->i", D[n:], chord)).max() < 1e-12 * np.abs(D[n:]).max()
    assert (np.linalg.norm(D[n:], axis=1) > 0).all()
