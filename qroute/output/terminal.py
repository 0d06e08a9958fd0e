"""The standard streams, what they are, and what may be shown on them.

Results go to stdout, everything else to stderr. Colour, styles and progress bars appear only on a
terminal and never with NO_COLOR. Nothing here imports rich until something is actually drawn, so
commands that only print plain results start fast.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Any, cast

from qroute.output.text import escape_lines, escape_text

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress, TaskID

ARROWS = {(-1, 0): "↑", (1, 0): "↓", (0, -1): "←", (0, 1): "→"}
ASCII_ARROWS = {(-1, 0): "^", (1, 0): "v", (0, -1): "<", (0, 1): ">"}


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


@dataclass
class Streams:
    """The standard streams and what they are, looked up when a command runs."""

    out: IO[str]
    err: IO[str]
    out_is_terminal: bool
    err_is_terminal: bool
    no_color: bool

    @classmethod
    def current(cls) -> Streams:
        return cls(sys.stdout, sys.stderr, _is_terminal(sys.stdout), _is_terminal(sys.stderr), bool(os.environ.get("NO_COLOR")))

    def console(self, err: bool = False) -> Console:
        stream, terminal = (self.err, self.err_is_terminal) if err else (self.out, self.out_is_terminal)
        plain = self.no_color or not terminal  # no ANSI codes at all: no colour, no bold
        # names are text, never markup ("[/]" is a name), and their control characters are escaped
        return _safe_console()(
            file=stream,
            force_terminal=terminal,
            no_color=plain,
            color_system=None if plain else "auto",
            highlight=False,
            soft_wrap=not terminal,
            width=None if terminal else 10_000,
            markup=False,
            emoji=False,
        )

    def note(self, message: str) -> None:
        print(escape_lines(message), file=self.err)

    def warn(self, message: str) -> None:
        print(f"warning: {escape_lines(message)}", file=self.err)

    def unicode(self) -> bool:
        encoding = getattr(self.out, "encoding", None) or "utf-8"
        try:
            "→↑↓←↗↘↙↖".encode(encoding)
            return True
        except (UnicodeEncodeError, LookupError):
            return False

    def arrow(self) -> str:
        """What joins the stops of a route: an arrow, or ``->`` where stdout cannot show one."""
        return " → " if self.unicode() else " -> "

    def arrows(self) -> dict:
        """The arrows for drawing moves on a map, in ASCII where stdout cannot show others."""
        return ARROWS if self.unicode() else ASCII_ARROWS


_NEVER_FAILING = ("backslashreplace", "replace", "ignore", "xmlcharrefreplace", "namereplace")


_SAFE_CONSOLE = None


def _safe_console():
    """rich's Console, with every string it is given to show (table cells, titles) escaped by
    ``qroute.output.text.escape_text``: a name cannot send control sequences to the terminal."""
    global _SAFE_CONSOLE
    if _SAFE_CONSOLE is None:
        from rich.console import Console

        class SafeConsole(Console):
            def render_str(self, text, **kwargs):
                return super().render_str(escape_text(text), **kwargs)

        _SAFE_CONSOLE = SafeConsole
    return _SAFE_CONSOLE


def make_output_safe() -> None:
    """Non-UTF-8 streams (``PYTHONIOENCODING=ascii``, a C locale) print what they cannot encode as
    backslash escapes instead of failing with UnicodeEncodeError: whatever their error handler
    ("strict", "surrogateescape", "surrogatepass", ...), unless it is one that never fails."""
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None and getattr(stream, "errors", None) not in (None, *_NEVER_FAILING):
                cast(Any, stream).reconfigure(errors="backslashreplace")  # not every TextIO has it: AttributeError is caught
        except (AttributeError, ValueError):
            pass


class ProgressBar:
    """Progress of a long command on stderr: a bar (or a spinner when the total is unknown) per
    phase, only when stderr is a terminal and NO_COLOR is not set. Otherwise it does nothing.

    ``update(phase, done, total)`` moves to ``phase`` (a word such as "planning" or "training") and
    shows ``done`` of ``total`` (None: unknown). The bar's total follows what the work says, so a
    training that stops early ends its bar at the episode it stopped at."""

    def __init__(self, streams: Streams, enabled: bool = True):
        self.enabled = enabled and streams.err_is_terminal and not streams.no_color
        self.streams = streams
        self._progress: Progress | None = None
        self._task: TaskID | None = None
        self._phase: str | None = None

    def __enter__(self) -> ProgressBar:
        return self

    UNITS = {"planning": "goals", "training": "episodes", "value-iteration": "sweeps", "checking": "goals"}

    def core(self, report) -> None:
        """A progress callback for the core modules (``qroute.progress.ProgressReport``)."""
        self.update(report.phase, report.done, report.total, report.unit)
        if getattr(report, "ended", None) == "sweep cap":  # said even when no bar is shown
            self.note(f"warning: the values did not settle within {report.done:,} sweeps; they are the last sweep's")

    def update(self, phase: str, done: int = 0, total: int | None = None, unit: str | None = None) -> None:
        if not self.enabled:
            return
        unit = self.UNITS.get(phase, "") if unit is None else unit
        if self._progress is None:
            from rich.progress import BarColumn, MofNCompleteColumn, SpinnerColumn, TextColumn, TimeElapsedColumn
            from rich.progress import Progress as Bar

            self._progress = Bar(
                SpinnerColumn(),
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[unit]}"),
                TimeElapsedColumn(),
                console=self.streams.console(err=True),
                transient=True,
            )
            self._progress.start()
        if phase != self._phase:
            if self._task is not None:
                self._progress.remove_task(self._task)
            self._task = self._progress.add_task(phase, total=total, unit=unit)
            self._phase = phase
        assert self._task is not None  # the first update's phase (a str) differs from None, so a task was added
        self._progress.update(self._task, completed=done, total=total, unit=unit)

    def note(self, message: str) -> None:
        """``Streams.note``, above the bar while one is shown (not glued to its line)."""
        if self._progress is None:
            self.streams.note(message)
        else:
            self._progress.console.print(message, markup=False, emoji=False, highlight=False, soft_wrap=True)

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None
