"""The one way smoothcli compiles a kernel with numba (the optional ``fast`` extra): machine code cached
on disk, the GIL released, fastmath off (the compiled kernels give the bits of their numpy forms), and,
where the cache cannot be written (a read-only install), compiled in each process instead."""
import numba


def njit(func=None, **options):
    """``numba.njit`` with smoothcli's settings and ``options`` (``parallel``, ``inline``, ...); a
    decorator with or without its call (``@njit``, ``@njit(parallel=True)``)."""

    def decorate(f):
        try:
            return numba.njit(cache=True, nogil=True, fastmath=False, **options)(f)
        except Exception:  # no writable cache location (read-only install): compile in each process
            return numba.njit(cache=False, nogil=True, fastmath=False, **options)(f)

    return decorate(func) if func is not None else decorate
