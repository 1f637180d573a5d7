"""smoothcli.mesh.shape: the connectivity a shape shares with its copies."""
import numpy as np

from smoothcli.mesh.shape import Shape


def test_a_shape_builds_its_connectivity_once_for_its_copies_and_again_when_its_faces_change():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    s = Shape(V, F)
    c = s.connectivity()
    assert c.is_closed() and s.with_vertices(2 * V).connectivity() is c  # a copy shares it
    s.faces = F[:3]  # replaced: rebuilt, and the copy made before keeps the old one
    assert s.connectivity() is not c and not s.connectivity().is_closed()
    assert s.connectivity().n_vertices == 4
