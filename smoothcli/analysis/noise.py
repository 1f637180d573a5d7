"""Reproducible noise for meshes, curves and point sets: the input that smoothing experiments start from.

One rule holds for every distribution: ``sigma`` is the root-mean-square length of the displacement of
a vertex that moves, in units of the shape's mean edge length (or of the coordinates with
``absolute=True``). Each vertex moves by a signed scalar ``s`` along a unit direction ``u``:
``x' = x + s u``.

- ``gaussian``: ``s ~ N(0, sigma)``.
- ``uniform``: ``s ~ U(-sigma sqrt(3), sigma sqrt(3))``, whose standard deviation is ``sigma``.
- ``impulsive``: a ``fraction`` of the vertices (chosen by the seed) move by exactly ``sigma``, with a
  random sign; the others stay. Use a larger ``sigma`` (say 1 to 3) for spike noise.

Directions (``direction=``):

- ``normal``: along the area-weighted vertex normal on a 3D surface; on a 2D curve along the in-plane
  normal (the tangent turned by 90 degrees); on a curve in 3 or more dimensions along a random unit
  direction perpendicular to the tangent. A vertex with no normal (isolated, or only in zero-area
  faces) moves along a random direction instead. A point set has no normal at all: ``ParameterError``.
- ``random``: isotropic, a unit direction drawn uniformly on the sphere S^(d-1) for each vertex.

The same ``seed`` gives the same output bit for bit (numpy's ``default_rng``; the scalar draws come
first, then the directions, always in that order).
"""
from __future__ import annotations

import math

import numpy as np

from smoothcli.errors import ParameterError
from smoothcli.mesh.geometry import row_norms

DISTRIBUTIONS = ("gaussian", "uniform", "impulsive")
DIRECTIONS = ("normal", "random")


def noise_scale(V, cells=None) -> float:
    """The length that a relative ``sigma`` is measured in.

    The mean edge length when the shape has edges; for a point set (no edges) the mean distance from
    each point to its nearest other point (scipy's cKDTree).

    Parameters
    ----------
    V : (n, d) array_like
    cells : connectivity accepted by :func:`smoothcli.mesh.cells.as_cells`, or None for points

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        For a single point without edges (no length to measure against).

    Examples
    --------
    >>> import numpy as np
    >>> noise_scale(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]), np.array([[0, 1], [1, 2]]))
    1.5
    >>> noise_scale(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]))  # nearest neighbours: 2, 1, 1
    1.3333333333333333
    """
    from smoothcli.mesh.cells import as_cells
    from smoothcli.mesh.geometry import mean_edge_length

    V = np.asarray(V, dtype=np.float64)
    c = as_cells(cells, len(V))
    if len(c.edges()):
        return mean_edge_length(V, c)
    if len(V) < 2:
        raise ParameterError("a relative sigma needs edges or at least two points; use absolute=True")
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(V).query(V, k=2)
    return float(dist[:, 1].mean())


def _random_unit(rng, n, d):
    """n unit vectors uniform on S^(d-1) (normalised Gaussians; a zero draw, probability 0, is redrawn
    as the first axis so that the output stays finite)."""
    g = rng.standard_normal((n, d))
    norm = np.linalg.norm(g, axis=1, keepdims=True)
    out = np.divide(g, norm, out=np.zeros_like(g), where=norm > 0)
    out[norm[:, 0] == 0, 0] = 1.0
    return out


def _dot_rows(a, b):
    """Row-wise dot products, one column at a time in a fixed order (einsum's and BLAS's sums follow
    the CPU's vector width: the noise would then depend on the machine in the last bit); the lengths
    are :func:`smoothcli.mesh.geometry.row_norms`, summed the same way."""
    out = a[:, 0] * b[:, 0]
    for k in range(1, a.shape[1]):
        out = out + a[:, k] * b[:, k]
    return out


def _curve_tangents(V, segments):
    """Unit tangent at each vertex from the segments touching it, or zero where there is none.

    The sum of the unit directions t of the vertex's segments of nonzero length, each turned to agree
    with a reference one's (t . t_ref >= 0; the reference: the segment to the neighbour of least
    index), normalised: for one or two segments the principal axis of sum(t t^T), exactly. It does
    not depend on how the segments are oriented or listed (up to the sign, which the normal-plane
    directions of :func:`_directions` do not see in 3D). Elementwise arithmetic only: the same bits
    on every machine (an eigen-solver's follow its LAPACK build and CPU).

    Examples
    --------
    >>> V = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    >>> np.round(_curve_tangents(V, np.array([[0, 1], [2, 1]])), 4).tolist()  # the last one as 2 -> 1 runs
    [[1.0, 0.0], [0.9239, 0.3827], [-0.7071, -0.7071]]
    """
    n, d = V.shape
    seg = segments[segments[:, 0] != segments[:, 1]]
    t = V[seg[:, 1]] - V[seg[:, 0]]
    length = row_norms(t)
    seg, t = seg[length > 0], t[length > 0] / length[length > 0, None]  # a point twice has no direction
    ends = np.concatenate([seg[:, 0], seg[:, 1]])
    others = np.concatenate([seg[:, 1], seg[:, 0]])
    dirs = np.concatenate([t, t])
    ref = np.zeros((n, d))
    order = np.lexsort((others, ends))  # by vertex, then by neighbour: the first is the reference
    starts = order[np.flatnonzero(np.r_[True, np.diff(ends[order]) != 0])] if len(ends) else order
    ref[ends[starts]] = dirs[starts]
    sign = np.where(_dot_rows(dirs, ref[ends]) < 0, -1.0, 1.0)
    tangent = np.zeros((n, d))
    np.add.at(tangent, ends, sign[:, None] * dirs)  # in segment order: a fixed order of sums
    norm = row_norms(tangent)[:, None]
    return np.divide(tangent, norm, out=np.zeros_like(tangent), where=norm > 0)


def _directions(V, c, direction, rng):
    """Unit direction per vertex for ``direction``; random where a normal does not exist."""
    n, d = V.shape
    rand = _random_unit(rng, n, d)  # always drawn, so the stream does not depend on the shape's kind
    if direction == "random":
        return rand
    if not c.has_faces and not c.has_segments:
        raise ParameterError("points have no normals; use direction='random' (--direction random)")
    if c.has_faces and d != 3:
        raise ParameterError(f"surface normals need 3D vertices, got {d}D; use direction='random' "
                             "(--direction random)")
    out = np.zeros_like(V)
    have = np.zeros(n, dtype=bool)
    if c.has_faces:
        from smoothcli.mesh.geometry import vertex_normals

        out = vertex_normals(V, c)
        have = np.linalg.norm(out, axis=1) > 0
    if c.has_segments:
        tangent = _curve_tangents(V, c.segments)
        on_curve = np.any(tangent != 0, axis=1) & ~have
        if d == 2:
            normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
        else:
            # a random direction in the normal (hyper)plane: project the tangent out of a random one
            normal = rand - _dot_rows(rand, tangent)[:, None] * tangent
            norm = row_norms(normal)[:, None]
            normal = np.divide(normal, norm, out=np.zeros_like(normal), where=norm > 1e-12)
            on_curve &= norm[:, 0] > 1e-12
        out[on_curve] = normal[on_curve]
        have |= on_curve
    out[~have] = rand[~have]
    return out


def add_noise(V, cells=None, sigma=0.2, absolute=False, distribution="gaussian", direction="normal",
              fraction=0.05, seed=None) -> np.ndarray:
    """Displace the vertices by reproducible random noise.

    Parameters
    ----------
    V : (n, d) array_like
        Vertex positions; not modified.
    cells : connectivity (faces, segments, both, or a Cells), or None for a point set
    sigma : float, >= 0
        RMS displacement of a moving vertex, in mean edge lengths (or in coordinate units with
        ``absolute``). For a point set the unit is the mean nearest-neighbour distance.
    absolute : bool
        Read ``sigma`` in coordinate units.
    distribution : {"gaussian", "uniform", "impulsive"}
        Law of the signed displacement (see the module docs); all three have RMS ``sigma``.
    direction : {"normal", "random"}
        Along the vertex normal (curves: perpendicular to the tangent), or isotropic.
    fraction : float in (0, 1]
        For ``impulsive``: the share of vertices that move, ``max(1, floor(fraction * n + 0.5))``
        of them.
    seed : int or None
        Same seed, same output, bit for bit.

    Returns
    -------
    (n, d) float64 array
        New positions.

    Raises
    ------
    ParameterError
        sigma < 0, fraction outside (0, 1], an unknown distribution or direction, ``normal`` on a
        point set or on a surface that is not 3D.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> W = add_noise(V, np.array([[0, 1, 2]]), sigma=0.1, seed=1)
    >>> np.allclose(W[:, :2], V[:, :2])  # a flat triangle moves along its normal, z
    True
    >>> np.array_equal(W, add_noise(V, np.array([[0, 1, 2]]), sigma=0.1, seed=1))
    True
    """
    from smoothcli.mesh.cells import as_cells

    sigma = float(sigma)
    fraction = float(fraction)
    if not math.isfinite(sigma) or sigma < 0:
        raise ParameterError(f"sigma must be a finite number >= 0, got {sigma}")
    if not (0 < fraction <= 1):
        raise ParameterError(f"fraction must be in (0, 1], got {fraction}")
    if distribution not in DISTRIBUTIONS:
        raise ParameterError(f"distribution must be one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}")
    if direction not in DIRECTIONS:
        raise ParameterError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] < 2:
        raise ParameterError(f"vertices must be an (n, d) array with d >= 2, got shape {V.shape}")
    n, d = V.shape
    c = as_cells(cells, n)
    if direction == "normal" and not c.has_faces and not c.has_segments:
        raise ParameterError("points have no normals; use direction='random' (--direction random)")
    if n == 0:
        return V.copy()
    scale = sigma if absolute else sigma * noise_scale(V, c)
    rng = np.random.default_rng(seed)
    if distribution == "gaussian":
        s = rng.normal(0.0, 1.0, n) * scale
    elif distribution == "uniform":
        s = rng.uniform(-math.sqrt(3.0), math.sqrt(3.0), n) * scale
    else:
        m = max(1, math.floor(fraction * n + 0.5))
        chosen = rng.choice(n, size=m, replace=False)
        s = np.zeros(n)
        s[chosen] = np.where(rng.random(m) < 0.5, -scale, scale)
    u = _directions(V, c, direction, rng)
    return V + s[:, None] * u


def file_seed(seed, key):
    """The seed of the file at relative path ``key`` in a batch run with ``seed``: derived from both
    (SHA-256 of the path), so that every file of a folder gets its own noise and the batch is
    reproducible whatever the order or the number of jobs. ``key`` None (a file named on the command
    line) or ``seed`` None: ``seed`` unchanged.

    Examples
    --------
    >>> file_seed(7, "sub/a.ply") == file_seed(7, "sub/a.ply") != file_seed(7, "sub/b.ply")
    True
    >>> file_seed(7, None), file_seed(None, "a.ply")
    (7, None)
    """
    if seed is None or key is None:
        return seed
    import hashlib

    digest = hashlib.sha256(key.encode("utf-8")).digest()
    return [int(seed) & (2**64 - 1), int.from_bytes(digest[:8], "little")]


def noise_shape(shape, sigma=0.2, absolute=False, distribution="gaussian", direction="normal", fraction=0.05,
                seed=None, file_key=None):
    """:func:`add_noise` on a :class:`~smoothcli.mesh.shape.Shape` (faces and polylines): the transform of
    ``smoothcli noise``. A file found in a source directory (``file_key``: its relative path) gets the
    seed :func:`file_seed` derives from ``seed`` and that path: the files of a folder differ, and the
    output does not depend on the order or the number of jobs.

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.mesh.shape import Shape
    >>> s = Shape(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    >>> noise_shape(s, sigma=0.1, seed=3).vertices.shape
    (3, 3)
    >>> a, b = (noise_shape(s, sigma=0.1, seed=3, file_key=k).vertices for k in ("a.ply", "b.ply"))
    >>> bool(np.array_equal(a, b))
    False
    """
    cells = shape.cells() if (shape.n_faces or shape.lines) else None
    V = add_noise(shape.vertices, cells, sigma=sigma, absolute=absolute, distribution=distribution,
                  direction=direction, fraction=fraction, seed=file_seed(seed, file_key))
    return shape.with_vertices(V)
