"""numba kernels behind :mod:`smoothcli.filters.denoising.engine` (imported only by it, and only when worth it).

Every kernel is compiled twice from one Python function: ``parallel`` (rows split over the threads
with ``prange``) and ``serial`` (the same loop, for one thread and for forked worker processes, where
GNU OpenMP must not be entered again). Each output row is computed by one thread from its inputs
alone, in the same order whatever the thread count, so the bytes never depend on it. fastmath stays
off. The numpy fallback in :mod:`smoothcli.filters.denoising.engine` computes the same formulas; the two agree
to rounding (a test checks it).

Neighbourhood builders run twice over their rows: once to count, once to fill (no growing buffers).
Scratch arrays (visit stamps, queues) are per block of rows, one block per thread.
"""
import types

import numpy as np
from numba import prange

from smoothcli.backend.jit_numba import njit


def _compile(func):
    """``(parallel, serial)`` dispatchers of ``func``. The serial one is compiled from a copy with its
    own name: numba's on-disk cache keys machine code by function name and signature, not by the
    ``parallel`` flag, so one name for both would load one variant's code for the other."""

    serial = types.FunctionType(func.__code__, func.__globals__, func.__name__ + "_serial",
                                func.__defaults__, func.__closure__)
    serial.__qualname__ = func.__qualname__ + "_serial"
    return njit(func, parallel=True), njit(serial, parallel=False)


def _blocks(n, nblocks):
    """Row ranges of ``nblocks`` nearly equal blocks (as an (nblocks + 1,) array of bounds)."""
    return (np.arange(nblocks + 1, dtype=np.int64) * n) // nblocks


# ------------------------------------------------------------------------------ neighbourhoods
@njit
def _sort_row(a, lo, hi):
    """Sort ``a[lo:hi]`` in place: insertion sort for the short rows neighbourhoods have (numpy's
    sort costs more in its call than in its work there)."""
    if hi - lo > 48:
        a[lo:hi].sort()
        return
    for i in range(lo + 1, hi):
        x = a[i]
        j = i - 1
        while j >= lo and a[j] > x:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = x


def _ring_rows(cptr, cidx, vfptr, vfidx, include_self, bounds, counts, out_ptr, out, fill):
    n_faces = len(cptr) - 1
    for b in prange(len(bounds) - 1):
        stamp = np.full(n_faces, -1, np.int64)
        for f in range(bounds[b], bounds[b + 1]):
            k = 0
            base = out_ptr[f] if fill else 0
            if not include_self:
                stamp[f] = f
            for c in range(cptr[f], cptr[f + 1]):
                v = cidx[c]
                for t in range(vfptr[v], vfptr[v + 1]):
                    g = vfidx[t]
                    if stamp[g] != f:
                        stamp[g] = f
                        if fill:
                            out[base + k] = g
                        k += 1
            if fill:
                _sort_row(out, base, base + k)
            else:
                counts[f] = k


ring_rows, ring_rows_serial = _compile(_ring_rows)


def _radius_rows(rptr, ridx, C, radius2, bounds, counts, out_ptr, out, fill):
    """Breadth-first search from each face through vertex-ring neighbours whose centroid lies within
    the radius of the start face's centroid (the face itself included)."""
    n_faces = len(rptr) - 1
    for b in prange(len(bounds) - 1):
        stamp = np.full(n_faces, -1, np.int64)
        queue = np.empty(n_faces, np.int64)
        for f in range(bounds[b], bounds[b + 1]):
            stamp[f] = f
            queue[0] = f
            head, tail = 0, 1
            while head < tail:
                g = queue[head]
                head += 1
                for t in range(rptr[g], rptr[g + 1]):
                    h = ridx[t]
                    if stamp[h] != f:
                        stamp[h] = f
                        d0 = C[h, 0] - C[f, 0]
                        d1 = C[h, 1] - C[f, 1]
                        d2 = C[h, 2] - C[f, 2]
                        if d0 * d0 + d1 * d1 + d2 * d2 <= radius2:
                            queue[tail] = h
                            tail += 1
            if fill:
                base = out_ptr[f]
                out[base:base + tail] = queue[:tail]
                _sort_row(out, base, base + tail)
            else:
                counts[f] = tail


radius_rows, radius_rows_serial = _compile(_radius_rows)


def _inner_edge_rows(pptr, pidx, aptr, aidx, pairs, bounds, counts, out_ptr, out, fill):
    """For each patch (a sorted row of ``pidx``): the side-sharing face pairs with both faces in it."""
    for b in prange(len(bounds) - 1):
        for g in range(bounds[b], bounds[b + 1]):
            lo, hi = pptr[g], pptr[g + 1]
            k = 0
            base = out_ptr[g] if fill else 0
            for s in range(lo, hi):
                a = pidx[s]
                for t in range(aptr[a], aptr[a + 1]):
                    e = aidx[t]
                    other = pairs[e, 1]
                    if other == a:
                        continue  # each pair is found from its first face only
                    # binary search of `other` in the sorted patch
                    left, right = lo, hi
                    while left < right:
                        mid = (left + right) // 2
                        if pidx[mid] < other:
                            left = mid + 1
                        else:
                            right = mid
                    if left < hi and pidx[left] == other:
                        if fill:
                            out[base + k] = e
                        k += 1
            if fill:
                _sort_row(out, base, base + k)
            else:
                counts[g] = k


inner_edge_rows, inner_edge_rows_serial = _compile(_inner_edge_rows)


def _vertex_faces(cptr, cidx, vfptr, out):
    """Counting sort of the corners by vertex: ``out[vfptr[v]:vfptr[v + 1]]`` lists the faces at v
    in increasing order (``vfptr`` from the counts)."""
    fill = vfptr[:-1].copy()
    for f in range(len(cptr) - 1):
        for c in range(cptr[f], cptr[f + 1]):
            v = cidx[c]
            out[fill[v]] = f
            fill[v] += 1


vertex_faces = njit(_vertex_faces)


@njit(inline="always")
def _sides(cptr, cidx, g, a, b):
    """How many sides {a, b} face g has."""
    g0, g1 = cptr[g], cptr[g + 1]
    n = 0
    for e in range(g0, g1):
        u = cidx[e]
        w = cidx[e + 1] if e + 1 < g1 else cidx[g0]
        if (u == a and w == b) or (u == b and w == a):
            n += 1
    return n


def _side_pairs(cptr, cidx, vfptr, vfidx, counts, out_ptr, out, fill, boundary):
    """Faces that share a side: row f lists the faces g > f with a side of f (once each, sorted).
    A side that no other face has (nor f itself twice) marks its ends as boundary vertices."""
    for f in prange(len(cptr) - 1):
        a0, a1 = cptr[f], cptr[f + 1]
        k = 0
        base = out_ptr[f] if fill else 0
        for c in range(a0, a1):
            a = cidx[c]
            b = cidx[c + 1] if c + 1 < a1 else cidx[a0]
            if a == b:
                continue  # a repeated corner is no side
            shared = _sides(cptr, cidx, f, a, b) > 1
            last = -1
            for t in range(vfptr[a], vfptr[a + 1]):
                g = vfidx[t]
                if g == f or g == last or _sides(cptr, cidx, g, a, b) == 0:
                    continue
                last = g  # a face listed twice at a (a repeated corner) counts once
                shared = True
                if g < f:
                    continue
                earlier = False  # g shares an earlier side of f too: one pair only
                for e in range(a0, c):
                    u = cidx[e]
                    w = cidx[e + 1]
                    if u != w and _sides(cptr, cidx, g, u, w) > 0:
                        earlier = True
                        break
                if not earlier:
                    if fill:
                        out[base + k] = g
                    k += 1
            if not shared and not fill:
                boundary[a] = True
                boundary[b] = True
        if fill:
            _sort_row(out, base, base + k)
        else:
            counts[f] = k


side_pairs, side_pairs_serial = _compile(_side_pairs)


# ------------------------------------------------------------------------------ per-iteration kernels
def _face_centroids(cptr, cidx, X, C):
    for f in prange(len(cptr) - 1):
        a, b = cptr[f], cptr[f + 1]
        s0 = s1 = s2 = 0.0
        for c in range(a, b):
            v = cidx[c]
            s0 += X[v, 0]
            s1 += X[v, 1]
            s2 += X[v, 2]
        k = b - a
        C[f, 0] = s0 / k
        C[f, 1] = s1 / k
        C[f, 2] = s2 / k


face_centroids, face_centroids_serial = _compile(_face_centroids)


def _face_normals_areas(cptr, cidx, X, N, A):
    """Unit normal (zero for zero area) and area of each face from its area vector, the sum of its
    fan triangles' cross products (the numpy form's formula, operation for operation)."""
    for f in prange(len(cptr) - 1):
        a, b = cptr[f], cptr[f + 1]
        o = cidx[a]
        s0 = s1 = s2 = 0.0
        for c in range(a + 1, b - 1):
            p, q = cidx[c], cidx[c + 1]
            u0, u1, u2 = X[p, 0] - X[o, 0], X[p, 1] - X[o, 1], X[p, 2] - X[o, 2]
            v0, v1, v2 = X[q, 0] - X[o, 0], X[q, 1] - X[o, 1], X[q, 2] - X[o, 2]
            s0 += u1 * v2 - u2 * v1
            s1 += u2 * v0 - u0 * v2
            s2 += u0 * v1 - u1 * v0
        L = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        A[f] = 0.5 * L
        if L > 0:
            N[f, 0], N[f, 1], N[f, 2] = s0 / L, s1 / L, s2 / L
        else:
            N[f, 0] = N[f, 1] = N[f, 2] = 0.0


face_normals_areas, face_normals_areas_serial = _compile(_face_normals_areas)


def _pair_distances(pairs, C, out):
    """``|C[i] - C[j]|`` for each pair (i, j)."""
    for t in prange(len(pairs)):
        i, j = pairs[t, 0], pairs[t, 1]
        d0, d1, d2 = C[i, 0] - C[j, 0], C[i, 1] - C[j, 1], C[i, 2] - C[j, 2]
        out[t] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


pair_distances, pair_distances_serial = _compile(_pair_distances)


def _spatial_weights(ptr, idx, C, areas, two_s2, out):
    """Per row entry (face f, neighbour j): ``areas[j] exp(-|C[f] - C[j]|^2 / two_s2)``."""
    for f in prange(len(ptr) - 1):
        for t in range(ptr[f], ptr[f + 1]):
            j = idx[t]
            d0, d1, d2 = C[f, 0] - C[j, 0], C[f, 1] - C[j, 1], C[f, 2] - C[j, 2]
            out[t] = areas[j] * np.exp(-(d0 * d0 + d1 * d1 + d2 * d2) / two_s2)


spatial_weights, spatial_weights_serial = _compile(_spatial_weights)




def _vertex_iterations(cptr, cidx, vfptr, vfidx, N, move, iterations, X, Y, plane, triangles):
    """``iterations`` vertex updates (Sun et al. 2007, eq. 7), ping-ponging between X and Y; returns
    the array that holds the result. Written as x_i + 1/|F_i| sum_f n_f (d_f - n_f . x_i) with the
    plane offsets d_f = n_f . c_f (one number per face and iteration, instead of a centroid).
    ``triangles``: every face has 3 corners, read without their ranges (the same sums in the same
    order; a quarter less time)."""
    n_faces = len(cptr) - 1
    for _ in range(iterations):
        for f in prange(n_faces):
            if triangles:
                u, v, w = cidx[3 * f], cidx[3 * f + 1], cidx[3 * f + 2]
                s0 = 0.0 + X[u, 0] + X[v, 0] + X[w, 0]
                s1 = 0.0 + X[u, 1] + X[v, 1] + X[w, 1]
                s2 = 0.0 + X[u, 2] + X[v, 2] + X[w, 2]
                plane[f] = (N[f, 0] * s0 + N[f, 1] * s1 + N[f, 2] * s2) / 3
                continue
            a, b = cptr[f], cptr[f + 1]
            s0 = s1 = s2 = 0.0
            for c in range(a, b):
                v = cidx[c]
                s0 += X[v, 0]
                s1 += X[v, 1]
                s2 += X[v, 2]
            k = b - a
            plane[f] = (N[f, 0] * s0 + N[f, 1] * s1 + N[f, 2] * s2) / k
        for i in prange(len(vfptr) - 1):
            a, b = vfptr[i], vfptr[i + 1]
            x0, x1, x2 = X[i, 0], X[i, 1], X[i, 2]
            if not move[i] or b == a:
                Y[i, 0], Y[i, 1], Y[i, 2] = x0, x1, x2
                continue
            s0 = s1 = s2 = 0.0
            for t in range(a, b):
                f = vfidx[t]
                n0, n1, n2 = N[f, 0], N[f, 1], N[f, 2]
                d = plane[f] - (n0 * x0 + n1 * x1 + n2 * x2)
                s0 += n0 * d
                s1 += n1 * d
                s2 += n2 * d
            k = b - a
            Y[i, 0] = x0 + s0 / k
            Y[i, 1] = x1 + s1 / k
            Y[i, 2] = x2 + s2 / k
        X, Y = Y, X
    return X


vertex_iterations, vertex_iterations_serial = _compile(_vertex_iterations)


def _unit(s0, s1, s2, out, f):
    L = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    if L > 0:
        out[f, 0], out[f, 1], out[f, 2] = s0 / L, s1 / L, s2 / L
    else:
        out[f, 0] = out[f, 1] = out[f, 2] = 0.0


_unit = njit(_unit, inline="always")


def _bilateral_pass(ptr, idx, spatial, N, inv2sr, out):
    """Zheng et al. 2011, local: n_i <- normalise(sum_j spatial_ij exp(-|n_i - n_j|^2 / 2 sr^2) n_j)
    (``spatial`` = area x spatial Gaussian, per row entry)."""
    for f in prange(len(ptr) - 1):
        m0, m1, m2 = N[f, 0], N[f, 1], N[f, 2]
        s0 = s1 = s2 = 0.0
        for t in range(ptr[f], ptr[f + 1]):
            j = idx[t]
            d0, d1, d2 = m0 - N[j, 0], m1 - N[j, 1], m2 - N[j, 2]
            w = spatial[t] * np.exp(-(d0 * d0 + d1 * d1 + d2 * d2) * inv2sr)
            s0 += w * N[j, 0]
            s1 += w * N[j, 1]
            s2 += w * N[j, 2]
        _unit(s0, s1, s2, out, f)


bilateral_pass, bilateral_pass_serial = _compile(_bilateral_pass)


def _sun_pass(ptr, idx, N, threshold, out):
    """Sun et al. 2007: n_i <- normalise(sum_j max(0, n_i . n_j - T)^2 n_j)."""
    for f in prange(len(ptr) - 1):
        m0, m1, m2 = N[f, 0], N[f, 1], N[f, 2]
        s0 = s1 = s2 = 0.0
        for t in range(ptr[f], ptr[f + 1]):
            j = idx[t]
            x = m0 * N[j, 0] + m1 * N[j, 1] + m2 * N[j, 2] - threshold
            if x > 0:
                w = x * x
                s0 += w * N[j, 0]
                s1 += w * N[j, 1]
                s2 += w * N[j, 2]
        _unit(s0, s1, s2, out, f)


sun_pass, sun_pass_serial = _compile(_sun_pass)


def _side_saliency(pairs, N, out):
    """|n_p - n_q| of each pair of side-sharing faces: once per side, not once per patch that holds it
    (a side is inner to about ten patches)."""
    for e in prange(len(pairs)):
        p, q = pairs[e, 0], pairs[e, 1]
        d0, d1, d2 = N[p, 0] - N[q, 0], N[p, 1] - N[q, 1], N[p, 2] - N[q, 2]
        out[e] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


side_saliency, side_saliency_serial = _compile(_side_saliency)


def _patch_consistency(pptr, pidx, eptr, eidx, saliency, N, A, H, M):
    """Zhang et al. 2015 eq. 3 per patch: H = (largest normal difference) x (largest inner-edge
    saliency) / (sum of inner-edge saliencies + 1e-9), inf without inner edges; and the patch's
    area-weighted mean normal M (``saliency`` from :func:`_side_saliency`)."""
    for g in prange(len(pptr) - 1):
        lo, hi = pptr[g], pptr[g + 1]
        big = -1.0
        s0 = s1 = s2 = 0.0
        for s in range(lo, hi):
            i = pidx[s]
            a0, a1, a2 = N[i, 0], N[i, 1], N[i, 2]
            w = A[i]
            s0 += w * a0
            s1 += w * a1
            s2 += w * a2
            for t in range(s + 1, hi):
                j = pidx[t]
                d0, d1, d2 = a0 - N[j, 0], a1 - N[j, 1], a2 - N[j, 2]
                d = d0 * d0 + d1 * d1 + d2 * d2
                if d > big:
                    big = d
        _unit(s0, s1, s2, M, g)
        top, total = -1.0, 0.0
        for t in range(eptr[g], eptr[g + 1]):
            tv = saliency[eidx[t]]
            total += tv
            if tv > top:
                top = tv
        if top < 0 or big < 0:
            H[g] = np.inf
        else:
            H[g] = np.sqrt(big) * top / (total + 1e-9)


patch_consistency, patch_consistency_serial = _compile(_patch_consistency)


def _select_guidance(pptr, pidx, H, M, G):
    """The guidance normal of face f: the mean normal of the most consistent patch containing f (the
    first of equal ones in face order)."""
    for f in prange(len(pptr) - 1):
        best = np.inf
        pick = np.int64(f)  # (a parfor index must not be assigned to a variable that changes)
        for t in range(pptr[f], pptr[f + 1]):
            h = H[pidx[t]]
            if h < best:
                best = h
                pick = np.int64(pidx[t])
        G[f, 0] = M[pick, 0]
        G[f, 1] = M[pick, 1]
        G[f, 2] = M[pick, 2]


select_guidance, select_guidance_serial = _compile(_select_guidance)


def _joint_bilateral(ptr, idx, C, N, A, G, inv2ss, inv2sr, out):
    """n_i <- normalise(sum_j A_j exp(-|c_i - c_j|^2 / 2 ss^2 - |g_i - g_j|^2 / 2 sr^2) n_j)."""
    for f in prange(len(ptr) - 1):
        c0, c1, c2 = C[f, 0], C[f, 1], C[f, 2]
        g0, g1, g2 = G[f, 0], G[f, 1], G[f, 2]
        s0 = s1 = s2 = 0.0
        for t in range(ptr[f], ptr[f + 1]):
            j = idx[t]
            d0, d1, d2 = c0 - C[j, 0], c1 - C[j, 1], c2 - C[j, 2]
            e0, e1, e2 = g0 - G[j, 0], g1 - G[j, 1], g2 - G[j, 2]
            w = A[j] * np.exp(-(d0 * d0 + d1 * d1 + d2 * d2) * inv2ss - (e0 * e0 + e1 * e1 + e2 * e2) * inv2sr)
            s0 += w * N[j, 0]
            s1 += w * N[j, 1]
            s2 += w * N[j, 2]
        _unit(s0, s1, s2, out, f)


joint_bilateral, joint_bilateral_serial = _compile(_joint_bilateral)


def cached():
    """Whether the kernels' machine code is cached on disk (False: compiled in each process)."""
    return vertex_iterations._cache.__class__.__name__ != "NullCache"
