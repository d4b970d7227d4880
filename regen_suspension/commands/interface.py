"""``regen-suspension interface list|show`` (the ``ros2 interface`` of this repo).

Reads the ``.msg``/``.srv``/``.action`` files of installed interface packages
(the ament index, ``share/<pkg>/<kind>/``); nothing is imported. A message type
is checked with :func:`regen_suspension.bags.msgdefs.installed_interface`, the
check every graph command uses before importing a type.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

__all__ = ["expand_definition", "find_interface", "list_interfaces", "register", "run"]

_KINDS = ("msg", "srv", "action")
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string wstring".split()
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "interface",
        help="installed message/service/action types: list, show TYPE (like ros2 interface)",
        description="Installed interface types (ament index), like ros2 interface. 'show' prints the "
        "definition with the fields of nested types expanded and indented by a tab.",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))
    q = verbs.add_parser("list", help="every installed interface type", description="Installed interface types.")
    q.add_argument("-m", "--only-msgs", action="store_true", help="messages only")
    q.add_argument("-s", "--only-srvs", action="store_true", help="services only")
    q.add_argument("-a", "--only-actions", action="store_true", help="actions only")
    q.set_defaults(func=run_list)
    q = verbs.add_parser(
        "show",
        help="definition of a type (pkg/msg/Type, pkg/srv/Type, pkg/action/Type or pkg/Type)",
        description="Print the definition of TYPE with nested types expanded (tab-indented, their comments "
        "left out), as ros2 interface show does.",
    )
    q.add_argument("type", metavar="TYPE")
    q.add_argument("--no-comments", action="store_true", help="leave out the comments of TYPE too")
    q.set_defaults(func=run_show)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:  # pragma: no cover - argparse requires a verb
    return 2


def _index_dirs() -> list[Path]:
    from regen_suspension.bags.msgdefs import msg_search_dirs

    return [d / "ament_index" / "resource_index" / "rosidl_interfaces" for d in msg_search_dirs()]


def list_interfaces() -> dict[str, list[str]]:
    """``{"msg": [...], "srv": [...], "action": [...]}`` of every installed interface, sorted."""
    out: dict[str, set[str]] = {k: set() for k in _KINDS}
    for d in _index_dirs():
        if not d.is_dir():
            continue
        for entry in d.iterdir():
            try:
                listed = entry.read_text(encoding="utf-8").split()
            except (OSError, UnicodeDecodeError):
                continue
            for item in listed:
                kind, _, fname = item.partition("/")
                stem, _, ext = fname.rpartition(".")
                if kind in out and ext in ("msg", "srv", "action", "idl"):
                    out[kind].add(f"{entry.name}/{kind}/{stem}")
    return {k: sorted(v) for k, v in out.items()}


def find_interface(typename: str) -> tuple[str, Path]:
    """``(pkg/kind/Type, path of its definition file)`` of an installed interface.

    ``pkg/Type`` is looked up as a message, then a service, then an action.

    Raises
    ------
    UserError
        Malformed name, or no installed interface package declares it (naming the type).
    """
    from regen_suspension.bags.msgdefs import installed_interface, msg_search_dirs
    from regen_suspension.errors import UserError

    parts = typename.strip("/").split("/")
    kinds = list(_KINDS) if len(parts) == 2 else [parts[1]] if len(parts) == 3 else []
    pkg, name = (parts[0], parts[-1]) if len(parts) in (2, 3) else ("", "")
    if not kinds or not all(_NAME.fullmatch(p) for p in (pkg, name)) or not set(kinds) <= set(_KINDS):
        raise UserError(f"interface {typename!r}: not a type name (pkg/msg/Type, pkg/srv/Type, pkg/action/Type)")
    for kind in kinds:
        if kind == "msg":
            try:
                installed_interface(f"{pkg}/msg/{name}")
            except UserError:
                continue
        else:
            listed: list[str] = []
            for d in _index_dirs():
                try:
                    listed += (d / pkg).read_text(encoding="utf-8").split()
                except (OSError, UnicodeDecodeError):
                    continue
            if f"{kind}/{name}.{kind}" not in listed and f"{kind}/{name}.idl" not in listed:
                continue
        for share in msg_search_dirs():
            path = share / pkg / kind / f"{name}.{kind}"
            if path.is_file():
                return f"{pkg}/{kind}/{name}", path
    raise UserError(f"interface {typename!r}: not an installed interface type (see 'regen-suspension interface list')")


def _field_type(line: str) -> str | None:
    """The type of a field line (``pkg/Type`` or ``Type``, no array suffix), None for comments and constants."""
    body = line.split("#", 1)[0].strip()
    if not body:
        return None
    tokens = body.split()
    if len(tokens) < 2 or "=" in tokens[1] or (len(tokens) > 2 and tokens[2].startswith("=")):
        return None  # a constant (TYPE NAME=VALUE) or not a field
    t = re.sub(r"\[.*\]$", "", tokens[0])
    t = t.split("<=", 1)[0]
    return None if t in _PRIMITIVES else t


def _strip_comment(line: str) -> str:
    return line.split("#", 1)[0].rstrip()


def expand_definition(text: str, package: str, read: object, *, comments: bool = True, depth: int = 0) -> list[str]:
    """Lines of a definition with each nested message's fields below its field, one tab deeper.

    Parameters
    ----------
    text
        ``.msg`` text (or one section of a ``.srv``/``.action``).
    package
        Package of the text (a bare ``Type`` refers to ``package/msg/Type``).
    read
        ``read(pkg/msg/Type) -> str``, the text of a nested message.
    comments
        Keep comment lines and blank lines of this level (nested levels never keep them).
    """
    out: list[str] = []
    indent = "\t" * depth
    for line in text.splitlines():
        shown = line.rstrip() if comments else _strip_comment(line)
        if not shown.strip():
            if comments:
                out.append("")
            continue
        out.append(indent + shown)
        nested = _field_type(line)
        if nested:
            pkg, _, name = nested.rpartition("/")
            full = f"{pkg or package}/msg/{name}"
            sub_text = read(full)  # type: ignore[operator]
            out += expand_definition(sub_text, pkg or package, read, comments=False, depth=depth + 1)
    return out


def run_list(args: argparse.Namespace) -> int:
    chosen = [k for k, on in zip(_KINDS, (args.only_msgs, args.only_srvs, args.only_actions), strict=True) if on]
    found = list_interfaces()
    titles = {"msg": "Messages", "srv": "Services", "action": "Actions"}
    for kind in chosen or _KINDS:
        print(f"{titles[kind]}:")
        for t in found[kind]:
            print(f"    {t}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    full, path = find_interface(args.type)
    pkg = full.split("/")[0]

    def read(typename: str) -> str:
        return find_interface(typename)[1].read_text(encoding="utf-8")

    text = path.read_text(encoding="utf-8")
    print("\n".join(expand_definition(text, pkg, read, comments=not args.no_comments)).rstrip("\n"))
    return 0
