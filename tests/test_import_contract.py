"""The import contract (README.md, Layout of the code): the libraries import nothing of the application; inside
chelonia each room imports only the rooms below it; no import circle anywhere. Read from the source (AST), so
function-level imports, `if TYPE_CHECKING:` imports and `importlib.import_module("...")` calls count as much as
module-level ones."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("chelonia", "laminate", "fins", "hardware", "learning")
LIBRARIES = ("laminate", "fins", "hardware", "learning")
# what each library may import of the others: fins -> laminate; hardware -> learning for the protocol
# (learning/protocol.py)
LIBRARY_USES = {"laminate": set(), "learning": set(), "fins": {"laminate"}, "hardware": {"learning"}}
# chelonia from the top down: the faces (the package, `python -m chelonia`, the public names chelonia.design,
# chelonia.api and chelonia.render, the Gymnasium environments chelonia.gym), the rooms, and the base every room
# may use
FACES = ("chelonia", "chelonia.__main__", "chelonia.design", "chelonia.api", "chelonia.render", "chelonia.gym")
ROOMS = ("cli", "present", "jobs", "fabricate", "store", "model")
BASE = ("chelonia.errors", "chelonia.version", "chelonia.markdown_text")


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the packages by dotted name (a package by its own name)."""
    found = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _imported(node: ast.AST, name: str, is_package: bool) -> list[str]:
    """The dotted names an import statement or an importlib.import_module("literal") call names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            here = name.split(".") if is_package else name.split(".")[:-1]
            base = ".".join(here[: len(here) - node.level + 1] + ([node.module] if node.module else []))
        return [f"{base}.{a.name}" for a in node.names]  # a name that is no module stands for `base`
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "import_module"
        and node.args
        and isinstance(node.args[0], ast.Constant)
        and isinstance(node.args[0].value, str)
    ):
        return [node.args[0].value]
    return []


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the modules of the packages it imports, anywhere in its source."""
    mods = modules(root)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            for dotted in _imported(node, name, path.name == "__init__.py"):
                while dotted and dotted not in mods:  # `from pkg import function` -> pkg
                    dotted = dotted.rpartition(".")[0]
                if dotted and dotted != name:
                    targets.add(dotted)
        graph[name] = targets
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def rank(module: str) -> int:
    """0 for a face, 1 + the room's place from the top for a room, len(ROOMS) + 1 for the base."""
    if module in FACES:
        return 0
    if module in BASE:
        return len(ROOMS) + 1
    room = module.split(".")[1]
    return 1 + ROOMS.index(room)


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """`a -> b` for every import inside chelonia from a room to a room above it (or to a face)."""
    bad = []
    for a, targets in sorted(graph.items()):
        if not a.startswith("chelonia"):
            continue
        for b in sorted(targets):
            if b.startswith("chelonia") and a not in FACES and rank(b) < rank(a):
                bad.append(f"{a} -> {b}")
    return bad


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_there_is_no_import_circle_anywhere(graph):
    assert circles(graph) == []


def test_the_libraries_import_nothing_of_chelonia_and_only_what_the_design_allows(graph):
    bad = []
    for a, targets in sorted(graph.items()):
        lib = a.partition(".")[0]
        if lib not in LIBRARIES:
            continue
        for b in sorted(targets):
            other = b.partition(".")[0]
            if other != lib and other not in LIBRARY_USES[lib]:
                bad.append(f"{a} -> {b}")
    assert bad == []


def test_every_module_of_chelonia_has_its_place_in_the_layers(graph):
    homeless = [
        m
        for m in graph
        if m.startswith("chelonia") and m not in FACES + BASE and (m.count(".") < 1 or m.split(".")[1] not in ROOMS)
    ]
    assert homeless == []


def test_inside_chelonia_no_room_imports_one_above_it(graph):
    assert upward_imports(graph) == []


def test_the_base_imports_nothing_of_chelonia(graph):
    assert {m: sorted(t) for m in BASE for t in [graph[m]] if any(x.startswith("chelonia") for x in t)} == {}


def test_the_checker_sees_function_level_and_importlib_imports(tmp_path):
    pkg = tmp_path / "chelonia" / "model"
    pkg.mkdir(parents=True)
    (tmp_path / "chelonia" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "spec.py").write_text("def f():\n    from chelonia.model import plan\n")
    (pkg / "plan.py").write_text("import importlib\nX = importlib.import_module('chelonia.model.spec')\n")
    for lib in LIBRARIES:
        (tmp_path / lib).mkdir()
    g = import_graph(tmp_path)
    assert g["chelonia.model.spec"] == {"chelonia.model.plan"}
    assert circles(g) == [["chelonia.model.plan", "chelonia.model.spec"]]
