"""``smoothcli metrics``: shrinkage, volume and error of candidates against a reference, with gates.

Nothing heavy is imported at module level: ``smoothcli --help`` and ``smoothcli metrics --help`` stay
free of numpy, scipy and trimesh.
"""
from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import sys

import click

from smoothcli.analysis.metric_keys import DEFAULT_SAMPLES, KEYS
from smoothcli.cli.options import BATCH_GROUP, FORMATS, GroupedCommand, check_format, executor_options, option_in
from smoothcli.cli.output import ExitCode, fmt, one_line

# The people's table when several candidates share it and --only is not given: one size ratio (the most
# telling that applies: volume, else enclosed area, area, length) and the main errors, short headers.
SIZES = ("volume_ratio", "enclosed_area_ratio", "area_ratio", "length_ratio")
SUMMARY = {"volume_ratio": "volume", "enclosed_area_ratio": "encl.area", "area_ratio": "area",
           "length_ratio": "length", "radius_ratio": "radius", "rms_displacement_rel": "disp",
           "normal_error_deg": "normal", "ev": "Ev", "hausdorff_relative": "Hd", "roughness": "rough"}
SUMMARY_CAPTION = ("{sizes}, radius: ratios candidate / reference; disp: rms_displacement_rel; normal: "
                   "normal_error_deg; Hd: hausdorff_relative; rough: roughness (the reference's: {rough}). "
                   "--json or --csv give every figure; --only picks columns.")

GATE_KEYS = ("volume_ratio", "hausdorff_relative", "normal_error_deg")  # what the gates read

HELP = f"""Measure how much each CANDIDATE shrank or deformed against REFERENCE.

CANDIDATE may be a folder: every supported file under it ({", ".join(FORMATS)}) is measured, one row
each, in sorted order (the reference itself is skipped there). When REFERENCE is a folder, the one
CANDIDATE must be a folder too, and each reference file is paired with the candidate at the same
relative path, or, when there is none, with the one candidate that differs from it only in its
extension (clean/a/b.obj with out/a/b.ply); a file with no partner is one line on stderr (exit 1)
and the others are still measured. '-' reads one of the files from standard input (with -f).
Figures that do not apply are null in JSON, empty in CSV and left out of the table: volume needs
closed 3D surfaces, displacements the same vertex count, normal_error_deg and ev the same face
count; distances (hausdorff, mean_surface_distance) always apply. --only computes only what the
figures named (and the gates) need: the distance figures cost the most.

\b
Definitions (r = reference, c = candidate):
  volume_ratio      |volume| of c / r (closed 3D surfaces); area_, length_,
                    enclosed_area_ratio likewise (surfaces, curves, closed 2D curves)
  radius_ratio      mean distance of the vertices to their centroid, c / r
  centroid_shift    |centroid c - centroid r|;  bbox_diagonal_ratio c / r
  *_displacement    mean, rms, max of |c_i - r_i|; *_rel over r's mean edge length
  normal_error_deg  mean angle between the normals of face k of r and of c;
                    normal_error_rms_deg their root mean square; flipped_faces
                    how many turned by more than 90 degrees
  ev                Sun et al. 2007: sqrt(sum A_i d_i^2 / sum A_i) / L, d_i the
                    distance of c's vertex i to r's surface, A_i a third of its
                    triangles' area, L r's bounding-box diagonal
  hausdorff         two-sided, exact distances at vertices and refined samples;
                    the true value is within hausdorff_sampling_bound above it
  hausdorff_relative  hausdorff / r's bounding-box diagonal
  roughness         mean |uniform Laplacian| / mean edge length (c; _reference: r)

\b
Quality gates (exit 3 when a candidate breaks one; each break is one line on stderr):
  --max-volume-change PCT   |volume_ratio - 1| x 100 > PCT
  --max-hausdorff REL       hausdorff_relative > REL
  --max-normal-error DEG    normal_error_deg > DEG
A gate whose figure does not apply to a candidate is not checked (a note says so). A threshold
must be a number >= 0 (NaN or a negative one is a usage error, exit 2).

\b
Heat maps (--heatmap OUT.ply, or a folder with several candidates): the candidate written as a PLY
with per-vertex properties distance and quality (float64: the exact distance of the vertex to the
reference surface) and red/green/blue from the YlOrRd colour map, pale yellow at 0 to dark red at the
largest distance of that candidate (or at --heatmap-max, for one scale across files); MeshLab and
ParaView show the colours as they open it. In a folder each candidate gets OUT/NAME.ply, NAME its
path relative to the folder it came from (else its file name) without its extension.

\b
Examples:
  smoothcli metrics clean.ply smoothed.ply
  smoothcli metrics clean.ply out/ --csv > metrics.csv
  smoothcli metrics clean.ply out/ --json --only volume_ratio,hausdorff_relative
  smoothcli taubin noisy.ply - -f ply | smoothcli metrics clean.ply - -f ply
  smoothcli metrics clean.ply smoothed.ply --max-volume-change 1 --max-hausdorff 0.01 || echo shrunk
  smoothcli metrics clean/ out/ --csv > metrics.csv      # each out/X against clean/X
  smoothcli metrics clean.ply smoothed.ply --heatmap error.ply

\b
Exit codes: 0 all measured and every gate kept; 1 a file could not be read or measured or has no
partner (one line naming it; the others are still measured); 2 usage error; 3 a gate broken;
130 interrupted.
"""


def _parse_only(ctx, param, value):
    if value is None:
        return None
    keys = [k.strip() for k in value.split(",") if k.strip()]
    bad = [k for k in keys if k not in KEYS]
    if bad or not keys:
        raise click.BadParameter(f"unknown key {', '.join(map(repr, bad)) or '(none given)'}; "
                                 f"valid keys: {', '.join(KEYS)}")
    return tuple(dict.fromkeys(keys))


def _threshold(ctx, param, value):
    """A gate's threshold: a number >= 0 (inf keeps every candidate); NaN would switch the gate
    off silently, so it is refused like a negative number."""
    if value is None:
        return None
    if math.isnan(value) or value < 0:
        raise click.BadParameter(f"{value!r} is not a threshold: give a number >= 0")
    return value


def _heatmap_top(ctx, param, value):
    if value is not None and not (value > 0):  # also NaN
        raise click.BadParameter(f"{value!r} is not a distance: give a number > 0")
    return value


def _same_file(a, b):
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _expand(candidates, reference):
    """(candidate path, its path relative to the folder it came from, or None), with folders
    expanded into their supported files (sorted; hidden files skipped), and the empty folders."""
    from smoothcli.cli.batch import supported_files

    out, empty = [], []
    for c in candidates:
        if c == "-" or not os.path.isdir(c):
            out.append((c, None))
            continue
        # the reference against itself says nothing
        found = [p for p in supported_files(c) if reference == "-" or not _same_file(p, reference)]
        if not found:
            empty.append(c)
        out += [(p, os.path.relpath(p, c)) for p in found]
    return out, empty


def _pair_folders(ref_dir, cand_dir):
    """(reference, candidate, relative path) for each file of ``ref_dir`` and its partner in
    ``cand_dir`` (the same relative path, else the one file that differs from it only in its
    extension), and one line for each file without a partner."""
    from smoothcli.cli.batch import supported_files

    refs = [os.path.relpath(p, ref_dir) for p in supported_files(ref_dir)]
    cands = [os.path.relpath(p, cand_dir) for p in supported_files(cand_dir)]
    by_stem = {}
    for c in cands:
        by_stem.setdefault(os.path.splitext(c)[0], []).append(c)
    exact, pairs, problems, used = set(cands), [], [], set()
    for r in refs:
        stem = os.path.splitext(r)[0]
        if r in exact:
            partner = r
        elif len(by_stem.get(stem, ())) == 1:
            partner = by_stem[stem][0]
        else:
            where = os.path.join(cand_dir, stem)
            if by_stem.get(stem):
                problems.append(f"{os.path.join(ref_dir, r)}: several candidates could be its partner: "
                                + ", ".join(os.path.join(cand_dir, c) for c in by_stem[stem]))
            else:
                problems.append(f"{os.path.join(ref_dir, r)}: no candidate at {where}.* "
                                "(files are paired by relative path)")
            continue
        used.add(partner)
        pairs.append((os.path.join(ref_dir, r), os.path.join(cand_dir, partner), partner))
    for c in cands:
        if c not in used and not any(c in (by_stem.get(os.path.splitext(r)[0]) or ()) for r in refs):
            stem = os.path.splitext(c)[0]
            problems.append(f"{os.path.join(cand_dir, c)}: no reference at {os.path.join(ref_dir, stem)}.* "
                            "(files are paired by relative path)")
    return pairs, problems, not refs and not cands


def _heatmap_paths(out, jobs):
    """The heat-map file of each job ``(reference, candidate, relative name or None)``: ``out``
    itself for one candidate (unless it is a folder), else ``out/NAME.ply``. Raises UsageError for
    a name that is not PLY, two candidates on one file, or a path that is one of the inputs."""
    folder = len(jobs) > 1 or os.path.isdir(out) or out.endswith(("/", os.sep))
    if not folder and os.path.splitext(out)[1].lower() != ".ply":
        raise click.UsageError(f"--heatmap {out}: a heat map is a PLY file (name it .ply) or a folder")
    from smoothcli.cli.guard import clash

    paths = []
    for _, cand, rel in jobs:
        if not folder:
            paths.append(out)
            continue
        name = "stdin" if cand == "-" else os.path.splitext(rel or os.path.basename(cand))[0]
        paths.append(os.path.join(out, name + ".ply"))
    seen = {}
    inputs = {p for job in jobs for p in job[:2] if p != "-"}
    for cand, path in zip((j[1] for j in jobs), paths, strict=True):
        real = os.path.realpath(path)
        if real in seen:
            raise click.UsageError(f"--heatmap: {seen[real]} and {cand} would both write {path}")
        seen[real] = cand
        if clash(path, inputs, what="--heatmap"):
            raise click.UsageError(f"--heatmap: refusing to write {path}: it is one of the inputs")
    return paths


def _gates(name, m, max_volume_change, max_hausdorff, max_normal_error):
    """(breaks, notes): one line each for the gates this candidate breaks or that do not apply."""
    breaks, notes = [], []
    checks = []
    if max_volume_change is not None:
        v = m.get("volume_ratio")
        change = None if v is None else abs(v - 1.0) * 100.0
        checks.append(("--max-volume-change", max_volume_change, change, "volume_ratio",
                       "not a closed 3D surface in both files", lambda x: f"volume change {x:.6g}%",
                       lambda t: f"{t:g}%"))
    if max_hausdorff is not None:
        checks.append(("--max-hausdorff", max_hausdorff, m.get("hausdorff_relative"), "hausdorff_relative",
                       "the reference's bounding box has no extent", lambda x: f"hausdorff_relative {x:.6g}",
                       lambda t: f"{t:g}"))
    if max_normal_error is not None:
        checks.append(("--max-normal-error", max_normal_error, m.get("normal_error_deg"), "normal_error_deg",
                       "the face counts differ or there are no faces", lambda x: f"normal_error_deg {x:.6g}",
                       lambda t: f"{t:g} deg"))
    for opt, limit, value, key, why, what, lim in checks:
        if value is None:
            notes.append(f"note: {name}: {opt} not checked: {key} is null ({why})")
        elif value > limit:
            breaks.append(f"{name}: {what(value)} exceeds {opt} {lim(limit)}")
    return breaks, notes


def _table(console, rows, keys, explicit, folders):
    """The people's table: one figure a line for one candidate, else one candidate a row (with
    the reference beside it when the references differ)."""
    from rich.table import Table

    if len(rows) == 1:
        reference, name, m = rows[0]
        t = Table(title=f"{name} against {reference}", title_justify="left")
        t.add_column("metric", style="bold")
        t.add_column("value", justify="right")
        shown = [k for k in keys if m.get(k) is not None or explicit]
        for k in shown:
            t.add_row(k, fmt(m.get(k)))
        console.print(t)
        if not explicit and len(shown) < len(keys):
            console.print("figures that do not apply are left out (null in --json)", style="dim")
        return
    from rich import box

    if explicit:
        cols, heads, cell = list(keys), list(keys), fmt
    else:
        sizes = {next((k for k in SIZES if m.get(k) is not None), None) for _, _, m in rows} - {None}
        cols = [k for k in SUMMARY
                if (k in sizes if k in SIZES else any(m.get(k) is not None for _, _, m in rows))]
        heads, cell = [SUMMARY[k] for k in cols], (lambda x: "-" if x is None else f"{x:.3g}")
    cand_names, cand_dir = _short_names([c for _, c, _ in rows])
    if folders:
        ref_names, ref_dir = _short_names([r for r, _, _ in rows])
        title = f"candidates in {cand_dir or '.'}{os.sep} against references in {ref_dir or '.'}{os.sep}"
    else:
        ref_names, title = None, f"against {rows[0][0]}"
        if cand_dir:
            title += f"; candidates in {cand_dir}{os.sep}"
    t = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, collapse_padding=True, pad_edge=False)
    if folders:
        t.add_column("reference", overflow="fold")
    t.add_column("candidate", style="bold", overflow="fold")
    for h in heads:
        t.add_column(h, justify="right", no_wrap=True)
    for i, (_, _, m) in enumerate(rows):
        t.add_row(*([ref_names[i]] if folders else []), cand_names[i], *(cell(m.get(k)) for k in cols))
    console.print(t)
    if not explicit:  # below the table, not a caption: a caption would widen the table to its length
        named = ", ".join([SUMMARY[k] for k in cols if k in SIZES] or ["sizes"])
        rough = fmt(rows[0][2].get("roughness_reference"))
        console.print(SUMMARY_CAPTION.format(sizes=named, rough=rough), style="dim", highlight=False)


def _short_names(names):
    """Names relative to their common folder (long paths would fold over several lines), and it."""
    real = [n for n in names if n != "<stdin>"]
    if not real:
        return names, None
    common = os.path.commonpath([os.path.dirname(os.path.abspath(n)) for n in real])
    if common in ("", os.sep) or common == os.path.abspath(os.curdir):
        return names, None
    return [n if n == "<stdin>" else os.path.relpath(os.path.abspath(n), common) for n in names], common


def _emit(write):
    """Run ``write()`` (printing results on stdout): a closed pipe downstream ends quietly, any
    other write error (a full disk, /dev/full) is one line and exit 1."""
    try:
        write()
        sys.stdout.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes at exit
        sys.exit(ExitCode.OK)
    except OSError as e:
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (the flush at exit must not fail again)
        except OSError:
            pass
        click.echo(f"<stdout>: {e.strerror or one_line(e)}", err=True)
        sys.exit(ExitCode.FAILED)


def _results(rows, keys, as_json, as_csv, quiet, explicit, folders):
    """Print the rows: JSON, CSV (both even with -q: asked for by name), else the table (not with -q)."""
    def write():
        if as_json:
            data = [{"reference": r, "candidate": c, **{k: m.get(k) for k in keys}} for r, c, m in rows]
            sys.stdout.write(json.dumps(data, indent=2, allow_nan=False) + "\n")
        elif as_csv:
            w = csv.writer(sys.stdout, lineterminator="\n")
            w.writerow(["reference", "candidate", *keys])
            for r, c, m in rows:
                w.writerow([r, c, *("" if m.get(k) is None else repr(m[k]) for k in keys)])
        elif rows and not quiet:
            from rich.console import Console

            _table(Console(), rows, keys, explicit, folders)

    _emit(write)


@click.command(cls=GroupedCommand, own_group="Input and output", order=("What to measure", "Quality gates"),
               help=HELP, context_settings={"max_content_width": 100})
@click.argument("reference", metavar="REFERENCE")
@click.argument("candidates", metavar="CANDIDATE...", nargs=-1, required=True)
@click.option("--json", "as_json", is_flag=True,
              help="A JSON list, one object per candidate (null where n/a).")
@click.option("--csv", "as_csv", is_flag=True,
              help="CSV: a header and one row per candidate (empty where n/a).")
@option_in("What to measure")("--only", metavar="KEY,KEY", callback=_parse_only, default=None,
              help="Report (and compute) only these figures (comma-separated keys, in this order).")
@option_in("Quality gates")("--max-volume-change", type=float, callback=_threshold, default=None, metavar="PCT",
              help="Gate: fail (exit 3) when |volume_ratio - 1| x 100 > PCT.")
@option_in("Quality gates")("--max-hausdorff", type=float, callback=_threshold, default=None, metavar="REL",
              help="Gate: fail (exit 3) when hausdorff_relative > REL.")
@option_in("Quality gates")("--max-normal-error", type=float, callback=_threshold, default=None, metavar="DEG",
              help="Gate: fail (exit 3) when normal_error_deg > DEG.")
@option_in("What to measure")("--samples", type=click.IntRange(min=0), default=DEFAULT_SAMPLES,
              show_default=True,
              metavar="N",
              help="Refinement points per direction for the Hausdorff bound (more: tighter "
                   "hausdorff_sampling_bound, slower).")
@click.option("--heatmap", metavar="OUT", default=None,
              help="Write each candidate coloured by its distance to the reference: OUT.ply, or a "
                   "folder of NAME.ply with several candidates.")
@click.option("--heatmap-max", type=float, callback=_heatmap_top, default=None, metavar="DIST",
              help="The distance shown in yellow on heat maps (default: each file's largest).")
@click.option("-f", "--format", "format", metavar="FMT", default=None, callback=check_format,
              help=f"Format of '-' (standard input): {', '.join(FORMATS)}.")
@click.option("-q", "--quiet", is_flag=True,
              help="No table, progress bar or notes: errors and gate breaks only (--json and --csv "
                   "are still printed).")
@click.option("--debug", is_flag=True, help="Show tracebacks for unexpected errors.")
@option_in(BATCH_GROUP)("-j", "--jobs", type=click.IntRange(min=1), default=None, metavar="N",
              help="Pairs measured at once by N worker processes (default: one per core; capped at the "
                   "core count). 1 is strictly serial. The figures do not depend on N.")
@executor_options
def metrics(reference, candidates, as_json, as_csv, only, max_volume_change, max_hausdorff,
            max_normal_error, samples, heatmap, heatmap_max, format, quiet, debug, jobs, executor, scheduler):
    try:
        _run(reference, candidates, as_json, as_csv, only, (max_volume_change, max_hausdorff, max_normal_error),
             samples, heatmap, heatmap_max, format, quiet, debug, (executor, scheduler), jobs)
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(ExitCode.INTERRUPTED)


def _jobs(reference, candidates):
    """(jobs, problems, folders): (reference, candidate, name relative to its folder or None) for
    each comparison, the one-line problems found on the way (exit 1), and whether the references
    are a folder of them."""
    if reference != "-" and os.path.isdir(reference):
        if len(candidates) != 1 or candidates[0] == "-" or not os.path.isdir(candidates[0]):
            raise click.UsageError("a reference folder needs one candidate folder, whose files are paired "
                                   "with the references by relative path")
        pairs, problems, nothing = _pair_folders(reference, candidates[0])
        if nothing:
            problems.append(f"{reference}: no supported files ({', '.join(FORMATS)}) in this folder")
        return pairs, problems, True
    files, empty = _expand(candidates, reference)
    problems = [f"{d}: no supported files ({', '.join(FORMATS)}) in this folder" for d in empty]
    return [(reference, c, rel) for c, rel in files], problems, False


def _run(reference, candidates, as_json, as_csv, only, thresholds, samples, heatmap, heatmap_max, format,
         quiet, debug, where=("local", None), n_jobs=None):
    if as_json and as_csv:
        raise click.UsageError("--json and --csv are mutually exclusive: give one or the other")
    stdin_uses = [reference, *candidates].count("-")
    if stdin_uses > 1:
        raise click.UsageError("'-' (standard input) can be given only once")
    if stdin_uses and format is None:
        raise click.UsageError("reading '-' (standard input) needs -f/--format")
    if heatmap_max is not None and heatmap is None:
        raise click.UsageError("--heatmap-max needs --heatmap")
    jobs, problems, folders = _jobs(reference, candidates)
    heat_paths = _heatmap_paths(heatmap, jobs) if heatmap and jobs else [None] * len(jobs)

    def err(line):
        click.echo(line, err=True)

    remote = None  # (metrics, heat map bytes, failure) of each job in order
    if where != ("local", None):  # --executor dask
        remote = _remote(jobs, heat_paths, folders, format, samples, needed_keys(only, thresholds), heatmap_max,
                         debug, where)

    for line in problems:
        err(line)
    failed = bool(problems)
    keys = only or KEYS
    needed = needed_keys(only, thresholds)
    rows, broken = [], False
    progress = pooled = None
    if not quiet and len(jobs) > 1 and sys.stderr.isatty():
        from rich.console import Console
        from rich.progress import Progress

        progress = Progress(console=Console(stderr=True), transient=True)
        progress.start()
        task = progress.add_task("measuring", total=len(jobs))
    if remote is None:
        from smoothcli.cli.batch.tasks import STDIO, Task

        job = _MeasureJob(jobs, heat_paths, samples, needed, heatmap_max, debug, format)
        if jobs and not folders:  # the one reference, read (and checked) once: without it nothing is measured
            try:
                job.reference(jobs[0][0])
            except Exception as e:
                if progress is not None:
                    progress.stop()
                err(_failure(_label(jobs[0][0]), e, debug))
                sys.exit(ExitCode.FAILED)
        workers = _workers(n_jobs, jobs)
        job.parallel = workers > 1  # several cores are the run's: preload may use one for its helper
        if workers > 1:
            try:
                remote = iter(_pooled(job, workers, None if progress is None else (lambda: progress.advance(task))))
            except BaseException:  # Ctrl-C: the workers are stopped; the bar too, before the message
                if progress is not None:
                    progress.stop()
                raise
            progress, pooled = None, progress  # advanced as the workers finished; stopped below
        else:
            if len(jobs) > 1:
                job.preload()
            remote = (job.run(Task(i, cand, STDIO)).report for i, (_, cand, _) in enumerate(jobs))
    try:
        for (ref_path, path, _), heat in zip(jobs, heat_paths, strict=True):
            label = _label(path)
            try:
                m, heat_data, problem = _next_outcome(remote)
                if problem is not None:
                    err(problem)
                    failed = True
                    continue
                if heat_data is not None:
                    _write_heatmap_bytes(heat, heat_data)
            except Exception as e:
                err(_failure(label, e, debug))
                failed = True
                continue
            finally:
                if progress is not None:
                    progress.advance(task)
            breaks, notes = _gates(label, m, *thresholds)
            for line in breaks:
                err(line)
            if not quiet:
                for line in notes:
                    err(line)
            broken = broken or bool(breaks)
            rows.append((_label(ref_path), label, m))
    finally:
        for bar in (progress, pooled):
            if bar is not None:
                bar.stop()
        if remote is not None and hasattr(remote, "close"):
            remote.close()  # the cluster's client (and a local cluster) closed now, not when collected
    _results(rows, keys, as_json, as_csv, quiet, only is not None, folders)
    if failed:
        sys.exit(ExitCode.FAILED)
    sys.exit(ExitCode.GATE if broken else ExitCode.OK)


def needed_keys(only, thresholds):
    """The figures to compute: those asked for (every one by default) and those the gates read."""
    keys = only or KEYS
    return tuple(dict.fromkeys(keys + tuple(k for k, t in zip(GATE_KEYS, thresholds, strict=True) if t is not None)))


def _failure(label, e, debug=False):
    """The one line for a file that could not be read, measured or written."""
    from smoothcli.errors import InputError, ParameterError

    if isinstance(e, InputError):
        return str(e)
    if isinstance(e, ParameterError):  # e.g. a 2D candidate against a 3D reference
        return f"{label}: {one_line(e)}"
    if isinstance(e, OSError):
        return f"{label}: {e.strerror or one_line(e)}"
    if isinstance(e, MemoryError):
        return f"{label}: out of memory"
    if debug:
        import traceback

        traceback.print_exc()
    return f"{label}: {type(e).__name__}: {one_line(e)}"  # a bug or an unforeseen input


def _measure_bytes(reference, candidate, fmt, samples, keys, heat, vmax, debug):
    """What a Dask worker runs for one pair (``--executor dask``): ``reference`` and ``candidate`` are
    ``(name, bytes)``; returns ``(metrics, heat map PLY bytes or None, None)``, or ``(None, None,
    the failure's one line)``."""
    import io

    from smoothcli.analysis.metrics import compare

    shapes = []
    for name, data in (reference, candidate):
        try:
            shapes.append(_parse(name, data, fmt))
        except Exception as e:
            return None, None, _failure(name, e, debug)
    try:
        m = compare(*shapes, samples=samples, keys=keys)
        if heat is None:
            return m, None, None
        from smoothcli.analysis.heatmap import heatmap_shape
        from smoothcli.io import write_shape

        out = io.BytesIO()
        write_shape(heatmap_shape(*shapes, vmax)[0], out, format="ply")
        return m, out.getvalue(), None
    except Exception as e:
        return None, None, _failure(candidate[0], e, debug)


def _workers(n_jobs, jobs) -> int:
    """How many worker processes measure the pairs: --jobs (default: the cores), at most one per pair
    and per core; 1 (in this process) for a single pair or when a file comes from standard input."""
    from smoothcli.cli.options import default_jobs

    if len(jobs) < 2 or any("-" in (ref, cand) for ref, cand, _ in jobs):
        return 1
    return min(n_jobs or default_jobs(), len(jobs), default_jobs())


class _MeasureJob:
    """One pair of ``jobs`` per task (``task.index``), run in this process or on the local worker pool:
    the Result's ``report`` is the outcome ``(metrics, None, failure line or None)`` (the heat map is
    written where the pair is measured)."""

    accepts_callback = False

    def __init__(self, jobs, heat_paths, samples, keys, vmax, debug, fmt=None):
        self.jobs, self.heat_paths, self.refs = jobs, heat_paths, {}  # refs: the last reference read
        self.samples, self.keys, self.vmax, self.debug, self.fmt = samples, keys, vmax, debug, fmt
        self.ready, self.distance_keys = {}, None  # figures measured by preload's helper, per pair
        self.helper = None  # that helper (a _Helper), once preload has started it
        self.parallel = False  # whether the run has several cores (no helper for a serial one)

    def preload(self):
        """Import (and compile) what every pair needs before the workers are forked."""
        from smoothcli.analysis.distance import BLOCKED_UP_TO, compiles, preload
        from smoothcli.analysis.metric_keys import DISTANCE_KEYS

        if not set(self.keys) & set(DISTANCE_KEYS):
            return  # no search: nothing to import beforehand
        try:  # the run's size: the first reference's faces times the pairs
            faces = self.reference(self.jobs[0][0]).n_faces
        except Exception:
            faces = 0  # its pair reports the problem
        rest = [k for k in self.keys if k not in DISTANCE_KEYS]
        # While numba loads here (~0.6 s on one core), a helper on the other core measures what needs
        # no search for as many pairs as it can (small shapes: a few ms a pair); their workers then
        # measure the distances only.
        helper = (_Helper.start(self, rest) if self.parallel and rest and 0 < faces <= BLOCKED_UP_TO
                  and compiles(faces * len(self.jobs)) else None)
        self.helper = helper
        try:
            preload(faces * len(self.jobs), largest=faces)  # a bigger shape imports the tree where it is measured
        except BaseException:
            if helper is not None:
                helper.kill()
            raise
        if helper is not None:
            self.ready = helper.collect()
            self.distance_keys = [k for k in self.keys if k in DISTANCE_KEYS]

    def _read(self, path):
        from smoothcli.io import read_shape

        return read_shape(sys.stdin.buffer, format=self.fmt) if path == "-" else read_shape(path)

    def reference(self, path):
        """The reference at ``path``, read once however many candidates follow it."""
        if path not in self.refs:
            self.refs.clear()
            self.refs[path] = self._read(path)
        return self.refs[path]

    def run(self, task, guard=None, callback=None):
        from smoothcli.analysis.metrics import compare
        from smoothcli.cli.batch.tasks import OK, Result

        ref_path, path, _ = self.jobs[task.index]
        label = ref_path
        try:
            ref = self.reference(ref_path)
            label = path
            cand = self._read(path)
            ready = self.ready.get(task.index)
            if ready is None:
                m = compare(ref, cand, samples=self.samples, keys=self.keys)
            else:  # the rest was measured while numba loaded (the same figures: each is computed alone)
                m = compare(ref, cand, samples=self.samples, keys=self.distance_keys)
                m = {k: ready[k] if k in ready else m[k] for k in self.keys}
            heat = self.heat_paths[task.index]
            if heat is not None:
                with guard.writing() if guard is not None else contextlib.nullcontext():
                    _write_heatmap(ref, cand, heat, self.vmax)
            outcome = (m, None, None)
        except Exception as e:
            outcome = (None, None, _failure(_label(label), e, self.debug))
        return Result(task.index, OK, report=outcome)


class _Helper:
    """A forked process that measures the figures ``keys`` (no distance searches) of ``job``'s pairs
    in order, each sent down a pipe as soon as it is measured, until :meth:`collect` takes what has
    arrived and ends it. It writes nothing else (its stdout and stderr are /dev/null, warnings
    ignored: the pair's worker reports them); a pair it cannot read or measure is left to its worker,
    which reports it as ever; it never reads standard input; Ctrl-C or SIGTERM ends it silently."""

    def __init__(self, pid, out):
        self.pid, self.out = pid, out

    @classmethod
    def start(cls, job, keys):
        """The helper, running; or None (a pair read from standard input, or no pipe or fork)."""
        import signal

        if any("-" in (ref, cand) for ref, cand, _ in job.jobs):
            return None
        fds = []
        stop = (signal.SIGINT, signal.SIGTERM)
        try:
            fds = list(os.pipe())
            try:  # room for every pair's figures (Linux), so that it never waits for the parent
                import fcntl

                fcntl.fcntl(fds[1], fcntl.F_SETPIPE_SZ, 1 << 20)
            except (ImportError, AttributeError, OSError):
                pass
            # signals held across the fork: the child must not run the parent's handlers
            old = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
            try:
                pid = os.fork()
            except OSError:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
                raise
            if pid != 0:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
        except (OSError, ValueError):  # no helper: the workers measure everything
            for fd in fds:
                os.close(fd)
            return None
        if pid == 0:  # the helper
            try:
                for sig in stop:
                    signal.signal(sig, signal.SIG_DFL)
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
                os.close(fds[0])
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, 1)
                os.dup2(null, 2)
                cls._measure(job, keys, fds[1])
            finally:
                os._exit(0)
        os.close(fds[1])
        return cls(pid, fds[0])

    @staticmethod
    def _measure(job, keys, out):
        import pickle
        import struct
        import warnings

        from smoothcli.analysis.metrics import compare

        warnings.simplefilter("ignore")
        for i, (ref_path, path, _) in enumerate(job.jobs):
            try:
                figures = compare(job.reference(ref_path), job._read(path), keys=keys)
            except Exception:
                continue
            data = pickle.dumps((i, figures))
            data = memoryview(struct.pack("<Q", len(data)) + data)
            while data:
                data = data[os.write(out, data):]

    def collect(self) -> dict:
        """The figures the helper has sent, per pair index; the helper is ended and reaped (a pair it
        was measuring is left to its worker)."""
        import pickle
        import struct

        try:
            self.kill(close=False)
            with os.fdopen(self.out, "rb") as f:
                data = f.read()
        except OSError:
            return {}
        done, at = {}, 0
        while at + 8 <= len(data):
            (size,) = struct.unpack_from("<Q", data, at)
            if at + 8 + size > len(data):
                break  # cut short
            try:
                i, figures = pickle.loads(data[at + 8:at + 8 + size])
            except Exception:
                break
            done[i] = figures
            at += 8 + size
        return done

    def kill(self, close=True):
        import signal

        try:
            os.kill(self.pid, signal.SIGKILL)
        except OSError:
            pass
        finally:
            try:
                os.waitpid(self.pid, 0)
            except OSError:
                pass
        if close:
            try:
                os.close(self.out)
            except OSError:
                pass


def _pooled(job, workers, advance):
    """``--jobs N``: every pair of ``job`` measured by N forked workers; their outcomes in order (see
    :func:`_remote`). A worker that dies fails its pair only."""
    from smoothcli.cli.batch.pool import ProcessPool
    from smoothcli.cli.batch.signals import StopSignals
    from smoothcli.cli.batch.tasks import STDIO, Task

    outcomes = [None] * len(job.jobs)

    def collect(res):
        outcomes[res.index] = res.report if res.report is not None else (None, None, res.message)
        if advance is not None:
            advance()
        return False

    tasks = [Task(i, cand, job.heat_paths[i] or STDIO) for i, (_, cand, _) in enumerate(job.jobs)]
    with StopSignals("smoothcli metrics") as signals:
        ProcessPool(workers, signals).run(tasks, job, collect)  # which preloads the job before forking
    return outcomes


def _parse(name, data, fmt):
    """The shape in ``data``, the bytes of the file ``name`` (read elsewhere)."""
    import io

    from smoothcli.io import format_of, read_shape

    stream = io.BytesIO(data)
    stream.name = name  # read_shape names the file in its messages by the stream's name
    return read_shape(stream, format=fmt if name == "<stdin>" else format_of(name))


def _remote(jobs, heat_paths, folders, fmt, samples, keys, vmax, debug, where):
    """``--executor dask``: a generator of ``(metrics, heat map bytes, failure line)`` for every job,
    in order, measured on a Dask cluster (the client reads the files and writes the heat maps).
    A single reference is read and checked here first (a broken one ends the run, as locally); the
    cluster is reached at the first ``next``."""
    from smoothcli.cli.batch import BatchOptions, UsageProblem
    from smoothcli.cli.batch.dask_executor import dask_executor
    from smoothcli.cli.batch.signals import NO_SIGNALS
    from smoothcli.io.sources import read_path, stat_path

    executor, scheduler = where
    if executor != "dask":
        raise click.UsageError(f"unknown executor {executor!r} (known: local, dask)"
                               if executor != "local" else "--scheduler needs --executor dask")
    try:
        cluster = dask_executor(BatchOptions(executor="dask", scheduler=scheduler, debug=debug), len(jobs),
                                NO_SIGNALS)
    except UsageProblem as e:
        raise click.UsageError(str(e)) from None
    kept = {}  # the bytes of stdin and of a single reference, read once

    def read_bytes(path):
        if path in kept:
            return kept[path]
        data = sys.stdin.buffer.read() if path == "-" else read_path(path, stat_path(path, False), None)
        if path == "-" or not folders:
            kept[path] = data
        return data

    if jobs and not folders:
        ref = jobs[0][0]
        try:
            _parse(_label(ref), read_bytes(ref), fmt)
        except Exception as e:
            click.echo(_failure(_label(ref), e, debug), err=True)
            sys.exit(ExitCode.FAILED)

    def arguments(i):
        (ref, cand, _), heat = jobs[i], heat_paths[i]
        return ((_label(ref), read_bytes(ref)), (_label(cand), read_bytes(cand)), fmt, samples, keys,
                heat, vmax, debug)

    def outcomes():
        import contextlib

        with contextlib.closing(cluster.map_ordered(_measure_bytes, range(len(jobs)), arguments)) as results:
            for i, outcome in results:
                if isinstance(outcome, Exception):  # unreadable here, or the cluster gave up on it
                    yield None, None, _failure(_label(jobs[i][1]), outcome, debug)
                else:
                    yield outcome

    return outcomes()


def _next_outcome(remote):
    """The next job's outcome; a cluster out of reach is one line and exit 2."""
    from smoothcli.cli.batch import UsageProblem

    try:
        return next(remote)
    except UsageProblem as e:
        click.echo(f"smoothcli metrics: {e}", err=True)
        sys.exit(ExitCode.USAGE)


def _write_heatmap_bytes(path, data):
    """A heat map's bytes (made on a worker) to ``path``, atomically, folders made as needed."""
    from smoothcli.cli.batch.process import write_bytes
    from smoothcli.cli.batch.tasks import Task

    write_bytes(Task(0, "", path), data)


def _label(path):
    return "<stdin>" if path == "-" else path


def _write_heatmap(ref, cand, path, vmax):
    """The candidate as a PLY heat map at ``path`` (atomically, folders made as needed)."""
    from smoothcli.analysis.heatmap import heatmap_shape
    from smoothcli.io import write_shape
    from smoothcli.io.atomic import make_parents

    shape, _ = heatmap_shape(ref, cand, vmax)
    make_parents(path)
    write_shape(shape, path, format="ply")
