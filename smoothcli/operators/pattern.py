"""The edge pattern every operator is built on: one CSR row per vertex, one entry per edge."""
from __future__ import annotations

import numpy as np

from smoothcli.backend import build
from smoothcli.mesh.cells import Cells, as_cells


def edge_pattern(cells, n_vertices=None, backend=None):
    """Symmetric CSR structure of every edge (face sides and curve segments), with the faces on each.

    Parameters
    ----------
    cells : Cells, or anything :func:`smoothcli.mesh.cells.as_cells` accepts
        Polygons (any arity, cyclic sides; degenerate sides (i, i) are skipped) and curve segments.
    n_vertices : int
        Number of rows, needed unless ``cells`` is a :class:`Cells`; vertices on no edge get empty rows.
    backend : {'numba', 'scipy', None}
        None: numba when worth loading (:func:`smoothcli.backend.choose_backend` for a build), 'scipy':
        numpy only. Both give identical arrays.

    Returns
    -------
    indptr : (n + 1,) int32
    indices : (nnz,) int32, each row's columns ascending, both directions of every edge
    face_count : (nnz,) int32, the number of faces that use that edge (1 on a boundary edge, 0 on an
        edge that is only a curve segment)

    Built by :func:`smoothcli.backend.build.pattern_arrays` (a counting sort compiled with numba, or one
    sort of packed keys in numpy), with no Python loop and no sparse duplicate summing.

    Examples
    --------
    >>> indptr, indices, count = edge_pattern(np.array([[0, 1, 2], [0, 2, 3]]), 4)
    >>> indptr.tolist(), indices.tolist()
    ([0, 3, 5, 8, 10], [1, 2, 3, 0, 2, 0, 1, 3, 0, 2])
    >>> count.tolist()  # the diagonal 0-2 is shared by both triangles
    [1, 2, 1, 1, 1, 2, 1, 1, 1, 1]
    """
    if not isinstance(cells, Cells):
        if n_vertices is None:
            raise ValueError("edge_pattern needs n_vertices unless cells is a Cells")
        cells = as_cells(cells, n_vertices)
    return build.pattern_arrays(cells.polygons, cells.segments if cells.has_segments else None,
                                cells.n_vertices, backend=backend)


def entry_rows(indptr):
    """The row of every entry of a CSR pattern, (nnz,) int32."""
    return np.repeat(np.arange(len(indptr) - 1, dtype=np.int32), np.diff(indptr))
