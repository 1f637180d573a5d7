"""examples/Makefile (the README's) run by make on generated meshes: it builds, a second run has nothing
to do, and an output that breaks the metrics gate is deleted so that the next make retries it."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import icosphere, noisy

from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape

MAKEFILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "Makefile")
EXE = os.path.join(os.path.dirname(sys.executable), "smoothcli")

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")


def make(cwd, *args):
    return subprocess.run(["make", "-f", MAKEFILE, f"SMOOTHCLI={EXE}", *args], cwd=cwd, capture_output=True,
                          text=True)


def test_the_example_makefile_builds_skips_and_retries_a_broken_gate(tmp_path):
    V, F = icosphere(3)
    for rel, seed in (("a.ply", 1), ("sub/b.obj", 2)):
        os.makedirs(tmp_path / "scans" / os.path.dirname(rel), exist_ok=True)
        write_shape(Shape(noisy(V, F, seed=seed), np.asarray(F)), str(tmp_path / "scans" / rel))
    r = make(tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "smoothed" / "a.ply").is_file() and (tmp_path / "smoothed" / "sub" / "b.obj").is_file()
    assert r.stdout.count("metrics") == 2 and "volume_ratio" not in r.stdout  # -q: no tables in the log
    r = make(tmp_path)
    assert r.returncode == 0 and "Nothing to be done" in r.stdout
    # a gate no output can keep: make fails and deletes the broken output...
    os.utime(tmp_path / "scans" / "a.ply")
    os.utime(tmp_path / "scans" / "a.ply", (os.stat(tmp_path / "smoothed" / "a.ply").st_mtime + 5,) * 2)
    r = make(tmp_path, "MAX_VOLUME_CHANGE=0")
    assert r.returncode != 0 and "Deleting file" in r.stderr and not (tmp_path / "smoothed" / "a.ply").exists()
    # ...so the next make retries it (and, with a gate it keeps, builds it)
    r = make(tmp_path)
    assert r.returncode == 0 and (tmp_path / "smoothed" / "a.ply").is_file() and "taubin" in r.stdout
