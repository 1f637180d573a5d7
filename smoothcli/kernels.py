"""The smoothing passes ``x <- x + c (W x - x)``: a compiled two-core kernel with a scipy fallback.

Every smoothing filter spends its time here: Taubin with N iterations is 2N passes of a sparse,
row-normalised operator ``W`` over the ``(n, d)`` positions. Two back ends give the same numbers
(to a few units in the last place):

``numba``
    A fused row loop compiled with numba (the optional ``fast`` extra): for each row it gathers
    ``W_i x`` for all ``d`` columns and writes ``x_i + c (W_i x - x_i)`` straight into a ping-pong
    buffer, one block of rows per thread. No temporaries, one read of the matrix and of the positions
    per pass, and both cores busy, where scipy's product is single-threaded and needs three more
    array passes for the update. Small problems, ``set_threads(1)`` and forked worker processes run
    the same loop on one thread.
``scipy``
    ``W @ x`` followed by in-place updates; bit-for-bit the formula ``x + c * (W @ x - x)`` with scipy's
    product. For a :class:`UniformOperator` under ``_SCIPY_ROWS`` rows (and no row much longer than
    the mean), ``W @ x`` is computed with numpy alone, each row's neighbours summed in order and then
    scaled by ``1/deg``: the same to a few units in the last place, and small uniform jobs never
    import scipy (about 0.2 s, most of a small file's run). The edge-pattern build likewise.

numba is imported lazily, and only when the problem is big enough to repay its import and the
loading of the cached machine code (about half a second in a fresh process, see ``_COSTS``), so a
batch of small files never imports it. ``SMOOTHCLI_BACKEND=scipy`` forces the fallback,
``SMOOTHCLI_BACKEND=numba`` uses the compiled kernel whatever the size.

A :class:`UniformOperator` (the umbrella operator, row ``i`` = ``1/deg_i`` on its neighbours) is
accepted wherever a CSR matrix is: the kernel then reads only the int32 column indices, not the
float64 weights, about 40% fewer bytes a pass.
"""
from __future__ import annotations

import glob
import os
import sys
import threading
import time

import numpy as np

from smoothcli.errors import ParameterError

__all__ = ["UniformOperator", "apply_passes", "iterate_passes", "set_threads", "get_threads", "backend", "backend_info",
           "warm_up", "edge_pattern", "uniform_adjacency"]

ENV_BACKEND = "SMOOTHCLI_BACKEND"

# The one-off cost of switching to numba in a fresh process and the time it saves per vertex, pass
# and coordinate column, rounded up (costs) and down (saving) from bench/RESULTS.md on the 2-core
# machine: import 0.2 s, load 0.29 s, compile 2.3 s; at 655k vertices scipy 28-30 ms a pass, the
# compiled kernel 12-14 ms (7e-9 s per vertex x column), slower when another process holds a core.
_COSTS = {
    "import": 0.25,  # `import numba` (s)
    "load": 0.35,  # loading the cached kernels and starting the thread pool (s)
    "compile": 4.0,  # compiling them when no cache exists (first run, read-only install) (s)
    "saved": 4.0e-9,  # scipy minus numba, per vertex x pass x column (s)
}
# With the kernel loaded, numba wins from about this many rows (below, its call overhead dominates),
# and two threads from about this many (below, waking the second thread costs more than it saves).
_MIN_ROWS_WARM = 2000
_MIN_ROWS_PARALLEL = 20000
_PROBE = 32  # passes between two comparisons of the parallel and the one-thread kernel
_SERIAL_MARGIN = 0.8  # one thread takes over when its pass took under this fraction of a parallel one
_BUILD_PASSES = 55  # numba saves about as much on an edge-pattern build as on this many passes
# Without the compiled kernel, meshes from this many rows use scipy's sparse products and sums (its
# import, about 0.2 s, pays off); smaller ones, numpy only, so that a batch of small files never
# imports scipy for uniform weights.
_SCIPY_ROWS = 50_000
_MAX_BUILD_BLOCKS = 4  # parallel blocks of the edge-pattern build (its counts grow with their square)
# Passes over a UniformOperator run in breadth-first vertex order from this many passes and rows on:
# renumbering costs about five passes, and saves a fifth of each on a mesh stored in a scattered order.
_REORDER_PASSES = 40
_REORDER_ROWS = 100_000
# ... and only when at least this fraction of the entries reaches more than this many rows away (about
# 0.8 MB of positions, the cache a core has): 50% on a subdivided icosphere, under 2% on scans.
_REORDER_FAR = 0.2
_REORDER_WINDOW = 32768


# --------------------------------------------------------------------------------------------------
# Operators


class UniformOperator:
    """Umbrella operator: ``W[i, j] = 1 / deg_i`` for the ``deg_i`` column indices of row ``i``.

    The same matrix as ``scipy.sparse.csr_matrix((inv_degree[row], indices, indptr))`` but stored
    without the float64 weights, which the kernel recomputes per row. A row that holds only its own
    index is an identity row (the vertex stays); an empty row is a zero row (as in CSR).

    Parameters
    ----------
    indptr : (n + 1,) int array
        Row starts, as in CSR.
    indices : (nnz,) int array
        Column indices (neighbours) of each row; no duplicates expected (a duplicate counts twice).

    Examples
    --------
    >>> import numpy as np
    >>> W = UniformOperator(np.array([0, 2, 3, 4]), np.array([1, 2, 0, 2]))
    >>> W.inv_degree
    array([0.5, 1. , 1. ])
    >>> W.tocsr().toarray()
    array([[0. , 0.5, 0.5],
           [1. , 0. , 0. ],
           [0. , 0. , 1. ]])
    """

    __slots__ = ("indptr", "indices", "_csr")

    def __init__(self, indptr, indices):
        indptr, indices = np.asarray(indptr), np.asarray(indices)
        if indptr.ndim != 1 or indices.ndim != 1 or len(indptr) < 1 or indptr[0] != 0 \
                or indptr[-1] != len(indices) or np.any(np.diff(indptr) < 0):
            raise ValueError("UniformOperator needs a CSR row pointer (starting at 0, non-decreasing, "
                             "ending at len(indices)) and 1-D indices")
        n = len(indptr) - 1
        if len(indices) and (indices.min() < 0 or indices.max() >= n):
            raise ValueError(f"UniformOperator column indices must be in [0, {n})")
        dtype = np.int32 if max(n, len(indices)) < 2**31 else np.int64
        self.indptr = _kernel_array(indptr, dtype)
        self.indices = _kernel_array(indices, dtype)
        self._csr = None

    @classmethod
    def _trusted(cls, indptr, indices):
        """Wrap arrays already known valid (from edge_pattern), skipping the checks' passes over them."""
        op = cls.__new__(cls)
        op.indptr, op.indices, op._csr = indptr, indices, None
        return op

    @classmethod
    def from_csr(cls, W, rtol=1e-12):
        """The uniform operator with the pattern of ``W`` if ``W``'s rows are ``1/deg`` weights, else None.

        Examples
        --------
        >>> import scipy.sparse as sp
        >>> W = sp.csr_matrix(np.array([[0, 0.5, 0.5], [1.0, 0, 0], [0, 0, 1.0]]))
        >>> UniformOperator.from_csr(W).indices
        array([1, 2, 0, 2], dtype=int32)
        >>> UniformOperator.from_csr(2 * W) is None
        True
        """
        W = _as_csr(W)
        op = cls(W.indptr, W.indices)
        expect = np.repeat(op.inv_degree, np.diff(op.indptr))
        return op if np.allclose(W.data, expect, rtol=rtol, atol=0) else None

    @property
    def shape(self):
        n = len(self.indptr) - 1
        return (n, n)

    @property
    def nnz(self):
        return len(self.indices)

    @property
    def degree(self):
        """Entries per row, (n,) int."""
        return np.diff(self.indptr)

    @property
    def inv_degree(self):
        """``1 / deg`` per row (0 for an empty row), (n,) float64."""
        deg = self.degree
        return np.divide(1.0, deg, out=np.zeros(len(deg)), where=deg > 0)

    def tocsr(self):
        """The equivalent ``scipy.sparse.csr_matrix`` (float64 data; built once, then cached)."""
        if self._csr is None:
            import scipy.sparse as sp

            data = np.repeat(self.inv_degree, self.degree)
            self._csr = sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)
        return self._csr

    def diagonal(self):
        """Diagonal of ``W`` ((n,) float64), e.g. 1 on identity rows."""
        return self.tocsr().diagonal()

    def __matmul__(self, x):
        return self.tocsr() @ x

    def __repr__(self):
        return f"UniformOperator(n={self.shape[0]}, nnz={self.nnz})"


def _as_csr(W):
    if isinstance(W, UniformOperator):
        return W.tocsr()
    fmt = getattr(W, "format", None)
    if fmt is None:
        raise TypeError(f"W must be a scipy.sparse matrix or a UniformOperator, not {type(W).__name__}")
    return W if fmt == "csr" else W.tocsr()


def _index_arrays(indptr, indices):
    dtype = np.int32 if max(len(indptr), len(indices)) < 2**31 else np.int64
    return _kernel_array(indptr, dtype), _kernel_array(indices, dtype)


# --------------------------------------------------------------------------------------------------
# Back-end state


class _State:
    lock = threading.Lock()
    kernels = None  # the module of compiled kernels, once loaded
    error = None  # why numba is unusable (import or compile failure), or None
    cached = None  # whether numba could cache the machine code on disk
    threads = None  # requested thread count (None: all cores)
    pid = None  # process that first ran the parallel kernel (GNU OpenMP is not fork-safe)


def _mode():
    mode = os.environ.get(ENV_BACKEND, "auto").strip().lower() or "auto"
    return mode if mode in ("auto", "numba", "scipy") else "auto"


def _numba_available():
    if _State.error is not None:
        return False
    if _State.kernels is not None:
        return True
    if "numba" in sys.modules:
        return sys.modules["numba"] is not None
    import importlib.util

    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):
        return False


def _cache_present():
    """Whether numba's cache index of the pass kernel sits in __pycache__ (its in-tree location)."""
    here = os.path.dirname(os.path.abspath(__file__))
    return bool(glob.glob(os.path.join(here, "__pycache__", "_kernels_numba.csr_pass-*.nbi")))


def _switch_cost():
    """Seconds a fresh switch to the compiled kernel costs now (0 once it is loaded)."""
    if _State.kernels is not None:
        return 0.0
    cost = 0.0 if "numba" in sys.modules else _COSTS["import"]
    return cost + (_COSTS["load"] if _cache_present() else _COSTS["compile"])


def _choose(n, d, passes):
    mode = _mode()
    if mode == "scipy" or passes == 0 or not _numba_available():
        return "scipy"
    if mode == "numba":
        return "numba"
    if n < _MIN_ROWS_WARM:
        return "scipy"
    return "numba" if n * d * passes * _COSTS["saved"] > _switch_cost() else "scipy"


def _numba():
    """The compiled kernels (a module), or None when numba is missing or broken; loads once."""
    if _State.kernels is not None or _State.error is not None:
        return _State.kernels
    with _State.lock:
        if _State.kernels is None and _State.error is None:
            # Threads that sleep at once at the end of a pass, instead of spinning: when another
            # process holds the second core, a spinning main thread would keep the worker waiting
            # for a whole time slice (8 ms a pass measured), where sleeping costs a few microseconds.
            os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
            # OpenMP first (numba tries TBB first, and warns when a peer library brought an old one).
            user_priority = "NUMBA_THREADING_LAYER_PRIORITY" in os.environ
            os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp tbb workqueue")
            try:
                import importlib

                k = importlib.import_module("smoothcli._kernels_numba")
                if not user_priority:  # numba imported earlier read its config then; threads start later
                    k.numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
                _State.kernels, _State.cached = k, k.cached()
            except Exception as exc:  # ImportError, or a broken numba/llvmlite install
                _State.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
    return _State.kernels


def _disable(exc):
    _State.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
    _State.kernels = None


def _blocks(n):
    """Row blocks to run in parallel: 1 (serial) for small problems, one thread, or after a fork."""
    threads = get_threads()
    if threads == 1 or n < _MIN_ROWS_PARALLEL:
        return 1
    if _State.pid is None:
        _State.pid = os.getpid()
    elif _State.pid != os.getpid():  # a forked child of a process that ran OpenMP: it must not again
        return 1
    numba = sys.modules["numba"]
    threads = min(threads, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(threads)
    return threads


# --------------------------------------------------------------------------------------------------
# Public API


def set_threads(n=None):
    """Set the number of threads of the compiled kernel (None: all cores, the default).

    Use 1 inside worker processes that already share the cores (``--jobs``).

    Examples
    --------
    >>> set_threads(1)
    >>> get_threads()
    1
    >>> set_threads(None)
    """
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"threads must be a positive integer or None (all cores), got {n!r}")
        n = int(n)
    _State.threads = n


def get_threads():
    """Number of threads the compiled kernel uses (the request, capped by the cores).

    Examples
    --------
    >>> get_threads() >= 1
    True
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores if _State.threads is None else min(_State.threads, cores)


def backend(n=None, passes=None, d=3, build=False):
    """The back end ``apply_passes`` uses: ``'numba'`` or ``'scipy'``.

    Without arguments, the best one available (``'numba'`` unless it is missing, broken or disabled
    by ``SMOOTHCLI_BACKEND=scipy``); with ``n`` rows, ``passes`` passes and ``d`` columns, the one chosen
    for that problem (small problems stay on scipy rather than pay numba's import). ``build=True``
    counts an :func:`edge_pattern` build too (what a filter call does): pass the answer to the build
    and the passes alike, so that one back end serves both.

    Examples
    --------
    >>> backend() in ("numba", "scipy")
    True
    >>> backend(100, 20)  # 100 vertices, 10 Taubin iterations: never worth importing numba
    'scipy'
    """
    if n is None:
        return "numba" if _mode() != "scipy" and _numba_available() else "scipy"
    passes = int(passes if passes is not None else 1)
    return _choose(int(n), int(d), passes + (_BUILD_PASSES if build else 0))


def warm_up():
    """Load the compiled kernels now (numba's import and cached machine code, about 0.4 s once), so
    that every later call of this process with at least ``_MIN_ROWS_WARM`` rows uses them; returns
    :func:`backend`.

    A fresh process only loads them for a problem big enough to repay that cost (see ``_COSTS``), so
    a long-running process (a server, a notebook, a benchmark) that will smooth many meshes should
    call this once. Results change only in the last bits (the back ends sum in different orders).

    Examples
    --------
    >>> warm_up() in ("numba", "scipy")
    True
    """
    if _mode() != "scipy":
        _numba()
    return backend()


def backend_info():
    """State of the back ends, for ``--verbose`` output and bug reports (a dict).

    Examples
    --------
    >>> sorted(backend_info())
    ['cached', 'error', 'loaded', 'mode', 'numba', 'threads']
    """
    numba = sys.modules.get("numba")
    return {"mode": _mode(), "numba": getattr(numba, "__version__", None),
            "loaded": _State.kernels is not None, "cached": _State.cached, "error": _State.error,
            "threads": get_threads()}


def apply_passes(W, x, coefficients, callback=None, every=1):
    """Run the passes ``x <- x + c (W x - x)`` for each ``c`` in ``coefficients``; return the result.

    Parameters
    ----------
    W : scipy.sparse matrix (CSR preferred) or UniformOperator, shape (n, n)
        The smoothing operator, typically row-stochastic with identity rows for vertices that stay.
    x : (n, d) or (n,) array
        Positions (any d); read, never modified.
    coefficients : sequence of float
        One factor per pass, e.g. ``[lam, mu] * N`` for N Taubin iterations.
    callback : callable, optional
        ``callback(i)`` with ``i`` the 0-based index of the pass just completed, called after every
        ``every``-th pass (``i = every - 1, 2 every - 1, ...``) and after the last one. With
        ``every=2`` a Taubin filter reports one call per lambda|mu iteration: ``(i + 1) // 2``.
    every : int
        Passes between callback calls (default 1).

    Returns
    -------
    (n, d) float64 array (the shape of ``x``), a new array even for zero passes.

    Notes
    -----
    Both back ends match ``x + c * (W @ x - x)`` to within a few units in the last place (the
    compiled kernel sums each row in two interleaved halves). Which one runs is decided per call by
    :func:`backend` from the problem size; set ``SMOOTHCLI_BACKEND`` to force one.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> W = sp.csr_matrix(np.array([[0, 0.5, 0.5], [0.5, 0, 0.5], [0.5, 0.5, 0]]))
    >>> x = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    >>> apply_passes(W, x, [0.5])
    array([[0.75, 0.75],
           [1.5 , 0.75],
           [0.75, 1.5 ]])
    >>> y = x + 0.5 * (W @ x - x)
    >>> np.allclose(apply_passes(W, x, [0.5, -0.53]), y - 0.53 * (W @ y - y))
    True
    """
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ParameterError(f"every must be a positive integer, got {every!r}")
    coeffs = np.asarray(coefficients, dtype=np.float64).ravel()
    x = np.asarray(x)
    flat = x.ndim == 1
    # Writeable and C-contiguous so that every pass sees one array type (one compiled signature).
    X = np.require(x.reshape(-1, 1) if flat else x, dtype=np.float64, requirements=["C", "A", "W"])
    if X.ndim != 2:
        raise ValueError(f"x must be (n,) or (n, d), got shape {x.shape}")
    n, d = X.shape
    if tuple(W.shape) != (n, n):
        raise ValueError(f"W is {W.shape[0]}x{W.shape[1]} but x has {n} rows")
    if len(coeffs) == 0:
        out = X.copy()
    else:
        use_numba = _choose(n, d, len(coeffs)) == "numba"
        reordered = _bfs_reordered(W, X, len(coeffs)) if use_numba else None
        if reordered is None:
            out = _run(W, X, coeffs, callback, every, use_numba)
        else:  # the same passes on a renumbered copy: the same bits, in less time
            W2, X2, rank = reordered
            out = np.take(_run(W2, X2, coeffs, callback, every, use_numba), rank, axis=0)
    return out.reshape(x.shape) if flat else out


def iterate_passes(W, x, coefficients, passes_hint=400):
    """Yield the result after each group of ``coefficients`` passes, for ever (the caller stops).

    The same passes as ``apply_passes(W, x, coefficients * k)`` for k = 1, 2, ..., with the back end,
    the product and the buffers chosen once (for about ``passes_hint`` passes in all) rather than at
    every group: a caller that measures every iterate (``tune``) pays one group's passes and nothing
    more. Each yielded array is new, so the caller may keep it.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> W = sp.csr_matrix(np.array([[0, 0.5, 0.5], [0.5, 0, 0.5], [0.5, 0.5, 0]]))
    >>> x = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    >>> steps = iterate_passes(W, x, [0.5, -0.53])
    >>> first, second = next(steps), next(steps)
    >>> np.allclose(second, apply_passes(W, x, [0.5, -0.53] * 2)) and not np.shares_memory(first, second)
    True
    """
    coeffs = [float(c) for c in np.asarray(coefficients, dtype=np.float64).ravel()]
    X = np.require(np.asarray(x), dtype=np.float64, requirements=["C", "A", "W"])
    if X.ndim != 2:
        raise ValueError(f"x must be (n, d), got shape {X.shape}")
    n, d = X.shape
    if tuple(W.shape) != (n, n):
        raise ValueError(f"W is {W.shape[0]}x{W.shape[1]} but x has {n} rows")
    use_numba = bool(coeffs) and _choose(n, d, max(int(passes_hint), len(coeffs))) == "numba"
    step = _numba_step(W, X, max(int(passes_hint), 2)) if use_numba else None
    product, src, p = None, X, 0
    while True:
        for c in coeffs:
            dst = None
            if step is not None:
                try:
                    dst = step(p, c, src)
                except Exception as exc:  # a compile or runtime failure: continue on scipy, for good
                    _disable(exc)
                    step = None
            if dst is None:
                if product is None:
                    product = _numpy_uniform(W) if _numpy_uniform.suits(W) else _as_csr(W)
                dst = np.asarray(product @ src)  # the operations and order of x + c * (W x - x)
                dst -= src
                dst *= c
                dst += src
            src, p = dst, p + 1
        yield src.copy()


def _bfs_reordered(W, X, passes):
    """``(W', X', rank)``: a UniformOperator and positions renumbered in breadth-first order (old row
    i is new row rank[i]), when its rows gather from far apart and enough passes repay the renumbering
    (about five passes' time), else None.

    A pass gathers every row's neighbours; in a file's own vertex order they can lie anywhere in
    memory (a subdivided sphere's new vertices come after all the old ones), in breadth-first order
    they lie close. Each row keeps its entries in their order, so every sum adds the same numbers in
    the same order: the result is bit for bit the one in the original order."""
    n = X.shape[0]
    if not isinstance(W, UniformOperator) or passes < _REORDER_PASSES or n < _REORDER_ROWS:
        return None
    k = _numba()
    if k is None:
        return None
    try:
        if k.far_fraction(W.indptr, W.indices, _REORDER_WINDOW) < _REORDER_FAR:
            return None  # already in a compact order (scans usually are): nothing to gain
        order = np.empty(n, np.int64)
        k.bfs_order(W.indptr, W.indices, order)
        rank = np.empty(n, W.indices.dtype)
        rank[order] = np.arange(n, dtype=W.indices.dtype)
        new_indptr = np.zeros(n + 1, W.indptr.dtype)
        np.cumsum(W.degree[order], out=new_indptr[1:])
        new_indices = np.empty_like(W.indices)
        k.relabel(W.indptr, W.indices, order, rank, new_indptr, new_indices, _blocks(n))
    except Exception as exc:  # a compile or runtime failure: the original order is as good, only slower
        _disable(exc)
        return None
    return UniformOperator._trusted(new_indptr, new_indices), np.take(X, order, axis=0), rank


def _run(W, X, coeffs, callback, every, use_numba):
    step = _numba_step(W, X, len(coeffs)) if use_numba else None
    csr, src, total = None, X, len(coeffs)
    for p, c in enumerate(coeffs):
        dst = None
        if step is not None:
            try:
                dst = step(p, c, src)
            except Exception as exc:  # a compile or runtime failure: continue on scipy, for good
                _disable(exc)
                step = None
        if dst is None:
            if csr is None:
                csr = _numpy_uniform(W) if _numpy_uniform.suits(W) else _as_csr(W)
            dst = np.asarray(csr @ src)  # then in place: the operations and order of x + c * (W x - x)
            dst -= src
            dst *= c
            dst += src
        src = dst
        if callback is not None and ((p + 1) % every == 0 or p + 1 == total):
            callback(p)
    return src


class _numpy_uniform:
    """``W @ x`` of a small UniformOperator in numpy alone (no scipy import): each row's neighbours
    summed in order, then scaled by ``1 / deg`` (as the compiled kernel scales its sums). The
    neighbours sit in a (max degree, n) table, short rows padded with a zero row, so that a pass is
    one gather and a few whole-array additions (numpy's per-call cost rules at this size)."""

    @staticmethod
    def suits(W):
        """Small, and no row much longer than the mean (the table pads every row to the longest)."""
        if not isinstance(W, UniformOperator) or W.shape[0] >= _SCIPY_ROWS:
            return False
        deg = W.degree
        return not len(deg) or int(deg.max()) * len(deg) <= 2 * W.nnz + 16 * len(deg)

    def __init__(self, W):
        n, deg = W.shape[0], W.degree
        rows = np.repeat(np.arange(n), deg)
        table = np.full((int(deg.max()) if n else 0, n), n, dtype=np.intp)  # n: the zero row
        table[np.arange(len(rows)) - W.indptr[:-1][rows], rows] = W.indices
        self.table, self.scale = table, W.inv_degree[:, None]

    def __matmul__(self, x):
        n = len(x)
        padded = np.empty((n + 1,) + x.shape[1:])
        padded[:n], padded[n] = x, 0.0
        parts = np.take(padded, self.table, axis=0)  # (max degree, n, d)
        if not len(parts):
            return np.zeros(x.shape)
        out = parts[0].copy()
        for k in range(1, len(parts)):
            out += parts[k]
        out *= self.scale
        return out


def _numba_step(W, X, passes):
    """A function ``step(p, c, src) -> dst`` running pass ``p`` compiled, or None without numba."""
    k = _numba()
    if k is None:
        return None
    n = X.shape[0]
    blocks = _blocks(n)
    if isinstance(W, UniformOperator):
        args = (W.indptr, W.indices)
        rows, par = k.uniform_rows, k.uniform_pass
    else:
        W = _as_csr(W)
        args = (*_index_arrays(W.indptr, W.indices), _kernel_array(W.data, np.float64))
        rows, par = k.csr_rows, k.csr_pass
    # Ping-pong buffers: pass p writes bufs[p % 2] and reads the other (or x itself, never written).
    bufs = [np.empty_like(X), np.empty_like(X) if passes > 1 else None]
    timing = {True: None, False: None}  # seconds of the last parallel / serial pass

    def step(p, c, src):
        dst = bufs[p % 2]
        parallel = blocks > 1 and _parallel_now(p, passes, timing)
        t0 = time.perf_counter()
        if parallel:
            par(*args, src, float(c), dst, blocks)
        else:
            rows(*args, src, float(c), dst, 0, n)
        timing[parallel] = time.perf_counter() - t0
        return dst

    return step


def _parallel_now(p, passes, timing):
    """Whether pass p runs on all threads. When another process holds a core, the second thread
    waits for a time slice at every pass and one thread is faster. So with enough passes, passes 2
    and 3 of every ``_PROBE`` run in parallel and on one thread (after passes 0 and 1 have touched
    both buffers and woken the threads), and one thread runs the others only if it was clearly
    faster. Rows are independent, so this changes no result, only the time."""
    if passes < 6:
        return True
    phase = p % _PROBE
    if phase in (2, 3):
        return phase == 2
    if timing[True] is None or timing[False] is None:
        return True
    return timing[False] > _SERIAL_MARGIN * timing[True]


def edge_pattern(polygons, segments=None, n_vertices=None, backend_=None):
    """CSR structure of the edges of polygons and curve segments, with the faces on each edge.

    Parameters
    ----------
    polygons : (m, k) int array or list of them
        Polygon groups (k >= 3; the sides are cyclic). Degenerate sides (i, i) are skipped.
    segments : (s, 2) int array, optional
        Curve segments: edges that no face uses (count 0) unless a polygon side is the same edge.
    n_vertices : int
        Number of rows; vertices on no edge get empty rows.
    backend_ : {'numba', 'scipy', None}
        None: numba when loaded or worth loading (the same size rule as ``apply_passes``),
        'scipy': numpy only. Both give identical arrays.

    Returns
    -------
    indptr : (n + 1,) int32
    indices : (nnz,) int32, each row's columns ascending, both directions of every edge
    counts : (nnz,) int32, the number of polygon sides on that edge (1 on a boundary edge)

    Notes
    -----
    numba: every side is a half-edge; a counting sort by row of the outgoing ends, a transpose of
    them that gives every row its incoming ends already sorted, a sort of the (about six) outgoing
    ends of each row, and a merge of the two lists into distinct columns (see ``_kernels_numba``).
    Cells and rows in parallel blocks. numpy: one sort of the packed undirected keys (half
    the entries of the directed ones); the upper triangle plus its transpose gives both directions.

    Examples
    --------
    >>> indptr, indices, counts = edge_pattern(np.array([[0, 1, 2], [0, 2, 3]]), n_vertices=4)
    >>> indptr.tolist(), indices.tolist()
    ([0, 3, 5, 8, 10], [1, 2, 3, 0, 2, 0, 1, 3, 0, 2])
    >>> counts.tolist()  # the diagonal 0-2 is shared by both triangles
    [1, 2, 1, 1, 1, 2, 1, 1, 1, 1]
    """
    groups = [polygons] if isinstance(polygons, np.ndarray) else list(polygons)
    groups = [_kernel_array(g, np.int64) for g in groups if len(g)]
    seg = np.zeros((0, 2), np.int64) if segments is None else _kernel_array(segments, np.int64)
    if n_vertices is None:
        raise ValueError("edge_pattern needs n_vertices")
    n = int(n_vertices)
    for g in groups + [seg]:
        if g.ndim != 2 or (g.shape[1] != 2 if g is seg else g.shape[1] < 3):
            raise ValueError(f"cells must be (m, k) arrays, k >= 3 for polygons and k = 2 for segments, "
                             f"got shape {g.shape}")
    if len(seg):
        groups.append(seg)
    weights = [1] * (len(groups) - bool(len(seg))) + [0] * bool(len(seg))
    use = backend_ or _choose(n, 3, _BUILD_PASSES)
    k = _numba() if use == "numba" else None
    if k is not None:
        indptr, indices, counts, _ = _edge_pattern_numba(k, groups, weights, n)
    else:
        if any(len(g) and (g.min() < 0 or g.max() >= n) for g in groups):
            raise ValueError(f"cell indices must be in [0, {n})")
        indptr, indices, counts = _edge_pattern_numpy(groups, weights, n)
    return _index_arrays(indptr, indices) + (counts,)


def _kernel_array(a, dtype):
    """``a`` as a C-contiguous, writeable array of ``dtype``, copied only when needed: numba compiles a
    separate version of every kernel for read-only arrays (seconds, the first time)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def _edge_pattern_numba(k, groups, weights, n, cot=None):
    """The compiled edge-pattern build (see ``_kernels_numba``). With ``cot = (V, degenerate_rel)``
    (groups[0] triangles), also the raw cotangent weights aligned with the pattern, else None."""
    # Cell blocks and row blocks alike. The counts take blocks x (1 + blocks) x n int32: a few blocks
    # give most of the gain (the build is bound by memory), so more cores do not grow that square.
    blocks = min(_blocks(n), _MAX_BUILD_BLOCKS)
    bounds = np.array([t * n // blocks for t in range(blocks + 1)], np.int64)
    # by_block[t, 0, i]: outgoing sides of row i in cell block t; by_block[t, 1 + r, j]: incoming
    # sides of row j from source rows in row block r. Each block writes only its own counts,
    # and its own part of every row: no two threads ever write one place.
    by_block = np.zeros((blocks, 1 + blocks, n), np.int32)
    for g in groups:  # the range check is part of the count (a separate min and max cost 5 ms)
        if blocks == 1:
            bad = k.pattern_count_rows(g, bounds, by_block[0], 0, len(g))
        else:
            bad = k.pattern_count(g, bounds, by_block)
        if bad:
            raise ValueError(f"cell indices must be in [0, {n})")
    start = np.empty(n + 1, np.int64)  # row i: O_i, then I_i
    n_out = np.empty(n, np.int32)
    # Fresh memory costs a page fault on first touch: the smallest dtypes that fit.
    fill_out = np.empty((blocks, n), np.int32 if 2 * sum(g.size for g in groups) < 2**31 else np.int64)
    fill_in = np.empty_like(fill_out)
    k.pattern_offsets(by_block, start, n_out, fill_out, fill_in)
    del by_block
    nb = np.empty(start[n], np.int32)
    wt = np.empty(start[n] if 0 in weights else 0, np.int32)  # all ones: not stored
    V, rel = cot if cot is not None else (np.zeros((0, 3)), 0.0)
    V = _kernel_array(V, np.float64)
    hw = np.empty(start[n] if cot is not None else 0)  # half cotangent weight of every side
    for g, w in zip(groups, weights, strict=True):
        if blocks == 1:
            k.pattern_scatter_rows(g, w, fill_out[0], nb, wt, V, float(rel), hw, 0, len(g))
        else:
            k.pattern_scatter(g, w, fill_out, nb, wt, V, float(rel), hw)
    del fill_out
    if blocks == 1:
        k.pattern_transpose_rows(start, n_out, nb, wt, hw, fill_in[0], 0, n)
    else:
        k.pattern_transpose(start, n_out, nb, wt, hw, bounds, fill_in)
    del fill_in
    uniq = np.empty(n, np.int64)
    ring = np.empty(n, np.uint8)
    if blocks == 1:
        k.pattern_sort_rows(start, n_out, nb, wt, hw, uniq, ring, 0, n)
    else:
        k.pattern_sort(start, n_out, nb, wt, hw, uniq, ring, bounds)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(uniq, out=indptr[1:])
    indices = np.empty(indptr[n], np.int32)
    counts = np.empty(indptr[n], np.int32)
    sums = np.empty(indptr[n] if cot is not None else 0)
    if blocks == 1:
        k.pattern_merge_rows(start, n_out, nb, wt, hw, ring, indptr, indices, counts, sums, 0, n)
    else:
        k.pattern_merge(start, n_out, nb, wt, hw, ring, indptr, indices, counts, sums, bounds)
    return indptr, indices, counts, (sums if cot is not None else None)


def _edge_pattern_numpy(groups, weights, n):
    sides = [(g[:, 0], g[:, 1]) if g.shape[1] == 2 else (g.ravel(), np.roll(g, -1, axis=1).ravel())
             for g in groups]
    if not sides:
        return np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int32)
    a = np.concatenate([s[0] for s in sides])
    b = np.concatenate([s[1] for s in sides])
    unweighted = all(wk == 1 for wk in weights)
    w = None if unweighted else np.concatenate(
        [np.full(len(s[0]), wk, np.int64) for s, wk in zip(sides, weights, strict=True)])
    keep = a != b
    if not keep.all():
        a, b = a[keep], b[keep]
        w = None if w is None else w[keep]
    del keep
    key = np.minimum(a, b)
    key <<= 32
    np.maximum(a, b, out=a)
    key |= a  # packed undirected keys: half the entries of the directed ones
    del a, b
    if unweighted:
        key.sort()
    else:
        order = np.argsort(key, kind="stable")
        key, w = key[order], w[order]
    first = np.empty(len(key), dtype=bool)
    first[:1] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    del first
    count = (np.diff(starts, append=len(key)) if unweighted else np.add.reduceat(w, starts)).astype(np.int32)
    key = key[starts]
    del starts
    upper_rows, upper_cols = key >> 32, key & 0xFFFFFFFF
    del key
    if n >= _SCIPY_ROWS:
        return _both_directions_scipy(upper_rows, upper_cols, count, n)
    return _both_directions_numpy(upper_rows, upper_cols, count, n)


def _both_directions_scipy(rows, cols, count, n):
    """Both directions of the sorted upper-triangle entries: scipy adds the transpose (a counting sort
    in C), fastest on big meshes."""
    import scipy.sparse as sp

    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    # +1 keeps segment-only edges (count 0) from being dropped as zeros by the sparse sum.
    upper = sp.csr_matrix((count + 1, cols.astype(np.int32), indptr), shape=(n, n))
    both = (upper + upper.T).tocsr()
    both.sort_indices()
    counts = both.data.astype(np.int32)
    counts -= 1
    return both.indptr, both.indices, counts


def _both_directions_numpy(rows, cols, count, n):
    """The same arrays without scipy (whose import costs about 0.2 s, most of a small file's run): in
    row i, the entries (i, j < i) are the transposed ones, in the order of a stable sort by j, and
    come before the upper ones (i, j > i), already sorted."""
    n_upper, n_lower = np.bincount(rows, minlength=n), np.bincount(cols, minlength=n)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(n_upper + n_lower, out=indptr[1:])
    indices = np.empty(indptr[n], np.int32)
    counts = np.empty(indptr[n], np.int32)
    e = np.arange(len(rows))
    upper_at = indptr[:-1] + n_lower  # where row i's upper entries begin
    place = upper_at[rows] + (e - (np.cumsum(n_upper) - n_upper)[rows])
    indices[place], counts[place] = cols, count
    order = np.argsort(cols, kind="stable")
    lower_rows = cols[order]
    place = indptr[:-1][lower_rows] + (e - (np.cumsum(n_lower) - n_lower)[lower_rows])
    indices[place], counts[place] = rows[order], count[order]
    return indptr, indices, counts


def uniform_adjacency(faces, n_vertices, backend_=None):
    """Neighbour lists of a mesh as a :class:`UniformOperator` (each undirected side once, sorted).

    Parameters
    ----------
    faces : (m, k) int array, or a list of them (polygon groups)
        Polygons (k >= 3, cyclic sides) or segments (k = 2). Self-edges are dropped.
    n_vertices : int
        Number of vertices (rows); unreferenced vertices get empty rows.
    backend_ : {'numba', 'scipy', None}
        As in :func:`edge_pattern`.

    Examples
    --------
    >>> W = uniform_adjacency(np.array([[0, 1, 2], [0, 2, 3]]), 4)
    >>> W.degree.tolist()
    [3, 2, 3, 2]
    >>> W.indices[W.indptr[0]:W.indptr[1]].tolist()
    [1, 2, 3]
    """
    groups = [faces] if isinstance(faces, np.ndarray) else list(faces)
    segs = [g for g in groups if np.asarray(g).ndim == 2 and np.asarray(g).shape[1] == 2]
    polys = [g for g in groups if not any(g is s for s in segs)]
    if len(segs) > 1:
        segs = [np.concatenate(segs)]
    indptr, indices, _ = edge_pattern(polys, segs[0] if segs else None, n_vertices, backend_=backend_)
    return UniformOperator._trusted(indptr, indices)


def cotangent_pattern(V, triangles, segments, n_vertices, degenerate_rel, backend_=None):
    """:func:`edge_pattern` of triangles and segments, with the raw cotangent weights
    ``(cot a + cot b) / 2`` of the triangles aligned with it, in one compiled build; or None when the
    compiled kernel is not in use (the caller then takes the scipy path).

    Returns ``(indptr, indices, counts, weights)``; a triangle whose double area is at most
    ``degenerate_rel`` x the sum of its squared sides contributes nothing, edges on no triangle weigh 0.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> got = cotangent_pattern(V, np.array([[0, 1, 2]]), None, 3, 1e-12, backend_="numba")
    >>> got is None or bool(np.allclose(got[3], [0.5, 0.5, 0.5, 0, 0.5, 0]))
    True
    """
    n = int(n_vertices)
    if (backend_ or _choose(n, V.shape[1], _BUILD_PASSES)) != "numba":
        return None
    k = _numba()
    if k is None:
        return None
    tri = _kernel_array(np.reshape(triangles, (-1, 3)), np.int64)
    groups, weights = [tri], [1]
    if segments is not None and len(segments):
        groups.append(_kernel_array(np.reshape(segments, (-1, 2)), np.int64))
        weights.append(0)
    indptr, indices, counts, raw = _edge_pattern_numba(k, groups, weights, n, (V, degenerate_rel))
    return _index_arrays(indptr, indices) + (counts, raw)


def normalise_rows(indptr, data, stay):
    """Each row of a CSR's data divided by its sum (zeros where the vertex stays or the row sums to no
    positive number), and ``stay`` with those rows added: ``(data, stay)``, both new arrays.

    Sums run left to right over each row, and rows scale by ``1 / sum``, in both back ends (the compiled
    one when it is loaded already): the same bits.

    Examples
    --------
    >>> data, stay = normalise_rows(np.array([0, 2, 2, 3]), np.array([1.0, 3.0, 5.0]), np.zeros(3, bool))
    >>> data.tolist(), stay.tolist()
    ([0.25, 0.75, 1.0], [False, True, False])
    """
    n = len(indptr) - 1
    stay = np.asarray(stay, dtype=bool)
    if _State.kernels is not None and len(data) >= _MIN_ROWS_WARM:
        k = _State.kernels
        out, flags = np.empty(len(data)), stay.astype(np.uint8)
        ip = np.asarray(indptr, dtype=np.int64)
        blocks = _blocks(n)
        if blocks == 1:
            k.normalise_rows(ip, _kernel_array(data, np.float64), flags, out, 0, n)
        else:
            k.normalise(ip, _kernel_array(data, np.float64), flags, out, blocks)
        return out, flags.view(bool)
    rows = np.repeat(np.arange(n, dtype=np.int32), np.diff(indptr))
    sums = np.bincount(rows, weights=data, minlength=n)
    stay = stay | ~(sums > 0)
    scale = np.where(stay, 0.0, 1.0 / np.where(sums > 0, sums, 1.0))
    return data * scale[rows], stay


def clamp_negative(w, on_face=None, rel=1e-3):
    """Replace, in place, the negative entries of ``w`` (only where ``on_face``, if given) by ``rel`` x
    the mean of its positive entries (there too); return that floor (0 when none is positive).

    The compiled loop when the kernels are loaded (one pass to average, one to clamp), else numpy; the
    two sum the positive entries in different orders, so the floor may differ in its last bits.

    Examples
    --------
    >>> w = np.array([1.0, -2.0, 3.0])
    >>> clamp_negative(w, rel=0.5), w.tolist()
    (1.0, [1.0, 1.0, 3.0])
    """
    mask = None if on_face is None else np.asarray(on_face, dtype=bool)
    if _State.kernels is not None and len(w) >= _MIN_ROWS_WARM and w.flags.writeable and w.flags.c_contiguous \
            and w.dtype == np.float64:
        return float(_State.kernels.clamp_negative(w, np.zeros(0, bool) if mask is None else mask, float(rel)))
    positive = w > 0 if mask is None else mask & (w > 0)
    n_pos = np.count_nonzero(positive)
    floor = rel * (np.where(positive, w, 0.0).sum() / n_pos) if n_pos else 0.0
    np.putmask(w, w < 0 if mask is None else mask & (w < 0), floor)
    return float(floor)
