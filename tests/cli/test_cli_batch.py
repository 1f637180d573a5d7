"""The cp-like batch engine (smoothcli.cli.batch) through the smoothing commands.

Through CliRunner and real processes: pipes with '-', exit codes 0/1/2, a folder tree with a broken
file (the others written and mirrored, one line naming it, exit 1), --fail-fast, --jobs 2 giving the
bytes of --jobs 1, --skip-existing, refusing DEST == SOURCE and DEST inside a walked source, a worker
that dies failing only its file, SIGINT/SIGTERM mid-run leaving no partial or temporary file, a write
error leaving nothing behind, and --report over a batch. The batch package's units (planning, the glob
translator, signals, processing one task, executors) are tested on their own in tests/cli/batch/.
"""
import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import icosphere, noisy, torus

from smoothcli.cli.batch import BatchOptions, run_batch
from smoothcli.cli.commands.smooth import smooth_shape
from smoothcli.cli.main import cli
from smoothcli.cli.options import FORMATS
from smoothcli.io import SUPPORTED_EXTENSIONS, read_shape, write_shape
from smoothcli.mesh.geometry import signed_volume
from smoothcli.mesh.shape import Shape

EXE = os.path.join(os.path.dirname(sys.executable), "smoothcli")


def run(*args, input=None):
    return CliRunner().invoke(cli, [str(a) for a in args], input=input, catch_exceptions=False)


def sc(*args, **kw):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, **kw)


def write(path, V, F):
    os.makedirs(os.path.dirname(str(path)), exist_ok=True)
    write_shape(Shape(np.asarray(V, float), np.asarray(F)), str(path))
    return path


def files(root):
    """{relative path: sha256} of every file under root."""
    out = {}
    for r, _, fs in os.walk(root):
        for f in fs:
            p = os.path.join(r, f)
            out[os.path.relpath(p, root).replace(os.sep, "/")] = hashlib.sha256(open(p, "rb").read()).hexdigest()
    return out


@pytest.fixture()
def tree(tmp_path):
    """scans/{a.obj, b.ply, broken.ply, notes.md, sub/c.off, sub/deep/d.ply}: 4 good meshes, 1 broken."""
    root = tmp_path / "scans"
    V, F = icosphere(2)
    Vt, Ft = torus(24, 10)
    write(root / "a.obj", noisy(V, F, seed=1), F)
    write(root / "b.ply", noisy(Vt, Ft, seed=2), Ft)
    write(root / "sub" / "c.off", noisy(V, F, seed=3), F)
    write(root / "sub" / "deep" / "d.ply", noisy(V, F, seed=4), F)
    (root / "broken.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\n" + os.urandom(200))
    (root / "notes.md").write_text("not a mesh: no supported extension, so not taken\n")
    return root


GOOD = ["a.obj", "b.ply", "sub/c.off", "sub/deep/d.ply"]


def test_formats_option_matches_io():
    assert sorted(e.lstrip(".") for e in SUPPORTED_EXTENSIONS) == sorted(FORMATS)


# -------------------------------------------------------------------------- trees and failures
def test_tree_with_a_broken_file_cli_runner(tree, tmp_path):
    out = tmp_path / "out"
    r = run("taubin", tree, out, "--jobs", 1)
    assert r.exit_code == 1
    assert sorted(files(out)) == GOOD  # mirrored, broken.ply and notes.md not written
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert [ln for ln in lines if "broken.ply" in ln] == [ln for ln in lines if ln.startswith(str(tree))]
    assert len([ln for ln in lines if "broken.ply" in ln]) == 1
    assert lines[-1] == "smoothcli taubin: 4 written, 1 failed"
    assert "Traceback" not in r.output
    # each output is what a single-file run gives
    single = tmp_path / "single.off"
    assert run("taubin", tree / "sub" / "c.off", single).exit_code == 0
    assert single.read_bytes() == (out / "sub" / "c.off").read_bytes()


def test_tree_with_a_broken_file_subprocess_jobs_2(tree, tmp_path):
    out = tmp_path / "out"
    p = sc("taubin", tree, out, "-q", "--jobs", 2)
    err = p.stderr.decode()
    assert p.returncode == 1
    assert sorted(files(out)) == GOOD
    assert err.count("\n") == 1 and err.startswith(str(tree / "broken.ply") + ": ") and "Traceback" not in err


def test_fail_fast_stops_at_the_first_failure(tmp_path):
    root = tmp_path / "in"
    V, F = icosphere(1)
    (root).mkdir()
    (root / "a_broken.obj").write_text("v 0 0 0\nf 1 2 3\n")  # face index out of range; sorted first
    for k in range(4):
        write(root / f"m{k}.obj", noisy(V, F, seed=k), F)
    r = run("laplacian", root, tmp_path / "o1", "--fail-fast", "--jobs", 1, "-q")
    assert r.exit_code == 1 and not (tmp_path / "o1").exists()
    assert r.stderr.count("\n") == 1 and "a_broken.obj" in r.stderr
    r = run("laplacian", root, tmp_path / "o2", "--fail-fast", "--jobs", 2, "-q")
    assert r.exit_code == 1 and len(files(tmp_path / "o2") if (tmp_path / "o2").exists() else {}) <= 1
    r = run("laplacian", root, tmp_path / "o3", "--jobs", 2, "-q")  # without: every good file
    assert r.exit_code == 1 and sorted(files(tmp_path / "o3")) == [f"m{k}.obj" for k in range(4)]


def test_missing_source_is_a_failure_the_batch_goes_on(tree, tmp_path):
    out = tmp_path / "o"
    r = run("taubin", tree / "a.obj", tmp_path / "nope.ply", f"{out}/", "-q")
    assert r.exit_code == 1 and sorted(files(out)) == ["a.obj"]
    assert r.stderr == f"{tmp_path / 'nope.ply'}: no such file or directory\n"


def test_glob_chooses_files(tree, tmp_path):
    assert run("taubin", tree, tmp_path / "o", "--glob", "*.ply", "-q").exit_code == 1  # broken.ply
    assert sorted(files(tmp_path / "o")) == ["b.ply", "sub/deep/d.ply"]
    assert run("taubin", tree, tmp_path / "p", "--glob", "sub/*", "--glob", "a.*", "-q").exit_code == 0
    assert sorted(files(tmp_path / "p")) == ["a.obj", "sub/c.off"]


def test_several_sources_into_a_directory_and_a_single_file_dest(tree, tmp_path):
    r = run("laplacian", tree / "a.obj", tree / "sub" / "c.off", f"{tmp_path / 'multi'}/", "-q")
    assert r.exit_code == 0 and sorted(files(tmp_path / "multi")) == ["a.obj", "c.off"]
    # like cp: several sources into a name that is no directory (and does not end in '/') is a typo
    r = run("laplacian", tree / "a.obj", tree / "sub" / "c.off", tmp_path / "one.obj", "-q")
    assert r.exit_code == 2 and "is not a directory" in r.stderr and not (tmp_path / "one.obj").exists()
    # a new name without a mesh extension is the folder the user asks for
    r = run("laplacian", tree / "a.obj", tree / "sub" / "c.off", tmp_path / "made", "-q")
    assert r.exit_code == 0 and sorted(files(tmp_path / "made")) == ["a.obj", "c.off"]
    (tmp_path / "exists").mkdir()
    assert run("laplacian", tree / "a.obj", tmp_path / "exists", "-q").exit_code == 0
    assert sorted(files(tmp_path / "exists")) == ["a.obj"]
    assert run("laplacian", tree / "a.obj", tmp_path / "new" / "x.ply").exit_code == 0  # a format change
    assert read_shape(str(tmp_path / "new" / "x.ply")).vertices.shape == (162, 3)


def test_jobs_2_gives_the_bytes_of_jobs_1(tree, tmp_path):
    (tree / "broken.ply").unlink()
    for j in (1, 2):
        p = sc("taubin", tree, tmp_path / f"j{j}", "--jobs", j, "-q", "--weights", "cotangent")
        assert p.returncode == 0, p.stderr
    assert files(tmp_path / "j1") == files(tmp_path / "j2") and sorted(files(tmp_path / "j1")) == GOOD
    for j in (1, 2):  # a single file: the kernel's thread count
        assert sc("taubin", tree / "b.ply", tmp_path / f"s{j}.ply", "--jobs", j).returncode == 0
    assert (tmp_path / "s1.ply").read_bytes() == (tmp_path / "s2.ply").read_bytes()


def test_skip_existing_leaves_finished_outputs_alone(tree, tmp_path):
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    (out / "sub" / "c.off").write_text("finished earlier\n")
    os.utime(out / "sub" / "c.off", (1_000_000, 1_000_000))
    r = run("taubin", tree, out, "--skip-existing", "--glob", "*.obj", "--glob", "*.off", "--glob", "d.ply")
    assert r.exit_code == 0, r.output
    assert (out / "sub" / "c.off").read_text() == "finished earlier\n"
    assert os.stat(out / "sub" / "c.off").st_mtime == 1_000_000
    assert sorted(files(out)) == ["a.obj", "sub/c.off", "sub/deep/d.ply"]
    assert "3 skipped" not in r.stderr and "2 written, 1 skipped" in r.stderr


# ------------------------------------------------------------------------------ refusals
def test_dest_equal_to_source_is_refused(tree, tmp_path):
    src = tree / "b.ply"
    before = src.read_bytes()
    for dest in (src, tree / "sub" / ".." / "b.ply"):
        r = run("taubin", src, dest)
        assert r.exit_code == 2 and "same file as source" in r.stderr
    os.link(src, tmp_path / "hard.ply")
    assert run("taubin", src, tmp_path / "hard.ply").exit_code == 2  # same inode, another name
    r = run("taubin", tree / "a.obj", tree / "b.ply", tree)  # DEST/<name> would be the source
    assert r.exit_code == 2 and "same file as source" in r.stderr
    assert src.read_bytes() == before


def test_dest_inside_a_walked_source_is_refused(tree, tmp_path):
    before = files(tree)
    for dest in (tree / "out", tree, tree / "sub"):
        r = run("taubin", tree, dest)
        assert r.exit_code == 2 and "inside the source directory" in r.stderr
    assert files(tree) == before and not (tree / "out").exists()


def test_two_sources_writing_one_output_are_refused(tree, tmp_path):
    V, F = icosphere(1)
    write(tmp_path / "x" / "m.obj", V, F)
    write(tmp_path / "y" / "m.obj", V, F)
    r = run("taubin", tmp_path / "x" / "m.obj", tmp_path / "y" / "m.obj", f"{tmp_path / 'o2'}/")
    assert r.exit_code == 2 and "written by both" in r.stderr and not (tmp_path / "o2").exists()


def test_unknown_output_extension_is_a_usage_error(tree, tmp_path):
    r = run("taubin", tree / "a.obj", tmp_path / "out.vrml")
    assert r.exit_code == 2 and "unknown format" in r.stderr and not (tmp_path / "out.vrml").exists()


# ---------------------------------------------------------------------------------- pipes
def test_stdin_needs_a_format(tree, tmp_path):
    r = run("taubin", "-", tmp_path / "o.ply", input=(tree / "b.ply").read_bytes())
    assert r.exit_code == 2 and "-f/--format" in r.stderr and not (tmp_path / "o.ply").exists()
    r = run("taubin", tree / "a.obj", tree / "b.ply", "-")
    assert r.exit_code == 2 and "exactly one SOURCE" in r.stderr


def test_stdout_takes_the_source_format_by_default(tree):
    r = run("laplacian", tree / "a.obj", "-", "-n", 1)
    assert r.exit_code == 0 and r.stdout.startswith("v ") and r.stderr == ""


def test_stdin_to_stdout_cli_runner(tree):
    data = (tree / "b.ply").read_bytes()
    r = run("taubin", "-", "-", "-f", "ply", input=data)
    assert r.exit_code == 0, r.output
    r2 = run("taubin", tree / "b.ply", "-", "-f", "ply")
    assert r.stdout_bytes == r2.stdout_bytes and r.stdout_bytes.startswith(b"ply\n")


def test_pipeline_of_processes_equals_the_file_steps(tree, tmp_path):
    src = tree / "b.ply"
    cmd = (f"'{EXE}' taubin '{src}' - -f ply | '{EXE}' taubin - - -f ply -n 3 | "
           f"'{EXE}' laplacian - '{tmp_path / 'piped.ply'}' -f ply -n 2")
    p = subprocess.run(cmd, shell=True, capture_output=True)
    assert p.returncode == 0 and p.stderr == b"", p.stderr
    assert run("taubin", src, tmp_path / "s1.ply").exit_code == 0
    assert run("taubin", tmp_path / "s1.ply", tmp_path / "s2.ply", "-n", 3).exit_code == 0
    assert run("laplacian", tmp_path / "s2.ply", tmp_path / "s3.ply", "-n", 2).exit_code == 0
    assert (tmp_path / "piped.ply").read_bytes() == (tmp_path / "s3.ply").read_bytes()
    assert b"double" in (tmp_path / "piped.ply").read_bytes()[:400]  # float64 through the pipe


def test_broken_stdin_is_exit_1_in_one_line():
    p = sc("taubin", "-", "-", "-f", "ply", input=b"ply\nformat ascii 1.0\nelement vertex 3\n")
    assert p.returncode == 1 and p.stdout == b"" and p.stderr.decode().count("\n") == 1
    assert p.stderr.decode().startswith("<stdin>: ")


# ------------------------------------------------------------------------- faults
def crash_on_42_vertices(shape, **params):
    """Test-only transform: the worker dies on the 42-vertex mesh (a segfault or a hard exit)."""
    if len(shape.vertices) == 42:
        if params.pop("how") == "segv":
            import faulthandler

            faulthandler.disable()  # pytest's handler would print the worker's stack first
            os.kill(os.getpid(), signal.SIGSEGV)
        os._exit(3)
    params.pop("how")
    return smooth_shape(shape, **params)


@pytest.mark.parametrize("how, message", [("segv", "died (SIGSEGV)"), ("exit", "exited with status 3")])
def test_a_dying_worker_fails_only_its_file(tmp_path, capsys, how, message):
    V1, F1 = icosphere(1)  # 42 vertices: the crash
    V2, F2 = icosphere(2)
    src = tmp_path / "in"
    write(src / "a.ply", noisy(V2, F2, seed=0), F2)
    write(src / "b_crash.ply", noisy(V1, F1, seed=0), F1)
    for k in range(4):
        write(src / f"c{k}.ply", noisy(V2, F2, seed=k + 1), F2)
    params = {"filter": "taubin", "iterations": 3, "how": how}
    code = run_batch([str(src)], str(tmp_path / "out"), crash_on_42_vertices, params,
                     BatchOptions(jobs=2, quiet=True, command="taubin"))
    err = capsys.readouterr().err
    assert code == 1
    assert sorted(files(tmp_path / "out")) == ["a.ply", "c0.ply", "c1.ply", "c2.ply", "c3.ply"]
    fails = [ln for ln in err.splitlines() if ln.startswith(str(src))]
    assert fails == [f"{src / 'b_crash.ply'}: worker process {message} while processing this file"]
    ref = tmp_path / "ref.ply"
    assert run("taubin", src / "c3.ply", ref, "-n", 3).exit_code == 0
    assert ref.read_bytes() == (tmp_path / "out" / "c3.ply").read_bytes()


def test_a_write_error_leaves_nothing(tree, tmp_path, monkeypatch):
    def full_disk(a, b):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    out = tmp_path / "out"
    r = run("taubin", tree, out, "--glob", "*.obj", "--glob", "*.off")
    assert r.exit_code == 1
    assert [ln for ln in r.stderr.splitlines() if "No space left" in ln] == [
        f"{out / 'a.obj'}: cannot write: No space left on device",
        f"{out / 'sub' / 'c.off'}: cannot write: No space left on device"]
    assert files(out) == {}  # no partial file, no temporary file


def sigint_default():
    """In the child: SIGINT as in a foreground job (a background job, e.g. a CI step, inherits it ignored,
    and smoothcli rightly leaves an ignored signal alone)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_busy(p, cpu=1.5, timeout=120):
    """Wait until process p has used `cpu` seconds (start-up and loading are over: it is iterating)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert p.poll() is None, p.stderr.read()
        if _cpu_seconds(p.pid) >= cpu:
            return
        time.sleep(0.05)
    raise AssertionError("the run never got busy")


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc to see the child's CPU time")
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_mid_run_leaves_no_partial_file(tmp_path, sig, code):
    V, F = icosphere(5)
    src = write(tmp_path / "in" / "big.ply", V, F)
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.ply").write_bytes(b"the previous output\n")
    p = subprocess.Popen([EXE, "laplacian", str(src), str(out / "old.ply"), "-n", "10000000", "--lambda", "0.01"],
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, preexec_fn=sigint_default)
    _wait_busy(p)
    p.send_signal(sig)
    assert p.wait(30) == code
    assert "Traceback" not in p.stderr.read().decode()
    assert sorted(os.listdir(out)) == ["old.ply"] and (out / "old.ply").read_bytes() == b"the previous output\n"


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(c) for c in f.read().split()]
    except OSError:
        return []


@pytest.mark.skipif(not os.path.exists(f"/proc/{os.getpid()}/task/{os.getpid()}/children"),
                    reason="needs /proc to see the workers")
def test_sigint_to_a_parallel_batch_stops_every_worker(tmp_path):
    V, F = icosphere(4)
    for k in range(3):
        write(tmp_path / "in" / f"m{k}.ply", noisy(V, F, seed=k), F)
    p = subprocess.Popen([EXE, "laplacian", str(tmp_path / "in"), str(tmp_path / "out"), "-n", "10000000",
                          "--jobs", "2", "--lambda", "0.01"], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                         start_new_session=True, preexec_fn=sigint_default)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:  # both workers started and busy smoothing
            kids = _children(p.pid)
            if len(kids) == 2 and all(_cpu_seconds(k) > 0.5 for k in kids):
                break
            assert p.poll() is None
            time.sleep(0.05)
        else:
            raise AssertionError("the workers never got busy")
        p.send_signal(signal.SIGINT)
        assert p.wait(30) == 130
        err = p.stderr.read().decode()
        assert "Traceback" not in err and "interrupted" in err
        assert not (tmp_path / "out").exists() or files(tmp_path / "out") == {}
        time.sleep(0.5)
        assert [k for k in kids if os.path.exists(f"/proc/{k}") and _state(k) != "Z"] == []  # no orphan
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)  # only if something was left behind
        except ProcessLookupError:
            pass
        p.wait()


def _state(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


# ----------------------------------------------------------------------------------- report
def test_report_over_a_batch(tree, tmp_path):
    out, rep = tmp_path / "out", tmp_path / "report.json"
    r = run("taubin", tree, out, "--report", rep, "-q", "--jobs", 2, "--mu", -0.55)
    assert r.exit_code == 1
    entries = json.loads(rep.read_text())
    assert [e["source"] for e in entries] == [str(tree / p) for p in ["a.obj", "b.ply", "broken.ply", "sub/c.off",
                                                                       "sub/deep/d.ply"]]
    by = {os.path.basename(e["source"]): e for e in entries}
    assert by["broken.ply"]["status"] == "failed" and "broken.ply" in by["broken.ply"]["error"]
    for name in ("a.obj", "b.ply", "c.off", "d.ply"):
        e = by[name]
        assert e["status"] == "written" and e["parameters"]["mu"] == -0.55
        assert e["parameters"]["pass_band"] == pytest.approx(1 / 0.5 + 1 / -0.55, abs=1e-15)
        src, dst = read_shape(e["source"]), read_shape(e["output"])
        ratio = signed_volume(dst.vertices, dst.faces) / signed_volume(src.vertices, src.faces)
        assert e["metrics"]["volume_ratio"] == pytest.approx(ratio, rel=1e-12) and "volume_ratio" not in e
        # every figure but the distance ones, which max_displacement bounds (the output keeps the
        # source's faces): checked against the exact figure
        from smoothcli.analysis.metrics import DISTANCE_KEYS, REPORT_KEYS, compare

        assert list(e["metrics"]) == list(REPORT_KEYS) and not set(DISTANCE_KEYS) & set(e["metrics"])
        exact = compare(src, dst, keys=["hausdorff"])["hausdorff"]
        assert 0 < exact <= e["metrics"]["max_displacement"]


def test_report_and_dest_both_on_stdout_is_refused(tree):
    r = run("taubin", tree / "a.obj", "-", "--report", "-")
    assert r.exit_code == 2 and "both want standard output" in r.stderr


def test_debug_shows_the_traceback_of_an_unexpected_error(tree, tmp_path, monkeypatch):
    from smoothcli.filters import registry

    def bug(*a, **k):
        raise RuntimeError("a bug in the engine")

    registry.specs()  # discovered, then the taubin entry replaced
    monkeypatch.setitem(registry._SPECS, "taubin", registry.get("taubin")._replace(run=bug))
    r = run("taubin", tree / "a.obj", tmp_path / "o.obj")
    assert r.exit_code == 1 and r.stderr == f"{tree / 'a.obj'}: RuntimeError: a bug in the engine\n"
    r = run("taubin", tree / "a.obj", tmp_path / "o.obj", "--debug")
    assert r.exit_code == 1 and "Traceback" in r.stderr and "a bug in the engine" in r.stderr


def test_ctrl_c_during_the_write_keeps_the_old_output(tree, tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "b.ply").write_bytes(b"the previous output\n")

    def interrupted(fd):
        raise KeyboardInterrupt  # Ctrl-C while the temporary file is being flushed to disk

    monkeypatch.setattr(os, "fsync", interrupted)
    r = run("taubin", tree / "b.ply", out / "b.ply")
    assert r.exit_code == 130 and "interrupted; no partial output left" in r.stderr
    assert os.listdir(out) == ["b.ply"] and (out / "b.ply").read_bytes() == b"the previous output\n"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_in_a_source_folder_is_skipped_with_a_note_never_read(tree, tmp_path):
    # opening a FIFO blocks until a writer comes: a walk that read it would hang the batch for ever
    os.mkfifo(tree / "pipe.ply")
    r = run("laplacian", tree, tmp_path / "out", "-q")
    assert f"note: {tree / 'pipe.ply'}: is a FIFO, not a regular file: skipped" in r.stderr
    assert r.stderr.count("pipe.ply") == 1 and not (tmp_path / "out" / "pipe.ply").exists()  # no failure line
    assert (tmp_path / "out" / "a.obj").exists()
    for command in (("info", str(tree), "--json"), ("metrics", str(tree / "a.obj"), str(tree), "--json")):
        p = subprocess.run([sys.executable, "-m", "smoothcli", *command], capture_output=True, text=True,
                           timeout=60)
        assert "is a FIFO, not a regular file: skipped" in p.stderr and "Traceback" not in p.stderr
