"""Architecture rules that code review would otherwise have to catch."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "regen_suspension"
PURE = ("physics", "control", "plant", "studies")


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    mods: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module)
    return mods


def test_pure_packages_never_import_rclpy_in_source() -> None:
    offenders = []
    for sub in PURE:
        for f in (PKG / sub).rglob("*.py"):
            if any(m == "rclpy" or m.startswith("rclpy.") for m in _imports(f)):
                offenders.append(str(f.relative_to(PKG)))
    assert not offenders, f"rclpy imported in pure modules: {offenders}"


def test_pure_packages_do_not_pull_rclpy_transitively() -> None:
    mods = [f"regen_suspension.{sub}.{f.stem}" for sub in PURE for f in sorted((PKG / sub).glob("*.py"))]
    mods = [m.removesuffix(".__init__") for m in mods]
    code = f"import importlib, sys\nfor m in {mods!r}: importlib.import_module(m)\nprint('rclpy' in sys.modules)\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_every_module_declares_all() -> None:
    missing = []
    for f in PKG.rglob("*.py"):
        if f.name == "__init__.py" or ("benchmarks" in f.parts and f.name == "__init__.py"):
            continue
        if "__all__" not in f.read_text():
            missing.append(str(f.relative_to(PKG)))
    assert not missing, f"modules without __all__: {missing}"


def test_py_typed_present() -> None:
    assert (PKG / "py.typed").exists()


def test_corner_order_is_the_same_everywhere() -> None:
    """Graph names, the vehicle model and the CornerId constants share one corner order."""
    from regen_suspension import topics
    from regen_suspension.physics.vehicle import CORNER_NAMES

    assert topics.CORNERS == CORNER_NAMES
    try:
        from regen_suspension_msgs.msg import CornerId
    except ImportError:  # pragma: no cover - interfaces not built
        return
    assert [getattr(CornerId, c.upper()) for c in topics.CORNERS] == [0, 1, 2, 3]


# --------------------------------------------------------------------------------------------
# Layer order: pure models <- control <- plant <- studies / bags <- nodes <- commands.
# A module may import modules of its own layer or below, never above; every import counts,
# also the ones inside functions (they run too).
_BASE = {"errors", "config", "topics", "progress", "faults", "process", "py"}  # leaf utilities every layer may use
_LAYERS: dict[str, int] = {
    "physics": 1,
    "control": 2,
    "plant": 3,
    "studies": 4,
    "bags": 4,
    "ros_env": 5,
    "bringup": 5,
    "launcher": 5,
    "nodes": 5,
    "commands": 6,
    "benchmarks": 6,
    "cli": 6,
}


def _layer(mod: str) -> tuple[str, int]:
    parts = mod.split(".")
    top = parts[1] if len(parts) > 1 else ""
    if top in _BASE or top == "__init__" or not top:
        return top, 0
    assert top in _LAYERS, f"module {mod} is in no layer: add it to _LAYERS"
    return top, _LAYERS[top]


def _package_imports() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for f in PKG.rglob("*.py"):
        rel = f.relative_to(PKG.parent).with_suffix("")
        mod = ".".join(rel.parts).removesuffix(".__init__")
        graph[mod] = {m for m in _imports(f) if m.startswith("regen_suspension.") or m == "regen_suspension"}
    return graph


def test_layer_order_is_respected() -> None:
    bad = []
    for mod, deps in _package_imports().items():
        top, rank = _layer(mod)
        for dep in deps:
            dtop, drank = _layer(dep)
            if drank > rank:
                bad.append(f"{mod} ({top}) imports {dep} ({dtop}), a layer above")
    assert not bad, "\n".join(sorted(bad))


def test_bags_never_run_a_simulation_and_studies_never_read_bags() -> None:
    bad = []
    for mod, deps in _package_imports().items():
        top, _ = _layer(mod)
        for dep in deps:
            dtop, _ = _layer(dep)
            if top == "bags" and dtop in ("plant", "studies"):
                bad.append(f"{mod} imports {dep}: bags read and analyse recordings, they never simulate")
            if top == "studies" and dtop == "bags":
                bad.append(f"{mod} imports {dep}: studies do not depend on the bag layer")
    assert not bad, "\n".join(sorted(bad))


def test_no_node_imports_another_node_module() -> None:
    """Nodes share code through the ``nodes/_*.py`` helpers and the layers below, never through each other."""
    bad = []
    for mod, deps in _package_imports().items():
        if not mod.startswith("regen_suspension.nodes.") or mod.split(".")[-1].startswith("_"):
            continue
        for dep in deps:
            if dep.startswith("regen_suspension.nodes.") and not dep.split(".")[-1].startswith("_"):
                bad.append(f"{mod} imports {dep}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles() -> None:
    """No cycle in the module import graph (Tarjan's strongly connected components)."""
    graph = _package_imports()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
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
            # a package importing its own submodules from __init__ is not a cycle worth reporting
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"
