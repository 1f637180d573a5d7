"""Cotangent-weighted smoothing: explicit passes with the clamped cotangent operator, or implicit
mean-curvature flow (Desbrun, Meyer, Schroeder, Barr 1999).

Cotangent weights follow the surface's geometry rather than its sampling, so they shrink less than
uniform weights on irregular meshes; see :mod:`smoothcli.operators` for how degenerate and obtuse
triangles are handled. A curve has no cotangents: it is smoothed with the 1D length-weighted Laplacian.
"""
from __future__ import annotations

import numbers
import warnings

from smoothcli.errors import ParameterError, SmoothcliWarning
from smoothcli.filters import registry as r

EXPLICIT_ITERATIONS, IMPLICIT_ITERATIONS = 10, 1  # defaults that smooth about as much (see the docstring)


def cotangent(V, cells, iterations=None, lambda_=0.5, implicit=False, time_step=1.0, boundary="curve",
              pinned=None, preserve_volume=False, callback=None, operator=None):
    """Cotangent-weighted smoothing: explicit passes, or implicit mean-curvature flow.

    Explicit: ``x <- x + lambda (W_cot x - x)`` with the clamped, row-normalised cotangent operator.
    Implicit (``implicit=True``, Desbrun et al. 1999): each iteration solves ``(M + t L) x' = M x``
    with ``L`` the (clamped) cotangent Laplacian, ``M`` the lumped barycentric mass matrix and
    ``t = time_step * h^2``, ``h`` the mean edge length, so results do not depend on the model's units.
    The operator is factorised once (sparse LU) and reused by every iteration. Boundary rows follow
    ``boundary`` as in the explicit filter (``curve`` rows solve ``(1 + t') x'_i - t' W_i x' = x_i``
    with ``t' = time_step``). On a curve (no faces), the 1D length-weighted Laplacian is used and a
    :class:`~smoothcli.errors.SmoothcliWarning` says so.

    The defaults smooth about as much either way: 10 explicit passes of lambda 0.5, or one implicit step
    of time step 1 (Desbrun's flow is one or a few large steps). On regular meshes one implicit step of
    time step T shrinks and smooths about as much as explicit passes whose lambdas sum to 5 T (measured
    on noisy spheres and tori: 3.2% against 4.1% volume lost, RMS error 0.85x).

    Parameters
    ----------
    V, cells, iterations, lambda_, boundary, pinned, preserve_volume, callback
        As in :func:`smoothcli.filters.laplacian.laplacian`.
    implicit : bool
    time_step : float
        Implicit step in units of the mean edge length squared (> 0).
    operator : sparse matrix, optional
        For the explicit filter, a prebuilt row-normalised cotangent operator (``common.operator`` with
        ``weights='cotangent'``), used instead of building one.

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
    import numpy as np

    from smoothcli.backend import choose_backend as backend
    from smoothcli.filters import common
    from smoothcli.operators import check_weights, normalise, operator_parts

    if iterations is None:
        iterations = IMPLICIT_ITERATIONS if implicit else EXPLICIT_ITERATIONS
    common.check_iterations(iterations)
    if not implicit:
        common.check_lambda(lambda_, upper=1.0)
    elif not (isinstance(time_step, numbers.Real) and np.isfinite(time_step) and time_step > 0):
        raise ParameterError(f"time step must be > 0, got {time_step}", params=("time_step",))
    check_weights("cotangent", boundary)
    V, c = common.prepare(V, cells)
    if not c.has_faces:
        warnings.warn("cotangent weights need faces; this curve is smoothed with the 1D length-weighted "
                      "Laplacian", SmoothcliWarning, stacklevel=2)
    if operator is not None and not implicit:
        W = common.check_operator(operator, len(V))
        X = common.run_passes(W, V, [float(lambda_)] * iterations, 1, callback)
        return common.restore_measure(V, X, c, W) if preserve_volume else X
    use = backend(len(V), iterations if not implicit else 1, V.shape[1], build=True)
    A, stay, curve_rows = operator_parts(V, c, "cotangent", boundary, pinned, backend=use)
    W = normalise(A, stay)
    if not implicit:
        X = common.run_passes(W, V, [float(lambda_)] * iterations, 1, callback)
    else:
        X = _implicit(V, c, A, W, stay, curve_rows, iterations, float(time_step), callback)
    return common.restore_measure(V, X, c, W) if preserve_volume else X


def _implicit(V, c, A, W, stay, curve_rows, iterations, time_step, callback):
    import numpy as np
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


def _resolve(params):
    if params["iterations"] is None:
        params = {**params, "iterations": IMPLICIT_ITERATIONS if params["implicit"] else EXPLICIT_ITERATIONS}
    if params["implicit"]:
        if params.get("time_step") is None or not params["time_step"] > 0:
            raise ParameterError(f"time step must be > 0, got {params.get('time_step')}", params=("time_step",))
    return params


def _operator(V, cells, implicit=False, **fixed):
    from smoothcli.filters import common

    return None if implicit else common.reusable_operator(V, cells, **{**fixed, "weights": "cotangent"})


def _steps(V, cells, lambda_, operator=None, **fixed):
    from smoothcli.filters import common

    W = operator if operator is not None else _operator(V, cells, **fixed)
    return common.pass_steps(W, common.check_vertices(V), [float(lambda_)])


def _search(fixed):
    if fixed.get("implicit"):
        return (r.SearchAxis("time_step", 0.01, 10.0, log=True, low_limit=1e-4, high_limit=1000.0),)
    return (r.SearchAxis("lambda_", 0.05, 1.0, log=True, low_limit=0.005),)  # lambda <= 1: a true bound


SPEC = r.FilterSpec(
    name="cotangent",
    summary="Cotangent-weighted smoothing, explicit or implicit.",
    description="Explicit: x <- x + lambda (W_cot x - x) with the (clamped, row-normalised) cotangent "
                "weights, which follow the surface's geometry rather than its sampling. Implicit "
                "(--implicit): each iteration solves (M + t L) x' = M x with t = T h^2 (h the mean edge "
                "length), stable for any time step. A curve has no cotangents: it is smoothed with the "
                "length-weighted 1D Laplacian, with a note on stderr.",
    reference="Desbrun, Meyer, Schroeder, Barr, Implicit Fairing of Irregular Meshes using Diffusion and "
              "Curvature Flow, SIGGRAPH 1999",
    parameters=(r.iterations(default=None, help="Explicit passes, or implicit steps (integer >= 1) "
                             "[default: 10 explicit, 1 implicit: they smooth about as much]."),
                r.lambda_(high=1.0, help="Step of each explicit pass, 0 < lambda <= 1."),
                r.Parameter("implicit", "bool", False, "Implicit (backward Euler) steps (M + t L) x' = M x: "
                            "stable for any time step.", "--implicit"),
                r.Parameter("time_step", "float", 1.0, "Implicit time step T in units of the mean edge length "
                            "squared (T > 0); one step of T smooths about as much as explicit passes whose "
                            "lambdas sum to 5 T.", "--time-step", low=0.0, low_open=True, metavar="T"),
                ) + r.common(weights=False),
    run=cotangent,
    resolve=_resolve,
    steps=_steps,
    chained=lambda fixed: not fixed.get("implicit"),
    smoother=lambda fixed: not fixed.get("implicit"),  # explicit passes of one operator: linear
    operator=_operator,
    search=_search,
    max_iterations=lambda fixed: 50 if fixed.get("implicit") else 300,
    examples=("smoothcli cotangent noisy.ply smooth.ply -n 10 --lambda 0.5",
              "smoothcli cotangent scan.obj fair.obj --implicit          # one step of T = 1",
              "smoothcli cotangent scan.obj fair.obj --implicit --time-step 2 -n 3",
              "smoothcli cotangent meshes/ out/ --boundary fixed --jobs 2"),
)
