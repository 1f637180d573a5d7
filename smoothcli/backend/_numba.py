"""numba kernels behind :mod:`smoothcli.backend` (imported only by it, and only when worth it).

Every kernel works on a range of rows (``start``/``stop`` or ``lo``/``hi``) and releases the GIL
(``nogil``): :mod:`smoothcli.backend.policy` runs one row block per thread with Python threads, so
numba's own threading layer (OpenMP, TBB) is never started. A process that uses smoothcli keeps its
environment, its numba thread count and its fork safety (no OpenMP runtime to abort a forked child).

A row has about six entries, so what bounds it is the chain of floating-point additions, not memory:
two partial sums per row (even and odd entries) halve that chain. The result then differs from
scipy's sequential sum only in the last bits. fastmath stays off (no reassociation beyond that,
no fused multiply-add), so results do not depend on the CPU or on the thread count.

Optional arrays are passed empty when not asked for (numba compiles one version per signature).
"""
import numpy as np

from smoothcli.backend.jit_numba import njit as _jit


@_jit()
def csr_rows(indptr, indices, data, x, c, out, start, stop):
    """out[i] = x[i] + c (W[i] x - x[i]) for rows start <= i < stop of the CSR matrix W."""
    d = x.shape[1]
    if d == 3:
        for i in range(start, stop):
            a, b = indptr[i], indptr[i + 1]
            s0 = s1 = s2 = t0 = t1 = t2 = 0.0
            k = a
            while k + 1 < b:
                j, w = np.uintp(indices[k]), data[k]
                jj, ww = np.uintp(indices[k + 1]), data[k + 1]
                s0 += w * x[j, 0]
                s1 += w * x[j, 1]
                s2 += w * x[j, 2]
                t0 += ww * x[jj, 0]
                t1 += ww * x[jj, 1]
                t2 += ww * x[jj, 2]
                k += 2
            if k < b:
                j, w = np.uintp(indices[k]), data[k]
                s0 += w * x[j, 0]
                s1 += w * x[j, 1]
                s2 += w * x[j, 2]
            x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
            out[i, 0] = x0 + c * ((s0 + t0) - x0)
            out[i, 1] = x1 + c * ((s1 + t1) - x1)
            out[i, 2] = x2 + c * ((s2 + t2) - x2)
    elif d == 2:
        for i in range(start, stop):
            a, b = indptr[i], indptr[i + 1]
            s0 = s1 = t0 = t1 = 0.0
            k = a
            while k + 1 < b:
                j, w = np.uintp(indices[k]), data[k]
                jj, ww = np.uintp(indices[k + 1]), data[k + 1]
                s0 += w * x[j, 0]
                s1 += w * x[j, 1]
                t0 += ww * x[jj, 0]
                t1 += ww * x[jj, 1]
                k += 2
            if k < b:
                j, w = np.uintp(indices[k]), data[k]
                s0 += w * x[j, 0]
                s1 += w * x[j, 1]
            x0, x1 = x[i, 0], x[i, 1]
            out[i, 0] = x0 + c * ((s0 + t0) - x0)
            out[i, 1] = x1 + c * ((s1 + t1) - x1)
    else:
        for i in range(start, stop):
            a, b = indptr[i], indptr[i + 1]
            for q in range(d):
                s = t = 0.0
                k = a
                while k + 1 < b:
                    s += data[k] * x[np.uintp(indices[k]), q]
                    t += data[k + 1] * x[np.uintp(indices[k + 1]), q]
                    k += 2
                if k < b:
                    s += data[k] * x[np.uintp(indices[k]), q]
                out[i, q] = x[i, q] + c * ((s + t) - x[i, q])


@_jit()
def uniform_rows(indptr, indices, x, c, out, start, stop):
    """As csr_rows with W[i, j] = 1 / deg_i on the row's indices (a zero row when it has none)."""
    d = x.shape[1]
    if d == 3:
        for i in range(start, stop):
            a, b = indptr[i], indptr[i + 1]
            s0 = s1 = s2 = t0 = t1 = t2 = 0.0
            k = a
            while k + 1 < b:
                j, jj = np.uintp(indices[k]), np.uintp(indices[k + 1])
                s0 += x[j, 0]
                s1 += x[j, 1]
                s2 += x[j, 2]
                t0 += x[jj, 0]
                t1 += x[jj, 1]
                t2 += x[jj, 2]
                k += 2
            if k < b:
                j = np.uintp(indices[k])
                s0 += x[j, 0]
                s1 += x[j, 1]
                s2 += x[j, 2]
            w = 1.0 / (b - a) if b > a else 0.0
            x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
            out[i, 0] = x0 + c * (w * (s0 + t0) - x0)
            out[i, 1] = x1 + c * (w * (s1 + t1) - x1)
            out[i, 2] = x2 + c * (w * (s2 + t2) - x2)
    elif d == 2:
        for i in range(start, stop):
            a, b = indptr[i], indptr[i + 1]
            s0 = s1 = t0 = t1 = 0.0
            k = a
            while k + 1 < b:
                j, jj = np.uintp(indices[k]), np.uintp(indices[k + 1])
                s0 += x[j, 0]
                s1 += x[j, 1]
                t0 += x[jj, 0]
                t1 += x[jj, 1]
                k += 2
            if k < b:
                j = np.uintp(indices[k])
                s0 += x[j, 0]
                s1 += x[j, 1]
            w = 1.0 / (b - a) if b > a else 0.0
            x0, x1 = x[i, 0], x[i, 1]
            out[i, 0] = x0 + c * (w * (s0 + t0) - x0)
            out[i, 1] = x1 + c * (w * (s1 + t1) - x1)
    else:
        for i in range(start, stop):
            a, b = indptr[i], indptr[i + 1]
            w = 1.0 / (b - a) if b > a else 0.0
            for q in range(d):
                s = t = 0.0
                k = a
                while k + 1 < b:
                    s += x[np.uintp(indices[k]), q]
                    t += x[np.uintp(indices[k + 1]), q]
                    k += 2
                if k < b:
                    s += x[np.uintp(indices[k]), q]
                out[i, q] = x[i, q] + c * (w * (s + t) - x[i, q])




@_jit()
def bfs_order(indptr, indices, order):
    """Breadth-first order of the rows of a pattern (order[new] = old), component after component:
    rows close in this order are close on the mesh, so a pass in it gathers from nearby memory."""
    n = indptr.shape[0] - 1
    seen = np.zeros(n, np.uint8)
    head = tail = 0
    for s in range(n):
        if seen[s]:
            continue
        seen[s] = 1
        order[tail] = s
        tail += 1
        while head < tail:
            v = order[head]
            head += 1
            for e in range(indptr[v], indptr[v + 1]):
                u = indices[e]
                if not seen[u]:
                    seen[u] = 1
                    order[tail] = u
                    tail += 1


@_jit()
def far_fraction(indptr, indices, window):
    """Fraction of a pattern's entries whose column lies more than ``window`` rows from their row."""
    far = 0
    for i in range(indptr.shape[0] - 1):
        for e in range(indptr[i], indptr[i + 1]):
            if abs(indices[e] - i) > window:
                far += 1
    return far / max(indices.shape[0], 1)


@_jit()
def relabel_rows(indptr, indices, order, rank, new_indptr, new_indices, lo, hi):
    """New rows lo <= p < hi of a pattern in the order ``order`` (new row p = old row order[p]),
    columns renamed by ``rank`` (rank[old] = new), each row's entries kept in their order (so sums
    come out the same)."""
    for p in range(lo, hi):
        v = order[p]
        w = new_indptr[p]
        for e in range(indptr[v], indptr[v + 1]):
            new_indices[w] = rank[indices[e]]
            w += 1


@_jit()
def combine_rows(indptr, indices, data, x, a, coef, t0, t1, t2, out, acc, w, start, stop):
    """For rows start <= i < stop: out[i] = a (W x)[i] + coef[0] t0[i] + coef[1] t1[i] + coef[2] t2[i]
    (only the first len(coef) terms), then acc[i] += w out[i] unless acc is empty.

    W is the CSR (indptr, indices, data), or the uniform operator of (indptr, indices) when data is
    empty (1 / deg on each entry; an empty row is a zero row, as in CSR, so a CSR without entries
    gives the same). (W x)[i] sums even and odd entries apart, as the passes do; the terms are added
    left to right after it. A row reads t_k and acc only at i, so out may be one of the terms."""
    d = x.shape[1]
    uniform = data.shape[0] == 0
    m = coef.shape[0]
    c0 = coef[0] if m > 0 else 0.0
    c1 = coef[1] if m > 1 else 0.0
    c2 = coef[2] if m > 2 else 0.0
    accumulate = acc.shape[0] > 0
    if d == 3:  # the common case, all columns in one sweep of the row (as the passes do)
        _combine_rows3(indptr, indices, data, x, a, m, c0, c1, c2, t0, t1, t2, out, acc, w, start, stop)
        return
    for i in range(start, stop):
        lo, hi = indptr[i], indptr[i + 1]
        scale = (1.0 / (hi - lo) if hi > lo else 0.0) if uniform else 1.0
        for q in range(d):
            s = t = 0.0
            k = lo
            if uniform:
                while k + 1 < hi:
                    s += x[np.uintp(indices[k]), q]
                    t += x[np.uintp(indices[k + 1]), q]
                    k += 2
                if k < hi:
                    s += x[np.uintp(indices[k]), q]
                r = scale * (s + t)
            else:
                while k + 1 < hi:
                    s += data[k] * x[np.uintp(indices[k]), q]
                    t += data[k + 1] * x[np.uintp(indices[k + 1]), q]
                    k += 2
                if k < hi:
                    s += data[k] * x[np.uintp(indices[k]), q]
                r = s + t
            v = a * r
            if m > 0:
                v = v + c0 * t0[i, q]
            if m > 1:
                v = v + c1 * t1[i, q]
            if m > 2:
                v = v + c2 * t2[i, q]
            out[i, q] = v
            if accumulate:
                acc[i, q] += w * v


@_jit(inline="always")
def _combine_rows3(indptr, indices, data, x, a, m, c0, c1, c2, t0, t1, t2, out, acc, w, start, stop):
    """combine_rows for d = 3: the same operations in the same order, the three columns at once."""
    uniform = data.shape[0] == 0
    accumulate = acc.shape[0] > 0
    for i in range(start, stop):
        lo, hi = indptr[i], indptr[i + 1]
        s0 = s1 = s2 = r0 = r1 = r2 = 0.0
        k = lo
        if uniform:
            while k + 1 < hi:
                j, jj = np.uintp(indices[k]), np.uintp(indices[k + 1])
                s0 += x[j, 0]
                s1 += x[j, 1]
                s2 += x[j, 2]
                r0 += x[jj, 0]
                r1 += x[jj, 1]
                r2 += x[jj, 2]
                k += 2
            if k < hi:
                j = np.uintp(indices[k])
                s0 += x[j, 0]
                s1 += x[j, 1]
                s2 += x[j, 2]
            scale = 1.0 / (hi - lo) if hi > lo else 0.0
            v0, v1, v2 = scale * (s0 + r0), scale * (s1 + r1), scale * (s2 + r2)
        else:
            while k + 1 < hi:
                j, wj = np.uintp(indices[k]), data[k]
                jj, wjj = np.uintp(indices[k + 1]), data[k + 1]
                s0 += wj * x[j, 0]
                s1 += wj * x[j, 1]
                s2 += wj * x[j, 2]
                r0 += wjj * x[jj, 0]
                r1 += wjj * x[jj, 1]
                r2 += wjj * x[jj, 2]
                k += 2
            if k < hi:
                j, wj = np.uintp(indices[k]), data[k]
                s0 += wj * x[j, 0]
                s1 += wj * x[j, 1]
                s2 += wj * x[j, 2]
            v0, v1, v2 = s0 + r0, s1 + r1, s2 + r2
        v0, v1, v2 = a * v0, a * v1, a * v2
        if m > 0:
            v0, v1, v2 = v0 + c0 * t0[i, 0], v1 + c0 * t0[i, 1], v2 + c0 * t0[i, 2]
        if m > 1:
            v0, v1, v2 = v0 + c1 * t1[i, 0], v1 + c1 * t1[i, 1], v2 + c1 * t1[i, 2]
        if m > 2:
            v0, v1, v2 = v0 + c2 * t2[i, 0], v1 + c2 * t2[i, 1], v2 + c2 * t2[i, 2]
        out[i, 0], out[i, 1], out[i, 2] = v0, v1, v2
        if accumulate:
            acc[i, 0] += w * v0
            acc[i, 1] += w * v1
            acc[i, 2] += w * v2


# Edge pattern (the CSR structure of a mesh's edges), so that face groups of several arities and
# curve segments feed one build. Every side i -> j is a half-edge: row i lists j among its outgoing
# ends (O_i), row j lists i among its incoming ends (I_j). Both sorted, O_i and I_i merge into row i's
# distinct columns with their multiplicities (the faces on each edge); on a closed, consistently
# oriented manifold they are the same list, so the merge only confirms it. The steps:
#   count   the O and I entries of every row (cells in blocks, one per thread, each with its own counts);
#   scatter each O_i (again per cell block, each block into its own part of the row);
#   transpose O into I: source rows in ascending order append to their columns' I lists, so every
#           I_i comes out sorted without a sort (source-row blocks, one per thread, same trick);
#   check   whether O_i is I_i (a ring: the common case, then I_i is the row), else sort O_i (about
#           six entries); either way count the row's distinct columns;
#   merge   into the final CSR, once the counts have given every row its place.
# Only rows are compared with themselves: nothing reads a marker array indexed by column, which
# misses the cache on a large mesh.
#
# Cotangent weights ride along: the side i -> j of triangle f gets hw = cot(k) / 2, k the corner
# facing it, computed where the scatter reads the triangle; the transpose carries hw to I_j, and
# the merge sums the hw of both directions of every edge: (cot a + cot b) / 2, with no look-up.
# Empty optional arrays (wt, hw, sums) mean "not asked for".


@_jit(inline="always")
def _triangle_cots(V, p0, p1, p2, degenerate_rel):
    """cot of the angles at corners 0, 1, 2 of the triangle (p0, p1, p2), or (0, 0, 0) when its double
    area is at most degenerate_rel x the sum of its squared sides. The numpy path's formula: at corner
    c, (a . b) / |u x v| with a, b the sides leaving c and u, v those leaving corner 0."""
    d = V.shape[1]
    if d == 3:
        ux, uy, uz = V[p1, 0] - V[p0, 0], V[p1, 1] - V[p0, 1], V[p1, 2] - V[p0, 2]
        vx, vy, vz = V[p2, 0] - V[p0, 0], V[p2, 1] - V[p0, 1], V[p2, 2] - V[p0, 2]
        wx, wy, wz = V[p2, 0] - V[p1, 0], V[p2, 1] - V[p1, 1], V[p2, 2] - V[p1, 2]
        s2 = (ux * ux + uy * uy + uz * uz) + (wx * wx + wy * wy + wz * wz) + (vx * vx + vy * vy + vz * vz)
        cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        dbl = np.sqrt(cx * cx + cy * cy + cz * cz)
        if not dbl > degenerate_rel * s2:
            return 0.0, 0.0, 0.0
        dot0 = ux * vx + uy * vy + uz * vz  # (p1 - p0) . (p2 - p0)
        dot1 = wx * -ux + wy * -uy + wz * -uz  # (p2 - p1) . (p0 - p1)
        dot2 = -vx * -wx + -vy * -wy + -vz * -wz  # (p0 - p2) . (p1 - p2)
        return dot0 / dbl, dot1 / dbl, dot2 / dbl
    uu = vv = uv = s01 = s12 = s20 = 0.0
    for ax in range(d):
        u = V[p1, ax] - V[p0, ax]
        v = V[p2, ax] - V[p0, ax]
        w = V[p2, ax] - V[p1, ax]
        uu += u * u
        vv += v * v
        uv += u * v
        s01 += u * u
        s12 += w * w
        s20 += v * v
    dbl = np.sqrt(max(uu * vv - uv * uv, 0.0))
    if not dbl > degenerate_rel * ((s01 + s12) + s20):
        return 0.0, 0.0, 0.0
    dot1 = dot2 = 0.0
    for ax in range(d):
        dot1 += (V[p2, ax] - V[p1, ax]) * (V[p0, ax] - V[p1, ax])
        dot2 += (V[p0, ax] - V[p2, ax]) * (V[p1, ax] - V[p2, ax])
    return uv / dbl, dot1 / dbl, dot2 / dbl


@_jit()
def pattern_count_rows(cells, bounds, counts, lo, hi):
    """For the sides i -> j of cells[lo:hi] ((m, k): k >= 3 polygons, whose sides are cyclic; k = 2
    segments), add 1 to counts[0, i] (outgoing) and to counts[1 + r, j] where source row i lies in
    row block r: bounds[r] <= i < bounds[r + 1] (incoming). Self-pairs (degenerate sides) are skipped.
    Returns the number of corners outside [0, n) (skipped: the caller raises)."""
    k = cells.shape[1]
    sides = k if k > 2 else 1
    blocks = bounds.shape[0] - 1
    n = bounds[blocks]
    bad = 0
    for f in range(lo, hi):
        for e in range(sides):
            i = cells[f, e]
            j = cells[f, e + 1] if e + 1 < k else cells[f, 0]
            if i < 0 or i >= n or j < 0 or j >= n:
                bad += 1
            elif i != j:
                counts[0, i] += 1
                r = 0
                while r + 1 < blocks and i >= bounds[r + 1]:
                    r += 1
                counts[1 + r, j] += 1
    return bad


@_jit()
def pattern_scatter_rows(cells, weight, fill, nb, wt, V, degenerate_rel, hw, lo, hi):
    """Write the outgoing end j of every side i -> j of cells[lo:hi] at nb[fill[i]], advancing
    fill[i]; its side weight at wt[fill[i]] (unless wt is empty: all weights 1); and its half
    cotangent weight at hw[fill[i]] (unless hw is empty): cot(k) / 2 with k the corner facing the side
    when cells are triangles, else 0."""
    k = cells.shape[1]
    sides = k if k > 2 else 1
    weighted = wt.shape[0] > 0
    cot = hw.shape[0] > 0
    c0 = c1 = c2 = 0.0
    for f in range(lo, hi):
        if cot and k == 3:
            c0, c1, c2 = _triangle_cots(V, cells[f, 0], cells[f, 1], cells[f, 2], degenerate_rel)
        for e in range(sides):
            i = cells[f, e]
            j = cells[f, e + 1] if e + 1 < k else cells[f, 0]
            if i != j:
                p = fill[i]
                nb[p] = j
                if weighted:
                    wt[p] = weight
                if cot:  # the side leaving corner e faces corner e + 2
                    hw[p] = 0.0 if k != 3 else 0.5 * (c2 if e == 0 else (c0 if e == 1 else c1))
                fill[i] = p + 1


@_jit()
def pattern_transpose_rows(start, n_out, nb, wt, hw, fill, lo, hi):
    """For source rows lo <= j < hi, ascending: append j to I_i (at nb[fill[i]], advanced) for every
    entry i of O_j = nb[start[j]:start[j] + n_out[j]], with its weights."""
    weighted = wt.shape[0] > 0
    cot = hw.shape[0] > 0
    for j in range(lo, hi):
        for r in range(start[j], start[j] + n_out[j]):
            i = nb[r]
            p = fill[i]
            nb[p] = j
            if weighted:
                wt[p] = wt[r]
            if cot:
                hw[p] = hw[r]
            fill[i] = p + 1


@_jit(inline="always")
def _merge_row(nb, wt, hw, o, o_end, q, q_end, cols, counts, sums, w):
    """Merge the sorted lists nb[o:o_end] and nb[q:q_end] into distinct columns with summed weights
    (1 each when wt is empty) and summed hw (unless empty). With cols empty, only count them; else
    write them from cols[w]."""
    weighted = wt.shape[0] > 0
    cot = hw.shape[0] > 0
    writing = cols.shape[0] > 0
    u = 0
    last = -1
    while o < o_end or q < q_end:
        if q >= q_end or (o < o_end and nb[o] <= nb[q]):
            v, c, h = nb[o], (wt[o] if weighted else 1), (hw[o] if cot else 0.0)
            o += 1
        else:
            v, c, h = nb[q], (wt[q] if weighted else 1), (hw[q] if cot else 0.0)
            q += 1
        if v != last:
            last = v
            if writing:
                cols[w + u] = v
                counts[w + u] = c
                if cot:
                    sums[w + u] = h
            u += 1
        elif writing:
            counts[w + u - 1] += c
            if cot:
                sums[w + u - 1] += h
    return u


@_jit(inline="always")
def _same_set(nb, o, o_end, q, q_end, keep_ranks):
    """Whether the list nb[o:o_end] holds exactly the distinct values of the strictly ascending list
    nb[q:q_end] (the common case: a closed-manifold vertex, whose O and I are the same ring).
    Branch-free rank counting, with a bit per place of the ascending list. With keep_ranks, a true
    answer leaves each nb[a] of the first list replaced by -1 - (its place in the second list)."""
    m = o_end - o
    if m != q_end - q or m >= 64:
        return False
    if m <= 8:  # the usual valences, unrolled over 8 places (unused ones never match): 3x faster
        for p in range(q + 1, q_end):
            if nb[p] <= nb[p - 1]:
                return False
        i0 = nb[q] if m > 0 else -2
        i1 = nb[q + 1] if m > 1 else -2
        i2 = nb[q + 2] if m > 2 else -2
        i3 = nb[q + 3] if m > 3 else -2
        i4 = nb[q + 4] if m > 4 else -2
        i5 = nb[q + 5] if m > 5 else -2
        i6 = nb[q + 6] if m > 6 else -2
        i7 = nb[q + 7] if m > 7 else -2
        seen = 0
        for a in range(o, o_end):
            x = nb[a]
            hit = ((x == i0) + 2 * (x == i1) + 4 * (x == i2) + 8 * (x == i3)
                   + 16 * (x == i4) + 32 * (x == i5) + 64 * (x == i6) + 128 * (x == i7))
            seen |= hit
            if keep_ranks and hit:
                nb[a] = -1 - ((x == i1) + 2 * (x == i2) + 3 * (x == i3) + 4 * (x == i4)
                              + 5 * (x == i5) + 6 * (x == i6) + 7 * (x == i7))
        same = seen == (1 << m) - 1
        if keep_ranks and not same:
            for a in range(o, o_end):
                if nb[a] < 0:
                    nb[a] = nb[q - 1 - nb[a]]
        return same
    for p in range(q + 1, q_end):
        if nb[p] <= nb[p - 1]:
            return False
    seen = np.uint64(0)
    for a in range(o, o_end):
        x = nb[a]
        rank = 0
        for p in range(q, q_end):
            rank += nb[p] < x
        if rank < m and nb[q + rank] == x:
            seen |= np.uint64(1) << np.uint64(rank)
            if keep_ranks:
                nb[a] = -1 - rank
    same = seen == (np.uint64(1) << np.uint64(m)) - np.uint64(1)
    if keep_ranks and not same:  # undo: a replaced entry equals the value at its place
        for a in range(o, o_end):
            if nb[a] < 0:
                nb[a] = nb[q - 1 - nb[a]]
    return same


@_jit()
def pattern_sort_rows(start, n_out, nb, wt, hw, uniq, ring, lo, hi):
    """For rows lo <= i < hi: ring[i] = 1 when O_i and I_i are the same set without repeats (every
    edge of the row on two faces: I_i, already ascending, is the row). Otherwise sort O_i in place (wt
    and hw alongside, unless empty). Either way put in uniq[i] the number of distinct columns of O_i
    and I_i together."""
    weighted = wt.shape[0] > 0
    cot = hw.shape[0] > 0
    empty_i, empty_f = nb[:0], hw[:0]
    for i in range(lo, hi):
        first, last = start[i], start[i] + n_out[i]
        if not weighted and _same_set(nb, first, last, last, start[i + 1], cot):
            ring[i] = 1
            uniq[i] = last - first
            continue
        ring[i] = 0
        if last - first > 32:  # a high-degree vertex (a fan centre): sort it properly
            order = np.argsort(nb[first:last], kind="mergesort") + first
            nb[first:last] = nb[order]
            if weighted:
                wt[first:last] = wt[order]
            if cot:
                hw[first:last] = hw[order]
        else:  # insertion sort: a triangle mesh's vertex has about six outgoing sides
            for p in range(first + 1, last):
                key = nb[p]
                kw = wt[p] if weighted else 1
                kh = hw[p] if cot else 0.0
                r = p - 1
                while r >= first and nb[r] > key:
                    nb[r + 1] = nb[r]
                    if weighted:
                        wt[r + 1] = wt[r]
                    if cot:
                        hw[r + 1] = hw[r]
                    r -= 1
                nb[r + 1] = key
                if weighted:
                    wt[r + 1] = kw
                if cot:
                    hw[r + 1] = kh
        uniq[i] = _merge_row(nb, wt, hw, first, last, last, start[i + 1], empty_i, empty_i, empty_f, 0)


@_jit()
def pattern_merge_rows(start, n_out, nb, wt, hw, ring, indptr, cols, counts, sums, lo, hi):
    """For rows lo <= i < hi: write the merge of the sorted O_i and I_i at cols[indptr[i]:] (for a ring
    row, I_i with count 2 everywhere, and hw summed over both directions through the ranks that
    pattern_sort_rows left in O_i)."""
    cot = hw.shape[0] > 0
    for i in range(lo, hi):
        mid, end = start[i] + n_out[i], start[i + 1]
        if ring[i]:
            w = indptr[i]
            for p in range(mid, end):
                cols[w + p - mid] = nb[p]
                counts[w + p - mid] = 2
                if cot:
                    sums[w + p - mid] = hw[p]
            if cot:  # O_i is the same set, unsorted: each entry holds -1 - its place in I_i
                for a in range(start[i], mid):
                    sums[w - 1 - nb[a]] += hw[a]
        else:
            _merge_row(nb, wt, hw, start[i], mid, mid, end, cols, counts, sums, indptr[i])


@_jit()
def pattern_offsets(by_block, start, n_out, fill_out, fill_in):
    """From the counts of pattern_count: start (row i holds O_i then I_i), n_out[i] = |O_i|, and where
    each cell block (fill_out[t]) and each source-row block (fill_in[r]) begins to write in row i."""
    blocks, n = by_block.shape[0], by_block.shape[2]
    start[0] = 0
    for i in range(n):
        a = start[i]
        for t in range(blocks):
            fill_out[t, i] = a
            a += by_block[t, 0, i]
        n_out[i] = a - start[i]
        for r in range(blocks):
            fill_in[r, i] = a
            for t in range(blocks):
                a += by_block[t, 1 + r, i]
        start[i + 1] = a







@_jit()
def clamp_negative(w, on_face, rel):
    """Replace the negative entries of w (those with on_face[k], unless on_face is empty) by rel x the
    mean of its positive ones, in place; return that floor."""
    masked = on_face.shape[0] > 0
    total = 0.0
    count = 0
    for k in range(w.shape[0]):
        if w[k] > 0 and (not masked or on_face[k]):
            total += w[k]
            count += 1
    floor = rel * (total / count) if count else 0.0
    for k in range(w.shape[0]):
        if w[k] < 0 and (not masked or on_face[k]):
            w[k] = floor
    return floor


@_jit()
def normalise_rows(indptr, data, stay, out, lo, hi):
    """For rows lo <= i < hi: out = data / (the row's sum, added left to right) as data * (1 / sum);
    a row that stays, or whose sum is not positive, gets zeros and stay[i] = 1."""
    for i in range(lo, hi):
        a, b = indptr[i], indptr[i + 1]
        s = 0.0
        for k in range(a, b):
            s += data[k]
        if not s > 0:
            stay[i] = 1
        scale = 0.0 if stay[i] else 1.0 / s
        for k in range(a, b):
            out[k] = data[k] * scale



def cached():
    """Whether the pass kernel's machine code is cached on disk (False: compiled in each process)."""
    return csr_rows._cache.__class__.__name__ != "NullCache"
