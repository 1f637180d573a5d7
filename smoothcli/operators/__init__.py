"""Sparse operators for smoothing: uniform, distance, gaussian and cotangent weights, boundary rules.

The smoothing operator is a row-stochastic matrix ``W``: one smoothing pass is ``x <- x + c (W x - x)``,
i.e. ``Delta x_i = sum_j w_ij (x_j - x_i) / sum_j w_ij``. Rows of vertices that must not move (fixed
boundary, pinned, isolated, or every weight zero) are identity rows, so ``W x - x`` is 0 there.
``K = I - W`` has its eigenvalues in ``[0, 2]``, the interval on which the Taubin transfer function is
read.

- :mod:`~smoothcli.operators.pattern`: :func:`edge_pattern`, the CSR structure every operator uses;
- :mod:`~smoothcli.operators.weights`: the weightings (:data:`WEIGHTS`) and the clamping of cotangents;
- :mod:`~smoothcli.operators.boundary`: the boundary rules (:data:`BOUNDARIES`) and pins;
- :mod:`~smoothcli.operators.smoothing`: :func:`smoothing_operator` (CSR), :func:`operator_parts`,
  :func:`normalise`;
- :mod:`~smoothcli.operators.uniform`: :class:`UniformOperator` (neighbour lists, the uniform case) and
  :func:`uniform_operator`;
- :mod:`~smoothcli.operators.laplace`: the raw :func:`cotangent_matrix` and :func:`mass_matrix`.

Operators are built on :mod:`smoothcli.backend` (compiled or numpy builds, the same arrays).
"""
from smoothcli.operators.boundary import BOUNDARIES, pinned_mask
from smoothcli.operators.laplace import cotangent_matrix, mass_matrix
from smoothcli.operators.pattern import edge_pattern
from smoothcli.operators.smoothing import normalise, operator_parts, smoothing_operator
from smoothcli.operators.uniform import UniformOperator, uniform_operator
from smoothcli.operators.weights import WEIGHTS, check_weights

__all__ = ["smoothing_operator", "uniform_operator", "operator_parts", "normalise", "cotangent_matrix",
           "mass_matrix", "check_weights", "pinned_mask", "WEIGHTS", "BOUNDARIES", "UniformOperator",
           "edge_pattern"]
