import numpy as np
import pytest
import trimesh
from conftest import face_plane_radius, grid, icosphere, noisy, polygon, torus
from hypothesis import given, settings
from hypothesis import strategies as st

from smoothcli.analysis import metrics as M
from smoothcli.errors import ParameterError
from smoothcli.mesh.geometry import lumped_mass, row_norms
from smoothcli.mesh.shape import Shape

CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1.0]])
CUBE_QUADS = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


# --- sizes ----------------------------------------------------------------------------------------


def test_unit_cube_volume_and_area_triangles_and_quads():
    box = trimesh.creation.box()
    assert M.volume(box.vertices, box.faces) == pytest.approx(1.0, abs=1e-15)
    assert M.area(box.vertices, box.faces) == pytest.approx(6.0, abs=1e-15)
    assert M.volume(CUBE_V, CUBE_QUADS) == pytest.approx(1.0, abs=1e-15)
    assert M.area(CUBE_V, CUBE_QUADS) == pytest.approx(6.0, abs=1e-15)
    # orientation does not change the volume figure (it is |signed volume|)
    assert M.volume(CUBE_V, CUBE_QUADS[:, ::-1]) == pytest.approx(1.0, abs=1e-15)


def test_icosphere_volume_and_area_within_discretisation_bounds():
    r = 2.0
    V, F = icosphere(3)
    V = V * r
    vol, area = M.volume(V, F), M.area(V, F)
    rho = face_plane_radius(V, F)
    # convex and inscribed: it holds the ball of radius rho and lies inside the ball of radius r
    assert 4 / 3 * np.pi * rho**3 < vol < 4 / 3 * np.pi * r**3
    assert 4 * np.pi * rho**2 < area < 4 * np.pi * r**2
    assert abs(vol / (4 / 3 * np.pi * r**3) - 1) < 1 - (rho / r) ** 3  # the bound, about 1.5% here
    m = trimesh.Trimesh(V, F, process=False)
    assert vol == pytest.approx(m.volume, rel=1e-12) and area == pytest.approx(m.area, rel=1e-12)


def test_torus_volume_closed_form_and_bound():
    R, r, nu, nv = 1.0, 0.35, 64, 24
    V, F = torus(nu, nv, R, r)
    vol = M.volume(V, F)
    # the faces are planar trapezoids: each wedge holds sin(2 pi/nu) x R x (area of the nv-gon)
    exact = nu * np.sin(2 * np.pi / nu) * R * (nv / 2) * r**2 * np.sin(2 * np.pi / nv)
    assert vol == pytest.approx(exact, rel=1e-12)
    smooth = 2 * np.pi**2 * R * r**2
    bound = ((2 * np.pi / nu) ** 2 + (2 * np.pi / nv) ** 2) / 6  # from sin x / x >= 1 - x^2 / 6
    assert vol < smooth and 1 - vol / smooth < bound
    assert 1 - vol / smooth > 0.5 * bound  # and the bound is not loose by orders of magnitude


def test_open_surface_has_no_volume_but_an_area():
    V, F = grid(5)
    assert M.volume(V, F) is None
    assert M.area(V, F) == pytest.approx(1.0, abs=1e-15)
    Vs, Fs = icosphere(1)
    assert M.volume(Vs, Fs[1:]) is None
    assert M.volume(Vs[:, :2], Fs) is None  # 2D: no volume


def test_length_and_enclosed_area():
    V, lines = polygon(6, r=2.0)
    seg = Shape(V, lines=lines).segments()
    assert M.length(V, seg) == pytest.approx(12.0, rel=1e-15)  # hexagon side = radius
    assert M.enclosed_area(V, seg) == pytest.approx(3 * np.sqrt(3) / 2 * 4, rel=1e-14)
    assert M.enclosed_area(V, seg[::-1, ::-1]) == pytest.approx(6 * np.sqrt(3), rel=1e-14)  # orientation
    assert M.enclosed_area(V, seg[:-1]) is None  # open
    assert M.enclosed_area(np.column_stack([V, np.zeros(6)]), seg) is None  # 3D
    # an outer square with a hole of the opposite orientation: the region's area
    sq = np.array([[0.0, 0], [4, 0], [4, 4], [0, 4], [1, 1], [1, 2], [2, 2], [2, 1]])
    s = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    assert M.enclosed_area(sq, s) == 15.0


def test_radius_centroid_bbox():
    V = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 2, 0], [0, -2, 0]])
    assert M.mean_radius(V) == 1.5
    assert M.centroid(V + [1, 2, 3]).tolist() == [1, 2, 3]
    assert M.bbox_diagonal(V) == pytest.approx(np.sqrt(4 + 16), rel=1e-15)
    assert M.mean_edge_length(V, None) is None


# --- correspondence figures -----------------------------------------------------------------------


def test_displacements_closed_form():
    V = np.zeros((4, 2))
    W = V.copy()
    W[0] = [3, 4]
    W[1] = [0, 1]
    d = M.displacements(V, W, edge_length=0.5)
    assert d["mean_displacement"] == 1.5 and d["max_displacement"] == 5.0
    assert d["rms_displacement"] == pytest.approx(np.sqrt(26 / 4), rel=1e-15)
    assert d["max_displacement_rel"] == 10.0 and d["mean_displacement_rel"] == 3.0
    assert M.displacements(V, W)["rms_displacement_rel"] is None
    with pytest.raises(ParameterError):
        M.displacements(V, W[:3])


def test_normal_error_one_flipped_face_is_180_over_n():
    V, F = icosphere(3)
    for k in (0, 17, len(F) - 1):
        G = F.copy()
        G[k] = G[k][::-1]
        assert M.normal_error_deg(V, F, V, G) == pytest.approx(180 / len(F), rel=1e-12)
    # a rotated corner order is the same face
    assert M.normal_error_deg(V, F, V, np.roll(F, 1, axis=1)) < 1e-12
    assert M.normal_error_deg(V, F, V, F) == 0.0
    assert M.normal_error_deg(V, F, V, F[1:]) is None


def test_normal_error_polygons_and_2d():
    faces = [np.array([0, 3, 2, 1]), np.array([4, 5, 6, 7]), np.array([0, 1, 5, 4]), np.array([1, 2, 6, 5]),
             np.array([2, 3, 7, 6]), np.array([3, 0, 4, 7])]
    flipped = [f.copy() for f in faces]
    flipped[2] = flipped[2][::-1]
    assert M.normal_error_deg(CUBE_V, faces, CUBE_V, flipped) == pytest.approx(30.0, rel=1e-12)
    rotated = [np.roll(f, 2) for f in faces]
    assert M.normal_error_deg(CUBE_V, faces, CUBE_V, rotated) < 1e-12
    # a plane tilted by 10 degrees about the y axis tilts every face normal by 10 degrees
    V, F = grid(2)
    W = V.copy()
    W[:, 2] = np.tan(np.radians(10.0)) * V[:, 0]
    assert M.normal_error_deg(V, F, W, F) == pytest.approx(10.0, rel=1e-12)
    V2 = V[:, :2]
    G = F.copy()
    G[0] = G[0][::-1]
    assert M.normal_error_deg(V2, F, V2, G) == pytest.approx(90.0, rel=1e-12)


def test_vertex_areas_sum_to_area():
    V, F = icosphere(2)
    assert lumped_mass(V, F).sum() == pytest.approx(M.area(V, F), rel=1e-13)


def test_ev_closed_forms():
    V, F = grid(6)
    L = M.bbox_diagonal(V)
    delta = 0.01
    W = V + [0, 0, delta]
    assert M.ev(V, F, W, F) == pytest.approx(delta / L, rel=1e-12)
    # one interior vertex raised: only it has a distance; weight = its third of the incident areas
    i = 14
    W = V.copy()
    W[i, 2] = delta
    A = lumped_mass(W, F)
    assert M.ev(V, F, W, F) == pytest.approx(np.sqrt(A[i] * delta**2 / A.sum()) / L, rel=1e-12)
    # the reference's connectivity does not matter for a distance to its surface
    Vf, Ff = grid(11)
    assert M.ev(Vf, Ff, V + [0, 0, delta], F) == pytest.approx(delta / L, rel=1e-12)
    assert M.ev(V, F, V, F) == 0.0
    assert M.ev(V, np.zeros((0, 3), int), V, F) is None


# --- exact distances ------------------------------------------------------------------------------


# --- roughness ------------------------------------------------------------------------------------


def test_roughness_regular_polygon_closed_form():
    for n in (5, 12, 40):
        V, lines = polygon(n, r=3.0)
        seg = Shape(V, lines=lines).segments()
        assert M.roughness(V, seg) == pytest.approx(np.sin(np.pi / n), rel=1e-12)
    V, lines = polygon(8, closed=False)
    assert M.roughness(V[:2], np.array([[0, 1]])) is None  # no vertex with two neighbours


def test_roughness_drops_with_smoothing_and_rises_with_noise():
    V, F = icosphere(3)
    clean = M.roughness(V, F)
    assert M.roughness(noisy(V, F, 0.2), F) > 2 * clean
    assert M.roughness(1.7 * V + 3, F) == pytest.approx(clean, rel=1e-12)  # scale and shift free


# --- compare --------------------------------------------------------------------------------------


def sphere_shape(subdivisions=3):
    V, F = icosphere(subdivisions)
    return Shape(V, F)


def test_compare_keys_and_identical_exact():
    s = sphere_shape()
    m = M.compare(s, s)
    assert tuple(m) == M.KEYS
    for k in ("volume_ratio", "area_ratio", "radius_ratio", "bbox_diagonal_ratio"):
        assert m[k] == 1.0, k
    for k in ("mean_displacement", "rms_displacement", "max_displacement", "mean_displacement_rel",
              "rms_displacement_rel", "max_displacement_rel", "centroid_shift", "normal_error_deg", "ev"):
        assert m[k] == 0.0, k
    assert m["hausdorff"] < 1e-12 and m["mean_surface_distance"] < 1e-12 and m["hausdorff_relative"] < 1e-12
    assert m["roughness"] == m["roughness_reference"] > 0
    assert m["length_ratio"] is None and m["enclosed_area_ratio"] is None
    assert m["volume_reference"] == pytest.approx(trimesh.Trimesh(s.vertices, s.faces).volume, rel=1e-12)


@pytest.mark.parametrize("scale", [0.5, 1.1, 3.7])
def test_compare_scaled_copy(scale):
    s = sphere_shape(2)
    m = M.compare(s, s.with_vertices(scale * s.vertices), samples=2000)  # the maximum is at a vertex
    assert m["volume_ratio"] == pytest.approx(scale**3, rel=1e-12)
    assert m["area_ratio"] == pytest.approx(scale**2, rel=1e-12)
    for k in ("radius_ratio", "bbox_diagonal_ratio"):
        assert m[k] == pytest.approx(scale, rel=1e-12)
    assert m["normal_error_deg"] < 1e-9 and m["centroid_shift"] < 1e-15
    assert m["hausdorff"] == pytest.approx(abs(scale - 1), rel=1e-12)
    assert m["max_displacement"] == pytest.approx(abs(scale - 1), rel=1e-12)


def test_compare_translated_copy():
    s = sphere_shape(2)
    t = np.array([0.3, -0.4, 1.2])
    m = M.compare(s, s.with_vertices(s.vertices + t), samples=5000)
    assert m["centroid_shift"] == pytest.approx(np.linalg.norm(t), rel=1e-14)
    assert m["volume_ratio"] == pytest.approx(1.0, abs=1e-13)
    assert m["mean_displacement"] == pytest.approx(1.3, rel=1e-14)
    assert m["max_displacement"] == pytest.approx(1.3, rel=1e-14)
    assert m["normal_error_deg"] < 1e-9 and m["radius_ratio"] == pytest.approx(1.0, abs=1e-13)


def test_compare_flipped_face():
    s = sphere_shape(3)
    F = s.faces.copy()
    F[5] = F[5][::-1]
    m = M.compare(s, Shape(s.vertices, F))
    assert m["normal_error_deg"] == pytest.approx(180 / len(F), rel=1e-12)
    assert m["hausdorff"] < 1e-12 and m["volume_ratio"] != 1.0  # the flipped face counts negatively


def test_compare_open_surface():
    V, F = grid(6)
    s = Shape(V, F)
    m = M.compare(s, s.with_vertices(V * [1, 1, 0] + [0, 0, 0.2]), samples=5000)
    assert m["volume_reference"] is None and m["volume_candidate"] is None and m["volume_ratio"] is None
    assert m["area_ratio"] == 1.0 and m["hausdorff"] == pytest.approx(0.2, rel=1e-12)
    assert m["ev"] == pytest.approx(0.2 / np.sqrt(2), rel=1e-12)


def test_compare_different_connectivity():
    a = trimesh.creation.icosphere(subdivisions=2, radius=1.05)
    m = M.compare(sphere_shape(3), Shape(a.vertices, a.faces))
    for k in ("mean_displacement", "rms_displacement", "max_displacement", "rms_displacement_rel",
              "normal_error_deg", "ev"):
        assert m[k] is None, k
    assert 0.04 < m["hausdorff"] < 0.06 and m["mean_surface_distance"] > 0
    assert m["volume_ratio"] == pytest.approx(a.volume / trimesh.creation.icosphere(3).volume, rel=1e-12)


def test_compare_curves():
    V, lines = polygon(32, r=1.0)
    c = Shape(V, lines=lines)
    m = M.compare(c, c.with_vertices(1.5 * V))
    assert m["length_ratio"] == pytest.approx(1.5, rel=1e-13)
    assert m["enclosed_area_ratio"] == pytest.approx(2.25, rel=1e-13)
    assert m["area_ratio"] is None and m["volume_ratio"] is None and m["normal_error_deg"] is None
    assert m["hausdorff"] == pytest.approx(0.5, rel=1e-12) and m["rms_displacement"] == pytest.approx(0.5)
    assert m["roughness"] == pytest.approx(np.sin(np.pi / 32), rel=1e-12)
    # an open 3D curve: no enclosed area
    V3 = np.column_stack([np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)])
    o = Shape(V3, lines=[np.arange(10)])
    m = M.compare(o, o)
    assert m["enclosed_area_ratio"] is None and m["length_ratio"] == 1.0 and m["roughness"] == 0.0


def test_compare_polygon_mesh_ragged():
    faces = [np.array([0, 3, 2, 1]), np.array([4, 5, 6, 7]), np.array([0, 1, 5, 4]), np.array([1, 2, 6, 5]),
             np.array([2, 3, 7, 6]), np.array([3, 7]), np.array([3, 0, 4, 7])]
    faces = [f for f in faces if len(f) > 2]
    s = Shape(CUBE_V, faces)
    m = M.compare(s, s.with_vertices(2 * CUBE_V))
    assert m["volume_reference"] == pytest.approx(1.0, abs=1e-15)
    assert m["volume_ratio"] == pytest.approx(8.0, rel=1e-13) and m["area_ratio"] == pytest.approx(4.0)


def test_compare_dimension_mismatch_and_no_mutation():
    s = sphere_shape(1)
    with pytest.raises(ParameterError):
        M.compare(s, Shape(s.vertices[:, :2], s.faces))
    V0, F0 = s.vertices.copy(), s.faces.copy()
    M.compare(s, s.with_vertices(1.1 * s.vertices))
    assert np.array_equal(s.vertices, V0) and np.array_equal(s.faces, F0)


def test_compare_noisy_against_clean_orders_of_magnitude():
    V, F = icosphere(3)
    W = noisy(V, F, 0.2, seed=4)
    m = M.compare(Shape(V, F), Shape(W, F))
    h = M.mean_edge_length(V, F)
    # sigma = 0.2 h along the normals: rms displacement about 0.2 h
    assert 0.17 < m["rms_displacement_rel"] < 0.23
    assert m["rms_displacement"] == pytest.approx(m["rms_displacement_rel"] * h, rel=1e-14)
    assert m["hausdorff"] <= m["max_displacement"] + 1e-15  # each vertex is within its displacement
    # a vertex is no nearer its own old position than the reference surface: Ev x L <= weighted rms
    A = lumped_mass(W, F)
    disp2 = np.sum((W - V) ** 2, axis=1)
    assert m["ev"] * M.bbox_diagonal(V) <= np.sqrt(np.sum(A * disp2) / A.sum())
    assert m["roughness"] > m["roughness_reference"]


@settings(max_examples=15, deadline=None)
@given(st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi),
       st.lists(st.floats(-5, 5), min_size=3, max_size=3), st.floats(0.2, 5))
def test_compare_invariant_under_similarity(a, b, t, s):
    V, F = icosphere(1)
    W = noisy(V, F, 0.3, seed=1)
    Ra = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    Rb = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    R = Ra @ Rb

    def move(X):
        return s * X @ R.T + t

    m0 = M.compare(Shape(V, F), Shape(W, F), samples=3000)
    m1 = M.compare(Shape(move(V), F), Shape(move(W), F), samples=3000)
    for k in ("volume_ratio", "area_ratio", "radius_ratio", "normal_error_deg", "rms_displacement_rel",
              "roughness", "roughness_reference"):
        assert m1[k] == pytest.approx(m0[k], rel=1e-9), k
    for k in ("hausdorff", "mean_surface_distance", "max_displacement"):
        assert m1[k] == pytest.approx(s * m0[k], rel=1e-9), k
    # ev is over the axis-aligned box's diagonal, which a rotation changes: compare ev x diagonal
    assert m1["ev"] * M.bbox_diagonal(move(V)) == pytest.approx(s * m0["ev"] * M.bbox_diagonal(V), rel=1e-9)


# --- real meshes (skipped in a fresh clone; the same behaviour is covered above on generated shapes) ---


def test_real_meshes_against_trimesh_and_provenance():
    from conftest import shared_mesh

    from smoothcli.io import read_shape

    bunny = shared_mesh("bunny_small.off")
    s = read_shape(bunny)
    t = trimesh.load(bunny, process=False)
    assert t.is_watertight
    assert M.volume(s.vertices, s.faces) == pytest.approx(t.volume, rel=1e-12)
    assert M.area(s.vertices, s.faces) == pytest.approx(t.area, rel=1e-12)
    # the Fandisk pair shares vertex order and faces; PROVENANCE measured rms 0.298 x mean edge length
    clean = read_shape(shared_mesh("fandisk_gd_clean.obj"))
    noisy_ = read_shape(shared_mesh("fandisk_gd_noisy0.3.obj"))
    m = M.compare(clean, noisy_, samples=20000)
    assert m["rms_displacement_rel"] == pytest.approx(0.298, abs=5e-4)
    assert m["hausdorff"] <= m["max_displacement"] + 1e-12 and m["ev"] > 0 and m["normal_error_deg"] > 5
    assert m["roughness"] > 2 * m["roughness_reference"]
    # Suzanne: mixed quads and triangles, open (4 boundary loops): no volume, identical -> exact
    suz = read_shape(shared_mesh("suzanne.obj"))
    m = M.compare(suz, suz, samples=5000)
    assert m["volume_ratio"] is None and m["area_ratio"] == 1.0 and m["normal_error_deg"] == 0.0
    assert m["rms_displacement"] == 0.0 and m["hausdorff"] < 1e-12
    # open 3D polylines in metres
    gps = read_shape(shared_mesh("korita-zbevnica_polyline.obj"))
    m = M.compare(gps, gps.with_vertices(gps.vertices * 2.0), samples=5000)
    assert m["length_ratio"] == pytest.approx(2.0, rel=1e-13) and m["enclosed_area_ratio"] is None


# --- scale invariance, the normal figures, computing only what is asked -------------------------


SCALE_FREE = ("volume_ratio", "area_ratio", "radius_ratio", "bbox_diagonal_ratio", "mean_displacement_rel",
              "rms_displacement_rel", "max_displacement_rel", "normal_error_deg", "normal_error_rms_deg",
              "flipped_faces", "ev", "hausdorff_relative", "roughness", "roughness_reference")
LENGTHS = ("centroid_shift", "mean_displacement", "rms_displacement", "max_displacement", "hausdorff",
           "mean_surface_distance")


@pytest.mark.parametrize("scale", [1e-150, 1e-40, 1e40, 1e150])
def test_every_figure_is_scale_invariant_where_its_definition_is(scale):
    V, F = icosphere(3)
    W = noisy(V, F, 0.3, seed=4) + [0.01, 0.02, 0.0]
    base = M.compare(Shape(V, F), Shape(W, F), samples=2000)
    got = M.compare(Shape(V * scale, F), Shape(W * scale, F), samples=2000)
    assert base["normal_error_deg"] > 10  # a real error, not the 0 that underflow used to give
    for k in SCALE_FREE:
        assert got[k] == pytest.approx(base[k], rel=1e-9, abs=1e-12), k
    for k in LENGTHS:
        assert got[k] / scale == pytest.approx(base[k], rel=1e-9), k
    if abs(np.log10(scale)) * 3 < 300:  # the volume is representable
        assert got["volume_reference"] / scale / scale / scale == pytest.approx(base["volume_reference"], rel=1e-9)


def test_normal_rms_and_flipped_faces():
    V, F = icosphere(3)
    G = F.copy()
    G[[5, 90, 700]] = G[[5, 90, 700], ::-1]
    m = M.compare(Shape(V, F), Shape(V, G))
    n = len(F)
    assert m["flipped_faces"] == 3 and isinstance(m["flipped_faces"], int)
    assert m["normal_error_rms_deg"] == pytest.approx(np.sqrt(3 * 180.0 ** 2 / n), rel=1e-12)
    assert m["normal_error_deg"] == pytest.approx(3 * 180.0 / n, rel=1e-12)
    # a face turned by less than 90 degrees is no fold-over; one by more is
    V2 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    F2 = np.array([[0, 1, 2], [1, 3, 2]])
    for z, flips in ((0.9, 0), (-0.5, 0), (1e9, 0)):
        W2 = V2.copy()
        W2[3, 2] = z
        assert M.normal_errors(V2, F2, W2)["flipped_faces"] == flips
    W2 = V2.copy()
    W2[3] = [-1, -1, 0]  # the second face folds over the first: normal reversed
    e = M.normal_errors(V2, F2, W2)
    assert e["flipped_faces"] == 1 and e["normal_error_deg"] == pytest.approx(90.0)
    assert M.normal_errors(V2, F2, V2, F2[:1]) == dict.fromkeys(("normal_error_deg", "normal_error_rms_deg",
                                                                  "flipped_faces"))


def test_compare_computes_only_what_the_keys_need(monkeypatch):
    V, F = icosphere(2)
    ref, cand = Shape(V, F), Shape(1.1 * V, F)
    full = M.compare(ref, cand, samples=2000)

    class NoIndex:
        def __init__(self, *a, **k):
            raise AssertionError("a distance search for a figure that needs none")

    monkeypatch.setattr(M, "ShapeIndex", NoIndex)
    cheap = [k for k in M.KEYS if k not in M.DISTANCE_KEYS]
    m = M.compare(ref, cand, keys=cheap)
    assert list(m) == cheap and all(m[k] == full[k] for k in cheap)
    monkeypatch.undo()
    m = M.compare(ref, cand, keys=["ev", "volume_ratio"])
    assert list(m) == ["ev", "volume_ratio"] and m["ev"] == full["ev"]
    m = M.compare(ref, cand, keys=["mean_surface_distance"], samples=2000)
    assert m == {"mean_surface_distance": full["mean_surface_distance"]}
    with pytest.raises(ParameterError, match="bogus"):
        M.compare(ref, cand, keys=["bogus"])


def test_roughness_without_scipy_equals_the_sparse_form():
    import scipy.sparse as sp

    from smoothcli.mesh.cells import as_cells

    V, F = icosphere(3)
    W = noisy(V, F, 0.3, seed=1)
    c = as_cells(F, len(W))
    e = c.edges()
    A = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]]))).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    lap = (A @ W) / deg[:, None] - W
    h = np.linalg.norm(W[e[:, 1]] - W[e[:, 0]], axis=1).mean()
    assert M.roughness(W, F) == pytest.approx(np.linalg.norm(lap, axis=1).mean() / h, rel=1e-12)


def test_heatmap_distances_and_colours():
    from smoothcli.analysis.heatmap import YLORRD, colormap, heatmap_shape

    V, F = icosphere(3)
    W = noisy(V, F, 0.3, seed=3)
    shape, d = heatmap_shape(Shape(V, F), Shape(W, F))
    T = V[F]
    want = M.point_triangle_distance(W[:, None], T[None, :, 0], T[None, :, 1], T[None, :, 2]).min(axis=1)
    assert np.max(np.abs(d - want)) < 1e-13
    assert shape.vertex_data["distance"].dtype == np.float64 and np.array_equal(shape.vertex_data["quality"], d)
    rgb = shape.vertex_data["color"]
    assert rgb.dtype == np.uint8 and rgb.shape == (len(W), 3)
    assert rgb[np.argmax(d)].tolist() == [128, 0, 38] and np.array_equal(rgb, colormap(d, d.max()))
    # the stops themselves, and the clipping at both ends
    assert np.array_equal(colormap(np.linspace(0, 1, 9), 1.0), YLORRD.astype(np.uint8))
    assert colormap([-1.0, 2.0, np.nan], 1.0).tolist() == [[255, 255, 204], [128, 0, 38], [255, 255, 204]]
    assert np.array_equal(shape.vertices, W) and shape.faces is not None


def test_heatmap_colours_are_matplotlibs_ylorrd():
    # the PLY heat maps and the pictures share one colour map: ColorBrewer's YlOrRd, as matplotlib has it
    matplotlib = pytest.importorskip("matplotlib", reason="matplotlib (the plot extra) is the reference")
    from smoothcli.analysis.heatmap import colormap

    lut = matplotlib.colormaps["YlOrRd"].resampled(256)  # entry i is the map at i / 255
    want = np.rint(lut(np.arange(256))[:, :3] * 255)
    assert np.abs(colormap(np.arange(256) / 255, 1.0).astype(int) - want).max() <= 1


def test_row_norms_and_means_are_numpys_to_the_bit():
    # compare() takes these shortcuts past numpy's argument checks, on every pair it measures
    rng = np.random.default_rng(11)
    for x in (rng.normal(size=(1000, 3)), rng.normal(size=(999, 2)) * 1e-150, np.abs(rng.normal(size=(7, 3))) * 1e150):
        assert np.array_equal(row_norms(x), np.linalg.norm(x, axis=1))
        d = np.linalg.norm(x, axis=1)
        assert M._avg(d) == float(d.mean()) and M._avg(d * d) == float(np.mean(d * d))
        assert np.array_equal(M._centroid(x), x.mean(axis=0))
    V = rng.normal(size=(500, 3))
    T = rng.integers(0, 500, size=(900, 3))
    assert all(np.array_equal(a, V[T[:, k]]) and a.flags.c_contiguous for k, a in enumerate(M._corners(V, T)))
    z = rng.normal(size=(900, 3))
    z[rng.random((900, 3)) < 0.6] = 0.0  # rows with zeros in every pattern, some all zero
    z[5] = [0.0, -0.0, np.nan]
    assert np.array_equal(M._nonzero_rows(z), np.any(z != 0, axis=1)) and not M._nonzero_rows(z).all()


def test_compare_near_the_largest_float():
    # a half-extent over 2^1023 takes the scale 2^1023 (2^1024 is no float64): the figures still hold
    V, F = icosphere(2)
    ref = Shape(V * 1.7e308, F)
    m = M.compare(ref, ref.with_vertices(V * 1.6e308), keys=["volume_ratio", "radius_ratio", "normal_error_deg"])
    assert m["volume_ratio"] == pytest.approx((1.6 / 1.7) ** 3, rel=1e-12)
    assert m["radius_ratio"] == pytest.approx(1.6 / 1.7, rel=1e-12) and m["normal_error_deg"] < 1e-9
