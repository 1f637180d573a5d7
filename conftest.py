"""Collection for the whole suite (doctests of the package included)."""
import importlib.util

# The compiled kernels' module imports numba at its top: without the optional `fast` extra there is
# nothing to collect in it (its kernels are tested through smoothcli.backend, numba's half skipped).
collect_ignore = [] if importlib.util.find_spec("numba") else ["smoothcli/backend/_numba.py"]
