"""Collection for the whole suite (doctests of the package included)."""
import importlib.util
import pathlib

# The compiled kernels' modules (named *_numba.py) import numba at their top: without the optional
# `fast` extra there is nothing to collect in them (their kernels are tested through the modules that
# load them, numba's half skipped).
_COMPILED = sorted(str(p.relative_to(pathlib.Path(__file__).parent))
                   for p in pathlib.Path(__file__).parent.joinpath("smoothcli").rglob("*_numba.py"))
collect_ignore = [] if importlib.util.find_spec("numba") else _COMPILED
