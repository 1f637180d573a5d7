"""Feature-preserving denoising (guided, bilateral and Sun normal filtering, the Sun vertex update): the
implementation behind the ``denoise`` family (:mod:`smoothcli.filters.denoise`, its registry entry).

- :mod:`~smoothcli.filters.denoising.parameters`: the parameter table (ranges, literature values, units);
- :mod:`~smoothcli.filters.denoising.engine`: the normal filters, the vertex update, the parameters
  chosen from the mesh (noise level, SURE) and :func:`~smoothcli.filters.denoising.engine.denoise`;
- :mod:`~smoothcli.filters.denoising.kernels_numba`: its compiled kernels (the ``fast`` extra).

Importing this package imports nothing heavy; the engine imports numpy.
"""
