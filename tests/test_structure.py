"""The shape of the code, read from its own imports (``ast``, every import statement,
function-level ones included): no import cycle in ``sim/`` or ``estimator/``,
``estimator/`` never imports ``sim/`` (it must run on real flight data), and no private
name (``_x``) imported from another module. The cycle finder is stdlib
``graphlib.TopologicalSorter`` (its CycleError names one cycle)."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("sim", "estimator")


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules(root: Path = ROOT, packages=PACKAGES) -> dict[str, Path]:
    """``{dotted module name: file}`` of every .py file under the packages."""
    return {module_name(p, root): p for pkg in packages for p in sorted((root / pkg).rglob("*.py"))}


def imports_of(name: str, source: str, modules) -> list[tuple[str, str, int]]:
    """``(imported module, imported name or "", line)`` for every import in ``source`` of a
    project module; ``from a import b`` is module ``a.b`` when that is a module."""
    package = name if name in modules and Path(modules[name]).name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, "", node.lineno) if sub in modules else (base, a.name, node.lineno))
    return [(m, n, line) for m, n, line in out if m.split(".")[0] in PACKAGES or m in modules]


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """``{module: set of project modules it imports}`` (self-imports left out)."""
    graph = {}
    for name, path in modules.items():
        deps = {m for m, _, _ in imports_of(name, path.read_text(encoding="utf-8"), modules)}
        graph[name] = {m for m in deps if m in modules and m != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (``[a, b, …, a]``), or None."""
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        return list(exc.args[1])
    return None


# --------------------------------------------------------------- the finder itself

def test_cycle_finder_finds_a_planted_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    cycle = find_cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1] and set(cycle) == {"a", "b", "c"}
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set(), "d": {"a", "c"}}) is None


def test_import_reader_sees_lazy_relative_and_from_imports(tmp_path):
    (tmp_path / "sim" / "sub").mkdir(parents=True)
    (tmp_path / "sim" / "__init__.py").write_text("")
    (tmp_path / "sim" / "sub" / "__init__.py").write_text("from .leaf import thing\n")
    (tmp_path / "sim" / "sub" / "leaf.py").write_text("def f():\n    from sim import top\n")
    (tmp_path / "sim" / "top.py").write_text("from sim.sub import thing, _private\n")
    modules = project_modules(tmp_path, ("sim",))
    graph = import_graph(modules)
    assert graph["sim.sub"] == {"sim.sub.leaf"}
    assert graph["sim.sub.leaf"] == {"sim.top"}
    assert graph["sim.top"] == {"sim.sub"}
    assert set(find_cycle(graph)) == {"sim.sub", "sim.sub.leaf", "sim.top"}
    names = [n for m, n, _ in imports_of("sim.top", modules["sim.top"].read_text(), modules)]
    assert "_private" in names


# --------------------------------------------------------------- the project

MODULES = project_modules()


def test_no_import_cycle():
    assert len(MODULES) > 30
    cycle = find_cycle(import_graph(MODULES))
    assert cycle is None, "import cycle: " + " → ".join(cycle)


def test_estimator_never_imports_sim():
    bad = [f"{name} line {line}: imports {m}"
           for name, path in MODULES.items() if name.split(".")[0] == "estimator"
           for m, _, line in imports_of(name, path.read_text(encoding="utf-8"), MODULES)
           if m.split(".")[0] == "sim"]
    assert not bad, "\n".join(bad)


def test_no_private_name_imported_across_modules():
    bad = [f"{name} line {line}: from {m} import {n}"
           for name, path in MODULES.items()
           for m, n, line in imports_of(name, path.read_text(encoding="utf-8"), MODULES)
           if n.startswith("_") and not n.startswith("__") and m != name]
    assert not bad, "\n".join(bad)


def test_long_module_says_why():
    """A module over about 700 lines says at its top (its docstring) why it is one module."""
    bad = []
    for name, path in MODULES.items():
        text = path.read_text(encoding="utf-8")
        doc = ast.get_docstring(ast.parse(text)) or ""
        if text.count("\n") > 700 and "one module" not in doc.lower():
            bad.append(f"{name}: {text.count(chr(10))} lines and no reason at its top")
    assert not bad, "\n".join(bad)
