"""How commands show what they found: table cells, JSON-safe values, one-line error messages, and the
exit codes every command uses."""
import enum
import math
import sys


class ExitCode(enum.IntEnum):
    """The exit status of every smoothcli command (the README's table; ``sys.exit`` takes them as ints).

    Examples
    --------
    >>> [int(c) for c in ExitCode]
    [0, 1, 2, 3, 130, 143]
    >>> ExitCode.FAILED == 1
    True
    """

    OK = 0  # everything done (and, for metrics, every gate kept)
    FAILED = 1  # some file failed (one line each on stderr); the others were processed
    USAGE = 2  # a bad option, parameter or command line; nothing written
    GATE = 3  # metrics: a candidate broke a quality gate
    INTERRUPTED = 130  # Ctrl-C (128 + SIGINT); no partial output left
    TERMINATED = 143  # SIGTERM (128 + SIGTERM); no partial output left


def fmt(x):
    """A table cell: '-' for a missing figure, yes/no for flags, 6 significant digits for floats.

    Examples
    --------
    >>> [fmt(None), fmt(True), fmt(0.1234567), fmt(12)]
    ['-', 'yes', '0.123457', '12']
    """
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def json_safe(x):
    """The same data as plain JSON values, so ``json.dumps(..., allow_nan=False)`` works: non-finite
    floats become None, numpy scalars and arrays Python numbers and lists, tuples lists, dict keys
    strings, and anything else its ``str``.

    Examples
    --------
    >>> json_safe({"gain": float("inf"), "k": [1.0, float("nan")]})
    {'gain': None, 'k': [1.0, None]}
    >>> import numpy as np
    >>> json_safe({"pinned": np.array([1, 5]), "ratio": np.float64(0.5), 3: (np.inf, "uniform")})
    {'pinned': [1, 5], 'ratio': 0.5, '3': [None, 'uniform']}
    """
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if hasattr(x, "tolist") and not isinstance(x, (str, bytes)):
        return json_safe(x.tolist())  # numpy arrays and scalars
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, (bool, int, str)):
        return x
    return str(x)


def one_line(e):
    """The first line of an exception's message (its type name when it has none).

    Examples
    --------
    >>> one_line(ValueError("bad value\\nmore detail"))
    'bad value'
    """
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def err_line(msg: str) -> None:
    """Write ``msg`` as one line on stderr, at once (it must come before a pending exit)."""
    sys.stderr.write(msg.rstrip("\n") + "\n")
    sys.stderr.flush()


def stdout_failed(e: OSError):
    """End the command after the write error ``e`` on stdout (a full disk, /dev/full): one line and
    exit 1, with stdout sent to /dev/null so that Python's flush at exit does not fail again."""
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, AttributeError, ValueError):
        pass
    err_line(f"<stdout>: {e.strerror or one_line(e)}")
    sys.exit(ExitCode.FAILED)
