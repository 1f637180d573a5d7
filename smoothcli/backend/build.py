"""Operator builds that run on the back end: the edge pattern (compiled or numpy), the cotangent
weights riding on it, row normalisation and the clamping of negative weights.

These take plain arrays (polygon groups, segments, CSR data); :mod:`smoothcli.operators` turns cells
into them and the results into operators.
"""
from __future__ import annotations

import numpy as np

from smoothcli.backend import policy
from smoothcli.backend.arrays import index_arrays, kernel_array

# Without the compiled kernels, meshes from this many rows use scipy's sparse sums (its import, about
# 0.2 s, pays off); smaller ones, numpy only, so that a batch of small files never imports scipy.
SCIPY_ROWS = 50_000
_MAX_BUILD_BLOCKS = 4  # parallel blocks of the edge-pattern build (its counts grow with their square)


def _use_numba(backend, n, d=3):
    """Whether a build of ``n`` rows runs compiled: the ``backend`` asked for (None: the size rule)
    and the kernels load."""
    use = backend or policy.choose_backend(n, 0, d, build=True)
    return use == "numba" and policy.kernels() is not None


def pattern_arrays(polygons, segments, n, backend=None):
    """CSR structure of the edges of polygon groups and curve segments, with the faces on each edge.

    Parameters
    ----------
    polygons : list of (m, k) int64 arrays, k >= 3
        Polygon groups (the sides are cyclic). Degenerate sides (i, i) are skipped.
    segments : (s, 2) int64 array or None
        Curve segments: edges that no face uses (count 0) unless a polygon side is the same edge.
    n : int
        Number of rows; vertices on no edge get empty rows.
    backend : {'numba', 'scipy', None}
        None: :func:`~smoothcli.backend.choose_backend` for a build. Both give identical arrays.

    Returns
    -------
    ``(indptr, indices, counts)``, int32 (int64 past 2**31 entries): each row's columns ascending,
    both directions of every edge, and the number of polygon sides on it. A corner outside
    ``[0, n)`` raises ValueError.

    Notes
    -----
    numba: every side is a half-edge; a counting sort by row of the outgoing ends, a transpose of
    them that gives every row its incoming ends already sorted, a sort of the (about six) outgoing
    ends of each row, and a merge of the two lists into distinct columns (see ``_numba``). Cells and
    rows in blocks, one per thread. numpy: one sort of the packed undirected keys (half the entries
    of the directed ones); the upper triangle plus its transpose gives both directions.

    Examples
    --------
    >>> indptr, indices, counts = pattern_arrays([np.array([[0, 1, 2], [0, 2, 3]])], None, 4)
    >>> indptr.tolist(), indices.tolist()
    ([0, 3, 5, 8, 10], [1, 2, 3, 0, 2, 0, 1, 3, 0, 2])
    >>> counts.tolist()  # the diagonal 0-2 is shared by both triangles
    [1, 2, 1, 1, 1, 2, 1, 1, 1, 1]
    """
    groups = [kernel_array(g, np.int64) for g in polygons if len(g)]
    seg = np.zeros((0, 2), np.int64) if segments is None else kernel_array(segments, np.int64)
    n = int(n)
    for g in groups + [seg]:
        if g.ndim != 2 or (g.shape[1] != 2 if g is seg else g.shape[1] < 3):
            raise ValueError(f"cells must be (m, k) arrays, k >= 3 for polygons and k = 2 for segments, "
                             f"got shape {g.shape}")
    if len(seg):
        groups.append(seg)
    weights = [1] * (len(groups) - bool(len(seg))) + [0] * bool(len(seg))
    if _use_numba(backend, n):
        indptr, indices, counts, _ = _pattern_numba(policy.kernels(), groups, weights, n)
    else:
        if any(len(g) and (g.min() < 0 or g.max() >= n) for g in groups):
            raise ValueError(f"cell indices must be in [0, {n})")
        indptr, indices, counts = _pattern_numpy(groups, weights, n)
    return index_arrays(indptr, indices) + (counts,)


def cotangent_pattern(V, triangles, segments, n, degenerate_rel, backend=None):
    """:func:`pattern_arrays` of triangles and segments, with the raw cotangent weights
    ``(cot a + cot b) / 2`` of the triangles aligned with it, in one compiled build; or None when the
    compiled kernels are not in use (the caller then takes the scipy path).

    Returns ``(indptr, indices, counts, weights)``; a triangle whose double area is at most
    ``degenerate_rel`` x the sum of its squared sides contributes nothing, edges on no triangle weigh 0.

    Examples
    --------
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> got = cotangent_pattern(V, np.array([[0, 1, 2]]), None, 3, 1e-12, backend="numba")
    >>> got is None or bool(np.allclose(got[3], [0.5, 0.5, 0.5, 0, 0.5, 0]))
    True
    """
    n = int(n)
    if not _use_numba(backend, n, V.shape[1]):
        return None
    tri = kernel_array(np.reshape(triangles, (-1, 3)), np.int64)
    groups, weights = [tri], [1]
    if segments is not None and len(segments):
        groups.append(kernel_array(np.reshape(segments, (-1, 2)), np.int64))
        weights.append(0)
    indptr, indices, counts, raw = _pattern_numba(policy.kernels(), groups, weights, n, (V, degenerate_rel))
    return index_arrays(indptr, indices) + (counts, raw)


def _pattern_numba(k, groups, weights, n, cot=None):
    """The compiled edge-pattern build (see ``_numba``). With ``cot = (V, degenerate_rel)``
    (groups[0] triangles), also the raw cotangent weights aligned with the pattern, else None."""
    # Cell blocks and row blocks alike. The counts take blocks x (1 + blocks) x n int32: a few blocks
    # give most of the gain (the build is bound by memory), so more cores do not grow that square.
    blocks = min(policy.blocks(n), _MAX_BUILD_BLOCKS)
    rows = np.array(policy.bounds(n, blocks), np.int64)
    # by_block[t, 0, i]: outgoing sides of row i in cell block t; by_block[t, 1 + r, j]: incoming
    # sides of row j from source rows in row block r. Each block writes only its own counts,
    # and its own part of every row: no two threads ever write one place.
    by_block = np.zeros((blocks, 1 + blocks, n), np.int32)
    with policy.Team(blocks) as team:
        for g in groups:  # the range check is part of the count (a separate min and max cost 5 ms)
            cells = policy.bounds(len(g), blocks)
            bad = np.zeros(blocks, np.int64)

            def count(t, g=g, cells=cells, bad=bad, by_block=by_block):  # bound here: freed below
                bad[t] = k.pattern_count_rows(g, rows, by_block[t], cells[t], cells[t + 1])

            team.run(count)
            if bad.any():
                raise ValueError(f"cell indices must be in [0, {n})")
        start = np.empty(n + 1, np.int64)  # row i: O_i, then I_i
        n_out = np.empty(n, np.int32)
        # Fresh memory costs a page fault on first touch: the smallest dtypes that fit.
        fill_out = np.empty((blocks, n), np.int32 if 2 * sum(g.size for g in groups) < 2**31 else np.int64)
        fill_in = np.empty_like(fill_out)
        k.pattern_offsets(by_block, start, n_out, fill_out, fill_in)
        del by_block
        nb = np.empty(start[n], np.int32)
        wt = np.empty(start[n] if 0 in weights else 0, np.int32)  # all ones: not stored
        V, rel = cot if cot is not None else (np.zeros((0, 3)), 0.0)
        V = kernel_array(V, np.float64)
        hw = np.empty(start[n] if cot is not None else 0)  # half cotangent weight of every side
        for g, w in zip(groups, weights, strict=True):
            cells = policy.bounds(len(g), blocks)
            team.run(lambda t, g=g, w=w, cells=cells, fill=fill_out: k.pattern_scatter_rows(
                g, w, fill[t], nb, wt, V, float(rel), hw, cells[t], cells[t + 1]))
        del fill_out
        # source rows of block t append to their columns after the blocks before them: lists ascend
        team.run(lambda t, fill=fill_in: k.pattern_transpose_rows(start, n_out, nb, wt, hw, fill[t], rows[t],
                                                                  rows[t + 1]))
        del fill_in
        uniq = np.empty(n, np.int64)
        ring = np.empty(n, np.uint8)
        team.run(lambda t: k.pattern_sort_rows(start, n_out, nb, wt, hw, uniq, ring, rows[t], rows[t + 1]))
        indptr = np.zeros(n + 1, np.int64)
        np.cumsum(uniq, out=indptr[1:])
        indices = np.empty(indptr[n], np.int32)
        counts = np.empty(indptr[n], np.int32)
        sums = np.empty(indptr[n] if cot is not None else 0)
        team.run(lambda t: k.pattern_merge_rows(start, n_out, nb, wt, hw, ring, indptr, indices, counts, sums,
                                                rows[t], rows[t + 1]))
    return indptr, indices, counts, (sums if cot is not None else None)


def _pattern_numpy(groups, weights, n):
    sides = [(g[:, 0], g[:, 1]) if g.shape[1] == 2 else (g.ravel(), np.roll(g, -1, axis=1).ravel())
             for g in groups]
    if not sides:
        return np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int32)
    a = np.concatenate([s[0] for s in sides])
    b = np.concatenate([s[1] for s in sides])
    unweighted = all(wk == 1 for wk in weights)
    w = None if unweighted else np.concatenate(
        [np.full(len(s[0]), wk, np.int64) for s, wk in zip(sides, weights, strict=True)])
    keep = a != b
    if not keep.all():
        a, b = a[keep], b[keep]
        w = None if w is None else w[keep]
    del keep
    key = np.minimum(a, b)
    key <<= 32
    np.maximum(a, b, out=a)
    key |= a  # packed undirected keys: half the entries of the directed ones
    del a, b
    if unweighted:
        key.sort()
    else:
        order = np.argsort(key, kind="stable")
        key, w = key[order], w[order]
    first = np.empty(len(key), dtype=bool)
    first[:1] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    del first
    count = (np.diff(starts, append=len(key)) if unweighted else np.add.reduceat(w, starts)).astype(np.int32)
    key = key[starts]
    del starts
    upper_rows, upper_cols = key >> 32, key & 0xFFFFFFFF
    del key
    if n >= SCIPY_ROWS:
        return _both_directions_scipy(upper_rows, upper_cols, count, n)
    return _both_directions_numpy(upper_rows, upper_cols, count, n)


def _both_directions_scipy(rows, cols, count, n):
    """Both directions of the sorted upper-triangle entries: scipy adds the transpose (a counting sort
    in C), fastest on big meshes."""
    import scipy.sparse as sp

    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    # +1 keeps segment-only edges (count 0) from being dropped as zeros by the sparse sum.
    upper = sp.csr_matrix((count + 1, cols.astype(np.int32), indptr), shape=(n, n))
    both = (upper + upper.T).tocsr()
    both.sort_indices()
    counts = both.data.astype(np.int32)
    counts -= 1
    return both.indptr, both.indices, counts


def _both_directions_numpy(rows, cols, count, n):
    """The same arrays without scipy (whose import costs about 0.2 s, most of a small file's run): in
    row i, the entries (i, j < i) are the transposed ones, in the order of a stable sort by j, and
    come before the upper ones (i, j > i), already sorted."""
    n_upper, n_lower = np.bincount(rows, minlength=n), np.bincount(cols, minlength=n)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(n_upper + n_lower, out=indptr[1:])
    indices = np.empty(indptr[n], np.int32)
    counts = np.empty(indptr[n], np.int32)
    e = np.arange(len(rows))
    upper_at = indptr[:-1] + n_lower  # where row i's upper entries begin
    place = upper_at[rows] + (e - (np.cumsum(n_upper) - n_upper)[rows])
    indices[place], counts[place] = cols, count
    order = np.argsort(cols, kind="stable")
    lower_rows = cols[order]
    place = indptr[:-1][lower_rows] + (e - (np.cumsum(n_lower) - n_lower)[lower_rows])
    indices[place], counts[place] = rows[order], count[order]
    return indptr, indices, counts


def normalise_rows(indptr, data, stay, backend=None):
    """Each row of a CSR's data divided by its sum (zeros where the vertex stays or the row sums to no
    positive number), and ``stay`` with those rows added: ``(data, stay)``, both new arrays.

    Sums run left to right over each row, and rows scale by ``1 / sum``, in both back ends: the same
    bits. ``backend=None`` runs compiled when the kernels are loaded already.

    Examples
    --------
    >>> data, stay = normalise_rows(np.array([0, 2, 2, 3]), np.array([1.0, 3.0, 5.0]), np.zeros(3, bool))
    >>> data.tolist(), stay.tolist()
    ([0.25, 0.75, 1.0], [False, True, False])
    """
    n = len(indptr) - 1
    stay = np.asarray(stay, dtype=bool)
    k = policy._State.kernels if backend is None else (policy.kernels() if backend == "numba" else None)
    if k is not None and len(data) >= policy.MIN_ROWS_WARM:
        out, flags = np.empty(len(data)), stay.astype(np.uint8)
        ip = np.asarray(indptr, dtype=np.int64)
        data = kernel_array(data, np.float64)
        blocks = policy.blocks(n, once=True)
        rows = policy.bounds(n, blocks)
        policy.in_blocks(blocks, lambda t: k.normalise_rows(ip, data, flags, out, rows[t], rows[t + 1]))
        return out, flags.view(bool)
    rows = np.repeat(np.arange(n, dtype=np.int32), np.diff(indptr))
    sums = np.bincount(rows, weights=data, minlength=n)
    stay = stay | ~(sums > 0)
    scale = np.where(stay, 0.0, 1.0 / np.where(sums > 0, sums, 1.0))
    return data * scale[rows], stay


def clamp_negative(w, on_face=None, rel=1e-3, backend=None):
    """Replace, in place, the negative entries of ``w`` (only where ``on_face``, if given) by ``rel`` x
    the mean of its positive entries (there too); return that floor (0 when none is positive).

    ``backend='numba'``: the compiled loop (one pass to average, one to clamp), else numpy; the two sum
    the positive entries in different orders, so the floor may differ in its last bits.

    Examples
    --------
    >>> w = np.array([1.0, -2.0, 3.0])
    >>> clamp_negative(w, rel=0.5), w.tolist()
    (1.0, [1.0, 1.0, 3.0])
    """
    mask = None if on_face is None else np.asarray(on_face, dtype=bool)
    k = policy.kernels() if backend == "numba" else None
    if k is not None and len(w) >= policy.MIN_ROWS_WARM and w.flags.writeable and w.flags.c_contiguous \
            and w.dtype == np.float64:
        return float(k.clamp_negative(w, np.zeros(0, bool) if mask is None else mask, float(rel)))
    positive = w > 0 if mask is None else mask & (w > 0)
    n_pos = np.count_nonzero(positive)
    floor = rel * (np.where(positive, w, 0.0).sum() / n_pos) if n_pos else 0.0
    np.putmask(w, w < 0 if mask is None else mask & (w < 0), floor)
    return float(floor)
