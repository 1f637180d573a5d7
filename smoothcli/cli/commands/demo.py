"""``smoothcli demo``: the central experiment on a bundled sample: Laplacian shrinks, Taubin does not."""
from __future__ import annotations

import os
import sys

import click

from smoothcli.cli.output import ExitCode

SAMPLE_NAMES = ("sphere", "torus", "hemisphere", "quad_torus", "ellipse", "helix")


def _measure_key(clean):
    """Which size shrinkage shows in: volume (closed 3D surface), area (other surfaces), enclosed area
    (closed 2D curves), length (other curves); returns ``(label, compare() key)``."""
    from smoothcli.mesh.cells import as_cells

    c = as_cells(clean.cells(), len(clean.vertices))
    if c.has_faces:
        closed = c.is_closed() and clean.vertices.shape[1] == 3
        return ("volume", "volume_ratio") if closed else ("area", "area_ratio")
    closed = clean.lines and all(len(ln) > 2 and ln[0] == ln[-1] for ln in clean.lines)
    if closed and clean.vertices.shape[1] == 2:
        return "enclosed area", "enclosed_area_ratio"
    return "length", "length_ratio"


def run_demo(sample="sphere", iterations=10, lambda_=0.5, pass_band=0.1, samples=5000):
    """Noisy sample, then every filter of the registry with the same N (and lambda, pass band where the
    filter has them); figures against the clean shape.

    Returns
    -------
    dict
        ``sample, source, measure, parameters`` and ``rows``: one dict per shape (clean, noisy, and
        each filter under its display name: Laplacian, Taubin, Cotangent, ...) with ``name,
        measure_change`` (relative change of the measure against the clean shape), ``rms_error``
        (RMS vertex displacement from the clean shape, in its mean edge lengths),
        ``hausdorff_relative`` (over the bounding-box diagonal) and ``roughness``; ``shapes``:
        name -> Shape; and ``stems``: name -> the file stem the demo writes it under (the filter's
        command name: ``hc`` for 'HC Laplacian').

    Examples
    --------
    >>> r = run_demo("sphere", samples=2000)
    >>> [row["name"] for row in r["rows"]][:5]
    ['clean', 'noisy', 'Laplacian', 'Taubin', 'Cotangent']
    >>> r["rows"][2]["measure_change"] < -0.03 < 0.005 > abs(r["rows"][3]["measure_change"])
    True
    """
    import warnings

    from smoothcli.analysis.metrics import compare
    from smoothcli.errors import SmoothcliWarning
    from smoothcli.filters import resolve_mu, specs
    from smoothcli.samples import load_sample

    clean, noisy, source = load_sample(sample)
    cells = noisy.cells()
    mu = resolve_mu(lambda_, None, pass_band)
    shared = {"iterations": iterations, "lambda_": lambda_, "pass_band": pass_band}
    results, stems = {}, {"clean": "clean", "noisy": "noisy"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothcliWarning)  # curves: cotangent falls back, said in the table
        for spec in specs():
            if spec.demo:
                params = spec.check({k: v for k, v in shared.items() if k in spec.defaults()})
                results[spec.display] = spec.run(noisy.vertices, cells, **params)
                stems[spec.display] = spec.name  # file names: the command's name, never a display name
    shapes = {"clean": clean, "noisy": noisy}
    shapes.update({name: noisy.with_vertices(V) for name, V in results.items()})
    label, key = _measure_key(clean)
    rows = []
    for name, shape in shapes.items():
        m = compare(clean, shape, samples=samples)
        ratio = m.get(key)
        rows.append({
            "name": name,
            "measure_change": None if ratio is None else ratio - 1.0,
            "rms_error": m.get("rms_displacement_rel"),
            "hausdorff_relative": m.get("hausdorff_relative"),
            "roughness": m.get("roughness"),
        })
    return {"sample": sample, "source": source, "measure": label,
            "parameters": {"iterations": iterations, "lambda": lambda_, "mu": mu, "pass_band": pass_band},
            "rows": rows, "shapes": shapes, "stems": stems}


def _pct(x, digits=2):
    return "-" if x is None else f"{100 * x:+.{digits}f}%"


def _num(x, fmt=".3f"):
    return "-" if x is None else format(x, fmt)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-o", "--output", "output", metavar="DIR", default="smoothcli-demo", show_default=True,
              help="Folder for the meshes the demo makes (created; files of the same names are replaced).")
@click.option("--sample", type=click.Choice(SAMPLE_NAMES), default="sphere", show_default=True,
              help="Bundled sample to run on (see sample_meshes/README.md).")
@click.option("-n", "--iterations", type=click.IntRange(min=1), default=10, show_default=True,
              help="N: iterations of every filter (a Taubin iteration is one lambda and one mu pass).")
@click.option("--lambda", "lambda_", type=click.FloatRange(min=0, max=1, min_open=True), default=0.5,
              show_default=True, metavar="LAMBDA", help="The lambda of the filters that have one, 0 < lambda <= 1.")
@click.option("--pass-band", type=float, default=0.1, show_default=True, metavar="KPB",
              help="Taubin's pass band k_PB: mu = 1/(k_PB - 1/lambda).")
@click.option("--json", "as_json", is_flag=True, help="Print the figures as JSON instead of a table.")
@click.option("-q", "--quiet", is_flag=True, help="Write the files and print nothing but errors.")
def demo(output, sample, iterations, lambda_, pass_band, as_json, quiet):
    """Noise, then every low-pass filter (Laplacian, Taubin, cotangent, ...) on a bundled sample.

    The noisy sample (Gaussian noise along the normals, sigma 0.2 mean edge lengths, fixed seed) is
    smoothed by every filter with the same N (and lambda where the filter has one). The table shows how much each one
    changed the volume (area, length) against the clean shape, its error against the clean shape and
    what roughness is left: Laplacian smoothing shrinks, Taubin's lambda|mu filter does not. The
    clean, noisy and smoothed meshes are written to DIR.

    \b
    Examples:
      smoothcli demo
      smoothcli demo --output /tmp/demo --sample torus -n 20
      smoothcli demo --json | jq '.rows[] | {name, measure_change}'
    """
    import json

    from smoothcli.errors import InputError, ParameterError, SmoothcliError
    from smoothcli.io import write_shape
    from smoothcli.io.atomic import make_parents
    from smoothcli.pictures import before_after
    from smoothcli.samples import SAMPLES, for_writing

    try:
        result = run_demo(sample, iterations, lambda_, pass_band)
    except ParameterError as e:
        raise click.UsageError(str(e)) from None
    ext = SAMPLES[sample].ext
    written = []
    try:
        make_parents(os.path.join(output, ""))  # the folder itself, as the parent of its entries
        for name, shape in result["shapes"].items():
            path = os.path.join(output, f"{sample}_{result['stems'][name]}.{ext}")
            write_shape(for_writing(shape, ext), path)
            written.append(path)
        picture = before_after(result["shapes"], os.path.join(output, f"{sample}_before_after.png"))
        written += [picture] if picture else []
    except InputError as e:  # names the file itself
        click.echo(str(e), err=True)
        sys.exit(ExitCode.FAILED)
    except (OSError, SmoothcliError) as e:
        where = getattr(e, "filename", None) or output
        click.echo(f"{where}: {getattr(e, 'strerror', None) or e}", err=True)
        sys.exit(ExitCode.FAILED)

    if quiet:
        return
    rows = result["rows"]
    if as_json:
        out = {k: v for k, v in result.items() if k not in ("shapes", "stems")}
        out["written"] = written
        click.echo(json.dumps(out, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    p = result["parameters"]
    console = Console()
    title = (f"{sample} ({result['source']}): lambda={p['lambda']:g}, N={p['iterations']}, "
             f"Taubin mu={p['mu']:.4f} (k_PB={p['pass_band']:g})")
    t = Table(title=title, title_justify="left")
    t.add_column("shape")
    t.add_column(f"{result['measure']} change", justify="right")
    t.add_column("RMS error (edge lengths)", justify="right")
    t.add_column("Hausdorff (% diagonal)", justify="right")
    t.add_column("roughness", justify="right")
    for r in rows:
        hd = r["hausdorff_relative"]
        t.add_row(r["name"], _pct(r["measure_change"]), _num(r["rms_error"]),
                  "-" if hd is None else f"{100 * hd:.3f}", _num(r["roughness"], ".4f"))
    console.print(t)
    by = {r["name"]: r for r in rows}
    lap, tau = by["Laplacian"]["measure_change"], by["Taubin"]["measure_change"]
    if lap is not None and tau is not None:
        console.print(f"Laplacian changed the {result['measure']} by {_pct(lap)}, Taubin by {_pct(tau)} "
                      f"(the noisy input: {_pct(by['noisy']['measure_change'])}).", highlight=False)
    names = ", ".join(os.path.basename(w) for w in written)
    console.print(f"wrote {len(written)} files to {output}/: {names}", highlight=False)
