import numpy as np
import pytest
from conftest import CUBE_V, grid, torus

from smoothcli.errors import ParameterError
from smoothcli.mesh.cells import as_cells
from smoothcli.mesh.geometry import (
    measure,
    signed_volume,
    surface_area,
)

CUBE_QUADS = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


def test_cube_quads_edges_volume_area():
    c = as_cells(CUBE_QUADS, 8)
    assert len(c.edges()) == 12
    assert len(c.triangles()) == 12
    assert c.is_closed() and len(c.boundary_edges()) == 0
    assert signed_volume(CUBE_V, c.triangles()) == pytest.approx(1.0, abs=1e-15)
    assert surface_area(CUBE_V, c.triangles()) == pytest.approx(6.0, abs=1e-15)
    assert measure(CUBE_V, CUBE_QUADS) == ("volume", pytest.approx(1.0, abs=1e-15))


def test_torus_closed_genus_one():
    V, F = torus(32, 12)
    c = as_cells(F, len(V))
    e = len(c.edges())
    assert len(V) - e + len(F) == 0  # Euler characteristic of a torus
    assert c.is_closed()


def test_grid_boundary_and_mixed_cells():
    V, F = grid(5)
    c = as_cells(F, len(V))
    assert len(c.boundary_edges()) == 16
    assert measure(V, F) == ("area", pytest.approx(1.0, abs=1e-14))
    mixed = as_cells([[0, 1, 2], [0, 2, 3, 4], [4, 5]], 6)
    assert [p.shape for p in mixed.polygons] == [(1, 3), (1, 4)]
    assert mixed.segments.tolist() == [[4, 5]]
    assert mixed.curve_endpoints().tolist() == [5]


def test_nonmanifold_edge_counted():
    c = as_cells(np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]]), 5)
    assert c.nonmanifold_edges().tolist() == [[0, 1]]


def test_bad_indices_raise():
    with pytest.raises(ParameterError, match="out of range"):
        as_cells(np.array([[0, 1, 5]]), 3)
    with pytest.raises(ParameterError, match="out of range"):
        as_cells(np.array([[0, -1, 2]]), 3)


def test_face_edges_are_np_uniques_edges_and_counts():
    # the keys' run lengths and their split (without numpy's int64 %, several times slower) must be
    # exactly np.unique's sorted pairs and counts, on a mesh with repeated sides and one big index
    rng = np.random.default_rng(3)
    n = 3_000_000_000  # keys i * n + j beyond 2^62: the split must stay exact in int64
    faces = rng.integers(0, 40, size=(300, 3))
    faces[:5] += n - 41
    faces = np.concatenate([faces, faces[:20, ::-1]])  # every side of these twice, either direction
    c = as_cells(faces, n)
    sides = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    sides = np.sort(sides[sides[:, 0] != sides[:, 1]], axis=1)
    want, counts = np.unique(sides, axis=0, return_counts=True)
    edges, got = c.face_edges()
    assert np.array_equal(edges, want) and np.array_equal(got, counts) and edges.dtype == np.int64
    assert np.array_equal(c.edges(), want)
