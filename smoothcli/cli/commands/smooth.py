"""The smoothing commands (``smoothcli laplacian``, ``taubin``, ``cotangent``, ...), generated from the
filter registry: one command per :class:`~smoothcli.filters.registry.FilterSpec`.

Each command only parses its options, checks them once against the spec (a bad value is exit 2,
naming the option, before any file is touched), and hands :func:`smooth_shape` to the batch engine
(:mod:`smoothcli.cli.batch`). numpy and the engine are imported inside the functions, so that building
a command for ``--help`` is quick.
"""
from __future__ import annotations

import click

from smoothcli.cli.options import GroupedCommand, batch_options, filter_option, sources_dest
from smoothcli.errors import InputError

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
POINTS = "has no faces or edges (points): smoothing needs connectivity"
CP_LIKE = "SOURCE and DEST work like cp: files, directories (mirrored), or '-' for stdin/stdout."
EXIT_CODES = "Exit codes: 0 done, 1 some file failed (listed one per line at the end), 2 usage error."


def smooth_shape(shape, filter, callback=None, **params):
    """Run the registered filter ``filter`` on ``shape``; the batch engine's transform for these commands.

    Parameters
    ----------
    shape : smoothcli.mesh.shape.Shape
    filter : str
        A filter of the registry (``smoothcli filters`` lists them).
    callback : callable, optional
        ``callback(i, n)`` after each iteration.
    **params
        Keyword arguments of the filter's library function (:func:`smoothcli.filters.taubin`, ...).

    Returns
    -------
    Shape
        Same connectivity, properties and format, smoothed vertices (``shape`` is not changed).

    Raises
    ------
    InputError
        For a points-only shape or non-finite coordinates: a problem of this file, which the batch
        reports with its name.
    ParameterError
        For a parameter this shape cannot take (a pinned index beyond its vertex count).

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.mesh.shape import Shape
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    >>> F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    >>> out = smooth_shape(Shape(V, F), "laplacian", iterations=1, lambda_=0.5, boundary="free")
    >>> out.vertices[1].tolist()
    [0.5, 0.0, 0.0]
    """
    import numpy as np

    from smoothcli.filters import get

    if shape.kind == "points":
        raise InputError(None, POINTS)
    if not np.isfinite(shape.vertices).all():
        raise InputError(None, "NaN or infinite vertex coordinates")
    if params.get("pinned") is not None:
        params["pinned"] = np.asarray(params["pinned"], dtype=np.int64)
    # a ParameterError left (the options were checked before any file) is this file's: the batch makes it
    # exit 2 for a single file, and 1 for a file among several
    V = get(filter).run(shape.vertices, shape.connectivity(), callback=callback, **params)
    return shape.with_vertices(V)


def option_hint(ctx, spec, names):
    """The options to name in a message about the library keywords ``names``: those the user gave, else
    all of them (``'--lambda' / '--pass-band'``)."""
    from click.core import ParameterSource

    opts = []
    for name in names:
        try:
            p = spec.parameter(name)
        except KeyError:
            continue
        given = ctx.get_parameter_source(p.name) == ParameterSource.COMMANDLINE
        opts.append((given, p.option))
    chosen = [o for g, o in opts if g] or [o for _, o in opts]
    return " / ".join(f"'{o}'" for o in chosen) or None


def checked_parameters(ctx, spec, values):
    """The spec's check of the command-line values; a ParameterError becomes click's usage error
    (exit 2) naming the options the user gave."""
    from smoothcli.errors import ParameterError

    try:
        return spec.check(values)
    except ParameterError as e:
        raise click.BadParameter(str(e), ctx=ctx, param_hint=option_hint(ctx, spec, e.params)) from None


def command_for(spec) -> click.Command:
    """The click command of a filter spec: SOURCE... DEST, the spec's parameters, the batch options.

    Examples
    --------
    >>> from smoothcli.filters import get
    >>> cmd = command_for(get("taubin"))
    >>> cmd.name, "--pass-band" in [o for p in cmd.params for o in p.opts]
    ('taubin', True)
    """
    names = [p.name for p in spec.parameters]

    def callback(sources, dest, **kw):
        from smoothcli.cli.batch import BatchOptions, run_batch

        ctx = click.get_current_context()
        opts = BatchOptions.pop_from(kw, command=spec.name)
        params = checked_parameters(ctx, spec, {n: kw.pop(n) for n in names})
        ctx.exit(run_batch(sources, dest, smooth_shape, {"filter": spec.name, **params}, opts))

    examples = "\n".join(f"  {line}" for line in spec.examples)
    help_text = (f"{spec.summary}\n\n{spec.description} {CP_LIKE}\n\n"
                 + (f"\b\nExamples:\n{examples}\n\n" if examples else "")
                 + f"Reference: {spec.reference}.\n\n\b\n{EXIT_CODES}")
    f = callback
    f = batch_options(f)
    for p in reversed(spec.parameters):
        f = filter_option(p)(f)
    f = sources_dest(f)
    return click.command(spec.name, cls=GroupedCommand, context_settings=CONTEXT, help=help_text,
                         short_help=spec.summary)(f)


__all__ = ["command_for", "smooth_shape", "checked_parameters", "option_hint"]
