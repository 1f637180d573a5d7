"""Processing one task: read the source, transform the shape, write the output atomically, and the
task's :class:`Result` (status, one-line message, notes, report entry).

The steps are separate, so that an executor can run them in different places: the process pool runs
:meth:`Job.run` (read, transform, write) in a worker; an executor whose workers do not share the
filesystem (Dask) reads the source's bytes itself, has a worker run :meth:`Job.run_bytes` (parse,
transform, serialise: no file touched), and writes the returned bytes atomically itself. Both give the
same bytes. Whatever fails, a task becomes one Result: a failure of one file never stops the batch.
"""
from __future__ import annotations

import contextlib
import errno
import inspect
import io
import sys
import warnings
from dataclasses import dataclass

from smoothcli.cli.batch.report import written_entry
from smoothcli.cli.batch.signals import NO_SIGNALS
from smoothcli.cli.batch.tasks import FAILED, OK, STDIO, USAGE, BatchOptions, Result, Task, display
from smoothcli.cli.output import one_line
from smoothcli.errors import InputError, ParameterError


def read_source(task: Task):
    """The shape ``task`` reads (its file, or stdin in ``task.in_format``)."""
    from smoothcli.io import read_shape

    if task.source == STDIO:
        return read_shape(sys.stdin.buffer, format=task.in_format)
    return read_shape(task.source)


def write_output(task: Task, shape, guard=NO_SIGNALS) -> None:
    """Write ``shape`` to ``task.output`` atomically (creating its folder), or to stdout; a signal
    during the write leaves no temporary file (``guard``: the run's StopSignals)."""
    from smoothcli.io import write_shape

    with guard.writing():
        if task.output == STDIO:
            if sys.stdout is None:
                raise OSError(errno.EBADF, "standard output is closed", "<stdout>")
            if _is_terminal(sys.stdout):
                _write_text_to_terminal(shape, task)
                return
            write_shape(shape, sys.stdout.buffer, format=task.out_format, encoding=task.encoding)
            sys.stdout.buffer.flush()
        else:
            from smoothcli.io.atomic import make_parents

            make_parents(task.output)
            write_shape(shape, task.output, encoding=task.encoding)


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _write_text_to_terminal(shape, task: Task) -> None:
    """Write to a terminal only what is text: binary PLY or STL would garble it (as gzip, refuse it
    with a hint); an ASCII encoding is written as usual."""
    from smoothcli.io import write_shape

    buffer = io.BytesIO()
    write_shape(shape, buffer, format=task.out_format, encoding=task.encoding)
    data = buffer.getvalue()
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("<stdout>", f"is a terminal: binary {task.out_format.upper()} is not written there "
                                     "(redirect it: > out.ply or | ...; or ask for text: --ascii where "
                                     "the command has it)") from None
    sys.stdout.buffer.write(data)
    sys.stdout.buffer.flush()


def read_bytes(task: Task) -> bytes:
    """All bytes of ``task.source`` (a regular file, or stdin), for a worker that cannot read it;
    the same one-line errors as reading the shape (missing, a directory, unreadable).

    Examples
    --------
    >>> read_bytes(Task(0, "/nonexistent/a.ply", "o.ply"))
    Traceback (most recent call last):
    ...
    smoothcli.errors.InputError: /nonexistent/a.ply: no such file
    """
    from smoothcli.io.sources import read_path, stat_path

    if task.source == STDIO:
        return sys.stdin.buffer.read()
    return read_path(task.source, stat_path(task.source, format_given=False), None)


def write_bytes(task: Task, data: bytes, guard=NO_SIGNALS) -> None:
    """Write ``data`` (the bytes :func:`encode` gave) to ``task.output`` as :func:`write_output`
    writes a shape: atomically, creating its folder, or to stdout; the same one-line errors."""
    from smoothcli.io.atomic import atomic_write, make_parents
    from smoothcli.io.sources import os_problem

    with guard.writing():
        if task.output == STDIO:
            sys.stdout.buffer.write(data)
            sys.stdout.buffer.flush()
            return
        make_parents(task.output)
        try:
            with atomic_write(task.output) as f:
                f.write(data)
        except OSError as e:
            raise InputError(task.output, os_problem(e, task.output, writing=True)) from None


def decode(task: Task, data: bytes):
    """The shape in ``data``, the bytes of ``task.source`` (read elsewhere); errors name the source."""
    from smoothcli.io import format_of, read_shape

    stream = io.BytesIO(data)
    stream.name = display(task.source)  # read_shape names the file in its messages by the stream's name
    return read_shape(stream, format=task.in_format or format_of(task.source))


def encode(task: Task, shape) -> bytes:
    """The bytes :func:`write_output` would write for ``shape`` (to be written elsewhere)."""
    from smoothcli.io import format_of, write_shape

    stream = io.BytesIO()
    write_shape(shape, stream, format=task.out_format or format_of(task.output), encoding=task.encoding)
    return stream.getvalue()


def classify(e: Exception, task: Task):
    """``(status, one-line message)`` of the failure ``e`` of ``task``.

    Examples
    --------
    >>> classify(ParameterError("pinned index 99 >= 42 vertices"), Task(0, "a.ply", "o.ply"))
    ('usage', 'a.ply: pinned index 99 >= 42 vertices')
    >>> classify(InputError(None, "NaN or infinite vertex coordinates"), Task(0, "-", "o.ply"))
    ('failed', '<stdin>: NaN or infinite vertex coordinates')
    >>> classify(ZeroDivisionError("division by zero"), Task(0, "a.ply", "o.ply"))
    ('failed', 'a.ply: ZeroDivisionError: division by zero')
    """
    name = display(task.source)
    if isinstance(e, ParameterError):
        return USAGE, f"{name}: {one_line(e)}"
    if isinstance(e, InputError):
        return FAILED, f"{e.path}: {e.problem}" if e.path else f"{name}: {e.problem}"
    if isinstance(e, BrokenPipeError):
        return FAILED, f"{display(task.output)}: broken pipe"
    if isinstance(e, OSError):
        return FAILED, f"{e.filename or name}: {e.strerror or one_line(e)}"
    if isinstance(e, MemoryError):
        return FAILED, f"{name}: out of memory"
    # a bug or an unforeseen input: one line, never a traceback (unless --debug)
    return FAILED, f"{name}: {type(e).__name__}: {one_line(e)}"


@contextlib.contextmanager
def recording(res: Result, task: Task, opts: BatchOptions):
    """Run the block as the processing of ``task``: the warnings it gives become ``res.notes``
    (UserWarnings; every warning with ``--debug``), and an exception becomes ``res.status`` and
    ``res.message`` (and ``res.trace`` with ``--debug``) instead of propagating. KeyboardInterrupt and
    SystemExit propagate.

    Examples
    --------
    >>> res = Result(0, "ok")
    >>> with recording(res, Task(0, "a.ply", "o.ply"), BatchOptions()):
    ...     warnings.warn("a curve has no cotangents")
    ...     raise InputError(None, "no faces")
    >>> res.status, res.message, res.notes
    ('failed', 'a.ply: no faces', [])
    """
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield res
        res.notes = [str(w.message) for w in caught if opts.debug or issubclass(w.category, UserWarning)]
    except BrokenPipeError:
        if task.output == STDIO:
            raise  # the reader of our stdout has gone (| head): the run ends quietly (run_batch)
        res.status, res.message = FAILED, f"{display(task.output)}: broken pipe"
    except Exception as e:  # every failure of one file becomes one line; the batch goes on
        res.status, res.message = classify(e, task)
        if opts.debug and not isinstance(e, (InputError, ParameterError)):
            import traceback

            res.trace = traceback.format_exc()


@dataclass(frozen=True)
class Job:
    """What a batch does to every task: ``transform(shape, **params) -> Shape`` under ``opts``.

    ``transform`` must be a module-level function (worker processes get it by reference) that never
    mutates its input. A Job is picklable, so an executor can send it to another process or machine.
    """

    transform: object
    params: dict
    opts: BatchOptions

    @property
    def accepts_callback(self) -> bool:
        """Whether ``transform`` takes ``callback(i, n)`` (a per-iteration progress bar)."""
        try:
            sig = inspect.signature(self.transform)
        except (TypeError, ValueError):
            return False
        return "callback" in sig.parameters or any(
            p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values())

    def _takes(self, name) -> bool:
        try:
            return name in inspect.signature(self.transform).parameters
        except (TypeError, ValueError):
            return False

    def apply(self, shape, callback=None, task=None):
        """The transformed shape (pure: no file is read or written). A transform with a ``file_key``
        keyword gets the path of ``task``'s file relative to its source directory (None for a file named
        on the command line): ``noise`` derives each file's seed from it."""
        kw = dict(self.params)
        if callback is not None:
            kw["callback"] = callback
        if task is not None and self._takes("file_key"):
            kw["file_key"] = task.key
        return self.transform(shape, **kw)

    def run(self, task: Task, guard=NO_SIGNALS, callback=None) -> Result:
        """Read, transform and write one file; never raises except KeyboardInterrupt/SystemExit.

        Examples
        --------
        >>> import os, tempfile
        >>> from smoothcli.cli.commands.smooth import smooth_shape
        >>> d = tempfile.mkdtemp()
        >>> job = Job(smooth_shape, {"filter": "taubin"}, BatchOptions())
        >>> res = job.run(Task(0, os.path.join(d, "nope.ply"), os.path.join(d, "out.ply")))
        >>> res.status, res.message.endswith("nope.ply: no such file")
        ('failed', True)
        """
        res = Result(task.index, OK)
        with recording(res, task, self.opts):
            shape = read_source(task)
            out = self.apply(shape, callback, task)
            if self.opts.report:  # measured before the write: an output on disk always has its row ready
                res.report = written_entry(task, shape, out, self.params, self.opts)
            write_output(task, out, guard)
        return res

    def run_bytes(self, task: Task, data: bytes):
        """Transform the bytes of one source into the bytes of its output, touching no file: what a
        worker that does not see the client's files runs. Returns ``(Result, bytes or None)``; the
        bytes are those :meth:`run` writes, None when the task failed. Never raises except
        KeyboardInterrupt/SystemExit.

        Examples
        --------
        >>> from smoothcli.cli.commands.smooth import smooth_shape
        >>> obj = b"v 0 0 0\\nv 1 0 0\\nv 0 1 0\\nv -1 0 0\\nv 0 -1 0\\nf 1 2 3\\nf 1 3 4\\nf 1 4 5\\nf 1 5 2\\n"
        >>> job = Job(smooth_shape, {"filter": "laplacian", "iterations": 1, "boundary": "free"}, BatchOptions())
        >>> res, out = job.run_bytes(Task(0, "star.obj", "smooth.obj"), obj)
        >>> res.status, out.decode().splitlines()[1]
        ('ok', 'v 0.5 0.0 0.0')
        >>> res, out = job.run_bytes(Task(0, "star.obj", "smooth.obj"), b"v 0 0 0\\nf 1 2 3\\n")
        >>> res.status, res.message.startswith("star.obj: face 1"), out
        ('failed', True, None)
        """
        res = Result(task.index, OK)
        payload = None
        with recording(res, task, self.opts):
            shape = decode(task, data)
            out = self.apply(shape, task=task)
            payload = encode(task, out)
            if self.opts.report:
                res.report = written_entry(task, shape, out, self.params, self.opts)
        return res, payload if res.status == OK else None

    def preload(self) -> None:
        """Import what every task needs, before forking workers, so that no worker pays for it again."""
        import smoothcli.filters  # noqa: F401  (scipy.sparse and the engine: every transform uses them)
        import smoothcli.io  # noqa: F401

        try:
            import smoothcli.backend  # noqa: F401
        except ImportError:
            pass

        if self.opts.report:
            import smoothcli.analysis.metrics  # noqa: F401
