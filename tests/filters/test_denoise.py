"""Feature-preserving denoising (smoothcli.filters.denoise): guided, bilateral and Sun normal filtering.

The numbers: on noisy CAD shapes made here with known sharp edges (a cube, a cylinder, a part with
45/90/135-degree edges and a rounded side) every method's face-normal error falls well below Taubin's;
on an organic shape with detail down to a few edges the mesh-chosen parameters are no worse than
Taubin where the literature's are; the vertex update on cases with a closed-form answer; the noise
estimate and SURE against known truths; the methods on the authors' published fandisk figure. The
contract: invariance under scale, translation and renumbering, determinism (bytes, thread counts),
no mutation, odd meshes (holes, components, non-manifold sides, zero-area faces, isolated vertices,
polygons), fixed boundaries and pins, parameter validation with the range in the message, and the
numpy fallback equal to the compiled kernels to rounding.
"""
import importlib

import numpy as np
import pytest
import trimesh
from conftest import grid, shared_mesh, torus
from scipy.spatial import Delaunay

from smoothcli.analysis.metrics import ev, normal_error_deg
from smoothcli.analysis.noise import add_noise
from smoothcli.errors import InputError, ParameterError
from smoothcli.filters import taubin
from smoothcli.mesh.geometry import bbox_diagonal, face_normals

D = importlib.import_module("smoothcli.filters.denoising.engine")

METHODS = D.METHODS
HAVE_NUMBA = D.choose_backend(10**9, backend="numba") == "numba"
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba (the fast extra) is not installed")


# ----------------------------------------------------------------------------------- shapes
def outward(V, F):
    """Faces of a shape that is convex about the origin, turned to face outwards."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    F = F.copy()
    inward = np.einsum("ij,ij->i", n, V[F].mean(axis=1)) < 0
    F[inward] = F[inward][:, ::-1]
    return F


def cube(levels=4):
    """A 2x2x2 box, each face split 4^levels times: 90-degree edges along mesh edges."""
    m = trimesh.creation.box(extents=(2, 2, 2))
    V, F = np.array(m.vertices), np.array(m.faces)
    for _ in range(levels):
        V, F = trimesh.remesh.subdivide(V, F)
    return V, F


def cylinder(nu=64, nv=16, rings=8):
    """A closed cylinder of radius 1 and height 2: a side grid, caps of rings triangulated by
    Delaunay. Sharp 90-degree rims where a curved side meets flat caps."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    z = np.linspace(-1, 1, nv + 1)
    V = [np.stack([np.tile(np.cos(u), nv + 1), np.tile(np.sin(u), nv + 1), np.repeat(z, nu)], 1)]
    i, k = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = k * nu + i, k * nu + (i + 1) % nu
    F = [np.stack([a, b, b + nu], -1).reshape(-1, 3), np.stack([a, b + nu, a + nu], -1).reshape(-1, 3)]
    base = len(V[0])
    for zc, row in ((-1.0, 0), (1.0, nv)):
        pts, ids = [np.stack([np.cos(u), np.sin(u)], 1)], list(range(row * nu, row * nu + nu))
        for q in range(1, rings):
            r, kq = 1 - q / rings, max(3, round(nu * (1 - q / rings)))
            ang = np.linspace(0, 2 * np.pi, kq, endpoint=False) + 0.37 * q
            pts.append(np.stack([r * np.cos(ang), r * np.sin(ang)], 1))
        pts.append(np.zeros((1, 2)))
        inner = np.concatenate(pts[1:])
        V.append(np.column_stack([inner, np.full(len(inner), zc)]))
        ids += list(range(base, base + len(inner)))
        base += len(inner)
        F.append(np.array(ids)[Delaunay(np.concatenate(pts)).simplices])
    V = np.concatenate(V)
    return V, outward(V, np.concatenate(F))


def cad_part(subdivisions=4):
    """A fandisk-like part: an icosphere projected from the origin onto a solid bounded by eight
    planes (a box with a 45-degree chamfer, a slanted top, a cut corner) and a cylinder (a rounded
    side). Edges of 45 to 135 degrees and a curved-to-flat edge, in no alignment with the triangles."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    d = np.array(m.vertices)
    t = np.full(len(d), np.inf)
    for n, c in (((1, 0, 0), 1.0), ((-1, 0, 0), 1.0), ((0, 1, 0), 0.7), ((0, -1, 0), 0.7), ((0, 0, -1), 0.5),
                 ((0, 0.3, 1), 0.6), ((1, 0, 1), 1.1), ((-1, 1, 0), 1.2)):
        n = np.asarray(n, float)
        c, n = c / np.linalg.norm(n), n / np.linalg.norm(n)
        dn = d @ n
        t = np.minimum(t, np.where(dn > 1e-12, c / np.maximum(dn, 1e-12), np.inf))
    a, b = d[:, 0] ** 2 + d[:, 1] ** 2, 0.2 * d[:, 1]  # the cylinder x^2 + (y + 0.1)^2 = 1
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.minimum(t, np.where(a > 0, (-b + np.sqrt(b * b + 4 * a * 0.99)) / (2 * a), np.inf))
    return d * t[:, None], np.array(m.faces)


def detailed(subdivisions=4, seed=3):
    """An organic shape with detail down to a few edge lengths: a sphere displaced by 30 random
    plane waves whose wavelengths run from about the radius down to about 4 mean edge lengths."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    V, F = np.array(m.vertices), np.array(m.faces)
    rng = np.random.default_rng(seed)
    r = np.ones(len(V))
    for k in range(30):
        freq = 2.0 * 1.6 ** (k / 6)
        d = rng.normal(size=3)
        r += 0.125 / freq * np.sin(freq * V @ (d / np.linalg.norm(d)) + rng.uniform(0, 2 * np.pi))
    return V * r[:, None], F


def noisy_pair(shape, sigma=0.3, seed=1):
    V, F = shape
    return V, F, add_noise(V, F, sigma=sigma, seed=seed)


def taubin_default(V, F):
    return taubin(V, F, iterations=10, lambda_=0.5, pass_band=0.1)


@pytest.fixture(scope="module", autouse=True)
def kernels_loaded():
    """The compiled kernels when numba is installed (the tests then run fast); numpy otherwise."""
    D.warm_up()


@pytest.fixture(scope="module")
def pairs():
    return {"cube": noisy_pair(cube()), "cylinder": noisy_pair(cylinder()), "cad": noisy_pair(cad_part())}


# ----------------------------------------------------------------------------------- quality
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name, bound", [("cube", 0.4), ("cylinder", 0.4), ("cad", 0.75)])
def test_every_method_beats_taubin_on_cad_shapes_with_known_edges(pairs, method, name, bound):
    """(The CAD part has 5120 faces, coarse for its chamfers; there the default method guided gets
    under half of Taubin's error, the others under three quarters.)"""
    V, F, Vn = pairs[name]
    taubin_error = normal_error_deg(V, F, taubin_default(Vn, F))
    X = D.denoise(Vn, F, method)
    assert normal_error_deg(V, F, X) < (0.5 if method == "guided" else bound) * taubin_error
    assert ev(V, F, X) < ev(V, F, taubin_default(Vn, F))
    assert abs(abs(trimesh.Trimesh(X, F).volume) / abs(trimesh.Trimesh(V, F).volume) - 1) < 0.01


def test_guided_keeps_the_sharp_edges_that_taubin_rounds(pairs):
    """On the cube, the faces along the edges: guided's normals there are as good as elsewhere."""
    V, F, Vn = pairs["cube"]
    n_true = face_normals(V, F)
    on_edge = (np.abs(V) > 0.999).sum(axis=1) >= 2
    near_edge = on_edge[F].any(axis=1)  # faces with a corner on a cube edge
    assert near_edge.sum() > 100

    def angle(X):
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", face_normals(X, F), n_true), -1, 1)))

    g, t = angle(D.denoise(Vn, F)), angle(taubin_default(Vn, F))
    assert np.median(g[near_edge]) < 0.2 * np.median(t[near_edge])
    assert np.median(g[near_edge]) < 2 * np.median(g[~near_edge])


@pytest.mark.parametrize("method", METHODS)
def test_parameters_from_the_mesh_are_no_worse_than_taubin_on_fine_organic_detail(method):
    """Where the published parameters over-smooth (detail at the scale of a few edges) the ones
    chosen from the mesh (noise level, SURE: iteration count and blend) are not worse than Taubin."""
    V, F, Vn = noisy_pair(detailed())
    T = taubin_default(Vn, F)
    e_t, v_t = normal_error_deg(V, F, T), ev(V, F, T)
    lit = D.denoise(Vn, F, method, defaults="literature")
    assert normal_error_deg(V, F, lit) > 1.15 * e_t  # the problem this solves
    X = D.denoise(Vn, F, method)
    assert normal_error_deg(V, F, X) <= e_t and ev(V, F, X) <= v_t


def test_a_smooth_sphere_is_left_to_the_normal_filter():
    """On a sphere (constant curvature: normal averaging is unbiased) SURE keeps the guided result
    and its many iterations, and the error is a fraction of Taubin's."""
    m = trimesh.creation.icosphere(subdivisions=4)
    V, F, Vn = noisy_pair((m.vertices, m.faces))
    report = {}
    X = D.denoise(Vn, F, report=report)
    assert report["blend"] <= 0.2 and report["normal_iterations"] >= 12
    assert normal_error_deg(V, F, X) < 0.3 * normal_error_deg(V, F, taubin_default(Vn, F))


def test_fandisk_at_the_literature_parameters_gives_the_published_error():
    """Zhang et al.'s code (the issue's table) gives bilateral 3.49 degrees on the shared fandisk pair at
    its defaults; the same algorithm here gives the same figure. (One method, to keep the suite quick:
    the acceptance check and bench/denoise.py compare every method with the C++ code.)"""
    from smoothcli.io import read_shape

    clean, noisy = read_shape(shared_mesh("fandisk_gd_clean.obj")), read_shape(shared_mesh("fandisk_gd_noisy0.3.obj"))
    X = D.denoise(noisy.vertices, noisy.faces, "bilateral", defaults="literature", boundary="fixed")
    assert abs(normal_error_deg(clean.vertices, clean.faces, X) - 3.49) < 0.01


# ----------------------------------------------------------------------------------- the vertex update
def test_vertex_update_projects_a_face_onto_the_plane_of_its_normal_through_its_centroid():
    V = np.array([[0.0, 0, 0.3], [1, 0, -0.2], [0.2, 1, 0.1]])
    t = D.face_topology(np.array([[0, 1, 2]]), 3)
    n = np.array([[0.3, -0.2, 1.0]]) / np.linalg.norm([0.3, -0.2, 1.0])
    X = D.vertex_update(V, t, n, 1)
    c = V.mean(axis=0)
    assert np.allclose((X - c) @ n[0], 0, atol=1e-15)  # on the plane
    assert np.allclose(X.mean(axis=0), c, atol=1e-15)  # the centroid stays
    assert np.allclose(np.cross(X - V, n[0]), 0, atol=1e-15)  # along the normal


def test_vertex_update_keeps_a_cube_whose_vertices_slid_within_their_faces():
    """The true normals and vertices on the true planes (moved within faces, along edges): a fixed
    point, to rounding."""
    V, F = cube(2)
    rng = np.random.default_rng(0)
    on_face = np.abs(V) > 1 - 1e-9
    X = V + np.where(on_face, 0.0, rng.uniform(-0.1, 0.1, V.shape))  # slide along free directions
    topo = D.face_topology(F, len(V))
    N = face_normals(V, F)
    assert np.abs(D.vertex_update(X, topo, N, 20) - X).max() < 1e-14


def test_vertex_update_flattens_a_noisy_plane_given_its_normal():
    V, F = grid(12)
    rng = np.random.default_rng(1)
    V = V + np.c_[np.zeros((len(V), 2)), rng.normal(0, 0.02, len(V))]
    topo = D.face_topology(F, len(V))
    up = np.tile([0.0, 0, 1], (len(F), 1))
    spreads = [np.ptp(D.vertex_update(V, topo, up, k)[:, 2]) for k in (0, 10, 100, 2000)]
    assert all(a > b for a, b in zip(spreads, spreads[1:], strict=False)) and spreads[-1] < 1e-6 * spreads[0]
    X = D.vertex_update(V, topo, up, 50)
    assert np.array_equal(X[:, :2], V[:, :2])  # moves along the normal only


# ----------------------------------------------------------------------------------- building blocks
def test_guidance_normals_of_a_clean_cube_are_its_face_normals():
    V, F = cube(3)
    topo = D.face_topology(F, len(V))
    N, A = D.face_normals_areas(V, topo)
    P = D.ring_neighbourhoods(topo)
    G = D.guidance_normals(N, A, P, D.patch_inner_edges(topo, P), topo.pairs)
    corner = (np.abs(V[F]) > 0.999).all(axis=2).any(axis=1)  # faces at a cube corner have no flat patch
    assert np.abs(G - N)[~corner].max() < 1e-12


def test_radius_neighbourhoods_equal_a_kdtree_ball_on_a_flat_grid():
    """On a plane the surface never comes back near itself: the connected neighbourhood within the
    radius is the ball (scipy's cKDTree) around each centroid."""
    from scipy.spatial import cKDTree

    V, F = grid(15)
    topo = D.face_topology(F, len(V))
    C = D.face_centroids(V, topo)
    r = 2.0 * D.mean_adjacent_distance(C, topo)
    ptr, idx = D.radius_neighbourhoods(topo, C, r)
    tree = cKDTree(C)
    for f in range(0, len(F), 7):
        assert idx[ptr[f]:ptr[f + 1]].tolist() == sorted(tree.query_ball_point(C[f], r * (1 + 1e-12)))


def test_radius_neighbourhoods_do_not_jump_across_a_thin_gap():
    """Two parallel sheets closer than the radius: the neighbourhoods stay on their own sheet."""
    V1, F1 = grid(10)
    V2 = V1 + [0, 0, 0.02]
    V, F = np.concatenate([V1, V2]), np.concatenate([F1, F1 + len(V1)])
    topo = D.face_topology(F, len(V))
    ptr, idx = D.radius_neighbourhoods(topo, D.face_centroids(V, topo), 0.3)
    rows = np.repeat(np.arange(len(F)), np.diff(ptr))
    assert np.all((rows < len(F1)) == (idx < len(F1)))


def test_topology_of_non_manifold_and_doubled_faces():
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [2, 1, 0]])  # side 0-1 in four faces; face 3 doubles 0
    topo = D.face_topology(F, 5)
    assert topo.pairs.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]
    assert topo.boundary.tolist() == [True, True, False, True, True]  # sides 1-2, 2-0: faces 0 and 3


def test_noise_level_recovers_the_noise_added():
    m = trimesh.creation.icosphere(subdivisions=5)
    for sigma in (0.1, 0.3, 0.5):
        Vn = add_noise(m.vertices, m.faces, sigma=sigma, seed=2)
        h = trimesh.Trimesh(Vn, m.faces, process=False).edges_unique_length.mean()
        true = np.sqrt(((Vn - m.vertices) ** 2).sum(axis=1).mean())
        est, normals = D.noise_level(Vn, m.faces)
        assert abs(est / true - 1) < 0.08, (sigma, est / true, est / h)
        assert np.allclose(np.linalg.norm(normals, axis=1), 1)


def test_sure_estimates_the_error_of_a_linear_filter():
    """For a linear filter SURE is unbiased: over noisy spheres its mean matches the mean of the
    true squared error along the normals within a few percent (one realisation varies more)."""
    m = trimesh.creation.icosphere(subdivisions=5)
    V, F = np.array(m.vertices), np.array(m.faces)
    n = V / np.linalg.norm(V, axis=1, keepdims=True)
    sigma, delta = 0.01, 1e-5
    rng = np.random.default_rng(3)
    risks, trues = [], []
    for _ in range(6):
        Y = V + rng.normal(0, sigma, (len(V), 1)) * n
        probes = rng.choice([-1.0, 1.0], size=(4, len(V)))
        X = taubin_default(Y, F)
        Xp = [taubin_default(Y + delta * b[:, None] * n, F) for b in probes]
        risks.append(D.sure_risk(X, Y, n, sigma, probes, Xp, delta))
        trues.append(np.mean(np.einsum("ij,ij->i", X - V, n) ** 2))
    assert abs(np.mean(risks) / np.mean(trues) - 1) < 0.04


def test_parameter_table_is_complete_and_checks_ranges():
    for name, p in D.PARAMETERS.items():
        assert p.units and p.help and p.reference and set(p.literature) <= set(METHODS), name
        with pytest.raises(ParameterError, match=name):
            p.check(p.high * 2 + 1)
        assert p.check(p.literature[next(iter(p.literature))]) == p.literature[next(iter(p.literature))]
    assert D.denoise_parameters("guided", "literature") == {
        "normal_iterations": 20, "vertex_iterations": 10, "sigma_s": 1.0, "sigma_r": 0.35, "radius": 2.0,
        "blend": 0.0}
    assert D.denoise_parameters("bilateral", "literature")["vertex_iterations"] == 10
    assert D.denoise_parameters("sun", "literature")["vertex_iterations"] == 50


@pytest.mark.parametrize("kw, message", [
    ({"sigma_r": 0}, "0 < sigma_r <= 10"), ({"radius": 11}, "0 < radius <= 10"),
    ({"threshold": 1.0, "method": "sun"}, "0 <= threshold < 1"), ({"threshold": 0.5}, "sun only"),
    ({"normal_iterations": 0}, "1 <= normal_iterations <= 500"),
    ({"vertex_iterations": 2.5}, "an integer"), ({"blend": -0.1}, "0 <= blend <= 1"),
    ({"method": "median"}, "guided, bilateral, sun"), ({"boundary": "curve"}, "free, fixed"),
    ({"defaults": "paper"}, "mesh, literature"), ({"pinned": [99]}, "out of range"),
])
def test_bad_parameters_say_the_valid_range(kw, message):
    V, F = cube(1)
    with pytest.raises(ParameterError, match=message):
        D.denoise(V, F, **kw)


def test_curves_points_and_2d_shapes_are_refused():
    with pytest.raises(InputError, match="no faces"):
        D.denoise(np.zeros((3, 3)), np.array([[0, 1], [1, 2]]))
    with pytest.raises(InputError, match="3D"):
        D.denoise(np.zeros((3, 2)), np.array([[0, 1, 2]]))
    with pytest.raises(InputError, match="NaN"):
        D.denoise(np.array([[0.0, 0, 0], [1, 0, 0], [0, np.nan, 0]]), np.array([[0, 1, 2]]))


# ----------------------------------------------------------------------------------- invariances
@pytest.fixture(scope="module")
def small_cad():
    V, F, Vn = noisy_pair(cad_part(3))
    return Vn, F


@pytest.mark.parametrize("method", METHODS)
def test_scale_and_translation_give_the_same_shape(small_cad, method):
    Vn, F = small_cad
    A = D.denoise(Vn, F, method)
    B = (D.denoise(Vn * 1000 + [5, -3, 2], F, method) - [5, -3, 2]) / 1000
    assert np.abs(A - B).max() < 1e-9 * bbox_diagonal(A)


@pytest.mark.parametrize("method", METHODS)
def test_renumbered_vertices_and_rotated_corners_give_the_same_shape(small_cad, method):
    Vn, F = small_cad
    rng = np.random.default_rng(5)
    perm = rng.permutation(len(Vn))  # new vertex i is old perm[i]
    inv = np.argsort(perm)
    F2 = np.roll(inv[F], 1, axis=1)[rng.permutation(len(F))]  # renumbered, corners rotated, faces shuffled
    A = D.denoise(Vn, F, method)
    B = D.denoise(Vn[perm], F2, method)
    assert np.abs(A[perm] - B).max() < 1e-9 * bbox_diagonal(A)


def test_same_input_same_bytes_and_no_mutation(small_cad):
    Vn, F = small_cad
    V0, F0 = Vn.copy(), F.copy()
    Vr = Vn.copy()
    Vr.setflags(write=False)
    a = D.denoise(Vr, F)
    b = D.denoise(Vn, F)
    assert a.tobytes() == b.tobytes()
    assert np.array_equal(Vn, V0) and np.array_equal(F, F0)
    assert a is not Vn and not np.shares_memory(a, Vn)


@needs_numba
def test_thread_count_does_not_change_the_bytes(small_cad):
    from smoothcli.backend import policy as kernels

    Vn, F = small_cad
    outs = []
    for threads in (1, None):
        kernels.set_threads(threads)
        try:
            outs.append(D.denoise(Vn, F, backend="numba"))
        finally:
            kernels.set_threads(None)
    assert outs[0].tobytes() == outs[1].tobytes()


@needs_numba
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("defaults", ["literature", "mesh"])
def test_numpy_fallback_equals_the_compiled_kernels(method, defaults):
    V, F, Vn = noisy_pair(cube(2))
    report_a, report_b = {}, {}
    a = D.denoise(Vn, F, method, defaults=defaults, backend="numba", report=report_a)
    b = D.denoise(Vn, F, method, defaults=defaults, backend="numpy", report=report_b)
    assert report_a["backend"] == "numba" and report_b["backend"] == "numpy"
    assert report_a["normal_iterations"] == report_b["normal_iterations"]
    assert np.abs(a - b).max() < 1e-9 * bbox_diagonal(a)


@needs_numba
def test_building_blocks_agree_between_back_ends():
    V, F, Vn = noisy_pair(cylinder(24, 6, 4))
    bn, bp = D._Backend(True), D._Backend(False)
    tn, tp = D.face_topology(F, len(V), backend=bn), D.face_topology(F, len(V), backend=bp)
    for k in ("vertex_ptr", "vertex_faces", "pairs", "pair_ptr", "pair_ids", "boundary"):
        assert np.array_equal(getattr(tn, k), getattr(tp, k)), k
    for include in (True, False):
        assert all(np.array_equal(x, y) for x, y in zip(D.ring_neighbourhoods(tn, include, backend=bn),
                                                        D.ring_neighbourhoods(tp, include, backend=bp), strict=True))
    P = D.ring_neighbourhoods(tp)
    E = D.patch_inner_edges(tp, P, backend=bp)
    assert all(np.array_equal(x, y) for x, y in zip(D.patch_inner_edges(tn, P, backend=bn), E, strict=True))
    C = D.face_centroids(Vn, tp, backend=bp)
    near = D.radius_neighbourhoods(tp, C, 0.3, backend=bp)
    assert all(np.array_equal(x, y) for x, y in zip(D.radius_neighbourhoods(tn, C, 0.3, backend=bn), near,
                                                    strict=True))
    N, A = D.face_normals_areas(Vn, tp)
    G = D.guidance_normals(N, A, P, E, tp.pairs, backend=bp)
    assert np.abs(G - D.guidance_normals(N, A, P, E, tp.pairs, backend=bn)).max() < 1e-12
    J = D.joint_bilateral_normals(N, C, A, G, near, 0.1, 0.35, backend=bp)
    assert np.abs(J - D.joint_bilateral_normals(N, C, A, G, near, 0.1, 0.35, backend=bn)).max() < 1e-12
    assert np.abs(D.vertex_update(Vn, tp, J, 7, backend=bp) - D.vertex_update(Vn, tp, J, 7, backend=bn)).max() < 1e-12
    # the per-iteration geometry: normals and areas (a quad mesh too: its faces' fan triangles), the
    # adjacent-centroid distance, the bilateral spatial weights
    Nn, An = D.face_normals_areas(Vn, tn, backend=bn)
    assert np.abs(Nn - N).max() < 1e-14 and np.abs(An - A).max() < 1e-14 * A.max()
    G2, Q = grid(6, quads=True)
    tq = D.face_topology(Q, len(G2), backend=bn)
    Gz = G2 + np.random.default_rng(3).normal(0, 0.05, G2.shape)
    for a, b in zip(D.face_normals_areas(Gz, tq, backend=bn), D.face_normals_areas(Gz, tq), strict=True):
        assert np.abs(a - b).max() < 1e-14
    h = D.mean_adjacent_distance(C, tp)
    assert D.mean_adjacent_distance(C, tn, bn) == pytest.approx(h, rel=1e-14) and h > 0
    R = D.ring_neighbourhoods(tp, include_self=False)
    W = D.bilateral_spatial_weights(C, A, R, 0.7 * h)
    assert np.abs(D.bilateral_spatial_weights(C, A, R, 0.7 * h, backend=bn) - W).max() < 1e-14 * W.max()


def test_small_meshes_never_load_numba(monkeypatch):
    monkeypatch.setattr(D._Kernels, "module", None)
    monkeypatch.setattr(D._Kernels, "error", None)
    assert D.choose_backend(5000, "sun", 20, 50) == "numpy"
    monkeypatch.setattr(D, "_numba_installed", lambda: False)
    assert D.choose_backend(10**7) == "numpy"  # numba missing: the fallback, whatever the size


# ----------------------------------------------------------------------------------- odd meshes
def test_fixed_boundary_and_pins_do_not_move():
    V, F = grid(14)
    rng = np.random.default_rng(2)
    Vn = V + np.c_[np.zeros((len(V), 2)), rng.normal(0, 0.01, len(V))]
    topo = D.face_topology(F, len(V))
    for method in METHODS:
        X = D.denoise(Vn, F, method, boundary="fixed", pinned=[100, 101])
        assert np.array_equal(X[topo.boundary], Vn[topo.boundary])
        assert np.array_equal(X[[100, 101]], Vn[[100, 101]])
        free = D.denoise(Vn, F, method)
        assert np.abs(free[topo.boundary] - Vn[topo.boundary]).max() > 0


def test_odd_meshes_give_finite_output_with_the_same_faces():
    """Holes, two components, a non-manifold side, a zero-area face, a doubled face and an isolated
    vertex in one mesh."""
    Vc, Fc = cube(2)
    Vs, Fs = grid(8)
    Vs = Vs + [3, 0, 0]
    V = np.concatenate([Vc, Vs, [[9.0, 9, 9], [0, 0, 1.5], [1.0, 1, 1]]])
    n0, n1 = len(Vc), len(Vc) + len(Vs)
    F = np.concatenate([Fc, Fs + n0, [[0, 1, n1 + 1], [0, 0, 1], Fc[0][::-1]]])  # fin on side 0-1; zero-area; doubled
    Vn = add_noise(V, F, sigma=0.2, seed=4)
    for method in METHODS:
        for defaults in ("mesh", "literature"):
            X = D.denoise(Vn, F, method, defaults=defaults)
            assert X.shape == V.shape and np.isfinite(X).all()
            assert np.array_equal(X[n1], Vn[n1])  # the isolated vertex stays


def test_polygon_meshes_keep_their_faces_and_a_noisy_quad_plane_comes_back_flat():
    V, Q = grid(16, quads=True)
    rng = np.random.default_rng(6)
    Vn = V + np.c_[np.zeros((len(V), 2)), rng.normal(0, 0.01, len(V))]
    mixed = [q for q in Q[:40]] + [t for q in Q[40:] for t in (q[[0, 1, 2]], q[[0, 2, 3]])]
    for faces in (Q, mixed):
        X = D.denoise(Vn, faces)
        assert X.shape == V.shape and np.isfinite(X).all()
        # a polygon's normal is that of its fan triangles: the plane's is +z everywhere
        assert normal_error_deg(V, faces, X) < 0.5 * normal_error_deg(V, faces, taubin_default(Vn, faces))


def test_quad_tori_coarse_and_fine():
    """A fine quad torus: the normal filter wins. A coarse one (16 quads around the tube, 22.5 degrees
    a side): the literature's guided filter is three times worse than Taubin, and SURE falls back
    on the low-pass."""
    for (nu, nv), bound in (((96, 32), 0.9), ((48, 16), 1.0)):
        V, F = torus(nu, nv)
        half = len(F) // 2
        quads = np.stack([F[:half, 0], F[:half, 1], F[:half, 2], F[half:, 2]], axis=1)
        Vn = add_noise(V, quads, sigma=0.3, seed=7)
        e_t = normal_error_deg(V, quads, taubin_default(Vn, quads))
        assert normal_error_deg(V, quads, D.denoise(Vn, quads)) <= bound * e_t + 1e-9
    assert normal_error_deg(V, quads, D.denoise(Vn, quads, defaults="literature")) > 2 * e_t


def test_report_holds_the_parameters_chosen():
    V, F, Vn = noisy_pair(cube(3))
    report = {}
    D.denoise(Vn, F, "bilateral", sigma_r=0.3, report=report)
    assert report["sigma_r"] == 0.3 and report["method"] == "bilateral"
    assert 0.2 < report["noise"] < 0.4 and 0 <= report["blend"] <= 1
    assert 1 <= report["normal_iterations"] <= 20 and report["sure_rms"] >= 0
