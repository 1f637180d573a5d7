"""The windowed sinc: its coefficients, its output on eigenvectors, the report's Figure 4, and VTK."""
import math
import sys

import numpy as np
import pytest
import trimesh
from conftest import grid, icosphere, noisy

from smoothcli import filters
from smoothcli.errors import ParameterError
from smoothcli.filters import sinc, taubin
from smoothcli.operators import smoothing_operator

S = sys.modules["smoothcli.filters.sinc"]  # the module (the package binds the function over its name)
SPEC = filters.get("sinc")
WINDOWS = S.WINDOWS


@pytest.mark.parametrize("window", WINDOWS)
def test_gain_at_zero_is_one(window):
    for n in (1, 2, 5, 20, 50, 137):
        for kpb in (0.0, 0.01, 0.1, 0.5, 1.3, 2.0):
            c, _ = S.coefficients(n, kpb, window)
            assert len(c) == n + 1
            assert abs(SPEC.response(0.0, iterations=n, pass_band=kpb, window=window) - 1) < 1e-12
            assert abs(c.sum() - 1) < 1e-12


@pytest.mark.parametrize("window", WINDOWS)
def test_the_offset_puts_the_pass_band_gain_where_it_is_defined(window):
    for n in (3, 20, 60):
        for kpb in (0.02, 0.1, 0.4):
            w = S.window_weights(window, n)
            theta = math.acos(1 - kpb / 2)
            _, sigma = S.coefficients(n, kpb, window)

            def raw_gain(s, w=w, theta=theta, kpb=kpb):
                return float(np.polynomial.chebyshev.chebval(1 - kpb / 2, S._raw_coefficients(w, theta + s)))

            assert raw_gain(sigma) == pytest.approx(S.PASS_BAND_GAIN, abs=1e-12)
            below = np.linspace(0, sigma, 400, endpoint=False)  # the smallest such offset
            assert max(raw_gain(s) for s in below) < S.PASS_BAND_GAIN


def test_offset_moves_continuously_with_the_pass_band():
    # the crossing solved is the rise of the transition, never a crossing of the ripple, whose crossings
    # lie about pi / (N + 1) = 0.15 apart at N = 20: the cut-off follows k_PB without jumps
    kpbs = np.linspace(0.01, 1.0, 200)
    for window in WINDOWS:
        thetas = np.array([math.acos(1 - k / 2) + S.coefficients(20, float(k), window)[1] for k in kpbs])
        assert np.all(np.diff(thetas) > 0) and np.abs(np.diff(thetas, 2)).max() < 0.02


def test_windows_match_vtk_formulas():
    n = 9
    x = np.arange(n + 1) * np.pi / (n + 1)
    expected = {
        "nuttall": 0.355768 + 0.487396 * np.cos(x) + 0.144232 * np.cos(2 * x) + 0.012604 * np.cos(3 * x),
        "blackman": 0.42 + 0.5 * np.cos(x) + 0.08 * np.cos(2 * x),
        "hanning": 0.5 + 0.5 * np.cos(x),
        "hamming": 0.54 + 0.46 * np.cos(x),
    }
    for name, w in expected.items():
        np.testing.assert_allclose(S.window_weights(name, n), w, rtol=0, atol=1e-15)
        assert S.window_weights(name, n)[0] == pytest.approx(1.0, abs=1e-15)


def _polygon(n):
    i = np.arange(n)
    return i, np.stack([i, (i + 1) % n], 1)


@pytest.mark.parametrize("window", WINDOWS)
def test_output_on_fourier_modes_is_the_transfer_function(window):
    n = 24
    i, seg = _polygon(n)
    for N, kpb in ((1, 0.1), (2, 0.3), (7, 0.05), (20, 0.1), (33, 0.6)):
        for j in range(n // 2 + 1):
            k = 1 - math.cos(2 * math.pi * j / n)
            V = np.stack([np.cos(2 * np.pi * j * i / n), np.sin(2 * np.pi * j * i / n) if 0 < j < n / 2
                          else np.zeros(n), np.full(n, 0.5 if j == 0 else 0.0)], 1)
            out = sinc(V, seg, iterations=N, pass_band=kpb, window=window)
            g = SPEC.response(k, iterations=N, pass_band=kpb, window=window)
            np.testing.assert_allclose(out, g * V, rtol=0, atol=1e-12)


def test_translation_invariant_and_input_unchanged():
    V, F = icosphere(3)
    N = noisy(V, F, seed=1)
    before = N.copy()
    out = sinc(N, F, iterations=30, pass_band=0.05, window="hamming")
    np.testing.assert_array_equal(N, before)
    shift = np.array([100.0, -40.0, 7.0])
    np.testing.assert_allclose(sinc(N + shift, F, iterations=30, pass_band=0.05, window="hamming"), out + shift,
                               rtol=0, atol=1e-11)


def test_pinned_and_fixed_vertices_stay_exactly():
    V, F = grid(9)
    N = V + np.random.default_rng(2).normal(0, 0.02, V.shape)
    out = sinc(N, F, iterations=15, pinned=[40], boundary="fixed")
    boundary = (V[:, 0] == 0) | (V[:, 0] == 1) | (V[:, 1] == 0) | (V[:, 1] == 1)
    np.testing.assert_array_equal(out[boundary], N[boundary])
    np.testing.assert_array_equal(out[40], N[40])


def test_callback_operator_and_preserve_volume():
    V, F = icosphere(3)
    N = noisy(V, F, seed=3)
    calls = []
    a = sinc(N, F, iterations=5, callback=lambda i, n: calls.append((i, n)))
    assert calls == [(1, 5), (2, 5), (3, 5), (4, 5), (5, 5)]
    np.testing.assert_array_equal(sinc(N, F, iterations=5, operator=SPEC.operator(N, F)), a)
    vol = lambda X: trimesh.Trimesh(X, F, process=False).volume  # noqa: E731
    assert vol(sinc(N, F, iterations=5, pass_band=0.01, preserve_volume=True)) == pytest.approx(vol(N), rel=1e-12)


def figure4():
    """The report's Figure 4: a torus whose two halves are sampled at different rates (160 and 60 columns
    over a half each, 40 rows), with uniform noise of 0.3 mean edge lengths along the normals."""
    from smoothcli.analysis.noise import add_noise

    us = np.concatenate([np.linspace(0, np.pi, 80, endpoint=False), np.linspace(np.pi, 2 * np.pi, 30, endpoint=False)])
    vs = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    U, W = np.meshgrid(us, vs, indexing="ij")
    V = np.stack([(1 + 0.35 * np.cos(W)) * np.cos(U), (1 + 0.35 * np.cos(W)) * np.sin(U), 0.35 * np.sin(W)],
                 -1).reshape(-1, 3)
    nu, nv = len(us), len(vs)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], axis=1).reshape(-1, 3)
    return V, F, add_noise(V, F, sigma=0.3, distribution="uniform", seed=4)


def test_figure4_sinc_keeps_the_volume_where_taubin_inflates_it():
    V, F, N = figure4()
    vol = lambda X: trimesh.Trimesh(X, F, process=False).volume  # noqa: E731
    rms = lambda X: float(np.sqrt(((X - V) ** 2).sum(1).mean()))  # noqa: E731
    s = sinc(N, F, iterations=50, pass_band=0.1)
    t = taubin(N, F, iterations=50, pass_band=0.1)
    assert abs(vol(s) / vol(V) - 1) <= 0.001
    assert rms(s) <= rms(N) / 3
    assert vol(t) / vol(V) - 1 > 0.02  # Taubin's low-frequency waves: 2.4%
    assert rms(s) < rms(t)


def _vtk_sigma(w, kpb):
    """VTK's CoefficientsWorker (Filters/Core/vtkWindowedSincPolyDataFilter.cxx): a Newton-like search on
    f(k_PB) = 1 from sigma = 0, with the derivative of f in x, stopping at |f(k_PB) - 1| < 1e-3."""
    n = len(w) - 1
    theta, x, sigma = math.acos(1 - kpb / 2), 1 - kpb / 2, 0.0
    T = np.cos(np.arange(n + 1) * math.acos(x))
    for _ in range(500):
        c = S._raw_coefficients(w, theta + sigma)
        cp = np.zeros(n + 1)
        if n > 1:
            cp[n - 2] = 2 * (n - 1) * c[n - 1]
        for i in range(n - 3, -1, -1):
            cp[i] = cp[i + 2] + 2 * (i + 1) * c[i + 1]
        f = c @ T
        if abs(f - 1) < 1e-3:
            break
        sigma -= (f - 1) / (cp @ T)
    return sigma


@pytest.mark.parametrize("window", WINDOWS)
def test_agrees_with_vtk(window):
    pv = pytest.importorskip("pyvista", reason="VTK's windowed sinc is read through pyvista (the bench extra)")
    if pv.vtk_version_info < (9, 4, 0):
        pytest.skip("VTK's window functions need VTK >= 9.4")
    V, F = icosphere(3)
    N = noisy(V, F, seed=7) + np.array([3.0, -1.0, 2.0])  # off the origin: VTK's f(0) != 1 shows there
    poly = pv.PolyData(N, np.hstack([np.full((len(F), 1), 3), F]).ravel())
    W = smoothing_operator(N, F)
    diag = float(np.linalg.norm(N.max(0) - N.min(0)))
    for n, kpb in ((20, 0.1), (50, 0.05), (10, 0.3)):
        theirs = np.asarray(poly.smooth_taubin(n_iter=n, pass_band=kpb, window_function=window).points)
        # 1. VTK's recurrence is this one: with VTK's offset and no normalisation, the same numbers
        w = S.window_weights(window, n)
        c_vtk = S._raw_coefficients(w, math.acos(1 - kpb / 2) + _vtk_sigma(w, kpb))
        assert np.abs(S.chebyshev_passes(W, N, c_vtk) - theirs).max() < 1e-13 * diag
        # 2. with VTK's own normalisation of the coordinates, ours differs from it by exactly the
        # difference of the two transfer functions: ||dY||_D <= max_k |f(k) - f_vtk(k)| ||N - c||_D
        # (D the degrees: W = D^-1 A is self-adjoint in that norm)
        centre, length = (N.max(0) + N.min(0)) / 2, diag
        vtk_norm = np.asarray(poly.smooth_taubin(n_iter=n, pass_band=kpb, window_function=window,
                                                 normalize_coordinates=True).points)
        ours = sinc(N, F, iterations=n, pass_band=kpb, window=window)
        ks = np.linspace(0, 2, 4001)
        gap = np.abs(SPEC.response(ks, iterations=n, pass_band=kpb, window=window)
                     - np.polynomial.chebyshev.chebval(1 - ks / 2, c_vtk)).max()
        deg = np.diff(W.indptr)[:, None]
        norm_d = lambda X, deg=deg: float(np.sqrt((deg * X**2).sum()))  # noqa: E731
        assert norm_d(ours - vtk_norm) <= gap * norm_d(N - centre) * (1 + 1e-9) + 1e-12 * length
        assert np.abs(ours - vtk_norm).max() < 5e-3 * diag  # what README reports, per window


def test_n_is_not_a_prefix():
    assert SPEC.steps is None and SPEC.sweep is not None  # tune measures a ladder of N by sweep
    V, F = icosphere(2)
    N = noisy(V, F, seed=8)
    assert np.abs(sinc(N, F, iterations=20) - sinc(sinc(N, F, iterations=10), F, iterations=10)).max() > 1e-6


@pytest.mark.parametrize("kwargs,message", [
    ({"pass_band": 2.5}, r"pass-band must be in \[0, 2\], got 2.5"),
    ({"pass_band": -0.1}, r"pass-band must be in \[0, 2\]"),
    ({"pass_band": float("nan")}, r"pass-band must be in \[0, 2\], got nan"),
    ({"window": "kaiser"}, "window must be one of nuttall, hamming, hanning, blackman"),
    ({"iterations": 0}, "iterations must be an integer >= 1"),
])
def test_bad_parameters_name_the_range(kwargs, message):
    V, F = icosphere(1)
    with pytest.raises(ParameterError, match=message):
        sinc(V, F, **kwargs)


@pytest.mark.parametrize("kwargs", [{}, {"pass_band": 0.02, "window": "hamming", "pinned": [0, 5]},
                                    {"preserve_volume": True, "boundary": "fixed"}])
def test_sweep_gives_each_degree_of_sinc_from_shared_recurrences(kwargs):
    V, F = icosphere(2)
    N = noisy(V, F, seed=3)
    degrees = [1, 2, 7, 20, 33, 60]
    got = list(SPEC.sweep(N, F, [60, 7, 1, 20, 2, 33, 7], group=4, **kwargs))  # 2 groups, unsorted, repeated
    assert [n for n, _ in got] == degrees
    for n, X in got:
        np.testing.assert_allclose(X, sinc(N, F, iterations=n, **kwargs), rtol=0, atol=1e-13)
    with pytest.raises(ParameterError, match="iterations must be an integer >= 1, got 0"):
        list(SPEC.sweep(N, F, [3, 0]))
