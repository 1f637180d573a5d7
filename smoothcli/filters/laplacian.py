"""Laplacian smoothing: ``x <- x + lambda (W x - x)`` repeated N times. It removes noise and shrinks.

On an eigenvector of ``K = I - W`` with eigenvalue ``k`` one pass multiplies by ``1 - lambda k``, so
the transfer function of N passes is ``f(k) = (1 - lambda k)^N``.
"""
from __future__ import annotations

from smoothcli.filters import registry as r


def response(k, lambda_, iterations, **_):
    """Transfer function ``(1 - lambda k)^N``.

    Examples
    --------
    >>> float(response(1.0, lambda_=0.5, iterations=2))
    0.25
    """
    from smoothcli.filters.taubin import filter_response

    return filter_response(lambda_, None, iterations, k)


def laplacian(V, cells, iterations=10, lambda_=0.5, weights="uniform", boundary="curve", pinned=None,
              preserve_volume=False, sigma=None, callback=None, operator=None):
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
    operator : sparse matrix or UniformOperator, optional
        A prebuilt smoothing operator ``W`` (:func:`smoothcli.filters.common.operator`) to use instead
        of building one from ``weights``, ``boundary``, ``pinned`` and ``sigma`` (e.g. to run many
        settings on one mesh).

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
    from smoothcli.filters import common
    from smoothcli.operators import check_weights

    common.check_iterations(iterations)
    common.check_lambda(lambda_, upper=1.0)
    check_weights(weights, boundary)
    V, c = common.prepare(V, cells)
    if operator is None:
        W = common.operator(V, c, weights, boundary, pinned, sigma, iterations)
    else:
        W = common.check_operator(operator, len(V))
    X = common.run_passes(W, V, [float(lambda_)] * iterations, 1, callback)
    return common.restore_measure(V, X, c, W) if preserve_volume else X


def _operator(V, cells, **fixed):
    from smoothcli.filters import common

    return common.reusable_operator(V, cells, **fixed)


def _steps(V, cells, lambda_, operator=None, **fixed):
    from smoothcli.filters import common

    W = operator if operator is not None else _operator(V, cells, **fixed)
    return common.pass_steps(W, common.check_vertices(V), [float(lambda_)])


SPEC = r.FilterSpec(
    name="laplacian",
    summary="Laplacian smoothing (shrinks).",
    description="Each pass moves every vertex a fraction lambda towards the weighted mean of its "
                "neighbours: x <- x + lambda (W x - x), N times. It removes noise and shrinks the shape "
                "(use taubin to smooth without shrinking, or --preserve-volume to rescale).",
    reference="Taubin, Curve and Surface Smoothing without Shrinkage, ICCV 1995 (section 3); "
              "Field, Laplacian smoothing and Delaunay triangulations, 1988",
    parameters=(r.iterations(help="Number of passes N (integer >= 1)."), r.lambda_(high=1.0)) + r.common(),
    run=laplacian,
    linear=True,
    response=response,
    steps=_steps,
    operator=_operator,
    search=(r.SearchAxis("lambda_", 0.05, 1.0, log=True, low_limit=0.005),),  # lambda <= 1: a true bound
    examples=("smoothcli laplacian noisy.ply smooth.ply -n 20 --lambda 0.3",
              "smoothcli laplacian scans/ smoothed/ --glob '*.obj' --jobs 2",
              "smoothcli noise in.ply - -f ply | smoothcli laplacian - out.ply -f ply"),
)
