"""One BLAS thread inside the FMUs' calls, whatever the host set (runtime: shipped in both FMUs).

The joint's products are small (a few hundred by 20): with BLAS threads each one wakes the
pool, and a step costs 5-8x more (and an eigen-solution of the build 10-20x more on a loaded
machine).  A host may have imported numpy without ``OPENBLAS_NUM_THREADS=1`` and may need its
threads itself, so the FMUs limit the BLAS libraries to one thread for the duration of each
of their calls and then restore what the host had: ``with single_blas_thread(): ...``.

Cost.  ``threadpoolctl.threadpool_limits`` as that context costs ~320 us per call here (it
looks up every loaded library each time; a joint step costs ~760 us), so the libraries are
looked up with ``threadpoolctl.ThreadpoolController`` (~0.3 ms) when an FMU is instantiated
(:func:`unavailable`: its modules have imported their BLAS by then, e.g. scipy's own OpenBLAS
beside numpy's) and their thread-count functions called directly: 2 calls (~1.5 us) when the
host already runs one thread, 6 calls (~4 us) when it runs more (get, set, restore for numpy's
and scipy's OpenBLAS).
``benchmarks/bench_threads.py`` measures it.

Shared across FMUs.  The thread count is process-wide, and a host may run several FMUs at
once in threads (libcosim steps its slaves in a thread pool, and numpy releases the GIL in
BLAS calls), so the save/restore must nest over all of them, not per FMU: the first call to
enter saves and limits, the last to leave restores.  Every FMU copy of this module shares one
small record for that (a module object ``_mbej_cosim_blas_guard_1`` in ``sys.modules``: data
only, a lock, a depth and the saved counts).

The OpenBLAS functions are called directly (``openblas_set_num_threads``), not through
threadpoolctl's ``set_num_threads``, which on OpenBLAS's pthreads layer silently does nothing
in any thread but the first that ever set a limit (a host's main thread, while libcosim calls
FMUs from its workers).

threadpoolctl ships inside each FMU (``threadpoolctl_<digest>``, `fmu_build.isolation`), so a
host needs only numpy and scipy; from the source tree (our master's own physics) it is the
environment's.  Without threadpoolctl the guard does nothing and says so (:func:`unavailable`).
"""
from __future__ import annotations

import sys
import threading
import types

_SHARED = "_mbej_cosim_blas_guard_1"


def _record():
    g = sys.modules.get(_SHARED)
    if g is None:
        g = types.ModuleType(_SHARED, "BLAS thread guard shared by the mbej-cosim FMUs (data only)")
        g.lock = threading.Lock()
        g.depth = 0          # calls inside the guard, all FMUs and threads [-]
        g.saved = ()         # (set function, count) to restore when the depth returns to 0
        g.libs = None        # [(get, set)] per BLAS library, found on first use
        g.unavailable = None
        g = sys.modules.setdefault(_SHARED, g)
    return g


def _functions(ctl):
    """(get, set) thread-count functions of one threadpoolctl library controller."""
    raw_get = getattr(ctl, "_get_symbol", None)
    if getattr(ctl, "internal_api", None) == "openblas" and raw_get is not None:
        layer = getattr(ctl, "threading_layer", None)
        names = (("omp_get_max_threads", "omp_set_num_threads") if layer == "openmp"
                 else ("openblas_get_num_threads", "openblas_set_num_threads"))
        get, set_ = raw_get(names[0]), raw_get(names[1])
        if get is not None and set_ is not None:
            return get, set_
    return ctl.get_num_threads, ctl.set_num_threads


def _find_libraries(g):
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError as e:
        g.unavailable = f"threadpoolctl is not importable ({e}): BLAS threads are not limited"
        return []
    ctls = ThreadpoolController().select(user_api="blas").lib_controllers
    return [_functions(c) for c in ctls]


_G = _record()


class single_blas_thread:
    """Context: the BLAS libraries run one thread inside it (nested and shared, see the module)."""

    __slots__ = ()

    def __enter__(self):
        g = _G
        with g.lock:
            if g.depth == 0:
                if g.libs is None:
                    g.libs = _find_libraries(g)
                saved = []
                for get, set_ in g.libs:
                    n = get()
                    if n is not None and n != 1:
                        set_(1)
                        saved.append((set_, n))
                g.saved = saved
            g.depth += 1
        return self

    def __exit__(self, *exc):
        g = _G
        with g.lock:
            g.depth -= 1
            if g.depth == 0:
                for set_, n in g.saved:
                    set_(n)
                g.saved = ()
        return False


def unavailable():
    """Why the guard cannot limit the threads (None if it can).  Looks the BLAS libraries up again:
    an FMU calls it when instantiated, after its modules imported theirs (a library loaded after
    the last look-up would run with the host's thread count)."""
    g = _G
    with g.lock:
        g.unavailable = None
        g.libs = _find_libraries(g)
    return g.unavailable
