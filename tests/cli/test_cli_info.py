"""smoothcli info: the JSON keys and figures, the table, bad files among good ones, stdin, folders."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from smoothcli.cli.main import cli
from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape
from smoothcli.samples import for_writing, hemisphere

KEYS = ("path", "kind", "dimension", "vertices", "faces", "edges", "components", "boundary_loops",
        "boundary_edges", "watertight", "non_manifold_edges", "degenerate_faces", "unreferenced_vertices",
        "volume", "area", "length", "bounding_box", "mean_edge_length", "curves", "closed_curves")


@pytest.fixture()
def files(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=3)
    sphere = tmp_path / "sphere.ply"
    write_shape(for_writing(Shape(np.asarray(m.vertices), np.asarray(m.faces)), "ply"), str(sphere))
    V, F = hemisphere(3)
    hemi = tmp_path / "hemi.ply"
    write_shape(for_writing(Shape(V, F), "ply"), str(hemi))
    curve = tmp_path / "zigzag.obj"
    curve.write_text("v 0 0 0\nv 3 4 0\nv 6 0 0\nl 1 2 3\n")
    return {"sphere": sphere, "hemi": hemi, "curve": curve, "volume": m.volume, "n": len(m.vertices)}


def test_json_keys_and_figures(files):
    r = CliRunner().invoke(cli, ["info", str(files["sphere"]), "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert isinstance(data, list) and len(data) == 1  # always a list, even for one file
    d = data[0]
    assert all(k in d for k in KEYS), [k for k in KEYS if k not in d]
    assert d["path"] == str(files["sphere"])
    assert d["vertices"] == files["n"] == 642 and d["faces"] == 1280 and d["edges"] == 1920
    assert d["watertight"] is True and d["boundary_loops"] == 0 and d["components"] == 1
    assert d["volume"] == pytest.approx(files["volume"], rel=1e-12)


def test_several_files_in_order_with_nulls(files):
    r = CliRunner().invoke(cli, ["info", str(files["hemi"]), str(files["curve"]), "--json"])
    assert r.exit_code == 0, r.output
    hemi, curve = json.loads(r.output)
    assert hemi["boundary_loops"] == 1 and hemi["volume"] is None and hemi["watertight"] is False
    assert curve["kind"] == "curve" and curve["length"] == 10.0 and curve["area"] is None
    assert curve["mean_edge_length"] == 5.0


def test_bad_file_is_one_line_and_the_others_are_reported(files, tmp_path):
    broken = tmp_path / "broken.ply"
    broken.write_bytes(os.urandom(300))
    missing = tmp_path / "missing.obj"
    r = CliRunner().invoke(cli, ["info", str(files["sphere"]), str(broken), str(missing), str(files["curve"]),
                                 "--json"])
    assert r.exit_code == 1
    data = json.loads(r.stdout)
    assert [d["path"] for d in data] == [str(files["sphere"]), str(files["curve"])]
    err = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(err) == 2 and "broken.ply" in err[0] and "missing.obj" in err[1]
    assert "Traceback" not in r.stderr


def test_table_for_people(files):
    r = CliRunner().invoke(cli, ["info", str(files["sphere"])])
    assert r.exit_code == 0, r.output
    out = r.output
    assert "watertight" in out and "yes" in out and "642" in out and "1280" in out
    assert f"{files['volume']:.6g}" in out


def test_directory_and_stdin(files, tmp_path):
    folder = tmp_path / "dir"
    (folder / "sub").mkdir(parents=True)
    shutil.copy(files["sphere"], folder / "sub" / "s.ply")
    shutil.copy(files["curve"], folder / "c.obj")
    (folder / "notes.md").write_text("not a shape")
    r = CliRunner().invoke(cli, ["info", str(folder), "--json"])
    assert r.exit_code == 0, r.output
    assert [os.path.basename(d["path"]) for d in json.loads(r.output)] == ["c.obj", "s.ply"]
    p = subprocess.run([sys.executable, "-m", "smoothcli", "info", "-", "-f", "ply", "--json"],
                       input=files["sphere"].read_bytes(), capture_output=True)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)[0]
    assert d["path"] == "<stdin>" and d["vertices"] == 642
    p = subprocess.run([sys.executable, "-m", "smoothcli", "info", "-"], input=b"", capture_output=True)
    assert p.returncode == 2 and b"--format" in p.stderr and b"Traceback" not in p.stderr


def test_help_has_a_worked_example():
    r = CliRunner().invoke(cli, ["info", "--help"])
    assert r.exit_code == 0 and "Examples:" in r.output and "smoothcli info bunny.ply" in r.output


def test_help_lists_each_option_in_one_section():
    from conftest import assert_each_option_in_one_section

    from smoothcli.cli.commands.info import info

    assert_each_option_in_one_section(info, "info", ["Input", "Output"])
