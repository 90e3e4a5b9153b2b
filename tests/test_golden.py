"""Run summaries are the same as those of main before the master was layered (issue 11).

``tests/data/golden_0dec72c`` holds ``mbej-cosim run --json`` of commit 0dec72c for a short
scenario with each engine and coupling algorithm (see its README).  A refactor moves code, not
arithmetic, so the numbers must come out as they were, to within what the machine itself changes:

* numpy hands the joint's modal products (and the Python vehicle's 7x7 ones) to OpenBLAS, which
  picks its kernel by the CPU, each kernel with its own summation order.  The files were written
  on a SkylakeX machine; the same runs there with the kernels of other CPUs
  (``OPENBLAS_CORETYPE=Haswell``, ``Prescott``) moved every physical value by at most 2.3e-10
  relative (the peak deflection of CB 3, a sum of 305 modes that largely cancel) and every impact
  factor by at most 1.8e-10 absolute (issue 17: on another machine the suite failed here at
  1e-12).  Physical values are compared at `RTOL` relative, the impact factors (differences of
  ratios, near 0 for some beams) at `ATOL` absolute: 10x the largest measured.
* The compiled kernel runs the same algorithm with the 7x7 products summed in another order than
  numpy's BLAS (measured 1.6e-13 relative): within the same bounds.
* The joint's modal basis has been solved per symmetry class since issue 26 (``mbej_fmu/basis.py``:
  banded Cholesky, divide and conquer): its modes are closer to the exact ones (against Rayleigh
  quotients in extended precision, eigh's lowest w2 were up to 2e-9 off, these a few 1e-10), and
  the values of these files, which carry eigh's error, moved by up to 1.5e-9 relative (physical) and
  1.2e-9 (impact factors); with the CPU kernels' 2.3e-10 that is still within the bounds, with a
  margin of ~3e-10 rather than 10x.  (With w2 set to the extended-precision quotients the new
  runs are 1.3e-10 from that reference on the impact factors, 0dec72c's 1.05e-9.)

A coupling or algorithm change moves these values by 1e-7 and more (the test below checks that
such a change is caught).  Wall times are not compared; keys added since are allowed, keys
removed are not.  Bit-identity on one machine is what a refactor should still show: run
``python tests/data/golden_0dec72c/compare.py`` before and after (it prints the largest
difference to these files).
"""
import json
import math
from pathlib import Path

import pytest

from master.cli import main

GOLDEN = Path(__file__).parent / "data" / "golden_0dec72c"
TIMES = {"wall_time_s", "init_time_s"}
# 0dec72c took no far steps unless asked (issue 21 made them the default: --step-far 0 is that run);
# gs_short asked for them, under a rule that has since learnt to wait for the tires and the joint to be
# quiet too: its step counts are not compared (its values are, as every other case's)
CASES = {
    "mono_short.json": ["--monolithic", "--step-far", "0"],
    "cosim_short.json": ["--step-far", "0"],
    "gs_short.json": ["--algorithm", "gauss-seidel", "--step-far", "1e-3", "--extrapolation", "0"],
}
NOT_COMPARED = {"gs_short.json": {"steps", "total"}}


RTOL = 2e-9   # physical values, relative (see above)
ATOL = 2e-9   # impact factors mu, IM, absolute (see above)
FACTORS = {"mu", "IM", "IM_static"}


def _same(old, new, where="", rtol=0.0, atol=0.0, skip=frozenset()):
    """Every key of ``old`` in ``new`` with an equal value (floats within ``rtol`` relative, and
    those under an impact-factor key within ``atol`` absolute; timings skipped); returns the
    differences."""
    diffs = []
    if isinstance(old, dict):
        if not isinstance(new, dict):
            return [f"{where}: {new!r} is not an object"]
        for k, v in old.items():
            if k in TIMES or k in skip:
                continue
            if k not in new:
                diffs.append(f"{where}.{k}: missing")
            elif k in FACTORS and atol > 0:
                diffs += _same(v, new[k], f"{where}.{k}", 0.0, atol, skip)
            else:
                diffs += _same(v, new[k], f"{where}.{k}", rtol, atol, skip)
    elif isinstance(old, list):
        if not isinstance(new, list) or len(new) != len(old):
            return [f"{where}: {new!r} != {old!r}"]
        for k, (a, b) in enumerate(zip(old, new)):
            diffs += _same(a, b, f"{where}[{k}]", rtol, atol, skip)
    elif isinstance(old, float) and isinstance(new, float) and (rtol > 0 or atol > 0):
        if not math.isclose(old, new, rel_tol=rtol, abs_tol=atol):
            diffs.append(f"{where}: {new!r} != {old!r}")
    elif old != new or type(old) is not type(new):
        diffs.append(f"{where}: {new!r} != {old!r}")
    return diffs


def test_the_comparison_can_fail():
    old = json.loads((GOLDEN / "mono_short.json").read_text())
    new = json.loads((GOLDEN / "mono_short.json").read_text())
    new["mu"]["FL"] = math.nextafter(new["mu"]["FL"], 1.0)  # the last bit changed
    assert _same(old, new) and not _same(old, old)
    assert not _same(old, new, rtol=RTOL, atol=ATOL)
    new["mu"]["FL"] += 1e-8       # a factor 1e-8 off: a change of the arithmetic, not of the BLAS kernel
    assert _same(old, new, rtol=RTOL, atol=ATOL)
    new = json.loads((GOLDEN / "mono_short.json").read_text())
    new["peak_tire_force"]["RL"] *= 1 + 1e-8
    assert _same(old, new, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("name", list(CASES))
def test_run_summary_is_that_of_main_before_the_refactor(name, fmus_built, capsys):
    old = json.loads((GOLDEN / name).read_text())
    args = ["run", "--json", "--scenario", str(GOLDEN / "short.toml"), *CASES[name]]
    if "--monolithic" not in CASES[name]:
        args += ["--vehicle-fmu", str(fmus_built["vehicle"]), "--joint-fmu", str(fmus_built["mbej"])]
    assert main(args) == 0
    new = json.loads(capsys.readouterr().out)
    diffs = _same(old, new, rtol=RTOL, atol=ATOL, skip=frozenset(NOT_COMPARED.get(name, ())))
    assert not diffs, "\n".join(diffs[:20])
