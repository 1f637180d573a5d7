"""The ``denoise`` family of the filter registry: feature-preserving denoising by normal filtering.

Three normal filters (``guided``: Zhang et al. 2015; ``bilateral``: Zheng et al. 2011; ``sun``: Sun et
al. 2007) share one vertex update (Sun et al. 2007); the implementation is
:mod:`smoothcli.filters.denoising.engine`. This module declares the family's :class:`FilterSpec`, from
which ``smoothcli denoise``, ``smoothcli filters`` and ``tune --filter denoise`` are generated, and
imports no numpy.
"""
from __future__ import annotations

from smoothcli.errors import ParameterError
from smoothcli.filters.denoising.parameters import BOUNDARIES, DEFAULT_METHOD, DEFAULTS, METHODS, PARAMETERS


def denoise(vertices, faces, method=DEFAULT_METHOD, *, normal_iterations=None, vertex_iterations=None,
            sigma_s=None, sigma_r=None, radius=None, threshold=None, blend=None, defaults="mesh",
            boundary="free", pinned=None, callback=None, backend=None, report=None):
    """Feature-preserving denoising: filter the face normals, then move the vertices to fit them.

    Pure and non-mutating; parameters left at None are chosen from the mesh. The parameters, their
    units and ranges are those of :func:`smoothcli.filters.denoising.engine.denoise` (``smoothcli
    denoise --help`` lists them with the literature's values).

    Parameters
    ----------
    vertices : (n, 3) array_like
    faces : (m, k) int array, list of polygons, or Cells
    method : {'guided', 'bilateral', 'sun'}
    normal_iterations, vertex_iterations, sigma_s, sigma_r, radius, threshold, blend, defaults, boundary,
    pinned, callback, backend, report
        See :func:`smoothcli.filters.denoising.engine.denoise`.

    Returns
    -------
    (n, 3) float64 array
        New vertex positions (the faces are unchanged).

    Examples
    --------
    A cube with noisy vertices comes back with flatter faces:

    >>> import numpy as np, trimesh
    >>> cube = trimesh.creation.box().subdivide().subdivide()
    >>> noisy = cube.vertices + np.random.default_rng(0).normal(0, 0.01, cube.vertices.shape)
    >>> out = denoise(noisy, cube.faces)
    >>> off = lambda P: np.abs(np.abs(P).max(axis=1) - 0.5).max()  # distance from the cube's faces
    >>> bool(off(out) < off(noisy))
    True
    """
    from smoothcli.filters.denoising.engine import denoise as run

    return run(vertices, faces, method, normal_iterations=normal_iterations, vertex_iterations=vertex_iterations,
               sigma_s=sigma_s, sigma_r=sigma_r, radius=radius, threshold=threshold, blend=blend, defaults=defaults,
               boundary=boundary, pinned=pinned, callback=callback, backend=backend, report=report)
def _registry_parameter(p, metavar):
    """The registry's :class:`~smoothcli.filters.registry.Parameter` of one of :data:`PARAMETERS`."""
    from smoothcli.filters import registry as r

    takers = [m for m in METHODS if m in p.literature]
    literature = ", ".join(f"{m} {p.literature[m]:g}" for m in takers)
    if len(set(p.literature.values())) == 1:
        literature = f"{next(iter(p.literature.values())):g}"
    default = f"Default: {p.from_mesh}." if p.from_mesh else "Default: the literature's."
    only = "" if len(takers) == len(METHODS) else f"{', '.join(takers)}: "
    text = (f"{only}{p.help[0].upper() + p.help[1:]}, {p.range_text().replace(p.name, metavar)}, in {p.units}. "
            f"Literature: {literature}. {default}")
    return r.Parameter(p.name, "int" if p.kind is int else "float", None, text, "--" + p.name.replace("_", "-"),
                       low=p.low, high=p.high, low_open=p.low_open, high_open=p.high_open, metavar=metavar)


def _resolve(params):
    """A parameter given for a method that does not take it is a usage error (naming both options)."""
    method = params["method"]
    for name, p in PARAMETERS.items():
        if params.get(name) is not None and method not in p.literature:
            takers = " or ".join(m for m in METHODS if m in p.literature)
            raise ParameterError(f"{name.replace('_', '-')} applies to method {takers} only, not {method}",
                                 params=(name, "method"))
    return params


def _search(fixed):
    """What ``tune`` searches: the method (a choice), then that method's iteration counts and its
    range parameter (sigma_r; sun's threshold)."""
    from smoothcli.filters.registry import SearchAxis

    method = fixed.get("method", DEFAULT_METHOD)
    axes = [SearchAxis.of_choices("method", METHODS)]
    if method == "sun":
        axes.append(SearchAxis("threshold", 0.2, 0.9, low_limit=0.0))
    else:
        axes.append(SearchAxis("sigma_r", 0.15, 0.6, log=True, low_limit=0.05, high_limit=2.0))
    axes += [SearchAxis("normal_iterations", 1, 40, log=True, kind="int", high_limit=200),
             SearchAxis("vertex_iterations", 2, 60, log=True, kind="int", low_limit=1, high_limit=300)]
    return tuple(axes)


def _cost(params):
    """A run's cost in vertex passes (guided runs the vertex iterations after every normal one)."""
    n = params.get("normal_iterations") or 20
    v = params.get("vertex_iterations") or 10
    return n * (v if params.get("method") == "guided" else 1) + v


def _spec():
    from smoothcli.filters import registry as r

    metavars = {"normal_iterations": "N", "vertex_iterations": "N", "sigma_s": "S", "sigma_r": "R",
                "radius": "R", "threshold": "T", "blend": "A"}
    method = r.Parameter("method", "choice", DEFAULT_METHOD,
                         "guided: Zhang et al. 2015 (guided mesh normal filtering); bilateral: Zheng et al. 2011 "
                         "(bilateral normal filtering, local); sun: Sun et al. 2007.", "--method", short="-m",
                         choices=METHODS)
    defaults = r.Parameter("defaults", "choice", "mesh",
                           "Parameters not given: chosen from the mesh (noise level, SURE), or the literature's "
                           "(the authors' code's defaults: no noise estimate, no SURE, no blend).", "--defaults",
                           choices=DEFAULTS)
    boundary = r.Parameter("boundary", "choice", "free",
                           "Vertices on a side used by one face (the rims of holes): move like the others, "
                           "or stay.", "--boundary", choices=BOUNDARIES, group=r.GROUPS[1])
    return r.FilterSpec(
        name="denoise",
        summary="Feature-preserving denoising: guided, bilateral, Sun normal filtering.",
        description="Keeps sharp edges and corners that taubin rounds. Each method filters the face normals "
                    "(guided: a joint bilateral filter steered by the normals of the most consistent nearby "
                    "patch; bilateral: a bilateral filter on normals; sun: a thresholded average), then moves "
                    "every vertex towards the planes of its faces (Sun et al. 2007). Parameters not given are "
                    "chosen from the mesh: the noise level from the residual of a Taubin low-pass, the "
                    "iteration count and a blend with that low-pass by Stein's unbiased risk estimate, so that "
                    "CAD parts and scans both get their best; --defaults literature uses the published values "
                    "instead. Lengths are relative to the mesh (the same result at any scale). Polygon meshes "
                    "keep their faces (normals from the polygon's fan triangles). Curves and points are refused "
                    "(exit 1): use taubin.",
        reference="Zhang, Deng, Zhang, Bouaziz, Liu, Guided Mesh Normal Filtering, Pacific Graphics 2015; "
                  "Zheng, Fu, Au, Tai, Bilateral Normal Filtering for Mesh Denoising, TVCG 2011; Sun, Rosin, "
                  "Martin, Langbein, Fast and Effective Feature-Preserving Mesh Denoising, TVCG 2007",
        parameters=(method,) + tuple(_registry_parameter(p, metavars[n]) for n, p in PARAMETERS.items())
        + (defaults, boundary, r.PINNED_PARAMETER),
        run=denoise,
        resolve=_resolve,
        search=_search,
        cost=_cost,
        demo=False,
        examples=("smoothcli denoise noisy.obj clean.obj                      # guided, parameters from the mesh",
                  "smoothcli denoise part.stl out.stl --method bilateral",
                  "smoothcli denoise scan.ply out.ply --boundary fixed --pin @anchors.txt",
                  "smoothcli denoise noisy.obj ref.obj --defaults literature  # Zhang et al.'s defaults",
                  "smoothcli denoise scans/ out/ --jobs 2 --report report.json",
                  "smoothcli noise in.ply - -f ply --sigma 0.3 | smoothcli denoise - out.ply -f ply"),
    )


SPEC = _spec()
