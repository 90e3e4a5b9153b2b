"""The FMUs in a plain C host (no Python in the process), against the same coupling in fmpy.

``tests/c_host/host.c`` is compiled here and dlopens both FMUs' ``binaries/linux64/*.so`` (the
loader ``fmu_build/fmi_loader/loader.c``, which loads libpython and pythonfmu's library).  The
scenario is short: the front axle starts past the joint (``z_start`` = 4.1 m, so the rear axle
starts 0.6 m before it: wheelbase 4.7 m, tire radius 0.54 m) and the run stops at 0.12 s, when
the rear tires have just left the joint (0.76 m wide, 16.67 m/s): 600 Jacobi steps of 2e-4 s.
The same config file drives this module run as a script (``python tests/test_c_host.py CONFIG
RESULTS``), which couples the FMUs through fmpy with the same call sequence.

Tolerance: both hosts run the same Python code on the same inputs in the same order, in fresh
processes with one BLAS thread each, so the results should be bit-identical, and were in every
run so far (all 600 points, 70 columns).  The assertion allows 1e-10 of each column's largest
magnitude, the bound tests/test_ssp.py uses between two hosts of the same FMUs: a round-off
difference between processes (another BLAS kernel) is ~1e-14 relative and the dynamics may
amplify it a hundredfold, whereas a wrong coupling or call order shows at O(1).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
WHEELS = ("FL", "FR", "RL", "RR")
STEP, STOP, Z_START = 2e-4, 0.12, 4.1   # communication step [s], stop [s], front axle at t = 0 [m]
pytestmark = [pytest.mark.skipif(not sys.platform.startswith("linux"), reason="linux64 binaries only"),
              pytest.mark.slow]  # a C compiler, C hosts in subprocesses


def read_config(path):
    """The host config (see tests/c_host/host.c) as a dict of lists."""
    cfg = {"fmu": [], "time": None, "real": [], "couple": [], "record": [], "bench": None, "null_calls": False}
    for line in Path(path).read_text().splitlines():
        kind, *f = line.split()
        if kind == "fmu":
            cfg["fmu"].append({"dir": f[1], "id": f[2], "guid": f[3], "name": f[4]})
        elif kind == "time":
            cfg["time"] = tuple(map(float, f))
        elif kind == "bench":
            k, calls, repeats, n, *vrs = map(int, f)
            cfg["bench"] = (k, calls, repeats, vrs[:n])
        elif kind == "null_calls":
            cfg["null_calls"] = True
        else:
            cfg[kind].append(tuple(float(x) if "." in x or "e" in x else int(x) for x in f))
    return cfg


def write_config(path, fmus, unzipped, step=STEP, stop=STOP, z_start=Z_START):
    """Config for the coupled crossing: the 64 couplings by value reference, z_start, records."""
    from fmpy import read_model_description
    md = {k: read_model_description(str(fmus[k])) for k in ("vehicle", "mbej")}
    vr = {k: {v.name: v.valueReference for v in m.modelVariables} for k, m in md.items()}
    lines = [f"fmu {i} {unzipped[k]} {md[k].coSimulation.modelIdentifier} {md[k].guid} {k}"
             for i, k in enumerate(("vehicle", "mbej"))]
    lines += [f"time 0 {stop!r} {step!r}", f"real 0 {vr['vehicle']['z_start']} {z_start!r}"]
    for w in WHEELS:
        for i in range(1, 6):
            for q in ("y_beam", "v_beam"):
                lines.append(f"couple 1 {vr['mbej'][f'{q}_{w}_{i}']} 0 {vr['vehicle'][f'{q}_{w}_{i}']}")
            lines.append(f"couple 0 {vr['vehicle'][f'F_{w}_{i}']} 1 {vr['mbej'][f'F_{w}_{i}']}")
        lines.append(f"couple 0 {vr['vehicle'][f'x_{w}']} 1 {vr['mbej'][f'x_{w}']}")
    records = [(0, f"F_{w}") for w in WHEELS] + [(0, "z_rear")] + [(1, f"y_mon_{i}") for i in range(1, 6)]
    records += [(0, f"F_{w}_{i}") for w in WHEELS for i in range(1, 6)]
    records += [(1, f"{q}_{w}_{i}") for q in ("y_beam", "v_beam") for w in WHEELS for i in range(1, 6)]
    lines += [f"record {k} {vr[('vehicle', 'mbej')[k]][n]}" for k, n in records]
    Path(path).write_text("\n".join(lines) + "\n")
    return [n for _, n in records]


def fmpy_host(config, results):
    """The C host's call sequence through fmpy (raw fmi2 calls on prebuilt ctypes arrays)."""
    from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference
    cfg = read_config(config)
    t_start, t_stop, h = cfg["time"]
    fmus = []
    for f in cfg["fmu"]:
        t0 = time.perf_counter()
        fmu = FMU2Slave(guid=f["guid"], unzipDirectory=f["dir"], modelIdentifier=f["id"], instanceName=f["name"])
        t1 = time.perf_counter()
        fmu.instantiate(loggingOn=True)
        print(f"time_load_{len(fmus)} {t1 - t0:.6f}\ntime_instantiate_{len(fmus)} {time.perf_counter() - t1:.6f}")
        fmus.append(fmu)

    def arrays(vrs):
        return (fmi2ValueReference * len(vrs))(*vrs), (fmi2Real * len(vrs))()

    outs = [[] for _ in fmus]
    ins = [[] for _ in fmus]
    route = []
    for a, va, b, vb in cfg["couple"]:
        if va not in outs[a]:
            outs[a].append(va)
        if vb not in ins[b]:
            ins[b].append(vb)
        route.append((a, outs[a].index(va), b, ins[b].index(vb)))
    out_arr = [arrays(v) for v in outs]
    in_arr = [arrays(v) for v in ins]
    rec = [arrays([vr for k2, vr in cfg["record"] if k2 == k]) for k in range(len(fmus))]
    t0 = time.perf_counter()
    for f in fmus:
        f.setupExperiment(startTime=t_start, stopTime=t_stop)
        f.enterInitializationMode()
    for k, vr, v in cfg["real"]:
        fmus[k].setReal([vr], [v])
    for f in fmus:
        f.exitInitializationMode()
    print(f"time_initialise {time.perf_counter() - t0:.6f}")
    if cfg["bench"] is not None:   # as host.c: repeats x calls fmi2GetReal on prebuilt arrays
        k, calls, repeats, vrs = cfg["bench"]
        f, (vr, buf) = fmus[k], arrays(vrs)
        f.fmi2GetReal(f.component, vr, len(vrs), buf)
        for r in range(repeats):
            b0 = time.perf_counter()
            for _ in range(calls):
                f.fmi2GetReal(f.component, vr, len(vrs), buf)
            print(f"bench_getreal_{r} {(time.perf_counter() - b0) / calls:.9f}")
    n_steps = int((t_stop - t_start) / h + 0.5)
    rows = []
    t0 = time.perf_counter()
    for n in range(n_steps + 1):
        t = t_start + n * h
        row = [t]
        for f, (vr, buf) in zip(fmus, rec):
            if len(vr):
                f.fmi2GetReal(f.component, vr, len(vr), buf)
            row += list(buf)
        rows.append(row)
        if n == n_steps:
            break
        for f, (vr, buf) in zip(fmus, out_arr):
            f.fmi2GetReal(f.component, vr, len(vr), buf)
        for a, pa, b, pb in route:
            in_arr[b][1][pb] = out_arr[a][1][pa]
        for f, (vr, buf) in zip(fmus, in_arr):
            f.fmi2SetReal(f.component, vr, len(vr), buf)
        for f in fmus:
            f.fmi2DoStep(f.component, t, h, 1)
    loop = time.perf_counter() - t0
    print(f"steps {n_steps}\ntime_loop {loop:.6f}\ntime_per_step {loop / n_steps:.9f}")
    for f in fmus:
        f.terminate()
        f.freeInstance()
    np.savetxt(results, np.array(rows), fmt="%.17g")


# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def host(tmp_path_factory):
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("c_host") / "host"
    subprocess.run([cc, "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HERE / "c_host" / "host.c"),
                    "-ldl"], check=True, capture_output=True, text=True)
    return exe


@pytest.fixture(scope="module")
def unzipped(fmus_built, tmp_path_factory):
    out = tmp_path_factory.mktemp("unzipped")
    dirs = {}
    for k, p in fmus_built.items():
        with zipfile.ZipFile(p) as z:
            z.extractall(out / k)
        dirs[k] = out / k
    return dirs


def _env(**extra):
    """A clean environment: no PYTHONPATH/PYTHONHOME (the C host's interpreter finds its own
    site-packages), one BLAS thread (as our master uses)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "MBEJ_LIBPYTHON")}
    env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", **extra)
    return env


def _numbers(stdout):
    return {m[1]: float(m[2]) for m in re.finditer(r"^(\w+) ([-+.\deE]+)$", stdout, re.M)}


def _nm_fmi2(path):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm")
    out = subprocess.run([nm, "-D", "--defined-only", str(path)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.split() and line.split()[-1].startswith("fmi2")}


def test_loader_exports_every_fmi2_function_of_pythonfmus_library(unzipped):
    for k, d in unzipped.items():
        binaries = d / "binaries" / "linux64"
        (loader,) = [p for p in binaries.glob("*.so") if p.name != "libpythonfmu-export.so"]
        real = _nm_fmi2(binaries / "libpythonfmu-export.so")
        assert len(real) >= 30, real
        assert _nm_fmi2(loader) == real, k
        # the loader does not link libpython: it loads it only where the process has none
        needed = subprocess.run(["readelf", "-d", str(loader)], capture_output=True, text=True).stdout
        assert "libpython" not in needed


def test_coupled_crossing_in_a_c_host_equals_fmpy(host, fmus_built, unzipped, tmp_path):
    cfg = tmp_path / "crossing.cfg"
    names = write_config(cfg, fmus_built, unzipped)
    c = subprocess.run([str(host), str(cfg), str(tmp_path / "c.txt")], capture_output=True, text=True,
                       env=_env(), timeout=900)
    assert c.returncode == 0, c.stderr[-3000:]
    assert "python_in_process_before 0" in c.stdout   # a C process: no Python until the loader
    assert "python_in_process_after 1" in c.stdout    # ... loaded it
    py = subprocess.run([sys.executable, __file__, str(cfg), str(tmp_path / "py.txt")], capture_output=True,
                        text=True, env=_env(PYTHONPATH=str(ROOT)), timeout=900)
    assert py.returncode == 0, py.stderr[-3000:]
    a, b = np.loadtxt(tmp_path / "c.txt"), np.loadtxt(tmp_path / "py.txt")
    assert a.shape == b.shape == (round(STOP / STEP) + 1, 1 + len(names))
    # the run is the intended crossing: the rear axle goes from before the joint to past it
    # (W = 0.76 m) and the rear tires see the joint (their load changes)
    z_rear = a[:, 1 + names.index("z_rear")]
    assert z_rear[0] < -0.5 and z_rear[-1] > 0.76 + 0.5
    F_RL = a[:, 1 + names.index("F_RL")]
    assert np.ptp(F_RL) > 0.05 * F_RL[0]
    scale = np.abs(b).max(axis=0)
    worst = np.max(np.abs(a - b) / np.where(scale > 0, scale, 1.0))
    assert worst <= 1e-10, f"C host vs fmpy: {worst:.3g} of a column's largest magnitude"
    tc, tp = _numbers(c.stdout), _numbers(py.stdout)
    print(f"\nC host vs fmpy: bit-identical {np.array_equal(a, b)}, largest difference {worst:.3g} relative")
    print(f"C host:  dlopen {tc['time_dlopen_0'] * 1e3:.3f} / {tc['time_dlopen_1'] * 1e3:.3f} ms, "
          f"instantiate {tc['time_instantiate_0']:.3f} / {tc['time_instantiate_1']:.3f} s, "
          f"initialise {tc['time_initialise']:.3f} s, {tc['time_per_step'] * 1e3:.3f} ms per step")
    print(f"fmpy:    load {tp['time_load_0'] * 1e3:.3f} / {tp['time_load_1'] * 1e3:.3f} ms, "
          f"instantiate {tp['time_instantiate_0']:.3f} / {tp['time_instantiate_1']:.3f} s, "
          f"initialise {tp['time_initialise']:.3f} s, {tp['time_per_step'] * 1e3:.3f} ms per step")


def test_c_host_without_libpython_gets_null_and_the_reason(host, fmus_built, unzipped, tmp_path):
    cfg = tmp_path / "crossing.cfg"
    write_config(cfg, fmus_built, unzipped)
    missing = tmp_path / "nowhere" / "libpython3.11.so"
    c = subprocess.run([str(host), str(cfg), str(tmp_path / "c.txt")], capture_output=True, text=True,
                       env=_env(MBEJ_LIBPYTHON=str(missing)), timeout=900)
    assert c.returncode == 2
    assert "fmi2Instantiate returned NULL (FMU 0)" in c.stderr
    # on stderr and through the logger callback (the host prints those as "[log <status>]")
    reason = re.escape(f"MBEJ_LIBPYTHON: {missing}: cannot open shared object file")
    assert re.search(rf"^vehicle: .*{reason}", c.stderr, re.M), c.stderr
    assert re.search(rf"^\[log 3\] vehicle \(logStatusError\): .*{reason}.*set the environment variable "
                     rf"MBEJ_LIBPYTHON", c.stderr, re.M), c.stderr


def test_the_loader_does_not_load_a_second_libpython_in_a_python_host(fmus_built, tmp_path):
    """In fmpy (a Python host) the loader uses the interpreter it runs in: even with
    MBEJ_LIBPYTHON pointing at a library that does not exist, the FMU instantiates."""
    script = ("import sys\n"
              "from fmpy import simulate_fmu\n"
              "r = simulate_fmu(sys.argv[1], stop_time=1e-3, output_interval=2e-4)\n"
              "import re\n"
              "maps = open('/proc/self/maps').read()\n"
              "print('libpython maps', len(set(re.findall(r'\\S*/libpython3[^/\\s]*', maps))))\n")
    env = _env(MBEJ_LIBPYTHON=str(tmp_path / "no" / "libpython3.11.so"), PYTHONPATH=str(ROOT))
    run = subprocess.run([sys.executable, "-c", script, str(fmus_built["vehicle"])], capture_output=True,
                         text=True, env=env, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    n = int(re.search(r"libpython maps (\d+)", run.stdout)[1])
    assert n <= 1   # the host's own libpython, or none (a statically linked python)


def test_without_a_c_compiler_the_build_still_makes_an_fmu_for_python_hosts(tmp_path, monkeypatch):
    from fmpy import simulate_fmu

    from fmu_build import NoCompilerWarning, build_fmus
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.warns(NoCompilerWarning, match="no C compiler found"):
        path = build_fmus(tmp_path / "fmus", only=("vehicle",))["vehicle"]
    with zipfile.ZipFile(path) as z:
        assert "binaries/linux64/MbejVehicle.so" in z.namelist()          # pythonfmu's own library
        assert "binaries/linux64/libpythonfmu-export.so" not in z.namelist()
    assert '"c_host_loader": false' in Path(str(path) + ".sha256").read_text()
    r = simulate_fmu(str(path), stop_time=1e-3, output_interval=2e-4)  # runs in a Python host
    assert np.isfinite(r["F_RL"]).all() and r["F_RL"][-1] > 1e4


if __name__ == "__main__":
    fmpy_host(*sys.argv[1:3])
