"""Imports point one way (docs/architecture.md): no cycle between modules, no import
against the declared layers, third-party frameworks only where they belong.

Every module of ``pneuma_gym``, ``tuning`` and ``agents`` is parsed with :mod:`ast`;
imports at module level, inside functions and under ``TYPE_CHECKING`` all count. A
failure names the file, the line and the import.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pneuma_gym", "tuning", "agents")
ARCHITECTURE = ROOT / "docs" / "architecture.md"

#: third-party top-level package -> predicate on the importing module's name
THIRD_PARTY_RULES = {
    "gymnasium": lambda m: (m.startswith("pneuma_gym.envs")
                            or unit_of(m) == "agents"),
    "gym": lambda m: False,  # the old OpenAI gym: never
    "torch": lambda m: unit_of(m) == "agents",
    "stable_baselines3": lambda m: unit_of(m) == "agents",
}


@dataclass(frozen=True)
class Import:
    """One import statement's target as seen from a module."""

    source: str     # importing module, e.g. "pneuma_gym.plots"
    target: str     # imported module (internal: a module of the tree) or top-level package
    internal: bool  # target is a module of the tree
    file: str       # path relative to the root
    line: int

    def where(self) -> str:
        return f"{self.file}:{self.line}: {self.source} imports {self.target}"


def discover(root: Path, packages: Iterable[str]) -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package ``__init__``) for every ``.py`` under packages."""
    modules = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_init = parts[-1] == "__init__"
            modules[".".join(parts[:-1] if is_init else parts)] = (path, is_init)
    return modules


def _lazy_table(tree: ast.Module) -> list[tuple[str, int]]:
    """Modules named in a lazy ``__init__``'s ``_PUBLIC = {name: module}`` table."""
    for node in tree.body:
        target = node.target if isinstance(node, ast.AnnAssign) else (
            node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1
            else None)
        if isinstance(target, ast.Name) and target.id == "_PUBLIC" and node.value is not None:
            table = ast.literal_eval(node.value)
            return [(module, node.lineno) for module in table.values()]
    return []


def collect_imports(root: Path, packages: Iterable[str]) -> tuple[set[str], list[Import]]:
    """All modules and all their imports (each resolved to the deepest module named)."""
    modules = discover(root, packages)
    found = []
    for name, (path, is_init) in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        package = name if is_init else name.rpartition(".")[0]
        raw: list[tuple[str, int]] = []
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                raw += [(alias.name, node.lineno) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*parts, *([node.module] if node.module else [])])
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    raw.append((full if full in modules else base, node.lineno))
        if is_init:
            raw += _lazy_table(tree)
        for target, line in raw:
            top = target.split(".")[0]
            internal = top in packages
            if internal:
                while target not in modules and "." in target:
                    target = target.rpartition(".")[0]
                if target not in modules:
                    raise AssertionError(f"{path}:{line}: {name} imports unknown {target}")
            else:
                target = top
            if target != name:
                found.append(Import(name, target, internal,
                                    path.relative_to(root).as_posix(), line))
    return set(modules), found


def unit_of(module: str) -> str:
    """The layering unit of a module (docs/architecture.md)."""
    parts = module.split(".")
    if parts[0] != "pneuma_gym":
        return parts[0]
    return ".".join(parts[:2])


def read_layers(path: Path = ARCHITECTURE) -> dict[str, int]:
    """Unit -> layer from the table of docs/architecture.md."""
    layers: dict[str, int] = {}
    for line in path.read_text().splitlines():
        match = re.match(r"\|\s*(\d+)\s*\|(.*?)\|", line)
        if match:
            for unit in re.findall(r"`([\w.]+)`", match.group(2)):
                assert unit not in layers, f"{path.name}: {unit} is on two layers"
                layers[unit] = int(match.group(1))
    return layers


def strongly_connected(nodes: Iterable[str], edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one node, sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return sorted(out)


def cycle_problems(modules: set[str], imports: list[Import]) -> list[str]:
    """One message per import inside a cycle of modules."""
    edges: dict[str, set[str]] = {}
    for imp in imports:
        if imp.internal:
            edges.setdefault(imp.source, set()).add(imp.target)
    problems = []
    for component in strongly_connected(modules, edges):
        members = set(component)
        inside = [imp.where() for imp in imports
                  if imp.internal and imp.source in members and imp.target in members]
        problems.append(f"import cycle between {', '.join(component)}: " + "; ".join(inside))
    return problems


def layer_problems(modules: set[str], imports: list[Import],
                   layers: dict[str, int]) -> list[str]:
    """Units missing from the table, and imports that do not point to a lower layer."""
    problems = [f"{unit} is not in the layer table of docs/architecture.md"
                for unit in sorted({unit_of(m) for m in modules} - set(layers))]
    problems += [f"docs/architecture.md lists {unit}, which does not exist"
                 for unit in sorted(set(layers) - {unit_of(m) for m in modules})]
    for imp in imports:
        if not imp.internal:
            allowed = THIRD_PARTY_RULES.get(imp.target)
            if allowed is not None and not allowed(imp.source):
                problems.append(f"{imp.where()} (not allowed in {unit_of(imp.source)})")
            continue
        source, target = unit_of(imp.source), unit_of(imp.target)
        if source == target or source not in layers or target not in layers:
            continue
        if source.startswith("pneuma_gym") and target in ("tuning", "agents"):
            problems.append(f"{imp.where()} (the library must not import {target})")
        elif layers[target] >= layers[source]:
            problems.append(f"{imp.where()} (layer {layers[source]} {source} -> layer "
                            f"{layers[target]} {target}: imports must point to a lower layer)")
    return problems


# --------------------------------------------------------------------------- the tree


@pytest.fixture(scope="module")
def tree() -> tuple[set[str], list[Import]]:
    return collect_imports(ROOT, PACKAGES)


def test_no_import_cycle_between_modules(tree: tuple[set[str], list[Import]]) -> None:
    problems = cycle_problems(*tree)
    assert not problems, "\n".join(problems)


def test_imports_follow_the_declared_layers(tree: tuple[set[str], list[Import]]) -> None:
    problems = layer_problems(*tree, read_layers())
    assert not problems, "\n".join(problems)


def test_the_layer_table_puts_the_physics_below_its_users() -> None:
    layers = read_layers()
    assert layers["pneuma_gym.params"] < layers["pneuma_gym.kinematics"] \
        < layers["pneuma_gym.plant"] < layers["pneuma_gym.rollout_kernel"] \
        < layers["pneuma_gym.rollout"] < layers["pneuma_gym.envs"] < layers["tuning"]
    assert layers["pneuma_gym.controllers"] == layers["pneuma_gym.plant"]  # no import either way
    assert layers["agents"] > layers["tuning"]  # its benchmark tunes with tuning


# --------------------------------------------------------------- the checker itself


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


LAYERS = {"pneuma_gym": 3, "pneuma_gym.low": 0, "pneuma_gym.high": 1, "pneuma_gym.sub": 1,
          "pneuma_gym.envs": 2, "tuning": 4}


def test_the_checker_finds_cycles_hidden_in_functions_and_type_checking(tmp_path: Path) -> None:
    _write(tmp_path, {
        "pneuma_gym/__init__.py": "",
        "pneuma_gym/low.py": "def f():\n    from pneuma_gym import high\n",
        "pneuma_gym/high.py": ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                               "    from pneuma_gym.low import f\n"),
    })
    problems = cycle_problems(*collect_imports(tmp_path, ["pneuma_gym"]))
    assert len(problems) == 1
    assert "pneuma_gym.high, pneuma_gym.low" in problems[0]
    assert "low.py:2: pneuma_gym.low imports pneuma_gym.high" in problems[0]
    assert "high.py:3: pneuma_gym.high imports pneuma_gym.low" in problems[0]


def test_a_package_reexporting_its_submodules_is_no_cycle(tmp_path: Path) -> None:
    _write(tmp_path, {
        "pneuma_gym/__init__.py": "",
        "pneuma_gym/sub/__init__.py": "from pneuma_gym.sub.a import A\nfrom .b import B\n",
        "pneuma_gym/sub/a.py": "from pneuma_gym.sub import b\nA = 1\n",
        "pneuma_gym/sub/b.py": "B = 2\n",
    })
    assert cycle_problems(*collect_imports(tmp_path, ["pneuma_gym"])) == []
    _write(tmp_path, {"pneuma_gym/sub/b.py": "from pneuma_gym.sub import A\nB = 2\n"})
    problems = cycle_problems(*collect_imports(tmp_path, ["pneuma_gym"]))
    assert len(problems) == 1 and "b.py:1: pneuma_gym.sub.b imports pneuma_gym.sub" in problems[0]


def test_the_checker_finds_imports_against_the_layers(tmp_path: Path) -> None:
    _write(tmp_path, {
        "pneuma_gym/__init__.py": "_PUBLIC = {'X': 'pneuma_gym.high'}\n",
        "pneuma_gym/low.py": "import numpy\n",
        "pneuma_gym/high.py": "from pneuma_gym import low\nimport gymnasium\n",
        "pneuma_gym/sub/__init__.py": "from .. import high\n",
        "pneuma_gym/envs/__init__.py": "import gymnasium.spaces\ndef f():\n    import tuning\n",
        "tuning/__init__.py": "import pneuma_gym\nimport torch\n",
    })
    modules, imports = collect_imports(tmp_path, ["pneuma_gym", "tuning"])
    problems = layer_problems(modules, imports, LAYERS)
    assert any("high.py:2: pneuma_gym.high imports gymnasium" in p for p in problems)
    assert any("__init__.py:1: pneuma_gym.sub imports pneuma_gym.high (layer 1" in p
               for p in problems)
    assert any("__init__.py:3: pneuma_gym.envs imports tuning (the library must not" in p
               for p in problems)
    assert any("tuning imports torch" in p for p in problems)
    assert len(problems) == 4, problems  # the lazy table and numpy are fine
    assert layer_problems(modules, imports, {**LAYERS, "agents": 4})[0] == \
        "docs/architecture.md lists agents, which does not exist"
    without_sub = {unit: layer for unit, layer in LAYERS.items() if unit != "pneuma_gym.sub"}
    assert layer_problems(modules, imports, without_sub)[0] == \
        "pneuma_gym.sub is not in the layer table of docs/architecture.md"
