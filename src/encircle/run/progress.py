"""The one progress bar of encircle (sweeps and ``encircle reproduce``): rich, on stderr."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """Done of total, elapsed time, a description and, with ``unit``, the rate and the ETA.

    Parameters
    ----------
    total : int
        Steps to do.
    label : str
        Shown first on the line.
    done : int
        Steps already done (a resumed sweep).
    enabled : bool
        False: every method does nothing.
    unit : str, optional
        Name of a step (``"runs"``): adds ``"123 runs/s"`` and the ETA.
    tty_only : bool
        Also silent when stderr is not a terminal.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, total: int, *, label: str = "", done: int = 0, enabled: bool = True,
                 unit: str | None = None, tty_only: bool = False):
        self.enabled = bool(enabled) and (not tty_only or sys.stderr.isatty())
        self.bar = None
        self.unit = unit
        if not self.enabled:
            return
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)
        from rich.progress import Progress as _Bar

        cols = [TextColumn(f"[bold]{label}[/]" if label else ""), BarColumn(),
                MofNCompleteColumn()]
        if unit:
            cols += [TextColumn(unit), TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
                     TextColumn("ETA"), TimeRemainingColumn()]
        else:
            cols += [TimeElapsedColumn()]
        cols.append(TextColumn("{task.description}"))
        self.bar = _Bar(*cols, console=Console(stderr=True), transient=False)
        self.bar.start()
        self.task = self.bar.add_task("", total=total, completed=done, rate="")
        self.t0, self.n0, self.done = time.perf_counter(), done, done

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def advance(self, k: int = 1, text: str | None = None) -> None:
        """``k`` more steps done; ``text`` replaces the description."""
        if self.bar is None:
            return
        self.done += k
        kw = {} if text is None else {"description": text}
        if self.unit:
            rate = (self.done - self.n0) / max(time.perf_counter() - self.t0, 1e-9)
            kw["rate"] = f"{rate:,.0f} {self.unit}/s" if rate >= 10 else f"{rate:.2g} {self.unit}/s"
        self.bar.update(self.task, advance=k, **kw)

    def advance_to(self, done: int, text: str | None = None) -> None:
        """Set the steps done to ``done`` (never backwards)."""
        if self.bar is not None and done > self.done:
            self.advance(done - self.done, text)

    def describe(self, text: str) -> None:
        """Replace the description (what is being done now)."""
        if self.bar is not None:
            self.bar.update(self.task, description=text)

    def set_total(self, total: int) -> None:
        """Change the number of steps."""
        if self.bar is not None:
            self.bar.update(self.task, total=total)

    def close(self) -> None:
        """Stop the bar (it stays on screen)."""
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
