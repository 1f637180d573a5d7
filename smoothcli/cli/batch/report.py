"""The ``--report FILE`` JSON: one object per file in source order.

Each object has ``source``, ``output``, ``command``, ``parameters`` (the transform's keyword arguments,
a trailing ``_`` dropped from names, e.g. ``lambda``) and ``status`` (``written``, ``skipped``,
``failed``, ``usage``; ``error`` holds the line of a failure, ``reason`` why a file was skipped:
``exists`` or ``up to date``). A written file also has ``metrics`` =
``smoothcli.analysis.metrics.compare(source, output, keys=REPORT_KEYS)`` (every figure but the distance
ones, each once, under ``metrics``), computed where both shapes are in memory (in the worker).

An interrupted batch writes the report of the files it finished. A resumed one (``--skip-existing``,
``--update``) merges into the report FILE already holds: a skipped file keeps its row from there
(``parameters`` and ``metrics`` of the run that wrote it, its status now ``skipped``), and rows of
files this run does not plan are kept after this run's.
"""
from __future__ import annotations

import os
import sys

from smoothcli.cli.batch.tasks import FAILED, OK, SKIPPED, STDIO, USAGE, display, display_output
from smoothcli.cli.output import json_safe, one_line

WRITTEN = "written"  # the report's status of a file written (Result status OK)


def report_parameters(params: dict) -> dict:
    """Parameters as recorded in --report: engine keywords without the trailing underscore.

    Examples
    --------
    >>> report_parameters({"lambda_": 0.5, "mu": -0.53, "pinned": (1, 5)})
    {'lambda': 0.5, 'mu': -0.53, 'pinned': [1, 5]}
    """
    return json_safe({k.rstrip("_"): v for k, v in params.items()})


def _head(task, params, opts) -> dict:
    return {"source": display(task.source), "output": display_output(task.output), "command": opts.command,
            "parameters": report_parameters(params)}


def written_entry(task, shape, out, params, opts) -> dict:
    """The entry of a written file: what ran, and the metrics of ``out`` against ``shape``
    (:data:`~smoothcli.analysis.metric_keys.REPORT_KEYS`: all but the distance figures, which
    ``max_displacement`` bounds).

    A failure to measure does not fail the file (it is written and fine): ``metrics`` is then None
    and ``metrics_error`` says why.
    """
    entry = _head(task, params, opts)
    try:
        from smoothcli.analysis.metrics import REPORT_KEYS, compare

        entry["metrics"] = json_safe(compare(shape, out, keys=REPORT_KEYS))
    except Exception as e:
        entry["metrics"] = None
        entry["metrics_error"] = f"{type(e).__name__}: {one_line(e)}"
    return entry


def earlier_report(path, opts) -> list:
    """The rows of the report at ``path`` that a resumed batch (``--skip-existing``, ``--update``) merges
    into; [] for a fresh run, stdout, or a file that is not a report (it is replaced)."""
    import json

    if path == STDIO or not (opts.skip_existing or opts.update) or not os.path.isfile(path):
        return []
    try:
        with open(path, encoding="utf-8") as f:
            rows = json.load(f)
    except (OSError, ValueError):
        return []
    return [r for r in rows if isinstance(r, dict)] if isinstance(rows, list) else []


def entries(tasks, results, params, opts, earlier=()) -> list:
    """The report's objects, in source order (tasks not finished, after ``--fail-fast`` or an interrupt,
    are left out), then the rows of ``earlier`` (a previous report) whose output this run did not
    plan; a skipped file keeps its row of ``earlier``.

    Examples
    --------
    >>> from smoothcli.cli.batch.tasks import BatchOptions, Result, Task
    >>> tasks = [Task(0, "a.ply", "out/a.ply"), Task(1, "b.ply", "out/b.ply")]
    >>> old = [{"source": "a.ply", "output": "out/a.ply", "status": "written", "metrics": {"volume_ratio": 0.99}},
    ...        {"source": "z.ply", "output": "out/z.ply", "status": "written"}]
    >>> rows = entries(tasks, {0: Result(0, SKIPPED, "exists"), 1: Result(1, FAILED, "b.ply: no faces")},
    ...                {}, BatchOptions(command="taubin"), old)
    >>> [(r["output"], r["status"], r.get("reason"), r.get("metrics")) for r in rows]  # doctest: +NORMALIZE_WHITESPACE
    [('out/a.ply', 'skipped', 'exists', {'volume_ratio': 0.99}), ('out/b.ply', 'failed', None, None),
     ('out/z.ply', 'written', None, None)]
    """
    before = {r.get("output"): r for r in earlier}
    out, planned = [], set()
    for t in tasks:
        planned.add(display_output(t.output))
        r = results.get(t.index)
        if r is None:
            continue
        if r.status == OK and r.report is not None:
            entry = dict(r.report)
            entry["status"] = WRITTEN
        elif r.status == SKIPPED and display_output(t.output) in before:
            entry = dict(before[display_output(t.output)])
            entry["status"] = SKIPPED
        else:
            entry = _head(t, params, opts)
            entry["status"] = WRITTEN if r.status == OK else r.status
            if r.status in (FAILED, USAGE):
                entry["error"] = r.message
        if r.status == SKIPPED:
            entry["reason"] = r.message
        out.append(entry)
    out += [r for r in earlier if r.get("output") not in planned]
    return out


def write_report(path, tasks, results, params, opts, guard, earlier=()) -> None:
    """Write the report to ``path`` (atomically, under ``guard.writing()``) or to stdout (``-``);
    ``earlier``: the rows of a previous report to merge (:func:`earlier_report`)."""
    import json

    text = json.dumps(entries(tasks, results, params, opts, earlier), indent=2, allow_nan=False) + "\n"
    if path == STDIO:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    from smoothcli.io.atomic import atomic_write, make_parents

    make_parents(path)
    with guard.writing(), atomic_write(path, "w", encoding="utf-8") as f:
        f.write(text)
