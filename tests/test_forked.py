"""Forked processes (issue 26: a warm run's plots, a study's workers): `side.fork_safe`,
`side.ForkedCall`, `side.pool(fork=True)`, the plot worker's figures in two halves, and what
the imports a warm run no longer makes must not change (the basis cache's key).

The pytest process has threads (xdist's), so it never forks a pool itself (`fork_safe`): the
pools are made in a fresh interpreter, as the command line makes them."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

from master.process import side

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux only")


def _python(code, timeout=300):
    run = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=ENV,
                         timeout=timeout)
    assert run.returncode == 0, run.stderr[-3000:]
    return run.stdout


def _pid_and_twice(x):
    return os.getpid(), 2 * x


_PARENT = os.getpid()


def _fails_in_a_child(x):
    if os.getpid() != _PARENT:
        raise RuntimeError("only in the child")
    return os.getpid(), x


def _no_fork_then(threads):
    """fork_safe and ForkedCall with ``threads`` extra threads alive (each waits on an event)."""
    stop = threading.Event()
    started = [threading.Thread(target=stop.wait, name=name, daemon=True) for name in threads]
    for t in started:
        t.start()
    try:
        return side.fork_safe(), side.ForkedCall(_pid_and_twice, 21).result()
    finally:
        stop.set()
        for t in started:
            t.join()


@linux
def test_a_forked_call_computes_in_a_child_and_hands_its_result_back():
    out = _python("""
        import os, json
        from master.process import side
        assert side.fork_safe()
        call = side.ForkedCall(divmod, 17, 5)
        pid_call = side.ForkedCall(os.getpid)
        print(json.dumps({"result": call.result(), "child": pid_call.result(), "here": os.getpid()}))
    """)
    got = json.loads(out)
    assert got["result"] == [3, 2]
    assert got["child"] != got["here"]


@linux
def test_a_child_that_fails_leaves_the_call_to_this_process():
    out = _python("""
        import os, json, sys
        sys.path.insert(0, "tests")
        import test_forked as t
        t._PARENT = os.getpid()
        from master.process import side
        pid, x = side.ForkedCall(t._fails_in_a_child, 5).result()   # raised in the child: computed here
        print(json.dumps({"pid": pid, "here": os.getpid(), "x": x}))
    """)
    got = json.loads(out)
    assert got == {"pid": got["here"], "here": got["here"], "x": 5}


def test_with_another_thread_alive_nothing_is_forked():
    safe, (pid, doubled) = _no_fork_then(["some-thread"])
    assert not safe
    assert (pid, doubled) == (os.getpid(), 42)   # computed here, at result


@linux
def test_a_forked_pool_worker_has_this_processes_modules_default_stop_signals_and_no_out_lock(tmp_path):
    out = _python(f"""
        import json, os, signal, sys
        from master.process import interrupt, side
        from master.study import lock
        interrupt.install()                       # SIGTERM raises KeyboardInterrupt here, as in a command
        lock.lock_out({str(tmp_path / "out")!r})  # the command's --out lock
        side._MARK = "set before the fork"

        def probe():
            import signal, sys
            from master.study import lock
            return (getattr(sys.modules["master.process.side"], "_MARK", None),
                    signal.getsignal(signal.SIGTERM) == signal.SIG_DFL, len(lock._HELD), os.getppid())

        sys.modules["__main__"].probe = probe
        pool = side.pool(1, fork=True)
        mark, default_term, locks, parent = pool.submit(probe).result()
        side.stop(pool)
        print(json.dumps({{"mark": mark, "default_term": default_term, "locks": locks, "parent": parent,
                           "here": os.getpid(), "lock_here": len(lock._HELD)}}))
    """)
    got = json.loads(out)
    assert got["mark"] == "set before the fork"       # forked: the parent's memory
    assert got["default_term"] is True                # the pool's terminate ends it
    assert got["locks"] == 0 and got["lock_here"] == 1
    assert got["parent"] == got["here"]


def test_a_pool_not_asked_to_fork_spawns():
    pool = side.pool(1)
    try:
        assert pool.submit(os.getppid).result() == os.getpid()
        assert pool._mp_context.get_start_method() == "spawn"
    finally:
        side.stop(pool)


@pytest.fixture(scope="module")
def crossing_args():
    """(history, scenario, fatigue) of a short monolithic crossing with the weld stresses."""
    from master.engines.monolithic import Monolithic
    from master.evaluation.summary import fatigue_of
    from master.inputs.scenario import Scenario
    from master.run.job import run_crossing

    sc = Scenario(d_in=0.6, d_out=0.6)
    c = run_crossing(sc, Monolithic(weld_stresses=True), reference=False)
    return c.history, sc, fatigue_of(c.history, sc)


def test_the_plots_in_two_halves_are_the_plots_in_one(crossing_args, tmp_path):
    """`plot_files_in_two` (the second half in a forked child where one can be forked) writes the
    same six files as `plot_files`, in the same order, with the same pixels' size class."""
    from master.evaluation import outputs, report

    h, sc, fat = crossing_args
    for d in ("one", "two", "half"):
        (tmp_path / d).mkdir()
    one, failed_one = outputs.plot_files(tmp_path / "one", h, sc, fat)
    two, failed_two = outputs.plot_files_in_two(tmp_path / "two", h, sc, fat)
    names = [*report.CROSSING_FIGURES, *report.FATIGUE_FIGURES]
    assert failed_one == failed_two == []
    assert [Path(p).stem for p in one] == [Path(p).stem for p in two] == names
    assert sorted(set(outputs.HALVES[0]) | set(outputs.HALVES[1])) == sorted(names)
    for p in two:
        assert Path(p).stat().st_size > 10_000
    half, _ = outputs.plot_files(tmp_path / "half", h, sc, None, outputs.HALVES[1])   # no fatigue result
    assert [Path(p).stem for p in half] == [f for f in report.CROSSING_FIGURES if f in outputs.HALVES[1]]
    assert half  # (a half with crossing figures: the test says something)


def test_the_basis_caches_key_does_not_depend_on_whether_scipy_linalg_is_imported():
    """The joint's modules import scipy.linalg where they use it (a warm run's master at its static
    reference's full solve, after it read its basis); the key listed scipy's OpenBLAS only once it
    was loaded, so a process that had not imported it looked for another file
    (tests/test_basis_cache.py's two processes found none)."""
    code = """
        import sys
        {first}
        from mbej_fmu import basis_cache
        from mbej_fmu.params import MBEJParams
        print(basis_cache.key_text((MBEJParams(), 200.0, "auto")))
        print("scipy.linalg" in sys.modules)
    """
    without = _python(code.format(first="")).splitlines()
    with_it = _python(code.format(first="import scipy.linalg")).splitlines()
    assert without[1] == "False" and with_it[1] == "True"
    assert without[0] == with_it[0]


def test_a_warm_static_reference_imports_no_scipy_linalg(tmp_path):
    """The run's static reference with its basis and its flexibility in the cache (a second process:
    `basis.static_flexibility` kept beside the basis) imports no scipy.linalg, 0.16 s of a warm run;
    the first process, which solves, does, and both give the same bits.  On the compiled kernels, as
    a run has them (this process's: a fresh clone's are built beside, conftest; the Python vehicle's
    tire imports scipy.optimize for its brentq)."""
    from mbej_fmu import kernel as joint_kernel
    from vehicle_fmu import kernel

    paths = [kernel.status()["path"], joint_kernel.status()["path"]]
    if None in paths:
        pytest.skip("no compiled kernels here")
    code = """
        import json, sys
        from mbej_fmu import kernel as joint_kernel
        from vehicle_fmu import kernel
        kernel.load(sys.argv[1])
        joint_kernel.load(sys.argv[2])
        from master.inputs.scenario import Scenario
        from master.run.job import static_deflections
        y = static_deflections(Scenario())
        print(json.dumps({"scipy.linalg": "scipy.linalg" in sys.modules, "y": {k: list(map(float.hex, map(float, v)))
                                                                             for k, v in y.items()}}))
    """
    env = dict(ENV, MBEJ_BASIS_CACHE=str(tmp_path / "cache"))
    runs = []
    for _ in range(2):
        run = subprocess.run([sys.executable, "-c", textwrap.dedent(code), *paths], capture_output=True, text=True,
                             env=env, timeout=300)
        assert run.returncode == 0, run.stderr[-3000:]
        runs.append(json.loads(run.stdout.splitlines()[-1]))
    assert runs[0]["scipy.linalg"] is True and runs[1]["scipy.linalg"] is False
    assert runs[0]["y"] == runs[1]["y"]


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one CPU: every BLAS runs one thread anyway")
def test_a_blas_library_loaded_inside_the_command_runs_one_thread_too():
    """scipy's OpenBLAS, loaded with scipy.linalg inside `one_blas_thread` (the command's, the
    monolithic engine's), runs one thread; threadpoolctl's limit alone left it on every core (a
    study's Cholesky factorisations 5x slower on two workers).  The variables are put back after."""
    out = _python("""
        import json, os
        for v in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ.pop(v, None)
        import numpy
        from threadpoolctl import threadpool_info, threadpool_limits
        from master.process.side import one_blas_thread
        with one_blas_thread():
            import scipy.linalg
        scipy_libs = [d["num_threads"] for d in threadpool_info() if "scipy" in d["filepath"].split("site-packages")[-1][:12]]
        print(json.dumps({"scipy": scipy_libs, "env": os.environ.get("OPENBLAS_NUM_THREADS")}))
    """)
    got = json.loads(out)
    assert got["env"] is None
    assert got["scipy"] and set(got["scipy"]) == {1}, got
