"""package.xml and setup.py declare what the code imports (issue 11, item 8).

Every third-party module imported anywhere in ``regen_suspension/`` or ``launch/`` must have a
row below; each row's rosdep key must be an ``exec_depend`` of package.xml and its PyPI name
(for the pure-Python libraries) be in setup.py's ``INSTALL_REQUIRES`` (or an extra, for the
optional ones). rosdep keys that rosdistro does not define come from rosdep/regen_suspension.yaml.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]

# imported module -> (rosdep key, PyPI requirement or None for ROS packages, optional)
IMPORTS: dict[str, tuple[str, str | None, bool]] = {
    "rclpy": ("rclpy", None, False),
    "std_msgs": ("std_msgs", None, False),
    "sensor_msgs": ("sensor_msgs", None, False),
    "diagnostic_msgs": ("diagnostic_msgs", None, False),
    "rosgraph_msgs": ("rosgraph_msgs", None, False),
    "rcl_interfaces": ("rcl_interfaces", None, False),
    "regen_suspension_msgs": ("regen_suspension_msgs", None, False),
    "ament_index_python": ("ament_index_python", None, False),
    "launch": ("launch", None, False),
    "launch_ros": ("launch_ros", None, False),
    "numpy": ("python3-numpy", "numpy", False),
    "scipy": ("python3-scipy", "scipy", False),
    "yaml": ("python3-yaml", "pyyaml", False),
    "matplotlib": ("python3-matplotlib", "matplotlib", False),
    "zstandard": ("python3-zstandard", "zstandard", False),
    "lz4": ("python3-lz4", "lz4", False),
    "rosbags": ("python3-rosbags-pip", "rosbags", False),
    "pyarrow": ("python3-pyarrow-pip", "pyarrow", False),
    "numba": ("python3-numba-pip", "numba", False),  # the batched corner's compiled kernel
    "setproctitle": ("python3-setproctitle", "setproctitle", False),  # the titles of the node processes up forks
    "distributed": ("", "dask[distributed]", True),  # study sweep --workers only
}


def _imports() -> dict[str, set[str]]:
    """Top-level third-party modules -> the files importing them."""
    found: dict[str, set[str]] = {}
    files = [*(REPO / "regen_suspension").rglob("*.py"), *(REPO / "launch").glob("*.py")]
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for n in names:
                top = n.split(".")[0]
                if top in sys.stdlib_module_names or top == "regen_suspension":
                    continue
                found.setdefault(top, set()).add(str(f.relative_to(REPO)))
    return found


def _exec_depends() -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for e in root.iter("exec_depend") if e.text}


def _setup_list(name: str) -> object:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"setup.py has no {name}")


def test_every_import_has_a_declared_dependency() -> None:
    found = _imports()
    unknown = {m: sorted(f) for m, f in found.items() if m not in IMPORTS}
    assert not unknown, f"imports without a package.xml/setup.py entry (add a row to IMPORTS): {unknown}"
    depends = _exec_depends()
    requires = _setup_list("INSTALL_REQUIRES")
    extras = _setup_list("EXTRAS_REQUIRE")
    assert isinstance(requires, list) and isinstance(extras, dict)
    optional = {r for reqs in extras.values() for r in reqs}
    for module, (key, pypi, is_optional) in IMPORTS.items():
        if is_optional:
            assert pypi in optional, module
            continue
        assert key in depends, f"{module}: package.xml lacks <exec_depend>{key}</exec_depend>"
        if pypi is not None:
            assert pypi in requires, f"{module}: setup.py INSTALL_REQUIRES lacks {pypi}"
    # the table has no stale rows: each module is imported somewhere
    assert set(IMPORTS) == set(found), set(IMPORTS) ^ set(found)


def test_the_local_rosdep_keys_resolve_on_debian_and_ubuntu() -> None:
    local = yaml.safe_load((REPO / "rosdep" / "regen_suspension.yaml").read_text())
    assert set(local) <= _exec_depends()
    pypi = {key: name for key, name, _ in IMPORTS.values()}
    for key, rules in local.items():
        # the distribution's package of the same name, or pip for a -pip key
        want = {"pip": {"packages": [pypi[key]]}} if key.endswith("-pip") else [key]
        for os_name in ("debian", "ubuntu"):
            assert rules[os_name] == want, (key, os_name, rules[os_name])
