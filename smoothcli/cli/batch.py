"""The cp-like batch engine shared by every command that reads shapes and writes shapes.

API for command authors
-----------------------
::

    from smoothcli.cli.batch import BatchOptions, run_batch

    @click.command()
    @sources_dest                      # SOURCE... DEST
    @batch_options                     # -f --glob --jobs --skip-existing --fail-fast -q --debug --report
    @click.option("--sigma", ...)
    def noise(sources, dest, sigma, **kw):
        opts = BatchOptions.pop_from(kw, command="noise")   # takes the batch options out of kw
        params = {"sigma": sigma, ...}                     # JSON-able: recorded in --report
        sys.exit(run_batch(sources, dest, noise_transform, params, opts))

``run_batch(sources, dest, transform, params, opts) -> int`` (the exit code: 0 every file done, 1 some
file failed, 2 usage error, 130 interrupted, 143 terminated).

``transform(shape, **params) -> Shape`` must be a module-level function (worker processes get it by
reference) that never mutates its input. If it accepts a ``callback`` keyword, single-file runs pass
``callback(i, n)`` for a per-iteration progress bar. It signals problems by raising
``smoothcli.errors.InputError(None, "problem")`` (this file cannot be processed: the batch adds the
file name, exit 1) or ``ParameterError`` (a parameter does not fit this file: exit 2). Any other
exception is reported as one line too (traceback only with ``--debug``). ``warnings.warn`` in a
transform (``UserWarning`` and subclasses) is printed once per distinct message as ``note: ...``.
Validate parameters *before* calling ``run_batch`` (a bad value must fail with exit 2 before any file
is touched). A command line that cannot run as a whole (below) raises ``click.UsageError`` inside a
click command (usage line, exit 2); called outside click, ``run_batch`` prints ``Error: ...`` and
returns 2.

``--report FILE`` writes a JSON list, one object per file in source order: ``source``, ``output``,
``command``, ``parameters`` (``params`` with a trailing ``_`` dropped from names, e.g. ``lambda``),
``status`` (``ok``, ``skipped``, ``failed``, ``usage``; ``error`` holds the line of a failure), and for
written files ``metrics`` = ``smoothcli.analysis.metrics.compare(source, output)`` with its keys repeated at the
top level (``volume_ratio`` ...). Metrics are computed in the worker that holds both shapes.

Progress: a rich bar on stderr, only when stderr is a terminal and not ``-q``: files done for a batch,
iterations for one file that runs longer than half a second. Results and reports go to stdout (``-``),
everything else to stderr; a batch ends with a one-line summary unless ``-q``.

Signals: Ctrl-C exits 130, SIGTERM 143, with no partial or temporary file: during a write the signal
becomes an exception that the atomic write cleans up after; at any other moment the process exits at
once (workers too). Workers are stopped with the parent and die with it (Linux ``PR_SET_PDEATHSIG``).

Sources and destinations (like ``cp``)
--------------------------------------
- One source file and DEST not an existing directory (and not ending in ``/``): DEST is the output file.
- Otherwise DEST is a directory (created): each source file goes to ``DEST/<name>``, each source
  directory's tree is mirrored under DEST (files chosen by ``--glob``, default every supported
  extension; hidden files are skipped).
- ``-`` is stdin (``-f/--format`` required) or stdout (format: ``-f``, else the source's).
- Refused with exit 2 before anything is written: DEST equal to a source, DEST inside a source
  directory being walked, two sources mapping to the same output, an output extension that no writer
  knows.

Per file: read -> transform -> ``write_shape`` (atomic: temp file + rename), failures collected and
printed one line each (``path: problem``) on stderr at the end. ``--jobs N``: several files run in N
forked worker processes (each kernel single-threaded, so the bytes do not depend on N); one file runs
in-process with N kernel threads. A worker that dies (segfault, ``os._exit``) fails only the file it
held; a new worker takes its place.
"""
from __future__ import annotations

import contextlib
import functools
import inspect
import json
import os
import re
import signal
import sys
import time
import traceback
import warnings
from dataclasses import dataclass, field

from smoothcli.cli.options import default_jobs
from smoothcli.cli.output import one_line
from smoothcli.errors import InputError, ParameterError, SmoothcliError

STDIO = "-"
OK, SKIPPED, FAILED, USAGE = "ok", "skipped", "failed", "usage"
# Exit codes
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INT, EXIT_TERM = 0, 1, 2, 130, 143
BATCH_KEYS = ("format", "glob", "jobs", "skip_existing", "fail_fast", "quiet", "debug", "report")


class UsageProblem(SmoothcliError):
    """A command line that cannot run as a whole (exit 2, nothing written)."""


class Terminated(KeyboardInterrupt):
    """Raised by the SIGTERM handler so that the same clean-up as Ctrl-C runs."""


@dataclass
class BatchOptions:
    """The batch options of a command (see ``options.batch_options``)."""

    format: str | None = None
    glob: tuple = ()
    jobs: int | None = None
    skip_existing: bool = False
    fail_fast: bool = False
    quiet: bool = False
    debug: bool = False
    report: str | None = None
    command: str = ""

    @classmethod
    def pop_from(cls, kwargs: dict, command: str = "") -> "BatchOptions":
        """Take the batch options out of a click command's ``kwargs`` (they are removed from it)."""
        return cls(command=command, **{k: kwargs.pop(k) for k in BATCH_KEYS if k in kwargs})


@dataclass
class Task:
    index: int
    source: str  # path, or "-" for stdin
    output: str  # path, or "-" for stdout
    in_format: str | None = None
    out_format: str | None = None


@dataclass
class Result:
    index: int
    status: str
    message: str = ""
    report: dict | None = None
    notes: list = field(default_factory=list)
    trace: str = ""


def _display(path: str) -> str:
    return "<stdin>" if path == STDIO else path


# ---------------------------------------------------------------------------------------------- plan
def _supported_extensions():
    from smoothcli.io import SUPPORTED_EXTENSIONS

    return {e.lower().lstrip(".") for e in SUPPORTED_EXTENSIONS}


def _ext(path: str) -> str:
    return os.path.splitext(path)[1].lower().lstrip(".")


@functools.lru_cache(maxsize=64)
def _glob_regex(pattern: str):
    """Shell-style glob as a regex over '/'-separated paths: ``*`` and ``?`` stop at '/', ``**``
    crosses directories (``**/`` also matches no directory at all)."""
    out, i, n = [], 0, len(pattern)
    while i < n:
        c = pattern[i]
        if pattern.startswith("**/", i):
            out.append("(?:.*/)?")
            i += 3
            continue
        if pattern.startswith("**", i):
            out.append(".*")
            i += 2
            continue
        if c == "*":
            out.append("[^/]*")
        elif c == "?":
            out.append("[^/]")
        elif c == "[":
            j = i + 1
            j += j < n and pattern[j] == "!"
            j += j < n and pattern[j] == "]"  # a leading ']' is a member, not the end
            k = pattern.find("]", j)
            if k < 0:
                out.append(re.escape(c))
                i += 1
                continue
            body = pattern[i + 1:k]
            body = "^" + body[1:] if body.startswith("!") else body
            out.append("[" + body.replace("\\", "\\\\") + "]")
            i = k + 1
            continue
        else:
            out.append(re.escape(c))
        i += 1
    return re.compile("".join(out) + r"\Z")


def _matches(rel: str, patterns, exts) -> bool:
    """Whether the file at relative path ``rel`` is taken: by --glob (a pattern with '/' matches the
    whole relative path, one without matches the file name at any depth), else by its extension.

    Examples
    --------
    >>> _matches("sub/deep/d.ply", ("sub/*",), ()), _matches("sub/c.off", ("sub/*",), ())
    (False, True)
    >>> _matches("sub/deep/d.ply", ("**/*.ply",), ()), _matches("d.ply", ("**/*.ply",), ())
    (True, True)
    >>> _matches("scan_01.obj", ("scan_[0-9]?.obj",), ()), _matches("a.PLY", (), {"ply"})
    (True, True)
    """
    if not patterns:
        return _ext(rel) in exts
    name = rel.rsplit("/", 1)[-1]
    return any(_glob_regex(p).match(rel if "/" in p else name) for p in patterns)


def supported_files(root: str):
    """Every supported, non-hidden file under ``root`` (full paths, sorted): what ``info`` and
    ``metrics`` take from a folder, the same files a batch takes without ``--glob``."""
    return [os.path.join(root, rel) for rel in _walk(root, (), _supported_extensions())]


def _walk(root: str, patterns, exts):
    """Relative paths (with '/') of the files under ``root`` that the batch takes, sorted."""
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in filenames:
            if name.startswith("."):
                continue  # hidden files, and temporary files of writes in progress
            rel = os.path.relpath(os.path.join(dirpath, name), root).replace(os.sep, "/")
            if _matches(rel, patterns, exts):
                found.append(rel)
    return sorted(found)


def _inside(path: str, root: str) -> bool:
    path, root = os.path.realpath(path), os.path.realpath(root)
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


class _Identities:
    """The files a batch reads, for an O(1) "is this output one of them?" (same inode, or same path)."""

    def __init__(self, paths):
        self.inodes, self.paths = {}, {}
        for p in paths:
            with contextlib.suppress(OSError):
                st = os.stat(p)
                self.inodes[(st.st_dev, st.st_ino)] = p
            self.paths[os.path.normcase(os.path.realpath(p))] = p

    def find(self, path):
        """The source that ``path`` is (through links, '..', hard links), or None."""
        with contextlib.suppress(OSError):
            st = os.stat(path)
            if (st.st_dev, st.st_ino) in self.inodes:
                return self.inodes[(st.st_dev, st.st_ino)]
        return self.paths.get(os.path.normcase(os.path.realpath(path)))


def plan(sources, dest, opts: BatchOptions):
    """Turn the command line into tasks; returns ``(tasks, missing, single)``.

    ``missing`` lists sources that do not exist (per-file failures, like cp); ``single`` is True when
    DEST is one output file (or stdout). Raises UsageProblem for command lines that must not run.
    """
    sources = list(sources)
    if not sources:
        raise UsageProblem("no SOURCE given")
    if sources.count(STDIO) > 1:
        raise UsageProblem("'-' (standard input) can be given once")
    if STDIO in sources and opts.format is None:
        raise UsageProblem("reading standard input ('-') needs -f/--format (e.g. -f ply)")
    if dest != STDIO and STDIO in sources and len(sources) == 1 and os.path.isdir(dest):
        raise UsageProblem(f"{dest} is a directory: with SOURCE '-', DEST must be a file or '-'")

    dest_is_dir = dest != STDIO and (
        len(sources) > 1 or os.path.isdir(dest) or dest.endswith(("/", os.sep))
        or any(s != STDIO and os.path.isdir(s) for s in sources))
    if dest == STDIO and (len(sources) > 1 or os.path.isdir(sources[0])):
        raise UsageProblem("DEST '-' (standard output) takes exactly one SOURCE file")
    if dest_is_dir and STDIO in sources:
        raise UsageProblem("SOURCE '-' cannot be combined with other sources or a DEST directory")
    if dest_is_dir and os.path.exists(dest) and not os.path.isdir(dest):
        raise UsageProblem(f"{dest} is not a directory (several sources or a source directory need one)")

    exts = _supported_extensions()
    tasks, missing = [], []
    for src in sources:
        if src == STDIO:
            tasks.append(Task(len(tasks), STDIO, dest, in_format=opts.format))
            continue
        if os.path.isdir(src):
            if _inside(dest, src):
                raise UsageProblem(f"DEST {dest} is inside the source directory {src}: choose another")
            for rel in _walk(src, opts.glob, exts):
                tasks.append(Task(len(tasks), os.path.join(src, *rel.split("/")),
                                  os.path.join(dest, *rel.split("/"))))
        elif os.path.exists(src):
            out = os.path.join(dest, os.path.basename(src.rstrip("/" + os.sep))) if dest_is_dir else dest
            tasks.append(Task(len(tasks), src, out))
        else:
            missing.append(src)

    from smoothcli.io import format_of

    inputs = _Identities([t.source for t in tasks if t.source != STDIO])
    seen = {}
    for t in tasks:
        if t.output == STDIO:
            t.out_format = opts.format
            if t.out_format is None:
                try:
                    t.out_format = format_of(t.source) if t.source != STDIO else opts.format
                except InputError:
                    raise UsageProblem(f"{t.source}: unknown format; name the output's with -f") from None
            continue
        try:
            format_of(t.output)
        except InputError as e:
            raise UsageProblem(f"{t.output}: {e.problem}") from None
        same = inputs.find(t.output)
        if same is not None:
            raise UsageProblem(f"{t.output}: destination is the same file as source {same}; refusing to "
                               "overwrite an input")
        key = os.path.normcase(os.path.realpath(t.output))
        if key in seen:
            raise UsageProblem(f"{t.output}: written by both {seen[key]} and {t.source}")
        seen[key] = t.source
    return tasks, missing, not dest_is_dir


# ------------------------------------------------------------------------------------- signals
# Ctrl-C and SIGTERM stop the run with exit 130 / 143 and leave no partial or temporary file. While an
# output is being written the signal becomes an exception, so that the atomic write removes its
# temporary file on the way out. Otherwise nothing is on disk to clean up, and the process exits at
# once: Python may swallow an exception raised by a signal handler (inside a weakref callback or
# __del__, or a library's catch-all, e.g. during a JIT compile), so the exit must not depend on it.
# The parent of a worker pool raises instead (its loop is plain Python) so that it can stop the workers.
class _State:
    writing = 0  # > 0 while an output is being written (a temporary file exists)
    signalled = 0  # a signal already turned into an exception in this process
    pool = False  # the parent is running a worker pool
    prog = "smoothcli"
    bars: list = []  # live progress bars, closed before a hard exit (they hide the cursor)


@contextlib.contextmanager
def _writing():
    _State.writing += 1
    try:
        yield
    finally:
        _State.writing -= 1


def _stop_message(code: int) -> str:
    return f"{_State.prog}: {'terminated' if code == EXIT_TERM else 'interrupted'}; no partial output left"


def _parent_signal(signum, frame):
    code = EXIT_TERM if signum == signal.SIGTERM else EXIT_INT
    if not _State.writing and (not _State.pool or _State.signalled):
        for bar in list(_State.bars):
            with contextlib.suppress(Exception):
                bar.close()
        with contextlib.suppress(Exception):
            _echo(_stop_message(code))
        os._exit(code)
    _State.signalled = signum
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _worker_signal(signum, frame):
    if not _State.writing:
        os._exit(128 + signum)  # reading or computing: nothing on disk to clean up
    raise Terminated()  # writing: atomic_write removes its temporary file, then the worker exits


def _install(handler):
    """Install ``handler`` for SIGINT and SIGTERM (not where the shell ignores them); returns the old ones."""
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            current = signal.getsignal(sig)
            if current is not signal.SIG_IGN:
                old[sig] = signal.signal(sig, handler)
        except ValueError:  # not the main thread (embedded use): leave signals alone
            pass
    return old


def _restore(old):
    for sig, handler in old.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


# ----------------------------------------------------------------------------------------- one file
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


def _accepts_callback(transform) -> bool:
    try:
        sig = inspect.signature(transform)
    except (TypeError, ValueError):
        return False
    return "callback" in sig.parameters or any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values())


def _json_safe(x):
    """Metrics and parameters as plain JSON: numpy scalars/arrays to Python, NaN/inf to null."""
    import math

    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if hasattr(x, "tolist") and not isinstance(x, (str, bytes)):
        return _json_safe(x.tolist())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, (bool, int, str)):
        return x
    return str(x)


def report_parameters(params: dict) -> dict:
    """Parameters as recorded in --report: engine keywords without the trailing underscore."""
    return _json_safe({k.rstrip("_"): v for k, v in params.items()})


def process(task: Task, transform, params: dict, opts: BatchOptions, callback=None) -> Result:
    """Read, transform and write one file; never raises except KeyboardInterrupt/SystemExit.

    Examples
    --------
    >>> import os, tempfile
    >>> from smoothcli.cli.commands.smooth import smooth_shape
    >>> d = tempfile.mkdtemp()
    >>> res = process(Task(0, os.path.join(d, "nope.ply"), os.path.join(d, "out.ply")), smooth_shape,
    ...               {"filter": "taubin"}, BatchOptions())
    >>> res.status, res.message.endswith("nope.ply: no such file")
    ('failed', True)
    """
    from smoothcli.io import read_shape, write_shape

    res = Result(task.index, OK)
    name = _display(task.source)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if task.source == STDIO:
                shape = read_shape(sys.stdin.buffer, format=task.in_format)
            else:
                shape = read_shape(task.source)
            kw = dict(params)
            if callback is not None:
                kw["callback"] = callback
            out = transform(shape, **kw)
            with _writing():
                if task.output == STDIO:
                    write_shape(out, sys.stdout.buffer, format=task.out_format)
                    sys.stdout.buffer.flush()
                else:
                    parent = os.path.dirname(task.output)
                    if parent:
                        os.makedirs(parent, exist_ok=True)
                    write_shape(out, task.output)
            if opts.report:
                res.report = _report_entry(task, shape, out, params, opts)
        res.notes = [str(w.message) for w in caught
                     if opts.debug or issubclass(w.category, UserWarning)]
    except Exception as e:  # every failure of one file becomes one line; the batch goes on
        res.status, res.message = _classify(e, name, task)
        if opts.debug and not isinstance(e, (InputError, ParameterError)):
            res.trace = traceback.format_exc()
    return res


def _classify(e: Exception, name: str, task: Task):
    """(status, one-line message) of a failure."""
    if isinstance(e, ParameterError):
        return USAGE, f"{name}: {one_line(e)}"
    if isinstance(e, InputError):
        return FAILED, f"{e.path}: {e.problem}" if e.path else f"{name}: {e.problem}"
    if isinstance(e, BrokenPipeError):
        return FAILED, f"{_display(task.output)}: broken pipe"
    if isinstance(e, OSError):
        return FAILED, f"{e.filename or name}: {e.strerror or one_line(e)}"
    if isinstance(e, MemoryError):
        return FAILED, f"{name}: out of memory"
    # a bug or an unforeseen input: one line, never a traceback (unless --debug)
    return FAILED, f"{name}: {type(e).__name__}: {one_line(e)}"


def _report_entry(task, shape, out, params, opts) -> dict:
    entry = {"source": _display(task.source), "output": "<stdout>" if task.output == STDIO else task.output,
             "command": opts.command, "parameters": report_parameters(params)}
    try:
        from smoothcli.analysis.metrics import compare

        metrics = _json_safe(compare(shape, out))
        entry["metrics"] = metrics
        for k, v in metrics.items():
            entry.setdefault(k, v)
    except Exception as e:  # the output is written and fine; only its measurement failed
        entry["metrics"] = None
        entry["metrics_error"] = f"{type(e).__name__}: {one_line(e)}"
    return entry


# ------------------------------------------------------------------------------------ worker pool
# The parent's ends of the workers' pipes. A forked worker inherits copies of them and closes them
# first thing: otherwise a worker would keep its own pipe (and its siblings') open after the parent
# died, and wait for a task forever instead of seeing end-of-file.
_PARENT_ENDS: list = []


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


def _worker_main(conn, transform, params, opts, parent_pid):
    """Worker process: take tasks from ``conn`` one at a time and send back their Result."""
    try:
        _install(_worker_signal)
        if hasattr(signal, "pthread_sigmask"):
            signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # blocked by the parent's fork
        for c in _PARENT_ENDS:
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
            conn.send(process(task, transform, params, opts))
    except KeyboardInterrupt as e:  # the atomic write has cleaned up; the parent reports the rest
        os._exit(EXIT_TERM if isinstance(e, Terminated) else EXIT_INT)
    except (BrokenPipeError, OSError):
        return  # the parent has gone


def _death_message(exitcode) -> str:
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
    def __init__(self, ctx, transform, params, opts):
        self.conn, self._child = ctx.Pipe(duplex=True)
        _PARENT_ENDS.append(self.conn)
        self.proc = ctx.Process(target=_worker_main, args=(self._child, transform, params, opts, os.getpid()),
                                daemon=True)
        self.task = None

    def start(self):
        """Fork the worker with SIGINT/SIGTERM blocked: it installs its own handlers before taking them."""
        sys.stdout.flush()  # a forked child would flush the parent's buffered output a second time
        sys.stderr.flush()
        mask = hasattr(signal, "pthread_sigmask")
        if mask:
            signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            self.proc.start()
        finally:
            self._child.close()
            if mask:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # a pending Ctrl-C lands here
        return self

    def _forget(self):
        if self.conn in _PARENT_ENDS:
            _PARENT_ENDS.remove(self.conn)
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


def _run_pool(tasks, n_workers, transform, params, opts, on_result):
    """Run tasks on ``n_workers`` processes; a worker's death fails only the task it held."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else "spawn")  # fork: workers start in ~1 ms
    pending = list(reversed(tasks))
    workers = []
    stop = False
    _State.pool = True
    try:
        for _ in range(n_workers):
            workers.append(_Worker(ctx, transform, params, opts))  # listed before it runs: killable
            workers[-1].start()
        while True:
            for i, w in enumerate(workers):
                if w.task is None and pending and not stop:
                    if not w.proc.is_alive():  # exited between tasks: replace before handing it work
                        w.kill()
                        workers[i] = w = _Worker(ctx, transform, params, opts)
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
                    res = Result(w.task.index, FAILED,
                                 f"{_display(w.task.source)}: {_death_message(w.proc.exitcode)}")
                    w.kill()
                    workers[i] = _Worker(ctx, transform, params, opts)
                    workers[i].start()
                else:
                    w.task = None
                if on_result(res):
                    stop = True
    except BaseException:
        _kill_all(workers)
        raise
    finally:
        _State.pool = False
    for w in workers:
        w.stop()


# ------------------------------------------------------------------------------------- progress
class _Progress:
    """A rich progress bar on stderr, only when stderr is a terminal and not --quiet."""

    def __init__(self, enabled: bool, total: int | None, label: str, delay: float = 0.0):
        self.enabled, self.total, self.label, self.delay = enabled, total, label, delay
        self.t0 = time.monotonic()
        self.bar = None
        self.task = None
        self.shown = 0.0

    def _start(self, total):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        # auto_refresh=False: no refresh thread, so forking a replacement worker stays safe
        self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TimeRemainingColumn(), console=Console(stderr=True), transient=True,
                            auto_refresh=False)
        self.bar.start()
        _State.bars.append(self)
        self.task = self.bar.add_task(self.label, total=total)

    def update(self, done: int, total: int | None = None, description: str | None = None):
        if not self.enabled:
            return
        now = time.monotonic()
        end = total if total is not None else self.total
        if now - self.shown < 0.1 and (end is None or done < end):
            return  # at most ten redraws a second: a fast iteration loop must not pay for drawing
        self.shown = now
        if self.bar is None:
            if time.monotonic() - self.t0 < self.delay:
                return
            self._start(total if total is not None else self.total)
        kw = {"completed": done}
        if total is not None:
            kw["total"] = total
        if description is not None:
            kw["description"] = description
        self.bar.update(self.task, **kw)
        self.bar.refresh()

    def callback(self, i, n):
        self.update(i, n)

    def close(self):
        if self.bar is not None:
            bar, self.bar = self.bar, None
            if self in _State.bars:
                _State.bars.remove(self)
            bar.stop()


# ------------------------------------------------------------------------------------ the batch
def _prog(opts) -> str:
    return f"smoothcli {opts.command}" if opts.command else "smoothcli"


def _echo(msg: str) -> None:
    sys.stderr.write(msg.rstrip("\n") + "\n")
    sys.stderr.flush()


def run_batch(sources, dest, transform, params: dict, opts: BatchOptions) -> int:
    """Apply ``transform`` to every source and write the results; returns the exit code.

    Parameters
    ----------
    sources : sequence of str
        Files, directories, or ``"-"`` (stdin).
    dest : str
        Output file, directory, or ``"-"`` (stdout).
    transform : callable
        Module-level ``transform(shape, **params) -> Shape``.
    params : dict
        Keyword arguments of ``transform`` (JSON-able; recorded in ``--report``).
    opts : BatchOptions

    Returns
    -------
    int
        0 every file done, 1 some file failed, 2 usage error, 130 interrupted (SIGINT), 143 (SIGTERM).

    Examples
    --------
    >>> import os, tempfile
    >>> from smoothcli.cli.batch import BatchOptions, run_batch
    >>> from smoothcli.cli.commands.smooth import smooth_shape
    >>> d = tempfile.mkdtemp()
    >>> with open(os.path.join(d, "t.obj"), "w") as f:
    ...     _ = f.write("v 0 0 0\\nv 1 0 0\\nv 0 1 0\\nv 1 1 0.5\\nf 1 2 3\\nf 2 4 3\\n")
    >>> run_batch([os.path.join(d, "t.obj")], os.path.join(d, "out.obj"), smooth_shape,
    ...           {"filter": "laplacian", "iterations": 2}, BatchOptions(jobs=1, quiet=True))
    0
    >>> os.path.exists(os.path.join(d, "out.obj"))
    True
    """
    _State.signalled, _State.prog = 0, _prog(opts)
    previous = _install(_parent_signal)
    try:
        return _run(sources, dest, transform, params, opts)
    except Terminated:
        _echo(_stop_message(EXIT_TERM))
        return EXIT_TERM
    except KeyboardInterrupt:
        _echo(_stop_message(EXIT_INT))
        return EXIT_INT
    finally:
        _restore(previous)


def _run(sources, dest, transform, params, opts):
    import click

    try:
        tasks, missing, single = plan(sources, dest, opts)
        if opts.report == STDIO and any(t.output == STDIO for t in tasks):
            raise UsageProblem("--report - and DEST - both want standard output: send one to a file")
    except UsageProblem as e:
        if click.get_current_context(silent=True) is not None:
            raise click.UsageError(str(e)) from None  # click prints the usage line and exits 2
        _echo(f"Error: {e}")
        return EXIT_USAGE

    results: dict[int, Result] = {}
    failures = [f"{m}: no such file or directory" for m in missing]
    if opts.fail_fast and failures:
        tasks = []
    todo = []
    for t in tasks:
        if opts.skip_existing and t.output != STDIO and os.path.exists(t.output):
            results[t.index] = Result(t.index, SKIPPED)
        else:
            todo.append(t)

    tasks_by_index = {t.index: t for t in tasks}
    jobs = opts.jobs or default_jobs()
    interactive = not opts.quiet and sys.stderr.isatty()
    notes_seen = set()
    done = [len(results)]
    progress = _Progress(interactive and len(tasks) > 1, len(tasks), opts.command or "smoothing")

    def on_result(res: Result) -> bool:
        results[res.index] = res
        for note in res.notes:
            if note not in notes_seen:
                notes_seen.add(note)
                if not opts.quiet:
                    if progress.bar is not None:
                        progress.bar.console.print(f"note: {note}", markup=False, highlight=False)
                    else:
                        _echo(f"note: {note}")
        done[0] += 1
        progress.update(done[0], description=os.path.basename(_display(tasks_by_index[res.index].source)))
        return opts.fail_fast and res.status in (FAILED, USAGE)

    try:
        if len(todo) == 1:
            # One file: in-process, the kernel gets every core; a progress bar for long runs.
            set_threads(jobs)
            label = os.path.basename(_display(todo[0].source))
            bar = _Progress(interactive and len(tasks) == 1, None, label, delay=0.5)
            cb = bar.callback if interactive and _accepts_callback(transform) else None
            try:
                on_result(process(todo[0], transform, params, opts, callback=cb))
            finally:
                bar.close()
        elif jobs == 1:
            set_threads(1)  # strictly serial, same numbers as the workers
            for t in todo:
                if on_result(process(t, transform, params, opts)):
                    break
        else:
            _preload(opts)
            _run_pool(todo, min(jobs, len(todo)), transform, params, opts, on_result)
    finally:
        progress.close()

    for t in tasks:
        r = results.get(t.index)
        if r is not None and r.status in (FAILED, USAGE):
            if r.trace:
                _echo(r.trace.rstrip())
            failures.append(r.message)
    for line in failures:
        _echo(line)

    if opts.report:
        _write_report(opts.report, tasks, results, params, opts)
    n_ok = sum(r.status == OK for r in results.values())
    n_skip = sum(r.status == SKIPPED for r in results.values())
    if not single and not opts.quiet:
        msg = f"{_prog(opts)}: {n_ok} written"
        msg += f", {n_skip} skipped (exist)" if n_skip else ""
        msg += f", {len(failures)} failed" if failures else ""
        if not tasks and not missing:
            msg = f"{_prog(opts)}: no shape files found in {', '.join(sources)}"
        _echo(msg)
    if any(r.status == USAGE for r in results.values()):
        return EXIT_USAGE
    return EXIT_FAILED if failures else EXIT_OK


def _preload(opts):
    """Import what every worker needs before forking, so that no worker pays for it again."""
    import smoothcli.filters  # noqa: F401  (scipy.sparse and the engine: every transform uses them)
    import smoothcli.io  # noqa: F401

    try:
        import smoothcli.backend  # noqa: F401
    except ImportError:
        pass

    if opts.report:
        import smoothcli.analysis.metrics  # noqa: F401


def _write_report(path, tasks, results, params, opts):
    entries = []
    for t in tasks:
        r = results.get(t.index)
        if r is None:
            continue  # not started (--fail-fast)
        if r.status == OK and r.report is not None:
            entry = dict(r.report)
            entry["status"] = OK
        else:
            entry = {"source": _display(t.source), "output": "<stdout>" if t.output == STDIO else t.output,
                     "command": opts.command, "parameters": report_parameters(params), "status": r.status}
            if r.status in (FAILED, USAGE):
                entry["error"] = r.message
        entries.append(entry)
    text = json.dumps(entries, indent=2, allow_nan=False) + "\n"
    if path == STDIO:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    from smoothcli.io import atomic_write

    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    with _writing(), atomic_write(path, "w", encoding="utf-8") as f:
        f.write(text)
