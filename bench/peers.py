"""The methods compared: smoothcli and its peers, each split into operator build and iterations.

Every runner takes the noisy ``(V, F)`` and the filter parameters and returns
``(build_seconds, iterate_seconds, total_seconds, output_vertices)``. All use the same lambda, mu and
number of lambda|mu pairs N (trimesh's ``iterations`` counts single passes, so it gets 2N) and
uniform (umbrella) weights, except where a peer's own convention differs (``NOTES``).
"""

import gc
import importlib.util
import time

import numpy as np


def clock():
    return time.perf_counter()


# --------------------------------------------------------------------------------------------------
# smoothcli


def _smoothcli_operator(V, F, passes):
    """The operator smoothcli's filters build for uniform weights, with the back end its passes use."""
    from smoothcli import operators
    from smoothcli.backend import choose_backend

    if hasattr(operators, "uniform_operator"):
        return operators.uniform_operator(F, len(V), boundary="free", backend=choose_backend(len(V), passes))
    return operators.smoothing_operator(V, F, weights="uniform", boundary="free")


def _check_same(X, Y, what):
    if not np.allclose(X, Y, rtol=0, atol=1e-12 * np.abs(Y).max()):
        raise AssertionError(f"smoothcli.{what} differs from its operator + apply_passes")


def smoothcli_taubin(V, F, p):
    from smoothcli.backend import apply_passes
    from smoothcli.filters import taubin

    coeffs = [p["lambda"], p["mu"]] * p["N"]
    t0 = clock()
    W = _smoothcli_operator(V, F, len(coeffs))
    t1 = clock()
    X = apply_passes(W, V, coeffs)
    t2 = clock()
    # the public one-call API, timed as the total (it builds the same operator and runs the same passes)
    Y = taubin(V, F, iterations=p["N"], lambda_=p["lambda"], mu=p["mu"], weights="uniform", boundary="free")
    t3 = clock()
    _check_same(X, Y, "taubin")
    return t1 - t0, t2 - t1, t3 - t2, Y


def smoothcli_csr(V, F, p):
    """The float64 CSR path (what the other weightings run on): smoothing_operator + apply_passes."""
    from smoothcli.backend import apply_passes
    from smoothcli.operators import smoothing_operator

    t0 = clock()
    W = smoothing_operator(V, F, weights="uniform", boundary="free")
    t1 = clock()
    X = apply_passes(W, V, [p["lambda"], p["mu"]] * p["N"])
    t2 = clock()
    return t1 - t0, t2 - t1, t2 - t0, X


def smoothcli_laplacian(V, F, p):
    from smoothcli.backend import apply_passes
    from smoothcli.filters import laplacian

    coeffs = [p["lambda"]] * p["N"]
    t0 = clock()
    W = _smoothcli_operator(V, F, len(coeffs))
    t1 = clock()
    X = apply_passes(W, V, coeffs)
    t2 = clock()
    Y = laplacian(V, F, iterations=p["N"], lambda_=p["lambda"], weights="uniform", boundary="free")
    t3 = clock()
    _check_same(X, Y, "laplacian")
    return t1 - t0, t2 - t1, t3 - t2, Y


# --------------------------------------------------------------------------------------------------
# peers


def trimesh_taubin(V, F, p):
    import trimesh

    t0 = clock()
    m = trimesh.Trimesh(V.copy(), F, process=False)
    L = trimesh.smoothing.laplacian_calculation(m)
    t1 = clock()
    trimesh.smoothing.filter_taubin(
        m, lamb=p["lambda"], nu=-p["mu"], iterations=2 * p["N"], laplacian_operator=L
    )
    t2 = clock()
    return t1 - t0, t2 - t1, t2 - t0, np.array(m.vertices)


def trimesh_laplacian(V, F, p):
    import trimesh

    t0 = clock()
    m = trimesh.Trimesh(V.copy(), F, process=False)
    L = trimesh.smoothing.laplacian_calculation(m)
    t1 = clock()
    trimesh.smoothing.filter_laplacian(
        m, lamb=p["lambda"], iterations=p["N"], volume_constraint=False, laplacian_operator=L
    )
    t2 = clock()
    return t1 - t0, t2 - t1, t2 - t0, np.array(m.vertices)


def open3d_taubin(V, F, p):
    import open3d as o3d

    t0 = clock()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F.astype(np.int32))
    )
    mesh.compute_adjacency_list()  # the filter reuses it when present
    t1 = clock()
    out = mesh.filter_smooth_taubin(number_of_iterations=p["N"], lambda_filter=p["lambda"], mu=p["mu"])
    t2 = clock()
    return t1 - t0, t2 - t1, t2 - t0, np.asarray(out.vertices).copy()


def pymeshlab_taubin(V, F, p):
    import pymeshlab

    t0 = clock()
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32)))
    t1 = clock()  # MeshLab builds its adjacency inside the filter: counted as iterations
    ms.apply_coord_taubin_smoothing(lambda_=p["lambda"], mu=p["mu"], stepsmoothnum=p["N"], selected=False)
    t2 = clock()
    return t1 - t0, t2 - t1, t2 - t0, ms.current_mesh().vertex_matrix().copy()


def libigl_taubin(V, F, p):
    import igl
    import scipy.sparse as sp

    t0 = clock()
    A = sp.csr_matrix(igl.adjacency_matrix(F), dtype=np.float64)
    L = sp.csr_matrix(sp.diags(1.0 / np.asarray(A.sum(axis=1)).ravel()) @ A)
    t1 = clock()
    x = V.copy()
    for c in [p["lambda"], p["mu"]] * p["N"]:
        x = x + c * (L @ x - x)
    t2 = clock()
    return t1 - t0, t2 - t1, t2 - t0, x


def open3d_emulation(V, F, p):
    """Open3D's convention in numpy: weights 1/(|x_i - x_j| + 1e-12), recomputed before every pass."""
    import scipy.sparse as sp
    import trimesh

    E = trimesh.Trimesh(V, F, process=False).edges_unique
    r, c = np.concatenate([E[:, 0], E[:, 1]]), np.concatenate([E[:, 1], E[:, 0]])
    x = V.copy()
    for coef in [p["lambda"], p["mu"]] * p["N"]:
        w = 1.0 / (np.linalg.norm(x[r] - x[c], axis=1) + 1e-12)
        A = sp.csr_matrix((w, (r, c)), shape=(len(V), len(V)))
        x = x + coef * ((A @ x) / np.asarray(A.sum(axis=1)) - x)
    return x


# name -> (filter, runner, python module it needs, reference method for the difference)
METHODS = {
    "smoothcli": ("taubin", smoothcli_taubin, "smoothcli", None),
    "smoothcli-csr": ("taubin", smoothcli_csr, "smoothcli", "smoothcli"),
    "trimesh": ("taubin", trimesh_taubin, "trimesh", "smoothcli"),
    "open3d": ("taubin", open3d_taubin, "open3d", "smoothcli"),
    "pymeshlab": ("taubin", pymeshlab_taubin, "pymeshlab", "smoothcli"),
    "libigl": ("taubin", libigl_taubin, "igl", "smoothcli"),
    "smoothcli-laplacian": ("laplacian", smoothcli_laplacian, "smoothcli", None),
    "trimesh-laplacian": ("laplacian", trimesh_laplacian, "trimesh", "smoothcli-laplacian"),
}
LABELS = {
    "smoothcli": "smoothcli taubin",
    "smoothcli-csr": "smoothcli float64 CSR",
    "trimesh": "trimesh filter_taubin",
    "open3d": "Open3D filter_smooth_taubin",
    "pymeshlab": "PyMeshLab taubin",
    "libigl": "libigl adjacency + scipy",
    "smoothcli-laplacian": "smoothcli laplacian",
    "trimesh-laplacian": "trimesh filter_laplacian",
}
NOTES = {
    "smoothcli": "total = smoothcli.taubin(); build = operators.uniform_operator (int32 neighbour lists), "
    "iterate = backend.apply_passes",
    "smoothcli-csr": "operators.smoothing_operator (float64 CSR, the path of the other weightings) + apply_passes",
    "trimesh": "iterations=2N, nu=-mu; build = Trimesh + laplacian_calculation",
    "open3d": "inverse-distance weights recomputed every pass (Open3D's convention), not uniform",
    "pymeshlab": "adjacency built inside the filter (counted in iterate)",
    "libigl": "igl.adjacency_matrix, row-normalised; passes with plain scipy",
    "smoothcli-laplacian": "N passes at lambda, same operator as smoothcli taubin",
    "trimesh-laplacian": "volume_constraint=False",
}
BASELINE = {"taubin": "smoothcli", "laplacian": "smoothcli-laplacian"}


def available(names):
    """The methods whose Python package is importable here, in the given order."""
    return [n for n in names if importlib.util.find_spec(METHODS[n][2]) is not None]


def run(name, V, F, params):
    gc.collect()
    return METHODS[name][1](V, F, params)
