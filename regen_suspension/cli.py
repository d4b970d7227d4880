"""The ``regen-suspension`` command.

Each sub-command lives in its own module under :mod:`regen_suspension.commands`
and exposes ``register(subparsers)``; this file only assembles them, so adding a
command never touches another command's code. Command modules import heavy
dependencies (numpy, rclpy) inside their handlers, which keeps ``--help`` fast.

Errors a user can cause (:class:`~regen_suspension.errors.UserError`, a bad
flag, an unknown command) print one line and exit with status 2; an unexpected
error prints one line too, and its traceback only with ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from regen_suspension import __version__
from regen_suspension.errors import UserError

__all__ = ["COMMAND_MODULES", "PROG", "build_parser", "main"]

PROG = "regen-suspension"

# Order is the order in --help.
COMMAND_MODULES: tuple[str, ...] = (
    "regen_suspension.commands.doctor",
    "regen_suspension.commands.config_cmd",
    "regen_suspension.commands.demo",
    "regen_suspension.commands.up",
    "regen_suspension.commands.run",
    "regen_suspension.commands.param",
    "regen_suspension.commands.command",
    "regen_suspension.commands.topic",
    "regen_suspension.commands.node",
    "regen_suspension.commands.interface",
    "regen_suspension.commands.benchmark",
    "regen_suspension.commands.bag",
    "regen_suspension.commands.analyze",
    "regen_suspension.commands.replay",
    "regen_suspension.commands.road",
    "regen_suspension.commands.simulate",
    "regen_suspension.commands.study",
    "regen_suspension.commands.bench",
    "regen_suspension.commands.validate",
    "regen_suspension.commands.figures",
)


class OneLineArgumentParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single line naming the problem (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the full argument parser with every registered sub-command."""
    parser = OneLineArgumentParser(
        prog=PROG,
        description=(
            "Simulate, run, record and analyse a vehicle with regenerative electro-hydrostatic "
            "shock absorbers on ROS 2 Jazzy. Units are SI unless a flag says otherwise."
        ),
        epilog=f"Run '{PROG} COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineArgumentParser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _fail(message: str, code: int = 2) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``regen-suspension`` console script; returns the exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    # the CLI's own participants (up's monitor, param, command, replay, topic, run) stay on this machine
    # unless the user opened discovery on purpose (ros_env.local_discovery_default)
    from regen_suspension.ros_env import local_discovery_default

    local_discovery_default()
    debug = "--debug" in args_list[: args_list.index("--") if "--" in args_list else len(args_list)]
    try:
        parser = build_parser()
        # type= functions may load config files: their ConfigError (not a ValueError, so argparse
        # does not swallow it) is reported like any user error, naming the file and key
        args = parser.parse_args(args_list)
    except UserError as exc:
        if debug:
            traceback.print_exc()
        return _fail(str(exc))
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _ClosedPipeTolerant(out), _ClosedPipeTolerant(err)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        if args.debug:
            traceback.print_exc()
        return _fail(str(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:
        if args.debug:
            traceback.print_exc()
            return 1
        return _fail(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)", 1)
    finally:
        sys.stdout, sys.stderr = out, err


class _ClosedPipeTolerant:
    """``sys.stdout`` and ``sys.stderr`` while a command runs: once the reader of a pipe has gone
    (``| head``, ``2>&1 | tail``), what is printed there is dropped and the command goes on, so that its
    files are still written (a sweep's results, a bag's export); before, the first print after the pipe
    closed ended the command with nothing written (exit 0)."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self._gone = False

    def write(self, text: str) -> int:
        if not self._gone:
            try:
                return int(self._stream.write(text))
            except BrokenPipeError:
                self._gone = True
        return len(text)

    def flush(self) -> None:
        if not self._gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone = True

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def console_main() -> None:
    """The ``regen-suspension`` console script: :func:`main`, then the process ends at once
    (:func:`regen_suspension.process.exit_process`)."""
    from regen_suspension.process import exit_process

    exit_process(main())


if __name__ == "__main__":  # pragma: no cover
    console_main()
