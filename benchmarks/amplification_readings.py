"""Three readings of "the static deflection of a CB under its peak force" on the basic crossing and on
a slow one (docs/calibration.md, "Per-beam amplification"): the amplification y_max / y_st with y_st

* the CB's own peak force alone, placed where it acted (G_mon restricted to that CB's columns);
* every contact force at the instant of that CB's peak force;
* the peak over the event of the static deflection under the contact forces as they acted (the
  definition of master.evaluation.impact.beam_loads).

A crossing at 10 km/h is nearly quasi-static (its tire excitation aside), so a reading that measures
the beam's response should give ~1 there.

    python benchmarks/amplification_readings.py          (from the repository root; monolithic, ~3 s)
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from master.evaluation.impact import EVENTS, event_masks  # noqa: E402
from master.engines.monolithic import Monolithic  # noqa: E402
from master.inputs.scenario import build_scenario  # noqa: E402
from master.engines.static_reference import flexibility  # noqa: E402


def readings(speed_kmh):
    sc = build_scenario({}, speed_kmh=speed_kmh)
    h = Monolithic().run(sc)
    G = flexibility(sc.joint, sc.x_wheels, sc.monitor).G_mon
    masks = event_masks(h.z_front, h.z_rear, sc.W)
    for ev in EVENTS:
        rows = np.flatnonzero(masks[ev])
        F, y = h.F_beam[rows], -h.y_mon[rows]
        P = F.sum(axis=1)                              # the axle's force on each CB
        y_qs = F.reshape(len(rows), -1) @ G.T          # static deflection under the forces at each instant
        y_max = y.max(axis=0)
        own, at_peak = np.zeros(5), np.zeros(5)
        for i in range(5):
            k = int(np.argmax(P[:, i]))
            own[i] = sum(G[i, w * 5 + i] * F[k, w, i] for w in range(4))
            at_peak[i] = y_qs[k, i]
        print(f"{speed_kmh:5.0f} km/h {ev:<5}  own force {np.array2string(y_max / own, precision=3)}   "
              f"forces at its peak {np.array2string(y_max / at_peak, precision=3)}   "
              f"quasi-static peak {np.array2string(y_max / y_qs.max(axis=0), precision=3)}")


if __name__ == "__main__":
    for v in (10.0, 60.0):
        readings(v)
