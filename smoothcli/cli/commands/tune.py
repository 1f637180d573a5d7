"""``smoothcli tune``: search a filter's parameters for the least error, and emit the command that
reproduces the result.

Nothing heavy is imported at module level (``smoothcli tune --help`` stays quick).
"""
from __future__ import annotations

import os
import sys

import click

from smoothcli.cli.options import boundary_option, parse_pins, weights_option
from smoothcli.cli.output import ExitCode, fmt

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
METRICS = ("rms", "ev", "normal-error")


def _tunable():
    """Filters of the registry that declare what tune may search (no numpy: the specs are light)."""
    from smoothcli.filters import specs

    return tuple(s.name for s in specs() if s.search_axes({}))


def default_output(noisy: str) -> str:
    """Where the emitted command writes: ``NOISY_STEM.tuned.EXT`` next to the noisy file.

    Examples
    --------
    >>> default_output("scans/bunny_noisy.ply")
    'scans/bunny_noisy.tuned.ply'
    """
    stem, ext = os.path.splitext(noisy)
    return f"{stem}.tuned{ext}"


def _shown(p):
    """The numbers of a record worth showing: (label, value) of the searched parameters and what they
    derive (mu), by the filter's spec."""
    from smoothcli.filters import get

    spec = get(p["filter"])
    fixed = {q.name: p.get(q.name.rstrip("_")) for q in spec.parameters}
    names = [a.name for a in spec.search_axes(fixed)] + list(spec.derived_from_search)
    return [(spec.parameter(n).label, p.get(n.rstrip("_"))) for n in names]


def _setting(p):
    """The searched parameters of a params dict, short."""
    return " ".join([f"N={p['iterations']}"] + [f"{k}={v:.6g}" for k, v in _shown(p) if v is not None])


def _tables(res, command):
    from rich.table import Table

    metric = res["metric"]
    t = Table(title=f"best {res['params']['filter']} parameters ({res['evaluations']} of {res['budget']} "
                    "evaluations)", show_header=False, title_justify="left")
    t.add_column("", style="bold")
    t.add_column("", justify="right")
    p = res["params"]
    rows = [("iterations N", p["iterations"])] + _shown(p)
    rows += [(k, p[k]) for k in ("weights", "boundary") if k in p]
    rows += [(f"{metric}", res["error"]), ("volume change %", res["volume_change"]),
             (f"{metric} with the defaults", res["default_error"]),
             ("  (defaults' volume change %)", res["default_volume_change"])]
    if res.get("max_volume_change") is not None:
        rows.append(("volume change bound %", res["max_volume_change"]))
    for label, value in rows:
        t.add_row(label, fmt(value))
    tables = [t]
    if res["runner_ups"]:
        r = Table(title="runner-ups", title_justify="left")
        r.add_column("setting")
        r.add_column(metric, justify="right")
        r.add_column("volume change %", justify="right")
        for ru in res["runner_ups"]:
            r.add_row(_setting(ru["params"]), fmt(ru["error"]), fmt(ru["volume_change"]))
        tables.append(r)
    return tables


def _read(path):
    import numpy as np

    from smoothcli.errors import InputError
    from smoothcli.io import read_shape

    shape = read_shape(path)
    if shape.kind == "points":
        raise InputError(path, "has no faces or edges (points): smoothing needs connectivity")
    if not np.isfinite(shape.vertices).all():
        raise InputError(path, "NaN or infinite vertex coordinates")
    return shape


def _engine_kwargs(p):
    """The library keywords of a tune record (``lambda`` -> ``lambda_``), minus what the filter derives."""
    from smoothcli.filters import get

    spec = get(p["filter"])
    return {q.name: p[q.name.rstrip("_")] for q in spec.parameters
            if q.name.rstrip("_") in p and q.name not in spec.command_derived}


@click.command(context_settings=CONTEXT)
@click.argument("paths", metavar="[CLEAN] NOISY", nargs=-1, required=True)
@click.option("--filter", "filter_", type=click.Choice(_tunable()), default="taubin", show_default=True,
              help="Filter whose parameters are searched.")
@click.option("--metric", type=click.Choice(METRICS), default="rms", show_default=True,
              help="Error against CLEAN: rms vertex distance, Sun et al.'s ev, or mean face-normal angle "
                   "(degrees).")
@click.option("--budget", type=click.IntRange(min=1), default=200, show_default=True,
              help="Most evaluations to spend; one evaluation is one filter run that measures every N "
                   "at once.")
@weights_option("Neighbour weights (fixed, not searched; cotangent always uses cotangent weights).")
@boundary_option("Boundary rule (fixed, not searched).")
@click.option("--pin", "pinned", metavar="IDX,... | @FILE", callback=parse_pins, default=None,
              help="Vertices that do not move.")
@click.option("--implicit", is_flag=True, help="Cotangent: search implicit steps (time step and N).")
@click.option("--max-volume-change", type=float, default=None, metavar="PCT",
              help="Keep |volume change| within PCT percent. With NOISY alone the criterion is the least "
                   "roughness within this bound [default there: 0.5].")
@click.option("--max-iterations", type=click.IntRange(min=1), default=None, metavar="N",
              help="Largest N searched [default: 300; 50 for --implicit].")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random restarts.")
@click.option("--emit-command", is_flag=True,
              help="Print only the smoothcli command that reproduces the best result (summary to stderr).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the result as JSON: params, error, volume_change, command, runner_ups, ...")
@click.option("-o", "--output", metavar="PATH", default=None,
              help="Write the best result to PATH (the emitted command writes there too) "
                   "[default for the command: NOISY_STEM.tuned.EXT].")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def tune(paths, filter_, metric, budget, weights, boundary, pinned, implicit, max_volume_change,
         max_iterations, seed, emit_command, as_json, output, quiet):
    """Search a filter's parameters (lambda, the pass band or mu, N) for the least error.

    With CLEAN and NOISY (same vertices in the same order), the error of the smoothed NOISY against
    CLEAN is minimised within the constraints (lambda > 0, mu <= -lambda, stable): the default
    parameters, a coarse grid, then bounded local refinement (Nelder-Mead with bounds; N exactly,
    since one run measures every N). With NOISY alone, the roughness is minimised subject to
    |volume change| <= --max-volume-change (default 0.5%): the most smoothing that does not shrink.

    Prints the best parameters, the error, the volume change and the runner-ups, and the command
    line that reproduces the result (--emit-command), e.g. for a Makefile. Same --seed, same result.

    \b
    Examples:
      smoothcli tune clean.ply noisy.ply --budget 100
      smoothcli tune clean.ply noisy.ply --metric normal-error --json | jq .params
      smoothcli tune noisy.ply --max-volume-change 0.2 --emit-command
      $(smoothcli tune clean.ply noisy.ply --emit-command)   # writes noisy.tuned.ply

    \b
    Exit codes: 0 done, 1 a file could not be read or written, 2 usage error.
    """
    import json

    from smoothcli.errors import InputError, ParameterError

    if len(paths) > 2:
        raise click.UsageError("give CLEAN NOISY, or NOISY alone")
    from smoothcli.filters import get

    takes = get(filter_).defaults()
    if implicit and "implicit" not in takes:
        raise click.UsageError(f"--implicit does not apply to --filter {filter_}")
    if weights != "uniform" and "weights" not in takes:
        raise click.UsageError(f"--weights does not apply to --filter {filter_} (it has its own weights)")
    if max_volume_change is not None and not max_volume_change > 0:
        raise click.BadParameter(f"must be a percentage > 0, got {max_volume_change}",
                                 param_hint="'--max-volume-change'")
    clean_path, noisy_path = (None, paths[0]) if len(paths) == 1 else paths
    if clean_path is None and metric != "rms":
        raise click.UsageError("--metric needs CLEAN; with NOISY alone the criterion is the roughness")
    if output is not None and os.path.abspath(output) in {os.path.abspath(p) for p in paths}:
        raise click.UsageError(f"--output {output} would overwrite an input")
    try:
        noisy = _read(noisy_path)
        clean = _read(clean_path) if clean_path is not None else None
    except InputError as e:
        click.echo(str(e), err=True)
        sys.exit(ExitCode.FAILED)
    if clean is not None:
        if clean.vertices.shape != noisy.vertices.shape:
            (n, d), (m, e) = clean.vertices.shape, noisy.vertices.shape
            click.echo(f"{clean_path}: has {n} vertices in {d}D but {noisy_path} has {m} in {e}D; tune "
                       "needs the same vertices in the same order", err=True)
            sys.exit(ExitCode.FAILED)
        if clean.n_faces != noisy.n_faces:
            click.echo(f"{clean_path}: has {clean.n_faces} faces but {noisy_path} has {noisy.n_faces}; tune "
                       "needs the same connectivity", err=True)
            sys.exit(ExitCode.FAILED)

    import numpy as np

    from smoothcli.analysis.tune import command_line
    from smoothcli.analysis.tune import tune as run_tune

    progress = None
    callback = None
    if not quiet and sys.stderr.isatty():
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        progress = Progress(TextColumn("tuning"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                            console=Console(stderr=True), transient=True)
        task = progress.add_task("tune", total=budget)

        def callback(i, n):
            progress.update(task, completed=i)

    try:
        if progress is not None:
            progress.start()
        result = run_tune(None if clean is None else clean.vertices, noisy.vertices, noisy.cells(),
                          filter=filter_, metric=metric, budget=budget, weights=weights, boundary=boundary,
                          pinned=None if pinned is None else np.asarray(pinned, dtype=np.int64),
                          implicit=implicit, seed=seed, max_volume_change=max_volume_change,
                          max_iterations=max_iterations, callback=callback)
    except ParameterError as e:
        raise click.UsageError(str(e)) from None
    finally:
        if progress is not None:
            progress.stop()

    res = result.as_dict()
    dest = output if output is not None else default_output(noisy_path)
    res["command"] = command_line(result.params, noisy_path, dest)
    if output is not None:
        from smoothcli.cli.commands.smooth import smooth_shape
        from smoothcli.io import write_shape

        try:
            write_shape(smooth_shape(noisy, result.params["filter"], **_engine_kwargs(result.params)), output)
        except (InputError, OSError) as e:
            click.echo(str(e) if isinstance(e, InputError) else f"{output}: {e.strerror or e}", err=True)
            sys.exit(ExitCode.FAILED)

    if as_json:
        click.echo(json.dumps(res, indent=2, allow_nan=False))
        return
    from rich.console import Console

    console = Console(stderr=emit_command, highlight=False)
    for t in _tables(res, res["command"]):
        console.print(t)
    for note in res["notes"]:
        click.echo(f"note: {note}", err=True)
    if emit_command:
        click.echo(res["command"])
    else:
        console.print("command: " + res["command"], markup=False, soft_wrap=True)
