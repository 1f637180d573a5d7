"""``smoothcli info``: what each file holds (kind, counts, topology, volume, area, length)."""
from __future__ import annotations

import os
import sys

import click

from smoothcli.cli.options import FORMATS, GroupedCommand, option_in
from smoothcli.cli.output import ExitCode, fmt, json_safe, one_line


def _sources(sources):
    """Expand directories into their supported files (sorted, hidden ones skipped)."""
    from smoothcli.cli.batch import supported_files

    for src in sources:
        if src != "-" and os.path.isdir(src):
            yield from supported_files(src)
        else:
            yield src


ROWS = (
    ("kind", "kind"), ("dimension", "dimension"), ("vertices", "vertices"), ("faces", "faces"),
    ("edges", "edges"), ("curves", "curves"), ("closed curves", "closed_curves"),
    ("components", "components"), ("boundary loops", "boundary_loops"), ("boundary edges", "boundary_edges"),
    ("watertight", "watertight"), ("consistently oriented", "consistently_oriented"),
    ("non-manifold edges", "non_manifold_edges"), ("degenerate faces", "degenerate_faces"),
    ("unreferenced vertices", "unreferenced_vertices"), ("volume", "volume"), ("area", "area"),
    ("length", "length"), ("mean edge length", "mean_edge_length"),
)


def _table(path, d):
    from rich.table import Table

    t = Table(title=path, show_header=False, title_justify="left")
    t.add_column("property", style="bold")
    t.add_column("value", justify="right")
    for label, key in ROWS:
        t.add_row(label, fmt(d.get(key)))
    box = d.get("bounding_box")
    if box:
        lo = ", ".join(f"{v:.6g}" for v in box["min"])
        hi = ", ".join(f"{v:.6g}" for v in box["max"])
        t.add_row("bounding box", f"({lo}) .. ({hi})")
    return t


@click.command(cls=GroupedCommand, own_group="Output", order=("Input",),
               context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("sources", metavar="SOURCE...", nargs=-1, required=True)
@click.option("--json", "as_json", is_flag=True,
              help="Print a JSON list with one object per file (always a list, even for one file).")
@option_in("Input")("-f", "--format", "format", type=click.Choice(FORMATS, case_sensitive=False), default=None,
                    help="Format of standard input ('-').")
@click.option("-q", "--quiet", is_flag=True,
              help="Print nothing but the errors: the exit code says whether every file could be read.")
def info(sources, as_json, format, quiet):
    """Describe shapes: kind, counts, topology (components, boundary loops, watertight, non-manifold
    and degenerate elements), volume, area, length, bounding box and mean edge length.

    Directories are searched for every supported file. Volume is null unless the surface is
    watertight and 3D. A file that cannot be read is one line on stderr (path: problem); the others
    are still reported, and the exit code is 1.

    \b
    Examples:
      smoothcli info bunny.ply
      smoothcli info scans/ --json | jq '.[] | select(.watertight | not) | .path'
      smoothcli noise in.ply - -f ply --seed 1 | smoothcli info - -f ply
      smoothcli info scans/ -q || echo "some scan cannot be read"
    """
    import json

    from smoothcli.analysis.info import describe
    from smoothcli.errors import InputError, SmoothcliError
    from smoothcli.io import read_shape

    if list(sources).count("-") > 1:
        raise click.UsageError("'-' (standard input) can be given once")
    if "-" in sources and format is None:
        raise click.UsageError("reading standard input ('-') needs -f/--format (e.g. -f ply)")
    console = None
    if not as_json and not quiet:
        from rich.console import Console

        console = Console()
    results, failed = [], 0
    for src in _sources(sources):
        name = "<stdin>" if src == "-" else src
        try:
            shape = read_shape(sys.stdin.buffer, format=format.lower()) if src == "-" else read_shape(src)
            d = json_safe(describe(shape))
        except InputError as e:
            failed += 1
            click.echo(f"{e.path}: {e.problem}" if e.path else f"{name}: {e.problem}", err=True)
            continue
        except SmoothcliError as e:
            failed += 1
            click.echo(f"{name}: {one_line(e)}", err=True)
            continue
        except OSError as e:
            failed += 1
            click.echo(f"{e.filename or name}: {e.strerror or one_line(e)}", err=True)
            continue
        except Exception as e:  # never a traceback: one line naming the file
            failed += 1
            click.echo(f"{name}: {type(e).__name__}: {one_line(e)}", err=True)
            continue
        entry = {"path": name, **d}
        if quiet:
            continue
        if as_json:
            results.append(entry)
        else:
            console.print(_table(name, d))
    if as_json and not quiet:
        click.echo(json.dumps(results, indent=2, allow_nan=False))
    sys.exit(ExitCode.FAILED if failed else ExitCode.OK)
