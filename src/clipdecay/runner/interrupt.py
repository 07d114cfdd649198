"""How a grid stops: SIGTERM is treated like Ctrl-C, in the driver and in its workers."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Treat SIGTERM to the driver like Ctrl-C, so that ``kill`` stops the grid cleanly.

    Only the main thread can install a handler; a grid driven from another thread keeps the default.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, raise_keyboard_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def raise_keyboard_interrupt(signum: int, frame: Any) -> None:
    """A signal handler that interrupts the main thread as Ctrl-C does."""
    raise KeyboardInterrupt
