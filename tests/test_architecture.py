"""The package structure of docs/architecture.md: imports run one way.

Every import in ``src/`` (at module level or inside a function; not those
only for type checkers) is an edge of the module graph; the graph has no cycle, and each folder imports only
the floors below it.
"""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: What each part may import, besides the standard library and third-party
#: packages (docs/architecture.md, "Layers"): a name allows that module and
#: everything below it, ``=name`` that module alone (a package's
#: ``__init__``, e.g. for ``__version__``).
ALLOWED = {
    "flapcfd.kernels": ("flapcfd.kernels",),
    "flapcfd.config": (),
    "flapcfd.threads": (),
    "flapcfd.case": ("flapcfd.config",),
    "flapcfd.results": (),
    "flapcfd.settling": (),
    "flapcfd.wing": ("flapcfd.config", "flapcfd.case", "flapcfd.results", "flapcfd.wing"),
    "flapcfd.mesh": ("flapcfd.config", "flapcfd.case", "flapcfd.wing", "flapcfd.kernels",
                     "flapcfd.mesh"),
    "flapcfd.io": ("=flapcfd", "flapcfd.config", "flapcfd.case", "flapcfd.results",
                   "flapcfd.wing", "flapcfd.mesh", "flapcfd.io"),
    "flapcfd.solver": ("flapcfd",),
    "flapcfd.cli": ("flapcfd",),
    "flapcfd": ("flapcfd",),
    "derivs.problem": ("flapcfd.case", "flapcfd.wing"),
    "derivs": ("flapcfd", "derivs"),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, name: str, modules: set[str]) -> set[str]:
    """Modules of src/ (and tools/) that ``name`` imports anywhere in its file;
    ``from package import module`` counts as an import of the module."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and getattr(block.test, "id", None) == "TYPE_CHECKING"
                   for n in ast.walk(block)}  # never executed: no edge
    out = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = {f"{mod}.{a.name}" for a in node.names} & modules
            out.update(subs if subs and len(subs) == len(node.names) else {mod} | subs)
    return {m for m in out if m.split(".")[0] in ("flapcfd", "derivs", "tools")}


def _graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        deps = _imports(path, name, set(files))
        graph[name] = {m for m in deps if (m in files or m.startswith("tools")) and m != name}
    return graph


def _rule(name: str) -> tuple[str, tuple[str, ...]]:
    best = max((k for k in ALLOWED if _allows(k, name)), key=len)
    return best, ALLOWED[best]


def _allows(rule: str, dep: str) -> bool:
    if rule.startswith("="):
        return dep == rule[1:]
    return dep == rule or dep.startswith(rule + ".")


def test_no_import_cycle():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycle = stack[stack.index(m):] + [m]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if m not in state and m in graph:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_each_part_imports_only_the_floors_below():
    bad = []
    for name, deps in _graph().items():
        part, allowed = _rule(name)
        for dep in deps:
            if dep.startswith("tools"):
                bad.append(f"{name} imports {dep} (tools/ is not part of the library)")
            elif not any(_allows(a, dep) for a in allowed + (part,)):
                bad.append(f"{name} imports {dep} ({part} may import {', '.join(allowed)})")
    assert not bad, "\n".join(sorted(bad))


def test_the_checker_sees_a_cycle(tmp_path, monkeypatch):
    """The cycle test can fail: two modules importing each other are caught."""
    pkg = tmp_path / "derivs"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from derivs.b import x\n")
    (pkg / "b.py").write_text("def f():\n    from derivs import a\n")
    monkeypatch.setattr(__import__(__name__), "SRC", tmp_path)
    with pytest.raises(pytest.fail.Exception, match="import cycle: derivs.a -> derivs.b"):
        test_no_import_cycle()


def test_the_checker_sees_a_floor_broken(tmp_path, monkeypatch):
    """The floor test can fail: the wing importing the solver is caught."""
    for pkg in ("flapcfd", "flapcfd/wing", "flapcfd/solver"):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "flapcfd/solver/flow.py").write_text("")
    (tmp_path / "flapcfd/wing/loads.py").write_text("from flapcfd.solver.flow import x\n")
    monkeypatch.setattr(__import__(__name__), "SRC", tmp_path)
    with pytest.raises(AssertionError, match="flapcfd.wing.loads imports flapcfd.solver.flow"):
        test_each_part_imports_only_the_floors_below()


def test_no_file_points_outside_the_repository():
    """The repository stands on its own: no file names a document outside it
    (the method is docs/method.md).  Files: what git tracks or would track."""
    import subprocess

    root = SRC.parent
    try:
        listed = subprocess.run(["git", "-C", str(root), "ls-files", "-co", "--exclude-standard"],
                                capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    spec = "SP" + "EC"  # spelled in parts so that this file does not match itself
    outside = ("../" + "shared", "shared/" + spec, spec + ".md", spec + " §")
    bad = []
    for rel in listed:
        path = root / rel
        if path.suffix in (".png", ".h5") or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        bad += [f"{rel}: {s}" for s in outside if s in text]
    assert not bad, "\n".join(bad)
