"""smoothcli denoise through click's CliRunner: the command generated from the family's spec.

The contract: a bad value is exit 2 naming the option and its valid range (or the methods that take it)
with nothing written, a curve is exit 1 in one line, the output keeps the faces and equals the library's
bytes, ``--boundary fixed`` keeps the rim, ``smoothcli filters`` lists the family, and ``tune --filter
denoise`` emits a command that reproduces its error.
"""
import json
import shlex

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from smoothcli import denoise
from smoothcli.cli.main import cli
from smoothcli.io import read_shape, write_shape
from smoothcli.mesh.shape import Shape


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture()
def cube(tmp_path):
    """A noisy subdivided cube (384 faces) as a float64 PLY, its clean vertices and faces."""
    box = trimesh.creation.box().subdivide().subdivide()
    V = box.vertices + np.random.default_rng(3).normal(0, 0.01, box.vertices.shape)
    path = tmp_path / "cube.ply"
    write_shape(Shape(V, box.faces), str(path))
    return path, box.vertices, box.faces


@pytest.mark.parametrize("args, message", [
    (["--sigma-r", "0"], "sigma-r must be in (0, 10]"),
    (["--radius", "11"], "radius must be in (0, 10]"),
    (["--method", "sun", "--radius", "1"], "radius applies to method guided only, not sun"),
    (["--method", "guided", "--threshold", "0.4"], "threshold applies to method sun only"),
    (["--normal-iterations", "0"], "normal-iterations must be an integer in [1, 500]"),
    (["--method", "median"], "'median' is not one of"),
])
def test_bad_values_are_usage_errors_and_nothing_is_written(cube, tmp_path, args, message):
    path, _, _ = cube
    out = tmp_path / "out.ply"
    r = run("denoise", path, out, *args)
    assert r.exit_code == 2 and message in r.output and not out.exists()


def test_a_curve_is_one_line_and_exit_1(tmp_path):
    src, out = tmp_path / "curve.obj", tmp_path / "out.obj"
    src.write_text("v 0 0 0\nv 1 0 0\nv 2 1 0\nl 1 2 3\n")
    r = run("denoise", src, out, "-q")
    assert r.exit_code == 1 and "has no faces" in r.output and "Traceback" not in r.output
    assert not out.exists()


def test_output_keeps_the_faces_and_equals_the_library(cube, tmp_path):
    path, _, F = cube
    out = tmp_path / "out.ply"
    r = run("denoise", path, out, "-q", "--method", "bilateral")
    assert r.exit_code == 0, r.output
    got = read_shape(str(out))
    assert np.array_equal(got.faces, F)
    want = denoise(read_shape(str(path)).vertices, F, "bilateral")
    assert got.vertices.tobytes() == want.tobytes()


def test_fixed_boundary_keeps_the_rim_of_an_open_sheet(tmp_path):
    g = trimesh.creation.box().subdivide().subdivide()
    keep = g.vertices[:, 2] < 0.49  # the box without its top: an open surface with a rim
    faces = g.faces[keep[g.faces].all(axis=1)]
    V = g.vertices + np.random.default_rng(0).normal(0, 0.01, g.vertices.shape)
    src, out = tmp_path / "open.ply", tmp_path / "out.ply"
    write_shape(Shape(V, faces), str(src))
    assert run("denoise", src, out, "-q", "--boundary", "fixed").exit_code == 0
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    rim = np.unique(uniq[counts == 1])
    X = read_shape(str(out)).vertices
    assert len(rim) > 0 and np.array_equal(X[rim], V[rim]) and not np.array_equal(X, V)


def test_filters_lists_the_family_with_its_methods():
    r = run("filters", "--json")
    entry = next(f for f in json.loads(r.output) if f["name"] == "denoise")
    method = next(p for p in entry["parameters"] if p["name"] == "method")
    assert method["choices"] == ["guided", "bilateral", "sun"] and not entry["linear"] and entry["tunable"]


def test_tune_filter_denoise_emits_a_command_that_reproduces_its_error(cube, tmp_path):
    path, V, F = cube
    clean = tmp_path / "clean.ply"
    write_shape(Shape(V, F), str(clean))
    r = run("tune", clean, path, "--filter", "denoise", "--metric", "normal-error", "--budget", "6", "--json")
    assert r.exit_code == 0, r.output
    j = json.loads(r.output)
    assert j["params"]["filter"] == "denoise" and j["params"]["method"] in ("guided", "bilateral", "sun")
    assert j["error"] <= j["default_error"]
    args = shlex.split(j["command"])
    out = tmp_path / "tuned.ply"
    args[args.index(str(path)) + 1] = str(out)
    assert run(*args[1:], "-q").exit_code == 0
    from smoothcli.analysis.metrics import normal_error_deg

    assert normal_error_deg(V, F, read_shape(str(out)).vertices) == pytest.approx(j["error"], rel=1e-12)
