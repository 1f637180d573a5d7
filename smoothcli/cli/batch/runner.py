"""``run_batch``: plan the tasks, run them on an executor, report, and give the exit code."""
from __future__ import annotations

import os
import sys

from smoothcli.cli.batch.executors import make_executor
from smoothcli.cli.batch.plan import pending, plan
from smoothcli.cli.batch.process import Job
from smoothcli.cli.batch.progress import Progress
from smoothcli.cli.batch.signals import StopSignals, exit_code, stop_message
from smoothcli.cli.batch.tasks import (
    EXISTS,
    FAILED,
    OK,
    SKIPPED,
    STDIO,
    USAGE,
    BatchOptions,
    Result,
    UsageProblem,
    display,
)
from smoothcli.cli.guard import clash, unwritable
from smoothcli.cli.output import ExitCode, err_line


class _Collector:
    """The results of a run as they come in: notes printed once each, the progress bar advanced, and
    whether to stop (``--fail-fast``)."""

    def __init__(self, tasks, skipped, opts, progress):
        self.results: dict[int, Result] = {r.index: r for r in skipped}
        self.sources = {t.index: t.source for t in tasks}
        self.opts, self.progress = opts, progress
        self.notes_seen = set()
        self.done = len(self.results)

    def __call__(self, res: Result) -> bool:
        self.results[res.index] = res
        for note in res.notes:
            if note not in self.notes_seen:
                self.notes_seen.add(note)
                if not self.opts.quiet:
                    self.progress.note(f"note: {note}")
        self.done += 1
        self.progress.update(self.done, description=os.path.basename(display(self.sources[res.index])))
        return self.opts.fail_fast and res.status in (FAILED, USAGE)

    def count(self, status) -> int:
        return sum(r.status == status for r in self.results.values())

    def skipped(self) -> dict:
        """Reason -> number of the files skipped for it (``--skip-existing``, ``--update``)."""
        out = {}
        for r in self.results.values():
            if r.status == SKIPPED:
                out[r.message] = out.get(r.message, 0) + 1
        return out


def _report_writer(tasks, collect, job, signals):
    """A function that writes the ``--report`` of the results collected so far (once), or None without
    ``--report``; the rows of an earlier report (a resumed batch) are read now, before any is written."""
    opts = job.opts
    if not opts.report:
        return None
    from smoothcli.cli.batch.report import earlier_report, write_report

    earlier = earlier_report(opts.report, opts)
    done = []

    def save():
        if not done:
            done.append(True)
            write_report(opts.report, tasks, collect.results, job.params, opts, signals, earlier)

    return save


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
    ExitCode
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
    <ExitCode.OK: 0>
    >>> os.path.exists(os.path.join(d, "out.obj"))
    True
    """
    with StopSignals(opts.prog) as signals:
        try:
            return _run(sources, dest, Job(transform, params, opts), signals)
        except KeyboardInterrupt as e:
            code = exit_code(e)
            err_line(stop_message(opts.prog, code))
            return code
        except BrokenPipeError:
            return closed_stdout()


SIGPIPE_EXIT = 141  # 128 + SIGPIPE: what a shell reports for a writer whose reader went away


def closed_stdout() -> int:
    """The reader of standard output has gone (``| head``): end quietly, as ``cat`` does, with the
    SIGPIPE convention's exit code, and point stdout at /dev/null so that Python's flush at exit does
    not print a second error."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
    return SIGPIPE_EXIT


def _run(sources, dest, job, signals):
    import click

    sources = list(sources)

    opts = job.opts
    interactive = not opts.quiet and sys.stderr.isatty()
    try:
        tasks, missing, single = plan(sources, dest, opts)
        if opts.report == STDIO and any(t.output == STDIO for t in tasks):
            raise UsageProblem("--report - and DEST - both want standard output: send one to a file")
        if opts.report and opts.report != STDIO:
            problem = clash(opts.report, sources + [t.source for t in tasks], [t.output for t in tasks],
                            what="--report")
            if problem:
                raise UsageProblem(problem)
            problem = unwritable(opts.report)
            if problem:  # found now, not after the whole batch has run
                err_line(f"{opts.report}: cannot write the report: {problem}")
                return ExitCode.FAILED
        failures = [f"{m}: no such file or directory" for m in missing]
        if opts.fail_fast and failures:
            tasks = []
        todo, skipped = pending(tasks, opts)
        # One file: a bar of its iterations, shown when it runs longer than half a second.
        bar = Progress(interactive and len(tasks) == 1, None,
                       os.path.basename(display(todo[0].source)) if todo else "", delay=0.5)
        callback = bar.callback if interactive and len(todo) == 1 and job.accepts_callback else None
        executor = make_executor(opts, len(todo), signals, callback) if todo else None
    except UsageProblem as e:
        if click.get_current_context(silent=True) is not None:
            raise click.UsageError(str(e)) from None  # click prints the usage line and exits 2
        err_line(f"Error: {e}")
        return ExitCode.USAGE

    progress = Progress(interactive and len(tasks) > 1, len(tasks), opts.command or "smoothing")
    signals.on_stop(progress.close)
    signals.on_stop(bar.close)
    collect = _Collector(tasks, skipped, opts, progress)
    save_report = _report_writer(tasks, collect, job, signals)
    if save_report is not None:
        signals.on_stop(save_report)  # a stop that exits at once still leaves the finished files' report
    try:
        if executor is not None:
            executor.run(todo, job, collect)
    except UsageProblem as e:  # the executor could not start (a cluster out of reach): nothing written
        err_line(f"{opts.prog}: {e}")
        return ExitCode.USAGE
    except KeyboardInterrupt:
        bar.close()
        progress.close()
        if save_report is not None:
            save_report()
        raise
    finally:
        bar.close()
        progress.close()

    for t in tasks:
        r = collect.results.get(t.index)
        if r is not None and r.status in (FAILED, USAGE):
            if r.trace:
                err_line(r.trace.rstrip())
            failures.append(r.message)
    for line in failures:
        err_line(line)

    if save_report is not None:
        save_report()
    if not single and not opts.quiet:
        msg = f"{opts.prog}: {collect.count(OK)} written"
        for reason, n in collect.skipped().items():
            msg += f", {n} skipped ({'exist' if reason == EXISTS else reason})"
        msg += f", {len(failures)} failed" if failures else ""
        if not tasks and not missing:
            msg = f"{opts.prog}: no shape files found in {', '.join(sources)}"
        err_line(msg)
    if collect.count(USAGE) and single:  # one file: its parameter problem is the command line's
        return ExitCode.USAGE
    return ExitCode.FAILED if failures else ExitCode.OK

