"""Atomic writes: a file is written through a temporary file beside it, renamed into place only when
complete, so that an interrupted run leaves the old file or the new one, never a truncated one."""
from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
import threading

from smoothcli.errors import InputError
from smoothcli.io.sources import os_problem

__all__ = ["ReadOnlyFileError", "atomic_write", "make_parents", "remove_leftovers", "too_long"]

_UMASK_LOCK = threading.Lock()
_TEMP_EXTRA = len("." + "." + "XXXXXXXX" + ".tmp")  # what the temporary name adds to the file's name


class ReadOnlyFileError(PermissionError):
    """The destination exists and this user may not write it (``cp`` refuses it the same way)."""

    read_only = True


def _umask() -> int:
    """The process umask, read without changing it where the OS allows (os.umask sets it)."""
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(b"Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path, mode="wb", *, encoding=None, newline=None, force=False):
    """Open ``path`` for writing through a temporary file that replaces it only when complete.

    The temporary file (``.NAME.XXXXXXXX.tmp``) is created in the destination's directory, so the
    final ``os.replace`` is an atomic rename. On leaving the block the data is flushed and fsynced,
    the file gets the permissions a plain ``open(path, "w")`` would give (the existing file's mode, or
    ``0o666 & ~umask`` for a new file; ``mkstemp`` alone makes 0600), then it is renamed into place.
    On any exception, including KeyboardInterrupt and SystemExit, the temporary file is removed, the
    old destination is left untouched, and the exception propagates. A symlink is followed (its
    target is replaced), and a destination that is not a regular file (``/dev/null``, a FIFO) is
    written directly.

    A destination this user may not write (mode 0444 for someone other than root) is refused with
    :class:`ReadOnlyFileError`, as ``cp`` refuses it, although the rename itself would only need the
    directory's permission; ``force=True`` replaces it anyway (keeping its mode). When the name is so
    long (up to NAME_MAX, 255 bytes) that the temporary name would not fit, the temporary name uses
    a shortened copy of it.

    Parameters
    ----------
    path : str or os.PathLike
    mode : {"wb", "w"}
        Binary (default) or text.
    encoding, newline : str, optional
        As for ``open`` in text mode.
    force : bool, optional
        Replace a destination this user may not write.

    Yields
    ------
    file object

    Examples
    --------
    >>> import json, os, tempfile
    >>> report = os.path.join(tempfile.mkdtemp(), "report.json")
    >>> with atomic_write(report, "w", encoding="utf-8") as f:
    ...     json.dump({"volume": 4.18}, f)
    >>> open(report).read()
    '{"volume": 4.18}'
    >>> try:
    ...     with atomic_write(report, "w") as f:
    ...         f.write("half a rep")
    ...         raise RuntimeError("disk full")
    ... except RuntimeError:
    ...     pass
    10
    >>> open(report).read(), sorted(os.listdir(os.path.dirname(report)))
    ('{"volume": 4.18}', ['report.json'])
    """
    if mode not in ("w", "wb", "wt"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', got {mode!r}")
    target = os.fspath(path)
    if os.path.islink(target):
        target = os.path.realpath(target)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(21, "Is a directory", target)
    if st is not None and not stat.S_ISREG(st.st_mode):
        # /dev/null, a FIFO, a terminal: renaming over it would be wrong; write straight into it.
        with open(target, mode, encoding=encoding, newline=newline) as f:
            yield f
        return
    if st is not None and not force and not _writable(target):
        raise ReadOnlyFileError(errno.EACCES, "Permission denied (the file is read-only)", target)
    file_mode = stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_umask()
    directory = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(prefix="." + _temp_stem(os.path.basename(target), directory) + ".",
                               suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, mode, encoding=encoding, newline=newline) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, file_mode)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _writable(path) -> bool:
    effective = os.access in os.supports_effective_ids  # as the process acts (setuid), where known
    return os.access(path, os.W_OK, effective_ids=effective)


def _temp_stem(name, directory) -> str:
    """``name``, or as many of its leading bytes as leave room for the temporary name's 14 more
    within the directory's NAME_MAX (cut at a character boundary)."""
    try:
        limit = os.pathconf(directory, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        limit = 255
    raw = os.fsencode(name)
    room = max(1, limit - _TEMP_EXTRA)
    if len(raw) <= room:
        return name
    cut = raw[:room]
    while cut and cut[-1] & 0xC0 == 0x80:  # a UTF-8 continuation byte: drop the partial character
        cut = cut[:-1]
    if cut and cut[-1] >= 0xC0:
        cut = cut[:-1]
    return os.fsdecode(cut or raw[:room])


def remove_leftovers(path) -> list:
    """Remove the temporary files an :func:`atomic_write` of ``path`` left behind when its process was
    killed outright (SIGKILL: no clean-up ran); returns the names removed. Only names of the exact form
    ``.NAME.XXXXXXXX.tmp`` beside ``path`` are touched.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> for name in (".out.ply.ab12cd34.tmp", ".other.ply.ab12cd34.tmp", "out.ply"):
    ...     _ = open(os.path.join(d, name), "w").write("x")
    >>> [os.path.basename(p) for p in remove_leftovers(os.path.join(d, "out.ply"))], sorted(os.listdir(d))
    (['.out.ply.ab12cd34.tmp'], ['.other.ply.ab12cd34.tmp', 'out.ply'])
    """
    import re

    target = os.path.realpath(os.fspath(path)) if os.path.islink(path) else os.fspath(path)
    directory = os.path.dirname(os.path.abspath(target))
    stem = _temp_stem(os.path.basename(target), directory)
    pattern = re.compile(r"\." + re.escape(stem) + r"\.[A-Za-z0-9_]{8}\.tmp\Z")
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        if pattern.match(name):
            full = os.path.join(directory, name)
            with contextlib.suppress(OSError):
                os.unlink(full)
                removed.append(full)
    return removed


def too_long(path) -> str | None:
    """Why the system cannot take ``path`` for an atomic write, or None: its absolute form with the
    temporary name's bytes is at least PATH_MAX (4096 on Linux; every call on it would fail with
    "File name too long", and ``os.makedirs`` on a path of thousands of levels exceeds Python's
    recursion limit first).

    Examples
    --------
    >>> too_long("a/" * 2100 + "out.ply")
    'the path is too long (... bytes; the system takes fewer than ...)'
    >>> too_long("out.ply") is None
    True
    """
    try:
        limit = os.pathconf("/", "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):
        limit = 4096
    size = len(os.fsencode(os.path.abspath(os.fspath(path))))
    if size + 1 + _TEMP_EXTRA >= limit:  # + the temporary name's bytes (and its dot)
        return f"the path is too long ({size} bytes; the system takes fewer than {limit - 1 - _TEMP_EXTRA})"
    return None


def make_parents(path) -> None:
    """Create the missing parent directories of the output ``path`` (like ``mkdir -p``, one level at a
    time: no recursion, whatever the depth), or raise an :class:`~smoothcli.errors.InputError` naming
    ``path`` and the problem, before creating any: a parent that is a file is "the parent X is not a
    directory" (``os.makedirs`` says ``X: File exists``), a path too long for the system is said
    (:func:`too_long`).

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> make_parents(os.path.join(d, "a", "b", "out.ply")); os.path.isdir(os.path.join(d, "a", "b"))
    True
    >>> open(os.path.join(d, "afile"), "w").close()
    >>> make_parents(os.path.join(d, "afile", "out.ply"))
    Traceback (most recent call last):
    ...
    smoothcli.errors.InputError: .../afile/out.ply: cannot write: the parent .../afile is not a directory
    >>> make_parents(os.path.join(d, "x/" * 2100, "out.ply"))
    Traceback (most recent call last):
    ...
    smoothcli.errors.InputError: ...: cannot write: the path is too long (... bytes; the system takes fewer than ...)
    >>> os.path.exists(os.path.join(d, "x"))
    False
    """
    path = os.fspath(path)
    parent = os.path.dirname(path)
    if not parent or os.path.isdir(parent):
        return
    problem = too_long(path)
    if problem:
        raise InputError(path, f"cannot write: {problem}")
    missing = []
    while parent and not os.path.lexists(parent):
        missing.append(parent)
        up = os.path.dirname(parent)
        if up == parent:
            break
        parent = up
    not_a_directory = NotADirectoryError(errno.ENOTDIR, "Not a directory")
    if parent and os.path.lexists(parent) and not os.path.isdir(parent):
        raise InputError(path, os_problem(not_a_directory, path, writing=True))
    for folder in reversed(missing):
        try:
            os.mkdir(folder)
        except FileExistsError:  # made meanwhile (another worker), or a file in the way
            if not os.path.isdir(folder):
                raise InputError(path, os_problem(not_a_directory, path, writing=True)) from None
        except OSError as e:
            raise InputError(path, os_problem(e, path, writing=True)) from None
