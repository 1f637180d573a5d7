"""The executor seam (smoothcli.cli.batch.executors): the registry, the local policy (serial or a
process pool), and the contract a new executor (Dask) must keep, checked with one written here that
runs tasks in reverse order: results in any order still give the bytes, report and exit code of a
local run."""
import json
import os

import pytest
from conftest import icosphere, noisy

from smoothcli.cli.batch import EXECUTORS, BatchOptions, Job, Task, register_executor, run_batch
from smoothcli.cli.batch.executors import SerialExecutor, local_executor, make_executor
from smoothcli.cli.batch.pool import ProcessPool
from smoothcli.cli.batch.signals import NO_SIGNALS, StopSignals
from smoothcli.cli.batch.tasks import FAILED, OK, UsageProblem
from smoothcli.cli.commands.smooth import smooth_shape
from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape

PARAMS = {"filter": "taubin", "iterations": 3}


@pytest.fixture()
def folder(tmp_path):
    """in/{m0..m3.ply, sub/m4.ply} and in/m25_broken.ply (fourth in source order)."""
    V, F = icosphere(2)
    root = tmp_path / "in"
    (root / "sub").mkdir(parents=True)
    for k, rel in enumerate(["m0.ply", "m1.ply", "m2.ply", "m3.ply", "sub/m4.ply"]):
        write_shape(Shape(noisy(V, F, seed=k), F), str(root / rel))
    (root / "m25_broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n")
    return root


def tree(root):
    out = {}
    for r, _, fs in os.walk(root):
        for f in fs:
            p = os.path.join(r, f)
            out[os.path.relpath(p, root)] = open(p, "rb").read()
    return out


class Reversed:
    """An executor that runs the tasks last first, in this process (as a cluster may finish them)."""

    made = []

    def __init__(self, opts, n_tasks, signals, callback=None):
        self.signals = signals
        Reversed.made.append((opts.jobs, n_tasks))

    def run(self, tasks, job, on_result):
        for t in reversed(tasks):
            if on_result(job.run(t, self.signals)):
                break


@pytest.fixture()
def reversed_executor():
    register_executor("reversed", Reversed)
    Reversed.made.clear()
    yield
    del EXECUTORS["reversed"]


def test_a_new_executor_gives_the_bytes_and_report_of_a_local_run(folder, tmp_path, capsys, reversed_executor):
    codes = {}
    for name in ("local", "reversed"):
        opts = BatchOptions(jobs=2, command="taubin", executor=name, report=str(tmp_path / f"{name}.json"))
        codes[name] = run_batch([str(folder)], str(tmp_path / name), smooth_shape, PARAMS, opts)
    err = capsys.readouterr().err.splitlines()
    assert codes == {"local": 1, "reversed": 1} and Reversed.made == [(2, 6)]
    assert tree(tmp_path / "local") == tree(tmp_path / "reversed") and len(tree(tmp_path / "local")) == 5
    assert err[0] == err[2] == f"{folder / 'm25_broken.ply'}: " + err[0].split(": ", 1)[1]  # one line each run
    assert err[1] == err[3] == "smoothcli taubin: 5 written, 1 failed"
    reports = [json.load(open(tmp_path / f"{n}.json")) for n in ("local", "reversed")]
    assert [e["source"] for e in reports[1]] == [e["source"] for e in reports[0]]  # source order
    for a, b in zip(*reports, strict=True):
        assert {**a, "output": None} == {**b, "output": None}
    assert [e["status"] for e in reports[1]] == ["written", "written", "written", "failed", "written", "written"]


def test_fail_fast_stops_a_new_executor_too(folder, tmp_path, capsys, reversed_executor):
    opts = BatchOptions(jobs=1, quiet=True, fail_fast=True, executor="reversed")
    assert run_batch([str(folder)], str(tmp_path / "o"), smooth_shape, PARAMS, opts) == 1
    assert sorted(tree(tmp_path / "o")) == ["m3.ply", os.path.join("sub", "m4.ply")]  # last first
    assert capsys.readouterr().err.count("\n") == 1  # m25_broken.ply, then nothing more was started


def test_factories_named_by_module_and_attribute(folder, tmp_path):
    register_executor("also-local", "smoothcli.cli.batch.executors:local_executor")
    try:
        ex = make_executor(BatchOptions(jobs=1, executor="also-local"), 4, NO_SIGNALS)
        assert isinstance(ex, SerialExecutor) and ex.threads == 1
    finally:
        del EXECUTORS["also-local"]


def test_an_unknown_executor_is_a_usage_error_before_any_work(folder, tmp_path, capsys):
    opts = BatchOptions(executor="carrier-pigeon")
    assert run_batch([str(folder)], str(tmp_path / "o"), smooth_shape, PARAMS, opts) == 2
    assert capsys.readouterr().err == "Error: unknown executor 'carrier-pigeon' (known: local, dask)\n"
    assert not (tmp_path / "o").exists()
    with pytest.raises(UsageProblem):
        make_executor(opts, 1, NO_SIGNALS)


@pytest.mark.parametrize("jobs, n_tasks, kind, size", [
    (4, 1, SerialExecutor, 4),  # one file: in-process, every core for the kernel
    (1, 9, SerialExecutor, 1),  # --jobs 1: strictly serial
    (2, 9, ProcessPool, 2),
    (8, 3, ProcessPool, 3),  # never more workers than files
    (1000, 150, ProcessPool, 8),  # never more workers than cores (8 here): --jobs 1000 was 5x slower
])
def test_the_local_policy(jobs, n_tasks, kind, size, monkeypatch):
    import smoothcli.cli.batch.executors as executors

    monkeypatch.setattr(executors, "default_jobs", lambda: 8)
    ex = local_executor(BatchOptions(jobs=jobs), n_tasks, NO_SIGNALS)
    assert type(ex) is kind and (ex.threads if kind is SerialExecutor else ex.n_workers) == size


@pytest.mark.parametrize("make", [SerialExecutor, lambda signals: ProcessPool(2, signals)], ids=["serial", "pool"])
def test_executors_report_every_task_once(folder, tmp_path, make):
    names = ["m0.ply", "m25_broken.ply", "m1.ply", "m2.ply"]
    tasks = [Task(i, str(folder / n), str(tmp_path / "o" / n)) for i, n in enumerate(names)]
    results = []
    with StopSignals() as signals:
        make(signals).run(tasks, Job(smooth_shape, PARAMS, BatchOptions()), lambda r: results.append(r) or False)
    assert sorted(r.index for r in results) == [0, 1, 2, 3]
    assert {r.index: r.status for r in results} == {0: OK, 1: FAILED, 2: OK, 3: OK}
    assert sorted(os.listdir(tmp_path / "o")) == ["m0.ply", "m1.ply", "m2.ply"]


def _dies_mid_write(task, shape, guard=None):
    """A write_output that is SIGKILLed with its temporary file open: no clean-up runs in the worker."""
    import signal

    from smoothcli.io.atomic import atomic_write

    with atomic_write(task.output) as f:
        f.write(b"half a file")
        f.flush()
        os.kill(os.getpid(), signal.SIGKILL)


def test_the_parent_removes_a_sigkilled_workers_temporary_file(tmp_path, monkeypatch):
    import multiprocessing as mp

    import smoothcli.cli.batch.process as process

    if "fork" not in mp.get_all_start_methods():
        pytest.skip("the patched write reaches the workers only through fork")
    src = tmp_path / "t.obj"
    src.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0.5\nf 1 2 3\nf 2 4 3\n")
    monkeypatch.setattr(process, "write_output", _dies_mid_write)
    out = tmp_path / "out"
    out.mkdir()
    tasks = [Task(i, str(src), str(out / f"o{i}.obj")) for i in range(2)]
    results = []
    with StopSignals() as signals:
        ProcessPool(2, signals).run(tasks, Job(smooth_shape, {"filter": "laplacian"}, BatchOptions()), results.append)
    assert sorted(r.status for r in results) == ["failed", "failed"]
    assert all("SIGKILL" in r.message for r in results), [r.message for r in results]
    assert os.listdir(out) == []  # no '.o0.obj.XXXXXXXX.tmp' left
