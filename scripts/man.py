"""Generate man pages (roff) from the click commands: man/smoothcli.1 and man/smoothcli-COMMAND.1.

    python scripts/man.py [OUTDIR]      (make man)

Each page has NAME, SYNOPSIS, DESCRIPTION (the command's help) and OPTIONS (click's help records), so
the pages say what ``--help`` says; no dependency beyond click.
"""
from __future__ import annotations

import datetime
import os
import sys

import click


def _roff(text: str) -> str:
    """Text escaped for roff: backslashes, and a leading '.' or "'" that roff would take as a request."""
    out = []
    for line in text.replace("\\", "\\e").splitlines():
        out.append("\\&" + line if line.startswith((".", "'")) else line)
    return "\n".join(out)


def _paragraphs(help_text: str) -> str:
    """click's help: paragraphs, and the ``\\b`` blocks that click prints verbatim (examples) kept as is."""
    out = []
    for block in (help_text or "").strip().split("\n\n"):
        if block.startswith("\b"):
            out.append(".PP\n.nf\n" + _roff(block.lstrip("\b").strip("\n")) + "\n.fi")
        else:
            out.append(".PP\n" + _roff(" ".join(line.strip() for line in block.splitlines())))
    return "\n".join(out)


def page(command: click.Command, name: str, ctx: click.Context) -> str:
    """The roff text of one command's man page."""
    date = datetime.date.today().isoformat()
    usage = " ".join(command.collect_usage_pieces(ctx))
    head = [f'.TH "{name.upper()}" "1" "{date}" "smoothcli" "User Commands"', ".SH NAME",
            f"{name.replace(' ', '-')} \\- {_roff(command.get_short_help_str(limit=200))}",
            ".SH SYNOPSIS", f".B {name}", _roff(usage), ".SH DESCRIPTION", _paragraphs(command.help or "")]
    options = [p.get_help_record(ctx) for p in command.get_params(ctx) if isinstance(p, click.Option)]
    if options:
        head.append(".SH OPTIONS")
        for opt, text in (o for o in options if o is not None):
            head += [".TP", f"\\fB{_roff(opt)}\\fR", _roff(text)]
    if isinstance(command, click.Group):
        head.append(".SH COMMANDS")
        for sub in command.list_commands(ctx):
            cmd = command.get_command(ctx, sub)
            head += [".TP", f"\\fB{sub}\\fR", _roff(cmd.get_short_help_str(limit=200)) + f"  See smoothcli-{sub}(1)."]
    return "\n".join(head) + "\n"


def write_pages(outdir: str) -> list:
    """Write smoothcli.1 and one smoothcli-COMMAND.1 per subcommand into ``outdir``; returns the paths."""
    from smoothcli.cli.main import cli

    os.makedirs(outdir, exist_ok=True)
    root = click.Context(cli, info_name="smoothcli")
    written = []
    items = [("smoothcli", cli, root)]
    for sub in cli.list_commands(root):
        cmd = cli.get_command(root, sub)
        items.append((f"smoothcli {sub}", cmd, click.Context(cmd, info_name=sub, parent=root)))
    for name, cmd, ctx in items:
        path = os.path.join(outdir, name.replace(" ", "-") + ".1")
        with open(path, "w", encoding="utf-8") as f:
            f.write(page(cmd, name, ctx))
        written.append(path)
    return written


if __name__ == "__main__":
    paths = write_pages(sys.argv[1] if len(sys.argv) > 1 else "man")
    print(f"wrote {len(paths)} man pages to {os.path.dirname(paths[0])}/")
