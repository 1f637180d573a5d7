"""The Dask executor (``--executor dask``): the tasks of a batch on a Dask distributed cluster.

Where the cluster comes from, first found wins: ``--scheduler tcp://HOST:PORT``, the environment
variable ``SMOOTHCLI_SCHEDULER``, Dask's own configuration (``scheduler-address``, e.g.
``DASK_SCHEDULER_ADDRESS``); else a ``LocalCluster`` of ``--jobs`` worker processes on the loopback
(no dashboard) for the length of the run.

By default the workers need nothing of the client's filesystem: the client reads each source's bytes
and ships them, a worker runs :meth:`~smoothcli.cli.batch.process.Job.run_bytes` (parse, transform,
serialise), and the client writes the returned bytes atomically (temp file and rename, as a local
run), so a worker that dies mid-task leaves nothing half-written and Dask reruns its task elsewhere.
With ``--shared-fs`` a worker runs :meth:`~smoothcli.cli.batch.process.Job.run` on the paths (every
worker must see the client's paths). Each task runs the kernel on one thread, like the workers of the
local pool, so the bytes are those of a local run.

No more than a few tasks per worker are in flight at a time (sources are read as tasks are
submitted, not all at once), and results are handed to the runner as they complete
(``distributed.as_completed``): the progress bar, ``--fail-fast`` and ``--report`` work as locally.
Ctrl-C cancels the outstanding tasks and closes the cluster (exit 130). ``distributed`` is imported
only here, when the executor is made: local runs and ``--help`` never import it.
"""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import uuid

from smoothcli.cli.batch.executors import set_threads
from smoothcli.cli.batch.process import read_bytes, recording, write_bytes
from smoothcli.cli.batch.tasks import (
    FAILED,
    OK,
    STDIO,
    BatchOptions,
    Result,
    Task,
    UsageProblem,
    display,
    display_output,
)
from smoothcli.cli.options import default_jobs
from smoothcli.cli.output import err_line, one_line

SCHEDULER_ENV = "SMOOTHCLI_SCHEDULER"
INSTALL_HINT = "pip install 'smoothcli[dask]'"
CONNECT_TIMEOUT = 10.0  # seconds to reach a scheduler before giving up (exit 2, never a hang)
RETRIES = 2  # reruns of a task whose worker raised (a task whose worker died is rerun by the scheduler)
IN_FLIGHT_PER_WORKER = 2  # tasks submitted ahead per worker: each holds its source's bytes in memory


class SchedulerUnreachable(UsageProblem):
    """The scheduler cannot be reached (or the local cluster cannot start): exit 2, nothing written."""


def import_distributed():
    """The ``distributed`` module, or a :class:`UsageProblem` naming the extra that brings it."""
    try:
        import distributed
    except ImportError:
        raise UsageProblem(f"--executor dask needs Dask distributed: {INSTALL_HINT}") from None
    return distributed


def scheduler_address(opts: BatchOptions) -> str | None:
    """The scheduler to connect to: ``--scheduler``, else ``$SMOOTHCLI_SCHEDULER``, else Dask's
    configuration; None for a cluster of this machine's own.

    Examples
    --------
    >>> import os
    >>> os.environ.pop(SCHEDULER_ENV, None) and None
    >>> scheduler_address(BatchOptions(executor="dask", scheduler="tcp://10.0.0.5:8786"))
    'tcp://10.0.0.5:8786'
    """
    if opts.scheduler:
        return opts.scheduler
    if os.environ.get(SCHEDULER_ENV):
        return os.environ[SCHEDULER_ENV]
    import dask.config

    return dask.config.get("scheduler-address", None) or None


def local_cluster(distributed, n_workers: int, debug: bool = False):
    """A LocalCluster of ``n_workers`` single-thread worker processes on the loopback, no dashboard.

    Its nannies start the workers without Dask's ``MALLOC_TRIM_THRESHOLD_``: setting it at all turns
    off glibc's adaptive mmap threshold, so that every large array is mapped and unmapped afresh, and
    smoothing a 160k-vertex mesh took 2x as long on such a worker (bench/dask_batch.py)."""
    import dask.config

    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        return distributed.LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1", scheduler_port=0,
            dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},  # health routes
            silence_logs=logging.DEBUG if debug else logging.CRITICAL)


def check_address(address: str) -> None:
    """Raise ValueError for a scheduler address Dask cannot parse (before a Client is made of it: a
    half-made Client takes 20 s to give up on it)."""
    from distributed.comm import get_address_host_port, parse_address

    protocol, _ = parse_address(address)
    if protocol in ("tcp", "tls"):
        get_address_host_port(address)


def absolute(task: Task) -> Task:
    """``task`` with absolute paths (``--shared-fs``: what the workers open)."""
    return dataclasses.replace(task, **{k: os.path.abspath(getattr(task, k)) for k in ("source", "output")
                                       if getattr(task, k) != STDIO})


def relabel(res: Result, ran: Task, task: Task) -> Result:
    """``res`` of ``ran`` (``task`` with absolute paths) naming the files as ``task`` does, as a local
    run's messages and report do.

    Examples
    --------
    >>> t = Task(0, "in/a.ply", "out/a.ply")
    >>> r = relabel(Result(0, "failed", os.path.abspath("in/a.ply") + ": no faces"), absolute(t), t)
    >>> r.message
    'in/a.ply: no faces'
    """
    for k in ("source", "output"):
        long, short = getattr(ran, k), getattr(task, k)
        if long != short:
            res.message = res.message.replace(long, short)
            if res.report is not None and k in res.report:
                res.report[k] = display(short) if k == "source" else display_output(short)
    return res


def run_on_worker(job, task, data):
    """What a worker runs for one task: ``(Result, output bytes or None)``; with ``data`` None
    (``--shared-fs``) the worker reads and writes the paths itself and returns no bytes."""
    set_threads(1)  # as the local pool's workers: the bytes must not depend on the worker's cores
    if data is None:
        return job.run(task), None
    return job.run_bytes(task, data)


@contextlib.contextmanager
def quiet_logs(debug: bool):
    """Dask's log lines (a worker lost, a task rescheduled) off stderr unless ``--debug``: the
    batch reports what became of every file itself."""
    logger = logging.getLogger("distributed")
    level = logger.level
    if not debug:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


class DaskExecutor:
    """An executor (see :mod:`smoothcli.cli.batch.executors`) on a Dask cluster.

    Parameters
    ----------
    address : str or None
        The scheduler's address; None starts a ``LocalCluster`` of ``n_workers`` processes.
    n_workers : int
        Workers of the local cluster (ignored with an address).
    signals : StopSignals
    shared_fs : bool
        Workers read and write the paths themselves.
    debug : bool
        Dask's own log lines on stderr.

    Examples
    --------
    >>> from smoothcli.cli.batch.signals import NO_SIGNALS
    >>> ex = DaskExecutor("tcp://127.0.0.1:8786", 2, NO_SIGNALS)  # nothing is contacted yet
    >>> ex.address, ex.shared_fs
    ('tcp://127.0.0.1:8786', False)
    """

    def __init__(self, address, n_workers, signals, shared_fs=False, debug=False):
        self.address, self.n_workers, self.signals = address, n_workers, signals
        self.shared_fs, self.debug = shared_fs, debug

    @contextlib.contextmanager
    def client(self):
        """A connected ``distributed.Client`` (and the local cluster it owns), closed on leaving."""
        distributed = import_distributed()
        cluster = None
        try:
            if self.address is None:
                cluster = local_cluster(distributed, self.n_workers, self.debug)
            else:
                check_address(self.address)
            client = distributed.Client(cluster if cluster is not None else self.address,
                                        timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (KeyboardInterrupt, SystemExit):
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()
            raise
        except Exception as e:
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()
            if self.address is None:
                problem = f"cannot start a local Dask cluster: {one_line(e)}"
            elif isinstance(e, OSError):  # refused or silent: distributed retries until the timeout
                problem = f"cannot reach the Dask scheduler at {self.address} within {CONNECT_TIMEOUT:g} s"
            else:
                problem = f"cannot use the Dask scheduler address {self.address!r}: {one_line(e)}"
            raise SchedulerUnreachable(problem) from None
        try:
            yield client
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=CONNECT_TIMEOUT)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=CONNECT_TIMEOUT)

    def run(self, tasks, job, on_result):
        with self.signals.supervising(), quiet_logs(self.debug), self.client() as client:
            self._run(client, tasks, job, on_result)

    def _run(self, client, tasks, job, on_result):
        from distributed import as_completed

        workers = self._workers(client)
        if workers == 0 and not job.opts.quiet:  # tasks wait for a worker to join: say so, not a silent hang
            err_line(f"note: the Dask scheduler at {self.address} has no workers yet; the files wait for one")
        window = IN_FLIGHT_PER_WORKER * max(1, workers or self.n_workers)
        pending = iter(tasks)
        running = {}  # future -> task
        done = as_completed(loop=client.loop)
        run_id = uuid.uuid4().hex[:8]
        try:
            stop = False
            while True:
                while not stop and len(running) < window:
                    task = next(pending, None)
                    if task is None:
                        break
                    future = self._submit(client, job, task, run_id)
                    if isinstance(future, Result):  # its source could not be read here
                        stop = on_result(future)
                        continue
                    running[future] = task
                    done.add(future)
                if not running:
                    break
                future = next(done)
                task = running.pop(future)
                if on_result(self._collect(future, task, job)):
                    stop = True
                if stop:
                    break
        except BaseException:
            client.cancel(list(running), force=True)
            raise
        if running:  # --fail-fast
            client.cancel(list(running), force=True)

    def map_ordered(self, fn, items, arguments):
        """``fn(*arguments(item))`` on the cluster for every item, yielding ``(item, outcome)`` in the
        items' order: ``outcome`` is what ``fn`` returned, or the exception (not raised) that
        ``arguments(item)`` raised here (a file that cannot be read) or the cluster gave (it gave up on
        the task). ``arguments`` is called as each task is submitted, a few per worker ahead of the
        results. Closing the generator (or Ctrl-C) cancels what is still outstanding."""
        from collections import deque

        with quiet_logs(self.debug), self.client() as client:
            window = IN_FLIGHT_PER_WORKER * max(1, self._workers(client) or self.n_workers)
            queue = deque()  # (item, future or exception)
            items = iter(items)
            try:
                while True:
                    for item in items:
                        try:
                            queue.append((item, client.submit(fn, *arguments(item), pure=False, retries=RETRIES)))
                        except Exception as e:
                            queue.append((item, e))
                        if len(queue) >= window:
                            break
                    if not queue:
                        return
                    item, future = queue.popleft()
                    if isinstance(future, Exception):
                        yield item, future
                        continue
                    try:
                        outcome = future.result()
                    except Exception as e:
                        outcome = e
                    yield item, outcome
            finally:
                client.cancel([f for _, f in queue if not isinstance(f, Exception)], force=True)

    def _workers(self, client) -> int:
        """Workers the scheduler has now (``n_workers`` when it cannot say)."""
        try:
            return len(client.scheduler_info(n_workers=-1).get("workers", {}))
        except Exception:
            return self.n_workers

    def _submit(self, client, job, task, run_id):
        """The future of ``task`` on the cluster, or its failed Result when its source cannot be read."""
        data, remote_task = None, task
        if self.shared_fs and STDIO not in (task.source, task.output):
            remote_task = absolute(task)  # a worker's working directory is not the client's
        else:  # stdin and stdout are the client's, whatever the workers share
            res = Result(task.index, OK)
            with recording(res, task, job.opts):
                data = read_bytes(task)
            if res.status != OK:
                return res
        return client.submit(run_on_worker, job, remote_task, data, key=f"smoothcli-{run_id}-{task.index}",
                             pure=False, retries=RETRIES)

    def _collect(self, future, task, job) -> Result:
        """The Result of a finished future, its output written (atomically, here) when it has one.
        With a shared filesystem the workers write the outputs: a worker killed mid-write (SIGKILL,
        the OOM killer) leaves its temporary file, removed here once the task is over (no attempt of
        it is writing any more)."""
        try:
            try:
                res, payload = future.result()
            except Exception as e:  # the cluster gave up on it (workers died on it every time, cancelled)
                return Result(task.index, FAILED, f"{display(task.source)}: Dask: {type(e).__name__}: {one_line(e)}")
        finally:
            if self.shared_fs and task.output != STDIO:
                from smoothcli.io.atomic import remove_leftovers

                remove_leftovers(absolute(task).output)
        if payload is not None:
            with recording(res, task, job.opts):
                write_bytes(task, payload, self.signals)
            if res.status != OK:
                res.report = None
        return relabel(res, absolute(task), task)


def dask_executor(opts: BatchOptions, n_tasks: int, signals, callback=None) -> DaskExecutor:
    """The executor of ``--executor dask`` (registered in
    :data:`~smoothcli.cli.batch.executors.EXECUTORS`).

    Raises
    ------
    UsageProblem
        ``distributed`` is not installed (the message names the extra).

    Nothing is contacted until :meth:`DaskExecutor.run`.
    """
    import_distributed()
    jobs = opts.jobs or default_jobs()
    return DaskExecutor(scheduler_address(opts), max(1, min(jobs, n_tasks)), signals,
                        shared_fs=opts.shared_fs, debug=opts.debug)
