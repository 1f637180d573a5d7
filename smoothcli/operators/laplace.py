"""The raw cotangent Laplacian and the lumped mass matrix (libigl's conventions), unclamped."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from smoothcli.mesh.cells import as_cells
from smoothcli.mesh.geometry import lumped_mass
from smoothcli.operators.weights import cotangent_weights

if TYPE_CHECKING:  # scipy is imported by the functions that use it: small uniform jobs never do
    import scipy.sparse as sp


def cotangent_matrix(V, faces) -> sp.csr_matrix:
    """The raw cotangent Laplacian, libigl's convention: ``L_ij = (cot a + cot b) / 2``, ``L_ii = -sum``.

    Negative semi-definite on good meshes; no clamping (negative weights stay), degenerate triangles
    contribute 0. Polygons are fan-triangulated.

    Parameters
    ----------
    V : (n, d) float array
    faces : (m, k) int array or sequence of polygons

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> L = cotangent_matrix(V, np.array([[0, 1, 2]]))
    >>> bool(np.allclose(L @ np.ones(3), 0)), float(round(L[0, 0], 12))
    (True, -1.0)
    """
    import scipy.sparse as sp

    V = np.asarray(V, dtype=np.float64)
    n = len(V)
    cells = as_cells(faces, n)
    C = cotangent_weights(V, cells.triangles(), n)
    return (C - sp.diags(np.asarray(C.sum(axis=1)).ravel())).tocsr()


def mass_matrix(V, faces) -> sp.dia_matrix:
    """Lumped (barycentric) mass matrix: a third of the incident triangle areas on the diagonal.

    Examples
    --------
    >>> import numpy as np
    >>> M = mass_matrix(np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    >>> M.diagonal().round(6).tolist()
    [0.166667, 0.166667, 0.166667]
    """
    import scipy.sparse as sp

    return sp.diags(lumped_mass(V, faces))
