"""``smoothcli noise``: reproducible noise on files, folders and pipes (the shared batch engine)."""
from __future__ import annotations

import sys

import click

from smoothcli.cli.options import GroupedCommand, batch_options, sources_dest


@click.command(cls=GroupedCommand, own_group="Noise", context_settings={"help_option_names": ["-h", "--help"]})
@sources_dest
@click.option("--sigma", type=click.FloatRange(min=0), default=0.2, show_default=True,
              help="RMS displacement of a moving vertex, in mean edge lengths (>= 0). Points without edges: "
                   "mean nearest-neighbour distances.")
@click.option("--absolute", is_flag=True, help="Read --sigma in the file's coordinate units instead.")
@click.option("--distribution", type=click.Choice(("gaussian", "uniform", "impulsive")), default="gaussian",
              show_default=True,
              help="gaussian N(0, sigma); uniform on +-sigma*sqrt(3) (std sigma); impulsive: --fraction "
                   "of the vertices move by exactly sigma, with a random sign.")
@click.option("--fraction", type=click.FloatRange(min=0, max=1, min_open=True), default=0.05,
              show_default=True, help="Share of vertices that impulsive noise moves, 0 < f <= 1.")
@click.option("--direction", type=click.Choice(("normal", "random")), default="normal", show_default=True,
              help="Along vertex normals (curves: perpendicular to the tangent), or isotropic. Point sets "
                   "have no normals: use random.")
@click.option("--seed", type=click.IntRange(0, 2**128 - 1), default=None,
              help="Random seed: the same seed gives the same output bit for bit. A file found in a source "
                   "folder gets a seed derived from this one and its relative path (files differ, the batch "
                   "is reproducible). Default: fresh randomness each run.")
@batch_options
def noise(sources, dest, sigma, absolute, distribution, fraction, direction, seed, **kw):
    """Add reproducible noise to shapes (meshes, polylines, point sets).

    Each vertex moves by a random signed amount along its normal (or along a random direction);
    sigma is the RMS displacement in units of the mean edge length, so the same --sigma means the
    same relative noise on a small and a large model.

    \b
    Examples:
      smoothcli noise sphere.ply noisy.ply --sigma 0.3 --seed 1
      smoothcli noise scans/ noisy/ --distribution impulsive --fraction 0.02 --sigma 2 --seed 7
      smoothcli noise in.ply - -f ply --seed 1 | smoothcli taubin - out.ply -f ply
      smoothcli noise cloud.ply jittered.ply --direction random --seed 3
    """
    from smoothcli.analysis.noise import noise_shape
    from smoothcli.cli.batch import BatchOptions, run_batch

    opts = BatchOptions.pop_from(kw, command="noise")
    params = {"sigma": sigma, "absolute": absolute, "distribution": distribution, "direction": direction,
              "fraction": fraction, "seed": seed}
    sys.exit(run_batch(sources, dest, noise_shape, params, opts))
