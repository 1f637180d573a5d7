"""STL: triangles, binary (float32, with per-triangle attribute bytes) or ASCII.

STL stores every triangle's three corners on their own, so reading welds them into shared vertices:
exactly equal coordinates always (keeping first-occurrence order), and on top of that corners closer
than a tolerance, so that smoothing has neighbours (CAD exporters write the "same" corner with
last-bit differences). The tolerance and the distances are computed on coordinates scaled by a power
of two, so that they neither overflow nor underflow at any magnitude, and a weld that would collapse
triangles is said (a warning), or refused when it would collapse them all. Writing triangulates
polygons as fans and recomputes the facet normals.

Telling the encodings apart: binary headers often start with "solid" too. A file is ASCII when it
starts with "solid", its first line (the solid's name, of any length) and the 4 KiB after it are
text, and a ``facet`` or ``endsolid`` keyword is there; anything else is binary. The facets of an ASCII
file are those between its "solid NAME" and "endsolid NAME" lines (a name may hold any words, "facet"
and "vertex" too). A file that looks like text with control bytes, but is no valid ASCII STL and whose
binary reading does not fit its size, is said to be neither. A binary file whose
size holds whole triangles beyond the count in its header is read to its size (the count is wrong,
a warning says so); a few bytes beyond the last triangle are ignored.
"""
from __future__ import annotations

import math
import re
import struct
import warnings
from dataclasses import dataclass, replace
from itertools import chain

import numpy as np

from smoothcli.errors import InputError, SmoothcliWarning
from smoothcli.io.polygons import face_arrays
from smoothcli.io.roundtrip import cells_unchanged, face_unit_normals, own_record, scale_exponent
from smoothcli.io.tokens import floats, newline_of
from smoothcli.mesh.shape import FileRecord, Shape

# STL welding: vertices closer than this fraction of the bounding-box diagonal are merged (on top of the
# exact-coordinate weld). CAD exporters write the "same" corner with last-bit differences (trimesh's
# featuretype.STL has corners 2.7e-16 apart), and an exact weld alone leaves those seams open; 1e-6 of
# the diagonal is far below any real edge length (a 10M-triangle scan has edges ~3e-4 of the diagonal).
DEFAULT_WELD_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False, kw_only=True)
class StlRecord(FileRecord):
    """An STL file's details: its 80-byte header (binary) or solid name (ASCII), the per-triangle
    attribute bytes (kept while the triangles are), and the weld tolerance that was applied."""

    format: str = "stl"
    header: bytes | None = None
    solid: str | None = None
    attributes: np.ndarray | None = None
    trailing_bytes: int = 0
    weld_tolerance: float = 0.0


_STL_DTYPE = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])

_STL_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", re.IGNORECASE)

_STL_FACET = re.compile(rb"facet\s+normal", re.IGNORECASE)
_STL_KEYWORD = re.compile(rb"facet|endsolid", re.IGNORECASE)
_STL_END = re.compile(rb"endsolid", re.IGNORECASE)
_STL_END_LINE = re.compile(rb"^[ \t\r\f\v]*endsolid", re.IGNORECASE | re.MULTILINE)
_AFTER_NAME = 4096  # how far past the solid's name an ASCII file must show a facet (or its end)
_CONTROL = bytes(b for b in range(32) if b not in b"\t\n\v\f\r")  # bytes that text does not hold


def _encoding(head, complete=True):
    """"ascii" or "binary" from the first bytes of a file (see the module notes); None when ``head``
    is a partial read too short to tell (``complete`` False). Of a complete file that starts like an
    ASCII one but holds control bytes, the binary reading must fit its size (else it is a damaged
    ASCII file, and read as one)."""
    text = head.lstrip()
    if len(text) < 5:
        return "binary" if complete or len(head) >= 84 else None
    if text[:5].lower() != b"solid":
        return "binary"
    line_end = head.find(b"\n")
    end = (line_end if line_end >= 0 else len(head)) + _AFTER_NAME
    if not complete and (line_end < 0 or len(head) < end):
        return None
    sample = head[:end]
    if not _STL_KEYWORD.search(sample, len(head) - len(text) + 5):
        return "binary"
    if len(sample.translate(None, _CONTROL)) == len(sample):
        return "ascii"
    # control bytes: binary records, unless a complete file is too short for the count it would have
    fits = len(head) >= 84 and 84 + 50 * struct.unpack_from("<I", head, 80)[0] <= len(head)
    return "binary" if fits or not complete else "ascii"


def needed_bytes(head, name):
    """The size of a binary STL from its header (84 + 50 per triangle); an ASCII one is read to its
    end (math.inf); None while the first bytes cannot tell."""
    kind = _encoding(head, complete=False)
    if kind is None or (kind == "binary" and len(head) < 84):
        return None
    return 84 + 50 * struct.unpack_from("<I", head, 80)[0] if kind == "binary" else math.inf


def read(data, name, *, format="stl", weld_tolerance=None, **_):
    """Triangles of a binary or ASCII STL, welded (see the module notes)."""
    size = len(data)
    if _encoding(data) == "ascii":
        try:
            return _read_stl_ascii(data, name, weld_tolerance)
        except InputError as e:  # text with control bytes: it may be a binary file cut short instead
            cut = _binary_cut_short(data)
            if cut is None or len(data[:84 + _AFTER_NAME].translate(None, _CONTROL)) == min(size, 84 + _AFTER_NAME):
                raise
            raise InputError(name, f"neither an ASCII STL ({e.problem}) nor a whole binary one ({cut})") from None
    if size < 84:
        raise InputError(name, f"too short for a binary STL ({size} bytes; the header alone is 84)")
    n_bin = struct.unpack_from("<I", data, 80)[0]
    cut = _binary_cut_short(data)
    if cut:
        raise InputError(name, cut)
    held, rest = divmod(size - 84, 50)
    if held > n_bin and rest == 0:  # whole triangles past the count: the count is wrong, not the data
        warnings.warn(f"{name}: the binary STL header says {n_bin} triangles but the file holds {held}; "
                      f"reading all {held}", SmoothcliWarning, stacklevel=2)
        n_bin = held
    elif size - 84 - 50 * n_bin >= 50:
        warnings.warn(f"{name}: {size - 84 - 50 * n_bin} bytes after the {n_bin} triangles the binary STL "
                      "header declares are ignored", SmoothcliWarning, stacklevel=2)
    if n_bin == 0:
        raise InputError(name, "no vertices (the STL has no triangles)")
    rec = np.frombuffer(data, _STL_DTYPE, n_bin, 84)
    with np.errstate(invalid="ignore"):  # NaN bit patterns are reported below, not warned about
        P = rec["v"].reshape(-1, 3).astype(np.float64)
    attr = rec["attr"].copy() if rec["attr"].any() else None
    record = StlRecord(encoding="binary", coord_dtype="float32", header=data[:80], attributes=attr,
                       trailing_bytes=size - 84 - 50 * n_bin)
    return _stl_shape(P, name, weld_tolerance, record)


def _ascii_body(data, first):
    """(start, end) of the facets of an ASCII STL: after its "solid NAME" line and before its last
    "endsolid NAME" line (None when there is none), so that a name holding "facet normal" or "vertex"
    adds nothing. A file on one line has its facets right after "solid"."""
    lead = len(data) - len(data.lstrip())
    line_end = data.find(b"\n", lead)
    start = lead + 5 if line_end < 0 else line_end + 1
    tail = max(start, len(data) - (4096 + len(first)))  # "endsolid NAME" ends the file
    ends = [m.start() for m in _STL_END_LINE.finditer(data, tail)] or [
        m.start() for m in _STL_END.finditer(data, tail)]
    return start, (ends[-1] if ends else None)


def _binary_cut_short(data):
    """What is missing from a binary STL whose header promises more triangles than its size holds,
    or None."""
    if len(data) < 84:
        return None
    n_bin = struct.unpack_from("<I", data, 80)[0]
    if 84 + 50 * n_bin <= len(data):
        return None
    return (f"truncated binary STL: the header says {n_bin} triangles ({84 + 50 * n_bin} bytes) "
            f"but the file has {len(data)} bytes")


def _read_stl_ascii(data, name, weld_tolerance):
    first = data.lstrip().split(b"\n", 1)[0].strip()
    start, end = _ascii_body(data, first)
    stop = len(data) if end is None else end
    nfac = len(_STL_FACET.findall(data, start, stop))
    coords = _STL_VERTEX.findall(data, start, stop)
    if nfac == 0:
        raise InputError(name, "no vertices (the ASCII STL has no facets)")
    if len(coords) != 3 * nfac:
        raise InputError(name, f"ASCII STL has {len(coords)} vertices for {nfac} facets (need 3 each)")
    if end is None:
        raise InputError(name, "truncated ASCII STL (no 'endsolid' at the end)")
    P = floats(list(chain.from_iterable(coords)), name, "vertex coordinate").reshape(-1, 3)
    solid = first[5:].strip().decode("utf-8", "replace")
    record = StlRecord(encoding="ascii", coord_dtype="float64", newline=newline_of(data), solid=solid)
    return _stl_shape(P, name, weld_tolerance, record)


def _stl_shape(P, name, weld_tolerance, record):
    if not np.isfinite(P).all():
        i = int(np.argmin(np.isfinite(P).all(axis=1)))
        raise InputError(name, f"triangle {i // 3} has a NaN or infinite coordinate")
    U, exact = _exact_weld(P)
    e = scale_exponent(U)  # tolerances and distances on U / 2^e: no overflow or underflow
    if weld_tolerance is None:
        Us = np.ldexp(U, -e) if e else U
        tol_scaled = DEFAULT_WELD_TOLERANCE * float(np.linalg.norm(Us.max(axis=0) - Us.min(axis=0)))
    else:
        tol_scaled = float(np.ldexp(weld_tolerance, -e))
    V, inverse = _near_weld(U, exact, tol_scaled, e, name)
    F = inverse.reshape(-1, 3)
    tol = float(np.ldexp(tol_scaled, e))
    if len(V) < len(U) and not _weld_keeps_the_mesh(exact.reshape(-1, 3), F, len(U), len(V), tol, name,
                                                    weld_tolerance is not None):
        V, F, tol = U, exact.reshape(-1, 3), 0.0  # the default tolerance would collapse it: exact only
    return Shape(V, F, [], {}, replace(record, weld_tolerance=tol))


def _degenerate(F):
    return (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])


def _weld_keeps_the_mesh(before, after, n_before, n_after, tol, name, explicit) -> bool:
    """Whether a tolerance weld may stand: one that makes some triangles degenerate is said (a
    warning); one that leaves none standing, or fewer than three vertices, would hand the filters a
    point instead of the mesh: refused for a tolerance the caller gave, else (the default, made huge
    by a stray far-away corner) replaced by the exact weld, with a warning."""
    collapsed = int((_degenerate(after) & ~_degenerate(before)).sum())
    if not collapsed:
        return True
    if n_after >= 3 and not _degenerate(after).all():
        warnings.warn(f"{name}: welding corners within {tol:.3g} collapsed {collapsed} of {len(after)} "
                      "triangles (their corners are closer than that)", SmoothcliWarning, stacklevel=4)
        return True
    what = f"welding corners within {tol:.3g} would collapse the mesh ({n_before} distinct vertices into {n_after})"
    if explicit:
        raise InputError(name, f"{what}: give a smaller weld tolerance (0: exact only)")
    warnings.warn(f"{name}: {what}; merged only identical corners", SmoothcliWarning, stacklevel=4)
    return False


def _exact_weld(P):
    """Equal points merged, in first-occurrence order: (the distinct points, each point's index)."""
    m = len(P)
    order = np.lexsort(P.T[::-1])
    Ps = P[order]
    new = np.ones(m, dtype=bool)
    new[1:] = (Ps[1:] != Ps[:-1]).any(axis=1)  # value comparison: -0.0 and 0.0 merge
    group = np.cumsum(new) - 1
    first = order[new]  # lexsort is stable: the group's first row is its earliest occurrence
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    inverse = np.empty(m, dtype=np.int64)
    inverse[order] = rank[group]
    return P[np.sort(first)], inverse


def _near_weld(U, inverse, tol, e, name):
    """Distinct points U merged further where they chain within ``tol`` (in units of 2^e), each
    cluster at its first point: (the merged points, each original point's merged index)."""
    if tol > 0 and len(U) > 1:
        label = _near_clusters(np.ldexp(U, -e) if e else U, tol, name)
        if label is not None:
            keep = np.flatnonzero(label == np.arange(len(U)))  # cluster representative: its first point
            remap = np.searchsorted(keep, label)
            return U[keep], remap[inverse]
    return U, inverse


_HASH = np.array([73856093, 19349663, 83492791, 2654435761], dtype=np.int64)


def _near_clusters(U, tol, name):
    """Label each point with the first point of its cluster (chains of points within tol), or None."""
    lo = U.min(axis=0)
    span = (U.max(axis=0) - lo) / tol
    if span.max() > 2.0 ** 40:  # tol below the coordinates' resolution: the exact weld was enough
        return None
    q = np.floor((U - lo) / tol).astype(np.int64)
    d = U.shape[1]
    mult = _HASH[:d] if d <= len(_HASH) else np.arange(1, d + 1, dtype=np.int64) * 1000003
    h = q @ mult  # wraps on overflow; collisions only add candidates, which the distance test drops
    order = np.argsort(h, kind="stable")
    hs = h[order]
    ii, jj = [], []
    budget = 50 * len(U) + 1_000_000
    offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * d, indexing="ij")).reshape(d, -1).T
    for o in offsets:
        target = h + o @ mult
        a = np.searchsorted(hs, target, "left")
        b = np.searchsorted(hs, target, "right")
        cnt = b - a
        total = int(cnt.sum())
        budget -= total
        if budget < 0:
            raise InputError(name, "the weld tolerance is too large for this mesh (it would merge most vertices)")
        if total == 0:
            continue
        i = np.repeat(np.arange(len(U)), cnt)
        j = order[np.repeat(a, cnt) + np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)]
        keep = i < j
        i, j = i[keep], j[keep]
        close = ((U[i] - U[j]) ** 2).sum(axis=1) <= tol * tol
        ii.append(i[close])
        jj.append(j[close])
    if not ii or sum(len(x) for x in ii) == 0:
        return None
    i, j = np.concatenate(ii), np.concatenate(jj)
    label = np.arange(len(U))
    while True:  # min-label propagation with pointer jumping: converges in a few rounds
        low = np.minimum(label[i], label[j])
        nxt = label.copy()
        np.minimum.at(nxt, i, low)
        np.minimum.at(nxt, j, low)
        nxt = nxt[nxt]
        if np.array_equal(nxt, label):
            return label
        label = nxt


def _triangulate(faces) -> np.ndarray:
    """Fan triangulation (t, 3) of polygons, in face order (face i's triangles stay together)."""
    flat, counts = face_arrays(faces)
    if len(counts) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    if (counts == counts[0]).all():
        f = flat.reshape(-1, int(counts[0]))
        k = f.shape[1]
        if k == 3:
            return f
        parts = [np.stack([f[:, 0], f[:, j], f[:, j + 1]], axis=1) for j in range(1, k - 1)]
        return np.stack(parts, axis=1).reshape(-1, 3)
    starts = np.cumsum(counts) - counts
    ntri = counts - 2
    face = np.repeat(np.arange(len(counts)), ntri)
    j = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    s = starts[face]
    return np.stack([flat[s], flat[s + j], flat[s + j + 1]], axis=1)


def write(shape, name, *, format="stl", encoding=None):
    """Binary (default, or the source's encoding) or ASCII STL of the shape's (fan) triangles."""
    V = np.asarray(shape.vertices, dtype=np.float64)
    if V.shape[1] != 3:
        raise InputError(name, f"STL holds 3-D triangles, not {V.shape[1]}-D vertices")
    if not len(shape.faces):
        raise InputError(name, f"STL holds triangles only: cannot write a {shape.kind}")
    if shape.lines:
        raise InputError(name, "STL holds triangles only: this shape also has polylines")
    record = own_record(shape, StlRecord)
    enc = encoding or (record.encoding if record else None) or "binary"
    enc = "binary" if enc.startswith("binary") else enc
    if enc not in ("ascii", "binary"):
        raise InputError(name, f"unknown STL encoding '{enc}' (ascii or binary)")
    tri = _triangulate(shape.faces)
    fn = face_unit_normals(V, tri)
    if enc == "binary":
        with np.errstate(over="ignore"):
            fits = np.isfinite(V.astype(np.float32)).all()
        if not fits:
            raise InputError(name, "binary STL stores float32: coordinates beyond +-3.4e38 do not fit "
                                   "(write ASCII STL or PLY)")
        rec = np.zeros(len(tri), dtype=_STL_DTYPE)
        rec["normal"] = fn
        rec["v"] = V[tri]
        attr = record.attributes if record else None
        if attr is not None and len(attr) == len(tri) and cells_unchanged(shape):
            rec["attr"] = attr
        header = (record.header if record else None) or b"binary STL written by smoothcli"
        header = header[:80].ljust(80, b" ")
        return [header, struct.pack("<I", len(tri)), rec.view(np.uint8)]
    nl = record.newline if record else "\n"
    solid = record.solid if record and record.solid is not None else "smoothcli"
    vals = np.concatenate([fn, V[tri].reshape(-1, 9)], axis=1)
    facet = (f"  facet normal %s %s %s{nl}    outer loop{nl}" + f"      vertex %s %s %s{nl}" * 3
             + f"    endloop{nl}  endfacet{nl}")
    body = (facet.replace("%s", "%r") * len(tri)) % tuple(vals.ravel().tolist())
    return [f"solid {solid}{nl}{body}endsolid {solid}{nl}".encode("utf-8")]
