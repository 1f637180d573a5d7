"""``smoothcli design``: the transfer function of a linear filter of the registry (Taubin's mu from a pass
band, its peak gain, where it falls to 0.5 and 0.1, ...).

Nothing heavy is imported at module level (``smoothcli design --help`` stays quick).
"""
from __future__ import annotations

import click

from smoothcli.cli.options import boundary_option, filter_option, weights_option
from smoothcli.cli.output import ExitCode, fmt, json_safe

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
PLOT_MISSING = "--plot needs matplotlib, which is not installed: pip install 'smoothcli[plot]'"


def spec_option(name):
    return "--" + name.rstrip("_").replace("_", "-")


def _table(d):
    from rich.table import Table

    title = "Taubin lambda|mu filter" if d["filter"] == "taubin" else "Laplacian filter"
    t = Table(title=f"{title}, N = {d['iterations']}", show_header=False, title_justify="left")
    t.add_column("figure", style="bold")
    t.add_column("value", justify="right")
    rows = [("lambda", d["lambda"]), ("mu", d["mu"]), ("pass band k_PB", d["pass_band"]),
            ("iterations N", d["iterations"]),
            ("peak gain max |f(k)|", d["peak_gain"]), ("  at k", d["peak_k"]),
            ("gain at k_PB", d["gain_at_pass_band"]), ("gain at k = 1", d["gain_at_1"]),
            ("gain at k = 2", d["gain_at_2"]), ("f falls to 0.5 at k", d["k_half"]),
            ("f falls to 0.1 at k", d["k_tenth"]), ("stable", d["stable"]),
            (f"amplifies (> {d['max_gain']:g})", d["amplifies"])]
    s = d.get("spectrum")
    if s:
        rows += [(f"spectrum of {s['path']}", f"{s['count']} eigenvalues ({s['method']})"),
                 ("  k range", f"{s['min']:.6g} .. {s['max']:.6g}"),
                 ("  gain at largest k", s["gain_at_max"]),
                 ("  kept (|f| >= 0.5)", f"{100 * s['kept_fraction']:.2f}%" if s["kept_fraction"] is not None
                  else None)]
    for label, value in rows:
        t.add_row(label, fmt(value))
    return t


def _linear():
    from smoothcli.filters import specs

    return [s for s in specs() if s.linear]


def _filter_parameters():
    """The filter parameters of every linear filter, once each (``--lambda``, ``--mu``, ...), with no
    default of their own: each filter fills in its own defaults."""
    seen, out = set(), []
    for spec in _linear():
        for p in spec.parameters:
            if p.group == "Filter parameters" and p.name not in seen and p.name not in ("weights", "allow_amplify"):
                seen.add(p.name)
                out.append(p._replace(default=None, help=f"{p.help} [default: the filter's]"
                                      if p.default is not None and "default" not in p.help else p.help))
    return out


def _with_filter_parameters(f):
    for p in reversed(_filter_parameters()):
        f = filter_option(p)(f)
    return f


def _spectrum(path, weights, boundary, seed):
    import numpy as np

    from smoothcli.analysis.design import operator_spectrum
    from smoothcli.errors import InputError
    from smoothcli.io import read_shape

    shape = read_shape(path)
    if shape.kind == "points":
        raise InputError(path, "has no faces or edges (points): no operator to take the spectrum of")
    if not np.isfinite(shape.vertices).all():
        raise InputError(path, "NaN or infinite vertex coordinates")
    return operator_spectrum(shape.vertices, shape.cells(), weights=weights, boundary=boundary, seed=seed)


@click.command(context_settings=CONTEXT)
@click.option("--filter", "filter_", type=click.Choice([s.name for s in _linear()]), default="taubin",
              show_default=True, help="The linear filter to design (smoothcli filters lists them).")
@_with_filter_parameters
@click.option("--max-gain", type=float, default=1.01, show_default=True,
              help="Warn when the filter amplifies some frequency by more than this.")
@click.option("--json", "as_json", is_flag=True, help="Print the figures as one JSON object.")
@click.option("--plot", metavar="FILE.png", default=None,
              help="Draw f(k) on [0, 2] (with the Laplacian and the bilaplacian for comparison) to a PNG "
                   "(needs matplotlib: smoothcli[plot]).")
@click.option("--spectrum", "spectrum_path", metavar="MESH", default=None,
              help="Also take the eigenvalues of the mesh's operator K = I - W (exact up to 2000 vertices, a "
                   "seeded Lanczos density estimate above) and show which of them the filter keeps.")
@weights_option("Weights of the --spectrum operator.")
@boundary_option("Boundary rule of the --spectrum operator.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the --spectrum density estimate.")
def design(filter_, max_gain, as_json, plot, spectrum_path, weights, boundary, seed, **given):
    """Design a Taubin lambda|mu filter: mu from the pass band, and its transfer function's figures.

    N iterations multiply the shape's component at frequency k (an eigenvalue of K = I - W, in
    [0, 2]) by f(k) = ((1 - lambda k)(1 - mu k))^N. Prints mu = 1/(kPB - 1/lambda), the largest gain
    over [0, 2] and where it is (exact: the top of the pass-band lobe at k = kPB/2, or an end), the
    gain at kPB, at k = 1 and k = 2, and where f falls to 0.5 and 0.1. --mu 0 shows the plain
    Laplacian (1 - lambda k)^N.

    A pair that amplifies some frequency by more than --max-gain gets a warning on stderr (exit 0).
    An unstable pair (|f| grows with N at the high end of the spectrum, |(1-2 lambda)(1-2 mu)| > 1)
    is reported with its figures and an 'unstable' warning on stderr, and a note that the smoothing
    commands refuse it (exit status 0: design describes any filter).

    \b
    Examples:
      smoothcli design --pass-band 0.1 --lambda 0.5 -n 10
      smoothcli design --lambda 0.6307 --mu -0.6732 --json | jq .peak_gain
      smoothcli design --pass-band 0.05 --plot response.png --spectrum bunny.ply

    \b
    Exit codes: 0 done (also for an unstable filter, with a warning), 1 unreadable MESH or plot, 2 usage
    error.
    """
    import json
    import sys

    from smoothcli.errors import InputError, ParameterError

    if plot is not None:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            click.echo(f"error: {PLOT_MISSING}", err=True)
            sys.exit(ExitCode.FAILED)
    from smoothcli.analysis.design import design as design_filter
    from smoothcli.analysis.design import plot_response, spectrum_figures
    from smoothcli.cli.commands.smooth import option_hint
    from smoothcli.filters import get

    spec = get(filter_)
    values = {k: v for k, v in given.items() if v is not None}
    unknown = sorted(set(values) - set(spec.defaults()))
    if unknown:
        raise click.UsageError(f"--filter {filter_} has no {', '.join(spec_option(k) for k in unknown)}")
    p = {**{k: v for k, v in spec.defaults().items() if k in given}, **values}
    try:
        if filter_ == "laplacian":
            p["mu"] = None
        elif p.get("mu") is None and p.get("pass_band") is None:
            p["pass_band"] = 0.1
        d = design_filter(p["lambda_"], mu=p.get("mu"), pass_band=p.get("pass_band"), iterations=p["iterations"],
                          max_gain=max_gain)
    except ParameterError as e:
        hint = option_hint(click.get_current_context(), spec, e.params)
        raise click.BadParameter(str(e), param_hint=hint) if hint else click.UsageError(str(e)) from None
    spectrum = None
    if spectrum_path is not None:
        try:
            spectrum = _spectrum(spectrum_path, weights, boundary, seed)
        except InputError as e:
            click.echo(f"{e.path or spectrum_path}: {e.problem}", err=True)
            sys.exit(ExitCode.FAILED)
        except OSError as e:
            click.echo(f"{e.filename or spectrum_path}: {e.strerror or e}", err=True)
            sys.exit(ExitCode.FAILED)
        except ParameterError as e:
            click.echo(f"{spectrum_path}: {e}", err=True)
            sys.exit(ExitCode.FAILED)
        figures = spectrum_figures(spectrum, d["lambda"], d["mu"], d["iterations"])
        d["spectrum"] = {"path": spectrum_path, **figures}
    if as_json:
        click.echo(json.dumps(json_safe(d), indent=2, allow_nan=False))
    else:
        from rich.console import Console

        Console(highlight=False).print(_table(d))
    for w in d["warnings"]:
        click.echo(f"warning: {w}", err=True)
    if plot is not None:
        try:
            plot_response(plot, d, spectrum)
        except OSError as e:
            click.echo(f"{plot}: {e.strerror or e}", err=True)
            sys.exit(ExitCode.FAILED)
    if not d["valid"]:
        click.echo("note: the smoothing commands refuse this filter (its figures above say why)", err=True)
