"""smoothcli.analysis.info.describe: counts, topology and measures against closed forms and trimesh."""
import glob
import json
import os

import numpy as np
import pytest
import trimesh
from conftest import SHARED_MESHES

from smoothcli.analysis.info import describe
from smoothcli.mesh.shape import Shape
from smoothcli.samples import ellipse, helix, hemisphere, icosphere, torus_grid

SHARED = os.path.abspath(SHARED_MESHES)
CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
CUBE_Q = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])


def trimesh_positions_only(path):
    """Load through trimesh without materials or UV seams, as smoothcli reads positions.

    trimesh.load splits OBJ vertices at UV seams and copies texture materials, which needs Pillow
    (not installed by smoothcli's extras); load_obj with maintain_order keeps the file's vertices.
    """
    if not path.endswith(".obj"):
        return trimesh.load(path, process=False, force="mesh")
    with open(path, "rb") as f:
        loaded = trimesh.exchange.obj.load_obj(f, skip_materials=True, maintain_order=True)
    geometry = loaded.get("geometry", {"all": loaded})  # a single unnamed object comes back flat
    parts = [trimesh.Trimesh(g["vertices"], g.get("faces"), process=False) for g in geometry.values()]
    return parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)


def unit_cube():
    b = trimesh.creation.box()
    return b.vertices + 0.5, np.asarray(b.faces)


def test_unit_cube():
    V, F = unit_cube()
    d = describe(Shape(V, F))
    assert d["kind"] == "triangle mesh" and d["dimension"] == 3
    assert (d["vertices"], d["faces"], d["edges"]) == (8, 12, 18)
    assert d["components"] == 1 and d["boundary_loops"] == 0 and d["boundary_edges"] == 0
    assert d["watertight"] is True and d["consistently_oriented"] is True
    assert d["non_manifold_edges"] == 0 and d["degenerate_faces"] == 0 and d["unreferenced_vertices"] == 0
    assert d["volume"] == pytest.approx(1.0, abs=1e-15)
    assert d["area"] == pytest.approx(6.0, abs=1e-14)
    assert d["length"] is None
    assert d["bounding_box"] == {"min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]}
    assert d["mean_edge_length"] == pytest.approx((12 + 6 * np.sqrt(2)) / 18, rel=1e-15)
    assert d["curves"] == 0 and d["closed_curves"] == 0
    json.dumps(d, allow_nan=False)  # plain JSON


def test_quad_cube_and_inverted_winding():
    d = describe(Shape(CUBE_V, CUBE_Q))
    assert d["kind"] == "polygon mesh"
    assert (d["faces"], d["edges"], d["watertight"]) == (6, 12, True)
    assert d["volume"] == pytest.approx(1.0, abs=1e-15) and d["area"] == pytest.approx(6.0, abs=1e-15)
    inverted = describe(Shape(CUBE_V, CUBE_Q[:, ::-1].copy()))
    assert inverted["volume"] == pytest.approx(-1.0, abs=1e-15)  # signed, as trimesh reports it


def test_icosphere_volume_and_area_equal_trimesh():
    m = trimesh.creation.icosphere(subdivisions=4)
    d = describe(Shape(m.vertices, m.faces))
    assert d["volume"] == pytest.approx(m.volume, rel=1e-12)
    assert d["area"] == pytest.approx(m.area, rel=1e-12)
    assert d["edges"] == len(m.edges_unique) and d["mean_edge_length"] == pytest.approx(
        m.edges_unique_length.mean(), rel=1e-12)
    assert d["watertight"] == m.is_watertight is True
    # Euler characteristic of a sphere: V - E + F = 2
    assert d["vertices"] - d["edges"] + d["faces"] == 2


def test_hemisphere_one_loop_no_volume():
    V, F = hemisphere(4)
    d = describe(Shape(V, F))
    assert d["boundary_loops"] == 1 and d["boundary_edges"] == 64  # the equator, 4 * 2^4 sides
    assert d["volume"] is None and d["watertight"] is False
    m = trimesh.Trimesh(V, F, process=False)
    assert d["area"] == pytest.approx(m.area, rel=1e-12) and d["area"] < 2 * np.pi
    assert d["vertices"] - d["edges"] + d["faces"] == 1  # a disk


def test_cube_without_two_opposite_faces_has_two_loops():
    V, F = unit_cube()
    m = trimesh.Trimesh(V, F, process=False)
    keep = np.abs(m.face_normals[:, 2]) < 0.5  # drop top and bottom (4 triangles)
    d = describe(Shape(V, F[keep]))
    assert (d["faces"], d["boundary_loops"], d["boundary_edges"]) == (8, 2, 8)
    assert d["volume"] is None and d["area"] == pytest.approx(4.0, abs=1e-15)
    assert d["components"] == 1


def test_loops_touching_at_a_vertex_are_two():
    # two squares of triangles sharing only vertex 0: their rims meet there, but are two loops
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 0, 0], [-1, -1, 0], [0, -1, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 4, 5], [0, 5, 6]])
    d = describe(Shape(V, F))
    assert (d["boundary_loops"], d["boundary_edges"], d["components"]) == (2, 8, 1)
    # an annulus (one strip of quads around a hole) has two rims
    ring = torus_grid(np.linspace(0, 2 * np.pi, 12, endpoint=False), 4, quads=True)
    V2, Q2 = ring
    strip = Q2.reshape(12, 4, 4)[:, :2].reshape(-1, 4)  # two of the four v-bands: a tube with two rims
    assert describe(Shape(V2, strip))["boundary_loops"] == 2


def test_open_curve_length_and_counts():
    P, line = helix(101, turns=2.0, radius=1.0, rise=0.5)
    d = describe(Shape(P, lines=[line]))
    dt = 2 * np.pi * 2.0 / 100
    chord = np.sqrt(2 - 2 * np.cos(dt) + (0.5 * dt / (2 * np.pi)) ** 2)
    assert d["length"] == pytest.approx(100 * chord, rel=1e-12)
    assert d["kind"] == "curve" and (d["curves"], d["closed_curves"]) == (1, 0)
    assert (d["edges"], d["faces"], d["components"]) == (100, 0, 1)
    assert d["area"] is None and d["volume"] is None and d["watertight"] is False
    assert d["mean_edge_length"] == pytest.approx(chord, rel=1e-12)
    zigzag = describe(Shape(np.array([[0.0, 0], [3, 4], [6, 0]]), lines=[np.array([0, 1, 2])]))
    assert zigzag["length"] == 10.0 and zigzag["dimension"] == 2


def test_closed_2d_curves():
    P, line = ellipse(64)
    Q = P + 5.0
    d = describe(Shape(np.concatenate([P, Q]), lines=[line, line + 64]))
    assert (d["curves"], d["closed_curves"], d["components"], d["edges"]) == (2, 2, 2, 128)
    assert d["bounding_box"]["max"] == pytest.approx([6.0, 5.6], abs=1e-15)


def test_isolated_vertices_counted_not_components():
    V, F = icosphere(2)
    V2 = np.concatenate([V, [[3.0, 0, 0], [4.0, 0, 0], [5.0, 0, 0]]])
    d = describe(Shape(V2, F))
    assert d["unreferenced_vertices"] == 3 and d["components"] == 1 and d["vertices"] == len(V) + 3
    assert d["watertight"] is True
    assert d["volume"] == pytest.approx(describe(Shape(V, F))["volume"], rel=1e-15)


def test_two_components_volume_adds():
    V, F = icosphere(1)
    V2 = np.concatenate([V, 0.5 * V + 3.0])
    F2 = np.concatenate([F, F + len(V)])
    d, d1 = describe(Shape(V2, F2)), describe(Shape(V, F))
    assert d["components"] == 2
    assert d["volume"] == pytest.approx(1.125 * d1["volume"], rel=1e-12)


def test_non_manifold_edge():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]])
    d = describe(Shape(V, F))
    assert d["non_manifold_edges"] == 1 and d["boundary_edges"] == 6 and d["edges"] == 7
    assert d["watertight"] is False and d["volume"] is None


def test_degenerate_faces_relative_tolerance():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [3, 0, 0], [0, 0, 1e-3]], float)
    F = np.array([[0, 1, 2], [0, 1, 3], [0, 4, 4], [0, 1, 5]])  # collinear, repeated corner, thin but fine
    for scale in (1.0, 1e-8, 1e8):
        d = describe(Shape(V * scale, F))
        assert d["degenerate_faces"] == 2, scale


def test_inconsistent_winding_is_reported():
    V, F = unit_cube()
    F2 = F.copy()
    F2[0] = F2[0, ::-1]
    d = describe(Shape(V, F2))
    assert d["consistently_oriented"] is False and d["watertight"] is True


def test_points():
    P = np.random.default_rng(0).random((20, 3))
    d = describe(Shape(P))
    assert d["kind"] == "points" and d["components"] == 0 and d["unreferenced_vertices"] == 20
    assert d["edges"] == 0 and d["mean_edge_length"] is None and d["consistently_oriented"] is None
    assert d["bounding_box"]["min"] == P.min(axis=0).tolist()


def test_2d_triangle_mesh_area():
    V = np.array([[0.0, 0], [2, 0], [0, 3], [2, 3]])
    d = describe(Shape(V, np.array([[0, 1, 2], [1, 3, 2]])))
    assert d["area"] == 6.0 and d["volume"] is None and d["dimension"] == 2 and d["boundary_loops"] == 1


def test_input_unchanged():
    V, F = icosphere(2)
    V0, F0 = V.copy(), F.copy()
    describe(Shape(V, F))
    assert np.array_equal(V, V0) and np.array_equal(F, F0)


@pytest.mark.skipif(not os.path.isdir(SHARED), reason="../shared/meshes is absent (a fresh clone has none)")
@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(SHARED, "*.o[bf][jf]")))
                         + sorted(glob.glob(os.path.join(SHARED, "*.stl"))))
def test_real_meshes_agree_with_trimesh(path):
    m = trimesh_positions_only(path)
    if not len(m.faces) or len(m.faces) > 300_000:
        pytest.skip("no faces (a polyline file), or a large mesh kept out of the quick suite")
    d = describe(Shape(np.asarray(m.vertices), np.asarray(m.faces)))
    assert d["watertight"] == m.is_watertight
    assert d["area"] == pytest.approx(m.area, rel=1e-9)
    if m.is_watertight:
        assert d["volume"] == pytest.approx(m.volume, rel=1e-9)
    used = np.unique(m.faces)
    comps = trimesh.graph.connected_components(m.edges, nodes=used)
    assert d["components"] == len(comps)
    assert d["unreferenced_vertices"] == len(m.vertices) - len(used)


def test_face_areas_in_blocks_give_the_same_figures(monkeypatch):
    """Face areas are measured in blocks of faces (a 20M-face mesh never holds every corner at once):
    blocks of 7 faces, which split triangles and quads mid-way, give exactly the figures of one block."""
    import smoothcli.analysis.info as info

    m = trimesh.creation.icosphere(subdivisions=2)
    V = m.vertices.copy()
    V[::5] *= 1.1
    F = m.faces.copy()
    F[3] = [F[3][0], F[3][0], F[3][1]]  # a degenerate face, so that the count is exercised
    quads = np.array([[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]])
    shape = Shape(V, [*F.tolist(), *quads.tolist()])
    whole = describe(shape)
    monkeypatch.setattr(info, "_FACE_BLOCK", 7)
    assert describe(shape) == whole
    assert whole["degenerate_faces"] >= 1 and whole["faces"] == len(F) + 3
