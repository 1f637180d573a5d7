"""``smoothcli render``: shapes side by side in one PNG, one camera for all, optionally as heat maps.

A thin layer over :func:`smoothcli.pictures.render`. Nothing heavy is imported at module level, and
PyVista (the ``render`` extra) only when a picture is drawn, so ``smoothcli render --help`` and every
other command stay quick.
"""
from __future__ import annotations

import os
import re
import sys

import click

from smoothcli.cli.options import FORMATS, GroupedCommand, check_format, option_in
from smoothcli.cli.output import ExitCode, one_line

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
# The names of smoothcli.pictures.camera.VIEWS, listed here so that --help needs no numpy (a test
# keeps them in sync).
VIEWS = ("iso", "front", "back", "left", "right", "top", "bottom")


def _parse_size(ctx, param, value):
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value or "")
    if not m:
        raise click.BadParameter(f"{value!r} is not WIDTHxHEIGHT in pixels, e.g. 640x480")
    w, h = int(m.group(1)), int(m.group(2))
    if not (0 < w <= 8192 and 0 < h <= 8192):
        raise click.BadParameter(f"{value!r}: width and height must be 1 to 8192 pixels")
    return w, h


@click.command(cls=GroupedCommand, own_group="Output", context_settings=CONTEXT)
@click.argument("meshes", metavar="MESH...", nargs=-1, required=True)
@click.option("-o", "--output", required=True, metavar="OUT.png",
              help="The PNG to write (a name ending in .png; written atomically; '-' for standard output).")
@click.option("--label", "labels", multiple=True, metavar="TEXT",
              help="Caption of a panel, once per MESH in order (default: the file names).")
@option_in("Colour")("--reference", metavar="CLEAN", default=None,
                     help="Colour every mesh by its exact distance (per vertex) to this surface.")
@option_in("Colour")("--color-by", type=click.Choice(["distance", "normal-error"]), default=None,
                     help="With --reference: distance (default), or normal-error: each face by the angle between "
                          "its normal and that of the same face of CLEAN.")
@option_in("Colour")("--color-max", type=click.FloatRange(min=0, min_open=True), default=None, metavar="VALUE",
                     help="Top of the colour scale, in mesh units (degrees for normal-error); larger values take its "
                          "colour. Default: the largest value over all the panels. Set it to compare pictures made "
                          "apart, or to see past a few outliers (flipped faces).")
@click.option("--size", default="640x480", show_default=True, metavar="WxH", callback=_parse_size,
              help="Size of one panel in pixels: N meshes make an image N x W wide.")
@option_in("View")("--view", type=click.Choice(VIEWS), default=None,
                   help="Where the camera looks from, +Z up (front looks from -Y). Default iso, or top when every "
                        "mesh is 2D.")
@option_in("View")("--azimuth", type=float, default=None, metavar="DEG",
                   help="Turn the camera about +Z from the view's direction (90 = right).")
@option_in("View")("--elevation", type=click.FloatRange(-90, 90), default=None, metavar="DEG",
                   help="Lift the camera above the horizon (90 = top).")
@option_in("View")("--shading", type=click.Choice(["flat", "smooth"]), default="flat", show_default=True,
                   help="flat shows every facet; smooth interpolates vertex normals.")
@option_in("View")("--edges", is_flag=True, help="Draw the faces' edges.")
@click.option("--background", type=click.Choice(["white", "transparent"]), default="white", show_default=True)
@option_in("Colour")("--palette", is_flag=True,
                     help="Write an 8-bit palette PNG (about a third of the size; for documentation).")
@option_in("Input")("-f", "--format", "format", metavar="FMT", default=None, callback=check_format,
                    help=f"Format of a MESH or CLEAN given as '-' (standard input): {', '.join(FORMATS)}.")
@click.option("--debug", is_flag=True, help="Show a traceback for an unexpected error.")
def render(meshes, output, labels, reference, color_by, color_max, size, view, azimuth, elevation, shading,
           edges, background, palette, format, debug):
    """Draw meshes, curves or point sets side by side in one PNG, all seen by one camera.

    Every panel shows the same view of the bounding box of all the meshes (one parallel-projection
    camera), so a difference between panels is a difference between the shapes; each panel has its
    file name (or --label) under it. With --reference CLEAN every mesh is coloured by the exact
    distance of each vertex to CLEAN's surface (the same code as `metrics`), on one scale for all the
    panels, with a colour bar in the mesh's units and in percent of CLEAN's bounding-box diagonal;
    --color-by normal-error colours faces by their normal's angle to CLEAN's same face.

    Rendering is off-screen (PyVista/VTK; no display needed) and needs the render extra:
    pip install 'smoothcli[render]'.

    \b
    Examples:
      smoothcli render noisy.ply smooth.ply -o compare.png
      smoothcli render noisy.ply taubin.ply --reference clean.ply -o error.png --size 400x300
      smoothcli render noisy.ply smooth.ply --reference clean.ply --color-by normal-error -o normals.png
      smoothcli render part.obj -o part.png --view front --edges --background transparent
      smoothcli render scan.ply -o scan.png --azimuth 30 --elevation 20 --shading smooth

    \b
    Exit codes: 0 written; 1 a file could not be read or drawn, or OUT.png not written (one line naming
    it; no image is left); 2 usage error, or the render extra is missing.
    """
    if labels and len(labels) != len(meshes):
        raise click.UsageError(f"{len(labels)} --label for {len(meshes)} meshes: give one per MESH, in order")
    if color_by is not None and reference is None:
        raise click.UsageError("--color-by needs --reference CLEAN")
    if (list(meshes) + [reference]).count("-") > 1:
        raise click.UsageError("only one of MESH... and --reference can be '-' (standard input)")
    if output != "-":  # before any work, and before PyVista is imported: the one guard of written files
        from smoothcli.cli.guard import check_output

        if os.path.splitext(output)[1].lower() != ".png":  # the format is the extension's: PNG
            raise click.BadParameter(f"{output}: the picture is a PNG, name it OUT.png (or '-' for stdout)",
                                     param_hint="'-o' / '--output'")
        check_output(output, [m for m in (*meshes, reference) if m not in (None, "-")], what="picture",
                     param_hint="'-o' / '--output'", create_parents=False)

    from smoothcli.errors import InputError, ParameterError
    from smoothcli.pictures import RENDER_MISSING, has_renderer, write_png
    from smoothcli.pictures import render as draw

    def fail(line, code=ExitCode.FAILED):
        click.echo(line, err=True)
        sys.exit(code)

    if not has_renderer():
        fail(f"error: {RENDER_MISSING}", ExitCode.USAGE)
    try:
        image = draw(list(meshes), labels=list(labels) or None, reference=reference, color_by=color_by,
                     color_max=color_max, size=size, view=view, azimuth=azimuth, elevation=elevation,
                     shading=shading, edges=edges, background=background, format=format)
    except InputError as e:
        fail(str(e))
    except ParameterError as e:
        raise click.UsageError(str(e)) from None
    except OSError as e:
        fail(f"{e.filename or '?'}: {e.strerror or one_line(e)}")
    except ImportError as e:  # the extra is there but broken (e.g. a VTK wheel without its libraries)
        fail(f"error: {one_line(e)}; {RENDER_MISSING}", ExitCode.USAGE)
    except Exception as e:  # a bug or an unforeseen input: one line, never a traceback
        if debug:
            import traceback

            traceback.print_exc()
        fail(f"{output}: {type(e).__name__}: {one_line(e)}")
    try:
        write_png(image, output, palette=palette)
    except OSError as e:
        fail(f"{'<stdout>' if output == '-' else output}: {e.strerror or one_line(e)}")
