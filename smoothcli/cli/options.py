"""Click options shared by every command that transforms files, defined once.

Decorators
----------
``sources_dest``
    The ``SOURCE... DEST`` arguments (``-`` is standard input or output).
``batch_options``
    ``-f/--format``, ``--glob``, ``--jobs``, ``--skip-existing``, ``--update``, ``--fail-fast``,
    ``-q/--quiet``, ``--debug``, ``--report FILE``, ``--executor``, ``--scheduler``, ``--shared-fs``. The
    command receives them as keyword arguments; turn them into a
    :class:`smoothcli.cli.batch.BatchOptions` with ``BatchOptions.pop_from(kwargs, command=...)``.
``executor_options``
    ``--executor`` and ``--scheduler`` alone (part of ``batch_options``; ``metrics`` takes them too).
``filter_option(parameter)``
    The click option of one :class:`smoothcli.filters.registry.Parameter` (the smoothing commands'
    options are generated from their filter's spec).
``GroupedCommand``, ``option_in(group)``
    A click command whose ``--help`` lists its options in sections (filter parameters, boundary and
    pinning, input and output, batch), and ``click.option`` for one of its sections.

Nothing here imports numpy: ``smoothcli <command> --help`` stays quick. Bad values are click usage
errors (exit 2) whose message says the valid range.
"""
from __future__ import annotations

import os

import click

from smoothcli.filters.registry import BOUNDARIES, WEIGHTS  # no numpy: the registry is light
from smoothcli.io.formats import format_names

# Formats the -f/--format option accepts: the io registry's names (its table needs no numpy, so --help
# stays quick).
FORMATS = format_names()

IO_GROUP, BATCH_GROUP = "Input and output", "Batch"


def _compose(*decorators):
    """Apply ``decorators`` so that they appear in --help in the order given."""

    def apply(f):
        for d in reversed(decorators):
            f = d(f)
        return f

    return apply


class GroupedOption(click.Option):
    """A click option that knows its ``--help`` section (``group``)."""

    def __init__(self, *args, group=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.group = group


class GroupedCommand(click.Command):
    """A command whose ``--help`` lists options by section: those named in ``order`` first, in that
    order, then the others in the order they first appear; options without a group are listed under
    ``own_group`` (the command's own parameters)."""

    own_group = "Other options"

    def __init__(self, *args, own_group=None, order=(), **kwargs):
        super().__init__(*args, **kwargs)
        if own_group:
            self.own_group = own_group
        self.order = tuple(order)

    def format_options(self, ctx, formatter):
        sections: dict = {name: [] for name in self.order}
        for param in self.get_params(ctx):
            if not isinstance(param, click.Option):  # SOURCE and DEST are in the usage line
                continue
            record = param.get_help_record(ctx)
            if record is not None:
                sections.setdefault(getattr(param, "group", None) or self.own_group, []).append(record)
        for name, rows in sections.items():
            if not rows:
                continue
            with formatter.section(name):
                formatter.write_dl(rows)


def filter_option(parameter):
    """The click option of a filter's :class:`~smoothcli.filters.registry.Parameter`.

    Numbers are parsed by click and range-checked by the filter's spec (one message, naming the range,
    for the library and the command line); choices and flags are click's.

    Examples
    --------
    >>> from smoothcli.filters import get
    >>> cmd = click.command()(filter_option(get("taubin").parameter("iterations"))(lambda iterations: None))
    >>> cmd.params[0].opts, cmd.params[0].default
    (['-n', '--iterations'], 10)
    """
    p = parameter
    names = [n for n in (p.short, p.option) if n]
    kw = {"cls": GroupedOption, "group": p.group, "help": p.help, "metavar": p.metavar}
    if p.kind == "bool":
        kw.update(is_flag=True, default=bool(p.default))
        kw.pop("metavar")
    elif p.kind == "choice":
        kw.update(type=click.Choice(p.choices), default=p.default, show_default=True)
        kw.pop("metavar")
    elif p.kind == "pins":
        kw.update(callback=parse_pins, default=None)
    elif p.kind == "int":
        kw.update(type=int, default=p.default, show_default=p.default is not None)
    else:
        kw.update(type=float, default=p.default, show_default=p.default is not None)
    return click.option(*names, p.name, **kw)


def sources_dest(f):
    """``SOURCE... DEST``: files or directories to read, and the file or directory to write."""
    f = click.argument("dest", metavar="DEST", nargs=1)(f)
    return click.argument("sources", metavar="SOURCE...", nargs=-1, required=True)(f)


def check_format(ctx, param, value):
    if value is None:
        return None
    v = value.lower().lstrip(".")
    if v not in FORMATS:
        raise click.BadParameter(f"{value!r} is not one of {', '.join(FORMATS)}")
    return v


def default_jobs() -> int:
    """The number of cores this process may use (the default of --jobs)."""
    try:
        return len(os.sched_getaffinity(0))  # the cores this process may use (containers, taskset)
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def option_in(group):
    """``click.option`` for the ``--help`` section ``group`` of a :class:`GroupedCommand`.

    Examples
    --------
    >>> gate = option_in("Gates")
    >>> cmd = click.command(cls=GroupedCommand)(gate("--max-gain", type=float)(lambda max_gain: None))
    >>> cmd.params[0].group
    'Gates'
    """

    def option(*names, **kw):
        return click.option(*names, cls=GroupedOption, group=group, **kw)

    return option


_io, _batch = option_in(IO_GROUP), option_in(BATCH_GROUP)


# --executor and --scheduler: where the files of a command are processed (the batch commands, and
# `metrics` over folders)
executor_options = _compose(
    _batch("--executor", metavar="local|dask", default="local", show_default=True,
           help="Where the files are processed: this machine (--jobs), or a Dask cluster (--scheduler, "
                "else a local one of --jobs workers; needs pip install 'smoothcli[dask]')."),
    _batch("--scheduler", metavar="tcp://HOST:PORT", default=None,
           help="The Dask scheduler of --executor dask (default: $SMOOTHCLI_SCHEDULER, else Dask's "
                "configuration, else a cluster on this machine for the run)."),
)

batch_options = _compose(
    _io("-f", "--format", "format", metavar="FMT", default=None, callback=check_format,
        help=f"Format at '-' (stdin/stdout): {', '.join(FORMATS)}. Required to read stdin; "
             "stdout defaults to the source's format."),
    _io("-q", "--quiet", is_flag=True, help="No progress bar, notes or summary; errors only."),
    _io("--report", metavar="FILE", default=None,
        help="Write a JSON report (one object per file: parameters and metrics of source vs "
             "output, e.g. volume_ratio) to FILE ('-' for stdout); with --skip-existing or --update, merged "
             "into the report FILE holds."),
    _io("--debug", is_flag=True, help="Show tracebacks for unexpected errors."),
    _batch("--glob", "glob", metavar="PATTERN", multiple=True,
           help="Files to take from source directories (repeatable; a pattern with '/' matches the "
                "path relative to the source directory). Default: every supported extension."),
    _batch("-j", "--jobs", type=click.IntRange(min=1), default=None, metavar="N",
           help="Cores to use (default: all). A batch runs N worker processes; a single file "
                "gives the kernel N threads. 1 is strictly serial. N above the core count is "
                "capped at it (more processes than cores only compete)."),
    _batch("--skip-existing", is_flag=True,
           help="Leave outputs that already exist untouched (resume an interrupted batch)."),
    _batch("--update", is_flag=True,
           help="Write an output only when it is missing or older than its source (as make and cp -u)."),
    _batch("--fail-fast", is_flag=True, help="Stop at the first file that fails."),
    executor_options,
    _batch("--shared-fs", is_flag=True,
           help="--executor dask: the workers read and write the paths themselves (every worker sees "
                "the same filesystem) instead of receiving and returning the files' bytes."),
)


PIN_FILE_LIMIT = 64 << 20  # bytes read from a --pin @file at most (a million indices take a few MB)
MAX_INDEX = 2**62  # vertex indices at or beyond this cannot be real (and overflow int64 arithmetic)


def parse_pins(ctx, param, value):
    """``--pin``: ``"1,2,3"`` or ``"@file"`` (one index per line; ``#`` comments) -> sorted tuple or None.

    Examples
    --------
    >>> parse_pins(None, None, "3, 1,2,3")
    (1, 2, 3)
    >>> parse_pins(None, None, None) is None
    True
    """
    if value is None or value == "":
        return None
    where = "--pin"
    text = value
    if value.startswith("@"):
        where = value[1:]
        try:
            with open(where, "rb") as f:
                data = f.read(PIN_FILE_LIMIT + 1)
        except OSError as e:
            raise click.BadParameter(f"cannot read {where}: {e.strerror or e}") from None
        if len(data) > PIN_FILE_LIMIT:
            raise click.BadParameter(f"{where} is larger than {PIN_FILE_LIMIT >> 20} MB: not a list of vertex "
                                     "indices") from None
        try:
            text = "\n".join(line.split("#", 1)[0] for line in data.decode("utf-8").splitlines())
        except UnicodeDecodeError:
            raise click.BadParameter(f"{where} is not UTF-8 text (one vertex index per line)") from None
    tokens = text.replace(",", " ").split()
    out = set()
    for tok in tokens:
        try:
            k = int(tok)
        except ValueError:
            show = tok if len(tok) <= 20 else tok[:20] + "..."
            raise click.BadParameter(f"{show!r} in {where} is not a vertex index (integers >= 0)") from None
        if not 0 <= k < MAX_INDEX:
            raise click.BadParameter(f"{k} in {where}: vertex indices are integers 0 <= i < 2^62 "
                                     "(and below each file's vertex count)")
        out.add(k)
    return tuple(sorted(out)) if out else None


def weights_option(help: str = "Neighbour weights of the Laplacian.", group=None):
    """``--weights``: one of WEIGHTS, default uniform (the help says what the weights are for)."""
    return option_in(group)("--weights", type=click.Choice(WEIGHTS), default="uniform", show_default=True,
                            help=help)


def boundary_option(help: str = "Boundary vertices: smoothed along the boundary curve, fixed, or free.",
                    group=None):
    """``--boundary``: one of BOUNDARIES, default curve."""
    return option_in(group)("--boundary", type=click.Choice(BOUNDARIES), default="curve", show_default=True,
                            help=help)
