"""Folder throughput of `--executor dask` against the local pool, and Dask's overhead per task.

    python bench/dask_batch.py           # 60 small and 10 large files, 3 interleaved repeats (~3 min, 2 cores)
    python bench/dask_batch.py --quick   # 20 small and 6 large files, one repeat

(Named dask_batch, not dask: bench/ is on sys.path of the bench, and a bench/dask.py would shadow the
dask package that distributed imports.)

For small (icosphere 4: 2,562 vertices) and large (icosphere 7: 163,842 vertices) noisy binary PLY
files, one folder each: `smoothcli taubin DIR OUT -q` as a fresh process with `--jobs 2` (the local
pool) and with `--executor dask --scheduler ADDR` on a warm 2-worker LocalCluster (one thread each,
started here once, its workers warmed by one run first), and once with `--executor dask --jobs 2`
alone (the run starts and stops its own LocalCluster). The fixed cost of a Dask run (importing
distributed in the client, connecting, closing) is the extra wall time of the Dask run over the local
one on a folder of 2 small files (one per worker); the overhead per task is the rest of the extra time,
per file and per worker: ((t_dask - t_local) - fixed) x 2 / (files - 2), in ms; the compute time per
file is t_local x 2 / files. Benchmarks report; they never fail on a speed figure.
"""
import argparse
import json
import os
import shutil
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from meshes import add_noise, icosphere, write_ply64  # noqa: E402
from process import exe as _exe  # noqa: E402
from process import wall as _wall  # noqa: E402

from smoothcli.cli.batch.dask_executor import local_cluster  # noqa: E402

SIZES = {"small": 4, "large": 7}  # icosphere subdivisions: 2,562 and 163,842 vertices
WORKERS = 2


def _folder(work, name, subdivisions, files):
    folder = os.path.join(work, f"dask_{name}")
    os.makedirs(folder, exist_ok=True)
    V, F = icosphere(subdivisions)
    for k in range(files):
        write_ply64(os.path.join(folder, f"m{k:03d}.ply"), add_noise(V, F, seed=k), F)
    return folder, len(V)


def _same_tree(a, b):
    names = sorted(os.listdir(a))
    return names == sorted(os.listdir(b)) and all(
        open(os.path.join(a, n), "rb").read() == open(os.path.join(b, n), "rb").read() for n in names)


def figures(work, quick=False, log=lambda s: None):
    """The figures as a dict (None when distributed is not installed)."""
    try:
        import distributed
    except ImportError:
        log("dask: distributed not installed (pip install 'smoothcli[dask]'): skipped")
        return None
    counts = {"small": 20, "large": 6} if quick else {"small": 60, "large": 10}
    repeats = 1 if quick else 3
    out = {"workers": WORKERS, "load_before": round(os.getloadavg()[0], 2), "sizes": []}
    cluster = local_cluster(distributed, WORKERS)  # the cluster --executor dask starts for itself
    try:
        address = cluster.scheduler_address
        fixed = None
        for name, sub in SIZES.items():
            files = counts[name]
            folder, n_vertices = _folder(work, name, sub, files)
            o_local, o_dask, o_cold = (os.path.join(work, f"dask_{name}_{k}") for k in ("local", "dask", "cold"))
            local = [_exe(), "taubin", folder, o_local, "--jobs", str(WORKERS), "-q"]
            dask = [_exe(), "taubin", folder, o_dask, "--executor", "dask", "--scheduler", address, "-q"]
            cold = [_exe(), "taubin", folder, o_cold, "--executor", "dask", "--jobs", str(WORKERS), "-q"]
            _wall(dask)  # warms the workers (imports, the compiled kernel's cache)
            if fixed is None:  # 2 files, one task per worker: what a Dask run costs besides its tasks
                two, _ = _folder(work, "two", sub, WORKERS)
                t2_local, t2_dask = [], []
                for _ in range(repeats):
                    t2_local.append(_wall([_exe(), "taubin", two, os.path.join(work, "two_l"), "-q", "--jobs",
                                           str(WORKERS)]))
                    t2_dask.append(_wall([_exe(), "taubin", two, os.path.join(work, "two_d"), "-q", "--executor",
                                          "dask", "--scheduler", address]))
                fixed = out["fixed_s"] = statistics.median(t2_dask) - statistics.median(t2_local)
            t_local, t_dask = [], []
            for _ in range(repeats):
                for o in (o_local, o_dask):
                    shutil.rmtree(o, ignore_errors=True)
                t_local.append(_wall(local))
                t_dask.append(_wall(dask))
            shutil.rmtree(o_cold, ignore_errors=True)
            t_cold = _wall(cold)
            tl, td = statistics.median(t_local), statistics.median(t_dask)
            row = {"size": name, "vertices": n_vertices, "files": files,
                   "bytes_per_file": os.path.getsize(os.path.join(folder, "m000.ply")),
                   "local_jobs2_s": tl, "dask_warm_cluster_s": td, "dask_own_cluster_s": t_cold,
                   "ratio_warm": td / tl, "ratio_own_cluster": t_cold / tl,
                   "compute_ms_per_file": tl * WORKERS / files * 1e3,
                   "fixed_s": fixed,
                   "overhead_ms_per_task": ((td - tl) - fixed) * WORKERS / (files - WORKERS) * 1e3,
                   "same_bytes": _same_tree(o_local, o_dask) and _same_tree(o_local, o_cold)}
            row["overhead_share"] = row["overhead_ms_per_task"] / row["compute_ms_per_file"]
            out["sizes"].append(row)
            log(summary_line(row))
    finally:
        cluster.close()
    out["load_after"] = round(os.getloadavg()[0], 2)
    return out


def summary_line(r):
    return (f"dask, {r['files']} files of {r['vertices']} vertices: local --jobs 2 {r['local_jobs2_s']:.2f} s, "
            f"dask on a warm 2-worker LocalCluster {r['dask_warm_cluster_s']:.2f} s ({r['ratio_warm']:.2f}x), "
            f"with its own cluster {r['dask_own_cluster_s']:.2f} s ({r['ratio_own_cluster']:.2f}x); "
            f"fixed cost {r['fixed_s']:.2f} s, overhead {r['overhead_ms_per_task']:.0f} ms/task against "
            f"{r['compute_ms_per_file']:.0f} ms of "
            f"work per file ({100 * r['overhead_share']:.0f}%); same bytes: {r['same_bytes']}")


def main(argv=None):
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer files, one repeat")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="smoothcli-bench-dask-") as work:
        res = figures(work, quick=args.quick, log=lambda s: print(s, flush=True))
    if res is not None:
        print(f"load average {res['load_before']} before, {res['load_after']} after")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return res


if __name__ == "__main__":
    main()
