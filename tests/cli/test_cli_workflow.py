"""The batch workflow as users run it, through the installed command (subprocesses): reports that
survive an interruption and merge on resume, make-like --update, several sources into one name,
closed pipes, early Ctrl-C, binary output to a terminal, per-file noise seeds."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import icosphere, noisy

from smoothcli.io import read_shape, write_shape
from smoothcli.mesh.shape import Shape

EXE = os.path.join(os.path.dirname(sys.executable), "smoothcli")


def sc(*args, **kw):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True, **kw)


def write(path, V, F):
    os.makedirs(os.path.dirname(str(path)), exist_ok=True)
    write_shape(Shape(np.asarray(V, float), np.asarray(F)), str(path))
    return str(path)


def sigint_default():
    """In the child: SIGINT as in a foreground job (a background job inherits it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def listing(root):
    return sorted(os.path.relpath(os.path.join(r, f), root) for r, _, fs in os.walk(root) for f in fs)


@pytest.fixture()
def scans(tmp_path):
    V, F = icosphere(2)
    root = tmp_path / "scans"
    for i, rel in enumerate(("a.ply", "b.obj", "sub/c.ply")):
        write(root / rel, noisy(V, F, seed=i), F)
    return root


def report(path):
    with open(path) as f:
        return {os.path.basename(e["output"]): e for e in json.load(f)}


# --report ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("sig, code, jobs", [(signal.SIGINT, 130, 1), (signal.SIGTERM, 143, 1),
                                             (signal.SIGINT, 130, 2)])
def test_an_interrupted_batch_writes_the_report_of_the_files_it_finished(tmp_path, sig, code, jobs):
    small, F1 = icosphere(1)
    big, F5 = icosphere(5)
    src = tmp_path / "in"
    write(src / "a0.ply", noisy(small, F1, seed=0), F1)
    write(src / "a1.ply", noisy(small, F1, seed=1), F1)
    for k in (2, 3):
        write(src / f"b{k}.ply", noisy(big, F5, seed=k), F5)
    out, rep = tmp_path / "out", tmp_path / "rep.json"
    p = subprocess.Popen([EXE, "laplacian", src, out, "-n", "100000", "--lambda", "0.01", "--jobs", str(jobs), "-q",
                          "--report", rep], stderr=subprocess.PIPE, preexec_fn=sigint_default)
    t0 = time.monotonic()
    while not (out.is_dir() and {"a0.ply", "a1.ply"} <= set(os.listdir(out))):
        assert p.poll() is None and time.monotonic() - t0 < 120, p.stderr.read()
        time.sleep(0.05)
    time.sleep(0.3)  # busy with the big ones
    p.send_signal(sig)
    assert p.wait(60) == code
    assert "Traceback" not in p.stderr.read().decode()
    rows = report(rep)
    assert sorted(rows) == sorted(os.listdir(out)) == ["a0.ply", "a1.ply"]
    assert all(r["status"] == "written" and 0 < r["metrics"]["volume_ratio"] < 1 for r in rows.values())


def test_report_rows_have_each_metric_once_and_a_resumed_batch_merges(scans, tmp_path):
    out, rep = tmp_path / "out", tmp_path / "rep.json"
    assert sc("taubin", scans / "a.ply", scans / "b.obj", f"{out}/", "--report", rep, "-q").returncode == 0
    first = report(rep)
    for e in first.values():
        assert e["status"] == "written" and "volume_ratio" in e["metrics"] and not set(e["metrics"]) & set(e)
    r = sc("taubin", scans, out, "--skip-existing", "--report", rep)
    assert r.returncode == 0 and r.stderr.strip().endswith("1 written, 2 skipped (exist)")
    merged = report(rep)
    assert [os.path.basename(e["output"]) for e in json.load(open(rep))] == ["a.ply", "b.obj", "c.ply"]
    for name in ("a.ply", "b.obj"):  # kept from the first report: its metrics, now marked skipped
        assert merged[name] == {**first[name], "status": "skipped", "reason": "exists"}
    assert merged["c.ply"]["status"] == "written"
    # a fresh run (no --skip-existing/--update) replaces the report
    assert sc("taubin", scans / "a.ply", out / "x.ply", "--report", rep, "-q").returncode == 0
    assert list(report(rep)) == ["x.ply"]


# --update ---------------------------------------------------------------------------------------

def test_update_rewrites_only_outputs_older_than_their_sources(scans, tmp_path):
    out, rep = tmp_path / "out", tmp_path / "rep.json"
    r = sc("taubin", scans, out, "--update")
    assert r.returncode == 0 and r.stderr.strip() == "smoothcli taubin: 3 written"
    before = {f: os.stat(out / f).st_mtime_ns for f in listing(out)}
    r = sc("taubin", scans, out, "--update", "--report", rep)
    assert r.returncode == 0 and r.stderr.strip() == "smoothcli taubin: 0 written, 3 skipped (up to date)"
    assert {e["status"] for e in report(rep).values()} == {"skipped"}
    assert {e["reason"] for e in report(rep).values()} == {"up to date"}
    t = time.time() + 5  # b.obj changes after its output was made
    os.utime(scans / "b.obj", (t, t))
    os.remove(out / "sub" / "c.ply")  # and c.ply's output is gone
    r = sc("taubin", scans, out, "--update", "--report", rep)
    assert r.returncode == 0 and r.stderr.strip() == "smoothcli taubin: 2 written, 1 skipped (up to date)"
    after = {f: os.stat(out / f).st_mtime_ns for f in listing(out)}
    assert after["a.ply"] == before["a.ply"] and after["b.obj"] > before["b.obj"]
    assert {k: v["status"] for k, v in report(rep).items()} == {"a.ply": "skipped", "b.obj": "written",
                                                                "c.ply": "written"}
    # --skip-existing stays as it was: an existing output is left alone however old
    os.utime(scans / "a.ply", (t + 5, t + 5))
    r = sc("taubin", scans, out, "--skip-existing")
    assert r.returncode == 0 and r.stderr.strip() == "smoothcli taubin: 0 written, 3 skipped (exist)"


# cp's rules ---------------------------------------------------------------------------------------

def test_several_sources_into_a_name_that_is_no_directory_is_a_usage_error(scans, tmp_path):
    r = sc("taubin", scans / "a.ply", scans / "b.obj", tmp_path / "one.obj")
    assert r.returncode == 2 and "is not a directory" in r.stderr and not (tmp_path / "one.obj").exists()
    r = sc("taubin", scans / "a.ply", scans / "b.obj", f"{tmp_path / 'new'}/", "-q")
    assert r.returncode == 0 and listing(tmp_path / "new") == ["a.ply", "b.obj"]


# noise over a folder, -q on demo and info ------------------------------------------------------------

def test_noise_over_a_folder_gives_each_file_its_own_reproducible_noise(tmp_path):
    V, F = icosphere(2)
    for rel in ("a.ply", "sub/a.ply", "b.ply"):
        write(tmp_path / "clean" / rel, V, F)  # the same mesh three times
    for run in ("n1", "n2"):
        assert sc("noise", tmp_path / "clean", tmp_path / run, "--seed", "7", "-q").returncode == 0
    moved = {rel: read_shape(str(tmp_path / "n1" / rel)).vertices - V for rel in ("a.ply", "sub/a.ply", "b.ply")}
    assert not np.allclose(moved["a.ply"], moved["sub/a.ply"]) and not np.allclose(moved["a.ply"], moved["b.ply"])
    for rel in moved:  # the same seed, the same bytes, whatever the number of jobs
        assert (tmp_path / "n1" / rel).read_bytes() == (tmp_path / "n2" / rel).read_bytes()
    assert sc("noise", tmp_path / "clean", tmp_path / "n3", "--seed", "7", "-q", "--jobs", "2").returncode == 0
    assert (tmp_path / "n3" / "sub" / "a.ply").read_bytes() == (tmp_path / "n1" / "sub" / "a.ply").read_bytes()
    # a file named on the command line keeps the plain seed: the library's add_noise(seed=7)
    from smoothcli.analysis.noise import add_noise

    assert sc("noise", tmp_path / "clean" / "a.ply", tmp_path / "one.ply", "--seed", "7").returncode == 0
    expected = add_noise(V, F, sigma=0.2, seed=7)
    assert np.array_equal(read_shape(str(tmp_path / "one.ply")).vertices, expected)


def test_demo_and_info_take_q(tmp_path, scans):
    r = sc("demo", "--output", tmp_path / "demo", "-q")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == "" and len(os.listdir(tmp_path / "demo")) >= 3
    r = sc("info", scans / "a.ply", "-q")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n0 0\n")
    r = sc("info", scans / "a.ply", tmp_path / "bad.ply", "-q")
    assert r.returncode == 1 and r.stdout == "" and r.stderr.startswith(str(tmp_path / "bad.ply"))


# convert ------------------------------------------------------------------------------------------

def test_convert_round_trips_every_coordinate_bit_for_bit_across_formats(tmp_path):
    V, F = icosphere(2)
    V = noisy(V, F, seed=3) * np.pi  # full float64 mantissas
    src = write(tmp_path / "m.ply", V, F)
    chain = ["m.obj", "m.off", "m_ascii.stl", "m_ascii.ply", "back.ply"]
    prev, corners = src, V[F]
    for name in chain:
        extra = ["--ascii"] if "ascii" in name else []
        r = sc("convert", prev, tmp_path / name, *extra)
        assert r.returncode == 0, r.stderr
        got, before = read_shape(str(tmp_path / name)), read_shape(str(prev))
        # STL keeps triangles, not shared vertices (its reader welds them): compare the corners
        assert np.array_equal(got.vertices, before.vertices) or name.endswith(".stl"), name
        assert np.array_equal(got.vertices[np.asarray(got.faces)], corners), name
        prev = tmp_path / name
    assert (tmp_path / "m_ascii.ply").read_bytes().startswith(b"ply\nformat ascii 1.0\n")
    assert (tmp_path / "m_ascii.stl").read_bytes().startswith(b"solid")
    # a format that cannot hold faces fails the file with one line
    r = sc("convert", src, tmp_path / "m.xyz")
    assert r.returncode == 1 and "not faces" in r.stderr and not (tmp_path / "m.xyz").exists()
    # binary STL holds float32: a float64 shape it would round is refused, one line, exit 1
    r = sc("convert", src, tmp_path / "m.stl")
    assert r.returncode == 1 and "float32" in r.stderr and not (tmp_path / "m.stl").exists()
    # a float32 shape goes to binary STL and back to PLY (which keeps float32) exactly
    V32 = V.astype(np.float32).astype(np.float64)
    write(tmp_path / "f32.ply", V32, F)
    assert sc("convert", tmp_path / "f32.ply", tmp_path / "f32.stl", "--binary").returncode == 0
    assert sc("convert", tmp_path / "f32.stl", tmp_path / "f32_back.ply", "--binary").returncode == 0
    back = read_shape(str(tmp_path / "f32_back.ply"))
    assert np.array_equal(back.vertices[np.asarray(back.faces)], V32[F])  # STL's corners, in order
    assert b"format binary_little_endian" in (tmp_path / "f32_back.ply").read_bytes()[:40]


def test_convert_a_folder_with_to_and_jobs(scans, tmp_path):
    out = tmp_path / "as_off"
    r = sc("convert", scans, out, "--to", "off", "--jobs", "2")
    assert r.returncode == 0 and r.stderr.strip() == "smoothcli convert: 3 written"
    assert listing(out) == ["a.off", "b.off", os.path.join("sub", "c.off")]
    for rel, new in (("a.ply", "a.off"), ("b.obj", "b.off"), ("sub/c.ply", "sub/c.off")):
        assert np.array_equal(read_shape(str(scans / rel)).vertices, read_shape(str(out / new)).vertices)
    r = sc("convert", scans / "a.ply", "-", "-f", "obj")  # to a pipe
    assert r.returncode == 0 and r.stdout.startswith("v ")


# Unix habits ----------------------------------------------------------------------------------------

def test_a_closed_pipe_downstream_ends_quietly(tmp_path):
    V, F = icosphere(5)  # ~1 MB of binary PLY: more than a pipe holds, so the write meets the closed end
    src = write(tmp_path / "big.ply", V, F)
    r = subprocess.run(["bash", "-c", f"'{EXE}' taubin '{src}' - -f ply | head -c 10 > /dev/null; "
                        "echo ${PIPESTATUS[0]} >&2"], capture_output=True, text=True)
    assert r.stderr.strip() in ("0", "141")  # nothing but the exit status: no message, no traceback


# 0.3 s: start-up (click, the registry, the command's imports) on a loaded machine. Earlier than Python's
# own start-up (its site import: 0.05 s at a load of 8 on 2 cores) no program's code runs yet.
@pytest.mark.parametrize("delay", [0.3, 1.0])
def test_ctrl_c_from_the_first_instant_exits_130_without_a_traceback(tmp_path, delay):
    V, F = icosphere(4)
    src = write(tmp_path / "m.ply", V, F)
    p = subprocess.Popen([EXE, "laplacian", src, tmp_path / "out.ply", "-n", "1000000", "--lambda", "0.01"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=sigint_default)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    err = err.decode()
    # 130; or, on a loaded machine, killed by SIGINT before Python started (-2, which a shell shows as 130)
    assert p.returncode in (130, -signal.SIGINT), (p.returncode, err)
    assert "Traceback" not in err and "Aborted!" not in err and not (tmp_path / "out.ply").exists()


# binary output to a terminal -------------------------------------------------------------------------

def on_a_terminal(*args):
    """Run smoothcli with stdout on a pseudo-terminal; (exit code, stderr, what the terminal got)."""
    import threading

    master, slave = os.openpty()
    got = bytearray()

    def drain():  # read while the child writes, or a full terminal buffer blocks it
        try:
            while chunk := os.read(master, 65536):
                got.extend(chunk)
        except OSError:  # the child closed its side
            pass

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    p = subprocess.run([EXE, *map(str, args)], stdout=slave, stderr=subprocess.PIPE, timeout=120)
    os.close(slave)
    reader.join(5)
    os.close(master)
    return p.returncode, p.stderr.decode(), bytes(got)


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="no pseudo-terminals on this platform")
def test_binary_output_is_not_written_to_a_terminal_text_is(scans):
    rc, err, got = on_a_terminal("taubin", scans / "a.ply", "-", "-f", "ply")  # a binary PLY source
    assert rc == 1 and err.startswith("<stdout>: is a terminal: binary PLY is not written there")
    assert err.count("\n") <= 2 and "Traceback" not in err and b"\0" not in got
    rc, err, got = on_a_terminal("taubin", scans / "b.obj", "-", "-f", "obj")  # text goes through
    assert rc == 0 and err == "" and got.count(b"\nv ") + got.startswith(b"v ") >= 100
