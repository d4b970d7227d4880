"""The vehicle on ROS 2 over real DDS: bring-up, rates, live damping, rejections, commands, faults, fail-safe.

One ``regen-suspension up`` (eight processes: four corners, two ECUs, the
road_vehicle and ``up`` itself) is shared by the tests of this module; each test
runs a probe process (``vehicle_peers/probe.py``) against it. The bring-up runs
in this session's own ROS domain; at the end ``up`` is stopped with SIGINT and
must leave no process and no Fast DDS segment behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from regen_suspension.commands.up import LAST_DIAGNOSTICS_WAIT_S
from regen_suspension.ros_env import leaked_shm_segments, ros_child_env, shm_segments_of_process_groups
from test.conftest import REPO

pytestmark = pytest.mark.graph
PROBE = Path(__file__).parent / "vehicle_peers" / "probe.py"
CLI = [sys.executable, "-m", "regen_suspension.cli"]


class Vehicle:
    """A running bring-up and the helpers to probe it."""

    def __init__(self, env: dict[str, str], run_dir: Path, domain_id: int) -> None:
        self.env = env
        self.run_dir = run_dir
        self.extra: list[subprocess.Popen[str]] = []
        self.sigkilled = False  # a test SIGKILLed a node: its segments need `fastdds shm clean`
        #: (node, parameter) a test set during the run: the summary must list them (extra.parameter_changes)
        self.expected_changes: set[tuple[str, str]] = set()
        self.up = subprocess.Popen(
            [
                *CLI,
                "up",
                "--duration",
                "600",
                "--quiet",
                "--log-dir",
                str(run_dir),
                "--json",
                str(run_dir / "up.json"),
                "--domain-id",
                str(domain_id),
            ],
            env=env,
            cwd=str(REPO),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )

    def probe(self, scenario: str, timeout: float = 120.0, **args: Any) -> dict[str, Any]:
        self.env["PROBE_DUMP_S"] = str(timeout - 5)
        p = subprocess.Popen(
            [sys.executable, str(PROBE), scenario, json.dumps(args)],
            env=self.env,
            cwd=str(REPO),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            out, err = p.communicate()
            raise AssertionError(f"probe {scenario} timed out: {out[-2000:]} {err[-3000:]}") from None
        lines = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
        assert p.returncode == 0 and lines, f"probe {scenario} failed: {err[-3000:]}"
        return dict(json.loads(lines[-1][len("RESULT ") :]))

    def node_pids(self, namespace: str | None) -> list[int]:
        """Pids of this bring-up's node process for ``namespace`` (all of them for None), by command line."""
        pids = []
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            # the words of the command line (a forked node's title is one string: split it too)
            text = b" ".join(cmd).decode(errors="replace").split()
            if any(str(self.run_dir) in c for c in text) and (namespace is None or f"__ns:=/{namespace}" in text):
                pids.append(int(d.name))
        return pids

    def start_corner(self, namespace: str) -> subprocess.Popen[str]:
        p = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "regen_suspension.nodes.corner_controller",
                "--ros-args",
                "-r",
                f"__ns:=/{namespace}",
                "--params-file",
                str(REPO / "config" / "nodes.yaml"),
            ],
            env=self.env,
            cwd=str(REPO),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        self.extra.append(p)
        return p


@pytest.fixture(scope="module")
def vehicle(ros_domain: int, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Vehicle]:
    env = ros_child_env(ros_domain)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    v = Vehicle(env, tmp_path_factory.mktemp("vehicle"), ros_domain)
    try:
        from regen_suspension.bringup import vehicle_nodes

        r = v.probe("ready", timeout=150, nodes=[n.fqn for n in vehicle_nodes()])
        assert r["ok"] and r["sim_time"] > 0, r
        yield v
    finally:
        pgids = {v.up.pid, *(p.pid for p in v.extra)}
        for pid in v.node_pids(None):
            try:
                pgids.add(os.getpgid(pid))
            except OSError:
                pass
        segments = shm_segments_of_process_groups(pgids)
        killed = []
        for p in v.extra:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    killed.append("restarted corner")
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
        running = v.up.poll() is None
        t_sigint = time.monotonic()
        if running:
            os.killpg(v.up.pid, signal.SIGINT)
        try:
            _out, err = v.up.communicate(timeout=40)
        except subprocess.TimeoutExpired:
            killed.append("up")
            os.killpg(v.up.pid, signal.SIGKILL)
            _out, err = v.up.communicate()
        stop_s = time.monotonic() - t_sigint
        print(f"up ended {stop_s:.2f} s after SIGINT")
        left = v.node_pids(None)
        if v.sigkilled:
            subprocess.run([str(Path(sys.executable).parent / "fastdds"), "shm", "clean"], capture_output=True, env=env)
        time.sleep(0.2)
        leaked = leaked_shm_segments(segments)
        assert not killed, f"had to kill {killed}: {err[-2000:]}"
        # a Ctrl-C ends up once its nodes have stopped (~2 s): it does not wait for the corners' report of
        # the run's last second, which a stopped run never sends (that wait alone was LAST_DIAGNOSTICS_WAIT_S)
        assert not running or stop_s < LAST_DIAGNOSTICS_WAIT_S + 1.0, f"up took {stop_s:.1f} s to end after SIGINT"
        assert not left, f"node processes left behind: {left}"
        assert "had to kill" not in err, err[-2000:]
        assert not leaked, f"Fast DDS segments left behind: {sorted(leaked)}"
        summary = json.loads((v.run_dir / "up.json").read_text())
        assert summary["steps"] > 0 and summary["extra"]["clean_shutdown"]
        got = {(c["node"], c["parameter"]) for c in summary["extra"]["parameter_changes"]}
        assert v.expected_changes <= got, (v.expected_changes, got)
        assert not any(p == "use_sim_time" for _, p in got), got  # the nodes' own start-up is not a change


def test_every_topic_at_its_rate(vehicle: Vehicle) -> None:
    expected = {"/clock": 500.0, "/vehicle/state": 100.0, "/vehicle/battery": 10.0}
    for c in ("fl", "fr", "rl", "rr"):
        expected |= {f"/{c}/excitation": 500.0, f"/{c}/damper_force": 500.0, f"/{c}/state": 100.0}
    expected |= {"/front/power": 50.0, "/rear/power": 50.0}
    # 5 s of sim time: /diagnostics is 1 Hz, and a late DDS match must not hide a node's status
    r = vehicle.probe("rates", timeout=150, sim_s=5.0, topics=sorted(expected))
    rates = r["rates"]
    for topic, hz in expected.items():
        assert topic in rates, f"{topic} never seen"
        # period from the median stamp interval (robust to the probe dropping a message)
        assert rates[topic]["median_rate"] == pytest.approx(hz, rel=0.05), (topic, rates[topic])
        assert rates[topic]["rate"] == pytest.approx(hz, rel=0.25), (topic, rates[topic])
    hw = set(r["hardware_ids"])
    for c in ("fl", "fr", "rl", "rr"):
        assert f"/{c}/corner_controller=regen_damper_{c}" in hw
    assert {"/front/axle_ecu=axle_ecu_front", "/rear/axle_ecu=axle_ecu_rear", "/road_vehicle=vehicle"} <= hw


def test_damping_set_through_parameters_changes_the_force_as_the_physics_predicts(vehicle: Vehicle) -> None:
    from regen_suspension.plant.corner_unit import CornerUnit

    coefficients = [1000.0, 4000.0]
    r = vehicle.probe("damping", coefficients=coefficients, segment_s=0.6)
    assert all(ok for seg in r["segments"] for ok, _ in seg["set"]), r["segments"]
    vehicle.expected_changes |= {
        ("/fl/corner_controller", "damping.mode"),
        ("/fl/corner_controller", "damping.coefficient"),
    }
    samples = np.array(r["samples"])  # step, segment, stroke, velocity, dt, hub acc, body acc, force, slope
    slopes = []

    def unit_forces(c: float, seg: np.ndarray) -> np.ndarray:
        # the physics: the plant's corner unit (what the node steps) with the same law, fed the same excitations
        unit = CornerUnit.from_settings(damping={"damping.mode": "linear", "damping.coefficient": c}, name="fl")
        return np.array([unit.step(int(k), dt, x, v, ha, ba).force for k, _, x, v, dt, ha, ba, _, _ in seg])

    for i, c in enumerate(coefficients):
        seg = samples[samples[:, 1] == i]
        assert len(seg) > 200, f"segment {i}: {len(seg)} samples"
        predicted = unit_forces(c, seg)
        settled = slice(100, None)  # the fresh model forgets its initial state within 0.2 s
        measured = seg[settled, 7]
        err = np.median(np.abs(predicted[settled] - measured))
        # the fresh model starts from rest at the static gas volume: some N of offset remain
        assert err <= 0.1 * np.median(np.abs(measured)) + 10.0, (c, err)
        # and it discriminates: the other coefficient predicts a clearly different force
        wrong = unit_forces(coefficients[1 - i], seg)
        assert np.median(np.abs(wrong[settled] - measured)) > 3.0 * err, (c, err)
        fast = np.abs(seg[settled, 3]) > 0.05
        slopes.append(np.median(np.abs(measured[fast] / seg[settled, 3][fast])))
    assert slopes[1] > 1.4 * slopes[0], slopes  # losses add a passive floor to both


def test_rejected_values_give_reasons_and_change_nothing(vehicle: Vehicle) -> None:
    r = vehicle.probe("reject")
    for res in r["results"]:
        assert res["ok"] is False, res
        assert res["reason"], res
    reasons = {(x["name"], x["value"]): x["reason"] for x in r["results"] if x["target"] == "corner"}
    assert "range" in reasons[("damping.ceq", "-1.0")].lower() or ">=" in reasons[("damping.ceq", "-1.0")]
    assert "finite" in reasons[("damping.ceq", "nan")] or "range" in reasons[("damping.ceq", "nan")].lower()
    assert "type" in reasons[("damping.ceq", "'abc'")].lower() or "double" in reasons[("damping.ceq", "'abc'")]
    assert "bogus" in reasons[("damping.mode", "'bogus'")]
    assert "read-only" in reasons[("calibration", "'design'")]
    assert r["before"] == r["after"]


def test_ecu_forwards_channel_damping_to_its_corner(vehicle: Vehicle) -> None:
    r = vehicle.probe("ecu_forward", ceq=33.0)
    assert r["ok"], r["reason"]
    assert r["after"] == 33.0
    assert r["restored"] == r["before"]


def test_every_command_transition_of_table_5_1(vehicle: Vehicle) -> None:
    # on the running plant (the corner keeps stepping between the commands)
    r = vehicle.probe("commands", corner="rr")
    seq = [(s["command"], s["accepted"], s["state"]) for s in r["sequence"]]
    assert seq == [
        (1, False, 2),  # enable while EXECUTING: rejected
        (3, False, 2),  # fault reset without a fault: rejected
        (2, True, 1),  # b: force idle EXECUTING -> READY
        (2, False, 1),  # force idle while READY: rejected
        (3, False, 1),  # fault reset while READY: rejected
        (1, True, 2),  # a: enable READY -> EXECUTING
        (9, False, 2),  # unknown command
    ], r["sequence"]
    assert all(s["message"] for s in r["sequence"])
    assert r["final_state"] == 2


def test_ecu_forwards_commands_like_the_road_test_ui(vehicle: Vehicle) -> None:
    r = vehicle.probe("ecu_command", corner="rl", axle="rear")
    assert r["states"]["idle"] == {"ok": True, "reason": "", "state": 1}, r
    assert r["states"]["enable"] == {"ok": True, "reason": "", "state": 2}, r
    assert r["bad"][0] is False and "explode" in r["bad"][1]


def test_injected_overcurrent_faults_then_resets_to_ready(vehicle: Vehicle) -> None:
    r = vehicle.probe("fault", corner="rr", duration=0.5)
    assert r["inject"]["accepted"], r["inject"]
    assert r["state_after_inject"] == 3 and r["flags_after_inject"] & 1
    assert not r["reset_too_early"]["accepted"] and "fault" in r["reset_too_early"]["message"]
    assert not r["enable_in_fault"]["accepted"]
    assert r["reset"] == {"accepted": True, "state": 1, "message": r["reset"]["message"]}
    assert r["enable"]["accepted"] and r["enable"]["state"] == 2
    assert r["final_state"] == 2
    assert not r["bad_code"]["accepted"]
    oc = [f for f in r["faults"] if f["code"] == 0]
    assert oc[0]["active"] and not oc[-1]["active"], r["faults"]


def test_killed_corner_is_replaced_by_failsafe_and_rejoins_when_restarted(vehicle: Vehicle) -> None:
    watcher = subprocess.Popen(
        [sys.executable, str(PROBE), "watch", json.dumps({"corner": "rl", "timeout": 90})],
        env=vehicle.env,
        cwd=str(REPO),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert watcher.stdout is not None
        assert "RUNNING" in watcher.stdout.readline()
        pids = vehicle.node_pids("rl")
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        vehicle.sigkilled = True
        assert "LOST" in watcher.stdout.readline()
        time.sleep(1.5)  # the vehicle carries on with fail-safe damping meanwhile
        vehicle.start_corner("rl")
        assert "REJOINED" in watcher.stdout.readline()
        out, _err = watcher.communicate(timeout=60)
    finally:
        if watcher.poll() is None:
            os.killpg(watcher.pid, signal.SIGKILL)
            watcher.wait()
    r = json.loads([ln for ln in out.splitlines() if ln.startswith("RESULT ")][-1][7:])
    assert r["lost"]["active"] and r["lost"]["source"] == "/road_vehicle"
    assert any(r["failsafe_while_lost"]), "/vehicle/state flags the fail-safe corner"
    assert r["rejoined"]["stamp"] > r["lost"]["stamp"] > 0, "sim time advanced while the corner was gone"
    assert r["failsafe_after"] is False
    # the up process noticed and carried on
    assert vehicle.up.poll() is None


def test_cli_param_and_command_reach_the_running_vehicle(vehicle: Vehicle) -> None:
    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*CLI, *args], env=vehicle.env, cwd=str(REPO), capture_output=True, text=True, timeout=60)

    r = cli("param", "describe", "fl", "damping.ceq")
    assert r.returncode == 0 and "mA/rpm" in r.stdout and "0 .. 500" in r.stdout, r.stderr
    r = cli("param", "set", "fl", "damping.ceq", "-1")
    assert r.returncode == 1 and "out of range" in r.stderr.lower(), r.stderr
    r = cli("param", "get", "fl", "damping.ceq")
    from regen_suspension.config import load_yaml

    ceq = load_yaml(REPO / "config" / "nodes.yaml")["/**/corner_controller"]["ros__parameters"]["damping.ceq"]
    assert r.returncode == 0 and str(float(ceq)) in r.stdout, r.stdout  # the rejected -1 changed nothing
    r = cli("command", "fl", "reset")
    assert r.returncode == 1 and "rejected" in r.stdout and "not in FAULT" in r.stdout, r.stdout
    r = cli("param", "list", "road_vehicle")
    assert r.returncode == 0 and "pace" in r.stdout.split()
