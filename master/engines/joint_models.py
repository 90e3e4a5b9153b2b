"""The assembled joint models of this process, one per joint parameter set, shared by the
monolithic engine's steppers (`monolithic.joint_model`) and the static reference
(`static_reference.joint_modes`): each had its own, so a study's worker assembled every design
twice (24 ms each, and a Cholesky factorisation of its 1070-DOF stiffness each, 20 ms).  The least
recently used goes first beyond `SIZE` (a model with its basis is ~50 MB)."""
from __future__ import annotations

from collections import OrderedDict

from mbej_fmu.model import MBEJModel
from mbej_fmu.params import MBEJParams

SIZE = 8
_MODELS = OrderedDict()


def model_of(params: MBEJParams) -> MBEJModel:
    """The assembled model of ``params``, made once per process (and again after `SIZE` others)."""
    model = _MODELS.get(params)
    if model is None:
        model = _MODELS[params] = MBEJModel(params)
        while len(_MODELS) > SIZE:
            _MODELS.popitem(last=False)
    else:
        _MODELS.move_to_end(params)
    return model
