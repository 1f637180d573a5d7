"""Whose process smoothcli runs in: its own (the command line's ``main`` says so before anything else)
or someone else's (smoothcli imported as a library). Only in its own process does smoothcli change
the state of a library it uses (numba's BLAS probe, see :mod:`smoothcli.backend.jit_numba`). Imports
nothing, so that ``--help`` stays free of numpy."""

_OWN = False


def own(flag=True):
    """Declare the process smoothcli's own (or, ``flag=False``, not)."""
    global _OWN
    _OWN = bool(flag)


def owned() -> bool:
    """Whether :func:`own` declared the process smoothcli's own."""
    return _OWN
