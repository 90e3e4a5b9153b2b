"""FMI 2.0 co-simulation slave of the vehicle (thin: the physics is ``vehicle_fmu.model``).

Built by ``fmu_build`` into ``fmus/vehicle.fmu``, where this file is renamed
``mbej_cosim_vehicle_slave_<digest>.py`` and every absolute import is renamed to its build's names
(module names are global in the host interpreter).
Interface: ``vehicle_fmu/interface.py``.  The physics runs on the compiled kernel the build ships
where it loads, else in pure Python (``vehicle_fmu/kernel.py``); initialisation logs which.

Per communication step: ``set_beam(y_beam, v_beam)`` if the beam inputs were written since
the last evaluation, then ``advance_span(n, last)`` (n steps of dt, then the shorter last step of a
communication step that is not a multiple of dt); within the step the physics extrapolates the beam
displacement with the set velocity, and without new inputs the next step continues that
extrapolation.  Direct feedthrough: after the beam inputs are written, a getReal evaluates
``set_beam`` at the current time first, so the contact forces (and F_<W>, acc_w_<W>, a_<W>,
f_b_<W>) reflect them.
"""
from __future__ import annotations

# pythonfmu's wrapper finds the slave class by the text "class X(Fmi2Slave):", hence the name
from cosim_common.fmi_slave import TableSlave as Fmi2Slave
from pythonfmu.enums import Fmi2Status
from vehicle_fmu import kernel
from vehicle_fmu.interface import INTERFACE
from vehicle_fmu.model import Vehicle
from vehicle_fmu.params import RoadParams, RunParams, SurfaceParams, VehicleParams


class MbejVehicle(Fmi2Slave):
    """The vehicle as a pythonfmu slave driven by :data:`vehicle_fmu.interface.INTERFACE`."""

    INTERFACE = INTERFACE
    FEEDTHROUGH = True  # contact forces follow the beam inputs at once

    def _build(self):
        vp, sp, rp, road = (INTERFACE.parameters_of(cls, self.par)
                            for cls in (VehicleParams, SurfaceParams, RunParams, RoadParams))
        self.physics = Vehicle(vp, sp, rp, road=road)
        # which implementation runs the physics: the compiled kernel shipped in resources/ where it
        # loads (linux64), else pure Python; $MBEJ_VEHICLE_KERNEL = python | c forces one
        self.log(f"{self.instance_name}: {kernel.describe(self.physics.impl)}", Fmi2Status.ok)
        return rp.dt

    def _reset(self):
        self.physics.reset()

    def _refresh(self, inputs):
        self.physics.set_beam(inputs["y_beam"], inputs["v_beam"])

    def _advance(self, n, last, inputs):
        # every step takes the beam inputs as they are at its start, applied at this time once (set again or
        # not, read in between or not: issue 29), as the native FMU's core does
        if self.stale or self.physics.state.t_set != self.physics.t:
            self._refresh(inputs)
        if last:
            self.physics.advance_span(n, last)   # Zhai with the step ratio for the shorter last step
        else:
            self.physics.advance_span(n)         # = advance(n) unless the step before was shorter

    def _sources(self):
        v = self.physics.evaluate()
        return {"F_beam": v.F_beam, "F_tire": v.F_tire, "z_front": v.z_front, "z_rear": v.z_rear,
                "x_wheels": v.x_wheels, "y_C": v.y_C, "theta_C": v.theta_C, "phi_C": v.phi_C,
                "y_w": v.y_w, "acc_w": v.acc_w, "a_patch": v.a_patch, "f_b": v.f_b}

    def _calculated_sources(self):
        return {"F_static": self.physics.F_static}

    def _physics_state(self):
        return self.physics.get_state()

    def _set_physics_state(self, d):
        self.physics.set_state(d)
