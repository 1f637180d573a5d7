"""``smoothcli denoise``: feature-preserving denoising (guided, bilateral, Sun normal filtering).

The command parses its options, checks them once (a bad value is exit 2 before any file is touched)
and hands :func:`denoise_shape` to the batch engine. The options mirror
:data:`smoothcli.filters.denoise.PARAMETERS` (a test keeps ranges, defaults and names equal); they
are written out here so that ``--help`` imports no numpy.
"""
from __future__ import annotations

import click

from smoothcli.cli.options import batch_options, parse_pins, sources_dest
from smoothcli.errors import InputError

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
METHODS = ("guided", "bilateral", "sun")
UNIT = "mean distances between the centroids of side-sharing faces"
# option -> the methods that take it
APPLIES = {
    "sigma_s": ("guided", "bilateral"),
    "sigma_r": ("guided", "bilateral"),
    "radius": ("guided",),
    "threshold": ("sun",),
}


def denoise_shape(shape, callback=None, **params):
    """Denoise ``shape`` with :func:`smoothcli.filters.denoise.denoise`; the batch engine's transform.

    Parameters
    ----------
    shape : smoothcli.mesh.shape.Shape
    callback : callable, optional
        ``callback(i, n)`` as the work progresses.
    **params
        Keyword arguments of ``denoise`` (``pinned`` as a sequence of indices).

    Returns
    -------
    Shape
        Same faces, properties and format, new vertices (``shape`` is not changed).

    Raises
    ------
    InputError
        A curve or points (no faces), a 2D shape, non-finite coordinates (the batch adds the name).
    ParameterError
        From the engine, e.g. a pinned index beyond this shape's vertex count.

    Examples
    --------
    >>> import numpy as np
    >>> from smoothcli.mesh.shape import Shape
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0.2], [0, 1, 0]])
    >>> out = denoise_shape(Shape(V, np.array([[0, 1, 2], [0, 2, 3]])), defaults="literature")
    >>> out.vertices.shape, bool(np.all(out.faces == [[0, 1, 2], [0, 2, 3]]))
    ((4, 3), True)
    """
    import numpy as np

    from smoothcli.filters.denoise import denoise

    if shape.kind == "curve":
        raise InputError(None, "is a curve (no faces): denoise needs a surface; smooth curves with taubin")
    if shape.kind == "points":
        raise InputError(None, "has no faces (points): denoise needs a surface")
    if params.get("pinned") is not None:
        params["pinned"] = np.asarray(params["pinned"], dtype=np.int64)
    V = denoise(shape.vertices, shape.faces, callback=callback, **params)
    return shape.with_vertices(V)


def _positive(high):
    return click.FloatRange(min=0, max=high, min_open=True)


@click.command(context_settings=CONTEXT)
@sources_dest
@click.option("-m", "--method", type=click.Choice(METHODS), default="guided", show_default=True,
              help="guided: Zhang et al. 2015 (guided mesh normal filtering); bilateral: Zheng et al. 2011 "
                   "(bilateral normal filtering, local); sun: Sun et al. 2007.")
@click.option("--normal-iterations", type=click.IntRange(1, 500), default=None, metavar="N",
              help="Normal filtering iterations, 1..500 (guided: each followed by the vertex iterations). "
                   "Literature: 20. Default: the count up to 20 with the least estimated error (SURE).")
@click.option("--vertex-iterations", type=click.IntRange(1, 500), default=None, metavar="N",
              help="Vertex update iterations, 1..500 (Sun et al. 2007, eq. 7). Default (literature): guided 10 "
                   "after every normal iteration, bilateral 10, sun 50.")
@click.option("--sigma-s", type=_positive(10), default=None, metavar="S",
              help=f"guided, bilateral: spatial Gaussian width, 0 < S <= 10, in {UNIT}. Default (literature): 1.")
@click.option("--sigma-r", type=_positive(10), default=None, metavar="R",
              help="guided, bilateral: range Gaussian width, 0 < R <= 10, in normal differences |n_i - n_j| "
                   "(0.35 is about 20 degrees). Literature: 0.35. Default: 0.35 x sqrt(noise / 0.28 mean edge "
                   "lengths), within [0.2, 0.5].")
@click.option("--radius", type=_positive(10), default=None, metavar="R",
              help=f"guided: neighbourhood radius, 0 < R <= 10, in {UNIT}. Default (literature): 2.")
@click.option("--threshold", type=click.FloatRange(0, 1, max_open=True), default=None, metavar="T",
              help="sun: normals whose dot product with the face's is at most T get no weight, 0 <= T < 1. "
                   "Default (literature): 0.5.")
@click.option("--blend", type=click.FloatRange(0, 1), default=None, metavar="A",
              help="Share of the output taken from the isotropic Taubin low-pass of the input (10 iterations, "
                   "lambda 0.5, kPB 0.1), 0 <= A <= 1. Literature: 0. Default: the share with the least "
                   "estimated error (SURE), in steps of 0.1.")
@click.option("--literature", is_flag=True,
              help="Take the literature's value for every parameter not given (the authors' code's defaults): "
                   "no noise estimate, no SURE, no blend.")
@click.option("--boundary", type=click.Choice(("free", "fixed")), default="free", show_default=True,
              help="Vertices on a side used by one face (the rims of holes): move like the others, or stay.")
@click.option("--pin", "pinned", metavar="IDX,... | @FILE", callback=parse_pins, default=None,
              help="Vertices that do not move: comma-separated indices or @file (one per line).")
@batch_options
def denoise(sources, dest, method, normal_iterations, vertex_iterations, sigma_s, sigma_r, radius, threshold,
            blend, literature, boundary, pinned, **kw):
    """Feature-preserving denoising: filter the face normals, then move the vertices to fit them.

    Keeps sharp edges and corners that taubin rounds. Each method filters the face normals (guided:
    a joint bilateral filter steered by the normals of the most consistent nearby patch; bilateral:
    a bilateral filter on normals; sun: a thresholded average), then moves every vertex towards the
    planes of its faces (Sun et al. 2007). Parameters not given are chosen from the mesh: the noise
    level from the residual of a Taubin low-pass, the iteration count and a blend with that low-pass
    by Stein's unbiased risk estimate, so that CAD parts and scans both get their best; --literature
    uses the published values instead. Lengths are relative to the mesh (the same result at any
    scale). Polygon meshes keep their faces. Curves and points are refused (exit 1): use taubin.

    \b
    Examples:
      smoothcli denoise noisy.obj clean.obj                      # guided, parameters from the mesh
      smoothcli denoise part.stl out.stl --method bilateral
      smoothcli denoise scan.ply out.ply --boundary fixed --pin @anchors.txt
      smoothcli denoise noisy.obj ref.obj --literature            # Zhang et al.'s defaults
      smoothcli denoise scans/ out/ --jobs 2 --report report.json
      smoothcli noise in.ply - -f ply --sigma 0.3 | smoothcli denoise - out.ply -f ply

    \b
    Exit codes: 0 done, 1 some file failed (listed one per line at the end), 2 usage error.
    """
    from smoothcli.cli.batch import BatchOptions, run_batch

    given = {"sigma_s": sigma_s, "sigma_r": sigma_r, "radius": radius, "threshold": threshold}
    for name, value in given.items():
        if value is not None and method not in APPLIES[name]:
            opt = "--" + name.replace("_", "-")
            raise click.BadParameter(f"applies to --method {' or '.join(APPLIES[name])} only, not {method}",
                                     param_hint=f"'{opt}'")
    params = {"method": method, "defaults": "literature" if literature else "mesh", "boundary": boundary,
              "pinned": pinned, "normal_iterations": normal_iterations, "vertex_iterations": vertex_iterations,
              "blend": blend, **{k: v for k, v in given.items() if method in APPLIES[k]}}
    opts = BatchOptions.pop_from(kw, command="denoise")
    code = run_batch(sources, dest, denoise_shape, params, opts)
    click.get_current_context().exit(code)


__all__ = ["denoise", "denoise_shape"]
