"""What smoothing did to a shape: shrinkage, volume, displacement, normal and surface error, roughness.

Each figure is one function on numpy arrays (``V`` an ``(n, d)`` float array, ``cells`` any connectivity
:func:`smoothcli.mesh.cells.as_cells` takes); :func:`compare` computes all of them (or the ``keys``
asked for, and only what those need) between a reference and a candidate
:class:`~smoothcli.mesh.shape.Shape` and is what ``smoothcli metrics`` and the smoothing commands'
``--report`` print. A figure that does not apply is ``None`` (JSON ``null``), never an error.

Every figure is computed on coordinates brought to order 1 by the reference's bounding box (divided by
a power of two, which is exact: see :func:`smoothcli.analysis.distance.unit_scale`), and lengths,
areas and volumes are scaled back.
So figures that are scale-invariant by definition (ratios, angles, relative errors) give the same
value at scale 1e-150 as at 1e150, and none underflows or overflows on the way.

Definitions (``r`` is the reference, ``c`` the candidate, ``|.|`` the Euclidean norm)
----------------------------------------------------------------------------------
volume
    ``|sum over fan triangles (a . (b x c)) / 6|`` of a closed 3D surface (every face side shared by
    exactly two faces). ``volume_ratio`` = volume_c / volume_r.
area, length, enclosed area
    Sum of the fan triangles' areas; sum of the segment lengths; ``|sum over directed segments
    (x_i y_j - x_j y_i) / 2|`` (shoelace) of a 2D curve made of closed loops. Ratios are c / r.
radius_ratio
    ``mean_i |v_i - centroid|`` of c over the same of r, ``centroid`` the mean of the vertices.
centroid_shift, bbox_diagonal_ratio
    ``|centroid_c - centroid_r|``; ``|max - min|`` of the vertices' bounding box, c over r.
displacements (same vertex count)
    ``d_i = |c_i - r_i|``; ``mean_displacement`` = mean d_i, ``rms_displacement`` = sqrt(mean d_i^2),
    ``max_displacement`` = max d_i; the ``*_rel`` figures are the same over the reference's mean edge
    length.
normal_error_deg, normal_error_rms_deg, flipped_faces (same face count, 2D or 3D)
    The angle of face k is ``atan2(|n_k x n'_k|, n_k . n'_k)`` between its unit normals ``n_k`` (from
    its area vector, the sum of its fan triangles' cross products) in the reference and ``n'_k`` in
    the candidate, each from its own file's corner order: a rotated corner order gives the same
    normal, a reversed one the opposite (180 degrees). ``normal_error_deg`` is the mean angle in
    degrees (the denoising literature's Ea), ``normal_error_rms_deg`` the root mean square, and
    ``flipped_faces`` the number of faces whose angle exceeds 90 degrees (``n_k . n'_k < 0``: fold-
    overs). Faces degenerate (zero area vector) in either file are left out.
ev (same face count; Sun et al. 2007, normalised as in the denoising literature)
    ``Ev = sqrt( sum_i A_i dist(c_i, S_r)^2 / sum_i A_i ) / L`` over the candidate's vertices, where
    ``A_i`` is a third of the areas of the candidate's triangles incident to vertex i (so that
    ``sum_i A_i`` is the candidate's area: Sun's ``1 / (3 sum_k A(k))`` factor), ``dist(c_i, S_r)`` the
    exact distance from the vertex to the nearest point of the reference surface, and ``L`` the
    reference's bounding-box diagonal.
hausdorff, mean_surface_distance, hausdorff_relative, hausdorff_sampling_bound (always)
    Distances from points to the other shape are exact (nearest point on its triangles, else
    segments, else points). One-sided maximum from shape A to shape B: exact at every vertex of A and
    at its quadrature points, then branch and bound over A's (fan) triangles (segments), each with a
    rigorous upper bound of the distance over it, the smaller of two: a triangle whose corners are at
    most D from B holds no point farther than ``D + l / sqrt(3)`` (``l`` its longest side; segments
    ``D + l / 2``), since distance is 1-Lipschitz; and distance to one primitive R of B is convex, so
    over the triangle it peaks at a corner: ``max over corners d(corner, R)`` for R the primitive of B
    nearest to the centroid or to a corner (0 for identical shapes). Triangles whose bound exceeds the
    best maximum so far are cut in four at their side midpoints (distances measured there), largest
    bound first, until every bound is within 1e-4 of the reference's bounding-box diagonal or the
    budget (``samples`` points per direction, default :data:`DEFAULT_SAMPLES`) is spent.
    ``hausdorff`` is the larger one-sided maximum; the true Hausdorff distance H satisfies
    ``hausdorff <= H <= hausdorff + hausdorff_sampling_bound`` (the largest remaining bound minus
    ``hausdorff``). ``mean_surface_distance`` is the mean of the two one-sided area- (length-)
    weighted means, by the midpoint rule: one point per (fan) triangle (segment) at its centroid
    (midpoint), or similar sub-triangles (sub-segments) when an eighth of ``samples`` allows more.
    Point sets use their points (bound 0). ``hausdorff_relative`` is ``hausdorff`` over the
    reference's bounding-box diagonal.
roughness, roughness_reference
    ``mean_i |mean_{j in N(i)} v_j - v_i|`` (the uniform Laplacian) over vertices with at least two
    neighbours (an open curve's ends are left out: their "Laplacian" is one edge, not noise), divided by
    the shape's own mean edge length.
"""
from __future__ import annotations

import math

import numpy as np

from smoothcli.analysis.distance import (  # noqa: F401  (figures of this module too)
    ShapeIndex,
    _ratio,
    distance_to_shape,
    hausdorff,
    one_sided_distance,
    point_triangle_distance,
    quadrature,
    surface_distances,
    two_sided,
    unit_scale,
)
from smoothcli.analysis.metric_keys import (  # noqa: F401  (part of this module's API)
    COUNT_KEYS,
    DEFAULT_SAMPLES,
    DISTANCE_KEYS,
    KEYS,
    REPORT_KEYS,
)
from smoothcli.errors import ParameterError
from smoothcli.mesh.cells import as_cells
from smoothcli.mesh.geometry import as_vertices as _as_V  # noqa: F401  (figures of this module too)
from smoothcli.mesh.geometry import (
    bbox_diagonal,
    cross,
    face_area_vectors,
    lumped_mass,
    mean_edge_length,  # noqa: F401  (a figure of this module too)
    row_norms,
    signed_volume,
    surface_area,
    unit_rows,
)


def _normalised(V):
    """``V / scale`` and ``scale`` (see :func:`unit_scale`)."""
    V = _as_V(V)
    scale = unit_scale(V)
    return V / scale, scale


def _times(x, scale, power=1):
    """``x * scale**power`` without an OverflowError (inf, then None in reports, past float64)."""
    if x is None:
        return None
    for _ in range(power):
        x = x * scale
    return float(x)


def _avg(x):
    """``x.mean()`` of a 1-D float array (numpy's sum, then the division), without its checks."""
    return float(np.add.reduce(x) / len(x))


def _centroid(V):
    """``V.mean(axis=0)`` (numpy's sum, then the division), without its checks."""
    return np.add.reduce(V, axis=0) / len(V)


def _corners(V, triangles):
    """The three corners of every triangle, each an ``(m, d)`` array: ``V[triangles[:, k]]``, gathered
    by ``np.take`` (a third of fancy indexing's time on rows of three) into contiguous arrays."""
    return tuple(np.take(V, triangles[:, k], axis=0) for k in range(3))


def _nonzero_rows(x):
    """``np.any(x != 0, axis=1)``, a column at a time (its loop over three values per row is slower)."""
    ok = x[:, 0] != 0
    for j in range(1, x.shape[1]):
        ok |= x[:, j] != 0
    return ok


# --- sizes ----------------------------------------------------------------------------------------


def _closed_volume(T, c, centre):
    """:func:`_volume` from the corners ``T`` (:func:`_corners`) already gathered and the vertices'
    ``centre`` (:func:`_centroid`): the same bits."""
    if not c.is_closed():
        return None
    P0, P1, P2 = (t - centre for t in T)
    return abs(float(np.einsum("ij,ij->i", P0, cross(P1, P2)).sum() / 6.0))


def _volume(V, c):
    if V.shape[1] != 3 or not c.has_faces or not c.is_closed():
        return None
    return abs(signed_volume(V - V.mean(axis=0), c.triangles()))


def volume(V, cells):
    """Enclosed volume of a closed 3D surface, or None when the surface is not closed (or not 3D).

    Parameters
    ----------
    V : (n, 3) array
    cells : faces in any form :func:`smoothcli.mesh.cells.as_cells` takes

    Returns
    -------
    float or None
        ``|signed volume|`` of the fan triangulation, computed on rescaled coordinates about the
        vertex centroid (exact for a translated copy up to rounding, free of the cancellation far
        from the origin and of underflow at tiny scales).

    Examples
    --------
    >>> import trimesh
    >>> cube = trimesh.creation.box()
    >>> volume(cube.vertices, cube.faces)
    1.0
    >>> round(volume(cube.vertices * 1e-100, cube.faces) / 1e-300, 12)  # 1e-300 is no underflow
    1.0
    >>> volume(cube.vertices, cube.faces[:-1]) is None
    True
    """
    V, s = _normalised(V)
    return _times(_volume(V, as_cells(cells, len(V))), s, 3)


def _area(V, c):
    return surface_area(V, c.triangles()) if c.has_faces else None


def area(V, cells):
    """Total area of the faces (fan-triangulated), or None when there are no faces.

    Examples
    --------
    >>> import trimesh
    >>> cube = trimesh.creation.box()
    >>> area(cube.vertices, cube.faces)
    6.0
    """
    V, s = _normalised(V)
    return _times(_area(V, as_cells(cells, len(V))), s, 2)


def _length(V, c):
    if not c.has_segments:
        return None
    s = c.segments
    return float(np.linalg.norm(V[s[:, 1]] - V[s[:, 0]], axis=1).sum())


def length(V, cells):
    """Total length of the curve segments, or None when there are none.

    Examples
    --------
    >>> import numpy as np
    >>> length(np.array([[0., 0], [3, 4], [3, 0]]), np.array([[0, 1], [1, 2]]))
    9.0
    """
    V, s = _normalised(V)
    return _times(_length(V, as_cells(cells, len(V))), s)


def _enclosed_area(V, s):
    s = np.asarray(s, dtype=np.int64).reshape(-1, 2)
    if V.shape[1] != 2 or not len(s):
        return None
    n = len(V)
    if not np.array_equal(np.bincount(s[:, 0], minlength=n), np.bincount(s[:, 1], minlength=n)):
        return None
    P = V - V.mean(axis=0)
    a, b = P[s[:, 0]], P[s[:, 1]]
    return abs(float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1])) / 2.0)


def enclosed_area(V, segments):
    """Area enclosed by a 2D curve made of closed loops (shoelace), or None.

    The curve is closed when every vertex has as many segments leaving as arriving (then the
    shoelace sum does not depend on the origin). Loops of opposite orientation subtract, so an outer
    boundary with a hole gives the region's area.

    Parameters
    ----------
    V : (n, 2) array
    segments : (s, 2) int array of directed segments (a closed polyline ``0 1 2 0`` is
        ``[[0, 1], [1, 2], [2, 0]]``)

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0., 0], [2, 0], [2, 2], [0, 2]])
    >>> enclosed_area(square, np.array([[0, 1], [1, 2], [2, 3], [3, 0]]))
    4.0
    >>> enclosed_area(square, np.array([[0, 1], [1, 2], [2, 3]])) is None
    True
    """
    V, s = _normalised(V)
    return _times(_enclosed_area(V, segments), s, 2)


def centroid(V) -> np.ndarray:
    """Mean of the vertices.

    Examples
    --------
    >>> import numpy as np
    >>> centroid(np.array([[0., 0], [2, 4]])).tolist()
    [1.0, 2.0]
    """
    return _as_V(V).mean(axis=0)


def _mean_radius(V, centre=None):
    return _avg(row_norms(V - (_centroid(V) if centre is None else centre)))


def mean_radius(V) -> float:
    """Mean distance of the vertices to their centroid (a shrinkage figure for any shape).

    Examples
    --------
    >>> import numpy as np
    >>> mean_radius(np.array([[1., 0], [-1, 0], [0, 3], [0, -3]]))
    2.0
    """
    V, s = _normalised(V)
    return _times(_mean_radius(V), s)


# --- correspondence figures -----------------------------------------------------------------------


def _displacements(A, B, edge_length, scale=1.0):
    d = row_norms(B - A)
    out = {
        "mean_displacement": _avg(d) if len(d) else 0.0,
        "rms_displacement": float(np.sqrt(_avg(d * d))) if len(d) else 0.0,
        "max_displacement": float(d.max()) if len(d) else 0.0,
    }
    for k in ("mean", "rms", "max"):
        out[f"{k}_displacement_rel"] = _ratio(out[f"{k}_displacement"], edge_length)
        out[f"{k}_displacement"] = _times(out[f"{k}_displacement"], scale)
    return out


def displacements(V_reference, V_candidate, edge_length=None) -> dict:
    """Distances between corresponding vertices: mean, rms and max, absolute and relative.

    Parameters
    ----------
    V_reference, V_candidate : (n, d) arrays with the same shape
    edge_length : float, optional
        The reference's mean edge length; the ``*_rel`` figures are None without it (or when 0).

    Returns
    -------
    dict
        ``mean_displacement``, ``rms_displacement``, ``max_displacement`` and the same with ``_rel``.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.zeros((4, 3))
    >>> W = V + [[3., 4, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]
    >>> d = displacements(V, W, edge_length=2.0)
    >>> d["mean_displacement"], d["rms_displacement"], d["max_displacement"], d["max_displacement_rel"]
    (1.25, 2.5, 5.0, 2.5)
    """
    A, B = _as_V(V_reference), _as_V(V_candidate)
    if A.shape != B.shape:
        raise ParameterError(f"vertex arrays differ in shape: {A.shape} and {B.shape}")
    s = unit_scale(np.concatenate([A, B]))
    rel = None if edge_length is None or not edge_length else edge_length / s
    return _displacements(A / s, B / s, rel, s)


def _face_angles(Vr, faces_r, Vc, faces_c, n=None, m=None):
    """The angle (radians) between the unit normals of each face not degenerate in either shape,
    or None (different face counts, no faces, none usable); ``n``, ``m``: the area vectors, when
    already computed."""
    if len(faces_r) != len(faces_c) or not len(faces_r):
        return None
    n = face_area_vectors(Vr, faces_r) if n is None else n
    m = face_area_vectors(Vc, faces_c) if m is None else m
    ok = _nonzero_rows(n) & _nonzero_rows(m)
    if not ok.all():
        if not ok.any():
            return None
        n, m = n[ok], m[ok]
    n, m = unit_rows(n), unit_rows(m)  # unit first: no overflow or underflow in the products
    return np.arctan2(row_norms(cross(n, m)), np.einsum("ij,ij->i", n, m))


def normal_errors(V_reference, faces_reference, V_candidate, faces_candidate=None) -> dict:
    """The normal figures of corresponding faces: mean and RMS angle in degrees, and fold-overs.

    Face k of the candidate is matched with face k of the reference; each normal comes from its own
    file's corner order. The angle is ``atan2(|n x n'|, n . n')`` of the unit normals, accurate to
    rounding near 0 and 180 degrees (arccos of the dot product loses half the digits there). Faces
    degenerate (zero area vector) in either shape are left out.

    Parameters
    ----------
    V_reference, V_candidate : (n, 3) or (n, 2) arrays
    faces_reference : (m, k) int array or list of index arrays
    faces_candidate : same form, default ``faces_reference`` (the smoothing case)

    Returns
    -------
    dict
        ``normal_error_deg`` (mean angle), ``normal_error_rms_deg`` (root mean square angle) and
        ``flipped_faces`` (faces turned by more than 90 degrees); all None when the face counts
        differ or no face is non-degenerate in both.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=1)
    >>> flipped = s.faces.copy(); flipped[:3] = flipped[:3, ::-1]
    >>> e = normal_errors(s.vertices, s.faces, s.vertices, flipped)
    >>> e["flipped_faces"], round(e["normal_error_rms_deg"] ** 2 * len(s.faces) / 3, 6)
    (3, 32400.0)
    """
    if faces_candidate is None:
        faces_candidate = faces_reference
    Vr, _ = _normalised(V_reference)
    Vc, _ = _normalised(V_candidate)
    return _normal_figures(_face_angles(Vr, faces_reference, Vc, faces_candidate))


def _normal_figures(angle):
    if angle is None:
        return dict.fromkeys(("normal_error_deg", "normal_error_rms_deg", "flipped_faces"))
    deg = np.degrees(angle)
    return {"normal_error_deg": _avg(deg), "normal_error_rms_deg": float(np.sqrt(_avg(deg * deg))),
            "flipped_faces": int(np.count_nonzero(angle > math.pi / 2))}


def normal_error_deg(V_reference, faces_reference, V_candidate, faces_candidate=None):
    """Mean angle in degrees between corresponding face normals (the denoising literature's Ea).

    See :func:`normal_errors` (which also gives the RMS angle and the flipped faces).

    Returns
    -------
    float or None
        None when the face counts differ or no face is non-degenerate in both.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=1)
    >>> flipped = s.faces.copy(); flipped[0] = flipped[0][::-1]
    >>> round(normal_error_deg(s.vertices, s.faces, s.vertices, flipped) * len(s.faces), 9)
    180.0
    """
    return normal_errors(V_reference, faces_reference, V_candidate, faces_candidate)["normal_error_deg"]


def _ev(C, cc, L, distance_of):
    """Ev from the candidate's vertex areas and ``distance_of(vertex ids)``, over the length L."""
    w = lumped_mass(C, cc)
    total = w.sum()
    if not total > 0 or not L > 0:
        return None
    used = np.flatnonzero(w > 0)
    d = distance_of(used)
    return float(np.sqrt(np.sum(w[used] * d * d) / total) / L)


def ev(V_reference, cells_reference, V_candidate, cells_candidate=None, *, index=None):
    """Sun et al. 2007's area-weighted L2 vertex-to-surface error, over the reference's bbox diagonal.

    ``Ev = sqrt( sum_i A_i d_i^2 / sum_i A_i ) / L`` with ``A_i`` a third of the candidate's triangle
    areas around candidate vertex i, ``d_i`` the exact distance from that vertex to the reference
    surface and ``L`` the reference's bounding-box diagonal.

    Parameters
    ----------
    V_reference : (n, d) array
    cells_reference : faces of the reference
    V_candidate : (n', d) array
    cells_candidate : faces of the candidate, default ``cells_reference``
    index : ShapeIndex, optional
        A prebuilt :class:`ShapeIndex` of ``V_reference`` as given, to evaluate many candidates
        quickly (without one, the computation runs on normalised coordinates).

    Returns
    -------
    float or None
        None when either shape has no faces or the candidate's area is 0.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=2)
    >>> ev(s.vertices, s.faces, s.vertices, s.faces) < 1e-15
    True
    >>> L = bbox_diagonal(s.vertices)
    >>> round(ev(s.vertices, s.faces, s.vertices * 1.01, s.faces) * L, 12)
    0.01
    """
    Vr, Vc = _as_V(V_reference), _as_V(V_candidate)
    if cells_candidate is None:
        cells_candidate = cells_reference
    if index is None:
        s = unit_scale(Vr)
        Vr, Vc = Vr / s, Vc / s
    cr, cc = as_cells(cells_reference, len(Vr)), as_cells(cells_candidate, len(Vc))
    if not cr.has_faces or not cc.has_faces:
        return None
    if index is None:
        index = ShapeIndex(Vr, cr)
    return _ev(Vc, cc, bbox_diagonal(Vr), lambda used: index.distance(Vc[used]))


# --- roughness ------------------------------------------------------------------------------------


def _edge_ends(V, e):
    """The two ends of every edge ``e`` of ``V`` and the mean edge length (None without edges)."""
    A, B = np.take(V, e[:, 0], axis=0), np.take(V, e[:, 1], axis=0)
    return A, B, _avg(row_norms(B - A)) if len(e) else None


def _roughness(V, c, plan=None, ends=None):
    """Roughness of ``V`` on cells ``c``; ``plan``: :func:`_roughness_plan` of ``c``, when shared by
    several shapes of the same connectivity; ``ends``: :func:`_edge_ends` of ``V`` on its edges,
    when already gathered."""
    n, d = V.shape
    e, deg, keep, ends_of = _roughness_plan(c) if plan is None else plan
    if not len(e) or not keep.any():
        return None
    A, B, h = _edge_ends(V, e) if ends is None else ends
    if h == 0:
        return None
    # each vertex's sum of its neighbours, one coordinate at a time (the same terms in the same order
    # as one bincount over (vertex, coordinate) bins)
    total = np.empty((n, d))
    for j in range(d):
        total[:, j] = np.bincount(ends_of, weights=np.concatenate([B[:, j], A[:, j]]), minlength=n)
    if keep.all():  # a closed surface: no vertex left out, no masked copies
        lap = total / deg[:, None] - V
    else:
        lap = total[keep] / deg[keep, None] - V[keep]
    return float(_avg(row_norms(lap)) / h)


def _roughness_plan(c):
    """What roughness needs of the connectivity alone: the edges, each vertex's neighbour count,
    the vertices with two or more, and the vertex each neighbour is summed into (the first ends,
    then the second ends of the edges)."""
    e = c.edges()
    deg = np.bincount(e.ravel(), minlength=c.n_vertices)
    return e, deg, deg >= 2, np.concatenate([e[:, 0], e[:, 1]])


def roughness(V, cells):
    """Mean length of the uniform Laplacian vector over the mean edge length (noise left).

    ``mean_i |mean_{j in N(i)} v_j - v_i| / mean edge length`` over the vertices with at least two
    neighbours (an open curve's end vertices are left out). None without edges.

    Examples
    --------
    >>> import numpy as np
    >>> line = np.column_stack([np.arange(5.0), np.zeros(5)])
    >>> roughness(line, np.array([[0, 1], [1, 2], [2, 3], [3, 4]]))
    0.0
    >>> zigzag = np.array([[0., 0], [1, 1], [2, 0], [3, 1], [4, 0]])
    >>> round(roughness(zigzag, np.array([[0, 1], [1, 2], [2, 3], [3, 4]])) * 2 ** 0.5, 12)
    1.0
    """
    V, _ = _normalised(V)
    return _roughness(V, as_cells(cells, len(V)))


# --- everything -----------------------------------------------------------------------------------


def _check_keys(keys):
    if keys is None:
        return KEYS
    keys = tuple(keys)
    bad = [k for k in keys if k not in KEYS]
    if bad:
        raise ParameterError(f"unknown metric {', '.join(map(repr, bad))}; valid: {', '.join(KEYS)}")
    return keys


_GATHER = 1 << 18  # faces up to which compare() holds every corner at once (beyond: the blocked forms)
VOLUME_KEYS = ("volume_reference", "volume_candidate", "volume_ratio")
NORMAL_KEYS = ("normal_error_deg", "normal_error_rms_deg", "flipped_faces")


def _triangles_3d(shape) -> bool:
    """A 3D mesh of triangles alone (no polylines): its corners gather into one (m, 3, 3) array."""
    return shape.kind == "triangle mesh" and shape.vertices.shape[1] == 3 and not shape.lines


def _same_connectivity(a, b) -> bool:
    """Whether two shapes have the same faces and polylines (index for index)."""
    if a.faces is b.faces and a.lines is b.lines:
        return True
    fa, fb = a.faces, b.faces
    if not (isinstance(fa, np.ndarray) and isinstance(fb, np.ndarray) and fa.dtype != object
            and fb.dtype != object and np.array_equal(fa, fb)):
        return False
    return len(a.lines) == len(b.lines) and all(np.array_equal(x, y) for x, y in zip(a.lines, b.lines, strict=True))


def _clean(k, v):
    """A figure as reported: None where it does not apply or is not finite; counts as int."""
    if v is None or not math.isfinite(v):
        return None
    return int(v) if k in COUNT_KEYS else float(v)


def compare(reference, candidate, samples=DEFAULT_SAMPLES, *, keys=None) -> dict:
    """Every metric of ``candidate`` against ``reference`` (two :class:`~smoothcli.mesh.shape.Shape`).

    Returns a dict with every key of :data:`KEYS`, or with ``keys`` only (in that order), of which
    only what those keys need is computed: the distance figures (:data:`DISTANCE_KEYS`) cost far
    more than the rest, ``ev`` alone about half of all of them. A value is a float (an int for
    ``flipped_faces``), or None where the figure does not apply: volume for shapes that are not
    closed 3D surfaces, correspondence figures for different vertex or face counts, ... The same code
    measures both sides, so identical shapes give ratios of exactly 1 and displacements of exactly 0.
    See the module docstring for the definitions.

    Parameters
    ----------
    reference, candidate : Shape
    samples : int
        Budget of refinement points per direction for the Hausdorff bound.
    keys : sequence of str, optional
        The figures wanted (default: all of :data:`KEYS`).

    Raises
    ------
    ParameterError
        When the shapes differ in dimension, or a key is unknown.

    Examples
    --------
    >>> import trimesh
    >>> from smoothcli.mesh.shape import Shape
    >>> s = trimesh.creation.icosphere(subdivisions=2)
    >>> ref = Shape(s.vertices, s.faces)
    >>> m = compare(ref, ref.with_vertices(1.1 * s.vertices))
    >>> round(m["volume_ratio"], 12), round(m["area_ratio"], 12), m["normal_error_deg"] < 1e-9
    (1.331, 1.21, True)
    >>> tiny = Shape(1e-150 * s.vertices, s.faces)  # the same figures at any scale
    >>> m = compare(tiny, tiny.with_vertices(1.1e-150 * s.vertices), keys=["volume_ratio", "flipped_faces"])
    >>> round(m["volume_ratio"], 12), m["flipped_faces"]
    (1.331, 0)
    """
    want = _check_keys(keys)
    W = set(want)
    Vr, Vc = _as_V(reference.vertices), _as_V(candidate.vertices)
    if Vr.shape[1] != Vc.shape[1]:
        raise ParameterError(f"the candidate is {Vc.shape[1]}D and the reference {Vr.shape[1]}D")
    cr = reference.connectivity()
    # a smoothing's output keeps its source's connectivity: its edges and closedness are found once
    cc = cr if len(Vr) == len(Vc) and _same_connectivity(reference, candidate) else candidate.connectivity()
    s = unit_scale(Vr if len(Vr) else Vc)
    R, C = Vr / s, Vc / s
    out = {}
    # 3D triangles: the corners gathered once per shape, for the volume, and each face's area vector
    # once, for its area and its normal (the same bits as signed_volume, triangle_areas and
    # face_area_vectors give)
    corners, fav = {}, {}
    small = max(reference.n_faces, candidate.n_faces) <= _GATHER
    if small and _triangles_3d(reference) and _triangles_3d(candidate) and W & {*VOLUME_KEYS, "area_ratio",
                                                                                *NORMAL_KEYS}:
        corners = {"r": _corners(R, reference.faces), "c": _corners(C, candidate.faces)}
        fav = {k: cross(T1 - T0, T2 - T0) + 0.0 for k, (T0, T1, T2) in corners.items()}  # + 0: no -0.0
    # the vertex centroids, once each, for the volume (its origin), the radius and the centroid shift
    centre = {}
    if W & {*VOLUME_KEYS, "radius_ratio", "centroid_shift"} and len(R) and len(C):
        centre = {"r": _centroid(R), "c": _centroid(C)}
    if W & set(VOLUME_KEYS):
        if corners:
            vr, vc = (_closed_volume(corners[k], c, centre[k]) for k, c in (("r", cr), ("c", cc)))
        else:
            vr, vc = _volume(R, cr), _volume(C, cc)
        out["volume_reference"], out["volume_candidate"] = _times(vr, s, 3), _times(vc, s, 3)
        out["volume_ratio"] = _ratio(vc, vr)
    if "area_ratio" in W:
        if fav:
            out["area_ratio"] = _ratio(float(np.add.reduce(0.5 * row_norms(fav["c"]))),
                                       float(np.add.reduce(0.5 * row_norms(fav["r"]))))
        else:
            out["area_ratio"] = _ratio(_area(C, cc), _area(R, cr))
    if "length_ratio" in W:
        out["length_ratio"] = _ratio(_length(C, cc), _length(R, cr))
    if "enclosed_area_ratio" in W and not cr.has_faces and not cc.has_faces:
        out["enclosed_area_ratio"] = _ratio(_enclosed_area(C, cc.segments), _enclosed_area(R, cr.segments))
    if "radius_ratio" in W:
        out["radius_ratio"] = _ratio(_mean_radius(C, centre.get("c")), _mean_radius(R, centre.get("r")))
    if "centroid_shift" in W:
        shift = centre["c"] - centre["r"] if centre else C.mean(axis=0) - R.mean(axis=0)
        out["centroid_shift"] = _times(float(np.linalg.norm(shift)), s)
    if "bbox_diagonal_ratio" in W:
        out["bbox_diagonal_ratio"] = _ratio(bbox_diagonal(C), bbox_diagonal(R))
    moved = [k for k in want if k.endswith(("_displacement", "_displacement_rel"))]
    ends_r = None  # the reference's edge ends and mean edge length, for the _rel figures and roughness
    if moved and Vr.shape == Vc.shape:
        if any(k.endswith("_rel") for k in moved):
            ends_r = _edge_ends(R, cr.edges())
        out.update(_displacements(R, C, None if ends_r is None else ends_r[2], s))
    same_faces = reference.n_faces > 0 and reference.n_faces == candidate.n_faces
    if W & set(NORMAL_KEYS) and same_faces and Vr.shape[1] in (2, 3):
        out.update(_normal_figures(_face_angles(R, reference.faces, C, candidate.faces, fav.get("r"), fav.get("c"))))
    two = W & {"hausdorff", "mean_surface_distance", "hausdorff_relative", "hausdorff_sampling_bound"}
    want_ev = "ev" in W and same_faces and cr.has_faces and cc.has_faces
    if two or want_ev:
        index_r = ShapeIndex(R, cr)
        L = bbox_diagonal(R)
        if two:
            bound = bool(two - {"mean_surface_distance"})
            fig, _, back = two_sided(R, cr, C, cc, samples, index_r=index_r, refine=bound)
            out["hausdorff"] = _times(fig["hausdorff"], s)
            out["mean_surface_distance"] = _times(fig["mean_surface_distance"], s)
            out["hausdorff_relative"] = fig["hausdorff_relative"]
            out["hausdorff_sampling_bound"] = _times(fig["hausdorff_sampling_bound"], s)
            if want_ev:
                out["ev"] = _ev(C, cc, L, lambda used: back["vertex"][used])
        elif want_ev:
            out["ev"] = _ev(C, cc, L, lambda used: index_r.distance(C[used]))
    plan = _roughness_plan(cr) if cc is cr and {"roughness", "roughness_reference"} <= W else None
    if "roughness" in W:
        out["roughness"] = _roughness(C, cc, plan)
    if "roughness_reference" in W:
        out["roughness_reference"] = _roughness(R, cr, plan, ends_r)
    return {k: _clean(k, out.get(k)) for k in want}
