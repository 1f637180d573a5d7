"""The back end: how the smoothing passes and the operator builds run, compiled (numba) or not.

- :mod:`~smoothcli.backend.policy`: which back end a job takes (``SMOOTHCLI_BACKEND``, numba's
  availability, the cost model), threads, :func:`warm_up`, :func:`backend_info`;
- :mod:`~smoothcli.backend.passes`: the pass engine, :func:`apply_passes`, :func:`iterate_passes`, :func:`combine`,
  :func:`matvec`;
- :mod:`~smoothcli.backend.build`: the edge-pattern build, cotangent weights, row normalisation and
  clamping that :mod:`smoothcli.operators` builds its operators with;
- ``_numba``: the compiled kernels (the optional ``fast`` extra), imported only when a job repays it.

Importing this package imports neither scipy nor numba.
"""
from smoothcli.backend.passes import apply_passes, combine, iterate_passes, matvec
from smoothcli.backend.policy import ENV_BACKEND, backend_info, choose_backend, get_threads, set_threads, warm_up

__all__ = ["apply_passes", "iterate_passes", "combine", "matvec", "choose_backend", "warm_up", "set_threads",
           "get_threads", "backend_info", "ENV_BACKEND"]
