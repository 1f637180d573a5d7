"""The local process pool: tasks on N forked worker processes, one task at a time each.

A worker that dies (segfault, ``os._exit``) fails only the task it held, and a new worker takes its
place. Workers are stopped with the parent and die with it (Linux ``PR_SET_PDEATHSIG``). Each worker
runs the kernel on one thread, so the bytes written do not depend on the number of workers.
"""
from __future__ import annotations

import gc
import os
import signal
import sys

from smoothcli.cli.batch.executors import set_threads
from smoothcli.cli.batch.signals import StopSignals, blocked, exit_code, unblock
from smoothcli.cli.batch.tasks import FAILED, STDIO, Result, display


def _die_with_parent():
    """Linux: ask the kernel to send SIGTERM to this worker when the parent dies (best effort)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker_main(conn, job, parent_pid, parent_ends):
    """Worker process: take tasks from ``conn`` one at a time and send back their Result."""
    try:
        guard = StopSignals(worker=True).install()  # never restored: the process ends with the loop
        unblock()  # blocked by the parent around the fork
        # A forked worker inherits the parent's ends of every worker's pipe: closed first thing, or it
        # would keep its own pipe open after the parent died and wait for a task forever.
        for c in parent_ends:
            c.close()
        _die_with_parent()
        if os.getppid() != parent_pid:
            return  # the parent died before the death signal was armed
        set_threads(1)  # workers share the cores; one thread each keeps the bytes independent of --jobs
        while True:
            try:
                task = conn.recv()
            except EOFError:
                return
            if task is None:
                return
            conn.send(job.run(task, guard))
    except KeyboardInterrupt as e:  # the atomic write has cleaned up; the parent reports the rest
        os._exit(exit_code(e))
    except (BrokenPipeError, OSError):
        return  # the parent has gone


def death_message(exitcode) -> str:
    """Why a worker's task failed, from its exit code (negative: the signal that killed it).

    Examples
    --------
    >>> death_message(-11)
    'worker process died (SIGSEGV) while processing this file'
    >>> death_message(3)
    'worker process exited with status 3 while processing this file'
    """
    if exitcode is None:
        return "worker process vanished"
    if exitcode < 0:
        try:
            sig = signal.Signals(-exitcode).name
        except ValueError:
            sig = f"signal {-exitcode}"
        return f"worker process died ({sig}) while processing this file"
    return f"worker process exited with status {exitcode} while processing this file"


class _Worker:
    def __init__(self, ctx, job, parent_ends):
        self.conn, self._child = ctx.Pipe(duplex=True)
        self._parent_ends = parent_ends
        parent_ends.append(self.conn)
        # fork: the child inherits parent_ends as it is now; spawn: a fresh process holds none of them
        ends = parent_ends if ctx.get_start_method() == "fork" else []
        self.proc = ctx.Process(target=_worker_main, args=(self._child, job, os.getpid(), ends), daemon=True)
        self.task = None

    def start(self):
        """Fork the worker with SIGINT/SIGTERM blocked: it installs its own handlers before taking them."""
        sys.stdout.flush()  # a forked child would flush the parent's buffered output a second time
        sys.stderr.flush()
        with blocked():  # a pending Ctrl-C lands when leaving
            try:
                self.proc.start()
            finally:
                self._child.close()
        return self

    def _forget(self):
        if self.conn in self._parent_ends:
            self._parent_ends.remove(self.conn)
        self.conn.close()

    def stop(self, timeout=2.0):
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.proc.join(timeout)
        self.kill()

    def kill(self):
        if self.proc.pid is None:  # never started
            self._forget()
            return
        if self.proc.is_alive():
            self.proc.terminate()  # SIGTERM: the worker raises, cleans its temp file, exits
            self.proc.join(2.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self._forget()


def _kill_all(workers):
    for w in workers:  # signal every worker first, then wait: they clean up in parallel
        if w.proc.pid is not None and w.proc.is_alive():
            w.proc.terminate()
    for w in workers:
        w.kill()


class ProcessPool:
    """An executor (see :mod:`smoothcli.cli.batch.executors`) of ``n_workers`` worker processes."""

    def __init__(self, n_workers: int, signals):
        self.n_workers, self.signals = n_workers, signals
        self._parent_ends = []  # this process's ends of the workers' pipes

    def run(self, tasks, job, on_result):
        import multiprocessing as mp
        from multiprocessing.connection import wait

        job.preload()
        gc.freeze()  # the workers share the parent's objects untouched: no collection copies their pages
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("fork" if "fork" in methods else "spawn")  # fork: workers start in ~1 ms

        def new_worker():
            return _Worker(ctx, job, self._parent_ends)

        pending = list(reversed(tasks))
        workers = []
        stop = False
        with self.signals.supervising():
            try:
                for _ in range(self.n_workers):
                    workers.append(new_worker())  # listed before it runs: killable
                    workers[-1].start()
                while True:
                    for i, w in enumerate(workers):
                        if w.task is None and pending and not stop:
                            if not w.proc.is_alive():  # exited between tasks: replace before handing it work
                                w.kill()
                                workers[i] = w = new_worker()
                                w.start()
                            w.task = pending.pop()
                            try:
                                w.conn.send(w.task)
                            except OSError:
                                pass  # it died just now: its sentinel fires below and the task is reported
                    busy = [w for w in workers if w.task is not None]
                    if not busy:
                        break
                    ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy]))
                    for i, w in enumerate(workers):
                        if w.task is None or (w.conn not in ready and w.proc.sentinel not in ready):
                            continue
                        res = None
                        try:
                            if w.conn.poll():
                                res = w.conn.recv()
                        except (EOFError, OSError):
                            res = None
                        if res is None:  # it died holding w.task
                            w.proc.join(1.0)
                            if w.task.output != STDIO:  # killed mid-write (SIGKILL): its temporary file stays
                                from smoothcli.io.atomic import remove_leftovers

                                remove_leftovers(w.task.output)
                            res = Result(w.task.index, FAILED,
                                         f"{display(w.task.source)}: {death_message(w.proc.exitcode)}")
                            w.kill()
                            workers[i] = new_worker()
                            workers[i].start()
                        else:
                            w.task = None
                        if on_result(res):
                            stop = True
            except BaseException:
                _kill_all(workers)
                raise
        for w in workers:
            w.stop()
