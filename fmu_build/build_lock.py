"""One build at a time in an FMU folder: two commands (or two test workers) that find the same FMU
stale in one folder would both build it.  Each build would be whole (archives and stamps are
written to a temporary name and renamed), but the second does the first's work again: up to a
minute and a half for the native FMUs of every platform.  `build_lock` holds an advisory lock on
``<folder>/.build.lock`` while it builds, so the second waits, then finds the first's FMUs fresh.

POSIX ``flock``: released by the kernel when the process ends, however it ends, so a killed build
leaves no lock behind.  Where there is no ``fcntl`` (Windows) builds are not serialised: each is
still whole.
"""
from __future__ import annotations

import contextlib
import os
import threading
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None

LOCK_NAME = ".build.lock"


@contextlib.contextmanager
def build_lock(out_dir):
    """Hold the build lock of the FMU folder ``out_dir`` (created if missing) for the ``with`` block;
    re-entrant within one thread (a build that calls another build of the same folder)."""
    out_dir = Path(out_dir)
    key = str(out_dir.resolve())
    held = _held.__dict__.setdefault("keys", set())
    if fcntl is None or key in held:
        yield
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(out_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        held.add(key)
        try:
            yield
        finally:
            held.discard(key)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


_held = threading.local()  # the folders whose lock this thread holds
