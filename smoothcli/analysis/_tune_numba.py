"""The compiled search-time normal error of :mod:`smoothcli.analysis.tune_criteria` (numba).

Imported only once ``tune`` has loaded the compiled smoothing kernels (so numba is already paid
for); the numpy form serves otherwise, with the same formula. One loop over the triangles, no
temporaries; the angles themselves are left to numpy's vectorised ``arctan2`` (a scalar ``atan2``
in the loop costs several times the rest). fastmath off, so results do not depend on the CPU.
"""
import math

from smoothcli.backend.jit_numba import njit as _jit


@_jit
def triangle_sides(X, f0, f1, f2, nx, ny, nz, side, dot):
    """For each triangle (f0, f1, f2) of X with area vector m and the unit normal n: ``dot = n . m``
    and ``side = sqrt(|m|^2 - dot^2)`` (= |n x m|), or ``side = -1`` when m is zero."""
    for k in range(len(f0)):
        a, b, c = f0[k], f1[k], f2[k]
        ux, uy, uz = X[b, 0] - X[a, 0], X[b, 1] - X[a, 1], X[b, 2] - X[a, 2]
        vx, vy, vz = X[c, 0] - X[a, 0], X[c, 1] - X[a, 1], X[c, 2] - X[a, 2]
        mx, my, mz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        mm = mx * mx + my * my + mz * mz
        d = nx[k] * mx + ny[k] * my + nz[k] * mz
        dot[k] = d
        side[k] = math.sqrt(max(mm - d * d, 0.0)) if mm > 0.0 else -1.0
