"""smoothcli render: panel sizes, heat maps, exit codes and one-line errors, no output on failure, the
missing extra, a quick --help, and the demo's picture."""
import io
import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import icosphere, noisy

from smoothcli.cli.commands.render import VIEWS
from smoothcli.cli.main import cli
from smoothcli.io import write_shape
from smoothcli.mesh.shape import Shape
from smoothcli.pictures import has_renderer
from smoothcli.pictures.camera import VIEWS as CAMERA_VIEWS

needs_pyvista = pytest.mark.skipif(not has_renderer(),
                                   reason="the render extra (pyvista) is not installed")


def run(*args):
    return CliRunner().invoke(cli, ["render", *map(str, args)])


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    d = tmp_path_factory.mktemp("render")
    V, F = icosphere(2)
    write_shape(Shape(V, F), str(d / "clean.ply"))
    write_shape(Shape(noisy(V, F, sigma_rel=0.3, seed=3), F), str(d / "noisy.ply"))
    write_shape(Shape(V, F[:-2]), str(d / "fewer.ply"))
    (d / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    return d


def test_view_names_match_the_camera():
    assert VIEWS == tuple(CAMERA_VIEWS)


@needs_pyvista
def test_panels_side_by_side_make_one_png(meshes, tmp_path):
    out = tmp_path / "two.png"
    r = run(meshes / "noisy.ply", meshes / "clean.ply", "-o", out, "--size", "120x90")
    assert r.exit_code == 0, r.output
    assert png_size(out) == (240, 90)
    assert r.output == ""  # quiet on success, like cp


@needs_pyvista
def test_heat_maps_of_zero_error_and_noisy_meshes_differ(meshes, tmp_path):
    from PIL import Image

    for name in ("clean", "noisy"):
        r = run(meshes / f"{name}.ply", "--reference", meshes / "clean.ply", "-o", tmp_path / f"{name}.png",
                "--size", "120x90", "--label", name)
        assert r.exit_code == 0, r.output
    a, b = (np.asarray(Image.open(tmp_path / f"{n}.png").convert("RGB")).astype(int) for n in ("clean", "noisy"))
    assert np.abs(a - b).mean() > 3


@needs_pyvista
def test_stdout_and_options(meshes, tmp_path):
    from PIL import Image

    r = run(meshes / "noisy.ply", "-o", "-", "--size", "64x48", "--view", "top", "--edges", "--shading", "smooth",
            "--background", "transparent", "--palette")
    assert r.exit_code == 0
    image = Image.open(io.BytesIO(r.stdout_bytes))
    assert image.size == (64, 48)
    r = CliRunner().invoke(cli, ["render", "-", "-f", "ply", "-o", str(tmp_path / "stdin.png"), "--size", "64x48"],
                           input=(meshes / "noisy.ply").read_bytes())
    assert r.exit_code == 0, r.output
    assert png_size(tmp_path / "stdin.png") == (64, 48)
    r = run(meshes / "noisy.ply", "--reference", meshes / "clean.ply", "--color-by", "normal-error",
            "--color-max", 30, "--azimuth", 30, "--elevation", -20, "-o", tmp_path / "n.png", "--size", "64x48")
    assert r.exit_code == 0, r.output
    assert png_size(tmp_path / "n.png") == (64, 48)


@needs_pyvista
@pytest.mark.parametrize("args, named", [
    (["missing.ply"], "missing.ply"),
    (["broken.ply"], "broken.ply"),
    (["noisy.ply", "missing.ply"], "missing.ply"),
    (["fewer.ply", "--reference", "clean.ply", "--color-by", "normal-error"], "fewer.ply"),
    (["noisy.ply", "--reference", "missing.ply"], "missing.ply"),
])
def test_a_bad_file_is_exit_1_one_line_and_no_image(meshes, tmp_path, args, named):
    out = tmp_path / "out.png"
    out.write_bytes(b"the previous picture")
    args = [str(meshes / a) if a.endswith(".ply") else a for a in args]
    r = run(*args, "-o", out)
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in r.stderr
    assert out.read_bytes() == b"the previous picture"  # never touched
    assert sorted(os.listdir(tmp_path)) == ["out.png"]  # no temporary file left


def test_an_unwritable_output_is_exit_1_naming_it_before_any_work(meshes, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyvista", None)  # found before the renderer is needed
    out = tmp_path / "no" / "such" / "dir.png"
    r = run(meshes / "clean.ply", "-o", out, "--size", "32x24")
    assert r.exit_code == 1
    assert r.stderr.strip().splitlines() == [f"{out}: cannot write: its folder does not exist"]
    (tmp_path / "afile").write_text("x")
    r = run(meshes / "clean.ply", "-o", tmp_path / "afile" / "x.png")
    assert r.exit_code == 1 and r.stderr.strip().splitlines() == [
        f"{tmp_path / 'afile' / 'x.png'}: cannot write: parent is not a directory"]
    assert sorted(os.listdir(tmp_path)) == ["afile"]


@pytest.mark.parametrize("args", [
    ["--size", "0x10"], ["--size", "640"], ["--size", "9000x10"],
    ["--label", "a", "--label", "b"], ["--color-by", "distance"], ["--view", "sideways"],
    ["--elevation", "100"], ["--color-max", "0"], ["-o", "picture.jpg"],
])
def test_usage_errors_are_exit_2(meshes, tmp_path, args):
    r = run(meshes / "clean.ply", "-o", tmp_path / "x.png", *args)
    assert r.exit_code == 2, r.output
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "picture.jpg").exists()


def test_a_mesh_is_never_overwritten(meshes):
    before = (meshes / "clean.ply").read_bytes()
    r = run(meshes / "clean.ply", "-o", meshes / "clean.ply")
    assert r.exit_code == 2 and (meshes / "clean.ply").read_bytes() == before


@pytest.mark.parametrize("how", ["symlink", "hard link", "dot-dot", "reference"])
def test_a_picture_naming_an_input_is_exit_2_before_any_work(meshes, tmp_path, monkeypatch, how):
    """Through a .png symlink or hard link to an input, or '..': the one guard refuses it (exit 2),
    before PyVista is imported (it is absent here), and the input is unchanged."""
    monkeypatch.setitem(sys.modules, "pyvista", None)
    source = tmp_path / "in.ply"
    source.write_bytes((meshes / "clean.ply").read_bytes())
    before = source.read_bytes()
    args = [source]
    if how == "symlink":
        out = tmp_path / "pic.png"
        out.symlink_to(source)
    elif how == "hard link":
        out = tmp_path / "pic.png"
        os.link(source, out)
    elif how == "dot-dot":
        (tmp_path / "sub").mkdir()
        link = tmp_path / "sub" / "pic.png"
        link.symlink_to(source)
        out = tmp_path / "sub" / ".." / "sub" / "pic.png"
    else:  # the --reference is an input too
        out = tmp_path / "ref.png"
        out.symlink_to(source)
        args = [meshes / "noisy.ply", "--reference", source]
    r = run(*args, "-o", out)
    assert r.exit_code == 2, r.output
    assert "refusing to overwrite an input" in r.stderr and "Traceback" not in r.stderr
    assert source.read_bytes() == before and os.stat(source).st_nlink == (2 if how == "hard link" else 1)


@pytest.mark.parametrize("name", ["picture.ply", "picture.jpg", "picture", "picture.png.obj"])
def test_a_picture_is_named_by_its_format_png(meshes, tmp_path, monkeypatch, name):
    monkeypatch.setitem(sys.modules, "pyvista", None)  # refused before the renderer is needed
    r = run(meshes / "clean.ply", "-o", tmp_path / name)
    assert r.exit_code == 2 and "the picture is a PNG" in r.stderr, r.output
    assert os.listdir(tmp_path) == []


@needs_pyvista
def test_the_picture_is_written_atomically(meshes, tmp_path, monkeypatch):
    """A write that fails half-way (a full disk) leaves the previous picture and no temporary file;
    an upper-case .PNG is a PNG."""
    out = tmp_path / "out.PNG"
    out.write_bytes(b"the previous picture")

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(os, "fsync", full_disk)  # the whole picture was handed over, the disk could not keep it
        r = run(meshes / "clean.ply", "-o", out, "--size", "32x24")
    assert r.exit_code == 1 and r.stderr.strip().splitlines() == [f"{out}: No space left on device"]
    assert out.read_bytes() == b"the previous picture" and os.listdir(tmp_path) == ["out.PNG"]
    r = run(meshes / "clean.ply", "-o", out, "--size", "32x24")
    assert r.exit_code == 0 and png_size(out) == (32, 24) and os.listdir(tmp_path) == ["out.PNG"]


def test_without_the_extra_exit_2_one_line_naming_it(meshes, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyvista", None)  # makes `import pyvista` raise ImportError
    r = run(meshes / "clean.ply", "-o", tmp_path / "x.png")
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [
        "error: render needs pyvista, which is not installed: pip install 'smoothcli[render]'"]
    assert not (tmp_path / "x.png").exists()


def test_help_imports_neither_numpy_nor_pyvista():
    code = ("import sys; from click.testing import CliRunner; from smoothcli.cli.main import cli; "
            "r = CliRunner().invoke(cli, ['render', '--help']); assert r.exit_code == 0, r.output; "
            "assert '--reference' in r.output; "
            "r = CliRunner().invoke(cli, ['--help']); assert 'render' in r.output; "
            "print(sorted(m for m in ('numpy', 'pyvista', 'vtk', 'matplotlib') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"


@needs_pyvista
def test_demo_writes_its_before_after_picture(tmp_path):
    out = tmp_path / "demo"
    r = CliRunner().invoke(cli, ["demo", "--output", str(out)])
    assert r.exit_code == 0, r.output
    panels = len([n for n in os.listdir(out) if n.endswith(".ply")])  # clean, noisy and each filter
    assert panels >= 5 and png_size(out / "sphere_before_after.png") == (panels * 320, 240)
    assert "sphere_before_after.png" in r.output  # says where


def test_help_lists_each_option_in_one_section():
    from conftest import assert_each_option_in_one_section

    from smoothcli.cli.commands.render import render

    assert_each_option_in_one_section(render, "render", ["Output", "Colour", "View", "Input"])
