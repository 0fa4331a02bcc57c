"""The layering of the package: the plant never depends on the controller, and no import cycles.

Every ``import`` and ``from ... import`` of every module is read with :mod:`ast`, at module level
and inside functions alike (a lazy import is still a dependency), and resolved to a module of
the package (``usmc.synth.design`` is the package's ``__init__``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import usmc

ROOT = Path(usmc.__file__).parent


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in ROOT.rglob("*.py")}


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules that ``path`` imports (``from a.b import c`` gives a.b.c if a module)."""
    out = set()
    this = _module_name(path)
    package = this if path.name == "__init__.py" else this.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rsplit(".", 1)[0] if "." in name else ""
            if name and name != this:
                out.add(name)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(path, modules) for name, path in modules.items()}


def test_models_import_nothing_from_synth_or_reports():
    graph = _graph()
    bad = {
        (m, dep)
        for m, deps in graph.items()
        if m.startswith("usmc.models")
        for dep in deps
        if dep.startswith(("usmc.synth", "usmc.reports", "usmc.commands", "usmc.cli"))
    }
    assert not bad, f"the plant layer imports the controller or the front ends: {sorted(bad)}"


def test_synth_does_not_import_reports_or_cli():
    graph = _graph()
    bad = {
        (m, dep)
        for m, deps in graph.items()
        if m.startswith("usmc.synth")
        for dep in deps
        if dep.startswith(("usmc.reports", "usmc.commands", "usmc.cli"))
    }
    assert not bad, sorted(bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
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


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    graph = _graph()
    # A package's __init__ re-exporting its own submodules is not a cycle of dependencies.
    for name in list(graph):
        if (ROOT.parent / name.replace(".", "/") / "__init__.py").exists():
            graph[name] = {d for d in graph[name] if not d.startswith(name + ".")}
    assert _cycles(graph) == []


#: The stages inside usmc.synth, lowest first: a module imports only from its own stage or lower ones.
SYNTH_LAYERS = (
    ("motion",),
    ("design",),
    ("law",),
    ("gains",),
    ("api", "pipeline"),
    ("ratescan", "estimate", "identify"),
    ("sim",),
    ("run", "export"),
)


def _synth_stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[2] if len(parts) >= 3 and parts[1] == "synth" else None


def test_synth_stages_import_one_way():
    rank = {name: i for i, names in enumerate(SYNTH_LAYERS) for name in names}
    graph = _graph()
    stages = {_synth_stage(m) for m in graph} - {None}
    assert stages <= set(rank), f"stages without a layer: {sorted(stages - set(rank))}"
    bad = sorted(
        (m, dep)
        for m, deps in graph.items()
        if _synth_stage(m)
        for dep in deps
        if _synth_stage(dep)
        and _synth_stage(dep) != _synth_stage(m)
        and rank[_synth_stage(dep)] > rank[_synth_stage(m)]
    )
    assert not bad, f"imports against the flow motion -> design -> law -> gains -> pipeline -> sim -> run: {bad}"


# --------------------------------------------------------------------------- other packages' privates


def _private_uses(tree: ast.AST) -> list[str]:
    """Imports of, and attribute accesses to, names with a leading underscore of other packages.

    ``from pkg._x import y``, ``import pkg._x``, ``from pkg import _x``, and ``name._x`` (or
    ``name.a._x``) where ``name`` is bound by an import of another package (``ca._x``,
    ``typer.core._x``, ``Parser._x``); dunder names (``__name__``) are public."""

    def private(name: str) -> bool:
        return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))

    foreign: set[str] = set()
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and not node.module.startswith("usmc") and node.level == 0:
            if any(private(part) for part in node.module.split(".")):
                out.append(f"from {node.module} import ...")
            out += [f"from {node.module} import {a.name}" for a in node.names if private(a.name)]
            foreign.update(a.asname or a.name for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("usmc"):
                    continue
                foreign.add((a.asname or a.name).split(".")[0])
                if any(private(part) for part in a.name.split(".")):
                    out.append(f"import {a.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and private(node.attr):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in foreign:
                out.append(f"line {node.lineno}: {base.id}...{node.attr}")
    return out


def test_usmc_uses_no_private_name_of_another_package():
    found = {}
    for name, path in _modules().items():
        uses = _private_uses(ast.parse(path.read_text()))
        if uses:
            found[name] = uses
    assert not found, found


def test_the_check_finds_private_names():
    code = (
        "import typer._click\nfrom matplotlib import _mathtext\n"
        "from typer._coercion import X\nimport casadi as ca\nca._x\n"
    )
    assert len(_private_uses(ast.parse(code))) == 4
    assert _private_uses(ast.parse("import numpy as np\nself._cache\nnp.__version__\n")) == []
    assert (
        len(_private_uses(ast.parse("from matplotlib.mathtext import MathTextParser\nMathTextParser._parser\n"))) == 1
    )


def test_no_upper_pin_on_matplotlib_and_typst_is_a_dependency():
    import tomllib

    deps = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["dependencies"]
    mpl = [d for d in deps if d.startswith("matplotlib")]
    assert mpl and "<" not in mpl[0]
    assert any(d.startswith("typst") for d in deps)
