"""What a shape is: kind, counts, topology (components, boundary loops, watertightness) and measures.

Conventions (the keys of :func:`describe`):

- ``components`` counts the connected components of the vertices that some face or segment uses;
  unreferenced (isolated) vertices are not components, they are counted in ``unreferenced_vertices``.
  A point set therefore has 0 components.
- ``boundary_edges`` are face sides used by exactly one face; ``non_manifold_edges`` are sides used
  by three or more faces; ``watertight`` means a surface whose every side is used by exactly two faces.
- ``boundary_loops`` counts the holes' rims. Two rims that touch at one vertex (a pinch, e.g. two
  squares sharing a corner) are two loops: at each vertex the boundary edges are paired through the fan
  of faces between them, not merely through the shared vertex.
- ``degenerate_faces``: faces whose double area is at most ``1e-12`` times the sum of their squared
  sides (:func:`smoothcli.mesh.geometry.degenerate`; zero area within round-off), including faces
  with a repeated corner.
- ``volume`` is the signed enclosed volume (positive for outward winding, as trimesh reports it) of a
  watertight 3D surface, else None. ``area`` is the surface area (polygons by fan triangulation), None
  without faces; ``length`` is the total polyline length, None without polylines.
- Counts that do not apply (faces of a curve, boundary edges of a point set) are 0, measures that do not
  apply are None.
"""
from __future__ import annotations

import numpy as np

_FACE_BLOCK = 1 << 18  # faces measured at once (their corners: 18 MB for triangles in 3D)


def _boundary_loops(polygons, n):
    """Number of boundary loops, pinches split through the face fans (see the module docs).

    Nodes are (side, end) incidences of every undirected face side. A face corner at vertex v joins
    the incidences at v of its two sides there; a boundary side (one face) joins its two ends. A loop is
    a connected component that contains a boundary side."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    if not polygons:
        return 0
    # side j of a face goes from corner j to corner j+1; prev[j] is the side arriving at corner j
    a = np.concatenate([p.ravel() for p in polygons])
    b = np.concatenate([np.roll(p, -1, axis=1).ravel() for p in polygons])
    prev, base = [], 0
    for p in polygons:
        idx = base + np.arange(p.size).reshape(p.shape)
        prev.append(np.roll(idx, 1, axis=1).ravel())
        base += p.size
    prev = np.concatenate(prev)
    keep = a != b  # a repeated corner is no side
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n + hi
    uniq, side_id, counts = np.unique(key[keep], return_inverse=True, return_counts=True)
    sid = np.full(len(a), -1, dtype=np.int64)
    sid[keep] = side_id
    n_sides = len(uniq)
    ulo = uniq // n
    # corner j at vertex a[j] joins: incidence of side sid[j] at a[j] and of side sid[prev[j]] at a[j]
    out_side, in_side = sid, sid[prev]
    ok = (out_side >= 0) & (in_side >= 0)
    v = a[ok]

    def node(s, vert):
        return 2 * s + (vert != ulo[s])

    r = node(out_side[ok], v)
    c = node(in_side[ok], v)
    bnd = np.flatnonzero(counts == 1)
    r = np.concatenate([r, 2 * bnd])
    c = np.concatenate([c, 2 * bnd + 1])
    g = sp.coo_matrix((np.ones(len(r)), (r, c)), shape=(2 * n_sides, 2 * n_sides)).tocsr()
    _, labels = connected_components(g, directed=False)
    return int(len(np.unique(labels[2 * bnd]))) if len(bnd) else 0


def _face_areas(V, polygons):
    """Each face's (fan-triangulated) area, and how many faces are degenerate by
    :func:`smoothcli.mesh.geometry.degenerate` (twice the area against the sum of the squared sides)."""
    from smoothcli.mesh.geometry import cross_norm, degenerate

    count, areas = 0, []
    for polys in polygons:
        out = np.empty(len(polys))
        for lo in range(0, len(polys), _FACE_BLOCK):  # in blocks: the corners of 20M faces are GBs
            p = polys[lo:lo + _FACE_BLOCK]
            P = V[p]  # (m, k, d) corners, gathered once
            side = np.roll(P, -1, axis=1) - P
            sides2 = np.einsum("mkd,mkd->m", side, side)
            double_area = np.zeros(len(p))
            for i in range(1, p.shape[1] - 1):  # fan triangles (c0, ci, ci+1): a loop over corners
                double_area += cross_norm(P[:, i] - P[:, 0], P[:, i + 1] - P[:, 0])
            count += int(degenerate(double_area, sides2).sum())
            out[lo:lo + len(p)] = 0.5 * double_area
        areas.append(out)
    return (np.concatenate(areas) if areas else np.zeros(0)), count


def _none_or_float(x):
    return None if x is None else float(x)


def describe(shape) -> dict:
    """Kind, counts, topology and measures of a shape (see the module docs for each key).

    Parameters
    ----------
    shape : Shape

    Returns
    -------
    dict
        Keys ``kind, dimension, vertices, faces, edges, components, boundary_loops, boundary_edges,
        watertight, consistently_oriented, non_manifold_edges, degenerate_faces,
        unreferenced_vertices, volume, area, length, bounding_box ({"min": [...], "max": [...]}),
        mean_edge_length, curves, closed_curves``: plain Python values, ready for JSON.

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.mesh.shape import Shape
    >>> V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> d = describe(Shape(V, F))
    >>> d["kind"], d["watertight"], d["edges"], d["boundary_loops"], round(d["volume"] * 6, 12)
    ('triangle mesh', True, 6, 0, 1.0)
    >>> d = describe(Shape(V[:3], F[:1]))
    >>> d["watertight"], d["boundary_loops"], d["volume"], d["area"]
    (False, 1, None, 0.5)
    """
    from scipy.sparse.csgraph import connected_components

    from smoothcli.mesh.cells import as_cells
    from smoothcli.mesh.geometry import curve_length, mean_edge_length, scale_exponent, signed_volume

    V0 = np.asarray(shape.vertices, dtype=np.float64)
    e = scale_exponent(V0)  # measures on V / 2^e (exact), scaled back: no overflow at 1e300, no underflow
    V = np.ldexp(V0, -e) if e else V0
    n, d = V.shape
    c = as_cells(shape.cells() if (shape.n_faces or shape.lines) else None, n)
    edges = c.edges()
    referenced = c.referenced()
    n_unref = int(n - referenced.sum())
    if len(edges) or c.has_faces:
        n_comp, _ = connected_components(c.adjacency(), directed=False)
        components = int(n_comp - n_unref)
    else:
        components = 0

    face_sides, side_counts = c.face_edges()
    n_boundary = int((side_counts == 1).sum())
    n_nonmanifold = int((side_counts > 2).sum())
    watertight = bool(c.has_faces and len(face_sides) and np.all(side_counts == 2))
    areas, degenerate = _face_areas(V, c.polygons)

    volume = area = length = None
    if c.has_faces:
        area = float(areas.sum())
        if watertight and d == 3:
            volume = signed_volume(V, c.triangles())
    if c.has_segments:
        length = curve_length(V, c.segments)

    if e:
        with np.errstate(over="ignore", under="ignore"):  # a measure beyond the floats: inf (null in JSON)
            area, volume, length = (None if x is None else float(np.ldexp(x, k * e))
                                    for x, k in ((area, 2), (volume, 3), (length, 1)))
    mean_edge = float(mean_edge_length(V, c)) if len(edges) else None
    if e and mean_edge is not None:
        with np.errstate(over="ignore", under="ignore"):
            mean_edge = float(np.ldexp(mean_edge, e))
    closed = sum(1 for ln in shape.lines if len(ln) > 2 and ln[0] == ln[-1])
    return {
        "kind": shape.kind,
        "dimension": int(d),
        "vertices": int(n),
        "faces": int(c.n_faces),
        "edges": int(len(edges)),
        "components": components,
        "boundary_loops": _boundary_loops(c.polygons, n) if n_boundary else 0,
        "boundary_edges": n_boundary,
        "watertight": watertight,
        "consistently_oriented": _consistently_oriented(c.polygons, n) if c.has_faces else None,
        "non_manifold_edges": n_nonmanifold,
        "degenerate_faces": degenerate,
        "unreferenced_vertices": n_unref,
        "volume": _none_or_float(volume),
        "area": _none_or_float(area),
        "length": _none_or_float(length),
        "bounding_box": {"min": V0.min(axis=0).tolist(), "max": V0.max(axis=0).tolist()} if n else None,
        "mean_edge_length": mean_edge,
        "curves": len(shape.lines),
        "closed_curves": int(closed),
    }


def _consistently_oriented(polygons, n):
    """True when no directed side is used twice (neighbouring faces traverse shared sides oppositely)."""
    keys = []
    for p in polygons:
        nxt = np.roll(p, -1, axis=1)
        k = p.astype(np.int64) * n + nxt
        keys.append(k[p != nxt])  # a repeated corner is no side
        del nxt, k
    keys = keys[0] if len(keys) == 1 else np.concatenate(keys) if keys else np.zeros(0, np.int64)
    keys.sort()
    return bool(not len(keys) or np.all(keys[1:] != keys[:-1]))
