"""FMI 2.0 co-simulation slave of the MBEJ (thin: the physics is ``mbej_fmu.model``).

Built by ``fmu_build`` into ``fmus/mbej.fmu``, where this file is renamed
``mbej_cosim_joint_slave_<digest>.py`` and every absolute import is renamed to its build's names
(module names are global in the host interpreter).
Interface: ``mbej_fmu/interface.py``.  The steps run on the compiled kernel the build ships where
it loads, else in numpy (``mbej_fmu/kernel.py``); initialisation logs which.  Per communication
step: ``set_wheel_paths`` if the paths changed, then ``step_n(F, n)`` with the wheel forces held
over the step (``step_h(F, h)``, exact too, for a step that is not a multiple of dt).  The outputs
depend on the state only, except that ``y_beam``/``v_beam`` are read at the current wheel
paths (feedthrough from ``x_<W>``, applied lazily before a getReal).
"""
from __future__ import annotations

import numpy as np
# with the slave, not at its first use (the stepper's, lazy for the master's sake): its OpenBLAS is then
# loaded when the FMU's BLAS guard looks the libraries up at instantiation (cosim_common/blas_threads.py)
import scipy.linalg  # noqa: F401

from cosim_common.parameters import in_range, positive, require
# pythonfmu's wrapper finds the slave class by the text "class X(Fmi2Slave):", hence the name
from cosim_common.fmi_slave import TableSlave as Fmi2Slave
from mbej_fmu import kernel
from mbej_fmu.interface import INTERFACE, N_XB_OUT
from mbej_fmu.model import MBEJModel, modal_stepper
from mbej_fmu.params import MBEJParams
from pythonfmu.enums import Fmi2Status


class MbejJoint(Fmi2Slave):
    """The MBEJ as a pythonfmu slave driven by :data:`mbej_fmu.interface.INTERFACE`."""

    INTERFACE = INTERFACE
    FEEDTHROUGH = True  # y_beam / v_beam follow x_<W> at once
    LAZY_SOURCES = ("F_H", "F_box", "M", "sigma")  # costly, feed nothing back: on request

    def _build(self):
        p = INTERFACE.parameters_of(MBEJParams, self.par)
        require(p.n_xb <= N_XB_OUT, "n_xb", p.n_xb,
                f"<= {N_XB_OUT} (this FMU reports the bearing forces of at most {N_XB_OUT} crossbeams)")
        dt = positive("dt", float(self.par["dt"]), "s")
        x_mon = in_range("x_monitor", float(self.par["x_monitor"]), 0.0, p.L_Z, "m")
        x = INTERFACE.unpack_inputs(self.u)["x"]
        self._check_paths(x, p.L_Z)
        self.physics = modal_stepper(MBEJModel(p), dt, x, x_mon)
        # which implementation runs the steps: the compiled kernel shipped in resources/ where it
        # loads (linux64), else numpy; $MBEJ_JOINT_KERNEL = python | c forces one
        self.log(f"{self.instance_name}: {kernel.describe(self.physics.impl)}", Fmi2Status.ok)
        self._F_H = np.zeros((N_XB_OUT, 5))
        self._F_box = np.zeros((N_XB_OUT, 2))
        self._M = np.zeros((N_XB_OUT, 5))
        self._sigma = np.zeros((N_XB_OUT, 5))
        return dt

    @staticmethod
    def _check_paths(x, L_Z):
        for W, xw in zip(("FL", "FR", "RL", "RR"), x):
            require(0 <= xw <= L_Z, f"x_{W}", float(xw), f"in [0, L_Z = {L_Z!r}] m", kind="input")

    def _reset(self):
        self.physics.reset()

    def _set_paths(self, x):
        if not np.array_equal(x, self.physics.x_wheels):
            self._check_paths(x, self.physics.model.p.L_Z)
            self.physics.set_wheel_paths(x)

    def _refresh(self, inputs):
        self._set_paths(inputs["x"])

    def _advance(self, n, last, inputs):
        self._set_paths(inputs["x"])
        if last:   # not a multiple of dt: the exact transition over the whole step n dt + last
            self.physics.step_h(inputs["F"], n * self.physics.dt + last)
        else:
            self.physics.step_n(inputs["F"], n)

    def _sources(self):
        s = self.physics
        return {"y": s.y, "ydot": s.ydot, "y_mon": s.y_monitor}

    def _lazy_sources(self, names):
        out = {}
        if names & {"F_H", "F_box"}:  # the full displacement: about 5 ms
            F_H, F_0 = self.physics.bearing_forces()
            self._F_H[:len(F_H)] = F_H
            self._F_box[:len(F_0)] = F_0
            out.update(F_H=self._F_H, F_box=self._F_box)
        if names & {"M", "sigma"}:    # rows on the modal state: tens of microseconds
            M = self.physics.weld_moments()
            self._M[:len(M)] = M
            self._sigma[:len(M)] = self.physics.weld_stresses()
            out.update(M=self._M, sigma=self._sigma)
        return out

    def _physics_state(self):
        return self.physics.get_state()

    def _set_physics_state(self, d):
        self.physics.set_state(d)
