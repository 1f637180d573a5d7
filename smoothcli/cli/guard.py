"""The one guard of every file the tool writes (outputs, --report, --plot, --heatmap, pictures): it is
never a file the run reads nor another file the run writes (same path through '..' and symlinks, or
the same device and inode: a hard link), and its folder can take it; all decided before any work."""
from __future__ import annotations

import contextlib
import os


class Identities:
    """A set of files, for an O(1) "is this path one of them?" (same inode, or same resolved path, so
    that a file not written yet is found too)."""

    def __init__(self, paths):
        self.inodes, self.paths = {}, {}
        for p in paths:
            self.add(p)

    def add(self, p) -> None:
        """Take ``p`` into the set."""
        with contextlib.suppress(OSError):
            st = os.stat(p)
            self.inodes[(st.st_dev, st.st_ino)] = p
        self.paths[os.path.normcase(os.path.realpath(p))] = p

    def find(self, path):
        """The member that ``path`` is (through links, '..', hard links), or None.

        Examples
        --------
        >>> import os, tempfile
        >>> d = tempfile.mkdtemp()
        >>> src = os.path.join(d, "in.ply"); _ = open(src, "w").write("x")
        >>> os.link(src, os.path.join(d, "hard.ply"))
        >>> ids = Identities([src, os.path.join(d, "out.ply")])
        >>> ids.find(os.path.join(d, "hard.ply")) == src, ids.find(os.path.join(d, "sub", "..", "out.ply")) is not None
        (True, True)
        >>> ids.find(os.path.join(d, "other.ply")) is None
        True
        """
        with contextlib.suppress(OSError):
            st = os.stat(path)
            if (st.st_dev, st.st_ino) in self.inodes:
                return self.inodes[(st.st_dev, st.st_ino)]
        return self.paths.get(os.path.normcase(os.path.realpath(path)))


def clash(path, sources=(), outputs=(), what="output"):
    """The usage problem (a sentence) of writing ``path`` in a run that reads ``sources`` and writes
    ``outputs`` besides it, or None.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp(); src = os.path.join(d, "in.ply"); _ = open(src, "w").write("x")
    >>> clash(src, [src], what="--report").endswith("refusing to overwrite an input")
    True
    >>> clash(os.path.join(d, "o.ply"), [src], [os.path.join(d, ".", "o.ply")], what="--report")
    '....../o.ply is also an output of this run: the --report would overwrite it'
    >>> clash(os.path.join(d, "r.json"), [src]) is None
    True
    """
    same = Identities([s for s in sources if s != "-"]).find(path)
    if same is not None:
        return f"{path}: the {what} would be the source {same}; refusing to overwrite an input"
    same = Identities([o for o in outputs if o != "-"]).find(path)
    if same is not None:
        return f"{path} is also an output of this run: the {what} would overwrite it"
    return None


def unwritable(path, create_parents=True):
    """Why ``path`` cannot be written (a few words), or None: it is too long for the system, it is a
    directory, its parent is not a directory, its folder does not exist (when the folder is not
    created), or it is not writable.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp(); f = os.path.join(d, "afile"); _ = open(f, "w").write("x")
    >>> unwritable(os.path.join(f, "r.json")), unwritable(d), unwritable(os.path.join(d, "new", "r.json"))
    ('parent is not a directory', 'is a directory', None)
    >>> unwritable("a/" * 2100 + "r.json")
    'the path is too long (... bytes; the system takes fewer than ...)'
    >>> unwritable(os.path.join(d, "new", "r.json"), create_parents=False)
    'its folder does not exist'
    """
    from smoothcli.io.atomic import too_long

    try:
        problem = too_long(path)
        if problem:
            return problem
        if os.path.isdir(path):
            return "is a directory"
        parent = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(parent):
            if not create_parents and not os.path.lexists(parent):
                return "its folder does not exist"
            while parent and not os.path.lexists(parent):
                up = os.path.dirname(parent)
                if up == parent:
                    break
                parent = up
            if not os.path.isdir(parent):
                return "parent is not a directory"
        if os.path.exists(path) and not os.access(path, os.W_OK):
            return "not writable (read-only)"
        if not os.access(parent, os.W_OK | os.X_OK):
            return "not writable (its folder is read-only)"
    except (OSError, ValueError, RecursionError) as e:
        return str(getattr(e, "strerror", None) or type(e).__name__)
    return None


def check_output(path, sources=(), outputs=(), what="output", param_hint=None, create_parents=True):
    """Stop the command before any work when it may not write ``path`` (a file, never ``-``): one of
    its ``sources`` or another of its ``outputs`` (:func:`clash`: a usage error, exit 2), or a path
    that cannot be written (:func:`unwritable`: one line naming it, exit 1).

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp(); src = os.path.join(d, "in.ply"); _ = open(src, "w").write("x")
    >>> check_output(os.path.join(d, "out.png"), [src]) is None
    True
    >>> check_output(src, [src], what="picture", param_hint="'-o'")
    Traceback (most recent call last):
    ...
    click.exceptions.BadParameter: ...: the picture would be the source ...; refusing to overwrite an input
    """
    import sys

    import click

    from smoothcli.cli.output import ExitCode

    problem = clash(path, sources, outputs, what=what)
    if problem:
        raise click.BadParameter(problem, param_hint=param_hint)
    problem = unwritable(path, create_parents=create_parents)
    if problem:
        click.echo(f"{path}: cannot write: {problem}", err=True)
        sys.exit(ExitCode.FAILED)
