"""The compiled candidate refinement of :class:`smoothcli.analysis.distance.ShapeIndex` (numba).

One loop over the query points and their k candidate samples, with no (point, candidate) temporaries:
for each candidate that could beat the best distance so far, the exact squared distance to its
triangle by Ericson's Voronoi regions, operation for operation the numpy form of ``_triangle_dist2``
(same order of operations, fastmath off), so both give the same bits. Used for 3D triangles only;
segments and other dimensions stay on numpy.
"""
import math

from smoothcli.backend.jit_numba import njit as _jit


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
            if d < low:
                low = d
                best = t
        if best >= 0 and low < best2[i]:
            best2[i] = low
            arg[i] = offset + best
