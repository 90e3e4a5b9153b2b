"""Parametric studies: a study gives the numbers of separate runs, resumes without recomputing
finished crossings, records invalid points as failed rows, and gives the same table on a Dask
cluster as in the process pool.

Every crossing here is short (d_out = 0.6 m, the least the scenario allows, dt = step = 5e-4 s)
and the reference runs at 20 km/h: what is tested is the bookkeeping, which does not depend on
the length or the resolution of a run."""
import contextlib
import csv
import io
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from master.cli import main

SHORT = """[run]
d_out = 0.6
ref_speed_kmh = 20.0
"""
FAST = ["--dt", "5e-4", "--step", "5e-4"]
SPEEDS = ["30", "60", "90"]
TIMES = ("wall_time_s", "reference_wall_time_s")


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "short.toml"
    path.write_text(SHORT)
    return str(path)


def _study(capsys, *argv):
    rc = main(["study", *argv, "--json", "--no-progress"])
    out = capsys.readouterr().out
    return rc, json.loads(out)


def _table(path):
    """The CSV table without the wall-time columns (the only ones that differ between runs);
    numbers rounded to 9 significant digits: worker processes may run numpy's BLAS with other
    thread counts (other summation order), which moves results by ~1e-14 relative."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))

    def cell(v):
        try:
            return float(f"{float(v):.9g}")
        except ValueError:
            return v

    return [{k: cell(v) for k, v in r.items() if k not in TIMES} for r in rows]


@pytest.fixture(scope="module")
def pool_study(scenario_file, tmp_path_factory):
    """The co-simulated speed study in a pool of 2 workers (capsys is per test: stdout redirected)."""
    out = tmp_path_factory.mktemp("pool")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["study", "speed", "--values", *SPEEDS, "--scenario", scenario_file, *FAST, "--workers", "2",
                   "--out", str(out), "--json", "--no-progress"])
    return rc, json.loads(buf.getvalue()), out


def test_a_study_gives_the_impact_factors_of_separate_runs(pool_study, scenario_file, capsys):
    rc, res, out = pool_study
    assert rc == 0
    pts = res["points"]
    assert [p["params"] for p in pts] == [{"speed": int(v)} for v in SPEEDS]
    assert all(p["study"] == "speed" and p["status"] == "ok" for p in pts)
    # three points that differ only in speed share one reference run: 4 crossings, not 6
    assert res["runs"] == {"computed": 4, "reused": 0, "unreadable_lines": 0}
    for p, v in zip(pts, SPEEDS):
        assert main(["run", "--speed", v, "--scenario", scenario_file, *FAST, "--json"]) == 0
        single = json.loads(capsys.readouterr().out)
        # the same computation in another process; that process may run numpy's BLAS with another
        # thread count (other summation order, ~1e-16), which the dynamics amplify to ~1e-14:
        # 1e-9 relative leaves five orders of margin and still catches any real difference
        assert p["mu"] == pytest.approx(single["mu"], rel=1e-9, abs=1e-12)
        for ev in ("front", "rear"):
            assert p["IM"][ev] == pytest.approx(single["IM"][ev], rel=1e-9, abs=1e-12)
        for key in ("static_tire_force", "peak_tire_force"):
            assert p[key] == pytest.approx(single[key], rel=1e-9), key
        for key in ("static_beam_deflection", "peak_beam_deflection"):
            for ev in ("front", "rear"):
                assert p[key][ev] == pytest.approx(single[key][ev], rel=1e-9), key
        for key in ("stop_time", "steps", "algorithm", "communication_step", "extrapolation", "iterations",
                    "mode"):
            assert p[key] == single[key], key
    with open(out / "study.csv") as fh:
        assert len(fh.read().splitlines()) == 1 + len(SPEEDS)
    assert (out / "study_speed.png").stat().st_size > 10_000
    assert len((out / "points.jsonl").read_text().splitlines()) == len(SPEEDS)


def test_a_study_on_a_local_dask_cluster_gives_the_table_of_the_process_pool(pool_study, scenario_file, tmp_path,
                                                                              capsys):
    from distributed import LocalCluster

    _, _, pool_out = pool_study
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        rc, res = _study(capsys, "speed", "--values", *SPEEDS, "--scenario", scenario_file, *FAST,
                         "--scheduler", cluster.scheduler_address, "--out", str(tmp_path), "--no-plots")
    assert rc == 0
    assert res["runs"]["computed"] == 4
    assert _table(tmp_path / "study.csv") == _table(pool_out / "study.csv")


def test_an_interrupted_study_resumes_to_the_same_table_and_recomputes_no_finished_crossing(
        scenario_file, tmp_path, capsys):
    # a 2 x 2 grid: 4 points and 2 references (one per gap); monolithic, the bookkeeping is the same
    grid = ["--param", "speed", "--values", "30", "60", "--param", "gap", "--values", "40", "80",
            "--scenario", scenario_file, "--dt", "5e-4", "--monolithic", "--workers", "2", "--no-plots"]
    full = tmp_path / "full"
    rc, res = _study(capsys, *grid, "--out", str(full))
    assert rc == 0 and res["runs"] == {"computed": 6, "reused": 0, "unreadable_lines": 0}
    assert [p["params"] for p in res["points"]] == [{"speed": s, "gap": g} for s in (30, 60) for g in (40, 80)]
    assert {p["study"] for p in res["points"]} == {"speed*gap"}

    # killed after 3 crossings and 1 point, in the middle of writing the 4th crossing's line
    cut = tmp_path / "cut"
    cut.mkdir()
    runs = (full / "runs.jsonl").read_text().splitlines(keepends=True)
    points = (full / "points.jsonl").read_text().splitlines(keepends=True)
    (cut / "runs.jsonl").write_text("".join(runs[:3]) + runs[3][:40])
    (cut / "points.jsonl").write_text(points[0])
    rc, res2 = _study(capsys, *grid, "--out", str(cut), "--resume")
    assert rc == 0
    assert res2["runs"] == {"computed": 3, "reused": 3, "unreadable_lines": 1}  # the cut line, computed again
    assert _table(cut / "study.csv") == _table(full / "study.csv")
    assert [p["mu"] for p in res2["points"]] == [p["mu"] for p in res["points"]]

    # resuming a finished study computes nothing; a larger study reuses every stored crossing
    rc, res3 = _study(capsys, *grid, "--out", str(cut), "--resume")
    assert res3["runs"] == {"computed": 0, "reused": 6, "unreadable_lines": 1}  # (it stays in the file)
    rc, res4 = _study(capsys, *grid[:5], "90", *grid[5:], "--out", str(cut), "--resume")
    assert res4["runs"] == {"computed": 2, "reused": 6, "unreadable_lines": 1}
    assert len(res4["points"]) == 6


def test_a_study_stopped_by_ctrl_c_resumes_and_computes_only_what_had_not_finished(scenario_file, tmp_path,
                                                                                 capsys):
    speeds = [str(v) for v in range(30, 130, 10)]  # 10 points and their one reference: 11 crossings
    argv = ["study", "speed", "--values", *speeds, "--scenario", scenario_file, "--dt", "5e-4", "--monolithic",
            "--workers", "1", "--out", str(tmp_path), "--no-plots", "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "master.cli", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    points = tmp_path / "points.jsonl"
    deadline = time.monotonic() + 600
    while not (points.is_file() and points.read_text().count("\n") >= 1) and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=900)
    assert proc.returncode == 130, err
    assert "--resume" in err
    stored = len((tmp_path / "runs.jsonl").read_text().splitlines())
    assert 2 <= stored < 11
    rc, res = _study(capsys, *argv[1:], "--resume")
    assert rc == 0
    assert res["runs"] == {"computed": 11 - stored, "reused": stored, "unreadable_lines": 0}  # whole lines stored
    assert [p["params"]["speed"] for p in res["points"]] == [int(v) for v in speeds]
    assert all(p["status"] == "ok" for p in res["points"])


def test_an_invalid_point_is_a_failed_row_with_its_message_and_the_others_complete(scenario_file, tmp_path, capsys):
    rc, res = _study(capsys, "gap", "--values", "40", "-5", "80", "--scenario", scenario_file, "--dt", "5e-4",
                     "--monolithic", "--workers", "0", "--out", str(tmp_path), "--no-plots")
    assert rc == 1
    ok, bad, ok2 = res["points"]
    assert ok["status"] == "ok" and ok2["status"] == "ok"
    assert bad["params"] == {"gap": -5}
    assert "gap" in bad["status"] and "out of range" in bad["status"]
    rows = _table(tmp_path / "study.csv")
    assert rows[1]["status"] == bad["status"] and rows[1]["mu_FL"] == ""
    assert rows[2]["mu_FL"] == pytest.approx(ok2["mu"]["FL"], rel=1e-8)  # _table keeps 9 digits


@pytest.mark.parametrize("argv, word", [
    (["--param", "bogus", "--values", "1"], "bogus"),
    (["--param", "speed"], "--values"),
    (["all", "--values", "1"], "single study"),
    (["speed", "--speed", "-1"], "speed"),
    (["speed", "--resume"], "--out"),
])
def test_bad_study_options_exit_2_before_anything_runs(argv, word, capsys):
    assert main(["study", *argv, "--monolithic"]) == 2
    assert word in capsys.readouterr().err


def test_a_grid_over_vehicle_and_joint_fields_in_si(scenario_file, tmp_path, capsys):
    rc, res = _study(capsys, "--param", "vehicle.m_C", "--values", "12000", "15600", "--param", "joint.c1",
                     "--values", "1e4", "--scenario", scenario_file, "--dt", "5e-4", "--monolithic",
                     "--workers", "0")
    assert rc == 0
    a, b = res["points"]
    assert a["scenario"]["vehicle"]["m_C"] == 12000 and b["scenario"]["vehicle"]["m_C"] == 15600
    assert a["static_tire_force"]["RL"] < b["static_tire_force"]["RL"]


def test_ctrl_c_after_a_crossings_last_step_ends_a_serial_study():
    # --workers 0: a Ctrl-C while the engine frees its FMUs, after the loop's last step, set the stop
    # request and was dropped with it: the study went on and ended with exit 0 (CI, once)
    from master.engines.monolithic import Monolithic
    from master.inputs.scenario import build_scenario
    from master.study.execute import CrossingInterrupted, compute_crossing

    class CtrlCAfterTheLastStep:
        label = "monolithic, Ctrl-C after its last step"

        def make(self, fmus=None):
            return self

        def run(self, sc, observers=()):
            h = Monolithic().run(sc, observers=observers)
            os.kill(os.getpid(), signal.SIGINT)  # deferred: it only sets the request
            time.sleep(0.01)
            return h

    with pytest.raises(CrossingInterrupted):
        compute_crossing(build_scenario(d_out=0.6, dt=5e-4), CtrlCAfterTheLastStep())


def test_the_schedule_meets_each_design_once_before_its_other_crossings_and_keeps_every_crossing():
    """`schedule`: designs in groups; in a group one crossing of each design first (its longest), so
    that no two workers compute one basis and a design's other crossings find it on disk."""
    import dataclasses

    from master.inputs.scenario import Scenario
    from master.study.execute import schedule

    class Steps:  # the cost of a crossing: its speed's inverse (a slower crossing takes longer)
        def cost(self, sc):
            return 1.0 / sc.speed_kmh

    base = Scenario()
    todo = {}
    for d in range(6):  # 6 designs (gap widths), 1 + d crossings each at decreasing speeds
        joint = dataclasses.replace(base.joint, B=0.02 + 0.01 * d)
        for c in range(1 + d):
            todo[f"d{d}c{c}"] = dataclasses.replace(base, joint=joint, speed_kmh=10.0 + 10 * c)
    order = schedule(todo, Steps(), group=4)
    assert sorted(order) == sorted(todo)
    design = {k: todo[k].joint for k in todo}
    # designs of the most work first: 5, 4, 3, 2 in the first group; each group's first entries are
    # one crossing of each of its designs, the slowest (10 km/h)
    assert order[:4] == ["d5c0", "d4c0", "d3c0", "d2c0"]
    first_group = {design[k] for k in order[:4]}
    rest = order[4:4 + sum(1 + d for d in (5, 4, 3, 2)) - 4]
    assert {design[k] for k in rest} <= first_group
    assert [todo[k].speed_kmh for k in rest] == sorted(todo[k].speed_kmh for k in rest)  # longest first
    assert order[-3:] == ["d1c0", "d0c0", "d1c1"]
