"""What a faithful rewrite needs: the source file's record when it is of the format being written,
whether the connectivity is still the one read, and normals recomputed from the new positions."""
from __future__ import annotations

import numpy as np

from smoothcli.io.polygons import face_arrays
from smoothcli.mesh.geometry import face_area_vectors, scale_exponent, unit_rows, unit_scaled, vertex_normals  # noqa: F401  (scale_exponent, unit_scaled: the io modules' names)


def own_record(shape, record_type):
    """The shape's record when it came from a file of this kind (an instance of ``record_type``),
    else None: details of another format never leak into a write."""
    record = shape.record
    return record if isinstance(record, record_type) else None


def rows_scaled(A) -> np.ndarray:
    """Each row of A scaled by the power of two that brings its largest magnitude into [0.5, 1)
    (zero rows unchanged): the rows' directions, exactly, without overflow or underflow in their
    squared lengths."""
    A = np.asarray(A, dtype=np.float64)
    if not A.size:
        return A
    e = np.frexp(np.abs(A).max(axis=1))[1]
    return np.ldexp(A, -e[:, None])


def face_unit_normals(V, faces) -> np.ndarray:
    """Unit normals of faces (zero for degenerate ones) at any magnitude of V: those of
    :func:`smoothcli.mesh.geometry.face_normals`, whose squares would overflow beyond about 1e77
    and underflow below 1e-77."""
    return unit_rows(rows_scaled(face_area_vectors(unit_scaled(V), faces)))


def fresh_normals(shape, old=None):
    """Recomputed vertex normals; where undefined (isolated vertices, no faces) the old ones stay."""
    V = np.asarray(shape.vertices, dtype=np.float64)
    if V.shape[1] != 3 or len(shape.faces) == 0:
        return old
    N = vertex_normals(unit_scaled(V), shape.faces)
    if old is not None and old.shape == N.shape:
        undefined = ~N.any(axis=1)
        if undefined.any():
            N[undefined] = np.asarray(old, dtype=np.float64)[undefined]
    return N


def cells_unchanged(shape) -> bool:
    """True when the shape still has the faces and lines it was read with (template writes apply)."""
    ref = shape.record.cells if shape.record is not None else None
    if ref is None:
        return False
    faces, lines = ref
    if not _same(shape.faces, faces):
        return False
    if shape.lines is lines:
        return True
    return len(shape.lines) == len(lines) and all(
        np.array_equal(a, b) for a, b in zip(shape.lines, lines, strict=True))


def _same(a, b) -> bool:
    if a is b:
        return True
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b)
    if len(a) != len(b):
        return False
    fa, ca = face_arrays(a)
    fb, cb = face_arrays(b)
    return np.array_equal(ca, cb) and np.array_equal(fa, fb)
