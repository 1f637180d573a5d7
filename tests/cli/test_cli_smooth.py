"""smoothcli laplacian / taubin / cotangent through click's CliRunner and real processes.

The numbers: equality with trimesh's filters through the CLI (1e-10), the CLI's defaults equal the
engine's defaults bit for bit, Open3D's star, pinned vertices that do not move, the report's derived mu
and volume ratio. The contract: every bad parameter is exit 2 with its valid range and no output, a
point set is exit 1 in one line, a curve given to cotangent is a note (once), heavy imports stay out of
--help, and a progress bar appears only on a terminal.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner
from conftest import STAR_F, STAR_V, grid, icosphere, noisy

from smoothcli import filters
from smoothcli.cli.main import cli
from smoothcli.io import read_shape, write_shape
from smoothcli.mesh.geometry import signed_volume
from smoothcli.mesh.shape import Shape

EXE = os.path.join(os.path.dirname(sys.executable), "smoothcli")


def run(*args, input=None):
    return CliRunner().invoke(cli, [str(a) for a in args], input=input, catch_exceptions=False)


def write(path, V, F=None, lines=()):
    F = np.zeros((0, 3), dtype=np.int64) if F is None else F
    write_shape(Shape(np.asarray(V, float), F, [np.asarray(ln) for ln in lines]), str(path))
    return path


@pytest.fixture()
def sphere(tmp_path):
    """A noisy 642-vertex icosphere as a float64 binary PLY, with its vertices and faces."""
    V, F = icosphere(3)
    Vn = noisy(V, F, seed=1)
    return write(tmp_path / "sphere.ply", Vn, F), Vn, F


# ------------------------------------------------------------------------------- the numbers
def test_taubin_equals_trimesh_filter_taubin_with_2n_half_steps(sphere, tmp_path):
    path, V, F = sphere
    out = tmp_path / "t.ply"
    r = run("taubin", path, out, "-n", 5, "--lambda", 0.5, "--mu", -0.53, "--weights", "uniform",
            "--boundary", "free")
    assert r.exit_code == 0, r.output
    ref = trimesh.Trimesh(V.copy(), F, process=False)
    trimesh.smoothing.filter_taubin(ref, lamb=0.5, nu=0.53, iterations=10)
    got = read_shape(str(out)).vertices
    assert np.abs(got - ref.vertices).max() < 1e-10
    assert np.abs(got - V).max() > 1e-3  # it did smooth


def test_laplacian_equals_trimesh_filter_laplacian(sphere, tmp_path):
    path, V, F = sphere
    out = tmp_path / "l.ply"
    r = run("laplacian", path, out, "-n", 7, "--lambda", 0.3, "--boundary", "free")
    assert r.exit_code == 0, r.output
    ref = trimesh.Trimesh(V.copy(), F, process=False)
    trimesh.smoothing.filter_laplacian(ref, lamb=0.3, iterations=7, volume_constraint=False)
    assert np.abs(read_shape(str(out)).vertices - ref.vertices).max() < 1e-10


@pytest.mark.parametrize("command", ["laplacian", "taubin", "cotangent"])
def test_cli_defaults_are_the_engine_defaults(sphere, tmp_path, command):
    path, V, F = sphere
    out = tmp_path / f"{command}.ply"
    r = run(command, path, out)
    assert r.exit_code == 0, r.output
    expected = getattr(filters, command)(V, F)  # -n 10, lambda 0.5, pass band 0.1, uniform, curve
    assert np.array_equal(read_shape(str(out)).vertices, expected)


def test_pass_band_designs_mu(sphere, tmp_path):
    path, V, F = sphere
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    assert run("taubin", path, a, "--pass-band", 0.2).exit_code == 0
    mu = 1 / (0.2 - 1 / 0.5)  # -0.5555...
    assert run("taubin", path, b, "--mu", repr(mu)).exit_code == 0
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("command, args, want", [
    ("taubin", ("-n", 1, "--lambda", 0.5, "--mu", -0.53), 0.765),
    ("taubin", ("-n", 11, "--lambda", 0.5, "--mu", -0.53), 0.052514),
    ("laplacian", ("-n", 1, "--lambda", 0.5), 0.5),
])
def test_open3d_star(tmp_path, command, args, want):
    src = write(tmp_path / "star.obj", STAR_V, STAR_F)
    out = tmp_path / "out.obj"
    r = run(command, src, out, *args, "--boundary", "free")
    assert r.exit_code == 0, r.output
    assert abs(read_shape(str(out)).vertices[1, 0] - want) < 1e-6


def test_pinned_vertices_do_not_move_list_and_file_agree(sphere, tmp_path):
    path, V, F = sphere
    pins = [0, 5, 17, 300]
    (tmp_path / "pins.txt").write_text("# pinned\n0\n5\n17  # a comment\n\n300\n")
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    assert run("laplacian", path, a, "--pin", "300,17,5,0").exit_code == 0
    assert run("laplacian", path, b, "--pin", f"@{tmp_path / 'pins.txt'}").exit_code == 0
    got = read_shape(str(a)).vertices
    assert np.array_equal(got[pins], V[pins])
    others = np.setdiff1d(np.arange(len(V)), pins)
    assert np.abs(got[others] - V[others]).max() > 1e-3
    assert a.read_bytes() == b.read_bytes()


def test_preserve_volume_keeps_the_volume(sphere, tmp_path):
    path, V, F = sphere
    out = tmp_path / "pv.ply"
    assert run("laplacian", path, out, "-n", 30, "--preserve-volume").exit_code == 0
    v0, v1 = signed_volume(V, F), signed_volume(read_shape(str(out)).vertices, F)
    assert abs(v1 / v0 - 1) < 1e-9
    assert run("laplacian", path, tmp_path / "shrunk.ply", "-n", 30).exit_code == 0
    assert signed_volume(read_shape(str(tmp_path / "shrunk.ply")).vertices, F) / v0 < 0.97


def test_cotangent_implicit_is_the_library_call(sphere, tmp_path):
    path, V, F = sphere
    out = tmp_path / "imp.ply"
    r = run("cotangent", path, out, "--implicit", "--time-step", 2, "-n", 3)
    assert r.exit_code == 0, r.output
    expected = filters.cotangent(V, F, iterations=3, implicit=True, time_step=2.0)
    assert np.array_equal(read_shape(str(out)).vertices, expected)


def test_report_has_parameters_derived_mu_and_volume_ratio(sphere, tmp_path):
    path, V, F = sphere
    out, rep = tmp_path / "t.ply", tmp_path / "rep" / "report.json"
    r = run("taubin", path, out, "--report", rep)
    assert r.exit_code == 0, r.output
    entries = json.loads(rep.read_text())
    assert isinstance(entries, list) and len(entries) == 1
    e = entries[0]
    assert e["source"] == str(path) and e["output"] == str(out) and e["command"] == "taubin"
    p = e["parameters"]
    assert p["iterations"] == 10 and p["lambda"] == 0.5 and p["pass_band"] == 0.1
    assert p["mu"] == filters.design_mu(0.5, 0.1) == pytest.approx(-0.5263157894736842, abs=1e-15)
    assert p["weights"] == "uniform" and p["boundary"] == "curve" and p["pinned"] is None
    ratio = signed_volume(read_shape(str(out)).vertices, F) / signed_volume(V, F)
    assert e["metrics"]["volume_ratio"] == pytest.approx(ratio, rel=1e-12)
    # each figure once: under "metrics", not again at the top level
    assert not set(e["metrics"]) & set(e) and set(e) == {"source", "output", "command", "parameters", "metrics",
                                                         "status"}
    assert e["metrics"]["max_displacement"] > 0


def test_report_to_stdout(sphere, tmp_path):
    path, V, F = sphere
    r = run("laplacian", path, tmp_path / "l.ply", "--report", "-", "--pin", "1,2")
    assert r.exit_code == 0, r.output
    (e,) = json.loads(r.stdout)
    assert e["parameters"]["pinned"] == [1, 2] and e["metrics"]["volume_ratio"] < 1


# ----------------------------------------------------------------------------- usage errors
BAD = [
    ("taubin", ("-n", 0), "iterations must be an integer in [1, 10000000], got 0"),
    ("taubin", ("-n", -3), "in [1, 10000000]"),
    ("taubin", ("-n", "99999999999999999999"), "in [1, 10000000]"),
    ("taubin", ("--iterations", "abc"), "not a valid integer"),
    ("taubin", ("--lambda", -0.5), "lambda must be > 0"),
    ("laplacian", ("--lambda", 0), "lambda must be in (0, 1], got 0.0"),
    ("laplacian", ("--lambda", 1.5), "(0, 1]"),
    ("laplacian", ("--lambda", "nan"), "(0, 1]"),
    ("cotangent", ("--lambda", 2), "(0, 1]"),
    ("taubin", ("--lambda", 0.5, "--mu", -0.4), "mu must be <= -lambda"),
    ("taubin", ("--lambda", 0.9, "--mu", -0.95), "unstable lambda|mu pair"),
    ("taubin", ("--pass-band", 2.5), "pass band must be in [0, 2)"),
    ("taubin", ("--pass-band", -0.1), "pass band must be in [0, 2)"),
    ("taubin", ("--mu", -0.53, "--pass-band", 0.1), "mutually exclusive"),
    ("taubin", ("--lambda", 0.5, "--mu", -10), "amplifies: gain 5.51 per iteration at k = 0.95"),
    ("taubin", ("--pin", "99999999999999999999999"), "0 <= i < 2^62"),
    ("laplacian", ("--pin", "1,x"), "not a vertex index"),
    ("laplacian", ("--pin", "-4"), "integers 0 <= i < 2^62"),
    ("laplacian", ("--pin", "@/nonexistent/pins.txt"), "cannot read"),
    ("taubin", ("--weights", "cotan"), "'cotan' is not one of"),
    ("taubin", ("--boundary", "open"), "'open' is not one of"),
    ("cotangent", ("--implicit", "--time-step", 0), "time-step must be > 0"),
    ("taubin", ("-f", "vrml"), "not one of ply"),
]


@pytest.mark.parametrize("command, args, fragment", BAD, ids=[" ".join(map(str, b[1])) for b in BAD])
def test_bad_parameters_are_usage_errors_with_the_range(sphere, tmp_path, command, args, fragment):
    path, V, F = sphere
    out = tmp_path / "out.ply"
    r = run(command, path, out, *args)
    assert r.exit_code == 2, r.output
    assert fragment in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_bad_lambda_fails_before_any_file_of_a_batch(sphere, tmp_path):
    path, V, F = sphere
    r = run("laplacian", path, path, tmp_path / "outdir", "--lambda", 3)  # also a dest==source clash
    assert r.exit_code == 2 and "(0, 1]" in r.stderr
    assert not (tmp_path / "outdir").exists()


def test_a_pin_beyond_one_files_vertices_is_that_files_error(sphere, tmp_path):
    # one file: its parameter problem is the command line's (exit 2); among several files it is that
    # file's (exit 1): the batch goes on and writes the others
    path, V, F = sphere
    r = run("taubin", path, tmp_path / "out.ply", "--pin", 99999)
    assert r.exit_code == 2 and r.stderr.startswith(f"{path}: ") and "out of range (valid 0..641)" in r.stderr
    assert not (tmp_path / "out.ply").exists()
    small = tmp_path / "small.obj"
    small.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    r = run("taubin", path, small, f"{tmp_path / 'outs'}/", "--pin", 5)  # several sources: a DEST/ folder
    assert r.exit_code == 1 and f"{small}: pinned vertex index 5 is out of range (valid 0..2)" in r.stderr
    assert (tmp_path / "outs" / os.path.basename(path)).exists() and not (tmp_path / "outs" / "small.obj").exists()


def test_the_message_names_the_option_the_user_gave(sphere, tmp_path):
    path, V, F = sphere
    r = run("taubin", path, tmp_path / "o.ply", "--lambda", 1.5)  # unstable with the designed mu
    assert r.exit_code == 2 and "Invalid value for '--lambda': unstable" in r.stderr
    r = run("taubin", path, tmp_path / "o.ply", "--pass-band", 1.95)
    assert r.exit_code == 2 and "Invalid value for '--pass-band'" in r.stderr
    r = run("taubin", path, tmp_path / "o.ply", "--lambda", 0.5, "--mu", -10)
    assert r.exit_code == 2 and "Invalid value for '--lambda' / '--mu'" in r.stderr


def test_points_only_is_a_one_line_file_error(tmp_path):
    src = tmp_path / "points.ply"
    src.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                   "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    out = tmp_path / "out.ply"
    for command in ("laplacian", "taubin", "cotangent"):
        r = run(command, src, out)
        assert r.exit_code == 1
        assert r.stderr.strip() == f"{src}: has no faces or edges (points): smoothing needs connectivity"
        assert not out.exists()


def test_cotangent_on_curves_falls_back_with_one_note(tmp_path):
    th = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    rng = np.random.default_rng(2)
    (tmp_path / "in").mkdir()
    for k in range(2):
        P = np.stack([np.cos(th), np.sin(th), 0.01 * rng.normal(size=40)], 1)
        write(tmp_path / "in" / f"c{k}.obj", P, lines=[np.r_[np.arange(40), 0]])  # closed polyline
    r = run("cotangent", tmp_path / "in", tmp_path / "out", "--jobs", 1)
    assert r.exit_code == 0, r.output
    assert r.stderr.count("note:") == 1 and "length-weighted" in r.stderr
    got = read_shape(str(tmp_path / "out" / "c0.obj")).vertices
    src = read_shape(str(tmp_path / "in" / "c0.obj"))
    with pytest.warns(UserWarning, match="length-weighted"):
        expected = filters.cotangent(src.vertices, src.cells())
    assert np.array_equal(got, expected)
    r = run("cotangent", tmp_path / "in", tmp_path / "out2", "-q")
    assert r.exit_code == 0 and r.stderr == ""


# ------------------------------------------------------------------------------ help, start-up
@pytest.mark.parametrize("command", ["laplacian", "taubin", "cotangent"])
def test_help_has_a_worked_example(command):
    r = run(command, "--help")
    assert r.exit_code == 0
    assert "Examples:" in r.stdout and f"  smoothcli {command} " in r.stdout
    for opt in ("--iterations", "--lambda", "--boundary", "--pin", "--preserve-volume", "--jobs",
                "--skip-existing", "--fail-fast", "--report", "--glob", "--format", "--quiet", "--debug"):
        assert opt in r.stdout
    assert ("--weights" in r.stdout) == (command != "cotangent")
    assert ("--mu" in r.stdout and "--pass-band" in r.stdout) == (command == "taubin")
    assert ("--implicit" in r.stdout and "--time-step" in r.stdout) == (command == "cotangent")


def test_taubin_help_explains_its_iteration_count():
    text = " ".join(run("taubin", "--help").stdout.split())
    assert "One iteration is one lambda pass" in text and "iterations=2N" in text


@pytest.mark.parametrize("args", [["--help"], ["taubin", "--help"], ["cotangent", "--help"]])
def test_help_imports_no_numpy_scipy_trimesh(args):
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "smoothcli", *args],
                       capture_output=True, text=True)
    assert p.returncode == 0
    imported = {line.split("|")[-1].strip() for line in p.stderr.splitlines() if "|" in line}
    assert not imported & {"numpy", "scipy", "trimesh", "rich"}, imported & {"numpy", "scipy", "trimesh"}


@pytest.mark.parametrize("command", [["taubin"], ["laplacian"], ["taubin", "--boundary", "fixed", "--pin", "0,3"]])
def test_small_uniform_jobs_never_import_scipy(tmp_path, command):
    """scipy's import is about 0.2 s, most of a small file's run: uniform weights on small meshes
    run on numpy alone (and give what the scipy operator gives)."""
    V, F = icosphere(3)
    src = write(tmp_path / "m.ply", noisy(V, F), F)
    out = tmp_path / "out.ply"
    code = ("import sys, runpy; sys.argv = ['smoothcli', *sys.argv[1:]]\n"
            "try:\n    runpy.run_module('smoothcli', run_name='__main__')\n"
            "except SystemExit as e:\n    assert not e.code, e.code\n"
            "print(sorted(m for m in ('scipy', 'numba') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code, *command, str(src), str(out), "-q"],
                       capture_output=True, text=True, env={**os.environ, "SMOOTHCLI_BACKEND": "auto"})
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]"
    from smoothcli.filters import laplacian, taubin
    from smoothcli.io import read_shape
    from smoothcli.operators import smoothing_operator

    kw = {"boundary": "fixed", "pinned": [0, 3]} if "--pin" in command else {}
    X = read_shape(str(src)).vertices
    got = read_shape(str(out)).vertices
    ref = (taubin if command[0] == "taubin" else laplacian)(X, F, **kw)
    W = smoothing_operator(X, F, "uniform", **kw)  # the scipy CSR of the same operator
    coeffs = [0.5, 1 / (0.1 - 1 / 0.5)] * 10 if command[0] == "taubin" else [0.5] * 10  # mu from k_PB = 0.1
    Y = X.copy()
    for c in coeffs:
        Y = Y + c * (W @ Y - Y)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15 * np.abs(ref).max())
    np.testing.assert_allclose(ref, Y, rtol=0, atol=1e-13 * np.abs(Y).max())


def test_progress_bar_only_on_a_terminal(tmp_path):
    """A long single-file run draws a rich bar on a TTY stderr; -q and a pipe draw nothing."""
    import fcntl
    import pty
    import select
    import struct
    import termios

    V, F = icosphere(5)
    src = write(tmp_path / "big.ply", V, F)
    outs = {}
    for label, extra in (("tty", []), ("tty-quiet", ["-q"])):
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 160, 0, 0))
        # scipy back end: the bar, not the kernel, is under test (and its time is steady under load)
        p = subprocess.Popen([EXE, "laplacian", str(src), str(tmp_path / f"{label}.ply"), "-n", "3000",
                              "--lambda", "0.01", *extra], stderr=slave, stdout=subprocess.DEVNULL,
                             env={**os.environ, "SMOOTHCLI_BACKEND": "scipy"})
        os.close(slave)
        chunks = []
        while True:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:
                    break
                if not data:
                    break
                chunks.append(data)
            elif p.poll() is not None:
                break
        p.wait()
        os.close(master)
        outs[label] = (p.returncode, b"".join(chunks).decode(errors="replace"))
    assert outs["tty"][0] == 0 and "/3000" in outs["tty"][1] and "big.ply" in outs["tty"][1]
    assert outs["tty-quiet"] == (0, "")
    p = subprocess.run([EXE, "laplacian", str(src), str(tmp_path / "pipe.ply"), "-n", "20"],
                       capture_output=True)
    assert p.returncode == 0 and p.stderr == b""


def test_fixed_boundary_keeps_the_border_of_an_open_grid(tmp_path):
    """--boundary fixed on a noisy flat grid: border vertices do not move and z stays exactly 0."""
    V, F = grid(10)
    rng = np.random.default_rng(0)
    V = V + np.c_[rng.normal(0, 0.01, (len(V), 2)), np.zeros(len(V))]
    src = write(tmp_path / "grid.ply", V, F)
    out = tmp_path / "g.ply"
    assert run("taubin", src, out, "-n", 20, "--boundary", "fixed").exit_code == 0
    got = read_shape(str(out)).vertices
    border = np.flatnonzero((np.arange(100) // 10 % 9 == 0) | (np.arange(100) % 10 % 9 == 0))
    assert np.array_equal(got[border], V[border])  # fixed
    assert np.array_equal(got[:, 2], np.zeros(100))
