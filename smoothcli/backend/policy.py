"""Which back end runs a job, and on how many threads: the one place where smoothcli decides.

``numba``
    The compiled kernels of :mod:`smoothcli.backend._numba` (the optional ``fast`` extra), one row
    block per thread.
``scipy``
    scipy's sparse products, or numpy alone for small jobs (so that a batch of small files never
    imports scipy, about 0.2 s, most of a small file's run).

numba is imported lazily, and only for a job of at least ``NUMBA_SIZE`` coordinates (or after
:func:`warm_up`), so a batch of small files never imports it.
``SMOOTHCLI_BACKEND=scipy`` forces the fallback, ``SMOOTHCLI_BACKEND=numba`` uses the compiled
kernels whatever the size.

Threads are Python threads, each running a compiled kernel on its own block of rows with the GIL
released; they live for one call. numba's threading layer (OpenMP or TBB) is never started, so the
library changes nothing in its host process: no environment variable, no numba thread count, no
OpenMP runtime that would abort a forked child (``--jobs`` workers are forked).
"""
from __future__ import annotations

import glob
import os
import sys
import threading

import numpy as np

from smoothcli.errors import ParameterError

__all__ = ["ENV_BACKEND", "choose_backend", "warm_up", "set_threads", "get_threads", "backend_info"]

ENV_BACKEND = "SMOOTHCLI_BACKEND"

# Which back end a job takes depends on its size only, never on timings or on the process's history,
# so that the same call gives the same bits wherever it runs (a file of a batch, whichever worker
# takes it) -- and not on the number of passes: on one mesh a longer job then never takes less time
# than a shorter one (numba's passes are faster, so switching to it at some pass count would make
# the next count quicker). Without warm_up(), numba runs from this many coordinates (rows x columns):
# there, its one-off cost in a fresh process (import + loading the cached kernels, ``_COSTS``) is at
# most about half a default job (Taubin, 10 iterations, with the build), and it is repaid by about 30
# iterations; every later job of the process runs 2-3x faster. See bench/kernel.py's path figures.
NUMBA_SIZE = 1_000_000
NUMBA_SIZE_UNCACHED = 8_000_000  # ... when the kernels must be compiled (no cache on disk): seconds
_COSTS = {  # seconds, one-off, measured in fresh processes (bench/kernel.py cold_figures)
    "import": 0.2,  # `import numba`
    "load": 0.3,  # loading the cached kernels a filter uses
    "compile": 4.0,  # compiling them when no cache exists (first run, read-only install)
}
# After warm_up(), numba runs from this many rows (below, its call overhead dominates); row blocks
# run on all threads from this many rows (below, waking the other threads costs more than it saves),
# or from the second number for a single sweep, which also starts and joins its threads (0.2 ms).
MIN_ROWS_WARM = 2000
MIN_ROWS_PARALLEL = 20000
MIN_ROWS_PARALLEL_ONCE = 100_000


class _State:
    lock = threading.Lock()
    kernels = None  # the module of compiled kernels, once loaded
    error = None  # why numba is unusable (import or compile failure), or None
    cached = None  # whether numba could cache the machine code on disk
    threads = None  # requested thread count (None: all cores)
    warm = False  # warm_up() loaded the kernels: numba from MIN_ROWS_WARM rows


def mode():
    """``SMOOTHCLI_BACKEND``: 'auto' (the default, also for an unknown value), 'numba' or 'scipy'."""
    value = os.environ.get(ENV_BACKEND, "auto").strip().lower() or "auto"
    return value if value in ("auto", "numba", "scipy") else "auto"


def numba_available():
    """Whether numba can be used: installed, and not broken or disabled by an earlier failure."""
    if _State.error is not None:
        return False
    if _State.kernels is not None:
        return True
    if "numba" in sys.modules:
        return sys.modules["numba"] is not None
    import importlib.util

    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):
        return False


def cache_present():
    """Whether numba's cache index of the pass kernel sits in __pycache__ (its in-tree location)."""
    here = os.path.dirname(os.path.abspath(__file__))
    return bool(glob.glob(os.path.join(here, "__pycache__", "_numba.csr_rows-*.nbi")))


def switch_cost():
    """Seconds a fresh process pays to switch to the compiled kernels (import, then load or compile)."""
    return _COSTS["import"] + (_COSTS["load"] if cache_present() else _COSTS["compile"])


def choose_backend(n, passes, d=3, build=False):
    """The back end for a job of ``passes`` passes over ``n`` rows of ``d`` columns: 'numba' or 'scipy'.

    ``build=True`` counts an edge-pattern build too (what a filter call does): pass the answer to the
    build and the passes alike, so that one back end serves both. The answer depends on the size
    ``n x d`` only (numba from ``NUMBA_SIZE`` coordinates, or from ``MIN_ROWS_WARM`` rows after
    :func:`warm_up`), on ``SMOOTHCLI_BACKEND`` and on numba being installed: not on ``passes``
    (except that no pass and no build is no job), so a longer job on a mesh never takes less time
    than a shorter one, and never on timings or on what the process ran before.

    Examples
    --------
    >>> choose_backend(100, 20)  # 100 vertices, 10 Taubin iterations: never worth importing numba
    'scipy'
    """
    n, d = int(n), int(d)
    use = mode()
    if use == "scipy" or (int(passes) == 0 and not build) or not numba_available():
        return "scipy"
    if use == "numba":
        return "numba"
    if n < MIN_ROWS_WARM:
        return "scipy"
    if _State.warm:
        return "numba"
    return "numba" if n * d >= (NUMBA_SIZE if cache_present() else NUMBA_SIZE_UNCACHED) else "scipy"


def kernels():
    """The compiled kernels (a module), or None when numba is missing or broken; loads once."""
    if _State.kernels is not None or _State.error is not None:
        return _State.kernels
    with _State.lock:
        if _State.kernels is None and _State.error is None:
            try:
                import importlib

                k = importlib.import_module("smoothcli.backend._numba")
                _State.kernels, _State.cached = k, k.cached()
            except Exception as exc:  # ImportError, or a broken numba/llvmlite install
                _State.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
    return _State.kernels


def disable(exc):
    """Give up numba for the rest of the process after a compile or runtime failure."""
    _State.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
    _State.kernels = None


# --------------------------------------------------------------------------------------------------
# Threads


def set_threads(n=None):
    """Set the number of threads of the compiled kernels (None: all cores, the default).

    Use 1 inside worker processes that already share the cores (``--jobs``).

    Examples
    --------
    >>> set_threads(1)
    >>> get_threads()
    1
    >>> set_threads(None)
    """
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"threads must be a positive integer or None (all cores), got {n!r}")
        n = int(n)
    _State.threads = n


def get_threads():
    """Number of threads the compiled kernels use (the request, capped by the cores).

    Examples
    --------
    >>> get_threads() >= 1
    True
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores if _State.threads is None else min(_State.threads, cores)


def blocks(n, once=False):
    """Row blocks to run in parallel for ``n`` rows: 1 (serial) for small problems or one thread.
    ``once``: for a single sweep over the rows (its threads start and end with it), not many passes."""
    threads = get_threads()
    return 1 if threads == 1 or n < (MIN_ROWS_PARALLEL_ONCE if once else MIN_ROWS_PARALLEL) else threads


def bounds(n, count):
    """Row bounds of ``count`` blocks over ``n`` rows: block t is ``bounds[t] <= i < bounds[t + 1]``."""
    return [t * n // count for t in range(count + 1)]


class Team:
    """``count`` row blocks run at once: block 0 on the calling thread, the others on threads that
    live for the ``with`` statement (none for one block). ``run(job)`` calls ``job(t)`` for every
    block ``t`` and returns when all are done, raising the first exception any of them raised.

    Examples
    --------
    >>> out = [0, 0, 0]
    >>> with Team(3) as team:
    ...     team.run(lambda t: out.__setitem__(t, t * t))
    >>> out
    [0, 1, 4]
    """

    def __init__(self, count):
        self.count = int(count)
        self._job = None
        self._errors = []
        self._go = [threading.Semaphore(0) for _ in range(self.count - 1)]
        self._done = threading.Semaphore(0)
        self._threads = []

    def __enter__(self):
        for t in range(1, self.count):
            th = threading.Thread(target=self._serve, args=(t,), name=f"smoothcli-block-{t}", daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def _serve(self, t):
        while True:
            self._go[t - 1].acquire()
            job = self._job
            if job is None:
                return
            try:
                job(t)
            except BaseException as exc:  # handed to the caller by run()
                self._errors.append(exc)
            finally:
                self._done.release()

    def run(self, job):
        self._job = job
        for go in self._go:
            go.release()
        try:
            job(0)
        finally:
            for _ in self._go:  # the other blocks still read and write the caller's arrays: wait
                self._done.acquire()
            errors, self._errors = self._errors, []
        if errors:
            raise errors[0]

    def __exit__(self, *exc):
        self._job = None
        for go in self._go:
            go.release()
        for th in self._threads:
            th.join()
        return False


def in_blocks(count, job):
    """``job(t)`` for t in range(count), one block per thread (see :class:`Team`)."""
    with Team(count) as team:
        team.run(job)


# --------------------------------------------------------------------------------------------------
# Public state


def warm_up():
    """Load the compiled kernels now (numba's import and cached machine code, about half a second
    once), so that every later job of this process from ``MIN_ROWS_WARM`` rows uses them; returns the
    back end in use, 'numba' or 'scipy'.

    Without it, only jobs from ``NUMBA_SIZE`` coordinates load and use them (a small job never pays
    that cost), so a long-running process (a server, a notebook, a benchmark) that will smooth many
    meshes should call this once. Results change only in the last bits (the back ends sum in
    different orders).

    Examples
    --------
    >>> warm_up() in ("numba", "scipy")
    True
    """
    if mode() != "scipy" and kernels() is not None:
        _State.warm = True
    return "numba" if mode() != "scipy" and numba_available() else "scipy"


def backend_info():
    """State of the back ends, for ``--verbose`` output and bug reports (a dict).

    Examples
    --------
    >>> sorted(backend_info())
    ['available', 'cached', 'error', 'loaded', 'mode', 'numba', 'threads', 'warm']
    """
    numba = sys.modules.get("numba")
    return {"mode": mode(), "numba": getattr(numba, "__version__", None), "available": numba_available(),
            "loaded": _State.kernels is not None, "warm": _State.warm, "cached": _State.cached,
            "error": _State.error, "threads": get_threads()}
