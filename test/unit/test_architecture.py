"""Architecture rules that code review would otherwise have to catch."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "regen_suspension"
PURE = ("physics", "control", "studies")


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
