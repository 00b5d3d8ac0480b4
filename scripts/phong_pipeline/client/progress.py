"""Progress bars per stage with an ETA (rich, on stderr), or nothing with --quiet. Notes and log
lines hold scene names from files: they are printed as text, never as rich markup."""

from __future__ import annotations

import sys


class Progress:
    """Counts per stage; fed from the client's one thread (as futures complete)."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self._tasks: dict = {}
        self._p = None
        if not quiet:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
            from rich.progress import Progress as RichProgress

            self._p = RichProgress(TextColumn("[bold]{task.description:<9}"), BarColumn(), MofNCompleteColumn(),
                                   TextColumn("{task.fields[note]}", markup=False), TimeElapsedColumn(), TextColumn("ETA"),
                                   TimeRemainingColumn(), console=Console(stderr=True), transient=False)

    def __enter__(self):
        if self._p:
            self._p.start()
        return self

    def __exit__(self, *exc):
        if self._p:
            self._p.stop()

    def stage(self, name: str, total: int):
        if self._p and name not in self._tasks:
            self._tasks[name] = self._p.add_task(name, total=max(total, 0), note="")

    def advance(self, name: str, n: int = 1, note: str = ""):
        if self._p and name in self._tasks:
            self._p.update(self._tasks[name], advance=n, note=note)

    def note(self, text: str):
        """A long task's progress (one line, shown as text): below the bars, at most every few seconds."""
        import time

        now = time.monotonic()
        if self._p is not None and now - getattr(self, "_last_note", 0.0) >= 2.0:
            self._last_note = now
            self._p.console.print(f"  … {text}", markup=False, highlight=False, soft_wrap=True)

    def log(self, text: str):
        if self._p:
            self._p.console.print(text, markup=False, highlight=False)
        else:
            print(text, file=sys.stderr)
