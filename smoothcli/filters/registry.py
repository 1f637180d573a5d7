"""The filter registry: every filter family declares one :class:`FilterSpec` in a module of its own.

A family module in :mod:`smoothcli.filters` (``laplacian.py``, ``taubin.py``, ...) defines ``SPEC``:
its name, a one-line summary, a literature reference, its parameters (name, type, default, valid
range or choices, help), whether it is linear (then ``response(k, **params)`` is its transfer
function, which ``smoothcli design`` reads), the library function that runs it, and what
``smoothcli tune`` may search. The CLI's smoothing commands, ``smoothcli filters``, ``tune``,
``design``, ``demo`` and the ``--report`` parameter record are all generated from these specs, so a
new filter is one new module (plus its tests).

This module and the specs import no numpy: ``smoothcli --help`` lists the filters from them, and must
stay quick. Family modules import numpy inside their functions for the same reason.
"""
from __future__ import annotations

import importlib
import math
import numbers
import os
from typing import Callable, NamedTuple

from smoothcli.errors import ParameterError

#: The top of the spectrum of K = I - W for a row-stochastic W: frequencies k lie in [0, K_MAX].
K_MAX = 2.0

#: Modules of the filters package that are not families.
_NOT_FAMILIES = {"registry", "common"}

#: Help sections of a smoothing command, in order (the batch options add "Input and output" and "Batch").
GROUPS = ("Filter parameters", "Boundary and pinning")


class Parameter(NamedTuple):
    """One parameter of a filter: its library keyword, command-line option, type, default and range.

    Parameters
    ----------
    name : str
        Keyword of the library function (``lambda_``, ``iterations``, ...).
    kind : {'int', 'float', 'bool', 'choice', 'pins'}
    default : object
        The library's default (None: none, or derived, as Taubin's ``mu``).
    help : str
        One sentence for ``--help``, with units.
    option : str
        The long option (``--lambda``); ``short`` an optional short one (``-n``).
    low, high : float, optional
        Bounds of the valid range; ``low_open`` / ``high_open`` exclude them.
    choices : tuple of str
        For ``kind='choice'``.
    group : str
        The ``--help`` section (one of :data:`GROUPS`).
    metavar : str, optional

    Examples
    --------
    >>> p = Parameter("lambda_", "float", 0.5, "Step of each pass.", "--lambda", low=0, high=1, low_open=True)
    >>> p.range_text()
    '(0, 1]'
    >>> p.check(1.5)
    Traceback (most recent call last):
    ...
    smoothcli.errors.ParameterError: lambda must be in (0, 1], got 1.5
    """

    name: str
    kind: str
    default: object
    help: str
    option: str
    short: str | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    group: str = GROUPS[0]
    metavar: str | None = None

    @property
    def label(self) -> str:
        """The name users read in messages: the option without dashes (``lambda``, ``pass-band``)."""
        return self.option.lstrip("-")

    def range_text(self) -> str | None:
        """The valid range as text: ``'(0, 1]'``, ``'> 0'``, ``'one of a, b'``; None when free.

        Examples
        --------
        >>> Parameter("n", "int", 1, "", "--n", low=1, high=10).range_text()
        '[1, 10]'
        """
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        if self.low is None and self.high is None:
            return None
        if self.high is None:
            return f"{'>' if self.low_open else '>='} {_num(self.low)}"
        if self.low is None:
            return f"{'<' if self.high_open else '<='} {_num(self.high)}"
        return (f"{'(' if self.low_open else '['}{_num(self.low)}, {_num(self.high)}"
                f"{')' if self.high_open else ']'}")

    def check(self, value):
        """``value`` validated (and converted to the parameter's type); ParameterError naming the range."""
        if value is None:
            return None
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ParameterError(f"{self.label} must be true or false, got {value!r}", params=(self.name,))
            return value
        if self.kind == "choice":
            if value not in self.choices:
                raise ParameterError(f"{self.label} must be one of {', '.join(self.choices)}, got {value!r}",
                                     params=(self.name,))
            return value
        if self.kind == "pins":
            return value
        if self.kind == "int":
            ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
            value = int(value) if ok else value
        else:
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
            value = float(value) if ok else value
        if ok and self.low is not None:
            ok = value > self.low if self.low_open else value >= self.low
        if ok and self.high is not None:
            ok = value < self.high if self.high_open else value <= self.high
        if not ok:
            text = self.range_text()
            what = ("an integer " if self.kind == "int" else "") + ("in " if text[0] in "([" else "") + text
            raise ParameterError(f"{self.label} must be {what}, got {value!r}", params=(self.name,))
        return value

    def as_json(self) -> dict:
        """The parameter for ``smoothcli filters --json``."""
        out = {"name": self.label, "keyword": self.name, "option": self.option, "type": self.kind,
               "default": self.default, "help": self.help}
        if self.kind == "choice":
            out["choices"] = list(self.choices)
        elif self.low is not None or self.high is not None:
            out["range"] = {"min": self.low, "max": self.high, "min_open": self.low_open,
                            "max_open": self.high_open, "text": self.range_text()}
        return out


def _num(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


class SearchAxis(NamedTuple):
    """A parameter ``smoothcli tune`` searches: between ``low`` and ``high``, on a log or linear scale.

    Attributes
    ----------
    name : str
        The library keyword.
    low, high : float
        The range searched first.
    log : bool
        Search on a log scale (``low`` > 0).
    cap : callable, optional
        ``cap(params)`` may lower ``high`` from the parameters earlier in the search tuple (the largest
        stable pass band at a given lambda). A cap that binds is a true bound.
    kind : {'float', 'int', 'choice'}
        Integers are searched as reals and rounded (an iteration count of a filter whose runs do not
        chain); a choice axis (``choices``) is searched one value at a time.
    low_limit, high_limit : float, optional
        How far ``tune`` may widen the range when the best setting sits on that end; None means the
        end is a true bound (the parameter's valid range, stability) and is never widened.

    Examples
    --------
    >>> SearchAxis("lambda_", 0.05, 1.0, log=True, low_limit=0.005).widenable
    (True, False)
    >>> SearchAxis.of_choices("method", ("guided", "sun")).kind
    'choice'
    """

    name: str
    low: float
    high: float
    log: bool = False
    cap: Callable | None = None
    kind: str = "float"
    choices: tuple = ()
    low_limit: float | None = None
    high_limit: float | None = None

    @classmethod
    def of_choices(cls, name, choices):
        """A choice axis: ``tune`` searches the other axes for each of ``choices``."""
        return cls(name, 0.0, 0.0, kind="choice", choices=tuple(choices))

    @property
    def widenable(self) -> tuple:
        """(low end, high end): whether ``tune`` may widen each end."""
        return (self.low_limit is not None and self.low_limit < self.low,
                self.high_limit is not None and self.high_limit > self.high)


class FilterSpec(NamedTuple):
    """What a filter family is and how to run, design and tune it (see the module notes).

    Attributes
    ----------
    name, summary, description, reference : str
        Command name, one-line summary, a paragraph for ``--help``, literature reference.
    parameters : tuple of Parameter
        Everything the library function takes besides the vertices, connectivity and callback.
    run : callable
        ``run(V, cells, callback=None, **params) -> (n, d) array``, the library function.
    resolve : callable, optional
        ``resolve(params) -> params``: checks that involve several parameters and derived values
        (Taubin's mu from the pass band); run before any file is read.
    linear : bool
        A polynomial filter in ``K = I - W``: ``response(k, **params)`` is its transfer function.
    degree : callable, optional
        ``degree(params)``: the degree in ``k`` of that polynomial, from which ``smoothcli design`` finds
        its figures exactly (``response`` at ``degree + 1`` Chebyshev points determines it); None for
        the families whose figures ``design`` has in closed form (Laplacian, Taubin).
    iteration_gain : callable, optional
        ``iteration_gain(params) -> (gain, k)``: the largest factor by which one iteration multiplies a
        frequency in ``[0, K_MAX]``, and where; above 1 the output grows with N (``design`` reports
        ``stable`` False). None for a filter that is not iterated that way (the windowed sinc).
    steps : callable, optional
        ``steps(V, cells, **params)`` yields the result after each iteration 1, 2, ... (iteration
        N + 1 continues from N), so ``tune`` measures every N in one run; None when the result for
        N is not a prefix of the one for N + 1 (windowed sinc).
    sweep : callable, optional
        ``sweep(V, cells, degrees, **params)`` yields ``(N, result)`` for each N of ``degrees`` in
        increasing order from one run, for a family without ``steps`` (windowed sinc: the sums of every
        degree share one Chebyshev recurrence), so that ``tune`` still optimises N exactly for each
        setting of the other parameters (on a ladder of N; see ``tune``).
    search : tuple of SearchAxis, or callable
        What ``tune`` searches besides N (``search(fixed)`` when it depends on fixed options, as
        cotangent's time step with ``implicit``); ``max_iterations`` its largest N (an int, or
        ``max_iterations(fixed)``).
    chained : callable, optional
        ``chained(fixed)``: whether ``steps`` (or ``sweep``) applies with these fixed options (default: always).
    operator : callable, optional
        ``operator(V, cells, **fixed)``: the operator ``steps`` and ``run`` can reuse (``operator=``),
        built once by ``tune``.
    iteration_parameter : str
        The count that ``steps`` advances and that ``tune`` searches as N (``iterations``); a family
        without a parameter of that name has no N axis (its counts, if any, are search axes).
    cost : callable, optional
        ``cost(params)``: the relative cost of a run, in smoothing passes (default: N, one pass an
        iteration; Taubin's iteration is two). ``tune`` prefers the cheapest setting among those
        within its tolerance of the least error; the cost must not decrease with N.
    smoother : bool or callable, optional
        Whether the filter is a linear smoother with these fixed options (``smoother(fixed)``): with
        the operator of ``operator`` passed in, ``run`` and ``steps`` filter any ``(n, p)`` array's
        columns by one matrix S that does not depend on the array (so that ``tune`` can estimate the
        trace of S with random probes), and the filters that ``tune --filter auto`` searches.
        Default: ``linear`` when the family declares an operator.
    operator_from_positions : bool or callable, optional
        Whether the operator is computed from the vertex positions (cotangent, distance or gaussian
        weights) rather than from the connectivity alone (``operator_from_positions(fixed)``). Then S
        depends on the noise it filters, which generalised cross-validation does not allow, so ``tune``
        without a clean reference only searches smoothers whose operator does not. Default: the
        ``weights`` option is not uniform, or the family has no ``weights`` option.
    derived_from_search : tuple of str
        Parameters that ``resolve`` derives from searched ones, recorded with them (Taubin's mu).
    command_derived : tuple of str
        Parameters left out of an emitted command because they follow from others (Taubin's pass band,
        given mu).
    examples : tuple of str
        Lines for ``--help``.
    title : str
        The name in tables and pictures (``Laplacian``, ``HC Laplacian``); the name capitalised if empty.
    demo : bool
        Whether ``smoothcli demo`` runs it (with the demo's N, and its lambda and pass band where the
        filter has them).
    """

    name: str
    summary: str
    description: str
    reference: str
    parameters: tuple
    run: Callable
    resolve: Callable | None = None
    linear: bool = False
    response: Callable | None = None
    degree: Callable | None = None
    iteration_gain: Callable | None = None
    steps: Callable | None = None
    sweep: Callable | None = None
    search: object = ()
    max_iterations: object = 300
    chained: Callable | None = None
    operator: Callable | None = None
    iteration_parameter: str = "iterations"
    cost: Callable | None = None
    smoother: object = None
    operator_from_positions: object = None
    derived_from_search: tuple = ()
    command_derived: tuple = ()
    examples: tuple = ()
    title: str = ""
    demo: bool = True

    @property
    def display(self) -> str:
        return self.title or self.name.capitalize()

    def search_axes(self, fixed) -> tuple:
        """What ``tune`` searches with these fixed options."""
        return tuple(self.search(fixed)) if callable(self.search) else tuple(self.search)

    def iteration_limit(self, fixed) -> int:
        """The largest N ``tune`` searches with these fixed options."""
        return int(self.max_iterations(fixed)) if callable(self.max_iterations) else int(self.max_iterations)

    def chains(self, fixed) -> bool:
        """Whether one run gives every N ``tune`` measures (``steps`` or ``sweep``) with these fixed options."""
        return (self.steps is not None or self.sweep is not None) and (self.chained is None
                                                                       or bool(self.chained(fixed)))

    def is_smoother(self, fixed) -> bool:
        """Whether the filter is a linear smoother with these fixed options (see ``smoother``)."""
        if self.smoother is None:
            return self.linear and self.operator is not None
        return bool(self.smoother(fixed)) if callable(self.smoother) else bool(self.smoother)

    def operator_uses_positions(self, fixed) -> bool:
        """Whether the operator is computed from the positions with these options (see
        ``operator_from_positions``)."""
        rule = self.operator_from_positions
        if rule is None:
            names = {p.name for p in self.parameters}
            return "weights" not in names or fixed.get("weights", self.defaults().get("weights")) != "uniform"
        return bool(rule(fixed)) if callable(rule) else bool(rule)

    def run_cost(self, params) -> float:
        """The relative cost of a run with these parameters, in passes (see ``cost``)."""
        if self.cost is not None:
            return float(self.cost(params))
        n = params.get(self.iteration_parameter)
        return float(n) if n is not None else 1.0

    def parameter(self, name) -> Parameter:
        for p in self.parameters:
            if p.name == name or p.label == name:
                return p
        raise KeyError(name)

    def defaults(self) -> dict:
        """The library defaults of every parameter."""
        return {p.name: p.default for p in self.parameters}

    def check(self, params: dict) -> dict:
        """Every parameter validated against its range, then ``resolve``; unknown keywords refused.

        Returns the parameters the filter will run with (defaults filled in, derived values added),
        the record that ``--report`` writes."""
        known = {p.name for p in self.parameters}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ParameterError(f"{self.name} has no parameter {', '.join(unknown)}", params=tuple(unknown))
        out = self.defaults()
        out.update(params)
        for p in self.parameters:
            out[p.name] = p.check(out[p.name])
        return self.resolve(out) if self.resolve is not None else out

    def as_json(self) -> dict:
        """The entry of ``smoothcli filters --json``."""
        return {"name": self.name, "description": self.summary, "linear": self.linear,
                "tunable": bool(self.search) or any(p.name == "iterations" for p in self.parameters),
                "parameters": [p.as_json() for p in self.parameters], "reference": self.reference}


_SPECS: dict | None = None


def _discover() -> dict:
    """name -> FilterSpec of every family module in this package (imported once, in name order)."""
    import smoothcli.filters as package

    names = {f[:-3] for d in package.__path__ for f in os.listdir(d) if f.endswith(".py")}
    found = {}
    for name in sorted(names):
        if name.startswith("_") or name in _NOT_FAMILIES:
            continue
        spec = getattr(importlib.import_module(f"smoothcli.filters.{name}"), "SPEC", None)
        if isinstance(spec, FilterSpec):
            found[spec.name] = spec
    return found


def specs() -> list:
    """Every registered :class:`FilterSpec`, in the order of :data:`ORDER` then by name.

    Examples
    --------
    >>> [s.name for s in specs()][:3]
    ['laplacian', 'taubin', 'cotangent']
    """
    global _SPECS
    if _SPECS is None:
        _SPECS = _discover()
    rank = {n: i for i, n in enumerate(ORDER)}
    return sorted(_SPECS.values(), key=lambda s: (rank.get(s.name, len(ORDER)), s.name))


def get(name) -> FilterSpec:
    """The spec of filter ``name``; ParameterError listing the filters when there is none.

    Examples
    --------
    >>> get("taubin").linear
    True
    """
    for s in specs():
        if s.name == name:
            return s
    raise ParameterError(f"no filter {name!r}; the filters are {', '.join(s.name for s in specs())}")


#: Listing order of the families (others follow by name): the report's story, then the newer families.
ORDER = ("laplacian", "taubin", "cotangent", "hc", "sinc", "denoise")


# --- parameters shared by several families ------------------------------------------------------------

WEIGHTS = ("uniform", "distance", "gaussian", "cotangent")
BOUNDARIES = ("curve", "fixed", "free")


MAX_ITERATIONS = 10_000_000  # a larger count is a typo (and its pass schedule would not fit in memory)


def iterations(default=10, help="Number of iterations (integer >= 1).") -> Parameter:
    return Parameter("iterations", "int", default, help, "--iterations", short="-n", low=1, high=MAX_ITERATIONS,
                     metavar="N")


def lambda_(default=0.5, high=1.0, help=None) -> Parameter:
    text = help or (f"Step of each pass, 0 < lambda <= {high:g}." if high is not None
                    else "Step of the shrinking pass, lambda > 0.")
    return Parameter("lambda_", "float", default, text, "--lambda", low=0.0, high=high, low_open=True,
                     metavar="LAMBDA")


WEIGHTS_PARAMETER = Parameter(
    "weights", "choice", "uniform", "Neighbour weights of the Laplacian: uniform (Taubin's umbrella), "
    "distance (1/length), gaussian (exp(-d^2/2 sigma^2)) or cotangent.", "--weights", choices=WEIGHTS)
BOUNDARY_PARAMETER = Parameter(
    "boundary", "choice", "curve", "Boundary vertices: smoothed along the boundary curve (VTK, MeshLab), "
    "fixed, or free (trimesh, Open3D).", "--boundary", choices=BOUNDARIES, group=GROUPS[1])
PINNED_PARAMETER = Parameter(
    "pinned", "pins", None, "Vertices that do not move: comma-separated indices or @file (one per line).",
    "--pin", group=GROUPS[1], metavar="IDX,... | @FILE")
PRESERVE_VOLUME_PARAMETER = Parameter(
    "preserve_volume", "bool", False, "Rescale about the centroid to keep the volume (closed surfaces), "
    "area or length.", "--preserve-volume", group=GROUPS[1])


def common(weights=True) -> tuple:
    """The weights (optional), boundary, pin and preserve-volume parameters of the linear families."""
    return ((WEIGHTS_PARAMETER,) if weights else ()) + (BOUNDARY_PARAMETER, PINNED_PARAMETER,
                                                          PRESERVE_VOLUME_PARAMETER)
