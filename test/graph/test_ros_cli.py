"""The ros2cli-like verbs against the running vehicle: topic, node, interface, param dump/load, and the end of ``up``.

One ``regen-suspension up --duration 30 --pace 1`` in this session's ROS domain
is shared by the tests of this module; each verb runs as the CLI a user types
(``python -m regen_suspension.cli``), several at once to keep the module short.
The last test waits for the run to end: ``road_vehicle`` exits after its summary
(``exit_on_complete``) and ``up`` still reports a complete, clean run.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from regen_suspension.config import load_yaml
from regen_suspension.ros_env import leaked_shm_segments, ros_child_env, shm_segments_of_process_groups
from test.conftest import REPO

pytestmark = [pytest.mark.graph, pytest.mark.slow]
CLI = [sys.executable, "-m", "regen_suspension.cli"]
Result = subprocess.CompletedProcess[str]


class Bringup:
    def __init__(self, env: dict[str, str], run_dir: Path, domain_id: int) -> None:
        self.env = env
        self.run_dir = run_dir
        self.up = subprocess.Popen(
            [
                *CLI,
                "up",
                "--duration",
                "45",  # at pace 1: the batched verbs (6 at a time on 2 loaded cores) all run while it steps
                "--pace",
                "1",
                "--quiet",
                "--domain-id",
                str(domain_id),
                "--log-dir",
                str(run_dir),
                "--json",
                str(run_dir / "up.json"),
            ],
            env=env,
            cwd=str(REPO),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )

    def cli(self, *args: str, timeout: float = 60.0) -> Result:
        return subprocess.run(
            [*CLI, *args], env=self.env, cwd=str(REPO), capture_output=True, text=True, timeout=timeout
        )

    def start_batch(self) -> None:
        """Every verb that only reads the graph, at once while the vehicle runs (the run lasts 45 s of sim)."""
        d = self.run_dir / "params"
        d.mkdir()
        # a read-only parameter: loading it is refused by the node, nothing changes
        (d / "ro.yaml").write_text("/**/corner_controller:\n  ros__parameters:\n    calibration: design\n")
        # a few at a time: every CLI is a Python process with a DDS participant, on 2 shared cores
        self.pool = ThreadPoolExecutor(6)
        self.param_flow = self.pool.submit(_param_flow, self, d)
        self.results = {c: self.pool.submit(self.cli, *(a.format(dir=d) for a in c)) for c in READ_ONLY}

    def many(self, *commands: tuple[str, ...]) -> list[Result]:
        """Results of batched verbs (run now what was not batched)."""
        return [self.results[c].result() if c in self.results else self.cli(*c) for c in commands]


# graph verbs that only read (or are refused), run while the vehicle runs; the ones needing the live
# graph first. Every CLI is a Python process with a DDS participant, on 2 shared cores: few and batched.
READ_ONLY: tuple[tuple[str, ...], ...] = (
    ("node", "list"),
    ("node", "info", "fl", "--timeout", "30"),
    ("topic", "list", "-t"),
    ("topic", "info", "/fl/excitation", "--timeout", "30"),
    ("topic", "info", "/vehicle/battery", "-v", "--timeout", "30"),
    ("topic", "echo", "/fl/state", "--once", "--timeout", "30"),
    ("topic", "echo", "/vehicle/battery", "--once", "--timeout", "30"),
    ("topic", "echo", "/diagnostics", "--once", "--field", "status.0.name", "--timeout", "30"),
    ("topic", "echo", "/fl/state", "--once", "--csv", "--field", "header.stamp", "--timeout", "30"),
    ("topic", "hz", "/vehicle/state", "--window", "200", "--duration", "3", "--timeout", "30"),
    ("param", "dump", "fl", "--output", "{dir}/fl.yaml", "--timeout", "30"),
    ("param", "load", "fl", "{dir}/ro.yaml", "--timeout", "30"),
    ("node", "info", "/front/axle_ecu", "--timeout", "30"),
    # refused: unknown names, bad fields, files
    ("topic", "echo", "/fl/state", "--once", "--field", "force.nope", "--timeout", "30"),
    ("topic", "info", "/no/such/topic", "--timeout", "1"),
    ("topic", "echo", "/nowhere", "--once", "--timeout", "1"),
    ("node", "info", "nobody", "--timeout", "1"),
    ("topic", "echo", "/fl/state", "--field", "a..b"),
    ("param", "load", "front", "{dir}/ro.yaml"),
    ("param", "load", "fl", "{dir}/nope.yaml"),
)


# the corners' c_eq in the shipped parameter file (what a dump shows before the load)
_CEQ = load_yaml(REPO / "config" / "nodes.yaml")["/**/corner_controller"]["ros__parameters"]["damping.ceq"]
assert _CEQ != 31.5


def _param_flow(car: Bringup, d: Path) -> dict[str, Result]:
    """dump, change one value in the file, load it, get it back (the part that needs the live node, in order)."""
    d.mkdir(exist_ok=True)
    res = {"dump": car.cli("param", "dump", "fl", "--timeout", "30")}  # to stdout
    if res["dump"].returncode == 0:
        doc = yaml.safe_load(res["dump"].stdout)
        doc["/fl/corner_controller"]["ros__parameters"]["damping"]["ceq"] = 31.5
        (d / "changed.yaml").write_text(yaml.safe_dump(doc))
        res["load"] = car.cli("param", "load", "fl", str(d / "changed.yaml"), "--timeout", "30")
        res["get"] = car.cli("param", "get", "fl", "damping.ceq", "--timeout", "30")
    return res


@pytest.fixture(scope="module")
def car(ros_domain: int, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Bringup]:
    env = ros_child_env(ros_domain)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    b = Bringup(env, tmp_path_factory.mktemp("ros_cli"), ros_domain)
    segments: set[str] = set()
    try:
        # the first verb doubles as the readiness probe: a /vehicle/state message means stepping began
        r = b.cli(
            "topic", "echo", "/vehicle/state", "--once", "--field", "header.stamp", "--timeout", "90", timeout=120
        )
        assert r.returncode == 0 and "sec:" in r.stdout, (r.stdout, r.stderr)
        segments = shm_segments_of_process_groups({b.up.pid})
        b.start_batch()
        yield b
    finally:
        if hasattr(b, "pool"):
            b.pool.shutdown(wait=True)
        if b.up.poll() is None and not getattr(b, "finished", False):
            os.killpg(b.up.pid, signal.SIGINT)
        try:
            b.up.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(b.up.pid, signal.SIGKILL)
            b.up.communicate()
            raise AssertionError("up had to be killed") from None
        time.sleep(0.2)
        leaked = leaked_shm_segments(segments)
        assert not leaked, f"Fast DDS segments left behind: {sorted(leaked)}"


def test_topic_list_and_info(car: Bringup) -> None:
    typed, info, verbose, missing = car.many(
        ("topic", "list", "-t"),
        ("topic", "info", "/fl/excitation", "--timeout", "30"),
        ("topic", "info", "/vehicle/battery", "-v", "--timeout", "30"),
        ("topic", "info", "/no/such/topic", "--timeout", "1"),
    )
    assert typed.returncode == 0, typed.stderr
    expected = ("/clock", "/fl/excitation", "/rr/damper_force", "/front/power", "/vehicle/state", "/rosout")
    expected_typed = (
        "/vehicle/battery [sensor_msgs/msg/BatteryState]",
        "/fl/state [regen_suspension_msgs/msg/CornerState]",
    )
    # discovery on a loaded machine may need another look (there is no daemon caching the graph): a
    # list that stayed the same for 1.5 s while the other CLIs of the batch started can still be partial
    # (seen once with the road_vehicle's and the rear ECU's endpoints missing); up to three more
    for _ in range(3):
        lines = typed.stdout.splitlines()
        if set(expected_typed) <= set(lines) and all(t in [ln.split(" ")[0] for ln in lines] for t in expected):
            break
        typed = car.cli("topic", "list", "-t")
    names = [ln.split(" ")[0] for ln in typed.stdout.splitlines()]
    for t in expected:
        assert t in names, typed.stdout
    for t in expected_typed:
        assert t in typed.stdout.splitlines(), typed.stdout
    if "Publisher count: 1\nSubscription count: 1" not in info.stdout:
        info = car.cli("topic", "info", "/fl/excitation", "--timeout", "30")
    if verbose.stdout.count("Endpoint type: SUBSCRIPTION") < 2 or "Publisher count: 1" not in verbose.stdout:
        verbose = car.cli("topic", "info", "/vehicle/battery", "-v", "--timeout", "30")
    assert info.returncode == 0, info.stderr
    assert info.stdout.splitlines()[:3] == [
        "Type: regen_suspension_msgs/msg/CornerExcitation",
        "Publisher count: 1",
        "Subscription count: 1",
    ], info.stdout
    v = verbose.stdout
    assert verbose.returncode == 0 and "Type: sensor_msgs/msg/BatteryState" in v, verbose.stderr
    assert "Node name: road_vehicle" in v and "Endpoint type: PUBLISHER" in v and "Reliability: RELIABLE" in v, v
    assert "Node namespace: /front" in v and "Endpoint type: SUBSCRIPTION" in v  # the ECUs read the battery
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1, missing.stderr
    assert "/no/such/topic" in missing.stderr and "Traceback" not in missing.stderr


def test_topic_echo_any_type(car: Bringup) -> None:
    state, battery, diag, field_csv, bad_field, bad_topic, bad_path = car.many(
        ("topic", "echo", "/fl/state", "--once", "--timeout", "30"),
        ("topic", "echo", "/vehicle/battery", "--once", "--timeout", "30"),
        ("topic", "echo", "/diagnostics", "--once", "--field", "status.0.name", "--timeout", "30"),
        ("topic", "echo", "/fl/state", "--once", "--csv", "--field", "header.stamp", "--timeout", "30"),
        ("topic", "echo", "/fl/state", "--once", "--field", "force.nope", "--timeout", "30"),
        ("topic", "echo", "/nowhere", "--once", "--timeout", "1"),
        ("topic", "echo", "/fl/state", "--field", "a..b"),
    )
    assert state.returncode == 0, state.stderr
    doc = yaml.safe_load(state.stdout.split("\n---")[0])
    assert doc["corner"] == {"id": 0} and "force" in doc and "pump_speed" in doc and doc["header"]["stamp"]["sec"] >= 0
    assert battery.returncode == 0, battery.stderr
    b = yaml.safe_load(battery.stdout.split("\n---")[0])  # sensor_msgs
    assert 40.0 < b["voltage"] < 60.0 and 0.0 < b["percentage"] < 1.0, b
    assert diag.returncode == 0 and diag.stdout.splitlines()[0].startswith("/"), diag  # diagnostic_msgs
    assert field_csv.returncode == 0, field_csv.stderr
    sec, nsec = field_csv.stdout.splitlines()[0].split(",")
    assert int(sec) >= 0 and 0 <= int(nsec) < 10**9
    for r, words in (
        (bad_field, ("--field force.nope", "float")),
        (bad_topic, ("/nowhere",)),
        (bad_path, ("--field", "a..b")),
    ):
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
        assert all(w in r.stderr for w in words), r.stderr


def test_topic_hz_on_sim_and_wall_time(car: Bringup) -> None:
    (r,) = car.many(("topic", "hz", "/vehicle/state", "--window", "200", "--duration", "3", "--timeout", "30"))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    sim = [ln for ln in lines if ln.startswith("sim time:  average rate:")]
    wall = [ln for ln in lines if ln.startswith("wall time: average rate:")]
    assert sim and wall, r.stdout
    rate_sim = float(sim[-1].split(":")[-1])
    rate_wall = float(wall[-1].split(":")[-1])
    assert rate_sim == pytest.approx(100.0, rel=0.1), r.stdout  # 100 Hz of sim time, whatever the machine's load
    # the wall-time line is measured on arrival, not on the stamps: real intervals jitter (the sim-time
    # line's std dev is 0). Its rate has no tight bound at pace 1: slower when the machine cannot keep
    # up, faster while the pacer catches up after a stall (134 Hz at load 8, 182 Hz in a loaded suite),
    # at most the graph's top speed (~4x real time: 400 Hz)
    assert 20.0 < rate_wall < 500.0, r.stdout
    wall_sd = [float(ln.split("std dev: ")[1].split("s")[0]) for ln in lines if "std dev" in ln][1::2]
    assert wall_sd and all(sd > 0.0 for sd in wall_sd), r.stdout
    assert "window: " in r.stdout and any(ln.startswith("\tmin: ") for ln in lines)


def test_node_list_and_info(car: Bringup) -> None:
    from regen_suspension.bringup import vehicle_nodes

    want = {n.fqn for n in vehicle_nodes()}
    lst, info, short, missing = car.many(
        ("node", "list"),
        ("node", "info", "fl", "--timeout", "30"),
        ("node", "info", "/front/axle_ecu", "--timeout", "30"),
        ("node", "info", "nobody", "--timeout", "1"),
    )
    if not want <= set(lst.stdout.split()):  # discovery on a loaded machine may need a second look
        lst = car.cli("node", "list")
    assert lst.returncode == 0 and want <= set(lst.stdout.split()), lst.stdout
    assert not any("_regen_cli" in n for n in lst.stdout.split())  # the CLI's own node is hidden
    text = info.stdout
    assert info.returncode == 0 and text.splitlines()[0] == "/fl/corner_controller", info.stderr
    assert "  Subscribers:\n" in text and "    /fl/excitation: regen_suspension_msgs/msg/CornerExcitation" in text
    assert "  Publishers:\n" in text and "    /fl/damper_force: regen_suspension_msgs/msg/DamperForce" in text
    assert "    /fl/command: regen_suspension_msgs/srv/CornerCommand" in text and "  Action Servers:" in text
    assert short.returncode == 0 and "    /vehicle/battery: sensor_msgs/msg/BatteryState" in short.stdout
    assert missing.returncode == 2 and "/nobody" in missing.stderr and missing.stderr.count("\n") == 1


def test_interface_show_and_list(car: Bringup) -> None:
    show, srv, lst, bad = car.many(
        ("interface", "show", "regen_suspension_msgs/msg/CornerState"),
        ("interface", "show", "regen_suspension_msgs/srv/CornerCommand"),
        ("interface", "list", "-m"),
        ("interface", "show", "regen_suspension_msgs/msg/Nope"),
    )
    assert show.returncode == 0 and "std_msgs/Header header\n\tbuiltin_interfaces/Time stamp" in show.stdout
    assert srv.returncode == 0 and "\n---\n" in srv.stdout, srv.stdout
    assert "    sensor_msgs/msg/BatteryState" in lst.stdout.splitlines()
    assert bad.returncode == 2 and "regen_suspension_msgs/msg/Nope" in bad.stderr and bad.stderr.count("\n") == 1


def test_param_dump_and_load(car: Bringup) -> None:
    res = car.param_flow.result()
    dump_file, read_only, wrong, missing = car.many(*READ_ONLY[10:12], *READ_ONLY[-2:])
    assert res["dump"].returncode == 0 and dump_file.returncode == 0, (res["dump"].stderr, dump_file.stderr)
    doc = yaml.safe_load(res["dump"].stdout)
    p = doc["/fl/corner_controller"]["ros__parameters"]
    assert p["damping"]["ceq"] == _CEQ and p["calibration"] == "prototype" and p["use_sim_time"] is True, p
    # --output: the same document (damping.ceq may already be the loaded 31.5: both run at once)
    from_file = yaml.safe_load((car.run_dir / "params" / "fl.yaml").read_text())
    assert from_file["/fl/corner_controller"]["ros__parameters"]["damping"].pop("ceq") in (_CEQ, 31.5)
    p_file = dict(p, damping={k: v for k, v in p["damping"].items() if k != "ceq"})
    assert from_file == {"/fl/corner_controller": {"ros__parameters": p_file}}
    # one live value changed in the file: only it is set (the read-only values in force are skipped)
    r = res["load"]
    assert r.returncode == 0 and "Set parameter damping.ceq successful" in r.stdout, (r.stdout, r.stderr)
    assert "1 set" in r.stderr and "0 failed" in r.stderr, r.stderr
    assert res["get"].returncode == 0 and "31.5" in res["get"].stdout, res["get"].stderr
    assert wrong.returncode == 2 and "no section for /front/axle_ecu" in wrong.stderr, wrong.stderr
    assert missing.returncode == 2 and "nope.yaml: no such file" in missing.stderr, missing.stderr
    assert read_only.returncode == 1 and "Set parameter calibration failed" in read_only.stderr, read_only.stderr


def test_up_ends_when_the_road_vehicle_exits_after_its_run(car: Bringup) -> None:
    """road_vehicle's exit_on_complete: the process ends after the summary; up reports a complete, clean run."""
    try:
        _out, err = car.up.communicate(timeout=150)
    except subprocess.TimeoutExpired:
        pytest.fail("up did not end after its 30 s run")
    car.finished = True  # type: ignore[attr-defined]
    assert car.up.returncode == 0, err[-3000:]
    summary = json.loads((car.run_dir / "up.json").read_text())
    extra = summary["extra"]
    assert extra["complete"] and summary["steps"] == 22500, extra
    # a node that had to be killed left its thread stacks in its log (launcher: SIGUSR1 first)
    stuck = {n: (car.run_dir / f"{n.split(' ')[0]}.log").read_text()[-4000:] for n in extra["killed_nodes"]}
    assert extra["clean_shutdown"], (extra["killed_nodes"], stuck)
    log = (car.run_dir / "road_vehicle.log").read_text()
    assert "run complete" in log and "exiting" in log, log[-2000:]
