"""Running an SSP archive in another tool: libcosim (fixed-step Jacobi) or fmpy's SSP runner, and
what every runner shares (the archive checked, the grid, the recorded outputs, the progress sink);
ecos is `master.ssp.ecos`."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from master.process import interrupt
from master.ssp.check import _role, check_ssp, scenario_from_ssp
from master.ssp.common import JOINT, RESULT_OUTPUTS, VEHICLE, SspError, SspRunError, _parse_value
from master.ssp.read import SspSystem, read_ssp

CHUNK = 250  # libcosim/ecos steps per call: between two calls Ctrl-C is checked and the progress shown


@dataclass
class SspResult:
    """Recorded outputs of a run: t (n,), and name -> (n,) per recorded variable."""

    tool: str
    t: np.ndarray
    values: dict
    wall_time: float                 # [s] of the stepping
    interrupted: bool = False        # Ctrl-C ended it between two steps: t and values up to there
    timings: dict = None             # [s] load (instantiate and initialise), steps, read the results
    steps_done: int | None = None    # steps taken, where t holds fewer (fmpy interrupted: nothing recorded)
    parameters: dict = None          # "vehicle.B" -> value the component reports after initialisation (ecos)
    resolution: dict = None          # name -> smallest difference the tool's output can show (ecos's CSV)

    def peak_values(self):
        """Peak tire forces (FL, FR, RL, RR) [N] and peak centre-beam deflections (CB 1..5, down +) [m]."""
        F = np.array([self.values[f"{VEHICLE}.F_{w}"] for w in ("FL", "FR", "RL", "RR")])
        y = np.array([self.values[f"{JOINT}.y_mon_{i}"] for i in range(1, 6)])
        return {"F_tire_max": F.max(axis=1), "deflection_max": (-y).max(axis=1)}


def joint_window(path):
    """When the archive's crossing has a tire on the joint: (t_reach, t_leave) [s], the front tire's
    patch reaching the joint and the rear tire's leaving it (from the scenario the archive holds)."""
    sc = scenario_from_ssp(check_ssp(path))
    r0 = sc.vehicle.r0
    return (sc.d_in - r0) / sc.v, (sc.d_in + sc.W + r0 + sc.wheelbase) / sc.v


def _system(path, check):
    """The archive's system: checked (`check_ssp`), or only read, its components' roles found
    (the runners record by role)."""
    if check:
        return check_ssp(path)
    system = read_ssp(path)
    for comp in system.components.values():
        comp.role = _role(comp)
    return system


def _recorded(system):
    v, j = system.by_role(VEHICLE), system.by_role(JOINT)
    return [(v.name, n, f"{VEHICLE}.{n}") for n in RESULT_OUTPUTS[VEHICLE]] + \
           [(j.name, n, f"{JOINT}.{n}") for n in RESULT_OUTPUTS[JOINT]]


def _grid(system, step, stop, force=False):
    """(step in ns, number of steps) of a run of ``system``, after checking them: finite and
    positive, a step of whole nanoseconds (libcosim) no longer than the run, at least
    `scenario.MIN_EXCHANGES` exchanges while a tire patch is on the joint (the scenario the archive
    describes), and the recorded samples within `plan.MAX_HISTORY_BYTES` unless ``force``."""
    from master.run.plan import MAX_HISTORY_BYTES
    from master.inputs.scenario import ParameterError, check_exchanges

    step = system.step if step is None else step
    stop = system.stop_time if stop is None else stop
    if step is None or stop is None:
        raise SspError(f"{system.path.name}: give the communication step and stop time "
                       "(the SSD's DefaultExperiment has none)")
    for name, value in (("--step", step), ("--stop", stop)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise SspError(f"{name} = {value!r} s: it must be a finite number > 0")
    if step > stop:
        raise SspError(f"--step = {step!r} s is longer than the run (--stop = {stop!r} s)")
    if step < 1e-9:
        raise SspError(f"--step = {step!r} s: it must be at least 1e-9 s (libcosim counts whole nanoseconds)")
    try:
        sc = scenario_from_ssp(system)
        for kmh in (sc.speed_kmh,):
            check_exchanges(sc, step, "--step", kmh)
    except ParameterError as exc:
        raise SspError(f"{system.path.name}: {exc}") from None
    step_ns = int(round(step * 1e9))
    n = int(math.ceil(stop / step - 1e-9))
    size = n * 8 * (1 + len(_recorded(system)))
    if size > MAX_HISTORY_BYTES and not force:
        raise SspError(f"run too large: {n:,} steps of {step:g} s to {stop:g} s record {size / 2**30:.3g} GiB, more "
                       f"than the limit of {MAX_HISTORY_BYTES / 2**30:g} GiB; shorten --stop or lengthen --step")
    return step_ns, n


def run_libcosim(path, step=None, stop=None, check=True, force=False, progress=None):
    """Run an SSP archive in libcosim (fixed-step Jacobi, inputs held); record every step.

    ``step`` [s] (rounded to whole ns) and ``stop`` [s] default to the SSD's DefaultExperiment;
    the run takes ceil(stop / step) steps, `CHUNK` per call, with Ctrl-C checked between calls
    (SIGINT only sets a stop request meanwhile, `master.process.interrupt`: the FMUs run in this
    interpreter).  ``progress``: a sink (`master.process.progress`) or None.
    """
    import libcosimpy.CosimExecution  # noqa: F401  (fails here, before any work, if libcosim is missing)

    system = _system(path, check)
    step_ns, n = _grid(system, step, stop, force)
    with interrupt.deferred_sigint() as stop_request:
        return _run_libcosim(path, system, step_ns, n, _Sink(progress), stop_request)


class _Sink:
    """A progress sink or nothing (`master.process.progress`)."""

    def __init__(self, sink):
        self.sink = sink

    def phase(self, name, total=None):
        if self.sink is not None:
            self.sink.phase(name, total)

    def update(self, t):
        if self.sink is not None:
            self.sink.update(t)

    def close(self):
        if self.sink is not None:
            self.sink.close()


def _run_libcosim(path, system, step_ns, n, progress, stop_request):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)  # its warnings: e.g. a set (of another archive) naming what a component lacks
    t_load = time.perf_counter()
    progress.phase("libcosim: loading the FMUs")
    try:
        ex = CosimExecution.from_ssp_file(str(Path(path).resolve()), step_size=step_ns)
    except AssertionError:
        from libcosimpy._internal import get_last_error_message
        raise SspRunError(f"libcosim could not load {path}: {get_last_error_message()}") from None
    # a time-series observer exposes only the variables it records (a last-value observer reads
    # every output at every step, also the joint's bearing forces that are computed on request)
    obs = CosimObserver.create_time_series(buffer_size=n + 16)
    ex.add_observer(obs)
    index = {info.name.decode(): info.index for info in ex.slave_infos()}
    refs = {}
    recorded = _recorded(system)
    for slave, var, _ in recorded:
        if slave not in refs:
            refs[slave] = {v.name.decode(): v.reference for v in ex.slave_variables(index[slave])}
        obs.start_time_series(index[slave], refs[slave][var], CosimVariableType.REAL)
    t0 = time.perf_counter()
    load = t0 - t_load
    progress.phase("libcosim", n * step_ns * 1e-9)
    done = 0
    while done < n:
        k = min(CHUNK, n - done)
        if not ex.step(k):
            from libcosimpy._internal import get_last_error_message
            raise SspRunError(f"libcosim failed before t = {(done + k) * step_ns * 1e-9:g} s: "
                              f"{get_last_error_message()}")
        done += k
        progress.update(done * step_ns * 1e-9)
        if stop_request.requested:
            break
    progress.close()
    wall = time.perf_counter() - t0
    ex.stop()
    t_read = time.perf_counter()
    stopped, n = done < n, done
    rec = np.empty((n, len(recorded)))
    for k, (slave, var, _) in enumerate(recorded):
        times, steps, samples = obs.time_series_real_samples(index[slave], refs[slave][var], from_step=1,
                                                            sample_count=n)
        if len(samples) != n or steps[0] != 1 or steps[-1] != n:
            raise SspRunError(f"libcosim recorded {len(samples)} samples of {slave}.{var}, expected {n}")
        rec[:, k] = samples
    t = np.arange(1, n + 1) * (step_ns * 1e-9)
    return SspResult("libcosim", t, {key: rec[:, k] for k, (_, _, key) in enumerate(_recorded(system))}, wall,
                     stopped, {"load_s": load, "steps_s": wall, "read_s": time.perf_counter() - t_read})


def fmpy_parameter_set(system: SspSystem):
    """The archive's bound parameters as the `fmpy.ssp.ssd.ParameterSet` that `simulate_ssp` wants.

    fmpy's runner does not apply the SSD's ParameterBindings itself: it takes one set with
    hierarchical names (``vehicle.B``).  Names a component does not have are dropped (SSP ignores
    them; fmpy would fail on them), and Boolean values become 1.0/0.0 (fmpy 0.3.32 tests
    ``value != 0.0``, which makes the text "false" true).
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet

    params = []
    for comp in system.components.values():
        variables = comp.variables
        for name, (typ, text) in comp.parameters.items():
            v = variables.get(name)
            if v is None or v.causality not in ("parameter", "input"):
                continue
            value = _parse_value(v.type, text, f"component {comp.name!r}: parameter {name!r}")
            if v.type == "Boolean":
                value = 1.0 if value else 0.0
            params.append(Parameter(name=f"{comp.name}.{name}", type=v.type, value=value))
    return ParameterSet(name="scenario", parameters=params)


class _Stopped(Exception):
    """Ctrl-C between two of fmpy's steps."""


def run_fmpy(path, step=None, stop=None, check=True, force=False, progress=None):
    """Run an SSP archive with ``fmpy.ssp.simulation.simulate_ssp`` (Jacobi, inputs held).

    fmpy starts every connector at 0.0 instead of the FMUs' start values: over the first step the
    joint sees wheel paths x_<W> = 0 and zero forces and the vehicle zero beam inputs.  Both
    FMUs start at rest and the tires start on the approach deck (the scenario requires d_in >= r0),
    so the joint's state stays exactly zero over that step whatever x it is given, and from the
    second step on every input is the partner's real output.  fmpy's clock is a running sum
    (``time += step``), so the times passed to doStep drift from n h by round-off (1e-14 s here;
    the FMUs accept a communication point within a relative 1e-9 of their own).  The returned
    times are the ends of the steps (fmpy labels each row with the step's start).
    """
    from fmpy.ssp.simulation import simulate_ssp

    import fmpy.ssp.simulation as fmpy_ssp

    system = _system(path, check)
    step_ns, n = _grid(system, step, stop, force)
    h = step_ns * 1e-9
    for slave, var, _ in _recorded(system):  # fmpy records connectors only
        if var not in system.components[slave].connectors:
            raise SspError(f"{system.path.name}: component {slave!r} declares no connector {var!r}; fmpy's runner "
                           f"records only connectors (declare {', '.join(RESULT_OUTPUTS[system.components[slave].role])})")
    # fmpy's loop has no hook: its module-level do_step is wrapped for the duration of the run, to show
    # the progress and to stop between two steps on Ctrl-C (then the FMUs are freed here: fmpy would not)
    original = fmpy_ssp.do_step
    components = {}
    count = [0]
    progress = _Sink(progress)
    stop_request = interrupt.StopRequest()

    def do_step(component, time_, step_size):
        components[id(component)] = component
        original(component, time_, step_size)
        if len(components) == len(system.components) and component is list(components.values())[-1]:
            count[0] += 1
            progress.update(time_ + step_size)
            if stop_request.requested:
                raise _Stopped

    t0 = time.perf_counter()
    progress.phase("fmpy", n * h)
    fmpy_ssp.do_step = do_step
    try:
        with interrupt.deferred_sigint(stop_request):
            res = simulate_ssp(str(path), start_time=0.0, stop_time=(n - 0.5) * h, step_size=h,
                               parameter_set=fmpy_parameter_set(system))
    except _Stopped:
        for component in components.values():
            try:
                component.fmu.terminate()
                component.fmu.freeInstance()
            except Exception:  # noqa: BLE001 - freeing what fmpy left
                pass
        progress.close()
        empty = np.empty(0)
        return SspResult("fmpy", empty, {key: empty for _, _, key in _recorded(system)}, time.perf_counter() - t0,
                         True, {"steps_s": time.perf_counter() - t0}, count[0])
    except Exception as exc:  # noqa: BLE001 - fmpy raises plain exceptions
        raise SspRunError(f"fmpy's SSP runner failed on {path}: {exc}") from None
    finally:
        fmpy_ssp.do_step = original
    progress.close()
    wall = time.perf_counter() - t0
    values = {key: np.asarray(res[f"{slave}.{var}"], float) for slave, var, key in _recorded(system)}
    return SspResult("fmpy", np.asarray(res["time"], float) + h, values, wall, False, {"steps_s": wall})
