"""The reference workload every benchmark measures beside its own figures (docs/performance.md): 200
products of 300 x 300 matrices on one thread [s].  These machines drift 2x between moments; a figure
is read against the reference measured in the same run.  `ceiling`: the speed-up two processes get
from this machine's two CPUs with it, the bound of any 2-worker speed-up of the same moment."""
from __future__ import annotations

import time


def workload():
    """Seconds for 200 products of a 300 x 300 matrix, BLAS on one thread."""
    import numpy as np
    from threadpoolctl import threadpool_limits
    a = np.random.default_rng(0).random((300, 300))
    with threadpool_limits(1):
        t = time.perf_counter()
        for _ in range(200):
            a @ a
        return time.perf_counter() - t


def _twice(_):
    return workload() + workload()


def ceiling():
    """The speed-up this machine gives two processes that share nothing, now: the reference workload
    4 times in this process against 2 times in each of two processes of a pool (forked on Linux,
    spawned elsewhere; started and warmed first) given theirs together.  2.0 is a perfect machine."""
    import multiprocessing as mp
    import sys

    t0 = time.perf_counter()
    _twice(0), _twice(0)
    one = time.perf_counter() - t0
    with mp.get_context("fork" if sys.platform == "linux" else "spawn").Pool(2) as pool:
        pool.map(_twice, [0, 0])  # the workers started and warm
        t0 = time.perf_counter()
        pool.map(_twice, [0, 1], chunksize=1)
        two = time.perf_counter() - t0
    return one / two
