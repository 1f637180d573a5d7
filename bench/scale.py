"""Single meshes of 10M+ vertices: time and peak RSS of each command as a process, and the time per pass
against the streaming floor.

    python bench/scale.py                       # 10M vertices (20M faces), every command (minutes)
    python bench/scale.py --vertices 1000000    # a smaller run
    python bench/scale.py --commands taubin info
    python bench/run.py --big                   # the same, recorded by the benchmark under "scale"

The mesh is a torus grid (two triangles per grid cell, every vertex of valence 6) with noise along its
normals, written as a binary little-endian PLY (float64 coordinates, int32 indices) in a temporary
folder and removed at the end; `metrics` compares it with the clean torus.

Each command runs once in its own process (`os.wait4` gives its CPU time and peak RSS). The time per
pass of `taubin` and `laplacian` is the difference between a run of many passes and a run of one,
divided by the passes between them, so reading, building and writing cancel out; each of the two runs
is repeated (`--repeat`, interleaved) and the fastest of each taken, since on a shared machine one run's
reading and writing of a 500 MB file vary by more than a second, more than ten passes take. The figure
read is the other one: the same filter called in one process on the mesh read once, with its operator
built once, timed iteration by iteration through its callback (no file in it): the fastest and the
median pass over `--repeat` runs.
The floor of a pass is the bytes it must move at the memory bandwidth of this machine: the uniform
operator's int32 neighbour lists (6 per vertex here) and row starts, the positions read and the
positions written; the bandwidth is that of a numpy copy of 512 MiB (a copy of B bytes moves 2B),
best of five. The machine is shared: the load average is printed beside each figure. Benchmarks
report; they never fail on a figure.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from metrics import _exe, _write_ply, torus_pair  # noqa: E402  (bench/ is not a package)

COMMANDS = ("info", "taubin", "laplacian", "sinc", "hc", "denoise", "metrics")
# Passes per unit of -n, for the per-pass figure (one Taubin iteration is a lambda and a mu pass).
PASSES = {"taubin": 2, "laplacian": 1}
MANY = 20  # -n of the long run of the per-pass figure


def load():
    return round(os.getloadavg()[0], 2)


def bandwidth(mib=512, reps=5):
    """Bytes per second moved (read + written) by a numpy copy of ``mib`` MiB, best of ``reps``."""
    src = np.ones(mib << 17)
    dst = np.empty_like(src)
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        np.copyto(dst, src)
        best = min(best, time.perf_counter() - t0)
    return 2 * src.nbytes / best


# The command runs under a small launcher that waits for it: a child forked from this process (which
# held the mesh) would start with this process's resident set counted in its peak.
LAUNCH = """
import json, os, subprocess, sys, time
t0 = time.perf_counter()
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
err = p.stderr.read()
_, status, u = os.wait4(p.pid, 0)
print(json.dumps({"wall_s": round(time.perf_counter() - t0, 2), "cpu_s": round(u.ru_utime + u.ru_stime, 2),
                  "peak_rss_bytes": u.ru_maxrss * 1024, "rc": os.waitstatus_to_exitcode(status),
                  "stderr": err.decode(errors="replace")[-300:]}))
"""


# The passes alone, in one process: the library's filter on the mesh read once, with its operator built
# once, run `repeat` times for MANY iterations with a callback after each; the times between callbacks
# (the first iteration of each run left out: it touches fresh buffers) are the iterations' own, with no
# file in them. Their fastest and their median are reported, per pass.
PASSES_IN_PROCESS = """
import json, sys, time
import smoothcli
from smoothcli.filters.common import reusable_operator
from smoothcli.io import read_shape
path, name, many, repeat, per_iteration = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
s = read_shape(path)
W = reusable_operator(s.vertices, s.faces)
f = getattr(smoothcli, name)
laps = []
for _ in range(repeat):
    stamps = []
    f(s.vertices, s.faces, iterations=many, operator=W, callback=lambda i, n: stamps.append(time.perf_counter()))
    laps += [(b - a) / per_iteration for a, b in zip(stamps[:-1], stamps[1:])]
laps.sort()
print(json.dumps({"passes_timed": len(laps), "fastest_s": laps[0], "median_s": laps[len(laps) // 2]}))
"""


def run(args):
    """Wall s, CPU s, peak RSS (bytes), return code and the end of stderr of one process."""
    p = subprocess.run([sys.executable, "-c", LAUNCH, *args], capture_output=True, text=True, check=True)
    return json.loads(p.stdout)


def available(name):
    p = subprocess.run([*_exe(), name, "--help"], capture_output=True)
    return p.returncode == 0


def fastest(runs):
    """The run of least wall time (ties: the first)."""
    return min(runs, key=lambda r: r["wall_s"])


def figures(n_vertices=10_000_000, commands=COMMANDS, log=print, repeat=3):
    exe = _exe()
    res = {"load_before": load(), "runs": []}
    bw = bandwidth()
    res["bandwidth_GBps"] = round(bw / 1e9, 2)
    with tempfile.TemporaryDirectory(prefix="smoothcli-bench-scale-") as work:
        nv = int(round(np.sqrt(n_vertices / 2)))
        V, W, F = torus_pair(int(round(n_vertices / nv)), nv)
        n, m = len(V), len(F)
        clean, noisy, out = (os.path.join(work, x) for x in ("clean.ply", "noisy.ply", "out.ply"))
        _write_ply(noisy, W, F)
        if "metrics" in commands:
            _write_ply(clean, V, F)
        del V, W, F
        res.update(vertices=n, faces=m)
        # uniform operator: int32 neighbour lists (6 per vertex) and row starts, positions in and out
        pass_bytes = 4 * 6 * n + 4 * (n + 1) + 2 * 24 * n
        res["pass_bytes"] = pass_bytes
        res["floor_pass_s"] = pass_bytes / bw
        for name in commands:
            if not available(name):
                res["runs"].append({"command": name, "skipped": "not a command of this smoothcli"})
                log(f"{name}: not a command here, skipped")
                continue
            if name == "info":
                args = [name, noisy]
            elif name == "metrics":
                args = [name, clean, noisy, "--json"]
            else:
                args = [name, noisy, out, "-q"]
            r = {"command": " ".join(["smoothcli", *args]).replace(work, "$WORK"), "load": load(), **run([*exe, *args])}
            r["bytes_per_vertex"] = round(r["peak_rss_bytes"] / n, 1)
            if name in PASSES and r["rc"] == 0:
                ones, manys = [], []
                for _ in range(max(1, repeat)):  # interleaved: a busy spell slows both kinds alike
                    ones.append(run([*exe, *args, "-n", "1"]))
                    manys.append(run([*exe, *args, "-n", str(MANY)]))
                one, many = fastest(ones), fastest(manys)
                passes = PASSES[name] * (MANY - 1)
                per_pass = (many["wall_s"] - one["wall_s"]) / passes
                r.update(commands_pass_s=round(per_pass, 4),
                         commands_pass_over_floor=round(per_pass / res["floor_pass_s"], 2),
                         commands_pass_cpu_s=round((many["cpu_s"] - one["cpu_s"]) / passes, 4),
                         commands_runs={"n1": [x["wall_s"] for x in ones], f"n{MANY}": [x["wall_s"] for x in manys],
                                        "load_after": load()})
                p = subprocess.run([sys.executable, "-c", PASSES_IN_PROCESS, noisy, name, str(MANY), str(repeat),
                                    str(PASSES[name])], capture_output=True, text=True, check=True)
                inproc = json.loads(p.stdout)
                r.update(pass_s=round(inproc["fastest_s"], 4),
                         pass_over_floor=round(inproc["fastest_s"] / res["floor_pass_s"], 2),
                         pass_median_s=round(inproc["median_s"], 4),
                         pass_median_over_floor=round(inproc["median_s"] / res["floor_pass_s"], 2),
                         passes_timed=inproc["passes_timed"], pass_load_after=load())
            res["runs"].append(r)
            log(json.dumps(r))
    res["load_after"] = load()
    return res


def markdown(res):
    lines = [f"{res['vertices']:,} vertices, {res['faces']:,} faces; memory bandwidth {res['bandwidth_GBps']} GB/s "
             f"(numpy copy), floor of a uniform pass {res['floor_pass_s']:.3f} s ({res['pass_bytes'] / 1e6:.0f} MB)",
             "", "| command | seconds (wall / CPU) | peak RSS | B/vertex | pass s (x floor): in process, fastest "
             "and median; from the commands' times | load |",
             "|---|---|---|---|---|---|"]
    for r in res["runs"]:
        if "skipped" in r:
            lines.append(f"| {r['command']} | skipped: {r['skipped']} | | | | |")
            continue
        ps = (f"{r['pass_s']:.3f} ({r['pass_over_floor']}x), median {r['pass_median_s']:.3f} "
              f"({r['pass_median_over_floor']}x); commands {r['commands_pass_s']:.3f} "
              f"({r['commands_pass_over_floor']}x)") if "pass_s" in r else ""
        lines.append(f"| `{r['command']}` | {r['wall_s']} / {r['cpu_s']}{'' if r['rc'] == 0 else ' rc ' + str(r['rc'])}"
                     f" | {r['peak_rss_bytes'] / 2**30:.2f} GiB | {r['bytes_per_vertex']:.0f} | {ps} | {r['load']} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vertices", type=float, default=1e7, help="vertex count of the torus grid")
    ap.add_argument("--commands", nargs="+", choices=COMMANDS, default=list(COMMANDS))
    ap.add_argument("--json", help="write the figures here as JSON")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each length for the per-pass figure (fastest taken)")
    args = ap.parse_args(argv)
    res = figures(int(args.vertices), args.commands, log=lambda s: print(s, file=sys.stderr, flush=True),
                  repeat=args.repeat)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    print(markdown(res))
    return res


if __name__ == "__main__":
    main()
