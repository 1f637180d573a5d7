"""The row-stochastic smoothing operator: edge pattern, weights and boundary rule, normalised."""
from __future__ import annotations

import numpy as np

from smoothcli.backend import build, choose_backend
from smoothcli.errors import ParameterError
from smoothcli.mesh.cells import Cells, as_cells
from smoothcli.mesh.geometry import DEGENERATE_REL
from smoothcli.operators.boundary import stay_and_boundary
from smoothcli.operators.pattern import edge_pattern
from smoothcli.operators.weights import EdgeWeights, check_weights


def smoothing_operator(V, cells, weights="uniform", boundary="curve", pinned=None, sigma=None, backend=None):
    """Row-stochastic smoothing operator ``W`` (CSR) with the boundary rule and pins built in.

    Parameters
    ----------
    V : (n, d) float array
        Vertex positions (they set the distance, gaussian and cotangent weights).
    cells : (m, k) int array, sequence of index sequences, or Cells
        Faces (k >= 3) and/or curve segments (k == 2).
    weights : {'uniform', 'distance', 'gaussian', 'cotangent'}
    boundary : {'curve', 'fixed', 'free'}
    pinned : sequence of int, optional
        Vertices that never move.
    sigma : float, optional
        Width of the gaussian weights; the mean edge length by default.
    backend : {'numba', 'scipy', None}
        How to build it (None: :func:`smoothcli.backend.choose_backend` for a build); both give the
        same matrix.

    Returns
    -------
    W : (n, n) scipy.sparse.csr_matrix
        float64 data, int32 sorted indices; every row sums to 1; identity rows where a vertex stays.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    >>> W = smoothing_operator(V, F, boundary="free")
    >>> (W @ V)[1].round(6).tolist()
    [0.0, 0.0, 0.0]
    >>> float(smoothing_operator(V, F, boundary="fixed")[1, 1])
    1.0
    """
    A, stay, _ = operator_parts(V, cells, weights, boundary, pinned, sigma, backend)
    return normalise(A, stay, backend)


def operator_parts(V, cells, weights="uniform", boundary="curve", pinned=None, sigma=None, backend=None):
    """Unnormalised weights ``A`` (CSR), the mask of vertices that stay, and the mask of boundary rows
    that carry the boundary curve's 1D weights (the implicit solver treats those rows apart).

    Examples
    --------
    >>> import numpy as np
    >>> A, stay, curve_rows = operator_parts(np.eye(3), np.array([[0, 1, 2]]), boundary="fixed")
    >>> A.toarray().tolist()[0], stay.tolist(), curve_rows.tolist()
    ([0.0, 1.0, 1.0], [True, True, True], [False, False, False])
    """
    import scipy.sparse as sp

    check_weights(weights, boundary)
    V = np.ascontiguousarray(V, dtype=np.float64)
    n = len(V)
    c = as_cells(cells, n)
    if sigma is not None and not (np.isfinite(sigma) and sigma > 0):
        raise ParameterError(f"sigma must be > 0, got {sigma}")
    backend = backend or choose_backend(n, 0, V.shape[1], build=True)
    # Cotangent weights live on the triangulation (fan diagonals of polygons included).
    pc = Cells([c.triangles()], c.segments, n) if weights == "cotangent" else c
    raw = None  # raw cotangent weights, aligned with the pattern
    if weights == "cotangent" and c.has_faces:
        built = build.cotangent_pattern(V, pc.polygons[0], pc.segments if pc.has_segments else None, n,
                                        DEGENERATE_REL, backend)  # None unless the compiled kernels run
        if built is not None:
            indptr, cols, face_count, raw = built
    if raw is None:
        indptr, cols, face_count = edge_pattern(pc, backend=backend)
    edges = EdgeWeights(V, indptr, cols, weights, sigma)
    w = edges.cotangent(c, face_count, raw, backend) if weights == "cotangent" and c.has_faces else edges.one_d()
    stay, curve_rows, side = stay_and_boundary(c, boundary, pinned, indptr, face_count)
    if curve_rows.any():
        w = np.where(curve_rows[edges.rows], np.where(side, edges.one_d(), 0.0), w)
    A = sp.csr_matrix((w, cols, indptr), shape=(n, n))
    return A, stay, curve_rows


def normalise(A, stay, backend=None):
    """Divide the rows of ``A`` (CSR) by their sums; rows that stay (or sum to 0) become identity rows.

    Returns a new CSR matrix (int32 sorted indices); ``A`` and ``stay`` are not modified.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> W = normalise(sp.csr_matrix(np.array([[0, 1.0, 3.0], [1, 0, 0], [0, 0, 0]])), np.array([0, 1, 0], bool))
    >>> W.toarray().tolist()
    [[0.0, 0.25, 0.75], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    import scipy.sparse as sp

    n = A.shape[0]
    data, stay = build.normalise_rows(A.indptr, A.data, stay, backend)
    W = sp.csr_matrix((data, A.indices, A.indptr), shape=(n, n))
    if stay.any():
        W = (W + sp.diags(stay.astype(float), format="csr")).tocsr()
        W.eliminate_zeros()
        W.sort_indices()
    W.indices = W.indices.astype(np.int32, copy=False)
    W.indptr = W.indptr.astype(np.int32, copy=False)
    return W
