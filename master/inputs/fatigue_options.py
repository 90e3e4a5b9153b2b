"""The options of the weld fatigue evaluation (a scenario's ``[fatigue]`` table): the detail
categories of the codes and the partial factors (docs/model.md §8).  `master.evaluation.fatigue` evaluates
with them; the scenario only declares and checks them."""
from __future__ import annotations

from dataclasses import dataclass, fields

from cosim_common.parameters import ParameterError, in_range, one_of, parameter, require

# EN 1993-1-9 Tables 8.1-8.10: detail categories = Δσ_C at 2e6 cycles [MPa]
EN_CATEGORIES = (160, 140, 125, 112, 100, 90, 80, 71, 63, 56, 50, 45, 40, 36)
N_C, N_D, N_L = 2.0e6, 5.0e6, 1.0e8  # cycles at Δσ_C, at the constant-amplitude limit, at the cut-off [-]
M1, M2 = 3.0, 5.0  # slopes of the S-N curve above and below Δσ_D [-]
MPA = 1.0e6  # [Pa]
KSI = 6.894757293168361e6  # 1 ksi [Pa]
# AASHTO LRFD Table 6.6.1.2.5-3: constant-amplitude fatigue thresholds (ΔF)_TH [ksi]
AASHTO_THRESHOLD_KSI = {"A": 24.0, "B": 16.0, "B'": 12.0, "C": 10.0, "C'": 12.0, "D": 7.0,
                        "E": 4.5, "E'": 2.6}


@dataclass(frozen=True)
class FatigueOptions:
    """S-N curve, partial factors and counting of the weld fatigue evaluation (docs/model.md §8).

    The defaults are for the welded CB/support-bar connection: AASHTO category C (NCHRP Report
    402; AASHTO LRFD 14.5.6.9 designs the welded centre-beam connections of modular joints as
    category C details for infinite life) and EN 1993-1-9 category 71, the class of a load-carrying
    transverse attachment or cruciform joint (Tables 8.4, 8.5), one class below the 90 MPa at
    2e6 cycles of AASHTO's category C curve, since the weld also carries the bearing force that
    the nominal CB bending stress leaves out.  Partial factors 1.0: the characteristic curve
    (EN 1993-1-9 Table 3.1 asks γ_Mf = 1.0 ... 1.35 for design).
    """

    detail_category: float = parameter(71, "MPa", "EN 1993-1-9 detail category: reference fatigue "
                                       "strength Δσ_C at 2e6 cycles, one of EN_CATEGORIES")
    aashto_category: str = parameter("C", None, "AASHTO LRFD detail category for the threshold "
                                     "check, one of AASHTO_THRESHOLD_KSI")
    gamma_Ff: float = parameter(1.0, "1", "partial factor on the stress ranges (EN 1993-1-9)")
    gamma_Mf: float = parameter(1.0, "1", "partial factor on the fatigue strength (EN 1993-1-9 Table 3.1)")
    aashto_load_factor: float = parameter(1.0, "1", "load factor γ on the largest range in the "
                                          "AASHTO threshold check (1.75 for the Fatigue I design "
                                          "truck; 1 for the simulated vehicle's own effect)")
    repeating: bool = parameter(True, None, "count one crossing as one period of a repeating "
                                "history (ASTM E1049 5.4.5, every cycle closed) instead of with "
                                "its residue as half cycles (5.4.4)")

    def __post_init__(self):
        one_of("detail_category", self.detail_category, EN_CATEGORIES)
        one_of("aashto_category", self.aashto_category, tuple(AASHTO_THRESHOLD_KSI))
        for name in ("gamma_Ff", "gamma_Mf", "aashto_load_factor"):  # EN asks 1.0..1.35, AASHTO 1.5 or 1.75
            in_range(name, getattr(self, name), 0.0, 10.0, lo_open=True)
        require(isinstance(self.repeating, bool), "repeating", self.repeating, "True or False")

    @classmethod
    def from_dict(cls, values):
        """Options from a dict of field values (unknown keys refused with ParameterError)."""
        names = {f.name for f in fields(cls)}
        for key in values:
            if key not in names:
                raise ParameterError(key, values[key], f"a field of {cls.__name__}: one of "
                                     f"{', '.join(sorted(names))}", kind="option")
        return cls(**values)

    def sn_limits(self):
        """(Δσ_C, Δσ_D, Δσ_L) [Pa] of the characteristic EN 1993-1-9 curve."""
        c = float(self.detail_category) * MPA
        d = (N_C / N_D) ** (1 / M1) * c
        return c, d, (N_D / N_L) ** (1 / M2) * d

    def aashto_threshold(self):
        """(ΔF)_TH [Pa] of the AASHTO category."""
        return AASHTO_THRESHOLD_KSI[self.aashto_category] * KSI
