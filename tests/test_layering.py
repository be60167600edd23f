"""The package's layering, read from its source by benchmarks/structure.py (function-level imports
included): no import cycle, the emulator and the host share only a lower layer, one name per file."""
from __future__ import annotations

import importlib.util
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# what only the host runs: the emulator must not reach any of it, however indirectly
HOST_ONLY = ("scara_hil.loop", "scara_hil.device", "scara_hil.can", "scara_hil.app", "scara_hil.log",
             "scara_hil.analysis", "scara_hil.study", "scara_hil.sim", "scara_hil.rig", "scara_hil.cli")


@pytest.fixture(scope="module")
def structure():
    spec = importlib.util.spec_from_file_location("structure", ROOT / "benchmarks" / "structure.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def imports(structure):
    """module -> the project's modules it imports, as written."""
    modules = structure.modules()
    return {m: structure.imports_of(m, path, set(modules)) for m, path in modules.items()}


@pytest.fixture(scope="module")
def graph(imports):
    """imports, where a package's __init__ also imports each of its submodules (config/__init__
    loads them by name on first use, which ast cannot see)."""
    return {m: targets | {s for s in imports if s.rpartition(".")[0] == m} for m, targets in imports.items()}


def _reached(graph, start: set[str]) -> set[str]:
    seen, todo = set(), list(start)
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph[m])
    return seen


def test_no_module_imports_itself_through_others(structure, imports):
    assert structure.cycles(imports) == []


def test_the_emulator_reaches_no_host_module(graph):
    emulator = {m for m in graph if m.split(".")[0] == "firmware_sim"}
    reached = _reached(graph, {t for m in emulator for t in graph[m]}) - emulator
    host = sorted(m for m in reached if m.startswith(HOST_ONLY))
    assert host == [], f"firmware_sim reaches host modules: {host}"
    assert reached, "the graph lost firmware_sim's imports"


def test_only_the_composition_root_starts_the_emulator(graph):
    importers = {m for m, targets in graph.items() if m.split(".")[0] == "scara_hil"
                 and any(t.split(".")[0] == "firmware_sim" for t in targets)}
    assert importers == {"scara_hil.rig"}


def test_each_file_of_the_package_has_a_name_of_its_own():
    names = Counter(p.name for p in (ROOT / "src" / "scara_hil").rglob("*.py") if p.name != "__init__.py")
    assert [n for n, count in names.items() if count > 1] == []


def test_the_loop_reaches_neither_the_simulator_nor_the_analysis(graph):
    """A trial's figures and timing live in trial/, below both: the loop needs no simulator to
    compute them and no plotting package to run."""
    loop = {m for m in graph if m.startswith("scara_hil.loop")}
    reached = _reached(graph, loop)
    assert sorted(m for m in reached if m.startswith(("scara_hil.sim", "scara_hil.analysis", "scara_hil.app"))) == []
