"""The batch's progress bar: rich, on stderr, only when stderr is a terminal and not ``-q``.

Files done for a batch; iterations for one file that runs longer than half a second (``delay``). rich
is imported only when a bar is first drawn.
"""
from __future__ import annotations

import time

from smoothcli.cli.output import err_line


class Progress:
    """A progress bar that draws at most ten times a second (a fast loop must not pay for drawing).

    Parameters
    ----------
    enabled : bool
        False: every method does nothing (notes still print).
    total : int or None
        Steps of the bar (None: given by the first :meth:`update`).
    label : str
        The description left of the bar.
    delay : float
        Seconds to wait before drawing the first time (short runs show no bar).
    """

    def __init__(self, enabled: bool, total: int | None, label: str, delay: float = 0.0):
        self.enabled, self.total, self.label, self.delay = enabled, total, label, delay
        self.t0 = time.monotonic()
        self.bar = None
        self.task = None
        self.shown = 0.0

    def _start(self, total):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        # auto_refresh=False: no refresh thread, so forking a replacement worker stays safe
        self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TimeRemainingColumn(), console=Console(stderr=True), transient=True,
                            auto_refresh=False)
        self.bar.start()
        self.task = self.bar.add_task(self.label, total=total)

    def update(self, done: int, total: int | None = None, description: str | None = None):
        """Show ``done`` steps (of ``total`` when given), with ``description`` left of the bar."""
        if not self.enabled:
            return
        now = time.monotonic()
        end = total if total is not None else self.total
        if now - self.shown < 0.1 and (end is None or done < end):
            return
        self.shown = now
        if self.bar is None:
            if time.monotonic() - self.t0 < self.delay:
                return
            self._start(total if total is not None else self.total)
        kw = {"completed": done}
        if total is not None:
            kw["total"] = total
        if description is not None:
            kw["description"] = description
        self.bar.update(self.task, **kw)
        self.bar.refresh()

    def callback(self, i, n):
        """A transform's per-iteration ``callback(i, n)``."""
        self.update(i, n)

    def note(self, text: str):
        """Print ``text`` on stderr, above the bar when one is drawn."""
        if self.bar is not None:
            self.bar.console.print(text, markup=False, highlight=False)
        else:
            err_line(text)

    def close(self):
        """Remove the bar (it is transient) and give the cursor back; safe to call twice."""
        if self.bar is not None:
            bar, self.bar = self.bar, None
            bar.stop()
