"""Entry point: a click group whose subcommands are imported only when they run.

The smoothing commands come from the filter registry (one per family, :mod:`smoothcli.filters`); the
others are listed here. Keeping scipy, trimesh and numpy out of ``smoothcli --help`` keeps start-up
quick: the registry and the command modules import them inside their functions.
"""
import importlib
import sys

import click

from smoothcli import __version__

# name -> (module, attribute, one-line help shown by `smoothcli --help` without importing the module)
COMMANDS = {
    "noise": ("smoothcli.cli.commands.noise", "noise", "Add reproducible noise to shapes."),
    "info": ("smoothcli.cli.commands.info", "info", "Describe shapes: kind, counts, topology, volume, area."),
    "metrics": ("smoothcli.cli.commands.metrics", "metrics", "Measure shrinkage and error against a reference."),
    "design": ("smoothcli.cli.commands.design", "design", "Design a linear filter: its transfer function."),
    "tune": ("smoothcli.cli.commands.tune", "tune", "Search filter parameters for the least error."),
    "filters": ("smoothcli.cli.commands.filters", "filters", "List the filters, their parameters and sources."),
    "render": ("smoothcli.cli.commands.render", "render", "Draw shapes side by side in a PNG; error heat maps."),
    "demo": ("smoothcli.cli.commands.demo", "demo", "Noise, then every low-pass filter on a bundled sample."),
}


def _filter_specs():
    from smoothcli.filters import specs

    return {s.name: s for s in specs()}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return ["noise", *_filter_specs(), *(c for c in COMMANDS if c != "noise")]

    def get_command(self, ctx, name):
        specs = _filter_specs()
        if name in specs:
            from smoothcli.cli.commands.smooth import command_for

            return command_for(specs[name])
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def invoke(self, ctx):
        # Ctrl-C in a command that does not handle it itself (design, info, ...): exit 130, the shell's
        # code for SIGINT, with one line and no traceback, rather than click's "Aborted!" and exit 1
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            sys.stderr.write("interrupted\n")
            sys.exit(130)
        except OSError as e:
            if e.filename is not None or isinstance(e, BrokenPipeError):
                raise
            from smoothcli.cli.output import stdout_failed

            stdout_failed(e)  # a write to stdout failed (a full disk): one line, exit 1

    def format_commands(self, ctx, formatter):
        specs = _filter_specs()
        rows = [(name, specs[name].summary if name in specs else COMMANDS[name][2])
                for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="smoothcli")
def cli():
    """Denoise meshes and polylines with Laplacian, Taubin, cotangent and other filters, and measure
    what smoothing did.

    One Taubin iteration is one lambda pass plus one mu pass (as in Taubin 1995, Open3D and MeshLab;
    trimesh's `iterations` counts half-steps).

    \b
    Exit codes: 0 done, 1 some file failed, 2 usage error, 3 a metrics gate broken.
    """


def main():
    cli(prog_name="smoothcli")
