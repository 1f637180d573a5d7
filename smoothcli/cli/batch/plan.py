"""Planning a batch: the command line's SOURCE... DEST turned into tasks, by the rules of ``cp``.

- One source file and DEST not an existing directory (and not ending in ``/``): DEST is the output file.
- Several sources need DEST to be an existing directory or to end in ``/`` (as ``cp`` does): a typo
  such as ``a.obj b.obj one.obj`` must not make a directory called ``one.obj``.
- Otherwise DEST is a directory (created): each source file goes to ``DEST/<name>``, each source
  directory's tree is mirrored under DEST (files chosen by ``--glob``, by default the meshes' extensions
  and ``.xyz``; hidden files are skipped). ``opts.to`` (``convert --to``) gives those outputs another
  format: their extension is replaced.
- ``-`` is stdin (``-f/--format`` required) or stdout (format: ``-f``, else the source's).
- Refused with :class:`UsageProblem` (exit 2) before anything is written: DEST equal to a source,
  DEST inside a source directory being walked, two sources mapping to the same output, an output
  extension that no writer knows.

Nothing here reads a shape or writes a file; everything is decided from paths and ``os.stat``.
"""
from __future__ import annotations

import functools
import os
import re
from typing import NamedTuple

from smoothcli.cli.batch.tasks import EXISTS, SKIPPED, STDIO, UP_TO_DATE, BatchOptions, Result, Task, UsageProblem
from smoothcli.cli.guard import Identities
from smoothcli.errors import InputError


def folder_extensions() -> set:
    """The extensions a batch takes from a folder without ``--glob``, lower case without the dot: the
    meshes' and ``xyz`` (``txt`` and ``csv`` are point lists only when named or matched by ``--glob``)."""
    from smoothcli.io.formats import folder_extensions

    return {e.lower().lstrip(".") for e in folder_extensions()}


def _ext(path: str) -> str:
    return os.path.splitext(path)[1].lower().lstrip(".")


@functools.lru_cache(maxsize=64)
def glob_regex(pattern: str) -> re.Pattern:
    """A shell-style glob as a regex over '/'-separated paths: ``*`` and ``?`` stop at '/', ``**``
    crosses directories (``**/`` also matches no directory at all), ``[...]`` and ``[!...]`` are
    character sets (a ``]`` first in the set is a member), and an unclosed ``[`` is a literal.

    Examples
    --------
    >>> glob_regex("*.ply").pattern
    '[^/]*\\\\.ply\\\\Z'
    >>> bool(glob_regex("**/*.ply").match("a/b/c.ply")), bool(glob_regex("*.ply").match("a/c.ply"))
    (True, False)
    """
    out, i, n = [], 0, len(pattern)
    while i < n:
        c = pattern[i]
        if pattern.startswith("**/", i):
            out.append("(?:.*/)?")
            i += 3
            continue
        if pattern.startswith("**", i):
            out.append(".*")
            i += 2
            continue
        if c == "*":
            out.append("[^/]*")
        elif c == "?":
            out.append("[^/]")
        elif c == "[":
            j = i + 1
            j += j < n and pattern[j] == "!"
            j += j < n and pattern[j] == "]"  # a leading ']' is a member, not the end
            k = pattern.find("]", j)
            if k < 0:
                out.append(re.escape(c))
                i += 1
                continue
            body = pattern[i + 1:k]
            body = "^" + body[1:] if body.startswith("!") else body
            # '\\' is a member; '[', '&', '~', '|' are escaped because re reserves them in sets
            out.append("[" + re.sub(r"([\\\[&~|])", r"\\\1", body) + "]")
            i = k + 1
            continue
        else:
            out.append(re.escape(c))
        i += 1
    return re.compile("".join(out) + r"\Z")


def matches(rel: str, patterns, exts) -> bool:
    """Whether the file at relative path ``rel`` is taken: by --glob (a pattern with '/' matches the
    whole relative path, one without matches the file name at any depth), else by its extension.

    Examples
    --------
    >>> matches("sub/deep/d.ply", ("sub/*",), ()), matches("sub/c.off", ("sub/*",), ())
    (False, True)
    >>> matches("sub/deep/d.ply", ("**/*.ply",), ()), matches("d.ply", ("**/*.ply",), ())
    (True, True)
    >>> matches("scan_01.obj", ("scan_[0-9]?.obj",), ()), matches("a.PLY", (), {"ply"})
    (True, True)
    """
    if not patterns:
        return _ext(rel) in exts
    name = rel.rsplit("/", 1)[-1]
    return any(glob_regex(p).match(rel if "/" in p else name) for p in patterns)


def walk(root: str, patterns=(), exts=None) -> list:
    """Relative paths (with '/') of the files under ``root`` that a batch takes, sorted: those that
    :func:`matches` takes (``exts`` None: :func:`folder_extensions`), hidden files and folders left out
    (temporary files of writes in progress are hidden)."""
    exts = folder_extensions() if exts is None else exts
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in filenames:
            if name.startswith("."):
                continue
            rel = os.path.relpath(os.path.join(dirpath, name), root).replace(os.sep, "/")
            if matches(rel, patterns, exts) and _regular_or_skipped(os.path.join(dirpath, name)):
                found.append(rel)
    return sorted(found)


def _regular_or_skipped(path: str) -> bool:
    """Whether a file found in a folder is taken: a FIFO, socket or device would block or never end a
    read, so it is left out with a note (named on the command line, it is read as a stream with -f).
    A dangling link is taken, to fail with its own message."""
    import stat

    try:
        mode = os.stat(path).st_mode
    except OSError:
        return True
    if stat.S_ISREG(mode):
        return True
    from smoothcli.cli.output import err_line

    kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a special file"
    err_line(f"note: {path}: is {kind}, not a regular file: skipped")
    return False


def supported_files(root: str) -> list:
    """The shape files under ``root`` (full paths, sorted; hidden ones left out): what ``info`` and
    ``metrics`` take from a folder, the same files a batch takes without ``--glob``."""
    return [os.path.join(root, rel) for rel in walk(root)]


def inside(path: str, root: str) -> bool:
    """Whether ``path`` is ``root`` or under it, through links and '..'.

    Examples
    --------
    >>> inside("/data/scans/out", "/data/scans"), inside("/data/scans2", "/data/scans")
    (True, False)
    >>> inside("/data/scans/sub/../../x", "/data/scans")
    False
    """
    path, root = os.path.realpath(path), os.path.realpath(root)
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


class Plan(NamedTuple):
    """The tasks of a command line, in source order; ``missing``: the sources that do not exist
    (per-file failures, as with cp); ``single``: DEST is one output file (or stdout), not a directory."""

    tasks: list
    missing: list
    single: bool


def _check_command_line(sources, dest, opts):
    """Refuse the uses of '-' and DEST that cannot run; returns whether DEST is a directory."""
    if not sources:
        raise UsageProblem("no SOURCE given")
    if sources.count(STDIO) > 1:
        raise UsageProblem("'-' (standard input) can be given once")
    if STDIO in sources and opts.format is None:
        raise UsageProblem("reading standard input ('-') needs -f/--format (e.g. -f ply)")
    if dest != STDIO and STDIO in sources and len(sources) == 1 and os.path.isdir(dest):
        raise UsageProblem(f"{dest} is a directory: with SOURCE '-', DEST must be a file or '-'")

    dest_is_dir = dest != STDIO and (
        len(sources) > 1 or os.path.isdir(dest) or dest.endswith(("/", os.sep))
        or any(s != STDIO and os.path.isdir(s) for s in sources))
    if dest == STDIO and (len(sources) > 1 or os.path.isdir(sources[0])):
        raise UsageProblem("DEST '-' (standard output) takes exactly one SOURCE file")
    if dest_is_dir and STDIO in sources:
        raise UsageProblem("SOURCE '-' cannot be combined with other sources or a DEST directory")
    if dest_is_dir and os.path.exists(dest) and not os.path.isdir(dest):
        raise UsageProblem(f"{dest} is not a directory (several sources or a source directory need one)")
    if len(sources) > 1 and not os.path.isdir(dest) and _names_a_file(dest):
        raise UsageProblem(f"target {dest} is not a directory: several sources need an existing directory "
                           f"or a name ending in '/' ({dest.rstrip('/' + os.sep)}/ to create it)")
    return dest_is_dir


def _names_a_file(dest: str) -> bool:
    """Whether a DEST that does not exist names a mesh file (``one.obj``) rather than a folder to
    create (``out``, ``out/``): several sources into a file name is a mistake (``cp`` refuses it), a new
    folder is what the user asked for.

    Examples
    --------
    >>> _names_a_file("one.obj"), _names_a_file("out"), _names_a_file("out.ply/")
    (True, False, False)
    """
    from smoothcli.io.formats import supported_extensions

    return not dest.endswith(("/", os.sep)) and os.path.splitext(dest)[1].lower() in supported_extensions()


def _retyped(path: str, to) -> str:
    """``path`` with the extension of format ``to`` (None: unchanged)."""
    if to is None:
        return path
    from smoothcli.io.formats import get_format

    return os.path.splitext(path)[0] + get_format(to).extensions[0]


def _check_outputs(tasks, opts):
    """Give stdout its format; refuse outputs of an unknown format, outputs that are a source, and two
    tasks writing one file."""
    from smoothcli.io import format_of

    inputs = Identities([t.source for t in tasks if t.source != STDIO])
    seen = {}
    for t in tasks:
        if t.output == STDIO:
            t.out_format = opts.format
            if t.out_format is None:
                try:
                    t.out_format = format_of(t.source) if t.source != STDIO else opts.format
                except InputError:
                    raise UsageProblem(f"{t.source}: unknown format; name the output's with -f") from None
            continue
        try:
            format_of(t.output)
        except InputError as e:
            raise UsageProblem(f"{t.output}: {e.problem}") from None
        same = inputs.find(t.output)
        if same is not None:
            raise UsageProblem(f"{t.output}: destination is the same file as source {same}; refusing to "
                               "overwrite an input")
        key = os.path.normcase(os.path.realpath(t.output))
        if key in seen:
            raise UsageProblem(f"{t.output}: written by both {seen[key]} and {t.source}")
        seen[key] = t.source


def plan(sources, dest, opts: BatchOptions) -> Plan:
    """Turn the command line into tasks (see the module's rules).

    Raises
    ------
    UsageProblem
        A command line that must not run (the message says why); nothing has been written.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> os.makedirs(os.path.join(d, "scans", "sub"))
    >>> for rel in ("a.ply", "sub/b.obj", "notes.md"):
    ...     _ = open(os.path.join(d, "scans", rel), "w").write("")
    >>> p = plan([os.path.join(d, "scans")], os.path.join(d, "out"), BatchOptions())
    >>> [os.path.relpath(t.output, d) for t in p.tasks], p.missing, p.single
    (['out/a.ply', 'out/sub/b.obj'], [], False)
    >>> plan([os.path.join(d, "scans")], os.path.join(d, "scans", "out"), BatchOptions())
    Traceback (most recent call last):
    ...
    smoothcli.cli.batch.tasks.UsageProblem: DEST ... is inside the source directory ...: choose another
    """
    sources = list(sources)
    dest_is_dir = _check_command_line(sources, dest, opts)
    exts = folder_extensions()
    tasks, missing = [], []
    for src in sources:
        if src == STDIO:
            tasks.append(Task(len(tasks), STDIO, dest, in_format=opts.format))
            continue
        if os.path.isdir(src):
            if inside(dest, src):
                raise UsageProblem(f"DEST {dest} is inside the source directory {src}: choose another")
            try:
                found = walk(src, opts.glob, exts)
            except re.error as e:
                raise UsageProblem(f"--glob: not a valid pattern ({e})") from None
            for rel in found:
                tasks.append(Task(len(tasks), os.path.join(src, *rel.split("/")),
                                  _retyped(os.path.join(dest, *rel.split("/")), opts.to), key=rel))
        elif os.path.exists(src):
            out = (_retyped(os.path.join(dest, os.path.basename(src.rstrip("/" + os.sep))), opts.to)
                   if dest_is_dir else dest)
            tasks.append(Task(len(tasks), src, out))
        else:
            missing.append(src)
    for t in tasks:
        t.encoding = opts.encoding
    _check_outputs(tasks, opts)
    return Plan(tasks, missing, not dest_is_dir)


def skip_reason(task: Task, opts: BatchOptions):
    """Why ``task`` is not run, or None: ``--skip-existing`` and its output exists (EXISTS), or
    ``--update`` and its output is not older than its source (UP_TO_DATE, as ``make`` decides).

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> src, out = os.path.join(d, "a.ply"), os.path.join(d, "out.ply")
    >>> for path, when in ((src, 1000), (out, 2000)):
    ...     _ = open(path, "w").write("")
    ...     os.utime(path, (when, when))
    >>> skip_reason(Task(0, src, out), BatchOptions(update=True))
    'up to date'
    >>> os.utime(src, (3000, 3000))  # the source changed since: rebuild
    >>> skip_reason(Task(0, src, out), BatchOptions(update=True)) is None
    True
    >>> skip_reason(Task(0, src, out), BatchOptions(skip_existing=True))
    'exists'
    """
    if task.output == STDIO or not (opts.skip_existing or opts.update):
        return None
    try:
        made = os.stat(task.output).st_mtime_ns
    except OSError:
        return None  # missing (or unreadable): write it
    if opts.skip_existing:
        return EXISTS
    try:
        changed = os.stat(task.source).st_mtime_ns if task.source != STDIO else None
    except OSError:
        return None  # the source is gone: the task reports it
    return UP_TO_DATE if changed is not None and made >= changed else None


def pending(tasks, opts: BatchOptions):
    """Split planned tasks into those to run and the results of those skipped (``--skip-existing``:
    the output exists already; ``--update``: it is not older than its source; the Result's message
    says which); returns ``(todo, skipped)``.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> _ = open(os.path.join(d, "done.ply"), "w").write("finished earlier")
    >>> tasks = [Task(0, "a.ply", os.path.join(d, "done.ply")), Task(1, "b.ply", os.path.join(d, "new.ply"))]
    >>> todo, skipped = pending(tasks, BatchOptions(skip_existing=True))
    >>> [t.index for t in todo], [(r.index, r.status) for r in skipped]
    ([1], [(0, 'skipped')])
    >>> len(pending(tasks, BatchOptions())[0])
    2
    """
    todo, skipped = [], []
    for t in tasks:
        reason = skip_reason(t, opts)
        if reason is not None:
            skipped.append(Result(t.index, SKIPPED, reason))
        else:
            todo.append(t)
    return todo, skipped
