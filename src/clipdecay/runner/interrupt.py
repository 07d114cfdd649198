"""How a grid stops: SIGTERM is treated like Ctrl-C, in the driver and in its workers.

Ctrl-C in a terminal reaches the whole process group, driver and workers at once; the driver then
also sends each worker SIGTERM (for workers the Ctrl-C did not reach, e.g. after ``kill -INT`` of
the driver alone). A worker acts on the first of these signals and ignores the rest, so that its
clean-up is not interrupted in turn, and exits quietly with ``EXIT_INTERRUPTED``: the driver prints
one line per interrupted run.
"""

from __future__ import annotations

import os
import signal
import sys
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
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM until the block is done, then act on them as the handlers outside it
    would: a job is prepared, started and recorded as running, or none of that. Only the main
    thread handles signals; in another thread the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list[int] = []
    held = [s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) is not signal.SIG_IGN]
    previous = {s: signal.signal(s, lambda signum, frame: arrived.append(signum)) for s in held}
    try:
        yield
    finally:
        for held_signal, handler in previous.items():
            signal.signal(held_signal, handler)
        for signum in arrived[:1]:  # one interrupt is enough
            signal.raise_signal(signum)


def _raise_keyboard_interrupt(signum: int, frame: Any) -> None:
    """A signal handler that interrupts the main thread as Ctrl-C does."""
    raise KeyboardInterrupt


EXIT_INTERRUPTED = 128 + signal.SIGINT
"""A worker's exit code after an interrupt (130, as a shell reports a command stopped by Ctrl-C)."""


def interrupt_once() -> None:
    """In a worker: the first SIGINT or SIGTERM raises ``KeyboardInterrupt``, and every later one is
    ignored. An ignored SIGINT (a grid started in the background of a non-interactive shell) stays
    ignored. An interrupt that Python drops because it landed in a finalizer is raised again after
    it (``tests/runner/test_runner_interrupt.py``)."""

    def first_interrupt(signum: int, frame: Any) -> None:
        for handled in signals:
            # a handler that does nothing, not SIG_IGN: a signal that arrived before this line still
            # runs the Python handler, and Python raises OSError when that has become SIG_IGN
            signal.signal(handled, _ignore)
        raise KeyboardInterrupt

    def lost_interrupt_again(unraisable: Any) -> None:
        # Python prints and drops an exception raised in a finalizer (a ``__del__``, a weakref
        # callback): an interrupt that lands in one is lost, and the worker would train on until the
        # driver kills it. Ask again from a thread, so that the signal arrives once the finalizer
        # has returned; one that lands in a finalizer again comes back here.
        if (
            not issubclass(unraisable.exc_type, KeyboardInterrupt)
            or threading.current_thread() is not threading.main_thread()
        ):
            previous_hook(unraisable)
            return
        for handled in signals:
            signal.signal(handled, first_interrupt)
        threading.Timer(0.01, os.kill, (os.getpid(), signal.SIGTERM)).start()

    signals = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signals.append(signal.SIGINT)
    for handled in signals:
        signal.signal(handled, first_interrupt)
    previous_hook = sys.unraisablehook
    sys.unraisablehook = lost_interrupt_again


def _ignore(signum: int, frame: Any) -> None:
    """A signal handler that does nothing."""
