"""The back-end policy: which back end a job takes, fallbacks when numba is missing or breaks, threads,
and a library that leaves its host process as it found it."""
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from conftest import HAS_NUMBA, NEEDS_NUMBA
from test_passes import TAUBIN, formula, random_operator

from smoothcli.backend import apply_passes, backend_info, choose_backend, get_threads, policy, set_threads, warm_up
from smoothcli.errors import ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture
def fresh_state():
    """Save and restore the back-end state around a test that breaks it on purpose."""
    saved = {k: getattr(policy._State, k) for k in ("kernels", "error", "cached", "threads", "warm")}
    yield policy._State
    for k, v in saved.items():
        setattr(policy._State, k, v)


def run_python(code, **env):
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, **env}, timeout=120)
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def test_forced_scipy_backend(monkeypatch, fresh_state):
    monkeypatch.setenv(policy.ENV_BACKEND, "scipy")
    assert choose_backend(10**7, 100) == "scipy" and warm_up() == "scipy"
    assert backend_info()["mode"] == "scipy"


def test_size_rule(monkeypatch, fresh_state):
    # numba from NUMBA_SIZE coordinates (a fresh process pays its one-off cost only there), from
    # MIN_ROWS_WARM rows after warm_up(); the number of passes never changes the answer
    monkeypatch.delenv(policy.ENV_BACKEND, raising=False)
    monkeypatch.setattr(policy, "cache_present", lambda: True)
    fresh_state.warm = False
    big = "numba" if HAS_NUMBA else "scipy"
    assert choose_backend(100, 20) == "scipy"
    assert choose_backend(655362, 0) == "scipy"  # nothing to run
    assert choose_backend(655362, 0, build=True) == big  # a build alone
    for passes in (1, 10, 20, 100, 10**6):
        assert choose_backend(655362, passes) == big == choose_backend(655362, passes, build=True)
        assert choose_backend(163842, passes) == "scipy"
        assert choose_backend(policy.NUMBA_SIZE // 2, passes, d=2) == big
        assert choose_backend(policy.NUMBA_SIZE // 2 - 1, passes, d=2) == "scipy"
    monkeypatch.setattr(policy, "cache_present", lambda: False)  # compiling costs seconds
    assert choose_backend(655362, 20) == "scipy" and choose_backend(3 * 10**6, 20) == big
    if HAS_NUMBA:
        assert warm_up() == "numba" and backend_info()["warm"]
        assert choose_backend(163842, 20) == choose_backend(policy.MIN_ROWS_WARM, 1) == "numba"
        assert choose_backend(policy.MIN_ROWS_WARM - 1, 100) == "scipy"


def test_numba_missing_falls_back_to_scipy(monkeypatch, fresh_state):
    monkeypatch.setenv(policy.ENV_BACKEND, "numba")
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` now raises ImportError
    monkeypatch.setitem(sys.modules, "smoothcli.backend._numba", None)
    fresh_state.kernels = fresh_state.error = None
    assert not backend_info()["available"] and choose_backend(10**7, 100) == "scipy"
    W = random_operator(3000)
    x = np.random.default_rng(5).normal(size=(3000, 3))
    assert np.array_equal(apply_passes(W, x, TAUBIN), formula(W, x, TAUBIN))
    assert np.array_equal(apply_passes(W, x, TAUBIN, backend="numba"), formula(W, x, TAUBIN))
    fresh_state.kernels = fresh_state.error = None
    assert policy.kernels() is None and "ModuleNotFoundError" in backend_info()["error"]


def test_fresh_process_without_numba():
    code = ("import sys; sys.modules['numba'] = None\n"  # as if the `fast` extra were not installed
            "import numpy as np, scipy.sparse as sp\n"
            "from smoothcli.backend import apply_passes, backend_info, choose_backend\n"
            "r = np.random.default_rng(0).integers(0, 30000, (2, 90000))\n"
            "W = sp.csr_matrix((np.full(90000, 0.25), (r[0], r[1])), shape=(30000, 30000))\n"
            "x = np.ones((30000, 3))\n"
            "y = apply_passes(W, x, [0.5, -0.53])\n"
            "z = x + 0.5 * (W @ x - x); z = z - 0.53 * (W @ z - z)\n"
            "print(choose_backend(30000, 100), np.array_equal(y, z), backend_info()['error'])")
    assert run_python(code, **{policy.ENV_BACKEND: "numba"}) == "scipy True None"


def test_kernel_failure_falls_back_for_good(monkeypatch, fresh_state):
    # a compile or runtime failure in the middle of a run: the run goes on with scipy, and so does the
    # process (the same simulated failure with or without numba installed)
    monkeypatch.setenv(policy.ENV_BACKEND, "numba")

    class Broken:
        def csr_rows(*args):
            raise RuntimeError("LLVM ERROR: simulated compile failure")

    fresh_state.kernels, fresh_state.error = Broken, None
    W = random_operator(30000)
    x = np.random.default_rng(6).normal(size=(30000, 3))
    seen = []
    out = apply_passes(W, x, TAUBIN, callback=seen.append)
    assert np.array_equal(out, formula(W, x, TAUBIN)) and seen == list(range(len(TAUBIN)))
    assert "simulated compile failure" in backend_info()["error"]
    assert choose_backend(10**7, 100) == "scipy"


@NEEDS_NUMBA
def test_uncacheable_location_compiles_without_cache(monkeypatch):
    from smoothcli.backend import jit_numba

    calls = []

    class FakeNumba:
        @staticmethod
        def njit(cache, **options):
            calls.append(cache)
            if cache:  # what numba raises when no cache directory is writable
                raise RuntimeError("cannot cache function 'csr_rows': no locator available for file")
            return lambda f: f

    monkeypatch.setattr(jit_numba, "numba", FakeNumba)
    func = jit_numba.njit()(formula)
    assert func is formula and calls == [True, False]


@NEEDS_NUMBA
def test_cache_presence_is_read_from_the_kernels_cache_index():
    policy.kernels()
    W = random_operator(3000)
    apply_passes(W, np.ones((3000, 3)), [0.5], backend="numba")  # the pass kernel is compiled or loaded
    assert policy.cache_present() == bool(backend_info()["cached"])


def test_small_problems_never_import_numba():
    code = ("import sys, numpy as np, scipy.sparse as sp\n"
            "from smoothcli.backend import apply_passes, choose_backend\n"
            "r = np.random.default_rng(0).integers(0, 400, (2, 2400))\n"
            "W = sp.csr_matrix((np.full(2400, 0.25), (r[0], r[1])), shape=(400, 400))\n"
            "y = apply_passes(W, np.ones((400, 3)), [0.5, -0.53] * 10)\n"
            "print('numba' in sys.modules, choose_backend(400, 20))")
    assert run_python(code, **{policy.ENV_BACKEND: "auto"}) == "False scipy"


@pytest.mark.parametrize("mode", ["scipy", "auto"])
def test_env_scipy_keeps_numba_out_of_a_big_problem(mode):
    code = ("import sys, numpy as np, scipy.sparse as sp\n"
            "from smoothcli.backend import apply_passes, policy\n"
            "policy.NUMBA_SIZE = policy.NUMBA_SIZE_UNCACHED = 1  # make this small problem count as a big one\n"
            "n = 3000\n"
            "apply_passes(sp.eye(n, format='csr'), np.ones((n, 3)), [0.5] * 4)\n"
            "print('numba' in sys.modules)")
    assert run_python(code, **{policy.ENV_BACKEND: mode}) == str(mode == "auto" and HAS_NUMBA)


def test_set_threads(monkeypatch, fresh_state):
    monkeypatch.setenv(policy.ENV_BACKEND, "numba")  # scipy when numba is missing: still one answer
    monkeypatch.setattr(policy, "MIN_ROWS_PARALLEL", 0)
    W = random_operator(30000, seed=4)
    x = np.random.default_rng(4).normal(size=(30000, 3))
    set_threads(1)
    assert get_threads() == 1 and policy.blocks(30000) == 1
    one = apply_passes(W, x, TAUBIN)
    set_threads(None)
    assert get_threads() == min(os.cpu_count(), len(os.sched_getaffinity(0)))
    many = apply_passes(W, x, TAUBIN)
    np.testing.assert_array_equal(one, many)  # rows are independent: threads change no bit
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(ParameterError, match="positive integer"):
            set_threads(bad)


def test_team_runs_every_block_and_raises_the_first_error():
    seen = []
    with policy.Team(4) as team:
        for _ in range(3):  # the same threads serve several runs
            team.run(lambda t: seen.append((t, threading.current_thread().name)))
        assert len({name for _, name in seen}) == 4
        assert sorted(t for t, _ in seen) == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]

        def fail(t):
            if t == 2:
                raise ValueError("block 2")

        with pytest.raises(ValueError, match="block 2"):
            team.run(fail)
        team.run(lambda t: None)  # still usable
    assert not any(th.name.startswith("smoothcli-block") for th in threading.enumerate())


def _child_result(W, x, queue):
    queue.put(apply_passes(W, x, TAUBIN))


@NEEDS_NUMBA
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_forked_child_runs_the_parallel_kernel(engine):
    # --jobs workers are forked after the parent may have smoothed: with no OpenMP runtime in the
    # process (threads are plain Python threads, ended with each call) the child runs in parallel too.
    import multiprocessing

    W = random_operator(5000, seed=7)
    x = np.random.default_rng(7).normal(size=(5000, 3))
    ref = apply_passes(W, x, TAUBIN)
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child_result, args=(W, x, queue))
    child.start()
    out = queue.get(timeout=60)
    child.join(60)
    assert child.exitcode == 0
    np.testing.assert_array_equal(out, ref)


def test_the_library_leaves_its_host_as_it_found_it(engine, fresh_state):
    # no environment variable written, no numba thread count changed, no thread left running
    env = dict(os.environ)
    numba = sys.modules.get("numba")
    count = numba.get_num_threads() if numba else None
    W = random_operator(30000, seed=8)
    apply_passes(W, np.ones((30000, 3)), TAUBIN)
    warm_up()
    assert dict(os.environ) == env
    assert not any(th.name.startswith("smoothcli-block") for th in threading.enumerate())
    if numba is not None:
        assert numba.get_num_threads() == count


def test_a_fresh_process_keeps_its_environment_after_a_big_job():
    code = ("import os, json, numpy as np\n"
            "env0 = dict(os.environ)\n"
            "from smoothcli.backend import apply_passes, policy\n"
            "from smoothcli.operators import uniform_operator\n"
            "import trimesh\n"
            "m = trimesh.creation.icosphere(subdivisions=6)\n"
            "W = uniform_operator(m.faces, len(m.vertices), 'free')\n"
            "apply_passes(W, m.vertices, [0.5, -0.53] * 50)\n"
            "import sys\n"
            "n = sys.modules.get('numba')\n"
            "changed = sorted(k for k in set(env0) | set(os.environ) if env0.get(k) != os.environ.get(k))\n"
            "kept = n.config.NUMBA_NUM_THREADS == n.get_num_threads() if n else None\n"
            "print(json.dumps([changed, 'numba' in sys.modules, kept]))")
    import json

    changed, imported, threads_kept = json.loads(run_python(code, **{policy.ENV_BACKEND: "numba"}))
    assert changed == [] and imported == HAS_NUMBA and threads_kept in (True, None)


def test_backend_info_and_warm_up(fresh_state):
    info = backend_info()
    assert info["available"] == (HAS_NUMBA and info["error"] is None)
    assert warm_up() == ("numba" if info["available"] and info["mode"] != "scipy" else "scipy")


def test_the_path_is_a_rule_on_sizes(monkeypatch, fresh_state):
    # issue 17: the path (back end, row blocks, breadth-first order) depends on sizes only, and the
    # same inputs take the same path whatever the timings
    from smoothcli.backend import passes
    from smoothcli.operators import uniform_operator

    monkeypatch.delenv(policy.ENV_BACKEND, raising=False)
    monkeypatch.setattr(policy, "cache_present", lambda: True)
    fresh_state.warm = False
    U = uniform_operator(np.array([[0, 1, 2], [0, 2, 3]]), 4, boundary="free")
    assert str(passes.choose_path(U, 3, 20)) == "numpy"  # small neighbour lists: numpy alone
    assert str(passes.choose_path(U.tocsr(), 3, 20)) == "scipy"
    if HAS_NUMBA:
        assert str(passes.choose_path(U, 3, 20, backend="numba")) == "numba x1"  # 4 rows: one block
        monkeypatch.setattr(policy, "get_threads", lambda: 2)
        monkeypatch.setattr(passes, "_REORDER_ROWS", 0)
        monkeypatch.setattr(passes, "_REORDER_WINDOW", 0)  # every entry is "far"
        monkeypatch.setattr(policy, "MIN_ROWS_PARALLEL", 4)
        paths = {str(passes.choose_path(U, 3, p, backend="numba")) for p in range(passes._REORDER_PASSES)}
        assert paths == {"numba x2"}
        assert str(passes.choose_path(U, 3, passes._REORDER_PASSES, backend="numba")) == "numba x2 bfs"
    assert policy.blocks(policy.MIN_ROWS_PARALLEL - 1) == 1
    assert policy.blocks(policy.MIN_ROWS_PARALLEL) == policy.get_threads()
