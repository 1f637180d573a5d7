"""Exact distances from points to a shape, and the two-sided surface distances built on them.

:class:`ShapeIndex` answers nearest-primitive queries (triangles, else segments, else points) exactly;
:func:`distance_to_shape` gives the distance of each point (what heat maps colour);
:func:`one_sided_distance` and :func:`surface_distances` give the Hausdorff and mean surface distances
by branch and bound with proven per-face upper bounds (see :mod:`smoothcli.analysis.metrics` for the
definitions that ``smoothcli metrics`` reports).

How a query is answered exactly: every primitive is covered by sample points (its centroid, or the
centroids of the pieces of a longest-side bisection when it is bigger than the typical primitive), each
within a known radius of every point of its piece. Samples are grouped in bands of a factor 2 in radius,
one scipy ``cKDTree`` per band. The k nearest samples of a query name candidate primitives, whose
distances are computed exactly (the closest point by Voronoi region, Ericson 2005); a sample farther
than ``best + r`` (``r`` its band's largest radius) cannot hide a nearer point, so the search of a band
ends once its k-th sample is that far, k growing (x4, up to every sample) until it is. A small 3D
mesh (:data:`BLOCKED_UP_TO`) where numba is loaded skips the trees: a compiled scan over its triangles
in spatially sorted blocks and groups of blocks, each in a known box (each triangle within a known
radius of its centroid), skips whatever cannot come nearer than the best so far and measures the rest
(the same distances). The branch and bound's per-triangle bounds (:func:`_leaf_bounds`) are compiled
wherever the other shape is one group of 3D triangles measured by the compiled kernels (small or
not), operation for operation.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from smoothcli.analysis.metric_keys import DEFAULT_SAMPLES
from smoothcli.backend import policy
from smoothcli.errors import ParameterError
from smoothcli.mesh.cells import as_cells
from smoothcli.mesh.geometry import as_vertices as _as_V
from smoothcli.mesh.geometry import bbox_diagonal, cross, lumped_mass, row_norms, triangle_areas, unit_scale

# Triangles from which a search imports numba for its compiled refinement (about 0.3 s once, what
# one search over a few thousand triangles costs); below, only when numba is already loaded.
COMPILED_FROM = 20_000
_PAIRS = 1 << 18  # (point, primitive) pairs handled at once: bounds the temporaries
_K0 = 8  # nearest samples asked for first
_PILOT = 1024  # points of the trial that chooses the first k for a big search
_MAX_PIECES = 4096  # most covering pieces of one primitive (a huge one then has larger pieces)
_PARALLEL = 16_384  # queries from which the tree search uses every core
_WIDE = 16.0  # a sliver's covering pieces are at most about this many times as long as it is wide
_SLIVER = 1e-12  # Gram determinant at most this x g00 g11: the triangle is measured by its sides
# A 3D triangle mesh of at most this many triangles, searched where numba is loaded, is scanned by a
# compiled pruned search over blocks of its triangles (ShapeIndex._blocks) rather than KD-trees: at
# this size the scan is as quick as the trees' queries, and it spares building them and importing
# scipy.spatial (~0.3 s beyond what numba imports, much of what a batch of small pairs spends).
BLOCKED_UP_TO = 4096
_BLOCK = 8  # triangles per block of the blocked search, and blocks per group


def _ratio(a, b):
    """a / b, or None when either is missing or b is zero."""
    if a is None or b is None or b == 0 or not math.isfinite(a) or not math.isfinite(b):
        return None
    return float(a / b)


def _dot(x, y):
    return np.einsum("...i,...i->...", x, y)


# The corner mean of many small faces, as X.mean(axis=1) computes it (a sum in order over the short
# axis), bit for bit, without its per-call overhead (with geometry.row_norms for their side lengths):
# they run on every face of every pair measured.


def _corner_mean(X):
    """``X.mean(axis=1)`` of (n, k, d) corners."""
    s = X[:, 0].copy()
    for j in range(1, X.shape[1]):
        s += X[:, j]
    return s / X.shape[1]


# --- exact distances to primitives ----------------------------------------------------------------


def _segment_dist2(q, u, v):
    e = v - u
    w = q - u
    ee = _dot(e, e)
    t = _dot(w, e) / np.where(ee > 0, ee, 1.0)
    t = np.clip(np.where(ee > 0, t, 0.0), 0.0, 1.0)
    r = w - t[..., None] * e
    return _dot(r, r)


def point_triangle_distance(Q, A, B, C) -> np.ndarray:
    """Exact distance from points to triangles in any dimension, robust to degenerate triangles.

    The nearest point is either the projection onto the triangle's plane (when it falls inside) or
    on one of the three sides; a degenerate triangle (a segment or a point, e.g. ``C == B``) uses
    its sides only. Arrays broadcast: ``Q`` (..., d) against ``A, B, C`` (..., d). This is the
    brute-force reference; :class:`ShapeIndex` answers the same question for many triangles at once.

    Examples
    --------
    >>> import numpy as np
    >>> A, B, C = np.array([0., 0, 0]), np.array([1., 0, 0]), np.array([0., 1, 0])
    >>> point_triangle_distance(np.array([[0.2, 0.2, 3], [2, 0, 0], [-3, -4, 0]]), A, B, C).tolist()
    [3.0, 1.0, 5.0]
    >>> float(point_triangle_distance(np.array([0.5, 2, 0]), A, B, B))  # a segment
    2.0
    """
    Q, A, B, C = (np.asarray(x, dtype=np.float64) for x in (Q, A, B, C))
    d2 = np.minimum(np.minimum(_segment_dist2(Q, A, B), _segment_dist2(Q, B, C)), _segment_dist2(Q, C, A))
    e0, e1, w = B - A, C - A, Q - A
    g00, g01, g11 = _dot(e0, e0), _dot(e0, e1), _dot(e1, e1)
    r0, r1 = _dot(w, e0), _dot(w, e1)
    det = g00 * g11 - g01 * g01
    proper = det > _SLIVER * g00 * g11  # not a sliver: the plane projection is well conditioned
    safe = np.where(proper, det, 1.0)
    s = (g11 * r0 - g01 * r1) / safe
    t = (g00 * r1 - g01 * r0) / safe
    inside = proper & (s >= 0) & (t >= 0) & (s + t <= 1)
    if np.any(inside):
        r = w - s[..., None] * e0 - t[..., None] * e1
        d2 = np.where(inside, np.minimum(d2, _dot(r, r)), d2)
    return np.sqrt(d2)


def _columns(g, key, ids):
    """The coordinates of ``g[key]`` (stored one contiguous array per axis) of primitives ``ids``."""
    return [c.take(ids) for c in g[key]]


def _triangle_dist2(g, q, ids):
    """Squared distances from points ``q`` (p, d) to triangles ``ids`` (p,) of group ``g``:
    Ericson's closest point by Voronoi region, then the residual computed directly (so a point on
    the triangle measures 0 to rounding, and a corner exactly 0). Arrays one per axis: numpy's
    fastest path for these short rows."""
    w = [q[:, j] - x for j, x in enumerate(_columns(g, "a", ids))]
    e0, e1 = _columns(g, "e0", ids), _columns(g, "e1", ids)
    d1 = sum(x * y for x, y in zip(w, e0, strict=True))
    d2 = sum(x * y for x, y in zip(w, e1, strict=True))
    g00, g01, g11 = g["g00"].take(ids), g["g01"].take(ids), g["g11"].take(ids)
    d3, d4, d5, d6 = d1 - g00, d2 - g01, d1 - g01, d2 - g11  # against p - b and p - c
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    inv = 1.0 / (g00 * g11 - g01 * g01)
    u, v = vb * inv, vc * inv  # interior: barycentric weights of b and c
    # the regions in reverse order of Ericson's tests, so that the first test that holds wins
    m = (va <= 0) & (d4 >= d3) & (d5 >= d6)  # side bc
    t = (d4 - d3) / (g00 - 2.0 * g01 + g11)
    u, v = np.where(m, 1.0 - t, u), np.where(m, t, v)
    m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # side ac
    u, v = np.where(m, 0.0, u), np.where(m, d2 / g11, v)
    m = (d6 >= 0) & (d5 <= d6)  # corner c
    u, v = np.where(m, 0.0, u), np.where(m, 1.0, v)
    m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # side ab
    u, v = np.where(m, d1 / g00, u), np.where(m, 0.0, v)
    m = (d3 >= 0) & (d4 <= d3)  # corner b
    u, v = np.where(m, 1.0, u), np.where(m, 0.0, v)
    m = (d1 <= 0) & (d2 <= 0)  # corner a
    u, v = np.where(m, 0.0, u), np.where(m, 0.0, v)
    r2 = sum((x - u * y - v * z) ** 2 for x, y, z in zip(w, e0, e1, strict=True))
    if g["plane"]:  # inside, the distance to the plane is exact to rounding even for a sliver,
        # whose barycentric weights lose digits (1 / its angle): along the unit normal in 3D, 0 in 2D
        inside = (u > 0) & (v > 0) & (u + v < 1)
        h = sum(x * y for x, y in zip(w, _columns(g, "normal", ids), strict=True)) if len(w) == 3 else 0.0
        r2 = np.where(inside, np.minimum(r2, h * h), r2)
    return r2


def _segment_group_dist2(g, q, ids):
    w = [q[:, j] - x for j, x in enumerate(_columns(g, "a", ids))]
    e0 = _columns(g, "e0", ids)
    t = np.clip(sum(x * y for x, y in zip(w, e0, strict=True)) * g["inv00"].take(ids), 0.0, 1.0)
    return sum((x - t * y) ** 2 for x, y in zip(w, e0, strict=True))


# --- covering samples -----------------------------------------------------------------------------


def _triangle_pieces(A, B, C, owner, limit):
    """Sample points covering triangles, each point of a triangle within ``limit[owner]`` of one:
    the centres of the cells of a grid laid along the triangle's longest side (cells of the
    bounding rectangle that miss the triangle are skipped), and the cells' half diagonals. A sliver
    gets one row of cells, so its pieces number about its length over ``limit``, not its square."""
    lab, lbc, lca = _dot(B - A, B - A), _dot(C - B, C - B), _dot(A - C, A - C)
    # rotate each triangle so that its longest side is (A, B): C then projects inside it
    rot1 = (lbc > lab) & (lbc >= lca)
    rot2 = ~rot1 & (lca > lab)
    A, B, C = (np.where(rot1[:, None], B, np.where(rot2[:, None], C, A)),
               np.where(rot1[:, None], C, np.where(rot2[:, None], A, B)),
               np.where(rot1[:, None], A, np.where(rot2[:, None], B, C)))
    base = B - A
    L = np.sqrt(_dot(base, base))
    ub = base / L[:, None]
    p = _dot(C - A, ub)  # where C projects on the base, in [0, L]
    up = (C - A) - p[:, None] * ub
    H = np.sqrt(_dot(up, up))
    uh = up / np.where(H > 0, H, 1.0)[:, None]
    lim = limit[owner]
    n_h = np.maximum(np.ceil(H / (math.sqrt(2.0) * lim)), 1)
    ch = H / n_h
    n_s = np.maximum(np.ceil(L / (2.0 * np.sqrt(np.maximum(lim * lim - ch * ch / 4, lim * lim / 2)))), 1)
    cs = L / n_s
    n_s, n_h = n_s.astype(np.int64), n_h.astype(np.int64)
    cells = n_s * n_h
    j = np.repeat(np.arange(len(A)), cells)
    q = np.arange(len(j)) - np.repeat(np.cumsum(cells) - cells, cells)
    i_h, i_s = q // n_s[j], q % n_s[j]
    s0, t0 = i_s * cs[j], i_h * ch[j]
    frac = np.divide(t0, H[j], out=np.zeros_like(t0), where=H[j] > 0)
    # the triangle's widest section in a row of cells is at the row's bottom, t0
    hit = (p[j] * frac <= s0 + cs[j]) & (L[j] - (L[j] - p[j]) * frac >= s0)
    j, s0, t0 = j[hit], s0[hit], t0[hit]
    centre = A[j] + (s0 + cs[j] / 2)[:, None] * ub[j] + (t0 + ch[j] / 2)[:, None] * uh[j]
    return centre, owner[j], 0.5 * np.sqrt(cs[j] ** 2 + ch[j] ** 2)


def _segment_pieces(A, B, owner, limit):
    """Midpoints and half-lengths of equal pieces of segments, each of radius at most ``limit[owner]``."""
    length = np.sqrt(_dot(B - A, B - A))
    lim = limit[owner]
    cuts = np.maximum(np.ceil(length / np.where(lim > 0, 2.0 * lim, 1.0)), 1).astype(np.int64)
    cuts = np.where(length > 2.0 * lim, cuts, 1)
    j = np.repeat(np.arange(len(A)), cuts)
    step = np.arange(len(j)) - np.repeat(np.cumsum(cuts) - cuts, cuts)
    t = (step + 0.5) / cuts[j]
    pts = A[j] + t[:, None] * (B[j] - A[j])
    return pts, owner[j], (length / (2.0 * cuts))[j]


# --- the index ------------------------------------------------------------------------------------


def _kernel_geometry(g):
    """What every compiled kernel reads of a group of 3D triangles (see ``_distance_numba``)."""
    return g["a"], g["e0"], g["e1"], g["g00"], g["g01"], g["g11"], g["normal"]


def _triangle_spheres(a, e0, e1):
    """Each triangle's centroid and the largest distance from it to a corner: the whole triangle
    lies within that radius of it."""
    centre = a + (e0 + e1) / 3.0
    radius = _dot(a - centre, a - centre)
    for x in (a + e0 - centre, a + e1 - centre):
        np.maximum(radius, _dot(x, x), out=radius)
    return centre, np.sqrt(radius)


class ShapeIndex:
    """Exact nearest-distance queries to a shape: its triangles and segments, else its points.

    A point is a segment of length 0; a degenerate (sliver) triangle is measured by its three sides.
    See the module notes for how the search is made exact whatever the shape (slivers, high-valence
    fans, huge and tiny triangles side by side, far points).

    Parameters
    ----------
    V : (n, d) array
    cells : connectivity (faces, segments or both); without any, the vertices are the shape.

    Examples
    --------
    >>> import numpy as np
    >>> idx = ShapeIndex(np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    >>> idx.distance(np.array([[0.25, 0.25, 2.0], [1.0, 1.0, 0.0]])).round(12).tolist()
    [2.0, 0.707106781187]
    """

    def __init__(self, V, cells=None):
        V = _as_V(V)
        c = as_cells(cells, len(V))
        self.dim = V.shape[1]
        tri = c.triangles() if c.has_faces else np.zeros((0, 3), dtype=np.int64)
        seg = [c.segments] if c.has_segments else []
        # the primitive id of each (fan) triangle of ``cells``, -1 for a sliver (measured by its sides)
        self.triangle_ids = np.arange(len(tri))
        if len(tri):
            e0, e1 = V[tri[:, 1]] - V[tri[:, 0]], V[tri[:, 2]] - V[tri[:, 0]]
            g00, g01, g11 = _dot(e0, e0), _dot(e0, e1), _dot(e1, e1)
            proper = g00 * g11 - g01 * g01 > _SLIVER * g00 * g11
            if not proper.all():
                self.triangle_ids = np.where(proper, np.cumsum(proper) - 1, -1)
                bad = tri[~proper]
                seg.append(np.concatenate([bad[:, [0, 1]], bad[:, [1, 2]], bad[:, [2, 0]]]))
                tri, e0, e1, g00, g01, g11 = (x[proper] for x in (tri, e0, e1, g00, g01, g11))
        if not len(tri) and not sum(len(s) for s in seg):
            i = np.flatnonzero(c.referenced()) if (c.has_faces or c.has_segments) else np.arange(len(V))
            seg = [np.column_stack([i, i])]  # a point set
        seg = np.concatenate(seg) if seg else np.zeros((0, 2), dtype=np.int64)
        if not len(tri) and not len(seg):
            raise ParameterError("cannot measure distances to a shape with no vertices")
        self.groups = []
        self.compiled = None  # the compiled refinement: not chosen yet (see _kernel)
        if len(tri):
            group = {"kind": "triangle", "n": len(tri), "a": V[tri[:, 0]], "e0": e0, "e1": e1,
                     "g00": g00, "g01": g01, "g11": g11, "dist2": _triangle_dist2}
            group["plane"] = self.dim in (2, 3)
            if self.dim == 3:
                nrm = cross(e0, e1)  # np.cross's bits, in C order (einsum's sums, as in _dot, follow the layout)
                group["normal"] = nrm / np.sqrt(_dot(nrm, nrm))[:, None]
            self.groups.append(group)
        if len(seg):
            a, e0 = V[seg[:, 0]], V[seg[:, 1]] - V[seg[:, 0]]
            g00 = _dot(e0, e0)
            self.groups.append({"kind": "segment", "n": len(seg), "a": a, "e0": e0,
                                "inv00": np.divide(1.0, g00, out=np.zeros_like(g00), where=g00 > 0),
                                "dist2": _segment_group_dist2})
        # Primitives are numbered across groups: group j holds ids offsets[j] .. offsets[j + 1] - 1.
        self.offsets = np.cumsum([0] + [g["n"] for g in self.groups])
        self._scan = self._blocked_search()
        self.blocks = self._blocks() if self._scan is not None else None
        if self.blocks is None:
            from scipy.spatial import cKDTree

            self.trees = self._covering_trees(V, cKDTree)
        else:
            self.trees = []
        for g in self.groups:  # from here on, one contiguous array per axis (see _triangle_dist2)
            for key in ("a", "e0", "e1", "normal"):
                if key in g:
                    g[key] = tuple(np.ascontiguousarray(g[key][:, j]) for j in range(self.dim))

    def _blocked_search(self):
        """The compiled blocked search, when this shape takes it (see :data:`BLOCKED_UP_TO`), or None."""
        if self.dim != 3 or len(self.groups) != 1 or self.groups[0]["kind"] != "triangle":
            return None
        if self.groups[0]["n"] > BLOCKED_UP_TO or self._kernel(self.groups[0]) is None:
            return None
        from smoothcli.analysis._distance_numba import nearest_blocked

        return nearest_blocked

    def _blocks(self):
        """The hierarchy the compiled blocked scan reads (``_distance_numba.block_hierarchy``: the
        triangles in spatially sorted blocks of :data:`_BLOCK`, groups of :data:`_BLOCK` blocks)."""
        from smoothcli.analysis._distance_numba import block_hierarchy

        g = self.groups[0]
        return block_hierarchy(*(np.ascontiguousarray(g[k]) for k in ("a", "e0", "e1")), _BLOCK)

    def _covering_trees(self, V, cKDTree):
        """One cKDTree per band of sample radii (factor 2 apart), largest first."""
        parts = []  # (group index, centres, owners, radii)
        for gi, g in enumerate(self.groups):
            a, e0 = g["a"], g["e0"]
            if g["kind"] == "triangle":
                centre, radius = _triangle_spheres(a, e0, g["e1"])
            else:
                centre, radius = a + e0 / 2.0, np.sqrt(_dot(e0, e0)) / 2.0
            parts.append((gi, centre, radius))
        # Primitives bigger than delta (the 95th percentile of the radii, at most 1/25 of the
        # bounding-box diagonal) are covered by pieces of radius at most delta, at most _MAX_PIECES
        # of them each.
        allr = np.concatenate([r for _, _, r in parts])
        diag = bbox_diagonal(V)
        delta = min(float(np.quantile(allr, 0.95)), diag / 25)
        if not delta > 0:
            delta = float(allr.max()) or 1.0
        samples = []
        for gi, centre, radius in parts:
            g = self.groups[gi]
            limit = np.full(g["n"], delta)
            if g["kind"] == "triangle":
                # A sliver gets pieces about as long as _WIDE times its width, not delta: among many
                # slivers side by side (a fan), a search then measures the few nearest ones only.
                width = np.sqrt(np.maximum(g["g00"] * g["g11"] - g["g01"] ** 2, 0.0)) / np.sqrt(
                    np.maximum(np.maximum(g["g00"], g["g11"]), g["g00"] - 2 * g["g01"] + g["g11"]))
                limit = np.clip(_WIDE * width, delta / 64, delta)
            big = np.flatnonzero(radius > limit)
            small = np.flatnonzero(radius <= limit)
            samples.append((gi, centre[small], small, radius[small]))
            if len(big):
                # a triangle's pieces number about 2 (r / limit)^2 (a sliver's r / limit), a
                # segment's r / limit
                power = 0.5 if g["kind"] == "triangle" else 1.0
                limit[big] = np.maximum(limit[big], radius[big] / (_MAX_PIECES / 2) ** power)
                a, e0 = g["a"][big], g["e0"][big]
                if g["kind"] == "triangle":
                    pts, own, rad = _triangle_pieces(a, a + e0, a + g["e1"][big], big, limit)
                else:
                    pts, own, rad = _segment_pieces(a, a + e0, big, limit)
                samples.append((gi, pts, own, rad))
        trees = []
        for gi in range(len(self.groups)):
            mine = [s for s in samples if s[0] == gi and len(s[1])]
            pts = np.concatenate([s[1] for s in mine])
            own = np.concatenate([s[2] for s in mine])
            rad = np.concatenate([s[3] for s in mine])
            with np.errstate(divide="ignore"):
                band = np.clip(np.floor(np.log2(delta / rad)), -20, 8).astype(np.int64)  # r = 0: last band
            # A band too small to repay its own search joins the band of larger radii before it.
            kept = []
            for b in np.unique(band):  # larger radii first
                if kept and np.count_nonzero(band == b) < max(64, len(band) // 20):
                    band[band == b] = kept[-1]
                else:
                    kept.append(b)
            for b in kept:
                sel = np.flatnonzero(band == b)
                trees.append({"group": gi, "tree": cKDTree(pts[sel]), "m": len(sel),
                              "owner": np.append(own[sel], 0), "radius": np.append(rad[sel], 0.0),
                              "rmax": float(rad[sel].max())})
        trees.sort(key=lambda t: -t["m"])  # the biggest band first gives good bounds early
        return trees

    # --- queries ----------------------------------------------------------------------------------

    def compiled_triangles(self):
        """The geometry arguments of the compiled kernels when this shape is one group of 3D triangles
        measured by them, else None."""
        if len(self.groups) != 1 or self._kernel(self.groups[0]) is None:
            return None
        return _kernel_geometry(self.groups[0])

    def pair_distance(self, P, ids) -> np.ndarray:
        """Exact distance from each point ``P[i]`` to the primitive ``ids[i]`` (ids from :meth:`nearest`).

        Examples
        --------
        >>> import numpy as np
        >>> idx = ShapeIndex(np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
        >>> idx.pair_distance(np.array([[0.2, 0.2, -3.0]]), np.array([0])).tolist()
        [3.0]
        """
        return np.sqrt(self._pair_dist2(_as_V(P), ids))

    def _pair_dist2(self, P, ids) -> np.ndarray:
        """The squared distances of :meth:`pair_distance`, exactly as the searches compute them."""
        ids = np.asarray(ids, dtype=np.int64)
        out = np.empty(len(P))
        if len(self.groups) == 1:
            g = self.groups[0]
            kernel = self._kernel(g)
            if kernel is not None:  # the compiled measure of one candidate per point: its distance
                out.fill(np.inf)
                n = len(P)
                kernel(P, np.arange(n), np.zeros((n, 1)), np.arange(n).reshape(n, 1), np.zeros(n), ids,
                       *_kernel_geometry(g), out, np.zeros(n, dtype=np.int64), 0)
                return out
            for lo in range(0, len(P), _PAIRS):
                sl = slice(lo, lo + _PAIRS)
                out[sl] = g["dist2"](g, P[sl], ids[sl])
            return out
        gid = np.searchsorted(self.offsets, ids, side="right") - 1
        for gi, g in enumerate(self.groups):
            sel = np.flatnonzero(gid == gi)
            for lo in range(0, len(sel), _PAIRS):
                s = sel[lo:lo + _PAIRS]
                out[s] = g["dist2"](g, P[s], ids[s] - self.offsets[gi])
        return out

    def distance(self, P) -> np.ndarray:
        """Exact distance from each point of ``P`` ((p, d) array) to the shape."""
        return self.nearest(P)[0]

    def nearest(self, P, seed=None):
        """Exact distance from each point of ``P`` ((p, d) array) to the shape, and the id of a
        nearest primitive (for :meth:`pair_distance`). ``seed``: a primitive id per point, likely
        near it (a neighbour's nearest one): its distance bounds the search from the start, which
        then visits fewer samples (the answer is the same distance)."""
        P = _as_V(P)
        if P.shape[1] != self.dim:
            raise ParameterError(f"points are {P.shape[1]}D, the shape is {self.dim}D")
        if not np.isfinite(P).all():  # no search has a nearest primitive for them
            raise ParameterError("points with NaN or infinite coordinates have no distance to a shape")
        best2 = np.full(len(P), np.inf)  # squared distances
        arg = np.zeros(len(P), dtype=np.int64)
        if self.blocks is not None:
            seed = np.full(len(P), -1, dtype=np.int64) if seed is None else np.asarray(seed, dtype=np.int64)
            g = self.groups[0]
            self._scan(np.ascontiguousarray(P), seed, *self.blocks, *_kernel_geometry(g), best2, arg)
            return np.sqrt(best2), arg
        if seed is not None:  # -1: no seed for that point
            seed = np.asarray(seed, dtype=np.int64)
            has = np.flatnonzero(seed >= 0)
            best2[has] = self._pair_dist2(P[has], seed[has])
            arg[has] = seed[has]
        for t in self.trees:
            self._search(t, P, best2, arg)
        return np.sqrt(best2), arg

    def _search(self, t, P, best2, arg):
        """Improve ``best2``/``arg`` with every primitive of tree ``t`` that can beat them."""
        g, tree, m, rmax = self.groups[t["group"]], t["tree"], t["m"], t["rmax"]
        todo, k = np.arange(len(P)), min(self._first_k(t, P, best2), m)
        seen = np.full(len(P), -np.inf)  # distance of the last sample measured, per point
        while todo.size:
            # Samples farther than best + rmax cannot hold a nearer point: search within that bound
            # (one bound per chunk of points, kept in their order: neighbours in a file are mostly
            # neighbours in space, and a tree searched in that order stays in the cache).
            reach = np.sqrt(best2[todo]) + rmax
            step = max(1, _PAIRS // k)
            left = []
            for lo in range(0, todo.size, step):
                idx = todo[lo:lo + step]
                bound = float(reach[lo:lo + step].max())
                bound = bound * (1 + 1e-9) + 1e-300 if math.isfinite(bound) else np.inf
                dk, ik = tree.query(P[idx], k=k, distance_upper_bound=bound,
                                    workers=-1 if len(idx) >= _PARALLEL else 1)
                dk, ik = dk.reshape(len(idx), k), ik.reshape(len(idx), k)
                fresh = dk >= seen[idx, None]  # not measured before (ties at the last distance again)
                if np.isinf(seen[idx[0]]):  # a first round: the nearest sample first, for a bound
                    self._measure(t, g, P, idx, dk[:, :1], ik[:, :1], best2, arg)
                    fresh[:, 0] = False
                self._measure(t, g, P, idx, np.where(fresh, dk, np.inf), ik, best2, arg)
                if k < m:  # all k found within the bound: more may hide beyond, within best + rmax
                    more = np.isfinite(dk[:, -1]) & (dk[:, -1] - rmax < np.sqrt(best2[idx]))
                    seen[idx[more]] = dk[more, -1]
                    left.append(idx[more])
            todo = np.concatenate(left) if left else np.zeros(0, dtype=np.int64)
            k = min(4 * k, m)

    def _first_k(self, t, P, best2):
        """How many samples to ask for first: _K0, or 4 x _K0 when a trial on a few of many points
        shows that most would need a second round (a dense mesh whose k nearest samples all lie
        within the covering radius): one round of 4k costs less than a round of k and one of 4k."""
        if len(P) < 64 * _PILOT or t["m"] <= 4 * _K0:
            return _K0
        some = np.arange(0, len(P), len(P) // _PILOT)
        dk, ik = t["tree"].query(P[some], k=_K0)
        trial = best2[some].copy()
        self._measure(t, self.groups[t["group"]], P[some], np.arange(len(some)), dk[:, :1], ik[:, :1], trial,
                      np.zeros(len(some), dtype=np.int64))
        more = dk[:, -1] - t["rmax"] < np.sqrt(trial)
        return 4 * _K0 if np.mean(more) > 0.5 else _K0

    def _kernel(self, g):
        """The compiled refinement for 3D triangles (numba), or None: the numpy form. Taken when
        numba is already loaded in the process, or the shape is big enough to repay importing it."""
        if g["kind"] != "triangle" or self.dim != 3 or self.compiled is False:
            return None
        if self.compiled is None:
            self.compiled = False
            if policy.mode() != "scipy" and policy.numba_available() and (
                    "numba" in sys.modules or g["n"] >= COMPILED_FROM):
                try:
                    from smoothcli.analysis._distance_numba import measure_triangles
                except Exception:  # a broken numba install: the numpy form
                    return None
                self.compiled = measure_triangles
        return self.compiled or None

    def _measure(self, t, g, P, idx, dk, ik, best2, arg):
        """Exact distances from ``P[idx]`` to the primitives of the samples ``ik`` (``dk`` their
        distances, inf to skip) that could beat ``best2`` (a piece lies within its radius of its
        sample), into ``best2`` and ``arg``."""
        kernel = self._kernel(g)
        if kernel is not None:
            kernel(P, idx, dk, ik, t["radius"], t["owner"], *_kernel_geometry(g), best2, arg,
                   int(self.offsets[t["group"]]))
            return
        need = dk - t["radius"][ik] < np.sqrt(best2[idx])[:, None]
        row, col = np.nonzero(need)
        if not row.size:
            return
        prim = t["owner"][ik[row, col]]
        d2 = g["dist2"](g, P[idx[row]], prim)
        start = np.flatnonzero(np.concatenate([[True], row[1:] != row[:-1]]))
        low = np.minimum.reduceat(d2, start)
        rows = idx[row[start]]
        # the first pair of each row that attains its minimum names the primitive
        hit = np.flatnonzero(d2 == np.repeat(low, np.diff(np.append(start, len(d2)))))
        first = hit[np.concatenate([[True], row[hit[1:]] != row[hit[:-1]]])]
        better = low < best2[rows]
        best2[rows[better]] = low[better]
        arg[rows[better]] = self.offsets[t["group"]] + prim[first[better]]


def compiles(triangles: int) -> bool:
    """Whether :func:`preload` of a run measuring ``triangles`` in all loads the compiled kernels
    (numba's import and first load, ~0.6 s)."""
    return triangles >= COMPILED_FROM and policy.mode() != "scipy" and policy.numba_available()


def preload(triangles: int = 0, largest: int | None = None) -> None:
    """Import what distance searches need (before forking workers: each then has it at no cost):
    the compiled kernels when a run measures at least :data:`COMPILED_FROM` triangles in all (their
    import then pays for itself), and scipy's KD-tree unless those kernels will search every shape
    (the ``largest`` has at most :data:`BLOCKED_UP_TO` triangles; None: not known).

    Examples
    --------
    >>> preload()
    >>> "scipy.spatial" in sys.modules
    True
    """
    compiled = False
    if compiles(triangles):
        try:
            import smoothcli.analysis._distance_numba  # noqa: F401

            # a search, a pair distance and a leaf's bounds on a tetrahedron load the kernels here,
            # once, not in every forked worker
            tet = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
            index = ShapeIndex(tet, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
            index.nearest(tet + 0.5, seed=np.array([0, 1, -1, 2]))
            index.pair_distance(tet, np.arange(4))
            _leaf_bounds(tet[[[0, 1, 2]]], np.zeros((1, 3)), np.zeros((1, 3), dtype=np.int64), np.ones(1), index,
                         0.0, (np.zeros(1), np.zeros(1, dtype=np.int64)))
            compiled = True
        except Exception:  # a broken numba install: the numpy form
            pass
    if not (compiled and largest is not None and largest <= BLOCKED_UP_TO):
        import scipy.spatial  # noqa: F401


def distance_to_shape(points, V, cells=None) -> np.ndarray:
    """Exact distance from each point to a shape (its triangles, else segments, else points).

    This is what ``smoothcli metrics --heatmap`` writes per vertex (``points`` = the candidate's
    vertices, ``V, cells`` = the reference) and what a heat map of a mesh colours. The computation
    runs on coordinates divided by a power of two (:func:`unit_scale`, exact), so it neither
    underflows nor overflows at extreme scales.

    Parameters
    ----------
    points : (p, d) array
    V : (n, d) array
    cells : connectivity of the shape (faces, segments); none for a point set

    Returns
    -------
    (p,) float64 array

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    >>> distance_to_shape(np.array([[0.5, 0.5, 2.0], [2, 0, 0]]) * 1e-200, square * 1e-200,
    ...                   np.array([[0, 1, 2], [0, 2, 3]])) / 1e-200
    array([2., 1.])
    """
    P, V = _as_V(points), _as_V(V)
    if not len(P):
        return np.zeros(0)
    scale = unit_scale(V)
    return ShapeIndex(V / scale, cells).distance(P / scale) * scale


# --- sampling and surface distances ---------------------------------------------------------------


def _centroid_uv(s):
    """Barycentric (u, v) of the centroids of the s^2 similar pieces of a triangle cut s times per side."""
    i, j = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")
    up, down = i + j <= s - 1, i + j <= s - 2
    return np.concatenate([np.column_stack([i[up] + 1 / 3, j[up] + 1 / 3]),
                           np.column_stack([i[down] + 2 / 3, j[down] + 2 / 3])]) / s


def _vertex_weights(V, c):
    """Area (length) each vertex stands for: a third of its triangles', half its segments'."""
    w = lumped_mass(V, c) if c.has_faces else np.zeros(len(V))
    if c.has_segments:
        s = c.segments
        half = np.linalg.norm(V[s[:, 1]] - V[s[:, 0]], axis=1) / 2.0
        w = w + np.bincount(s.ravel(), weights=np.repeat(half, 2), minlength=len(V))
    return w


def _longest_side(X):
    k = X.shape[1]
    if k == 2:
        return row_norms(X[:, 1] - X[:, 0])
    longest = row_norms(X[:, 1] - X[:, 0])
    for j in range(1, k):
        np.maximum(longest, row_norms(X[:, (j + 1) % k] - X[:, j]), out=longest)
    return longest


def _quadrature(V, c, samples):
    """(points, weights, one_each): ``one_each`` when the points are the triangles' centroids then
    the segments' midpoints, one each in order (so their searches double as the leaves' centroids)."""
    tri, seg = c.triangles(), c.segments
    if len(tri) + len(seg) > samples:
        ref = np.flatnonzero(c.referenced())
        return V[ref], _vertex_weights(V, c)[ref], False
    T, S = V[tri], V[seg]
    if len(tri) + len(seg) == samples:  # one point each: no room to cut any face
        lengths = np.linalg.norm(S[:, 1] - S[:, 0], axis=1) if len(seg) else np.zeros(0)
        return (np.concatenate([_corner_mean(T), _corner_mean(S)]),
                np.concatenate([triangle_areas(V, tri), lengths]), True)
    lt, ls = _longest_side(T), _longest_side(S)

    def cuts(h):
        return (np.clip(np.ceil(lt / h), 1, 256).astype(np.int64),
                np.clip(np.ceil(ls / h), 1, 65536).astype(np.int64))

    h = max(math.sqrt(float(np.sum(lt * lt)) / samples), float(ls.sum()) / samples, 1e-300)
    st, ss = cuts(h)
    while int(np.sum(st * st) + np.sum(ss)) > samples:
        h *= 1.125
        st, ss = cuts(h)
    areas = triangle_areas(V, tri)
    lengths = np.linalg.norm(S[:, 1] - S[:, 0], axis=1) if len(seg) else np.zeros(0)
    if (st == 1).all() and (ss == 1).all():
        pts = [_corner_mean(T), _corner_mean(S)]
        return np.concatenate(pts), np.concatenate([areas, lengths]), True
    pts, wts = [], []
    for s in np.unique(st):  # loop over distinct cut counts, not over faces
        sel = st == s
        uv = _centroid_uv(int(s))
        a, e0, e1 = T[sel, 0], T[sel, 1] - T[sel, 0], T[sel, 2] - T[sel, 0]
        P = a[:, None] + uv[None, :, :1] * e0[:, None] + uv[None, :, 1:] * e1[:, None]
        pts.append(P.reshape(-1, V.shape[1]))
        wts.append(np.repeat(areas[sel] / float(s * s), len(uv)))
    for s in np.unique(ss):
        sel = ss == s
        t = (np.arange(s) + 0.5) / s
        a, e = S[sel, 0], S[sel, 1] - S[sel, 0]
        pts.append((a[:, None] + t[None, :, None] * e[:, None]).reshape(-1, V.shape[1]))
        wts.append(np.repeat(lengths[sel] / float(s), s))
    return np.concatenate(pts), np.concatenate(wts), False


def quadrature(V, cells=None, samples=DEFAULT_SAMPLES // 8):
    """Midpoint-rule quadrature of a surface or curve: points and the area (length) each stands for.

    Every (fan) triangle is cut into ``s^2`` similar sub-triangles and every segment into ``s``
    pieces, ``s = ceil(longest side / h)`` with the spacing ``h`` as fine as ``samples`` points allow;
    the points are the pieces' centroids (midpoints), the weights their areas (lengths). When not even
    one point per face fits, the vertices are the points, weighted by a third of the area of their
    triangles and half the length of their segments. A point set is its own quadrature (weights 1).

    Examples
    --------
    >>> import numpy as np
    >>> Q, W = quadrature(np.array([[0., 0], [2, 0], [0, 2]]), np.array([[0, 1, 2]]), samples=4)
    >>> Q.tolist(), W.tolist()  # 2 cuts: four sub-triangles of area 1/2
    ([[0.3333333333333333, 0.3333333333333333], [0.3333333333333333, 1.3333333333333333], \
[1.3333333333333333, 0.3333333333333333], [0.6666666666666666, 0.6666666666666666]], [0.5, 0.5, 0.5, 0.5])
    """
    V = _as_V(V)
    c = as_cells(cells, len(V))
    if not c.has_faces and not c.has_segments:
        return V, np.ones(len(V))
    Q, W, _ = _quadrature(V, c, samples)
    return Q, W


def _leaf_bounds(X, D, A, L, index, above, centre):
    """Upper bounds of the distance to ``index``'s shape over each triangle (segment) of corners ``X``.

    Two rigorous bounds, the smaller kept. Distance is 1-Lipschitz: every point of a triangle is
    within ``l / sqrt(3)`` of a corner (of a segment, ``l / 2``) and within the largest corner
    distance ``rc`` of the centroid, so ``max D + l / sqrt(3)`` and ``dc + rc``. And the distance to
    one primitive R of the other shape is convex, so its maximum over the triangle is at a corner:
    ``max over corners d(corner, R)``, for R the primitive nearest to the centroid (``centre = (dc,
    Rc)``) and, where the bound is still above ``above``, those nearest to the corners (tight wherever
    the triangle faces a single primitive; 0 for a triangle of the shape itself).
    """
    k = X.shape[1]
    dc, Rc = centre
    geometry = index.compiled_triangles() if k == 3 and X.shape[2] == 3 else None
    if geometry is not None:  # the same bounds, in one compiled pass
        from smoothcli.analysis._distance_numba import leaf_bounds

        ub = np.empty(len(X))
        c = np.ascontiguousarray
        leaf_bounds(c(X), c(D), c(A), c(L), c(dc), c(Rc), float(above), *geometry, ub)
        return ub
    C = _corner_mean(X)
    reach = row_norms(X[:, 0] - C)
    for j in range(1, k):
        np.maximum(reach, row_norms(X[:, j] - C), out=reach)
    ub = np.minimum(D.max(axis=1) + (1.0 / math.sqrt(3.0) if k == 3 else 0.5) * L, dc + reach)
    # the centroid's primitive first, for every leaf, then the corners' for those still above
    for Rs in ([Rc], [A[:, j] for j in range(k)]):
        sel = np.flatnonzero(ub > above)
        if not sel.size:
            break
        pts = np.concatenate([X[sel, i] for _ in Rs for i in range(k)])
        ids = np.concatenate([R[sel] for R in Rs for _ in range(k)])
        d = index.pair_distance(pts, ids).reshape(len(Rs), k, len(sel))
        ub[sel] = np.minimum(ub[sel], d.max(axis=1).min(axis=0))
    return ub


def _initial_leaves(V, idx, dv, av, index, above, centre):
    """The leaves (triangles or segments ``idx``) whose bound exceeds ``above``, and the largest
    bound of those dropped; bounds in chunks, so that a big mesh is never held as corner arrays."""
    keep, settled = [], -np.inf
    step = max(1, _PAIRS // 4)
    for lo in range(0, len(idx), step):
        sl = slice(lo, lo + step)
        X, D, A = V[idx[sl]], dv[idx[sl]], av[idx[sl]]
        L = _longest_side(X)
        ub = _leaf_bounds(X, D, A, L, index, above, (centre[0][sl], centre[1][sl]))
        hot = ub > above
        if not hot.all():
            settled = max(settled, float(ub[~hot].max()))
        if hot.any():
            keep.append((X[hot], D[hot], A[hot], L[hot], ub[hot]))
    if not keep:
        return None, settled
    return [np.concatenate([x[j] for x in keep]) for j in range(5)], settled


def _children(X, D, A, L, index, levels):
    """The leaves cut ``levels`` times in four (triangles) or two (segments) at their side
    midpoints, with the exact distances and nearest primitives of the new corners and of the
    children's centroids, from one search for all of them: corners, distances, primitives, longest
    sides, (centroid distances, primitives)."""
    t, k, d = X.shape
    table = X.reshape(-1, d)  # every corner point; the children's corners index it
    near_of = A.ravel()  # a primitive near each point of table (its corner's nearest): search seeds
    ci = np.arange(t * k).reshape(t, k)
    for _ in range(levels):
        n, p = len(table), len(ci)
        sides = [(0, 1), (1, 2), (2, 0)] if k == 3 else [(0, 1)]
        table = np.concatenate([table] + [(table[ci[:, i]] + table[ci[:, j]]) / 2 for i, j in sides])
        near_of = np.concatenate([near_of] + [near_of[ci[:, i]] for i, _ in sides])
        m = [n + j * p + np.arange(p) for j in range(len(sides))]
        if k == 3:
            a, b, c = ci[:, 0], ci[:, 1], ci[:, 2]
            kids = [(a, m[0], m[2]), (m[0], b, m[1]), (m[2], m[1], c), (m[0], m[1], m[2])]
        else:
            kids = [(ci[:, 0], m[0]), (m[0], ci[:, 1])]
        ci = np.concatenate([np.stack(kid, 1) for kid in kids])
        L = np.tile(L / 2, len(kids))
    Xc = table[ci]
    new = table[t * k:]
    dist, near = index.nearest(np.concatenate([new, _corner_mean(Xc)]),
                               seed=np.concatenate([near_of[t * k:], near_of[ci[:, 0]]]))
    Dall = np.concatenate([D.ravel(), dist[:len(new)]])
    Aall = np.concatenate([A.ravel(), near[:len(new)]])
    return Xc, Dall[ci], Aall[ci], L, (dist[len(new):], near[len(new):])


def _cut_cost(k, levels):
    """Points searched per leaf cut ``levels`` times: new corners and the children's centroids."""
    kids = (4 if k == 3 else 2) ** levels
    return 2 * kids - 1


def _one_sided(V, c, index, samples, tol, refine=True, same=False):
    """One-sided figures and the exact distance of every vertex (0 where unreferenced): a dict with
    ``max``, ``upper``, ``mean`` and ``vertex`` (the per-vertex distances). ``same``: ``index``'s
    shape has the connectivity ``c`` too (a smoothing's source and output), which seeds the searches."""
    if not c.has_faces and not c.has_segments:
        d = index.distance(V)
        return {"max": float(d.max()), "upper": float(d.max()), "mean": float(d.mean()), "vertex": d}
    ref = np.flatnonzero(c.referenced())
    tri, seg = c.triangles(), c.segments
    # At least one quadrature point per face (segment): vertices alone would overweight a noisy
    # shape's vertices, which are its farthest points.
    Q, W, one_each = _quadrature(V, c, max(samples // 8, len(tri) + len(seg), 1))
    if not one_each:  # the leaves' centroids are searched too
        Q = np.concatenate([Q, _corner_mean(V[tri]), _corner_mean(V[seg])])
    # The vertices first, then the other points, each seeded with a primitive near it (a search
    # bounded from the start visits fewer samples): a vertex with a face of the other shape that has
    # it too (same connectivity), a face's centroid with that face there, else its first corner's.
    vseed = None
    if same and len(tri):
        tri_of = np.full(len(V), -1)
        for j in range(3):
            tri_of[tri[:, j]] = np.arange(len(tri))
        vseed = np.where(tri_of >= 0, index.triangle_ids[np.maximum(tri_of, 0)], -1)[ref]
    dv, av = np.zeros(len(V)), np.zeros(len(V), dtype=np.int64)
    dv[ref], av[ref] = index.nearest(V[ref], seed=vseed)
    cseed = [index.triangle_ids if same else av[tri[:, 0]], av[seg[:, 0]]]
    qseed = np.concatenate(cseed if one_each else [np.full(len(Q) - len(tri) - len(seg), -1)] + cseed)
    dq, aq = index.nearest(Q, seed=qseed)
    mean = float(np.sum(W * dq[:len(W)]) / W.sum()) if W.sum() > 0 else float(dq[:len(W)].mean())
    best = max(float(dv.max()) if len(dv) else 0.0, float(dq.max()) if len(dq) else 0.0)
    out = {"max": best, "upper": best, "mean": mean, "vertex": dv}
    if not refine:
        return out
    dq, aq = dq[len(Q) - len(tri) - len(seg):], aq[len(Q) - len(tri) - len(seg):]  # the centroids
    budget = max(samples, 0)
    # Leaves of the refinement, per kind: corners (t, k, d), their distances and nearest primitives
    # (t, k), longest side (t,), upper bound (t,); only those whose bound is above the best so far.
    leaves, settled, start = [], best, 0
    for idx in (tri, seg):
        if len(idx):
            centre = (dq[start:start + len(idx)], aq[start:start + len(idx)])
            start += len(idx)
            leaf, s = _initial_leaves(V, idx, dv, av, index, best + tol, centre)
            settled = max(settled, s)
            if leaf is not None:
                leaves.append(leaf)
    for _ in range(400):
        spent = False
        for leaf in leaves:
            X, D, A, L, ub = leaf
            keep = ub > best + tol
            if not keep.all():
                settled = max(settled, float(ub[~keep].max()))
                X, D, A, L, ub = X[keep], D[keep], A[keep], L[keep], ub[keep]
            # Best first, in batches: the leaves in the upper half of the gap between bound and best;
            # when they are few (and the budget allows), every leaf left, cut twice at once (a search
            # has a fixed cost, and a few more points cost next to nothing).
            k = X.shape[1]
            hot = int(np.count_nonzero(ub >= best + 0.5 * (ub.max() - best))) if len(ub) else 0
            levels = 2 if len(ub) <= 64 and len(ub) * _cut_cost(k, 2) <= budget else 1
            hot = len(ub) if levels > 1 else hot
            cost = _cut_cost(k, levels)
            take = min(hot, budget // cost)
            if take == 0:
                leaf[:] = X, D, A, L, ub
                continue
            order = np.argsort(-ub, kind="stable")
            pick, rest = order[:take], order[take:]
            Xc, Dc, Ac, Lc, centre = _children(X[pick], D[pick], A[pick], L[pick], index, levels)
            budget -= cost * take
            best = max(best, float(Dc.max()), float(centre[0].max()))
            leaf[:] = (np.concatenate([X[rest], Xc]), np.concatenate([D[rest], Dc]),
                       np.concatenate([A[rest], Ac]), np.concatenate([L[rest], Lc]),
                       np.concatenate([ub[rest], _leaf_bounds(Xc, Dc, Ac, Lc, index, best + tol, centre)]))
            spent = True
        if not spent:
            break
    out["max"] = best
    out["upper"] = max([best, settled] + [float(leaf[4].max()) for leaf in leaves if len(leaf[4])])
    return out


def one_sided_distance(V, cells, index, samples=DEFAULT_SAMPLES, tol=0.0) -> dict:
    """Largest and mean distance from a shape to another one (given by its :class:`ShapeIndex`).

    The mean is the area- (length-) weighted mean by :func:`quadrature` (an eighth of ``samples``,
    and at least one point per face or segment). The largest distance is searched by branch and
    bound: distances are exact at every vertex and quadrature point, and each triangle (segment)
    has a rigorous upper bound of the distance over it (:func:`_leaf_bounds`: the smaller of a
    Lipschitz bound and a convexity bound against the other shape's primitives nearest to its
    centroid and corners). Triangles whose bound exceeds the largest distance found so far by more
    than ``tol`` are cut in four (segments in two) at their side midpoints, whose distances are
    computed exactly, largest bounds first (in batches: those in the upper half of the gap), until
    none is left or ``samples`` points have been spent. Both ends of the answer are rigorous: the true
    supremum lies in ``[max, upper]``.

    Parameters
    ----------
    V : (n, d) array
    cells : connectivity of the shape measured (faces, segments; none for a point set)
    index : ShapeIndex
        The shape measured against.
    samples : int
        Budget of refinement points (beyond the vertices and the quadrature, which takes at least
        one point per face or segment whatever the budget: the cost is linear in the size).
    tol : float
        Stop refining a triangle once its bound is within ``tol`` of the largest distance.

    Returns
    -------
    dict
        ``max``, ``upper`` (an upper bound of the supremum) and ``mean``.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[0., 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]])
    >>> rim = ShapeIndex(square, np.array([[0, 1], [1, 2], [2, 3], [3, 0]]))
    >>> d = one_sided_distance(square, np.array([[0, 1, 2], [0, 2, 3]]), rim, samples=800000)
    >>> d["max"], bool(d["upper"] - d["max"] < 1e-3), round(d["mean"], 4)  # the centre; 1/3
    (1.0, True, 0.3333)
    """
    V = _as_V(V)
    d = _one_sided(V, as_cells(cells, len(V)), index, samples, tol)
    return {"max": d["max"], "upper": d["upper"], "mean": d["mean"]}


def two_sided(Vr, cr, Vc, cc, samples=DEFAULT_SAMPLES, *, index_r=None, index_c=None, refine=True):
    """Both one-sided results (:func:`_one_sided` dicts, reference to candidate first) and the
    two-sided figures of :func:`surface_distances`; ``refine=False`` skips the Hausdorff bound
    (the mean and the vertex distances only)."""
    diag = bbox_diagonal(Vr)
    tol = 1e-4 * diag
    index_r = ShapeIndex(Vr, cr) if index_r is None else index_r
    index_c = ShapeIndex(Vc, cc) if index_c is None else index_c
    same = cr is cc  # one Cells for both: the same connectivity (see metrics.compare)
    rc = _one_sided(Vr, cr, index_c, samples, tol, refine, same)
    cr_ = _one_sided(Vc, cc, index_r, samples, tol, refine, same)
    h = max(rc["max"], cr_["max"])
    figures = {
        "hausdorff": h,
        "mean_surface_distance": 0.5 * (rc["mean"] + cr_["mean"]),
        "hausdorff_relative": _ratio(h, diag),
        "hausdorff_sampling_bound": max(rc["upper"], cr_["upper"]) - h if refine else None,
    }
    return figures, rc, cr_


def surface_distances(V_reference, cells_reference, V_candidate, cells_candidate=None,
                      samples=DEFAULT_SAMPLES, *, index=None) -> dict:
    """Two-sided Hausdorff and mean distance between two shapes of any connectivity.

    Each direction is :func:`one_sided_distance` (exact distances at every vertex, at midpoint
    quadrature points and at the points of a branch-and-bound refinement that stops when the
    bound is within 1e-4 of the reference's bounding-box diagonal or ``samples`` points are spent).
    The true Hausdorff distance H obeys ``hausdorff <= H <= hausdorff + hausdorff_sampling_bound``.

    Parameters
    ----------
    V_reference, V_candidate : (n, d) arrays of the same dimension d
    cells_reference, cells_candidate : connectivity (``cells_candidate`` defaults to the reference's)
    samples : int
        Budget of refinement points per direction beyond the vertices and the quadrature.
    index : ShapeIndex, optional
        Prebuilt index of the reference.

    Returns
    -------
    dict
        ``hausdorff``, ``mean_surface_distance`` (the mean of the two one-sided means),
        ``hausdorff_relative`` (over the reference's bounding-box diagonal; None when that is 0),
        ``hausdorff_sampling_bound``.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=2)
    >>> d = surface_distances(s.vertices, s.faces, 1.1 * s.vertices, s.faces)
    >>> round(d["hausdorff"], 12)
    0.1
    """
    Vr, Vc = _as_V(V_reference), _as_V(V_candidate)
    if Vr.shape[1] != Vc.shape[1]:
        raise ParameterError(f"shapes differ in dimension: {Vr.shape[1]}D and {Vc.shape[1]}D")
    if cells_candidate is None:
        cells_candidate = cells_reference
    cr, cc = as_cells(cells_reference, len(Vr)), as_cells(cells_candidate, len(Vc))
    return two_sided(Vr, cr, Vc, cc, samples, index_r=index)[0]


def hausdorff(V_reference, cells_reference, V_candidate, cells_candidate=None, samples=DEFAULT_SAMPLES):
    """Two-sided Hausdorff distance (see :func:`surface_distances` for how and its bound).

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0], [1, 0]])
    >>> round(hausdorff(V, np.array([[0, 1]]), V + [0, 0.5], np.array([[0, 1]])), 12)
    0.5
    """
    return surface_distances(V_reference, cells_reference, V_candidate, cells_candidate, samples)["hausdorff"]
