"""smoothcli metrics through click's CliRunner and real processes: JSON, CSV, folders, gates, errors."""
import csv
import io
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import icosphere, noisy

from smoothcli.analysis import metrics as M
from smoothcli.cli.commands import metrics as cli_metrics
from smoothcli.cli.main import cli
from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape

SAMPLES = "3000"  # the distance figures' budget: small keeps the suite quick


def _exe():
    here = shutil.which("smoothcli", path=os.path.dirname(sys.executable))
    return [here] if here else [sys.executable, "-m", "smoothcli"]


def run(*args, input=None):
    return CliRunner().invoke(cli, ["metrics", *map(str, args)], input=input, catch_exceptions=False)


def write(path, V, F=None, lines=None):
    write_shape(Shape(np.asarray(V, float), F if F is not None else np.zeros((0, 3), np.int64), lines or []),
                str(path))
    return str(path)


@pytest.fixture()
def files(tmp_path):
    V, F = icosphere(3)
    paths = {
        "ref": write(tmp_path / "ref.ply", V, F),
        "scaled": write(tmp_path / "scaled.ply", 1.1 * V, F),
        "moved": write(tmp_path / "moved.ply", V + [0.3, -0.4, 0.0], F),
        "noisy": write(tmp_path / "noisy.ply", noisy(V, F, 0.2, seed=2), F),
    }
    G = F.copy()
    G[0] = G[0][::-1]
    paths["flipped"] = write(tmp_path / "flipped.ply", V, G)
    V2, F2 = icosphere(2)
    paths["other"] = write(tmp_path / "other.ply", 1.05 * V2, F2)
    return paths


def test_keys_are_what_compare_returns():
    from smoothcli.mesh.shape import Shape

    V, F = icosphere(1)
    m = M.compare(Shape(V, F), Shape(V * 1.1, F))
    assert tuple(m) == cli_metrics.KEYS  # --only and the CSV header list exactly compare's figures


def test_json_scaled_copy(files):
    r = run(files["ref"], files["scaled"], "--json", "--samples", SAMPLES)
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert isinstance(data, list) and len(data) == 1
    m = data[0]
    assert m["candidate"] == files["scaled"] and set(M.KEYS) <= set(m)
    assert m["volume_ratio"] == pytest.approx(1.331, rel=1e-12)
    assert m["area_ratio"] == pytest.approx(1.21, rel=1e-12)
    assert m["radius_ratio"] == pytest.approx(1.1, rel=1e-12)
    assert m["hausdorff"] == pytest.approx(0.1, abs=1e-12)
    assert m["length_ratio"] is None and m["enclosed_area_ratio"] is None


def test_identical_translated_flipped_other(files):
    m = json.loads(run(files["ref"], files["ref"], "--json", "--samples", SAMPLES).stdout)[0]
    assert m["volume_ratio"] == 1 and m["area_ratio"] == 1 and m["rms_displacement"] == 0
    assert m["normal_error_deg"] == 0 and m["hausdorff"] < 1e-12
    m = json.loads(run(files["ref"], files["moved"], "--json", "--samples", SAMPLES).stdout)[0]
    assert m["centroid_shift"] == pytest.approx(0.5, rel=1e-12)
    m = json.loads(run(files["ref"], files["flipped"], "--json", "--samples", SAMPLES).stdout)[0]
    assert m["normal_error_deg"] == pytest.approx(180 / 1280, rel=1e-12)
    r = run(files["ref"], files["other"], "--json", "--samples", SAMPLES)
    assert r.exit_code == 0
    m = json.loads(r.stdout)[0]
    assert m["rms_displacement"] is None and m["normal_error_deg"] is None and m["ev"] is None
    assert 0.04 < m["hausdorff"] < 0.06


def test_folder_csv_one_sorted_row_each_reference_skipped(files, tmp_path):
    d = tmp_path / "cands"
    (d / "sub").mkdir(parents=True)
    for name, dest in (("scaled", "b.ply"), ("noisy", "a.ply"), ("moved", "sub/c.ply")):
        shutil.copy(files[name], d / dest)
    shutil.copy(files["ref"], d / "ref_copy.ply")  # a copy is another file: measured
    (d / "notes.md").write_text("not a shape")
    os.link(files["ref"], d / "same.ply")  # the reference itself (hard link): skipped
    r = run(files["ref"], d, "--csv", "--samples", SAMPLES)
    assert r.exit_code == 0, r.stderr
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    names = [os.path.relpath(x["candidate"], d) for x in rows]
    assert names == ["a.ply", "b.ply", "ref_copy.ply", "sub/c.ply"]
    assert list(rows[0]) == ["reference", "candidate", *M.KEYS]
    assert {x["reference"] for x in rows} == {files["ref"]}
    assert float(rows[1]["volume_ratio"]) == pytest.approx(1.331, rel=1e-12)
    assert float(rows[2]["volume_ratio"]) == 1.0
    assert rows[0]["length_ratio"] == ""  # null -> empty cell


def test_only_selects_and_orders(files):
    r = run(files["ref"], files["scaled"], "--json", "--only", "hausdorff,volume_ratio", "--samples", SAMPLES)
    assert r.exit_code == 0
    assert list(json.loads(r.stdout)[0]) == ["reference", "candidate", "hausdorff", "volume_ratio"]
    r = run(files["ref"], files["scaled"], "--csv", "--only", "area_ratio", "--samples", SAMPLES)
    assert r.stdout.splitlines()[0] == "reference,candidate,area_ratio"
    r = run(files["ref"], files["scaled"], "--only", "volume_ratio,bogus")
    assert r.exit_code == 2 and "bogus" in r.stderr and "volume_ratio" in r.stderr


def test_table_for_people(files):
    r = run(files["ref"], files["scaled"], "--samples", SAMPLES)
    assert r.exit_code == 0
    assert "volume_ratio" in r.stdout and "1.331" in r.stdout and "length_ratio" not in r.stdout
    r = run(files["ref"], files["scaled"], files["noisy"], "--samples", SAMPLES)
    assert r.exit_code == 0 and "scaled.ply" in r.stdout and "noisy.ply" in r.stdout and "1.33" in r.stdout


def test_volume_gate(files):
    r = run(files["ref"], files["scaled"], "--max-volume-change", 1, "--samples", SAMPLES)
    assert r.exit_code == 3
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and files["scaled"] in lines[0] and "--max-volume-change" in lines[0]
    assert "33.1%" in lines[0]
    assert run(files["ref"], files["scaled"], "--max-volume-change", 34, "--samples", SAMPLES).exit_code == 0
    assert run(files["ref"], files["ref"], "--max-volume-change", 0, "--samples", SAMPLES).exit_code == 0


def test_hausdorff_and_normal_gates_name_each_candidate(files):
    diag = M.bbox_diagonal(icosphere(3)[0])
    r = run(files["ref"], files["scaled"], files["moved"], files["flipped"], "--max-hausdorff", 0.05 / diag,
            "--max-normal-error", 0.1, "--samples", SAMPLES)
    assert r.exit_code == 3
    lines = r.stderr.strip().splitlines()
    # scaled: hausdorff 0.1 > 0.05; moved: hausdorff 0.5; flipped: normal error 180/1280 = 0.14 > 0.1
    assert any(files["scaled"] in ln and "--max-hausdorff" in ln for ln in lines)
    assert any(files["moved"] in ln and "--max-hausdorff" in ln for ln in lines)
    assert any(files["flipped"] in ln and "--max-normal-error" in ln for ln in lines)
    assert not any(files["flipped"] in ln and "--max-hausdorff" in ln for ln in lines)
    assert not any(files["scaled"] in ln and "--max-normal-error" in ln for ln in lines)
    assert len(lines) == 3
    r = run(files["ref"], files["flipped"], "--max-normal-error", 0.15, "--samples", SAMPLES)
    assert r.exit_code == 0


def test_gate_that_does_not_apply_is_a_note_not_a_break(files, tmp_path):
    V, F = icosphere(2)
    keep = V[F].mean(axis=1)[:, 2] > 0
    opened = write(tmp_path / "open.ply", V, F[keep])
    r = run(opened, opened, "--max-volume-change", 1, "--samples", SAMPLES)
    assert r.exit_code == 0 and "not checked" in r.stderr and "volume_ratio" in r.stderr
    r = run(opened, opened, "--max-volume-change", 1, "-q", "--samples", SAMPLES)
    assert r.exit_code == 0 and r.stderr == ""
    r = run(opened, opened, "--json", "--samples", SAMPLES)
    m = json.loads(r.stdout)[0]
    assert m["volume_ratio"] is None and m["area_ratio"] == 1


def test_file_errors_exit_1_and_the_rest_is_measured(files, tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    r = run(files["ref"], bad, files["scaled"], "--json", "--samples", SAMPLES)
    assert r.exit_code == 1
    assert r.stderr.strip().splitlines()[0].startswith(str(bad))
    assert len(r.stderr.strip().splitlines()) == 1
    assert [m["candidate"] for m in json.loads(r.stdout)] == [files["scaled"]]
    r = run(tmp_path / "missing.ply", files["scaled"])
    assert r.exit_code == 1 and "missing.ply" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    r = run(files["ref"], empty)
    assert r.exit_code == 1 and "empty_dir" in r.stderr
    # a 2D candidate against a 3D reference: one line naming it
    flat = write(tmp_path / "flat.obj", icosphere(1)[0][:, :2], icosphere(1)[1])
    r = run(files["ref"], flat)
    assert r.exit_code == 1 and "flat.obj" in r.stderr and "2D" in r.stderr


def test_file_error_wins_over_gate(files, tmp_path):
    r = run(files["ref"], tmp_path / "nope.ply", files["scaled"], "--max-volume-change", 1,
            "--samples", SAMPLES)
    assert r.exit_code == 1 and "nope.ply" in r.stderr and "--max-volume-change" in r.stderr


def test_usage_errors_exit_2(files):
    assert run(files["ref"]).exit_code == 2  # no candidate
    assert run(files["ref"], files["scaled"], "--json", "--csv").exit_code == 2
    assert run(files["ref"], files["scaled"], "--max-volume-change", -1).exit_code == 2
    assert run(files["ref"], "-").exit_code == 2  # stdin needs --format
    assert run("-", "-", "-f", "ply").exit_code == 2


def test_curves_through_the_cli(tmp_path):
    t = 2 * np.pi * np.arange(40) / 40
    C = np.column_stack([np.cos(t), np.sin(t)])
    loop = [np.append(np.arange(40), 0)]
    a = write(tmp_path / "c.obj", C, lines=loop)
    b = write(tmp_path / "c2.obj", 0.9 * C, lines=loop)
    m = json.loads(run(a, b, "--json", "--samples", SAMPLES).stdout)[0]
    assert m["length_ratio"] == pytest.approx(0.9, rel=1e-12)
    assert m["enclosed_area_ratio"] == pytest.approx(0.81, rel=1e-12)
    assert m["volume_ratio"] is None and m["area_ratio"] is None
    assert m["hausdorff"] == pytest.approx(0.1, rel=1e-9)


def test_stdin_candidate(files):
    with open(files["scaled"], "rb") as f:
        data = f.read()
    r = CliRunner().invoke(cli, ["metrics", files["ref"], "-", "-f", "ply", "--json", "--samples", SAMPLES],
                           input=data)
    assert r.exit_code == 0, r.stderr
    m = json.loads(r.stdout)[0]
    assert m["candidate"] == "<stdin>" and m["volume_ratio"] == pytest.approx(1.331, rel=1e-12)


def test_real_process_exit_codes_and_no_heavy_imports(files):
    exe = _exe()
    p = subprocess.run([*exe, "metrics", files["ref"], files["scaled"], "--max-volume-change", "1", "--json",
                        "--samples", SAMPLES], capture_output=True, text=True, timeout=120)
    assert p.returncode == 3 and json.loads(p.stdout)[0]["volume_ratio"] == pytest.approx(1.331)
    assert "Traceback" not in p.stderr
    code = ("import sys; from smoothcli.cli.main import cli; import smoothcli.cli.commands.metrics; "
            "print(sorted(m for m in ('numpy', 'scipy', 'trimesh') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout
    assert out.strip() == "[]"
    p = subprocess.run([*exe, "metrics", "--help"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "smoothcli metrics clean.ply" in p.stdout and "--max-hausdorff" in p.stdout


# --- folders against folders, -q, thresholds, heat maps ------------------------------------------


def test_folder_to_folder_pairs_by_relative_path(tmp_path):
    V, F = icosphere(2)
    clean, out = tmp_path / "clean", tmp_path / "out"
    (clean / "sub").mkdir(parents=True)
    (out / "sub").mkdir(parents=True)
    for i, rel in enumerate(("a.ply", "sub/b.obj", "sub/c.ply", "lonely.ply")):
        write(clean / rel, V * (1 + i), F)  # every reference its own size
    write(out / "a.ply", V * 1.0, F)
    write(out / "sub/b.ply", V * 2.0 * 0.99, F)  # another extension: paired with sub/b.obj
    write(out / "sub/c.ply", V * 3.0, F)
    write(out / "stray.ply", V, F)  # no reference
    r = run(clean, out, "--csv", "--samples", SAMPLES)
    assert r.exit_code == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2
    assert any("lonely.ply" in ln and "no candidate" in ln for ln in lines)
    assert any("stray.ply" in ln and "no reference" in ln for ln in lines)
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    assert [(os.path.relpath(x["reference"], clean), os.path.relpath(x["candidate"], out)) for x in rows] == [
        ("a.ply", "a.ply"), ("sub/b.obj", "sub/b.ply"), ("sub/c.ply", "sub/c.ply")]
    # each against its own reference: 1, 0.99^3, 1 (the sizes differ by 3x between files)
    ratios = [float(x["volume_ratio"]) for x in rows]
    assert ratios == pytest.approx([1.0, 0.99 ** 3, 1.0], rel=1e-12)
    data = json.loads(run(clean, out, "--json", "--only", "volume_ratio", "--samples", SAMPLES).stdout)
    assert [list(m) for m in data] == [["reference", "candidate", "volume_ratio"]] * 3
    r = run(clean, out, "--samples", SAMPLES)
    assert "reference" in r.stdout and "candidate" in r.stdout  # both columns in the table
    # a reference folder needs exactly one candidate folder
    assert run(clean, out / "a.ply").exit_code == 2
    assert run(clean, out, out).exit_code == 2


def test_quiet_prints_only_errors_and_gate_breaks(files):
    r = run(files["ref"], files["scaled"], "-q", "--samples", SAMPLES)
    assert r.exit_code == 0 and r.stdout == "" and r.stderr == ""
    r = run(files["ref"], files["scaled"], files["noisy"], "-q", "--max-volume-change", 1, "--samples", SAMPLES)
    assert r.exit_code == 3 and r.stdout == ""
    assert [ln for ln in r.stderr.splitlines() if ln] == [ln for ln in r.stderr.splitlines() if "exceeds" in ln]
    r = run(files["ref"], files["scaled"], "-q", "--csv", "--only", "volume_ratio", "--samples", SAMPLES)
    assert r.stdout.splitlines()[0] == "reference,candidate,volume_ratio"  # data asked for by name


@pytest.mark.parametrize("option", ["--max-volume-change", "--max-hausdorff", "--max-normal-error"])
@pytest.mark.parametrize("value", ["nan", "NaN", "-1", "-0.001"])
def test_nan_or_negative_threshold_is_a_usage_error(files, option, value):
    r = run(files["ref"], files["scaled"], option, value)
    assert r.exit_code == 2 and option in r.stderr and "Traceback" not in r.stderr


def test_gates_hold_at_extreme_scales(tmp_path):
    # at 1e-40 the normal error used to be 0 and at 1e-150 the volume null: every gate passed
    V, F = icosphere(3)
    W = 0.9 * noisy(V, F, 0.3, seed=1)
    for s in (1e-150, 1e-40, 1.0, 1e40, 1e150):
        a, b = write(tmp_path / f"a{s:g}.ply", V * s, F), write(tmp_path / f"b{s:g}.ply", W * s, F)
        assert run(a, b, "--max-volume-change", 10, "--samples", SAMPLES).exit_code == 3
        assert run(a, b, "--max-normal-error", 5, "--samples", SAMPLES).exit_code == 3
        assert run(a, b, "--max-hausdorff", 0.01, "--samples", SAMPLES).exit_code == 3


def test_heatmap_file_has_exact_distances_and_colours(files, tmp_path):
    from smoothcli.io import read_shape

    out = tmp_path / "heat.ply"
    r = run(files["ref"], files["noisy"], "--heatmap", out, "-q", "--samples", SAMPLES)
    assert r.exit_code == 0, r.stderr
    with open(out, "rb") as f:
        header = f.read(600).split(b"end_header")[0].decode()
    assert "property double distance" in header and "property uchar red" in header
    heat, ref, cand = read_shape(str(out)), read_shape(files["ref"]), read_shape(files["noisy"])
    assert np.array_equal(heat.vertices, cand.vertices) and np.array_equal(heat.faces, cand.faces)
    T = ref.vertices[ref.faces]
    want = M.point_triangle_distance(cand.vertices[:, None], T[None, :, 0], T[None, :, 1], T[None, :, 2]).min(1)
    got = heat.vertex_data["distance"]
    assert np.max(np.abs(got - want)) < 1e-12
    rgb = heat.vertex_data["color"]
    assert rgb[np.argmax(got)].tolist() == [128, 0, 38] and rgb[np.argmin(got)].tolist()[2] > 150  # dark red, pale
    # a common scale across files: everything far below its top keeps the pale end's blue (dark red has 38)
    r = run(files["ref"], files["noisy"], "--heatmap", out, "--heatmap-max", 10 * got.max(), "-q")
    assert r.exit_code == 0 and read_shape(str(out)).vertex_data["color"][:, 2].min() > 120


def test_heatmap_folder_and_refusals(files, tmp_path):
    d = tmp_path / "heat"
    r = run(files["ref"], files["scaled"], files["noisy"], "--heatmap", d, "-q", "--samples", SAMPLES)
    assert r.exit_code == 0, r.stderr
    assert sorted(os.listdir(d)) == ["noisy.ply", "scaled.ply"]
    before = open(files["noisy"], "rb").read()
    for target in (files["ref"], files["noisy"]):  # never onto an input
        r = run(files["ref"], files["noisy"], "--heatmap", target)
        assert r.exit_code == 2 and "input" in r.stderr
    assert open(files["noisy"], "rb").read() == before
    r = run(files["ref"], files["noisy"], "--heatmap", tmp_path / "heat.obj")
    assert r.exit_code == 2 and "PLY" in r.stderr and not (tmp_path / "heat.obj").exists()
    r = run(files["ref"], files["scaled"], files["noisy"], "--heatmap", tmp_path / "one.ply")
    assert r.exit_code == 0 or r.exit_code == 2  # a folder is made for several candidates
    assert run(files["ref"], files["noisy"], "--heatmap-max", "1").exit_code == 2  # needs --heatmap
    assert run(files["ref"], files["noisy"], "--heatmap", tmp_path / "h.ply", "--heatmap-max", "nan").exit_code == 2


def test_only_volume_ratio_needs_no_distance_search(files, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("searched distances for --only volume_ratio")

    monkeypatch.setattr(M, "ShapeIndex", boom)
    r = run(files["ref"], files["scaled"], "--only", "volume_ratio", "--json")
    assert r.exit_code == 0 and json.loads(r.stdout)[0]["volume_ratio"] == pytest.approx(1.331)
    # a gate's figure is computed even when --only leaves it out of the report
    r = run(files["ref"], files["scaled"], "--only", "area_ratio", "--max-volume-change", "1", "--json")
    assert r.exit_code == 3 and list(json.loads(r.stdout)[0]) == ["reference", "candidate", "area_ratio"]


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_full_stdout_is_one_line_and_exit_1(files):
    with open("/dev/full", "w") as full:
        p = subprocess.run([*_exe(), "metrics", files["ref"], files["ref"], "--csv", "--samples", SAMPLES],
                           stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    assert p.returncode == 1 and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_jobs_gives_the_same_figures_and_failures_as_one_process(tmp_path):
    """-j 2 measures the pairs in two forked workers: the same CSV, bit for bit, as -j 1, the same
    one-line failures, and heat maps written by the workers."""
    V, F = icosphere(2)
    clean, out = tmp_path / "clean", tmp_path / "out"
    clean.mkdir()
    out.mkdir()
    for i in range(5):
        write(clean / f"m{i}.ply", V * (1 + i / 10), F)
        write(out / f"m{i}.ply", noisy(V, F, 0.3, seed=i) * (1 + i / 10), F)
    (out / "m3.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nend_header\n0 0\n")  # broken
    one = run(clean, out, "--csv", "-j", "1", "--samples", SAMPLES)
    two = run(clean, out, "--csv", "-j", "2", "--samples", SAMPLES, "--heatmap", tmp_path / "heat")
    assert one.exit_code == two.exit_code == 1
    assert one.stdout == two.stdout and len(one.stdout.splitlines()) == 5  # header and 4 rows
    assert one.stderr == two.stderr and "m3.ply" in two.stderr and len(two.stderr.splitlines()) == 1
    assert sorted(os.listdir(tmp_path / "heat")) == [f"m{i}.ply" for i in (0, 1, 2, 4)]


def test_jobs_option_is_validated():
    assert run("a.ply", "b.ply", "-j", "0").exit_code == 2


def test_help_lists_each_option_in_one_section():
    from conftest import assert_each_option_in_one_section

    from smoothcli.cli.commands.metrics import metrics

    assert_each_option_in_one_section(metrics, "metrics",
                                      ["What to measure", "Quality gates", "Input and output", "Batch"])


def _pair_job(tmp_path, n=6):
    V, F = icosphere(2)
    jobs = []
    for i in range(n):
        ref = write(tmp_path / f"r{i}.ply", V * (1 + i / 10), F)
        jobs.append((ref, write(tmp_path / f"c{i}.ply", noisy(V, F, 0.2, seed=i) * (1 + i / 10), F), None))
    (tmp_path / "c3.ply").write_text("ply\nformat nonsense\n")  # a broken candidate
    job = cli_metrics._MeasureJob(jobs, [None] * n, 3000, M.KEYS, None, False)
    job.parallel = True  # as for a run on several cores
    return job


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the helper is a forked process")
def test_what_the_helper_measures_while_numba_loads_is_what_the_pair_alone_gives(tmp_path, monkeypatch):
    from smoothcli.analysis import distance as D
    from smoothcli.cli.batch.tasks import STDIO, Task
    from smoothcli.io import read_shape

    job = _pair_job(tmp_path)
    monkeypatch.setattr(D, "compiles", lambda triangles: True)  # as where numba is installed
    monkeypatch.setattr(D, "preload", lambda *a, **k: __import__("time").sleep(2.0))  # numba loading
    job.preload()
    assert sorted(job.ready) == [0, 1, 2, 4, 5]  # every pair but the broken one, while "numba loaded"
    assert set(job.ready[0]) == set(M.KEYS) - set(M.DISTANCE_KEYS)
    for i, (ref, cand, _) in enumerate(job.jobs):
        m, _, problem = job.run(Task(i, cand, STDIO)).report
        if i == 3:  # the pair's worker reports the broken file, as without a helper
            assert m is None and "c3.ply" in problem
            continue
        assert m == M.compare(read_shape(ref), read_shape(cand), samples=3000)  # the same figures, in order
        assert list(m) == list(M.KEYS)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the helper is a forked process")
def test_the_helper_is_stopped_and_reaped_when_loading_is_interrupted(tmp_path, monkeypatch):
    from smoothcli.analysis import distance as D

    job = _pair_job(tmp_path)
    monkeypatch.setattr(D, "compiles", lambda triangles: True)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(D, "preload", interrupted)
    with pytest.raises(KeyboardInterrupt):
        job.preload()
    assert job.helper is not None and job.ready == {}
    with pytest.raises(ChildProcessError):  # killed and reaped: no zombie left
        os.waitpid(job.helper.pid, os.WNOHANG)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the helper is a forked process")
def test_no_helper_for_a_serial_run_or_a_pair_read_from_standard_input(tmp_path, monkeypatch):
    from smoothcli.analysis import distance as D

    monkeypatch.setattr(D, "compiles", lambda triangles: True)
    monkeypatch.setattr(D, "preload", lambda *a, **k: None)
    job = _pair_job(tmp_path)
    job.parallel = False  # --jobs 1: one core, strictly
    job.preload()
    assert job.helper is None and job.ready == {}
    job = _pair_job(tmp_path)
    job.jobs[-1] = (job.jobs[-1][0], "-", None)  # the helper must not read what the worker will
    job.preload()
    assert job.helper is None and job.ready == {}
