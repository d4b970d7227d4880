"""Message definitions for bags: the rosbag2 ``ros2msg`` text and the RIHS01 type hash.

rosbag2 embeds, per topic type, the ``.msg`` text of the type followed by every
type it uses, each after a line of 80 ``=`` and ``MSG: pkg/Name``. The texts
are found in the ``share/<pkg>/msg`` directories of the ROS installation
(``AMENT_PREFIX_PATH`` and this interpreter's prefix) and turned into the
rosbag2 form with rosbags' typestore, which also gives the RIHS01 hash.

Also parses such a definition back into field lists for :mod:`.cdr`.
"""

from __future__ import annotations

import functools
import os
import re
import sys
import threading
from pathlib import Path
from typing import Any

from regen_suspension.errors import UserError

__all__ = [
    "MessageDefinitionError",
    "UnsafeTypeError",
    "import_message_type",
    "installed_interface",
    "message_definition",
    "msg_search_dirs",
    "parse_definition",
]

_SEPARATOR = "=" * 80


class MessageDefinitionError(UserError):
    """No ``.msg`` file could be found or parsed for a type."""


def msg_search_dirs() -> list[Path]:
    """``share`` directories searched for ``<pkg>/msg/<Type>.msg``."""
    dirs: list[Path] = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    dirs.append(Path(sys.prefix) / "share")
    seen: set[Path] = set()
    out = []
    for d in dirs:
        if d not in seen and d.is_dir():
            seen.add(d)
            out.append(d)
    return out


_LOCK = threading.Lock()

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


class UnsafeTypeError(MessageDefinitionError):
    """A type name (from a bag or the graph) that is not an installed ROS interface: never imported."""


def installed_interface(typename: str) -> tuple[str, str, str]:
    """``(package, "msg", Type)`` if ``typename`` names a message of an installed ROS interface package.

    Checked against the ament resource index (``rosidl_interfaces`` lists every
    ``msg/<Type>.msg``/``.idl`` an interface package installs) **before** anything
    is imported: a bag saying ``this/msg/Foo`` or ``os/msg/system`` is refused
    without running any module.

    Raises
    ------
    UnsafeTypeError
        Malformed name, or no installed interface package declares that message.
    """
    parts = str(typename).split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(_NAME.fullmatch(p) for p in (parts[0], parts[2])):
        raise UnsafeTypeError(f"{typename!r} is not a ROS message type name (expected pkg/msg/Type)")
    pkg, kind, name = parts
    for share in msg_search_dirs():
        entry = share / "ament_index" / "resource_index" / "rosidl_interfaces" / pkg
        try:
            listed = entry.read_text(encoding="utf-8").split()
        except (OSError, UnicodeDecodeError):
            continue
        if f"msg/{name}.msg" in listed or f"msg/{name}.idl" in listed:
            return pkg, kind, name
    raise UnsafeTypeError(f"{typename!r} is not a message of an installed ROS interface package (ament index)")


def import_message_type(typename: str) -> Any:
    """The rclpy message class of ``typename``, imported only after :func:`installed_interface` allowed it."""
    import importlib

    pkg, kind, name = installed_interface(typename)
    try:
        cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError) as exc:
        raise MessageDefinitionError(f"{typename}: the Python module is not installed ({exc})") from None
    if not (isinstance(cls, type) and hasattr(cls, "_TYPE_SUPPORT")):
        raise UnsafeTypeError(f"{typename!r} is not a generated ROS message class")
    return cls


@functools.lru_cache(maxsize=1)
def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _normalise(typename: str) -> str:
    parts = typename.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return typename
    raise MessageDefinitionError(f"not a ROS message type name: {typename!r} (expected pkg/msg/Name)")


def _find_msg(typename: str) -> Path:
    pkg, kind, name = typename.split("/")
    for share in msg_search_dirs():
        p = share / pkg / kind / f"{name}.msg"
        if p.is_file():
            return p
    raise MessageDefinitionError(
        f"no definition for {typename}: {pkg}/{kind}/{name}.msg not found under "
        + ", ".join(str(d) for d in msg_search_dirs())
    )


def _register(typename: str) -> None:
    """Register ``typename`` and its dependencies in the typestore (from .msg files)."""
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.store import Nodetype

    ts = _typestore()
    todo = [typename]
    while todo:
        t = todo.pop()
        if t in ts.fielddefs:
            continue
        text = _find_msg(t).read_text(encoding="utf-8")
        try:
            types = get_types_from_msg(text, t)
        except Exception as exc:
            raise MessageDefinitionError(f"cannot parse the definition of {t}: {exc}") from None
        for _, fields in types.values():
            for _, desc in fields:
                while desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                    desc = desc[1][0]
                if desc[0] == Nodetype.NAME and desc[1] not in ts.fielddefs:
                    todo.append(desc[1])
        ts.register(types)


@functools.cache
def message_definition(typename: str) -> tuple[str, str]:
    """The rosbag2 ``ros2msg`` definition text and RIHS01 hash of a message type.

    Parameters
    ----------
    typename
        ``pkg/msg/Name`` (``pkg/Name`` accepted).

    Raises
    ------
    MessageDefinitionError
        If the type (or one it uses) has no ``.msg`` file here.
    """
    t = _normalise(typename)
    with _LOCK:
        ts = _typestore()
        if t not in ts.fielddefs:
            _register(t)
        text, _ = ts.generate_msgdef(t, ros_version=2)
        return text, ts.hash_rihs01(t)


def parse_definition(typename: str, text: str) -> dict[str, list[tuple[str, Any]]]:
    """Parse a rosbag2 ``ros2msg`` definition into ``{type: [(field, rosbags descriptor)]}``.

    The first section is ``typename``; each further section starts ``MSG: pkg/Name``.
    """
    from rosbags.typesys import get_types_from_msg

    out: dict[str, list[tuple[str, Any]]] = {}
    sections = [s for s in text.split(_SEPARATOR)]
    for i, section in enumerate(sections):
        body = section.strip("\n")
        name = _normalise(typename)
        if i > 0:
            first, _, body = body.partition("\n")
            if not first.startswith("MSG: "):
                raise MessageDefinitionError(f"definition of {typename}: section {i} does not start with 'MSG: '")
            name = _normalise(first[5:].strip())
        try:
            types = get_types_from_msg(body, name)
        except Exception as exc:
            raise MessageDefinitionError(f"cannot parse the embedded definition of {name}: {exc}") from None
        for k, (_, fields) in types.items():
            out[k] = list(fields)
    return out
