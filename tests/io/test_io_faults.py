"""Bad input and faults, round two, at the io level: extreme coordinates, format traps (STL headers and
counts, OBJ comments, OFF layouts), special files and endless streams, long names, read-only
targets, link loops, files in the way, and which extensions a folder walk takes."""
import contextlib
import io
import os
import pathlib
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import tracemalloc
import warnings

import numpy as np
import pytest
from test_io import edge_use_counts, icosphere, noisy_sphere

import smoothcli.io.atomic
from smoothcli.errors import InputError, SmoothcliWarning
from smoothcli.io import (
    FOLDER_EXTENSIONS,
    SUPPORTED_EXTENSIONS,
    atomic_write,
    format_of,
    read_shape,
    register_format,
    unregister_format,
    write_shape,
)
from smoothcli.io.atomic import make_parents
from smoothcli.io.sources import SLACK_BYTES
from smoothcli.mesh.shape import Shape


@contextlib.contextmanager
def no_runtime_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


def ascii_stl(corners, name="s"):
    """An ASCII STL of (t, 3, 3) triangle corners, every float written exactly."""
    body = "".join("facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x!r} {y!r} {z!r}\n" for x, y, z in tri)
                   + "endloop\nendfacet\n" for tri in np.asarray(corners).tolist())
    return f"solid {name}\n{body}endsolid {name}\n".encode()


def binary_stl(corners, header=b"", count=None, trailing=b""):
    rec = np.zeros(len(corners), dtype=[("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["v"] = corners
    n = len(corners) if count is None else count
    return header[:80].ljust(80, b"\0") + struct.pack("<I", n) + rec.tobytes() + trailing


def read_bytes(data, fmt, **kw):
    return read_shape(io.BytesIO(data), format=fmt, **kw)


# ---------------------------------------------------------------------------------------------------
# extreme coordinates
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("scale", [1e154, 1e200, 1e300, 1e-150, 1e-300])
def test_stl_weld_is_scale_invariant_at_extreme_coordinates(scale):
    V, F = icosphere(2)
    reference = read_bytes(ascii_stl(V[F]), "stl")
    with no_runtime_warnings():
        big = read_bytes(ascii_stl(V[F] * scale), "stl")
    assert len(reference.vertices) == len(big.vertices) == 162  # not 1: the tolerance did not overflow
    assert np.array_equal(big.faces, reference.faces) and (edge_use_counts(big.faces) == 2).all()
    diagonal = np.linalg.norm(np.ptp(V[F].reshape(-1, 3), axis=0))  # at scale 1, where it cannot overflow
    assert big.record.weld_tolerance == pytest.approx(1e-6 * diagonal * scale, rel=1e-12)


def test_stl_near_miss_weld_holds_at_1e300():
    V, F = icosphere(2)
    corners = V[F].reshape(-1, 3) + np.random.default_rng(3).uniform(-1e-9, 1e-9, (len(F) * 3, 3))
    with no_runtime_warnings():
        welded = read_bytes(ascii_stl(corners.reshape(-1, 3, 3) * 1e300), "stl")
    assert len(welded.vertices) == 162 and (edge_use_counts(welded.faces) == 2).all()


@pytest.mark.parametrize("scale", [1e-300, 1e-160, 1e160, 1e300])
def test_round_trips_at_extreme_coordinates_are_exact_and_quiet(tmp_path, scale):
    V, F = icosphere(2)
    shape = Shape(V * scale, F, vertex_data={"normal": np.zeros_like(V)})
    with no_runtime_warnings():
        for fmt, enc in (("ply", "binary_little_endian"), ("ply", "ascii"), ("obj", None), ("off", None),
                         ("stl", "ascii")):
            buf = io.BytesIO()
            write_shape(shape, buf, format=fmt, encoding=enc)
            back = read_bytes(buf.getvalue(), fmt)
            if fmt == "stl":  # welded in first-use order: the same triangles, corner for corner
                assert np.array_equal(back.vertices[back.faces], shape.vertices[F]) and len(back.vertices) == 162
                continue
            assert np.array_equal(back.vertices, shape.vertices), fmt
            # recomputed normals: unit, and the normals of the same sphere at scale 1
            N = back.record.normals if fmt == "obj" else back.vertex_data["normal"]  # OBJ: its vn lines
            assert np.allclose(N, V, atol=0.03) and np.allclose(np.linalg.norm(N, axis=1), 1, atol=1e-7)


def test_stl_facet_normals_at_extreme_scales_are_those_at_scale_1():
    V, F = icosphere(1)
    normals = []
    with no_runtime_warnings():
        for s in (1.0, 2.0 ** 997, 2.0 ** -997, 1e300, 1e-300):
            buf = io.BytesIO()
            write_shape(Shape(V * s, F), buf, format="stl", encoding="ascii")
            lines = [ln for ln in buf.getvalue().decode().splitlines() if "facet normal" in ln]
            normals.append(np.array([ln.split()[2:] for ln in lines], dtype=float))
    assert normals[0].shape == (80, 3) and np.allclose(np.linalg.norm(normals[0], axis=1), 1, atol=1e-15)
    assert np.array_equal(normals[1], normals[0]) and np.array_equal(normals[2], normals[0])  # powers of two: exact
    assert np.abs(normals[3] - normals[0]).max() < 1e-14 and np.abs(normals[4] - normals[0]).max() < 1e-14


def test_float32_files_refuse_coordinates_beyond_float32(tmp_path):
    V, F = icosphere(0)
    out = tmp_path / "big.stl"
    out.write_bytes(b"old")
    with pytest.raises(InputError, match=r"big\.stl: binary STL stores float32: coordinates beyond"):
        write_shape(Shape(V * 1e39, F), out)
    assert out.read_bytes() == b"old"  # never an unreadable file of infinities
    write_shape(Shape(V * 1e39, F), tmp_path / "big_ascii.stl", encoding="ascii")  # ASCII holds float64
    assert np.allclose(read_shape(tmp_path / "big_ascii.stl").vertices[0], V[0] * 1e39, rtol=1e-15)
    f32 = read_bytes(binary_stl(V[F]), "stl")  # a float32 source...
    with pytest.raises(InputError, match="float32"):
        write_shape(f32.with_vertices(f32.vertices * 1e39), io.BytesIO(), format="ply")  # ...keeps float32


# ---------------------------------------------------------------------------------------------------
# welding never collapses a mesh silently
# ---------------------------------------------------------------------------------------------------

def test_a_tolerance_that_would_collapse_the_mesh_is_refused():
    V, F = icosphere(1)
    with pytest.raises(InputError, match=r"would collapse the mesh \(42 distinct vertices into 1\)"):
        read_bytes(ascii_stl(V[F]), "stl", weld_tolerance=10.0)


def test_a_stray_corner_does_not_let_the_default_weld_collapse_the_mesh():
    V, F = icosphere(1)
    corners = V[F].copy()
    corners[0, 0] = [1e12, 0, 0]  # one corner far away: 1e-6 of the diagonal is 1e6, larger than the sphere
    with pytest.warns(SmoothcliWarning, match="would collapse the mesh .*merged only identical corners"):
        s = read_bytes(ascii_stl(corners), "stl")
    assert len(s.vertices) == 43 and s.record.weld_tolerance == 0.0  # the exact weld: 42 + the stray one


def test_a_weld_that_collapses_some_triangles_says_so():
    V, F = icosphere(1)
    tiny = np.array([[[5.0, 5, 5], [5 + 1e-9, 5, 5], [5, 5 + 1e-9, 5]]])  # a sliver below the tolerance
    with pytest.warns(SmoothcliWarning, match="collapsed 1 of 81 triangles"):
        s = read_bytes(ascii_stl(np.concatenate([V[F], tiny])), "stl")
    assert len(s.vertices) == 43 and len(s.faces) == 81


# ---------------------------------------------------------------------------------------------------
# STL detection and counts
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("trailing", [b"", b"\n", b"abc", b"\0" * 49])
def test_binary_stl_with_a_solid_header_and_trailing_bytes(trailing):
    V, F = icosphere(2)
    header = b"solid part exported as binary; facets follow, endsolid"
    with warnings.catch_warnings():
        warnings.simplefilter("error", SmoothcliWarning)  # a few trailing bytes are no news
        s = read_bytes(binary_stl(V[F], header, trailing=trailing), "stl")
    assert s.record.encoding == "binary" and len(s.faces) == 320 and len(s.vertices) == 162
    assert np.array_equal(s.vertices[s.faces], V[F].astype(np.float32).astype(float))


def test_ascii_stl_with_a_5000_character_solid_name():
    V, F = icosphere(1)
    name = "n" * 5000
    s = read_bytes(ascii_stl(V[F], name), "stl")
    assert s.record.encoding == "ascii" and s.record.solid == name and len(s.vertices) == 42
    buf = io.BytesIO()
    write_shape(s, buf, format="stl")
    assert buf.getvalue().startswith(f"solid {name}\n".encode())
    assert read_bytes(buf.getvalue(), "stl").faces.shape == (80, 3)


def test_damaged_ascii_stl_is_still_read_as_ascii():
    V, F = icosphere(1)
    text = bytearray(ascii_stl(V[F]))
    text[200:200] = b"\x01\x02"  # control bytes in the text; no binary reading fits this size
    with pytest.raises(InputError, match="not a vertex coordinate|ASCII STL"):
        read_bytes(bytes(text), "stl")


@pytest.mark.parametrize("count", [319, 0, 1])
def test_binary_stl_count_short_of_its_size_reads_every_triangle(count):
    V, F = icosphere(2)
    with pytest.warns(SmoothcliWarning, match=f"header says {count} triangles but the file holds 320"):
        s = read_bytes(binary_stl(V[F], count=count), "stl")
    assert len(s.faces) == 320 and (edge_use_counts(s.faces) == 2).all()


def test_binary_stl_bytes_past_its_triangles_are_said():
    V, F = icosphere(1)
    with pytest.warns(SmoothcliWarning, match="73 bytes after the 80 triangles"):
        s = read_bytes(binary_stl(V[F], trailing=b"x" * 73), "stl")
    assert len(s.faces) == 80 and s.record.trailing_bytes == 73
    with pytest.raises(InputError, match="truncated binary STL"):
        read_bytes(binary_stl(V[F], count=81), "stl")


def test_ascii_stl_keywords_in_the_solid_name_add_no_facets():
    """Found by the layout fuzz test: the name line (and the endsolid line) is text, not facets."""
    V, F = icosphere(1)
    name = "part facet normal 0 0 1 outer loop vertex 1 2 3 vertex 4 5 6 vertex 7 8 9 endloop endfacet"
    s = read_bytes(ascii_stl(V[F], name=name), "stl")
    assert len(s.faces) == 80 and len(s.vertices) == len(V) and s.record.solid == name
    one_line = ascii_stl(V[F][:1], name="x").replace(b"\n", b" ")  # a whole file on one line still reads
    assert read_bytes(one_line, "stl").vertices.tolist() == V[F[0]].tolist()


def test_binary_stl_with_a_solid_header_and_a_count_too_long_says_it_is_truncated():
    """Found by the layout fuzz test: a "solid ... facet" header whose binary reading does not fit its
    size was reported as an ASCII file without facets; the message now names both readings."""
    V, F = icosphere(1)
    data = binary_stl(V[F], header=b"solid part, facets in binary", count=81)
    both = (r"neither an ASCII STL \(.*\) nor a whole binary one \(truncated binary STL: the header says 81 "
            r"triangles \(4134 bytes\) but the file has 4084 bytes\)$")
    with pytest.raises(InputError, match=both):
        read_bytes(data, "stl")


# ---------------------------------------------------------------------------------------------------
# OBJ comments, OFF layouts, point-list headers
# ---------------------------------------------------------------------------------------------------

def obj_text(V, F, comment=""):
    return ("".join(f"v {x!r} {y!r} {z!r}{comment}\n" for x, y, z in V.tolist())
            + "".join(f"vn 0 0 1{comment}\n" for _ in range(2))
            + "".join(f"f {a + 1}//1 {b + 1}//2 {c + 1}//1{comment}\n" for a, b, c in F.tolist())).encode()


@pytest.mark.parametrize("comment", [" # exported", "#tight", "  # x y z 1 2 3", " # a\t# b"])
def test_obj_comments_on_every_line_are_comments(comment):
    V, F = icosphere(1)
    plain = read_bytes(obj_text(V, F), "obj")
    commented = read_bytes(obj_text(V, F, comment), "obj")
    assert np.array_equal(commented.vertices, V) and np.array_equal(commented.faces, plain.faces)
    assert commented.record.normals.shape == (2, 3)


@pytest.mark.parametrize("layout", ["3 1 0", "3 1", "3\n1\n0", "3 1\n0", "3\n1 0", "3\n1", "3\n\n# c\n1\n0"])
def test_off_counts_on_one_line_or_several(layout):
    data = f"OFF\n{layout}\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n".encode()
    s = read_bytes(data, "off")
    assert s.vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]] and s.faces.tolist() == [[0, 1, 2]]
    two_d = read_bytes(f"nOFF\n2\n{layout}\n0 0\n1 0\n0 1\n3 0 1 2\n".encode(), "off")
    assert two_d.vertices.shape == (3, 2) and two_d.faces.tolist() == [[0, 1, 2]]


def test_off_counts_that_do_not_add_up_are_still_refused():
    with pytest.raises(InputError, match="lines more than the header"):
        read_bytes(b"OFF\n3 1\n0\n0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "off")


def test_point_list_header_in_any_encoding_round_trips_byte_for_byte():
    data = "# relev\xe9 \xe0 Gen\xe8ve\nx;y\n0 0\n1 0\n1 1\n".encode("latin-1")
    s = read_bytes(data, "xyz")
    buf = io.BytesIO()
    write_shape(s, buf, format="xyz")
    assert buf.getvalue().startswith("# relev\xe9 \xe0 Gen\xe8ve\nx;y\n".encode("latin-1"))
    assert np.array_equal(read_bytes(buf.getvalue(), "xyz").vertices, s.vertices)


# ---------------------------------------------------------------------------------------------------
# special files and endless streams
# ---------------------------------------------------------------------------------------------------

class Endless(io.RawIOBase):
    """A stream that never ends (``/dev/zero`` and the like), counting what it gave."""

    def __init__(self, fill=b"\0", prefix=b""):
        self.fill, self.prefix, self.given = fill, prefix, 0

    def readable(self):
        return True

    def readinto(self, b):
        chunk = (self.prefix + self.fill * len(b))[:len(b)]
        self.prefix = self.prefix[len(chunk):]
        b[:len(chunk)] = chunk
        self.given += len(chunk)
        if self.given > 64 << 20:
            raise AssertionError("read 64 MB from an endless stream")
        return len(chunk)


def test_a_named_special_file_needs_its_format():
    with pytest.raises(InputError, match=r"^/dev/zero: is a character device, not a regular file"):
        read_shape("/dev/zero")
    with pytest.raises(InputError, match="not a regular file"):
        read_shape("/dev/null")  # with or without an extension: its name cannot tell what it holds


ENDLESS = {"ply": [b"ply\nformat binary_little_endian 1.0\n"],  # a header that never ends
           "stl": [b"solid x\n", b"\0" * 80 + struct.pack("<I", 3)]}  # a binary header: 234 bytes, then more


@pytest.mark.parametrize("fmt", ["ply", "obj", "stl", "off", "xyz", "txt", "csv"])
def test_endless_streams_end_at_once_in_bounded_memory(fmt):
    # (an endless stream of text, such as `yes 'v 0 0 0'`, has no bound: like cat, it is read as it comes)
    streams = [Endless(b" " if p.startswith(b"ply") else b"\0", prefix=p) for p in ENDLESS.get(fmt, [])]
    for stream in [Endless()] + streams:
        tracemalloc.start()
        try:
            with pytest.raises(InputError):
                read_shape(stream, format=fmt)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert stream.given <= 2 * SLACK_BYTES + (1 << 17), (fmt, stream.given)
        assert peak < 12 * SLACK_BYTES, (fmt, peak)
    with pytest.raises(InputError):
        read_shape("/dev/zero", format=fmt)  # the named device, with its format: the same bounds


def test_a_stream_is_read_as_its_file_is(tmp_path):
    V, F = icosphere(2)
    col = np.random.default_rng(0).integers(0, 256, (len(V), 3)).astype(np.uint8)
    for fmt, enc in (("ply", "binary_big_endian"), ("ply", "ascii"), ("stl", "binary"), ("stl", "ascii"),
                     ("obj", None), ("off", None)):
        path = tmp_path / f"s.{fmt}"
        write_shape(Shape(V, F, vertex_data={"color": col} if fmt == "ply" else {}), path, encoding=enc)
        a, b = read_shape(path), read_shape(open(path, "rb"), format=fmt)
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces), (fmt, enc)


def test_a_stream_that_goes_on_past_its_declared_size_is_refused():
    V, F = icosphere(1)
    data = binary_stl(V[F])
    with pytest.raises(InputError, match=f"goes on past the {len(data)} bytes its STL header declares"):
        read_shape(Endless(b"\x7f", prefix=data), format="stl")
    assert len(read_shape(io.BytesIO(data + b"\0" * 30), format="stl").faces) == 80  # a little is fine


def test_a_fifo_is_read_only_with_its_format(tmp_path):
    fifo = tmp_path / "pipe.ply"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="is a FIFO, not a regular file"):
        read_shape(fifo)  # refused before opening: opening a FIFO would block
    buf = io.BytesIO()
    write_shape(noisy_sphere(1), buf, format="ply")
    writer = threading.Thread(target=lambda: fifo.write_bytes(buf.getvalue()))
    writer.start()
    s = read_shape(fifo, format="ply")
    writer.join(10)
    assert np.array_equal(s.vertices, noisy_sphere(1).vertices)


def test_a_nul_byte_in_a_text_format_is_refused():
    with pytest.raises(InputError, match=r"not OBJ text: a NUL byte at offset 9"):
        read_bytes(b"v 0 0 0\nv\0 1 0 0\n", "obj")


# ---------------------------------------------------------------------------------------------------
# long names, read-only targets, link loops, files in the way
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("length", [241, 242, 248, 255])
def test_names_up_to_name_max_can_be_written(tmp_path, monkeypatch, length):
    seen = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (seen.append(a), real(a, b))[1])
    name = "M" * (length - 4) + ".ply"
    write_shape(noisy_sphere(0), tmp_path / name)
    assert len(read_shape(tmp_path / name).vertices) == 12 and os.listdir(tmp_path) == [name]
    tmp = os.path.basename(seen[0])
    assert tmp.startswith(".M") and tmp.endswith(".tmp") and len(tmp.encode()) <= 255


def test_a_long_multibyte_name_is_cut_at_a_character_boundary(tmp_path, monkeypatch):
    seen = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (seen.append(a), real(a, b))[1])
    name = "\u00e9" * 125 + ".ply"  # 254 bytes
    write_shape(noisy_sphere(0), tmp_path / name)
    tmp = os.path.basename(seen[0])
    assert os.listdir(tmp_path) == [name] and len(tmp.encode()) <= 255
    assert tmp.encode().decode("utf-8") == tmp  # no half of a character


def test_read_only_destination_is_refused_unless_forced(tmp_path, monkeypatch):
    out = tmp_path / "out.ply"
    out.write_bytes(b"keep")
    out.chmod(0o444)
    monkeypatch.setattr(smoothcli.io.atomic.os, "access", lambda *a, **k: False)  # as a non-root user sees it
    with pytest.raises(InputError, match=r"out\.ply: cannot write: permission denied \(the file is read-only\)$"):
        write_shape(noisy_sphere(0), out)
    assert out.read_bytes() == b"keep" and os.listdir(tmp_path) == ["out.ply"]
    with pytest.raises(PermissionError):
        with atomic_write(out, "w") as f:
            f.write("x")
    write_shape(noisy_sphere(0), out, force=True)
    assert len(read_shape(out).vertices) == 12 and (out.stat().st_mode & 0o777) == 0o444


_AS_NOBODY = """
import sys
from smoothcli.io import read_shape, write_shape
from smoothcli.errors import InputError
shape = read_shape(sys.argv[1])
try:
    write_shape(shape, sys.argv[2])
except InputError as e:
    print(e)
write_shape(shape, sys.argv[3])
print("written")
"""


@pytest.fixture
def shared_tmp():
    """A folder another user can reach (pytest's own is private to its user), removed afterwards."""
    d = tempfile.mkdtemp(prefix="smoothcli-ro-")
    try:
        yield pathlib.Path(d)
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.mark.skipif(not hasattr(os, "geteuid"), reason="POSIX permissions")
def test_read_only_destination_for_a_real_non_root_user(shared_tmp):
    tmp_path = shared_tmp
    src = tmp_path / "in.ply"
    write_shape(noisy_sphere(0), src)
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "protected.ply").write_bytes(b"keep")
    (ro / "protected.ply").chmod(0o444)
    for p in (tmp_path, ro):
        p.chmod(0o777)
    src.chmod(0o644)
    cmd = [sys.executable, "-c", _AS_NOBODY, str(src), str(ro / "protected.ply"), str(ro / "new.ply")]
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: cannot act as a normal user")
        cmd = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"] + cmd
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    parents = [tmp_path]
    while parents[-1] != parents[-1].parent:
        parents.append(parents[-1].parent)
    if os.geteuid() == 0 and not all(os.stat(p).st_mode & 0o001 for p in parents):
        pytest.skip("the temporary folder is not reachable by another user")
    if os.geteuid() == 0:  # the interpreter's packages may sit in a folder only root can read (a private venv)
        probe = subprocess.run(cmd[:4] + [sys.executable, "-c", "import numpy, smoothcli.io"], capture_output=True,
                               env=env, timeout=60)
        if probe.returncode != 0:
            pytest.skip("this interpreter's packages are not readable by another user")
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [f"{ro / 'protected.ply'}: cannot write: permission denied (the file is read-only)",
                                     "written"]
    assert (ro / "protected.ply").read_bytes() == b"keep"


def test_link_loops_and_files_in_the_way_are_named(tmp_path):
    (tmp_path / "a.ply").symlink_to(tmp_path / "b.ply")
    (tmp_path / "b.ply").symlink_to(tmp_path / "a.ply")
    with pytest.raises(InputError, match=r"a\.ply: too many levels of symbolic links$"):
        read_shape(tmp_path / "a.ply")
    with pytest.raises(InputError, match=r"a\.ply: cannot write: too many levels of symbolic links$"):
        write_shape(noisy_sphere(0), tmp_path / "a.ply")
    afile = tmp_path / "afile"
    afile.write_text("x")
    for target in (afile / "out.ply", afile / "sub" / "out.ply"):
        with pytest.raises(InputError, match=f"cannot write: the parent {afile} is not a directory$"):
            write_shape(noisy_sphere(0), target)
        with pytest.raises(InputError, match=f"cannot write: the parent {afile} is not a directory$"):
            make_parents(target)
        with pytest.raises(InputError, match=rf"no such file \(the parent {afile} is not a directory\)$"):
            read_shape(target)
    make_parents(tmp_path / "new" / "deeper" / "out.ply")
    assert (tmp_path / "new" / "deeper").is_dir()


def test_make_parents_goes_deeper_than_the_recursion_limit_and_refuses_a_path_past_path_max(tmp_path):
    depth = sys.getrecursionlimit() + 100  # os.makedirs recurses once a level: RecursionError here
    out = os.path.join(str(tmp_path), *["d"] * depth, "out.ply")
    assert len(out) < 4000
    make_parents(out)
    assert os.path.isdir(os.path.dirname(out))
    write_shape(noisy_sphere(0), out)
    assert read_shape(out).vertices.shape == noisy_sphere(0).vertices.shape
    os.unlink(out)
    folder = os.path.dirname(out)
    while folder != str(tmp_path):  # rmtree recurses too: remove the folders one level at a time
        os.rmdir(folder)
        folder = os.path.dirname(folder)
    too_deep = os.path.join(str(tmp_path), *["d"] * 2100, "out.ply")
    too_long = r"cannot write: the path is too long \(\d+ bytes; the system takes fewer than \d+\)$"
    with pytest.raises(InputError, match=too_long):
        make_parents(too_deep)
    assert os.listdir(tmp_path) == []  # refused before any folder is made


# ---------------------------------------------------------------------------------------------------
# which extensions a folder walk takes
# ---------------------------------------------------------------------------------------------------

def test_folders_take_meshes_and_xyz_while_txt_and_csv_need_naming():
    assert FOLDER_EXTENSIONS == (".ply", ".obj", ".stl", ".off", ".xyz")
    assert set(SUPPORTED_EXTENSIONS) - set(FOLDER_EXTENSIONS) == {".txt", ".csv"}
    assert format_of("notes.txt") == "txt" and format_of("pts.csv") == "csv"  # read when named
    fmt = register_format("pts2", [".pts2"], lambda d, n, **k: None, None, folder=False)
    try:
        assert ".pts2" in smoothcli.io.SUPPORTED_EXTENSIONS  # computed on access: registered ones too
        assert ".pts2" not in smoothcli.io.FOLDER_EXTENSIONS and not fmt.folder
        with pytest.raises(InputError, match="the pts2 format cannot be write"):
            write_shape(noisy_sphere(0), io.BytesIO(), format="pts2")
    finally:
        unregister_format("pts2")
    assert ".pts2" not in smoothcli.io.SUPPORTED_EXTENSIONS


def test_a_folder_walk_skips_notes_and_tables(tmp_path):
    from smoothcli.cli.batch import supported_files

    write_shape(noisy_sphere(0), tmp_path / "a.ply")
    write_shape(Shape(np.eye(3), lines=[np.arange(3)]), tmp_path / "curve.xyz")
    (tmp_path / "notes.txt").write_text("smoothed with -n 10\n")
    (tmp_path / "metrics.csv").write_text("candidate,volume_ratio\nout/a.ply,0.99\n")
    assert [os.path.basename(p) for p in supported_files(str(tmp_path))] == ["a.ply", "curve.xyz"]
    with pytest.raises(InputError, match=r"metrics\.csv: not a coordinate"):  # named, it is read: as points
        read_shape(tmp_path / "metrics.csv")
    (tmp_path / "survey.txt").write_text("0 0 0\n1 0 0\n1 1 0\n")
    assert read_shape(tmp_path / "survey.txt").lines[0].tolist() == [0, 1, 2]
