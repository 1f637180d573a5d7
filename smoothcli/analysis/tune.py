"""Parameter search: the lambda, mu (pass band) and N that bring a noisy shape closest to a clean one.

:func:`tune` searches a filter's parameters within its constraints (lambda > 0, mu <= -lambda, a
stable pair) for the least error against the clean shape, or, without a clean shape, for the most
smoothing whose volume change stays within a bound. It spends at most ``budget`` evaluations:

1. the filter's default parameters (so the result is never worse than the defaults);
2. a coarse grid over the continuous parameters (lambda log-spaced, the pass band linear);
3. bounded local refinement from the best grid points (``scipy.optimize.minimize``, Nelder-Mead with
   bounds, for Taubin's (lambda, pass band); bounded Brent ``minimize_scalar`` for lambda alone), then
   restarts from the next-best distinct grid points and from seeded random points while budget is left.

One evaluation is one run of the filter with a given (lambda, mu) for ``max_iterations`` iterations,
measuring the error after every iteration: since iteration ``N + 1`` continues from iteration ``N``,
one run gives the error of every N from 1 to ``max_iterations`` at once, and N (an integer) is
optimised exactly within each run. A run stops early once its error has clearly passed its minimum
(above 1.5 times the minimum, at more than 1.5 times its N). For implicit cotangent smoothing, whose
iterations do not chain that way through the public API, an evaluation is one engine call for one
(time step, N), and N is searched over a log-spaced grid and then by neighbours.

Error metrics (``metric=``), with the definitions of :mod:`smoothcli.analysis.metrics`: ``rms`` (root mean
square distance between corresponding vertices), ``ev`` (Sun et al.'s area-weighted vertex-to-surface
error over the bounding-box diagonal; read at 40 log-spaced N per run, as it needs distance queries)
and ``normal-error`` (mean angle between corresponding face normals, degrees).

Volume change, in percent of the input's: of the enclosed volume for closed 3D surfaces, of the
enclosed area for closed 2D curves, and of the mean distance of the vertices to their centroid
(``radius_ratio``'s figure) for open surfaces and curves, whose area and length smoothing reduces
by removing the noise itself.

Self-supervised mode (``V_clean=None``): the criterion is the roughness of the result
(:func:`smoothcli.analysis.metrics.roughness`: mean length of the uniform Laplacian vector over the mean edge
length), minimised subject to ``|volume change| <= max_volume_change`` (default 0.5 percent): the
largest smoothing that does not shrink (or inflate) the shape by more than that.

The reported error of the best parameters is recomputed by calling the engine filter itself
(:func:`smoothcli.filters.taubin` and friends), so it is exactly what ``smoothcli taubin`` with those
parameters produces.
"""
from __future__ import annotations

import math
import shlex
from dataclasses import asdict, dataclass, field

import numpy as np

from smoothcli.errors import ParameterError

FILTERS = ("taubin", "laplacian", "cotangent")
METRICS = ("rms", "ev", "normal-error")
LAMBDA_MIN = 0.05
LAMBDA_MAX_TAUBIN = 0.7071  # just below 1/sqrt(2), the largest lambda with a stable mu <= -lambda
LAMBDA_MAX_LAPLACIAN = 1.0  # |1 - 2 lambda| <= 1
PASS_BAND_MAX = 0.5
TIME_STEP = (0.01, 10.0)
MAX_ITERATIONS = 300
MAX_ITERATIONS_IMPLICIT = 50
DEFAULT_MAX_VOLUME_CHANGE = 0.5
EV_CHECKPOINTS = 40
EARLY_STOP = 1.5
DEFAULTS = {
    "taubin": {"lambda": 0.5, "pass_band": 0.1, "iterations": 10},
    "laplacian": {"lambda": 0.5, "iterations": 10},
    "cotangent": {"lambda": 0.5, "iterations": 10},
    "implicit": {"time_step": 1.0, "iterations": 10},
}


class _BudgetSpent(Exception):
    pass


@dataclass
class TuneResult:
    """What :func:`tune` found.

    Attributes
    ----------
    params : dict
        ``filter``, ``iterations``, ``lambda``, ``mu``, ``pass_band``, ``weights``, ``boundary`` (and
        ``implicit``, ``time_step`` for cotangent; ``pinned`` when given).
    error : float
        The criterion at ``params`` (the metric, or the roughness in self-supervised mode), from the
        engine filter.
    volume_change : float or None
        Percent change of the shape's size (see the module notes) from the noisy input.
    metric : str
        'rms', 'ev', 'normal-error', or 'roughness' (self-supervised).
    evaluations, budget : int
    default_params, default_error, default_volume_change
        The filter's default parameters and their figures, for comparison.
    runner_ups : list of dict
        A few distinct next-best settings: ``params``, ``error``, ``volume_change``.
    notes : list of str
        E.g. that the best N is the largest searched.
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

    def as_dict(self) -> dict:
        return asdict(self)


# --- what an evaluation measures -------------------------------------------------------------------


def _size_function(V0, cells):
    """(name, f) with f(X) the size whose relative change is reported as the volume change."""
    from smoothcli.analysis import metrics

    if metrics.volume(V0, cells) is not None:
        t = cells.triangles()
        i, j, k = (np.ascontiguousarray(t[:, m]) for m in range(3))

        def volume(X):
            # metrics.volume's definition (|signed volume| about the centroid), without re-deriving
            # the triangles and closedness at every iteration
            P = X - X.mean(axis=0)
            x, y, z = (np.ascontiguousarray(P[:, m]) for m in range(3))
            det = (x[i] * (y[j] * z[k] - z[j] * y[k]) + y[i] * (z[j] * x[k] - x[j] * z[k])
                   + z[i] * (x[j] * y[k] - y[j] * x[k]))
            return abs(float(det.sum()) / 6.0)

        return "volume", volume
    if not cells.has_faces and cells.has_segments and metrics.enclosed_area(V0, cells.segments) is not None:
        return "enclosed area", lambda X: metrics.enclosed_area(X, cells.segments)
    return "mean radius", metrics.mean_radius


def _error_function(metric, V_clean, cells):
    """``(fast, exact, every)``: the error against the clean vertices as computed during the search
    (reference-side work done once), as :mod:`smoothcli.analysis.metrics` defines it (for the reported figures),
    and whether it is cheap enough to measure after every iteration. Both return None where the
    metric does not apply."""
    from smoothcli.analysis import metrics

    if metric == "rms":
        C = V_clean

        def rms(X):
            D = X - C
            return float(np.sqrt(np.einsum("ij,ij->i", D, D).mean()))

        return rms, (lambda X: metrics.displacements(C, X)["rms_displacement"]), True
    if not cells.has_faces:
        raise ParameterError(f"metric {metric!r} needs faces; use 'rms' for curves")
    if metric == "normal-error":
        from smoothcli.mesh.geometry import face_area_vectors

        if V_clean.shape[1] not in (2, 3):
            raise ParameterError("metric 'normal-error' needs 2D or 3D vertices")
        faces = cells.polygons[0] if len(cells.polygons) == 1 else [f for p in cells.polygons for f in p]

        def area_vectors(X):
            # metrics.normal_error_deg's area vectors, one arity group at a time (the same for both shapes)
            return face_area_vectors(X, cells)

        ref = area_vectors(V_clean)
        ref_ok = np.any(ref != 0, axis=1)

        def normal_error(X):
            # metrics.normal_error_deg with the reference's area vectors computed once
            m = area_vectors(X)
            ok = ref_ok & np.any(m != 0, axis=1)
            if not ok.any():
                return None
            n, m = ref[ok], m[ok]
            angle = np.arctan2(np.linalg.norm(np.cross(n, m), axis=1), np.einsum("ij,ij->i", n, m))
            return float(np.degrees(angle.mean()))

        return normal_error, (lambda X: metrics.normal_error_deg(V_clean, faces, X)), True
    index = metrics.ShapeIndex(V_clean, cells)

    def ev(X):
        return metrics.ev(V_clean, cells, X, index=index)

    return ev, ev, False


def _roughness_function(cells):
    """f(X) = :func:`smoothcli.analysis.metrics.roughness` (inf where it is None), with the adjacency built once."""
    e = cells.edges()
    if not len(e):
        return lambda X: math.inf
    A = cells.adjacency()
    deg = np.asarray(A.sum(axis=1)).ravel()
    keep = deg >= 2
    if not keep.any():
        return lambda X: math.inf
    d = deg[keep, None]

    def roughness(X):
        h = float(np.linalg.norm(X[e[:, 1]] - X[e[:, 0]], axis=1).mean())
        if h == 0:
            return math.inf
        lap = (A @ X)[keep] / d - X[keep]
        return float(np.linalg.norm(lap, axis=1).mean() / h)

    return roughness


def _checkpoints(n_max, every, also=()):
    """Which N a run measures: every one, or EV_CHECKPOINTS log-spaced ones plus ``also``."""
    if every:
        return np.ones(n_max + 1, dtype=bool)
    mask = np.zeros(n_max + 1, dtype=bool)
    mask[np.unique(np.round(np.geomspace(1, n_max, EV_CHECKPOINTS)).astype(int))] = True
    mask[[n for n in also if 1 <= n <= n_max]] = True
    return mask


@dataclass
class _Run:
    errors: np.ndarray  # criterion after N iterations, index N (NaN where not measured)
    changes: np.ndarray  # volume change percent after N iterations
    best_n: int
    value: float


class _Problem:
    """The filter, its parameter box in unit coordinates, and how to evaluate a point."""

    def __init__(self, V_noisy, cells, filt, implicit, weights, boundary, pinned, sigma, criterion,
                 size_fn, max_volume_change, n_max, every):
        self.V, self.cells, self.filter, self.implicit = V_noisy, cells, filt, implicit
        self.weights, self.boundary, self.pinned, self.sigma = weights, boundary, pinned, sigma
        self.criterion, self.size_fn, self.max_change = criterion, size_fn, max_volume_change
        self.n_max = n_max
        self.size0 = size_fn(V_noisy)
        self.measure_at = _checkpoints(n_max, every, [DEFAULTS["taubin"]["iterations"]])
        self._W = None
        self.exact = {}  # unit coordinates -> parameters given exactly (the defaults)
        self.dims = 2 if filt == "taubin" else 1

    # unit box <-> parameters
    def lam(self, u):
        hi = LAMBDA_MAX_TAUBIN if self.filter == "taubin" else LAMBDA_MAX_LAPLACIAN
        return float(LAMBDA_MIN * (hi / LAMBDA_MIN) ** float(np.clip(u, 0.0, 1.0)))

    @staticmethod
    def pass_band_cap(lam):
        """The largest pass band searched at this lambda: PASS_BAND_MAX, or less where a larger one would
        be unstable ((1 - 2 lambda)(1 - 2 mu) >= -1 gives k_PB <= 1/lambda - (2 lambda - 1)/(1 - lambda))."""
        cap = PASS_BAND_MAX
        if lam > 0.5:
            cap = min(cap, (1.0 / lam - (2 * lam - 1) / (1 - lam)) * (1 - 1e-9))
        return max(cap, 0.0)

    def to_params(self, u):
        """Unit coordinates -> (lambda, mu, pass_band) or (time_step,)."""
        exact = self.exact.get(tuple(float(x) for x in np.atleast_1d(u)))
        if exact is not None:  # the defaults, not their image through the log scale
            return dict(exact)
        if self.implicit:
            lo, hi = TIME_STEP
            return {"time_step": float(lo * (hi / lo) ** float(np.clip(u[0], 0.0, 1.0)))}
        lam = self.lam(u[0])
        if self.filter != "taubin":
            return {"lambda": lam}
        from smoothcli.filters import design_mu

        kpb = float(np.clip(u[1], 0.0, 1.0)) * self.pass_band_cap(lam)
        return {"lambda": lam, "pass_band": kpb, "mu": float(design_mu(lam, kpb))}

    def from_params(self, p):
        if self.implicit:
            lo, hi = TIME_STEP
            return (math.log(p["time_step"] / lo) / math.log(hi / lo),)
        hi = LAMBDA_MAX_TAUBIN if self.filter == "taubin" else LAMBDA_MAX_LAPLACIAN
        u0 = math.log(p["lambda"] / LAMBDA_MIN) / math.log(hi / LAMBDA_MIN)
        if self.filter != "taubin":
            return (u0,)
        return (u0, p["pass_band"] / self.pass_band_cap(p["lambda"]))

    # evaluation
    def operator(self):
        if self._W is None:
            from smoothcli.operators import smoothing_operator

            w = "cotangent" if self.filter == "cotangent" else self.weights
            self._W = smoothing_operator(self.V, self.cells, w, self.boundary, self.pinned, self.sigma)
        return self._W

    def change(self, X):
        s = self.size_fn(X)
        if s is None or not self.size0:
            return float("nan")
        return 100.0 * (s - self.size0) / self.size0

    def feasible(self, changes):
        if self.max_change is None:
            return np.ones(len(changes), dtype=bool)
        return np.abs(changes) <= self.max_change

    def trajectory(self, p):
        """Run the passes for lambda (and mu), measuring after each iteration.

        Without a volume bound the volume change is only needed at the best N, so it is measured
        there (on a copy of that iterate) rather than at every iteration."""
        from smoothcli.backend import apply_passes

        W = self.operator()
        coeffs = [p["lambda"]] if "mu" not in p else [p["lambda"], p["mu"]]
        errors = np.full(self.n_max + 1, np.nan)
        changes = np.full(self.n_max + 1, np.nan)
        bounded = self.max_change is not None
        X, X_best = self.V, None
        best, best_n = math.inf, 0
        for n in range(1, self.n_max + 1):
            X = apply_passes(W, X, coeffs)  # the engine's own passes, one iteration at a time
            if not self.measure_at[n]:
                continue
            if not np.isfinite(X).all():
                break
            errors[n] = self.criterion(X)
            ok = True
            if bounded:
                changes[n] = self.change(X)
                ok = abs(changes[n]) <= self.max_change
            if ok and errors[n] < best:
                best, best_n = errors[n], n
                if not bounded:
                    X_best = X  # each pass makes a new array, so this iterate stays as it is
            if bounded and not ok and abs(changes[n]) > 2 * self.max_change and n > 5:
                break  # the shape has left the allowed volume band and keeps going
            if best_n and n >= 10 and n > EARLY_STOP * best_n and errors[n] > EARLY_STOP * best:
                break  # well past the minimum
        if X_best is not None:
            changes[best_n] = self.change(X_best)
        return errors, changes

    def evaluate(self, u, n=None):
        p = self.to_params(u)
        if self.implicit:
            X = self.engine(p, n)
            errors = np.full(n + 1, np.nan)
            changes = np.full(n + 1, np.nan)
            errors[n], changes[n] = self.criterion(X), self.change(X)
        else:
            errors, changes = self.trajectory(p)
        ok = np.isfinite(errors) & self.feasible(changes)
        if not ok.any():
            return _Run(errors, changes, 0, math.inf)
        masked = np.where(ok, errors, np.inf)
        k = int(np.argmin(masked))
        return _Run(errors, changes, k, float(masked[k]))

    def engine(self, p, n):
        """The engine filter at parameters p with n iterations (the exact result the CLI writes)."""
        from smoothcli import filters

        common = {"boundary": self.boundary, "pinned": self.pinned}
        if self.filter == "taubin":
            return filters.taubin(self.V, self.cells, iterations=n, lambda_=p["lambda"], mu=p["mu"],
                                  weights=self.weights, sigma=self.sigma, **common)
        if self.filter == "laplacian":
            return filters.laplacian(self.V, self.cells, iterations=n, lambda_=p["lambda"],
                                     weights=self.weights, sigma=self.sigma, **common)
        if self.implicit:
            return filters.cotangent(self.V, self.cells, iterations=n, implicit=True,
                                     time_step=p["time_step"], **common)
        return filters.cotangent(self.V, self.cells, iterations=n, lambda_=p["lambda"], **common)

    def params(self, p, n):
        out = {"filter": self.filter, "iterations": int(n), "lambda": p.get("lambda"), "mu": p.get("mu"),
               "pass_band": p.get("pass_band"),
               "weights": "cotangent" if self.filter == "cotangent" else self.weights,
               "boundary": self.boundary}
        if self.filter == "cotangent":
            out["implicit"] = self.implicit
            out["time_step"] = p.get("time_step")
        if self.pinned is not None:
            out["pinned"] = [int(i) for i in np.asarray(self.pinned).ravel()]
        return out


class _Search:
    """Cached, budgeted objective over unit coordinates (plus N for the implicit filter)."""

    def __init__(self, problem, budget, callback):
        self.problem, self.budget, self.callback = problem, budget, callback
        self.cache: dict = {}
        self.evaluations = 0

    def key(self, u, n=None):
        u = tuple(float(round(min(max(x, 0.0), 1.0), 12)) for x in np.atleast_1d(u))
        return u if n is None else u + (int(n),)

    def run(self, u, n=None) -> _Run:
        k = self.key(u, n)
        if k in self.cache:
            return self.cache[k]
        if self.evaluations >= self.budget:
            raise _BudgetSpent
        r = self.problem.evaluate(k[: self.problem.dims], n)
        self.evaluations += 1
        self.cache[k] = r
        if self.callback is not None:
            self.callback(self.evaluations, self.budget)
        return r

    def __call__(self, u, n=None) -> float:
        return self.run(u, n).value

    @property
    def left(self):
        return self.budget - self.evaluations

    def best(self):
        return min(self.cache.items(), key=lambda kv: (kv[1].value, kv[0]))


def _axis(count):
    return np.array([0.5]) if count == 1 else np.linspace(0.0, 1.0, count)


def _grid(dims, count):
    """About ``count`` points of a lattice on the unit box that includes its faces (where optima of
    smoothing parameters often sit: the bilaplacian k_PB = 0, the largest stable lambda), and the
    lattice's spacing along each axis."""
    if dims == 1:
        xs = _axis(max(1, count))
        return [(x,) for x in xs], np.array([1.0 / max(1, len(xs) - 1)])
    a = max(1, int(round(math.sqrt(count * 1.5))))  # more lambdas than pass bands
    b = max(1, count // a)
    points = [(x, y) for x in _axis(a) for y in _axis(b)]
    return points, np.array([1.0 / max(1, a - 1), 1.0 / max(1, b - 1)])


def _distinct(points, chosen, radius):
    return all(np.linalg.norm(np.subtract(points, c)) >= radius for c in chosen)


def _refine_continuous(search, start, step):
    """Bounded local refinement from ``start`` (unit coordinates) within the remaining budget; ``step``
    (per axis) sizes the initial simplex or the bracket."""
    from scipy.optimize import minimize, minimize_scalar

    dims = search.problem.dims
    if search.left <= 0:
        return
    if dims == 1:
        x0 = start[0]
        lo, hi = max(0.0, x0 - step[0]), min(1.0, x0 + step[0])
        if hi > lo:
            minimize_scalar(lambda x: search((x,)), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-5, "maxiter": max(1, search.left)})
        return
    x0 = np.array(start, dtype=float)
    simplex = [x0]
    for i in range(dims):
        e = np.zeros(dims)
        e[i] = step[i] if x0[i] + step[i] <= 1.0 else -step[i]  # keep the simplex inside the box
        simplex.append(x0 + e)
    f0 = abs(search(tuple(x0)))
    minimize(lambda x: search(tuple(x)), x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * dims,
             options={"initial_simplex": np.array(simplex), "xatol": 1e-4,
                      "fatol": 1e-7 * (f0 if math.isfinite(f0) and f0 > 0 else 1.0),
                      "maxfev": max(1, search.left)})


def _search_chained(search, default_u, seed):
    """Grid, then refinement and restarts, for the filters whose runs cover every N."""
    problem = search.problem
    rng = np.random.default_rng(seed)
    search(default_u)
    count = max(1, min(search.left, int(round(0.4 * search.budget))))
    grid, spacing = _grid(problem.dims, count)
    for u in grid:
        search(u)
    step = np.minimum(spacing / 2, 0.5)
    starts = []
    ranked = sorted((search.cache[search.key(u)].value, u) for u in grid + [default_u])
    for _, u in ranked:  # the best grid points of distinct basins, then seeded random points
        if _distinct(np.divide(u, spacing), [np.divide(s, spacing) for s in starts], 1.5):
            starts.append(u)
    starts = starts[:3] + [tuple(rng.uniform(0, 1, problem.dims)) for _ in range(2)]
    for u in starts:
        _refine_continuous(search, u, step)
        if search.left <= 0:
            break
    if search.left > 0:  # polish the best point with a small simplex
        _refine_continuous(search, search.best()[0], step / 8)


def _search_implicit(search, default, seed):
    """Grid over (time step, N), then per-N bounded Brent on the time step and N by neighbours."""
    from scipy.optimize import minimize_scalar

    problem = search.problem
    n_max = problem.n_max
    search(default[0], default[1])
    count = max(1, min(search.left, int(round(0.4 * search.budget))))
    a = max(1, int(round(math.sqrt(count))))
    b = max(1, count // a)
    ns = np.unique(np.round(np.geomspace(1, n_max, b)).astype(int)) if b > 1 else np.array([default[1]])
    for u in _axis(a):
        for n in ns:
            search((u,), int(n))
    step = 0.5 / max(1, a - 1) if a > 1 else 0.25

    def best():
        k, r = search.best()
        return k[0], k[1], r.value

    while search.left > 0 and step >= 1e-4:
        u0, n0, v0 = best()
        lo, hi = max(0.0, u0 - step), min(1.0, u0 + step)
        minimize_scalar(lambda x, n=n0: search((x,), n), bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-4, "maxiter": max(1, min(search.left, 20))})
        u1, n1, _ = best()
        for n in sorted({n1 - 1, n1 + 1, n1 - max(1, n1 // 4), n1 + max(1, n1 // 4)}):
            if 1 <= n <= n_max:
                search((u1,), n)
        _, n2, v2 = best()
        if v2 >= v0 and n2 == n0:
            step /= 4  # no progress at this scale: look closer


def _runner_ups(search, best_key, count=5):
    """The next-best settings, each at its own best N, at least 0.1 apart from each other and from the
    best in (unit lambda or time step, pass band / its maximum, log N / log max N)."""
    problem = search.problem
    dims = problem.dims
    scale = math.log(max(2, problem.n_max))

    def where(key, run):
        n = key[dims] if problem.implicit else run.best_n
        p = problem.to_params(key[:dims])
        x = [key[0]] + ([p["pass_band"] / PASS_BAND_MAX] if "pass_band" in p else [])
        return np.array(x + [math.log(max(n, 1)) / scale])

    items = sorted(search.cache.items(), key=lambda kv: (kv[1].value, kv[0]))
    chosen = [where(best_key, search.cache[best_key])]
    out = []
    for k, r in items:
        if not math.isfinite(r.value) or not r.best_n:
            continue
        w = where(k, r)
        if not _distinct(w, chosen, 0.1):
            continue
        chosen.append(w)
        out.append((k, r))
        if len(out) == count:
            break
    return out


def tune(V_clean, V_noisy, cells, filter="taubin", metric="rms", budget=200, weights="uniform",
         boundary="curve", pinned=None, sigma=None, implicit=False, seed=0, max_volume_change=None,
         max_iterations=None, callback=None) -> TuneResult:
    """Search the filter's parameters for the least error against a clean shape.

    Parameters
    ----------
    V_clean : (n, d) float array or None
        The clean shape, vertex for vertex; None for the self-supervised criterion (the least
        roughness whose volume change stays within ``max_volume_change``, default 0.5 percent).
    V_noisy : (n, d) float array
        The shape to smooth.
    cells : connectivity of both (faces and/or curve segments)
    filter : {'taubin', 'laplacian', 'cotangent'}
        Taubin searches lambda in [0.05, 0.7071] (log scale), the pass band in [0, 0.5] (less where
        that would be unstable) and N; Laplacian and explicit cotangent search lambda in [0.05, 1] and
        N; implicit cotangent (``implicit=True``) the time step in [0.01, 10] (log scale) and N.
    metric : {'rms', 'ev', 'normal-error'}
    budget : int
        Most evaluations to spend (>= 1); see the module notes for what one evaluation is.
    weights, boundary, pinned, sigma
        Fixed options of the filter (not searched).
    seed : int
        Seeds the random restarts; the same seed gives the same result (the implicit cotangent search
        has no random part).
    max_volume_change : float, optional
        Percent bound on ``|volume change|``; with a clean shape, None means no bound.
    max_iterations : int, optional
        Largest N searched (300; 50 for implicit cotangent).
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
    >>> r = tune(V, noisy, F, budget=12, max_iterations=40)
    >>> r.evaluations <= 12, r.error <= r.default_error
    (True, True)
    """
    from smoothcli.mesh.cells import as_cells
    from smoothcli.operators import check_weights

    if filter not in FILTERS:
        raise ParameterError(f"filter must be one of {', '.join(FILTERS)}, got {filter!r}")
    if metric not in METRICS:
        raise ParameterError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ParameterError(f"budget must be an integer >= 1, got {budget!r}")
    if implicit and filter != "cotangent":
        raise ParameterError("implicit applies to the cotangent filter only")
    check_weights("cotangent" if filter == "cotangent" else weights, boundary)
    V_noisy = np.ascontiguousarray(V_noisy, dtype=np.float64)
    if V_noisy.ndim != 2 or not np.isfinite(V_noisy).all():
        raise ParameterError("the noisy vertices must be a finite (n, d) array")
    c = as_cells(cells, len(V_noisy))
    if not c.has_faces and not c.has_segments:
        raise ParameterError("the shape has no faces or edges (points): smoothing needs connectivity")
    n_max = max_iterations if max_iterations is not None else (
        MAX_ITERATIONS_IMPLICIT if implicit else MAX_ITERATIONS)
    if isinstance(n_max, bool) or not isinstance(n_max, (int, np.integer)) or n_max < 1:
        raise ParameterError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    n_max = int(n_max)
    if max_volume_change is not None and not (math.isfinite(max_volume_change) and max_volume_change > 0):
        raise ParameterError(f"max_volume_change must be a percentage > 0, got {max_volume_change!r}")

    if V_clean is None:
        if max_volume_change is None:
            max_volume_change = DEFAULT_MAX_VOLUME_CHANGE
        name = "roughness"
        criterion = _roughness_function(c)
        exact = None
        every = True
    else:
        V_clean = np.ascontiguousarray(V_clean, dtype=np.float64)
        if V_clean.shape != V_noisy.shape:
            raise ParameterError(f"the clean and noisy shapes differ: {V_clean.shape} and {V_noisy.shape} "
                                 "vertices (tune needs vertex-for-vertex correspondence)")
        name = metric
        crit, exact, every = _error_function(metric, V_clean, c)

        def criterion(X):
            e = crit(X)
            return math.inf if e is None else e

    def reported(X):
        """The figure as smoothcli.analysis.metrics (and so `smoothcli metrics`) computes it."""
        from smoothcli.analysis.metrics import roughness

        e = roughness(X, c) if exact is None else exact(X)
        return math.inf if e is None else float(e)

    _, size_fn = _size_function(V_noisy, c)
    problem = _Problem(V_noisy, c, filter, implicit, weights, boundary, pinned, sigma, criterion, size_fn,
                       max_volume_change, n_max, every)
    search = _Search(problem, int(budget), callback)

    dkey = "implicit" if implicit else filter
    dflt = dict(DEFAULTS[dkey])
    n_default = min(dflt.pop("iterations"), n_max)
    if filter == "taubin":
        from smoothcli.filters import design_mu

        dflt["mu"] = float(design_mu(dflt["lambda"], dflt["pass_band"]))
    default_u = search.key(problem.from_params(dflt))
    problem.exact[default_u] = dict(dflt)
    try:
        if implicit:
            _search_implicit(search, (default_u, n_default), seed)
        else:
            _search_chained(search, default_u, seed)
    except _BudgetSpent:
        pass

    best_key, best_run = search.best()
    if not math.isfinite(best_run.value):
        raise ParameterError(f"no setting within the budget keeps the volume change within "
                             f"{max_volume_change}%; raise --max-volume-change or the budget")
    dims = problem.dims

    def figures(key, run):
        p = problem.to_params(key[:dims])
        n = key[dims] if implicit else run.best_n
        return problem.params(p, n), p, n

    params, p, n = figures(best_key, best_run)
    X = problem.engine(p, n)  # the engine's own result, what the emitted command writes
    error, change = reported(X), problem.change(X)

    # the defaults through the same engine path
    Xd = problem.engine(dflt, n_default)
    default_error, default_change = reported(Xd), problem.change(Xd)
    if default_error < error and (max_volume_change is None or abs(default_change) <= max_volume_change):
        params, error, change = problem.params(dflt, n_default), default_error, default_change

    runner_ups = []
    for k, r in _runner_ups(search, best_key):
        rp, _, rn = figures(k, r)
        runner_ups.append({"params": rp, "error": float(r.errors[rn]), "volume_change": _num(r.changes[rn])})
    notes = []
    if not implicit and params["iterations"] >= n_max:
        notes.append(f"the best N is the largest searched ({n_max}); a larger max_iterations may do better")
    return TuneResult(params=params, error=float(error), volume_change=_num(change), metric=name,
                      evaluations=search.evaluations, budget=int(budget),
                      default_params=problem.params(dflt, n_default), default_error=float(default_error),
                      default_volume_change=_num(default_change), runner_ups=runner_ups,
                      max_volume_change=max_volume_change, notes=notes)


def _num(x):
    return None if x is None or not math.isfinite(x) else float(x)


def grid_search(V_clean, V_noisy, cells, filter="taubin", metric="rms", budget=200, weights="uniform",
                boundary="curve", max_iterations=None):
    """Brute force over the same space with the same evaluations: a plain lattice of ``budget`` points
    (each covering every N up to ``max_iterations``); returns ``(best error, params)``. A yardstick for
    :func:`tune`.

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
    from smoothcli.mesh.cells import as_cells

    V_noisy = np.ascontiguousarray(V_noisy, dtype=np.float64)
    V_clean = np.ascontiguousarray(V_clean, dtype=np.float64)
    c = as_cells(cells, len(V_noisy))
    crit, _, every = _error_function(metric, V_clean, c)
    _, size_fn = _size_function(V_noisy, c)
    problem = _Problem(V_noisy, c, filter, False, weights, boundary, None, None,
                       lambda X: math.inf if crit(X) is None else crit(X), size_fn, None,
                       max_iterations or MAX_ITERATIONS, every)
    best = (math.inf, None)
    for u in _grid(problem.dims, budget)[0][:budget]:
        r = problem.evaluate(u)
        if r.value < best[0]:
            best = (r.value, problem.params(problem.to_params(u), r.best_n))
    return best


def command_line(params: dict, source, dest) -> str:
    """The ``smoothcli`` command that applies ``params`` to ``source`` and writes ``dest``; floats are
    written with ``repr`` so they parse back to the same doubles.

    Examples
    --------
    >>> p = {"filter": "taubin", "iterations": 12, "lambda": 0.61, "mu": -0.66, "pass_band": 0.1,
    ...      "weights": "uniform", "boundary": "curve"}
    >>> command_line(p, "in put.ply", "out.ply")
    "smoothcli taubin 'in put.ply' out.ply -n 12 --lambda 0.61 --mu=-0.66 --weights uniform --boundary curve"
    """
    f = params["filter"]
    args = ["smoothcli", f, str(source), str(dest), "-n", str(int(params["iterations"]))]
    if f == "cotangent" and params.get("implicit"):
        args += ["--implicit", f"--time-step={float(params['time_step'])!r}"]
    else:
        args += ["--lambda", repr(float(params["lambda"]))]
    if f == "taubin":
        args += [f"--mu={float(params['mu'])!r}"]
    if f != "cotangent":
        args += ["--weights", params["weights"]]
    args += ["--boundary", params["boundary"]]
    if params.get("pinned"):
        args += ["--pin", ",".join(str(i) for i in params["pinned"])]
    return shlex.join(args)
