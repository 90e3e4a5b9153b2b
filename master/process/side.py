"""Processes beside the command's: the crossing's plots (`outputs.PlotWorker`), the reference run
(`job.ReferenceRun`), a study's workers (`study.executors.PoolExecutor`).

`pool` gives a process pool, spawned (no forked FMUs, threads or BLAS state), or forked where asked
and safe (`fork_safe`: Linux, this process on its main thread alone), whose workers ignore
SIGINT from their first instruction (a terminal's Ctrl-C reaches the whole process group: the
command decides what Ctrl-C does, and a worker stopped in its imports would print a traceback),
run BLAS on one thread (their products are small; threads would fight over the cores) and end
when their parent ends, however it ends (`die_with_parent`: SIGKILL too).  They inherit this
command's temporary root (`master.process.tempdirs`), the basis cache and its compiled kernels
(`kernel_choices`: a worker computing with another kernel than its parent gives other last
bits).  `start` is a one-worker pool with its first task; `stop` ends a pool without waiting for
it.  `ForkedCall` computes a function in a forked child of a worker while the worker does other
work (the plot worker's figures drawn on both cores).
"""
from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCH_THREAD = "mbej-parent-watch"
# read by a BLAS library when it loads: scipy's OpenBLAS loads with scipy.linalg, which the master's
# modules import only where they use it, after threadpoolctl's limit has been set on those loaded then
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def one_blas_thread():
    """BLAS on one thread for the block: the libraries loaded now (``threadpool_limits``) and
    those loaded meanwhile (`BLAS_THREAD_VARIABLES` set to 1, put back afterwards).  With the
    limit alone, scipy's OpenBLAS, loaded later, ran on every core: a study's two workers and the
    command each ran 2 BLAS threads, and a 1070-DOF Cholesky factorisation took 100 ms instead of
    20 (``study all --monolithic``: 15-17 s of CPU on 2 workers, 11 s with one thread)."""
    from threadpoolctl import threadpool_limits

    before = {v: os.environ.get(v) for v in BLAS_THREAD_VARIABLES}
    os.environ.update({v: "1" for v in BLAS_THREAD_VARIABLES})
    try:
        with threadpool_limits(limits=1):
            yield
    finally:
        for v, value in before.items():
            if value is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = value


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

    threading.Thread(target=watch, name=WATCH_THREAD, daemon=True).start()


# the physics' compiled kernels, and the monolithic engine's C time loop (a worker without it would run
# the Python loop: the same results, but another info["time_loop"] and time)
KERNEL_MODULES = ("vehicle_fmu.kernel", "mbej_fmu.kernel", "master.engines.pair_loop")


def kernel_choices():
    """What this process's compiled kernels are, for a worker to compute the same to the bit: per
    kernel module imported here, (module, the library it loaded or None, the implementation
    asked for).  A library loaded from elsewhere (``kernel.load``: the tests' build for a source
    tree, which has none beside its sources) and the module switch (``set_default``) are this
    process's only; a spawned worker would search for itself and could fall back to numpy."""
    import importlib

    out = []
    for name in KERNEL_MODULES:
        if name not in sys.modules:
            continue
        mod = importlib.import_module(name)
        try:
            st, want = mod.status(), mod.requested()
        except (ValueError, OSError):  # a bad environment variable: the worker says so itself
            continue
        out.append((name, st["path"] if st["available"] else None, want))
    return tuple(out)


def _use_kernels(choices):
    import importlib

    for name, path, want in choices:
        mod = importlib.import_module(name)
        if path is not None:
            try:
                mod.load(path)
            except (OSError, RuntimeError, AttributeError, ValueError):
                pass  # gone or changed since: the worker's own search decides
        mod.set_default(want)


def worker_init(parent_pid=None, then=None, args=(), kernels=(), forked=False):
    """A worker process: SIGINT ignored, its parent's life, one BLAS thread, its parent's compiled
    kernels (`kernel_choices`), then ``then(*args)``.  ``forked``: the stop signals' handlers
    the command installed (`interrupt.install`: SIGTERM raising KeyboardInterrupt) put back to the
    default, as a spawned worker has them (the pool's terminate must end the worker), and the
    command's ``--out`` lock let go (`study.lock`: an flock is shared with a forked child)."""
    import signal

    from threadpoolctl import threadpool_limits

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if forked:
        from master.process.interrupt import OTHER_STOPS
        for sig in OTHER_STOPS:
            signal.signal(sig, signal.SIG_DFL)
        held = getattr(sys.modules.get("master.study.lock"), "_HELD", {})
        for fd, _ in held.values():  # the command's --out lock is the command's: a worker would hold it on
            try:
                os.close(fd)
            except OSError:
                pass
        held.clear()
    if parent_pid is not None:
        die_with_parent(parent_pid)
    os.environ.update({v: "1" for v in BLAS_THREAD_VARIABLES})  # and the libraries it loads later (one_blas_thread)
    threadpool_limits(limits=1)
    _use_kernels(kernels)
    if then is not None:
        then(*args)


def cores():
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def runnable():
    """Threads runnable now on this machine, this one's included (Linux: the fourth field of
    /proc/loadavg, the least of five samples 2 ms apart: a process that only passes through is not
    counted); None where it cannot be read."""
    counts = []
    try:
        for k in range(5):
            if k:
                time.sleep(0.002)
            with open("/proc/loadavg") as fh:
                counts.append(int(fh.read().split()[3].split("/")[0]))
    except (OSError, ValueError, IndexError):
        return None
    return min(counts)


def spare_core():
    """Whether a second process would find a CPU of its own: at least two CPUs, and no more threads
    runnable now than leave one idle (`runnable`; elsewhere the last minute's load average).  On a
    machine busy with other work a second process only takes turns with this one and costs its
    start-up (measured on 2 cores under a load of 2: a run 3.9 s in one process, 5.7 s in three).
    Not the load average where the instant count is known: it still counts, for a minute, the
    command run just before (runs one after another then went serial: 4.93 s, against 3.32 s
    deciding on the instant count; medians of 5 interleaved runs on a quiet machine)."""
    n = cores()
    if n < 2:
        return False
    now = runnable()
    if now is not None:
        return now <= n - 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return True
    return load <= n - 1


def fork_safe():
    """Whether a worker may be forked from this process rather than spawned: on Linux (macOS's
    system libraries are not fork-safe, Windows has no fork) and with this thread the process's only
    Python thread but a worker's parent watch (`die_with_parent`: it only sleeps; a thread holding
    a lock at the fork would leave the child's copy locked; BLAS's own threads are OpenBLAS's,
    which re-makes them after a fork).  A forked worker starts with this process's modules imported
    (a plot worker ready 0.4 s sooner: no interpreter, numpy or master modules to load)."""
    if not (sys.platform.startswith("linux") and hasattr(os, "fork")):
        return False
    here = threading.current_thread()
    return all(t is here or t.name == WATCH_THREAD for t in threading.enumerate())


class ForkedCall:
    """``fn(*args)`` computed in a forked child of this process while the caller goes on; `result`
    returns it.  The child lives as long as this process (`die_with_parent`), ignores SIGINT as a
    worker does, and hands its result back pickled through a pipe.  Where no child can be forked
    (`fork_safe`), or the child fails in any way (an exception, a signal, a result that does not
    pickle), `result` computes ``fn(*args)`` here: the same answer, or the same failure, as a call
    in this process.  For a pure function of its arguments whose side effects are files (the plot
    worker's figures)."""

    def __init__(self, fn, *args):
        import signal

        self._call, self._pid, self._fd = (fn, args), None, None
        if not fork_safe():
            return
        sys.stdout.flush()
        sys.stderr.flush()
        parent = os.getpid()
        try:
            r, w = os.pipe()
        except OSError:
            return
        try:
            pid = os.fork()
        except OSError:
            os.close(r)
            os.close(w)
            return
        if pid == 0:  # the child: its result or nothing, then out without the parent's exit handlers
            status = 1
            try:
                os.close(r)
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                die_with_parent(parent)
                import pickle
                data = pickle.dumps(fn(*args))
                with os.fdopen(w, "wb") as out:
                    out.write(data)
                status = 0
            finally:
                os._exit(status)
        os.close(w)
        self._pid, self._fd = pid, r

    def result(self):
        """``fn(*args)``: the child's, or computed here if it had none."""
        if self._pid is not None:
            import pickle

            with os.fdopen(self._fd, "rb") as pipe:
                data = pipe.read()
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
            if status == 0:
                try:
                    return pickle.loads(data)
                except Exception:  # noqa: BLE001 - a result that does not unpickle: computed here
                    pass
        fn, args = self._call
        return fn(*args)


def pool(workers, then=None, args=(), fork=False):
    """A pool of ``workers`` spawned processes (`worker_init`, then ``then(*args)``), all started
    now with SIGINT ignored meanwhile, so that it is ignored in each worker from its first
    instruction on (an ignored signal survives exec; the pool spawns its workers lazily, at the
    submits, where the caller's handler would not be).  ``fork``: forked instead where `fork_safe`
    (for a worker started before any FMU is loaded: it inherits this process's memory).  Raises
    what starting a process raises."""
    import multiprocessing
    import signal
    from concurrent.futures import ProcessPoolExecutor

    from master.process import tempdirs

    tempdirs.root()  # made before the workers start, so that they inherit it
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    executor = None
    forked = fork and fork_safe()
    try:
        executor = ProcessPoolExecutor(max_workers=workers,
                                       mp_context=multiprocessing.get_context("fork" if forked else "spawn"),
                                       initializer=worker_init,
                                       initargs=(os.getpid(), then, args, () if forked else kernel_choices(), forked))
        for _ in range(workers):  # each submit spawns a worker while none is idle yet
            executor.submit(int)
        return executor
    except BaseException:
        if executor is not None:
            executor.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def start(then=None, args=(), first=None, first_args=(), fork=False):
    """A one-worker `pool` whose worker is initialised with ``then(*args)``, and ``first(*first_args)``
    submitted to it at once (its future is returned with the pool; ``first`` None: nothing more,
    the worker's start-up then overlaps the caller's work; ``fork`` as `pool`'s).  Returns (pool,
    future), or (None, None) where no process can be started."""
    try:
        executor = pool(1, then, args, fork)
    except (OSError, RuntimeError, ImportError):
        return None, None
    try:
        return executor, executor.submit(first, *first_args) if first is not None else None
    except RuntimeError:  # the worker died at once
        executor.shutdown(wait=False, cancel_futures=True)
        return None, None


def stop(pool, terminate=False, wait_s=5.0):
    """Shut ``pool`` down without waiting for a task; with ``terminate`` its workers are ended too
    (their running task is not wanted).  Then its manager thread is given up to ``wait_s`` to end:
    a command that exits while it still closes its wake-up pipe had concurrent.futures' exit hook
    write into the pipe as it closed ("Exception ignored ... OSError: [Errno 9] Bad file
    descriptor" on stderr after a Ctrl-C in the reference run; CPython 3.11)."""
    if pool is None:
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    if terminate:
        for p in processes:
            if p.is_alive():
                p.terminate()
        for p in processes:
            p.join(timeout=5)
    if manager is not None and manager is not threading.current_thread():
        manager.join(timeout=wait_s)
