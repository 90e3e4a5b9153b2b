"""A second process beside the command's, for a part of its work that does not need the first:
the crossing's plots (`outputs.PlotWorker`) and the reference run (`job.ReferenceRun`).

`start` gives a one-worker process pool, spawned (no forked FMUs, threads or BLAS state), whose
worker ignores SIGINT from its first instruction (a terminal's Ctrl-C reaches the whole process
group: the command decides what Ctrl-C does, and a worker stopped in its imports would print a
traceback), runs BLAS on one thread (its products are small; threads would fight over the two
cores with this process) and ends when its parent ends, however it ends (`die_with_parent`:
SIGKILL too).  It inherits this command's temporary root (`master.tempdirs`) and the basis cache.
"""
from __future__ import annotations

import os
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid):
    """End this process when ``parent_pid`` ends, however it ends (SIGKILL too): the kernel's
    parent-death signal on Linux (prctl through ctypes), and everywhere a daemon thread that
    polls the parent pid every 0.5 s (a process whose parent died is re-parented)."""
    import ctypes
    import signal

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="mbej-parent-watch", daemon=True).start()


def worker_init(parent_pid=None, then=None, args=()):
    """A worker process: SIGINT ignored, its parent's life, one BLAS thread, then ``then(*args)``."""
    import signal

    from threadpoolctl import threadpool_limits

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        die_with_parent(parent_pid)
    threadpool_limits(limits=1)
    if then is not None:
        then(*args)


def cores():
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def start(then=None, args=(), first=None, first_args=()):
    """A one-worker pool started now, its worker initialised with ``then(*args)`` after
    `worker_init`, and ``first(*first_args)`` submitted at once (its future is returned with the
    pool; ``first`` None: a no-op, so that the worker starts now and its start-up overlaps the
    caller's work).  Returns (pool, future), or (None, None) where no process can be started."""
    import multiprocessing
    import signal
    from concurrent.futures import ProcessPoolExecutor

    from . import tempdirs

    tempdirs.root()  # made before the worker starts, so that it inherits it
    main = threading.current_thread() is threading.main_thread()
    # the worker is spawned by the first submit; SIGINT ignored meanwhile, so that it is ignored in the
    # worker from its first instruction on (an ignored signal survives exec)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=worker_init, initargs=(os.getpid(), then, args))
        future = pool.submit(first, *first_args) if first is not None else pool.submit(int)
        return pool, future
    except (OSError, RuntimeError, ImportError):
        return None, None
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def stop(pool, terminate=False):
    """Shut ``pool`` down without waiting for it; with ``terminate`` its worker is ended too (its
    running task is not wanted)."""
    if pool is None:
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    if terminate:
        for p in processes:
            if p.is_alive():
                p.terminate()
        for p in processes:
            p.join(timeout=5)
