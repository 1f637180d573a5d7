"""smoothcli design: the JSON figures, the table, warnings and exit codes, --plot and --spectrum."""
import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import icosphere

from smoothcli.analysis.design import design, design_filter, operator_spectrum
from smoothcli.cli.main import cli
from smoothcli.filters import filter_response
from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape


def run(*args):
    return CliRunner().invoke(cli, ["design", *map(str, args)])


def test_json_figures_equal_the_transfer_function():
    r = run("--pass-band", 0.1, "--lambda", 0.5, "-n", 10, "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    mu = 1 / (0.1 - 1 / 0.5)
    assert d["mu"] == mu
    for key in ("lambda", "mu", "pass_band", "iterations", "peak_gain", "peak_k", "gain_at_1", "gain_at_2",
                "k_half", "k_tenth", "stable"):
        assert key in d
    assert d["gain_at_1"] == filter_response(0.5, mu, 10, 1.0)
    assert d["gain_at_2"] == filter_response(0.5, mu, 10, 2.0)
    dense = np.abs(filter_response(0.5, mu, 10, np.linspace(0, 2, 20001)))
    assert d["peak_gain"] == pytest.approx(dense.max(), abs=1e-9)
    assert filter_response(0.5, mu, 10, d["k_half"]) == pytest.approx(0.5, abs=1e-12)
    assert d == json.loads(json.dumps(design(0.5, pass_band=0.1, iterations=10)))
    assert r.stderr == ""  # a stable pair within --max-gain: no warning


def test_table_shows_mu_and_figures():
    r = run("--lambda", 0.5, "--mu", -0.53, "-n", 10)
    assert r.exit_code == 0, r.output
    d = design(0.5, mu=-0.53, iterations=10)
    for value in (d["pass_band"], d["peak_gain"], d["gain_at_1"], d["k_half"], d["k_tenth"]):
        assert f"{value:.6g}" in r.stdout
    assert "stable" in r.stdout


def test_unstable_pair_is_described_with_a_warning():
    r = run("--lambda", 0.9, "--mu", -0.95, "-n", 10)
    assert r.exit_code == 0
    assert "warning: unstable" in r.stderr and "smoothing commands refuse" in r.stderr
    assert "4517.31" in r.stdout  # the figures are printed: 2.32^10 at k = 2
    j = run("--lambda", 0.9, "--mu", -0.95, "--json")
    assert j.exit_code == 0 and json.loads(j.stdout)["stable"] is False and json.loads(j.stdout)["valid"] is False


def test_a_pass_band_of_zero_is_designed_for_every_lambda():
    for lam in np.random.default_rng(0).uniform(0.01, 0.99, 40):
        j = run("--lambda", repr(float(lam)), "--pass-band", 0, "--json")
        assert j.exit_code == 0 and json.loads(j.stdout)["mu"] == -float(lam)


def test_amplification_is_a_warning_only():
    r = run("--lambda", 0.6307, "--mu", -0.6732, "-n", 10)
    assert r.exit_code == 0
    assert "amplifies" in r.stderr and "unstable" not in r.stderr
    assert run("--lambda", 0.6307, "--mu", -0.6732, "--max-gain", 1.02).stderr == ""


@pytest.mark.parametrize("args", [
    ["--lambda", "-1"], ["--lambda", "0"], ["--mu", "-0.6", "--pass-band", "0.1"], ["--pass-band", "2.5"],
    ["-n", "0"], ["--max-gain", "0"],
])
def test_bad_parameters_are_usage_errors(args):
    r = run(*args)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output


def test_plot_writes_a_png(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "response.png"
    r = run("--pass-band", 0.1, "--plot", out)
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert r.stderr == f"wrote {out}\n"


@pytest.mark.parametrize("ext,head", [(".svg", b"<?xml"), (".pdf", b"%PDF"), (".png", b"\x89PNG")])
def test_plot_format_is_the_extension(tmp_path, ext, head):
    pytest.importorskip("matplotlib")
    out = tmp_path / f"sinc{ext}"
    r = run("--filter", "sinc", "-n", 30, "--plot", out)
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[: len(head)] == head


def _mesh(tmp_path):
    V, F = icosphere(1)
    mesh = tmp_path / "m.ply"
    write_shape(Shape(V, F), str(mesh))
    return mesh, mesh.read_bytes()


def test_plot_never_overwrites_the_spectrum_mesh(tmp_path):
    mesh, before = _mesh(tmp_path)
    (tmp_path / "sub").mkdir()
    link = tmp_path / "link.png"
    link.symlink_to(mesh)
    hard = tmp_path / "hard.png"
    hard.hardlink_to(mesh)
    for plot in (mesh, tmp_path / "sub" / ".." / "m.ply", link, hard):
        r = run("--spectrum", mesh, "--plot", plot)
        assert r.exit_code == 2 and "Traceback" not in r.output, (plot, r.output)
        assert mesh.read_bytes() == before
    r = run("--spectrum", mesh, "--plot", hard)
    assert "refusing to overwrite an input" in r.stderr and r.stdout == ""  # refused before any work


def test_plot_with_a_non_image_extension_is_refused_before_any_work(tmp_path):
    for name in ("plot.ply", "plot", "plot.json"):
        r = run("--plot", tmp_path / name, "--json")
        assert r.exit_code == 2 and r.stdout == ""
        assert "one of .png, .svg, .pdf" in r.stderr
        assert not (tmp_path / name).exists()


def test_unwritable_plot_destinations_fail_before_any_work(tmp_path):
    r = run("--plot", tmp_path / "missing" / "f.png", "--json")
    assert r.exit_code == 1 and r.stdout == "" and r.stderr.strip().count("\n") == 0
    assert "f.png: cannot write: its folder does not exist" in r.stderr
    (tmp_path / "d.png").mkdir()
    r = run("--plot", tmp_path / "d.png")
    assert r.exit_code == 1 and "is a directory" in r.stderr


def test_plot_write_failure_keeps_the_previous_file(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    out = tmp_path / "f.png"
    out.write_bytes(b"old")

    def full(self, f, **kw):
        f.write(b"partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full)
    r = run("--plot", out)
    assert r.exit_code == 1 and r.stderr.strip().endswith(f"{out}: No space left on device")
    assert out.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]


@pytest.mark.parametrize("name,args", [("sinc", ["-n", "20", "--pass-band", "0.05", "--window", "hamming"]),
                                       ("hc", ["-n", "12", "--alpha", "0.2", "--beta", "0.6"])])
def test_json_of_the_other_filters(name, args):
    r = run("--filter", name, *args, "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    for key in ("peak_gain", "peak_k", "gain_at_1", "gain_at_2", "k_half", "k_tenth", "stable", "valid",
                "amplifies", "warnings", "lambda", "mu", "pass_band", "iterations"):
        assert key in d
    lib = {"-n": "iterations", "--pass-band": "pass_band", "--window": "window", "--alpha": "alpha", "--beta": "beta"}
    params = {lib[a]: (v if a == "--window" else (int(v) if a == "-n" else float(v)))
              for a, v in zip(args[::2], args[1::2], strict=True)}
    assert d == json.loads(json.dumps(design_filter(name, **params)))
    table = run("--filter", name, *args)
    assert table.exit_code == 0 and f"{d['gain_at_1']:.6g}" in table.stdout


@pytest.mark.parametrize("args,message", [
    (["--filter", "sinc", "--pass-band", "3"], "pass-band must be in [0, 2], got 3.0"),
    (["--filter", "hc", "--beta", "1.5"], "beta must be in [0, 1], got 1.5"),
    (["--filter", "hc", "--alpha", "nan"], "alpha must be in [0, 1], got nan"),
    (["--filter", "sinc", "-n", "0"], "iterations must be an integer"),
    (["--filter", "hc", "--lambda", "0.5"], "--filter hc has no --lambda"),
    (["--filter", "sinc", "--mu", "-0.5"], "--filter sinc has no --mu"),
])
def test_bad_parameters_of_the_other_filters(args, message):
    r = run(*args)
    assert r.exit_code == 2 and message in r.stderr and "Traceback" not in r.output


def test_unstable_hc_is_described_with_a_warning():
    r = run("--filter", "hc", "--beta", "0.3")
    assert r.exit_code == 0 and "warning: unstable" in r.stderr


def test_plot_without_matplotlib(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes `import matplotlib` raise ImportError
    out = tmp_path / "response.png"
    r = run("--plot", out)
    assert r.exit_code == 1
    assert r.stderr.strip().count("\n") == 0 and "pip install 'smoothcli[plot]'" in r.stderr
    assert not out.exists()


def test_spectrum_in_json(tmp_path):
    V, F = icosphere(2)
    mesh = tmp_path / "sphere.ply"
    write_shape(Shape(V, F), str(mesh))
    r = run("--pass-band", 0.1, "--spectrum", mesh, "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)["spectrum"]
    exact = operator_spectrum(V, F)
    assert s["method"] == "dense" and s["count"] == len(V)
    assert s["max"] == exact["max"] and abs(s["min"]) < 1e-12
    mu = 1 / (0.1 - 2)
    assert s["kept_fraction"] == np.mean(np.abs(filter_response(0.5, mu, 10, exact["values"])) >= 0.5)
    table = run("--pass-band", 0.1, "--spectrum", mesh)
    assert table.exit_code == 0 and f"{len(V)} eigenvalues" in table.stdout


def test_spectrum_of_a_missing_file(tmp_path):
    r = run("--spectrum", tmp_path / "nope.ply")
    assert r.exit_code == 1
    assert "nope.ply" in r.stderr and r.stderr.strip().count("\n") == 0


def test_help_does_not_import_numpy():
    code = ("import sys; from smoothcli.cli.commands import design, tune; "
            "assert 'numpy' not in sys.modules and 'scipy' not in sys.modules, sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_help_lists_each_option_in_one_section():
    from conftest import assert_each_option_in_one_section

    from smoothcli.cli.commands.design import design

    assert_each_option_in_one_section(design, "design", ["Filter", "Filter parameters", "Spectrum of a mesh", "Output"])
