"""``replay``: empty bags, huge timestamps, signals and crafted type names never hang, spin or import."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from regen_suspension.bags.writer import BagWriter
from test.robustness.conftest import assert_user_error, start_cli

STRING = "std_msgs/msg/String"
_PAYLOAD = b"\x00\x01\x00\x00\x02\x00\x00\x00x\x00"  # CDR std_msgs/String "x"


def _empty_bag(path: Path) -> Path:
    w = BagWriter(path)
    w.add_topic("/a", STRING)
    w.close()
    return path


def _huge_time_bag(path: Path) -> Path:
    w = BagWriter(path)
    w.add_topic("/a", STRING)
    w.write("/a", 1_000_000_000, _PAYLOAD)
    w.write("/a", 2**63 - 1000, _PAYLOAD)
    w.close()
    return path


def _crafted_bag(path: Path, typename: str) -> Path:
    w = BagWriter(path)
    w.add_topic("/evil", typename, definition=("string data\n", ""))
    w.write("/evil", 1_000_000_000, _PAYLOAD)
    w.close()
    return path


@pytest.mark.parametrize("typename", ["this/msg/Foo", "antigravity/msg/Fly", "os/msg/system", "a/b/c/d", "../x"])
def test_crafted_type_is_refused_before_any_import(tmp_path: Path, cli, typename: str) -> None:  # type: ignore[no-untyped-def]
    bag = _crafted_bag(tmp_path / "b", typename)
    before = set(sys.modules)
    code, out, err = cli("replay", str(bag), "--delay", "0")
    assert_user_error(code, err, "/evil")
    assert "Zen of Python" not in out
    top = typename.split("/")[0]
    assert top in before or top not in sys.modules, f"{top} was imported"


def test_loop_on_empty_bag_is_an_error_not_a_spin(tmp_path: Path) -> None:
    bag = _empty_bag(tmp_path / "e")
    p = start_cli(["replay", str(bag), "--loop", "--delay", "0"], tmp_path)
    try:
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert_user_error(p.returncode, err, "--loop")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("loop", [False, True])
def test_replay_stops_on_signal_even_in_a_huge_gap(tmp_path: Path, sig: int, loop: bool) -> None:
    bag = _huge_time_bag(tmp_path / "h")
    p = start_cli(["replay", str(bag), "--delay", "0", *(["--loop"] if loop else [])], tmp_path)
    try:
        deadline = time.monotonic() + 30
        assert p.stdout is not None
        line = p.stdout.readline()  # "replaying ..." once playback has started
        assert "replaying" in line, (line, p.stderr.read() if p.stderr else "")
        time.sleep(0.5)
        p.send_signal(sig)
        _, err = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        pytest.fail("replay did not stop on the signal")
    assert p.returncode in (0, 130, -sig), (p.returncode, err)
    assert "internal error" not in err and "Traceback" not in err, err


def test_clock_with_huge_times_is_a_user_error(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    from regen_suspension.bags.reader import Bag
    from regen_suspension.errors import UserError

    bag = _huge_time_bag(tmp_path / "h")
    import rclpy

    from regen_suspension.nodes.bag_player import BagPlayerNode

    rclpy.init(args=[])
    try:
        with Bag(bag) as b, pytest.raises(UserError, match="--clock"):
            BagPlayerNode(b, clock_hz=100.0)
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize(
    ("flag", "value"),
    [
        ("--rate", "1e-300"),
        ("--rate", "nan"),
        ("--rate", "inf"),
        ("--rate", "-1"),
        ("--rate", "abc"),
        ("--delay", "1e308"),
        ("--delay", "-1"),
        ("--clock", "0"),
        ("--clock", "1e9"),
        ("--wait-for-subscribers", "inf"),
    ],
)
def test_replay_bad_numbers(tmp_path: Path, cli, flag: str, value: str) -> None:  # type: ignore[no-untyped-def]
    bag = _huge_time_bag(tmp_path / "h")
    code, _, err = cli("replay", str(bag), flag, value)
    assert_user_error(code, err, flag)


@pytest.mark.parametrize("option", ["--topics", "--exclude"])
def test_replay_unknown_topic_names_the_option(tmp_path: Path, cli, option: str) -> None:  # type: ignore[no-untyped-def]
    bag = _huge_time_bag(tmp_path / "h")
    code, _, err = cli("replay", str(bag), option, "/nope")
    assert_user_error(code, err, option)
    assert "/nope" in err and "/a" in err  # the topic asked for and those the bag has


def test_replay_schedule_loop_over_nothing_raises(tmp_path: Path) -> None:
    from regen_suspension.bags.reader import Bag
    from regen_suspension.bags.replay import replay_schedule
    from regen_suspension.errors import UserError

    with Bag(_empty_bag(tmp_path / "e")) as b, pytest.raises(UserError, match="--loop"):
        list(replay_schedule(b, loop=True))
