"""``smoothcli convert SOURCE... DEST``: re-encode shapes between formats, every coordinate kept.

The batch engine with the identity transform: folders, ``-``, ``--jobs``, ``--skip-existing``,
``--update`` and ``--report`` work as for every other command. The writers print float64 coordinates
with Python's shortest round-trip repr (text formats) or their bytes (binary PLY), so each coordinate
comes back bit for bit; binary STL stores float32, so a float64 shape that float32 cannot hold exactly
is refused for it (use ``--ascii`` or another format) rather than rounded.
"""
from __future__ import annotations

import os
import sys

import click

from smoothcli.cli.options import IO_GROUP, GroupedCommand, GroupedOption, batch_options, check_format, sources_dest

FLOAT32_LOSS = ("binary STL stores float32 coordinates and {n} of these would change: use --ascii (or "
                "PLY) to keep them bit for bit")


def convert_shape(shape, float32_target=False):
    """The shape unchanged (the writer re-encodes it); with ``float32_target`` (binary STL), refuse a
    shape whose coordinates float32 would round.

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.mesh.shape import Shape
    >>> s = Shape(np.array([[0.5, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    >>> convert_shape(s, float32_target=True) is s
    True
    >>> convert_shape(Shape(s.vertices + 0.1, s.faces), float32_target=True)
    Traceback (most recent call last):
    ...
    smoothcli.errors.InputError: binary STL stores float32 coordinates and 9 of these would change: ...
    """
    if float32_target:
        import numpy as np

        from smoothcli.errors import InputError

        V = np.asarray(shape.vertices, dtype=np.float64)
        with np.errstate(over="ignore"):
            n = int(np.count_nonzero(V.astype(np.float32).astype(np.float64) != V))
        if n:
            raise InputError(None, FLOAT32_LOSS.format(n=n))
    return shape


def _target_format(sources, dest, to, fmt):
    """The output format when every output has the same one (``--to``, ``-f`` at stdout, DEST's
    extension for one file), else None (each output keeps its source's)."""
    if to:
        return to
    if dest == "-":
        return fmt
    if len(sources) == 1 and not os.path.isdir(sources[0]) and not os.path.isdir(dest) and not dest.endswith("/"):
        return os.path.splitext(dest)[1].lower().lstrip(".") or None
    return None


@click.command(cls=GroupedCommand, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@sources_dest
@click.option("--to", "to", metavar="FMT", default=None, callback=check_format, cls=GroupedOption, group=IO_GROUP,
              help="Format of the outputs written into a DEST directory (their extension replaced). "
                   "Default: each keeps its source's; a DEST file's extension names its format.")
@click.option("--ascii", "encoding", flag_value="ascii", default=None, cls=GroupedOption, group=IO_GROUP,
              help="Write PLY and STL as text.")
@click.option("--binary", "encoding", flag_value="binary", cls=GroupedOption, group=IO_GROUP,
              help="Write PLY (little-endian) and STL as binary. Default: the source's encoding, else binary.")
@batch_options
def convert(sources, dest, to, encoding, **kw):
    """Re-encode shapes between formats (PLY, OBJ, OFF, STL, XYZ, ...), every coordinate bit for bit.

    SOURCE and DEST work like cp: files, directories (mirrored; --to names the outputs' format), or '-'
    for stdin/stdout. Faces, polylines and per-vertex properties go wherever the target format can hold
    them; a format that cannot (a curve as STL) fails that file with one line. Binary STL holds float32
    only: a shape it would round is refused (use --ascii).

    \b
    Examples:
      smoothcli convert scan.obj scan.ply
      smoothcli convert scans/ ply/ --to ply --jobs 4
      smoothcli convert part.stl part_ascii.stl --ascii
      smoothcli convert in.ply - -f obj | less

    \b
    Exit codes: 0 done, 1 some file failed (listed one per line at the end), 2 usage error.
    """
    import dataclasses

    from smoothcli.cli.batch import BatchOptions, run_batch

    opts = dataclasses.replace(BatchOptions.pop_from(kw, command="convert"), encoding=encoding, to=to)
    target = _target_format(list(sources), dest, to, opts.format)
    params = {"float32_target": target == "stl" and encoding != "ascii"}
    sys.exit(run_batch(sources, dest, convert_shape, params, opts))
