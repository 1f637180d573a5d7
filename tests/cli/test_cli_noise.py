"""smoothcli noise through click's CliRunner and real processes: seeds, pipes, usage errors, points."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from smoothcli.analysis.noise import add_noise
from smoothcli.cli.main import cli
from smoothcli.io import read_shape, write_shape
from smoothcli.mesh.geometry import mean_edge_length, vertex_normals
from smoothcli.mesh.shape import Shape
from smoothcli.samples import for_writing, icosphere


def _exe():
    here = shutil.which("smoothcli", path=os.path.dirname(sys.executable))
    return [here] if here else [sys.executable, "-m", "smoothcli"]


@pytest.fixture()
def sphere_file(tmp_path):
    V, F = icosphere(3)
    path = tmp_path / "sphere.ply"
    write_shape(for_writing(Shape(V, F), "ply"), str(path))
    return path


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_same_seed_same_bytes_other_seed_other_bytes(sphere_file, tmp_path):
    outs = []
    for k, seed in enumerate((7, 7, 8)):
        out = tmp_path / f"n{k}.ply"
        r = run("noise", sphere_file, out, "--seed", seed)
        assert r.exit_code == 0, r.output
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] and outs[0] != outs[2]


def test_output_is_the_library_result(sphere_file, tmp_path):
    out = tmp_path / "n.ply"
    r = run("noise", sphere_file, out, "--seed", 3, "--sigma", 0.3, "--distribution", "uniform")
    assert r.exit_code == 0, r.output
    src, got = read_shape(str(sphere_file)), read_shape(str(out))
    expected = add_noise(src.vertices, src.faces, sigma=0.3, distribution="uniform", seed=3)
    assert np.array_equal(got.vertices, expected)  # float64 all the way: bit for bit
    assert np.array_equal(got.faces, src.faces)
    assert b"double" in out.read_bytes()[:400]


def test_impulsive_through_the_cli(sphere_file, tmp_path):
    out = tmp_path / "imp.ply"
    r = run("noise", sphere_file, out, "--distribution", "impulsive", "--fraction", 0.1, "--sigma", 3,
            "--seed", 1)
    assert r.exit_code == 0, r.output
    src, got = read_shape(str(sphere_file)), read_shape(str(out))
    d = np.linalg.norm(got.vertices - src.vertices, axis=1)
    assert (d > 0).sum() == 64  # round(0.1 * 642)
    np.testing.assert_allclose(d[d > 0], 3 * mean_edge_length(src.vertices, src.faces), rtol=1e-12)


def test_absolute_sigma_along_normals(sphere_file, tmp_path):
    out = tmp_path / "abs.ply"
    assert run("noise", sphere_file, out, "--absolute", "--sigma", 0.01, "--seed", 2).exit_code == 0
    src, got = read_shape(str(sphere_file)), read_shape(str(out))
    D = got.vertices - src.vertices
    N = vertex_normals(src.vertices, src.faces)
    assert np.linalg.norm(np.cross(D, N), axis=1).max() < 1e-12
    assert 0.009 < np.sqrt(np.mean(np.sum(D**2, axis=1))) < 0.011  # 642 draws of N(0, 0.01)


@pytest.mark.parametrize("args,needle", [
    (("--sigma", "-1"), "sigma"),
    (("--fraction", "0"), "fraction"),
    (("--fraction", "1.5"), "fraction"),
    (("--distribution", "poisson"), "distribution"),
    (("--direction", "up"), "direction"),
    (("--seed", "abc"), "seed"),
])
def test_bad_parameters_are_usage_errors(sphere_file, tmp_path, args, needle):
    out = tmp_path / "bad.ply"
    r = CliRunner().invoke(cli, ["noise", str(sphere_file), str(out), *args])
    assert r.exit_code == 2 and needle in r.output and not out.exists()


def test_points_need_random_direction(tmp_path):
    src = tmp_path / "points.ply"
    src.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                   "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    out = tmp_path / "out.ply"
    r = CliRunner().invoke(cli, ["noise", str(src), str(out), "-q"])
    assert r.exit_code == 2 and "--direction random" in r.output and not out.exists()
    r = run("noise", src, out, "--direction", "random", "--seed", 1, "--sigma", 0.1)
    assert r.exit_code == 0, r.output
    got = read_shape(str(out)).vertices
    P = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert got.shape == (3, 3) and np.isfinite(got).all()
    # sigma in mean nearest-neighbour distances (1 here): every point moves, by 0.1 RMS in law
    d = np.linalg.norm(got - P, axis=1)
    assert (d > 0).all() and d.max() < 0.6


def test_pipe_through_stdout_and_stdin(sphere_file, tmp_path):
    exe = _exe()
    p1 = subprocess.run([*exe, "noise", str(sphere_file), "-", "-f", "ply", "--seed", "1"],
                        capture_output=True)
    assert p1.returncode == 0, p1.stderr
    to_file = tmp_path / "direct.ply"
    assert run("noise", sphere_file, to_file, "--seed", 1).exit_code == 0
    assert p1.stdout == to_file.read_bytes()  # stdout carries exactly the file's bytes
    # and back in through stdin: zero noise leaves the vertices bit for bit
    out = tmp_path / "piped.ply"
    p2 = subprocess.run([*exe, "noise", "-", str(out), "-f", "ply", "--sigma", "0"], input=p1.stdout,
                        capture_output=True)
    assert p2.returncode == 0, p2.stderr
    assert np.array_equal(read_shape(str(out)).vertices, read_shape(str(to_file)).vertices)


def test_stdin_without_format_is_a_usage_error(sphere_file):
    p = subprocess.run([*_exe(), "noise", "-", "x.ply"], input=sphere_file.read_bytes(), capture_output=True)
    assert p.returncode == 2 and b"Traceback" not in p.stderr


def test_folder_batch_and_jobs_same_bytes(sphere_file, tmp_path):
    src = tmp_path / "in"
    (src / "sub").mkdir(parents=True)
    shutil.copy(sphere_file, src / "a.ply")
    shutil.copy(sphere_file, src / "sub" / "b.ply")
    (src / "broken.ply").write_bytes(os.urandom(200))
    outs = {}
    for jobs in (1, 2):
        dest = tmp_path / f"out{jobs}"
        r = CliRunner().invoke(cli, ["noise", str(src), str(dest), "--seed", "5", "--jobs", str(jobs), "-q"])
        assert r.exit_code == 1  # the broken file fails, the others are written
        outs[jobs] = {p: (dest / p).read_bytes() for p in ("a.ply", "sub/b.ply")}
    assert outs[1] == outs[2]
    assert outs[1]["a.ply"] != outs[1]["sub/b.ply"]  # a seed of its own for every file (from its path)


def test_help_has_a_worked_example():
    r = run("noise", "--help")
    assert r.exit_code == 0 and "Examples:" in r.output and "smoothcli noise sphere.ply" in r.output
