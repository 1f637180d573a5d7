"""What one evaluation of :func:`smoothcli.analysis.tune.tune` measures after each iteration of a filter.

With a clean shape, the error of the result against it, in forms computed quickly enough to be measured
after every iteration, with the reference-side work done once; the reported figures are recomputed
with :mod:`smoothcli.analysis.metrics` itself:

``rms``
    Root mean square distance between corresponding vertices (every N).
``normal-error``
    Mean angle between corresponding face normals, degrees: the reference's unit normals computed
    once, the candidate's area vectors and ``atan2(|n x m|, n . m)`` vectorised over the faces, on
    coordinate columns (every N up to 20, then every 3% of N: the error varies slowly along N there).
``ev``
    Sun et al.'s area-weighted vertex-to-surface error: each vertex's distance to the reference face
    nearest to it in the noisy input (one exact query for the whole search, with
    :class:`smoothcli.analysis.distance.ShapeIndex`), an upper bound of the exact distance that is
    exact while that face stays the nearest, which smoothing (moving each vertex by about the noise
    level) rarely changes; measured on the same schedule as the normal error.

Without a clean shape, generalised cross-validation (:class:`GCV`).

Every criterion has ``name``, ``probes`` (columns ``tune`` appends to the input so that the filter
runs them alongside, or None), ``schedule(n_max)`` (the N a run measures), ``margin`` (how far above
its best a run may rise before it stops: the criterion flattens past its minimum), ``start()`` (the
state of one run), ``measure(X, state) -> (value, extras)`` and ``exact(X)`` (the reported figure).
"""
from __future__ import annotations

import math

import numpy as np

from smoothcli.errors import ParameterError

DENSE_UNTIL = 20  # costly criteria are measured at every N up to this one...
SPARSE_STEP = 1.03  # ... then at every 3% of N


def dense_schedule(n_max):
    """Every N from 1 to ``n_max`` (index N of a boolean mask of length ``n_max + 1``).

    Examples
    --------
    >>> dense_schedule(3).tolist()
    [False, True, True, True]
    """
    mask = np.ones(n_max + 1, dtype=bool)
    mask[0] = False
    return mask


def sparse_schedule(n_max, step=SPARSE_STEP):
    """Every N up to :data:`DENSE_UNTIL`, then every ``step`` (default :data:`SPARSE_STEP`: 3%) of N,
    and ``n_max``.

    Examples
    --------
    >>> np.flatnonzero(sparse_schedule(300)).tolist()[-6:]
    [261, 269, 277, 285, 294, 300]
    >>> int(sparse_schedule(300).sum())
    110
    """
    mask = np.zeros(n_max + 1, dtype=bool)
    n = 1
    while n <= n_max:
        mask[n] = True
        n = n + 1 if n < DENSE_UNTIL else max(n + 1, int(round(n * step)))
    mask[n_max] = True
    return mask


class RMS:
    """Root mean square distance between corresponding vertices (``metrics.displacements``)."""

    name, probes, margin = "rms", None, 0.05

    def __init__(self, V_clean):
        self.C = V_clean

    schedule = staticmethod(dense_schedule)

    def start(self):
        return None

    def measure(self, X, state):
        D = X - self.C
        return float(np.sqrt(np.einsum("ij,ij->i", D, D).mean())), None

    def exact(self, X):
        from smoothcli.analysis.metrics import displacements

        return displacements(self.C, X)["rms_displacement"]


def _face_groups(cells):
    """(positions in file order, (m_k, k) corner array) per face arity."""
    out, start = [], 0
    for p in cells.polygons:
        out.append((np.arange(start, start + len(p)), np.asarray(p, dtype=np.intp)))
        start += len(p)
    return out, start


class NormalError:
    """Mean angle between corresponding face normals in degrees (``metrics.normal_error_deg``), with the
    reference's unit normals n computed once and, for the candidate, each face's area vector m summed
    over its fan of triangles on coordinate columns (no ``(m, 3)`` temporaries or ``np.cross``); the
    angle is ``atan2(sqrt(|m|^2 - (n.m)^2), n.m)``, which for a unit n is ``atan2(|n x m|, n.m)`` (to
    about 1e-8 radians: the reported figure is ``metrics``' own)."""

    name, probes, margin = "normal-error", None, 0.05
    schedule = staticmethod(sparse_schedule)

    def __init__(self, V_clean, cells):
        from smoothcli.mesh.geometry import face_area_vectors, unit_rows

        if V_clean.shape[1] not in (2, 3):
            raise ParameterError("metric 'normal-error' needs 2D or 3D vertices")
        self.C, self.cells = V_clean, cells
        groups, self.m = _face_groups(cells)
        self.groups = [(rows, [np.ascontiguousarray(f[:, k]) for k in range(f.shape[1])]) for rows, f in groups]
        ref = face_area_vectors(V_clean, cells)
        ok = np.any(ref != 0, axis=1)
        self.ok = None if ok.all() else ok
        self.n = [np.ascontiguousarray(c) for c in unit_rows(ref).T]
        self.triangles = V_clean.shape[1] == 3 and len(self.groups) == 1 and len(self.groups[0][1]) == 3

    def start(self):
        return None

    def _kernel(self):
        """The compiled loop, when the smoothing kernels are loaded (numba already imported)."""
        if not self.triangles:
            return None
        from smoothcli.backend import backend_info

        if not backend_info()["loaded"]:
            return None
        try:
            from smoothcli.analysis._tune_numba import triangle_sides
        except Exception:  # a broken numba: the numpy form
            self.triangles = False
            return None
        return triangle_sides

    def area_vectors(self, X):
        """The area vector of each face as three columns (file order)."""
        cols = [np.ascontiguousarray(X[:, k]) for k in range(X.shape[1])]
        if len(cols) == 2:
            cols.append(np.zeros(len(X)))
        out = [np.empty(self.m) for _ in range(3)]
        for rows, corners in self.groups:
            a = [c[corners[0]] for c in cols]
            b = [c[corners[1]] - p for c, p in zip(cols, a, strict=True)]
            s = None
            for i in range(2, len(corners)):  # the fan (a, i - 1, i) of every face of this arity at once
                c = [col[corners[i]] - p for col, p in zip(cols, a, strict=True)]
                m = (b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0])
                s = m if s is None else tuple(u + v for u, v in zip(s, m, strict=True))
                b = c
            for k in range(3):
                out[k][rows] = s[k]
        return out

    def measure(self, X, state):
        kernel = self._kernel()
        if kernel is not None:
            f0, f1, f2 = self.groups[0][1]
            side, dot = np.empty(self.m), np.empty(self.m)
            kernel(np.ascontiguousarray(X, dtype=np.float64), f0, f1, f2, *self.n, side, dot)
            nonzero = side >= 0
        else:
            mx, my, mz = self.area_vectors(X)
            nx, ny, nz = self.n
            dot = nx * mx
            dot += ny * my
            dot += nz * mz
            mm = mx * mx
            mm += my * my
            mm += mz * mz
            side = mm - dot * dot
            np.maximum(side, 0.0, out=side)
            np.sqrt(side, out=side)
            nonzero = mm > 0
        angle = np.arctan2(side, dot)
        ok = nonzero if self.ok is None else self.ok & nonzero
        count = int(np.count_nonzero(ok))
        if not count:
            return math.inf, None
        total = float(angle.sum()) if count == len(angle) else float(angle[ok].sum())
        return math.degrees(total / count), None

    def exact(self, X):
        from smoothcli.analysis.metrics import normal_error_deg

        faces = self.cells.polygons[0] if len(self.cells.polygons) == 1 else \
            [f for p in self.cells.polygons for f in p]
        return normal_error_deg(self.C, faces, X)


class EV:
    """Sun et al.'s Ev (``metrics.ev``) with each vertex's distance taken to the fan of reference
    triangles around its own clean vertex (see the module notes): an upper bound of the exact
    distance, and equal to it while the nearest reference point lies on that fan.

    Each (vertex, triangle at it) pair is measured in the triangle's frame at that vertex: the
    perpendicular distance to the triangle's plane when the foot lies inside it (barycentric
    coordinates), else the distance to its two sides at the vertex; a vertex takes the least over its
    fan. Vectorised over every pair on coordinate columns."""

    name, probes, margin = "ev", None, 0.05

    def __init__(self, V_clean, cells, V_noisy):
        from smoothcli.mesh.geometry import bbox_diagonal

        if V_clean.shape[1] != 3:
            raise ParameterError("metric 'ev' needs 3D vertices")
        self.C, self.cells = V_clean, cells
        self.L = bbox_diagonal(V_clean)
        self._index = None
        tri = cells.triangles()
        # every (vertex, triangle at it) pair, grouped by vertex, with the triangle's corners turned so
        # that the pair's vertex comes first
        rot = np.concatenate([tri, tri[:, [1, 2, 0]], tri[:, [2, 0, 1]]])
        order = np.argsort(rot[:, 0], kind="stable")
        rot = rot[order]
        self.pv = rot[:, 0]
        self.starts = np.flatnonzero(np.r_[True, self.pv[1:] != self.pv[:-1]]) if len(rot) else np.zeros(0, int)
        self.owners = self.pv[self.starts]
        e0 = V_clean[rot[:, 1]] - V_clean[rot[:, 0]]
        e1 = V_clean[rot[:, 2]] - V_clean[rot[:, 0]]
        g00, g01, g11 = (np.einsum("ij,ij->i", x, y) for x, y in ((e0, e0), (e0, e1), (e1, e1)))
        det = g00 * g11 - g01 * g01
        ok = det > 1e-12 * g00 * g11
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
        normal = np.cross(e0, e1)
        length = np.sqrt(np.einsum("ij,ij->i", normal, normal))
        normal = normal / np.where(length > 0, length, 1.0)[:, None]
        cols = lambda A: [np.ascontiguousarray(A[:, k]) for k in range(3)]  # noqa: E731
        self.origin = cols(V_clean[self.pv])
        self.e0, self.e1, self.n = cols(e0), cols(e1), cols(normal)
        self.g = (g00 * inv, g01 * inv, g11 * inv)
        self.inv00 = np.divide(1.0, g00, out=np.zeros_like(g00), where=g00 > 0)
        self.inv11 = np.divide(1.0, g11, out=np.zeros_like(g11), where=g11 > 0)
        self.g00, self.g11, self.ok = g00, g11, ok

    schedule = staticmethod(sparse_schedule)

    @property
    def index(self):
        if self._index is None:
            from smoothcli.analysis.distance import ShapeIndex

            self._index = ShapeIndex(self.C, self.cells)
        return self._index

    def start(self):
        return None

    def distances(self, X):
        """Each vertex's distance to the fan of reference triangles around its clean vertex (0 for a
        vertex without triangles)."""
        d = np.zeros(len(X))
        if not len(self.pv):
            return d
        w = [X[self.pv, k] - self.origin[k] for k in range(3)]
        d0 = w[0] * self.e0[0] + w[1] * self.e0[1] + w[2] * self.e0[2]
        d1 = w[0] * self.e1[0] + w[1] * self.e1[1] + w[2] * self.e1[2]
        ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
        g00, g01, g11 = self.g
        s, t = g11 * d0 - g01 * d1, g00 * d1 - g01 * d0
        inside = self.ok & (s >= 0) & (t >= 0) & (s + t <= 1)
        h = w[0] * self.n[0] + w[1] * self.n[1] + w[2] * self.n[2]
        t0 = np.clip(d0 * self.inv00, 0.0, 1.0)  # the nearest points of the two sides at the vertex
        t1 = np.clip(d1 * self.inv11, 0.0, 1.0)
        side = np.minimum(ww - 2 * t0 * d0 + t0 * t0 * self.g00, ww - 2 * t1 * d1 + t1 * t1 * self.g11)
        d2 = np.where(inside, h * h, side)
        d[self.owners] = np.sqrt(np.maximum(np.minimum.reduceat(d2, self.starts), 0.0))
        return d

    def measure(self, X, state):
        from smoothcli.mesh.geometry import lumped_mass

        w = lumped_mass(X, self.cells)
        total = w.sum()
        if not total > 0 or not self.L > 0:
            return math.inf, None
        d = self.distances(X)
        return float(np.sqrt(np.sum(w * d * d) / total) / self.L), None

    def exact(self, X):
        from smoothcli.analysis.metrics import ev

        return ev(self.C, self.cells, X, index=self.index)


class GCV:
    """Generalised cross-validation (Craven & Wahba 1979) of a linear smoother ``X = S Y``:

    ``GCV = (|X - Y|^2 / n) / (1 - tr(S) / n)^2``

    over the n vertices (every coordinate column is filtered by the same S). It needs neither a clean
    shape nor the noise level: the mean squared residual is inflated by how much of the input the
    filter passes. ``tr(S)`` is estimated by Hutchinson's method, ``tr(S) ~ mean_k z_k' S z_k`` with
    ``probes`` random +-1 columns ``z_k`` run through the same filter alongside the shape (so a run
    gives the trace of every N at once); the same probes serve every setting of one search, so the
    criterion is a smooth function of the parameters.

    The noise level and the error follow at a setting: ``sigma^2 = |X - Y|^2 / (n - tr(S))`` is the
    variance estimate of the residual (per vertex, over all coordinates), and Stein's unbiased risk
    estimate ``|X - Y|^2 - n sigma^2 + 2 sigma^2 tr(S)`` the expected squared error against the
    unknown clean shape, whose root mean over the vertices is the estimated rms error. Both assume
    independent noise of zero mean at the vertices (not its direction or distribution).

    Examples
    --------
    >>> import numpy as np
    >>> Y = np.arange(8.0).reshape(4, 2)
    >>> g = GCV(Y, probes=2, seed=0)
    >>> g.probes.shape, sorted(set(g.probes.ravel().tolist()))
    ((4, 2), [-1.0, 1.0])
    >>> value, (rss, trace) = g.measure(np.hstack([0.5 * Y, 0.5 * g.probes]), None)  # S = I / 2
    >>> rss, trace  # |Y / 2|^2 = 140 / 4, and tr(I / 2) = 4 / 2 exactly for +-1 probes
    (35.0, 2.0)
    >>> value == (35.0 / 4) / (1 - 2.0 / 4) ** 2
    True
    """

    name, margin = "gcv", 0.005

    def __init__(self, V_noisy, probes=8, seed=0):
        self.Y = V_noisy
        self.n, self.d = V_noisy.shape
        rng = np.random.default_rng(seed)
        self.probes = rng.choice(np.array([-1.0, 1.0]), size=(self.n, int(probes)))

    schedule = staticmethod(dense_schedule)

    def start(self):
        return None

    def measure(self, X, state):
        d = self.d
        R = X[:, :d] - self.Y
        rss = float(np.einsum("ij,ij->", R, R))
        trace = float(np.einsum("ij,ij->", self.probes, X[:, d:]) / self.probes.shape[1])
        t = trace / self.n
        value = (rss / self.n) / (1.0 - t) ** 2 if t < 1.0 - 1e-12 else math.inf
        return value, (rss, trace)

    def sigma2(self, rss, trace):
        """The noise variance per vertex implied at a setting: ``rss / (n - tr(S))``."""
        dof = self.n - trace
        return rss / dof if dof > 0 else math.inf

    def estimated_rms(self, rss, trace, sigma2):
        """Stein's unbiased risk estimate at a setting, as a root mean square error per vertex."""
        risk = rss - self.n * sigma2 + 2.0 * sigma2 * trace
        return math.sqrt(max(risk, 0.0) / self.n)

    exact = None  # the reported figure is the estimate itself (there is no clean shape)


def size_function(V0, cells):
    """(name, f): f(X) the size whose relative change is reported as the volume change: the enclosed
    volume of closed 3D surfaces, the enclosed area of closed 2D curves, else the mean distance of the
    vertices to their centroid (open surfaces and curves lose area and length to the noise removal
    itself)."""
    from smoothcli.analysis import metrics

    if metrics.volume(V0, cells) is not None:
        t = cells.triangles()
        i, j, k = (np.ascontiguousarray(t[:, m]) for m in range(3))

        def volume(X):
            # metrics.volume's definition (|signed volume| about the centroid), without re-deriving
            # the triangles and closedness at every iteration
            P = X - X.mean(axis=0)
            x, y, z = (np.ascontiguousarray(P[:, m]) for m in range(3))
            det = (x[i] * (y[j] * z[k] - z[j] * y[k]) + y[i] * (z[j] * x[k] - x[j] * z[k])
                   + z[i] * (x[j] * y[k] - y[j] * x[k]))
            return abs(float(det.sum()) / 6.0)

        return "volume", volume
    if not cells.has_faces and cells.has_segments and metrics.enclosed_area(V0, cells.segments) is not None:
        return "enclosed area", lambda X: metrics.enclosed_area(X, cells.segments)
    return "mean radius", metrics.mean_radius


def criterion(metric, V_clean, V_noisy, cells, probes=8, seed=0):
    """The criterion of a search: ``metric`` against ``V_clean``, or :class:`GCV` when it is None.

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.mesh.cells import as_cells
    >>> V = np.eye(3)
    >>> criterion("rms", V, V + 0.1, as_cells(np.array([[0, 1, 2]]), 3)).measure(V, None)[0]
    0.0
    """
    if V_clean is None:
        return GCV(V_noisy, probes, seed)
    if metric == "rms":
        return RMS(V_clean)
    if not cells.has_faces:
        raise ParameterError(f"metric {metric!r} needs faces; use 'rms' for curves")
    if metric == "normal-error":
        return NormalError(V_clean, cells)
    if metric == "ev":
        return EV(V_clean, cells, V_noisy)
    raise ParameterError(f"metric must be one of rms, ev, normal-error, got {metric!r}")
