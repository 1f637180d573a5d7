"""``--executor dask`` (smoothcli.cli.batch.dask_executor) on real clusters, on the loopback only: a
module-scoped LocalCluster, and a scheduler and workers started as separate processes (one of them
killed mid-batch). Every run must write the bytes, report and exit code of a local run. The fallbacks
(no distributed installed, no dask import on local runs, options that need the executor) run without
the extra."""
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner
from conftest import icosphere, noisy

from smoothcli.cli.main import cli
from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape

HAVE_DISTRIBUTED = importlib.util.find_spec("distributed") is not None
needs_distributed = pytest.mark.skipif(not HAVE_DISTRIBUTED, reason="the dask extra (distributed) is not installed")
BROKEN = b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n"


def run(*args, env=None, input=None):
    return CliRunner().invoke(cli, [str(a) for a in args], env=env, input=input)


def tree(root):
    out = {}
    for base, _, files in os.walk(root):
        for f in files:
            p = os.path.join(base, f)
            out[os.path.relpath(p, root)] = open(p, "rb").read()
    return out


def make_folder(root, n=6, subdivisions=2, broken=False):
    V, F = icosphere(subdivisions)
    (root / "sub").mkdir(parents=True)
    for k in range(n):
        write_shape(Shape(noisy(V, F, seed=k), F), str(root / f"{'sub/' if k % 2 else ''}m{k}.ply"))
    if broken:
        (root / "m3_broken.ply").write_bytes(BROKEN)
    return root


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of two worker processes on 127.0.0.1, shared by the module's tests."""
    if not HAVE_DISTRIBUTED:
        pytest.skip("the dask extra (distributed) is not installed")
    import distributed

    from smoothcli.cli.batch.dask_executor import local_cluster

    c = local_cluster(distributed, 2)
    yield c.scheduler_address
    c.close()


@pytest.fixture()
def folder(tmp_path):
    return make_folder(tmp_path / "in", broken=True)


# -- without the cluster -------------------------------------------------------------------------------------


def test_a_local_run_and_help_import_no_dask(tmp_path):
    make_folder(tmp_path / "in", n=2, subdivisions=1)
    code = ("import sys; from click.testing import CliRunner; from smoothcli.cli.main import cli\n"
            f"r = CliRunner().invoke(cli, ['taubin', {str(tmp_path / 'in')!r}, {str(tmp_path / 'out')!r}, '-q'])\n"
            "h = CliRunner().invoke(cli, ['taubin', '--help'])\n"
            "assert r.exit_code == 0 and h.exit_code == 0 and '--executor' in h.output, (r.output, h.output)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    assert len(os.listdir(tmp_path / "out")) == 2


def test_without_the_extra_dask_is_a_usage_error_naming_it(tmp_path, monkeypatch):
    make_folder(tmp_path / "in", n=2, subdivisions=1)
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    r = run("taubin", tmp_path / "in", tmp_path / "out", "--executor", "dask")
    assert r.exit_code == 2
    assert "pip install 'smoothcli[dask]'" in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", [["--scheduler", "tcp://127.0.0.1:8786"], ["--shared-fs"]])
def test_cluster_options_need_the_dask_executor(tmp_path, option):
    make_folder(tmp_path / "in", n=2, subdivisions=1)
    r = run("taubin", tmp_path / "in", tmp_path / "out", *option)
    assert r.exit_code == 2 and "needs --executor dask" in r.output
    assert not (tmp_path / "out").exists()


def test_an_unknown_executor_is_a_usage_error(tmp_path):
    make_folder(tmp_path / "in", n=2, subdivisions=1)
    r = run("noise", tmp_path / "in", tmp_path / "out", "--executor", "slurm")
    assert r.exit_code == 2 and "unknown executor 'slurm' (known: local, dask)" in r.output


def test_the_scheduler_comes_from_the_option_then_the_environment_then_dask_config(monkeypatch):
    from smoothcli.cli.batch import BatchOptions
    from smoothcli.cli.batch.dask_executor import SCHEDULER_ENV, scheduler_address

    monkeypatch.setenv(SCHEDULER_ENV, "tcp://127.0.0.1:9001")
    assert scheduler_address(BatchOptions(scheduler="tcp://127.0.0.1:9002")) == "tcp://127.0.0.1:9002"
    assert scheduler_address(BatchOptions()) == "tcp://127.0.0.1:9001"
    monkeypatch.delenv(SCHEDULER_ENV)
    if HAVE_DISTRIBUTED:
        import dask.config

        with dask.config.set({"scheduler-address": "tcp://127.0.0.1:9003"}):
            assert scheduler_address(BatchOptions()) == "tcp://127.0.0.1:9003"
        with dask.config.set({"scheduler-address": None}):
            assert scheduler_address(BatchOptions()) is None


# -- on a LocalCluster ---------------------------------------------------------------------------------------


@needs_distributed
def test_same_bytes_report_and_exit_code_as_local(cluster, folder, tmp_path):
    local = run("taubin", folder, tmp_path / "local", "-n", "20", "--jobs", "1", "--report", tmp_path / "l.json")
    dask = run("taubin", folder, tmp_path / "dask", "-n", "20", "--executor", "dask", "--scheduler", cluster,
               "--report", tmp_path / "d.json")
    assert local.exit_code == dask.exit_code == 1  # the broken file
    assert tree(tmp_path / "dask") == tree(tmp_path / "local")
    assert len(tree(tmp_path / "dask")) == 6
    rep_l, rep_d = (json.loads((tmp_path / n).read_text()) for n in ("l.json", "d.json"))
    for e in rep_l + rep_d:  # the outputs' folders differ by name only
        e["output"] = os.path.relpath(e["output"], str(tmp_path / ("local" if "local" in e["output"] else "dask")))
    assert rep_d == rep_l
    assert [e["status"] for e in rep_d].count("failed") == 1


@needs_distributed
def test_a_broken_file_fails_only_itself_with_its_one_line(cluster, folder, tmp_path):
    r = run("noise", folder, tmp_path / "out", "--seed", "3", "--executor", "dask", "--scheduler", cluster)
    assert r.exit_code == 1
    lines = [ln for ln in r.output.splitlines() if "m3_broken.ply" in ln]
    assert len(lines) == 1 and "header" in lines[0]
    assert "Traceback" not in r.output
    assert "6 written, 1 failed" in r.output
    local = run("noise", folder, tmp_path / "local", "--seed", "3", "--jobs", "1", "-q")
    assert local.exit_code == 1 and tree(tmp_path / "out") == tree(tmp_path / "local")


@needs_distributed
def test_shared_fs_workers_write_the_same_bytes_and_name_files_as_given(cluster, folder, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative paths: the workers' working directory is not this one
    local = run("taubin", "in", "local", "-n", "7", "--jobs", "1", "-q", "--report", "l.json")
    r = run("taubin", "in", "out", "-n", "7", "--executor", "dask", "--scheduler", cluster, "--shared-fs", "-q",
            "--report", "d.json")
    assert r.exit_code == local.exit_code == 1
    assert r.stderr == local.stderr and r.stderr.startswith("in/m3_broken.ply: ")
    assert tree(tmp_path / "out") == tree(tmp_path / "local")
    rep_l, rep_d = (json.loads((tmp_path / n).read_text()) for n in ("l.json", "d.json"))
    assert [e["source"] for e in rep_d] == [e["source"] for e in rep_l]
    assert [e["output"] for e in rep_d] == [e["output"].replace("local/", "out/", 1) for e in rep_l]
    # stdin and stdout stay the client's
    data = (folder / "m0.ply").read_bytes()
    s = run("laplacian", "-", "-", "-f", "ply", "--executor", "dask", "--scheduler", cluster, "--shared-fs", input=data)
    assert s.exit_code == 0
    assert s.stdout_bytes == run("laplacian", "-", "-", "-f", "ply", input=data).stdout_bytes


@needs_distributed
def test_skip_existing_and_fail_fast(cluster, folder, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "m0.ply").write_bytes(b"keep me")
    r = run("taubin", folder, out, "--executor", "dask", "--scheduler", cluster, "--skip-existing")
    assert r.exit_code == 1 and "1 skipped (exist)" in r.output
    assert (out / "m0.ply").read_bytes() == b"keep me"
    assert len(tree(out)) == 6
    # --fail-fast: the broken file is the first source, nothing after its failure is started
    ff = tmp_path / "ff"
    ff.mkdir()
    (ff / "a0_broken.ply").write_bytes(BROKEN)
    V, F = icosphere(1)
    for k in range(30):
        write_shape(Shape(noisy(V, F, seed=k), F), str(ff / f"m{k:02d}.ply"))
    r = run("laplacian", ff, tmp_path / "ff_out", "--executor", "dask", "--scheduler", cluster, "--fail-fast", "-q")
    assert r.exit_code == 1 and "a0_broken.ply" in r.output
    written = len(os.listdir(tmp_path / "ff_out")) if (tmp_path / "ff_out").exists() else 0
    assert written < 30


@needs_distributed
def test_a_single_file_and_stdout(cluster, folder, tmp_path):
    src = folder / "m0.ply"
    local = run("hc", src, "-", "-f", "ply", "--jobs", "1")
    dask = run("hc", src, "-", "-f", "ply", "--executor", "dask", "--scheduler", cluster)
    assert local.exit_code == dask.exit_code == 0
    assert dask.stdout_bytes == local.stdout_bytes and len(local.stdout_bytes) > 1000


@needs_distributed
def test_an_unreachable_scheduler_is_one_line_and_exit_2_quickly(folder, tmp_path, monkeypatch):
    from smoothcli.cli.batch import dask_executor

    monkeypatch.setattr(dask_executor, "CONNECT_TIMEOUT", 2.0)
    t0 = time.perf_counter()
    r = run("taubin", folder, tmp_path / "out", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1")
    assert time.perf_counter() - t0 < 15
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in lines[0], lines
    assert not (tmp_path / "out").exists()


@needs_distributed
def test_without_a_scheduler_a_local_cluster_runs_the_batch(folder, tmp_path, monkeypatch):
    from smoothcli.cli.batch.dask_executor import SCHEDULER_ENV

    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    run("sinc", folder, tmp_path / "local", "--jobs", "1", "-q")
    r = run("sinc", folder, tmp_path / "out", "--executor", "dask", "--jobs", "2", "-q")
    assert r.exit_code == 1
    assert tree(tmp_path / "out") == tree(tmp_path / "local")


# -- a scheduler and workers as separate processes -----------------------------------------------------------


def _dask_cli(*args, **kw):
    exe = os.path.join(os.path.dirname(sys.executable), "dask")
    cmd = [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "distributed.cli.dask_" + args[0], *args[1:]]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, **kw)


@pytest.fixture()
def processes(tmp_path):
    """A scheduler on 127.0.0.1 (port chosen by the OS) and two single-thread workers, each its own process."""
    if not HAVE_DISTRIBUTED:
        pytest.skip("the dask extra (distributed) is not installed")
    info = tmp_path / "scheduler.json"
    procs = [_dask_cli("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                       "--scheduler-file", str(info))]
    try:
        for _ in range(2):
            procs.append(_dask_cli("worker", "--scheduler-file", str(info), "--host", "127.0.0.1", "--nthreads", "1",
                                   "--no-dashboard", "--no-nanny", cwd="/"))
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        from distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        yield address, procs
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


def _smoothcli(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "smoothcli")
    return subprocess.Popen([exe, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _batch_under_way(tmp_path, address, iterations):
    """A Dask batch of 8 files started on ``address``, once its first output is written: (process,
    source folder, output folder)."""
    src = make_folder(tmp_path / "in", n=8, subdivisions=4)
    out = tmp_path / "out"
    p = _smoothcli("taubin", src, out, "-n", iterations, "--executor", "dask", "--scheduler", address, "-q")
    deadline = time.monotonic() + 120
    while not (out.exists() and any(f.endswith(".ply") for _, _, fs in os.walk(out) for f in fs)):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    return p, src, out


def test_a_worker_killed_mid_batch_loses_nothing(processes, tmp_path):
    address, procs = processes
    p, src, out = _batch_under_way(tmp_path, address, 150)
    os.killpg(procs[1].pid, signal.SIGKILL)  # a worker, holding a task: the other one reruns it
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err.decode()
    local = _smoothcli("taubin", src, tmp_path / "local", "-n", "150", "--jobs", "1", "-q")
    local.communicate(timeout=300)
    assert tree(out) == tree(tmp_path / "local") and len(tree(out)) == 8
    assert not [f for _, _, fs in os.walk(out) for f in fs if f.startswith(".")]  # no temporary file


def test_ctrl_c_cancels_the_batch_exit_130_and_no_temporary_file(processes, tmp_path):
    address, _ = processes
    p, _, out = _batch_under_way(tmp_path, address, 400)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err.decode()
    assert time.monotonic() - t0 < 20
    assert "interrupted; no partial output left" in err.decode()
    files = [f for _, _, fs in os.walk(out) for f in fs]
    assert 0 < len(files) < 8 and not [f for f in files if f.startswith(".")]


# -- metrics over folders ------------------------------------------------------------------------------------


@pytest.fixture()
def candidates(tmp_path, folder):
    """clean.ply, and the folder smoothed (one broken file among them)."""
    V, F = icosphere(2)
    write_shape(Shape(V, F), str(tmp_path / "clean.ply"))
    assert run("taubin", folder, tmp_path / "smoothed", "-n", "5", "--jobs", "1", "-q").exit_code == 1
    (tmp_path / "smoothed" / "m9_broken.ply").write_bytes(BROKEN)
    return tmp_path / "clean.ply", tmp_path / "smoothed"


@needs_distributed
def test_metrics_over_a_folder_on_the_cluster_gives_the_local_figures(cluster, candidates, tmp_path):
    clean, smoothed = candidates
    local = run("metrics", clean, smoothed, "--csv", "--heatmap", tmp_path / "h_local")
    dask = run("metrics", clean, smoothed, "--csv", "--heatmap", tmp_path / "h_dask", "--executor", "dask",
               "--scheduler", cluster)
    assert local.exit_code == dask.exit_code == 1
    assert dask.stdout == local.stdout and dask.stdout.count("\n") == 1 + 6
    assert [ln for ln in dask.stderr.splitlines() if "m9_broken.ply" in ln] == \
        [ln for ln in local.stderr.splitlines() if "m9_broken.ply" in ln]
    assert tree(tmp_path / "h_dask") == tree(tmp_path / "h_local") and len(tree(tmp_path / "h_dask")) == 6


@needs_distributed
def test_metrics_folder_against_folder_and_a_broken_reference(cluster, candidates, folder, tmp_path):
    _, smoothed = candidates
    local = run("metrics", folder, smoothed, "--json")
    dask = run("metrics", folder, smoothed, "--json", "--executor", "dask", "--scheduler", cluster)
    assert local.exit_code == dask.exit_code == 1  # the broken reference and the broken candidate
    assert json.loads(dask.stdout) == json.loads(local.stdout)
    assert sorted(dask.stderr.splitlines()) == sorted(local.stderr.splitlines())
    r = run("metrics", folder / "m3_broken.ply", smoothed, "-q", "--executor", "dask", "--scheduler", cluster)
    assert r.exit_code == 1 and r.stderr.strip().splitlines() == [
        ln for ln in run("metrics", folder / "m3_broken.ply", smoothed, "-q").stderr.strip().splitlines()]


def test_metrics_cluster_options_are_usage_errors_without_the_executor_or_the_extra(tmp_path, monkeypatch):
    V, F = icosphere(1)
    write_shape(Shape(V, F), str(tmp_path / "a.ply"))
    r = run("metrics", tmp_path / "a.ply", tmp_path / "a.ply", "--scheduler", "tcp://127.0.0.1:8786")
    assert r.exit_code == 2 and "--scheduler needs --executor dask" in r.output
    monkeypatch.setitem(sys.modules, "distributed", None)
    r = run("metrics", tmp_path / "a.ply", tmp_path / "a.ply", "--executor", "dask")
    assert r.exit_code == 2 and "pip install 'smoothcli[dask]'" in r.output


def test_a_shared_fs_task_over_removes_what_a_killed_attempt_left(tmp_path):
    """With --shared-fs the workers write the outputs; an attempt killed mid-write (SIGKILL) leaves its
    temporary file, which the client removes once the task is over, whether it then succeeded (on
    another worker) or failed. Other files beside it are left alone. No cluster needed."""
    from smoothcli.cli.batch.dask_executor import DaskExecutor
    from smoothcli.cli.batch.signals import NO_SIGNALS
    from smoothcli.cli.batch.tasks import OK, BatchOptions, Result, Task

    class Future:
        def __init__(self, value):
            self.value = value

        def result(self):
            if isinstance(self.value, Exception):
                raise self.value
            return self.value

    class Job:
        opts = BatchOptions()

    ex = DaskExecutor("tcp://127.0.0.1:1", 1, NO_SIGNALS, shared_fs=True)
    for i, outcome in enumerate([(Result(0, OK), None), RuntimeError("KilledWorker: gave up")]):
        out = tmp_path / f"out{i}.ply"
        left, other = tmp_path / f".out{i}.ply.ab12cd34.tmp", tmp_path / f".other{i}.ply.ab12cd34.tmp"
        left.write_text("half")
        other.write_text("x")
        res = ex._collect(Future(outcome), Task(0, str(tmp_path / "in.ply"), str(out)), Job())
        assert res.status == ("ok" if i == 0 else "failed")
        assert not left.exists() and other.exists()
