"""The native joint FMUs (issue 25): the PythonFMU joint's results without Python, for any joint design.

Tolerances.  The native joint steps with the compiled kernel the PythonFMU joint runs
(``mbej_fmu/c/kernel.c``) on the same basis; what differs is the order of the sums that make its rows
(``mbej_fmu/c/joint.c``: plain loops where numpy calls BLAS), a few units in the last place of each
row (3e-14 of each output family's largest magnitude, `test_a_design_fmu_steps_as_the_python_stepper_does`).
Through a crossing the vehicle's contact (a Newton solve on each tire's belt) feeds that round-off back.
Measured on the basic crossing, against the largest magnitude of each: the peaks μ and IM are read
from (peak tire forces 8e-15 relative, each CB's largest deflection 4e-15), each weld's extreme
stresses within 8e-13 of the crossing's largest weld stress, its stress range 8e-13 relative (the
weld rows' static share of the truncated modes is a difference of two flexibilities, K^-1 solved in
another order: 2e-13 on its own), the joint's histories (y_mon 5e-15, F_beam 2e-14, sigma 8e-13)
and the wheel displacements (4e-14); the vehicle's contact quantities grow most in the free
vibration after the joint: tire forces 2.9e-12, patch 1.5e-12, wheel accelerations 1.2e-11.  Bounds:
the issue's 1e-12 for the peaks, the weld stresses and the joint's histories, 5e-11 (four times the
largest measured) for the vehicle's contact histories; a real difference (a wrong row, step or force)
moves them by far more.
The C master couples the FMUs as libcosim does (fixed step, plain Jacobi), so their peaks agree to
round-off: 1e-9, the issue's bound.
"""
from __future__ import annotations

import shutil
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmu_build.native_joint import design_fmu, export_joint_fmu
from mbej_fmu import basis_file
from mbej_fmu.interface import INTERFACE
from mbej_fmu.model import MBEJModel, ModalStepper, modal_stepper
from mbej_fmu.params import MBEJParams

HERE = Path(__file__).resolve().parent
TOL = 1e-12
VEHICLE_TOL = 5e-11
WHEELS = ("FL", "FR", "RL", "RR")


def _scenario():
    from master.cli import make_parser, scenario_input
    return scenario_input(make_parser().parse_args(["run"])).build()


def _crossing(vehicle, joint, fatigue=True):
    from master.engines.cosim import CoSimulation, CosimOptions
    h = CoSimulation(CosimOptions(), {"vehicle": vehicle, "mbej": joint}, weld_stresses=fatigue).run(_scenario())
    assert h.error is None, h.error
    return h


def _assert_same_crossing(h, ref):
    """μ's and IM's peaks and the weld stresses to TOL; the histories to their bounds (module docstring)."""
    np.testing.assert_array_equal(h.t, ref.t)
    rel = lambda a, b: (np.abs(a - b) / np.abs(b)).max()  # noqa: E731
    assert rel(h.F_tire.max(axis=0), ref.F_tire.max(axis=0)) <= TOL               # the peak tire forces (μ)
    assert rel((-h.y_mon).max(axis=0), (-ref.y_mon).max(axis=0)) <= TOL           # each CB's peak deflection (IM)
    if ref.sigma is not None:
        scale = np.abs(ref.sigma).max()
        for f in (np.max, np.min):                                                # each weld's extreme stresses
            assert np.abs(f(h.sigma, axis=0) - f(ref.sigma, axis=0)).max() <= TOL * scale
        span = lambda s: s.max(axis=0) - s.min(axis=0)  # noqa: E731
        assert rel(span(h.sigma), span(ref.sigma)) <= TOL                          # each weld's stress range
    for name, bound in (("y_mon", TOL), ("F_beam", TOL), ("sigma", TOL), ("y_w", TOL), ("F_tire", VEHICLE_TOL),
                        ("a_patch", VEHICLE_TOL), ("acc_w", VEHICLE_TOL)):
        a, b = getattr(h, name), getattr(ref, name)
        if a is None and b is None:
            continue
        scale = np.abs(b).max()
        assert scale > 0 and np.abs(a - b).max() <= bound * scale, (name, np.abs(a - b).max() / scale)


@pytest.fixture(scope="module")
def reference_crossing(native_fmus, fmus_built):
    """The basic crossing with the native vehicle and the PythonFMU joint, weld stresses recorded."""
    return _crossing(native_fmus["fmi2"], fmus_built["mbej"])


@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_the_native_joint_gives_the_pythonfmu_joints_crossing(version, native_joint, native_fmus, reference_crossing):
    h = _crossing(native_fmus["fmi2"], native_joint[version])
    _assert_same_crossing(h, reference_crossing)
    h.y_mon = h.y_mon * (1 + 3e-12)   # the criterion can fail: deflections 3e-12 off are caught
    with pytest.raises(AssertionError):
        _assert_same_crossing(h, reference_crossing)


def test_the_native_joint_with_the_pythonfmu_vehicle(native_joint, fmus_built):
    h = _crossing(fmus_built["vehicle"], native_joint["fmi2"], fatigue=False)
    ref = _crossing(fmus_built["vehicle"], fmus_built["mbej"], fatigue=False)
    _assert_same_crossing(h, ref)


# ------------------------------------------------------------------------------------------ in fmpy
class Joint:
    """A native (or PythonFMU) joint FMU stepped by hand through fmpy, with its log kept."""

    def __init__(self, path, name="joint"):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(path))
        self.log = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, instanceName=name,
                             modelIdentifier=self.md.coSimulation.modelIdentifier)

    def start(self, **params):
        self.fmu.instantiate(loggingOn=True, callbacks=None)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in params.items():
            self.fmu.setReal([self.vr[k]], [v])
        self.fmu.exitInitializationMode()
        return self

    def outputs(self):
        return np.array(self.fmu.getReal([self.vr[r.name] for r in INTERFACE.outputs]))

    def set_forces(self, F):
        self.fmu.setReal([self.vr[f"F_{W}_{i}"] for W in WHEELS for i in range(1, 6)], list(np.ravel(F)))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def _stepper_outputs(s, n_xb):
    """The PythonFMU joint's outputs in the interface's order, from a ModalStepper."""
    FH, F0 = s.bearing_forces()
    pad = lambda a: np.vstack([a, np.zeros((10 - n_xb, a.shape[1]))])  # noqa: E731
    return np.concatenate([s.y.ravel(), s.ydot.ravel(), s.y_monitor, pad(FH).ravel(), pad(F0).ravel(),
                           pad(s.weld_moments()).ravel(), pad(s.weld_stresses()).ravel()])


def _blocks_agree(nat, ref):
    """Each output family within TOL of its largest magnitude."""
    start = 0
    for size in (20, 20, 5, 50, 20, 50, 50):
        a, b = nat[start:start + size], ref[start:start + size]
        assert np.abs(a - b).max() <= TOL * np.abs(b).max(), (start, np.abs(a - b).max() / np.abs(b).max())
        start += size


def test_a_design_fmu_steps_as_the_python_stepper_does(native_joint, tmp_path):
    """Another design (gap 80 mm, k1 40 kN/mm, 8 crossbeams), made from the default FMU's binaries: any
    step, new wheel paths, every output family against `ModalStepper` in numpy."""
    p = MBEJParams(B=0.08, k1=4e7, n_xb=8)
    path = design_fmu(p, native_joint["fmi2"])
    assert path.parent.name == "designs" and design_fmu(p, native_joint["fmi2"]) == path  # made once, reused
    j = Joint(path).start(x_monitor=5.0, dt=5e-5)
    x = np.array([INTERFACE.by_name[f"x_{W}"].start for W in WHEELS])
    s = modal_stepper(MBEJModel(p), 5e-5, x, 5.0, impl="python")
    rng = np.random.default_rng(7)
    t = 0.0
    for k, h in enumerate([2e-4] * 30 + [1.234e-4, 5e-5, 7e-4] * 5):
        F = np.zeros(20)
        F[rng.integers(0, 20, 4)] = rng.uniform(0, 5e4, 4)
        j.set_forces(F)
        j.fmu.doStep(t, h)
        t += h
        if abs(h / 5e-5 - round(h / 5e-5)) > 1e-9:   # the FMU's split of a step (TableSlave._split)
            s.step_h(F.reshape(4, 5), h)
        else:
            s.step_n(F.reshape(4, 5), round(h / 5e-5))
        if k == 20:   # the paths move: the rows follow at once, the state is kept
            x = np.array([3.3, 7.9, 6.1, 7.7])
            j.fmu.setReal([j.vr[f"x_{W}"] for W in WHEELS], list(x))
            s.set_wheel_paths(x)
        _blocks_agree(j.outputs(), _stepper_outputs(s, p.n_xb))
    j.close()


def test_each_lazy_group_read_alone_gives_the_bits_of_all_read_at_once(native_joint):
    """The weld stresses and moments, and the bearing forces, are computed only for the group a get asks
    for (mbej_fmu/layout.py LAZY_GROUP): read one group, then the other, then all, after each step and
    after a state set back; the same bits as all read at once by a second instance."""
    a, b = Joint(native_joint["fmi2"], "a").start(), Joint(native_joint["fmi2"], "b").start()
    groups = [[r.name for r in INTERFACE.outputs if r.source[0] in keys] for keys in (("sigma",), ("M",),
                                                                                      ("F_H", "F_box"))]
    rng = np.random.default_rng(3)
    saved, n = None, 0
    for k in range(12):
        F = np.zeros(20)
        F[rng.integers(0, 20, 4)] = rng.uniform(0, 5e4, 4)
        for j in (a, b):
            j.set_forces(F)
            j.fmu.doStep(n * 2e-4, 2e-4)
        n += 1
        if k == 5:
            saved = (a.fmu.getFMUstate(), b.fmu.getFMUstate(), n)
        if k == 9:   # back to step 5's state: every group stale again
            a.fmu.setFMUstate(saved[0])
            b.fmu.setFMUstate(saved[1])
            n = saved[2]
        whole = b.outputs()
        order = groups if k % 2 else groups[::-1]
        alone = {n: v for names in order for n, v in zip(names, a.fmu.getReal([a.vr[n] for n in names]))}
        assert np.array_equal(a.outputs(), whole)
        assert np.array_equal([alone[r.name] for r in INTERFACE.outputs if r.name in alone],
                              [v for r, v in zip(INTERFACE.outputs, whole) if r.name in alone])
    assert np.abs(whole).max() > 0
    for j in (a, b):
        j.close()


def test_fixed_parameters_refuse_another_value_and_name_the_command(native_joint, capsys):
    j = Joint(native_joint["fmi2"])
    j.fmu.instantiate(loggingOn=True)
    with pytest.raises(Exception, match="status 3"):
        j.fmu.setReal([j.vr["k1"]], [7e7])
    out = capsys.readouterr().out
    assert "parameter k1 is fixed at 6e+07 N/m" in out and "mbej-cosim export-fmu" in out and "7e+07 refused" in out
    j.fmu.setReal([j.vr["k1"]], [6e7])                  # its own value is accepted
    j.fmu.setReal([j.vr["W_Z"], j.vr["dt"]], [5e-5, 2.5e-5])  # the tunable ones take any value
    j.fmu.setupExperiment(startTime=0.0)
    j.fmu.enterInitializationMode()
    j.fmu.exitInitializationMode()
    j.close()


def _patched(src, dest, edit):
    """A copy of the FMU ``src`` whose basis file is ``edit(bytes)``."""
    name = f"resources/{basis_file.FILE_NAME}"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, edit(data) if item.filename == name else data)
    return dest


def _resealed(data):
    return data[:-4] + struct.pack("=I", zlib.crc32(data[:-4]))


@pytest.mark.parametrize("edit, message", [
    (lambda d: d[:1000] + bytes([d[1000] ^ 1]) + d[1001:], "checksum does not match"),
    (lambda d: d[:-100], "truncated or damaged"),
    (lambda d: _resealed(d[:16] + struct.pack("=I", 99) + d[20:]), "model version 99"),
    (lambda d: _resealed(d[:40] + b"{another-fmu}".ljust(128, b"\0") + d[168:]), "resources do not belong together"),
    (lambda d: b"PK" + d[2:], "no MBEJBSIS header"),
], ids=["damaged", "truncated", "other-model-version", "foreign", "not-a-basis"])
def test_a_damaged_foreign_or_other_version_basis_is_refused(native_joint, tmp_path, capsys, edit, message):
    j = Joint(_patched(native_joint["fmi2"], tmp_path / "bad.fmu", edit))
    with pytest.raises(Exception):
        j.fmu.instantiate(loggingOn=True)
    assert message in capsys.readouterr().out


def test_states_roundtrip_and_another_designs_state_is_refused(native_joint, capsys):
    j = Joint(native_joint["fmi2"]).start()
    F = np.zeros(20)
    F[[2, 13]] = (4e4, 3e4)
    j.set_forces(F)
    for k in range(10):
        j.fmu.doStep(k * 2e-4, 2e-4)
    state = j.fmu.getFMUstate()
    blob = j.fmu.serializeFMUstate(state)
    steps = [2e-4, 1.5e-4, 1.5e-4, 2e-4, 1.5e-4, 1.5e-4]
    times = 10 * 2e-4 + np.concatenate([[0.0], np.cumsum(steps)[:-1]])

    def go():
        out = []
        for t, h in zip(times, steps):
            j.fmu.doStep(t, h)
            out.append(j.outputs())
        return out
    first = go()
    j.fmu.setFMUstate(j.fmu.deSerializeFMUstate(blob))
    again = go()
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)   # bit for bit, the lazy outputs too
    other = Joint(design_fmu(MBEJParams(B=0.07), native_joint["fmi2"]), "other").start()
    with pytest.raises(Exception):
        other.fmu.deSerializeFMUstate(blob)
    assert "another joint basis" in capsys.readouterr().out
    other.close()
    j.close()


def test_several_instances_share_nothing(native_joint):
    a, b = Joint(native_joint["fmi2"], "a").start(), Joint(native_joint["fmi2"], "b").start()
    solo = Joint(native_joint["fmi2"], "solo").start()
    Fa, Fb = np.full(20, 1e4), np.zeros(20)
    Fb[7] = 6e4
    outs = []
    for k in range(20):
        a.set_forces(Fa), b.set_forces(Fb), solo.set_forces(Fa)
        for f in (a, b, solo):
            f.fmu.doStep(k * 2e-4, 2e-4)
        outs.append((a.outputs(), solo.outputs(), b.outputs()))
    for oa, osolo, ob in outs:
        np.testing.assert_array_equal(oa, osolo)
        assert not np.array_equal(oa, ob)
    for f in (a, b, solo):
        f.close()


_MISUSE = r"""
import ctypes, sys
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="x")
f.instantiate()
c, lib = f.component, f.dll
lib.fmi2FreeInstance(c)
lib.fmi2FreeInstance(c)                                  # freed twice: nothing
lib.fmi2DoStep.restype = ctypes.c_int
print("doStep", lib.fmi2DoStep(c, ctypes.c_double(0.0), ctypes.c_double(2e-4), 1))
lib.fmi2Terminate.restype = ctypes.c_int
print("terminate", lib.fmi2Terminate(ctypes.c_void_p(12345)))   # not an instance at all
print("null", lib.fmi2Terminate(None))
"""


@pytest.mark.parametrize("which", ["joint", "vehicle"])
def test_a_freed_or_foreign_instance_gets_an_error_not_a_crash(which, native_joint, native_fmus, tmp_path):
    path = native_joint["fmi2"] if which == "joint" else native_fmus["fmi2"]
    run = subprocess.run([sys.executable, "-c", _MISUSE, str(path)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["doStep", "3", "terminate", "3", "null", "3"]


def test_a_step_too_short_to_advance_is_refused_and_the_instance_goes_on(native_joint, capsys):
    j = Joint(native_joint["fmi2"]).start()
    j.set_forces(np.full(20, 1e4))
    j.fmu.doStep(0.0, 2e-4)
    before = j.outputs()
    with pytest.raises(Exception, match="status 3"):
        j.fmu.doStep(2e-4, 1e-300)
    assert "too short to advance" in capsys.readouterr().out
    np.testing.assert_array_equal(j.outputs(), before)
    j.fmu.doStep(2e-4, 2e-4)    # not failed: the next step runs
    j.close()


def test_fmutool_finds_no_error(native_joint):
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    if not Path(fmutool).exists():
        pytest.skip("fmu-manipulation-toolbox is not installed")
    for path in (native_joint["fmi2"], native_joint["fmi3"]):
        run = subprocess.run([fmutool, "-input", str(path), "-check"], capture_output=True, text=True, timeout=600)
        assert run.returncode == 0 and "Error" not in run.stdout + run.stderr, run.stdout + run.stderr


def test_export_fmu_writes_a_design_that_validates(native_joint, tmp_path):
    from fmpy.validation import validate_fmu
    out = export_joint_fmu(MBEJParams(B=0.07), tmp_path / "j70.fmu", native_joint["fmi3"])
    assert validate_fmu(str(out)) == []
    md = read_model_description(str(out))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert starts["B"] == 0.07 and md.fmiVersion == "3.0"
    with zipfile.ZipFile(out) as z:
        assert f"resources/{basis_file.FILE_NAME}" in z.namelist()


def test_outputs_are_valid_in_initialization_mode(native_joint):
    """As the PythonFMU joint: in Initialization Mode every output (the lazy ones too) reads the state at
    rest, zeros, with the parameters set so far; a wheel path out of the beam is refused there."""
    j = Joint(native_joint["fmi2"])
    j.fmu.instantiate(loggingOn=True)
    j.fmu.setupExperiment(startTime=0.0)
    j.fmu.enterInitializationMode()
    out = j.outputs()
    assert out.shape == (len(INTERFACE.outputs),) and np.all(out == 0.0)
    j.fmu.setReal([j.vr["x_FL"]], [13.0])
    with pytest.raises(Exception, match="status 3"):
        j.fmu.getReal([j.vr["y_beam_FL_1"]])
    j.fmu.setReal([j.vr["x_FL"]], [5.0])
    j.fmu.exitInitializationMode()
    j.close()


def test_a_design_without_a_native_fmu_fails_its_crossing_with_the_reason(native_fmus, monkeypatch):
    """Where no native FMU can be made for a crossing's design (a basis the diagonal form cannot take),
    the crossing fails with the reason and the way out; nothing raises (a study goes on)."""
    from master.run.fmus import JointForDesigns
    from master.engines.cosim import CoSimulation, CosimOptions

    def refuse(self, p):
        raise ValueError("the joint design's reduced state matrix is not diagonalisable well enough")
    monkeypatch.setattr(JointForDesigns, "for_design", refuse)
    h = CoSimulation(CosimOptions(), {"vehicle": native_fmus["fmi2"], "mbej": JointForDesigns("unused.fmu")}).run(
        _scenario())
    assert "not diagonalisable" in h.error and "--joint-fmu fmus/mbej.fmu" in h.error and len(h.t) == 0


ROWS_DIGEST = """
import hashlib, numpy as np
from mbej_fmu import basis_file
from mbej_fmu.params import MBEJParams
a, _ = basis_file.arrays_of(MBEJParams())
print(hashlib.sha256(b"".join(np.ascontiguousarray(a[k]).tobytes() for k in sorted(a))).hexdigest())
"""


def test_the_resources_do_not_depend_on_the_building_process_s_blas_threads():
    """The weld rows (a product and a Cholesky solve) gave other bits on two BLAS threads than on one: the
    native joint's stresses moved by 1e-12 between two builds of the same sources."""
    import os
    digests = {n: subprocess.run([sys.executable, "-c", ROWS_DIGEST], capture_output=True, text=True, check=True,
                                 env=dict(os.environ, OPENBLAS_NUM_THREADS=str(n), OMP_NUM_THREADS=str(n))).stdout
               for n in (1, 2)}
    assert digests[1] == digests[2] and len(digests[1].strip()) == 64
