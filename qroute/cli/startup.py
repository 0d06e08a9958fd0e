"""A Ctrl-C while qroute starts: one line and exit 130, never a KeyboardInterrupt traceback.

Importing the CLI (typer, click, rich) takes a tenth of a second or more; a SIGINT in that window
would raise KeyboardInterrupt inside an import, before any handler of qroute's runs. The package's
``__init__`` installs a handler that writes ``error: interrupted`` and exits 130 as its first
statements, when the ``qroute`` script or ``python -m qroute`` imports it; ``cli.main`` hands
SIGINT back to Python (KeyboardInterrupt, which every command turns into its own line) once it is
inside its ``try``. A SIGINT that was ignored when qroute started (a shell's background job) stays
ignored. What comes before the package's first line (the interpreter's own start-up) is Python's.
"""

from __future__ import annotations

import signal
import threading

import qroute


def interrupts_as_exceptions() -> None:
    """From here on a Ctrl-C is KeyboardInterrupt again (unless SIGINT was ignored from the start)."""
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is qroute._interrupted_at_start:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def ignore_interrupts() -> None:
    """A Ctrl-C from here on is ignored (the command is over; the interpreter is shutting down)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
