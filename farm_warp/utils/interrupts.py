"""Ctrl-C in long work: the first one asks the work to stop at its next safe point, a second
stops it at once."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def deferred_interrupt(what: str) -> Iterator[threading.Event]:
    """Within the block, the first SIGINT sets the yielded event instead of raising (``what``
    says, in the printed line, where the work will stop); a second raises KeyboardInterrupt.
    Outside the main thread signals cannot be caught, and the event is never set."""
    requested = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return

    def handler(signum, frame):
        if requested.is_set():
            raise KeyboardInterrupt
        requested.set()
        print(f"\nCtrl-C: {what} (Ctrl-C again to stop at once)", file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield requested
    finally:
        signal.signal(signal.SIGINT, previous)
