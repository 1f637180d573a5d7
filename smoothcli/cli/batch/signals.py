"""Ctrl-C and SIGTERM during a batch: exit 130 / 143 and leave no partial or temporary file.

One :class:`StopSignals` object holds the state and installs the handlers for as long as it is
entered (``with StopSignals(prog) as signals:``), and restores the previous ones on leaving.

While an output is being written (``with signals.writing():``) the signal becomes an exception, so
that the atomic write removes its temporary file on the way out. At any other moment nothing is on
disk to clean up, and the process exits at once: Python may swallow an exception raised by a signal
handler (inside a weakref callback or ``__del__``, or a library's catch-all, e.g. during a JIT
compile), so the exit must not depend on it. Before such a hard exit the callbacks given to
:meth:`StopSignals.on_stop` run (progress bars hide the cursor until they are closed).

A process that supervises workers (the pool's parent, a cluster client) raises instead
(``with signals.supervising():``; its loop is plain Python) so that it can stop the workers; a second
signal exits at once. A worker process of the local pool has its own object, made with
``worker=True``: it exits at once unless it is writing, and then raises :class:`Terminated`.
"""
from __future__ import annotations

import contextlib
import os
import signal

from smoothcli.cli.output import ExitCode, err_line

STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})


class Terminated(KeyboardInterrupt):
    """Raised by the SIGTERM handler so that the same clean-up as Ctrl-C runs."""


def exit_code(e: KeyboardInterrupt) -> ExitCode:
    """143 for :class:`Terminated` (SIGTERM), 130 for any other KeyboardInterrupt (Ctrl-C).

    Examples
    --------
    >>> int(exit_code(Terminated())), int(exit_code(KeyboardInterrupt()))
    (143, 130)
    """
    return ExitCode.TERMINATED if isinstance(e, Terminated) else ExitCode.INTERRUPTED


def stop_message(prog: str, code: int) -> str:
    """The line a stopped batch ends with.

    Examples
    --------
    >>> stop_message("smoothcli taubin", 130)
    'smoothcli taubin: interrupted; no partial output left'
    """
    what = "terminated" if code == ExitCode.TERMINATED else "interrupted"
    return f"{prog}: {what}; no partial output left"


def install(handler) -> dict:
    """Install ``handler`` for SIGINT and SIGTERM (not where the shell ignores them); returns the old ones."""
    old = {}
    for sig in sorted(STOP_SIGNALS):
        try:
            current = signal.getsignal(sig)
            if current is not signal.SIG_IGN:
                old[sig] = signal.signal(sig, handler)
        except ValueError:  # not the main thread (embedded use): leave signals alone
            pass
    return old


def restore(old: dict) -> None:
    """Put back the handlers :func:`install` returned."""
    for sig, handler in old.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


@contextlib.contextmanager
def blocked():
    """SIGINT and SIGTERM held back for the block (e.g. while forking a worker, which installs its own
    handlers and then calls :func:`unblock`); one that arrived meanwhile is delivered on leaving."""
    mask = hasattr(signal, "pthread_sigmask")
    if mask:
        signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        if mask:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def unblock() -> None:
    """Let SIGINT and SIGTERM through again (in a child forked inside :func:`blocked`)."""
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


class StopSignals:
    """The SIGINT/SIGTERM handling of one batch run (see the module's docstring).

    Parameters
    ----------
    prog : str
        The program name of the stop message (``smoothcli taubin``).
    worker : bool
        A worker process of a pool: exit at once (128 + signal) unless writing, never print.

    Examples
    --------
    Outside a write, a signal ends the process at once; inside one it becomes an exception:

    >>> import os, signal
    >>> with StopSignals("smoothcli taubin") as signals:
    ...     try:
    ...         with signals.writing():
    ...             os.kill(os.getpid(), signal.SIGTERM)
    ...     except KeyboardInterrupt as e:
    ...         print(type(e).__name__, int(exit_code(e)))
    Terminated 143
    """

    def __init__(self, prog: str = "smoothcli", worker: bool = False):
        self.prog = prog
        self.worker = worker
        self.signalled = 0  # a signal already turned into an exception in this process
        self._writing = 0  # > 0 while an output is being written (a temporary file exists)
        self._supervising = False  # this process runs workers (a pool, a cluster client)
        self._on_stop = []
        self._previous = None

    def install(self) -> "StopSignals":
        """Install the handlers for good (a worker process, which ends with them in place)."""
        self._previous = install(self._on_worker_signal if self.worker else self._on_signal)
        return self

    def __enter__(self) -> "StopSignals":
        return self.install()

    def __exit__(self, *exc) -> bool:
        if self._previous is not None:
            restore(self._previous)
            self._previous = None
        return False

    @contextlib.contextmanager
    def writing(self):
        """An output's temporary file exists during the block: a signal raises instead of exiting."""
        self._writing += 1
        try:
            yield
        finally:
            self._writing -= 1

    @contextlib.contextmanager
    def supervising(self):
        """This process runs workers during the block: the first signal raises (so that the workers
        are stopped and their temporary files removed), a second one exits at once."""
        self._supervising = True
        try:
            yield
        finally:
            self._supervising = False

    def on_stop(self, callback) -> None:
        """Call ``callback()`` before a hard exit (a failing callback does not stop the exit)."""
        self._on_stop.append(callback)

    def _on_signal(self, signum, frame):
        code = ExitCode.TERMINATED if signum == signal.SIGTERM else ExitCode.INTERRUPTED
        if not self._writing and (not self._supervising or self.signalled):
            for callback in list(self._on_stop):
                with contextlib.suppress(Exception):
                    callback()
            with contextlib.suppress(Exception):
                err_line(stop_message(self.prog, code))
            os._exit(code)
        self.signalled = signum
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()

    def _on_worker_signal(self, signum, frame):
        if not self._writing:
            os._exit(128 + signum)  # reading or computing: nothing on disk to clean up
        raise Terminated()  # writing: atomic_write removes its temporary file, then the worker exits


class _NoSignals:
    def writing(self):
        return contextlib.nullcontext()


# The guard of code that runs where no StopSignals is installed (a library call, a test, a remote
# worker): ``writing()`` does nothing.
NO_SIGNALS = _NoSignals()
