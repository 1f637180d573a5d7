"""What flows through a batch: its options, a task (one source to one output) and the task's result.

Tasks and results are plain picklable records: an executor may run a task in another process (the
process pool) or on another machine (Dask) and send its result back.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from smoothcli.errors import SmoothcliError

STDIO = "-"  # standard input as a SOURCE, standard output as DEST
# Result.status
OK, SKIPPED, FAILED, USAGE = "ok", "skipped", "failed", "usage"
# The keyword arguments of a click command that are batch options (see options.batch_options)
BATCH_KEYS = ("format", "glob", "jobs", "skip_existing", "update", "fail_fast", "quiet", "debug", "report", "executor",
              "scheduler", "shared_fs", "encoding", "to")
# Result.message of a skipped task: why it was skipped (--skip-existing, --update)
EXISTS, UP_TO_DATE = "exists", "up to date"


class UsageProblem(SmoothcliError):
    """A command line that cannot run as a whole (exit 2, nothing written)."""


@dataclass
class BatchOptions:
    """The batch options of a command (see ``options.batch_options``).

    ``executor`` names the executor in :data:`smoothcli.cli.batch.executors.EXECUTORS` that runs the
    tasks (``"local"``: in this process, or a pool of ``jobs`` worker processes; ``"dask"``: a Dask
    cluster at ``scheduler``, whose workers read and write the files themselves with ``shared_fs``).
    ``update``: skip an output that is not older than its source (``make``, ``cp -u``). ``encoding``:
    the writers' encoding (``"ascii"`` or ``"binary"`` for PLY and STL; None keeps the source's).
    ``to``: the format of the outputs written into a DEST directory (their extension replaced; None
    keeps each source's).
    """

    format: str | None = None
    glob: tuple = ()
    jobs: int | None = None
    skip_existing: bool = False
    update: bool = False
    fail_fast: bool = False
    quiet: bool = False
    debug: bool = False
    report: str | None = None
    command: str = ""
    executor: str = "local"
    scheduler: str | None = None
    shared_fs: bool = False
    encoding: str | None = None
    to: str | None = None

    @classmethod
    def pop_from(cls, kwargs: dict, command: str = "") -> "BatchOptions":
        """Take the batch options out of a click command's ``kwargs`` (they are removed from it).

        Examples
        --------
        >>> kw = {"jobs": 2, "quiet": True, "sigma": 0.3}
        >>> opts = BatchOptions.pop_from(kw, command="noise")
        >>> kw, opts.jobs, opts.quiet, opts.command, opts.executor
        ({'sigma': 0.3}, 2, True, 'noise', 'local')
        """
        return cls(command=command, **{k: kwargs.pop(k) for k in BATCH_KEYS if k in kwargs})

    @property
    def prog(self) -> str:
        """The program name in messages: ``smoothcli taubin``."""
        return f"smoothcli {self.command}" if self.command else "smoothcli"


@dataclass
class Task:
    """One file of a batch: read ``source``, write ``output`` (``index``: its place in source order)."""

    index: int
    source: str  # path, or "-" for stdin
    output: str  # path, or "-" for stdout
    in_format: str | None = None  # the format of stdin (a path's format comes from its extension)
    out_format: str | None = None  # the format of stdout
    encoding: str | None = None  # the writer's encoding (None: the source's, see io.write_shape)
    key: str | None = None  # a file found in a source directory: its path relative to it ('/'-separated)


@dataclass
class Result:
    """What became of one task: ``status`` (OK, SKIPPED, FAILED, USAGE), the one-line ``message`` of a
    failure (of a skipped task: why, EXISTS or UP_TO_DATE), its ``trace`` (``--debug``), the ``--report``
    entry of a written file, and the ``notes``
    (warnings) its transform gave."""

    index: int
    status: str
    message: str = ""
    report: dict | None = None
    notes: list = field(default_factory=list)
    trace: str = ""


def display(path: str) -> str:
    """A source as messages name it.

    Examples
    --------
    >>> display("-"), display("scans/a.ply")
    ('<stdin>', 'scans/a.ply')
    """
    return "<stdin>" if path == STDIO else path


def display_output(path: str) -> str:
    """An output as reports name it.

    Examples
    --------
    >>> display_output("-"), display_output("out/a.ply")
    ('<stdout>', 'out/a.ply')
    """
    return "<stdout>" if path == STDIO else path
