"""The compiled kernels of :class:`smoothcli.analysis.distance.ShapeIndex` (numba), for 3D triangles
(segments and other dimensions stay on numpy).

``measure_triangles``: the candidate refinement of a KD-tree search, one loop over the query points and
their k candidate samples, with no (point, candidate) temporaries. ``nearest_blocked``: the whole
search of a small shape (a pruned scan over blocks of triangles; no tree to build or import). Both
measure a triangle by ``_triangle_d2``, Ericson's Voronoi regions operation for operation the numpy
form ``_triangle_dist2`` (same order of operations, fastmath off), so every form gives the same bits.
"""
import math

from smoothcli.backend.jit_numba import njit as _jit


@_jit(inline="always")
def _triangle_d2(q0, q1, q2, t, a, e0, e1, g00, g01, g11, nrm):
    """Squared distance from (q0, q1, q2) to triangle ``t``: Ericson's Voronoi regions, then the
    residual (the plane distance inside), operation for operation ``distance._triangle_dist2``."""
    w0, w1, w2 = q0 - a[0][t], q1 - a[1][t], q2 - a[2][t]
    x0, x1, x2 = e0[0][t], e0[1][t], e0[2][t]
    y0, y1, y2 = e1[0][t], e1[1][t], e1[2][t]
    d1 = w0 * x0 + w1 * x1 + w2 * x2
    d2 = w0 * y0 + w1 * y1 + w2 * y2
    h00, h01, h11 = g00[t], g01[t], g11[t]
    d3, d4, d5, d6 = d1 - h00, d2 - h01, d1 - h01, d2 - h11
    if d1 <= 0 and d2 <= 0:  # corner a
        u, v = 0.0, 0.0
    elif d3 >= 0 and d4 <= d3:  # corner b
        u, v = 1.0, 0.0
    elif (d1 * d4 - d3 * d2) <= 0 and d1 >= 0 and d3 <= 0:  # side ab
        u, v = d1 / h00, 0.0
    elif d6 >= 0 and d5 <= d6:  # corner c
        u, v = 0.0, 1.0
    elif (d5 * d2 - d1 * d6) <= 0 and d2 >= 0 and d6 <= 0:  # side ac
        u, v = 0.0, d2 / h11
    elif (d3 * d6 - d5 * d4) <= 0 and d4 >= d3 and d5 >= d6:  # side bc
        tt = (d4 - d3) / (h00 - 2.0 * h01 + h11)
        u, v = 1.0 - tt, tt
    else:  # interior
        inv = 1.0 / (h00 * h11 - h01 * h01)
        u, v = (d5 * d2 - d1 * d6) * inv, (d1 * d4 - d3 * d2) * inv
    z0 = w0 - u * x0 - v * y0
    z1 = w1 - u * x1 - v * y1
    z2 = w2 - u * x2 - v * y2
    d = z0 * z0 + z1 * z1 + z2 * z2
    if u > 0 and v > 0 and u + v < 1:  # inside: the distance to the plane, exact to rounding
        h = w0 * nrm[0][t] + w1 * nrm[1][t] + w2 * nrm[2][t]
        if h * h < d:
            d = h * h
    return d


@_jit
def measure_triangles(P, idx, dk, ik, radius, owner, a, e0, e1, g00, g01, g11, nrm, best2, arg, offset):
    """For each row ``r`` (point ``P[idx[r]]``) and candidate sample ``ik[r, j]`` at distance
    ``dk[r, j]`` whose piece could hold a point nearer than ``best2`` (``dk - radius < sqrt(best2)``,
    with ``best2`` as it was on entry), the squared distance to triangle ``owner[ik]``; the smallest
    (the first candidate attaining it) improves ``best2`` and ``arg`` (``offset`` + triangle)."""
    for r in range(len(idx)):
        i = idx[r]
        q0, q1, q2 = P[i, 0], P[i, 1], P[i, 2]
        reach = math.sqrt(best2[i])
        low = math.inf
        best = -1
        for j in range(dk.shape[1]):
            s = ik[r, j]
            if not dk[r, j] - radius[s] < reach:
                continue
            t = owner[s]
            d = _triangle_d2(q0, q1, q2, t, a, e0, e1, g00, g01, g11, nrm)
            if d < low:
                low = d
                best = t
        if best >= 0 and low < best2[i]:
            best2[i] = low
            arg[i] = offset + best


@_jit(inline="always")
def _far(q0, q1, q2, c, r, j, reach):
    """Whether every point within ``r[j]`` of centre ``c[j]`` is farther than ``reach`` from q: the
    squared distance beyond ``(r + reach)^2`` by a relative 1e-14, far more than the rounding of
    either side (so that a triangle at the best distance, a tie, is always measured)."""
    x, y, z = q0 - c[j, 0], q1 - c[j, 1], q2 - c[j, 2]
    s = r[j] + reach
    return x * x + y * y + z * z > s * s * (1.0 + 1e-14)


@_jit(inline="always")
def _nearest_centre(q0, q1, q2, c, lo, hi):
    """The index in ``lo .. hi - 1`` of the centre ``c`` nearest to q."""
    near, jn = math.inf, lo
    for j in range(lo, hi):
        x, y, z = q0 - c[j, 0], q1 - c[j, 1], q2 - c[j, 2]
        d = x * x + y * y + z * z
        if d < near:
            near, jn = d, j
    return jn


@_jit
def nearest_blocked(P, seed, sstart, bstart, members, sc, sr, bc, br, tc, tr, a, e0, e1, g00, g01, g11, nrm,
                    best2, arg):
    """The nearest triangle of every point ``P[i]`` by a pruned scan of a two-level hierarchy over
    the spatially sorted triangles: groups ``sstart[s] .. sstart[s + 1] - 1`` of blocks, blocks of
    triangles ``members[bstart[j]:bstart[j + 1]]``; every point of a group, block or triangle lies
    within its radius (``sr``, ``br``, ``tr``) of its centre (``sc``, ``bc``, ``tc``), and whatever
    cannot come nearer than the best so far is skipped. The search starts from triangle ``seed[i]``
    (-1: none, then from the block nearest to the point). Into ``best2`` and ``arg``: the least squared
    distance and, on a tie, the smallest triangle id, whatever the blocks and the seed."""
    ns = len(sstart) - 1
    for i in range(len(P)):
        q0, q1, q2 = P[i, 0], P[i, 1], P[i, 2]
        best = seed[i]
        low = math.inf
        if best >= 0:
            low = _triangle_d2(q0, q1, q2, best, a, e0, e1, g00, g01, g11, nrm)
        else:  # no seed: the triangles of the nearest block of the nearest group, for a bound
            s = _nearest_centre(q0, q1, q2, sc, 0, ns)
            j = _nearest_centre(q0, q1, q2, bc, sstart[s], sstart[s + 1])
            for m in range(bstart[j], bstart[j + 1]):
                t = members[m]
                d = _triangle_d2(q0, q1, q2, t, a, e0, e1, g00, g01, g11, nrm)
                if d < low or (d == low and t < best):
                    low, best = d, t
        reach = math.sqrt(low)
        for s in range(ns):
            if _far(q0, q1, q2, sc, sr, s, reach):
                continue
            for j in range(sstart[s], sstart[s + 1]):
                if _far(q0, q1, q2, bc, br, j, reach):
                    continue
                for m in range(bstart[j], bstart[j + 1]):
                    t = members[m]
                    if t == best or _far(q0, q1, q2, tc, tr, t, reach):
                        continue
                    d = _triangle_d2(q0, q1, q2, t, a, e0, e1, g00, g01, g11, nrm)
                    if d < low or (d == low and t < best):
                        low, best = d, t
                        reach = math.sqrt(low)
        best2[i] = low
        arg[i] = best
