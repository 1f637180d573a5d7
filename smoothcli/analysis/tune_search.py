"""How :func:`smoothcli.analysis.tune.tune` searches (see that module for what it searches and why).

A :class:`Problem` is one filter with its fixed options and one value of each choice axis: the box of
its search axes (widened where needed), the runs of the filter it has made (cached by parameter
values), and its share of the :class:`Budget`. :class:`Selection` chooses among the runs (the least
figure, and the cheapest within the tolerance of it); :func:`search` drives one problem: the
defaults, a grid, Nelder-Mead refinement and restarts, widening, a polish.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smoothcli.errors import ParameterError

WIDEN_ITERATIONS = 8  # N may be widened to this many times the family's max_iterations
WIDEN_ROUNDS = 4
SWEEP_STEP = 1.1  # a filter without chained iterations (windowed sinc) measures N 10% apart ...
EARLY_STOP = 1.5  # a chained run stops past this many times its best N (and 10 more) ...
EDGE = 1e-3  # a value within this fraction of its axis' span from an end lies on that end
GRID_SHARE = 0.4  # of each filter's evaluations, for the grid
LEAD_SHARE = 0.25  # of a search over several filters, kept for the one that leads after all were searched
RESERVE = 0.15  # ... and kept back from the first refinement for widening and polishing


class BudgetSpent(Exception):
    """The budget of the whole search is spent."""


class ShareSpent(Exception):
    """One filter's share of the budget is spent."""


def record_key(name):
    """The record's key of a library keyword (``lambda_`` -> ``lambda``)."""
    return name.rstrip("_")


def _round_key(values):
    return tuple(v if isinstance(v, (int, np.integer)) else float(f"{v:.12g}") for v in values)


@dataclass
class Run:
    """One evaluation: the criterion after N iterations at index N (NaN where not measured)."""

    errors: np.ndarray
    changes: np.ndarray
    extras: list  # per N, what the criterion keeps (GCV: residual and trace), or None
    n_max: int  # the largest N it could reach
    stopped: bool  # it stopped past its minimum (a larger n_max would not change it)
    best_n: int
    value: float


class Data:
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


class Problem:
    """One filter with its fixed options (and one value of each choice axis): the box searched, its
    evaluations (cached by parameter values) and its share of the budget."""

    def __init__(self, spec, fixed, data, budget, n_max, n_limit):
        self.spec, self.fixed, self.data, self.budget = spec, dict(fixed), data, budget
        self.default_problem = None  # the defaults' searched values ({}: resolved by the filter), if here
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
        self.axes_searched_at = self.n_max  # the N range the other axes were last searched widely for
        self.n_limit = n_limit
        self.cache: dict = {}
        self.params_of: dict = {}  # key -> searched parameters (with the values they derive)
        self.default_key, self.default_n, self.default_run = None, None, None
        self.share, self.used = 0, 0
        self._W, self._W_built = None, False
        self.takes_operator = spec.operator is not None

    @property
    def label(self):
        choice = [f"{record_key(k)}={v}" for k, v in self.fixed.items()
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
            out[record_key(self.n_name)] = int(full[self.n_name])
        for q in self.spec.parameters:
            if q.name == self.n_name:
                continue
            v = full.get(q.name)
            if q.kind == "pins" and v is not None:
                v = [int(i) for i in np.asarray(v).ravel()]
            out[record_key(q.name)] = v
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
            raise ShareSpent
        if self.budget.used >= self.budget.total:
            raise BudgetSpent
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

    def run(self, p) -> Run:
        """The evaluation at searched parameters p (cached)."""
        r = self.lookup(p)
        if r is not None:
            return r
        k = self.key(p)
        try:
            full = self.derive(p)
        except ParameterError:  # outside what the filter accepts (a rounding at a cap): infeasible
            r = Run(np.full(2, np.nan), np.full(2, np.nan), [None, None], 1, True, 0, math.inf)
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
        errors, changes = np.full(n_max + 1, np.nan), np.full(n_max + 1, np.nan)
        extras = [None] * (n_max + 1)
        bounded = data.max_change is not None
        state = crit.start()
        best, best_n, X_best, stopped = math.inf, 0, None, False
        for n, X in self.iterates(kwargs):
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

    def iterates(self, kwargs):
        """``(N, result)`` for each N measured up to ``n_max``, in increasing order, from one run: the
        criterion's schedule of a chain (``steps``: N + 1 continues N), or every N up to
        :data:`~smoothcli.analysis.tune_criteria.DENSE_UNTIL` then every :data:`SWEEP_STEP` of N for a
        filter whose result for N is not a step towards N + 1 (``sweep``: each N costs its own sums)."""
        from smoothcli.analysis.tune_criteria import sparse_schedule

        data = self.data
        if self.spec.steps is not None:
            mask = data.criterion.schedule(self.n_max)
            steps = self.spec.steps(data.stack, data.cells, **kwargs)
            for n, X in zip(range(1, self.n_max + 1), steps, strict=False):  # steps never ends
                if mask[n]:
                    yield n, X
            return
        wanted = np.flatnonzero(sparse_schedule(self.n_max, SWEEP_STEP)).tolist()
        yield from self.spec.sweep(data.stack, data.cells, wanted, **kwargs)

    def _finish(self, errors, changes, extras, n_max, stopped):
        ok = np.isfinite(errors) & self.data.feasible(changes)
        if not ok.any():
            return Run(errors, changes, extras, n_max, stopped, 0, math.inf)
        masked = np.where(ok, errors, np.inf)
        k = int(np.argmin(masked))
        return Run(errors, changes, extras, n_max, stopped, k, float(masked[k]))

    # --- where a setting lies in the box --------------------------------------------------------------

    def edges(self, p, n, least_n=None):
        """The ends of the box that the setting (p, N = n) lies on: dicts with ``parameter``, ``side``,
        ``value``, ``true_bound``, and (internal) ``axis`` (an index, or 'N').

        A chained N (``least_n``: the N of least figure at p, default n) is at its high end when the
        least figure is at the largest N searched and n, the cheapest within the tolerance, is more
        than half of it: the last doubling of N (a widening step) still gained more than the tolerance."""
        out = []
        so_far = {}
        for i, a in enumerate(self.axes):
            v = p[a.name]
            lo, (hi, capped) = self.ranges[i][0], self.high(i, so_far)
            so_far[a.name] = v
            span = (math.log(hi / lo) if a.log else hi - lo) if hi > lo else 0.0
            pos = ((math.log(v / lo) if a.log else v - lo) / span) if span > 0 else 0.0
            can_low, can_high = a.low_limit is not None, a.high_limit is not None
            label = record_key(a.name)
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
            label = record_key(self.n_name)
            least = n if least_n is None else least_n
            if least >= self.n_max and 2 * n > self.n_max:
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
            out[record_key(self.n_name)] = [1, int(self.n_max)]
        for a, r in zip(self.axes, self.ranges, strict=True):
            out[record_key(a.name)] = [r[0], r[1]]
        return out

    def widened_record(self):
        out = {}
        if self.chained and self.n_max != self.first_n_max:
            out[record_key(self.n_name)] = [int(self.first_n_max), int(self.n_max)]
        for a, r, r0 in zip(self.axes, self.ranges, self.first_ranges, strict=True):
            label = record_key(a.name)
            if r[0] != r0[0]:
                out[label] = [r0[0], r[0]]
            if r[1] != r0[1]:
                out[label] = [r0[1], r[1]]
        return out


class Budget:
    def __init__(self, total, callback):
        self.total, self.used, self.callback = total, 0, callback

    def spend(self):
        if self.used >= self.total:
            raise BudgetSpent
        self.used += 1
        if self.callback is not None:
            self.callback(self.used, self.total)


# --- choosing among the evaluations --------------------------------------------------------------------


class Selection:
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

    def least_n(self, run):
        """The N of a run's least figure (None when it has none)."""
        f = self.figures(run)
        return int(np.nanargmin(f)) if np.isfinite(f).any() else None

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


def grid(dims, count, rng):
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


def refine(problem, start, step):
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
                            options={"xatol": 2e-3, "maxiter": max(1, problem.left)})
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


def best_point(problem):
    k, r = min(problem.cache.items(), key=lambda kv: (kv[1].value, kv[0]))
    return problem.from_params(problem.params_of[k])


def _explore(problem, rng):
    """The defaults, the grid, then refinement from the best distinct grid points and random ones."""
    if problem.default_problem is not None:
        problem.run_defaults()
    count = max(1, min(problem.left, int(round(GRID_SHARE * problem.share))))
    points, spacing = grid(problem.dims, count, rng)
    for u in points:
        problem.value(u)
    if problem.dims == 0:
        return
    step = np.minimum(spacing / 2, 0.5)
    ranked = sorted((problem.value(u), u) for u in points)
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
        refine(problem, u, step)
        if problem.left <= 0:
            break


def widen_and_polish(problem, selection_of):
    """Widen the ends the chosen setting lies on, search there, then polish the best point. A chained
    N widened costs one run (N is exact for each setting): the axes are searched again once N is no
    longer at its edge, rather than after each doubling (and in a later call, the leading filter's,
    when the widening used up an earlier share: a windowed sinc's best pass band falls as N grows)."""
    for _ in range(WIDEN_ROUNDS):
        sel = selection_of([problem])
        _, pr, k, n = sel.pick()
        if pr is None:
            break
        p, r = problem.params_of[k], problem.cache[k]
        moved = [e for e in problem.edges(p, problem.n_of(p, r, n), sel.least_n(r)) if not e["true_bound"]
                 and problem.widen(e)]
        if not moved:
            if problem.dims and problem.chained and problem.n_max > problem.axes_searched_at and problem.left > 0:
                # the other axes' optimum moves with N: searched again (noted once done: a search the
                # share cut short is made again in the next call), and it may lie on an edge again
                refine(problem, best_point(problem), np.full(problem.dims, 0.25))
                problem.axes_searched_at = problem.n_max
                continue
            break
        problem.run({a.name: p[a.name] for a in problem.axes})  # the chained run again, to the new N
        axes = [e for e in moved if e["axis"] != "N"]
        if problem.dims and axes:
            u = np.array(problem.from_params(p))
            for e in axes:  # the point just beyond the old end, then a local search around both
                u[e["axis"]] = 0.0 if e["side"] == "low" else 1.0
            problem.value(tuple(u))
            refine(problem, tuple(u), np.full(problem.dims, 0.25))
    if problem.dims and problem.left > 0:
        refine(problem, best_point(problem), np.full(problem.dims, 0.05))


def search(problem, seed, selection_of):
    rng = np.random.default_rng(seed)
    share = problem.share
    try:
        problem.share = max(1, int(round(share * (1 - RESERVE)))) if share > 3 else share
        try:
            _explore(problem, rng)
        except ShareSpent:
            pass
        problem.share = share
        widen_and_polish(problem, selection_of)
    except ShareSpent:
        pass
    finally:
        problem.share = share


def make_problems(spec_list, fixed_of, data, budget, n_max_given):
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
            pr = Problem(spec, f, data, budget, n_max, n_limit)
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
    shared = budget.total if len(out) == 1 else max(len(out), int(round(budget.total * (1 - LEAD_SHARE))))
    left = min(shared, budget.total)
    for i, (pr, w) in enumerate(zip(out, weights, strict=True)):
        pr.share = left if i == len(out) - 1 else max(1, int(round(shared * w / total)))
        left = max(0, left - pr.share)
    return out


def _max_iterations():
    from smoothcli.filters.registry import MAX_ITERATIONS

    return MAX_ITERATIONS
