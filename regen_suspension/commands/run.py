"""``regen-suspension run NODE [--ros-args ...]``: start one node (the ``ros2 run`` of this repo).

Two things differ from handing the arguments to rcl as they are, both for what a
user expects:

* ``-p name:=value`` wins over every ``--params-file``, in any order. (rcl merges
  ``-p`` into the ``/**`` section, which a file's ``/**/node`` or ``/ns/node``
  section overrides, so ``-p`` after ``--params-file`` would be silently ignored.)
  The ``-p`` values go into one more parameter file under a key that matches every
  node and appears in no given file, passed last: the last section applied wins.
* A ``--params-file`` that does not exist or is not a YAML mapping is refused with
  one line naming the file (relative paths are taken from the current directory;
  ``regen-suspension config path nodes`` prints the installed ``nodes.yaml``), and so
  is one with a section or parameter no vehicle node declares (rcl would ignore a
  misspelt name and run with the default), with a did-you-mean, as ``up --config``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["NODES", "prepare_ros_args", "register", "run"]

# executable -> module with main(); the node table plus the one-process bring-up.
NODES: dict[str, str] = {
    "corner_controller": "regen_suspension.nodes.corner_controller",
    "axle_ecu": "regen_suspension.nodes.axle_ecu",
    "road_vehicle": "regen_suspension.nodes.road_vehicle",
    "bag_logger": "regen_suspension.nodes.bag_logger",
    "dashboard": "regen_suspension.nodes.dashboard",
    "single_process": "regen_suspension.nodes.single_process",
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "run",
        help="run one node: run corner_controller --ros-args -r __ns:=/fl (like ros2 run)",
        description="Run one node of regen_suspension in this process, as 'ros2 run regen_suspension NODE' "
        "does on a ROS install. Everything after NODE is passed to the node, e.g. --ros-args -r __ns:=/fl "
        "--params-file config/nodes.yaml -p damping.ceq:=30.0. A -p value wins over every --params-file, "
        "whatever the order (in plain rcl a file's node section would override it). A --params-file must "
        "exist (relative paths from the current directory; the installed one: "
        "'regen-suspension config path nodes') and name only sections and parameters the vehicle's nodes "
        "declare (a misspelt name is refused, not ignored). Stops on Ctrl-C/SIGTERM.",
    )
    p.add_argument("node", choices=sorted(NODES), metavar="NODE", help=f"one of: {', '.join(sorted(NODES))}")
    p.add_argument("node_args", nargs=argparse.REMAINDER, help="arguments for the node (--ros-args ...)")
    p.set_defaults(func=run)


def _check_params_file(path: str) -> set[str]:
    """The node keys of a ``--params-file``; UserError naming the file if it is missing or not a mapping."""
    from regen_suspension.config import load_yaml
    from regen_suspension.errors import UserError

    if not os.path.isfile(path):
        hint = "" if os.path.isabs(path) else f" (relative to {os.getcwd()})"
        raise UserError(
            f"--params-file {path}: no such file{hint}; the installed parameters: 'regen-suspension config path nodes'"
        )
    try:
        data = load_yaml(path)
    except UserError as exc:
        raise UserError(f"--params-file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise UserError(f"--params-file {path}: not a parameter file (a mapping of node names to ros__parameters)")
    from regen_suspension.commands._params import check_params_file

    # rcl ignores a value for a parameter no node declares: a typo would run with the default
    check_params_file(data, f"--params-file {path}")
    return {str(k) for k in data}


def prepare_ros_args(args: list[str], tmp_dir: str | os.PathLike[str]) -> tuple[list[str], Path | None]:
    """Node arguments with every ``--params-file`` checked and ``-p`` values made to win over the files.

    Returns the arguments to hand to the node and the extra parameter file written
    into ``tmp_dir`` (None if none was needed).

    Raises
    ------
    UserError
        A ``--params-file`` is missing or unreadable (naming it), or a ROS argument
        (``--params-file``, ``-p``, ``-r``) before ``--ros-args``.
    """
    import yaml

    from regen_suspension.errors import UserError

    out: list[str] = []
    params: dict[str, Any] = {}
    keys: set[str] = set()
    files = 0
    in_ros = False
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--ros-args":
            in_ros = True
        elif a == "--" and in_ros:
            in_ros = False
        elif not in_ros and a in ("--params-file", "-p", "--param", "-r", "--remap"):
            # rcl reads these only after --ros-args: anywhere else the node would run without them
            raise UserError(f"{a}: a ROS argument goes after --ros-args (run NODE --ros-args {a} ...)")
        elif in_ros and a == "--params-file" and i + 1 < len(args):
            keys |= _check_params_file(args[i + 1])
            files += 1
            out += [a, args[i + 1]]
            i += 2
            continue
        elif in_ros and a in ("-p", "--param") and i + 1 < len(args) and ":=" in args[i + 1]:
            name, _, text = args[i + 1].partition(":=")
            try:
                value = yaml.safe_load(text)
            except yaml.YAMLError:
                value = None
            if name and value is not None:
                params[name] = value
                i += 2
                continue  # moved into the last parameter file
        out.append(a)
        i += 1
    if not params:
        return args, None
    if not files:
        return args, None  # nothing to override: rcl applies -p as given
    key = "/**/**"
    while key in keys:
        key += "/**"
    fd, name = tempfile.mkstemp(prefix="regen-run-params-", suffix=".yaml", dir=tmp_dir)
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump({key: {"ros__parameters": params}}, f, sort_keys=False)
    return [*out, "--ros-args", "--params-file", name], Path(name)


def run(args: argparse.Namespace) -> int:
    node_args, extra = prepare_ros_args(list(args.node_args), tempfile.gettempdir())
    try:
        module = importlib.import_module(NODES[args.node])
        return int(module.main([args.node, *node_args]) or 0)
    finally:
        if extra is not None:
            extra.unlink(missing_ok=True)
