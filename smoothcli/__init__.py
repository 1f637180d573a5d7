"""smoothcli: low-pass filters for meshes and polylines (Laplacian, Taubin lambda|mu, cotangent, HC, windowed sinc).

The library works on numpy arrays: ``V`` an (n, d) float array and ``cells`` the connectivity
((m, k) polygon faces, (s, 2) curve segments, or a list of index sequences). Every function returns
new arrays and never changes its inputs. Heavy modules are imported on first use so that importing
smoothcli (and starting the CLI) stays quick.
"""
__version__ = "0.1.0"

_LAZY = {
    "laplacian": "smoothcli.filters",
    "taubin": "smoothcli.filters",
    "cotangent": "smoothcli.filters",
    "hc": "smoothcli.filters",
    "sinc": "smoothcli.filters",
    "denoise": "smoothcli.filters",
    "filter_response": "smoothcli.filters",
    "design_mu": "smoothcli.filters",
    "pass_band": "smoothcli.filters",
    "filter_specs": "smoothcli.filters",
    "render": "smoothcli.pictures",
    "smoothing_operator": "smoothcli.operators",
    "cotangent_matrix": "smoothcli.operators",
    "read_shape": "smoothcli.io",
    "write_shape": "smoothcli.io",
    "Shape": "smoothcli.mesh.shape",
}

__all__ = sorted(_LAZY) + ["__version__"]


_RENAMED = {"filter_specs": "specs"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), _RENAMED.get(name, name))
    raise AttributeError(f"module 'smoothcli' has no attribute {name!r}")


def __dir__():
    """The public names too (they load on first use), so that ``dir(smoothcli)`` and completion list them."""
    return sorted(set(globals()) | set(_LAZY))
