"""Processing one task (smoothcli.cli.batch.process) on real meshes: the written bytes are the pure
transform's, a Job survives pickling (executors send it to other processes), failures become one
Result with the right status and line, warnings become notes, and a failed write leaves nothing."""
import errno
import io
import os
import pickle
import warnings

import numpy as np
import pytest
from conftest import icosphere, noisy

from smoothcli.cli.batch.process import Job, classify, read_source, recording, write_output
from smoothcli.cli.batch.signals import StopSignals
from smoothcli.cli.batch.tasks import FAILED, OK, USAGE, BatchOptions, Result, Task
from smoothcli.cli.commands.smooth import smooth_shape
from smoothcli.errors import InputError, ParameterError, SmoothcliWarning
from smoothcli.io import read_shape, write_shape
from smoothcli.mesh.geometry import signed_volume
from smoothcli.mesh.shape import Shape

PARAMS = {"filter": "taubin", "iterations": 5, "lambda_": 0.5, "mu": -0.53}


@pytest.fixture()
def sphere(tmp_path):
    V, F = icosphere(2)
    path = str(tmp_path / "in" / "sphere.ply")
    os.makedirs(os.path.dirname(path))
    write_shape(Shape(noisy(V, F, seed=3), F), path)
    return path


def bytes_of(shape, fmt="ply"):
    buf = io.BytesIO()
    write_shape(shape, buf, format=fmt)
    return buf.getvalue()


def test_run_writes_what_the_pure_transform_gives(sphere, tmp_path):
    task = Task(0, sphere, str(tmp_path / "out" / "deep" / "s.ply"))  # the folders are made
    job = Job(smooth_shape, PARAMS, BatchOptions())
    res = job.run(task)
    assert (res.status, res.message, res.report, res.notes) == (OK, "", None, [])
    expected = job.apply(read_source(task))
    assert open(task.output, "rb").read() == bytes_of(expected)
    assert np.abs(expected.vertices - read_shape(sphere).vertices).max() > 1e-3  # it did smooth


def test_apply_is_pure(sphere):
    shape = read_shape(sphere)
    before = shape.vertices.copy()
    job = Job(smooth_shape, PARAMS, BatchOptions())
    a, b = job.apply(shape), job.apply(shape)
    assert np.array_equal(shape.vertices, before) and np.array_equal(a.vertices, b.vertices)
    calls = []
    job.apply(shape, callback=lambda i, n: calls.append((i, n)))
    assert calls[-1] == (5, 5) and job.accepts_callback


def test_a_pickled_job_gives_the_same_bytes(sphere, tmp_path):
    job = Job(smooth_shape, PARAMS, BatchOptions(report="r.json", command="taubin"))
    twin = pickle.loads(pickle.dumps(job))
    r1 = job.run(Task(0, sphere, str(tmp_path / "a.ply")))
    r2 = twin.run(Task(0, sphere, str(tmp_path / "b.ply")))
    assert open(tmp_path / "a.ply", "rb").read() == open(tmp_path / "b.ply", "rb").read()
    assert r1.report == {**r2.report, "output": r1.report["output"]}
    assert pickle.loads(pickle.dumps(r1)) == r1  # results travel back the same way


def test_report_entry_measures_source_against_output(sphere, tmp_path):
    out = str(tmp_path / "o.ply")
    res = Job(smooth_shape, PARAMS, BatchOptions(report="r.json", command="taubin")).run(Task(0, sphere, out))
    e = res.report
    assert (e["source"], e["output"], e["command"]) == (sphere, out, "taubin")
    assert e["parameters"] == {"filter": "taubin", "iterations": 5, "lambda": 0.5, "mu": -0.53}
    a, b = read_shape(sphere), read_shape(out)
    ratio = signed_volume(b.vertices, b.faces) / signed_volume(a.vertices, a.faces)
    assert e["metrics"]["volume_ratio"] == pytest.approx(ratio, rel=1e-12) and "volume_ratio" not in e


def rejects(shape, lambda_):
    """Test transform: a parameter this shape cannot take."""
    raise ParameterError(f"lambda must be <= 1, got {lambda_}")


def test_a_missing_source_and_a_bad_parameter(sphere, tmp_path):
    job = Job(smooth_shape, PARAMS, BatchOptions())
    res = job.run(Task(3, str(tmp_path / "nope.ply"), str(tmp_path / "o.ply")))
    assert (res.index, res.status, res.message) == (3, FAILED, f"{tmp_path / 'nope.ply'}: no such file")
    res = Job(rejects, {"lambda_": 1.5}, BatchOptions()).run(Task(0, sphere, str(tmp_path / "o.ply")))
    assert (res.status, res.message) == (USAGE, f"{sphere}: lambda must be <= 1, got 1.5")
    assert not os.path.exists(tmp_path / "o.ply")


def warns_then(shape, what):
    """Test transform: one UserWarning-family note and one DeprecationWarning, then ``what``."""
    warnings.warn("a curve has no cotangents", SmoothcliWarning, stacklevel=2)
    warnings.warn("old spelling", DeprecationWarning, stacklevel=2)
    if what == "bug":
        raise KeyError("vertex_data")
    return shape


def test_warnings_become_notes_and_debug_keeps_the_trace(sphere, tmp_path):
    res = Job(warns_then, {"what": "ok"}, BatchOptions()).run(Task(0, sphere, str(tmp_path / "a.ply")))
    assert res.status == OK and res.notes == ["a curve has no cotangents"]
    res = Job(warns_then, {"what": "ok"}, BatchOptions(debug=True)).run(Task(0, sphere, str(tmp_path / "b.ply")))
    assert res.notes == ["a curve has no cotangents", "old spelling"]
    res = Job(warns_then, {"what": "bug"}, BatchOptions()).run(Task(0, sphere, str(tmp_path / "c.ply")))
    assert (res.status, res.message, res.trace, res.notes) == (FAILED, f"{sphere}: KeyError: 'vertex_data'", "", [])
    res = Job(warns_then, {"what": "bug"}, BatchOptions(debug=True)).run(Task(0, sphere, str(tmp_path / "d.ply")))
    assert res.trace.startswith("Traceback") and "KeyError: 'vertex_data'" in res.trace
    assert not any(os.path.exists(tmp_path / n) for n in ("c.ply", "d.ply"))


@pytest.mark.parametrize("error, status, line", [
    (ParameterError("pinned index 99 >= 42"), USAGE, "in.ply: pinned index 99 >= 42"),
    (InputError(None, "has no faces"), FAILED, "in.ply: has no faces"),
    (InputError("other.ply", "truncated"), FAILED, "other.ply: truncated"),
    (BrokenPipeError(errno.EPIPE, "Broken pipe"), FAILED, "out.ply: broken pipe"),
    (OSError(errno.ENOSPC, "No space left on device", "out.ply"), FAILED, "out.ply: No space left on device"),
    (OSError("odd"), FAILED, "in.ply: odd"),
    (MemoryError(), FAILED, "in.ply: out of memory"),
    (ValueError("bad\nsecond line"), FAILED, "in.ply: ValueError: bad"),
])
def test_classify(error, status, line):
    assert classify(error, Task(0, "in.ply", "out.ply")) == (status, line)


def test_recording_lets_interrupts_through():
    res = Result(0, OK)
    with pytest.raises(KeyboardInterrupt):
        with recording(res, Task(0, "in.ply", "out.ply"), BatchOptions()):
            raise KeyboardInterrupt
    assert res.status == OK


def test_a_failed_write_leaves_no_file_and_counts_as_writing(sphere, tmp_path, monkeypatch):
    shape = read_shape(sphere)
    seen = []

    def full_disk(a, b):
        seen.append(signals._writing)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with StopSignals() as signals:
        with pytest.raises(InputError, match="No space left on device"):
            write_output(Task(0, sphere, str(tmp_path / "out" / "s.ply")), shape, signals)
    assert seen == [1] and os.listdir(tmp_path / "out") == []


@pytest.fixture()
def formats(tmp_path):
    """The same noisy sphere in every format and encoding, a curve as a point list, and broken files."""
    V, F = icosphere(2)
    shape = Shape(noisy(V, F, seed=5), F)
    root = tmp_path / "formats"
    root.mkdir()
    paths = []
    for name, encoding in (("binary.ply", None), ("ascii.ply", "ascii"), ("m.obj", None), ("m.off", None),
                           ("m.stl", None), ("ascii.stl", "ascii")):
        write_shape(shape, str(root / name), encoding=encoding)
        paths.append(str(root / name))
    t = np.linspace(0, 4 * np.pi, 60)
    helix = np.column_stack([np.cos(t), np.sin(t), t / 5]).tolist()
    (root / "helix.xyz").write_text("".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in helix))
    (root / "truncated.ply").write_bytes(open(root / "binary.ply", "rb").read()[:-100])
    (root / "nan.xyz").write_text("0 0 0\nnan 0 0\n1 1 1\n")
    write_shape(Shape(shape.vertices), str(root / "points.ply"))  # no faces or edges: the transform refuses it
    return paths + [str(root / n) for n in ("helix.xyz", "truncated.ply", "nan.xyz", "points.ply")]


def test_bytes_in_bytes_out_is_the_local_run(formats, tmp_path):
    """What a worker without the client's files computes (Job.run_bytes) is what a local run writes,
    byte for byte, and a broken file fails with the same line."""
    job = Job(smooth_shape, {"filter": "taubin", "iterations": 4}, BatchOptions(report="r.json"))
    statuses = []
    for k, src in enumerate(formats):
        task = Task(k, src, str(tmp_path / "out" / os.path.basename(src)))
        local = job.run(task)
        remote, payload = job.run_bytes(task, open(src, "rb").read())
        assert (remote.status, remote.message, remote.notes) == (local.status, local.message, local.notes), src
        statuses.append(local.status)
        if local.status == OK:
            assert payload == open(task.output, "rb").read(), src
            assert remote.report == local.report
        else:
            assert payload is None and not os.path.exists(task.output) and local.message.startswith(src + ": ")
    assert statuses == [OK] * 7 + [FAILED] * 3
    assert sorted(os.listdir(tmp_path / "out")) == sorted(os.path.basename(p) for p in formats[:7])
