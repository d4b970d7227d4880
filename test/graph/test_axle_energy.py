"""A 12 s ``up --bag`` (distributed and ``--single-process``): the axle ECUs' energies equal the sums of their corners (issue 9, item 6).

``/front/power`` and ``/rear/power`` carry the ECU's energy book; the corners' own
``CornerState.energy_dc`` is the reference. ``analyze``'s axle table must equal the
sum of its corners too; each ECU's 1 Hz ``/diagnostics`` ``power_sum_W`` (what ``up``'s
progress line shows) is the mean of its axle power over the second before. In its own module
so that no other bring-up competes for the CPU.
"""

from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from regen_suspension import topics as T
from regen_suspension.bags.reader import Bag
from test.conftest import Processes

CLI = str(Path(sys.executable).parent / "regen-suspension")
pytestmark = [pytest.mark.graph, pytest.mark.slow]


@pytest.mark.parametrize("mode", [[], ["--single-process"]], ids=["distributed", "single_process"])
def test_axle_energies_equal_the_sums_of_their_corners(procs: Processes, tmp_path: Path, mode: list[str]) -> None:
    # single process: the ECUs read their corners' states by direct calls, not over DDS
    bag = tmp_path / "run"
    argv = [CLI, "up", *mode, "--duration", "12", "--bag", str(bag), "--json", str(tmp_path / "up.json"), "--quiet"]
    up = procs.start(argv)
    out, err = up.communicate(timeout=300)
    assert up.returncode == 0, err[-2000:]
    summary = json.loads((tmp_path / "up.json").read_text())
    _check_node_cpu(summary["extra"], out, bool(mode))
    if not mode:
        _check_lockstep_timing(bag, summary)
    with Bag(bag) as b:
        for axle in T.AXLES:
            power = b.read_fields(f"/{axle}/{T.AXLE_POWER}", ["energy_sum", "energy_damper_sum"])
            corners_dc = corners_d = 0.0
            for c in T.AXLE_CORNERS[axle]:
                st = b.read_fields(T.corner_topic(c, T.CORNER_STATE), ["energy_dc", "energy_damper"])
                corners_dc += float(st["energy_dc"][-1])
                corners_d += float(st["energy_damper"][-1])
            # the ECU's last window closes at most one power period (20 ms) before the corners' last state
            assert power["energy_sum"][-1] == pytest.approx(corners_dc, rel=5e-3, abs=0.05), axle
            assert power["energy_damper_sum"][-1] == pytest.approx(corners_d, rel=5e-3), axle
    _check_diagnostics_power(bag)
    r = procs.start([CLI, "analyze", str(bag), "--out", str(tmp_path / "a"), "--json", str(tmp_path / "a.json")])
    _, err = r.communicate(timeout=180)
    assert r.returncode == 0, err
    doc = json.loads((tmp_path / "a.json").read_text())
    for axle in T.AXLES:
        members = T.AXLE_CORNERS[axle]
        for key in ("power_regen_mean_W", "power_suspension_mean_W"):
            total = sum(doc["corners"][c][key] for c in members)
            assert doc["axles"][axle][key] == pytest.approx(total, rel=5e-3, abs=0.05), (axle, key)


def _check_lockstep_timing(bag: Path, summary: dict) -> None:
    """``bag lockstep`` on the run's bag (the vehicle's own send and receive times, in its records):
    every step after the start-up ones, and step times that add up to about the run's wall time."""
    from regen_suspension.bags.lockstep_timing import lockstep_timing
    from regen_suspension.plant.lockstep import STARTUP_STEPS

    with Bag(bag) as b:
        t = lockstep_timing(b, skip_steps=STARTUP_STEPS)
    assert t.steps == summary["steps"] - STARTUP_STEPS, t
    per_step_s = summary["extra"]["wall_time_s"] / summary["steps"]
    # the median step is below the mean one (a long tail) but of its size
    assert 0.3 * per_step_s < t.step.median_us * 1e-6 < 1.2 * per_step_s, (t.step, per_step_s)
    assert t.corners_phase.median_us < t.step.median_us and t.vehicle_phase.median_us < t.step.median_us
    assert all(0.0 < p.median_us <= p.p90_us <= p.p99_us <= p.max_us for p in t.round_trip.values()), t
    assert sum(t.last_reply_share.values()) == pytest.approx(1.0)


def _check_node_cpu(extra: dict, out: str, single_process: bool) -> None:
    """``up``'s CPU of each node process over the run (``NodeCpuMeter``): every process of the
    bring-up, each busy, together no more than the machine had, over about the run's wall time."""
    from regen_suspension.bringup import vehicle_nodes

    labels = {"vehicle"} if single_process else {spec.label for spec in vehicle_nodes(bag=True)}
    cpu = extra["node_cpu_s"]
    assert set(cpu) == labels, cpu
    assert all(t > 0.05 for t in cpu.values()), cpu
    run_wall = extra["wall_time_s"]
    span = extra["node_cpu_wall_s"]
    # the span starts at the first step the monitor hears and ends when the summary is written
    assert 0.5 * run_wall < span < run_wall + 2.0, (span, run_wall)
    assert sum(cpu.values()) <= span * extra["cpu_count"] * 1.05 + 0.5, (cpu, span)
    assert 0.0 < extra["node_cpu_share"] <= 1.05
    # the lockstep's time master works every step: never the idlest process
    if not single_process:
        assert cpu["road_vehicle"] > min(cpu.values()), cpu
    assert "CPU of the node processes over the run:" in out, out[-1500:]


def _check_diagnostics_power(bag: Path) -> None:
    """Each ECU's ``power_sum_W`` is the mean ``power_sum`` of the AxlePower windows it closed since its
    previous diagnostics (windows of equal length: their plain mean)."""
    from rosbags.highlevel import AnyReader

    reported: dict[str, list[tuple[float, float]]] = {a: [] for a in T.AXLES}
    with AnyReader([bag]) as r:
        conns = [c for c in r.connections if c.topic == T.DIAGNOSTICS]
        for c, _, raw in r.messages(connections=conns):
            m = r.deserialize(raw, c.msgtype)
            for st in m.status:
                axle = st.hardware_id.removeprefix(T.AXLE_HARDWARE_ID)
                if axle in reported:
                    kv = {x.key: x.value for x in st.values}
                    t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                    reported[axle].append((t, float(kv["power_sum_W"])))
    with Bag(bag) as b:
        for axle, rows in reported.items():
            assert len(rows) >= 9, (axle, rows)  # 1 Hz over 12 s
            power = b.read_fields(f"/{axle}/{T.AXLE_POWER}", ["header.stamp.sec", "header.stamp.nanosec", "power_sum"])
            t_p = power["header.stamp.sec"] + 1e-9 * power["header.stamp.nanosec"]
            period = float(np.median(np.diff(t_p)))  # the power windows' length (20 ms)
            for (t0, _), (t1, p1) in itertools.pairwise(rows):
                # a window waits for both channels, so the one ending at a diagnostics instant may
                # close just before or just after it: either side of each boundary
                means = []
                for lo in (t0 - period, t0):
                    for hi in (t1 - period, t1):
                        inside = (t_p > lo + 1e-9) & (t_p <= hi + 1e-9)
                        means.append(float(power["power_sum"][inside].mean()))
                assert any(p1 == pytest.approx(m, rel=1e-3, abs=1e-3) for m in means), (axle, t1, p1, means)
