"""The vehicle FMUs carry the road (issue 28): parameters ``road_*`` (`vehicle_fmu.params.RoadParams`),
from which each FMU generates the profile itself: the native one in C (``cosim_common/c/road.c``), the
PythonFMU one with ``cosim_common/road.py``, the same bits.

* Both FMUs (and the FMI 3.0 one) have the parameters, after the variables of earlier builds, whose
  value references stay.
* A co-simulated crossing of a class B approach gives the same histories to the bit with the native
  and the PythonFMU vehicle (the two generators agree, and the models do), and its impact factors
  are those of the monolithic run on the same road to the default step's tolerance (0.005, the
  co-simulation's own criterion, tests/test_cosim.py), while the road moves them by more than that.
* A rough road the vehicle starts on is refused by either FMU with its message naming the
  parameter; a measured road (a file) is refused by the co-simulation before any FMU loads; a
  vehicle FMU without the parameters fails the crossing with a message, and a flat road sets none.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from master.coupling.contract import ROAD_PARAMETERS, missing_road_parameters, vehicle_parameters
from master.coupling.simulator import SimulatorError
from master.engines.cosim import CoSimulation, CosimOptions
from master.engines.monolithic import Monolithic
from master.evaluation.impact import impact_factors, peaks
from master.inputs.scenario import ScenarioError, build_scenario
from vehicle_fmu.interface import INTERFACE
from vehicle_fmu.params import RoadParams

ROUGH = {"road": {"profile": "B", "seed": 4, "length_before": 6.0, "length_after": 4.0}, "run": {"d_in": 6.0}}


@pytest.fixture(scope="module")
def rough():
    return build_scenario(ROUGH)


@pytest.fixture(scope="module")
def vehicles(native_fmus, fmus_built):
    return {"native": native_fmus["fmi2"], "native-fmi3": native_fmus["fmi3"], "pythonfmu": fmus_built["vehicle"]}


@pytest.fixture(scope="module")
def joint(native_joint):
    from master.run.fmus import JointForDesigns
    return JointForDesigns(str(native_joint["fmi2"]))


def _factors(s):
    return np.array(list(s["mu"].values()) + s["IM"]["front"] + s["IM"]["rear"])


def _crossing(sc, vehicle, joint):
    a = CoSimulation(CosimOptions(), {"vehicle": vehicle, "mbej": joint}).run(sc)
    b = CoSimulation(CosimOptions(), {"vehicle": vehicle, "mbej": joint}).run(sc.at_reference_speed())
    assert a.error is None and b.error is None, (a.error, b.error)
    return a, _impact(sc, a, b)


def _impact(sc, a, b):
    """μ and IM as a run reports them (a rough road's tire peaks within `Scenario.tire_window`)."""
    return impact_factors(peaks(a, sc.W, tire_window=sc.tire_window), peaks(b, sc.W, tire_window=sc.tire_window))


def test_the_vehicle_fmus_have_the_road_parameters_after_the_earlier_variables(vehicles):
    from fmpy import read_model_description
    names = [f.name for f in dataclasses.fields(RoadParams)]
    assert [r.name for r in INTERFACE.rows[-len(names):]] == names   # appended: earlier value references stay
    for key, path in vehicles.items():
        md = read_model_description(str(path))
        var = {v.name: v for v in md.modelVariables}
        for f in dataclasses.fields(RoadParams):
            v = var[f.name]
            assert v.causality == "parameter", (key, f.name)
            want = ("Integer", "Int32") if f.metadata.get("integer") else ("Real", "Float64")   # FMI 2.0, 3.0
            assert v.type in want, (key, f.name, v.type)
            assert float(v.start) == f.default, (key, f.name, v.start)


def test_a_rough_crossing_is_the_same_with_every_vehicle_fmu_and_the_monolithic_run_s(rough, vehicles, joint):
    runs = {key: _crossing(rough, path, joint) for key, path in vehicles.items()}
    h0, s0 = runs["native"]
    for key, (h, s) in runs.items():
        for name in ("F_tire", "y_w", "y_mon"):
            np.testing.assert_array_equal(getattr(h, name), getattr(h0, name), err_msg=f"{key}: {name}")
        assert s["mu"] == s0["mu"], key
    mono = Monolithic()
    s_mo = _impact(rough, mono.run(rough), mono.run(rough.at_reference_speed()))
    flat = dataclasses.replace(rough, road=build_scenario().road)
    _, s_flat = _crossing(flat, vehicles["native"], joint)
    d_cosim = np.abs(_factors(s0) - _factors(s_mo)).max()
    d_road = np.abs(_factors(s_mo) - _factors(s_flat)).max()
    print(f"\nclass B road: max |d mu, IM| co-simulated - monolithic {d_cosim:.2e}; rough - flat {d_road:.3f}")
    assert d_cosim < 0.005          # the default step's tolerance (tests/test_cosim.py)
    assert d_road > 10 * 0.005      # ... and the road is seen: it moves them by far more


@pytest.mark.parametrize("key", ["native", "pythonfmu"])
def test_either_vehicle_fmu_refuses_a_rough_road_it_starts_on(vehicles, key):
    from master.coupling.contract import expected_variables
    from master.coupling.fmus import open_simulator
    sim = open_simulator(vehicles[key], "vehicle", expected_variables("vehicle"))
    try:
        with pytest.raises(SimulatorError) as err:
            sim.instantiate({"road_class": 2, "road_seed": 1})   # z_start = -1 m, road_length_before 20 m
    finally:
        sim.free()
    text = str(err.value) + " ".join(sim.messages)
    assert "road_length_before = 20.0 is out of range" in text and "-z_start = 1.0 m" in text, text


def test_a_flat_road_sets_no_road_parameter_and_a_generated_one_all(rough):
    assert not set(ROAD_PARAMETERS) & set(vehicle_parameters(build_scenario()))
    p = vehicle_parameters(rough)
    assert {k: p[k] for k in ROAD_PARAMETERS} == dataclasses.asdict(RoadParams.of_spec(rough.road.spec))
    assert p["road_class"] == 2 and p["road_seed"] == 4 and p["z_start"] == -6.0
    assert missing_road_parameters(rough, set(p)) == []
    assert missing_road_parameters(rough, {"m_C"}) == list(ROAD_PARAMETERS)
    assert missing_road_parameters(build_scenario(), {"m_C"}) == []
    from master.ssp.common import component_parameters
    assert component_parameters(rough)["vehicle"]["road_seed"] == 4   # an exported SSP carries the road


def test_a_vehicle_fmu_without_road_parameters_fails_the_rough_crossing_with_a_message(rough, vehicles, joint,
                                                                                      monkeypatch):
    import master.engines.cosim as cosim
    monkeypatch.setattr(cosim, "missing_road_parameters", lambda sc, names: ["road_class", "road_seed"])
    h = CoSimulation(CosimOptions(), {"vehicle": vehicles["native"], "mbej": joint}).run(rough)
    assert h.error is not None and "no road parameters (road_class, road_seed)" in h.error, h.error


def test_a_measured_road_in_the_co_simulation_is_refused_before_any_fmu_loads(tmp_path):
    from cosim_common.road import generate
    from cosim_common.road_file import write_profile_csv
    path = tmp_path / "road.csv"
    write_profile_csv(path, generate(build_scenario(ROUGH).road.spec, build_scenario().W))
    sc = build_scenario({"road": {"file": str(path), "length_before": 6.0, "length_after": 4.0},
                         "run": {"d_in": 6.0}})
    with pytest.raises(ScenarioError) as err:
        CosimOptions().check(sc)
    assert "[road] file" in str(err.value) and "--monolithic" in str(err.value)


def test_a_road_the_fmus_cannot_take_is_refused_before_any_fmu_loads_naming_the_key():
    """The FMU's road_seed is an FMI Integer (< 2^31); [road] seed takes up to 2^63 (monolithic)."""
    sc = build_scenario({"road": {"profile": "B", "seed": 2 ** 40, "length_before": 6.0}, "run": {"d_in": 6.0}})
    with pytest.raises(ValueError) as err:
        CosimOptions().check(sc)
    assert str(err.value).startswith("parameter road.seed = 1099511627776 is out of range") and \
        "road_seed" in str(err.value), str(err.value)
