"""The house plan, read from the sources: which package may import which, and no module cycle.

Every ``import`` and ``from ... import`` of every module is read with ``ast``,
lazy ones inside functions included, plus ``importlib.import_module("...")``
with a literal name. The arrows allowed (docs/architecture.md):

- ``prunefc`` (shared bottom layer) imports none of ours;
- ``cext`` (the C kernels' Python face) imports none of ours;
- ``firmware_py`` imports ``prunefc`` and ``cext`` only;
- ``sim_bridge`` imports ``prunefc`` only;
- ``gcs`` imports ``prunefc`` only;
- ``lab`` (orchestration) may import every package.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = ("prunefc", "cext", "firmware_py", "sim_bridge", "gcs", "lab")
ALLOWED = {
    "prunefc": set(),
    "cext": set(),
    "firmware_py": {"prunefc", "cext"},
    "sim_bridge": {"prunefc"},
    "gcs": {"prunefc"},
    "lab": {"prunefc", "cext", "firmware_py", "sim_bridge", "gcs"},
}


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(path: Path, root: Path = ROOT) -> set[str]:
    """Absolute names of everything ``path`` imports (relative imports resolved)."""
    mod = module_name(path, root)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                prefix = ".".join(base)
                target = f"{prefix}.{node.module}" if node.module else prefix
            else:
                target = node.module or ""
            out.add(target)
            # `from pkg import module` imports pkg.module
            out.update(f"{target}.{a.name}" for a in node.names)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            out.add(node.args[0].value)
    return out


def source_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (only names that exist as modules or packages)."""
    files = [p for pkg in OURS for p in (root / pkg).rglob("*.py")]
    modules = {module_name(p, root): p for p in files}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        for target in imports_of(path, root):
            # the longest prefix of the import that is one of our modules
            parts = target.split(".")
            while parts and ".".join(parts) not in modules:
                parts.pop()
            if parts and ".".join(parts) != name:
                deps.add(".".join(parts))
        graph[name] = deps
    return graph


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for mod, deps in sorted(graph.items()):
        top = mod.split(".")[0]
        for dep in sorted(deps):
            other = dep.split(".")[0]
            if other != top and other not in ALLOWED[top]:
                bad.append(f"{mod} -> {dep}")
    return bad


def module_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module, and self-loops (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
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


# A package's __init__ re-exporting its own submodules is not a cycle of the design: the
# package is its modules' namespace. Only edges between distinct, non-__init__ modules count
# for cycles, plus a submodule importing a sibling package's __init__.
def _without_own_package_inits(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    return {m: {d for d in deps if not (m.startswith(d + ".") or d.startswith(m + "."))} for m, deps in graph.items()}


def test_every_arrow_between_packages_is_an_allowed_one():
    graph = source_graph()
    assert len(graph) > 60
    assert layer_violations(graph) == []


def test_no_import_cycle_between_modules():
    assert module_cycles(_without_own_package_inits(source_graph())) == []


@pytest.mark.parametrize("package,module,line,allowed", [
    ("gcs", "client.py", "from firmware_py.links import signing_timestamp_now", False),
    ("firmware_py", "bench.py", "def f():\n    from lab import loop\n", False),
    ("cext", "reference.py", "from prunefc import geometry", False),
    ("prunefc", "thing.py", "import importlib\nimportlib.import_module('sim_bridge.plant')", False),
    ("lab", "x.py", "from firmware_py import core\nfrom sim_bridge import plant", True),
])
def test_the_check_catches_the_arrows_it_forbids(tmp_path, package, module, line, allowed):
    """The checker on a synthetic tree: today's kind of violation is found, lazy and dynamic ones too."""
    for pkg in OURS:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    for dep in ("firmware_py/links.py", "firmware_py/core.py", "sim_bridge/plant.py", "prunefc/geometry.py",
                "lab/loop.py"):
        (tmp_path / dep).write_text("")
    (tmp_path / package / module).write_text(line + "\n")
    assert (layer_violations(source_graph(tmp_path)) == []) is allowed


def test_the_cycle_check_finds_a_cycle(tmp_path):
    for pkg in OURS:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "prunefc" / "a.py").write_text("def f():\n    from . import b\n")
    (tmp_path / "prunefc" / "b.py").write_text("from prunefc.a import f\n")
    assert module_cycles(_without_own_package_inits(source_graph(tmp_path))) == [["prunefc.a", "prunefc.b"]]


def test_architecture_doc_lists_every_module():
    """docs/architecture.md's module table names every source module (or the folder that holds it)."""
    doc = (ROOT / "docs" / "architecture.md").read_text()
    section = doc[doc.index("## Modules, one job each"):]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    missing = []
    for pkg in OURS:
        for path in sorted((ROOT / pkg).rglob("*.py")) + sorted((ROOT / pkg).rglob("*.pyx")):
            if path.name in ("__init__.py", "__main__.py"):
                continue
            rel = path.relative_to(ROOT)
            folders = [f"`{'/'.join(rel.parts[:k])}/`" for k in range(2, len(rel.parts))]
            covered = any(
                (f"`{rel}`" in row) or any(f in row for f in folders)
                or (f"`{rel.parts[0]}/" in row and f"`{path.name}`" in row)
                for row in rows)
            if not covered:
                missing.append(str(rel))
    assert missing == []
