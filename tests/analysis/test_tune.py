"""tune: better than the defaults and than brute force at the same budget, exact reported figures,
constraints, budget, determinism, the cheapest of the nearly best, edges and widening, --filter auto,
generalised cross-validation without a clean shape, and a non-linear family with integer and choice
axes (a fake spec, as the denoising family will declare)."""
import math
import shlex

import numpy as np
import pytest
from conftest import grid, icosphere, noisy, torus

from smoothcli import filters
from smoothcli.analysis import metrics
from smoothcli.analysis.tune import command_line, grid_search, tune
from smoothcli.analysis.tune_criteria import EV, GCV, RMS, NormalError, criterion, size_function
from smoothcli.analysis.tune_search import Budget, Data, Problem
from smoothcli.errors import ParameterError
from smoothcli.filters import registry
from smoothcli.filters.registry import FilterSpec, Parameter, SearchAxis
from smoothcli.mesh.cells import as_cells


@pytest.fixture(scope="module")
def torus_pair():
    V, F = torus(32, 12)  # 384 vertices
    return V, noisy(V, F, sigma_rel=0.3, seed=5), F


@pytest.fixture(scope="module")
def sphere_pair():
    V, F = icosphere(2)  # 162 vertices
    return V, noisy(V, F, sigma_rel=0.3, seed=2), F


@pytest.fixture(scope="module")
def big_sphere_pair():
    V, F = icosphere(3)  # 642 vertices
    return V, noisy(V, F, sigma_rel=0.25, seed=4), F


def rms(A, B):
    """smoothcli.analysis.metrics' rms_displacement (what tune reports), checked against the formula."""
    r = metrics.displacements(B, A)["rms_displacement"]
    assert r == pytest.approx(float(np.sqrt(((A - B) ** 2).sum(1).mean())), rel=1e-13)
    return r


def run_record(p, V, F):
    """The filter a tune record names, run on V the way the command line runs it."""
    spec = filters.get(p["filter"])
    kw = {q.name: p[q.name.rstrip("_")] for q in spec.parameters
          if q.name.rstrip("_") in p and q.name not in spec.command_derived}
    return spec.run(V, F, **kw)


@pytest.fixture(scope="module")
def torus_result(torus_pair):
    C, N, F = torus_pair
    return tune(C, N, F, filter="taubin", budget=24, max_iterations=80, seed=0)


@pytest.fixture
def fake_registry(monkeypatch):
    """Register extra specs for the duration of a test (command_line and tune look filters up there)."""
    filters.specs()
    specs = dict(registry._SPECS)
    monkeypatch.setattr(registry, "_SPECS", specs)

    def add(spec):
        specs[spec.name] = spec
        return spec

    return add


# --- against the defaults, brute force, and the engine ----------------------------------------------------


def test_beats_defaults_and_brute_force(torus_pair, torus_result):
    C, N, F = torus_pair
    r = torus_result
    default = rms(filters.taubin(N, F), C)  # lambda 0.5, k_PB 0.1, N 10
    assert r.default_error == default
    assert r.error <= default
    assert r.least_error < 0.9 * default  # the search finds something clearly better here
    assert r.error <= r.least_error * 1.01  # and chooses a setting within 1% of it
    brute, _ = grid_search(C, N, F, budget=24, max_iterations=80)
    assert r.least_error <= brute and r.error <= brute * (1 + r.tolerance / 100)
    assert r.evaluations <= 24


@pytest.mark.parametrize("budget", [1, 5, 17])
def test_budget_is_respected(sphere_pair, budget):
    C, N, F = sphere_pair
    calls = []
    r = tune(C, N, F, filter="taubin", budget=budget, max_iterations=30, callback=lambda i, n: calls.append((i, n)))
    assert r.evaluations <= budget and r.budget == budget
    assert calls == [(i, budget) for i in range(1, r.evaluations + 1)]  # one call per new evaluation
    assert r.error <= r.default_error
    if budget == 1:  # only the defaults' run, which measures every N up to 30
        assert r.evaluations == 1 and r.params["lambda"] == 0.5 and r.params["pass_band"] == 0.1
        assert r.params["mu"] == filters.design_mu(0.5, 0.1)


def test_reported_figures_are_the_engine_result(torus_pair, torus_result):
    C, N, F = torus_pair
    p = torus_result.params
    assert set(p) == {"filter", "iterations", "lambda", "mu", "pass_band", "allow_amplify", "weights", "boundary",
                      "pinned", "preserve_volume"}
    X = filters.taubin(N, F, iterations=p["iterations"], lambda_=p["lambda"], mu=p["mu"],
                       weights=p["weights"], boundary=p["boundary"])
    assert torus_result.error == rms(X, C)
    change = 100 * (metrics.volume(X, F) - metrics.volume(N, F)) / metrics.volume(N, F)
    assert torus_result.volume_change == pytest.approx(change, abs=1e-12)
    assert p["pass_band"] == pytest.approx(filters.pass_band(p["lambda"], p["mu"]), abs=1e-12)
    q = torus_result.least_error_params
    assert torus_result.least_error == rms(run_record(q, N, F), C)


def test_parameters_within_the_constraints(torus_result):
    for entry in [{"params": torus_result.params}] + torus_result.runner_ups:
        p = entry["params"]
        assert 0 < p["lambda"] <= 0.7071 and p["mu"] <= -p["lambda"]
        filters.check_taubin(p["lambda"], p["mu"])  # stable and not amplifying: raises otherwise
        assert 1 <= p["iterations"] <= 80


def test_runner_ups_are_distinct_and_measured(torus_pair, torus_result):
    C, N, F = torus_pair
    ups = torus_result.runner_ups
    assert 1 <= len(ups) <= 5
    errors = [u["error"] for u in ups]
    assert errors == sorted(errors) and errors[0] >= torus_result.least_error
    keys = {(u["params"]["lambda"], u["params"]["mu"], u["params"]["iterations"]) for u in ups}
    assert len(keys) == len(ups)
    p = ups[0]["params"]
    assert ups[0]["error"] == pytest.approx(rms(run_record(p, N, F), C), rel=1e-12)
    assert ups[0]["cost"] == 2 * p["iterations"]  # one Taubin iteration: two passes


def test_deterministic_for_a_seed(sphere_pair):
    C, N, F = sphere_pair
    a = tune(C, N, F, budget=15, max_iterations=40, seed=3).as_dict()
    b = tune(C, N, F, budget=15, max_iterations=40, seed=3).as_dict()
    assert a == b


def problem(spec, V, F, crit, n_max, fixed=None, max_change=None):
    c = as_cells(F, len(V))
    pr = Problem(spec, fixed or {}, Data(V, c, crit, max_change), Budget(100, None), n_max, n_max)
    pr.share = 100
    return pr


def test_a_run_measures_every_n_at_once(sphere_pair):
    # one evaluation records the error after every iteration; each equals a separate engine run
    C, N, F = sphere_pair
    pr = problem(filters.get("taubin"), N, F, RMS(C), 12)
    run = pr.run({"lambda_": 0.6, "pass_band": 0.05})
    mu = filters.design_mu(0.6, 0.05)
    for n in (1, 5, 12):
        assert run.errors[n] == pytest.approx(rms(filters.taubin(N, F, iterations=n, lambda_=0.6, mu=mu), C),
                                              rel=1e-12)
    assert pr.used == 1 and pr.run({"lambda_": 0.6, "pass_band": 0.05}) is run  # cached: no second run


def test_laplacian_and_cotangent(sphere_pair):
    C, N, F = sphere_pair
    lap = tune(C, N, F, filter="laplacian", budget=10, max_iterations=30)
    assert "mu" not in lap.params and "pass_band" not in lap.params
    assert 0 < lap.params["lambda"] <= 1 and lap.error <= lap.default_error
    assert lap.error == rms(run_record(lap.params, N, F), C) and lap.cost == lap.params["iterations"]
    cot = tune(C, N, F, filter="cotangent", budget=10, max_iterations=30)
    assert cot.params["filter"] == "cotangent" and "weights" not in cot.params and cot.error <= cot.default_error
    assert cot.error == rms(run_record(cot.params, N, F), C)


def test_implicit_cotangent_searches_n_as_an_axis(sphere_pair):
    C, N, F = sphere_pair
    r = tune(C, N, F, filter="cotangent", implicit=True, budget=10, max_iterations=20)
    p = r.params
    assert p["implicit"] is True and 1e-4 <= p["time_step"] <= 1000 and r.evaluations <= 10
    assert isinstance(p["iterations"], int) and 1 <= p["iterations"] <= 20
    X = filters.cotangent(N, F, iterations=p["iterations"], implicit=True, time_step=p["time_step"])
    assert r.error == rms(X, C) and r.error <= r.default_error
    assert r.ranges["iterations"] == [1, 20] and "time_step" in r.ranges


@pytest.mark.parametrize("metric", ["normal-error", "ev"])
def test_other_metrics(sphere_pair, metric):
    C, N, F = sphere_pair
    r = tune(C, N, F, filter="taubin", metric=metric, budget=8, max_iterations=30)
    X = run_record(r.params, N, F)
    expected = metrics.normal_error_deg(C, F, X) if metric == "normal-error" else metrics.ev(C, F, X)
    assert r.metric == metric and r.error == pytest.approx(expected, rel=1e-12)
    assert r.error <= r.default_error


def test_volume_bound_with_a_clean_shape(torus_pair):
    C, N, F = torus_pair
    r = tune(C, N, F, filter="taubin", budget=12, max_iterations=60, max_volume_change=0.2)
    assert abs(r.volume_change) <= 0.2 and r.max_volume_change == 0.2


def test_curve():
    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    C = np.stack([np.cos(t), 0.6 * np.sin(t)], 1)
    N = C + np.random.default_rng(1).normal(0, 0.02, C.shape)
    seg = np.stack([np.arange(100), (np.arange(100) + 1) % 100], 1)
    r = tune(C, N, seg, filter="taubin", budget=10, max_iterations=40)
    assert r.error <= r.default_error < rms(N, C)
    X = run_record(r.params, N, seg)
    area = metrics.enclosed_area
    assert r.volume_change == pytest.approx(100 * (area(X, seg) / area(N, seg) - 1), abs=1e-10)


# --- the search-time forms of the metrics -----------------------------------------------------------------


def test_search_time_normal_error_matches_metrics(sphere_pair):
    C, N, F = sphere_pair
    Vq, Q = grid(6, quads=True)
    Nq = Vq + np.random.default_rng(2).normal(0, 0.01, Vq.shape)
    mixed = [list(f) for f in F[:100]] + [list(F[100]) + [F[101][2]]]  # triangles and a quad (bent)
    flat = Vq[:, :2] + np.random.default_rng(3).normal(0, 0.08, (len(Vq), 2))  # 2D: some quads fold over
    for clean, moved, faces in ((C, N, F), (Vq, Nq, Q), (Vq[:, :2], flat, Q), (C, N, mixed)):
        ne = NormalError(clean, as_cells(faces, len(clean)))
        expected = metrics.normal_error_deg(clean, faces, moved)
        assert ne.exact(moved) == expected and expected > 0.1
        assert ne.measure(moved, None)[0] == pytest.approx(expected, rel=1e-12)


def test_compiled_normal_error_matches_the_numpy_form(sphere_pair):
    pytest.importorskip("numba", reason="the compiled form needs the fast extra")
    from smoothcli import backend as kernels

    C, N, F = sphere_pair
    kernels.warm_up()  # tune loads the compiled kernels for a search that repays them
    ne = NormalError(C, as_cells(F, len(C)))
    assert ne._kernel() is not None
    compiled = ne.measure(N, None)[0]
    ne.triangles = False  # the numpy form
    assert ne._kernel() is None and ne.measure(N, None)[0] == pytest.approx(compiled, rel=1e-12)
    assert compiled == pytest.approx(metrics.normal_error_deg(C, F, N), rel=1e-12)


def test_search_time_ev_is_an_upper_bound_exact_at_the_start(sphere_pair):
    C, N, F = sphere_pair
    ev = EV(C, as_cells(F, len(C)), N)
    assert ev.measure(N, None)[0] == pytest.approx(metrics.ev(C, F, N), rel=1e-12)  # the nearest triangles
    X = filters.taubin(N, F, iterations=20)
    fast, exact = ev.measure(X, None)[0], ev.exact(X)
    assert exact == metrics.ev(C, F, X) and exact <= fast <= 1.05 * exact


def test_size_function_matches_metrics(torus_pair):
    _, N, F = torus_pair
    name, size = size_function(N, as_cells(F, len(N)))
    assert name == "volume" and size(N) == pytest.approx(metrics.volume(N, F), rel=1e-14)
    Vg, Fg = grid(5)
    name, size = size_function(Vg, as_cells(Fg, len(Vg)))  # an open surface: the mean radius
    assert name == "mean radius" and size(Vg) == metrics.mean_radius(Vg)


# --- the cheapest of the nearly best ----------------------------------------------------------------------


def test_cheapest_setting_within_the_tolerance(big_sphere_pair):
    C, N, F = big_sphere_pair
    cheap = tune(C, N, F, filter="taubin", budget=30, tolerance=1.0)
    strict = tune(C, N, F, filter="taubin", budget=30, tolerance=0.0)
    assert strict.params == strict.least_error_params and strict.error == strict.least_error
    assert cheap.least_error <= cheap.error <= cheap.least_error * 1.01
    assert cheap.cost <= cheap.least_error_cost and cheap.cost == 2 * cheap.params["iterations"]
    # on a sphere the valley is flat: the least error needs many more passes than a setting within 1%
    assert cheap.cost < strict.cost / 2
    assert any("cheapest setting within 1%" in n for n in cheap.notes)
    for u in cheap.runner_ups:  # nothing the search saw within the tolerance was cheaper
        if u["error"] <= cheap.least_error * 1.01 and u["error"] <= cheap.default_error:
            assert u["cost"] >= cheap.cost
    assert cheap.error == rms(run_record(cheap.params, N, F), C)


# --- edges: true bounds, widening, at_edge ----------------------------------------------------------------


def test_true_bounds_are_not_edges():
    # on this torus Taubin's optimum is the largest stable lambda, where the largest pass band that is
    # stable (the cap) is under 1e-4: both are bounds of the filter, not of the search
    V, F = torus(64, 24)
    N = noisy(V, F, sigma_rel=0.3, seed=5)
    r = tune(V, N, F, filter="taubin", budget=24, max_iterations=150, tolerance=0.0)
    bounds = {(e["parameter"], e["side"]): e for e in r.edges}
    assert r.params["lambda"] == 0.7071 and ("lambda", "high") in bounds
    assert r.params["pass_band"] < 1e-4 and ("pass_band", "high") in bounds
    assert all(e["true_bound"] for e in r.edges) and r.at_edge is False
    assert r.ranges["lambda"] == [0.05, 0.7071] and r.widened == {}
    assert any("bound of the filter itself" in n for n in r.notes)


def lap_spec(lambda_default=0.5, **changes):
    """Laplacian under another name, with its lambda's default and its search changed."""
    lap = filters.get("laplacian")
    params = tuple(registry.lambda_(default=lambda_default, high=1.0) if p.name == "lambda_" else p
                   for p in lap.parameters)
    return lap._replace(name="fakelap", parameters=params, **changes)


def test_a_chained_n_is_at_its_edge_only_while_its_last_doubling_gains_more_than_the_tolerance(sphere_pair):
    C, N, F = sphere_pair
    data = Data(N, as_cells(F, len(N)), RMS(C), None)
    pr = Problem(filters.get("laplacian"), {}, data, Budget(1, None), 200, 1600)
    p = {"lambda_": 0.5}
    at = lambda n, least: [e["value"] for e in pr.edges(p, n, least) if e["parameter"] == "iterations"]  # noqa: E731
    assert at(150, 200) == [150]  # the least at the bound, and the cheapest within the tolerance past 100
    assert at(100, 200) == []     # the last doubling (100 -> 200) gained less than the tolerance
    assert at(150, 180) == []     # a minimum inside the search
    assert at(200, None) == [200]


def test_sinc_measures_every_n_in_one_run_and_its_flat_valley_ends_inside_the_search(torus_pair):
    # the windowed sinc's error falls with N to a floor (the ideal low-pass); the search widens N from
    # 200 while its last doubling still gains, then picks the cheapest N within 1% of the least
    C, N, F = torus_pair
    spec = filters.get("sinc")
    r = tune(C, N, F, filter="sinc", budget=16)
    n, kpb = r.params["iterations"], r.params["pass_band"]
    assert r.widened["iterations"][0] == 200 and r.ranges["iterations"] == [1, r.widened["iterations"][1]]
    assert 200 < n <= r.ranges["iterations"][1] / 2 and r.least_error_params["iterations"] > n
    assert r.at_edge is False and r.edges == []
    assert r.error == rms(spec.run(N, F, iterations=n, pass_band=kpb), C) <= 1.01 * r.least_error
    # flat indeed: the largest N searched, at the same pass band, is within the tolerance of the chosen
    top = rms(spec.run(N, F, iterations=r.ranges["iterations"][1], pass_band=kpb), C)
    assert top >= r.error / 1.01
    assert any("cheapest setting within 1%" in t for t in r.notes)


def test_after_n_is_widened_the_other_axes_are_searched_widely_even_in_a_later_call(torus_pair, monkeypatch):
    # a windowed sinc's best pass band falls as N grows: once N has been widened, the pass band is searched
    # again over a wide bracket, also when the share of the call that widened N ran out first and the
    # search goes on in the leading filter's call (a blind torus search stopped at twice the best pass band)
    from smoothcli.analysis import tune_search as TS
    from smoothcli.analysis.tune import Selection

    C, N, F = torus_pair
    data = Data(N, as_cells(F, len(N)), RMS(C), None)
    pr = Problem(filters.get("sinc"), {"window": "nuttall"}, data, Budget(100, None), 20, 160)
    steps = []
    real = TS.refine
    monkeypatch.setattr(TS, "refine", lambda problem, start, step: steps.append(float(step[0])) or real(
        problem, start, step))

    def selection_of(prs):
        return Selection(prs, 1.0, data.criterion)

    pr.share = 3
    pr.run({"pass_band": 0.1})  # a grid point: its best N is the largest, 20
    with pytest.raises(TS.ShareSpent):
        TS.widen_and_polish(pr, selection_of)  # N widened, then the share runs out
    assert pr.n_max > 20
    first = len(steps)
    pr.share = pr.used + 12  # the leading filter's call
    TS.widen_and_polish(pr, selection_of)
    assert 0.25 in steps[first:]  # the wide search of the pass band for the new N (then the polish, 0.05)
    assert pr.axes_searched_at == pr.n_max


def test_sinc_still_gaining_at_a_given_maximum_is_at_the_edge(torus_pair):
    C, N, F = torus_pair
    spec = filters.get("sinc")
    r = tune(C, N, F, filter="sinc", budget=16, max_iterations=20)
    kpb = r.params["pass_band"]
    assert r.params["iterations"] == 20 and r.at_edge is True and r.widened == {}
    assert r.edges == [{"parameter": "iterations", "side": "high", "value": 20, "true_bound": False}]
    assert any("still fell by more than 1% over the last doubling of N" in t for t in r.notes)
    # a real edge: twice the N at the same pass band is more than the tolerance better
    assert rms(spec.run(N, F, iterations=40, pass_band=kpb), C) < r.error / 1.01


def test_n_is_widened_when_the_setting_needs_more(fake_registry, big_sphere_pair):
    C, N, F = big_sphere_pair
    fake_registry(lap_spec(0.1, max_iterations=4, search=(SearchAxis("lambda_", 0.05, 0.2, log=True),)))
    r = tune(C, N, F, filter="fakelap", budget=20, tolerance=0.0)
    assert r.widened["iterations"][0] == 4 and r.widened["iterations"][1] > r.params["iterations"] > 4
    assert r.ranges["iterations"] == [1, r.widened["iterations"][1]] and r.at_edge is False
    assert any("widened the search" in n for n in r.notes)
    capped = tune(C, N, F, filter="fakelap", budget=20, tolerance=0.0, max_iterations=4)
    assert capped.params["iterations"] == 4 and capped.at_edge is True and capped.widened == {}
    assert {"parameter": "iterations", "side": "high", "value": 4, "true_bound": False} in capped.edges
    assert r.error < capped.error
    assert command_line(r.params, "a.ply", "b.ply").startswith("smoothcli fakelap a.ply b.ply -n ")


def test_a_log_axis_is_widened_down_to_its_limit(fake_registry):
    V, F = icosphere(2)
    Nz = noisy(V, F, sigma_rel=0.01, seed=1)  # little noise: one pass should barely move
    fake_registry(lap_spec(0.7, search=(SearchAxis("lambda_", 0.5, 1.0, log=True, low_limit=0.01),)))
    r = tune(V, Nz, F, filter="fakelap", budget=30, max_iterations=1, tolerance=0.0)
    low = r.ranges["lambda"][0]
    assert r.widened["lambda"] == [0.5, low] and 0.01 <= low < 0.5 and r.params["lambda"] < 0.5
    # what one pass can do at the widened lambda is better than anything in the first range
    first = tune(V, Nz, F, filter="fakelap", budget=30, max_iterations=1, tolerance=0.0)
    assert first.error == r.error  # deterministic
    at_half = rms(filters.laplacian(Nz, F, iterations=1, lambda_=0.5), V)
    assert r.error < at_half


# --- auto ------------------------------------------------------------------------------------------------


def test_auto_searches_every_linear_filter_within_the_budget(sphere_pair):
    C, N, F = sphere_pair
    r = tune(C, N, F, budget=24, max_iterations=60)
    names = [f["filter"] for f in r.filters]
    assert names[:3] == ["laplacian", "taubin", "cotangent"] and all(filters.get(n).linear or
                                                                      filters.get(n).is_smoother({}) for n in names)
    assert r.evaluations <= 24 and sum(f["evaluations"] for f in r.filters) == r.evaluations
    best = min(f["least_error"] for f in r.filters)
    assert r.least_error == pytest.approx(best, rel=1e-12) or r.least_error <= best
    assert r.params["filter"] in names and r.error == rms(run_record(r.params, N, F), C)
    assert r.default_params["filter"] == "taubin" and r.error <= r.default_error
    with pytest.raises(ParameterError, match="implicit"):
        tune(C, N, F, implicit=True, budget=3)


def test_auto_with_weights_leaves_out_the_filters_without_them(sphere_pair):
    C, N, F = sphere_pair
    r = tune(C, N, F, budget=8, weights="distance", max_iterations=20)
    assert "cotangent" not in [f["filter"] for f in r.filters] and r.params["weights"] == "distance"


# --- without a clean shape: generalised cross-validation ------------------------------------------------


def dense_filter(W, coeffs, N):
    """The dense matrix of N iterations of the passes ``x <- x + c (W x - x)`` (small meshes only)."""
    Wd = W.tocsr().toarray() if hasattr(W, "tocsr") else W.toarray()
    n = len(Wd)
    step = np.eye(n)
    for c in coeffs:
        step = (np.eye(n) + c * (Wd - np.eye(n))) @ step
    return np.linalg.matrix_power(step, N)


def test_gcv_trace_is_hutchinsons_estimate_of_the_filters_trace(sphere_pair):
    _, N, F = sphere_pair
    crit = GCV(N, probes=64, seed=0)
    pr = problem(filters.get("taubin"), N, F, crit, 12)
    run = pr.run({"lambda_": 0.5, "pass_band": 0.1})
    mu = filters.design_mu(0.5, 0.1)
    for n in (1, 4, 12):
        S = dense_filter(pr.operator(), [0.5, mu], n)
        rss, trace = run.extras[n]
        X = S @ N
        assert rss == pytest.approx(((X - N) ** 2).sum(), rel=1e-9)
        sd = math.sqrt(2 * ((S * S).sum() - (np.diag(S) ** 2).sum()) / 64)  # Hutchinson's standard deviation
        assert abs(trace - np.trace(S)) <= 4 * sd and sd < 0.05 * np.trace(S)
        assert run.errors[n] == pytest.approx((rss / len(N)) / (1 - trace / len(N)) ** 2, rel=1e-12)


@pytest.mark.parametrize("direction", ["normal", "random"])
def test_without_a_clean_shape_close_to_the_search_with_one(big_sphere_pair, direction):
    C, _, F = big_sphere_pair
    if direction == "normal":
        N = big_sphere_pair[1]
    else:  # isotropic noise: GCV does not need the noise's direction
        h = metrics.displacements(C[F[:, 0]], C[F[:, 1]])["mean_displacement"]
        N = C + np.random.default_rng(9).normal(0, 0.25 * h / math.sqrt(3), C.shape)
    oracle = tune(C, N, F, budget=30)
    blind = tune(None, N, F, budget=30)
    # every linear family of the registry may win (GCV needs a smoother independent of the noise)
    assert blind.metric == "estimated-rms" and blind.params["filter"] in ("laplacian", "taubin", "hc", "sinc")
    got = rms(run_record(blind.params, N, F), C)
    assert got <= 1.1 * oracle.error  # the target is 1.25x
    noise = rms(N, C)
    assert blind.noise_estimate == pytest.approx(noise, rel=0.1)
    assert blind.error == pytest.approx(got, rel=0.25)  # the estimated rms error, with no clean shape


def test_without_a_clean_shape_needs_a_smoother_independent_of_the_noise(sphere_pair):
    _, N, F = sphere_pair
    for kwargs in ({"filter": "cotangent"}, {"filter": "taubin", "weights": "distance"}):
        with pytest.raises(ParameterError, match="linear smoother"):
            tune(None, N, F, budget=3, **kwargs)


# --- a non-linear family with integer and choice axes, no N: the denoising family's shape ----------------


def _fake_denoise(V, cells, rounds=3, alpha=0.3, kind="mean", callback=None):
    """A non-linear smoother: ``rounds`` umbrella steps of ``alpha``, each vertex's move clipped to the
    mean edge length in the 'clamped' kind."""
    c = as_cells(cells, len(V))
    A = c.adjacency()
    deg = np.asarray(A.sum(axis=1)).ravel()[:, None]
    X = np.array(V, dtype=float)
    h = float(np.linalg.norm(X[c.edges()[:, 0]] - X[c.edges()[:, 1]], axis=1).mean())
    for _ in range(rounds):
        step = alpha * ((A @ X) / deg - X)
        if kind == "clamped":
            length = np.linalg.norm(step, axis=1, keepdims=True)
            step *= np.minimum(1.0, 0.1 * h / np.maximum(length, 1e-300))
        X = X + step
    return X


FAKE_DENOISE = FilterSpec(
    name="fakedenoise", summary="A fake non-linear family.", description="", reference="none",
    parameters=(Parameter("rounds", "int", 3, "Rounds.", "--rounds", low=1, high=1000),
                Parameter("alpha", "float", 0.3, "Step.", "--alpha", low=0.0, high=1.0, low_open=True),
                Parameter("kind", "choice", "mean", "Kind.", "--kind", choices=("mean", "clamped"))),
    run=_fake_denoise,
    search=(SearchAxis.of_choices("kind", ("mean", "clamped")),
            SearchAxis("rounds", 1, 8, kind="int", high_limit=32),
            SearchAxis("alpha", 0.05, 1.0, log=True, low_limit=0.01)),
    cost=lambda p: p["rounds"],
)


def test_a_non_linear_family_with_integer_and_choice_axes(fake_registry, big_sphere_pair):
    C, N, F = big_sphere_pair
    fake_registry(FAKE_DENOISE)
    r = tune(C, N, F, filter="fakedenoise", metric="normal-error", budget=20)
    p = r.params
    assert set(p) == {"filter", "rounds", "alpha", "kind"} and "iterations" not in r.ranges
    assert isinstance(p["rounds"], int) and 1 <= p["rounds"] <= 32 and p["kind"] in ("mean", "clamped")
    assert r.evaluations <= 20 and {f["filter"] for f in r.filters} == {"fakedenoise (kind=mean)",
                                                                         "fakedenoise (kind=clamped)"}
    X = _fake_denoise(N, F, **{k: v for k, v in p.items() if k != "filter"})
    assert r.error == metrics.normal_error_deg(C, F, X) and r.error <= r.default_error
    assert r.default_error == metrics.normal_error_deg(C, F, _fake_denoise(N, F))
    assert r.cost == p["rounds"]
    args = shlex.split(command_line(p, "n.ply", "o.ply"))
    assert args[args.index("--rounds") + 1] == str(p["rounds"]) and args[args.index("--kind") + 1] == p["kind"]
    assert float(args[args.index("--alpha") + 1]) == p["alpha"]
    with pytest.raises(ParameterError, match="linear smoother"):
        tune(None, N, F, filter="fakedenoise", budget=3)


def test_defaults_the_family_derives_from_the_shape(fake_registry, sphere_pair):
    # a default the family resolves at run time (None) is run as it is, outside the box
    C, N, F = sphere_pair
    spec = FAKE_DENOISE._replace(name="fakederived", parameters=(
        FAKE_DENOISE.parameters[0], Parameter("alpha", "float", None, "Step.", "--alpha"), FAKE_DENOISE.parameters[2]),
        run=lambda V, cells, alpha=None, **kw: _fake_denoise(V, cells, alpha=0.3 if alpha is None else alpha, **kw))
    fake_registry(spec)
    r = tune(C, N, F, filter="fakederived", budget=6)
    assert r.default_error == rms(_fake_denoise(N, F), C) and r.error <= r.default_error


# --- errors and the command line ----------------------------------------------------------------------


@pytest.mark.parametrize("kwargs,needle", [
    ({"filter": "bilateral"}, "filter must be"), ({"metric": "hausdorff"}, "metric must be"),
    ({"budget": 0}, "budget"), ({"filter": "taubin", "implicit": True}, "implicit"),
    ({"weights": "cot"}, "weights"), ({"max_volume_change": -1.0}, "max_volume_change"),
    ({"max_iterations": 0}, "max_iterations"), ({"tolerance": -1}, "tolerance"),
])
def test_bad_parameters(sphere_pair, kwargs, needle):
    C, N, F = sphere_pair
    with pytest.raises(ParameterError, match=needle):
        tune(C, N, F, **kwargs)


def test_shapes_must_correspond(sphere_pair):
    C, N, F = sphere_pair
    with pytest.raises(ParameterError, match="correspondence"):
        tune(C[:-1], N, F)


def test_criterion_needs_faces_for_face_metrics():
    seg = np.array([[0, 1], [1, 2]])
    V = np.eye(3)
    with pytest.raises(ParameterError, match="needs faces"):
        criterion("normal-error", V, V, as_cells(seg, 3))


def test_command_line_round_trips_the_floats():
    p = {"filter": "taubin", "iterations": 37, "lambda": 0.1 + 0.2, "mu": -math.pi / 4, "pass_band": 0.1,
         "weights": "distance", "boundary": "free"}
    args = shlex.split(command_line(p, "my noisy.ply", "out dir/x.ply"))
    assert args[:4] == ["smoothcli", "taubin", "my noisy.ply", "out dir/x.ply"]
    assert float(args[args.index("--lambda") + 1]) == p["lambda"]
    assert float(next(a for a in args if a.startswith("--mu=")).split("=", 1)[1]) == p["mu"]
    assert args[args.index("-n") + 1] == "37" and "distance" in args and "free" in args
    assert "--pass-band" not in args  # derived from mu by the filter
    imp = {"filter": "cotangent", "iterations": 3, "implicit": True, "time_step": 1 / 3, "boundary": "fixed",
           "lambda": 0.5, "pinned": [4, 9]}
    args = shlex.split(command_line(imp, "a.obj", "b.obj"))
    assert "--implicit" in args and "--weights" not in args and "--lambda" not in args
    assert float(args[args.index("--time-step") + 1]) == 1 / 3  # positive numbers as a separate word
    assert args[args.index("--pin") + 1] == "4,9"
    assert command_line(p, "-x.ply", "-").split()[2:4] == ["./-x.ply", "-"]  # not an option, and stdout
