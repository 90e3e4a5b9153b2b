"""Bad input is refused with a message naming the parameter and its range, before any FMU is
built or loaded and before anything is computed."""
import pytest

from master.cli import main
from master.inputs.scenario import build_scenario, position_to_wheel_x


@pytest.mark.parametrize("toml,args,name", [
    ("[vehicle]\nm_Cx = 1.0\n", [], "m_Cx"),                       # unknown key
    ("[bogus]\nx = 1\n", [], "bogus"),                             # unknown table
    ("[run]\nspeed = 60\n", [], "speed"),                          # unknown run key (it is speed_kmh)
    ("[vehicle]\nm_C = -15600.0\n", [], "m_C"),                    # negative mass
    ("[vehicle]\nm_w2 = 0.0\n", [], "m_w2"),                       # zero mass
    ("[vehicle]\nk_s1 = 0.0\n", [], "k_s1"),                       # zero stiffness
    ("[joint]\nk2 = -1.0e8\n", [], "k2"),                          # negative stiffness
    ("", ["--speed", "0"], "speed"),                               # zero speed
    ("", ["--speed", "-10"], "speed"),
    ("", ["--gap", "0"], "gap"),                                   # zero gap width
    ("", ["--k1", "-60"], "k1"),
    ("", ["--wheel-x", "10.5"], "wheel_x"),                        # right wheels off the beams
    ("", ["--wheel-x", "-0.2"], "wheel_x"),
    ("", ["--position", "9"], "position"),
    ("[run]\nd_out = 0.2\n", [], "d_out"),                         # too short to cross the joint
    ("[run]\nd_in = 0.1\n", [], "d_in"),                           # starts on the joint
    ("", ["--dt", "0.01"], "dt"),
    ("", ["--dt", "5e-5", "--step", "3e-5"], "step"),              # not a multiple of a given dt
    ("", ["--dz", "0"], "dz"),                                     # no road resolution
    ("", ["--algorithm", "iterative", "--max-iter", "0"], "max_iter"),
])
def test_bad_input_is_named_before_anything_runs(tmp_path, capsys, toml, args, name):
    scenario = tmp_path / "s.toml"
    scenario.write_text(toml)
    fmu_dir = tmp_path / "fmus"
    rc = main(["run", "--scenario", str(scenario), "--fmu-dir", str(fmu_dir), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert name in err and "error" in err
    assert not fmu_dir.exists()  # nothing was built, so no FMU was loaded


def test_range_is_stated_in_the_message():
    with pytest.raises(ValueError, match=r"wheel_x must be in \[0\.07, 10\.07\] m"):
        build_scenario(wheel_x=11.0)
    with pytest.raises(ValueError, match=r"d_out >= r0 = 0\.5425 m"):
        build_scenario(d_out=0.1)


def test_scenario_file_and_options_combine_options_winning(tmp_path):
    sc = build_scenario({"run": {"speed_kmh": 30.0, "wheel_x": 5.0}, "joint": {"B": 0.04}}, speed_kmh=80.0)
    assert sc.speed_kmh == 80.0 and sc.wheel_x == 5.0 and sc.joint.B == 0.04
    assert build_scenario(gap_mm=70.0, k1_kN_per_mm=20.0).joint.k1 == 2.0e7
    assert build_scenario(position=2).wheel_x == pytest.approx(position_to_wheel_x(2, sc.joint)) == pytest.approx(1.2)


def test_cli_wheel_path_overrides_the_files_position_and_back():
    assert build_scenario({"run": {"position": 1}}, wheel_x=5.0).wheel_x == 5.0
    assert build_scenario({"run": {"wheel_x": 5.0}}, position=1).wheel_x == pytest.approx(0.6)
    assert build_scenario({"run": {"position": 3}}).wheel_x == pytest.approx(1.8)


def test_the_errors_cross_a_process_boundary():
    """A pool worker's exception is pickled back to the study or fit: one that cannot be rebuilt
    from its pickle breaks the whole pool ("a child process terminated abruptly")."""
    import pickle

    from cosim_common.parameters import ParameterError
    from master.inputs.scenario import ScenarioError
    from master.coupling.simulator import FMUError

    for exc in (ParameterError("a_s", 0.22, "< 0.2", "parameter"), ScenarioError("unknown table [x]"),
                FMUError("vehicle", "fmi2DoStep", "error", ["[error] it failed"])):
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is type(exc) and str(back) == str(exc)


def test_a_tire_that_cannot_be_calibrated_is_refused_with_the_scenario():
    with pytest.raises(ValueError, match=r"a_s = 0\.22 .*lower a_s or K_T"):
        build_scenario(vehicle={"a_s": 0.22})
    assert build_scenario(vehicle={"a_s": 0.22}, belt="off").vehicle.a_s == 0.22  # no belt: no constraint
