"""``smoothcli tune``: search a filter's parameters for the least error, and emit the command that
reproduces the result.

Nothing heavy is imported at module level (``smoothcli tune --help`` stays quick).
"""
from __future__ import annotations

import os
import sys

import click

from smoothcli.cli.options import GroupedCommand, option_in, parse_pins
from smoothcli.cli.output import ExitCode, fmt

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
METRICS = ("rms", "ev", "normal-error")


def _tunable():
    """'auto' and the filters of the registry that declare what tune may search (no numpy: the specs
    are light)."""
    from smoothcli.filters import specs

    return ("auto",) + tuple(s.name for s in specs() if s.search_axes({}) or s.iteration_parameter in s.defaults())


def _choices(name):
    from smoothcli.filters.registry import BOUNDARIES, WEIGHTS

    return {"weights": WEIGHTS, "boundary": BOUNDARIES}[name]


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
    names = [a.name for a in spec.search_axes(fixed) if a.name != spec.iteration_parameter]
    names += list(spec.derived_from_search)
    return [(spec.parameter(n).label, p.get(n.rstrip("_"))) for n in names]


def _n_label(p):
    from smoothcli.filters import get

    spec = get(p["filter"])
    key = spec.iteration_parameter.rstrip("_")
    return (key, p[key]) if key in p else None


def _setting(p):
    """The searched parameters of a record, short."""
    n = _n_label(p)
    parts = [p["filter"]] + ([f"N={n[1]}"] if n else [])
    parts += [f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in _shown(p) if v is not None]
    return " ".join(parts)


def _tables(res):
    from rich.table import Table

    metric = res["metric"]
    what = "estimated rms error" if metric == "estimated-rms" else metric
    p = res["params"]
    t = Table(title=f"best {p['filter']} parameters ({res['evaluations']} of {res['budget']} evaluations)",
              show_header=False, title_justify="left")
    t.add_column("", style="bold")
    t.add_column("", justify="right")
    n = _n_label(p)
    rows = ([("iterations N", n[1])] if n else []) + _shown(p)
    rows += [(k, p[k]) for k in ("weights", "boundary") if p.get(k) is not None]
    rows += [(what, res["error"]), ("volume change %", res["volume_change"]), ("cost (passes)", res["cost"])]
    if res["least_error"] < res["error"]:
        rows.append((f"least {what} found ({fmt(res['least_error_cost'])} passes)", res["least_error"]))
    rows += [(f"{what} with the defaults", res["default_error"]),
             ("  (defaults' volume change %)", res["default_volume_change"])]
    if res.get("noise_estimate") is not None:
        rows += [("noise estimate (rms per vertex)", res["noise_estimate"]), ("GCV score", res["gcv"])]
    if res.get("max_volume_change") is not None:
        rows.append(("volume change bound %", res["max_volume_change"]))
    rows.append(("at the edge of the search", "yes" if res["at_edge"] else "no"))
    for label, value in rows:
        t.add_row(label, value if isinstance(value, str) else fmt(value))
    tables = [t]
    if len(res["filters"]) > 1:
        f = Table(title="filters searched", title_justify="left")
        f.add_column("filter")
        f.add_column(f"least {what}", justify="right")
        f.add_column("evaluations", justify="right")
        for entry in res["filters"]:
            f.add_row(entry["filter"], fmt(entry["least_error"]), fmt(entry["evaluations"]))
        tables.append(f)
    if res["runner_ups"]:
        r = Table(title="runner-ups", title_justify="left")
        r.add_column("setting")
        r.add_column(what, justify="right")
        r.add_column("volume change %", justify="right")
        r.add_column("passes", justify="right")
        for ru in res["runner_ups"]:
            r.add_row(_setting(ru["params"]), fmt(ru["error"]), fmt(ru["volume_change"]), fmt(ru["cost"]))
        tables.append(r)
    return tables


def _hints(res, max_iterations_given):
    """What the user can do about an edge the search stopped at, in terms of this command's options."""
    out = []
    n = _n_label(res["params"])
    for e in res["edges"]:
        if e["true_bound"]:
            continue
        if n is not None and e["parameter"] == n[0]:
            more = "a larger --max-iterations" if max_iterations_given else "a larger --budget"
            top = res["ranges"].get(n[0], [None, e["value"]])[1]
            where = "is the largest searched" if e["value"] == top else \
                f"of {top} searched, where the error still fell by more than --tolerance over the last doubling"
            out.append(f"hint: N = {e['value']} {where}; {more} may do better")
        else:
            out.append(f"hint: {e['parameter']} = {e['value']:g} is the widest searched; a larger --budget "
                       "may do better")
    return out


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


_search, _fixed = option_in("Search"), option_in("Fixed filter options")  # --help sections (Output: the rest)


@click.command(cls=GroupedCommand, own_group="Output", context_settings=CONTEXT)
@click.argument("paths", metavar="[CLEAN] NOISY", nargs=-1, required=True)
@_search("--filter", "filter_", type=click.Choice(_tunable()), default="auto", show_default=True,
         help="Filter whose parameters are searched; auto: every linear filter, within the one budget.")
@_search("--metric", type=click.Choice(METRICS), default="rms", show_default=True,
         help="Error against CLEAN: rms vertex distance, Sun et al.'s ev, or mean face-normal angle "
              "(degrees).")
@_search("--budget", type=click.IntRange(min=1), default=200, show_default=True,
         help="Most evaluations to spend; one evaluation is one filter run that measures every N "
              "at once.")
@_search("--tolerance", type=click.FloatRange(min=0), default=1.0, show_default=True, metavar="PCT",
         help="Choose the cheapest setting (fewest passes) within PCT percent of the least error "
              "found; 0: the least error.")
@_fixed("--weights", type=click.Choice(_choices("weights")), default=None,
        help="Neighbour weights (fixed, not searched) [default: the filter's, uniform; cotangent always "
             "uses cotangent weights].")
@_fixed("--boundary", type=click.Choice(_choices("boundary")), default=None,
        help="Boundary rule (fixed, not searched) [default: the filter's, curve].")
@_fixed("--pin", "pinned", metavar="IDX,... | @FILE", callback=parse_pins, default=None,
        help="Vertices that do not move.")
@_fixed("--implicit", is_flag=True, help="Cotangent: search implicit steps (time step and N).")
@_search("--max-volume-change", type=float, default=None, metavar="PCT",
         help="Keep |volume change| within PCT percent.")
@_search("--max-iterations", type=click.IntRange(min=1), default=None, metavar="N",
         help="Largest N searched, not widened [default: the filter's, 300 for most, 200 for sinc, 50 "
              "for --implicit, widened up to 8 times when the chosen setting needs it].")
@_search("--seed", type=int, default=0, show_default=True,
         help="Seed of the random restarts and of the probes (without CLEAN).")
@click.option("--emit-command", is_flag=True,
              help="Print only the smoothcli command that reproduces the best result (summary to stderr).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the result as JSON: params, error, command, at_edge, ranges, runner_ups, ...")
@click.option("-o", "--output", metavar="PATH", default=None,
              help="Write the best result to PATH (the emitted command writes there too) "
                   "[default for the command: NOISY_STEM.tuned.EXT].")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def tune(paths, filter_, metric, budget, tolerance, weights, boundary, pinned, implicit, max_volume_change,
         max_iterations, seed, emit_command, as_json, output, quiet):
    """Search a filter's parameters (lambda, the pass band or mu, N, ...) for the least error.

    With CLEAN and NOISY (same vertices in the same order), the error of the smoothed NOISY against
    CLEAN is minimised within the filter's constraints: the defaults, a coarse grid, then bounded
    Nelder-Mead refinement (N exactly, since one run measures every N). With --filter auto (the
    default) every linear filter (laplacian, taubin, cotangent, ...) is searched within the one budget
    and the winner reported.

    With NOISY alone there is no error to measure: the criterion is generalised cross-validation,
    GCV = (|X - Y|^2 / n) / (1 - tr(S) / n)^2 for the filter X = S Y, with the trace of S estimated
    from 8 random +-1 probe columns smoothed alongside the shape (Hutchinson's method). It needs
    neither the noise level nor its direction, only noise independent from vertex to vertex, and a
    filter that does not depend on the noise (uniform weights). The noise level it implies is reported,
    and with it Stein's unbiased estimate of the rms error against the unknown clean shape.

    Among the settings within --tolerance of the least error (the error surface is a flat valley) the
    cheapest is chosen. The search widens its ranges (N, a small lambda, ...) when the chosen setting
    lies on one of their ends; N is at its end while the last doubling of N still gained more than
    --tolerance (the least error at the largest N searched, and the cheapest N within --tolerance
    above half of it). The bounds of the filter itself (lambda <= 1, Taubin's largest stable lambda,
    the bilaplacian pass band 0) are not widened. --json says whether the setting is still at an edge
    of the search (at_edge) and gives the ranges searched.

    Prints the best parameters, the error, the volume change and the runner-ups, and the command line
    that reproduces the result exactly (--emit-command), e.g. for a Makefile. Same --seed, same result.

    \b
    Examples:
      smoothcli tune clean.ply noisy.ply --budget 100
      smoothcli tune clean.ply noisy.ply --metric normal-error --json | jq .params
      smoothcli tune noisy.ply --emit-command                 # no clean shape: GCV
      $(smoothcli tune clean.ply noisy.ply --emit-command)   # writes noisy.tuned.ply

    \b
    Exit codes: 0 done, 1 a file could not be read or written, 2 usage error, 130 interrupted.
    """
    try:
        _tune(paths, filter_, metric, budget, tolerance, weights, boundary, pinned, implicit,
              max_volume_change, max_iterations, seed, emit_command, as_json, output, quiet)
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(ExitCode.INTERRUPTED)


def _tune(paths, filter_, metric, budget, tolerance, weights, boundary, pinned, implicit, max_volume_change,
          max_iterations, seed, emit_command, as_json, output, quiet):
    import json

    from smoothcli.errors import InputError, ParameterError

    if len(paths) > 2:
        raise click.UsageError("give CLEAN NOISY, or NOISY alone")
    from smoothcli.filters import get

    if filter_ != "auto":
        takes = get(filter_).defaults()
        if implicit and "implicit" not in takes:
            raise click.UsageError(f"--implicit does not apply to --filter {filter_}")
        if weights is not None and "weights" not in takes:
            raise click.UsageError(f"--weights does not apply to --filter {filter_} (it has its own weights)")
    elif implicit:
        raise click.UsageError("--implicit applies to --filter cotangent only")
    if max_volume_change is not None and not max_volume_change > 0:
        raise click.BadParameter(f"must be a percentage > 0, got {max_volume_change}",
                                 param_hint="'--max-volume-change'")
    clean_path, noisy_path = (None, paths[0]) if len(paths) == 1 else paths
    if clean_path is None and metric != "rms":
        raise click.UsageError("--metric needs CLEAN; with NOISY alone the criterion is generalised "
                               "cross-validation")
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
                          max_iterations=max_iterations, tolerance=tolerance, callback=callback)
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
        from smoothcli.cli.output import json_safe

        click.echo(json.dumps(json_safe(res), indent=2, allow_nan=False))
        return
    from rich.console import Console

    console = Console(stderr=emit_command, highlight=False)
    for t in _tables(res):
        console.print(t)
    for note in res["notes"] + _hints(res, max_iterations is not None):
        click.echo(note if note.startswith("hint:") else f"note: {note}", err=True)
    if emit_command:
        click.echo(res["command"])
    else:
        console.print("command: " + res["command"], markup=False, soft_wrap=True)
