"""Neighbour weights on an edge pattern: uniform, distance, gaussian and cotangent, and their clamping.

Weights (``w_ij`` for an edge ``ij`` of length ``d_ij``):

- ``uniform``: 1 (the umbrella operator; Taubin 1995, trimesh, Open3D).
- ``distance``: ``1 / d_ij`` (Fujiwara), with ``d_ij`` floored at ``1e-12`` x the mean edge length.
- ``gaussian``: ``exp(-d_ij^2 / (2 sigma^2))``, ``sigma`` the mean edge length unless given.
- ``cotangent``: ``(cot a_ij + cot b_ij) / 2`` over the triangles of the fan-triangulated faces.
  Degenerate triangles (:func:`smoothcli.mesh.geometry.degenerate`) contribute nothing (no inf, no
  NaN). Negative weights (obtuse triangles) are clamped to ``CLAMP_REL`` x the mean positive weight so
  the operator stays a convex combination. Curve segments have no cotangent: they get the 1D length
  weight ``1 / d_ij`` (the linear finite-element Laplacian of a polyline).

The *1D form* of a weighting (curves, and boundary rows under ``boundary="curve"``) is the weighting
itself for uniform, distance and gaussian, and ``1 / d_ij`` for cotangent.
"""
from __future__ import annotations

from functools import cached_property

import numpy as np

from smoothcli.backend import build
from smoothcli.errors import ParameterError
from smoothcli.mesh.geometry import DEGENERATE_REL, cross_norm, degenerate
from smoothcli.operators.boundary import BOUNDARIES
from smoothcli.operators.pattern import entry_rows

WEIGHTS = ("uniform", "distance", "gaussian", "cotangent")
CLAMP_REL = 1e-3  # negative cotangent weights become this x the mean positive weight


def check_weights(weights, boundary):
    """Refuse an unknown weighting or boundary rule (a ParameterError naming the valid ones).

    Examples
    --------
    >>> check_weights("cotangent", "free")
    >>> check_weights("cot", "free")
    Traceback (most recent call last):
    ...
    smoothcli.errors.ParameterError: weights must be one of uniform, distance, gaussian, cotangent, got 'cot'
    """
    if weights not in WEIGHTS:
        raise ParameterError(f"weights must be one of {', '.join(WEIGHTS)}, got {weights!r}")
    if boundary not in BOUNDARIES:
        raise ParameterError(f"boundary must be one of {', '.join(BOUNDARIES)}, got {boundary!r}")


def triangle_cotangents(V, tri):
    """cot of the angle at each corner of each triangle, 0 for degenerate triangles. (t, 3)."""
    cots = np.zeros((len(tri), 3))
    if not len(tri):
        return cots
    p = [V[tri[:, k]] for k in range(3)]
    sides2 = sum(((p[(k + 1) % 3] - p[k]) ** 2).sum(axis=1) for k in range(3))
    dbl_area = cross_norm(p[1] - p[0], p[2] - p[0])
    ok = ~degenerate(dbl_area, sides2)
    safe = np.where(ok, dbl_area, 1.0)
    for k in range(3):
        a, b = p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]
        cots[:, k] = np.where(ok, (a * b).sum(axis=1) / safe, 0.0)
    return cots


def cotangent_weights(V, tri, n):
    """Symmetric CSR of raw cotangent weights (cot a + cot b) / 2 on the triangles' edges (scipy)."""
    import scipy.sparse as sp

    cots = triangle_cotangents(V, tri)
    # the angle at corner k is opposite the edge (k+1, k+2)
    i = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0]])
    j = np.concatenate([tri[:, 2], tri[:, 0], tri[:, 1]])
    w = 0.5 * np.concatenate([cots[:, 0], cots[:, 1], cots[:, 2]])
    keep = i != j
    i, j, w = i[keep], j[keep], w[keep]
    m = sp.csr_matrix(
        (np.concatenate([w, w]), (np.concatenate([i, j]).astype(np.int32), np.concatenate([j, i]).astype(np.int32))),
        shape=(n, n),
    )
    m.sum_duplicates()
    return m


class EdgeWeights:
    """The weights of the entries of one edge pattern ``(indptr, cols)`` of the vertices ``V``; the row
    of every entry and the edge lengths are computed once, and only if a weight needs them."""

    def __init__(self, V, indptr, cols, weights, sigma=None):
        self.V, self.indptr, self.cols, self.weights, self.sigma = V, indptr, cols, weights, sigma

    @cached_property
    def rows(self):
        return entry_rows(self.indptr)

    @cached_property
    def lengths(self):
        d = self.V[self.cols] - self.V[self.rows]
        return np.sqrt(np.einsum("ij,ij->i", d, d))

    def one_d(self):
        """Weights of the 1D form of the scheme (curves, boundary curves), a new array."""
        if self.weights == "uniform":
            return np.ones(len(self.cols))
        lengths = self.lengths
        mean_len = float(lengths.mean()) if len(lengths) else 0.0
        if self.weights == "gaussian":
            s = mean_len if self.sigma is None else float(self.sigma)
            return np.exp(-(lengths**2) / (2 * s * s)) if s > 0 else np.ones_like(lengths)
        floor = DEGENERATE_REL * mean_len if mean_len > 0 else np.finfo(float).tiny
        return 1.0 / np.maximum(lengths, floor)  # distance, and cotangent's 1D form

    def cotangent(self, c, face_count, raw=None, backend=None):
        """Clamped cotangent weights of the faces of ``c`` (its fan triangles), the 1D form on edges of
        no face. ``raw``: the raw weights already aligned with the pattern (the compiled build), else
        they are summed here with scipy."""
        if raw is None:  # numpy: sum the corners' weights with scipy, then align them with the pattern
            C = cotangent_weights(self.V, c.triangles(), c.n_vertices)
            raw = np.zeros(len(self.cols))
            c_keys = (entry_rows(C.indptr).astype(np.int64) << 32) | C.indices
            raw[np.searchsorted((self.rows.astype(np.int64) << 32) | self.cols, c_keys)] = C.data
        # raw is this object's own array: clamp it in place; edges on no face keep their 1D weights
        on_face = face_count > 0 if c.has_segments else None
        build.clamp_negative(raw, on_face, CLAMP_REL, backend=backend)
        return np.where(on_face, raw, self.one_d()) if c.has_segments else raw
