"""The names of the figures :func:`smoothcli.analysis.metrics.compare` reports, importable without numpy
(``smoothcli metrics --help`` and ``--only`` need them before any heavy import)."""

#: Every key :func:`smoothcli.analysis.metrics.compare` returns, in report order.
KEYS = (
    "volume_reference", "volume_candidate", "volume_ratio",
    "area_ratio", "length_ratio", "enclosed_area_ratio",
    "radius_ratio", "centroid_shift", "bbox_diagonal_ratio",
    "mean_displacement", "rms_displacement", "max_displacement",
    "mean_displacement_rel", "rms_displacement_rel", "max_displacement_rel",
    "normal_error_deg", "normal_error_rms_deg", "flipped_faces", "ev",
    "hausdorff", "mean_surface_distance", "hausdorff_relative", "hausdorff_sampling_bound",
    "roughness", "roughness_reference",
)

#: Keys whose value is a count (an int in JSON and CSV); every other figure is a float.
COUNT_KEYS = ("flipped_faces",)

#: The distance figures: they need the exact nearest-point searches, by far the costliest part.
DISTANCE_KEYS = ("ev", "hausdorff", "mean_surface_distance", "hausdorff_relative", "hausdorff_sampling_bound")

#: What the smoothing commands' ``--report`` records of each output against its source: every figure
#: but the distance ones. An output keeps its source's vertices and faces, so every distance between
#: the two surfaces is at most ``max_displacement`` (a point at barycentric weights w of a face is
#: ``sum w_k c_k``, its partner ``sum w_k r_k``, and ``|sum w_k (c_k - r_k)| <= max_k |c_k - r_k|``);
#: the exact figures cost more than the smoothing itself, and ``smoothcli metrics SOURCE OUTPUT``
#: computes them.
REPORT_KEYS = tuple(k for k in KEYS if k not in DISTANCE_KEYS)

#: Default budget of refinement points per direction for the Hausdorff bound (the quadrature of the
#: mean takes an eighth of it, or one point per face when that is more).
DEFAULT_SAMPLES = 8_000
