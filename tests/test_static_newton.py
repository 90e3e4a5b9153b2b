"""The static reference's Newton solve (master.engines.static_reference.parked_state): a step that would throw
the iterate out of the contact's basin is shortened, and an equilibrium neither Newton nor the hybrid
fallback finds is an error, never a state returned as if it were one.

The case: the identified surface and joint of scenarios/calibrated.toml (CB1 5.9 mm proud, the supported
patch, no bridging) at a 30 mm gap.  Unshortened, the first Newton step lifted every tire off (a singular
Jacobian: the study's gap-study point failed with "Singular matrix"), and the hybrid method from there
returned a state with residual 0.9 (zero deflections) as the static reference.
"""
import numpy as np
import scipy.optimize
import pytest

import master.engines.static_reference as sr
from master.inputs.scenario import ScenarioInput, load_scenario_file


@pytest.fixture(scope="module")
def narrow():
    return ScenarioInput(load_scenario_file("scenarios/calibrated.toml"), {"gap_mm": 30}).build()


def test_the_parked_state_over_cb1_at_a_30_mm_gap_is_found(narrow):
    sc = narrow
    st = sr.parked_state(sc.vehicle, sc.surface, sc.run_params(), sc.joint, sc.surface.z_axes()[0], sc.monitor)
    # equilibrium to round-off: the static loads are carried (the front tires on the proud CB1), the beams
    # deflect under them (down: y < 0)
    assert st.residual < 1e-12
    assert st.F_tire.sum() == pytest.approx(st.F_static.sum(), rel=1e-9)
    assert st.y_monitor[0] < -1e-4


def test_an_equilibrium_not_found_is_an_error(narrow, monkeypatch):
    sc = narrow

    class Failed:  # what scipy's root returns when it stalls: its last iterate, not a root
        def __init__(self, x0):
            self.x, self.nfev = np.asarray(x0) + 7.0, 1

    monkeypatch.setattr(scipy.optimize, "root", lambda fun, x0, **kw: Failed(x0))  # imported where used
    with pytest.raises(ArithmeticError, match="no static equilibrium found"):
        sr.parked_state(sc.vehicle, sc.surface, sc.run_params(), sc.joint, sc.surface.z_axes()[0], sc.monitor,
                        max_iter=1)  # one Newton step cannot converge: the fallback must be asked
