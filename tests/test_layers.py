"""The house's rules (issues 18 and 27), read from the source with ``ast`` (function-level imports
included), each with a check that it can fail.

1. **The master knows the FMUs by their files and model descriptions.**  Only the engines
   (``master/engines/``: the monolithic reference and the static reference run the physics in this
   process) import the physics packages' models.  Their *declarations* (``params``: the parameter
   dataclasses a scenario is checked with; ``interface``: the FMI contract; ``validity``: the checks a
   scenario needs the physics for) are read where a run is checked: ``inputs/``,
   ``coupling/contract.py``, ``study/plan.py``, ``ssp/check.py``; what the run plan needs of the physics
   comes from the engines (``engines/costs.py``).
2. **Evaluation and reporting take data**: ``master/evaluation/``, ``fit/report.py``,
   ``study/plots.py`` and ``study/table.py`` import no physics package at all (the static flexibility
   at the monitor point comes with the crossing, the layout constants from the contract).
3. **Building FMUs belongs to the jobs**: ``fmu_build`` is imported only by ``run/fmus.py`` (the
   run's FMU files, built on demand), ``ssp/export.py`` (an archive's FMUs) and the ``build``
   command.
4. **The wings follow the flow**: a package of ``master/`` imports only packages on its own floor or
   below (``FLOORS``), never one above.
5. **No import circle anywhere** in the project's packages.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MASTER = ROOT / "master"
PACKAGES = ("master", "vehicle_fmu", "mbej_fmu", "cosim_common", "fmu_build")
PHYSICS = ("vehicle_fmu", "mbej_fmu")
DECLARATIONS = {"vehicle_fmu.params", "vehicle_fmu.interface", "vehicle_fmu.validity", "mbej_fmu.params",
                "mbej_fmu.interface"}
PHYSICS_ALLOWED = ("engines/",)
DECLARATIONS_ALLOWED = ("inputs/", "coupling/contract.py", "study/plan.py", "ssp/check.py")
NO_PHYSICS = ("evaluation/", "fit/report.py", "study/plots.py", "study/table.py")
BUILD_ALLOWED = ("run/fmus.py", "ssp/export.py", "cli/build.py")
# the floors of master/, from the ground up: a package may import its own floor and those below
FLOORS = [("process", "inputs"), ("coupling",), ("engines",), ("evaluation",), ("run",), ("fit", "study", "ssp"),
          ("cli",)]


def _floor(rel):
    top = rel.split("/")[0].removesuffix(".py")
    for k, names in enumerate(FLOORS):
        if top in names:
            return k
    return None  # master/__init__.py


def imports_of(path):
    """Absolute module names a source file imports (``from a import b`` gives a.b and a), relative
    imports resolved."""
    rel = path.relative_to(ROOT).with_suffix("").parts
    pkg = list(rel[:-1]) if rel[-1] != "__init__" else list(rel[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


def _violations(rel, names):
    """What master/<rel> imports against rules 1-4."""
    bad = []
    floor = _floor(rel)
    for name in sorted(names):
        parts = name.split(".")
        top = parts[0]
        if top in PHYSICS:
            declared = name == top or any(name == d or name.startswith(d + ".") for d in DECLARATIONS)
            if rel.startswith(NO_PHYSICS):
                if name != top or declared:
                    bad.append(f"{name} (evaluation and reporting take data)")
            elif rel.startswith(PHYSICS_ALLOWED):
                pass
            elif not declared or not rel.startswith(PHYSICS_ALLOWED + DECLARATIONS_ALLOWED):
                if name != top:
                    bad.append(f"{name} (the physics outside the engines)")
        elif top == "fmu_build" and not rel.startswith(BUILD_ALLOWED):
            bad.append(f"{name} (building FMUs outside the jobs)")
        elif top == "master" and len(parts) > 1 and floor is not None:
            other = _floor(parts[1] + ("" if (MASTER / parts[1]).is_dir() else ".py"))
            if other is not None and other > floor:
                bad.append(f"{name} (up from floor {floor} to {other})")
    return bad


@pytest.mark.parametrize("path", sorted(MASTER.rglob("*.py")), ids=lambda p: str(p.relative_to(MASTER)))
def test_master_modules_keep_the_house_rules(path):
    rel = path.relative_to(MASTER).as_posix()
    assert not _violations(rel, imports_of(path)), f"master/{rel}: {_violations(rel, imports_of(path))}"


def test_the_rules_can_fail():
    assert _violations("engines/cosim.py", set()) == []
    assert _violations("coupling/crossing.py", {"vehicle_fmu.model", "vehicle_fmu.model.Vehicle"})
    assert not _violations("engines/monolithic.py", {"vehicle_fmu.model.Vehicle"})
    assert _violations("evaluation/impact.py", {"vehicle_fmu.params", "vehicle_fmu.params.N_CB"})
    assert not _violations("inputs/scenario.py", {"vehicle_fmu.params.N_CB", "vehicle_fmu"})
    assert _violations("evaluation/report.py", {"fmu_build"}) and not _violations("cli/build.py", {"fmu_build"})
    assert _violations("coupling/crossing.py", {"master.evaluation.impact"})
    assert not _violations("evaluation/summary.py", {"master.coupling.history"})


def _module_name(path):
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph():
    """{module: set of project modules it imports} over every package of ours (``from pkg import x``
    counts as an import of pkg.x where that is a module, else of pkg)."""
    files = {_module_name(p): p for top in PACKAGES for p in (ROOT / top).rglob("*.py")}
    graph = {}
    for mod, path in files.items():
        deps = set()
        for name in imports_of(path):
            while name and name not in files:
                name = name.rpartition(".")[0]
            if name and name != mod:
                deps.add(name)
        graph[mod] = deps
    return graph


def circles(graph):
    """The import circles of a graph: its strongly connected components of more than one module
    (Tarjan), as sorted lists."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _ancestors(mod):
    parts = mod.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts))}


def test_no_import_circle_anywhere():
    """A package's ``__init__`` that re-exports its modules, imported by them for a name of its own, is
    a circle too; none is left."""
    graph = import_graph()
    assert len(graph) > 100
    found = circles(graph)
    assert not found, found


def test_the_circle_check_can_fail():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []
