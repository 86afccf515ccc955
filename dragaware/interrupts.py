"""Ctrl-C inside CasADi's solvers. CasADi checks Python's signals while IPOPT runs and drops the
KeyboardInterrupt that the default handler raises, so a solve runs on to its end and the command
would go on to write its result. Around such a solve, :func:`deferred_interrupt` makes SIGINT set a
flag and raises KeyboardInterrupt once the block ends (the command line turns it into exit 130,
writing nothing). A solver that can be stopped between iterations checks the flag there
(:func:`stop_if_interrupted`)."""

from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def deferred_interrupt():
    """Yield a list that SIGINT appends to during the block; raise KeyboardInterrupt after it if it
    did. Outside the main thread signals cannot be handled here, and the block runs as it is."""
    flag: list = []
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = signal.signal(signal.SIGINT, lambda *_: flag.append(True))
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
    if flag:
        raise KeyboardInterrupt


def stop_if_interrupted(flag: list):
    """An iteration callback for ``casadi.Opti.callback``: raising there aborts the solve at once."""
    def callback(_iteration):
        if flag:
            raise KeyboardInterrupt
    return callback
