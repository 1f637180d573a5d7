"""Parameter search: the setting of a filter that brings a noisy shape closest to a clean one, or, with
no clean shape, the one generalised cross-validation prefers.

What is searched comes from the filter's :class:`~smoothcli.filters.registry.FilterSpec` alone (no
filter is named here): its ``search`` axes (float, integer or choice; log or linear; a ``cap`` from
earlier axes) and its iteration count N (``iteration_parameter``) from 1 to ``max_iterations``.
``filter='auto'`` searches every linear smoother of the registry (``FilterSpec.is_smoother``) within
the one budget, each given a share in proportion to its number of axes plus one, and reports the
winner.

The search, within ``budget`` evaluations: the filter's defaults (so the result is never worse than
them), a grid over the axes (a lattice with the box's faces up to two axes, where optima of smoothing
filters often sit; a Latin hypercube beyond), bounded Nelder-Mead (Brent for one axis) from the best
distinct grid points and two seeded random ones, then the widening of the search where it is needed,
then a polish of the best point; with several filters a quarter of the budget is kept for the one that
leads once all were searched (its widening and polish). When the runs of a filter chain (``steps``:
iteration N + 1 continues N) one evaluation is one run that measures every N (and stops once well past
its minimum), so N is optimised exactly for each point; a filter whose result for N is no step towards
N + 1 but whose degrees share one recurrence (``sweep``: the windowed sinc) measures every N up to 20
and then every 10% of N in one run, so N is optimised (on that ladder) the same way; otherwise N is
one more (integer, log-scale) axis and an evaluation is one run for one N.

**The cheapest of the nearly best.** The error surface of a low-pass filter is a flat valley (N
lambda^2 about constant for Laplacian and Taubin): settings many times cheaper than the least-error
one are within a fraction of a percent of it. Among the settings within ``tolerance`` percent (default
1%) of the least error found, and no worse than the defaults', the one of least cost (``cost``: passes
of the operator; one Taubin iteration is two) is chosen, and the result says so.

**Edges.** Each end of an axis is either a true bound, a limit of the filter itself that is never
widened: the parameter's valid range (Laplacian's lambda <= 1, N >= 1), stability (Taubin's lambda
<= 0.7071 at pass band 0) or a ``cap`` that binds, and Taubin's pass band 0 (the bilaplacian): a
setting there is an optimum of the filter, not of the search; or an edge of the search, which may be
widened up to the axis' ``low_limit`` / ``high_limit`` (N up to 8 times the family's
``max_iterations``, unless ``max_iterations`` is given). When the chosen setting lies on an
edge, that end is widened (by a factor 4 on a log scale, half the span on a linear one, N doubled)
and the search goes on there, within the budget. A chained N is at its edge while its last doubling
still gained more than the tolerance: the least error of the setting is at the largest N searched and
the cheapest N within the tolerance is more than half of it (so a flat valley whose floor lies inside
the search ends there, and an error still falling at the bound does not hide behind an N just below
it). ``at_edge`` is true when the chosen setting still
lies on an edge at the end (the limit reached, the budget spent, or N at a ``max_iterations`` given by
the caller): a wider search might do better. The ranges searched and what was widened are reported.

**Without a clean shape** (``V_clean=None``) the criterion is generalised cross-validation
(:class:`~smoothcli.analysis.tune_criteria.GCV`): ``GCV = (|X - Y|^2 / n) / (1 - tr(S) / n)^2`` for the
linear smoother X = S Y, with tr(S) estimated by Hutchinson's method (8 random +-1 probe columns run
through the same filter alongside the shape, so one run gives every N; the same probes for every
setting). It needs neither the noise level nor its direction, only that the noise is independent at
the vertices; the noise level sigma^2 = |X - Y|^2 / (n - tr S) follows at GCV's optimum, and with it
Stein's unbiased risk estimate of the squared error at every setting, whose root mean per vertex (the
estimated rms error, in the shape's units) is the reported error and the figure the tolerance applies
to. On generated spheres and tori and on the shared ``*_gd_*`` pairs it chooses settings within 1% of
the rms error of a search against the clean shape. Filters that are not linear smoothers cannot be
tuned without a clean shape.

**With a clean shape** the criterion is ``metric`` (see :mod:`smoothcli.analysis.tune_criteria` for the
forms measured during the search); the reported figures are recomputed by running the filter itself
(what ``smoothcli FILTER`` writes) and measuring with :mod:`smoothcli.analysis.metrics`.

Volume change, in percent of the input's: of the enclosed volume for closed 3D surfaces, of the enclosed
area for closed 2D curves, and of the mean distance of the vertices to their centroid for open surfaces
and curves (``max_volume_change`` bounds it).

**What a filter family declares to be tuned**: ``search`` (its axes, with the widening limits of their
ends), a ``run`` that takes every parameter by keyword, and where it applies ``steps`` (chained runs;
``chained(fixed)``), ``operator`` (built once, passed as ``operator=`` to ``run`` and ``steps``),
``iteration_parameter`` and ``max_iterations`` (N), ``cost`` (passes a setting costs),
``derived_from_search`` / ``command_derived`` (values ``resolve`` derives), and ``smoother`` (or
``linear``) when it is a linear smoother. Nothing else: a non-linear family with integer and choice
axes and no N (feature-preserving denoising) is searched the same way, against a clean shape.
"""
from __future__ import annotations

import math
import shlex
from dataclasses import asdict, dataclass, field

import numpy as np

from smoothcli.analysis.tune_search import (
    Budget,
    BudgetSpent,
    Data,
    Problem,
    Selection,
    ShareSpent,
    grid,
    make_problems,
    record_key,
    search,
    widen_and_polish,
)
from smoothcli.errors import ParameterError

METRICS = ("rms", "ev", "normal-error")
AUTO = "auto"
DEFAULT_FILTER = "taubin"  # whose defaults `tune --filter auto` reports (smoothcli's default filter)
DEFAULT_TOLERANCE = 1.0  # percent of the least error within which the cheapest setting is chosen
PROBES = 8  # Hutchinson probes of GCV (the chosen N varies by a few percent between probe sets)


@dataclass
class TuneResult:
    """What :func:`tune` found.

    Attributes
    ----------
    params : dict
        The chosen setting: ``filter``, N (``iterations``) and every parameter the filter runs with
        (``lambda``, ``mu``, ``pass_band``, ``weights``, ``boundary``, ...).
    error : float
        Its error: the metric, from the filter's own result (with a clean shape); the estimated rms
        error (without one: see the module notes).
    volume_change : float or None
        Percent change of the shape's size (see the module notes) from the noisy input.
    metric : str
        'rms', 'ev', 'normal-error', or 'estimated-rms' (no clean shape).
    evaluations, budget : int
    default_params, default_error, default_volume_change
        The defaults of the filter (of Taubin, smoothcli's default filter, for ``filter='auto'``)
        and their figures.
    runner_ups : list of dict
        A few distinct next-best settings: ``params``, ``error`` (search-time figure),
        ``volume_change``, ``cost``.
    max_volume_change : float or None
    notes : list of str
        What the search did that a user should know (the cheapest setting chosen, widening, edges).
    least_error, least_error_params, least_error_cost
        The least error found, and its setting and cost (the same as ``params`` unless a cheaper
        setting within ``tolerance`` was chosen).
    tolerance : float
        Percent.
    cost : float
        Passes of the chosen setting (``FilterSpec.run_cost``).
    at_edge : bool
        Whether the chosen setting lies on an edge of the search that was not widened (further).
    edges : list of dict
        The bounds it lies on: ``parameter``, ``side`` ('low'/'high'), ``value``, ``true_bound``.
    ranges : dict
        Parameter -> [low, high] searched at the end (``iterations`` included), for the chosen filter.
    widened : dict
        Parameter -> [first bound, widened bound], for the ends that were widened.
    filters : list of dict
        Per filter searched: ``filter``, ``least_error`` (search-time figure), ``evaluations``.
    noise_estimate, gcv : float or None
        Without a clean shape: the noise level sigma (per vertex, the shape's units) and the GCV score
        at the chosen setting.
    """

    params: dict
    error: float
    volume_change: float | None
    metric: str
    evaluations: int
    budget: int
    default_params: dict
    default_error: float
    default_volume_change: float | None
    runner_ups: list = field(default_factory=list)
    max_volume_change: float | None = None
    notes: list = field(default_factory=list)
    least_error: float = math.nan
    least_error_params: dict = field(default_factory=dict)
    least_error_cost: float = math.nan
    tolerance: float = DEFAULT_TOLERANCE
    cost: float = math.nan
    at_edge: bool = False
    edges: list = field(default_factory=list)
    ranges: dict = field(default_factory=dict)
    widened: dict = field(default_factory=dict)
    filters: list = field(default_factory=list)
    noise_estimate: float | None = None
    gcv: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def _num(x):
    return None if x is None or not math.isfinite(x) else float(x)


def _warm_up(data, budget, n_max):
    """Load the compiled kernels when the whole search repays them (each run alone may not: the back
    end is chosen per run, for its own passes)."""
    from smoothcli.backend import choose_backend as backend
    from smoothcli.backend import warm_up

    if backend(len(data.Y), int(budget) * 2 * int(n_max), data.stack.shape[1]) == "numba":
        warm_up()


def _specs_for(filter, fixed_given, V_clean):
    """The specs a search covers: the one named, or the linear smoothers for 'auto'."""
    from smoothcli.filters import specs

    tunable = {s.name: s for s in specs() if s.search_axes({}) or s.iteration_parameter in s.defaults()}
    if filter == AUTO:
        out = []
        for s in specs():
            names = set(s.defaults())
            if any(k not in names and v is not None for k, v in fixed_given.items()):
                continue  # the filter has no such option (cotangent's own weights)
            f = {k: v for k, v in fixed_given.items() if k in names and v is not None}
            if s.name in tunable and s.is_smoother(f):
                out.append(s)
        if not out:
            raise ParameterError("no linear filter takes these options; name one with filter=")
        return out
    if filter not in tunable:
        raise ParameterError(f"filter must be {AUTO} or one of {', '.join(tunable)}, got {filter!r}")
    return [tunable[filter]]


def tune(V_clean, V_noisy, cells, filter=AUTO, metric="rms", budget=200, weights=None, boundary=None,
         pinned=None, sigma=None, implicit=False, seed=0, max_volume_change=None, max_iterations=None,
         tolerance=DEFAULT_TOLERANCE, callback=None) -> TuneResult:
    """Search a filter's parameters for the least error against a clean shape, or for the least GCV
    score without one (see the module notes).

    Parameters
    ----------
    V_clean : (n, d) float array or None
        The clean shape, vertex for vertex; None for generalised cross-validation.
    V_noisy : (n, d) float array
        The shape to smooth.
    cells : connectivity of both (faces and/or curve segments)
    filter : str
        'auto' (every linear smoother of the registry), or a filter of the registry that declares what
        may be searched (``smoothcli filters``): Taubin searches lambda in [0.05, 0.7071] (log scale),
        the pass band in [0, 0.5] (less where that would be unstable or amplify) and N in [1, 300];
        Laplacian and explicit cotangent lambda in [0.05, 1] and N; implicit cotangent
        (``implicit=True``) the time step in [0.01, 10] (log scale) and N in [1, 50]. Ends that are not
        true bounds are widened when the chosen setting sits on them.
    metric : {'rms', 'ev', 'normal-error'}
        With a clean shape.
    budget : int
        Most evaluations to spend (>= 1); one evaluation is one filter run (that measures every N when
        the filter's runs chain).
    weights, boundary, pinned, sigma, implicit
        Fixed options of the filter (not searched), where the filter has them; None: its default.
    seed : int
        Seeds the grid beyond two axes, the random restarts and GCV's probes: the same seed gives the
        same result.
    max_volume_change : float, optional
        Percent bound on ``|volume change|``.
    max_iterations : int, optional
        Largest N searched, not widened (default: the filter's, 300 for the low-pass filters and 50 for
        implicit cotangent, widened up to 8 times when needed).
    tolerance : float
        Percent: the cheapest setting within this much of the least error is chosen (0: the least).
    callback : callable, optional
        ``callback(evaluations, budget)`` after each evaluation (progress bars).

    Returns
    -------
    TuneResult

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.samples import icosphere
    >>> V, F = icosphere(2)
    >>> noisy = V + np.random.default_rng(0).normal(0, 0.02, V.shape)
    >>> r = tune(V, noisy, F, filter="taubin", budget=12, max_iterations=40)
    >>> r.evaluations <= 12, r.error <= r.default_error
    (True, True)
    >>> blind = tune(None, noisy, F, filter="taubin", budget=12, max_iterations=40)
    >>> blind.metric, bool(blind.noise_estimate > 0)
    ('estimated-rms', True)
    """
    from smoothcli.analysis.tune_criteria import criterion
    from smoothcli.mesh.cells import as_cells

    if metric not in METRICS:
        raise ParameterError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ParameterError(f"budget must be an integer >= 1, got {budget!r}")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance >= 0):
        raise ParameterError(f"tolerance must be a percentage >= 0, got {tolerance!r}")
    if max_volume_change is not None and not (math.isfinite(max_volume_change) and max_volume_change > 0):
        raise ParameterError(f"max_volume_change must be a percentage > 0, got {max_volume_change!r}")
    if max_iterations is not None and (isinstance(max_iterations, bool)
                                       or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1):
        raise ParameterError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    if implicit and filter == AUTO:
        raise ParameterError("implicit applies to the cotangent filter only: give filter='cotangent'")
    given = {"weights": weights, "boundary": boundary, "pinned": pinned, "sigma": sigma,
             "implicit": implicit or None}
    spec_list = _specs_for(filter, given, V_clean)
    for spec in spec_list:
        names = set(spec.defaults())
        for name in ("implicit", "weights"):
            if name not in names and given[name] is not None and filter != AUTO:
                raise ParameterError(f"{name} does not apply to the {spec.name} filter")

    def fixed_of(spec):
        names = set(spec.defaults())
        f = {k: v for k, v in given.items() if k in names and v is not None}
        return {k: v for k, v in spec.check(f).items() if k in f}  # validated: weights, boundary

    V_noisy = np.ascontiguousarray(V_noisy, dtype=np.float64)
    if V_noisy.ndim != 2 or not np.isfinite(V_noisy).all():
        raise ParameterError("the noisy vertices must be a finite (n, d) array")
    c = as_cells(cells, len(V_noisy))
    if not c.has_faces and not c.has_segments:
        raise ParameterError("the shape has no faces or edges (points): smoothing needs connectivity")
    if V_clean is not None:
        V_clean = np.ascontiguousarray(V_clean, dtype=np.float64)
        if V_clean.shape != V_noisy.shape:
            raise ParameterError(f"the clean and noisy shapes differ: {V_clean.shape} and {V_noisy.shape} "
                                 "vertices (tune needs vertex-for-vertex correspondence)")
    else:
        if filter == AUTO:
            spec_list = [s for s in spec_list if not s.operator_uses_positions(fixed_of(s))]
            if not spec_list:
                raise ParameterError("without a clean shape tune needs a linear smoother whose operator "
                                     "does not depend on the positions (uniform weights)")
        bad = [s.name for s in spec_list if not s.is_smoother(fixed_of(s)) or s.operator_uses_positions(fixed_of(s))]
        if bad:
            raise ParameterError(f"without a clean shape tune needs a linear smoother whose operator does not "
                                 f"depend on the positions (uniform weights: generalised cross-validation "
                                 f"assumes the filter does not depend on the noise); {', '.join(bad)} is not "
                                 "one with these options")
    crit = criterion(metric, V_clean, V_noisy, c, PROBES, seed)
    data = Data(V_noisy, c, crit, max_volume_change)
    _warm_up(data, budget, max_iterations or max(s.iteration_limit(fixed_of(s)) for s in spec_list))
    bud = Budget(int(budget), callback)
    problems = make_problems(spec_list, fixed_of, data, bud, max_iterations)

    def selection_of(prs):
        return Selection(prs, float(tolerance), crit)

    for i, pr in enumerate(problems):
        try:
            search(pr, seed + i, selection_of)
        except BudgetSpent:
            break
    if bud.used < bud.total:  # what a filter left: to the one that leads
        _, lead, _, _ = selection_of(problems).pick()
        if lead is not None and lead.dims:
            lead.share = lead.used + (bud.total - bud.used)
            try:
                widen_and_polish(lead, selection_of)
            except (ShareSpent, BudgetSpent):
                pass
    return _result(problems, selection_of(problems), crit, data, int(budget), bud.used, float(tolerance),
                   max_volume_change)


def _result(problems, sel, crit, data, budget, evaluations, tolerance, max_volume_change):
    figure, pr, k, n = sel.pick()
    if pr is None:
        raise ParameterError(f"no setting within the budget keeps the volume change within "
                             f"{max_volume_change}%; raise it or the budget")
    blind = crit.name == "gcv"

    def setting(q, key, n):
        p = q.params_of[key]
        return q, p, q.n_of(p, q.cache[key], n if q.chained else None), q.cache[key]

    def exact(q, p, n, run):
        """(error, volume change) of the filter's own result: the metric, or the estimated rms error
        from its residual and the trace the search measured."""
        X = q.engine(p, n)
        change = data.change(X)
        if not blind:
            e = crit.exact(X)
            return (math.inf if e is None else float(e)), change
        e = run.extras[n] if q.chained else run.extras[-1]
        if e is None:
            return math.inf, change
        R = X - data.Y
        return crit.estimated_rms(float(np.einsum("ij,ij->", R, R)), e[1], sel.sigma2), change

    pick = setting(pr, k, n)
    error, change = exact(*pick)
    least = setting(*sel.least()[1:])
    same = least[0] is pick[0] and least[1] is pick[1] and least[2] == pick[2]
    least_error = error if same else exact(*least)[0]

    # the defaults, through the same engine path: those of the filter, or of Taubin for 'auto'
    with_defaults = [q for q in problems if q.defaults_run() is not None]
    shown = next((q for q in with_defaults if q.spec.name == DEFAULT_FILTER), None) or \
        (with_defaults[0] if with_defaults else None)
    notes = []
    if shown is not None:
        default = (shown, shown.defaults_params(), shown.default_n, shown.defaults_run())
        d_error, d_change = exact(*default)
        d_record = shown.params(default[1], default[2])
    else:  # the budget ran out before any filter's defaults: run them for the figures
        default = None
        q = problems[0]
        d_record = q.params({}, q.default_n)
        Xd = q.engine({}, q.default_n)
        d_change = data.change(Xd)
        e = None if blind else crit.exact(Xd)
        d_error = math.inf if e is None else float(e)
    if not same and error > least_error * (1 + tolerance / 100.0):  # the search-time figure misjudged
        pick, error, change = least, least_error, exact(*least)[1]
    if default is not None and error > d_error and (max_volume_change is None or abs(d_change) <= max_volume_change):
        pick, error, change = default, d_error, d_change
        notes.append("the defaults measured better than the setting the search chose; they are kept")
    pick_pr, pick_p, pick_n, pick_run = pick
    params = pick_pr.params(pick_p, pick_n)
    cost = pick_pr.spec.run_cost(params)
    least_params = least[0].params(least[1], least[2])
    least_cost = least[0].spec.run_cost(least_params)
    if least_error >= error or least_params == params:
        least_error, least_params, least_cost = error, params, cost
    elif least_error > 0:
        notes.append(f"chose the cheapest setting within {tolerance:g}% of the least error found: "
                     f"{_brief(params)} ({cost:g} passes) rather than {_brief(least_params)} "
                     f"({least_cost:g} passes, {100 * (error / least_error - 1):.2g}% less error)")
    least_n = sel.least_n(pick_run) if pick_pr.chained and pick_run is not None else None
    edges = pick_pr.edges(pick_p, pick_n, least_n) if all(a.name in pick_p for a in pick_pr.axes) else []
    n_edge = any(e["axis"] == "N" for e in edges)
    for e in edges:
        e.pop("axis")
    widened = pick_pr.widened_record()
    if widened:
        notes.append("widened the search: " + "; ".join(f"{k2} {a:g} -> {b:g}" for k2, (a, b) in widened.items()))
    for e in edges:
        if e["true_bound"]:
            notes.append(f"{e['parameter']} = {e['value']:g} is a bound of the filter itself (its valid "
                         "range or stability), not of the search")
        elif n_edge and e["parameter"] == record_key(pick_pr.n_name):
            notes.append(f"{e['parameter']} = {e['value']:g}: the error still fell by more than {tolerance:g}% "
                         f"over the last doubling of N, to {pick_pr.n_max:g}, the end of the search, not widened "
                         "further (its limit, a given maximum, or the budget): a wider search may do better")
        else:
            notes.append(f"{e['parameter']} = {e['value']:g} is at the {e['side']} end of the search, not "
                         "widened further (its limit, a given maximum, or the budget): a wider search may do better")
    runner_ups = []
    for q, rk, r, f in _runner_ups(sel, (pick_pr, pick_p, pick_n)):
        p = q.params_of[rk]
        nn = int(np.nanargmin(f))
        rec = q.params(p, q.n_of(p, r, nn if q.chained else None))
        runner_ups.append({"params": rec, "error": float(f[nn]), "volume_change": _num(r.changes[nn]),
                           "cost": q.spec.run_cost(rec)})
    filters_seen = {}
    for q in problems:
        vals = [float(np.nanmin(f)) for qq, _, _, f in sel.entries() if qq is q and np.isfinite(f).any()]
        entry = filters_seen.setdefault(q.label, {"filter": q.label, "least_error": math.inf, "evaluations": 0})
        entry["least_error"] = min([entry["least_error"], *vals])
        entry["evaluations"] += q.used
    noise, gcv = None, None
    if blind:
        noise = math.sqrt(sel.sigma2) if sel.sigma2 is not None and 0 <= sel.sigma2 < math.inf else None
        run = pick[3]
        nn = pick_n if pick_pr.chained else len(run.errors) - 1
        gcv = _num(run.errors[nn]) if nn is not None and nn < len(run.errors) else None
    return TuneResult(
        params=params, error=float(error), volume_change=_num(change),
        metric="estimated-rms" if blind else crit.name, evaluations=evaluations, budget=budget,
        default_params=d_record, default_error=float(d_error), default_volume_change=_num(d_change),
        runner_ups=runner_ups, max_volume_change=max_volume_change, notes=notes,
        least_error=float(least_error), least_error_params=least_params, least_error_cost=least_cost,
        tolerance=tolerance, cost=cost, at_edge=any(not e["true_bound"] for e in edges), edges=edges,
        ranges=pick_pr.range_record(), widened=widened,
        filters=[{**v, "least_error": _num(v["least_error"])} for v in filters_seen.values()],
        noise_estimate=noise, gcv=gcv)


def _brief(params):
    keys = [k for k in params if k not in ("filter", "weights", "boundary", "pinned", "preserve_volume",
                                           "allow_amplify", "implicit")]
    parts = [f"{k}={params[k]:.4g}" if isinstance(params[k], float) else f"{k}={params[k]}"
             for k in keys if params[k] is not None]
    return f"{params['filter']} " + " ".join(parts)


def _runner_ups(sel, chosen, count=5):
    """The next-best settings by the selection figure, each at its own best N, at least 0.1 apart from
    each other and from the chosen one ``(problem, params, N)`` (searched parameters in unit coordinates
    of the first box, log N over log of the first largest N); another filter is always apart."""

    def where(pr, p, n):
        x = []
        for a, (lo, hi) in zip(pr.axes, pr.first_ranges, strict=True):
            v = p.get(a.name)
            if v is None or hi <= lo:
                x.append(0.0)
            elif a.log:
                x.append(math.log(v / lo) / math.log(hi / lo))
            else:
                x.append((v - lo) / (hi - lo))
        if pr.chained:
            x.append(math.log(max(n or 1, 1)) / math.log(max(2, pr.first_n_max)))
        return pr, np.array(x)

    entries = []
    for pr, k, r, f in sel.entries():
        if np.isfinite(f).any():
            entries.append((float(np.nanmin(f)), repr(k), k, pr, r, f))
    entries.sort(key=lambda t: t[:2])
    picked = [where(*chosen)]
    out = []
    for _, _, k, pr, r, f in entries:
        w = where(pr, pr.params_of[k], int(np.nanargmin(f)))
        if not all(w[0] is not q or np.linalg.norm(w[1] - x) >= 0.1 for q, x in picked):
            continue
        picked.append(w)
        out.append((pr, k, r, f))
        if len(out) == count:
            break
    return out


def grid_search(V_clean, V_noisy, cells, filter="taubin", metric="rms", budget=200, weights=None,
                boundary=None, max_iterations=None):
    """Brute force over the same box with the same evaluations: a plain lattice of ``budget`` points
    (each covering every N up to ``max_iterations``); returns ``(least error, params)``. A yardstick
    for :func:`tune`.

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.samples import icosphere
    >>> V, F = icosphere(1)
    >>> noisy = V + np.random.default_rng(0).normal(0, 0.02, V.shape)
    >>> err, p = grid_search(V, noisy, F, budget=4, max_iterations=20)
    >>> p["filter"], err < float(np.sqrt(((noisy - V) ** 2).sum(1).mean()))
    ('taubin', True)
    """
    from smoothcli.analysis.tune_criteria import criterion
    from smoothcli.filters import get
    from smoothcli.mesh.cells import as_cells

    spec = get(filter)
    V_noisy = np.ascontiguousarray(V_noisy, dtype=np.float64)
    V_clean = np.ascontiguousarray(V_clean, dtype=np.float64)
    c = as_cells(cells, len(V_noisy))
    data = Data(V_noisy, c, criterion(metric, V_clean, V_noisy, c), None)
    fixed = {k: v for k, v in {"weights": weights, "boundary": boundary}.items()
             if k in spec.defaults() and v is not None}
    n_max = max_iterations or spec.iteration_limit(fixed)
    problem = Problem(spec, fixed, data, Budget(budget, None), n_max, n_max)
    problem.share = budget
    best = (math.inf, None)
    for u in grid(problem.dims, budget, np.random.default_rng(0))[0][:budget]:
        p = problem.to_params(u)
        r = problem.run(p)
        if r.value < best[0]:
            best = (r.value, problem.params(problem.params_of[problem.key(p)], problem.n_of(p, r)))
    return best


def command_line(params: dict, source, dest) -> str:
    """The ``smoothcli`` command that applies ``params`` (a :class:`TuneResult` record) to ``source`` and
    writes ``dest``; floats are written with ``repr`` so they parse back to the same doubles.

    Written: N, every choice (weights, boundary), pins, flags that are on, and the numbers that were
    searched or differ from the filter's defaults, except those the filter derives (Taubin's pass band
    from mu). A path that starts with '-' is written as ``./-x.ply`` (the same file, not an option).

    Examples
    --------
    >>> p = {"filter": "taubin", "iterations": 12, "lambda": 0.61, "mu": -0.66, "pass_band": 0.1,
    ...      "weights": "uniform", "boundary": "curve"}
    >>> command_line(p, "in put.ply", "out.ply")
    "smoothcli taubin 'in put.ply' out.ply -n 12 --lambda 0.61 --mu=-0.66 --weights uniform --boundary curve"
    >>> command_line(p, "-x.ply", "out.ply").split()[2]
    './-x.ply'
    """
    from smoothcli.filters import get

    spec = get(params["filter"])
    values = {q.name: params.get(record_key(q.name)) for q in spec.parameters if record_key(q.name) in params}
    searched = {a.name for a in spec.search_axes(values)}
    defaults = spec.defaults()
    opts = []
    for q in spec.parameters:
        v = values.get(q.name)
        if v is None or q.name in spec.command_derived:
            continue
        if q.kind == "bool":
            opts += [q.option] if v else []
        elif q.kind == "choice":
            opts += [q.option, str(v)]
        elif q.kind == "pins":
            opts += [q.option, ",".join(str(int(i)) for i in v)] if len(v) else []
        elif q.name in searched or q.name == spec.iteration_parameter or v != defaults.get(q.name):
            text = repr(float(v)) if q.kind == "float" else str(int(v))
            option = q.short if q.name == spec.iteration_parameter and q.short else q.option
            opts += [f"{option}={text}"] if text.startswith("-") else [option, text]
    paths = [p if p == "-" or not str(p).startswith("-") else "./" + str(p) for p in (str(source), str(dest))]
    return shlex.join(["smoothcli", spec.name, *paths, *opts])
