"""The array forms the kernels take, and the two kinds of operator the pass engine accepts.

An operator is a scipy sparse matrix (any format; CSR is used as is) or a neighbour-list operator
whose ``format`` is ``'uniform'`` (:class:`smoothcli.operators.UniformOperator`: ``indptr`` and
``indices`` only, row ``i`` weighing each of its ``deg_i`` columns ``1 / deg_i``, and ``tocsr()``).
The back end reads only these attributes, so it never imports the operators package.
"""
from __future__ import annotations

import numpy as np


def kernel_array(a, dtype):
    """``a`` as a C-contiguous, writeable array of ``dtype``, copied only when needed: numba compiles a
    separate version of every kernel for read-only arrays (seconds, the first time).

    Examples
    --------
    >>> a = np.arange(3)
    >>> kernel_array(a, a.dtype) is a
    True
    """
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def index_arrays(indptr, indices):
    """CSR index arrays as kernel arrays of one integer type (int32 when it can hold them)."""
    dtype = np.int32 if max(len(indptr), len(indices)) < 2**31 else np.int64
    return kernel_array(indptr, dtype), kernel_array(indices, dtype)


def is_uniform(W):
    """Whether ``W`` is a neighbour-list operator (``format == 'uniform'``)."""
    return getattr(W, "format", None) == "uniform"


def as_csr(W):
    """``W`` as a scipy CSR matrix (a neighbour-list operator's cached ``tocsr()``)."""
    fmt = getattr(W, "format", None)
    if fmt is None:
        raise TypeError(f"W must be a scipy.sparse matrix or a UniformOperator, not {type(W).__name__}")
    return W if fmt == "csr" else W.tocsr()
