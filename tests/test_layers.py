"""The master knows the FMUs by their files and model descriptions (issue 18): no module of
``master/`` imports the physics packages or the build package, except where it runs the physics
in this process (the monolithic engine, the static reference) or builds (the command line).

The physics packages' *declarations* are allowed everywhere: their parameter dataclasses
(``params``: names, units, ranges a scenario is checked with), their interface tables
(``interface``: the FMI contract the coupling is built from) and ``vehicle_fmu.validity`` (the
checks a scenario needs the physics for, behind one module).  Read from the source with ``ast``,
function-level imports included.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

MASTER = Path(__file__).resolve().parents[1] / "master"
DECLARATIONS = {"vehicle_fmu.params", "vehicle_fmu.interface", "vehicle_fmu.validity", "mbej_fmu.params",
                "mbej_fmu.interface"}
PHYSICS_ALLOWED = {"monolithic.py", "static_reference.py"}          # the physics in this process
BUILD_ALLOWED = ("cli/",)                                            # where FMUs are built on demand


def imports_of(path):
    """Absolute module names a source file imports (``from a import b`` gives a.b and a)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def _violations(rel, names):
    bad = []
    for name in sorted(names):
        top = name.split(".")[0]
        if top in ("vehicle_fmu", "mbej_fmu"):
            if name in DECLARATIONS or any(name.startswith(d + ".") for d in DECLARATIONS) or name == top:
                continue
            if rel in PHYSICS_ALLOWED:
                continue
            bad.append(name)
        elif top == "mbej_build" and not rel.startswith(BUILD_ALLOWED):
            bad.append(name)
    return bad


@pytest.mark.parametrize("path", sorted(MASTER.rglob("*.py")), ids=lambda p: str(p.relative_to(MASTER)))
def test_master_modules_import_only_the_declarations_of_the_fmus(path):
    rel = path.relative_to(MASTER).as_posix()
    assert not _violations(rel, imports_of(path)), f"master/{rel} imports {_violations(rel, imports_of(path))}"


def test_the_rule_can_fail():
    assert _violations("cosim.py", {"vehicle_fmu.model", "vehicle_fmu.model.static_tire_loads"})
    assert _violations("report.py", {"mbej_build"}) and not _violations("cli/build.py", {"mbej_build"})
    assert not _violations("cosim.py", {"vehicle_fmu.params", "vehicle_fmu.params.N_CB", "vehicle_fmu"})
