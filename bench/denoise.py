"""Feature-preserving denoising on the shared noisy/clean pairs: smoothcli's denoise (its default, and each
method with parameters from the mesh) against Taubin's default and the authors' C++ reference
(bldeng/GuidedDenoising, ../shared/tools/gdref, built by its build.sh) at its defaults, in one run.

    python bench/denoise.py                      # the four shared pairs, every method, the C++ reference
    python bench/denoise.py --quick              # fandisk and block only
    python bench/denoise.py --big                # also a 1.31M-face icosphere and a 1.00M-face torus: the
                                                 # time of each method, and of the C++ reference on them
    python bench/denoise.py --big-only           # only that

Each row: mean face-normal angle to the clean mesh, RMS angle, Ev over the mean edge length (Sun et al.
2007's area-weighted vertex-to-surface distance), volume ratio and seconds. smoothcli's seconds are the
wall time of the library call with the compiled kernels loaded beforehand (as the C++ binary is); the C++
figures are its own CPU seconds of denoise() (single-threaded). gdref reads OBJ coordinates as float32.
The load average is printed with the figures: the machine is shared, never trust a time taken under load.
Benchmarks report; they never fail on a speed figure.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.path.join(HERE, "..", "..", "shared")
MESHES = os.path.join(SHARED, "meshes")
GDREF_BUILD = os.path.join(SHARED, "tools", "gdref", "build.sh")
PAIRS = {"fandisk": 0.3, "block": 0.4, "sharpsphere": 0.3, "bunny": 0.2}
QUICK_PAIRS = ("fandisk", "block")
METHODS = ("guided", "bilateral", "sun")
GDREF_NAMES = {"guided": "gmnf", "bilateral": "bnf", "sun": "sun"}


def gdref_binary(log):
    """The C++ reference's path (built on first use, about 2 minutes), or None when it cannot be built."""
    if not os.path.exists(GDREF_BUILD):
        return None
    try:
        out = subprocess.run(["bash", GDREF_BUILD], capture_output=True, text=True, check=True, timeout=900)
        return out.stdout.strip().splitlines()[-1]
    except (subprocess.SubprocessError, OSError, IndexError) as e:
        log(f"gdref could not be built: {e}")
        return None


def figures(clean, X, F, seconds):
    """The row of one result: normal error (mean, RMS), Ev over the mean edge length, volume ratio, time."""
    from smoothcli.analysis import metrics
    from smoothcli.mesh.geometry import bbox_diagonal, mean_edge_length

    C, Fc = clean
    n = metrics.normal_errors(C, Fc, X, F)
    ev = metrics.ev(C, Fc, X, F) * bbox_diagonal(C) / mean_edge_length(C, Fc)
    return {"normal_error_deg": round(n["normal_error_deg"], 3),
            "normal_error_rms_deg": round(n["normal_error_rms_deg"], 3),
            "ev_edge": round(float(ev), 4), "volume_ratio": _ratio(metrics.volume(X, F), metrics.volume(C, Fc)),
            "seconds": round(seconds, 3)}


def _ratio(a, b):
    """a / b to 5 digits, or None where a volume is undefined (an open scan such as the bunny)."""
    return None if a is None or b is None or b == 0 else round(a / b, 5)


def timed(f):
    t0 = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t0


def run_pair(name, gdref, work, log):
    from smoothcli import denoise, read_shape, taubin

    sigma = PAIRS[name]
    clean = read_shape(os.path.join(MESHES, f"{name}_gd_clean.obj"))
    path = os.path.join(MESHES, f"{name}_gd_noisy{sigma}.obj")
    noisy = read_shape(path)
    V, F, ref = noisy.vertices, noisy.faces, (clean.vertices, clean.faces)
    rows = {"pair": f"{name}, sigma {sigma}", "faces": len(F)}
    X, s = timed(lambda: taubin(V, F))
    rows["taubin"] = figures(ref, X, F, s)
    for method in METHODS:
        X, s = timed(lambda m=method: denoise(V, F, m))
        rows[method] = figures(ref, X, F, s)
        if gdref is not None:
            out = os.path.join(work, f"{name}_{method}.obj")
            p = subprocess.run([gdref, GDREF_NAMES[method], path, out], capture_output=True, text=True, timeout=900)
            line = p.stdout.strip().splitlines()[-1] if p.returncode == 0 and p.stdout.strip() else ""
            cpu = dict(kv.split("=", 1) for kv in line.split() if "=" in kv).get("cpu_s")
            if cpu is not None:
                rows[f"{method} (C++)"] = figures(ref, read_shape(out).vertices, F, float(cpu))
        log(f"  {name} {method}: {rows[method]}")
    rows["default"] = rows["guided"]  # the command's default method
    return rows


def _gdref_seconds(gdref, method, path, work):
    """The C++ reference's CPU seconds of ``method`` on the mesh at ``path`` (None if it failed)."""
    out = os.path.join(work, f"big_{method}.obj")
    try:
        p = subprocess.run([gdref, GDREF_NAMES[method], path, out], capture_output=True, text=True, timeout=3600)
    except (subprocess.SubprocessError, OSError):
        return None
    line = p.stdout.strip().splitlines()[-1] if p.returncode == 0 and p.stdout.strip() else ""
    cpu = dict(kv.split("=", 1) for kv in line.split() if "=" in kv).get("cpu_s")
    return None if cpu is None else round(float(cpu), 2)


def big_meshes():
    """The big meshes: a 1.31M-face icosphere and a 1.00M-face torus (1250 x 400 grid), each with
    Gaussian noise along the normals of 0.2 mean edge lengths."""
    import numpy as np

    from smoothcli.samples import icosphere, torus_grid

    yield "icosphere", icosphere(8)
    yield "torus", torus_grid(np.linspace(0.0, 2.0 * np.pi, 1250, endpoint=False), 400)


def big_figures(log, gdref=None):
    """Seconds of each method on each of :func:`big_meshes`, with its parameters chosen from the mesh
    (the default) and at the literature's fixed values (as the C++ code runs), Taubin's default, and
    the C++ reference on the same mesh (its CPU seconds) when it is built."""
    from smoothcli import Shape, denoise, taubin, write_shape
    from smoothcli.analysis.noise import add_noise

    rows = []
    for name, (V, F) in big_meshes():
        N = add_noise(V, F)
        out = {"mesh": name, "faces": len(F), "taubin": round(timed(lambda N=N, F=F: taubin(N, F))[1], 2)}
        for method in METHODS:
            out[method] = {d: round(timed(lambda m=method, d=d, N=N, F=F: denoise(N, F, m, defaults=d))[1], 2)
                           for d in ("mesh", "literature")}
            log(f"  {name} {method}: {out[method]}")
        if gdref is not None:
            with tempfile.TemporaryDirectory(prefix="smoothcli-denoise-big-") as work:
                path = os.path.join(work, "big.obj")
                write_shape(Shape(N, F), path)
                for method in METHODS:
                    out[method]["C++"] = _gdref_seconds(gdref, method, path, work)
                    log(f"  {name} {method} (C++): {out[method]['C++']} s")
        rows.append(out)
    return rows


def big_table(big):
    """The big meshes' figures: seconds per method and the C++ reference's ratio to smoothcli's."""
    lines = ["| mesh | method | parameters from the mesh | literature parameters | C++ (literature) "
             "| C++ / smoothcli (literature) |", "|---|---|--:|--:|--:|--:|"]
    for row in big:
        lines.append(f"| {row['mesh']}, {row['faces']:,} faces | Taubin (default) | {row['taubin']} s | | | |")
        for method in METHODS:
            r = row[method]
            cpp = r.get("C++")
            ratio = f"{cpp / r['literature']:.2f}x" if cpp and r["literature"] else ""
            cpp_s = "" if cpp is None else f"{cpp} s"
            lines.append(f"| | {method} | {r['mesh']} s | {r['literature']} s | {cpp_s} | {ratio} |")
    return "\n".join(lines)


def run(names=None, big=False, log=lambda s: None):
    """Every pair in ``names`` (default all that are present; none: ``names=()``); None when there is
    nothing to run (the shared meshes are absent and no ``big``)."""
    names = [n for n in (PAIRS if names is None else names)
             if os.path.exists(os.path.join(MESHES, f"{n}_gd_clean.obj"))]
    if not names and not big:
        log("denoise figures skipped: the shared pairs are not here (../shared/meshes)")
        return None
    from smoothcli.filters.denoising.engine import warm_up

    warm_up()
    gdref = gdref_binary(log)
    result = {"date": time.strftime("%Y-%m-%d %H:%M"), "load_before": round(os.getloadavg()[0], 2),
              "gdref": gdref is not None, "rows": []}
    with tempfile.TemporaryDirectory(prefix="smoothcli-denoise-") as work:
        for name in names:
            result["rows"].append(run_pair(name, gdref, work, log))
    if big:
        result["big"] = big_figures(log, gdref)
    result["load_after"] = round(os.getloadavg()[0], 2)
    return result


def table(result):
    """The figures as a markdown table: mean / RMS normal error, Ev over the mean edge length, seconds."""
    cols = ["taubin"] + [c for m in METHODS for c in (m, f"{m} (C++)")]
    lines = ["| pair | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"] if result["rows"] else []
    for row in result["rows"]:
        cells = []
        for c in cols:
            f = row.get(c)
            cells.append("" if f is None else f"{f['normal_error_deg']:.2f}° / {f['normal_error_rms_deg']:.1f}° / "
                         f"{f['ev_edge']:.3f} / {f['seconds']:.2f} s")
        lines.append(f"| {row['pair']} | " + " | ".join(cells) + " |")
    if result.get("big"):
        lines += ["", big_table(result["big"])]
    lines.append(f"\nload average {result['load_before']} before, {result['load_after']} after")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fandisk and block only")
    ap.add_argument("--big", action="store_true",
                    help="also time every method on a 1.31M-face icosphere and a 1.00M-face torus")
    ap.add_argument("--big-only", action="store_true",
                    help="only the big meshes (no pairs: --quick and --pairs do not apply)")
    ap.add_argument("--pairs", nargs="+", choices=sorted(PAIRS))
    ap.add_argument("--out", help="write the figures as JSON here")
    args = ap.parse_args(argv)
    names = () if args.big_only else args.pairs or (QUICK_PAIRS if args.quick else list(PAIRS))
    result = run(names, args.big or args.big_only, lambda s: print(s, file=sys.stderr, flush=True))
    if result is not None:
        print(table(result))
        if args.out:
            with open(args.out, "w") as f:
                json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
