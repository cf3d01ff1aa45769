"""The package's shape, counted from its source: no import cycles (imports inside functions
included), no module reading another module's private names, small modules and functions.

These are the seams the controller, the planner and new primitive types plug into; a change
that breaks one fails here, with the place named."""

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "uaibot_davinci"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 120


def _modules() -> dict[str, Path]:
    mods = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts)
        mods[name[:-len(".__init__")] if name.endswith(".__init__") else name] = path
    return mods


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(encoding="utf-8")) for name, path in MODULES.items()}


def _target(module: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    if not MODULES[module].name == "__init__.py":
        base = base[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str) -> set[str]:
    """Package modules that ``module`` imports anywhere in its body (functions included);
    ``from package import submodule`` counts as importing the submodule."""
    found = set()
    for node in ast.walk(TREES[module]):
        if isinstance(node, ast.ImportFrom):
            tgt = _target(module, node)
            for alias in node.names:
                sub = f"{tgt}.{alias.name}"
                found.add(sub if sub in MODULES else tgt)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {m for m in found if m in MODULES and m != module}


def _cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan). A package's
    ``__init__`` re-exporting its own submodules is not a cycle with them."""
    graph = {m: {t for t in _imports(m) if not (MODULES[m].name == "__init__.py"
                                                and t.startswith(m + "."))} for m in MODULES}
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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

    for v in graph:
        if v not in index:
            visit(v)
    return out


def _own_names(tree: ast.AST) -> set[str]:
    """Every name a module defines or assigns (functions, classes, attributes it stores,
    parameters, keywords): a private name among them is the module's own."""
    names = set()
    for n in ast.walk(tree):
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(n.name)
        elif isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store):
            names.add(n.attr)
        elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            names.add(n.id)
        elif isinstance(n, ast.arg):
            names.add(n.arg)
        elif isinstance(n, ast.keyword) and n.arg:
            names.add(n.arg)
    return names


def _private_reaches() -> list[str]:
    out = []
    for module, tree in TREES.items():
        own = _own_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                out += [f"{module}:{node.lineno} imports {a.name}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
            elif isinstance(node, ast.Attribute) and node.attr.startswith("_") \
                    and not node.attr.startswith("__") and node.attr not in own:
                out.append(f"{module}:{node.lineno} reads {ast.unparse(node)}")
    return out


#: Reaches into a library's (not our) private names, each justified where it is made.
ALLOWED = {
    "uaibot_davinci._numba": ("._py_func", "._locator_classes", "._cache"),
}


def test_no_import_cycles():
    assert _cycles() == []


def test_no_module_reads_another_modules_private_names():
    bad = [r for r in _private_reaches()
           if not any(r.startswith(m + ":") and any(a in r for a in allowed)
                      for m, allowed in ALLOWED.items())]
    assert bad == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_and_functions_are_small(module):
    lines = MODULES[module].read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_MODULE_LINES, f"{module}: {lines} lines"
    long = [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(TREES[module])
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
            and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert long == []
