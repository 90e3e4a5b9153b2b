"""The reference workload every benchmark measures beside its own figures (docs/performance.md): 200
products of 300 x 300 matrices on one thread [s].  These machines drift 2x between moments; a figure
is read against the reference measured in the same run."""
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
