"""The further low-pass filters against their peers, in one run: smoothcli's windowed sinc against VTK's
vtkWindowedSincPolyDataFilter (pyvista's smooth_taubin), and smoothcli's HC Laplacian against trimesh's
filter_humphrey, on the same noisy meshes; and each filter's time per pass against the streaming floor.

    python bench/lowpass.py                    # 655k-vertex icosphere and the 100k torus, 5 repeats
    python bench/lowpass.py --quick            # 164k vertices, 3 repeats
    python bench/lowpass.py --meshes ico8 --repeats 7

The machine is shared: every time is the minimum of interleaved repeats (the run least disturbed by the
other processes), and the load average before and after is printed with it. Benchmarks report; they
never fail on a speed figure.
"""

import argparse
import gc
import importlib.util
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import meshes  # noqa: E402
import numpy as np  # noqa: E402

SINC = {"N": 20, "pass_band": 0.1, "window": "nuttall"}
HC = {"N": 10, "alpha": 0.1, "beta": 0.5}
FULL_MESHES = ["ico8", "torus"]
QUICK_MESHES = ["ico7"]


def clock():
    return time.perf_counter()


def _sinc_module():
    import smoothcli.filters  # noqa: F401  (the package binds the function over the module's name)

    return sys.modules["smoothcli.filters.sinc"]


def smoothcli_sinc(V, F):
    from smoothcli.filters import sinc

    t0 = clock()
    X = sinc(V, F, iterations=SINC["N"], pass_band=SINC["pass_band"], window=SINC["window"], boundary="free")
    return clock() - t0, X


def vtk_sinc(poly):
    """VTK's filter (its own topology analysis included); the PolyData is built beforehand, untimed."""
    t0 = clock()
    out = poly.smooth_taubin(n_iter=SINC["N"], pass_band=SINC["pass_band"], window_function=SINC["window"])
    X = np.asarray(out.points)
    return clock() - t0, X


def smoothcli_hc(V, F):
    from smoothcli.filters import hc

    t0 = clock()
    X = hc(V, F, iterations=HC["N"], alpha=HC["alpha"], beta=HC["beta"], weights="uniform", boundary="free")
    return clock() - t0, X


def trimesh_hc(V, F):
    """trimesh's filter_humphrey as a user calls it: a Trimesh, then the filter (which builds its Laplacian)."""
    import trimesh

    t0 = clock()
    m = trimesh.Trimesh(V, F, process=False)
    trimesh.smoothing.filter_humphrey(m, alpha=HC["alpha"], beta=HC["beta"], iterations=HC["N"])
    X = np.asarray(m.vertices)
    return clock() - t0, X


def _floor(nbytes, reps):
    """Seconds numpy takes to move ``nbytes`` (a copy of nbytes / 2: it reads them and writes them)."""
    src = np.ones(max(1, nbytes // 16))
    dst = np.empty_like(src)
    np.copyto(dst, src)
    best = float("inf")
    for _ in range(reps):
        t0 = clock()
        np.copyto(dst, src)
        best = min(best, clock() - t0)
    return best


def pass_figures(V, F, reps):
    """Per fused pass of each filter (build excluded), against the floor of the bytes that pass moves:
    the operator's indices, and every (n, 3) float64 array it reads or writes once."""
    from smoothcli.filters import common
    from smoothcli.filters.hc import _iterate

    S = _sinc_module()
    W = common.reusable_operator(V, F, boundary="free", passes=SINC["N"])
    index_bytes = W.indices.nbytes + W.indptr.nbytes
    block = V.nbytes
    c, _ = S.coefficients(SINC["N"], SINC["pass_band"], SINC["window"])
    backend = common.pass_backend(len(V), SINC["N"], V.shape[1])

    def sinc_passes():
        S.chebyshev_passes(W, V, c)

    def hc_passes():
        steps = _iterate(W, V, HC["alpha"], HC["beta"], backend)
        for _ in range(HC["N"]):
            next(steps)

    out = {"backend": backend, "n": len(V), "combine": f"{common.combine.__module__}.combine"}
    for name, fn, passes, arrays in (("sinc", sinc_passes, SINC["N"], 5), ("hc", hc_passes, 2 * HC["N"], 3.5)):
        fn()
        best = float("inf")
        for _ in range(reps):
            gc.collect()
            t0 = clock()
            fn()
            best = min(best, clock() - t0)
        # sinc: reads T_i (its gathers and its own term), T_(i-1), acc; writes T_(i+1), acc: 5 arrays.
        # hc: b = W q - ...: reads q, o, writes b (3); q' = -W b + ...: reads b, q, o, writes q (4): 3.5 a pass.
        nbytes = int(index_bytes + arrays * block)
        floor = _floor(nbytes, reps * 3)
        out[name] = {"per_pass_s": best / passes, "floor_s": floor, "bytes": nbytes,
                     "over_floor": best / passes / floor}
    return out


def compare(name, repeats, log):
    import pyvista as pv

    label, V, F = meshes.noisy_mesh(name)
    log(f"{label}: {len(V)} vertices, {len(F)} faces")
    poly = pv.PolyData(V, np.hstack([np.full((len(F), 1), 3), F]).ravel())
    runs = {"smoothcli sinc": lambda: smoothcli_sinc(V, F), "VTK windowed sinc": lambda: vtk_sinc(poly),
            "smoothcli hc": lambda: smoothcli_hc(V, F), "trimesh filter_humphrey": lambda: trimesh_hc(V, F)}
    outputs = {k: fn()[1] for k, fn in runs.items()}  # warm-up: imports, caches, first touch
    times = {k: [] for k in runs}
    for _ in range(repeats):
        for k, fn in runs.items():
            gc.collect()
            t, outputs[k] = fn()
            times[k].append(t)
    best = {k: min(v) for k, v in times.items()}
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    return {
        "mesh": label, "vertices": len(V), "faces": len(F), "times_s": times, "best_s": best,
        "sinc_speedup_vs_vtk": best["VTK windowed sinc"] / best["smoothcli sinc"],
        "hc_speedup_vs_trimesh": best["trimesh filter_humphrey"] / best["smoothcli hc"],
        "sinc_max_diff_rel_diagonal": float(np.abs(outputs["smoothcli sinc"] - outputs["VTK windowed sinc"]).max())
        / diag,
        "hc_max_diff": float(np.abs(outputs["smoothcli hc"] - outputs["trimesh filter_humphrey"]).max()),
        "passes": pass_figures(V, F, repeats),
    }


def lines(result):
    out = [f"low-pass peers (minimum of {result['repeats']} interleaved repeats; load average "
           f"{result['load_before']} before, {result['load_after']} after; smoothcli's fused pass: "
           f"{result['rows'][0]['passes']['combine'] if result['rows'] else '-'})"]
    for r in result["rows"]:
        b, p = r["best_s"], r["passes"]
        out.append(f"  {r['mesh']}: sinc -n {SINC['N']} {b['smoothcli sinc'] * 1e3:.0f} ms, VTK "
                   f"{b['VTK windowed sinc'] * 1e3:.0f} ms ({r['sinc_speedup_vs_vtk']:.2f}x; max diff "
                   f"{r['sinc_max_diff_rel_diagonal']:.1e} of the diagonal); hc -n {HC['N']} "
                   f"{b['smoothcli hc'] * 1e3:.0f} ms, trimesh {b['trimesh filter_humphrey'] * 1e3:.0f} ms "
                   f"({r['hc_speedup_vs_trimesh']:.2f}x; max diff {r['hc_max_diff']:.1e})")
        out.append(f"    per pass ({p['backend']}): sinc {p['sinc']['per_pass_s'] * 1e3:.1f} ms = "
                   f"{p['sinc']['over_floor']:.2f}x its floor ({p['sinc']['bytes'] / 1e6:.0f} MB: "
                   f"{p['sinc']['floor_s'] * 1e3:.1f} ms), hc {p['hc']['per_pass_s'] * 1e3:.1f} ms = "
                   f"{p['hc']['over_floor']:.2f}x its floor ({p['hc']['floor_s'] * 1e3:.1f} ms)")
    return out


def run(names=None, repeats=5, log=lambda s: None):
    """Every comparison on the catalogue meshes ``names``; None when pyvista (VTK) is not installed."""
    if importlib.util.find_spec("pyvista") is None:
        log("low-pass peers skipped: pyvista (VTK) is not installed (pip install -e '.[bench]')")
        return None
    from smoothcli.backend import warm_up

    warm_up()  # the compiled kernels loaded, as the peers' libraries are
    result = {"date": time.strftime("%Y-%m-%d %H:%M"), "repeats": repeats, "sinc": SINC, "hc": HC,
              "load_before": round(os.getloadavg()[0], 2), "rows": []}
    for name in meshes.available(names or FULL_MESHES):
        result["rows"].append(compare(name, repeats, log))
    result["load_after"] = round(os.getloadavg()[0], 2)
    for line in lines(result):
        log(line)
    return result


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one 164k-vertex mesh, 3 repeats")
    ap.add_argument("--meshes", nargs="+", choices=sorted(meshes.CATALOGUE))
    ap.add_argument("--repeats", type=int)
    ap.add_argument("--out", help="write the figures as JSON here")
    args = ap.parse_args(argv)
    names = args.meshes or (QUICK_MESHES if args.quick else FULL_MESHES)
    result = run(names, args.repeats or (3 if args.quick else 5), lambda s: print(s, flush=True))
    if args.out and result is not None:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
