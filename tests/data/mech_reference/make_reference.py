"""Write ``contact_sweep.npz``: contact forces of today's model (commit f524926, before the joint-surface
mechanisms of issue 9) over a sweep of wheel positions, heights, velocities and beam states.

``tests/test_mechanisms.py`` recomputes the same sweep with the defaults (bridging 0, no height
offsets, geometric patch length) and requires the same numbers.  Stored again on 2026-12-24 with
the same builder when the tread's asin became pmath's (issue 29; differences from f524926's values
at most 1e-14 of each quantity's largest, from 1-ulp differences of asin).  Run from the repository root:

    PYTHONPATH=$PWD python tests/data/mech_reference/make_reference.py
"""
from pathlib import Path

import numpy as np

from vehicle_fmu.model import Vehicle
from vehicle_fmu.params import RunParams, SurfaceParams, VehicleParams

SWITCHES = [(True, True), (False, True), (True, False), (False, False)]  # (belt, patch_variable)
N = 300  # samples per switch combination
DT = 1e-4  # [s]; with v = 1 m/s a step moves the vehicle 0.1 mm
Z_START = -0.7  # [m]


def sweep_inputs(seed=20240609):
    """The sweep's inputs: step counts n (position z_F = Z_START + n DT at v = 1 m/s), X, V (7,), beam y, v (4, 5)."""
    rng = np.random.default_rng(seed)
    W = SurfaceParams().W
    wb = VehicleParams().l1 + VehicleParams().l2
    front = rng.uniform(-0.7, W + 0.7, N // 2)          # front tires over the joint
    rear = rng.uniform(-0.7, W + 0.7, N - N // 2) + wb   # rear tires over the joint
    n = np.round((np.concatenate([front, rear]) - Z_START) / DT).astype(int)
    X = np.zeros((N, 7))
    X[:, 0] = rng.uniform(-2e-3, 2e-3, N)
    X[:, 1] = rng.uniform(-1e-3, 1e-3, N)
    X[:, 2] = rng.uniform(-1e-3, 1e-3, N)
    X[:, 3:] = rng.uniform(-8e-3, 4e-3, (N, 4))
    V = np.zeros((N, 7))
    V[:, 3:] = rng.uniform(-0.2, 0.2, (N, 4))
    y = rng.uniform(-2e-3, 0.5e-3, (N, 4, 5))
    v = rng.uniform(-0.05, 0.05, (N, 4, 5))
    return n, X, V, y, v


def contact_sweep(make_vehicle):
    """Contact results of the sweep for every switch combination.

    ``make_vehicle(belt, patch_variable, v, z_start, dt)`` builds the Vehicle; returns a dict of arrays
    F_tire (4, N, 4), F_beam (4, N, 4, 5), a_patch (4, N, 4), f_b (4, N, 4), acc_w (4, N, 4)."""
    n, X, V, y, v = sweep_inputs()
    out = {k: [] for k in ("F_tire", "F_beam", "a_patch", "f_b", "acc_w")}
    for belt, pv in SWITCHES:
        veh = make_vehicle(belt, pv, 1.0, Z_START, DT)
        rows = {k: [] for k in out}
        for k in range(N):
            veh.n_steps = int(n[k])
            veh.X = X[k].copy()
            veh.V = V[k].copy()
            veh.state.fb[:] = [t.f_b_static for t in veh.tires]  # the same warm start for every sample
            veh.set_beam(y[k], v[k])
            veh.evaluate()
            rows["F_tire"].append(veh.F_tire.copy())
            rows["F_beam"].append(veh.F_beam.copy())
            rows["a_patch"].append(veh.a_patch.copy())
            rows["f_b"].append(veh.f_b.copy())
            rows["acc_w"].append(veh.acc_w.copy())
        for key in out:
            out[key].append(np.array(rows[key]))
    return {key: np.array(val) for key, val in out.items()}


def _today(belt, pv, v, z_start, dt):
    return Vehicle(VehicleParams(), SurfaceParams(), RunParams(v=v, z_start=z_start, belt=belt,
                                                               patch_variable=pv, dt=dt))


if __name__ == "__main__":
    res = contact_sweep(_today)
    path = Path(__file__).with_name("contact_sweep.npz")
    np.savez_compressed(path, **res)
    loaded = res["F_beam"].sum(axis=-1) > 0
    print(f"wrote {path}: {res['F_tire'].shape[1]} samples x {len(SWITCHES)} switch sets; "
          f"{loaded.mean():.0%} of the tire evaluations load a centre beam")
