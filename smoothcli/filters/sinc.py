"""Windowed-sinc low-pass smoothing (Taubin, Zhang, Golub 1996), as VTK's vtkWindowedSincPolyDataFilter.

The filter is a polynomial of degree N in ``K = I - W``, in the Chebyshev basis of ``x = 1 - k/2``::

    f(k) = sum_i c_i T_i(1 - k/2),   T_0 = 1, T_1(x) = x, T_{i+1} = 2 x T_i - T_{i-1}

so the shape is filtered by the three-term recurrence ``T_0 = V``, ``T_1 = (V + W V) / 2``,
``T_{i+1} = W T_i + T_i - T_{i-1}``, accumulating ``c_i T_i``: N passes over the mesh, each one fused
pass (:func:`smoothcli.filters.common.combine`). On ``k`` in ``[0, 2]``, ``x`` is in ``[0, 1]`` and every
``|T_i| <= 1``: the recurrence is stable for any N.

The coefficients are the Fourier coefficients of the ideal low-pass with cut-off ``theta_c`` in
``theta = acos(1 - k/2)``, tapered by a window: ``c_0 = w_0 theta_c / pi``,
``c_i = 2 w_i sin(i theta_c) / (i pi)``, ``w_i`` the window at ``x = i pi / (N + 1)``:

- ``nuttall``  ``0.355768 + 0.487396 cos x + 0.144232 cos 2x + 0.012604 cos 3x`` (VTK's default since 9.4)
- ``blackman`` ``0.42 + 0.5 cos x + 0.08 cos 2x``
- ``hanning``  ``0.5 + 0.5 cos x``
- ``hamming``  ``0.54 + 0.46 cos x`` (VTK's only window before 9.4)

The cut-off is ``theta_c = theta_pb + sigma`` with ``theta_pb = acos(1 - k_PB/2)``: a window widens the
step, so the cut-off is moved up by an offset ``sigma`` until the gain at the pass band is about 1.
VTK finds ``sigma`` by a Newton-like search from 0 on ``f(k_PB) = 1`` that stops as soon as
``|f(k_PB) - 1| < 1e-3`` (``CoefficientsWorker`` in ``Filters/Core/vtkWindowedSincPolyDataFilter.cxx``),
which it reaches from below. Solving ``f(k_PB) = 1`` exactly is ill-posed: beyond the transition
``f(k_PB)`` stays within the window's ripple of 1 (3e-6 for Nuttall), and its crossings of 1 jump about
with N and ``k_PB``; so is ``f(0) = 1`` (its first root can lie below the pass band). Here the pass band
has a definite meaning instead: ``sigma`` is the smallest offset >= 0 at which the gain at ``k_PB``
reaches :data:`PASS_BAND_GAIN` (0.99: frequencies below ``k_PB`` keep at least 99% of their amplitude),
bracketed and solved to machine precision; VTK's stop (0.999 or a little above) puts its cut-off a
little higher, a softer filter (gain 0.052 at k = 1 for N = 20, k_PB = 0.1, Nuttall; 0.011 here). Then
the coefficients are divided by their sum, so that the gain at ``k = 0`` is exactly 1: the result does
not depend on where the origin is (VTK's does, by ``f(0) - 1``: up to 0.4% with Hamming, 2e-6 with
Nuttall, which is why VTK can normalise the coordinates first). With VTK's own offset and without that
division, :func:`chebyshev_passes` gives VTK's output to rounding.
"""
from __future__ import annotations

import functools
import math

from smoothcli.errors import ParameterError
from smoothcli.filters import registry as r

WINDOWS = ("nuttall", "hamming", "hanning", "blackman")

#: cosine-series coefficients of each window, w(x) = sum_m a_m cos(m x)
_WINDOW_SERIES = {
    "nuttall": (0.355768, 0.487396, 0.144232, 0.012604),
    "blackman": (0.42, 0.5, 0.08),
    "hanning": (0.5, 0.5),
    "hamming": (0.54, 0.46),
}

#: Bytes of results :func:`sweep` accumulates at once by default (fewer recurrences for more memory).
SWEEP_MEMORY = 2**25

#: The gain at the pass band the cut-off offset sigma is solved for (VTK stops its search at 0.999).
PASS_BAND_GAIN = 0.99


def window_weights(window, iterations):
    """The window ``w_i``, ``i = 0..N``, at ``x = i pi / (N + 1)`` (``w_0 = 1`` for every window).

    Examples
    --------
    >>> [round(float(w), 6) for w in window_weights("hanning", 3)]
    [1.0, 0.853553, 0.5, 0.146447]
    """
    import numpy as np

    if window not in _WINDOW_SERIES:
        raise ParameterError(f"window must be one of {', '.join(WINDOWS)}, got {window!r}", params=("window",))
    x = np.arange(iterations + 1) * (math.pi / (iterations + 1))
    return sum(a * np.cos(m * x) for m, a in enumerate(_WINDOW_SERIES[window]))


def _raw_coefficients(w, theta_c):
    import numpy as np

    i = np.arange(1, len(w))
    return np.concatenate(([w[0] * theta_c / math.pi], 2.0 * w[1:] * np.sin(i * theta_c) / (i * math.pi)))


def _chebyshev_value(c, x):
    """sum_i c_i T_i(x) for one x in [-1, 1] (T_i(x) = cos(i acos x), exact to rounding there)."""
    import numpy as np

    return float(np.dot(c, np.cos(np.arange(len(c)) * math.acos(x))))


def coefficients(iterations=20, pass_band=0.1, window="nuttall"):
    """``(c, sigma)``: the Chebyshev coefficients ``c_0..c_N`` of the filter (summing to 1) and the cut-off
    offset ``sigma``.

    ``sigma`` is the smallest offset >= 0 at which the filter's gain at the pass band is
    :data:`PASS_BAND_GAIN` (before the coefficients are divided by their sum; see the module notes).

    Examples
    --------
    >>> c, sigma = coefficients(20, 0.1, "nuttall")
    >>> len(c), round(float(c.sum()), 15), round(sigma, 4)
    (21, 1.0, 0.3673)
    """
    import numpy as np

    c, sigma = _solved(int(iterations), float(pass_band), window)
    return np.array(c), sigma


@functools.lru_cache(maxsize=64)
def _solved(N, pass_band, window):
    from scipy.optimize import brentq

    w = window_weights(window, N)
    theta_pb = math.acos(1.0 - 0.5 * float(pass_band))
    x_pb = 1.0 - 0.5 * float(pass_band)

    def gap(s):
        return _chebyshev_value(_raw_coefficients(w, theta_pb + s), x_pb) - PASS_BAND_GAIN

    # The gain at the pass band rises from at most about 1/2 at sigma = 0 (the cut-off at the pass band)
    # to exactly 1 at theta_c = pi (the identity); steps of a quarter of the window's oscillation find
    # the first crossing of the rise, then Brent's method solves it.
    top = math.pi - theta_pb
    step = math.pi / (4.0 * (N + 1))
    lo, g_lo = 0.0, gap(0.0)
    sigma = top
    while lo < top:
        hi = min(top, lo + step)
        g_hi = gap(hi) if hi < top else 1.0 - PASS_BAND_GAIN
        if g_lo < 0 <= g_hi:
            sigma = hi if g_hi == 0 else brentq(gap, lo, hi, xtol=1e-15, rtol=8.9e-16, maxiter=200)
            break
        lo, g_lo = hi, g_hi
    c = _raw_coefficients(w, theta_pb + sigma)
    return tuple(c / c.sum()), float(sigma)


def response(k, iterations, pass_band, window, **_):
    """Transfer function ``f(k) = sum_i c_i T_i(1 - k/2)`` (Clenshaw's recurrence; any k).

    Examples
    --------
    >>> round(float(response(0.0, iterations=20, pass_band=0.1, window="nuttall")), 14)
    1.0
    >>> abs(float(response(1.0, iterations=20, pass_band=0.1, window="nuttall"))) < 0.1
    True
    """
    import numpy as np
    from numpy.polynomial import chebyshev

    c, _ = coefficients(iterations, pass_band, window)
    k = np.asarray(k, dtype=np.float64)
    out = chebyshev.chebval(1.0 - 0.5 * k, c)
    return float(out) if np.ndim(out) == 0 else out


def sinc(V, cells, iterations=20, pass_band=0.1, window="nuttall", weights="uniform", boundary="curve",
         pinned=None, preserve_volume=False, sigma=None, callback=None, operator=None):
    """Windowed-sinc low-pass smoothing (Taubin, Zhang, Golub 1996), VTK's vtkWindowedSincPolyDataFilter.

    A polynomial filter of degree N in ``K = I - W`` (see the module notes): the gain is 1 at ``k = 0``
    (exactly) and about 1 up to the pass band ``k_PB``, then falls to near 0; N passes over the mesh.
    Unlike Taubin's lambda|mu iterations it does not let low frequencies grow, so it keeps the volume
    where Taubin inflates it (shapes sampled at different rates, Taubin 1995's Figure 4).

    Parameters
    ----------
    V, cells, weights, boundary, pinned, preserve_volume, callback, operator
        As in :func:`smoothcli.filters.laplacian.laplacian`.
    iterations : int
        N, the degree of the polynomial: N passes (>= 1). The result for N is not a step on the way to
        N + 1: the coefficients depend on N.
    pass_band : float
        ``k_PB`` in [0, 2] (VTK's PassBand): frequencies below it are kept.
    window : {'nuttall', 'hamming', 'hanning', 'blackman'}
        The taper of the sinc's series; Nuttall (the default, as in VTK >= 9.4) has the smallest
        ripple (no gain above 1 + 1e-6; Hamming 1.004, Hanning 1.013), so it neither shrinks nor
        inflates.
    sigma : float, optional
        Width of gaussian weights (not the cut-off offset, which :func:`coefficients` solves).

    Returns
    -------
    (n, d) float64 array

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.samples import icosphere
    >>> V, F = icosphere(3)
    >>> N = V + np.random.default_rng(0).normal(0, 0.02, V.shape)
    >>> r = lambda X: float(np.linalg.norm(X, axis=1).mean())
    >>> X = sinc(N, F)
    >>> abs(r(X) / r(N) - 1) < 1e-3, float(np.abs(X - V).mean()) < float(np.abs(N - V).mean()) / 2
    (True, True)
    """
    from smoothcli.filters import common

    common.check_iterations(iterations)
    pass_band, window = PASS_BAND.check(pass_band), WINDOW.check(window)
    V, c, W = common.prepared(V, cells, weights, boundary, pinned, sigma, iterations, operator)
    coef, _ = coefficients(iterations, pass_band, window)
    X = chebyshev_passes(W, V, coef, callback)
    return common.restore_measure(V, X, c, W) if preserve_volume else X


def chebyshev_passes(W, V, c, callback=None):
    """``sum_i c_i T_i(I - K/2) V`` by the three-term recurrence: ``len(c) - 1`` fused passes.

    Rows of ``W`` that are identity rows (vertices that stay) are put back exactly.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> W = sp.csr_matrix(np.array([[0, 1.0], [1.0, 0]]))  # k = 0 and k = 2: T_i = 1 and (-1)^i
    >>> V = np.array([[1.0], [0.0]])                      # (1/2)(1, 1) + (1/2)(1, -1)
    >>> chebyshev_passes(W, V, np.array([0.5, 0.25, 0.25])).ravel().tolist()  # gains 1 and 0.25
    [0.625, 0.375]
    """
    import numpy as np

    from smoothcli.filters.common import combine, pass_backend, stay_rows

    N = len(c) - 1
    use = pass_backend(len(V), max(N, 1), V.shape[1])
    acc = float(c[0]) * V
    if N >= 1:
        prev, cur = V, combine(W, V, 0.5, ((0.5, V),), accumulate=(acc, c[1]), backend=use)
        if callback is not None:
            callback(1, N)
        spare = np.empty_like(V)
        for i in range(1, N):
            nxt = combine(W, cur, 1.0, ((1.0, cur), (-1.0, prev)), out=spare if prev is V else prev,
                          accumulate=(acc, c[i + 1]), backend=use)
            prev, cur = cur, nxt
            if callback is not None:
                callback(i + 1, N)
    stay = np.flatnonzero(stay_rows(W))
    if len(stay):
        acc[stay] = V[stay]  # exactly: the coefficients sum to 1 only to rounding
    return acc


def sweep(V, cells, degrees, pass_band=0.1, window="nuttall", weights="uniform", boundary="curve", pinned=None,
          preserve_volume=False, sigma=None, operator=None, group=None):
    """Yield ``(N, sinc(V, cells, iterations=N, ...))`` for each N of ``degrees``, in increasing order, from
    shared Chebyshev recurrences (what ``tune`` measures in one evaluation).

    The result for N is not a step towards N + 1 (the coefficients depend on N), but every degree sums
    the same terms ``T_i V``: one recurrence up to the largest N of a ``group`` of degrees accumulates
    each of them (a matrix product per stretch of terms), so ``group`` results are held at a time and
    the terms are recomputed once per group. Results equal :func:`sinc`'s to rounding.

    Parameters
    ----------
    degrees : iterable of int
        The N wanted (>= 1).
    group : int, optional
        Degrees accumulated by one recurrence (memory: ``group`` results); default: as many as fit in
        :data:`SWEEP_MEMORY` bytes (at least 4).
    Others as in :func:`sinc`.

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.samples import icosphere
    >>> V, F = icosphere(2)
    >>> N = V + np.random.default_rng(0).normal(0, 0.02, V.shape)
    >>> [(n, bool(np.allclose(X, sinc(N, F, iterations=n), atol=1e-12))) for n, X in sweep(N, F, [3, 12])]
    [(3, True), (12, True)]
    """
    import numpy as np

    from smoothcli.filters.common import check_iterations, combine, pass_backend, prepared, restore_measure, stay_rows

    wanted = list(degrees)
    for n in wanted:
        check_iterations(n)
    wanted = sorted({int(n) for n in wanted})
    pass_band, window = PASS_BAND.check(pass_band), WINDOW.check(window)
    if not wanted:
        return
    V, c, W = prepared(V, cells, weights, boundary, pinned, sigma, wanted[-1], operator)
    stay = np.flatnonzero(stay_rows(W))
    use = pass_backend(len(V), wanted[-1], V.shape[1])
    size = max(1, int(group)) if group is not None else max(4, SWEEP_MEMORY // max(1, V.nbytes))
    for start in range(0, len(wanted), size):
        part = wanted[start:start + size]
        C = np.zeros((len(part), part[-1] + 1))
        for j, n in enumerate(part):
            C[j, :n + 1] = coefficients(n, pass_band, window)[0]
        acc = C[:, :1] @ V.reshape(1, -1)  # c_0 T_0 for every degree of the group
        block, first = [], 1  # terms T_first .. not yet accumulated
        prev, cur, spare = V, None, np.empty_like(V)
        done = 0
        for i in range(1, part[-1] + 1):
            if i == 1:
                cur = combine(W, V, 0.5, ((0.5, V),), backend=use)
            else:
                nxt = combine(W, cur, 1.0, ((1.0, cur), (-1.0, prev)), out=spare if prev is V else prev,
                              backend=use)
                prev, cur = cur, nxt
            block.append(cur.reshape(-1).copy())
            if i == part[done] or len(block) == 16:
                acc[done:] += C[done:, first:i + 1] @ np.stack(block)
                block, first = [], i + 1
            if i == part[done]:
                X = acc[done].reshape(V.shape).copy()
                if len(stay):
                    X[stay] = V[stay]  # exactly: the coefficients sum to 1 only to rounding
                yield part[done], (restore_measure(V, X, c, W) if preserve_volume else X)
                done += 1


def _operator(V, cells, **fixed):
    from smoothcli.filters import common

    return common.reusable_operator(V, cells, **fixed)


PASS_BAND = r.Parameter("pass_band", "float", 0.1, "Pass-band frequency kPB, 0 <= kPB <= 2: frequencies below it "
                        "keep at least 99% of their amplitude, those well above it are removed (VTK's PassBand; "
                        "VTK puts the edge at 99.9%).", "--pass-band", low=0.0, high=r.K_MAX, metavar="KPB")
WINDOW = r.Parameter("window", "choice", "nuttall", "Window of the sinc series: nuttall (VTK >= 9.4; the "
                     "flattest pass band), hamming (VTK before 9.4), hanning or blackman.", "--window",
                     choices=WINDOWS)

SPEC = r.FilterSpec(
    name="sinc",
    summary="Windowed-sinc low-pass smoothing (keeps the volume, like VTK's).",
    description="A polynomial low-pass filter of degree N in K = I - W (Taubin, Zhang and Golub 1996), "
                "evaluated by the Chebyshev recurrence as VTK's vtkWindowedSincPolyDataFilter (pyvista's "
                "smooth_taubin) does: gain 1 at k = 0, about 1 up to --pass-band, then near 0. It keeps the "
                "volume where Taubin's lambda|mu inflates it (shapes sampled at different rates). -n N is "
                "N passes; the coefficients depend on N, so -n 20 is not -n 10 run twice.",
    reference="Taubin, Zhang, Golub, Optimal Surface Smoothing as Filter Design, ECCV 1996; VTK "
              "vtkWindowedSincPolyDataFilter",
    parameters=(r.iterations(default=20, help="Degree N of the polynomial: N passes (integer >= 1)."),
                PASS_BAND, WINDOW) + r.common(),
    run=sinc,
    sweep=sweep,
    linear=True,
    response=response,
    degree=lambda p: int(p["iterations"]),
    operator=_operator,
    search=(r.SearchAxis("pass_band", 0.005, 1.0, log=True),),
    max_iterations=200,
    title="Windowed sinc",
    examples=("smoothcli sinc noisy.ply smooth.ply              # -n 20 --pass-band 0.1 --window nuttall",
              "smoothcli sinc scan.ply out.ply -n 50 --pass-band 0.05",
              "smoothcli sinc in.obj out.obj --window hamming  # VTK before 9.4"),
)
