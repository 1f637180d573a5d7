"""smoothcli benchmark: smoothcli against trimesh, Open3D, PyMeshLab and libigl, side by side in one run.

    make bench                      # the full run (installs the `bench` extra first), ~15 min on 2 cores
    python bench/run.py --quick     # fewer meshes and repeats, small process figures, ~2 min
    python bench/run.py --smoke     # a tiny mesh, seconds: checks that it runs and agrees with trimesh
    python bench/run.py --big       # also one 10M-vertex mesh through every command (bench/scale.py, minutes)

Prints one table and writes bench/results/latest.json (and bench/RESULTS.md for full runs).
Benchmarks report; they never fail on a speed figure.
"""

import argparse
import importlib.util
import json
import os
import platform
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import dask_batch  # noqa: E402
import denoise as denoise_figures  # noqa: E402
import kernel as kernel_figures  # noqa: E402
import lowpass  # noqa: E402
import meshes  # noqa: E402
import numpy as np  # noqa: E402
import peers  # noqa: E402
import process  # noqa: E402
import render as render_figures  # noqa: E402

PARAMS = {"lambda": 0.5, "mu": -0.53, "N": 10}
FULL_MESHES = ["ico5", "ico6", "ico7", "ico8", "torus", "armadillo"]
QUICK_MESHES = ["ico5", "ico7", "torus"]
SMOKE_MESHES = ["ico3"]
ALL_METHODS = list(peers.METHODS)
SMOKE_METHODS = ["smoothcli", "smoothcli-csr", "trimesh", "smoothcli-laplacian", "trimesh-laplacian"]


def machine():
    from importlib.metadata import version

    import scipy

    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    info = {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": version("numba") if importlib.util.find_spec("numba") else None,  # the optional `fast` extra
        "platform": platform.platform(),
    }
    for mod in ("trimesh", "open3d", "pymeshlab", "igl"):
        try:
            m = __import__(mod)
            info[mod] = getattr(m, "__version__", "installed")
        except Exception:
            info[mod] = None
    try:
        from importlib.metadata import version

        info["pymeshlab"] = info["pymeshlab"] and version("pymeshlab")
        info["igl"] = info["igl"] and version("libigl")
    except Exception:
        pass
    return info


def compare(mesh, methods, repeats, log):
    """Interleaved repeats of every method on one mesh: medians, ratios, differences."""
    label, V, F = meshes.noisy_mesh(mesh)
    log(f"{label}: {len(V)} vertices, {len(F)} faces; methods {', '.join(methods)}")
    times = {m: [] for m in methods}
    outputs = {}
    from smoothcli.backend import warm_up

    warm_up()  # numba loaded, as the peers' libraries are: in-process figures are warm (see process.py for cold)
    for m in methods:  # warm-up (imports, caches, first touch); not timed
        outputs[m] = peers.run(m, V, F, PARAMS)[3]
    for _ in range(repeats):
        for m in methods:
            b, it, tot, X = peers.run(m, V, F, PARAMS)
            times[m].append((b, it, tot))
            outputs[m] = X
    rows = []
    for m in methods:
        filt, _, _, ref = peers.METHODS[m]
        base = peers.BASELINE[filt]
        b, it, tot = (statistics.median(t[k] for t in times[m]) for k in range(3))
        ratio = (
            statistics.median(t[2] / s[2] for t, s in zip(times[m], times[base], strict=True))
            if base in times
            else None
        )
        diff = float(np.abs(outputs[m] - outputs[ref]).max()) if ref in outputs else None
        rows.append(
            {
                "mesh": label,
                "vertices": len(V),
                "faces": len(F),
                "method": m,
                "label": peers.LABELS[m],
                "filter": filt,
                "build_s": b,
                "iterate_s": it,
                "total_s": tot,
                "vertex_iterations_per_s": len(V) * PARAMS["N"] / tot,
                "ratio_to_smoothcli": ratio,
                "max_diff": diff,
                "note": peers.NOTES[m],
            }
        )
    if "open3d" in methods:  # Open3D's own convention reproduced in numpy: it is a convention, not an error
        emu = peers.open3d_emulation(V, F, PARAMS)
        for r in rows:
            if r["method"] == "open3d":
                r["max_diff_vs_own_convention"] = float(np.abs(outputs["open3d"] - emu).max())
    return rows, V, F


def fmt_t(s):
    if s is None:
        return "-"
    if s < 1e-3:
        return f"{s * 1e6:.0f} µs"
    return f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.2f} s"


def fmt_e(x):
    return "-" if x is None else ("0" if x == 0 else f"{x:.1e}")


def print_table(result):
    from rich.console import Console
    from rich.table import Table

    t = Table(
        title=f"Taubin (lambda {PARAMS['lambda']}, mu {PARAMS['mu']}, N = {PARAMS['N']} pairs) and Laplacian "
        f"(N passes), uniform weights; medians of {result['repeats']} interleaved repeats"
    )
    for col in ("mesh", "method", "build", "iterate", "total", "Mvert·it/s", "× smoothcli", "max |Δ|"):
        t.add_column(col, justify="left" if col in ("mesh", "method") else "right")
    last = None
    for r in result["peers"]:
        if last is not None and r["mesh"] != last:
            t.add_section()
        last = r["mesh"]
        ratio = r["ratio_to_smoothcli"]
        t.add_row(
            r["mesh"],
            r["label"],
            fmt_t(r["build_s"]),
            fmt_t(r["iterate_s"]),
            fmt_t(r["total_s"]),
            f"{r['vertex_iterations_per_s'] / 1e6:.1f}",
            "-" if ratio is None else f"{ratio:.2f}",
            fmt_e(r["max_diff"]),
        )
    console = Console(width=140)
    console.print(t)
    for line in summary_lines(result):
        console.print(line, highlight=False)


def summary_lines(result):
    out = []
    for k in result.get("kernel", []):
        line = (
            f"per pass, {k['mesh']}: floor {fmt_t(k['floor'])} ({k['bytes_csr'] / 1e6:.0f} MB at "
            f"{k['bandwidth_GBps']:.1f} GB/s), scipy {fmt_t(k['scipy_formula'])}, "
            f"smoothcli {fmt_t(k['smoothcli_numba'])} "
            f"= {k['numba_over_floor']:.2f}x floor, {k['speedup_vs_scipy']:.2f}x faster than scipy"
        )
        if "smoothcli_uniform" in k:
            u = k["smoothcli_uniform"]
            line += f"; UniformOperator {fmt_t(u)} = {k['uniform_over_csr_floor']:.2f}x floor"
            if "smoothcli_uniform_own_rows" in k:
                line += f" (rows reading only their own vertex: {fmt_t(k['smoothcli_uniform_own_rows'])})"
        out.append(line)
    by_mesh = {}
    for r in result.get("paths", []):
        by_mesh.setdefault(r["mesh"], []).append(r)
    for mesh, rs in by_mesh.items():  # issue 17: the path taken, and the time of each one it could take
        chosen = [r["times"][r["chosen"]] for r in rs if r["chosen"] in r["times"]]
        grows = all(b >= a for a, b in zip(chosen, chosen[1:], strict=False))
        out.append(f"paths, {mesh} (Taubin N iterations, build included; chosen without warm_up; "
                   f"{'time grows with N' if grows else 'TIME FALLS WITH N'}): " + "; ".join(
                       f"N={r['N']}: {r['chosen']} " + ", ".join(
                           f"{'*' if p == r['chosen'] else ''}{p} {fmt_t(t)}" for p, t in r["times"].items())
                       for r in rs))
    b = result.get("build")
    if b:
        parts = [
            f"{k} {fmt_t(v)}"
            for k, v in b.items()
            if k.endswith(("operator", "numpy", "numba", "calculation", "duplicates"))
        ]
        out.append(f"operator build, {b['n']} vertices / {b['faces']} faces: " + ", ".join(parts))
        if "smoothcli_uniform_operator" in b:
            out.append(f"cotangent operator / uniform operator build: "
                       f"{b['smoothcli_cotangent_operator'] / b['smoothcli_uniform_operator']:.2f}x")
    c = result.get("cold")
    if c:
        out.append(
            f"numba one-off costs (fresh process): import {fmt_t(c['import_numba'])}, load cached kernel "
            f"{fmt_t(c['load_cached'])}, compile without cache {fmt_t(c['compile'])}"
        )
    p = result.get("process", {})
    if "startup" in p:
        s = p["startup"]
        out.append(
            f"smoothcli --help {fmt_t(s['help_s'])} (python -c 'import click' {fmt_t(s['import_click_s'])})"
        )
    if "big_file" in p:
        s = p["big_file"]
        out.append(
            f"taubin -n {s['iterations']} on a {s['vertices']}-vertex PLY, whole process: smoothcli "
            f"{fmt_t(s['smoothcli_s'])}, trimesh script {fmt_t(s['trimesh_script_s'])}: {s['ratio']:.2f}x; "
            f"max diff {fmt_e(s['max_diff_in_memory'])} in memory, {fmt_e(s['max_diff_files'])} in the files"
        )
    if "batch" in p:
        s = p["batch"]
        out.append(
            f"batch of {s['files']} files ({s['vertices_per_file']} vertices): "
            f"--jobs 1 {fmt_t(s['jobs1_s'])}, "
            f"--jobs 2 {fmt_t(s['jobs2_s'])} ({s['jobs2_speedup']:.2f}x), {s['files']} invocations "
            f"{fmt_t(s['separate_s'])} ({s['batch_speedup']:.1f}x)"
        )
    for r in (p.get("dask") or {}).get("sizes", []):
        out.append(dask_batch.summary_line(r))
    if "memory" in p:
        s = p["memory"]
        out.append(
            f"peak RSS at {s['vertices']} vertices: smoothcli {s['smoothcli_kB'] / 1024:.0f} MB "
            f"({s['smoothcli_bytes_per_vertex']:.0f} B/vertex), "
            f"trimesh script {s['trimesh_script_kB'] / 1024:.0f} MB "
            f"({s['trimesh_bytes_per_vertex']:.0f} B/vertex)"
        )
    return out


def markdown(result):
    m = result["machine"]
    lines = [
        "# Benchmark results",
        "",
        f"Generated by `make bench` (`python bench/run.py`) on {result['date']}; regenerate to update.",
        "",
        f"Machine: {m['nproc']} cores, {m['cpu']}; Python {m['python']}, numpy {m['numpy']}, "
        f"scipy {m['scipy']}, "
        f"numba {m['numba']}, trimesh {m['trimesh']}, Open3D {m['open3d']}, PyMeshLab {m['pymeshlab']}, "
        f"libigl {m['igl']}. Load average before/after the run: {result['load_before']}, "
        f"{result['load_after']}.",
        "",
        f"Taubin: lambda {PARAMS['lambda']}, mu {PARAMS['mu']}, N = {PARAMS['N']} lambda|mu pairs (trimesh "
        f"iterations = 2N); Laplacian: N passes at lambda. Uniform weights; meshes with Gaussian noise along "
        f"the normals, sigma = 0.2 x mean edge, seed 0. Medians of {result['repeats']} interleaved repeats; "
        "`× smoothcli` is the median of the per-repeat ratios peer total / smoothcli total (above 1: "
        "smoothcli is faster); `max |Δ|` is the largest coordinate difference from smoothcli's output.",
        "",
        "| mesh | method | build | iterate | total | Mvert·it/s | × smoothcli | max abs diff |",
        "|---|---|--:|--:|--:|--:|--:|--:|",
    ]
    for r in result["peers"]:
        ratio = r["ratio_to_smoothcli"]
        lines.append(
            f"| {r['mesh']} | {r['label']} | {fmt_t(r['build_s'])} | {fmt_t(r['iterate_s'])} | "
            f"{fmt_t(r['total_s'])} | {r['vertex_iterations_per_s'] / 1e6:.1f} | "
            f"{'-' if ratio is None else f'{ratio:.2f}'} | {fmt_e(r['max_diff'])} |"
        )
    lines += ["", "Notes: " + "; ".join(f"**{peers.LABELS[k]}**: {v}" for k, v in peers.NOTES.items()) + "."]
    o3d = [r for r in result["peers"] if "max_diff_vs_own_convention" in r]
    if o3d:
        lines.append(
            f"Open3D against a numpy re-implementation of its convention: max diff "
            f"{max(r['max_diff_vs_own_convention'] for r in o3d):.1e}."
        )
    if result.get("denoise"):
        lines += ["", "## Denoising (mean / RMS normal error, Ev over the mean edge length, seconds)", "",
                  denoise_figures.table(result["denoise"])]
    lines += ["", "## Figures", ""] + [f"- {s}" for s in summary_lines(result)] + [""]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument(
        "--quick", action="store_true", help="fewer meshes and repeats, smaller process figures"
    )
    mode.add_argument("--smoke", action="store_true", help="a tiny mesh, trimesh only: checks that it runs")
    ap.add_argument("--meshes", nargs="+", choices=sorted(meshes.CATALOGUE), help="meshes to compare")
    ap.add_argument("--methods", nargs="+", choices=ALL_METHODS, help="methods to compare")
    ap.add_argument("--repeats", type=int, help="interleaved repeats per mesh")
    ap.add_argument("--no-process", action="store_true", help="skip the whole-process figures")
    ap.add_argument("--big", action="store_true",
                    help="also the single-mesh scale figures (bench/scale.py, 10M vertices: minutes)")
    ap.add_argument("--vertices", type=float, default=1e7, help="vertex count of the --big mesh")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "latest.json"), help="JSON output")
    ap.add_argument("--markdown", help="write the results as markdown here (full runs: bench/RESULTS.md)")
    args = ap.parse_args(argv)

    names = args.meshes or (SMOKE_MESHES if args.smoke else QUICK_MESHES if args.quick else FULL_MESHES)
    names = meshes.available(names)
    methods = peers.available(args.methods or (SMOKE_METHODS if args.smoke else ALL_METHODS))
    repeats = args.repeats or (1 if args.smoke else 3 if args.quick else 5)
    md = args.markdown or (
        None
        if (args.smoke or args.quick or args.meshes or args.methods)
        else os.path.join(HERE, "RESULTS.md")
    )
    log = (lambda s: None) if args.smoke else (lambda s: print(s, file=sys.stderr, flush=True))

    result = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": machine(),
        "params": PARAMS,
        "repeats": repeats,
        "load_before": round(os.getloadavg()[0], 2),
        "peers": [],
        "kernel": [],
        "paths": [],
        "process": {},
    }
    for name in names:
        rows, V, F = compare(name, methods, repeats, log)
        result["peers"] += rows
        k = kernel_figures.pass_figures(V, F, rounds=1 if args.smoke else repeats)
        k["mesh"] = rows[0]["mesh"]
        result["kernel"].append(k)
        log("paths")
        for r in kernel_figures.path_figures(V, F, ns=(2,) if args.smoke else kernel_figures.PATH_NS,
                                             rounds=1 if args.smoke else repeats):
            result["paths"].append({"mesh": rows[0]["mesh"], **r})
        if name == "ico8" or (args.smoke and name == names[-1]):
            log("operator builds")
            result["build"] = kernel_figures.build_figures(V, F, rounds=1 if args.smoke else repeats)
    if not args.smoke:
        result["lowpass"] = lowpass.run(["ico7"] if args.quick else lowpass.FULL_MESHES, repeats, log)
        log("denoise on the shared pairs")
        result["denoise"] = denoise_figures.run(denoise_figures.QUICK_PAIRS if args.quick else None, log=log)
        log("numba one-off costs")
        result["cold"] = kernel_figures.cold_figures(repeats=2 if args.quick else 3)
    if not args.no_process:
        with tempfile.TemporaryDirectory(prefix="smoothcli-bench-") as work:
            log("start-up")
            result["process"]["startup"] = process.startup(n=3 if args.smoke else 7)
            if not args.smoke:
                log("big file end to end")
                result["process"]["big_file"] = process.big_file(
                    work, subdivisions=7 if args.quick else 8, repeats=1 if args.quick else 3
                )
                log("batch")
                result["process"]["batch"] = process.batch(work, files=20 if args.quick else 200)
                log("peak memory")
                result["process"]["memory"] = process.peak_memory(work, subdivisions=8 if args.quick else 9)
                log("dask executor against --jobs 2")
                result["process"]["dask"] = dask_batch.figures(work, quick=args.quick, log=log)
    result["metrics"] = __import__("metrics").figures(quick=args.quick or args.no_process, smoke=args.smoke)
    result["render"] = None if args.smoke else render_figures.figures(repeats=1 if args.quick else 3, log=log)
    if args.big:
        log("scale (one big mesh, every command)")
        result["scale"] = __import__("scale").figures(int(args.vertices), log=log)
    result["load_after"] = round(os.getloadavg()[0], 2)

    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    if md:
        with open(md, "w") as f:
            f.write(markdown(result))
    print_table(result)
    return result


if __name__ == "__main__":
    main()
