"""Smoothing filters: Laplacian, Taubin lambda|mu and cotangent (explicit and implicit), and their
transfer functions.

Every filter builds its operator once, then runs its passes on the whole ``(n, d)`` block; inputs
are never changed. Conventions, where peers differ:

- One Taubin iteration is one lambda pass followed by one mu pass (Taubin 1995, Open3D, MeshLab).
  trimesh's ``filter_taubin(iterations=...)`` counts half-steps: ``taubin(iterations=N)`` equals
  ``filter_taubin(iterations=2 * N)``.
- ``mu`` is negative here (Taubin's sign); trimesh's ``nu`` is ``-mu``.
- The default boundary rule is ``curve`` (VTK, MeshLab); trimesh and Open3D behave as ``free``.

A pass is ``x <- x + c (W x - x)`` with ``W`` the row-normalised operator of
:mod:`smoothcli.operators`; on an eigenvector of ``K = I - W`` with eigenvalue ``k`` it multiplies by
``1 - c k``, so ``N`` Taubin iterations have the transfer function ``f(k) = ((1 - lambda k)(1 - mu k))^N``,
with pass band ``k_PB = 1/lambda + 1/mu``.
"""
from __future__ import annotations

import numbers
import warnings

import numpy as np

from smoothcli.errors import ParameterError, SmoothcliWarning
from smoothcli.mesh.cells import as_cells
from smoothcli.mesh.geometry import measure
from smoothcli.operators import check_weights, operator_parts, smoothing_operator, uniform_operator

K_MAX = 2.0  # the largest eigenvalue of K = I - W for a row-stochastic W
MAX_RESCALE = 4.0  # preserve_volume refuses to scale by more than this (a collapsed shape is not inflated)


def filter_response(lambda_, mu, iterations, k):
    """Transfer function ``f(k) = ((1 - lambda k)(1 - mu k))^N``; ``mu=None`` gives ``(1 - lambda k)^N``.

    Parameters
    ----------
    lambda_ : float
    mu : float or None
    iterations : int
        N: lambda|mu pairs (Taubin) or passes (Laplacian).
    k : float or array
        Frequencies (eigenvalues of ``K = I - W``, in ``[0, 2]``).

    Returns
    -------
    float or ndarray

    Examples
    --------
    >>> round(float(filter_response(0.5, -0.53, 1, 1.0)), 6)
    0.765
    >>> float(filter_response(0.5, None, 2, 1.0))
    0.25
    """
    k = np.asarray(k, dtype=np.float64)
    g = 1.0 - lambda_ * k
    if mu is not None:
        g = g * (1.0 - mu * k)
    out = g**iterations
    return float(out) if out.ndim == 0 else out


def design_mu(lambda_, pass_band):
    """``mu`` from ``lambda`` and the pass band: ``k_PB = 1/lambda + 1/mu``, so ``mu = 1 / (k_PB - 1/lambda)``.

    ``pass_band=0`` gives ``mu = -lambda`` (the bilaplacian flow).

    Examples
    --------
    >>> design_mu(0.5, 0.1)
    -0.5263157894736842
    >>> design_mu(0.5, 0.0)
    -0.5
    """
    _check_lambda(lambda_)
    limit = min(K_MAX, 1.0 / lambda_)
    if not (isinstance(pass_band, numbers.Real) and 0 <= pass_band < limit):
        raise ParameterError(
            f"pass band must be in [0, {limit:.6g}) (below 2 and below 1/lambda), got {pass_band}"
        )
    return 1.0 / (pass_band - 1.0 / lambda_)


def pass_band(lambda_, mu):
    """The pass band ``k_PB = 1/lambda + 1/mu`` of a lambda|mu pair.

    Examples
    --------
    >>> round(pass_band(0.6307, -0.6732), 4)
    0.1001
    """
    return 1.0 / lambda_ + 1.0 / mu


def _check_lambda(lambda_, upper=None):
    if not isinstance(lambda_, numbers.Real) or not np.isfinite(lambda_) or lambda_ <= 0:
        raise ParameterError(f"lambda must be > 0, got {lambda_}")
    if upper is not None and lambda_ > upper:
        raise ParameterError(f"lambda must be in (0, {upper:g}] (larger values are unstable), got {lambda_}")


def check_taubin(lambda_, mu):
    """Raise ParameterError unless ``lambda > 0``, ``mu <= -lambda`` and the pair is stable.

    Stable means the high-frequency gain ``|(1 - lambda k)(1 - mu k)|`` stays at most 1 at the top of
    the operator's spectrum, ``k = 2`` (the product is a downward parabola in ``k``; a pair whose pass
    band lies beyond 2 has ``g(2) > 1`` and amplifies every frequency). ``mu = -lambda`` is allowed:
    it is the bilaplacian flow.

    Examples
    --------
    >>> check_taubin(0.5, -0.53)
    >>> check_taubin(0.9, -0.95)
    Traceback (most recent call last):
    ...
    smoothcli.errors.ParameterError: unstable lambda|mu pair (0.9, -0.95): gain 2.32 > 1 at k = 2; \
stable needs |(1 - 2 lambda)(1 - 2 mu)| <= 1
    """
    _check_lambda(lambda_)
    if not isinstance(mu, numbers.Real) or not np.isfinite(mu) or mu > -lambda_:
        raise ParameterError(f"mu must be <= -lambda = {-lambda_:g} (an inflating step), got {mu}")
    g2 = (1 - K_MAX * lambda_) * (1 - K_MAX * mu)
    if abs(g2) > 1 + 1e-12:  # g2 < -1: the top band blows up; g2 > 1 (k_PB > 2): every band grows
        raise ParameterError(
            f"unstable lambda|mu pair ({lambda_:g}, {mu:g}): gain {abs(g2):.3g} > 1 at k = 2; "
            "stable needs |(1 - 2 lambda)(1 - 2 mu)| <= 1"
        )


def _check_iterations(iterations):
    if isinstance(iterations, bool) or not isinstance(iterations, numbers.Integral) or iterations < 1:
        raise ParameterError(f"iterations must be an integer >= 1, got {iterations!r}")


def _check_vertices(V):
    V = np.asarray(V)
    if V.ndim != 2 or V.shape[1] < 1:
        raise ParameterError(f"vertices must be an (n, d) array, got shape {V.shape}")
    V = np.ascontiguousarray(V, dtype=np.float64)
    if not np.isfinite(V).all():
        raise ParameterError("vertices contain NaN or infinite coordinates")
    return V


def _require_connectivity(cells):
    if not cells.has_faces and not cells.has_segments:
        raise ParameterError("the shape has no faces or edges (points): smoothing needs connectivity")


def _operator(V, c, weights, boundary, pinned, sigma, passes):
    """The operator the passes run on: neighbour lists for uniform weights (fewer bytes a pass), else
    the CSR matrix; built with the back end the passes will use."""
    from smoothcli.backend import choose_backend as backend

    use = backend(len(V), passes, V.shape[1], build=True)
    if weights == "uniform":
        return uniform_operator(c, len(V), boundary, pinned, backend=use)
    return smoothing_operator(V, c, weights, boundary, pinned, sigma, backend=use)


def _run_passes(W, V, coefficients, passes_per_iteration, callback):
    from smoothcli.backend import apply_passes

    if callback is None:
        return apply_passes(W, V, coefficients)
    n_iter = len(coefficients) // passes_per_iteration
    return apply_passes(W, V, coefficients, every=passes_per_iteration,
                        callback=lambda i: callback((i + 1) // passes_per_iteration, n_iter))


def _restore_measure(V0, X, cells, W):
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


def laplacian(V, cells, iterations=10, lambda_=0.5, weights="uniform", boundary="curve", pinned=None,
              preserve_volume=False, sigma=None, callback=None):
    """Laplacian smoothing, ``x <- x + lambda (W x - x)`` repeated ``iterations`` times. It shrinks.

    Parameters
    ----------
    V : (n, d) float array
        Vertex positions, any dimension d.
    cells : (m, k) int array, or sequence of index sequences
        Polygon faces (k >= 3) and/or curve segments (k == 2).
    iterations : int
        Number of passes (>= 1).
    lambda_ : float
        Step, in (0, 1].
    weights : {'uniform', 'distance', 'gaussian', 'cotangent'}
    boundary : {'curve', 'fixed', 'free'}
        See :mod:`smoothcli.operators`.
    pinned : sequence of int, optional
        Vertices that never move.
    preserve_volume : bool
        Rescale about the centroid so that volume (closed surfaces), area (open surfaces) or length
        (curves) is kept.
    sigma : float, optional
        Width of gaussian weights (default: the mean edge length).
    callback : callable, optional
        ``callback(i, n)`` after iteration ``i`` of ``n``.

    Returns
    -------
    (n, d) float64 array
        New positions; ``V`` is not changed.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    >>> laplacian(V, F, iterations=1, lambda_=0.5, boundary="free")[1].tolist()
    [0.5, 0.0, 0.0]
    """
    _check_iterations(iterations)
    _check_lambda(lambda_, upper=1.0)
    check_weights(weights, boundary)
    V = _check_vertices(V)
    c = as_cells(cells, len(V))
    _require_connectivity(c)
    W = _operator(V, c, weights, boundary, pinned, sigma, iterations)
    X = _run_passes(W, V, [float(lambda_)] * iterations, 1, callback)
    return _restore_measure(V, X, c, W) if preserve_volume else X


def resolve_mu(lambda_, mu=None, pass_band=0.1):
    """The mu a Taubin call will use: ``mu`` when given, else designed from ``pass_band``; validated.

    Examples
    --------
    >>> resolve_mu(0.5, pass_band=0.1)
    -0.5263157894736842
    """
    _check_lambda(lambda_)
    if mu is None:
        if pass_band is None:
            raise ParameterError("give mu or pass_band")
        mu = design_mu(lambda_, pass_band)
    check_taubin(lambda_, mu)
    return float(mu)


def taubin(V, cells, iterations=10, lambda_=0.5, mu=None, pass_band=0.1, weights="uniform",
           boundary="curve", pinned=None, preserve_volume=False, sigma=None, callback=None):
    """Taubin lambda|mu smoothing: a low-pass filter that does not shrink.

    One iteration is one lambda pass (``x <- x + lambda (W x - x)``, lambda > 0, shrinking) followed by
    one mu pass (mu < -lambda, inflating): ``taubin(iterations=N)`` equals trimesh's
    ``filter_taubin(lamb=lambda, nu=-mu, iterations=2 * N)`` for uniform weights and ``boundary='free'``.

    Parameters
    ----------
    V, cells, weights, boundary, pinned, preserve_volume, sigma, callback
        As in :func:`laplacian`.
    iterations : int
        Number of lambda|mu pairs (>= 1).
    lambda_ : float
        Shrinking step, > 0.
    mu : float, optional
        Inflating step, <= -lambda. When omitted it is designed from ``pass_band``.
    pass_band : float
        ``k_PB = 1/lambda + 1/mu`` in ``[0, min(2, 1/lambda))``; 0 gives ``mu = -lambda``, the
        bilaplacian flow.

    Returns
    -------
    (n, d) float64 array

    Raises
    ------
    ParameterError
        For lambda <= 0, mu > -lambda, a pass band out of range, or an unstable pair.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    >>> float(round(taubin(V, F, iterations=1, lambda_=0.5, mu=-0.53, boundary="free")[1, 0], 6))
    0.765
    """
    _check_iterations(iterations)
    mu = resolve_mu(lambda_, mu, pass_band)
    check_weights(weights, boundary)
    V = _check_vertices(V)
    c = as_cells(cells, len(V))
    _require_connectivity(c)
    W = _operator(V, c, weights, boundary, pinned, sigma, 2 * iterations)
    X = _run_passes(W, V, [float(lambda_), mu] * iterations, 2, callback)
    return _restore_measure(V, X, c, W) if preserve_volume else X


def cotangent(V, cells, iterations=10, lambda_=0.5, implicit=False, time_step=1.0, boundary="curve",
              pinned=None, preserve_volume=False, callback=None):
    """Cotangent-weighted smoothing: explicit passes, or implicit mean-curvature flow.

    Explicit: ``x <- x + lambda (W_cot x - x)`` with the clamped, row-normalised cotangent operator.
    Implicit (``implicit=True``, Desbrun et al. 1999): each iteration solves ``(M + t L) x' = M x``
    with ``L`` the (clamped) cotangent Laplacian, ``M`` the lumped barycentric mass matrix and
    ``t = time_step * h^2``, ``h`` the mean edge length, so results do not depend on the model's units.
    The operator is factorised once (sparse LU) and reused by every iteration. Boundary rows follow
    ``boundary`` as in the explicit filter (``curve`` rows solve ``(1 + t') x'_i - t' W_i x' = x_i``
    with ``t' = time_step``). On a curve (no faces), the 1D length-weighted Laplacian is used and a
    :class:`~smoothcli.errors.SmoothcliWarning` says so.

    Parameters
    ----------
    V, cells, iterations, lambda_, boundary, pinned, preserve_volume, callback
        As in :func:`laplacian`.
    implicit : bool
    time_step : float
        Implicit step in units of the mean edge length squared (> 0).

    Returns
    -------
    (n, d) float64 array

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0.1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    >>> bool(abs(cotangent(V, F, iterations=5)[0, 2]) < 0.1)
    True
    """
    _check_iterations(iterations)
    if not implicit:
        _check_lambda(lambda_, upper=1.0)
    elif not (isinstance(time_step, numbers.Real) and np.isfinite(time_step) and time_step > 0):
        raise ParameterError(f"time step must be > 0, got {time_step}")
    check_weights("cotangent", boundary)
    V = _check_vertices(V)
    c = as_cells(cells, len(V))
    _require_connectivity(c)
    if not c.has_faces:
        warnings.warn("cotangent weights need faces; this curve is smoothed with the 1D length-weighted "
                      "Laplacian", SmoothcliWarning, stacklevel=2)
    from smoothcli.backend import choose_backend as backend

    use = backend(len(V), iterations if not implicit else 1, V.shape[1], build=True)
    A, stay, curve_rows = operator_parts(V, c, "cotangent", boundary, pinned, backend=use)
    from smoothcli.operators import normalise as _normalise

    W = _normalise(A, stay)
    if not implicit:
        X = _run_passes(W, V, [float(lambda_)] * iterations, 1, callback)
    else:
        X = _implicit(V, c, A, W, stay, curve_rows, iterations, float(time_step), callback)
    return _restore_measure(V, X, c, W) if preserve_volume else X


def _implicit(V, c, A, W, stay, curve_rows, iterations, time_step, callback):
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    from smoothcli.mesh.geometry import lumped_mass, mean_edge_length

    n = len(V)
    h = mean_edge_length(V, c) or 0.0  # connectivity is required, so there are edges
    t = time_step * h * h
    m = lumped_mass(V, c) if c.has_faces else np.zeros(n)
    if not c.has_faces:  # a curve: lump the length instead of the area
        seg = c.segments
        d = np.linalg.norm(V[seg[:, 1]] - V[seg[:, 0]], axis=1)
        m = np.bincount(seg.ravel(), weights=np.repeat(d / 2.0, 2), minlength=n)
        t = time_step * h * h  # mass ~ h and weights ~ 1/h: t ~ h^2 keeps the result unit-free
    row_sum = np.asarray(A.sum(axis=1)).ravel()
    interior = ~stay & ~curve_rows & (m > 0) & (row_sum > 0)
    other = ~interior
    L = sp.diags(row_sum) - A  # positive semi-definite for the clamped weights
    K = sp.identity(n, format="csr") - W
    sys_matrix = (sp.diags(interior.astype(float)) @ (sp.diags(m) + t * L)
                  + sp.diags(other.astype(float)) @ (sp.identity(n) + time_step * K))
    lu = splu(sys_matrix.tocsc())
    rhs_scale = np.where(interior, m, 1.0)[:, None]
    X = V.copy()
    for i in range(iterations):
        X = lu.solve(rhs_scale * X)
        X[stay] = V[stay]  # exactly, not to the solver's rounding
        if callback is not None:
            callback(i + 1, iterations)
    return X
