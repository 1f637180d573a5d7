"""Taubin lambda|mu smoothing (Taubin 1995): a low-pass filter that does not shrink.

One iteration is one lambda pass (``x <- x + lambda (W x - x)``, lambda > 0, shrinking) followed by one
mu pass (mu < -lambda, inflating), as in Taubin's paper, Open3D and MeshLab. trimesh's
``filter_taubin(iterations=...)`` counts half-steps: ``taubin(iterations=N)`` equals
``filter_taubin(lamb=lambda, nu=-mu, iterations=2 * N)``, and trimesh's ``nu`` is ``-mu``.

On an eigenvector of ``K = I - W`` with eigenvalue ``k``, N iterations multiply by
``f(k) = ((1 - lambda k)(1 - mu k))^N``; the pass band is ``k_PB = 1/lambda + 1/mu``.
"""
from __future__ import annotations

import math
import numbers

from smoothcli.errors import ParameterError
from smoothcli.filters import registry as r
from smoothcli.filters.registry import K_MAX

AMPLIFY_TOL = 0.01  # a pair whose gain exceeds 1 by more than this per iteration is refused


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
    import numpy as np

    k = np.asarray(k, dtype=np.float64)
    g = 1.0 - lambda_ * k
    if mu is not None:
        g = g * (1.0 - mu * k)
    out = g**iterations
    return float(out) if out.ndim == 0 else out


def response(k, lambda_, mu, iterations, **_):
    """The transfer function of the filter's parameters (``mu`` resolved), for ``smoothcli design``.

    Examples
    --------
    >>> round(float(response(1.0, lambda_=0.5, mu=-0.53, iterations=1)), 6)
    0.765
    """
    return filter_response(lambda_, mu, iterations, k)


def _finite_real(x):
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)


def _check_lambda(lambda_):
    if not _finite_real(lambda_) or lambda_ <= 0:
        raise ParameterError(f"lambda must be > 0, got {lambda_}", params=("lambda_",))


def design_mu(lambda_, pass_band):
    """``mu`` from ``lambda`` and the pass band: ``k_PB = 1/lambda + 1/mu``, so ``mu = 1 / (k_PB - 1/lambda)``.

    ``pass_band=0`` gives ``mu = -lambda`` exactly (the bilaplacian flow; ``1 / (0 - 1/lambda)`` is not
    always ``-lambda`` in floating point).

    Examples
    --------
    >>> design_mu(0.5, 0.1)
    -0.5263157894736842
    >>> design_mu(0.05573275188307862, 0.0)
    -0.05573275188307862
    """
    _check_lambda(lambda_)
    limit = min(K_MAX, 1.0 / lambda_)
    if not (_finite_real(pass_band) and 0 <= pass_band < limit):
        raise ParameterError(f"pass band must be in [0, {limit:.6g}) (below 2 and below 1/lambda), got {pass_band}",
                             params=("pass_band",))
    if pass_band == 0:
        return -float(lambda_)
    return 1.0 / (pass_band - 1.0 / lambda_)


def pass_band(lambda_, mu):
    """The pass band ``k_PB = 1/lambda + 1/mu`` of a lambda|mu pair.

    Examples
    --------
    >>> round(pass_band(0.6307, -0.6732), 4)
    0.1001
    >>> pass_band(0.3, -0.3)
    0.0
    """
    if mu == -lambda_:
        return 0.0
    return 1.0 / lambda_ + 1.0 / mu


def peak_gain(lambda_, mu):
    """``(gain, k)``: the largest ``|(1 - lambda k)(1 - mu k)|`` over ``[0, 2]`` (one iteration) and where.

    For ``mu < -lambda < 0`` the factor is a downward parabola whose top is at
    ``k* = (lambda + mu) / (2 lambda mu) = k_PB / 2`` with value ``(lambda - mu)^2 / (-4 lambda mu) >= 1``.

    Examples
    --------
    >>> g, k = peak_gain(0.5, -10)
    >>> round(g, 4), round(k, 4)
    (5.5125, 0.95)
    >>> peak_gain(0.5, -0.5)
    (1.0, 0.0)
    """
    cands = [0.0, K_MAX]
    if mu != 0 and lambda_ * mu < 0:
        k_star = (lambda_ + mu) / (2.0 * lambda_ * mu)
        if 0.0 < k_star < K_MAX:
            cands.insert(1, k_star)
    gains = [abs((1.0 - lambda_ * k) * (1.0 - mu * k)) for k in cands]
    i = max(range(len(cands)), key=lambda j: gains[j])
    return gains[i], cands[i]


def check_taubin(lambda_, mu, allow_amplify=False, iterations=None):
    """Raise ParameterError unless ``lambda > 0``, ``mu <= -lambda``, the pair is stable and it does not
    amplify.

    Stable: the gain ``|(1 - lambda k)(1 - mu k)|`` is at most 1 at the top of the spectrum, ``k = 2``
    (a pair whose pass band lies beyond 2 has ``g(2) > 1`` and amplifies every frequency).
    Not amplifying: the gain of one iteration exceeds 1 nowhere on ``[0, 2]`` by more than
    :data:`AMPLIFY_TOL` (1%; the top of the pass-band lobe, see :func:`peak_gain`), unless
    ``allow_amplify``. ``mu = -lambda`` (the bilaplacian flow) is allowed, with rounding.

    Examples
    --------
    >>> check_taubin(0.5, -0.53)
    >>> check_taubin(0.9, -0.95)
    Traceback (most recent call last):
    ...
    smoothcli.errors.ParameterError: unstable lambda|mu pair (0.9, -0.95): gain 2.32 > 1 at k = 2; \
stable needs |(1 - 2 lambda)(1 - 2 mu)| <= 1
    >>> check_taubin(0.5, -10)
    Traceback (most recent call last):
    ...
    smoothcli.errors.ParameterError: lambda|mu pair (0.5, -10) amplifies: gain 5.51 per iteration at \
k = 0.95 (more than 1% above 1; a smaller |mu| or pass band avoids it); allow_amplify to run it anyway
    """
    _check_lambda(lambda_)
    both = ("lambda_", "mu")
    if not _finite_real(mu) or mu > -lambda_ * (1.0 - 1e-12):
        raise ParameterError(f"mu must be <= -lambda = {-lambda_:g} (an inflating step), got {mu}", params=both)
    g2 = (1 - K_MAX * lambda_) * (1 - K_MAX * mu)
    if abs(g2) > 1 + 1e-12:  # g2 < -1: the top band blows up; g2 > 1 (k_PB > 2): every band grows
        raise ParameterError(
            f"unstable lambda|mu pair ({lambda_:g}, {mu:g}): gain {abs(g2):.3g} > 1 at k = 2; "
            "stable needs |(1 - 2 lambda)(1 - 2 mu)| <= 1", params=both)
    gain, k = peak_gain(lambda_, mu)
    if gain > 1 + AMPLIFY_TOL and not allow_amplify:
        over = "" if iterations is None else f", {gain ** iterations:.3g} over {iterations} iterations"
        raise ParameterError(
            f"lambda|mu pair ({lambda_:g}, {mu:g}) amplifies: gain {gain:.3g} per iteration at k = {k:.3g}"
            f"{over} (more than 1% above 1; a smaller |mu| or pass band avoids it); "
            f"{'--allow-amplify' if iterations is not None else 'allow_amplify'} to run it anyway", params=both)


def resolve_mu(lambda_, mu=None, pass_band=0.1, allow_amplify=False):
    """The mu a Taubin call will use: ``mu`` when given, else designed from ``pass_band``; validated.

    Examples
    --------
    >>> resolve_mu(0.5, pass_band=0.1)
    -0.5263157894736842
    """
    _check_lambda(lambda_)
    if mu is None:
        if pass_band is None:
            raise ParameterError("give mu or pass_band", params=("mu", "pass_band"))
        mu = design_mu(lambda_, pass_band)
    check_taubin(lambda_, mu, allow_amplify)
    return float(mu)


def _resolve(params):
    """The spec's check of (lambda, mu, pass band): mu designed from the pass band unless given."""
    lam, mu, kpb = params["lambda_"], params["mu"], params["pass_band"]
    if mu is not None and kpb is not None:
        raise ParameterError("mu and the pass band are mutually exclusive: give one or the other",
                             params=("mu", "pass_band"))
    designed = mu is None
    if designed:
        kpb = 0.1 if kpb is None else kpb
        mu = design_mu(lam, kpb)
    else:
        kpb = pass_band(lam, mu)
    try:
        check_taubin(lam, mu, params.get("allow_amplify", False), params["iterations"])
    except ParameterError as e:
        if not designed:
            raise
        # mu came from the pass band: that is the parameter the user gave
        raise ParameterError(str(e), params=tuple("pass_band" if n == "mu" else n for n in e.params)) from None
    out = dict(params)
    out["mu"], out["pass_band"] = float(mu), float(kpb)
    return out


def taubin(V, cells, iterations=10, lambda_=0.5, mu=None, pass_band=0.1, weights="uniform",
           boundary="curve", pinned=None, preserve_volume=False, sigma=None, allow_amplify=False,
           callback=None, operator=None):
    """Taubin lambda|mu smoothing: a low-pass filter that does not shrink.

    One iteration is one lambda pass (``x <- x + lambda (W x - x)``, lambda > 0, shrinking) followed by
    one mu pass (mu < -lambda, inflating): ``taubin(iterations=N)`` equals trimesh's
    ``filter_taubin(lamb=lambda, nu=-mu, iterations=2 * N)`` for uniform weights and ``boundary='free'``.

    Parameters
    ----------
    V, cells, weights, boundary, pinned, preserve_volume, sigma, callback, operator
        As in :func:`smoothcli.filters.laplacian.laplacian`.
    iterations : int
        Number of lambda|mu pairs (>= 1).
    lambda_ : float
        Shrinking step, > 0.
    mu : float, optional
        Inflating step, <= -lambda. When omitted it is designed from ``pass_band``.
    pass_band : float
        ``k_PB = 1/lambda + 1/mu`` in ``[0, min(2, 1/lambda))``; 0 gives ``mu = -lambda``, the
        bilaplacian flow.
    allow_amplify : bool
        Run a pair that amplifies some frequency by more than 1% per iteration (refused otherwise).

    Returns
    -------
    (n, d) float64 array

    Raises
    ------
    ParameterError
        For lambda <= 0, mu > -lambda, a pass band out of range, or an unstable or amplifying pair.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    >>> float(round(taubin(V, F, iterations=1, lambda_=0.5, mu=-0.53, boundary="free")[1, 0], 6))
    0.765
    """
    from smoothcli.filters import common
    from smoothcli.operators import check_weights

    common.check_iterations(iterations)
    mu = resolve_mu(lambda_, mu, pass_band, allow_amplify)
    check_weights(weights, boundary)
    V, c = common.prepare(V, cells)
    if operator is None:
        W = common.operator(V, c, weights, boundary, pinned, sigma, 2 * iterations)
    else:
        W = common.check_operator(operator, len(V))
    X = common.run_passes(W, V, [float(lambda_), mu] * iterations, 2, callback)
    return common.restore_measure(V, X, c, W) if preserve_volume else X


def _operator(V, cells, **fixed):
    from smoothcli.filters import common

    return common.reusable_operator(V, cells, **fixed)


def _steps(V, cells, lambda_, mu, operator=None, **fixed):
    from smoothcli.filters import common

    W = operator if operator is not None else _operator(V, cells, **fixed)
    return common.pass_steps(W, common.check_vertices(V), [float(lambda_), float(mu)])


def largest_pass_band(lambda_, limit=0.5):
    """The largest pass band ``tune`` searches at this lambda: stable, not amplifying (per-iteration gain
    at most ``1 + AMPLIFY_TOL``), and at most ``limit`` (0.5, where tune starts; ``K_MAX`` for the
    stability and amplification bound alone).

    The peak gain ``(1 + s)^2 / (4 s)`` with ``s = -mu / lambda`` stays within ``1 + t`` for
    ``s <= 1 + 2t + 2 sqrt(t + t^2)``; stability ``(1 - 2 lambda)(1 - 2 mu) >= -1`` gives
    ``k_PB <= 1/lambda - (2 lambda - 1)/(1 - lambda)`` for lambda > 1/2.

    Examples
    --------
    >>> round(largest_pass_band(0.5), 3)
    0.362
    """
    t = AMPLIFY_TOL
    s = (1 + 2 * t + 2 * math.sqrt(t + t * t)) * (1 - 1e-9)
    cap = min(limit, (1.0 / lambda_) * (1 - 1 / s))
    if lambda_ > 0.5:
        cap = min(cap, (1.0 / lambda_ - (2 * lambda_ - 1) / (1 - lambda_)) * (1 - 1e-9))
    return max(cap, 0.0)


SPEC = r.FilterSpec(
    name="taubin",
    summary="Taubin lambda|mu smoothing without shrinkage.",
    description="A low-pass filter that removes noise without shrinking. One iteration is one lambda pass "
                "(shrinking, lambda > 0) followed by one mu pass (inflating, mu <= -lambda): -n N is N "
                "lambda|mu pairs, as in Taubin 1995, Open3D and MeshLab. trimesh's filter_taubin counts "
                "half-steps: -n N equals its iterations=2N (and its nu is -mu). Give --mu, or --pass-band "
                "kPB (default 0.1) to design mu = 1/(kPB - 1/lambda).",
    reference="Taubin, Curve and Surface Smoothing without Shrinkage, ICCV 1995",
    parameters=(r.iterations(help="Number of lambda|mu iterations N: one lambda pass plus one mu pass each."),
                r.lambda_(high=None),
                r.Parameter("mu", "float", None, "Step of the inflating pass, mu <= -lambda (stable pair: "
                            "(1-2 lambda)(1-2 mu) >= -1). Default: designed from --pass-band.", "--mu"),
                r.Parameter("pass_band", "float", None, "Pass-band frequency, 0 <= kPB < min(2, 1/lambda); sets "
                            "mu = 1/(kPB - 1/lambda)  [default: 0.1].", "--pass-band", metavar="KPB"),
                r.Parameter("allow_amplify", "bool", False, "Run a lambda|mu pair that amplifies some "
                            "frequency by more than 1% per iteration (refused otherwise).", "--allow-amplify"),
                ) + r.common(),
    run=taubin,
    resolve=_resolve,
    linear=True,
    response=response,
    steps=_steps,
    operator=_operator,
    derived_from_search=("mu",),
    command_derived=("pass_band",),
    # lambda 0.7071 is the largest stable one (at pass band 0, 1 - 4 lambda^2 >= -1) and pass band 0 the
    # bilaplacian: true bounds; the small-lambda end and pass bands above 0.5 may be widened
    search=(r.SearchAxis("lambda_", 0.05, 0.7071, log=True, low_limit=0.005),
            r.SearchAxis("pass_band", 0.0, 0.5, cap=lambda p: largest_pass_band(p["lambda_"], limit=K_MAX),
                         high_limit=1.0)),
    cost=lambda p: 2 * p["iterations"],  # one iteration is a lambda pass and a mu pass
    examples=("smoothcli taubin noisy.ply smooth.ply         # -n 10 --lambda 0.5 --pass-band 0.1",
              "smoothcli taubin in.obj out.obj -n 5 --lambda 0.5 --mu -0.53 --boundary free",
              "  # = trimesh filter_taubin(m, lamb=0.5, nu=0.53, iterations=10)",
              "smoothcli taubin scans/ smoothed/ --skip-existing --report report.json",
              "smoothcli noise in.ply - -f ply | smoothcli taubin - out.ply -f ply"),
)
