"""Getting and setting values of a `fmi_slave.TableSlave` (runtime: shipped in both FMUs).

pythonfmu's own get/set raise on a value reference that is unknown or of another type (an
exception: fmi2Fatal and a damaged host); these refuse the call instead.  A getReal or setReal of
only outputs or only inputs is one numpy gather or scatter (`_real_plan`): the exchange calls of
each communication point take a few microseconds instead of tens.
"""
from __future__ import annotations

import numpy as np
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real

from .blas_threads import single_blas_thread
from .slave_calls import TERMINATED, refuse_out_of_order

_CONVERT = {Real: float, Integer: int, Boolean: bool}


class ExchangeMixin:
    """The get/set calls of a `fmi_slave.TableSlave` (its attributes: ``u``, ``y``, ``vars``, the
    lazy outputs, and its ``_init_outputs``, ``_guarded``, ``_publish``, ``_refuse``)."""

    def get_real(self, vrs):
        if self._in_initialization() and not self._init_vr.isdisjoint(vrs):
            self._init_outputs()
        if self.FEEDTHROUGH and self.stale and self.physics is not None and not self.failed:
            # direct feedthrough: evaluate the new inputs at the current time.  A failure is
            # logged as an error and the last finite outputs stay visible; the next doStep
            # then returns fmi2Discard (raising here would make pythonfmu free the instance).
            self.stale = False
            with single_blas_thread():
                if not self._guarded(lambda: self._refresh(self.INTERFACE.unpack_inputs(self.u)),
                                     f"evaluating the new inputs at t = {self.own_time()!r} s"):
                    self.failed = True
        if self._lazy_src and self.physics is not None:
            # only the lazy sources asked for, once per communication point
            need = {self._lazy_src[vr] for vr in vrs if vr in self._lazy_src} - self._lazy_done
            if need:
                done = self._lazy_done | need
                what = ", ".join(sorted(need))
                try:
                    with np.errstate(all="ignore"), single_blas_thread():
                        lazy = self._lazy_sources(need)
                except (ArithmeticError, ValueError, np.linalg.LinAlgError) as e:
                    self.log(f"{self.instance_name}: evaluating {what} failed: {e!r}", Fmi2Status.error)
                else:
                    self._publish(lazy, f"evaluating {what}")
                self._lazy_done = done
        plan = self._real_plans.get(tuple(vrs), None)
        if plan is None:
            plan = self._real_plan(vrs)
        if plan is not False and plan[0] is self.y:
            return plan[0][plan[1]].tolist()
        return self._get(vrs, Real, "Real", float("nan"))

    def _real_plan(self, vrs):
        """(array, indices) when every value reference of ``vrs`` is an output (``self.y``) or
        every one an input (``self.u``); False otherwise (the per-variable path).  One numpy
        gather instead of a getter per variable: the exchange calls of each communication point
        take a few microseconds instead of tens."""
        key = tuple(vrs)
        plan = False
        if all(vr in self._vr_out for vr in key):
            plan = (self.y, np.array([self._vr_out[vr] for vr in key], dtype=np.intp))
        elif all(vr in self._vr_in for vr in key):
            plan = (self.u, np.array([self._vr_in[vr] for vr in key], dtype=np.intp))
        if len(self._real_plans) < 64:
            self._real_plans[key] = plan
        return plan

    def _get(self, vrs, typ, kind, bad):
        out = []
        vars_ = self.vars
        conv = _CONVERT.get(typ, str)
        for vr in vrs:
            var = vars_.get(vr)
            if type(var) is typ:
                out.append(conv(var.getter()))
            else:
                self._refuse(f"{self.instance_name}: fmi2Get{kind}: value reference {vr} is not a {kind} "
                             f"variable of this FMU; refused")
                out.append(bad)
        return out

    def _set(self, vrs, values, typ, kind):
        if self._mode is TERMINATED:
            return refuse_out_of_order(self, f"set_{kind.lower()}", "the instance was terminated (fmi2Terminate): "
                                                                   "only fmi2FreeInstance may follow")
        vars_ = self.vars
        for vr, value in zip(vrs, values):
            var = vars_.get(vr)
            if type(var) is typ:
                var.setter(value)
            else:
                self._refuse(f"{self.instance_name}: fmi2Set{kind}: value reference {vr} is not a {kind} "
                             f"variable of this FMU; refused")

    def get_integer(self, vrs):
        return self._get(vrs, Integer, "Integer", 0)

    def get_boolean(self, vrs):
        return self._get(vrs, Boolean, "Boolean", False)

    def get_string(self, vrs):
        return self._get(vrs, None, "String", "")

    def set_real(self, vrs, values):
        if self._mode is TERMINATED:
            return self._set(vrs, values, Real, "Real")  # refused
        plan = self._real_plans.get(tuple(vrs), None)
        if plan is None:
            plan = self._real_plan(vrs)
        if plan is not False and plan[0] is self.u:  # inputs only: the setters' work at once
            new = np.asarray(values, dtype=np.float64)
            if new.shape != self.u[plan[1]].shape or not np.array_equal(new.view(np.uint64),
                                                                      self.u[plan[1]].view(np.uint64)):
                self.u[plan[1]] = new   # only a new value is news (the setters' rule)
                self.stale = True
            return
        self._set(vrs, values, Real, "Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, Integer, "Integer")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, Boolean, "Boolean")

    def set_string(self, vrs, values):
        self._set(vrs, values, None, "String")
