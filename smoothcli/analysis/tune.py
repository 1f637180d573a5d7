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
then a polish of the best point. When the runs of a filter chain (``steps``: iteration N + 1 continues
N) one evaluation is one run that measures every N (and stops once well past its minimum), so N is
optimised exactly for each point; otherwise N is one more (integer, log-scale) axis and an evaluation
is one run for one N.

**The cheapest of the nearly best.** The error surface of a low-pass filter is a flat valley (N
lambda^2 about constant for Laplacian and Taubin): settings many times cheaper than the least-error
one are within a fraction of a percent of it. Among the settings within ``tolerance`` percent (default
1%) of the least error found, and no worse than the defaults', the one of least cost (``cost``: passes
of the operator; one Taubin iteration is two) is chosen, and the result says so.

**Edges.** Each end of an axis is either a true bound, a limit of the filter itself that is never
widened: the parameter's valid range (Laplacian's lambda <= 1, N >= 1), stability (Taubin's lambda
<= 0.7071 at pass band 0) or a ``cap`` that binds, and Taubin's pass band 0 (the bilaplacian): a
setting there is an optimum of the filter, not of the search; or an edge of the search, which may be
widened up to the axis' ``low_limit`` / ``high_limit`` (N up to :data:`WIDEN_ITERATIONS` times the
family's ``max_iterations``, unless ``max_iterations`` is given). When the chosen setting lies on an
edge, that end is widened (by a factor 4 on a log scale, half the span on a linear one, N doubled)
and the search goes on there, within the budget. ``at_edge`` is true when the chosen setting still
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

from smoothcli.errors import ParameterError

METRICS = ("rms", "ev", "normal-error")
AUTO = "auto"
DEFAULT_FILTER = "taubin"  # whose defaults `tune --filter auto` reports (smoothcli's default filter)
DEFAULT_TOLERANCE = 1.0  # percent of the least error within which the cheapest setting is chosen
PROBES = 8  # Hutchinson probes of GCV (the chosen N varies by a few percent between probe sets)
WIDEN_ITERATIONS = 8  # N may be widened to this many times the family's max_iterations
WIDEN_ROUNDS = 4
EARLY_STOP = 1.5  # a chained run stops past this many times its best N (and 10 more) ...
EDGE = 1e-3  # a value within this fraction of its axis' span from an end lies on that end
GRID_SHARE = 0.4  # of each filter's evaluations, for the grid
RESERVE = 0.15  # ... and kept back from the first refinement for widening and polishing


class _BudgetSpent(Exception):
    """The budget of the whole search is spent."""


class _ShareSpent(Exception):
    """One filter's share of the budget is spent."""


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


def _key(name):
    """The record's key of a library keyword (``lambda_`` -> ``lambda``)."""
    return name.rstrip("_")


def _num(x):
    return None if x is None or not math.isfinite(x) else float(x)


def _round_key(values):
    return tuple(v if isinstance(v, (int, np.integer)) else float(f"{v:.12g}") for v in values)


@dataclass
class _Run:
    """One evaluation: the criterion after N iterations at index N (NaN where not measured)."""

    errors: np.ndarray
    changes: np.ndarray
    extras: list  # per N, what the criterion keeps (GCV: residual and trace), or None
    n_max: int  # the largest N it could reach
    stopped: bool  # it stopped past its minimum (a larger n_max would not change it)
    best_n: int
    value: float


class _Data:
    """What every filter of one search shares: the noisy shape, its connectivity, the criterion (and
    its probe columns), the size whose change is the volume change, and the bound on that change."""

    def __init__(self, V_noisy, cells, criterion, max_change):
        from smoothcli.analysis.tune_criteria import size_function

        self.Y, self.cells, self.criterion, self.max_change = V_noisy, cells, criterion, max_change
        self.d = V_noisy.shape[1]
        probes = criterion.probes
        self.stack = V_noisy if probes is None else np.ascontiguousarray(np.hstack([V_noisy, probes]))
        _, self.size_fn = size_function(V_noisy, cells)
        self.size0 = self.size_fn(V_noisy)

    def change(self, X):
        s = self.size_fn(X[:, :self.d])
        if s is None or not self.size0:
            return math.nan
        return 100.0 * (s - self.size0) / self.size0

    def feasible(self, changes):
        if self.max_change is None:
            return np.ones(len(changes), dtype=bool)
        return np.abs(changes) <= self.max_change


class _Problem:
    """One filter with its fixed options (and one value of each choice axis): the box searched, its
    evaluations (cached by parameter values) and its share of the budget."""

    def __init__(self, spec, fixed, data, budget, n_max, n_limit, default_problem):
        self.spec, self.fixed, self.data, self.budget = spec, dict(fixed), data, budget
        self.default_problem = default_problem
        names = set(spec.defaults())
        self.n_name = spec.iteration_parameter if spec.iteration_parameter in names else None
        self.chained = self.n_name is not None and spec.chains(self.fixed)
        axes = [a for a in spec.search_axes(self.fixed) if a.kind != "choice"]
        if self.n_name is not None and not self.chained:
            from smoothcli.filters.registry import SearchAxis

            axes.append(SearchAxis(self.n_name, 1, n_max, log=True, kind="int", high_limit=n_limit))
        self.axes = axes
        self.dims = len(axes)
        self.ranges = [[a.low, a.high] for a in axes]
        self.first_ranges = [list(r) for r in self.ranges]
        self.n_max = n_max if self.chained else None
        self.first_n_max = self.n_max
        self.n_limit = n_limit
        self.cache: dict = {}
        self.params_of: dict = {}  # key -> searched parameters (with the values they derive)
        self.default_key, self.default_n, self.default_run = None, None, None
        self.share, self.used = 0, 0
        self._W, self._W_built = None, False
        self.takes_operator = spec.operator is not None

    @property
    def label(self):
        choice = [f"{_key(k)}={v}" for k, v in self.fixed.items()
                  if any(a.name == k and a.kind == "choice" for a in self.spec.search_axes(self.fixed))]
        return self.spec.name + (f" ({', '.join(choice)})" if choice else "")

    # --- the box --------------------------------------------------------------------------------------

    def high(self, i, p):
        """The high end of axis i given the earlier parameters, and whether a cap set it."""
        a, hi = self.axes[i], self.ranges[i][1]
        if a.cap is not None:
            c = a.cap(p)
            if c < hi:
                return c, True
        return hi, False

    def to_params(self, u):
        """Unit coordinates -> the searched library keywords."""
        p = {}
        for i, (x, a) in enumerate(zip(np.atleast_1d(u), self.axes, strict=True)):
            lo, (hi, _) = self.ranges[i][0], self.high(i, p)
            x = float(np.clip(x, 0.0, 1.0))
            if hi <= lo:
                v = lo
            elif a.log:
                v = lo * (hi / lo) ** x
            else:
                v = lo + x * (hi - lo)
            if a.kind == "int":
                v = int(min(max(round(v), math.ceil(lo)), max(math.floor(hi), math.ceil(lo))))
            else:
                v = float(min(max(v, lo), hi))
            p[a.name] = v
        return p

    def from_params(self, p):
        """The searched parameters -> unit coordinates in the current box (clipped)."""
        u = []
        for i, a in enumerate(self.axes):
            lo, (hi, _) = self.ranges[i][0], self.high(i, p)
            v = p[a.name]
            if hi <= lo:
                u.append(0.0)
            elif a.log:
                u.append(math.log(v / lo) / math.log(hi / lo))
            else:
                u.append((v - lo) / (hi - lo))
        return tuple(float(np.clip(x, 0.0, 1.0)) for x in u)

    def key(self, p):
        return _round_key([p[a.name] for a in self.axes])

    # --- running the filter ---------------------------------------------------------------------------

    def operator(self):
        if not self._W_built and self.spec.operator is not None:
            self._W = self.spec.operator(self.data.Y, self.data.cells, **self.fixed)
            self._W_built = True
        return self._W

    def derive(self, p):
        """``p`` with the values the spec derives from it (Taubin's mu from the pass band)."""
        given = {**self.fixed, **p}
        if self.n_name is not None:
            given.setdefault(self.n_name, 1)
        checked = self.spec.check(given)
        out = dict(p)
        out.update({k: checked[k] for k in self.spec.derived_from_search if k in checked})
        return out

    def checked(self, p, n):
        """The filter's full parameters at p (with what it derives) and N = n: a value the spec derives
        from another (Taubin's pass band, given mu) is left for it to derive again."""
        drop = self.spec.command_derived if all(k in p for k in self.spec.derived_from_search) else ()
        q = {k: v for k, v in p.items() if k not in drop}
        if self.n_name is not None and n is not None:
            q[self.n_name] = int(n)
        return self.spec.check({**self.fixed, **q})

    def run_args(self, p, n=None):
        """Keywords of ``run``/``steps`` at p, with the operator built once."""
        full = self.checked(p, n)
        if self.takes_operator:
            full["operator"] = self.operator()
        return full

    def engine(self, p, n):
        """The filter's own result at p and N = n on the noisy shape (what the command line writes)."""
        return self.spec.run(self.data.Y, self.data.cells, **self.checked(p, n))

    def params(self, p, n):
        """The record of a setting: the filter, N and every parameter it runs with (keys without the
        trailing underscore: ``lambda``)."""
        full = self.checked(p, n)
        full.update({k: p[k] for k in self.spec.command_derived if k in p})  # the value searched, exactly
        out = {"filter": self.spec.name}
        if self.n_name is not None:
            out[_key(self.n_name)] = int(full[self.n_name])
        for q in self.spec.parameters:
            if q.name == self.n_name:
                continue
            v = full.get(q.name)
            if q.kind == "pins" and v is not None:
                v = [int(i) for i in np.asarray(v).ravel()]
            out[_key(q.name)] = v
        return out

    def n_of(self, p, run, n=None):
        """N of a setting: the run's best (or ``n``) for chained filters, the axis' value otherwise."""
        if self.n_name is None:
            return None
        if self.chained:
            return run.best_n if n is None else n
        return int(p[self.n_name])

    # --- one evaluation -------------------------------------------------------------------------------

    def spend(self):
        if self.used >= self.share:
            raise _ShareSpent
        if self.budget.used >= self.budget.total:
            raise _BudgetSpent
        self.used += 1
        self.budget.spend()

    @property
    def left(self):
        return min(self.share - self.used, self.budget.total - self.budget.used)

    def lookup(self, p):
        """The cached run at p, or None (a chained run truncated at a smaller n_max does not count)."""
        r = self.cache.get(self.key(p))
        if r is not None and self.chained and not r.stopped and r.n_max < self.n_max:
            return None
        return r

    def run(self, p) -> _Run:
        """The evaluation at searched parameters p (cached)."""
        r = self.lookup(p)
        if r is not None:
            return r
        k = self.key(p)
        try:
            full = self.derive(p)
        except ParameterError:  # outside what the filter accepts (a rounding at a cap): infeasible
            r = _Run(np.full(2, np.nan), np.full(2, np.nan), [None, None], 1, True, 0, math.inf)
            self.cache[k], self.params_of[k] = r, dict(p)
            return r
        self.spend()
        r = self.trajectory(full) if self.chained else self.single(full)
        self.cache[k], self.params_of[k] = r, full
        return r

    def value(self, u):
        return self.run(self.to_params(u)).value

    def run_defaults(self):
        """Evaluate the filter's defaults: at their searched values when all are known, else as the
        filter resolves them from the shape (a run outside the box, kept apart)."""
        p = self.default_problem
        if p:
            self.default_key = self.key(p)
            self.run(p)
            return
        self.spend()
        self.default_run = self.trajectory({}) if self.chained else self.single({}, self.default_n)

    def defaults_run(self):
        """The defaults' evaluation, or None when it has not been made."""
        if self.default_key is not None:
            return self.cache.get(self.default_key)
        return self.default_run

    def defaults_params(self):
        return self.params_of[self.default_key] if self.default_key is not None else {}

    def single(self, p, n=None):
        data = self.data
        X = self.spec.run(data.stack, data.cells, **self.run_args(p, n))
        n = n or self.n_of(p, None) or 1
        errors, changes, extras = np.full(n + 1, np.nan), np.full(n + 1, np.nan), [None] * (n + 1)
        if np.isfinite(X).all():
            errors[n], extras[n] = data.criterion.measure(X, data.criterion.start())
            changes[n] = data.change(X)
        return self._finish(errors, changes, extras, n, True)

    def trajectory(self, p):
        """Run the filter's iterations at p, measuring the criterion on its schedule up to n_max.

        Without a volume bound the volume change is only needed at the best N, so it is measured
        there (on that iterate) rather than at every iteration."""
        data, crit, n_max = self.data, self.data.criterion, self.n_max
        kwargs = self.run_args(p)
        kwargs.pop(self.n_name, None)
        steps = self.spec.steps(data.stack, data.cells, **kwargs)
        mask = crit.schedule(n_max)
        errors, changes = np.full(n_max + 1, np.nan), np.full(n_max + 1, np.nan)
        extras = [None] * (n_max + 1)
        bounded = data.max_change is not None
        state = crit.start()
        best, best_n, X_best, stopped = math.inf, 0, None, False
        for n, X in zip(range(1, n_max + 1), steps, strict=False):  # steps never ends
            if not mask[n]:
                continue
            if not np.isfinite(X).all():
                stopped = True
                break
            errors[n], extras[n] = crit.measure(X, state)
            ok = True
            if bounded:
                changes[n] = data.change(X)
                ok = abs(changes[n]) <= data.max_change
            if ok and errors[n] < best:
                best, best_n = errors[n], n
                X_best = None if bounded else X  # each step makes a new array
            if bounded and not ok and abs(changes[n]) > 2 * data.max_change and n > 5:
                stopped = True
                break  # the shape has left the allowed volume band and keeps going
            if best_n and n >= max(EARLY_STOP * best_n, best_n + 10) and errors[n] > best * (1 + crit.margin):
                stopped = True
                break  # well past the minimum
        if X_best is not None:
            changes[best_n] = data.change(X_best)
        return self._finish(errors, changes, extras, n_max, stopped)

    def _finish(self, errors, changes, extras, n_max, stopped):
        ok = np.isfinite(errors) & self.data.feasible(changes)
        if not ok.any():
            return _Run(errors, changes, extras, n_max, stopped, 0, math.inf)
        masked = np.where(ok, errors, np.inf)
        k = int(np.argmin(masked))
        return _Run(errors, changes, extras, n_max, stopped, k, float(masked[k]))

    # --- where a setting lies in the box --------------------------------------------------------------

    def edges(self, p, n):
        """The ends of the box that the setting (p, N = n) lies on: dicts with ``parameter``, ``side``,
        ``value``, ``true_bound``, and (internal) ``axis`` (an index, or 'N')."""
        out = []
        so_far = {}
        for i, a in enumerate(self.axes):
            v = p[a.name]
            lo, (hi, capped) = self.ranges[i][0], self.high(i, so_far)
            so_far[a.name] = v
            span = (math.log(hi / lo) if a.log else hi - lo) if hi > lo else 0.0
            pos = ((math.log(v / lo) if a.log else v - lo) / span) if span > 0 else 0.0
            can_low, can_high = a.low_limit is not None, a.high_limit is not None
            label = _key(a.name)
            if a.kind == "int":
                at_low, at_high = v == math.ceil(lo), v == math.floor(hi)
            else:  # a value outside the box (defaults may be) lies on none of its ends
                at_low, at_high = -EDGE <= pos <= EDGE, 1 - EDGE <= pos <= 1 + EDGE
            if at_low:
                out.append({"parameter": label, "side": "low", "value": v, "true_bound": not can_low, "axis": i})
            if at_high and not (at_low and hi <= lo):
                out.append({"parameter": label, "side": "high", "value": v,
                            "true_bound": capped or not can_high, "axis": i})
        if self.chained and n is not None:
            label = _key(self.n_name)
            if n >= self.n_max:
                out.append({"parameter": label, "side": "high", "value": int(n), "true_bound": False, "axis": "N"})
        return out

    def widen(self, edge):
        """Widen the end of the box that ``edge`` names, within its limit; whether it moved."""
        if edge["axis"] == "N":
            if self.n_max >= self.n_limit:
                return False
            self.n_max = min(self.n_limit, 2 * self.n_max)
            return True
        i = edge["axis"]
        a, (lo, hi) = self.axes[i], self.ranges[i]
        if edge["side"] == "low":
            limit = a.low_limit
            new = max(limit, lo / 4 if a.log else lo - (hi - lo) / 2) if limit is not None else lo
            if a.kind == "int":
                new = int(math.floor(new))
            if not new < lo:
                return False
            self.ranges[i][0] = new
        else:
            limit = a.high_limit
            new = min(limit, hi * 4 if a.log else hi + (hi - lo) / 2) if limit is not None else hi
            if a.kind == "int":
                new = int(math.ceil(new))
            if not new > hi:
                return False
            self.ranges[i][1] = new
        return True

    def range_record(self):
        out = {}
        if self.chained:
            out[_key(self.n_name)] = [1, int(self.n_max)]
        for a, r in zip(self.axes, self.ranges, strict=True):
            out[_key(a.name)] = [r[0], r[1]]
        return out

    def widened_record(self):
        out = {}
        if self.chained and self.n_max != self.first_n_max:
            out[_key(self.n_name)] = [int(self.first_n_max), int(self.n_max)]
        for a, r, r0 in zip(self.axes, self.ranges, self.first_ranges, strict=True):
            label = _key(a.name)
            if r[0] != r0[0]:
                out[label] = [r0[0], r[0]]
            if r[1] != r0[1]:
                out[label] = [r0[1], r[1]]
        return out


class _Budget:
    def __init__(self, total, callback):
        self.total, self.used, self.callback = total, 0, callback

    def spend(self):
        if self.used >= self.total:
            raise _BudgetSpent
        self.used += 1
        if self.callback is not None:
            self.callback(self.used, self.total)


# --- choosing among the evaluations --------------------------------------------------------------------


class _Selection:
    """The settings found, by the figure the tolerance applies to: the metric (with a clean shape) or
    the estimated rms error (without: SURE at the noise level of GCV's optimum)."""

    def __init__(self, problems, tolerance, crit):
        self.problems, self.tolerance, self.crit = problems, tolerance, crit
        self.sigma2 = None
        if crit.name == "gcv":
            best = min(((r.value, pr, r) for pr in problems for r in pr.cache.values() if math.isfinite(r.value)),
                       key=lambda t: t[0], default=None)
            if best is not None:
                _, _, r = best
                self.sigma2 = crit.sigma2(*r.extras[r.best_n])

    def figures(self, run):
        """The figure of every N of a run (NaN where not measured or infeasible)."""
        if self.sigma2 is None:
            vals = run.errors.copy()
        else:
            vals = np.full(len(run.errors), np.nan)
            for n, e in enumerate(run.extras):
                if e is not None:
                    vals[n] = self.crit.estimated_rms(*e, self.sigma2)
        ok = np.isfinite(vals) & self.problems[0].data.feasible(run.changes)
        return np.where(ok, vals, np.nan)

    def entries(self):
        for pr in self.problems:
            for k, r in sorted(pr.cache.items(), key=lambda kv: repr(kv[0])):
                if math.isfinite(r.value):
                    yield pr, k, r, self.figures(r)

    def default_figure(self):
        """The least figure of the filters' defaults (the chosen setting is never worse)."""
        best = math.inf
        for pr in self.problems:
            r = pr.defaults_run()
            if r is None:
                continue
            n = pr.default_n if pr.chained else None
            f = self.figures(r)
            v = f[n] if n is not None and n < len(f) else np.nanmin(f) if np.isfinite(f).any() else math.nan
            if math.isfinite(v):
                best = min(best, float(v))
        return best

    def least(self):
        """(figure, problem, key, N) of the least figure found."""
        best = (math.inf, None, None, None)
        for pr, k, _r, f in self.entries():
            if not np.isfinite(f).any():
                continue
            n = int(np.nanargmin(f))
            if f[n] < best[0]:
                best = (float(f[n]), pr, k, n)
        return best

    def pick(self):
        """(figure, problem, key, N) of the cheapest setting within the tolerance of the least figure
        (and no worse than the defaults'); cost ties go to the lower figure."""
        least = self.least()
        if least[1] is None:
            return least
        threshold = least[0] * (1 + self.tolerance / 100.0)
        threshold = min(threshold, max(self.default_figure(), least[0]))
        best, best_rank = least, None
        for pr, k, r, f in self.entries():
            ok = np.flatnonzero(np.nan_to_num(f, nan=np.inf) <= threshold)
            if not len(ok):
                continue
            n = int(ok[0]) if pr.chained else int(np.nanargmin(f))
            p = pr.params_of[k]
            rank = (pr.spec.run_cost(pr.params(p, pr.n_of(p, r, n if pr.chained else None))), float(f[n]))
            if best_rank is None or rank < best_rank:
                best, best_rank = (float(f[n]), pr, k, n), rank
        return best


# --- the search ----------------------------------------------------------------------------------------


def _axis(count):
    return np.array([0.5]) if count == 1 else np.linspace(0.0, 1.0, count)


def _grid(dims, count, rng):
    """About ``count`` points on the unit box and the spacing along each axis: a lattice that includes
    the box's faces (where optima of smoothing filters often sit: the bilaplacian k_PB = 0, the largest
    stable lambda) up to two axes, a Latin hypercube beyond."""
    if dims == 0:
        return [()], np.zeros(0)
    if dims == 1:
        xs = _axis(max(1, count))
        return [(x,) for x in xs], np.array([1.0 / max(1, len(xs) - 1)])
    if dims == 2:
        a = max(1, int(round(math.sqrt(count * 1.5))))  # more of the first axis (lambda) than the second
        b = max(1, count // a)
        points = [(x, y) for x in _axis(a) for y in _axis(b)]
        return points, np.array([1.0 / max(1, a - 1), 1.0 / max(1, b - 1)])
    from scipy.stats import qmc

    count = max(2, count)
    points = [(0.5,) * dims] + [tuple(x) for x in qmc.LatinHypercube(d=dims, seed=rng).random(count - 1)]
    return points, np.full(dims, 1.0 / count ** (1.0 / dims))


def _distinct(point, chosen, radius):
    return all(np.linalg.norm(np.subtract(point, c)) >= radius for c in chosen)


def _refine(problem, start, step):
    """Bounded local refinement from ``start`` (unit coordinates) within the problem's share; ``step``
    (per axis) sizes the initial simplex or the bracket."""
    from scipy.optimize import minimize, minimize_scalar

    dims = problem.dims
    if problem.left <= 0 or dims == 0:
        return
    if dims == 1:
        x0 = start[0]
        lo, hi = max(0.0, x0 - step[0]), min(1.0, x0 + step[0])
        if hi > lo:
            minimize_scalar(lambda x: problem.value((x,)), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-5, "maxiter": max(1, problem.left)})
        return
    x0 = np.array(start, dtype=float)
    simplex = [x0]
    for i in range(dims):
        e = np.zeros(dims)
        e[i] = step[i] if x0[i] + step[i] <= 1.0 else -step[i]  # keep the simplex inside the box
        simplex.append(x0 + e)
    f0 = abs(problem.value(tuple(x0)))
    minimize(lambda x: problem.value(tuple(x)), x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * dims,
             options={"initial_simplex": np.array(simplex), "xatol": 1e-4,
                      "fatol": 1e-7 * (f0 if math.isfinite(f0) and f0 > 0 else 1.0),
                      "maxfev": max(1, problem.left)})


def _best_u(problem):
    k, r = min(problem.cache.items(), key=lambda kv: (kv[1].value, kv[0]))
    return problem.from_params(problem.params_of[k])


def _explore(problem, rng):
    """The defaults, the grid, then refinement from the best distinct grid points and random ones."""
    if problem.default_problem is not None:
        problem.run_defaults()
    count = max(1, min(problem.left, int(round(GRID_SHARE * problem.share))))
    grid, spacing = _grid(problem.dims, count, rng)
    for u in grid:
        problem.value(u)
    if problem.dims == 0:
        return
    step = np.minimum(spacing / 2, 0.5)
    ranked = sorted((problem.value(u), u) for u in grid)
    starts = []
    for _, u in ranked:  # the best grid points of distinct basins, then seeded random points
        if _distinct(np.divide(u, np.maximum(spacing, 1e-9)), [np.divide(s, np.maximum(spacing, 1e-9))
                                                                for s in starts], 1.5):
            starts.append(u)
    if problem.default_key is not None and math.isfinite(problem.cache[problem.default_key].value):
        starts.insert(0, problem.from_params(problem.params_of[problem.default_key]))
        starts.sort(key=problem.value)
    starts = starts[:3] + [tuple(rng.uniform(0, 1, problem.dims)) for _ in range(2)]
    for u in starts:
        _refine(problem, u, step)
        if problem.left <= 0:
            break


def _widen_and_polish(problem, selection_of, rng):
    """Widen the ends the chosen setting lies on, search there, then polish the best point."""
    for _ in range(WIDEN_ROUNDS):
        _, pr, k, n = selection_of([problem]).pick()
        if pr is None:
            break
        p = problem.params_of[k]
        moved = [e for e in problem.edges(p, problem.n_of(p, problem.cache[k], n)) if not e["true_bound"]
                 and problem.widen(e)]
        if not moved:
            break
        problem.run({a.name: p[a.name] for a in problem.axes})  # the chained run again, to the new N
        u = np.array(problem.from_params(p))
        if problem.dims:
            for e in moved:  # the point just beyond the old end, then a local search around both
                if e["axis"] != "N":
                    u[e["axis"]] = 0.0 if e["side"] == "low" else 1.0
            problem.value(tuple(u))
            _refine(problem, tuple(u), np.full(problem.dims, 0.25))
    if problem.dims and problem.left > 0:
        _refine(problem, _best_u(problem), np.full(problem.dims, 0.05))


def _search(problem, seed, selection_of):
    rng = np.random.default_rng(seed)
    share = problem.share
    try:
        problem.share = max(1, int(round(share * (1 - RESERVE)))) if share > 3 else share
        try:
            _explore(problem, rng)
        except _ShareSpent:
            pass
        problem.share = share
        _widen_and_polish(problem, selection_of, rng)
    except _ShareSpent:
        pass
    finally:
        problem.share = share


def _problems(spec_list, fixed_of, data, budget, n_max_given):
    """The problems of a search: one per filter and choice value, with their budget shares."""
    import itertools

    out = []
    for spec in spec_list:
        fixed = fixed_of(spec)
        choice_axes = [a for a in spec.search_axes(fixed) if a.kind == "choice"]
        combos = list(itertools.product(*[a.choices for a in choice_axes])) or [()]
        resolved = spec.check(fixed)
        n_max = n_max_given if n_max_given is not None else spec.iteration_limit(fixed)
        n_limit = n_max if n_max_given is not None else min(WIDEN_ITERATIONS * n_max, _max_iterations())
        default_combo = tuple(resolved.get(a.name) for a in choice_axes)
        if default_combo not in combos:  # derived from the shape at run time: the first stands in
            default_combo = combos[0]
        for combo in combos:
            f = {**fixed, **{a.name: v for a, v in zip(choice_axes, combo, strict=True)}}
            pr = _Problem(spec, f, data, budget, n_max, n_limit, None)
            if pr.n_name is not None and resolved.get(pr.n_name) is not None:
                pr.default_n = min(int(resolved[pr.n_name]), n_max)
            if combo == default_combo:
                p = {a.name: resolved.get(a.name) for a in pr.axes if a.name != pr.n_name}
                if not pr.chained and pr.n_name is not None:
                    p[pr.n_name] = pr.default_n
                pr.default_problem = p if all(v is not None for v in p.values()) else {}
            out.append(pr)
    weights = [pr.dims + 1 for pr in out]
    total = sum(weights)
    left = budget.total
    for i, (pr, w) in enumerate(zip(out, weights, strict=True)):
        pr.share = left if i == len(out) - 1 else max(1, int(round(budget.total * w / total)))
        left = max(0, left - pr.share)
    return out


def _warm_up(data, budget, n_max):
    """Load the compiled kernels when the whole search repays them (each run alone may not: the back
    end is chosen per run, for its own passes)."""
    from smoothcli.kernels import backend, warm_up

    if backend(len(data.Y), int(budget) * 2 * int(n_max), data.stack.shape[1]) == "numba":
        warm_up()


def _max_iterations():
    from smoothcli.filters.registry import MAX_ITERATIONS

    return MAX_ITERATIONS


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
    data = _Data(V_noisy, c, crit, max_volume_change)
    _warm_up(data, budget, max_iterations or max(s.iteration_limit(fixed_of(s)) for s in spec_list))
    bud = _Budget(int(budget), callback)
    problems = _problems(spec_list, fixed_of, data, bud, max_iterations)

    def selection_of(prs):
        return _Selection(prs, float(tolerance), crit)

    for i, pr in enumerate(problems):
        try:
            _search(pr, seed + i, selection_of)
        except _BudgetSpent:
            break
    if bud.used < bud.total:  # what a filter left: to the one that leads
        _, lead, _, _ = selection_of(problems).pick()
        if lead is not None and lead.dims:
            lead.share = lead.used + (bud.total - bud.used)
            try:
                _refine(lead, _best_u(lead), np.full(lead.dims, 0.05))
            except (_ShareSpent, _BudgetSpent):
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
    pick_pr, pick_p, pick_n, _ = pick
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
    edges = pick_pr.edges(pick_p, pick_n) if all(a.name in pick_p for a in pick_pr.axes) else []
    for e in edges:
        e.pop("axis")
    widened = pick_pr.widened_record()
    if widened:
        notes.append("widened the search: " + "; ".join(f"{k2} {a:g} -> {b:g}" for k2, (a, b) in widened.items()))
    for e in edges:
        if e["true_bound"]:
            notes.append(f"{e['parameter']} = {e['value']:g} is a bound of the filter itself (its valid "
                         "range or stability), not of the search")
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
    data = _Data(V_noisy, c, criterion(metric, V_clean, V_noisy, c), None)
    fixed = {k: v for k, v in {"weights": weights, "boundary": boundary}.items()
             if k in spec.defaults() and v is not None}
    n_max = max_iterations or spec.iteration_limit(fixed)
    problem = _Problem(spec, fixed, data, _Budget(budget, None), n_max, n_max, None)
    problem.share = budget
    best = (math.inf, None)
    for u in _grid(problem.dims, budget, np.random.default_rng(0))[0][:budget]:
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
    values = {q.name: params.get(_key(q.name)) for q in spec.parameters if _key(q.name) in params}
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
