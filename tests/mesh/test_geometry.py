"""smoothcli.mesh.geometry: closed-form areas, volumes, lengths, normals and the one degenerate test."""
import numpy as np
import pytest
from conftest import CUBE_V, icosphere

from smoothcli.mesh.cells import polyline_segments
from smoothcli.mesh.geometry import (
    curve_length,
    degenerate,
    face_area_vectors,
    face_normals,
    lumped_mass,
    mean_edge_length,
    measure,
    signed_volume,
    surface_area,
    vertex_normals,
)


def test_icosphere_volume_between_inscribed_bounds():
    V, F = icosphere(3)
    vol = signed_volume(V, F)
    # an inscribed polyhedron: below the sphere, above the sphere of its smallest face-plane distance
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    r_in = np.min(np.abs(np.einsum("ij,ij->i", n / np.linalg.norm(n, axis=1, keepdims=True), V[F[:, 0]])))
    assert 4 / 3 * np.pi * r_in**3 < vol < 4 / 3 * np.pi


def test_polyline_measures_any_dimension():
    t = np.linspace(0, 1, 11)
    V = np.stack([t, 2 * t, 0 * t, t, 0 * t], 1)  # 5D straight line of length sqrt(6)
    seg = polyline_segments(11)
    assert curve_length(V, seg) == pytest.approx(np.sqrt(6), rel=1e-14)
    assert mean_edge_length(V, seg) == pytest.approx(np.sqrt(6) / 10, rel=1e-14)
    assert measure(V, seg)[0] == "length"
    assert polyline_segments(4, closed=True)[-1].tolist() == [3, 0]


def test_normals_point_outward_on_sphere():
    V, F = icosphere(2)
    vn = vertex_normals(V, F)
    assert np.allclose(np.einsum("ij,ij->i", vn, V), 1.0, atol=1e-2)
    # area-weighted: the normalised sum of the incident faces' cross products (via an incidence matrix)
    incidence = np.zeros((len(V), len(F)))
    incidence[F.ravel(), np.repeat(np.arange(len(F)), 3)] = 1
    want = incidence @ np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    np.testing.assert_allclose(vn, want / np.linalg.norm(want, axis=1, keepdims=True), atol=1e-14)
    fn = face_normals(V, F)
    assert np.all(np.einsum("ij,ij->i", fn, V[F].mean(1)) > 0)
    assert np.allclose(np.linalg.norm(fn, axis=1), 1.0)


def test_degenerate_is_relative_to_the_triangle_size():
    # the same sliver at any scale: one definition, independent of units; NaN areas count as degenerate
    for s in (1e-100, 1.0, 1e100):
        assert degenerate(np.array([1e-13 * s * s, 1.0 * s * s]), np.array([3.0 * s * s] * 2)).tolist() == [True, False]
    assert degenerate(np.array([np.nan]), np.array([1.0])).tolist() == [True]


def test_polygon_normals_weight_each_corner_by_the_face_area():
    # a unit square and a 2 x 1 rectangle folded along x = 1: each corner gets its faces' area vectors
    V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, 0, -2], [1, 1, -2]])
    F = [np.array([0, 1, 2, 3]), np.array([1, 4, 5, 2])]
    fv = face_area_vectors(V, F)
    assert fv.tolist() == [[0.0, 0.0, 2.0], [4.0, 0.0, 0.0]]
    vn = vertex_normals(V, F)
    np.testing.assert_allclose(vn[1], np.array([4.0, 0, 2]) / np.sqrt(20), atol=1e-15)
    np.testing.assert_allclose(vn[0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(face_normals(V, F), [[0, 0, 1], [1, 0, 0]], atol=1e-15)


def test_lumped_mass_sums_to_area_and_measure_of_cube():
    V, F = icosphere(2)
    assert lumped_mass(V, F).sum() == pytest.approx(surface_area(V, F), rel=1e-13)
    quads = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    assert measure(CUBE_V, quads) == ("volume", pytest.approx(1.0, abs=1e-15))
    assert mean_edge_length(CUBE_V, None) is None


def test_unit_scale_is_one_definition_of_the_power_of_two_scale():
    from smoothcli.analysis import distance, metrics
    from smoothcli.mesh import geometry

    assert distance.unit_scale is geometry.unit_scale is metrics.unit_scale
    V = np.array([[3.0, -7.5, 1.0], [-1.0, 0.5, 2.0]])  # largest half-extent 4: the next power of two is 8
    for e in (-1000, -120, 0, 120, 1000):
        W = V * 2.0 ** e
        assert geometry.unit_scale(W) == 2.0 ** (3 + e)
        # scale_exponent scales by the largest magnitude (7.5 -> 2^3) and only beyond 2^±100 unless always
        assert geometry.scale_exponent(W, always=True) == 3 + e
        assert geometry.scale_exponent(W) == (3 + e if abs(e) > 100 else 0)


def test_column_shortcuts_are_numpys_operations_to_the_bit():
    # row_norms, unit_rows, bbox_diagonal and unit_scale run a column at a time (numpy's loops over
    # three values per row are slower); they must give what numpy's row-wise forms give, bit for bit
    from smoothcli.mesh import geometry

    rng = np.random.default_rng(5)
    wide = rng.normal(size=(4000, 3)) * np.exp(rng.normal(size=(4000, 3)) * 20)  # magnitudes over 1e+-26
    spread = rng.normal(size=(300, 12)) * np.exp(rng.normal(size=(300, 12)) * 20)
    cases = (wide, wide[:1], rng.normal(size=(999, 2)) * 1e-150, rng.normal(size=(50, 5)), np.zeros((3, 3)),
             spread[:, :7], spread[:, :8], spread, np.asfortranarray(wide), wide[::3, ::-1])
    for x in cases:  # from 8 columns on numpy adds a row pairwise: row_norms must follow
        assert np.array_equal(geometry.row_norms(x), np.linalg.norm(x, axis=1))
        assert np.array_equal(geometry.row_norms(x), np.sqrt(np.add.reduce(x * x, axis=1)))
        length = np.sqrt((x * x).sum(axis=1))
        want = np.where(length[:, None] > 0, x / np.where(length > 0, length, 1.0)[:, None], 0.0)
        assert np.array_equal(geometry.unit_rows(x), want)
        assert geometry.bbox_diagonal(x) == float(np.linalg.norm(x.max(axis=0) - x.min(axis=0)))
        half = x.max(axis=0) / 2.0 - x.min(axis=0) / 2.0
        assert geometry.unit_scale(x) == 2.0 ** geometry.scale_exponent(half, always=True)
    assert geometry.row_norms(np.zeros((4, 0))).tolist() == [0.0] * 4
    assert geometry.row_norms(np.array([[3, 4]])).tolist() == [5.0]  # integers too, as numpy's norm
    with pytest.raises(ValueError):  # no coordinates: numpy's error, as before
        geometry.bbox_diagonal(np.zeros((0, 0)))
    for bad in (np.nan, np.inf, -np.inf):  # not finite anywhere: the scale is 1
        x = wide.copy()
        x[17, 1] = bad
        assert geometry.unit_scale(x) == 1.0
    assert geometry.unit_scale(np.zeros((0, 3))) == 1.0 and geometry.unit_scale(np.ones((5, 3))) == 1.0
    huge = np.array([[-1.7e308, 0.0], [1.7e308, 1.0]])  # half-extent 1.7e308 > 2^1023: 2^1024 is no float
    assert geometry.unit_scale(huge) == 2.0 ** 1023
    assert np.abs(huge / geometry.unit_scale(huge)).max() < 4
