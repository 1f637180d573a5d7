"""The pass engine: ``x <- x + c (W x - x)`` (every smoothing filter spends its time here) and the
fused pass :func:`combine` that the filters built on previous iterates need.

Taubin with N iterations is 2N passes of a sparse, row-normalised operator ``W`` over the ``(n, d)``
positions. Two back ends give the same numbers (to a few units in the last place):

``numba``
    A fused row loop: for each row it gathers ``W_i x`` for all ``d`` columns and writes
    ``x_i + c (W_i x - x_i)`` straight into a ping-pong buffer, one block of rows per thread. No
    temporaries, one read of the matrix and of the positions per pass, and both cores busy, where
    scipy's product is single-threaded and needs three more array passes for the update.
``scipy``
    ``W @ x`` followed by in-place updates; bit-for-bit the formula ``x + c * (W @ x - x)`` with scipy's
    product. For a small neighbour-list operator (under ``SCIPY_ROWS`` rows, no row much longer than
    the mean), ``W @ x`` is computed with numpy alone, each row's neighbours summed in order and then
    scaled by ``1/deg``: the same to a few units in the last place, and small uniform jobs never
    import scipy.

A neighbour-list operator (:class:`smoothcli.operators.UniformOperator`) is accepted wherever a CSR
matrix is: the kernel then reads only the int32 column indices, not the float64 weights, about 40%
fewer bytes a pass.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smoothcli.backend import policy
from smoothcli.backend.arrays import as_csr, index_arrays, is_uniform, kernel_array
from smoothcli.backend.build import SCIPY_ROWS
from smoothcli.errors import ParameterError

__all__ = ["apply_passes", "combine", "matvec", "Path", "choose_path"]

# Passes over a neighbour-list operator run in breadth-first vertex order from this many passes and
# rows on: renumbering costs about five passes, and saves a fifth of each on a mesh stored in a
# scattered order, so from here on the renumbered run is never slower than the plain one.
_REORDER_PASSES = 25
_REORDER_ROWS = 100_000
# ... and only when at least this fraction of the entries reaches more than this many rows away (about
# 0.8 MB of positions, the cache a core has): 50% on a subdivided icosphere, under 2% on scans.
_REORDER_FAR = 0.2
_REORDER_WINDOW = 32768
_MAX_TERMS = 3  # pointwise terms of combine


def _check_backend(backend):
    if backend not in (None, "numba", "scipy"):
        raise ParameterError(f"backend must be 'numba', 'scipy' or None (chosen by size), got {backend!r}")


def _as_rows(x, what="x"):
    """``x`` ((n,) or (n, d)) as a C-contiguous, writeable float64 (n, d) array (copied only if needed)."""
    x = np.asarray(x)
    X = np.require(x.reshape(-1, 1) if x.ndim == 1 else x, dtype=np.float64, requirements=["C", "A", "W"])
    if X.ndim != 2:
        raise ValueError(f"{what} must be (n,) or (n, d), got shape {x.shape}")
    return X


def _check_shape(W, n):
    if tuple(W.shape) != (n, n):
        raise ValueError(f"W is {W.shape[0]}x{W.shape[1]} but x has {n} rows")


def apply_passes(W, x, coefficients, callback=None, every=1, backend=None):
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
    backend : {'numba', 'scipy', None}
        None: :func:`~smoothcli.backend.choose_backend` for this many passes; 'numba' falls back to
        scipy when numba is missing or broken.

    Returns
    -------
    (n, d) float64 array (the shape of ``x``), a new array even for zero passes.

    Notes
    -----
    Both back ends match ``x + c * (W @ x - x)`` to within a few units in the last place (the
    compiled kernel sums each row in two interleaved halves). Set ``SMOOTHCLI_BACKEND`` to force one.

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
    _check_backend(backend)
    coeffs = np.asarray(coefficients, dtype=np.float64).ravel()
    x = np.asarray(x)
    # Writeable and C-contiguous so that every pass sees one array type (one compiled signature).
    X = _as_rows(x)
    n, d = X.shape
    _check_shape(W, n)
    out = X.copy() if len(coeffs) == 0 else run_path(W, X, coeffs, choose_path(W, d, len(coeffs), backend),
                                                       callback, every)
    return out.reshape(x.shape) if x.ndim == 1 else out


def iterate_passes(W, x, coefficients, passes_hint=400, backend=None):
    """Yield the result after each group of ``coefficients`` passes, for ever (the caller stops).

    The passes of ``apply_passes(W, x, coefficients * k)`` for k = 1, 2, ..., with the path and the
    product chosen once (for about ``passes_hint`` passes in all) rather than at every group: a caller
    that measures every iterate (``tune``) pays one group's passes and nothing more. Each yielded
    array is new, so the caller may keep it; no thread outlives a group.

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
    _check_backend(backend)
    coeffs = np.asarray(coefficients, dtype=np.float64).ravel()
    src = _as_rows(np.asarray(x))
    n, d = src.shape
    _check_shape(W, n)
    chosen = choose_path(W, d, max(int(passes_hint), len(coeffs)), backend)
    path = Path(chosen.kind, chosen.blocks)  # no renumbering: it would be paid back and forth every group
    product = None if path.kind == "numba" else _scipy_product(W)
    while True:
        if len(coeffs) == 0:
            yield src.copy()
            continue
        src = _run(W, src, coeffs, None, 1, path, product)  # new buffers every group: safe to keep
        yield src


@dataclass(frozen=True)
class Path:
    """How a run of passes executes: ``kind`` 'numba' (the compiled kernels), 'scipy' (scipy's CSR
    product) or 'numpy' (numpy alone, small neighbour lists); ``blocks`` row blocks, one per thread
    (compiled only); ``reorder``: in breadth-first vertex order (compiled neighbour lists only)."""

    kind: str
    blocks: int = 1
    reorder: bool = False

    def __str__(self):
        if self.kind != "numba":
            return self.kind
        return f"numba x{self.blocks}" + (" bfs" if self.reorder else "")


def choose_path(W, d, passes, backend=None):
    """The :class:`Path` :func:`apply_passes` takes for ``passes`` passes of ``W`` over ``d`` columns.

    A rule on sizes only (rows, columns, passes, and for the breadth-first order, how far the rows of
    ``W`` reach), never on timings: the same inputs take the same path on every run.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> str(choose_path(sp.eye(100, format="csr"), 3, 20))
    'scipy'
    """
    _check_backend(backend)
    n = W.shape[0]
    use = backend or policy.choose_backend(n, passes, d)
    if use == "numba" and policy.kernels() is not None:
        return Path("numba", policy.blocks(n), _worth_reordering(W, passes))
    return Path("numpy" if _NumpyUniform.suits(W) else "scipy")


def run_path(W, X, coeffs, path, callback=None, every=1):
    """The passes of :func:`apply_passes` on the :class:`Path` given (``X``: (n, d) kernel array)."""
    if path.reorder:  # the same passes on a renumbered copy: the same bits, in less time
        reordered = _bfs_reordered(W, X, path.blocks)
        if reordered is not None:
            W2, X2, rank = reordered
            return np.take(_run(W2, X2, coeffs, callback, every, path), rank, axis=0)
    return _run(W, X, coeffs, callback, every, path)


def _worth_reordering(W, passes):
    """Whether a compiled run of ``passes`` passes over ``W`` renumbers it breadth-first first: a
    neighbour-list operator, big, for enough passes, whose rows gather from far apart."""
    if not is_uniform(W) or passes < _REORDER_PASSES or W.shape[0] < _REORDER_ROWS:
        return False
    try:
        return policy.kernels().far_fraction(W.indptr, W.indices, _REORDER_WINDOW) >= _REORDER_FAR
    except Exception as exc:  # a compile or runtime failure: the original order is as good, only slower
        policy.disable(exc)
        return False


def _bfs_reordered(W, X, blocks):
    """``(W', X', rank)``: the neighbour-list operator and positions renumbered in breadth-first order
    (old row i is new row rank[i]), or None if the compiled kernels fail.

    A pass gathers every row's neighbours; in a file's own vertex order they can lie anywhere in
    memory (a subdivided sphere's new vertices come after all the old ones), in breadth-first order
    they lie close. Each row keeps its entries in their order, so every sum adds the same numbers in
    the same order: the result is bit for bit the one in the original order."""
    n = X.shape[0]
    k = policy.kernels()
    if k is None:
        return None
    try:
        order = np.empty(n, np.int64)
        k.bfs_order(W.indptr, W.indices, order)
        rank = np.empty(n, W.indices.dtype)
        rank[order] = np.arange(n, dtype=W.indices.dtype)
        new_indptr = np.zeros(n + 1, W.indptr.dtype)
        np.cumsum(np.diff(W.indptr)[order], out=new_indptr[1:])
        new_indices = np.empty_like(W.indices)
        rows = policy.bounds(n, blocks)
        policy.in_blocks(blocks, lambda t: k.relabel_rows(W.indptr, W.indices, order, rank, new_indptr,
                                                          new_indices, rows[t], rows[t + 1]))
    except Exception as exc:  # a compile or runtime failure: the original order is as good, only slower
        policy.disable(exc)
        return None
    return type(W)(new_indptr, new_indices, check=False), np.take(X, order, axis=0), rank


def _run(W, X, coeffs, callback, every, path, product=None):
    with policy.Team(path.blocks if path.kind == "numba" else 1) as team:
        step = _numba_step(W, X, len(coeffs), team) if path.kind == "numba" else None
        src, total = X, len(coeffs)
        for p, c in enumerate(coeffs):
            dst = None
            if step is not None:
                try:
                    dst = step(p, c, src)
                except Exception as exc:  # a compile or runtime failure: continue on scipy, for good
                    policy.disable(exc)
                    step = None
            if dst is None:
                if product is None:
                    product = _scipy_product(W)
                dst = np.asarray(product @ src)  # then in place: the operations and order of x + c * (W x - x)
                dst -= src
                dst *= c
                dst += src
            src = dst
            if callback is not None and ((p + 1) % every == 0 or p + 1 == total):
                callback(p)
    return src


def _scipy_product(W):
    """What computes ``W @ x`` without the compiled kernels: numpy alone for a small neighbour-list
    operator, else scipy's CSR product. Kept on a neighbour-list operator: filters that call
    :func:`combine` once a pass (HC, windowed sinc) would otherwise rebuild its table every pass."""
    cached = getattr(W, "_product", None)
    if cached is not None:
        return cached
    product = _NumpyUniform(W) if _NumpyUniform.suits(W) else as_csr(W)
    if is_uniform(W) and hasattr(W, "_product"):
        W._product = product
    return product


class _NumpyUniform:
    """``W @ x`` of a small neighbour-list operator in numpy alone (no scipy import): each row's
    neighbours summed in order, then scaled by ``1 / deg`` (as the compiled kernel scales its sums).
    The neighbours sit in a (max degree, n) table, short rows padded with a zero row, so that a pass is
    a few gathers and whole-array additions (numpy's per-call cost rules at this size), over blocks of
    ``_CHUNK`` rows so that the gathered rows stay in the cache."""

    _CHUNK = 8192

    @staticmethod
    def suits(W):
        """Small, and no row much longer than the mean (the table pads every row to the longest)."""
        if not is_uniform(W) or W.shape[0] >= SCIPY_ROWS:
            return False
        deg = np.diff(W.indptr)
        return not len(deg) or int(deg.max()) * len(deg) <= 2 * len(W.indices) + 16 * len(deg)

    def __init__(self, W):
        n, deg = W.shape[0], np.diff(W.indptr)
        rows = np.repeat(np.arange(n), deg)
        table = np.full((int(deg.max()) if n else 0, n), n, dtype=np.intp)  # n: the zero row
        table[np.arange(len(rows)) - W.indptr[:-1][rows], rows] = W.indices
        self.table = table
        self.scale = np.divide(1.0, deg, out=np.zeros(len(deg)), where=deg > 0)[:, None]

    def __matmul__(self, x):
        n = len(x)
        out = np.zeros(x.shape)
        if not len(self.table):
            return out
        padded = np.empty((n + 1,) + x.shape[1:])
        padded[:n], padded[n] = x, 0.0
        for a in range(0, n, self._CHUNK):
            parts = np.take(padded, self.table[:, a:a + self._CHUNK], axis=0)  # (max degree, rows, d)
            o = out[a:a + self._CHUNK]
            o[...] = parts[0]
            for k in range(1, len(parts)):
                o += parts[k]
        out *= self.scale
        return out


def _kernel_operator(W):
    """``(args, rows_kernel_name)``: the arrays a compiled pass reads of ``W``."""
    if is_uniform(W):
        return (W.indptr, W.indices), "uniform_rows"
    W = as_csr(W)
    return (*index_arrays(W.indptr, W.indices), kernel_array(W.data, np.float64)), "csr_rows"


def _numba_step(W, X, passes, team):
    """A function ``step(p, c, src) -> dst`` running pass ``p`` compiled on the team's row blocks, or
    None without numba."""
    k = policy.kernels()
    if k is None:
        return None
    n = X.shape[0]
    args, name = _kernel_operator(W)
    rows_kernel = getattr(k, name)
    rows = policy.bounds(n, team.count)
    # Ping-pong buffers: pass p writes bufs[p % 2] and reads the other (or x itself, never written).
    bufs = [np.empty_like(X), np.empty_like(X) if passes > 1 else None]

    def step(p, c, src):
        dst, c = bufs[p % 2], float(c)
        team.run(lambda t: rows_kernel(*args, src, c, dst, rows[t], rows[t + 1]))
        return dst

    return step


# --------------------------------------------------------------------------------------------------
# combine


def _overlaps(a, b):
    return np.may_share_memory(a, b)


def _same_array(a, b):
    return (a.__array_interface__["data"][0] == b.__array_interface__["data"][0] and a.shape == b.shape
            and a.strides == b.strides)


def combine(W, src, a, terms=(), out=None, accumulate=None, backend=None):
    """One fused pass: ``dst = a (W src) + sum_k c_k X_k``, and ``acc += w dst`` if asked; returns dst.

    The step of filters that combine a smoothing product with earlier iterates: the HC Laplacian (two
    per iteration, ``b = W q - (1 - alpha) q - alpha o`` and
    ``q' = -(1 - beta) W b + (1 - beta) b + (1 - alpha) q + alpha o``), or a Chebyshev recurrence
    (``T_{i+1} = W T_i + T_i - T_{i-1}``, accumulating ``c_{i+1} T_{i+1}``).

    Parameters
    ----------
    W : scipy.sparse matrix (CSR preferred) or UniformOperator, shape (n, n)
    src : (n, d) or (n,) array
        What ``W`` multiplies; read, never modified.
    a : float
        Factor of ``W src``.
    terms : sequence of up to three ``(c_k, X_k)``
        Pointwise terms, each ``X_k`` the shape of ``src``; read, never modified (unless it is ``out``).
    out : float64 array the shape of ``src``, optional
        Where to write ``dst`` (C-contiguous, writeable). It may be one of the ``X_k`` (row ``i`` of a
        term is read before row ``i`` of ``out`` is written), never ``src`` or a part of one.
    accumulate : ``(acc, w)``, optional
        ``acc += w * dst`` in the same pass (acc C-contiguous, writeable float64, apart from the others).
    backend : {'numba', 'scipy', None}
        None: :func:`~smoothcli.backend.choose_backend` for one pass. A filter running many combines
        should choose once, for all of them, and pass it.

    Returns
    -------
    dst : float64 array the shape of ``src`` (``out`` when given, else a new array)

    Notes
    -----
    ``dst`` is computed as ``a * (W src)``, then each term added in order; the back ends differ only in
    the order of each row's sum (a few units in the last place), as in :func:`apply_passes`.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> W = sp.csr_matrix(np.array([[0, 1.0], [0.5, 0.5]]))
    >>> q, o = np.array([[2.0], [4.0]]), np.array([[1.0], [1.0]])
    >>> combine(W, q, 1.0, terms=[(-0.5, q), (-0.5, o)])  # W q - (1 - a) q - a o, a = 0.5
    array([[2.5],
           [0.5]])
    >>> acc = np.zeros((2, 1))
    >>> _ = combine(W, q, 2.0, accumulate=(acc, 0.5))
    >>> acc.ravel().tolist()  # 0.5 * 2 W q
    [4.0, 3.0]
    """
    _check_backend(backend)
    shape = np.shape(src)
    X = _as_rows(src, "src")
    n, d = X.shape
    _check_shape(W, n)
    terms = list(terms)
    if len(terms) > _MAX_TERMS:
        raise ValueError(f"combine takes at most {_MAX_TERMS} terms, got {len(terms)}")
    coef = np.array([float(c) for c, _ in terms], dtype=np.float64)
    given = [np.asarray(t) for _, t in terms]
    for t in given:
        if t.shape != shape:
            raise ValueError(f"every term must have the shape of src {shape}, got {t.shape}")
    rows_of = [_as_rows(t, "terms") for t in given]
    dst = _target(out, shape, "out")
    acc, w = (None, 0.0) if accumulate is None else (_target(accumulate[0], shape, "acc"), float(accumulate[1]))
    if dst is not None:
        if _overlaps(dst, np.asarray(src)):
            raise ValueError("out must not overlap src (rows read their neighbours in it)")
        if any(_overlaps(dst, t) and not _same_array(dst, t) for t in given):
            raise ValueError("out must be one of the terms or apart from them")
    others = [np.asarray(src), *given] + ([dst] if dst is not None else [])
    if acc is not None and any(_overlaps(acc, t) for t in others):
        raise ValueError("acc must not overlap src, out or the terms")
    use = backend or policy.choose_backend(n, 1, d)
    k = policy.kernels() if use == "numba" else None
    if k is not None:
        try:
            res = _combine_numba(k, W, X, float(a), coef, rows_of, dst, acc, w)
            return res.reshape(shape) if dst is None else dst
        except Exception as exc:  # a compile or runtime failure: scipy from now on
            policy.disable(exc)
    product = np.asarray(_scipy_product(W) @ X)
    product *= float(a)
    for c, t in zip(coef, rows_of, strict=True):
        product += c * t
    if acc is not None:
        acc.reshape(n, d)[...] += w * product
    if dst is None:
        return product.reshape(shape)
    dst.reshape(n, d)[...] = product
    return dst


def _target(arr, shape, name):
    """An output array as given (checked: float64, C-contiguous, writeable, ``shape``), or None."""
    if arr is None:
        return None
    if not isinstance(arr, np.ndarray) or arr.dtype != np.float64 or not arr.flags.c_contiguous \
            or not arr.flags.writeable or arr.shape != shape:
        raise ValueError(f"{name} must be a writeable, C-contiguous float64 array of shape {shape}")
    return arr


def _combine_numba(k, W, X, a, coef, terms, dst, acc, w):
    n, d = X.shape
    args, name = _kernel_operator(W)
    data = args[2] if name == "csr_rows" else np.zeros(0)
    empty = np.zeros((0, d))
    t = terms + [empty] * (_MAX_TERMS - len(terms))
    out = np.empty((n, d)) if dst is None else dst.reshape(n, d)
    acc2 = empty if acc is None else acc.reshape(n, d)
    blocks = policy.blocks(n, once=True)
    rows = policy.bounds(n, blocks)
    policy.in_blocks(blocks, lambda b: k.combine_rows(args[0], args[1], data, X, a, coef, t[0], t[1], t[2],
                                                       out, acc2, w, rows[b], rows[b + 1]))
    return out


def matvec(W, x, backend=None):
    """``W @ x`` on the back end (the compiled kernels on all threads when chosen); ``x`` is not modified.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> matvec(sp.csr_matrix(np.array([[0, 1.0], [0.5, 0.5]])), np.array([2.0, 4.0])).tolist()
    [4.0, 3.0]
    """
    return combine(W, x, 1.0, backend=backend)
