"""Feature-preserving mesh denoising: filter the face normals, then move the vertices to fit them.

Three normal filters share one vertex update:

``guided``
    Guided mesh normal filtering (Zhang, Deng, Zhang, Bouaziz, Liu, *Guided Mesh Normal Filtering*,
    Pacific Graphics 2015), local scheme. Each iteration takes the current face normals; for every
    face the *guidance normal* is the area-weighted mean normal of the most consistent patch that
    contains it (the patch of face g is g with the faces sharing a vertex with it; its consistency is
    H = (largest normal difference in the patch) x (largest saliency |n_i - n_j| of its inner edges)
    / (sum of those saliencies + 1e-9), the smaller the more consistent). The face normal is then the
    joint bilateral average of the normals within ``radius`` (faces reached from the face through
    vertex neighbours without leaving that distance of its centroid), weighted by area x a spatial
    Gaussian on centroid distances x a range Gaussian on guidance-normal differences. The vertices
    are updated after every normal iteration.
``bilateral``
    Bilateral normal filtering (Zheng, Fu, Au, Tai, *Bilateral Normal Filtering for Mesh Denoising*,
    TVCG 2011), local scheme: each face's normal becomes the average of the normals of the faces
    sharing a vertex with it (not itself), weighted by area x a spatial Gaussian on centroid distances
    x a range Gaussian on normal differences; centroids and areas are those of the input. All normal
    iterations run first, then the vertex iterations.
``sun``
    Sun, Rosin, Martin, Langbein, *Fast and Effective Feature-Preserving Mesh Denoising*, TVCG 2007:
    weight ``max(0, n_i . n_j - T)^2`` over the faces sharing a vertex with face i (itself included),
    all normal iterations, then the vertex iterations.

The vertex update (Sun et al. 2007, eq. 7) moves every vertex at once, each iteration, towards the
planes of its faces through their centroids (recomputed every iteration):
``x_i <- x_i + 1/|F_i| sum_{f in F_i} n_f (n_f . (c_f - x_i))``.

Conventions
-----------
- Lengths are relative to the mesh: ``sigma_s`` and ``radius`` are in units of the mean distance
  between the centroids of faces that share a side (measured on the input, and for ``guided`` again
  every iteration for ``sigma_s``, as the reference code does). ``sigma_r`` is in units of normal
  difference ``|n_i - n_j|`` (0 to 2; 0.35 is about 20 degrees). So scaling and translating the input
  scales and translates the output.
- Polygon meshes keep their faces. A polygon's normal is the direction of its area vector (the sum of
  its fan triangles' cross products, :func:`smoothcli.mesh.geometry.face_area_vectors`), its area half
  that vector's length, its centroid the mean of its corners; the vertex update pulls each corner
  towards the polygon's plane through that centroid, so a planar polygon stays planar.
- Faces with zero area have a zero normal: they weigh nothing in the filters, get the filtered
  normal of their neighbours, and pull their corners nowhere until they have one. Vertices in no face
  (isolated) never move. Non-manifold sides count every pair of faces that share them as neighbours.
- ``boundary="fixed"`` keeps the vertices on sides used by one face where they are; ``"free"`` moves
  them like the others. ``pinned`` vertices never move.

Parameters left at ``None`` are chosen from the mesh (see :func:`denoise_parameters`); the table
:data:`PARAMETERS` lists each with its literature value, valid range, units and reference.

Back ends: numba kernels (:mod:`smoothcli.filters.denoising.kernels_numba`, the ``fast`` extra), loaded only when
the job is big enough to repay loading them, or numpy/scipy; the two give the same results to rounding.
``SMOOTHCLI_BACKEND=scipy`` forces numpy, ``SMOOTHCLI_BACKEND=numba`` the kernels.
"""
from __future__ import annotations

import glob
import math
import os
import sys
import threading
from dataclasses import dataclass

import numpy as np

from smoothcli.errors import InputError, ParameterError
from smoothcli.filters.denoising.parameters import (  # noqa: F401
    BOUNDARIES,
    DEFAULT_METHOD,
    DEFAULTS,
    METHODS,
    PARAMETERS,
    Parameter,
    check_parameter,
)
from smoothcli.mesh.geometry import face_area_vectors, mean_edge_length

# ---------------------------------------------------------------------------------------------------
# Back end: numba kernels when installed and worth loading, else numpy.

ENV_BACKEND = "SMOOTHCLI_BACKEND"
# One-off cost of the kernels in a fresh process (s): numba's import plus loading the cached machine
# code, or compiling it when there is no cache yet; and what numpy costs per face and normal
# iteration beyond them (s), by method (measured on the 2-core machine, rounded to be safe).
_LOAD_COST, _COMPILE_COST = 0.8, 20.0
_MIN_FACES_LOADED = 2000
_NUMPY_COST_PER_FACE = {"guided": 6e-6, "bilateral": 1.0e-6, "sun": 1.0e-6, "vertex": 0.25e-6}


class _Kernels:
    lock = threading.Lock()
    module = None
    error = None
    pid = None  # the process that first ran a parallel kernel (GNU OpenMP is not fork-safe)


def _mode():
    mode = os.environ.get(ENV_BACKEND, "auto").strip().lower() or "auto"
    return mode if mode in ("auto", "numba", "scipy", "numpy") else "auto"


def _numba_installed() -> bool:
    if _Kernels.module is not None:
        return True
    if _Kernels.error is not None:
        return False
    import importlib.util

    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):
        return False


def _cache_present() -> bool:
    here = os.path.dirname(os.path.abspath(__file__))
    return bool(glob.glob(os.path.join(here, "__pycache__", "kernels_numba.*.nbi")))


def _load_kernels():
    """The compiled kernels module, or None (numba missing or broken); loads once per process."""
    if _Kernels.module is not None or _Kernels.error is not None:
        return _Kernels.module
    with _Kernels.lock:
        if _Kernels.module is None and _Kernels.error is None:
            os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # sleeping threads: the cores are shared
            os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp tbb workqueue")
            try:
                import importlib

                _Kernels.module = importlib.import_module("smoothcli.filters.denoising.kernels_numba")
            except Exception as exc:  # ImportError, or a broken numba/llvmlite install
                _Kernels.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
    return _Kernels.module


def _threads() -> int:
    """Threads the kernels may use: smoothcli's kernel setting (--jobs), capped by numba's."""
    try:
        from smoothcli.backend import policy

        n = policy.get_threads()
    except Exception:  # the engine's kernels module moved or failed: all cores
        n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if _Kernels.pid is None:
        _Kernels.pid = os.getpid()
    elif _Kernels.pid != os.getpid():
        return 1  # a forked child of a process that ran OpenMP must not enter it again
    return max(1, min(n, sys.modules["numba"].config.NUMBA_NUM_THREADS))


class _Backend:
    """Which implementation runs each step: ``kernel(name)`` gives the compiled function (parallel
    or serial, by the thread count) or None for numpy."""

    def __init__(self, use_numba: bool):
        self.module = _load_kernels() if use_numba else None
        self.threads = 1
        if self.module is not None:
            self.threads = _threads()
            if self.threads > 1:
                sys.modules["numba"].set_num_threads(self.threads)

    @property
    def name(self):
        return "numba" if self.module is not None else "numpy"

    def kernel(self, name):
        if self.module is None:
            return None
        return getattr(self.module, name if self.threads > 1 else name + "_serial")

    def blocks(self, n):
        return self.module._blocks(n, max(1, self.threads))


def choose_backend(n_faces, method=DEFAULT_METHOD, normal_iterations=20, vertex_iterations=10, backend=None,
                   runs=1):
    """``'numba'`` or ``'numpy'``: the back end a :func:`denoise` call of that size uses.

    ``backend`` forces one (``'numba'`` falls back to numpy when numba is missing); otherwise the
    ``SMOOTHCLI_BACKEND`` environment variable, otherwise the kernels load when numpy's estimated
    time for ``runs`` runs of the method exceeds their one-off cost (about 0.8 s with a cache, 20 s
    to compile the first time).

    Examples
    --------
    >>> choose_backend(100)  # a small mesh never pays for numba's import
    'numpy'
    >>> choose_backend(100, backend="numpy")
    'numpy'
    """
    mode = backend if backend is not None else _mode()
    if mode not in ("auto", "numba", "numpy", "scipy"):
        raise ParameterError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if mode in ("numpy", "scipy") or not _numba_installed():
        return "numpy"
    if mode == "numba":
        return "numba"
    if _Kernels.module is not None:  # loaded already: worth it beyond the tiniest jobs
        return "numba" if n_faces * runs >= _MIN_FACES_LOADED else "numpy"
    vertex_passes = vertex_iterations * (normal_iterations if method == "guided" else 1)
    work = runs * n_faces * (_NUMPY_COST_PER_FACE[method] * normal_iterations
                             + _NUMPY_COST_PER_FACE["vertex"] * vertex_passes)
    cost = _LOAD_COST if _cache_present() else _COMPILE_COST
    return "numba" if work > 2 * cost else "numpy"


def warm_up():
    """Load the compiled kernels now (a long-running process that will denoise many meshes); returns
    the back end that big jobs will use.

    Examples
    --------
    >>> warm_up() in ("numba", "numpy")
    True
    """
    if _mode() not in ("numpy", "scipy"):
        _load_kernels()
    return "numba" if _Kernels.module is not None else "numpy"


# ---------------------------------------------------------------------------------------------------
# Topology: faces, vertex-face incidence, side-sharing face pairs, neighbourhoods.


def _ranges(starts, lengths):
    """Concatenation of ``arange(s, s + l)`` for each start and length (int64)."""
    lengths = np.asarray(lengths, dtype=np.int64)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.repeat(np.asarray(starts, dtype=np.int64) - offsets, lengths) + np.arange(total, dtype=np.int64)


def _ptr(rows, n):
    """CSR row pointer of sorted row ids."""
    out = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=out[1:])
    return out


def _csr_rows(ptr):
    return np.repeat(np.arange(len(ptr) - 1, dtype=np.int64), np.diff(ptr))


@dataclass(frozen=True)
class FaceTopology:
    """The connectivity the filters need, built once by :func:`face_topology`.

    Attributes
    ----------
    n_vertices, n_faces : int
    corner_ptr, corners : int64 arrays
        Face f has the corners ``corners[corner_ptr[f]:corner_ptr[f + 1]]`` (faces in input order).
    vertex_ptr, vertex_faces : int64 arrays
        The faces of vertex v, in increasing order: ``vertex_faces[vertex_ptr[v]:vertex_ptr[v + 1]]``
        (once per corner).
    pairs : (e, 2) int64 array
        Every pair of faces that share a side, ``pairs[:, 0] < pairs[:, 1]``, sorted.
    pair_ptr, pair_ids : int64 arrays
        The rows of ``pairs`` that face f is in, ``pair_ids[pair_ptr[f]:pair_ptr[f + 1]]``.
    boundary : (n,) bool array
        Vertices on a side that only one face uses.
    """

    n_vertices: int
    n_faces: int
    corner_ptr: np.ndarray
    corners: np.ndarray
    vertex_ptr: np.ndarray
    vertex_faces: np.ndarray
    pairs: np.ndarray
    pair_ptr: np.ndarray
    pair_ids: np.ndarray
    boundary: np.ndarray

    @property
    def corner_faces(self) -> np.ndarray:
        """The face of each corner."""
        return _csr_rows(self.corner_ptr)

    @property
    def triangles_only(self) -> bool:
        return self.n_faces > 0 and len(self.corners) == 3 * self.n_faces


def _faces_as_csr(faces):
    """``(corner_ptr, corners)`` of faces given as an (m, k) array, a list of index sequences (cells
    of 2 corners, curve segments, are left out) or a :class:`Cells`, in their order."""
    from smoothcli.mesh.cells import Cells

    if isinstance(faces, Cells):
        faces = [row for p in faces.polygons for row in p]
    if isinstance(faces, np.ndarray) and faces.dtype != object:
        f = faces
        if f.size == 0:
            return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if f.ndim != 2:
            raise ParameterError(f"faces must be an (m, k) array, got shape {f.shape}")
        if not np.issubdtype(f.dtype, np.integer) and not np.all(np.mod(f, 1) == 0):
            raise ParameterError("face indices must be integers")
        f = f.astype(np.int64, copy=False)
        if f.shape[1] < 3:
            return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.arange(len(f) + 1, dtype=np.int64) * f.shape[1], f.ravel()
    rows = [np.asarray(r, dtype=np.int64).ravel() for r in faces]
    rows = [r for r in rows if len(r) >= 3]
    if not rows:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    sizes = np.array([len(r) for r in rows], dtype=np.int64)
    ptr = np.zeros(len(rows) + 1, dtype=np.int64)
    np.cumsum(sizes, out=ptr[1:])
    return ptr, np.concatenate(rows)


def _sides_numpy(ptr, corners, n, m):
    """Vertex-face lists, side-sharing face pairs and boundary vertices, with numpy sorts."""
    owner = _csr_rows(ptr)
    vertex_faces = owner[np.argsort(corners, kind="stable")]  # each vertex's faces in increasing order
    nxt = np.arange(len(corners), dtype=np.int64) + 1
    nxt[ptr[1:] - 1] = ptr[:-1]
    a, b = corners, corners[nxt]
    keep = a != b  # a repeated corner is no side
    lo, hi, side_face = np.minimum(a, b)[keep], np.maximum(a, b)[keep], owner[keep]
    key = lo * n + hi
    o = np.argsort(key, kind="stable")
    key, side_face = key[o], side_face[o]
    boundary = np.zeros(n, dtype=bool)
    pairs = np.zeros((0, 2), dtype=np.int64)
    if len(key):
        start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        count = np.diff(np.r_[start, len(key)])
        single = key[start[count == 1]]
        boundary[single // n] = True
        boundary[single % n] = True
        two = start[count == 2]
        parts = [np.stack([side_face[two], side_face[two + 1]], axis=1)]
        for s, c in zip(start[count > 2], count[count > 2], strict=True):  # non-manifold sides (rare)
            i, j = np.triu_indices(c, 1)
            parts.append(np.stack([side_face[s + i], side_face[s + j]], axis=1))
        pairs = np.sort(np.concatenate(parts), axis=1)
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        keys = np.unique(pairs[:, 0] * m + pairs[:, 1])
        pairs = np.stack([keys // m, keys % m], axis=1)
    return vertex_faces, pairs, boundary


def face_topology(faces, n_vertices, backend=None) -> FaceTopology:
    """Build the :class:`FaceTopology` of polygon faces over ``n_vertices`` vertices.

    Parameters
    ----------
    faces : (m, k) int array with k >= 3, list of index sequences (polygons; 2-corner cells, curve
        segments, are ignored), or :class:`smoothcli.mesh.cells.Cells`
    n_vertices : int
    backend : {None, 'numba', 'numpy'}
        None: by size (see :func:`choose_backend`); both give the same topology.

    Returns
    -------
    FaceTopology

    Raises
    ------
    ParameterError
        For an index outside ``[0, n_vertices)``.

    Examples
    --------
    >>> t = face_topology(np.array([[0, 1, 2], [0, 2, 3]]), 4)
    >>> t.pairs.tolist(), t.boundary.tolist()
    ([[0, 1]], [True, True, True, True])
    >>> t.vertex_faces[t.vertex_ptr[2]:t.vertex_ptr[3]].tolist()
    [0, 1]
    """
    ptr, corners = _faces_as_csr(faces)
    _check_indices(corners, int(n_vertices))
    return _topology(ptr, corners, int(n_vertices), backend)


def _check_indices(corners, n):
    if len(corners) and (corners.min() < 0 or corners.max() >= n):
        bad = corners.min() if corners.min() < 0 else corners.max()
        raise ParameterError(f"face index {bad} is out of range for {n} vertices (valid 0..{n - 1})")


def _topology(ptr, corners, n, backend):
    m = len(ptr) - 1
    counts = np.bincount(corners, minlength=n) if n else np.zeros(0, dtype=np.int64)
    vertex_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=vertex_ptr[1:])
    be = _backend_for(backend, m)
    if be.module is not None:
        vertex_faces = np.empty(len(corners), dtype=np.int64)
        be.module.vertex_faces(ptr, corners, vertex_ptr, vertex_faces)
        boundary = np.zeros(n, dtype=bool)
        rows_ptr, other = _build_rows(be, "side_pairs", m, ptr, corners, vertex_ptr, vertex_faces,
                                      boundary=boundary)
        pairs = np.stack([_csr_rows(rows_ptr), other], axis=1)
    else:
        vertex_faces, pairs, boundary = _sides_numpy(ptr, corners, n, m)
    ends = pairs.ravel()
    o = np.argsort(ends, kind="stable")
    pair_ids = (o // 2).astype(np.int64)
    pair_ptr = _ptr(ends[o], m)
    return FaceTopology(n, m, ptr, corners, vertex_ptr, vertex_faces, pairs, pair_ptr, pair_ids, boundary)


def _build_rows(backend, kernel, n_rows, *args, boundary=None, below=None):
    """Run a count-then-fill neighbourhood kernel: ``(ptr, idx)``; ``idx`` is int32 when its values
    are known to lie ``below`` 2^31 (half the bytes for the per-iteration kernels to stream), else
    int64."""
    k = backend.kernel(kernel)
    counts = np.zeros(n_rows, dtype=np.int64)
    dtype = np.int32 if below is not None and below <= 2 ** 31 else np.int64
    no_ptr, no_idx = np.zeros(1, dtype=np.int64), np.zeros(1, dtype=dtype)  # the fill pass's types: one signature
    extra = () if boundary is None else (boundary,)
    head = args if boundary is not None else args + (backend.blocks(n_rows),)
    k(*head, counts, no_ptr, no_idx, False, *extra)
    ptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    idx = np.empty(ptr[-1], dtype=dtype)
    k(*head, counts, ptr, idx, True, *extra)
    return ptr, idx


def _chosen_kernel(backend, name):
    """The compiled ``name`` of a back end already chosen (a :class:`_Backend`), else None: the
    per-iteration geometry never loads numba on its own."""
    return backend.kernel(name) if isinstance(backend, _Backend) else None


def _backend_for(backend, n_faces):
    if isinstance(backend, _Backend):
        return backend
    return _Backend(choose_backend(n_faces, backend=backend) == "numba")


def ring_neighbourhoods(topo: FaceTopology, include_self=True, backend=None):
    """The faces sharing a vertex with each face (its vertex-ring patch), as CSR ``(ptr, idx)``.

    Row f lists, in increasing order, every face with a corner at one of f's corners, f itself
    included unless ``include_self=False``.

    Parameters
    ----------
    topo : FaceTopology
    include_self : bool
    backend : {None, 'numba', 'numpy'}
        None: by size (see :func:`choose_backend`).

    Examples
    --------
    >>> t = face_topology(np.array([[0, 1, 2], [0, 2, 3], [3, 4, 5]]), 6)
    >>> ptr, idx = ring_neighbourhoods(t)
    >>> [idx[ptr[f]:ptr[f + 1]].tolist() for f in range(3)]
    [[0, 1], [0, 1, 2], [1, 2]]
    """
    be = _backend_for(backend, topo.n_faces)
    if be.module is not None:
        return _build_rows(be, "ring_rows", topo.n_faces, topo.corner_ptr, topo.corners, topo.vertex_ptr,
                           topo.vertex_faces, bool(include_self), below=topo.n_faces)
    m = topo.n_faces
    deg = np.diff(topo.vertex_ptr)[topo.corners]
    f = np.repeat(topo.corner_faces, deg)
    g = topo.vertex_faces[_ranges(topo.vertex_ptr[topo.corners], deg)]
    key = np.unique(f * m + g)
    f, g = key // m, key % m
    if not include_self:
        keep = f != g
        f, g = f[keep], g[keep]
    return _ptr(f, m), g


def radius_neighbourhoods(topo: FaceTopology, centroids, radius, rings=None, backend=None):
    """Faces within ``radius`` of each face, reached through vertex neighbours, as CSR ``(ptr, idx)``.

    A breadth-first search from face f through :func:`ring_neighbourhoods` that only enters faces
    whose centroid lies within ``radius`` (a length, in the coordinates' units) of f's centroid, as
    Zhang et al.'s code does: the surface is not crossed where it comes close to itself. Row f is
    sorted and includes f. Time and memory grow with the faces times the neighbourhood size (no
    all-pairs search).

    Parameters
    ----------
    topo : FaceTopology
    centroids : (m, 3) array
    radius : float
    rings : (ptr, idx), optional
        ``ring_neighbourhoods(topo, include_self=False)``, when already built.
    backend : {None, 'numba', 'numpy'}

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]])
    >>> t = face_topology(np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]), 6)
    >>> C = face_centroids(V, t)
    >>> ptr, idx = radius_neighbourhoods(t, C, 0.8)
    >>> idx[ptr[0]:ptr[1]].tolist()
    [0, 1, 3]
    """
    be = _backend_for(backend, topo.n_faces)
    C = np.ascontiguousarray(centroids, dtype=np.float64)
    if rings is None:
        rings = ring_neighbourhoods(topo, include_self=False, backend=be)
    rptr, ridx = rings
    r2 = float(radius) ** 2
    if be.module is not None:
        return _build_rows(be, "radius_rows", topo.n_faces, rptr, ridx, C, r2, below=topo.n_faces)
    m = topo.n_faces
    start = np.arange(m, dtype=np.int64)
    found = [start * (m + 1)]  # keys f * m + g
    seen = found[0]
    front_f, front_g = start, start
    while len(front_f):
        deg = np.diff(rptr)[front_g]
        f = np.repeat(front_f, deg)
        key = np.unique(f * m + ridx[_ranges(rptr[front_g], deg)])
        pos = np.minimum(np.searchsorted(seen, key), len(seen) - 1)
        key = key[seen[pos] != key]
        seen = np.union1d(seen, key)
        f, g = key // m, key % m
        d = C[g] - C[f]
        inside = np.einsum("ij,ij->i", d, d) <= r2
        found.append(key[inside])
        front_f, front_g = f[inside], g[inside]
    key = np.sort(np.concatenate(found))
    return _ptr(key // m, m), key % m


def patch_inner_edges(topo: FaceTopology, patches, backend=None):
    """For each patch: the side-sharing face pairs (rows of ``topo.pairs``) with both faces in it.

    Parameters
    ----------
    topo : FaceTopology
    patches : (ptr, idx)
        ``ring_neighbourhoods(topo, include_self=True)`` (each row sorted).
    backend : {None, 'numba', 'numpy'}

    Returns
    -------
    (ptr, idx) : CSR of pair ids, each row sorted

    Examples
    --------
    >>> t = face_topology(np.array([[0, 1, 2], [0, 2, 3], [3, 4, 5]]), 6)
    >>> ptr, idx = patch_inner_edges(t, ring_neighbourhoods(t))
    >>> t.pairs.tolist(), [idx[ptr[f]:ptr[f + 1]].tolist() for f in range(3)]
    ([[0, 1]], [[0], [0], []])
    """
    be = _backend_for(backend, topo.n_faces)
    pptr, pidx = patches
    if be.module is not None:
        return _build_rows(be, "inner_edge_rows", topo.n_faces, pptr, pidx, topo.pair_ptr, topo.pair_ids,
                           topo.pairs, below=len(topo.pairs))
    pidx = np.asarray(pidx, dtype=np.int64)  # keys f * m + g below: no int32 products
    m = topo.n_faces
    E = topo.pairs
    if not len(E):
        return np.zeros(m + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    key = _csr_rows(pptr) * m + pidx  # sorted: rows in order, each row sorted
    # a patch contains face a iff a's patch contains the patch's face (vertex sharing is symmetric)
    cl = np.diff(pptr)[E[:, 0]]
    e = np.repeat(np.arange(len(E), dtype=np.int64), cl)
    g = pidx[_ranges(pptr[E[:, 0]], cl)]
    want = g * m + E[e, 1]
    pos = np.minimum(np.searchsorted(key, want), len(key) - 1)
    inside = key[pos] == want
    g, e = g[inside], e[inside]
    o = np.lexsort((e, g))
    return _ptr(g[o], m), e[o]


# ---------------------------------------------------------------------------------------------------
# Geometry of the faces (normals and areas from smoothcli.mesh.geometry, the one definition).


def face_centroids(V, topo: FaceTopology, backend=None) -> np.ndarray:
    """Mean of each face's corners, ``(m, 3)``.

    Examples
    --------
    >>> t = face_topology(np.array([[0, 1, 2, 3]]), 4)
    >>> face_centroids(np.array([[0., 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]]), t).tolist()
    [[1.0, 1.0, 0.0]]
    """
    X = np.ascontiguousarray(V, dtype=np.float64)
    be = _backend_for(backend, topo.n_faces)
    C = np.empty((topo.n_faces, 3))
    if be.module is not None:
        be.kernel("face_centroids")(topo.corner_ptr, topo.corners, X, C)
        return C
    if topo.triangles_only:
        P = X[topo.corners.reshape(-1, 3)]
        return (P[:, 0] + P[:, 1] + P[:, 2]) / 3.0
    sizes = np.diff(topo.corner_ptr)
    for c in range(3):
        C[:, c] = np.add.reduceat(X[topo.corners, c], topo.corner_ptr[:-1]) / sizes
    return C


def _faces_of(topo):
    """The faces as :func:`face_area_vectors` takes them (an (m, k) array when all have k corners)."""
    sizes = np.diff(topo.corner_ptr)
    if len(sizes) and np.all(sizes == sizes[0]):
        return topo.corners.reshape(-1, int(sizes[0]))
    return [topo.corners[a:b] for a, b in zip(topo.corner_ptr[:-1], topo.corner_ptr[1:], strict=True)]


def face_normals_areas(V, topo: FaceTopology, faces=None, backend=None):
    """Unit normals (zero for zero-area faces) and areas of the faces, from their area vectors
    (:func:`smoothcli.mesh.geometry.face_area_vectors`: polygons by their fan triangles); compiled
    when ``backend`` (a chosen back end) has the kernels.

    Examples
    --------
    >>> t = face_topology(np.array([[0, 1, 2]]), 3)
    >>> N, A = face_normals_areas(np.array([[0., 0, 0], [2, 0, 0], [0, 2, 0]]), t)
    >>> N.tolist(), A.tolist()
    ([[0.0, 0.0, 1.0]], [2.0])
    """
    k = _chosen_kernel(backend, "face_normals_areas")
    if k is not None:
        N, A = np.empty((topo.n_faces, 3)), np.empty(topo.n_faces)
        k(topo.corner_ptr, topo.corners, np.ascontiguousarray(V, dtype=np.float64), N, A)
        return N, A
    av = face_area_vectors(V, _faces_of(topo) if faces is None else faces)
    length = np.sqrt(np.einsum("ij,ij->i", av, av))
    N = np.zeros_like(av)
    ok = length > 0
    N[ok] = av[ok] / length[ok, None]
    return N, 0.5 * length


def mean_adjacent_distance(centroids, topo: FaceTopology, backend=None) -> float:
    """Mean distance between the centroids of faces that share a side: the length unit of
    ``sigma_s`` and ``radius``; 0 when no faces share a side (a triangle soup, whose normals the
    filters then leave as they are).

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    >>> t = face_topology(np.array([[0, 1, 2], [0, 2, 3]]), 4)
    >>> bool(np.isclose(mean_adjacent_distance(face_centroids(V, t), t), np.sqrt(2) / 3))
    True
    """
    C = np.asarray(centroids, dtype=np.float64)
    k = _chosen_kernel(backend, "pair_distances")
    if len(topo.pairs) and k is not None:
        d = np.empty(len(topo.pairs))
        k(topo.pairs, np.ascontiguousarray(C), d)
        return float(d.mean())
    if len(topo.pairs):
        d = C[topo.pairs[:, 0]] - C[topo.pairs[:, 1]]
        return float(np.sqrt(np.einsum("ij,ij->i", d, d)).mean())
    return 0.0


def _unit_rows(S):
    length = np.sqrt(np.einsum("ij,ij->i", S, S))
    out = np.zeros_like(S)
    ok = length > 0
    out[ok] = S[ok] / length[ok, None]
    return out


def _row_sums(ptr, w, X, idx):
    """``sum_t w[t] X[idx[t]]`` per CSR row, summed in row order."""
    rows = _csr_rows(ptr)
    m = len(ptr) - 1
    return np.stack([np.bincount(rows, weights=w * X[idx, c], minlength=m) for c in range(3)], axis=1)


# ---------------------------------------------------------------------------------------------------
# The normal filters


def bilateral_spatial_weights(centroids, areas, rings, sigma_s, backend=None):
    """Per entry of ``rings``: ``A_j exp(-|c_i - c_j|^2 / (2 sigma_s^2))`` (``sigma_s`` a length).

    Examples
    --------
    >>> C = np.array([[0., 0, 0], [1, 0, 0]])
    >>> w = bilateral_spatial_weights(C, np.array([1.0, 2.0]), (np.array([0, 1, 2]), np.array([1, 0])), 1.0)
    >>> np.allclose(w, [2 * np.exp(-0.5), np.exp(-0.5)])
    True
    """
    ptr, idx = rings
    k = _chosen_kernel(backend, "spatial_weights")
    if k is not None:
        out = np.empty(len(idx))
        k(ptr, idx, np.ascontiguousarray(centroids, dtype=np.float64), np.ascontiguousarray(areas, dtype=np.float64),
          2.0 * sigma_s * sigma_s, out)
        return out
    rows = _csr_rows(ptr)
    d = centroids[rows] - centroids[idx]
    return areas[idx] * np.exp(-np.einsum("ij,ij->i", d, d) / (2.0 * sigma_s * sigma_s))


def bilateral_normals(normals, rings, spatial, sigma_r, iterations=1, backend=None):
    """Zheng et al. 2011's local bilateral normal filter, ``iterations`` times.

    ``n_i <- normalise(sum_j spatial_ij exp(-|n_i - n_j|^2 / (2 sigma_r^2)) n_j)`` over the row i of
    ``rings`` (faces sharing a vertex with i, itself excluded), ``spatial`` from
    :func:`bilateral_spatial_weights`.

    Examples
    --------
    >>> N = np.array([[0., 0, 1], [0, 0.6, 0.8], [1, 0, 0]])
    >>> rings = (np.array([0, 2, 4, 6]), np.array([1, 2, 0, 2, 0, 1]))
    >>> out = bilateral_normals(N, rings, np.ones(6), 0.35)
    >>> np.allclose(np.linalg.norm(out, axis=1), 1)
    True
    """
    ptr, idx = rings
    N = np.ascontiguousarray(normals, dtype=np.float64)
    be = _backend_for(backend, len(N))
    inv = 1.0 / (2.0 * sigma_r * sigma_r)
    k = be.kernel("bilateral_pass")
    rows = _csr_rows(ptr) if k is None else None
    for _ in range(int(iterations)):
        if k is not None:
            out = np.empty_like(N)
            k(ptr, idx, spatial, N, inv, out)
        else:
            d = N[rows] - N[idx]
            w = spatial * np.exp(-np.einsum("ij,ij->i", d, d) * inv)
            out = _unit_rows(_row_sums(ptr, w, N, idx))
        N = out
    return N


def sun_normals(normals, rings, threshold, iterations=1, backend=None):
    """Sun et al. 2007's normal filter, ``iterations`` times:
    ``n_i <- normalise(sum_j max(0, n_i . n_j - T)^2 n_j)`` over row i of ``rings`` (itself included).

    Examples
    --------
    >>> N = np.array([[0., 0, 1], [0, 0.6, 0.8], [1, 0, 0]])
    >>> rings = (np.array([0, 3, 6, 9]), np.array([0, 1, 2, 0, 1, 2, 0, 1, 2]))
    >>> sun_normals(N, rings, 0.5)[2].tolist()  # nothing within 60 degrees: it keeps its own
    [1.0, 0.0, 0.0]
    """
    ptr, idx = rings
    N = np.ascontiguousarray(normals, dtype=np.float64)
    be = _backend_for(backend, len(N))
    k = be.kernel("sun_pass")
    rows = _csr_rows(ptr) if k is None else None
    for _ in range(int(iterations)):
        if k is not None:
            out = np.empty_like(N)
            k(ptr, idx, N, float(threshold), out)
        else:
            x = np.einsum("ij,ij->i", N[rows], N[idx]) - threshold
            w = np.where(x > 0, x * x, 0.0)
            out = _unit_rows(_row_sums(ptr, w, N, idx))
        N = out
    return N


def _patch_pairs(ptr, idx, chunk=1 << 21):
    """The face pairs of each CSR row, in chunks of about ``chunk`` pairs: a list of
    ``(rows, starts, fi, fj)`` with the rows that have pairs, where each one's pairs start, and the
    pairs' faces."""
    m = len(ptr) - 1
    sizes = np.diff(ptr)
    per_row = sizes * (sizes - 1) // 2
    cost = np.cumsum(per_row)
    out, start = [], 0
    while start < m:
        stop = int(np.searchsorted(cost, (cost[start - 1] if start else 0) + chunk, side="right"))
        stop = min(max(stop, start + 1), m)
        pos = np.arange(ptr[start], ptr[stop], dtype=np.int64)
        later = np.repeat(ptr[start + 1:stop + 1], sizes[start:stop]) - pos - 1
        fi, fj = idx[np.repeat(pos, later)], idx[_ranges(pos + 1, later)]
        rows = np.arange(start, stop)[per_row[start:stop] > 0]
        starts = np.zeros(len(rows), dtype=np.int64)
        np.cumsum(per_row[rows][:-1], out=starts[1:])
        out.append((rows, starts, fi, fj))
        start = stop
    return out


def _patch_max_difference(ptr, idx, N, chunks=None):
    """Largest |n_i - n_j| over the pairs of each CSR row (-1 for a row of one face)."""
    big = np.full(len(ptr) - 1, -1.0)
    for rows, starts, fi, fj in _patch_pairs(ptr, idx) if chunks is None else chunks:
        if len(rows):
            d = N[fi] - N[fj]
            big[rows] = np.maximum.reduceat(np.einsum("ij,ij->i", d, d), starts)
    has = big >= 0
    big[has] = np.sqrt(big[has])
    return big


def patch_consistency(normals, areas, patches, inner_edges, pairs, backend=None, patch_pairs=None):
    """Zhang et al. 2015's patch consistency H and each patch's mean normal.

    ``H = max_{i,j in P} |n_i - n_j| * max_{e in E_P} phi(e) / (sum_{e in E_P} phi(e) + 1e-9)`` with
    phi(e) = |n_i - n_j| over the faces of inner edge e (a side both faces of which are in the
    patch); inf for a patch without inner edges. The mean normal is the normalised area-weighted sum.

    Returns
    -------
    H : (m,) array
    mean_normals : (m, 3) array

    Examples
    --------
    >>> t = face_topology(np.array([[0, 1, 2], [0, 2, 3]]), 4)
    >>> N = np.array([[0., 0, 1], [0, 0, 1]])
    >>> P = ring_neighbourhoods(t)
    >>> H, M = patch_consistency(N, np.ones(2), P, patch_inner_edges(t, P), t.pairs)
    >>> H.tolist(), M.tolist()
    ([0.0, 0.0], [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    """
    pptr, pidx = patches
    eptr, eidx = inner_edges
    N = np.ascontiguousarray(normals, dtype=np.float64)
    A = np.ascontiguousarray(areas, dtype=np.float64)
    m = len(pptr) - 1
    be = _backend_for(backend, m)
    k = be.kernel("patch_consistency")
    if k is not None:
        H, M, saliency = np.empty(m), np.empty((m, 3)), np.empty(len(pairs))
        be.kernel("side_saliency")(np.ascontiguousarray(pairs), N, saliency)
        k(pptr, pidx, eptr, eidx, saliency, N, A, H, M)
        return H, M
    big = _patch_max_difference(pptr, pidx, N, patch_pairs)
    M = _unit_rows(_row_sums(pptr, A[pidx], N, pidx))
    d = N[pairs[:, 0]] - N[pairs[:, 1]]
    tv = np.sqrt(np.einsum("ij,ij->i", d, d))[eidx]
    rows = _csr_rows(eptr)
    total = np.bincount(rows, weights=tv, minlength=m)
    top = np.full(m, -1.0)
    np.maximum.at(top, rows, tv)
    H = np.full(m, np.inf)
    ok = (top >= 0) & (big >= 0)
    H[ok] = big[ok] * top[ok] / (total[ok] + 1e-9)
    return H, M


def guidance_normals(normals, areas, patches, inner_edges, pairs, backend=None, patch_pairs=None):
    """Zhang et al. 2015's guidance: for each face, the mean normal of the most consistent patch
    (smallest :func:`patch_consistency` H) among the patches that contain it.

    Examples
    --------
    >>> t = face_topology(np.array([[0, 1, 2], [0, 2, 3]]), 4)
    >>> P = ring_neighbourhoods(t)
    >>> G = guidance_normals(np.array([[0., 0, 1], [0, 0, 1]]), np.ones(2), P, patch_inner_edges(t, P), t.pairs)
    >>> G.tolist()
    [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]
    """
    pptr, pidx = patches
    be = _backend_for(backend, len(pptr) - 1)
    H, M = patch_consistency(normals, areas, patches, inner_edges, pairs, backend=be, patch_pairs=patch_pairs)
    k = be.kernel("select_guidance")
    if k is not None:
        G = np.empty_like(M)
        k(pptr, pidx, H, M, G)
        return G
    rows = _csr_rows(pptr)
    o = np.lexsort((H[pidx], rows))  # stable: equal H keep face order
    return M[pidx[o[pptr[:-1]]]] if len(pidx) else M.copy()


def joint_bilateral_normals(normals, centroids, areas, guidance, neighbourhoods, sigma_s, sigma_r,
                            backend=None):
    """One joint bilateral pass (Zhang et al. 2015, eq. 1):
    ``n_i <- normalise(sum_j A_j exp(-|c_i - c_j|^2 / 2 sigma_s^2) exp(-|g_i - g_j|^2 / 2 sigma_r^2) n_j)``
    over row i of ``neighbourhoods`` (``sigma_s`` a length, ``g`` the guidance normals).

    Examples
    --------
    >>> N = np.array([[0., 0, 1], [0, 0.6, 0.8]])
    >>> nb = (np.array([0, 2, 4]), np.array([0, 1, 0, 1]))
    >>> out = joint_bilateral_normals(N, np.zeros((2, 3)), np.ones(2), N, nb, 1.0, 1e-3)
    >>> np.allclose(out, N)  # guidance this different: each face keeps its own normal
    True
    """
    ptr, idx = neighbourhoods
    N = np.ascontiguousarray(normals, dtype=np.float64)
    C = np.ascontiguousarray(centroids, dtype=np.float64)
    A = np.ascontiguousarray(areas, dtype=np.float64)
    G = np.ascontiguousarray(guidance, dtype=np.float64)
    be = _backend_for(backend, len(N))
    inv_s, inv_r = 1.0 / (2.0 * sigma_s * sigma_s), 1.0 / (2.0 * sigma_r * sigma_r)
    k = be.kernel("joint_bilateral")
    if k is not None:
        out = np.empty_like(N)
        k(ptr, idx, C, N, A, G, inv_s, inv_r, out)
        return out
    rows = _csr_rows(ptr)
    dc, dg = C[rows] - C[idx], G[rows] - G[idx]
    w = A[idx] * np.exp(-np.einsum("ij,ij->i", dc, dc) * inv_s - np.einsum("ij,ij->i", dg, dg) * inv_r)
    return _unit_rows(_row_sums(ptr, w, N, idx))


# ---------------------------------------------------------------------------------------------------
# The vertex update


def vertex_update(V, topo: FaceTopology, normals, iterations, moving=None, backend=None):
    """Sun et al. 2007's vertex update, ``iterations`` times, all vertices at once:
    ``x_i <- x_i + 1/|F_i| sum_{f in F_i} n_f (n_f . (c_f - x_i))``, the centroids ``c_f`` recomputed
    every iteration.

    Parameters
    ----------
    V : (n, 3) array
        Not modified.
    topo : FaceTopology
    normals : (m, 3) array
        The target face normals (unit, or zero for faces that should pull nowhere).
    iterations : int
    moving : (n,) bool array, optional
        Vertices allowed to move (default: all; vertices in no face never move).

    Returns
    -------
    (n, 3) array

    Examples
    --------
    A noisy flat square with its true normal recovers the plane z = mean of the corners' heights:

    >>> V = np.array([[0., 0, 0.1], [1, 0, -0.1], [1, 1, 0.1], [0, 1, -0.1]])
    >>> t = face_topology(np.array([[0, 1, 2, 3]]), 4)
    >>> vertex_update(V, t, np.array([[0., 0, 1]]), 1)[:, 2].tolist()
    [0.0, 0.0, 0.0, 0.0]
    """
    X = np.array(V, dtype=np.float64, order="C")
    N = np.ascontiguousarray(normals, dtype=np.float64)
    be = _backend_for(backend, topo.n_faces)
    count = np.diff(topo.vertex_ptr)
    move = count > 0 if moving is None else (np.asarray(moving, dtype=bool) & (count > 0))
    k = be.kernel("vertex_iterations")
    if k is not None:
        return k(topo.corner_ptr, topo.corners, topo.vertex_ptr, topo.vertex_faces, N, move, int(iterations), X,
                 np.empty_like(X), np.empty(topo.n_faces), topo.triangles_only)
    owner = topo.corner_faces
    Nc = N[owner]
    rows = np.flatnonzero(move)
    k_rows = count[rows].astype(np.float64)
    for _ in range(int(iterations)):
        C = face_centroids(X, topo, backend=be)
        d = np.einsum("ij,ij->i", Nc, C[owner] - X[topo.corners])
        for c in range(3):
            s = np.bincount(topo.corners, weights=Nc[:, c] * d, minlength=topo.n_vertices)
            X[rows, c] += s[rows] / k_rows
    return X


# ---------------------------------------------------------------------------------------------------
# Choosing parameters from the mesh: the noise level, and Stein's unbiased risk estimate (SURE)

# The isotropic low-pass: smoothcli taubin's defaults. It serves the noise estimate and the blend.
LOWPASS = {"iterations": 10, "lambda_": 0.5, "pass_band": 0.1}
# The median |normal residual| of LOWPASS, over 0.6745 (a Gaussian's median absolute value), over
# the RMS noise along the normals: 0.83 to 0.89 on generated pairs (spheres, tori, cubes, cylinders, a
# CAD part; Gaussian noise 0.1 to 0.6 mean edge lengths) and on noise added to real scans. The median
# keeps the low-pass's rounding of sharp edges (the residual of a few vertices) out of the estimate;
# below about 0.1 mean edge lengths on CAD parts it still overestimates (by 1.1 to 1.4 at 0.05).
NOISE_CALIBRATION = 0.87 * 0.6745
PROBE_STEP = 0.01  # the SURE probe's step, in noise levels
SURE_TOLERANCE = 0.01  # candidates within this x the noise variance of the least risk count as equal
SAMPLE_FACES = 150_000  # parameters of bigger meshes are chosen on a sample of about this many faces
_COUNTS = (1, 2, 3, 5, 8, 12, 20, 30, 50, 80, 120, 200, 300, 500)  # bilateral/sun candidates


def lowpass(V, faces, boundary="free", pinned=None):
    """The isotropic low-pass :data:`LOWPASS` (Taubin lambda|mu) of the same vertices, with the same
    boundary rule and pins (``free`` is Taubin's ``free``).

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    >>> lowpass(V, F, boundary="fixed")[1:].tolist() == V[1:].tolist()
    True
    """
    from smoothcli.filters import taubin

    return taubin(V, faces, boundary=boundary, pinned=pinned, **LOWPASS)


def noise_level(V, faces, smoothed=None):
    """Estimated RMS of the noise along the normals, and the normals it is measured along.

    The median absolute residual of the isotropic low-pass (:func:`lowpass`) along its vertex
    normals, over :data:`NOISE_CALIBRATION` (a Gaussian's median absolute value times the fraction of
    the noise that the low-pass removes). Vertices in no face are left out.

    Parameters
    ----------
    V : (n, 3) array
    faces : faces (anything :func:`smoothcli.mesh.geometry.vertex_normals` takes)
    smoothed : (n, 3) array, optional
        ``lowpass(V, faces)`` when already computed.

    Returns
    -------
    sigma : float
        In the coordinates' units.
    normals : (n, 3) array
        Unit vertex normals of the smoothed mesh (zero for vertices in no face).

    Examples
    --------
    >>> import trimesh
    >>> from smoothcli.analysis.noise import add_noise
    >>> s = trimesh.creation.icosphere(subdivisions=4)
    >>> noisy = add_noise(s.vertices, s.faces, sigma=0.01, absolute=True, seed=0)
    >>> 0.009 < noise_level(noisy, s.faces)[0] < 0.011
    True
    """
    from smoothcli.mesh.geometry import vertex_normals

    X = lowpass(V, faces) if smoothed is None else smoothed
    normals = vertex_normals(X, faces)
    used = np.any(normals != 0, axis=1)
    r = np.einsum("ij,ij->i", V - X, normals)[used]
    sigma = float(np.median(np.abs(r)) / NOISE_CALIBRATION) if len(r) else 0.0
    return sigma, normals


def _n_probes(n_vertices):
    """SURE probes: more where they are cheap (a single probe's estimate is noisier on small meshes)."""
    return int(min(8, max(1, round(40_000 / max(n_vertices, 1)))))


def _probe_signs(n_vertices, n_probes, seed=20150):
    """Random signs (n_probes, n) for the SURE probes, drawn in vertex order: :func:`denoise` works
    in a spatial order of the vertices, so the probe follows the geometry, not the file's numbering."""
    return np.random.default_rng(seed).choice(np.array([-1.0, 1.0]), size=(n_probes, n_vertices))


def sure_risk(X, Y, normals, sigma, probes, probe_outputs, delta, weight=None):
    """Stein's unbiased estimate of the mean squared error along the normals of a denoised ``X``.

    For ``Y = truth + noise`` with noise of variance ``sigma^2`` along the unit ``normals``:
    ``E|n . (X - truth)|^2 = E|n . (X - Y)|^2 - sigma^2 + 2 sigma^2 div`` per vertex, where the
    divergence ``div`` of the filter is estimated by Monte Carlo (Ramani, Blu, Unser 2008): the
    filter is run again on ``Y + delta b n`` for random signs ``b`` and
    ``div ~ b . n . (X' - X) / delta``.

    Parameters
    ----------
    X, Y : (n, 3) arrays
        Output and input of the filter.
    normals : (n, 3) array
    sigma : float
    probes : (p, n) array of signs; probe_outputs : list of p (n, 3) arrays
    delta : float
    weight : (n,) array, optional
        Which vertices count (default: those with a normal).

    Returns
    -------
    float
        The estimated mean squared error per counted vertex.

    Examples
    --------
    The identity filter's risk is the noise variance:

    >>> rng = np.random.default_rng(0)
    >>> Y = rng.normal(size=(1000, 3)); n = np.tile([0., 0, 1], (1000, 1)); b = np.ones((1, 1000))
    >>> round(sure_risk(Y, Y, n, 0.5, b, [Y + 0.01 * n], 0.01), 12)
    0.25
    """
    w = np.any(normals != 0, axis=1).astype(np.float64) if weight is None else weight
    total = w.sum()
    if total == 0:
        return 0.0
    r = np.einsum("ij,ij->i", X - Y, normals)
    div = np.mean([np.einsum("ij,ij->i", Xp - X, normals) @ (w * b)
                   for b, Xp in zip(probes, probe_outputs, strict=True)])
    return float(((w * r * r).sum() - sigma * sigma * total + 2.0 * sigma * sigma * div / delta) / total)


# ---------------------------------------------------------------------------------------------------
# The methods, as traces of candidates


class _Setup:
    """What a method needs besides the positions, built once from the input (the probes share it:
    a neighbourhood that changed with the probe would make the filter jump, not vary)."""

    def __init__(self, method, V, topo, p, be):
        self.faces = _faces_of(topo)
        if method == "guided":
            C = face_centroids(V, topo, backend=be)
            rings = ring_neighbourhoods(topo, include_self=False, backend=be)
            self.patches = ring_neighbourhoods(topo, include_self=True, backend=be)
            self.inner = patch_inner_edges(topo, self.patches, backend=be)
            self.near = radius_neighbourhoods(topo, C, p["radius"] * mean_adjacent_distance(C, topo, be), rings=rings,
                                              backend=be)
            sizes = np.diff(self.patches[0])
            small = int((sizes * (sizes - 1) // 2).sum()) <= 4_000_000
            self.patch_pairs = _patch_pairs(*self.patches) if be.module is None and small else None
        elif method == "bilateral":
            self.rings = ring_neighbourhoods(topo, include_self=False, backend=be)
        else:
            self.rings = ring_neighbourhoods(topo, include_self=True, backend=be)


def _trace(method, Y, topo, setup, p, moving, be, counts):
    """Yield ``(k, X_k)`` for each k of the increasing ``counts``: the result after k normal
    iterations (guided: k normal + vertex rounds; bilateral, sun: k normal iterations on the input's
    normals, then the vertex iterations from the input)."""
    vit = p["vertex_iterations"]
    if method == "guided":
        X = Y
        for it in range(1, counts[-1] + 1):
            C = face_centroids(X, topo, backend=be)
            N, A = face_normals_areas(X, topo, setup.faces, backend=be)
            G = guidance_normals(N, A, setup.patches, setup.inner, topo.pairs, backend=be,
                                 patch_pairs=setup.patch_pairs)
            sigma_s = p["sigma_s"] * mean_adjacent_distance(C, topo, be)
            if sigma_s > 0:
                N = joint_bilateral_normals(N, C, A, G, setup.near, sigma_s, p["sigma_r"], backend=be)
            X = vertex_update(X, topo, N, vit, moving, backend=be)
            if it in counts:
                yield it, X
        return
    N, A = face_normals_areas(Y, topo, setup.faces, backend=be)
    if method == "bilateral":
        C = face_centroids(Y, topo, backend=be)
        sigma_s = p["sigma_s"] * mean_adjacent_distance(C, topo, be)
        spatial = bilateral_spatial_weights(C, A, setup.rings, sigma_s, backend=be) if sigma_s > 0 else None
    done = 0
    for k in counts:
        if method == "sun":
            N = sun_normals(N, setup.rings, p["threshold"], k - done, backend=be)
        elif spatial is not None:
            N = bilateral_normals(N, setup.rings, spatial, p["sigma_r"], k - done, backend=be)
        done = k
        yield k, vertex_update(Y, topo, N, vit, moving, backend=be)


def _candidate_counts(method, given, top):
    if given is not None:
        return (given,)
    if method == "guided":
        return tuple(range(1, top + 1))
    return tuple(k for k in _COUNTS if k < top) + (top,)


class _Selection:
    """The parameters SURE chose, with the chosen output when the whole mesh was the sample."""

    def __init__(self, iterations, blend, X=None, risk=None, candidates=()):
        self.iterations, self.blend, self.X, self.risk = iterations, blend, X, risk
        self.candidates = list(candidates)  # (normal iterations, estimated risk) tried


def _select(method, Y, topo, setup, p, moving, be, sigma, normals, smoothed, boundary, pinned, counts,
            blend_given, weight=None):
    """Run the candidates on ``Y`` and on probes ``Y + delta b n`` in lockstep; keep the count, then
    the blend with the low-pass, of least estimated risk (within :data:`SURE_TOLERANCE` the one that
    smooths more)."""
    delta = PROBE_STEP * sigma
    probes = _probe_signs(len(Y), _n_probes(len(Y)))
    inputs = [Y] + [Y + delta * b[:, None] * normals for b in probes]
    tol = SURE_TOLERANCE * sigma * sigma
    traces = [_trace(method, X0, topo, setup, p, moving, be, counts) for X0 in inputs]
    results = []  # (k, risk, X, probe outputs)
    best, worse = np.inf, 0
    for steps in zip(*traces, strict=True):
        k = steps[0][0]
        X, Xp = steps[0][1], [s[1] for s in steps[1:]]
        risk = sure_risk(X, Y, normals, sigma, probes, Xp, delta, weight)
        results.append((k, risk, X, Xp))
        if risk < best:
            best, worse = risk, 0
        elif risk > best + 5 * tol:
            worse += 1
            if worse >= (3 if method == "guided" else 2):
                break  # rising for good: more smoothing only erodes the shape
    k, risk, X, Xp = max((r for r in results if r[1] <= best + tol), key=lambda r: r[0])
    if blend_given is not None:
        if blend_given:
            X = (1 - blend_given) * X + blend_given * (lowpass(Y, setup.faces, boundary, pinned) if smoothed is None
                                                        else smoothed)
        return _Selection(k, blend_given, X, risk, [(r[0], r[1]) for r in results])
    if smoothed is None:
        smoothed = lowpass(Y, setup.faces, boundary, pinned)
    low = [smoothed] + [lowpass(Y0, setup.faces, boundary, pinned) for Y0 in inputs[1:]]
    risks = []
    for a in np.round(np.linspace(0.0, 1.0, 11), 1):
        mixed = [(1 - a) * q + a * s for q, s in zip([X] + Xp, low, strict=True)]
        risks.append((a, sure_risk(mixed[0], Y, normals, sigma, probes, mixed[1:], delta, weight)))
    least = min(r for _, r in risks)
    a = min(a for a, r in risks if r <= least + tol)
    return _Selection(k, float(a), (1 - a) * X + a * smoothed if a else X, least, [(r[0], r[1]) for r in results])


def _sample(V, topo, target, rings=3):
    """A sample of about ``target`` faces for choosing the parameters of a big mesh: the faces whose
    centroids fall in some cells of a grid over the bounding box (cells of about ``target / 8``
    faces, taken in the order of a hash of their grid coordinates, so the sample follows the
    geometry, not the numbering). Returns the sample's vertices (indices into V), its topology, and
    the weight of each of its vertices in the risk: 0 within ``rings`` rings of a cut.

    Examples
    --------
    >>> import trimesh
    >>> s = trimesh.creation.icosphere(subdivisions=5)
    >>> keep, sub, w = _sample(s.vertices, face_topology(s.faces, len(s.vertices)), 8000)
    >>> 8000 <= sub.n_faces < 10000, bool(0.2 < w.mean() < 0.9)
    (True, True)
    """
    C = face_centroids(V, topo, backend=_Backend(False))
    N, A = face_normals_areas(V, topo)
    lo = V.min(axis=0)
    size = math.sqrt(max(A.sum(), 1e-300) / topo.n_faces * target / 8 / 1.5)
    cell = np.floor((C - lo) / size).astype(np.int64)
    cell -= cell.min(axis=0)
    dims = cell.max(axis=0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    cells, count = np.unique(key, return_counts=True)
    with np.errstate(over="ignore"):
        h = (cells.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(20)
    order = np.argsort(h, kind="stable")
    taken = cells[order[:int(np.searchsorted(np.cumsum(count[order]), target)) + 1]]
    faces = np.flatnonzero(np.isin(key, taken))
    sizes = np.diff(topo.corner_ptr)[faces]
    corners = topo.corners[_ranges(topo.corner_ptr[faces], sizes)]
    keep, local = np.unique(corners, return_inverse=True)
    ptr = np.zeros(len(faces) + 1, dtype=np.int64)
    np.cumsum(sizes, out=ptr[1:])
    sub = face_topology([local[a:b] for a, b in zip(ptr[:-1], ptr[1:], strict=True)]
                        if not np.all(sizes == 3) else local.reshape(-1, 3), len(keep))
    cut = sub.boundary & ~topo.boundary[keep]
    owner = sub.corner_faces
    for _ in range(rings):
        touched = np.bincount(owner, weights=cut[sub.corners].astype(np.float64), minlength=sub.n_faces) > 0
        cut = cut.copy()
        cut[sub.corners[touched[owner]]] = True
    return keep, sub, (~cut).astype(np.float64)


# ---------------------------------------------------------------------------------------------------
# denoise


def denoise_parameters(method=DEFAULT_METHOD, defaults="mesh", noise=None, **given):
    """The parameters :func:`denoise` starts from: the given ones, the literature's, and ``sigma_r``
    from the noise level (``defaults="mesh"``). ``normal_iterations`` is the most that SURE may
    choose, ``blend`` None when SURE chooses it.

    Parameters
    ----------
    method : {'guided', 'bilateral', 'sun'}
    defaults : {'mesh', 'literature'}
    noise : float, optional
        The noise level over the mean edge length, when already estimated.
    **given
        Parameters fixed by the caller (None: choose).

    Returns
    -------
    dict
        Every parameter of ``method`` (names as in :data:`PARAMETERS`).

    Examples
    --------
    >>> denoise_parameters("sun", defaults="literature", threshold=0.4)
    {'normal_iterations': 20, 'vertex_iterations': 50, 'threshold': 0.4, 'blend': 0.0}
    """
    method = _check_method(method)
    if defaults not in DEFAULTS:
        raise ParameterError(f"defaults must be one of {', '.join(DEFAULTS)}, got {defaults!r}")
    out = {}
    for name, value in given.items():
        if value is not None and method not in PARAMETERS[name].literature:
            takers = " or ".join(m for m in METHODS if m in PARAMETERS[name].literature)
            raise ParameterError(f"{name} applies to method {takers} only, not {method}")
    for name, p in PARAMETERS.items():
        if method not in p.literature:
            continue
        value = check_parameter(name, given.get(name))
        if value is None:
            value = p.literature[method]
            if defaults == "mesh" and name == "sigma_r" and noise is not None:
                value = float(np.clip(0.35 * np.sqrt(noise / 0.28), 0.2, 0.5))
            elif defaults == "mesh" and name == "blend":
                value = None
        out[name] = value
    return out


def _check_method(method):
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    return method


def denoise(vertices, faces, method=DEFAULT_METHOD, *, normal_iterations=None, vertex_iterations=None,
            sigma_s=None, sigma_r=None, radius=None, threshold=None, blend=None, defaults="mesh",
            boundary="free", pinned=None, callback=None, backend=None, report=None):
    """Feature-preserving denoising: filter the face normals, then fit the vertices to them.

    Parameters
    ----------
    vertices : (n, 3) array_like
        Not modified.
    faces : (m, k) int array, list of polygons, or Cells
        Polygon faces (k >= 3; polygon meshes keep their faces: see the module notes).
    method : {'guided', 'bilateral', 'sun'}
        Zhang et al. 2015, Zheng et al. 2011 (local), Sun et al. 2007.
    normal_iterations, vertex_iterations : int, optional
        Literature: 20 and 10 (guided: the vertex iterations follow each normal iteration),
        20 and 10 (bilateral), 20 and 50 (sun). Unless given, the normal iterations are the count
        (at most the literature's) of least estimated error (SURE).
    sigma_s : float, optional
        Spatial Gaussian width, in mean distances between side-sharing face centroids (guided,
        bilateral; literature 1).
    sigma_r : float, optional
        Range Gaussian width, in normal differences |n_i - n_j| (guided, bilateral; literature 0.35;
        unless given, 0.35 x sqrt(noise / 0.28 mean edge lengths) within [0.2, 0.5]).
    radius : float, optional
        Guided neighbourhood radius, in mean distances between side-sharing face centroids
        (literature 2).
    threshold : float, optional
        Sun's T in [0, 1) (literature 0.5).
    blend : float, optional
        Fraction of the output taken from the isotropic Taubin low-pass of the input (0 to 1;
        literature 0); unless given, the weight of least estimated error (SURE).
    defaults : {'mesh', 'literature'}
        Choose the parameters not given from the mesh (noise level, SURE), or take the literature's
        (the authors' code's defaults; no noise estimate, no blend).
    boundary : {'free', 'fixed'}
        Whether vertices on a side used by one face move.
    pinned : sequence of int, optional
        Vertices that never move.
    callback : callable, optional
        ``callback(i, n)`` as the work progresses.
    backend : {None, 'numba', 'numpy'}
        None: the compiled kernels when numba is installed and the job repays loading them.
    report : dict, optional
        Filled with the parameters used (those chosen from the mesh included), the noise estimate
        (``noise``, in mean edge lengths) and the estimated RMS error (``sure_rms``, same units).

    Returns
    -------
    (n, 3) float64 array
        New vertex positions (faces unchanged).

    Raises
    ------
    ParameterError
        A parameter outside its range (the message gives it), a pinned index out of range.
    InputError
        No faces (a curve or points), or vertices that are not 3D or not finite.

    Examples
    --------
    A cube with noisy vertices comes back with flat faces and sharp edges:

    >>> import trimesh
    >>> cube = trimesh.creation.box().subdivide().subdivide()
    >>> rng = np.random.default_rng(0)
    >>> noisy = cube.vertices + rng.normal(0, 0.01, cube.vertices.shape)
    >>> out = denoise(noisy, cube.faces)
    >>> bool(np.abs(np.abs(out).max(axis=1) - 0.5).max() < np.abs(np.abs(noisy).max(axis=1) - 0.5).max())
    True
    """
    method = _check_method(method)
    if boundary not in BOUNDARIES:
        raise ParameterError(f"boundary must be one of {', '.join(BOUNDARIES)}, got {boundary!r}")
    given = {"normal_iterations": normal_iterations, "vertex_iterations": vertex_iterations, "sigma_s": sigma_s,
             "sigma_r": sigma_r, "radius": radius, "threshold": threshold, "blend": blend}
    denoise_parameters(method, defaults, **given)  # bad values fail before any work
    V0 = np.asarray(vertices, dtype=np.float64)
    if V0.ndim != 2:
        raise ParameterError(f"vertices must be an (n, 3) array, got shape {V0.shape}")
    ptr0, corners0 = _faces_as_csr(faces)
    _check_indices(corners0, len(V0))
    if len(ptr0) == 1:
        raise InputError(None, "has no faces (a curve or points): denoise needs a surface; use taubin for curves")
    if V0.shape[1] != 3:
        raise InputError(None, f"denoise needs 3D vertices, got {V0.shape[1]}D")
    if not np.isfinite(V0).all():
        raise InputError(None, "NaN or infinite vertex coordinates")
    # Work in a spatial order of vertices and faces: the kernels then read memory that lies close
    # together, and the sums no longer depend on how the file numbered its vertices.
    order = _spatial_order(V0)
    rank = np.empty(len(V0), dtype=np.int64)
    rank[order] = np.arange(len(V0), dtype=np.int64)
    V = V0[order]
    sizes0 = np.diff(ptr0)
    forder = _spatial_order(np.add.reduceat(V0[corners0], ptr0[:-1], axis=0) / sizes0[:, None])
    sizes = sizes0[forder]
    ptr = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=ptr[1:])
    topo = _topology(ptr, rank[corners0[_ranges(ptr0[:-1][forder], sizes)]], len(V), backend)
    moving = np.diff(topo.vertex_ptr) > 0  # vertices in no face never move
    if boundary == "fixed":
        moving &= ~topo.boundary
    pins = None
    if pinned is not None:
        pins = np.unique(np.asarray(pinned, dtype=np.int64).ravel())
        if len(pins) and (pins[0] < 0 or pins[-1] >= len(V)):
            bad = pins[0] if pins[0] < 0 else pins[-1]
            raise ParameterError(f"pinned vertex {bad} is out of range for {len(V)} vertices (valid 0..{len(V) - 1})")
        pins = np.sort(rank[pins])
        moving[pins] = False
    faces_in = _faces_of(topo)
    noise = smoothed = normals = sigma = None
    if defaults == "mesh":
        smoothed = lowpass(V, faces_in, boundary, pins)
        sigma, normals = noise_level(V, faces_in, smoothed)
        h = mean_edge_length(V, faces_in) or 0.0
        noise = sigma / h if h > 0 else 0.0
    p = denoise_parameters(method, defaults, noise=noise, **given)
    top = p["normal_iterations"]
    runs = 1  # the runs SURE adds: one a probe, on the mesh or its sample
    if defaults == "mesh":
        runs += _n_probes(min(len(V), SAMPLE_FACES // 2)) + (topo.n_faces > SAMPLE_FACES)
    be = _Backend(choose_backend(topo.n_faces, method, top, p["vertex_iterations"], backend, runs) == "numba")
    setup = _Setup(method, V, topo, p, be)
    _progress(callback, 0, 2)
    if defaults == "literature" or not sigma or not moving.any():
        X = next(x for k, x in _trace(method, V, topo, setup, p, moving, be, (top,)) if k == top)
        chosen = _Selection(top, p["blend"] or 0.0, None)
        if chosen.blend:
            smoothed = lowpass(V, faces_in, boundary, pins) if smoothed is None else smoothed
            X = (1 - chosen.blend) * X + chosen.blend * smoothed
    else:
        counts = _candidate_counts(method, normal_iterations, top)
        if topo.n_faces <= SAMPLE_FACES:
            chosen = _select(method, V, topo, setup, p, moving, be, sigma, normals, smoothed, boundary, pins, counts,
                             p["blend"])
            X = chosen.X
        else:  # choose on a sample, then one run of the whole mesh with the choice
            keep, sub, weight = _sample(V, topo, SAMPLE_FACES)
            chosen = _select(method, V[keep], sub, _Setup(method, V[keep], sub, p, be), p, moving[keep], be, sigma,
                             normals[keep], None, boundary, None, counts, p["blend"], weight)
            k = chosen.iterations
            X = next(x for i, x in _trace(method, V, topo, setup, p, moving, be, (k,)) if i == k)
            if chosen.blend:
                X = (1 - chosen.blend) * X + chosen.blend * smoothed
    X[~moving] = V[~moving]  # exactly: a blend of two equal numbers may differ in the last bit
    _progress(callback, 2, 2)
    if report is not None:
        report.update(p)
        report.update(normal_iterations=chosen.iterations, blend=chosen.blend, method=method, backend=be.name)
        if noise is not None:
            report["noise"] = noise
            known = chosen.risk is not None and h > 0
            report["sure_rms"] = float(np.sqrt(max(chosen.risk, 0.0)) / h) if known else None
            report["sure_candidates"] = {k: float(np.sqrt(max(r, 0.0)) / h) for k, r in chosen.candidates}
    return X[rank]


def _spatial_order(P):
    """Indices that sort the points ``P`` along a Morton (Z-order) curve over their bounding box
    (2^21 steps a side; points in one step keep their order): near points get near indices,
    whatever order they came in.

    Examples
    --------
    >>> _spatial_order(np.array([[1., 1, 1], [0, 0, 0], [1, 0, 0]])).tolist()
    [1, 2, 0]
    """
    lo = P.min(axis=0)
    span = float(np.max(P.max(axis=0) - lo))
    q = np.floor((P - lo) * ((2 ** 21 - 1) / span if span > 0 else 0.0)).astype(np.uint64)
    code = np.zeros(len(P), dtype=np.uint64)
    for axis in range(3):
        x = q[:, axis] & np.uint64(0x1FFFFF)
        for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                            (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
            x = (x | (x << np.uint64(shift))) & np.uint64(mask)
        code |= x << np.uint64(axis)
    return np.argsort(code, kind="stable")


def _progress(callback, i, n):
    if callback is not None:
        callback(i, n)


__all__ = ["PARAMETERS", "METHODS", "BOUNDARIES", "DEFAULTS", "Parameter", "FaceTopology", "check_parameter",
           "choose_backend", "warm_up", "face_topology", "ring_neighbourhoods", "radius_neighbourhoods",
           "patch_inner_edges", "face_centroids", "face_normals_areas", "mean_adjacent_distance",
           "bilateral_spatial_weights", "bilateral_normals", "sun_normals", "patch_consistency",
           "guidance_normals", "joint_bilateral_normals", "vertex_update", "lowpass", "noise_level",
           "sure_risk", "denoise_parameters", "denoise"]

