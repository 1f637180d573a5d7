"""The ``--report FILE`` JSON: one object per file in source order.

Each object has ``source``, ``output``, ``command``, ``parameters`` (the transform's keyword arguments,
a trailing ``_`` dropped from names, e.g. ``lambda``) and ``status`` (``ok``, ``skipped``, ``failed``,
``usage``; ``error`` holds the line of a failure). A written file also has ``metrics`` =
``smoothcli.analysis.metrics.compare(source, output)``, with its keys repeated at the top level
(``volume_ratio`` ...); they are computed where both shapes are in memory (in the worker).
"""
from __future__ import annotations

import os
import sys

from smoothcli.cli.batch.tasks import FAILED, OK, STDIO, USAGE, display, display_output
from smoothcli.cli.output import json_safe, one_line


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
    """The entry of a written file: what ran, and the metrics of ``out`` against ``shape``.

    A failure to measure does not fail the file (it is written and fine): ``metrics`` is then None
    and ``metrics_error`` says why.
    """
    entry = _head(task, params, opts)
    try:
        from smoothcli.analysis.metrics import compare

        metrics = json_safe(compare(shape, out))
        entry["metrics"] = metrics
        for k, v in metrics.items():
            entry.setdefault(k, v)
    except Exception as e:
        entry["metrics"] = None
        entry["metrics_error"] = f"{type(e).__name__}: {one_line(e)}"
    return entry


def entries(tasks, results, params, opts) -> list:
    """The report's objects, in source order (tasks never started, after ``--fail-fast``, are left out)."""
    out = []
    for t in tasks:
        r = results.get(t.index)
        if r is None:
            continue
        if r.status == OK and r.report is not None:
            entry = dict(r.report)
            entry["status"] = OK
        else:
            entry = _head(t, params, opts)
            entry["status"] = r.status
            if r.status in (FAILED, USAGE):
                entry["error"] = r.message
        out.append(entry)
    return out


def write_report(path, tasks, results, params, opts, guard) -> None:
    """Write the report to ``path`` (atomically, under ``guard.writing()``) or to stdout (``-``)."""
    import json

    text = json.dumps(entries(tasks, results, params, opts), indent=2, allow_nan=False) + "\n"
    if path == STDIO:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    from smoothcli.io import atomic_write

    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    with guard.writing(), atomic_write(path, "w", encoding="utf-8") as f:
        f.write(text)
