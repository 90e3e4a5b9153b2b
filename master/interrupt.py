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
    if not _active or _active[0].requested:
        try:
            os.write(2, b"\nmbej-cosim: interrupted again: stopping at once, nothing more is written\n")
            from . import tempdirs
            tempdirs.cleanup()  # os._exit runs no atexit handler
        finally:
            os._exit(EXIT_INTERRUPTED)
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
    try:
        yield request
    finally:
        signal.signal(signal.SIGINT, previous)  # before the request goes: a late Ctrl-C is the previous handler's
        _active.clear()
        sys.stderr.flush()
