"""One fit's result (`master.fit.fitter` makes it; `master.fit.report` reports it)."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class FitResult:
    """One fit (one assignment of the discrete parameters)."""

    fixed: dict                 # discrete parameter -> value
    free: list                  # continuous Free parameters
    x: dict                     # fitted values, parameter units
    standard_error: dict        # parameter -> standard error (NaN where undetermined)
    correlation: list           # (n, n)
    targets: list               # per target: name, condition, label, value, tol, model, residual, met, movable
    cost: float                 # sum of squared residuals
    evaluations: int            # distinct parameter points evaluated
    status: str                 # least_squares' message
    params: dict = field(default_factory=dict)  # all point parameters of the optimum (free + fixed)
    cost_by_condition: dict = field(default_factory=dict)  # condition -> its targets' sum of squared residuals
    start: dict = field(default_factory=dict)   # where the local fit that won began: x, cost
    points: dict = field(default_factory=dict)  # condition -> the optimum's point summaries
    picture: dict = field(default_factory=dict)  # condition -> `picture` of the optimum there

    def to_json(self):
        return {"fixed": self.fixed, "fitted": self.x, "standard_error": self.standard_error,
                "bounds": {f.name: [f.lo, f.hi] for f in self.free},
                "correlation": self.correlation, "targets": self.targets, "cost": self.cost,
                "cost_by_condition": self.cost_by_condition, "evaluations": self.evaluations,
                "status": self.status, "params": self.params, "start": self.start, "picture": self.picture}
