"""The one way smoothcli compiles a kernel with numba (the optional ``fast`` extra): machine code cached
on disk, the GIL released, fastmath off (the compiled kernels give the bits of their numpy forms), and,
where the cache cannot be written (a read-only install), compiled in each process instead."""
import sys

import numba

from smoothcli import _process


def _arraymath_without_blas_probe():
    """Import numba's ``numba.np.arraymath`` with scipy.linalg unavailable (a None entry in
    ``sys.modules``, Python's way of making a module unimportable), then make it importable again.

    Why: numba imports arraymath when it first compiles or loads a kernel, and arraymath probes for
    a BLAS by importing scipy.linalg (0.15-0.3 s: more than a batch of 60 small pairs spends measuring
    its distances); the probe's answer only chooses how ``np.correlate`` and ``np.convolve`` loop in
    compiled code, which no smoothcli kernel calls (``np.dot`` and ``np.linalg`` look for the BLAS
    when they are compiled, and still find it). Done only in smoothcli's own process (the command
    line), before anything imported scipy.linalg or arraymath.
    """
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    sys.modules["scipy.linalg"] = None
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if "scipy.linalg" in sys.modules and sys.modules["scipy.linalg"] is None:
            del sys.modules["scipy.linalg"]


if _process.owned():
    _arraymath_without_blas_probe()


def njit(func=None, **options):
    """``numba.njit`` with smoothcli's settings and ``options`` (``parallel``, ``inline``, ...); a
    decorator with or without its call (``@njit``, ``@njit(parallel=True)``)."""

    def decorate(f):
        try:
            return numba.njit(cache=True, nogil=True, fastmath=False, **options)(f)
        except Exception:  # no writable cache location (read-only install): compile in each process
            return numba.njit(cache=False, nogil=True, fastmath=False, **options)(f)

    return decorate(func) if func is not None else decorate
