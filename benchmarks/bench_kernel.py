"""Vehicle physics per internal step: the compiled kernel against the Python reference (issue 12).

    PYTHONPATH=. python benchmarks/bench_kernel.py [--repeats 7] [--steps 1500]

Both implementations run the same work in one process, alternating, each repeated ``--repeats``
times; the script prints the median per internal step [us] and the ratio.  Three placements of
the axles (4 tires in contact everywhere): the front axle crossing the joint (its two tires on
the gaps and beams, where the contact is costliest: ``--steps`` steps of 5e-5 s at 60 km/h cover
1.25 m from z_F = -0.55 m), the rear axle crossing it, and both axles on the approach deck.
The beams move (y = -1 mm + 0.5 mm sin, v = 0.03 m/s cos) so every segment is elastic and
moving.  Two calling patterns:

* ``monolithic``: what master/engines/monolithic.py does per internal step: ``set_beam``, ``evaluate``,
  read F_beam, F_tire, acc_w, a_patch, ``advance(1)`` (Python overhead of five calls included);
* ``fmu``: what the FMU does per communication step of 2 internal steps: ``set_beam``,
  ``advance(2)`` (the internal steps loop inside the kernel).

Switch sets: the defaults, and bridging 0.5 with the supported patch length (the costliest
contact: virtual surfaces and their line-circle intervals).  The machine's load average is
printed first and last: figures measured with other jobs running are upper bounds.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from vehicle_fmu import kernel  # noqa: E402
from vehicle_fmu.model import Vehicle  # noqa: E402
from vehicle_fmu.params import N_CB, RunParams, SurfaceParams, VehicleParams  # noqa: E402

VP = VehicleParams()
SP = SurfaceParams()
PLACES = {"front axle over the joint": -0.55, "rear axle over the joint": -0.55 + VP.l1 + VP.l2,
          "both axles on the deck": -3.0}
SWITCHES = {"defaults": {}, "bridging 0.5 + supported patch": {"bridging": 0.5, "patch_supported": True}}


def _beam(n):
    k = np.arange(4 * N_CB).reshape(4, N_CB)
    t = np.arange(n)[:, None, None] * 5e-5
    return -1e-3 + 5e-4 * np.sin(60 * t + k), 0.03 * np.cos(60 * t + k)


def run_once(impl, z_start, switches, steps, pattern):
    """Seconds per internal step of one run."""
    veh = Vehicle(VP, SP, RunParams(z_start=z_start, **switches), impl=impl)
    ys, vs = _beam(steps)
    t0 = time.perf_counter()
    if pattern == "monolithic":
        for k in range(steps):
            veh.set_beam(ys[k], vs[k])
            veh.evaluate()
            veh.F_beam, veh.F_tire, veh.acc_w, veh.a_patch  # noqa: B018 (the engine reads them)
            veh.advance(1)
    else:
        for k in range(0, steps, 2):
            veh.set_beam(ys[k], vs[k])
            veh.advance(2)
    return (time.perf_counter() - t0) / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=1500)
    args = ap.parse_args(argv)
    st = kernel.status()
    if not st["available"]:
        sys.exit(f"no compiled kernel: {st['reason']}")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores); "
          f"kernel {st['path']}")
    print(f"median of {args.repeats} repeats of {args.steps} internal steps, us per internal step (4 tires)")
    print(f"{'switches':32s} {'placement':28s} {'pattern':11s} {'python':>9s} {'kernel':>9s} {'ratio':>7s}")
    for sname, sw in SWITCHES.items():
        for pname, z in PLACES.items():
            for pattern in ("monolithic", "fmu"):
                times = {"python": [], "c": []}
                for _ in range(args.repeats):
                    for impl in times:  # alternate: the same load for both
                        times[impl].append(run_once(impl, z, sw, args.steps, pattern))
                py, c = (statistics.median(times[k]) * 1e6 for k in ("python", "c"))
                print(f"{sname:32s} {pname:28s} {pattern:11s} {py:9.2f} {c:9.2f} {py / c:7.1f}", flush=True)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
