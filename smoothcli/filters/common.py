"""What the filter families share: input checks, the operator a filter runs on, the passes with progress
callbacks, and ``preserve_volume``.

A smoothing pass is ``x <- x + c (W x - x)`` with ``W`` the row-normalised operator of
:mod:`smoothcli.operators`; ``K = I - W`` has its spectrum in ``[0, K_MAX]``.
"""
from __future__ import annotations

import numbers
import warnings

import numpy as np

from smoothcli.backend import combine  # noqa: F401  (HC and windowed sinc take the back end's fused pass here)
from smoothcli.errors import ParameterError, SmoothcliWarning
from smoothcli.mesh.cells import as_cells
from smoothcli.mesh.geometry import measure

MAX_RESCALE = 4.0  # preserve_volume refuses to scale by more than this (a collapsed shape is not inflated)


def check_iterations(iterations):
    if isinstance(iterations, bool) or not isinstance(iterations, numbers.Integral) or iterations < 1:
        raise ParameterError(f"iterations must be an integer >= 1, got {iterations!r}", params=("iterations",))


def check_lambda(lambda_, upper=None):
    if not isinstance(lambda_, numbers.Real) or not np.isfinite(lambda_) or lambda_ <= 0:
        raise ParameterError(f"lambda must be > 0, got {lambda_}", params=("lambda_",))
    if upper is not None and lambda_ > upper:
        raise ParameterError(f"lambda must be in (0, {upper:g}] (larger values are unstable), got {lambda_}",
                             params=("lambda_",))


def check_vertices(V):
    """``V`` as a C-contiguous float64 ``(n, d)`` array of finite numbers (a copy only when needed)."""
    V = np.asarray(V)
    if V.ndim != 2 or V.shape[1] < 1:
        raise ParameterError(f"vertices must be an (n, d) array, got shape {V.shape}")
    V = np.ascontiguousarray(V, dtype=np.float64)
    if not np.isfinite(V).all():
        raise ParameterError("vertices contain NaN or infinite coordinates")
    return V


def prepare(V, cells):
    """Checked vertices and :class:`~smoothcli.mesh.cells.Cells`; refuses a shape without connectivity."""
    V = check_vertices(V)
    c = as_cells(cells, len(V))
    if not c.has_faces and not c.has_segments:
        raise ParameterError("the shape has no faces or edges (points): smoothing needs connectivity")
    return V, c


def operator(V, c, weights, boundary, pinned, sigma, passes):
    """The operator the passes run on: neighbour lists for uniform weights (fewer bytes a pass), else
    the CSR matrix; built with the back end the passes will use."""
    from smoothcli.backend import choose_backend as backend
    from smoothcli.operators import smoothing_operator, uniform_operator

    use = backend(len(V), passes, V.shape[1], build=True)
    if weights == "uniform":
        return uniform_operator(c, len(V), boundary, pinned, backend=use)
    return smoothing_operator(V, c, weights, boundary, pinned, sigma, backend=use)


def prepared(V, cells, weights, boundary, pinned, sigma, passes, prebuilt=None):
    """``(V, cells, W)`` for a filter run: checked vertices and connectivity, and the operator it passes
    over (``prebuilt`` when given, checked; else built for ``passes`` passes)."""
    from smoothcli.operators import check_weights

    check_weights(weights, boundary)
    V, c = prepare(V, cells)
    if prebuilt is None:
        return V, c, operator(V, c, weights, boundary, pinned, sigma, passes)
    return V, c, check_operator(prebuilt, len(V))


def reusable_operator(V, cells, weights="uniform", boundary="curve", pinned=None, sigma=None, passes=200, **_):
    """The operator of these options for a caller that runs many settings on one mesh (``tune``)."""
    V = check_vertices(V)
    return operator(V, as_cells(cells, len(V)), weights, boundary, pinned, sigma, passes)


def check_operator(W, n):
    """A prebuilt operator (``operator=``) must be square with one row per vertex."""
    shape = getattr(W, "shape", None)
    if shape is None or tuple(shape) != (n, n):
        raise ParameterError(f"operator must be an {n} x {n} smoothing operator, got shape {shape}")
    return W


def run_passes(W, V, coefficients, passes_per_iteration, callback):
    """The passes ``x <- x + c (W x - x)``; ``callback(i, n)`` after each iteration of
    ``passes_per_iteration`` passes."""
    from smoothcli.backend import apply_passes

    if callback is None:
        return apply_passes(W, V, coefficients)
    n_iter = len(coefficients) // passes_per_iteration
    return apply_passes(W, V, coefficients, every=passes_per_iteration,
                        callback=lambda i: callback((i + 1) // passes_per_iteration, n_iter))


def pass_steps(W, V, coefficients):
    """The result after each iteration of ``coefficients`` passes, for ever (``tune`` stops it): the
    engine's own passes, with the back end set up once for the whole run."""
    from smoothcli.backend import iterate_passes

    return iterate_passes(W, V, coefficients)


def restore_measure(V0, X, cells, W):
    """Rescale the moving vertices about their centroid so the volume/area/length of ``V0`` is kept.

    Scaling commutes with a fixed row-stochastic operator, so one rescale at the end is the same
    as one per pass up to a translation; it is done about the centroid (not the origin, which is
    trimesh issue #1070) so the shape does not drift.
    """
    kind, target = measure(V0, cells)
    _, now = measure(X, cells)
    if kind == "none" or not (target > 0 and now > 0):
        return X
    moving = (W.diagonal() != 1.0) & cells.referenced()  # identity rows are the vertices that stay
    if not moving.any():
        return X
    power = {"volume": 3.0, "area": 2.0, "length": 1.0}[kind]
    centre = X[moving].mean(axis=0)

    def scaled(s):
        Y = X.copy()
        Y[moving] = centre + s * (X[moving] - centre)
        return Y

    s = (target / now) ** (1.0 / power)
    if not MAX_RESCALE ** -1 <= s <= MAX_RESCALE:
        return _not_restored(X, kind, f"it would take a scale of {s:.3g}")
    if moving.all():
        return scaled(s)
    # Some vertices stay put, so the measure is no pure power of s: refine with a few secant steps.
    s0, m0, m1 = 1.0, now - target, np.inf
    for _ in range(30):
        m1 = measure(scaled(s), cells)[1] - target
        if abs(m1) <= 1e-12 * abs(target) or m1 == m0:
            break
        s0, s, m0 = s, s - m1 * (s - s0) / (m1 - m0), m1
    if not (abs(m1) <= 1e-9 * abs(target) and MAX_RESCALE ** -1 <= s <= MAX_RESCALE):
        return _not_restored(X, kind, "the vertices that stay put keep it from being reached by scaling")
    return scaled(s)


def _not_restored(X, kind, why):
    warnings.warn(f"preserve_volume: the {kind} was not restored ({why}); the result is not rescaled",
                  SmoothcliWarning, stacklevel=4)
    return X


def pass_backend(n, passes, d):
    """The back end (``'numba'`` or ``'scipy'``) for ``passes`` fused passes over ``n`` rows of ``d`` columns,
    chosen once for a whole filter run."""
    from smoothcli.backend import choose_backend as backend

    return backend(n, passes, d)


def stay_rows(W):
    """Boolean mask of the identity rows of ``W``: the vertices that do not move (pinned, fixed, isolated).

    Filters that combine iterates (HC, windowed sinc) put these back exactly: their sums of
    coefficients are 1 only to rounding.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> stay_rows(sp.csr_matrix(np.array([[0, 1.0], [0, 1.0]]))).tolist()
    [False, True]
    """
    if getattr(W, "format", None) is None and hasattr(W, "indptr"):  # neighbour lists: no scipy needed
        n = len(W.indptr) - 1
        first = np.minimum(W.indptr[:-1], max(len(W.indices) - 1, 0))
        own = W.indices[first] == np.arange(n) if len(W.indices) else np.zeros(n, dtype=bool)
        return (np.diff(W.indptr) == 1) & own
    return np.asarray(W.diagonal()) == 1.0
