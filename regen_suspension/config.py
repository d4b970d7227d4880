"""Loading of the YAML files in ``config/`` with errors that name the key and the file.

The files use the ROS 2 parameter-file layout where they configure nodes
(``<node>: {ros__parameters: {...}}``) and plain mappings elsewhere. Values that
are not from the thesis are marked ``# assumed`` in the files themselves.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from regen_suspension.errors import ConfigError

__all__ = [
    "config_dir",
    "find_config",
    "load_calibration",
    "load_yaml",
    "merge_mappings",
    "require",
    "require_number",
]

T = TypeVar("T")

_ENV_CONFIG_DIR = "REGEN_SUSPENSION_CONFIG_DIR"


def config_dir() -> Path:
    """Directory holding the shipped YAML configuration.

    Order: ``$REGEN_SUSPENSION_CONFIG_DIR``; the repository's ``config/`` (editable
    install); the ament share directory ``share/regen_suspension/config`` (colcon
    install).
    """
    env = os.environ.get(_ENV_CONFIG_DIR)
    if env:
        if not Path(env).is_dir():
            raise ConfigError(f"{_ENV_CONFIG_DIR}={env}: no such directory (unset it to use the shipped config)")
        return Path(env)
    source_tree = Path(__file__).resolve().parent.parent
    if (source_tree / "package.xml").exists():  # repository checkout / editable install
        return source_tree / "config"
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("regen_suspension")) / "config"
    except Exception as exc:  # pragma: no cover - only on broken installs
        raise ConfigError(f"cannot locate the config directory ({exc}); set {_ENV_CONFIG_DIR}") from exc


def find_config(name: str) -> Path:
    """Path of a config file given a path or a bare name such as ``"vehicle"``.

    Raises
    ------
    ConfigError
        If no such file exists.
    """
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    candidate = config_dir() / (name if p.suffix else f"{name}.yaml")
    if candidate.exists():
        return candidate
    raise ConfigError(f"no such config file (looked for {p} and {candidate})", source=str(name))


def load_yaml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a YAML mapping; a missing, unreadable or malformed file raises :class:`ConfigError`."""
    src = str(path)
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError("file not found", source=src) from None
    except OSError as exc:
        raise ConfigError(f"cannot read file: {exc.strerror}", source=src) from None
    except UnicodeDecodeError:
        raise ConfigError("not a text (UTF-8 YAML) file", source=src) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"invalid YAML{where}: {problem}", source=src) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"top level must be a mapping, got {type(data).__name__}", source=src)
    return data


def require(data: Mapping[str, Any], key: str, kind: type[T], source: str | None = None) -> T:
    """Fetch a dotted ``key`` from nested mappings and check its type.

    ``int`` is accepted where ``float`` is asked for (YAML writes ``1500`` for 1500.0).
    """
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ConfigError("missing key", key=key, source=source)
        node = node[part]
    if kind is float and isinstance(node, int) and not isinstance(node, bool):
        node = float(node)
    if not isinstance(node, kind) or (kind is not bool and isinstance(node, bool)):
        raise ConfigError(f"expected {kind.__name__}, got {type(node).__name__} ({node!r})", key=key, source=source)
    return node


def require_number(
    data: Mapping[str, Any],
    key: str,
    source: str | None = None,
    *,
    min_value: float | None = None,
    max_value: float | None = None,
    min_inclusive: bool = True,
) -> float:
    """Fetch a finite float at ``key`` and check it against a range."""
    value = require(data, key, float, source)
    if not math.isfinite(value):
        raise ConfigError(f"must be finite, got {value}", key=key, source=source)
    if min_value is not None and (value < min_value or (not min_inclusive and value == min_value)):
        op = ">=" if min_inclusive else ">"
        raise ConfigError(f"must be {op} {min_value}, got {value}", key=key, source=source)
    if max_value is not None and value > max_value:
        raise ConfigError(f"must be <= {max_value}, got {value}", key=key, source=source)
    return value


def merge_mappings(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``over``, recursively for nested mappings (neither is changed)."""
    out: dict[str, Any] = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge_mappings(out[k], v)
        else:
            out[k] = v
    return out


def load_calibration(name: str, calibration: str, path: str | None = None) -> tuple[dict[str, Any], str]:
    """The ``common`` mapping of ``config/<name>.yaml`` merged with ``calibrations.<calibration>``.

    The one loader of calibrated config files (``machine``, ``corners``). Returns the
    merged mapping and the file it came from.

    Raises
    ------
    ConfigError
        Unknown calibration, missing file or malformed content (naming key and file).
    """
    src = str(find_config(path or name))
    data = load_yaml(src)
    cals = data.get("calibrations")
    if not isinstance(cals, Mapping) or calibration not in cals:
        known = sorted(cals) if isinstance(cals, Mapping) else []
        raise ConfigError(f"unknown calibration {calibration!r} (known: {', '.join(known)})", "calibrations", src)
    common = data.get("common")
    if not isinstance(common, Mapping):
        raise ConfigError("missing mapping", "common", src)
    return merge_mappings(common, cals[calibration] or {}), src
