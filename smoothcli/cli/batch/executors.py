"""Executors: what runs the tasks of a batch, behind one interface.

An executor is made for one run by a factory registered under a name (``--executor NAME``), and has
one method::

    run(tasks, job, on_result) -> None

It runs ``job`` (a :class:`~smoothcli.cli.batch.process.Job`) on every task and calls
``on_result(result)`` in the calling process, once per task, as each one finishes (any order; the
runner puts the results back in source order). When ``on_result`` returns True (``--fail-fast``)
it starts no further task. A failure of one task is a Result, never an exception; ``run`` raises only
KeyboardInterrupt (Ctrl-C, or :class:`~smoothcli.cli.batch.signals.Terminated` for SIGTERM), after
stopping everything it started and leaving no temporary file. Writes of outputs happen under
``signals.writing()`` of the run's :class:`~smoothcli.cli.batch.signals.StopSignals` (in the process
that writes).

A factory is called as ``factory(opts, n_tasks, signals, callback=None)``: the batch options (``jobs``
and whatever the executor reads from them), the number of tasks it will get, the run's StopSignals,
and a per-iteration ``callback(i, n)`` for a single task (a progress bar; None when there is none).
The registry holds factories as ``"module:attribute"`` so that naming one imports nothing until it is
used (a local run never imports a cluster client): ``local`` (below) and ``dask``
(:mod:`smoothcli.cli.batch.dask_executor`).

Where the work runs: the local executors call ``job.run(task, signals, callback)`` (read, transform,
write). An executor whose workers do not see the client's files reads each source's bytes in the
client, has a worker compute ``job.run_bytes(task, data) -> (Result, bytes)`` (a Job, a Task and a
Result pickle), and writes the bytes to ``task.output`` atomically in the client, under
``signals.writing()``; a Result whose status is not OK has no bytes. An executor that waits on other
processes runs inside ``signals.supervising()``, so that Ctrl-C raises KeyboardInterrupt in its loop
(to cancel the outstanding work) instead of ending the process at once.
"""
from __future__ import annotations

import importlib
from typing import Callable, Protocol, Sequence

from smoothcli.cli.batch.tasks import BatchOptions, Result, Task, UsageProblem
from smoothcli.cli.options import default_jobs

# name -> "module:factory" (or the factory itself, see register_executor)
EXECUTORS: dict = {
    "local": "smoothcli.cli.batch.executors:local_executor",
    "dask": "smoothcli.cli.batch.dask_executor:dask_executor",
}


class Executor(Protocol):
    """Runs a batch's tasks (see the module's docstring for the contract)."""

    def run(self, tasks: Sequence[Task], job, on_result: Callable[[Result], bool]) -> None:
        ...


def register_executor(name: str, factory) -> None:
    """Make ``factory`` (a callable, or ``"module:attribute"`` imported when first used) the executor
    called ``name``."""
    EXECUTORS[name] = factory


def make_executor(opts: BatchOptions, n_tasks: int, signals, callback=None) -> Executor:
    """The executor ``opts.executor`` names, made for a run of ``n_tasks`` tasks.

    Raises
    ------
    UsageProblem
        No executor of that name.

    Examples
    --------
    >>> from smoothcli.cli.batch.signals import NO_SIGNALS
    >>> type(make_executor(BatchOptions(jobs=1), 5, NO_SIGNALS)).__name__
    'SerialExecutor'
    >>> make_executor(BatchOptions(executor="carrier-pigeon"), 5, NO_SIGNALS)
    Traceback (most recent call last):
    ...
    smoothcli.cli.batch.tasks.UsageProblem: unknown executor 'carrier-pigeon' (known: local, dask)
    """
    factory = EXECUTORS.get(opts.executor)
    if factory is None:
        raise UsageProblem(f"unknown executor {opts.executor!r} (known: {', '.join(EXECUTORS)})")
    if isinstance(factory, str):
        module, attribute = factory.split(":")
        factory = getattr(importlib.import_module(module), attribute)
    return factory(opts, n_tasks, signals, callback)


def set_threads(n: int) -> None:
    """Threads of the compiled kernel (silently nothing when it is absent)."""
    try:
        from smoothcli import backend as kernels
    except ImportError:
        return
    try:
        kernels.set_threads(n)
    except Exception:  # an accelerator that cannot take the count must not fail a run
        pass


class SerialExecutor:
    """The tasks one after the other in this process, the kernel with ``threads`` threads."""

    def __init__(self, signals, threads: int = 1, callback=None):
        self.signals, self.threads, self.callback = signals, threads, callback

    def run(self, tasks, job, on_result):
        set_threads(self.threads)
        for t in tasks:
            if on_result(job.run(t, self.signals, self.callback)):
                break


def local_executor(opts: BatchOptions, n_tasks: int, signals, callback=None) -> Executor:
    """This machine: one task in-process with every core for the kernel (and the per-iteration
    ``callback``); ``--jobs 1`` strictly serial (one kernel thread, the same numbers as workers);
    otherwise a pool of ``min(jobs, n_tasks, cores)`` forked worker processes, one kernel thread each, so the
    bytes written do not depend on ``--jobs``.

    Examples
    --------
    >>> from smoothcli.cli.batch.signals import NO_SIGNALS
    >>> one = local_executor(BatchOptions(jobs=2), 1, NO_SIGNALS)
    >>> type(one).__name__, one.threads
    ('SerialExecutor', 2)
    >>> pool = local_executor(BatchOptions(jobs=4), 3, NO_SIGNALS)
    >>> type(pool).__name__, pool.n_workers == min(3, default_jobs())
    ('ProcessPool', True)
    """
    if opts.scheduler or opts.shared_fs:
        raise UsageProblem(f"{'--scheduler' if opts.scheduler else '--shared-fs'} needs --executor dask")
    jobs = opts.jobs or default_jobs()
    if n_tasks == 1:
        return SerialExecutor(signals, threads=jobs, callback=callback)
    if jobs == 1:
        return SerialExecutor(signals, threads=1)
    from smoothcli.cli.batch.pool import ProcessPool

    # more workers than cores only add start-up and contention (--jobs 1000 on 150 files: 5x slower)
    return ProcessPool(min(jobs, n_tasks, default_jobs()), signals)
