"""Every file the tool writes goes through one guard (smoothcli.cli.guard): a --report, --plot or --heatmap
is never a source nor another output of the run (through '..', symlinks and hard links), exit 2 before any
work; a report that cannot be written is one line before any smoothing; stdout that is full or closed is
one line and exit 1; --glob that is not a pattern and a negative --seed are usage errors."""
import os
import subprocess
import sys

import pytest
from click.testing import CliRunner
from conftest import icosphere, noisy

from smoothcli.cli.guard import Identities, clash, unwritable
from smoothcli.cli.main import cli
from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape

EXE = os.path.join(os.path.dirname(sys.executable), "smoothcli")


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture()
def src(tmp_path):
    V, F = icosphere(2)
    path = tmp_path / "in.ply"
    write_shape(Shape(noisy(V, F, seed=2), F), str(path))
    return path


def _aliases(path, tmp_path):
    """The same file named four ways: itself, through '..', a symlink, a hard link."""
    (tmp_path / "sub").mkdir(exist_ok=True)
    os.symlink(path, tmp_path / "sym.ply")
    os.link(path, tmp_path / "hard.ply")
    return [path, tmp_path / "sub" / ".." / path.name, tmp_path / "sym.ply", tmp_path / "hard.ply"]


def test_report_naming_the_source_any_way_is_refused_and_the_source_kept(src, tmp_path):
    before = src.read_bytes()
    for alias in _aliases(src, tmp_path):
        r = run("taubin", src, tmp_path / "out.ply", "--report", alias)
        assert r.exit_code == 2 and "refusing to overwrite an input" in r.stderr, (alias, r.stderr)
        assert src.read_bytes() == before and not (tmp_path / "out.ply").exists()


def test_report_naming_the_output_is_refused_before_any_work(src, tmp_path):
    out = tmp_path / "out.ply"
    r = run("taubin", src, out, "--report", tmp_path / "sub2" / ".." / "out.ply")
    assert r.exit_code == 2 and "also an output of this run" in r.stderr and not out.exists()


def test_report_that_cannot_be_written_is_one_line_before_smoothing(src, tmp_path):
    (tmp_path / "afile").write_text("x")
    r = run("taubin", src, tmp_path / "out.ply", "--report", tmp_path / "afile" / "rep.json")
    assert r.exit_code == 1 and r.stderr.strip().endswith("parent is not a directory")
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "out.ply").exists()
    r = run("taubin", src, tmp_path / "out.ply", "--report", tmp_path)
    assert r.exit_code == 1 and "is a directory" in r.stderr and not (tmp_path / "out.ply").exists()


def test_plot_naming_the_spectrum_mesh_through_a_hard_link_is_refused(src, tmp_path):
    pytest.importorskip("matplotlib", reason="--plot needs the plot extra")
    before = src.read_bytes()
    os.link(src, tmp_path / "hard.png")
    r = run("design", "--spectrum", src, "--plot", tmp_path / "hard.png")
    assert r.exit_code == 2 and src.read_bytes() == before


def test_heatmap_on_an_input_through_a_symlink_is_refused(src, tmp_path):
    os.symlink(src, tmp_path / "sym.ply")
    r = run("metrics", src, src, "--heatmap", tmp_path / "sym.ply")
    assert r.exit_code == 2 and "input" in r.stderr


def test_guard_functions():
    assert unwritable("/dev/null/x.json") == "parent is not a directory"
    assert clash("a.ply", [], []) is None
    ids = Identities(["/nonexistent/x.ply"])
    assert ids.find("/nonexistent/y/../x.ply") == "/nonexistent/x.ply"


def test_glob_that_is_no_pattern_and_negative_seed_are_usage_errors(src, tmp_path):
    folder = tmp_path / "scans"
    folder.mkdir()
    (folder / "a.ply").write_bytes(src.read_bytes())
    r = run("taubin", folder, tmp_path / "o", "--glob", "[z-a]*")
    assert r.exit_code == 2 and "--glob: not a valid pattern" in r.stderr
    r = run("noise", src, tmp_path / "n.ply", "--seed", -1)
    assert r.exit_code == 2 and not (tmp_path / "n.ply").exists()


@pytest.mark.parametrize("cmd", [("info", "{src}", "--json"), ("info", "{src}"), ("design", "--json"),
                                 ("metrics", "{src}", "{src}", "--csv")])
def test_a_full_stdout_is_one_line_and_exit_1(src, cmd):
    args = [c.format(src=src) for c in cmd]
    with open("/dev/full", "w") as full:
        p = subprocess.run([EXE, *args], stdout=full, stderr=subprocess.PIPE, timeout=120)
    err = p.stderr.decode()
    assert p.returncode == 1 and "Traceback" not in err and err.strip() == "<stdout>: No space left on device"


def test_taubin_to_a_closed_stdout_is_one_line_and_exit_1(src):
    p = subprocess.run(f"'{EXE}' taubin '{src}' - -f ply >&-", shell=True, stderr=subprocess.PIPE, timeout=120)
    err = p.stderr.decode()
    assert p.returncode == 1 and "Traceback" not in err and "AttributeError" not in err
    assert "standard output is closed" in err


def test_info_at_1e300_keeps_every_vertex_gives_no_warning_and_scales_its_measures(tmp_path):
    import numpy as np
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2)
    with np.errstate(all="ignore"):  # trimesh's own normals of the file overflow: not what is tested
        trimesh.Trimesh(m.vertices * 1e300, m.faces, process=False).export(tmp_path / "big.stl",
                                                                          file_type="stl_ascii")
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(tmp_path / "one.stl", file_type="stl_ascii")
    p = subprocess.run([EXE, "info", tmp_path / "big.stl", tmp_path / "one.stl", "--json"],
                       capture_output=True, timeout=120)
    assert p.returncode == 0 and b"Warning" not in p.stderr, p.stderr[-300:]
    big, one = __import__("json").loads(p.stdout)
    assert big["vertices"] == one["vertices"] == 162 and big["degenerate_faces"] == one["degenerate_faces"] == 0
    # lengths scale by the factor (a power of two is exact; 1e300 rounds each coordinate once); the
    # area (1e600) and volume (1e900) are beyond the floats: null, never a wrong number
    assert np.isclose(big["mean_edge_length"], one["mean_edge_length"] * 1e300, rtol=1e-12)
    assert big["area"] is None and big["volume"] is None


def test_fuzzed_command_line_values_are_usage_errors_never_tracebacks(src, tmp_path):
    from hypothesis import given, settings
    from hypothesis import strategies as st

    bad_int = st.one_of(st.integers(min_value=2**63, max_value=10**40), st.integers(max_value=-1))
    bad_float = st.sampled_from(["nan", "-1", "-inf", "NaN", "-0.5"])

    @settings(max_examples=12, deadline=None, database=None)
    @given(n=bad_int, pin=bad_int, gate=bad_float, pinfile=st.binary(min_size=1, max_size=40))
    def check(n, pin, gate, pinfile):
        for args in (("taubin", src, tmp_path / "o.ply", "-n", n), ("taubin", src, tmp_path / "o.ply", "--pin", pin),
                     ("metrics", src, src, "--max-volume-change", gate)):
            r = CliRunner().invoke(cli, [str(a) for a in args])
            assert r.exit_code == 2 and isinstance(r.exception, SystemExit), (args, r.output)
        (tmp_path / "pins").write_bytes(b"\xff" + pinfile)  # never UTF-8
        r = CliRunner().invoke(cli, ["taubin", str(src), str(tmp_path / "o.ply"), "--pin", f"@{tmp_path / 'pins'}"])
        assert r.exit_code == 2 and not (tmp_path / "o.ply").exists()

    check()


DEEP = "a/" * 2100  # 4,200 bytes: past PATH_MAX, and os.makedirs would recurse 2,100 times


@pytest.mark.parametrize("cmd", [
    ("taubin", "in.ply", DEEP + "out.ply"),
    ("taubin", "src", DEEP + "outdir"),  # a batch's output folder
    ("taubin", "in.ply", "out.ply", "--report", DEEP + "r.json"),
    ("noise", "in.ply", DEEP + "n.ply"),
    ("convert", "in.ply", DEEP + "c.obj"),
    ("design", "--plot", DEEP + "p.png"),
    ("metrics", "in.ply", "in.ply", "--heatmap", DEEP + "h.ply"),
    ("metrics", "in.ply", "in.ply", "src/b.ply", "--heatmap", DEEP + "maps"),
    ("render", "in.ply", "-o", DEEP + "r.png"),
    ("demo", "-q", "--output", DEEP + "demo"),
], ids=lambda c: " ".join(c[:1] + tuple(a for a in c[1:] if DEEP not in a)))
def test_a_2100_level_output_path_is_one_line_and_exit_1_for_every_output(src, tmp_path, monkeypatch, cmd):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "b.ply").write_bytes(src.read_bytes())
    monkeypatch.setitem(sys.modules, "pyvista", None)  # render refuses the path before it needs PyVista
    r = CliRunner().invoke(cli, list(cmd))
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    lines = [ln for ln in r.stderr.strip().splitlines() if not ln.startswith("smoothcli taubin: 0 written")]
    assert r.exit_code == 1 and lines, r.stderr
    for line in lines:  # one line per output, naming it and the problem
        assert line.startswith(DEEP) and "the path is too long (" in line, line
    assert "Traceback" not in r.output and "RecursionError" not in r.output
    assert not (tmp_path / "a").exists() and not (tmp_path / "out.ply").exists()  # nothing made, no work written
