"""smoothcli tune: JSON keys, the emitted command reproducing the error through real files and a real
subprocess, --output, no clean shape (GCV), edges and hints, the cheapest setting, determinism, the
error exits and Ctrl-C."""
import json
import os
import shlex
import signal
import subprocess
import sys
import time

import click
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import noisy, torus

from smoothcli.cli import main as cli_main
from smoothcli.cli.main import cli
from smoothcli.io import read_shape, write_shape
from smoothcli.mesh.shape import Shape

EXE = os.path.join(os.path.dirname(sys.executable), "smoothcli")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune")
    V, F = torus(24, 10)
    N = noisy(V, F, sigma_rel=0.3, seed=7)
    clean, noisy_path = d / "clean.ply", d / "noisy.ply"
    write_shape(Shape(V, F), str(clean))  # binary little-endian PLY, float64 coordinates
    write_shape(Shape(N, F), str(noisy_path))
    return {"dir": d, "clean": str(clean), "noisy": str(noisy_path), "V": V, "N": N, "F": F}


def rms(A, B):
    """smoothcli.analysis.metrics' rms_displacement (what tune reports), checked against the formula."""
    from smoothcli.analysis.metrics import displacements

    r = displacements(B, A)["rms_displacement"]
    assert r == pytest.approx(float(np.sqrt(((A - B) ** 2).sum(1).mean())), rel=1e-13)
    return r


def invoke(*args):
    return CliRunner().invoke(cli, ["tune", *map(str, args)])


def need_exe():
    if not os.path.exists(EXE):
        pytest.skip(f"{EXE} not installed (pip install -e .)")


def run_command(command, noisy_path, out):
    """Run an emitted command with its destination replaced (as the README's users and the Makefile do)."""
    args = shlex.split(command)
    k = args.index(noisy_path)
    args[0], args[k + 1] = EXE, out
    return subprocess.run(args, capture_output=True, text=True)


def test_emitted_command_reproduces_the_error(pair, tmp_path):
    need_exe()
    p = subprocess.run([EXE, "tune", pair["clean"], pair["noisy"], "--json", "--budget", "12",
                        "--max-iterations", "60"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    j = json.loads(p.stdout)
    assert {"params", "error", "volume_change", "command", "runner_ups", "default_error", "at_edge", "edges",
            "ranges", "widened", "least_error", "cost", "tolerance", "filters"} <= set(j)
    args = shlex.split(j["command"])
    k = args.index(pair["noisy"])
    assert args[:2] == ["smoothcli", j["params"]["filter"]] and args[k + 1] == pair["noisy"][:-4] + ".tuned.ply"
    from smoothcli.filters import specs

    smoothers = [s.name for s in specs() if s.is_smoother({})]
    assert {"laplacian", "taubin", "cotangent", "hc", "sinc"} <= set(smoothers)
    assert [f["filter"] for f in j["filters"]] == smoothers  # --filter auto: every linear smoother, in order
    out = str(tmp_path / "tuned.ply")
    q = run_command(j["command"], pair["noisy"], out)
    assert q.returncode == 0, q.stderr
    assert rms(read_shape(out).vertices, pair["V"]) == j["error"]  # exactly: the same doubles
    assert j["error"] <= j["default_error"] and j["at_edge"] in (True, False)


def test_without_a_clean_shape(pair, tmp_path):
    need_exe()
    p = subprocess.run([EXE, "tune", pair["noisy"], "--json", "--budget", "12", "--max-iterations", "60"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    j = json.loads(p.stdout)
    assert j["metric"] == "estimated-rms" and j["noise_estimate"] > 0 and j["gcv"] > 0
    # uniform weights only: cotangent weights depend on the noisy positions, so GCV cannot judge them
    assert {f["filter"] for f in j["filters"]} == {"laplacian", "taubin", "hc", "sinc"}
    out = str(tmp_path / "blind.ply")
    assert run_command(j["command"], pair["noisy"], out).returncode == 0
    got = rms(read_shape(out).vertices, pair["V"])
    assert got < 0.6 * rms(pair["N"], pair["V"])  # it smooths, without having seen the clean shape
    r = invoke(pair["noisy"], "--budget", 6, "--max-iterations", 40)
    assert r.exit_code == 0 and "estimated rms error" in r.stdout and "noise estimate" in r.stdout


def test_output_writes_the_best_result(pair, tmp_path):
    out = tmp_path / "best.ply"
    r = invoke(pair["clean"], pair["noisy"], "--json", "--budget", 6, "--max-iterations", 40, "--output", out)
    assert r.exit_code == 0, r.output
    j = json.loads(r.stdout)
    assert rms(read_shape(str(out)).vertices, pair["V"]) == j["error"]
    assert shlex.split(j["command"])[3] == str(out)


def test_table_and_emit_command(pair):
    r = invoke(pair["clean"], pair["noisy"], "--budget", 6, "--max-iterations", 40, "--filter", "taubin")
    assert r.exit_code == 0, r.output
    assert "best taubin parameters" in r.stdout and "runner-ups" in r.stdout and "cost (passes)" in r.stdout
    assert "command: smoothcli taubin" in r.stdout
    e = invoke(pair["clean"], pair["noisy"], "--budget", 6, "--max-iterations", 40, "--emit-command",
               "--filter", "taubin")
    assert e.exit_code == 0
    lines = e.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"smoothcli taubin {pair['noisy']} ")
    assert "best taubin parameters" in e.stderr  # the summary moves to stderr


def test_tolerance_zero_gives_the_least_error(pair):
    args = (pair["clean"], pair["noisy"], "--json", "--budget", 10, "--filter", "taubin")
    strict = json.loads(invoke(*args, "--tolerance", 0).stdout)
    assert strict["error"] == strict["least_error"] and strict["params"] == strict["least_error_params"]
    cheap = json.loads(invoke(*args).stdout)
    assert cheap["tolerance"] == 1.0 and cheap["cost"] <= strict["cost"]
    assert cheap["error"] <= 1.01 * strict["least_error"]


def test_edge_of_a_given_max_iterations_is_reported_with_a_hint(pair):
    r = invoke(pair["clean"], pair["noisy"], "--budget", 6, "--filter", "taubin", "--max-iterations", 2)
    assert r.exit_code == 0, r.output
    assert "hint: N = 2 is the largest searched; a larger --max-iterations may do better" in r.stderr
    j = json.loads(invoke(pair["clean"], pair["noisy"], "--json", "--budget", 6, "--filter", "taubin",
                          "--max-iterations", 2).stdout)
    assert j["at_edge"] is True and j["ranges"]["iterations"] == [1, 2] and j["widened"] == {}
    assert {"parameter": "iterations", "side": "high", "value": 2, "true_bound": False} in j["edges"]


def test_deterministic_json(pair):
    args = (pair["clean"], pair["noisy"], "--json", "--budget", 8, "--max-iterations", 40, "--seed", 4)
    assert invoke(*args).stdout == invoke(*args).stdout


def test_laplacian_command(pair):
    r = invoke(pair["clean"], pair["noisy"], "--json", "--budget", 5, "--filter", "laplacian",
               "--max-iterations", 30, "--boundary", "free")
    assert r.exit_code == 0, r.output
    args = shlex.split(json.loads(r.stdout)["command"])
    assert args[1] == "laplacian" and "--mu" not in " ".join(args)
    assert args[args.index("--boundary") + 1] == "free"


@pytest.mark.parametrize("extra,code,needle", [
    (["a", "b", "c"], 2, "CLEAN NOISY"),
    (["--implicit"], 2, "--implicit"),
    (["--filter", "taubin", "--implicit"], 2, "--implicit"),
    (["--budget", "0"], 2, "budget"),
    (["--tolerance", "-1"], 2, "tolerance"),
    (["--max-volume-change", "-1"], 2, "max-volume-change"),
])
def test_usage_errors(pair, extra, code, needle):
    args = extra if extra[0] == "a" else [pair["clean"], pair["noisy"], *extra]
    r = invoke(*args)
    assert r.exit_code == code and needle in r.output and "Traceback" not in r.output


def test_without_a_clean_shape_usage_errors(pair):
    r = invoke(pair["noisy"], "--metric", "ev")
    assert r.exit_code == 2 and "CLEAN" in r.output
    r = invoke(pair["noisy"], "--filter", "cotangent", "--budget", 2)
    assert r.exit_code == 2 and "linear smoother" in r.output


def test_file_errors(pair, tmp_path):
    r = invoke(tmp_path / "missing.ply", pair["noisy"])
    assert r.exit_code == 1 and "missing.ply" in r.stderr and r.stderr.strip().count("\n") == 0
    other = tmp_path / "other.ply"
    V, F = torus(12, 8)
    write_shape(Shape(V, F), str(other))
    r = invoke(other, pair["noisy"])
    assert r.exit_code == 1 and "same vertices" in r.stderr and str(other) in r.stderr
    r = invoke(pair["clean"], pair["noisy"], "--output", pair["noisy"])
    assert r.exit_code == 2 and "overwrite" in r.output


def test_a_noisy_file_named_like_an_option(pair, tmp_path, monkeypatch):
    need_exe()
    monkeypatch.chdir(tmp_path)
    write_shape(Shape(pair["N"], pair["F"]), "-x.ply")
    p = subprocess.run([EXE, "tune", "--budget", "3", "--emit-command", "--max-iterations", "20", "--filter",
                        "taubin", "--", pair["clean"], "-x.ply"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    args = shlex.split(p.stdout)
    assert args[2:4] == ["./-x.ply", "./-x.tuned.ply"]
    q = subprocess.run([EXE, *args[1:], "-q"], capture_output=True, text=True)
    assert q.returncode == 0, q.stderr
    assert os.path.exists("-x.tuned.ply")


def test_ctrl_c_exits_130_without_a_traceback(tmp_path):
    need_exe()
    V, F = torus(64, 24)
    write_shape(Shape(V, F), str(tmp_path / "c.ply"))
    write_shape(Shape(noisy(V, F, seed=1), F), str(tmp_path / "n.ply"))
    p = subprocess.Popen([EXE, "tune", str(tmp_path / "c.ply"), str(tmp_path / "n.ply"), "--budget", "5000"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(3)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and b"Traceback" not in err and b"Aborted" not in err
    assert err.decode().strip().splitlines()[-1] == "interrupted"


def test_ctrl_c_in_any_command_exits_130(monkeypatch):
    # the group turns a KeyboardInterrupt that a command does not handle (design, info, ...) into 130
    import types

    @click.command()
    def stuck():
        raise KeyboardInterrupt

    module = types.ModuleType("stuck_module")
    module.stuck = stuck
    monkeypatch.setitem(sys.modules, "stuck_module", module)
    monkeypatch.setitem(cli_main.COMMANDS, "stuck", ("stuck_module", "stuck", "A command that is interrupted."))
    r = CliRunner().invoke(cli, ["stuck"])
    assert r.exit_code == 130 and "interrupted" in r.stderr and "Aborted" not in r.output


def test_help_lists_each_option_in_one_section():
    from conftest import assert_each_option_in_one_section

    from smoothcli.cli.commands.tune import tune

    assert_each_option_in_one_section(tune, "tune", ["Search", "Fixed filter options", "Output"])
