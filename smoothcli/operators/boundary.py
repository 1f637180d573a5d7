"""Boundary rules and pins: which vertices stay, and which rows follow the boundary curve.

``free`` boundary vertices average all their neighbours (trimesh, Open3D); ``fixed`` they do not move;
``curve`` they are smoothed along the boundary curve only, with the 1D form of the weights (VTK,
MeshLab). Open curve end points stay put under ``curve`` and ``fixed`` and move under ``free``. Pinned
vertices never move.
"""
from __future__ import annotations

import numpy as np

from smoothcli.errors import ParameterError

BOUNDARIES = ("curve", "fixed", "free")


def pinned_mask(pinned, n):
    """Boolean mask from pinned vertex indices, checking their range.

    Examples
    --------
    >>> pinned_mask([1, 3], 4).tolist()
    [False, True, False, True]
    """
    mask = np.zeros(n, dtype=bool)
    if pinned is None:
        return mask
    idx = np.asarray(pinned).ravel()
    if idx.size == 0:
        return mask
    if not np.issubdtype(idx.dtype, np.integer):
        raise ParameterError("pinned vertex indices must be integers")
    if idx.min() < 0 or idx.max() >= n:
        bad = idx.min() if idx.min() < 0 else idx.max()
        raise ParameterError(f"pinned vertex index {bad} is out of range (valid 0..{n - 1})")
    mask[idx] = True
    return mask


def stay_and_boundary(c, boundary, pinned, indptr, face_count):
    """Vertices that stay (pins, curve end points, a fixed boundary), the boundary rows that follow the
    boundary curve, and which pattern entries are boundary sides (None under ``free``).

    ``c`` is the :class:`~smoothcli.mesh.cells.Cells`, ``(indptr, face_count)`` its edge pattern."""
    n = c.n_vertices
    stay = pinned_mask(pinned, n)
    curve_rows = np.zeros(n, dtype=bool)
    side = None
    if boundary != "free":
        stay[c.curve_endpoints()] = True
        if c.has_faces:
            side = face_count == 1  # a side used by one face: a boundary edge
            on_boundary = np.zeros(n, dtype=bool)
            # rows of the boundary entries only (few: a closed mesh has none)
            on_boundary[np.searchsorted(indptr, np.flatnonzero(side), side="right") - 1] = True
            if boundary == "fixed":
                stay |= on_boundary
            else:
                curve_rows = on_boundary & ~stay
    return stay, curve_rows, side
