"""The cp-like batch engine shared by every command that reads shapes and writes shapes.

API for command authors
-----------------------
::

    from smoothcli.cli.batch import BatchOptions, run_batch

    @click.command()
    @sources_dest                      # SOURCE... DEST
    @batch_options                     # -f --glob --jobs --skip-existing --fail-fast -q --debug --report
                                       # --executor --scheduler --shared-fs
    @click.option("--sigma", ...)
    def noise(sources, dest, sigma, **kw):
        opts = BatchOptions.pop_from(kw, command="noise")   # takes the batch options out of kw
        params = {"sigma": sigma, ...}                     # JSON-able: recorded in --report
        sys.exit(run_batch(sources, dest, noise_shape, params, opts))

``run_batch(sources, dest, transform, params, opts) -> ExitCode`` (0 every file done, 1 some file
failed, 2 usage error, 130 interrupted, 143 terminated; see ``smoothcli.cli.output.ExitCode``).

``transform(shape, **params) -> Shape`` must be a module-level function (worker processes get it by
reference) that never mutates its input. If it accepts a ``callback`` keyword, single-file runs pass
``callback(i, n)`` for a per-iteration progress bar. It signals problems by raising
``smoothcli.errors.InputError(None, "problem")`` (this file cannot be processed: the batch adds the
file name, exit 1) or ``ParameterError`` (a parameter does not fit this file: exit 2). Any other
exception is reported as one line too (traceback only with ``--debug``). ``warnings.warn`` in a
transform (``UserWarning`` and subclasses) is printed once per distinct message as ``note: ...``.
Validate parameters *before* calling ``run_batch`` (a bad value must fail with exit 2 before any file
is touched). A command line that cannot run as a whole raises ``click.UsageError`` inside a click
command (usage line, exit 2); called outside click, ``run_batch`` prints ``Error: ...`` and returns 2.

Results and reports go to stdout (``-``), everything else to stderr; a batch ends with a one-line
summary unless ``-q``. Per file: read -> transform -> write (atomic: temp file + rename); failures are
collected and printed one line each (``path: problem``) on stderr at the end.

Modules
-------
``tasks``      BatchOptions, Task, Result: what flows through a batch
``plan``       sources and DEST -> tasks (the rules of cp, folder mirroring, --glob, refusals)
``process``    one task: read, transform, write atomically, its Result (``Job``)
``executors``  the Executor interface and its registry (``--executor NAME``); the serial executor
``pool``       the local process pool (``--jobs N``)
``dask_executor``  ``--executor dask``: the tasks on a Dask cluster (imported only when chosen)
``signals``    Ctrl-C / SIGTERM: exit 130 / 143 with no partial or temporary file (``StopSignals``)
``report``     the ``--report`` JSON
``progress``   the progress bar on stderr
``runner``     ``run_batch``: all of the above in order
"""
from smoothcli.cli.batch.executors import EXECUTORS, Executor, make_executor, register_executor
from smoothcli.cli.batch.plan import Plan, plan, supported_files
from smoothcli.cli.batch.process import Job
from smoothcli.cli.batch.report import report_parameters
from smoothcli.cli.batch.runner import run_batch
from smoothcli.cli.batch.signals import StopSignals, Terminated
from smoothcli.cli.batch.tasks import (
    FAILED,
    OK,
    SKIPPED,
    STDIO,
    USAGE,
    BatchOptions,
    Result,
    Task,
    UsageProblem,
)

__all__ = ["BatchOptions", "run_batch", "supported_files", "report_parameters", "plan", "Plan", "Task",
           "Result", "Job", "UsageProblem", "STDIO", "OK", "SKIPPED", "FAILED", "USAGE", "Executor",
           "EXECUTORS", "make_executor", "register_executor", "StopSignals", "Terminated"]
