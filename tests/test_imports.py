"""The import graph: no cycle, and imports go one way, ``hardware`` ← ``mjx_reach`` ← ``eval`` ←
``train`` ← the CLI (``train.cli``); nothing imports the CLI or ``bench/``.

Every module is parsed with ``ast``: module-level and function-level imports alike, relative ones
resolved, ``from x import y`` an import of the module ``x.y`` when there is one (else of ``x``).
An import names the deepest project module it reaches (``import mjx_reach.render.capture`` is
one of ``mjx_reach.render.capture``); outside modules (NumPy, JAX) are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("hardware", "mjx_reach", "eval", "train")
"""The packages, lowest first: a module may import its own layer or the ones before it."""
CLI = "train.cli"
SCRIPTS = "bench"


def project_modules(root: Path, folders) -> dict[str, Path]:
    """``{dotted name: file}`` of every ``.py`` file under ``root/<folder>`` (``__init__.py``:
    its package's name)."""
    modules = {}
    for folder in folders:
        for path in sorted((root / folder).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _deepest(name: str, modules) -> str | None:
    """``name`` or its nearest enclosing project module (None outside the project)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(name: str, path: Path, modules) -> dict[str, int]:
    """``{imported project module: first line}`` of module ``name``, wherever the import is."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            targets = [f"{base}.{alias.name}" if base else alias.name for alias in node.names]
            targets = [t if t in modules else base for t in targets]
        for target in targets:
            module = _deepest(target, modules)
            if module is not None and module != name:
                found.setdefault(module, node.lineno)
    return found


def import_graph(root: Path, folders) -> dict[str, dict[str, int]]:
    modules = project_modules(root, folders)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def find_cycle(graph: dict[str, dict]) -> list[str] | None:
    """One import cycle as ``[a, b, ..., a]``, or None when the graph has none."""
    state: dict[str, str] = {}  # "open" while on the path, "done" once explored
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = "done"
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def rank(module: str, layers=LAYERS, cli: str = CLI) -> int:
    """A module's place in the order: its package's index; the CLI above every package."""
    return len(layers) if module == cli else layers.index(module.split(".")[0])


def wrong_way(graph, layers=LAYERS, cli: str = CLI, scripts: str = SCRIPTS) -> list[str]:
    """Every import that goes up the layers, or into the CLI or a script, as ``a:line -> b``."""
    bad = []
    for module, imported in sorted(graph.items()):
        for target, line in sorted(imported.items()):
            into_script = target.split(".")[0] == scripts
            if into_script or target == cli:
                bad.append(f"{module}:{line} -> {target}")
            elif module.split(".")[0] != scripts and rank(target, layers, cli) > rank(
                module, layers, cli
            ):
                bad.append(f"{module}:{line} -> {target}")
    return bad


@pytest.fixture(scope="module")
def graph():
    return import_graph(ROOT, (*LAYERS, SCRIPTS))


def test_the_graph_holds_every_module_and_its_function_level_imports(graph):
    assert {"hardware.policy", "mjx_reach.render.commands", "eval.report", CLI} <= set(graph)
    assert "bench.offpolicy" in graph
    # the CLI imports the runner only inside its commands (cheap --help): still an edge
    assert "train.runner" in graph[CLI] and "train.runner" not in graph["train.config"]


def test_no_import_cycle(graph):
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_imports_go_one_way_and_nothing_imports_the_cli_or_bench(graph):
    assert wrong_way(graph) == []


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_checker_finds_a_function_level_cycle_and_a_wrong_way_import(tmp_path):
    _write(
        tmp_path,
        {
            "low/__init__.py": "",
            "low/a.py": "import os\nfrom . import b\n",
            "low/b.py": "def f():\n    from low.c import g\n",  # lazy: still an import
            "low/c.py": "from .a import x\n",
            "high/__init__.py": "",
            "high/d.py": "from low import a\n",
            "high/cli.py": "import high.d\n",
        },
    )
    g = import_graph(tmp_path, ("low", "high"))
    assert g["low.a"] == {"low.b": 2} and g["low.c"] == {"low.a": 1}
    assert find_cycle(g) == ["low.a", "low.b", "low.c", "low.a"]
    layers = ("low", "high")
    assert wrong_way(g, layers, cli="high.cli") == []
    _write(tmp_path, {"low/c.py": "x = 1\n", "low/e.py": "import high.cli\nimport high.d\n"})
    g = import_graph(tmp_path, ("low", "high"))
    assert find_cycle(g) is None
    assert wrong_way(g, layers, cli="high.cli") == ["low.e:1 -> high.cli", "low.e:2 -> high.d"]
