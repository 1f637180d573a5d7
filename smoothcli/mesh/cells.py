"""Connectivity of meshes and curves: cells, edges, boundaries, adjacency.

``cells`` everywhere in smoothcli is one of
- an ``(m, k)`` integer array: polygon faces when ``k >= 3``, curve segments when ``k == 2``;
- a sequence of index sequences (ragged): length 2 is a curve segment, length >= 3 a polygon face;
- a :class:`Cells` (already normalised).

Polygon faces are triangulated as fans ``(c0, ci, ci+1)`` wherever triangles are needed (cotangent
weights, area, volume, normals); that is exact for planar convex polygons and a documented choice for
the rest.
"""
from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from smoothcli.errors import ParameterError

if TYPE_CHECKING:  # scipy is imported where it is used: small uniform jobs never do
    import scipy.sparse as sp


def _split_keys(keys, n):
    """The ``(k, 2)`` pairs ``(key // n, key % n)`` of non-negative int64 keys ``i * n + j``; the
    remainder as ``key - (key // n) * n``: numpy's ``%`` on int64 is several times slower."""
    out = np.empty((len(keys), 2), dtype=np.int64)
    q = keys // n
    out[:, 0] = q
    np.subtract(keys, q * n, out=q)
    out[:, 1] = q
    return out


class Cells:
    """Normalised connectivity: polygons grouped by arity, plus curve segments.

    Parameters
    ----------
    polygons : list of (m_k, k) int64 arrays, k >= 3
    segments : (s, 2) int64 array
    n_vertices : int

    Examples
    --------
    >>> import numpy as np
    >>> c = as_cells(np.array([[0, 1, 2], [0, 2, 3]]), 4)
    >>> c.edges().tolist()
    [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    >>> c.boundary_edges().tolist()
    [[0, 1], [0, 3], [1, 2], [2, 3]]
    """

    def __init__(self, polygons, segments, n_vertices):
        self.polygons = [np.ascontiguousarray(p, dtype=np.int64) for p in polygons if len(p)]
        self.segments = np.ascontiguousarray(np.asarray(segments, dtype=np.int64).reshape(-1, 2))
        self.n_vertices = int(n_vertices)

    @property
    def n_faces(self) -> int:
        return sum(len(p) for p in self.polygons)

    @property
    def has_faces(self) -> bool:
        return self.n_faces > 0

    @property
    def has_segments(self) -> bool:
        return len(self.segments) > 0

    @cached_property
    def _triangles(self):
        parts = []
        for p in self.polygons:
            k = p.shape[1]
            if k == 3:  # already triangles: no copy
                parts.append(p)
                continue
            fan = np.stack([np.repeat(p[:, :1], k - 2, axis=1), p[:, 1:-1], p[:, 2:]], axis=2)
            parts.append(fan.reshape(-1, 3))
        if len(parts) == 1:
            return parts[0]
        return np.concatenate(parts) if parts else np.zeros((0, 3), dtype=np.int64)

    def triangles(self) -> np.ndarray:
        """Fan triangulation of every polygon, ``(t, 3)``; triangles pass through unchanged."""
        return self._triangles

    @cached_property
    def _face_edges(self):
        # Every polygon side as an undirected pair (i < j), one row per side, with multiplicity.
        # Built as one int64 key per side (lo * n + hi), with no (sides, 2) temporaries: at 20M
        # faces those cost several hundred bytes per vertex.
        n, parts = self.n_vertices, []
        for p in self.polygons:
            nxt = np.concatenate([p[:, 1:], p[:, :1]], axis=1)  # np.roll(p, -1, axis=1)
            lo = np.minimum(p, nxt).astype(np.int64)
            hi = np.maximum(p, nxt, out=nxt)
            keys = lo * n + hi
            parts.append(keys[lo != hi])  # a repeated corner is no edge
            del lo, hi, nxt, keys
        keys = parts[0] if len(parts) == 1 else np.concatenate(parts) if parts else np.zeros(0, np.int64)
        del parts
        if not len(keys):
            return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
        keys.sort()  # np.unique's sort and run lengths, without its overhead (keys is ours)
        first = np.empty(len(keys), dtype=bool)
        first[0] = True
        np.not_equal(keys[1:], keys[:-1], out=first[1:])
        start = np.flatnonzero(first)
        del first
        counts = np.empty(len(start), dtype=np.int64)
        np.subtract(start[1:], start[:-1], out=counts[:-1])
        counts[-1] = len(keys) - start[-1]
        uniq = keys[start]
        del keys, start
        return _split_keys(uniq, self.n_vertices), counts

    def face_edges(self):
        """Unique undirected face sides ``(e, 2)`` and how many faces use each."""
        return self._face_edges

    @cached_property
    def _edges(self):
        fe, _ = self._face_edges
        seg = np.sort(self.segments, axis=1)
        seg = seg[seg[:, 0] != seg[:, 1]]
        if not len(seg):
            return fe
        allp = np.concatenate([fe, seg])
        keys = np.unique(allp[:, 0] * self.n_vertices + allp[:, 1])
        return _split_keys(keys, self.n_vertices)

    def edges(self) -> np.ndarray:
        """Unique undirected edges ``(e, 2)`` with ``i < j``, sorted, of faces and segments."""
        return self._edges

    def boundary_edges(self) -> np.ndarray:
        """Face sides used by exactly one face (the holes' rims)."""
        fe, counts = self._face_edges
        return fe[counts == 1]

    def nonmanifold_edges(self) -> np.ndarray:
        """Face sides used by more than two faces."""
        fe, counts = self._face_edges
        return fe[counts > 2]

    def is_closed(self) -> bool:
        """True for a surface whose every side is shared by exactly two faces."""
        fe, counts = self._face_edges
        return bool(len(fe)) and bool(np.all(counts == 2))

    def segment_degree(self) -> np.ndarray:
        """How many distinct segment neighbours each vertex has."""
        seg = np.unique(np.sort(self.segments, axis=1), axis=0) if self.has_segments else self.segments
        seg = seg[seg[:, 0] != seg[:, 1]]
        return np.bincount(seg.ravel(), minlength=self.n_vertices)

    def curve_endpoints(self) -> np.ndarray:
        """Vertices at the open ends of curves (one segment neighbour, and in no face)."""
        if not self.has_segments:
            return np.zeros(0, dtype=np.int64)
        deg = self.segment_degree()
        ends = deg == 1
        if self.has_faces:
            ends &= ~self.referenced_by_faces()
        return np.flatnonzero(ends)

    def referenced_by_faces(self) -> np.ndarray:
        mask = np.zeros(self.n_vertices, dtype=bool)
        for p in self.polygons:
            mask[p.ravel()] = True
        return mask

    def referenced(self) -> np.ndarray:
        """Boolean mask of the vertices that some face or segment uses."""
        mask = self.referenced_by_faces()
        mask[self.segments.ravel()] = True
        return mask

    def adjacency(self) -> sp.csr_matrix:
        """Symmetric 0/1 vertex adjacency of all edges, CSR."""
        import scipy.sparse as sp

        e = self.edges()
        n = self.n_vertices
        data = np.ones(2 * len(e))
        rows = np.concatenate([e[:, 0], e[:, 1]])
        cols = np.concatenate([e[:, 1], e[:, 0]])
        return sp.csr_matrix((data, (rows, cols)), shape=(n, n))


def as_cells(cells, n_vertices) -> Cells:
    """Normalise any accepted form of connectivity to :class:`Cells`, checking indices.

    Parameters
    ----------
    cells : (m, k) int array, sequence of index sequences, or Cells
    n_vertices : int

    Returns
    -------
    Cells

    Raises
    ------
    ParameterError
        For indices outside ``[0, n_vertices)`` or cells with fewer than two corners.

    Examples
    --------
    >>> c = as_cells([[0, 1, 2, 3], [1, 4]], 5)
    >>> [p.shape for p in c.polygons], c.segments.tolist()
    ([(1, 4)], [[1, 4]])
    """
    if isinstance(cells, Cells):
        if cells.n_vertices != n_vertices:
            raise ParameterError(f"cells are for {cells.n_vertices} vertices, not {n_vertices}")
        return cells
    if cells is None:
        return Cells([], np.zeros((0, 2)), n_vertices)
    if isinstance(cells, np.ndarray) and cells.dtype != object:
        arr = cells
        if arr.size == 0:
            return Cells([], np.zeros((0, 2)), n_vertices)
        if arr.ndim != 2 or arr.shape[1] < 2:
            raise ParameterError(f"cells must be an (m, k) array with k >= 2, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            if not np.all(np.mod(arr, 1) == 0):
                raise ParameterError("cell indices must be integers")
        arr = arr.astype(np.int64, copy=False)  # kept as is (never written): no copy of int64 faces
        _check_range(arr, n_vertices)
        if arr.shape[1] == 2:
            return Cells([], arr, n_vertices)
        return Cells([arr], np.zeros((0, 2)), n_vertices)
    groups: dict[int, list] = {}
    for c in cells:
        c = np.asarray(c, dtype=np.int64).ravel()
        if len(c) < 2:
            raise ParameterError(f"a cell needs at least 2 corners, got {len(c)}")
        groups.setdefault(len(c), []).append(c)
    polygons, segments = [], np.zeros((0, 2), dtype=np.int64)
    for k, rows in sorted(groups.items()):
        arr = np.stack(rows)
        _check_range(arr, n_vertices)
        if k == 2:
            segments = arr
        else:
            polygons.append(arr)
    return Cells(polygons, segments, n_vertices)


def _check_range(arr, n):
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        bad = arr.min() if arr.min() < 0 else arr.max()
        raise ParameterError(f"cell index {bad} is out of range for {n} vertices (valid 0..{n - 1})")


def polyline_segments(n_points, closed=False) -> np.ndarray:
    """Segments ``(s, 2)`` of one polyline through vertices ``0..n_points-1``.

    Examples
    --------
    >>> polyline_segments(3, closed=True).tolist()
    [[0, 1], [1, 2], [2, 0]]
    """
    i = np.arange(n_points, dtype=np.int64)
    seg = np.stack([i[:-1], i[1:]], axis=1)
    if closed and n_points > 2:
        seg = np.concatenate([seg, [[n_points - 1, 0]]])
    return seg
