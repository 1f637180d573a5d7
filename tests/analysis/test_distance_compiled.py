"""The compiled candidate refinement of ShapeIndex (analysis/_distance_numba.py) against its numpy
form: the same distances and the same nearest triangles, bit for bit, and both exact against brute
force; and the rule that chooses between them."""
import numpy as np
import pytest
from conftest import NEEDS_NUMBA, icosphere, noisy
from test_distance import brute_ours, fan

from smoothcli.analysis import distance as D
from smoothcli.analysis.metrics import compare
from smoothcli.mesh.shape import Shape


def soup(seed=7):
    """Random triangles with slivers, needles and huge ones (as in test_distance), and far points."""
    rng = np.random.default_rng(seed)
    T = rng.normal(size=(150, 3, 3))
    T[:30, 2] = T[:30, 0] + (T[:30, 1] - T[:30, 0]) * rng.uniform(size=(30, 1)) + 1e-7 * rng.normal(size=(30, 3))
    T[30:60, 1] = T[30:60, 0] + 1e-6 * rng.normal(size=(30, 3))
    T[60:70] *= 40
    V, F = T.reshape(-1, 3), np.arange(450).reshape(-1, 3)
    P = np.concatenate([rng.normal(size=(300, 3)) * 2, rng.normal(size=(50, 3)) * 1e4, V[::7]])
    return V, F, P


def sphere():
    V, F = icosphere(3)
    W = noisy(V, F, 0.3, seed=4)
    rng = np.random.default_rng(5)
    return V, F, np.concatenate([W, W * 1.5, rng.normal(size=(300, 3)) * rng.uniform(0.01, 4, (300, 1))])


def valence_fan():
    V, F = fan(3000, noise=1e-3)
    flat, _ = fan(3000)
    return flat, F, np.concatenate([V, V[F].mean(axis=1)[::10]])


def index(V, F, compiled):
    idx = D.ShapeIndex(V, F)
    if compiled:
        from smoothcli.analysis._distance_numba import measure_triangles

        idx.compiled = measure_triangles
    else:
        idx.compiled = False
    return idx


@NEEDS_NUMBA
@pytest.mark.parametrize("shape", [soup, sphere, valence_fan])
def test_compiled_refinement_equals_numpy_bit_for_bit_and_brute_force(shape):
    V, F, P = shape()
    fast, ids_fast = index(V, F, True).nearest(P)
    slow, ids_slow = index(V, F, False).nearest(P)
    assert np.array_equal(fast, slow)
    assert np.array_equal(ids_fast, ids_slow)
    want = brute_ours(P, V, F)
    scale = want + np.linalg.norm(V.max(axis=0) - V.min(axis=0))  # rounding of coordinates of this size
    assert np.max(np.abs(fast - want) / scale) < 1e-15
    # the nearest triangle named is one at the distance found
    assert np.array_equal(index(V, F, False).pair_distance(P, ids_fast), fast)


@NEEDS_NUMBA
def test_compare_gives_the_same_figures_with_either_refinement(monkeypatch):
    V, F = icosphere(3)
    a, b = Shape(V, F), Shape(noisy(V, F, 0.3, seed=2), F)
    monkeypatch.setattr(D, "COMPILED_FROM", 0)  # every search compiled
    fast = compare(a, b)
    monkeypatch.setattr(D, "COMPILED_FROM", 10**18)
    monkeypatch.setitem(__import__("sys").modules, "numba", None)  # as if numba were not loaded
    monkeypatch.setattr(D.policy, "numba_available", lambda: False)
    slow = compare(a, b)
    assert fast == slow


def test_choice_of_refinement(monkeypatch):
    V, F = icosphere(2)
    monkeypatch.setenv("SMOOTHCLI_BACKEND", "scipy")
    idx = D.ShapeIndex(V, F)
    idx.distance(V)
    assert idx.compiled is False  # the numpy form when the scipy back end is asked for
    monkeypatch.setattr(D.policy, "numba_available", lambda: False)
    monkeypatch.setenv("SMOOTHCLI_BACKEND", "auto")
    idx = D.ShapeIndex(V, F)
    idx.distance(V)
    assert idx.compiled is False  # and without numba
    segs = D.ShapeIndex(V[:, :2], np.array([[0, 1], [1, 2]]))
    assert segs._kernel(segs.groups[0]) is None  # segments stay on numpy
