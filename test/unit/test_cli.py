"""The CLI skeleton: help, version, one-line errors and no tracebacks."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from regen_suspension import __version__
from regen_suspension.cli import COMMAND_MODULES, build_parser, main


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "regen_suspension.cli", *args], capture_output=True, text=True, timeout=60
    )


def test_version() -> None:
    r = run_cli("--version")
    assert r.returncode == 0
    assert r.stdout.strip() == f"regen-suspension {__version__}"


def test_help_lists_every_registered_command() -> None:
    r = run_cli("--help")
    assert r.returncode == 0
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sub.choices, "no sub-commands registered"
    assert isinstance(sub.choices, dict)
    for name in sub.choices:
        assert name in r.stdout
    assert len(COMMAND_MODULES) == len(set(COMMAND_MODULES))


@pytest.mark.parametrize(
    "args, needle",
    [
        (["no-such-command"], "invalid choice: 'no-such-command'"),
        (["--no-such-flag"], "unrecognized arguments: --no-such-flag"),
        (["benchmark", "--bogus"], "unrecognized arguments: --bogus"),
        (["benchmark", "no_such_benchmark*"], "no benchmark matches no_such_benchmark*"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(args: list[str], needle: str) -> None:
    r = run_cli(*args)
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("regen-suspension")
    assert needle in lines[0]
    assert "Traceback" not in r.stderr


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().err


def test_every_subcommand_has_help() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():  # type: ignore[union-attr]
        text = p.format_help()
        assert p.description or p.format_usage(), name
        assert "usage:" in text


def test_console_script_installed() -> None:
    from pathlib import Path

    exe = Path(sys.executable).parent / "regen-suspension"
    assert exe.exists(), "tools/setup.sh installs the console script into the venv"
    r = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and __version__ in r.stdout


def test_up_refuses_a_bag_directory_in_use_before_it_starts_a_node(tmp_path: Path) -> None:
    """``up --bag DIR`` where DIR holds files (an earlier bag) or is a file: exit 2 in one line naming
    the option, before any node starts (no log directory, the DIR untouched)."""
    old = tmp_path / "old_bag"
    old.mkdir()
    (old / "old_bag_0.mcap").write_bytes(b"earlier run")
    a_file = tmp_path / "notes.txt"
    a_file.write_text("mine")
    logs = tmp_path / "logs"
    for target in (old, a_file):
        r = run_cli("up", "--duration", "1", "--bag", str(target), "--log-dir", str(logs))
        assert r.returncode == 2, r.stderr
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert lines == [f"regen-suspension: error: --bag: bag directory {target} exists already; not overwriting"]
        assert not logs.exists(), "a node was started"
    assert (old / "old_bag_0.mcap").read_bytes() == b"earlier run" and a_file.read_text() == "mine"
