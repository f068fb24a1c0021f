"""SIGTERM ended as Ctrl-C ends a command, and the exit status of each (stdlib only).

Service managers and `ros2 launch` send SIGTERM (after SIGINT); a command that dies of it by
default closes no bag and leaves its worker processes running. `sled` takes it as SIGINT:
the same clean-up, the same message, the status a shell reports for the signal.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class Terminated(KeyboardInterrupt):
    """SIGTERM: the command ends as for Ctrl-C."""


def terminate_as_interrupt() -> None:
    """From now on SIGTERM raises Terminated in the main thread. A second SIGTERM during the
    clean-up ends the process at once (as a service manager's follow-up SIGKILL would)."""
    if threading.current_thread() is not threading.main_thread():
        return

    def on_sigterm(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        raise Terminated()

    signal.signal(signal.SIGTERM, on_sigterm)


def signal_name(exc: KeyboardInterrupt) -> str:
    return 'SIGTERM' if isinstance(exc, Terminated) else 'SIGINT'


def exit_status(exc: KeyboardInterrupt) -> int:
    """128 + the signal: 143 for SIGTERM, 130 for SIGINT."""
    return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)


@contextlib.contextmanager
def deferred():
    """Ctrl-C and SIGTERM wait until the block is done (a bag's creation: made whole or not at
    all); in the main thread, where Python runs signal handlers."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    before = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
