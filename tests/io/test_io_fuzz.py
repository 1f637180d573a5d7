"""Fuzz the readers: mutated bytes of valid files give a Shape or an InputError, never anything else.

Every case runs under a time guard (a hang fails the test) and a memory guard (no input may make a
reader allocate far more than the file's own size). A shape that loads must be valid (finite
vertices, faces of at least 3 corners, indices in range) and must write back in its own format.
Seeded and bounded: a few hundred cases in a few seconds."""
import contextlib
import io
import os
import re
import signal
import struct
import tracemalloc
import warnings

import numpy as np
import pytest
from conftest import SHARED_MESHES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smoothcli.errors import InputError, SmoothcliWarning
from smoothcli.io import read_shape, write_shape
from smoothcli.mesh.shape import Shape

SHARED = os.path.abspath(SHARED_MESHES)
SMALL_SHARED = ["joined_tetrahedra.obj", "degenerated.obj", "suzanne.obj", "horse_quad.obj",
                "featuretype.stl", "bunny_small.off", "korita-zbevnica_polyline.obj"]


class Hang(Exception):
    pass


@contextlib.contextmanager
def time_guard(seconds):
    def alarm(*_):
        raise Hang(f"no answer within {seconds} s")
    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def check_shape(shape):
    V = shape.vertices
    assert isinstance(V, np.ndarray) and V.dtype == np.float64 and V.ndim == 2
    n, d = V.shape
    assert n >= 1 and d >= 2 and np.isfinite(V).all()
    faces = shape.faces
    if isinstance(faces, np.ndarray):
        assert faces.ndim == 2 and (len(faces) == 0 or faces.shape[1] >= 3)
        flat = faces.ravel()
    else:
        assert all(len(f) >= 3 for f in faces)
        flat = np.concatenate(faces) if len(faces) else np.zeros(0, dtype=np.int64)
    assert flat.dtype.kind == "i" and (len(flat) == 0 or (flat.min() >= 0 and flat.max() < n))
    for ln in shape.lines:
        assert len(ln) >= 2 and ln.min() >= 0 and ln.max() < n


def same_cells(a, b):
    fa = [np.asarray(f).tolist() for f in a.faces]
    fb = [np.asarray(f).tolist() for f in b.faces]
    return fa == fb and [ln.tolist() for ln in a.lines] == [ln.tolist() for ln in b.lines]


def feed(data, fmt, keep=False):
    """'shape' or 'error' (with ``keep``: the shape or the message too); anything else raises and
    fails the test. A shape that loads must write back in its own format and read back identical."""
    tracemalloc.start()
    try:
        with time_guard(5), warnings.catch_warnings():
            warnings.simplefilter("ignore", SmoothcliWarning)  # notes for the user (a wrong STL count...)
            warnings.simplefilter("error", RuntimeWarning)  # numpy's noise never reaches the user
            try:
                shape = read_shape(io.BytesIO(data), format=fmt)
            except InputError as e:
                msg = str(e)
                assert "\n" not in msg and msg.startswith("<stdin>: ") and len(msg) > 10, msg
                return ("error", msg) if keep else "error"
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 200 * len(data) + 8_000_000, f"{peak} bytes traced for a {len(data)}-byte input"
    check_shape(shape)
    with time_guard(5), warnings.catch_warnings():
        warnings.simplefilter("ignore", SmoothcliWarning)
        warnings.simplefilter("error", RuntimeWarning)
        out = io.BytesIO()
        write_shape(shape, out, format=fmt)  # what a reader accepts, the writer gives back
        again = read_shape(io.BytesIO(out.getvalue()), format=fmt)
    assert np.array_equal(again.vertices, shape.vertices) and same_cells(again, shape)
    return ("shape", shape) if keep else "shape"


# ---------------------------------------------------------------------------------------------------
# valid files to mutate
# ---------------------------------------------------------------------------------------------------

def grid(n=4):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    V = np.stack([i.ravel(), j.ravel(), np.sin(i.ravel() * 0.7) * 0.3], 1).astype(float) / 3
    a = (i[:-1, :-1] * n + j[:-1, :-1]).ravel()
    tris = np.concatenate([np.stack([a, a + n, a + n + 1], 1), np.stack([a, a + n + 1, a + 1], 1)])
    return V, tris, a


def base_files():
    V, tris, a = grid()
    n = len(V)
    rng = np.random.default_rng(0)
    col = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    quads = [np.array([x, x + 4, x + 5, x + 1]) for x in a[:4].tolist()]
    mixed = Shape(V, quads + [t for t in tris[4:]])
    files = {}
    obj = io.BytesIO()
    write_shape(Shape(V, tris, vertex_data={"color": col}), obj, format="obj")
    obj_text = (b"# fuzz\nmtllib m.mtl\no grid\n" + obj.getvalue() + b"vt 0 0\nvt 1 0\nvt 1 1\n"
                b"vn 0 0 1\nusemtl a\ns 1\nf 1/1/1 2/2/1 3/3/1\nf -1//1 -2//1 -3//1\nl 1 2 3 1\n")
    files["grid.obj"] = ("obj", obj_text)
    coloured = Shape(mixed.vertices, mixed.faces, vertex_data={"color": col})
    for enc, name in (("ascii", "ascii.ply"), ("binary_little_endian", "le.ply"),
                      ("binary_big_endian", "be.ply")):
        b = io.BytesIO()
        write_shape(coloured, b, format="ply", encoding=enc)
        files[name] = ("ply", b.getvalue())
    b = io.BytesIO()
    write_shape(Shape(V, lines=[np.arange(n)]), b, format="ply")
    files["edges.ply"] = ("ply", b.getvalue())
    for enc in ("binary", "ascii"):
        b = io.BytesIO()
        write_shape(Shape(V, tris), b, format="stl", encoding=enc)
        files[f"{enc}.stl"] = ("stl", b.getvalue())
    b = io.BytesIO()
    write_shape(Shape(mixed.vertices, mixed.faces, vertex_data={"color": col}), b, format="off")
    files["grid.off"] = ("off", b"# comment\n" + b.getvalue())
    b = io.BytesIO()
    write_shape(Shape(V, lines=[np.arange(8), np.concatenate([np.arange(8, 16), [8]])]), b, format="xyz")
    files["pts.xyz"] = ("xyz", b.getvalue())
    # the traps of round two: a binary STL whose header starts with "solid" (and mentions facets) with
    # trailing bytes, an ASCII STL with a 5,000-character name, comments on every OBJ line, OFF counts
    # over several lines, a point list with a Latin-1 header
    b = io.BytesIO()
    write_shape(Shape(V, tris), b, format="stl", encoding="binary")
    files["solid_header.stl"] = ("stl", b"solid part; facets follow".ljust(80, b" ") + b.getvalue()[80:] + b"\n\0\1")
    b = io.BytesIO()
    write_shape(Shape(V, tris), b, format="stl", encoding="ascii")
    files["long_name.stl"] = ("stl", b.getvalue().replace(b"smoothcli", b"n" * 5000))
    files["comments.obj"] = ("obj", b"".join(ln + b" # c\n" for ln in obj.getvalue().splitlines()))
    b = io.BytesIO()
    write_shape(mixed, b, format="off")
    head, counts, rest = b.getvalue().split(b"\n", 2)
    split = counts.replace(b" ", b"\n# the counts, one a line\n")
    files["split_counts.off"] = ("off", head + b"\n" + split + b"\n" + rest)
    files["latin1.xyz"] = ("xyz", "# relev\xe9\n".encode("latin-1") + files["pts.xyz"][1])
    return files


SPECIAL = [b"\n", b" ", b"/", b"-", b"#", b".", b"\0", b"e", b"nan", b"99999999999999999999", b"-1", b"1e999",
           b"0", b"end_header\n", b"element vertex 4000000000\n", b"f 1 2\n", b"facet normal"]


def mutate(data, rng):
    data = bytearray(data)
    kind = int(rng.integers(0, 7))
    n = len(data)
    if kind == 0:  # bit flips
        for _ in range(int(rng.integers(1, 9))):
            i = int(rng.integers(0, n))
            data[i] ^= 1 << int(rng.integers(0, 8))
    elif kind == 1:  # truncation
        del data[int(rng.integers(0, n)):]
    elif kind == 2:  # inserted junk
        i = int(rng.integers(0, n + 1))
        data[i:i] = rng.integers(0, 256, int(rng.integers(1, 65)), dtype=np.uint8).tobytes()
    elif kind == 3:  # a range deleted
        i = int(rng.integers(0, n))
        del data[i:i + int(rng.integers(1, 200))]
    elif kind == 4:  # a range duplicated
        i = int(rng.integers(0, n))
        j = min(n, i + int(rng.integers(1, 200)))
        data[j:j] = data[i:j]
    elif kind == 5:  # a token-like insertion
        i = int(rng.integers(0, n + 1))
        data[i:i] = SPECIAL[int(rng.integers(0, len(SPECIAL)))]
    else:  # a run of bytes overwritten with one value
        i = int(rng.integers(0, n))
        data[i:i + int(rng.integers(1, 16))] = bytes([int(rng.integers(0, 256))]) * int(rng.integers(1, 16))
    return bytes(data)


FILES = base_files()


@pytest.mark.parametrize("name", sorted(FILES))
def test_mutated_generated_files(name):
    fmt, data = FILES[name]
    assert feed(data, fmt) == "shape"  # the unmutated file is valid
    rng = np.random.default_rng(sum(name.encode()))
    outcomes = [feed(mutate(data, rng), fmt) for _ in range(30)]
    # the mutations reach the error paths, and the round trip of what still reads
    assert "error" in outcomes and "shape" in outcomes, outcomes


@pytest.mark.skipif(not os.path.isdir(SHARED), reason="../shared/meshes is absent (fresh clone); "
                                                      "the generated files above cover the same readers")
@pytest.mark.parametrize("name", SMALL_SHARED)
def test_mutated_shared_meshes(name):
    path = os.path.join(SHARED, name)
    if not os.path.exists(path):
        pytest.skip(f"{name} is not in ../shared/meshes")
    data = open(path, "rb").read()
    fmt = name.rsplit(".", 1)[1]
    assert feed(data, fmt) == "shape"
    rng = np.random.default_rng(sum(name.encode()))
    for _ in range(12):
        feed(mutate(data, rng), fmt)  # a shape that reads back identical, or a one-line error


def binary_triangles(count, body):
    """What a binary STL holds: its count, or every whole record when they are more than it says."""
    held, rest = divmod(len(body), 50)
    return held if held > count and rest == 0 else count


# Fixed headers, each with what a shape read from it must hold whatever the body: the reader neither
# invents nor drops the records the header declares.
PREFIXES = {
    "ply": [(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
             b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n",
             lambda s, body: s.vertices.shape == (3, 3) and len(s.faces) == 1 and not s.lines),
            (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nelement edge 2\n"
             b"property int vertex1\nproperty int vertex2\nend_header\n",
             lambda s, body: s.vertices.shape == (3, 2) and len(s.segments()) == 2 and not len(s.faces))],
    "obj": [(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n",
             lambda s, body: s.vertices[:3].tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]])],
    "off": [(b"OFF\n3 1 0\n", lambda s, body: len(s.vertices) == 3 and len(s.faces) == 1),
            (b"OFF\n3\n1\n", lambda s, body: len(s.vertices) == 3 and len(s.faces) == 1)],
    "stl": [(b"solid x\n",
             lambda s, body: len(s.faces) == len(re.findall(rb"facet\s+normal", body, re.IGNORECASE))),
            (b"\0" * 80 + struct.pack("<I", 2), lambda s, body: len(s.faces) == binary_triangles(2, body)),
            (b"solid binary, facets".ljust(80, b"\0") + struct.pack("<I", 2),  # a binary header saying "solid"
             lambda s, body: len(s.faces) == binary_triangles(2, body)
             or len(s.faces) == len(re.findall(rb"facet\s+normal", body, re.IGNORECASE)))],
    "xyz": [(b"", lambda s, body: len(s.vertices) <= body.count(b"\n") + 1)],
}


TOKENS = [b"0", b"1", b"2", b"-1", b"3", b" ", b"\n", b"/", b"1.5", b"nan", b"f", b"v", b"l", b"vertex",
          b"facet normal", b"endsolid", b"\x03", b"\x00\x00\x80\x7f", b"#"]


@given(fmt=st.sampled_from(sorted(PREFIXES)), which=st.integers(0, 1),
       body=st.one_of(st.binary(max_size=300), st.lists(st.sampled_from(TOKENS), max_size=60).map(b"".join)))
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_headers_with_arbitrary_bodies(fmt, which, body):
    prefix, holds = PREFIXES[fmt][which % len(PREFIXES[fmt])]
    outcome, result = feed(prefix + body, fmt, keep=True)
    assert outcome == "error" or holds(result, body), (fmt, prefix + body)


# ---------------------------------------------------------------------------------------------------
# the layouts of round two, generated from random meshes: read back exactly, or a one-line error
# ---------------------------------------------------------------------------------------------------

LAYOUTS = settings(max_examples=40, deadline=None, database=None,
                   suppress_health_check=[HealthCheck.too_slow])


@st.composite
def random_meshes(draw, polygons=False, float32=False):
    """(V, faces): 5..16 vertices of any magnitude at least half a unit apart in units of their spacing (no
    STL weld can merge two), every one used, numbered in the order the faces first visit them (as an STL
    reader numbers them); triangles, or with ``polygons`` also quads and pentagons; ``float32``: values a
    binary STL holds exactly."""
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    n = draw(st.integers(5, 16))
    cells = rng.choice(6 ** 3, n, replace=False)  # distinct points of a 6x6x6 grid, jittered by < 1/4
    V = np.stack(np.unravel_index(cells, (6, 6, 6)), axis=1) + rng.uniform(-0.24, 0.24, (n, 3)) - 2.5
    V = V * 2.0 ** draw(st.integers(-60, 60))
    if float32:
        V = V.astype(np.float32).astype(np.float64)
    sizes = rng.choice([3, 4, 5], draw(st.integers(1, 2 * n))) if polygons else np.full(draw(st.integers(1, 2 * n)), 3)
    faces = [rng.choice(n, k, replace=False) for k in sizes.tolist()]
    first = dict.fromkeys(np.concatenate(faces).tolist())  # vertices in order of first use
    order = np.array(list(first))
    new = np.empty(n, dtype=np.int64)
    new[order] = np.arange(len(order))
    return V[order], [new[f] for f in faces]


def encoded(V, faces, fmt, **kw):
    b = io.BytesIO()
    write_shape(Shape(V, faces), b, format=fmt, **kw)
    return b.getvalue()


def assert_reads_exactly(data, fmt, V, faces):
    outcome, shape = feed(data, fmt, keep=True)
    assert outcome == "shape", shape
    assert shape.vertices.tobytes() == np.ascontiguousarray(V, dtype=np.float64).tobytes()  # bit for bit
    assert [np.asarray(f).tolist() for f in shape.faces] == [f.tolist() for f in faces]
    return shape


def assert_one_line_error(data, fmt, *words):
    outcome, msg = feed(data, fmt, keep=True)
    assert outcome == "error", "a corrupted file was read"
    assert all(w in msg for w in words), msg
    return msg


NAME_TEXT = st.lists(st.sampled_from(list("abc XYZ 019.-_:;#/\t") + [
    "facet", "facet normal 0 0 1 ", "vertex 1 2 3 ", "endsolid", "outer loop", "solid"]), max_size=30).map("".join)


@given(mesh=random_meshes(float32=True), name=NAME_TEXT, trailing=st.binary(max_size=49))
@LAYOUTS
def test_binary_stl_whose_header_says_solid_reads_exactly(mesh, name, trailing):
    V, faces = mesh
    body = encoded(V, faces, "stl", encoding="binary")[80:]
    header = ("solid " + name).encode()[:80].ljust(80, b" ")
    assert_reads_exactly(header + body + trailing, "stl", V, faces)  # a few bytes past the last triangle


@given(mesh=random_meshes(), name=st.lists(NAME_TEXT, min_size=1, max_size=80).map("".join),
       length=st.integers(0, 6000))
@LAYOUTS
def test_ascii_stl_with_a_long_solid_name_reads_exactly(mesh, name, length):
    V, faces = mesh
    name = (name * (length // max(1, len(name)) + 1))[:length].replace("\t", " ")
    data = encoded(V, faces, "stl", encoding="ascii").replace(b"smoothcli", name.encode())
    assert_reads_exactly(data, "stl", V, faces)


@given(mesh=random_meshes(float32=True), solid=st.booleans(), off_by=st.sampled_from([-1, 1]),
       trailing=st.binary(max_size=49))
@LAYOUTS
def test_binary_stl_count_one_short_reads_every_triangle_and_one_long_is_an_error(mesh, solid, off_by, trailing):
    V, faces = mesh
    data = bytearray(encoded(V, faces, "stl", encoding="binary"))
    if solid:
        data[:80] = b"solid with facets".ljust(80, b" ")
    struct.pack_into("<I", data, 80, len(faces) + off_by)
    data = bytes(data) + trailing
    if off_by == 1:  # the triangles the header promises are not there
        assert_one_line_error(data, "stl", f"truncated binary STL: the header says {len(faces) + 1} triangles "
                                           f"({84 + 50 * (len(faces) + 1)} bytes) but the file has {len(data)} bytes")
        return
    if not trailing:  # whole records past the count: all of them are read, and a warning says so
        with pytest.warns(SmoothcliWarning, match=f"header says {len(faces) - 1} triangles but the file holds "
                                                  f"{len(faces)}; reading all {len(faces)}"):
            read_shape(io.BytesIO(data), format="stl")
        assert_reads_exactly(data, "stl", V, faces)
    elif len(faces) == 1:  # the header's count is 0: no triangles
        assert_one_line_error(data, "stl", "no vertices (the STL has no triangles)")
    else:  # the count and the size disagree (the extra bytes may be junk): the count holds, never silently
        with pytest.warns(SmoothcliWarning, match=f"{50 + len(trailing)} bytes after the {len(faces) - 1} triangles"):
            shape = read_shape(io.BytesIO(data), format="stl")
        assert len(shape.faces) == len(faces) - 1


COMMENT = st.text(st.sampled_from("abc 019.-#/v f\t"), max_size=30)


@given(mesh=random_meshes(polygons=True), comments=st.lists(COMMENT, min_size=1, max_size=40),
       every=st.booleans(), space=st.sampled_from(["", " ", "\t", "  "]), crlf=st.booleans())
@LAYOUTS
def test_obj_with_trailing_comments_reads_exactly(mesh, comments, every, space, crlf):
    V, faces = mesh
    lines = encoded(V, faces, "obj").split(b"\n")
    out = []
    for i, line in enumerate(lines):  # on every v and f line, or on every other one
        if line and (every or i % 2):
            line += (space + "#" + comments[i % len(comments)]).encode()
        out.append(line)
    data = (b"\r\n" if crlf else b"\n").join(out)
    assert_reads_exactly(data, "obj", V, faces)


@given(mesh=random_meshes(polygons=True), comment=COMMENT, which=st.integers(0, 10 ** 6),
       damage=st.sampled_from(["drop a coordinate", "a bad number", "index past the end"]))
@LAYOUTS
def test_obj_with_comments_and_one_damaged_line_is_a_one_line_error(mesh, comment, which, damage):
    V, faces = mesh
    lines = encoded(V, faces, "obj").rstrip(b"\n").split(b"\n")
    kind = b"f " if damage == "index past the end" else b"v "
    rows = [i for i, ln in enumerate(lines) if ln.startswith(kind)]
    i = rows[which % len(rows)]
    toks = lines[i].split()
    if damage == "drop a coordinate":
        toks = toks[:-1]
    elif damage == "a bad number":
        toks[-1] += b".5.5"
    else:
        toks[-1] = str(len(V) + 1).encode()
    lines[i] = b" ".join(toks)
    data = b"\n".join(ln + b" #" + comment.encode() for ln in lines) + b"\n"
    assert_one_line_error(data, "obj", {"drop a coordinate": "fewer than 3 coordinates",
                                        "a bad number": "vertex coordinate",
                                        "index past the end": f"refers to vertex {len(V) + 1}, outside the "
                                                              f"{len(V)} vertices"}[damage])


def off_relayout(data, rng, comment):
    """The same OFF with its counts over one to three lines (or on the OFF line; the edge count left
    out or not), comment lines and blank lines between any two lines, comments after some of them,
    and CRLF line ends or not."""
    head, counts, rest = data.split(b"\n", 2)
    toks = counts.split()[:2] if rng.random() < 0.3 else counts.split()
    cut = sorted(rng.choice(np.arange(1, len(toks)), int(rng.integers(0, len(toks))), replace=False).tolist())
    parts = [b" ".join(toks[a:b]) for a, b in zip([0] + cut, cut + [len(toks)], strict=True)]
    lines = ([head + b" " + parts[0]] + parts[1:]) if rng.random() < 0.3 else [head] + parts
    lines += rest.rstrip(b"\n").split(b"\n")
    out = [b"# " + comment] if rng.random() < 0.2 else []
    for j, line in enumerate(lines):
        if j and rng.random() < 0.3:
            out.append(rng.choice([b"", b"   ", b"#" + comment, b"\t# " + comment]))
        out.append(line + (b" # " + comment if rng.random() < 0.3 else b""))
    nl = b"\r\n" if rng.random() < 0.2 else b"\n"
    return nl.join(out) + nl


@given(mesh=random_meshes(polygons=True), seed=st.integers(0, 2 ** 32 - 1), comment=COMMENT.map(str.encode))
@LAYOUTS
def test_off_with_counts_over_lines_comments_and_blank_lines_reads_exactly(mesh, seed, comment):
    V, faces = mesh
    data = off_relayout(encoded(V, faces, "off"), np.random.default_rng(seed), comment)
    assert_reads_exactly(data, "off", V, faces)


@given(mesh=random_meshes(polygons=True), seed=st.integers(0, 2 ** 32 - 1), comment=COMMENT.map(str.encode),
       which=st.sampled_from([0, 1]), off_by=st.sampled_from([-1, 1]))
@LAYOUTS
def test_off_with_a_count_one_off_is_a_one_line_error(mesh, seed, comment, which, off_by):
    V, faces = mesh
    data = encoded(V, faces, "off")
    head, counts, rest = data.split(b"\n", 2)
    c = counts.split()
    c[which] = str(int(c[which]) + off_by).encode()
    data = off_relayout(head + b"\n" + b" ".join(c) + b"\n" + rest, np.random.default_rng(seed), comment)
    assert_one_line_error(data, "off")
