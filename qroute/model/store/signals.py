"""SIGINT and SIGTERM during a save: cleaned up like Ctrl-C, and held back around the rename.

``interrupts_raised`` makes both signals raise ``Interruption`` (a KeyboardInterrupt), so a SIGTERM
unwinds and removes the temporary file just as Ctrl-C does. ``signals_held`` records them instead
for the few instructions of the rename and of noting that it happened, then acts on them: so the
one who reports the interruption knows whether the model was replaced. Nothing here prints.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

from qroute.errors import Interrupted
from qroute.model.store.reading import place
from qroute.model.store.targets import ModelTarget


class Interruption(KeyboardInterrupt):
    """SIGINT or SIGTERM while ``interrupts_raised`` is in force; ``signum`` says which."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signum)
        self.signum = signum


def _raise_interruption(signum, frame) -> None:
    raise Interruption(signum)


_HANDLED = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def interrupts_raised() -> Iterator[None]:
    """SIGINT and SIGTERM raise ``Interruption`` meanwhile, so SIGTERM cleans up like Ctrl-C."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise_interruption) for s in _HANDLED if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM are recorded, not acted on, meanwhile; on leaving, the first one recorded
    is acted on as its handler would have (``Interruption`` under ``interrupts_raised``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    # keyed by int: a recorded signum is an int (Signals is an IntEnum, so the lookup finds it)
    previous: dict[int, Callable[[int, FrameType | None], Any] | int | None] = {
        s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in _HANDLED
    }
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if pending:
            if previous[pending[0]] is _raise_interruption:
                raise Interruption(pending[0])
            signal.raise_signal(pending[0])


def interruption_error(stop: KeyboardInterrupt, target: ModelTarget) -> Interrupted:
    """The one-line error for an interrupted ``train``, true about what happened to the model."""
    signum = getattr(stop, "signum", signal.SIGINT)
    what = "interrupted" if signum == signal.SIGINT else f"interrupted by {signal.Signals(signum).name}"
    where = place(target.path)
    if target.replaced:
        return Interrupted(f"{what}; the model was saved to {where} before the interruption", 128 + signum)
    if target.existed:
        return Interrupted(f"{what}; the model at {where} was left as it was", 128 + signum)
    return Interrupted(f"{what}; no model was saved to {where}", 128 + signum)
