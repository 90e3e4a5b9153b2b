"""The generic pythonfmu slave of an interface table (runtime: shipped in both FMUs).

Storage and call order of a :class:`TableSlave`
-----------------------------------------------
* inputs live in one float vector ``self.u`` (table order), outputs in ``self.y``,
  parameters in the dict ``self.par``; registered getters/setters index into them.
* Initialisation (``_initialise``): build the parameter dataclasses (a ``ValueError`` is
  logged at error level, naming the parameter; no exception leaves the call), build the
  physics, ``_reset()``, read the outputs.  It runs at ``exit_initialization_mode`` and, in
  Initialization Mode, at the first ``getReal`` that reads an output, so that outputs read
  there are the ones initialisation gives (FMI lists them as InitialUnknowns); it runs again
  only if a parameter changed since (the joint's eigen-solution costs ~1 s).  After a failed
  initialisation every ``doStep`` returns fmi2Discard with the same message.
* ``do_step(t, h)``: any h > 0 (``canHandleVariableCommunicationStepSize``): n internal
  steps of dt and, if h is not a multiple of dt, one shorter last step (``_advance(n, last)``).
  ``t`` is checked against the slave's own clock ``t0 + n_done dt + sum of the last steps``
  (an integer count plus a compensated sum, ``cosim_common.clock``: no drift).  Outputs are
  copied into ``self.y`` only if all are finite, otherwise an error is logged, ``False`` is
  returned (pythonfmu reports fmi2Discard) and the instance refuses further steps.
* a slave with direct feedthrough overrides ``_refresh()``; it runs lazily before a
  ``getReal`` when an input was written since the outputs were last computed.
* every call that runs the physics holds the BLAS libraries at one thread
  (``cosim_common.blas_threads``) and gives the host's setting back on return.

Error statuses
--------------
pythonfmu 0.7's ``fmi2SetReal``/``SetInteger``/``SetBoolean`` (and ``GetReal``..., the FMU
state calls) return fmi2OK whenever the Python method returns: its C++ ``SetReal`` is
``void`` and the only other outcome is a Python exception, which it turns into fmi2Fatal
after releasing the instance's Python objects once too often (a double decref: a segfault at
a later collection).  So the slave never raises; a refused call (a fixed parameter set after
initialisation, an output set, a value reference of the wrong type, a state that cannot be
restored) is logged at error level and reported through the FMU's loader
(``fmu_build/fmi_loader/loader.c``, the FMUs' linux64 binary), which returns fmi2Error for that
call: ``fmu_fmi2_report_status``, a per-thread status the loader resets before and reads
after each fmi2 function it forwards (:func:`_status_channel`).  An FMU without the loader
(built without a C compiler, or on win64) can only log the error; the value stays unchanged
either way.

Modules
-------
The slave's lifecycle (instantiation, initialisation, steps) is here; getting and setting values
is `slave_exchange.ExchangeMixin`, FMU states (copies, and serialised as numbers behind a checked
header, never a pickle) are `slave_state.FmuStateMixin`, the order of calls allowed and what follows
an fmi2Fatal is `slave_calls`, the loader's status channel and the pythonfmu check `slave_host`.
"""
from __future__ import annotations

import math
import weakref

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from . import clock
from .blas_threads import single_blas_thread
from .blas_threads import unavailable as blas_unavailable
from .fmi_table import Interface
from .slave_calls import INIT, INSTANTIATED, STEP, TERMINATED, guard, order_problem, refuse_out_of_order
from .slave_exchange import ExchangeMixin
from .slave_host import check_own_pythonfmu, status_channel as _status_channel  # noqa: F401 (re-exported)
from .slave_state import BUILD, FmuStateMixin, RefusedState  # noqa: F401  (BUILD, RefusedState: re-exported)

_STEP_TOL = 1e-9  # relative tolerance on h = n dt and on the communication time [-]

# FMI 2.0 co-simulation states of an instance (as far as the slave needs them: `slave_calls`)
_INSTANTIATED, _INIT, _STEP, _TERMINATED = INSTANTIATED, INIT, STEP, TERMINATED
_SETTABLE_PARAMETERS = (_INSTANTIATED, _INIT)  # every parameter is fixed

_CAUS = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
         "output": Fmi2Causality.output, "calculatedParameter": Fmi2Causality.calculatedParameter}
_VARI = {"fixed": Fmi2Variability.fixed, "tunable": Fmi2Variability.tunable,
         "continuous": Fmi2Variability.continuous}
_TYPE = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CONVERT = {Real: float, Integer: int, Boolean: bool}


class TableSlave(ExchangeMixin, FmuStateMixin, Fmi2Slave):
    """A pythonfmu slave whose variables come from an :class:`Interface` (``INTERFACE``).

    Subclasses set ``INTERFACE`` and implement the physics hooks

    * ``_build()``: construct the physics from ``self.par`` (raise ``ValueError`` naming a
      parameter if a value is out of range); return the internal step ``dt`` [s];
    * ``_reset()``: bring the physics to its initial state;
    * ``_advance(n, last, inputs)``: n internal steps of dt, then one step of ``last``
      (0 <= last < dt; 0: none) with the inputs of this communication step
      (``inputs`` = :meth:`Interface.unpack_inputs` of ``self.u``);
    * ``_sources()``: dict of the output arrays (:meth:`Interface.gather_outputs`);
    * ``_physics_state()`` / ``_set_physics_state(d)``: copies of the internal state (a dict of
      numbers, numeric arrays or sequences, and None; ``d`` may hold arrays where the state
      had sequences, as a serialised state is read back);

    and optionally ``_calculated_sources()`` (the calculated parameters' sources, read once
    after initialisation), ``_refresh(inputs)`` for direct feedthrough (recompute the outputs at the
    current time from new inputs) with ``FEEDTHROUGH = True``, and ``_lazy_sources(names)`` for
    sources named in ``LAZY_SOURCES``: outputs that are costly and feed nothing back (computed
    only when a getReal asks for one of them, once per communication point).

    The pythonfmu wrapper finds the slave class by the text ``class X(Fmi2Slave):`` in the
    slave module, so a slave module imports this class under the name ``Fmi2Slave``.
    """

    _MODES = (_INSTANTIATED, _INIT, _STEP, _TERMINATED)  # the FMI modes, by their index in FMU states

    INTERFACE: Interface = None
    FEEDTHROUGH = False
    LAZY_SOURCES = ()

    def __init__(self, **kwargs):
        check_own_pythonfmu(type(self).__name__)
        super().__init__(**kwargs)
        iface = self.INTERFACE
        self.modelName = iface.model_name
        self.description = iface.description
        t0, t1, h = iface.default_experiment
        self.default_experiment = DefaultExperiment(start_time=t0, stop_time=t1, step_size=h)
        self.u = iface.input_start.copy()        # input values, table order
        self.y = np.zeros(len(iface.outputs))    # last finite outputs, table order
        self.c = np.zeros(len(iface.calculated))  # calculated parameters, table order (set at initialisation)
        self.par = {r.name: r.start for r in iface.params}
        self.physics = None
        self.dt = None
        self.t0 = 0.0         # start time [s]
        self.n_done = 0       # internal steps of dt done since t0 [-]
        self.t_part = clock.ZERO  # compensated sum of the shorter last steps since t0 [s]
        self.stale = True     # an input was written since the outputs were last computed
        self.failed = False   # a step went non-finite (or a state was refused): no further steps
        self.init_error = None  # message of a failed initialisation
        self.fail_reason = None  # message of a refused state (further steps are refused with it)
        self.fatal_reason = None  # what raised out of an FMI call (pythonfmu: fmi2Fatal); all is refused since
        self._mode = _INSTANTIATED
        self._built_par = None
        self._tried = None    # (parameters, message) of the last failed initialisation
        self._lazy_done = set()   # lazy sources computed for the current point
        self._lazy_src = {}       # value reference of a lazy output -> its source name
        self._real_plans = {}     # tuple of value references -> (array, indices) or False
        self._channel = _status_channel(iface.model_name, self.resources)
        out_vr = [k for k, r in enumerate(iface.rows) if r.causality == "output"]
        in_vr = [k for k, r in enumerate(iface.rows) if r.causality == "input"]
        self._vr_out = {vr: k for k, vr in enumerate(out_vr)}  # value reference -> index in self.y
        self._vr_in = {vr: k for k, vr in enumerate(in_vr)}    # value reference -> index in self.u
        self._out_vr = frozenset(out_vr)  # value references (registration order)
        # what a getReal in Initialization Mode may ask for that initialisation computes
        self._init_vr = self._out_vr | {k for k, r in enumerate(iface.rows) if r.causality == "calculatedParameter"}
        for src in self.LAZY_SOURCES:
            for k in iface.output_positions([src]).tolist():
                self._lazy_src[out_vr[k]] = src
        for r in iface.rows:
            self.register_variable(self._variable(r))
        cls = type(self)
        if "_live" not in cls.__dict__:
            cls._live = weakref.WeakSet()
        cls._live.add(self)
        why = blas_unavailable()
        if why:
            self.log(f"{self.instance_name}: {why}; set OPENBLAS_NUM_THREADS=1 before the host imports "
                     f"numpy (with BLAS threads the joint costs several times more per step)",
                     Fmi2Status.warning)

    def _variable(self, r):
        kw = dict(causality=_CAUS[r.causality], variability=_VARI[r.variability],
                  description=f"{r.description} [{r.unit}]" if r.unit else r.description)
        name = r.name
        if r.causality == "parameter":
            kw["initial"] = Fmi2Initial.exact
            getter = lambda: self.par[name]

            def setter(v):
                if self._mode in _SETTABLE_PARAMETERS:
                    self.par[name] = v
                else:
                    self._refuse(f"{self.instance_name}: parameter {name} is fixed: it cannot be set after "
                                 f"initialisation (to {v!r}); refused, it keeps the value the model runs with, "
                                 f"{self.par[name]!r}")
        elif r.causality == "input":
            k = self.INTERFACE.inputs.index(r)
            getter = lambda: self.u[k]

            def setter(v):
                # only a new value is news (as in the native FMUs): a result depends on the inputs'
                # values, not on how often a host sets them (issue 29)
                new = np.float64(v)
                if new.view(np.uint64) != self.u[k:k + 1].view(np.uint64)[0]:
                    self.u[k] = new
                    self.stale = True
        elif r.causality == "calculatedParameter":
            k = self.INTERFACE.calculated.index(r)
            kw["initial"] = Fmi2Initial.calculated
            getter = lambda: self.c[k]

            def setter(v):
                self._refuse(f"{self.instance_name}: {name} is a calculated parameter: it cannot be set (to {v!r}); "
                             f"refused")
        else:
            k = self.INTERFACE.outputs.index(r)
            kw["initial"] = Fmi2Initial.calculated
            getter = lambda: self.y[k]

            def setter(v):
                self._refuse(f"{self.instance_name}: {name} is an output: it cannot be set (to {v!r}); refused")
        return _TYPE[r.type](r.name, getter=getter, setter=setter, **kw)

    def _report(self, status):
        """Make the current fmi2 call return ``status`` (through the loader; see the module)."""
        if self._channel is not None:
            self._channel(status.value)

    def _refuse(self, msg):
        """A refused call: logged at error level, the call returns fmi2Error (with the loader)."""
        self.log(msg, Fmi2Status.error)
        self._report(Fmi2Status.error)

    # --- hooks (physics-specific) ---------------------------------------------------------
    def _build(self):
        raise NotImplementedError

    def _reset(self):
        raise NotImplementedError

    def _advance(self, n, last, inputs):
        raise NotImplementedError

    def _sources(self):
        raise NotImplementedError

    def _physics_state(self):
        raise NotImplementedError

    def _set_physics_state(self, d):
        raise NotImplementedError

    def _refresh(self, inputs):
        pass

    def _calculated_sources(self):
        """The sources of the calculated parameters (dict as for `_sources`), after `_reset`."""
        return {}

    def _lazy_sources(self, names):
        """The lazy sources ``names`` (a subset of LAZY_SOURCES) at the current point."""
        return {}

    # --- FMI calls ------------------------------------------------------------------------
    def _out_of_order(self, call, *args):
        """True (refused: logged, fmi2Error) if FMI call ``call`` is not allowed now (`slave_calls`)."""
        why = order_problem(self, call, *args)
        if why is not None:
            refuse_out_of_order(self, call, why)
        return why is not None

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if not self._out_of_order("setup_experiment", start_time):
            self.t0 = float(start_time)

    def enter_initialization_mode(self):
        if not self._out_of_order("enter_initialization_mode"):
            self._mode = _INIT

    def exit_initialization_mode(self):
        if self._out_of_order("exit_initialization_mode"):
            return False
        # No exception may leave this call: pythonfmu 0.7 turns one into fmi2Fatal and, after
        # the host's fmi2FreeInstance, the interpreter crashes at a later garbage collection
        # (measured: 2 of 3 runs of four such initialisations segfaulted).  pythonfmu also
        # ignores the return value here, so a bad parameter is logged at error level now and
        # every later doStep returns fmi2Discard with the same message.
        self._mode = _STEP
        with single_blas_thread():
            self._initialise()
        return True

    def terminate(self):
        if not self._out_of_order("terminate"):
            self._mode = _TERMINATED

    def _in_initialization(self):
        return self._mode is _INIT

    def _initialise(self):
        """Physics for the current parameters (built only if not built for them already), reset
        to t0, outputs published; False (error logged, instance failed) if that fails."""
        self.failed = False
        self.init_error = self.fail_reason = None
        if self._tried is not None and self._tried[0] == self.par:
            self._fail_init(self._tried[1])   # this parameter set failed already: same message
            return False
        if self.physics is None or self._built_par != self.par:
            if not self._construct():
                return False
        self._reset()
        self.n_done = 0
        self.t_part = clock.ZERO
        if not self._guarded(lambda: None, "initialisation"):
            self._fail_init(f"{self.instance_name}: initialisation gave non-finite outputs")
            return False
        if len(self.c):
            self.c[:] = self.INTERFACE.gather_calculated(self._calculated_sources())
        self.stale = True
        return True

    def _init_outputs(self):
        """In Initialization Mode, before an output is read: initialise as exitInitializationMode
        will (unless done for these parameters already), so the output is the initial one."""
        if (self.physics is not None and not self.failed and self._built_par == self.par) or \
                (self._tried is not None and self._tried[0] == self.par):
            return
        with single_blas_thread():
            if not self._initialise():
                self._report(Fmi2Status.error)

    def _fail_init(self, msg):
        self.log(msg, Fmi2Status.error)
        self.init_error = msg
        self.failed = True
        self.physics = None
        self._built_par = None

    def _construct(self):
        try:
            self.dt = float(self._build())
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
            msg = f"{self.instance_name}: initialisation failed: {e}"
            self._tried = (dict(self.par), msg)
            self._fail_init(msg)
            return False
        self._built_par = dict(self.par)
        self._tried = None
        return True

    def own_time(self):
        """The instance's own time [s]: t0 + n_done dt + the sum of the shorter last steps."""
        return self.t0 + self.n_done * self.dt + clock.total(self.t_part)

    def _split(self, h):
        """(n, last) of a communication step h > 0: n steps of dt, then last (0 <= last < dt)."""
        dt = self.dt
        n = round(h / dt)
        if n >= 1 and abs(n * dt - h) <= _STEP_TOL * h:
            return n, 0.0
        n = int(h // dt)
        last = h - n * dt
        if last >= dt:            # h // dt rounded down one too many
            n, last = n + 1, h - (n + 1) * dt
        return n, max(last, 0.0)

    def do_step(self, current_time, step_size):
        if self._out_of_order("do_step", current_time):  # before initialisation, after terminate, t = NaN
            return False
        if self.physics is None or self.failed:
            reason = (self.init_error or self.fail_reason
                      or ("an earlier step failed" if self.failed else "not initialised"))
            self.log(f"{self.instance_name}: doStep at t = {current_time!r} s refused: {reason}",
                     Fmi2Status.error)
            return False
        h = float(step_size)
        if not (h > 0.0 and math.isfinite(h)):
            self.log(f"{self.instance_name}: communication step {step_size!r} s refused: it must be a "
                     f"positive finite number", Fmi2Status.error)
            return False
        t_own = self.own_time()
        if t_own + h == t_own or (h < _STEP_TOL * self.dt and self._split(h)[0] == 0):
            # too short to advance the clock or the physics (h = 1e-300 returned OK and broke the next
            # step: a partial step of 1e-300 s is no step the integrators can take)
            self.log(f"{self.instance_name}: communication step {step_size!r} s refused at t = {t_own!r} s: it is "
                     f"too short to advance the model (it must be at least {_STEP_TOL:g} of the internal step "
                     f"{self.dt!r} s, and t + h must differ from t); the instance is as it was", Fmi2Status.error)
            return False
        if abs(current_time - t_own) > _STEP_TOL * max(abs(t_own), h):
            self.log(f"{self.instance_name}: doStep from t = {current_time!r} s, but the FMU is at "
                     f"t = {t_own!r} s (t0 + {self.n_done} dt + {clock.total(self.t_part)!r} s)",
                     Fmi2Status.error)
            return False
        n, last = self._split(h)
        with single_blas_thread():
            ok = self._guarded(lambda: self._advance(n, last, self.INTERFACE.unpack_inputs(self.u)),
                               f"the step from t = {current_time!r} s, h = {step_size!r} s")
        self.n_done += n
        if last:
            self.t_part = clock.add(self.t_part, last)
        self.stale = False
        if not ok:
            self.failed = True
        return ok

    def _guarded(self, call, when):
        """Run a physics call and publish the outputs; False (error logged) if either fails.

        Numerical failures inside the physics (ArithmeticError, ValueError such as a math
        domain error, LinAlgError) are reported like non-finite outputs instead of escaping as
        an exception (which pythonfmu turns into fmi2Fatal and a dead instance).
        """
        try:
            with np.errstate(all="ignore"):
                call()
                sources = self._sources()   # may evaluate lazily inside the physics
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as e:
            self.log(f"{self.instance_name}: {when} failed: {e!r}; the last finite outputs are kept",
                     Fmi2Status.error)
            return False
        return self._publish(sources, when)

    def _publish(self, sources, when):
        """Copy the outputs into ``self.y`` if all are finite; else log and keep the old ones."""
        with np.errstate(all="ignore"):
            y = self.INTERFACE.gather_outputs(sources, self.y)
        self._lazy_done = set()
        bad = ~np.isfinite(y)
        if bad.any():
            names = [self.INTERFACE.outputs[k].name for k in np.flatnonzero(bad)[:5]]
            self.log(f"{self.instance_name}: {when} gave non-finite outputs ({int(bad.sum())}, "
                     f"e.g. {', '.join(names)}); the last finite outputs are kept", Fmi2Status.error)
            return False
        self.y[:] = y
        return True


# once, here: pythonfmu executes the slave module (a subclass) anew for every instance and keeps the
# old classes, so wrapping per subclass cost ~20 kB per instance; the subclasses define no FMI call
guard(TableSlave)
