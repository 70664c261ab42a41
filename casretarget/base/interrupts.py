"""Ctrl-C that native code swallows is raised again once it returns.

CasADi's Ipopt interface checks for Python signals at every iteration; on Ctrl-C it stops
Ipopt and returns normally with status ``NonIpopt_Exception_Thrown``, the
:class:`KeyboardInterrupt` lost (measured: ``casretarget run`` then wrote that stopped
solve over the previous result and exited 1 instead of 130). :func:`reraise_interrupt`
notes every SIGINT delivered inside its block and raises :class:`KeyboardInterrupt` at the
end of the block if one arrived, whatever the code inside did with it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def reraise_interrupt() -> Iterator[None]:
    """Raise :class:`KeyboardInterrupt` after the block if SIGINT arrived during it.

    Does nothing outside the main thread (signal handlers cannot be set there) or when
    SIGINT is ignored (batch worker processes: the parent handles Ctrl-C).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous in (signal.SIG_IGN, None):
        yield
        return
    hit: list[int] = []

    def handler(signum, frame):
        hit.append(signum)
        if callable(previous):
            previous(signum, frame)  # the default handler raises KeyboardInterrupt
        else:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if hit:
        raise KeyboardInterrupt
