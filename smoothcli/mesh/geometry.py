"""Geometry of meshes and curves: areas, normals, volumes, lengths, lumped mass; one definition each.

Every module that needs a face area, a normal, an edge length or the lumped mass takes it from here
(topology lives in :mod:`smoothcli.mesh.cells`). Conventions:

- Polygons are fan-triangulated ``(c0, ci, ci+1)``. A face's *area vector* is the sum of its fan
  triangles' cross products: twice its area along its normal for a planar polygon, independent of
  the corner the listing starts from, reversed by reversing the corners.
- A triangle is *degenerate* when its double area is at most :data:`DEGENERATE_REL` times the sum of
  its squared sides (zero area within round-off, whatever the model's units).
- The *vertex normal* is the normalised sum of the area vectors of the faces around the vertex (area
  weighting); zero where that sum is zero.
- The *lumped mass* of a vertex is a third of the area of its incident (fan) triangles.
- Measures that do not apply are ``None`` (the mean edge length of a point set), never 0.
"""
from __future__ import annotations

import math

import numpy as np

from smoothcli.errors import ParameterError
from smoothcli.mesh.cells import Cells, as_cells

DEGENERATE_REL = 1e-12  # double area at most this x the sum of squared sides: a degenerate triangle
_BLOCK = 1 << 18  # rows gathered at once by the per-element measures: big meshes never hold every corner


def as_vertices(V) -> np.ndarray:
    """``V`` as an ``(n, d)`` float64 array (no copy when it already is one).

    Examples
    --------
    >>> as_vertices([[0, 1], [2, 3]]).dtype
    dtype('float64')
    """
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2:
        raise ParameterError(f"vertices must be an (n, d) array, got shape {V.shape}")
    return V


def bbox_diagonal(V) -> float:
    """Length of the diagonal of the vertices' axis-aligned bounding box.

    Examples
    --------
    >>> bbox_diagonal(np.array([[0., 0, 0], [1, 2, 2]]))
    3.0
    """
    V = as_vertices(V)
    if not V.size:  # numpy's own error for no coordinates
        return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    return float(np.linalg.norm(_column_max(V) - _column_min(V)))


# A column at a time: numpy's max and min along axis 0 of an (n, 3) array loop three values per row
# (four times slower on a small mesh); the extremes, being exact, are the same.
def _column_max(V):
    return np.array([V[:, j].max() for j in range(V.shape[1])])


def _column_min(V):
    return np.array([V[:, j].min() for j in range(V.shape[1])])


def degenerate(double_area, squared_sides) -> np.ndarray:
    """The one test of a degenerate triangle: not ``double_area > DEGENERATE_REL * squared_sides``
    (so a NaN area, from overflowing coordinates, counts as degenerate too).

    Parameters
    ----------
    double_area : array
        Twice each triangle's area (``|u x v|``).
    squared_sides : array
        The sum of each triangle's three squared side lengths.

    Examples
    --------
    >>> degenerate(np.array([1.0, 1e-15]), np.array([3.0, 3.0])).tolist()
    [False, True]
    """
    return ~(np.asarray(double_area) > DEGENERATE_REL * np.asarray(squared_sides))


def cross(u, v) -> np.ndarray:
    """Row-by-row cross product of ``(m, 3)`` arrays: the same bits as ``np.cross``, without its
    axis shuffling (twice as fast on the few thousand rows of a small mesh).

    Examples
    --------
    >>> cross(np.array([[1., 0, 0]]), np.array([[0., 1, 0]])).tolist()
    [[0.0, 0.0, 1.0]]
    """
    out = np.empty(u.shape if u.shape == v.shape else np.broadcast_shapes(u.shape, v.shape))
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    np.subtract(u1 * v2, u2 * v1, out=out[..., 0])
    np.subtract(u2 * v0, u0 * v2, out=out[..., 1])
    np.subtract(u0 * v1, u1 * v0, out=out[..., 2])
    return out


def row_norms(x) -> np.ndarray:
    """``np.linalg.norm(x, axis=1)`` of a real ``(m, d)`` array, with its very operations (the same
    bits) but without its argument checks, which cost more than the norms of a small mesh's rows.

    Examples
    --------
    >>> row_norms(np.array([[3., 4], [0, 0]])).tolist()
    [5.0, 0.0]
    """
    x2 = x * x
    if x2.dtype != np.float64 or not 0 < x2.shape[1] < 8:
        return np.sqrt(np.add.reduce(x2, axis=1))
    # np.add.reduce(x2, axis=1)'s sum term by term in its order, one column at a time (its loop over
    # three values per row costs more): below 8 columns numpy adds a row left to right (from 8 on it
    # adds pairwise, so those keep its own call); a test pins the bits
    total = x2[:, 0].copy()
    for j in range(1, x2.shape[1]):
        total += x2[:, j]
    return np.sqrt(total, out=total)


def cross_norm(u, v) -> np.ndarray:
    """``|u x v|`` row by row in any dimension (the Gram determinant outside 3D).

    Examples
    --------
    >>> cross_norm(np.array([[1., 0]]), np.array([[0., 2]])).tolist()
    [2.0]
    """
    if u.shape[1] == 3:
        return np.linalg.norm(cross(u, v), axis=1)
    uu = np.einsum("ij,ij->i", u, u)
    vv = np.einsum("ij,ij->i", v, v)
    uv = np.einsum("ij,ij->i", u, v)
    return np.sqrt(np.maximum(uu * vv - uv * uv, 0.0))


def triangle_areas(V, triangles) -> np.ndarray:
    """Area of each triangle, in any dimension.

    Examples
    --------
    >>> triangle_areas(np.array([[0., 0], [1, 0], [0, 1]]), np.array([[0, 1, 2]])).tolist()
    [0.5]
    """
    V = np.asarray(V, dtype=np.float64)
    t = np.asarray(triangles)
    return 0.5 * cross_norm(V[t[:, 1]] - V[t[:, 0]], V[t[:, 2]] - V[t[:, 0]])


def surface_area(V, triangles) -> float:
    """Total area of the triangles.

    Examples
    --------
    >>> surface_area(np.array([[0., 0], [2, 0], [0, 2]]), np.array([[0, 1, 2]]))
    2.0
    """
    return float(triangle_areas(V, triangles).sum())


def signed_volume(V, triangles) -> float:
    """Signed volume enclosed by closed 3D triangles (divergence theorem; positive when outward).

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> round(signed_volume(V, F) * 6, 12)
    1.0
    """
    V = np.asarray(V, dtype=np.float64)
    t = np.asarray(triangles)
    terms = np.empty(len(t))  # each triangle's term computed in blocks, then one sum as before
    for lo in range(0, len(t), _BLOCK):
        s = t[lo:lo + _BLOCK]
        terms[lo:lo + len(s)] = np.einsum("ij,ij->i", V[s[:, 0]], cross(V[s[:, 1]], V[s[:, 2]]))
    return float(terms.sum() / 6.0)


def edge_lengths(V, edges) -> np.ndarray:
    """Length of each ``(i, j)`` edge.

    Examples
    --------
    >>> edge_lengths(np.array([[0., 0], [3, 4]]), np.array([[0, 1]])).tolist()
    [5.0]
    """
    V = np.asarray(V, dtype=np.float64)
    e = np.asarray(edges).reshape(-1, 2)
    out = np.empty(len(e))
    for lo in range(0, len(e), _BLOCK):
        s = e[lo:lo + _BLOCK]
        out[lo:lo + len(s)] = np.linalg.norm(V[s[:, 1]] - V[s[:, 0]], axis=1)
    return out


def curve_length(V, segments) -> float:
    """Total length of the segments.

    Examples
    --------
    >>> curve_length(np.array([[0., 0], [3, 4], [3, 0]]), np.array([[0, 1], [1, 2]]))
    9.0
    """
    return float(edge_lengths(V, segments).sum())


def mean_edge_length(V, cells) -> float | None:
    """Mean length of the unique edges (face sides and segments), or None when there are none.

    Examples
    --------
    >>> mean_edge_length(np.array([[0., 0], [1, 0], [1, 2]]), np.array([[0, 1], [1, 2]]))
    1.5
    >>> mean_edge_length(np.zeros((3, 2)), None) is None
    True
    """
    V = as_vertices(V)
    e = as_cells(cells, len(V)).edges()
    if not len(e):
        return None
    return float(edge_lengths(V, e).mean())


def _face_groups(faces, n_vertices):
    """Faces as ``(rows, (m_k, k) array)`` groups by arity, with each face's position in ``faces``
    (file order), and the face count. ``Cells`` are taken group by group in their own order."""
    if isinstance(faces, Cells):
        groups, start = [], 0
        for p in faces.polygons:
            groups.append((np.arange(start, start + len(p)), p))
            start += len(p)
        return start, groups
    if isinstance(faces, np.ndarray) and faces.dtype != object:
        f = np.asarray(faces, dtype=np.int64)
        if f.size == 0:
            return 0, []
        return len(f), [(np.arange(len(f)), f)]
    faces = [np.asarray(x, dtype=np.int64).ravel() for x in faces]
    sizes = np.array([len(x) for x in faces], dtype=np.int64)
    groups = []
    for k in np.unique(sizes):  # a loop over arities, not over faces
        rows = np.flatnonzero(sizes == k)
        groups.append((rows, np.stack([faces[i] for i in rows])))
    return len(faces), groups


def face_area_vectors(V, faces) -> np.ndarray:
    """Area vector of each face, in the order of ``faces`` (see the module notes), 3D.

    Parameters
    ----------
    V : (n, 2) or (n, 3) array
        2D vertices are taken as lying in the plane z = 0.
    faces : (m, k) int array, list of 1-D int arrays (polygons of any arity), or Cells

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    >>> face_area_vectors(V, [np.array([0, 1, 2, 3]), np.array([2, 1, 0])]).tolist()
    [[0.0, 0.0, 2.0], [0.0, 0.0, -1.0]]
    """
    V = as_vertices(V)
    if V.shape[1] == 2:
        V = np.column_stack([V, np.zeros(len(V))])
    if V.shape[1] != 3:
        raise ParameterError(f"face normals need 2D or 3D vertices, got {V.shape[1]}D")
    m, groups = _face_groups(faces, len(V))
    out = np.zeros((m, 3))
    for rows, f in groups:
        acc = np.zeros((len(f), 3))
        for i in range(1, f.shape[1] - 1):  # a loop over corners of one arity, not over faces
            acc += cross(V[f[:, i]] - V[f[:, 0]], V[f[:, i + 1]] - V[f[:, 0]])
        out[rows] = acc
    return out


def unit_rows(N) -> np.ndarray:
    """Each row of ``N`` over its length, zero rows where the length is 0 (a new array).

    Examples
    --------
    >>> unit_rows(np.array([[3., 4], [0, 0]])).tolist()
    [[0.6, 0.8], [0.0, 0.0]]
    """
    N = np.array(N, dtype=np.float64)
    length = row_norms(N)
    ok = length > 0
    if ok.all():  # the usual case, without the masked copies
        for j in range(N.shape[1]):  # a column at a time: the same divisions, no broadcast loop
            N[:, j] /= length
        return N
    N[ok] /= length[ok, None]
    N[~ok] = 0.0
    return N


def face_normals(V, faces) -> np.ndarray:
    """Unit normal of each face (3D), in the order of ``faces``; zero for degenerate faces.

    Examples
    --------
    >>> face_normals(np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]])).tolist()
    [[0.0, 0.0, 1.0]]
    """
    V = as_vertices(V)
    if V.shape[1] != 3:
        raise ParameterError(f"face normals need 3D vertices, got {V.shape[1]}D")
    return unit_rows(face_area_vectors(V, faces))


def vertex_normals(V, faces) -> np.ndarray:
    """Area-weighted unit vertex normals (3D): the normalised sum of the area vectors of the faces
    at each vertex; zero for vertices in no (non-degenerate) face.

    Parameters
    ----------
    V : (n, 3) array
    faces : (m, k) int array, list of polygons, or Cells (curve segments are ignored)

    Examples
    --------
    >>> vertex_normals(np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))[0].tolist()
    [0.0, 0.0, 1.0]
    """
    V = as_vertices(V)
    if V.shape[1] != 3:
        raise ParameterError(f"vertex normals need 3D vertices, got {V.shape[1]}D")
    _, groups = _face_groups(faces, len(V))
    if not groups:
        return np.zeros_like(V)
    fv = face_area_vectors(V, faces)
    flat = np.concatenate([f.ravel() for _, f in groups])
    owner = np.concatenate([np.repeat(rows, f.shape[1]) for rows, f in groups])
    N = np.stack([np.bincount(flat, weights=fv[owner, c], minlength=len(V)) for c in range(3)], axis=1)
    return unit_rows(N)


def lumped_mass(V, cells) -> np.ndarray:
    """A third of the area of the (fan) triangles at each vertex; sums to the total area.

    Examples
    --------
    >>> lumped_mass(np.array([[0., 0], [3, 0], [0, 2]]), np.array([[0, 1, 2]])).tolist()
    [1.0, 1.0, 1.0]
    """
    V = as_vertices(V)
    t = as_cells(cells, len(V)).triangles()
    a = triangle_areas(V, t) / 3.0
    return np.bincount(t.ravel(), weights=np.repeat(a, 3), minlength=len(V)).astype(np.float64)


def measure(V, cells):
    """The size that ``preserve_volume`` keeps: ``(kind, value)``.

    Volume for a closed 3D surface, area for other surfaces, length for curves,
    ``("none", 0.0)`` for points.

    Examples
    --------
    >>> measure(np.array([[0., 0], [3, 4]]), np.array([[0, 1]]))
    ('length', 5.0)
    """
    V = np.asarray(V, dtype=np.float64)
    c = as_cells(cells, len(V))
    if c.has_faces:
        t = c.triangles()
        if V.shape[1] == 3 and c.is_closed():
            return "volume", signed_volume(V, t)
        return "area", surface_area(V, t)
    if c.has_segments:
        return "length", curve_length(V, c.segments)
    return "none", 0.0


SAFE_EXPONENT = 100  # beyond 2^±100 the squares of cross products (sizes^4) overflow or underflow


def scale_exponent(V, always=False) -> int:
    """e such that ``np.ldexp(V, -e)`` has its largest magnitude in [0.5, 1), when that magnitude is
    beyond 2^±100 (where normals, squared distances and tolerances overflow or underflow), else 0;
    ``always``: whatever the magnitude (0 still for one that is 0 or not finite).
    Scaling by a power of two is exact, so what is computed on the scaled values is what the exact
    arithmetic on V gives, and for coordinates of ordinary size nothing changes at all.

    Examples
    --------
    >>> scale_exponent(np.array([[1e300, 0.0]])), scale_exponent(np.array([[3.0, -7.5]]))
    (997, 0)
    >>> scale_exponent(np.array([[3.0, -7.5]]), always=True)
    3
    """
    V = np.asarray(V, dtype=np.float64)
    if V.size == 0:
        return 0
    m = float(np.max(np.abs(V)))
    if m == 0 or not np.isfinite(m):
        return 0
    if not always and 2.0 ** -SAFE_EXPONENT <= m <= 2.0 ** SAFE_EXPONENT:
        return 0
    return int(np.frexp(m)[1])


def unit_scale(V) -> float:
    """The power of two that brings a shape to coordinates of order 1 without rounding anything:
    the smallest one above the largest half-extent of its bounding box (1 when that is 0 or not
    finite). Every figure of :mod:`smoothcli.analysis.metrics` is computed on ``V / unit_scale(V)``
    (of the reference), so none underflows or overflows at extreme scales, and a shape scaled by a
    power of two gives bit-identical relative figures.

    Examples
    --------
    >>> unit_scale(np.array([[0., 0], [3e-200, 4e-200]])) == 2.0 ** -663
    True
    >>> unit_scale(np.array([[1., 1]]))
    1.0
    """
    V = as_vertices(V)
    if not len(V) or not V.shape[1]:
        return 1.0
    # halves: no overflow at 1e308 (a NaN or an infinity shows in the extremes: exponent 0, scale 1);
    # 2^1024 is past float64: a half-extent over 2^1023 takes 2^1023 (coordinates then within +-4)
    with np.errstate(invalid="ignore"):  # inf - inf: a NaN, the same scale 1, and no warning
        half = _column_max(V) / 2.0 - _column_min(V) / 2.0
    return math.ldexp(1.0, min(scale_exponent(half, always=True), 1023))


def unit_scaled(V) -> np.ndarray:
    """V scaled by the power of two of :func:`scale_exponent` (V itself when that is 0): for normals,
    which do not depend on the scale."""
    V = np.asarray(V, dtype=np.float64)
    e = scale_exponent(V)
    return np.ldexp(V, -e) if e else V
