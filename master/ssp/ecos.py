"""Running an SSP archive in ecos: its Python API in this process (`run_ecos`) or its ``ecos``
executable (`run_ecos_cli`), both on one CPU (docs/other-tools.md: the FMUs share one interpreter,
so ecos's worker threads would only wait on its lock)."""
from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np

from master.process import interrupt
from master.ssp.check import scenario_from_ssp
from master.ssp.common import PARAMETER_SET, SHARED, VEHICLE, SspError, SspRunError
from master.ssp.run import CHUNK, SspResult, _grid, _recorded, _Sink, _system


ECOS_IDENT = "{}::{}"        # ecos's variable identifier: instance::variable
ECOS_CSV_DECIMALS = 6        # the ecos executable writes Reals with std::to_string: 6 decimals


def _tbb_library():
    """libtbb.so.12 of the ``tbb`` package: ecospy's wheel links it but does not declare it."""
    from importlib.metadata import PackageNotFoundError, distribution
    try:
        files = distribution("tbb").files or []
    except PackageNotFoundError:
        raise SspRunError("ecos needs oneTBB: its wheel (ecospy) links libtbb.so.12 but does not install it; "
                          "pip install tbb") from None
    for f in files:
        if Path(str(f)).name == "libtbb.so.12":
            return Path(f.locate()).resolve()
    raise SspRunError("the installed tbb package has no libtbb.so.12 (ecos links that soname); pip install tbb")


def _ecospy():
    """The ecospy package, libtbb loaded first (RTLD_GLOBAL: libecosc.so then finds it by its soname)."""
    import ctypes
    import importlib.util
    if importlib.util.find_spec("ecospy") is None:
        raise SspRunError("ecos is not installed: pip install ecospy tbb")
    ctypes.CDLL(str(_tbb_library()), mode=ctypes.RTLD_GLOBAL)
    try:
        import ecospy
    except OSError as exc:
        raise SspRunError(f"ecospy cannot load its library: {exc}") from None
    return ecospy


def _check_the_vehicle_moved(system, res, sc):
    """ecos drops the FMUs' statuses (its fmi_model_instance::step ignores fmi2DoStep's, and it logs
    their messages at debug level): a failed step shows only as outputs that stop changing.  The
    vehicle runs at constant speed, so its front axle must be at z_start + v t at every point."""
    z = res.values.get(f"{VEHICLE}.z_front")
    if z is None or not len(z):
        return
    want = -sc.d_in + sc.v * res.t
    tol = 1e-9 * max(1.0, float(np.abs(want).max())) + (0.5 * 10.0 ** -ECOS_CSV_DECIMALS if res.resolution else 0.0)
    bad = np.flatnonzero(np.abs(z - want) > tol)
    if len(bad):
        k = bad[0]
        raise SspRunError(f"{res.tool}: the vehicle's front axle is at z = {z[k]!r} m at t = {res.t[k]:.6g} s, "
                          f"not at {want[k]!r} m: a step failed there (ecos does not report the FMUs' statuses; "
                          f"run the archive with --tool libcosim to see the FMU's message)")


def run_ecos(path, step=None, stop=None, check=True, force=False, progress=None):
    """Run an SSP archive in ecos through its Python API (ecospy, this process): fixed-step Jacobi
    with held inputs, libcosim's scheme; the components' parameter sets named `PARAMETER_SET`
    applied at initialisation.  Records every step (a listener reading the recorded outputs with
    full precision) and the shared parameters each component reports after initialisation.

    ecos steps the FMUs as libcosim does, but after passing the new inputs at a communication
    point it reads the outputs again (its simulation.cpp, ``step``): the feedthrough outputs it
    records (the vehicle's contact quantities) are those at t_n with the new inputs, libcosim's
    those of the end of the step (the states are the same).  Its Python API has no
    single-threaded option: ecos steps and reads the two FMUs in parallel threads, which share
    this interpreter's GIL (`run_ecos_cli` says what that costs).  So this thread runs on one CPU
    for the run (its affinity given back after): oneTBB, which takes its thread count from the
    affinity when first used, then runs ecos's parallel loops in it (measured, basic crossing on 2
    loaded cores: 0.73-1.37 s of stepping, against 0.8-2.8 s unpinned).  A process that used
    oneTBB before keeps its worker threads."""
    system = _system(path, check)
    step_ns, n = _grid(system, step, stop, force)
    ecospy = _ecospy()
    had = _one_cpu()   # oneTBB, first used in here, then starts no worker threads (see the docstring)
    try:
        with interrupt.deferred_sigint() as stop_request:
            return _run_ecos(ecospy, path, system, step_ns, n, _Sink(progress), stop_request)
    finally:
        if had is not None:
            import os
            os.sched_setaffinity(0, had)


def _run_ecos(ecospy, path, system, step_ns, n, progress, stop_request):
    h = step_ns * 1e-9
    recorded = _recorded(system)
    idents = [ECOS_IDENT.format(slave, var) for slave, var, _ in recorded]
    ecospy.EcosLib.set_log_level("err")
    t_load = time.perf_counter()
    progress.phase("ecos: loading the FMUs")
    with _ecos_unpacks_in_our_folder():
        try:
            sim = ecospy.EcosSimulation(step_size=h, ssp_path=str(Path(path).resolve()))
        except Exception as exc:  # noqa: BLE001 - ecospy raises plain exceptions with ecos's message
            raise SspRunError(f"ecos could not load {path}: {exc}") from None
        return _step_ecos(ecospy, sim, path, system, idents, n, h, t_load, progress, stop_request)


@contextlib.contextmanager
def _ecos_unpacks_in_our_folder():
    """ecos unpacks an archive into ``$TMPDIR/ecos_ssp_<uuid>`` and leaves it there (one per run, even
    on success): while it runs, $TMPDIR is a folder of this command's temporary root (`tempdirs`),
    removed after the run (and at exit, whatever happens).  Python's own `tempfile` has its folder
    already and does not read $TMPDIR again."""
    import os
    import shutil

    from master.process import tempdirs

    folder = tempdirs.mkdtemp(prefix="mbej-ecos-unpack-")
    old = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = folder
    try:
        yield folder
    finally:
        if old is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = old
        shutil.rmtree(folder, ignore_errors=True)


def _step_ecos(ecospy, sim, path, system, idents, n, h, t_load, progress, stop_request):
    recorded = _recorded(system)
    try:
        if not sim.init(0.0, PARAMETER_SET):
            raise SspRunError(f"ecos could not initialise {path}: {ecospy.EcosLib.get_last_error()}")
        for ident in idents:   # here, where a failure raises (inside the listener it would only print)
            try:
                sim.get_real(ident)
            except Exception as exc:  # noqa: BLE001 - ecospy raises plain exceptions
                raise SspRunError(f"ecos cannot read {ident}: {exc}") from None
        rows = np.full((n, len(idents)), np.nan)
        done = [0]
        get = sim.get_real

        class Recorder(ecospy.SimulationListener):
            def post(self, info):
                k = done[0]
                if k < n:
                    rows[k] = [get(i) for i in idents]
                done[0] = k + 1

        sim.add_listener("mbej_recorder", Recorder())
        t0 = time.perf_counter()
        load = t0 - t_load
        progress.phase("ecos", n * h)
        while done[0] < n:
            sim.step(min(CHUNK, n - done[0]))
            progress.update(done[0] * h)
            if stop_request.requested:
                break
        progress.close()
        wall = time.perf_counter() - t0
        # the parameters are read once the steps are done: ecos fetches every variable ever read in
        # each step's one fmi2GetReal, and one that is not an output costs the FMUs their fast path
        parameters = {f"{c.role}.{name}": sim.get_real(ECOS_IDENT.format(c.name, name))
                      for c in system.components.values() for name in SHARED if name in c.variables}
        sim.terminate()
    finally:
        sim.free()
    n = min(done[0], n)
    bad = np.argwhere(~np.isfinite(rows[:n]))
    if len(bad):
        raise SspRunError(f"ecos gave no value, or a non-finite one, for {idents[bad[0, 1]]} at step {bad[0, 0] + 1}")
    res = SspResult("ecos", np.arange(1, n + 1) * h, {key: rows[:n, k] for k, (_, _, key) in enumerate(recorded)},
                    wall, bool(stop_request.requested) and n < len(rows), {"load_s": load, "steps_s": wall},
                    parameters=parameters)
    _check_the_vehicle_moved(system, res, scenario_from_ssp(system))
    return res


def _one_cpu():
    """Keep the calling thread (a child before it runs, for `run_ecos_cli`) on one of the CPUs it
    may use; returns the CPUs it had (None where the platform has no affinity)."""
    import os
    if not hasattr(os, "sched_setaffinity"):
        return None
    had = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(had)})
    return had


def _ecos_executable(folder):
    """ecospy's ``ecos`` executable, runnable: its wheel installs it without the execute bit, so a
    copy with the bit set is made in ``folder`` where needed (the installed file stays as it is)."""
    import importlib.util
    import os
    import shutil
    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise SspRunError("ecos is not installed: pip install ecospy tbb")
    exe = Path(list(spec.submodule_search_locations)[0]) / "binaries" / "ecos"
    if not exe.is_file():
        raise SspRunError(f"ecospy has no ecos executable for this platform ({exe} is missing)")
    if os.access(exe, os.X_OK):
        return exe
    copy = Path(folder) / "ecos"
    shutil.copy2(exe, copy)
    copy.chmod(copy.stat().st_mode | 0o755)
    return copy


def _ecos_csv_config(path, system, extra):
    """An ecos CsvConfig (its resources/schema/CsvConfig.xsd) naming the recorded variables and
    ``extra`` ((component, variable) pairs): without one ecos writes every variable, the joint's
    bearing forces too, which are computed on request."""
    from xml.etree import ElementTree as ET
    ns = "http://github.com/Ecos-platform/libecos/resources/schema/CsvConfig"
    ET.register_namespace("ecos", ns)
    root = ET.Element(f"{{{ns}}}CsvConfig")
    comps = ET.SubElement(root, f"{{{ns}}}components")
    wanted = {}
    for slave, var in [(s, v) for s, v, _ in _recorded(system)] + list(extra):
        wanted.setdefault(slave, []).append(var)
    for slave, names in wanted.items():
        el = ET.SubElement(comps, f"{{{ns}}}component", name=slave)
        for v in names:
            ET.SubElement(el, f"{{{ns}}}variable", name=v)
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)


def run_ecos_cli(path, step=None, stop=None, check=True, force=False, progress=None, parameters=False):
    """Run an SSP archive with ecos's own executable (``ecos simulate``, a C++ process without
    Python: the FMUs' loader loads libpython), fixed-step Jacobi like `run_ecos` (and recorded as
    it says), parameter sets `PARAMETER_SET` applied.  The results come from ecos's CSV file,
    whose Reals have 6 decimals (std::to_string): `SspResult.resolution` says so; the stepping
    time is ecos's own (its log).  ``parameters``: also record the shared parameters (B, BZ, HZ,
    dt) of both components, to see what they run with (`SspResult.parameters`); it costs: ecos
    fetches every recorded variable in each step's one fmi2GetReal, and one that is not an
    output takes the FMUs off their fast path (basic crossing: ~0.2 s more).

    ecos steps its instances in parallel (oneTBB) and sets and reads them in parallel after each
    step whatever its options say, but both FMUs run in the one Python interpreter the loader
    starts, one GIL: its worker threads only wait for it and spin on the cores meanwhile
    (measured on 2 loaded cores, basic crossing: 0.9-4.0 s of stepping, against 0.58-0.63 s).  So
    the executable runs with ``--noParallel`` and on one CPU (its affinity, from which oneTBB
    takes its thread count)."""
    import csv
    import os
    import re
    import subprocess
    import tempfile

    system = _system(path, check)
    step_ns, n = _grid(system, step, stop, force)
    if n < 10:
        raise SspError(f"{n} steps: the ecos executable needs at least 10 (it reports progress every n // 10 "
                       f"steps and divides by that); lengthen --stop or shorten --step")
    h = step_ns * 1e-9
    lib = _tbb_library().parent
    progress = _Sink(progress)
    from master.process import tempdirs

    with tempfile.TemporaryDirectory(prefix="mbej-ecos-", dir=tempdirs.root()) as tmp:  # under the command's root
        exe = _ecos_executable(tmp)
        config = Path(tmp) / "csv_config.xml"
        shared = [(c.name, name) for c in system.components.values() for name in SHARED
                  if parameters and name in c.variables]
        _ecos_csv_config(config, system, shared)
        # TMPDIR: ecos unpacks the archive into $TMPDIR/ecos_ssp_<uuid> and leaves it; here it goes with tmp
        env = dict(os.environ, TMPDIR=tmp, LD_LIBRARY_PATH=os.pathsep.join(
            [str(lib)] + ([os.environ["LD_LIBRARY_PATH"]] if os.environ.get("LD_LIBRARY_PATH") else [])))
        # ecos runs while t + h <= stop, t a running sum: half a step more makes that exactly n steps
        cmd = [str(exe), "simulate", "--path", str(Path(path).resolve()), "--stepSize", repr(h),
               "--stopTime", repr((n + 0.5) * h), "--parameterSet", PARAMETER_SET, "--csvConfig", str(config),
               "--noParallel", "--logLevel", "info"]
        progress.phase("ecos executable", n * h)
        t0 = time.perf_counter()
        with interrupt.deferred_sigint() as stop_request:
            proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, errors="replace", preexec_fn=_one_cpu)
            lines = []
            for line in proc.stdout:
                lines.append(line.rstrip("\n"))
                m = re.search(r"simulated ([\d.]+)s in", line)
                if m:
                    progress.update(float(m[1]))
                if stop_request.requested:
                    proc.terminate()
            code = proc.wait()
        progress.close()
        total = time.perf_counter() - t0
        if stop_request.requested:
            empty = np.empty(0)
            return SspResult("ecos-cli", empty, {key: empty for _, _, key in _recorded(system)}, total, True,
                             {"steps_s": total}, 0)
        out = Path(tmp) / f"{Path(path).resolve().stem}.csv"
        if code != 0 or not out.is_file():
            tail = "\n".join(lines[-15:])
            raise SspRunError(f"the ecos executable failed on {path} (exit status {code}):\n{tail}")
        t_read = time.perf_counter()
        with out.open(newline="") as fh:
            table = list(csv.reader(fh, skipinitialspace=True))
    header = [re.sub(r"\[\w+\]$", "", name) for name in table[0]]
    col = {name: k for k, name in enumerate(header)}
    data = np.array([[float(x) for x in row] for row in table[1:] if row], float)
    data = data[data[:, col["iterations"]] > 0]          # the row ecos writes after initialisation goes
    if len(data) != n or not np.array_equal(data[:, col["iterations"]], np.arange(1, n + 1)):
        raise SspRunError(f"the ecos executable wrote {len(data)} steps, expected {n}")
    values = {}
    for slave, var, key in _recorded(system):
        ident = ECOS_IDENT.format(slave, var)
        if ident not in col:
            raise SspRunError(f"the ecos executable did not record {ident}")
        values[key] = data[:, col[ident]]
    roles = {c.name: c.role for c in system.components.values()}
    values_of = {f"{roles[c]}.{v}": float(data[0, col[ECOS_IDENT.format(c, v)]]) for c, v in shared} or None
    stepping = [float(m[2]) for m in (re.search(r"100% complete, simulated ([\d.]+)s in ([\d.]+)s", x) for x in lines)
                if m]
    steps = stepping[-1] if stepping else total
    # disjoint parts: the process but its stepping (start-up, loading, initialisation, exit), the stepping
    timings = {"load_s": total - steps, "steps_s": steps, "read_s": time.perf_counter() - t_read}
    res = SspResult("ecos-cli", np.arange(1, n + 1) * h, values, steps, False, timings,
                    parameters=values_of,
                    resolution={key: 0.5 * 10.0 ** -ECOS_CSV_DECIMALS for _, _, key in _recorded(system)})
    _check_the_vehicle_moved(system, res, scenario_from_ssp(system))
    return res
