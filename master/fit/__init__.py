"""Identification (``mbej-cosim fit``): free scenario parameters fitted to target impact factors.

The flow: `targets` (what is fitted, at which conditions, which parameters are free) -> `fitter`
(the least-squares search over crossings run by a study's executor) -> `result` (one fit) ->
`report` (the optimum as a scenario, the picture at each condition, the table and the figure);
`job` is ``mbej-cosim fit``'s job (the fits, the co-simulated check, the files).
"""
from master.fit.fitter import Fitter, fit_all, run_fit
from master.fit.report import format_fit, format_picture, optimum_scenario, picture, plot_fit, scenario_toml, where_on_joint
from master.fit.result import FitResult
from master.fit.targets import (BASE, DEFAULT_BOUNDS, DISCRETE, TARGET_MAX, TARGET_NAMES, TOL_MIN, Condition, Free, Target,
                                base_value, check_conditions, condition_value, parse_free, read_targets, target_value)

__all__ = ["BASE", "DEFAULT_BOUNDS", "DISCRETE", "TARGET_MAX", "TARGET_NAMES", "TOL_MIN", "Condition", "FitResult",
           "Fitter", "Free", "Target", "base_value", "check_conditions", "condition_value", "fit_all", "format_fit",
           "format_picture", "optimum_scenario", "parse_free", "picture", "plot_fit", "read_targets", "run_fit",
           "scenario_toml", "target_value", "where_on_joint"]
