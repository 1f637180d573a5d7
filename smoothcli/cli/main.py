"""Entry point: a click group whose subcommands are imported only when they run.

The smoothing commands come from the filter registry (one per family, :mod:`smoothcli.filters`); the
others are listed here. Keeping scipy, trimesh and numpy out of ``smoothcli --help`` keeps start-up
quick: the registry and the command modules import them inside their functions.
"""
# Ctrl-C from the first instant: exit 130 with one line, never a traceback from the middle of an import
# nor click's "Aborted!". Installed before anything heavy is imported (click included), and only in the
# command-line process (a program importing this module keeps its own handling). Nothing is written
# before a command runs, so exiting at once is safe; a command then gets Python's KeyboardInterrupt back
# (see LazyGroup.get_command), which the batch engine and LazyGroup.invoke turn into exit 130.
try:  # the C module under ``signal``, loaded at start-up: ``import signal`` would import enum,
    import _signal  # functools and collections first, ~10 ms in which Ctrl-C gave a traceback
except ImportError:  # an interpreter without it
    import signal as _signal
import os
import sys


def _stop_at_once(signum, frame):
    try:
        sys.stderr.write("smoothcli: interrupted\n")
        sys.stderr.flush()
    finally:
        os._exit(128 + signum)


def _install_early_stop() -> None:
    """Exit 130 at once on SIGINT, unless SIGINT is ignored (a background job) or handled already."""
    try:
        if _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
            _signal.signal(_signal.SIGINT, _stop_at_once)
    except ValueError:  # not the main thread
        pass


def _command_line_process() -> bool:
    script = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    return script.startswith("smoothcli") or sys.argv[0].endswith(os.path.join("smoothcli", "__main__.py"))


if _command_line_process():
    _install_early_stop()

import gc  # noqa: E402
import importlib  # noqa: E402
import signal  # noqa: E402

import click  # noqa: E402

from smoothcli import __version__, _process  # noqa: E402

# name -> (module, attribute, one-line help shown by `smoothcli --help` without importing the module)
COMMANDS = {
    "noise": ("smoothcli.cli.commands.noise", "noise", "Add reproducible noise to shapes."),
    "convert": ("smoothcli.cli.commands.convert", "convert", "Re-encode shapes between formats, bit for bit."),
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

            command = command_for(specs[name])
            self._hand_over_interrupts()
            return command
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        command = getattr(importlib.import_module(module), attr)
        self._hand_over_interrupts()
        return command

    @staticmethod
    def _hand_over_interrupts():
        """The command is imported: from here Ctrl-C raises KeyboardInterrupt again, so that whatever the
        command writes is cleaned up on the way out (exit 130 all the same)."""
        try:
            if signal.getsignal(signal.SIGINT) is _stop_at_once:
                signal.signal(signal.SIGINT, signal.default_int_handler)
        except ValueError:
            pass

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
    _install_early_stop()
    _process.own()  # numba, if a command loads it, skips its BLAS probe (see backend.jit_numba)
    try:
        cli(prog_name="smoothcli")
    finally:
        # Everything is written and closed: spare the interpreter its last collection over every
        # object the run made (numba's type registry alone makes it ~0.3 s at exit).
        gc.freeze()
