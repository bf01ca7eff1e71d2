"""The layers of hoexp, read from the source: imports point down, and there are no import circles.

Every ``import`` and ``from ... import`` counts, at module level or inside a function (a lazy
import is still a dependency). See docs/architecture.md for the picture.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "hoexp"

LAYERS = [
    ("hoexp.errors",),  # infrastructure at the root
    ("hoexp.parallel", "hoexp.plan"),
    ("hoexp.sim", "hoexp.analysis"),  # the pure tick and the pure identification numerics
    ("hoexp.recording",),
    ("hoexp.interfaces",),  # the station's keys, encodings and schemas (its generator reads the recording schemas)
    ("hoexp.experiment", "hoexp.exchange"),  # runs and sessions; data in and out
    ("hoexp.station",),
    ("hoexp.reports",),
    ("hoexp.montecarlo", "hoexp.replay", "hoexp.console"),
    ("hoexp.study",),  # the results section: runs the analysis, the fit and the Monte Carlo study
    ("hoexp.cli",),
    ("hoexp.__main__",),
]
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}


def modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = modules()


def unit_of(module: str) -> str | None:
    """The layer unit (package or root module) a module belongs to; None for ``hoexp`` itself."""
    for unit in sorted(RANK, key=len, reverse=True):
        if module == unit or module.startswith(unit + "."):
            return unit
    return None


def imports_of(module: str) -> set[str]:
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "hoexp"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "hoexp":
                continue
            for alias in node.names:  # `from pkg import submodule` depends on the submodule
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in MODULES else target)
    return {m for m in found if m != module}


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_belongs_to_a_layer():
    assert not [m for m in MODULES if m != "hoexp" and unit_of(m) is None]


def test_imports_point_down():
    bad = []
    for module, targets in GRAPH.items():
        here = unit_of(module)
        for target in targets:
            there = unit_of(target)
            if there is None or here is None or there == here:
                continue
            if RANK[there] >= RANK[here]:
                bad.append(f"{module} imports {target} ({there} is not below {here})")
    assert not bad, "\n".join(sorted(bad))


def test_no_import_circles():
    # Tarjan's strongly connected components over modules
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in GRAPH.get(v, ()):
            if w not in GRAPH:
                continue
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
                comps.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not comps, comps
