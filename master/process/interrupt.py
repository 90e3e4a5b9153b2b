"""Ctrl-C between steps: SIGINT sets a `StopRequest` that the runs are given (an
`observers.StopOnRequest` in their time loop), so that no KeyboardInterrupt is ever raised inside
an FMU call.

A pythonfmu FMU runs its model in this interpreter, called back from C; an exception raised in
such a callback becomes fmi2Fatal and can damage the host (a segfault later: docs/decisions.md).
Python runs a signal handler at the next bytecode of the main thread, wherever that is, often
inside an FMU's ``do_step``: the default handler raises KeyboardInterrupt there.  Inside
`deferred_sigint` the handler only sets the block's request; whoever holds the request (a run's
time loop, a job between its parts) ends what it does and reports the interruption.

A second Ctrl-C while the first is pending stops the process at once (exit status 130, nothing
more written): the way out of a step that does not end.

SIGTERM and SIGHUP end a command as Ctrl-C does (issue 29: they left its temporary folders and its
partial results unmarked): `install` (the command line's start) makes them raise KeyboardInterrupt
outside the blocks and set the request inside, the exit status is 128 + the signal's number (143,
129: `exit_status`) and the messages name it (`cause`).  Where one is ignored (``nohup``) it stays so.

The signal handler is the process's, so the requests it sets are this module's one piece of state
(`_active`); nothing else reads it.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager

EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a process ended by Ctrl-C
OTHER_STOPS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))
_NAMES = {signal.SIGINT: "Ctrl-C", **{s: s.name for s in OTHER_STOPS}}
_received = []  # the stop signals this command received, in order


def cause():
    """What stopped the command, as the messages say it: "Ctrl-C", "SIGTERM" or "SIGHUP"."""
    return _NAMES.get(_received[-1], "Ctrl-C") if _received else "Ctrl-C"


def exit_status():
    """128 + the number of the signal that stopped the command (130 for Ctrl-C, 143, 129)."""
    return 128 + int(_received[-1]) if _received else EXIT_INTERRUPTED


def _outside(signum, frame):
    """SIGTERM / SIGHUP outside a deferred block: what Ctrl-C does there (KeyboardInterrupt)."""
    _received.append(signum)
    raise KeyboardInterrupt


def install():
    """SIGTERM and SIGHUP end this process as Ctrl-C does (the main thread only; an ignored one stays
    ignored, as ``nohup`` asks); the signals received so far are forgotten (a command's start).
    Returns the handlers replaced, for `restore`."""
    _received.clear()
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig in OTHER_STOPS:
        handler = signal.getsignal(sig)
        if handler not in (signal.SIG_IGN, None):
            previous[sig] = signal.signal(sig, _outside)
    return previous


def restore(previous):
    """Put back the handlers `install` replaced (a command's end, for a caller in the same process)."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


class StopRequest:
    """A request to stop between two steps: ``requested`` becomes true once, on Ctrl-C (inside
    `deferred_sigint`) or when `set` is called."""

    __slots__ = ("requested",)

    def __init__(self):
        self.requested = False

    def set(self):
        self.requested = True

    def __bool__(self):
        return self.requested


_active = []  # the StopRequests the SIGINT handler sets: the outermost deferred_sigint block's, then nested ones


def _handler(signum, frame):
    _received.append(signum)
    if not _active or _active[0].requested:
        try:
            os.write(2, b"\nmbej-cosim: interrupted again: stopping at once, nothing more is written\n")
            from master.process import tempdirs
            tempdirs.cleanup()  # os._exit runs no atexit handler
        finally:
            os._exit(exit_status())
    for request in list(_active):
        request.set()


@contextmanager
def deferred_sigint(request=None):
    """SIGINT sets a `StopRequest` instead of raising KeyboardInterrupt, for the duration of the
    block, which yields that request (``request``, or a new one); the previous handler is restored
    afterwards.  A nested block yields its own ``request``, which Ctrl-C sets too, or without one
    the outermost block's.  Outside the main thread, or where SIGINT is ignored (a pool worker), the
    handler is left alone and the block yields ``request`` (or a new one that only a caller can
    set)."""
    if _active:
        if request is None or request is _active[0]:
            yield _active[0]
            return
        _active.append(request)
        try:
            yield request
        finally:
            _active.remove(request)
        return
    request = StopRequest() if request is None else request
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, None):
        yield request
        return
    _active.append(request)  # before the handler: a Ctrl-C at once is a first one, not a second
    previous = signal.signal(signal.SIGINT, _handler)
    others = {sig: signal.signal(sig, _handler) for sig in OTHER_STOPS if signal.getsignal(sig) is _outside}
    try:
        yield request
    finally:
        signal.signal(signal.SIGINT, previous)  # before the request goes: a late Ctrl-C is the previous handler's
        for sig, handler in others.items():
            signal.signal(sig, handler)
        _active.clear()
        sys.stderr.flush()
