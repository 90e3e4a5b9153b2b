"""Run the golden cases and print how far each summary is from its file (largest relative
difference of a physical value, largest absolute difference of an impact factor; 0 and 0: the
summary is bit-identical).  For refactors, on one machine: ``python tests/data/golden_0dec72c/compare.py``
from the repository root (builds the FMUs into a temporary folder).  ``tests/test_golden.py`` checks the
same runs against the tolerances that hold across machines."""
import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

from fmu_build import build_fmus  # noqa: E402
from master.cli import main  # noqa: E402

HERE = Path(__file__).resolve().parent
CASES = {"mono_short.json": ["--monolithic", "--step-far", "0"], "cosim_short.json": ["--step-far", "0"],
         "iter_short.json": ["--algorithm", "iterative", "--step", "4e-4", "--step-far", "0"],
         "gs_short.json": ["--algorithm", "gauss-seidel", "--step-far", "1e-3", "--extrapolation", "0"]}
FACTORS = (".mu", ".IM")


def floats(a, b, path=""):
    if isinstance(a, dict):
        for k in a:
            if k not in ("wall_time_s", "init_time_s"):
                yield from floats(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        for i, (x, y) in enumerate(zip(a, b)):
            yield from floats(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        yield path, a, b


with tempfile.TemporaryDirectory() as tmp:
    fmus = build_fmus(tmp)
    for name, extra in CASES.items():
        args = ["run", "--json", "--scenario", str(HERE / "short.toml"), *extra]
        if "--monolithic" not in extra:
            args += ["--vehicle-fmu", str(fmus["vehicle"]), "--joint-fmu", str(fmus["mbej"])]
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            main(args)
        old, new = json.loads((HERE / name).read_text()), json.loads(out.getvalue())
        diffs = list(floats(old, new))
        rel = max(((abs(b - a) / abs(a) if a else abs(b - a)), p) for p, a, b in diffs if not p.startswith(FACTORS))
        fac = max((abs(b - a), p) for p, a, b in diffs if p.startswith(FACTORS))
        print(f"{name:18s} physical: {rel[0]:.3g} relative ({rel[1]}); factors: {fac[0]:.3g} absolute ({fac[1]})")
