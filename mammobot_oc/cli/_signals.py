"""Signals of the long-running commands (``experiment``, ``reproduce``, ``bench``, ``campaign``)."""

from __future__ import annotations

import contextlib
import signal

__all__ = ["interruptible"]


@contextlib.contextmanager
def interruptible(*, sigterm: bool = True):
    """Within the block, Ctrl-C (SIGINT), and SIGTERM when asked, raise ``KeyboardInterrupt``.

    A job started in the background by a non-interactive shell inherits SIGINT ignored; the
    command restores it, so ``kill -INT`` stops it as Ctrl-C does, through the runner's safe stop.
    The previous handlers are put back on the way out.
    """
    def terminate(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signums = (signal.SIGINT, signal.SIGTERM) if sigterm else (signal.SIGINT,)
    old = {signum: signal.getsignal(signum) for signum in signums}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if sigterm:
        signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        for signum, handler in old.items():
            signal.signal(signum, handler)
