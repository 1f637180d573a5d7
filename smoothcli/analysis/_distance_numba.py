"""The compiled kernels of :class:`smoothcli.analysis.distance.ShapeIndex` (numba), for 3D triangles
(segments and other dimensions stay on numpy).

``measure_triangles``: the candidate refinement of a KD-tree search, one loop over the query points and
their k candidate samples, with no (point, candidate) temporaries. ``nearest_blocked``: the whole
search of a small shape (a pruned scan over blocks of triangles, ``block_hierarchy``; no tree to
build or import). ``leaf_bounds``: the branch and bound's upper bounds over triangles. All measure a
triangle by ``_triangle_d2``, Ericson's Voronoi regions operation for operation the numpy form
``_triangle_dist2`` (same order of operations, fastmath off), so every form gives the same bits.
"""
import math

import numpy as np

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
def _off_box(q0, q1, q2, lo, hi, j, reach):
    """Whether every point of box ``j`` (corners ``lo[j]``, ``hi[j]``) is farther than ``reach`` from
    q: its squared distance beyond ``reach^2`` by a relative 1e-14 (see :func:`_far`)."""
    x = max(lo[j, 0] - q0, 0.0, q0 - hi[j, 0])
    y = max(lo[j, 1] - q1, 0.0, q1 - hi[j, 1])
    z = max(lo[j, 2] - q2, 0.0, q2 - hi[j, 2])
    return x * x + y * y + z * z > reach * reach * (1.0 + 1e-14)


@_jit(inline="always")
def _nearest_box(q0, q1, q2, lo, hi, first, last):
    """The index in ``first .. last - 1`` of the box whose centre is nearest to q."""
    near, jn = math.inf, first
    for j in range(first, last):
        x = q0 - 0.5 * (lo[j, 0] + hi[j, 0])
        y = q1 - 0.5 * (lo[j, 1] + hi[j, 1])
        z = q2 - 0.5 * (lo[j, 2] + hi[j, 2])
        d = x * x + y * y + z * z
        if d < near:
            near, jn = d, j
    return jn


@_jit
def nearest_blocked(P, seed, sstart, bstart, members, slo, shi, blo, bhi, tc, tr, a, e0, e1, g00, g01, g11,
                    nrm, best2, arg):
    """The nearest triangle of every point ``P[i]`` by a pruned scan of a two-level hierarchy over
    the spatially sorted triangles: groups ``sstart[s] .. sstart[s + 1] - 1`` of blocks, blocks of
    triangles ``members[bstart[j]:bstart[j + 1]]``; every point of a group or block lies in its box
    (``slo``/``shi``, ``blo``/``bhi``), every point of a triangle within ``tr`` of its centre ``tc``,
    and whatever cannot come nearer than the best so far is skipped. The search starts from triangle
    ``seed[i]`` (-1: none, then from the block nearest to the point). Into ``best2`` and ``arg``: the
    least squared distance and, on a tie, the smallest triangle id, whatever the blocks and the seed."""
    ns = len(sstart) - 1
    for i in range(len(P)):
        q0, q1, q2 = P[i, 0], P[i, 1], P[i, 2]
        best = seed[i]
        low = math.inf
        if best >= 0:
            low = _triangle_d2(q0, q1, q2, best, a, e0, e1, g00, g01, g11, nrm)
        else:  # no seed: the triangles of the nearest block of the nearest group, for a bound
            s = _nearest_box(q0, q1, q2, slo, shi, 0, ns)
            j = _nearest_box(q0, q1, q2, blo, bhi, sstart[s], sstart[s + 1])
            for m in range(bstart[j], bstart[j + 1]):
                t = members[m]
                d = _triangle_d2(q0, q1, q2, t, a, e0, e1, g00, g01, g11, nrm)
                if d < low or (d == low and t < best):
                    low, best = d, t
        reach = math.sqrt(low)
        for s in range(ns):
            if _off_box(q0, q1, q2, slo, shi, s, reach):
                continue
            for j in range(sstart[s], sstart[s + 1]):
                if _off_box(q0, q1, q2, blo, bhi, j, reach):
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


@_jit(inline="always")
def _farthest_corner(X, t, r, a, e0, e1, g00, g01, g11, nrm):
    """The largest distance from a corner of leaf ``t`` (corners ``X[t]``) to triangle ``r``."""
    far = 0.0
    for i in range(3):
        d = math.sqrt(_triangle_d2(X[t, i, 0], X[t, i, 1], X[t, i, 2], r, a, e0, e1, g00, g01, g11, nrm))
        if i == 0 or d > far:
            far = d
    return far


@_jit
def leaf_bounds(X, D, A, L, dc, Rc, above, a, e0, e1, g00, g01, g11, nrm, ub):
    """``distance._leaf_bounds`` of triangles ``X`` (t, 3, 3) against a shape of triangles, operation
    for operation (the same bits): the smaller of the Lipschitz bound and the centroid's, then, while
    above ``above``, the convexity bounds against the centroid's nearest triangle ``Rc`` and those of
    the corners ``A``."""
    lipschitz = 1.0 / math.sqrt(3.0)
    for t in range(len(X)):
        c0 = (X[t, 0, 0] + X[t, 1, 0] + X[t, 2, 0]) / 3.0
        c1 = (X[t, 0, 1] + X[t, 1, 1] + X[t, 2, 1]) / 3.0
        c2 = (X[t, 0, 2] + X[t, 1, 2] + X[t, 2, 2]) / 3.0
        reach = 0.0
        for i in range(3):
            x, y, z = X[t, i, 0] - c0, X[t, i, 1] - c1, X[t, i, 2] - c2
            r = math.sqrt(x * x + y * y + z * z)
            if i == 0 or r > reach:
                reach = r
        dmax = max(D[t, 0], D[t, 1], D[t, 2])
        b = min(dmax + lipschitz * L[t], dc[t] + reach)
        if b > above:
            b = min(b, _farthest_corner(X, t, Rc[t], a, e0, e1, g00, g01, g11, nrm))
        if b > above:
            low = _farthest_corner(X, t, A[t, 0], a, e0, e1, g00, g01, g11, nrm)
            for j in range(1, 3):
                low = min(low, _farthest_corner(X, t, A[t, j], a, e0, e1, g00, g01, g11, nrm))
            b = min(b, low)
        ub[t] = b


@_jit(inline="always")
def _spread_bits(x):
    """The 10 low bits of ``x`` spread to every third bit (a Morton code's share of one axis)."""
    x = (x | (x << np.uint64(16))) & np.uint64(0x030000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x0300F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x030C30C3)
    return (x | (x << np.uint64(2))) & np.uint64(0x09249249)


@_jit
def block_hierarchy(a, e0, e1, size):
    """What ``nearest_blocked`` scans, for triangles ``a + u e0 + v e1`` ((n, 3) arrays): the
    triangles sorted along a Morton curve of their centroids, in blocks of ``size`` and groups of
    ``size`` blocks, as (group starts in blocks, block starts in members, members, group boxes, block
    boxes (lower, upper corners), triangle centroids, radii about them). Boxes are widened by 8 units
    in the last place of the largest coordinate, radii are the farthest corner's distance (the scan's
    tests allow for their rounding)."""
    n = len(a)
    tc, tr = np.empty((n, 3)), np.empty(n)
    tlo, thi = np.empty((n, 3)), np.empty((n, 3))
    big = 0.0
    for t in range(n):
        r2 = 0.0
        for k in range(3):
            tc[t, k] = a[t, k] + (e0[t, k] + e1[t, k]) / 3.0
        for corner in range(3):
            d2 = 0.0
            for k in range(3):
                p = a[t, k] + (e0[t, k] if corner == 1 else e1[t, k] if corner == 2 else 0.0)
                d2 += (p - tc[t, k]) ** 2
                if corner == 0 or p < tlo[t, k]:
                    tlo[t, k] = p
                if corner == 0 or p > thi[t, k]:
                    thi[t, k] = p
                big = max(big, abs(p))
            r2 = max(r2, d2)
        tr[t] = math.sqrt(r2)
    lo, hi = np.empty(3), np.empty(3)
    for k in range(3):
        lo[k], hi[k] = tc[:, k].min(), tc[:, k].max()
    code = np.zeros(n, dtype=np.uint64)
    for t in range(n):
        for k in range(3):
            span = hi[k] - lo[k]
            cell = min((tc[t, k] - lo[k]) * (1023.0 / span if span > 0 else 1.0), 1023.0)
            code[t] |= _spread_bits(np.uint64(cell)) << np.uint64(k)
    members = np.argsort(code, kind="mergesort")
    pad = 8.0 * np.finfo(np.float64).eps * big
    nb = (n + size - 1) // size
    ns = (nb + size - 1) // size
    bstart = np.minimum(np.arange(nb + 1) * size, n)
    sstart = np.minimum(np.arange(ns + 1) * size, nb)
    blo, bhi = np.empty((nb, 3)), np.empty((nb, 3))
    for j in range(nb):
        for k in range(3):
            low, high = math.inf, -math.inf
            for m in range(bstart[j], bstart[j + 1]):
                low, high = min(low, tlo[members[m], k]), max(high, thi[members[m], k])
            blo[j, k], bhi[j, k] = low - pad, high + pad
    slo, shi = np.empty((ns, 3)), np.empty((ns, 3))
    for g in range(ns):
        for k in range(3):
            slo[g, k] = blo[sstart[g]:sstart[g + 1], k].min()
            shi[g, k] = bhi[sstart[g]:sstart[g + 1], k].max()
    return sstart, bstart, members, slo, shi, blo, bhi, tc, tr
