"""``smoothcli design``: the transfer function of a linear filter of the registry (Taubin's mu from a pass
band, its peak gain, where it falls to 0.5 and 0.1, ...).

Nothing heavy is imported at module level (``smoothcli design --help`` stays quick).
"""
from __future__ import annotations

import click

from smoothcli.cli.options import GroupedCommand, boundary_option, filter_option, option_in, weights_option
from smoothcli.cli.output import ExitCode, fmt, json_safe

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
PLOT_MISSING = "--plot needs matplotlib, which is not installed: pip install 'smoothcli[plot]'"


def spec_option(name):
    return "--" + name.rstrip("_").replace("_", "-")


def _table(d):
    from rich.table import Table

    from smoothcli.filters import get

    spec = get(d["filter"])
    t = Table(title=f"{spec.display} filter, N = {d['iterations']}", show_header=False, title_justify="left")
    t.add_column("figure", style="bold")
    t.add_column("value", justify="right")
    rows = []
    for q in spec.parameters:  # the filter's own parameters, then the figures
        key = q.name.rstrip("_")
        if q.group == "Filter parameters" and key in d and key not in ("iterations", "weights") and q.kind != "bool":
            rows.append(({"pass_band": "pass band k_PB"}.get(key, key), d[key]))
    rows += [("iterations N", d["iterations"]),
             ("peak gain max |f(k)|", d["peak_gain"]), ("  at k", d["peak_k"])]
    if d["pass_band"] is not None:
        rows.append(("gain at k_PB", d["gain_at_pass_band"]))
    rows += [("gain at k = 1", d["gain_at_1"]), ("gain at k = 2", d["gain_at_2"]),
             ("f falls to 0.5 at k", d["k_half"]), ("f falls to 0.1 at k", d["k_tenth"]), ("stable", d["stable"]),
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
    """The filter parameters of every linear filter, once each (``--lambda``, ``--mu``, ``--window``, ...),
    with no default of their own: each filter fills in its own defaults. A parameter several filters
    share with different meanings (``--pass-band``) gets each filter's help, by name."""
    found = {}
    for spec in _linear():
        for p in spec.parameters:
            if p.group == "Filter parameters" and p.name not in ("weights", "allow_amplify"):
                found.setdefault(p.name, []).append((spec.name, p))
    out = []
    for uses in found.values():
        p = uses[0][1]
        helps = list(dict.fromkeys(q.help for _, q in uses))
        if len(helps) == 1:
            text = helps[0]
        elif p.name == "iterations":
            text = "Number of iterations N (integer >= 1); what one is depends on the filter (see its --help)."
        else:
            text = " ".join(f"{name}: {q.help}" for name, q in uses)
        if p.default is not None and "default" not in text:
            text += " [default: the filter's]"
        choices = tuple(dict.fromkeys(c for _, q in uses for c in q.choices))
        out.append(p._replace(default=None, help=text, choices=choices))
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


def _check_plot(plot, spectrum_path):
    """Refuse a --plot that cannot be a picture or would overwrite the --spectrum mesh (exit 2), or cannot be
    written (exit 1), before any work."""
    import sys

    from smoothcli.analysis.design import plot_format
    from smoothcli.errors import ParameterError

    try:
        plot_format(plot)
    except ParameterError as e:
        raise click.BadParameter(str(e), param_hint="'--plot'") from None
    from smoothcli.cli.guard import check_output

    check_output(plot, [spectrum_path] if spectrum_path is not None else [], what="--plot", param_hint="'--plot'",
                 create_parents=False)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        click.echo(f"error: {PLOT_MISSING}", err=True)
        sys.exit(ExitCode.FAILED)


@click.command(cls=GroupedCommand, own_group="Output", order=("Filter", "Filter parameters", "Spectrum of a mesh"),
               context_settings=CONTEXT)
@option_in("Filter")("--filter", "filter_", type=click.Choice([s.name for s in _linear()]), default="taubin",
                     show_default=True, help="The linear filter to design (smoothcli filters lists them).")
@_with_filter_parameters
@option_in("Filter")("--max-gain", type=float, default=1.01, show_default=True,
                     help="Warn when the filter amplifies some frequency by more than this.")
@click.option("--json", "as_json", is_flag=True, help="Print the figures as one JSON object.")
@click.option("--plot", metavar="FILE", default=None,
              help="Draw f(k) on [0, 2], with the other linear filters at the same N for comparison, to FILE: "
                   ".png, .svg, .pdf or .jpg, from its extension (needs matplotlib: smoothcli[plot]).")
@option_in("Spectrum of a mesh")("--spectrum", "spectrum_path", metavar="MESH", default=None,
                                 help="Also take the eigenvalues of the mesh's operator K = I - W (exact up to "
                                      "2000 vertices, a seeded Lanczos density estimate above) and show which of "
                                      "them the filter keeps.")
@weights_option("Weights of the --spectrum operator.", group="Spectrum of a mesh")
@boundary_option("Boundary rule of the --spectrum operator.", group="Spectrum of a mesh")
@option_in("Spectrum of a mesh")("--seed", type=int, default=0, show_default=True,
                                 help="Seed of the --spectrum density estimate.")
def design(filter_, max_gain, as_json, plot, spectrum_path, weights, boundary, seed, **given):
    """Design a linear filter: its transfer function's figures (Taubin: mu from the pass band).

    N iterations multiply the shape's component at frequency k (an eigenvalue of K = I - W, in
    [0, 2]: low k is the shape, high k the noise) by the filter's transfer function f(k). For Taubin,
    f(k) = ((1 - lambda k)(1 - mu k))^N with mu = 1/(kPB - 1/lambda); for the windowed sinc, a
    polynomial of degree N in k; for HC, f(k) = a^N + s alpha (1 + a + ... + a^(N-1)) with
    s = 1 - (1 - beta) k and a = 1 - alpha + (1 - beta) k (alpha - k). Prints the largest gain over
    [0, 2] and where it is (exact), the gain at kPB, at k = 1 and k = 2, and where f falls to 0.5 and
    0.1. --mu 0 shows the plain Laplacian (1 - lambda k)^N.

    A filter that amplifies some frequency by more than --max-gain gets a warning on stderr (exit 0).
    A Taubin pair or HC setting that is unstable (|f| grows with N at the high end of the spectrum)
    is reported with its figures and an 'unstable' warning on stderr (exit 0: design describes any
    Taubin pair; the smoothing commands refuse the unstable ones).

    \b
    Examples:
      smoothcli design --pass-band 0.1 --lambda 0.5 -n 10
      smoothcli design --lambda 0.6307 --mu -0.6732 --json | jq .peak_gain
      smoothcli design --filter sinc -n 20 --pass-band 0.1 --window nuttall --plot sinc.svg
      smoothcli design --filter hc --alpha 0.1 --beta 0.5 -n 10
      smoothcli design --pass-band 0.05 --plot response.png --spectrum bunny.ply

    \b
    Exit codes: 0 done (also for an unstable filter, with a warning), 1 unreadable MESH or unwritable
    plot, 2 usage error (a parameter out of its range, a --plot that is not a picture or is the MESH).
    """
    import json
    import sys

    from smoothcli.errors import InputError, ParameterError

    if plot is not None:
        _check_plot(plot, spectrum_path)
    from smoothcli.analysis.design import design_filter, gain_function, plot_response, spectrum_figures
    from smoothcli.cli.commands.smooth import option_hint
    from smoothcli.filters import get

    spec = get(filter_)
    values = {k: v for k, v in given.items() if v is not None}
    unknown = sorted(set(values) - set(spec.defaults()))
    if unknown:
        raise click.UsageError(f"--filter {filter_} has no {', '.join(spec_option(k) for k in unknown)}")
    try:
        d = design_filter(filter_, max_gain=max_gain, **values)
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
        d["spectrum"] = {"path": spectrum_path, **spectrum_figures(spectrum, gain_function(d))}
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
        click.echo(f"wrote {plot}", err=True)
    if not d["valid"]:
        click.echo("note: the smoothing commands refuse this filter (its figures above say why)", err=True)
