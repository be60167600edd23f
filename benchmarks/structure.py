"""The package's shape, from its own source: the largest modules and functions, import cycles
between subpackages, and what the loop imports. For before/after figures of a refactor:

    python benchmarks/structure.py [--top N]
"""
from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"scara_hil": ROOT / "src" / "scara_hil", "firmware_sim": ROOT / "firmware_sim"}


def modules() -> dict[str, Path]:
    found = {}
    for name, folder in PACKAGES.items():
        for path in sorted(folder.rglob("*.py")):
            parts = path.relative_to(folder).with_suffix("").parts
            dotted = ".".join((name, *parts))
            found[dotted.removesuffix(".__init__")] = path
    return found


def imports_of(dotted: str, path: Path, known: set[str]) -> set[str]:
    """Modules of the project `dotted` imports (relative imports resolved), at any depth."""
    package = dotted if path.name == "__init__.py" else dotted.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            stem = ".".join(p for p in (base if node.level else "", node.module or "") if p)
            names = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in known else stem for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != dotted:
                out.add(name)
    return out


def subpackage(dotted: str) -> str:
    parts = dotted.split(".")
    return ".".join(parts[:2]) if len(parts) > 2 else parts[0] if parts[0] == "firmware_sim" else dotted


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan)."""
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
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layers(graph: dict[str, set[str]], nodes: set[str]) -> dict[int, list[str]]:
    """Layer 1: what imports nothing of the project; each other one above all that it imports."""
    layer: dict[str, int] = {}

    def of(node: str) -> int:
        if node not in layer:
            layer[node] = 1 + max((of(t) for t in graph.get(node, ())), default=0)
        return layer[node]
    out = defaultdict(list)
    for node in nodes:
        out[of(node)].append(node)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=5)
    top = parser.parse_args().top
    mods = modules()
    known = set(mods)
    graph = {m: imports_of(m, p, known) for m, p in mods.items()}
    sizes = sorted(((len(p.read_text().splitlines()), m) for m, p in mods.items()), reverse=True)
    functions = []
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                functions.append((node.end_lineno - node.lineno + 1, f"{m}.{node.name}"))
    print("largest modules (lines): " + ", ".join(f"{m} {n}" for n, m in sizes[:top]))
    print("largest functions (lines): " + ", ".join(f"{f} {n}" for n, f in sorted(functions, reverse=True)[:top]))
    module_cycles = cycles(graph)
    print(f"module import cycles: {len(module_cycles)}" + "".join(f"\n  {' <-> '.join(c)}" for c in module_cycles))
    packages = defaultdict(set)
    for m, targets in graph.items():
        for t in targets:
            if subpackage(t) != subpackage(m):
                packages[subpackage(m)].add(subpackage(t))
    package_cycles = cycles(packages)
    print(f"subpackage import cycles: {len(package_cycles)}" + "".join(f"\n  {' <-> '.join(c)}" for c in package_cycles))
    if not package_cycles:
        print("layers (each imports only from those below it):")
        for number, names in sorted(layers(packages, {subpackage(m) for m in mods}).items(), reverse=True):
            print(f"  {number}  {', '.join(sorted(names))}")
    for place in ("scara_hil.loop", "scara_hil.analysis"):
        reached = sorted({subpackage(t) for m, ts in graph.items() if subpackage(m) == place for t in ts} - {place})
        print(f"{place} imports: {', '.join(reached)}")
    loop_third_party = set()
    for m, p in mods.items():
        if subpackage(m) == "scara_hil.loop":
            for node in ast.walk(ast.parse(p.read_text())):
                if isinstance(node, ast.Import):
                    loop_third_party |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and not node.level:
                    loop_third_party.add(node.module.split(".")[0])
    print(f"scara_hil.loop imports outside the project: {', '.join(sorted(loop_third_party - set(PACKAGES)))}")
    importers = defaultdict(set)
    for m, targets in graph.items():
        for t in targets:
            importers[t].add(m)
    widest = sorted(((len(v), k) for k, v in importers.items()), reverse=True)[:top]
    print("most imported: " + ", ".join(f"{k} by {n}" for n, k in widest))
    names = defaultdict(list)
    for m, p in mods.items():
        if m.startswith("scara_hil.") and p.name != "__init__.py":
            names[p.name].append(m)
    twice = {n: ms for n, ms in names.items() if len(ms) > 1}
    print("file names used twice in scara_hil: " + (", ".join(f"{n} ({', '.join(ms)})" for n, ms in twice.items()) or "none"))


if __name__ == "__main__":
    main()
