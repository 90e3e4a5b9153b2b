"""The joint's compiled kernel (mbej_fmu/c/kernel.c) against the numpy reference (issue 21).

The kernel computes what `ModalStepper` computes with the sums in another order (its own, fixed;
numpy's is OpenBLAS's, chosen by the CPU).  Bound for every output over a whole crossing: 1e-13 of
the largest magnitude of that output.  Why: each output is a sum over 610 state components whose
terms cancel to about a tenth of their magnitudes, so a reordering moves it by some 1e-15 of the
output (the eps of 610 partial sums), and the state's own round-off is carried by the undamped
modes (|adv| = 1) from step to step, a random walk over the crossing's ~1.1e4 steps (sqrt ~ 100);
together ~1e-14 at most; measured 5.7e-16 (y_monitor) to 3.0e-15 (ydot), printed by the test.  A wrong term (a
skipped force that is not 0, a row off by one, the flush hitting a live coordinate) is 1e-6 and
more (the check below shows that such a change is caught).

The session builds the kernel when the source tree has none (tests/conftest.py); without a
compiler these tests are skipped and the numpy path runs everywhere.
"""
from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario
from cosim_common.ckernel import KernelBuild
from mbej_fmu import kernel, kernel_build
from mbej_fmu.compiled import CompiledModalStepper
from mbej_fmu.model import MBEJModel, ModalStepper, modal_stepper
from mbej_fmu.params import N_CB, MBEJParams

RTOL = 1e-13   # relative to the largest magnitude of each output (module docstring)
X_WHEELS = np.array([5.93, 7.93, 6.0, 7.86])  # FL, FR, RL, RR paths for x_LR = 6 m [m]

needs_kernel = pytest.mark.skipif(not kernel.status()["available"],
                                  reason=f"no compiled joint kernel: {kernel.status()['reason']}")


@pytest.fixture(scope="module")
def default_model():
    return MBEJModel(MBEJParams())


@pytest.fixture(scope="module")
def crossing():
    """The basic crossing's scenario and the force each joint step of the monolithic engine holds
    (the Adams-Bashforth mean 1.5 F_n - 0.5 F_n-1 of the recorded contact forces, master/engines/monolithic.py)."""
    sc = build_scenario()
    kernel.set_default("python")
    try:
        h = Monolithic().run(sc)
    finally:
        kernel.set_default(None)
    assert h.ok, h.error
    F = h.F_beam[:-1].copy()
    F[1:] = 1.5 * h.F_beam[1:-1] - 0.5 * h.F_beam[:-2]
    return sc, F


OUTPUTS = ("y", "ydot", "y_monitor", "M", "F_H", "sigma")


def _read(s):
    return (s.y, s.ydot, s.y_monitor, s.weld_moments(), s.weld_bearing_forces(), s.weld_stresses())


def _run(stepper, forces, n=1):
    """Every output after every step (``step``, or ``step_n(F, n)`` with each n-th force)."""
    out = {k: [] for k in OUTPUTS}
    for F in forces[::n]:
        stepper.step(F) if n == 1 else stepper.step_n(F, n)
        for k, v in zip(OUTPUTS, _read(stepper)):
            out[k].append(np.array(v))
    return {k: np.array(v) for k, v in out.items()}


def _worst(a, b):
    """Largest difference of each output relative to its largest magnitude."""
    return {k: float(np.abs(a[k] - b[k]).max() / np.abs(a[k]).max()) for k in OUTPUTS}


@needs_kernel
@pytest.mark.parametrize("n", [1, 2], ids=["step", "step_n 2 (the FMU's communication step)"])
def test_a_whole_crossing_equals_numpy(default_model, crossing, n):
    sc, forces = crossing
    args = (default_model, sc.internal_step, sc.x_wheels, sc.monitor)
    ref = _run(modal_stepper(*args, impl="python"), forces, n)
    got = _run(modal_stepper(*args, impl="c"), forces, n)
    worst = _worst(ref, got)
    loaded = np.mean([np.count_nonzero(F) for F in forces])
    print(f"\n{len(forces) // n} steps of {n} dt, {loaded:.1f} of 20 forces non-zero on average: "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()) + f" (bound {RTOL:.0e})")
    assert all(v <= RTOL for v in worst.values()), worst
    assert all(np.abs(ref[k]).max() > 0 for k in OUTPUTS)   # every output was exercised
    # the bound catches a wrong term: one force off by 1e-6 relative at a single step
    wrong = forces.copy()
    i = int(np.argmax(np.abs(forces[::n]).sum(axis=(1, 2)))) * n   # a force that is held
    wrong[i][np.unravel_index(np.argmax(np.abs(forces[i])), forces[i].shape)] *= 1 + 1e-6
    bad = _run(modal_stepper(*args, impl="c"), wrong, n)
    assert max(_worst(ref, bad).values()) > 100 * RTOL


@needs_kernel
def test_the_dense_form_equals_numpy():
    """method="dense" (the real transition, for a badly conditioned eigenbasis): its steps, n-step
    and any-length transitions and outputs in the kernel, against numpy (coarse mesh, 1.5 kHz)."""
    model = MBEJModel(MBEJParams(n_el_cb=2, n_el_xb=1))
    a = modal_stepper(model, 5e-5, X_WHEELS, 6.0, f_cut=1500.0, method="dense", impl="python")
    b = modal_stepper(model, 5e-5, X_WHEELS, 6.0, f_cut=1500.0, method="dense", impl="c")
    assert b.method == "dense" and isinstance(b, CompiledModalStepper)
    rng = np.random.default_rng(3)
    ref, got = {k: [] for k in OUTPUTS}, {k: [] for k in OUTPUTS}
    for k in range(400):
        F = np.zeros((4, N_CB))
        if k < 300:
            F[2, k % N_CB], F[3, (k + 1) % N_CB] = rng.uniform(1e4, 5e4, 2)
        for s in (a, b):
            if k % 3 == 0:
                s.step(F)
            elif k % 3 == 1:
                s.step_n(F, 3)
            else:
                s.step_h(F, 1.3e-4)
        for out, s in ((ref, a), (got, b)):
            for name, v in zip(OUTPUTS, _read(s)):
                out[name].append(np.array(v))
    worst = _worst({k: np.array(v) for k, v in ref.items()}, {k: np.array(v) for k, v in got.items()})
    assert all(v <= RTOL for v in worst.values()), worst


@needs_kernel
@pytest.mark.parametrize("mesh, f_cut, method", [((8, 2), 4000.0, "diag"), ((8, 2), 2000.0, "diag"),
                                                 ((2, 1), 1500.0, "dense")])
def test_both_implementations_of_the_products_give_the_same_bits(crossing, mesh, f_cut, method):
    """The AVX2 + FMA products and the scalar fma() ones sum in one order: the same bits.  Three
    state sizes (610, 430 and the dense form's) so that every remainder loop runs; crossing forces
    (a few non-zero), then forces on every wheel and beam."""
    sc, forces = crossing
    model = MBEJModel(MBEJParams(n_el_cb=mesh[0], n_el_xb=mesh[1]))
    rng = np.random.default_rng(7)
    history = np.concatenate([forces[1000:2500], rng.uniform(0, 5e4, (200, 4, N_CB))])
    lib = kernel.library()
    runs = []
    for mode in (2, 3):   # 2: scalar from now on, 3: back to the CPU's
        lib.mbej_joint_cpu(mode)
        try:
            s = modal_stepper(model, sc.internal_step, sc.x_wheels, sc.monitor, f_cut=f_cut, method=method, impl="c")
            runs.append(_run(s, history))
        finally:
            lib.mbej_joint_cpu(3)
    print(f"\nstate of {s._z.view(float).size} doubles ({s.method})")
    assert s.method == method
    for k in OUTPUTS:
        assert runs[0][k].tobytes() == runs[1][k].tobytes(), k


@needs_kernel
def test_a_free_decay_is_flushed_like_numpy(default_model):
    """The flush of coordinates below TINY every FLUSH_EVERY steps (stepper.py) runs in the kernel:
    after a long free decay no state component is subnormal, and a stepper that never flushes does
    have some (so the check can fail)."""
    F = np.zeros((4, N_CB))
    F[2, 0], F[3, 1] = 5e4, 4e4
    a = modal_stepper(default_model, 3e-4, X_WHEELS, 6.0, impl="c")
    b = modal_stepper(default_model, 3e-4, X_WHEELS, 6.0, impl="c")
    b.FLUSH_EVERY = 10 ** 12
    for s in (a, b):
        for _ in range(20):
            s.step(F)
        for _ in range(6000):
            s.step(np.zeros((4, N_CB)))
    tiny = np.finfo(float).tiny
    zb, za = b._z.view(np.float64), a._z.view(np.float64)
    assert ((zb != 0) & (np.abs(zb) < tiny)).any()
    assert not ((za != 0) & (np.abs(za) < tiny)).any()
    assert np.count_nonzero(za) < np.count_nonzero(zb)


@needs_kernel
def test_state_copies_and_pickles_continue_bit_for_bit(default_model):
    rng = np.random.default_rng(5)
    forces = rng.uniform(0, 5e4, (40, 4, N_CB)) * (rng.uniform(size=(40, 4, N_CB)) < 0.3)
    s = modal_stepper(default_model, 5e-5, X_WHEELS, 6.0, impl="c")
    for F in forces[:20]:
        s.step(F)
    state = s.get_state()
    twins = [copy.deepcopy(s), pickle.loads(pickle.dumps(s))]
    for F in forces[20:]:
        for t in (s, *twins):
            t.step(F)
    for t in twins:
        assert type(t) is CompiledModalStepper
        assert t.y.tobytes() == s.y.tobytes() and t.weld_stresses().tobytes() == s.weld_stresses().tobytes()
    after = s.y.copy()
    s.set_state(state)
    for F in forces[20:]:
        s.step(F)
    assert s.y.tobytes() == after.tobytes()


@needs_kernel
def test_forces_of_any_array_shape_of_20_values_and_no_other(default_model):
    s = modal_stepper(default_model, 5e-5, X_WHEELS, 6.0, impl="c")
    r = modal_stepper(default_model, 5e-5, X_WHEELS, 6.0, impl="c")
    F = np.arange(20.0).reshape(4, N_CB) * 1e3
    s.step(F)
    r.step(list(F.ravel()))
    assert s.y.tobytes() == r.y.tobytes()
    y = s.y
    for bad in (np.ones(N_CB), np.ones((4, N_CB + 1)), 1.0):
        with pytest.raises(ValueError):
            s.step(bad)
    assert s.y.tobytes() == y.tobytes() and s.n_steps == 1
    first = s.y
    s.step(F)
    assert first.tobytes() == y.tobytes()   # a read is not overwritten by the next step


def test_selection_by_argument_switch_and_environment(default_model, monkeypatch):
    monkeypatch.delenv(kernel.ENV, raising=False)
    args = (default_model, 5e-5, X_WHEELS, 6.0)
    assert type(modal_stepper(*args, impl="python")) is ModalStepper
    monkeypatch.setenv(kernel.ENV, "python")
    assert modal_stepper(*args).impl == "python"
    monkeypatch.setenv(kernel.ENV, "bogus")
    with pytest.raises(ValueError, match=kernel.ENV):
        modal_stepper(*args)
    monkeypatch.setenv(kernel.ENV, "auto")
    expected = "c" if kernel.status()["available"] else "python"
    assert modal_stepper(*args).impl == expected
    kernel.set_default("python")   # the module switch wins over the environment
    try:
        monkeypatch.setenv(kernel.ENV, "c")
        assert modal_stepper(*args).impl == "python"
        assert modal_stepper(*args, impl="auto").impl == expected   # the argument wins
    finally:
        kernel.set_default(None)


def test_a_library_of_another_source_or_flags_is_refused(tmp_path):
    """The loader compares the source hash and flags the library records with the build's."""
    if kernel_build.find_compiler() is None:
        pytest.skip("no C compiler")
    other = tmp_path / "_kernel.c"
    other.write_text(kernel_build.SOURCE.read_text() + "\n/* another source */\n")
    lib = KernelBuild(other, "_kernel.so", "test kernel").compile(tmp_path / "_kernel.so")
    with pytest.raises(RuntimeError, match="another source"):
        kernel.KERNEL._open(lib)
    flags = KernelBuild(kernel_build.SOURCE, "_kernel.so", "test kernel", cflags=["-O1", "-fPIC"])
    with pytest.raises(RuntimeError, match="other flags"):
        kernel.KERNEL._open(flags.compile(tmp_path / "_kernel_flags.so"))


@needs_kernel
def test_the_fmu_ships_the_kernel_and_logs_which_runs(fmus_built, tmp_path):
    import zipfile

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi2 import defaultCallbacks

    fmu = str(fmus_built["mbej"])
    with zipfile.ZipFile(fmu) as z:
        shipped = [n for n in z.namelist() if n.startswith("resources/mbej_fmu_") and n.endswith("/_kernel.so")]
    assert len(shipped) == 1, shipped
    md = read_model_description(fmu)
    log = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append(msg.decode()))
    cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, str(tmp_path / "x")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="joint")
    s.instantiate(callbacks=cb, loggingOn=True)
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
    finally:
        s.terminate()
        s.freeInstance()
    assert any("joint stepper: compiled kernel" in m and shipped[0].split("/")[1] in m for m in log), log
