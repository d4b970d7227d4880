"""Nothing leaves the machine by default (issue 10, item 6): a packet capture off the loopback.

Every participant the project starts (the CLI's own: ``topic``, ``param``, ``up``'s
monitor...; and its nodes, here ``run corner_controller``) uses
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user chose a range. This test
does not trust the environment variable: it captures every frame the kernel sends on
the non-loopback interfaces (an ``AF_PACKET`` socket, which needs CAP_NET_RAW) while
the participants run, and counts the RTPS datagrams among them. The positive control
runs the same participant with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (opened on
purpose, docs/cli.md) and must see its discovery traffic, so the capture is known to
work on this machine.
"""

from __future__ import annotations

import os
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest

from test.robustness.conftest import CLI, isolated_env

__all__: list[str] = []

pytestmark = pytest.mark.graph

_ETH_P_ALL = 0x0003


def _capture_socket() -> socket.socket:
    try:
        s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
    except PermissionError:
        pytest.skip("packet capture needs CAP_NET_RAW (CI runs as root)")
    s.settimeout(0.1)
    return s


def _rtps_payload(frame: bytes) -> bool:
    """True for an Ethernet frame carrying a UDP datagram whose payload starts with the RTPS magic."""
    if len(frame) < 14:
        return False
    (ethertype,) = struct.unpack("!H", frame[12:14])
    if ethertype == 0x0800 and len(frame) >= 34:  # IPv4
        ihl = (frame[14] & 0x0F) * 4
        proto, off = frame[23], 14 + ihl + 8
    elif ethertype == 0x86DD and len(frame) >= 54:  # IPv6 (no extension headers)
        proto, off = frame[20], 14 + 40 + 8
    else:
        return False
    return proto == 17 and frame[off : off + 4] == b"RTPS"


def _rtps_sent(argv: list[str], env: dict[str, str], seconds: float) -> dict[str, int]:
    """Run ``argv`` for ``seconds`` (then SIGINT) and count the RTPS frames sent, per interface (``lo`` too)."""
    sock = _capture_socket()
    sent: dict[str, int] = {}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                frame, addr = sock.recvfrom(65535)
            except TimeoutError:
                continue
            ifname, pkttype = addr[0], addr[2]
            if pkttype == socket.PACKET_OUTGOING and _rtps_payload(frame):
                sent[ifname] = sent.get(ifname, 0) + 1
    finally:
        if proc.poll() is None:
            proc.send_signal(2)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        sock.close()
    return sent


def _env(tmp_path: Path, discovery_range: str | None) -> dict[str, str]:
    env = isolated_env(tmp_path)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    env.pop("ROS_STATIC_PEERS", None)
    if discovery_range is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    return env


def _has_outside_interface() -> bool:
    return any(name != "lo" for _, name in socket.if_nameindex())


@pytest.mark.skipif(not _has_outside_interface(), reason="no interface but loopback: nothing could leave")
def test_cli_participants_and_nodes_send_nothing_off_the_loopback_unless_opened(tmp_path: Path) -> None:
    topic_list = [CLI, "topic", "list", "--spin-time", "4"]
    corner = [CLI, "run", "corner_controller", "--ros-args", "-r", "__ns:=/fl"]
    # the control first: opened on purpose, the same participant's discovery goes out
    opened = _rtps_sent(topic_list, _env(tmp_path, "SUBNET"), 4.0)
    outside = {i: n for i, n in opened.items() if i != "lo"}
    assert sum(outside.values()) > 0, f"the capture saw no RTPS off the loopback from a SUBNET participant: {opened}"
    # by default (the variable unset): a CLI participant and a node talk on the loopback only
    for argv in (topic_list, corner):
        sent = _rtps_sent(argv, _env(tmp_path, None), 4.0)
        what = " ".join(os.path.basename(a) for a in argv)
        assert sent.get("lo", 0) > 0, f"{what}: no RTPS on the loopback either (did it start?): {sent}"
        assert set(sent) == {"lo"}, f"{what} sent RTPS frames off the loopback: {sent}"
