"""The umbrella operator stored as neighbour lists: :class:`UniformOperator` and :func:`uniform_operator`."""
from __future__ import annotations

import numpy as np

from smoothcli.backend.arrays import kernel_array
from smoothcli.mesh.cells import as_cells
from smoothcli.operators.boundary import stay_and_boundary
from smoothcli.operators.pattern import edge_pattern, entry_rows
from smoothcli.operators.weights import check_weights


class UniformOperator:
    """Umbrella operator: ``W[i, j] = 1 / deg_i`` for the ``deg_i`` column indices of row ``i``.

    The same matrix as ``scipy.sparse.csr_matrix((inv_degree[row], indices, indptr))`` but stored
    without the float64 weights, which the kernel recomputes per row. A row that holds only its own
    index is an identity row (the vertex stays); an empty row is a zero row (as in CSR). The back end
    recognises it by ``format == 'uniform'``.

    Parameters
    ----------
    indptr : (n + 1,) int array
        Row starts, as in CSR.
    indices : (nnz,) int array
        Column indices (neighbours) of each row; no duplicates expected (a duplicate counts twice).
    check : bool
        Check the arrays (default); False for arrays known valid (built by smoothcli), skipping passes
        over them.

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

    __slots__ = ("indptr", "indices", "_csr", "_product")
    format = "uniform"

    def __init__(self, indptr, indices, check=True):
        if check:
            indptr, indices = np.asarray(indptr), np.asarray(indices)
            if indptr.ndim != 1 or indices.ndim != 1 or len(indptr) < 1 or indptr[0] != 0 \
                    or indptr[-1] != len(indices) or np.any(np.diff(indptr) < 0):
                raise ValueError("UniformOperator needs a CSR row pointer (starting at 0, non-decreasing, "
                                 "ending at len(indices)) and 1-D indices")
            n = len(indptr) - 1
            if len(indices) and (indices.min() < 0 or indices.max() >= n):
                raise ValueError(f"UniformOperator column indices must be in [0, {n})")
            dtype = np.int32 if max(n, len(indices)) < 2**31 else np.int64
            indptr, indices = kernel_array(indptr, dtype), kernel_array(indices, dtype)
        self.indptr, self.indices, self._csr = indptr, indices, None
        self._product = None  # the back end's numpy product, built on first use (a pass per call)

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
        W = W.tocsr()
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


def uniform_operator(cells, n_vertices, boundary="curve", pinned=None, backend=None):
    """The uniform smoothing operator as a :class:`UniformOperator`.

    The same matrix as ``smoothing_operator(V, cells, "uniform", boundary, pinned)``, stored as
    neighbour lists only (row ``i`` weighs each of its ``deg_i`` columns ``1/deg_i``; a vertex that stays
    holds only its own index), so a smoothing pass reads about 40% fewer bytes.

    Examples
    --------
    >>> import numpy as np
    >>> W = uniform_operator(np.array([[0, 1, 2], [0, 2, 3]]), 4, boundary="fixed")
    >>> W.tocsr().toarray().tolist()[0]
    [1.0, 0.0, 0.0, 0.0]
    """
    check_weights("uniform", boundary)
    c = as_cells(cells, n_vertices)
    indptr, cols, face_count = edge_pattern(c, backend=backend)
    stay, curve_rows, side = stay_and_boundary(c, boundary, pinned, indptr, face_count)
    stay |= np.diff(indptr) == 0
    if curve_rows.any() or stay.any():
        rows = entry_rows(indptr)
        keep = ~stay[rows]
        if curve_rows.any():
            keep &= ~curve_rows[rows] | side
        # kept entries stay in row order; each staying row gets one self entry in front of later rows
        per_row = np.bincount(rows[keep], minlength=len(stay)) + stay
        new_ptr = np.zeros(len(stay) + 1, dtype=np.int64)
        np.cumsum(per_row, out=new_ptr[1:])
        stays_before = np.cumsum(stay) - stay
        new_cols = np.empty(new_ptr[-1], dtype=cols.dtype)
        kept_rows = rows[keep]
        new_cols[np.arange(len(kept_rows)) + stays_before[kept_rows]] = cols[keep]
        stay_idx = np.flatnonzero(stay)
        new_cols[new_ptr[stay_idx]] = stay_idx
        indptr, cols = new_ptr.astype(indptr.dtype), new_cols
    return UniformOperator(indptr, cols)
