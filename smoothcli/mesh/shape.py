"""The in-memory shape that readers return and writers take.

A ``Shape`` is vertices plus connectivity plus what a writer needs to give the file back as it came
(per-vertex properties, and a :class:`FileRecord` of the file's encoding, precision and layout). The
engine never sees it: it works on ``(V, cells)`` arrays, and ``Shape.cells()`` gives exactly that."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True, eq=False, kw_only=True)
class FileRecord:
    """What a reader learnt about a file that a writer of the same format needs for a faithful round
    trip. Each format has its own subclass (``smoothcli.io.ply.PlyRecord``, ...) with its details.

    Attributes
    ----------
    format : str
        The format's name (``"ply"``, ``"obj"``, ...).
    encoding : str
        ``"ascii"``, ``"binary"`` (STL), ``"binary_little_endian"`` or ``"binary_big_endian"`` (PLY).
    coord_dtype : str
        ``"float64"`` or ``"float32"``: the precision of the file's coordinates, which a writer keeps.
    newline : str
        The line ending of a text file (``"\\n"`` or ``"\\r\\n"``).
    source : str or None
        The path read (``"<stdin>"`` for a stream).
    cells : tuple or None
        ``(faces, lines)`` as read: format details tied to the connectivity (OBJ's verbatim lines, PLY
        face properties, STL attributes) are written back only while the connectivity is unchanged.

    Examples
    --------
    >>> FileRecord(format="obj").encoding, FileRecord(format="stl", encoding="binary").coord_dtype
    ('ascii', 'float64')
    """

    format: str
    encoding: str = "ascii"
    coord_dtype: str = "float64"
    newline: str = "\n"
    source: str | None = None
    cells: tuple | None = None


@dataclass(eq=False)
class Shape:
    """Vertices and connectivity of a mesh, a set of polylines, or a point set.

    Attributes
    ----------
    vertices : (n, d) float64 array
    faces : (m, k) int64 array when every face has k corners, else a list of 1-D int64 arrays
        (polygons, k >= 3), or an empty (0, 3) array.
    lines : list of 1-D int64 arrays
        Polylines as vertex index sequences; a closed polyline repeats its first index at the end.
    vertex_data : dict of name -> (n, ...) array
        Other per-vertex properties (colours, quality, ...), written back unchanged.
    record : FileRecord or None
        The source file's details for a faithful round trip (None for a shape built in code: it is
        written in the format's plain form).
    """

    vertices: np.ndarray
    faces: object = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    lines: list = field(default_factory=list)
    vertex_data: dict = field(default_factory=dict)
    record: FileRecord | None = None
    # (faces, lines, n, Cells) of connectivity(): one list shared with the with_vertices copies
    _connectivity: list = field(default_factory=list, init=False, repr=False)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def kind(self) -> str:
        """'triangle mesh', 'polygon mesh', 'curve' or 'points'."""
        if self.n_faces:
            if isinstance(self.faces, np.ndarray) and self.faces.shape[1] == 3:
                return "triangle mesh"
            return "polygon mesh"
        if self.lines:
            return "curve"
        return "points"

    def segments(self) -> np.ndarray:
        """The polylines as an (s, 2) array of consecutive index pairs."""
        parts = [np.stack([ln[:-1], ln[1:]], axis=1) for ln in self.lines if len(ln) >= 2]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros((0, 2), dtype=np.int64)

    def cells(self):
        """Connectivity in the engine's form: faces, segments, or a list holding both."""
        if not self.lines:
            return self.faces
        segs = self.segments()
        if not self.n_faces:
            return segs
        return list(self.faces) + list(segs)

    def connectivity(self):
        """:meth:`cells` as checked :class:`~smoothcli.mesh.cells.Cells`, built once and shared with the
        copies :meth:`with_vertices` makes: a filter run and the metrics of its output then find its
        edges, closedness and triangles once (rebuilt if ``faces`` or ``lines`` is replaced).

        Examples
        --------
        >>> s = Shape(np.zeros((3, 3)), np.array([[0, 1, 2]]))
        >>> s.connectivity() is s.with_vertices(np.ones((3, 3))).connectivity()
        True
        """
        from smoothcli.mesh.cells import as_cells

        for faces, lines, n, cells in self._connectivity:
            if faces is self.faces and lines is self.lines and n == len(self.vertices):
                return cells
        cells = as_cells(self.cells(), len(self.vertices))
        self._connectivity[:] = [(self.faces, self.lines, len(self.vertices), cells)]
        return cells

    def with_vertices(self, vertices) -> "Shape":
        """A new shape with the same connectivity, properties and format, and other positions."""
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.shape != self.vertices.shape:
            raise ValueError(f"vertices of shape {vertices.shape} do not match {self.vertices.shape}")
        out = replace(self, vertices=vertices)
        out._connectivity = self._connectivity  # the same connectivity: its Cells is shared
        return out
