"""Entry point: a click group whose subcommands are imported only when they run.

Keeping scipy, trimesh and numpy out of ``smoothcli --help`` keeps start-up quick."""
import importlib

import click

from smoothcli import __version__

# name -> (module, attribute, one-line help shown by `smoothcli --help` without importing the module)
COMMANDS = {
    "noise": ("smoothcli.cli.commands.noise", "noise", "Add reproducible noise to shapes."),
    "laplacian": ("smoothcli.cli.commands.smooth", "laplacian", "Laplacian smoothing (shrinks)."),
    "taubin": ("smoothcli.cli.commands.smooth", "taubin", "Taubin lambda|mu smoothing without shrinkage."),
    "cotangent": ("smoothcli.cli.commands.smooth", "cotangent", "Cotangent-weighted smoothing, explicit or implicit."),
    "denoise": ("smoothcli.cli.commands.denoise", "denoise", "Feature-preserving denoising: guided, bilateral, Sun."),
    "info": ("smoothcli.cli.commands.info", "info", "Describe shapes: kind, counts, topology, volume, area."),
    "metrics": ("smoothcli.cli.commands.metrics", "metrics", "Measure shrinkage and error against a reference."),
    "design": ("smoothcli.cli.commands.design", "design", "Design a Taubin filter: mu and its transfer function."),
    "tune": ("smoothcli.cli.commands.tune", "tune", "Search filter parameters for the least error."),
    "demo": ("smoothcli.cli.commands.demo", "demo", "Noise, then Laplacian vs Taubin vs cotangent on a sample."),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx, formatter):
        rows = [(name, COMMANDS[name][2]) for name in COMMANDS]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="smoothcli")
def cli():
    """Denoise meshes and polylines with Laplacian, Taubin and cotangent filters, and measure
    what smoothing did.

    One Taubin iteration is one lambda pass plus one mu pass (as in Taubin 1995, Open3D and MeshLab;
    trimesh's `iterations` counts half-steps).

    \b
    Exit codes: 0 done, 1 some file failed, 2 usage error, 3 a metrics gate broken.
    """


def main():
    cli(prog_name="smoothcli")
