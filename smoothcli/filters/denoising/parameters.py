"""The parameters of feature-preserving denoising, declared once: their ranges, literature values, how
each is chosen from the mesh, units and references. The engine validates with this table and the
registry entry (:mod:`smoothcli.filters.denoise`) builds the command's options from it; it imports no
numpy, so that ``smoothcli --help`` stays quick.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from smoothcli.errors import ParameterError

# ---------------------------------------------------------------------------------------------------
# The parameters, declared once: the CLI, the validation and the registry read this table.


@dataclass(frozen=True)
class Parameter:
    """One parameter of :func:`denoise`: type, valid range, literature values, how it is chosen from
    the mesh when not given, units, help text and reference."""

    name: str
    kind: type  # int or float
    low: float
    high: float
    low_open: bool
    high_open: bool
    literature: dict  # method -> the literature's value (the methods that take the parameter)
    from_mesh: str  # how denoise chooses it when it is not given ("" : the literature's value)
    units: str
    help: str
    reference: str

    def range_text(self) -> str:
        lo = "<" if self.low_open else "<="
        hi = "<" if self.high_open else "<="
        return f"{self.low:g} {lo} {self.name} {hi} {self.high:g}"

    def check(self, value):
        """``value`` converted to the parameter's type, or ParameterError naming the valid range."""
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if ok and self.kind is int:
            ok = float(value).is_integer()
        if ok:
            x = self.kind(value)
            ok = math.isfinite(x) and (x > self.low if self.low_open else x >= self.low) \
                and (x < self.high if self.high_open else x <= self.high)
        if not ok:
            kind = "an integer" if self.kind is int else "a number"
            raise ParameterError(f"{self.name} must be {kind} with {self.range_text()}, got {value!r}")
        return x


METHODS = ("guided", "bilateral", "sun")
BOUNDARIES = ("free", "fixed")
DEFAULTS = ("mesh", "literature")
DEFAULT_METHOD = "guided"
_ZHANG, _ZHENG, _SUN = "Zhang et al. 2015", "Zheng et al. 2011", "Sun et al. 2007"
PARAMETERS = {p.name: p for p in (
    Parameter("normal_iterations", int, 1, 500, False, False, {"guided": 20, "bilateral": 20, "sun": 20},
              "the count, up to the literature's, with the least estimated error (SURE)",
              "iterations", "normal filtering iterations (guided: each one followed by the vertex iterations)",
              f"{_ZHANG}; {_ZHENG}; {_SUN}"),
    Parameter("vertex_iterations", int, 1, 500, False, False, {"guided": 10, "bilateral": 10, "sun": 50}, "",
              "iterations", "vertex update iterations (guided: after every normal iteration)",
              f"{_SUN}, eq. 7"),
    Parameter("sigma_s", float, 0.0, 10.0, True, False, {"guided": 1.0, "bilateral": 1.0}, "",
              "mean distances between the centroids of side-sharing faces",
              "width of the spatial Gaussian on centroid distances", f"{_ZHANG}; {_ZHENG}"),
    Parameter("sigma_r", float, 0.0, 10.0, True, False, {"guided": 0.35, "bilateral": 0.35},
              "0.35 x sqrt(noise / 0.28 mean edge lengths), within [0.2, 0.5]",
              "normal difference |n_i - n_j| (0 to 2; 0.35 is about 20 degrees)",
              "width of the range Gaussian on (guidance) normal differences", f"{_ZHANG}; {_ZHENG}"),
    Parameter("radius", float, 0.0, 10.0, True, False, {"guided": 2.0}, "",
              "mean distances between the centroids of side-sharing faces",
              "radius of the neighbourhood the guided filter averages over", _ZHANG),
    Parameter("threshold", float, 0.0, 1.0, False, True, {"sun": 0.5}, "",
              "cosine of the angle between normals (n_i . n_j)",
              "normals whose dot product with the face's is at most T get no weight", _SUN),
    Parameter("blend", float, 0.0, 1.0, False, False, {"guided": 0.0, "bilateral": 0.0, "sun": 0.0},
              "the weight with the least estimated error (SURE), in steps of 0.1", "fraction (0 to 1)",
              "share of the output taken from the isotropic Taubin low-pass (10 iterations, lambda 0.5, "
              "kPB 0.1) of the same input: 0 is the normal filter alone",
              "Taubin 1995; Stein 1981 (SURE)"),
)}


def check_parameter(name, value):
    """``value`` of parameter ``name`` checked against :data:`PARAMETERS` (None passes: from the mesh).

    Examples
    --------
    >>> check_parameter("sigma_r", 0.35)
    0.35
    >>> check_parameter("radius", -1)
    Traceback (most recent call last):
    ...
    smoothcli.errors.ParameterError: radius must be a number with 0 < radius <= 10, got -1
    """
    return None if value is None else PARAMETERS[name].check(value)
