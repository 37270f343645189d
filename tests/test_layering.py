"""The packages' dependencies point one way (docs/architecture.md): every module imports, no
import cycle, and the robot layers never reach into the introspection library or the simulation."""
import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("atomic_io", "drivers", "controllers", "fsm", "sim_drivers", "introspection")
# what each package may import of the project (commands, the application layer, may import all)
ALLOWED = {
    "atomic_io": set(),
    "drivers": {"atomic_io"},
    "controllers": {"atomic_io", "drivers"},
    "fsm": {"atomic_io", "drivers", "controllers"},
    "sim_drivers": {"atomic_io", "drivers"},
    "introspection": {"atomic_io"},
}
TARGET = re.compile(r"^(%s)(\.\w+)*(:[\w.]+)?$" % "|".join(PACKAGES))


def _modules():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            yield ".".join(parts[:-1] if parts[-1] == "__init__" else parts), path


MODULES = dict(_modules())


def _imports(name, path, module_level_only):
    """Project modules imported by `name` (relative imports resolved), with their line numbers."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes = tree.body if module_level_only else list(ast.walk(tree))
    if module_level_only:  # statements inside if/try at module level count too
        nodes = [n for top in tree.body for n in ast.walk(top)
                 if not isinstance(top, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))]
    for node in nodes:
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for target in targets:
            if target.split(".")[0] in PACKAGES:
                yield target, node.lineno


def _layer(name):
    top = name.split(".")[0]
    return "commands" if name.startswith("introspection.commands") or name == "introspection.cli" else top


@pytest.mark.parametrize("name", sorted(MODULES))
def test_every_module_imports(name):
    importlib.import_module(name)


def test_each_layer_imports_only_the_layers_beneath_it():
    wrong = []
    for name, path in MODULES.items():
        layer = _layer(name)
        if layer == "commands":
            continue
        allowed = ALLOWED[layer] | {layer}
        for target, line in _imports(name, path, module_level_only=False):
            top = target.split(".")[0]
            if top not in allowed or (layer == "introspection" and _layer(target) == "commands"):
                wrong.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert wrong == []


def test_robot_layers_name_no_upper_module_in_strings_either():
    """A "module:attribute" string (an import by name) counts as an import."""
    wrong = []
    for name, path in MODULES.items():
        layer = _layer(name)
        if layer not in ("drivers", "controllers", "fsm"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and TARGET.match(node.value):
                module = node.value.split(":")[0]  # entry-point group names are no modules
                if module in MODULES and module.split(".")[0] not in ALLOWED[layer] | {layer}:
                    wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} names {node.value!r}")
    assert wrong == []


def test_no_import_cycle():
    """Between modules, counting the imports inside functions too (a deferred import hides a
    cycle from the interpreter, not from a reader)."""
    graph = {}
    for name, path in MODULES.items():
        deps = set()
        for target, _ in _imports(name, path, module_level_only=False):
            # "from a.b import c" names a.b.c when c is a module, else a.b
            deps.add(target if target in MODULES else target.rpartition(".")[0] if
                     target.rpartition(".")[0] in MODULES else target)
        graph[name] = {d for d in deps if d in MODULES and d != name}
    # a package imports its own submodules from __init__; only cycles between modules count,
    # so drop the edges from a module to the packages that contain it
    for name in graph:
        graph[name] = {d for d in graph[name] if not name.startswith(d + ".")}
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert cycles == []
