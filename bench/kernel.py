"""Per-pass figures against the streaming floor, operator builds, and numba's one-off costs.

The floor of a pass is the time to move the bytes it must read and write (the CSR arrays, the
positions in and the positions out) at the speed numpy copies memory, measured in the same run: a
copy of B bytes reads B and writes B, so the floor of a pass of P bytes is the time of a copy of P/2.
"""

import gc
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

PASSES = 20  # passes per timed call of apply_passes


def _times(fn, reps):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return ts


def _with_backend(mode, fn):
    from smoothcli.backend import ENV_BACKEND

    old = os.environ.get(ENV_BACKEND)
    os.environ[ENV_BACKEND] = mode
    try:
        return fn()
    finally:
        if old is None:
            del os.environ[ENV_BACKEND]
        else:
            os.environ[ENV_BACKEND] = old


def pass_figures(V, F, rounds=5, reps=3):
    """Per-pass seconds of plain scipy, smoothcli's back ends, and the streaming floor (medians of
    ``rounds`` interleaved rounds of ``reps`` calls each)."""
    from smoothcli import backend
    from smoothcli.operators import UniformOperator, smoothing_operator

    W = smoothing_operator(V, F, weights="uniform", boundary="free")
    U = UniformOperator(W.indptr, W.indices) if UniformOperator.from_csr(W) else None
    x = np.ascontiguousarray(V)
    csr_bytes = W.data.nbytes + W.indices.nbytes + W.indptr.nbytes + 2 * x.nbytes
    uni_bytes = W.indices.nbytes + W.indptr.nbytes + 2 * x.nbytes
    src = np.ones(csr_bytes // 16)
    dst = np.empty_like(src)
    src_u = np.ones(uni_bytes // 16)
    dst_u = np.empty_like(src_u)
    coeffs = [0.5, -0.53] * (PASSES // 2)

    def threads(n, fn):
        backend.set_threads(n)
        try:
            return fn()
        finally:
            backend.set_threads(None)

    cases = {
        "floor": lambda: np.copyto(dst, src),
        "floor_uniform": lambda: np.copyto(dst_u, src_u),
        "scipy_matvec": lambda: W @ x,
        "scipy_formula": lambda: x + 0.5 * (W @ x - x),
        "smoothcli_scipy": lambda: _with_backend("scipy", lambda: backend.apply_passes(W, x, coeffs)),
        "smoothcli_numba": lambda: _with_backend("numba", lambda: backend.apply_passes(W, x, coeffs)),
        "smoothcli_numba_1thread": lambda: _with_backend(
            "numba", lambda: threads(1, lambda: backend.apply_passes(W, x, coeffs))
        ),
    }
    if U is not None:
        cases["smoothcli_uniform"] = lambda: _with_backend(
            "numba", lambda: backend.apply_passes(U, x, coeffs)
        )
        # The same bytes with every entry of row i equal to i: no gathers from other rows, so this is
        # what the pass costs when neighbours cost nothing (a lower bound for the real one).
        own = UniformOperator(U.indptr, np.repeat(np.arange(len(V), dtype=U.indices.dtype), U.degree))
        cases["smoothcli_uniform_own_rows"] = lambda: _with_backend(
            "numba", lambda: backend.apply_passes(own, x, coeffs)
        )
    per_call = {k: PASSES if k.startswith("smoothcli") else 1 for k in cases}
    for fn in cases.values():  # warm up: compile/load, first-touch of the buffers
        fn()
    samples = {k: [] for k in cases}
    for _ in range(rounds):
        for k, fn in cases.items():
            gc.collect()
            samples[k] += [t / per_call[k] for t in _times(fn, reps)]
    out = {k: statistics.median(v) for k, v in samples.items()}
    out.update(
        n=len(V),
        nnz=int(W.nnz),
        bytes_csr=int(csr_bytes),
        bytes_uniform=int(uni_bytes),
        bandwidth_GBps=csr_bytes / out["floor"] / 1e9,
        backend=backend.choose_backend(len(V), PASSES),
    )
    out["numba_over_floor"] = out["smoothcli_numba"] / out["floor"]
    out["speedup_vs_scipy"] = out["scipy_formula"] / out["smoothcli_numba"]
    if U is not None:
        out["uniform_over_csr_floor"] = out["smoothcli_uniform"] / out["floor"]
        out["uniform_over_own_floor"] = out["smoothcli_uniform"] / out["floor_uniform"]
    return out


def build_figures(V, F, rounds=5):
    """Seconds to build the uniform operator, several ways (median of ``rounds``)."""
    import scipy.sparse as sp
    import trimesh

    from smoothcli.backend import backend_info
    from smoothcli.operators import smoothing_operator, uniform_operator

    n = len(V)
    a, b = F.ravel(), np.roll(F, -1, axis=1).ravel()

    def coo_to_csr():
        r, c = np.concatenate([a, b]), np.concatenate([b, a])
        A = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(n, n))  # sums duplicates
        return A

    cases = {
        # what taubin/laplacian build for uniform weights (neighbour lists), and the float64 CSR paths
        "smoothcli_uniform_operator": lambda: uniform_operator(F, n, boundary="free"),
        "smoothcli_smoothing_operator": lambda: smoothing_operator(V, F, weights="uniform", boundary="free"),
        "smoothcli_cotangent_operator": lambda: smoothing_operator(
            V, F, weights="cotangent", boundary="free"
        ),
        "uniform_operator_numpy": lambda: uniform_operator(F, n, boundary="free", backend="scipy"),
        "trimesh_laplacian_calculation": lambda: trimesh.smoothing.laplacian_calculation(
            trimesh.Trimesh(V, F, process=False)
        ),
        "scipy_coo_to_csr_summing_duplicates": coo_to_csr,
    }
    if backend_info()["available"]:
        cases["uniform_operator_numba"] = lambda: uniform_operator(F, n, boundary="free", backend="numba")
    for fn in cases.values():
        fn()
    samples = {k: [] for k in cases}
    for _ in range(rounds):
        for k, fn in cases.items():
            gc.collect()
            samples[k] += _times(fn, 1)
    out = {k: statistics.median(v) for k, v in samples.items()}
    out.update(n=n, faces=len(F))
    return out


PATH_NS = (5, 10, 20, 50)  # Taubin iterations of the path figures (issue 17)


def path_figures(V, F, ns=PATH_NS, rounds=3):
    """Why the pass engine takes the path it takes: for Taubin with N iterations (uniform weights, free
    boundary: what ``smoothcli.taubin`` builds and runs) at each N, the path the size rule picks in a
    process that has not called ``warm_up()``, and the time of every path it could take, build
    included (best of ``rounds``, kernels loaded: a fresh process adds numba's one-off cost, see
    :func:`cold_figures`, to the compiled paths)."""
    from smoothcli.backend import passes, policy
    from smoothcli.backend.arrays import kernel_array
    from smoothcli.operators import uniform_operator

    n, d = V.shape
    X = kernel_array(V, np.float64)
    W = uniform_operator(F, n, boundary="free")
    candidates = [passes.Path("numpy")] if passes._NumpyUniform.suits(W) else []
    candidates.append(passes.Path("scipy"))
    if policy.kernels() is not None:
        threads = policy.get_threads()
        candidates += [passes.Path("numba", 1)] + ([passes.Path("numba", threads)] if threads > 1 else [])
        if passes._worth_reordering(W, 10**9):  # big and scattered: the breadth-first order is an option
            candidates.append(passes.Path("numba", threads, True))

    def job(path, coeffs):
        backend = "numba" if path.kind == "numba" else "scipy"
        op = uniform_operator(F, n, boundary="free", backend=backend)
        return passes.run_path(op, X, coeffs, path)

    warm = policy._State.warm
    rows = []
    for N in ns:
        coeffs = np.array([0.5, -0.53] * N)
        policy._State.warm = False  # the rule of a process without warm_up()
        try:
            chosen = passes.choose_path(W, d, len(coeffs))
        finally:
            policy._State.warm = warm
        times = {}
        for path in candidates:
            job(path, coeffs)  # first touch, kernels compiled or loaded
            gc.collect()
            times[str(path)] = min(_times(lambda path=path, coeffs=coeffs: job(path, coeffs), rounds))
        rows.append({"n": n, "N": N, "chosen": str(chosen), "times": times})
    return rows


_COLD = r"""
import json, os, sys, time
t0 = time.perf_counter()
import numpy as np, scipy.sparse as sp
from smoothcli import backend
t1 = time.perf_counter()
n = 50000
r = np.random.default_rng(0).integers(0, n, (2, 6 * n))
W = sp.csr_matrix((np.full(6 * n, 1 / 6), (r[0], r[1])), shape=(n, n))
x = np.ones((n, 3))
os.environ[backend.ENV_BACKEND] = "numba"
t2 = time.perf_counter()
import numba
t3 = time.perf_counter()
backend.apply_passes(W, x, [0.5])
t4 = time.perf_counter()
backend.apply_passes(W, x, [0.5])
t5 = time.perf_counter()
print(json.dumps({"import_smoothcli_backend": t1 - t0, "import_numba": t3 - t2, "first_call": t4 - t3,
                  "second_call": t5 - t4, "cached": backend.backend_info()["cached"]}))
"""


def cold_figures(repeats=3):
    """numba's one-off costs in fresh processes: import, first call with the on-disk cache (load), and
    first call with an empty cache (compile; NUMBA_CACHE_DIR points at a new temporary folder)."""

    def once(env):
        p = subprocess.run(
            [sys.executable, "-c", _COLD],
            capture_output=True,
            text=True,
            env={**os.environ, **env},
            timeout=600,
        )
        if p.returncode:
            raise RuntimeError(p.stderr[-500:])
        return json.loads(p.stdout.strip().splitlines()[-1])

    once({})  # make sure the in-tree cache exists
    cached = [once({}) for _ in range(repeats)]
    compiled = []
    for _ in range(max(1, repeats - 1)):
        with tempfile.TemporaryDirectory() as d:
            compiled.append(once({"NUMBA_CACHE_DIR": d}))
    med = lambda rows, k: statistics.median(r[k] for r in rows)  # noqa: E731
    return {
        "import_numba": med(cached, "import_numba"),
        "load_cached": med(cached, "first_call"),
        "compile": med(compiled, "first_call"),
        "import_smoothcli_backend": med(cached, "import_smoothcli_backend"),
        "warm_call_50k": med(cached, "second_call"),
        "cache_on_disk": bool(cached[0]["cached"]),
    }
