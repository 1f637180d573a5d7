"""Shared test shapes, generated (never read from ../shared, which a fresh clone lacks), and the
``engine`` fixture that runs a test on every back end."""
import importlib.util
import os

import numpy as np
import pytest

SHARED_MESHES = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "meshes")


def shared_mesh(name):
    """Path of a real mesh from ../shared/meshes, or skip the test when the folder is absent."""
    path = os.path.abspath(os.path.join(SHARED_MESHES, name))
    if not os.path.exists(path):
        pytest.skip(f"{name} not available: ../shared/meshes is absent (fresh clone)")
    return path


def icosphere(subdivisions=3):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.array(m.vertices), np.array(m.faces)


def noisy(V, F, sigma_rel=0.2, seed=0):
    """V displaced along the vertex normals by Gaussian noise of sigma_rel x mean edge length."""
    import trimesh

    m = trimesh.Trimesh(V, F, process=False)
    rng = np.random.default_rng(seed)
    h = m.edges_unique_length.mean()
    return V + m.vertex_normals * rng.normal(0, sigma_rel * h, (len(V), 1))


def torus(nu=64, nv=24, major=1.0, minor=0.35):
    us = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    vs = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, W = np.meshgrid(us, vs, indexing="ij")
    V = np.stack([(major + minor * np.cos(W)) * np.cos(U), (major + minor * np.cos(W)) * np.sin(U),
                  minor * np.sin(W)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F


def grid(n=8, quads=False):
    """A flat n x n vertex grid in the z = 0 plane: an open surface with one boundary loop."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    q = np.stack([a, a + n, a + n + 1, a + 1], 1)
    if quads:
        return V, q
    return V, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


STAR_V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
STAR_F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
CUBE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1.0]])


HAS_NUMBA = importlib.util.find_spec("numba") is not None
NEEDS_NUMBA = pytest.mark.skipif(not HAS_NUMBA, reason="the compiled back end needs the `fast` extra (numba)")


def _use_engine(monkeypatch, param):
    from smoothcli.backend import policy

    name = param.split("-")[0]
    monkeypatch.setenv(policy.ENV_BACKEND, name)
    parallel = param == "numba-parallel"
    for name_ in ("MIN_ROWS_PARALLEL", "MIN_ROWS_PARALLEL_ONCE"):
        monkeypatch.setattr(policy, name_, 0 if parallel else 10**12)
    if parallel:
        monkeypatch.setattr(policy, "get_threads", lambda: 3)
    return name


@pytest.fixture(params=["scipy", pytest.param("numba-serial", marks=NEEDS_NUMBA),
                        pytest.param("numba-parallel", marks=NEEDS_NUMBA)])
def engine(request, monkeypatch):
    """Each back end in turn, whatever the size: 'scipy' (scipy/numpy), 'numba' on one thread, and
    'numba' in three row blocks (one per thread, even on fewer cores). Returns 'scipy' or 'numba'."""
    return _use_engine(monkeypatch, request.param)


@pytest.fixture(params=[pytest.param("numba-serial", marks=NEEDS_NUMBA),
                        pytest.param("numba-parallel", marks=NEEDS_NUMBA)])
def compiled(request, monkeypatch):
    """The compiled back end only, on one thread and in three row blocks (skipped without numba)."""
    return _use_engine(monkeypatch, request.param)


def face_plane_radius(V, F):
    """Smallest distance from the origin to a face plane: the radius of a ball inside a convex mesh."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return float(np.min(np.abs(np.einsum("ij,ij->i", n, V[F[:, 0]]))))


def polygon(n, r=1.0, closed=True):
    t = 2 * np.pi * np.arange(n) / n
    V = r * np.column_stack([np.cos(t), np.sin(t)])
    line = np.arange(n + 1) % n if closed else np.arange(n)
    return V, [line]


def help_sections(command, name):
    """``{heading: [the option names of each row]}`` of a click command's ``--help``, in order (the
    usage line aside), and the names of every option the command takes (``--help`` included)."""
    import re

    import click
    from click.testing import CliRunner

    text = CliRunner().invoke(command, ["--help"], prog_name=name).output
    sections, current = {}, None
    for line in text.splitlines():
        if re.fullmatch(r"[A-Z][\w ,-]*:", line) and not line.startswith("Usage"):
            current = sections.setdefault(line[:-1], [])
        elif current is not None and line.startswith("  -"):
            current.append(re.findall(r"(?<![\w-])--?[\w-]+", line.strip().split("  ")[0]))
    ctx = click.Context(command, info_name=name)
    options = [p.opts + p.secondary_opts for p in command.get_params(ctx) if isinstance(p, click.Option)]
    return sections, options


def assert_each_option_in_one_section(command, name, headings):
    """The ``--help`` of ``command`` has exactly these section headings, and every option of it is
    listed in exactly one of them (by all its names)."""
    sections, options = help_sections(command, name)
    assert list(sections) == list(headings)
    rows = [sorted(r) for rs in sections.values() for r in rs]
    for names in options:
        assert rows.count(sorted(names)) == 1, names
    assert len(rows) == len(options)
