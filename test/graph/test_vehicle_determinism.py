"""A 10 s distributed run of the vehicle equals the batch library run of the same config.

Runs ``regen-suspension up`` (eight processes over DDS, lockstep on sim time) and
:func:`regen_suspension.plant.run.run_batch` (``physics.vehicle.simulate`` with
four corners) and compares energies, comfort, road holding and the final
vehicle state. In its own module so that no other bring-up competes for the CPU.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from regen_suspension.ros_env import ros_child_env
from test.conftest import REPO

pytestmark = [pytest.mark.graph, pytest.mark.slow]
CLI = [sys.executable, "-m", "regen_suspension.cli"]


def _up(ros_domain: int, tmp_path: Path, *extra: str) -> dict[str, Any]:
    """Run ``regen-suspension up`` in the test's DDS domain; return its JSON summary."""
    env = ros_child_env(ros_domain)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    out = tmp_path / "run.json"
    p = subprocess.run(
        [*CLI, "up", "--quiet", "--json", str(out), "--domain-id", str(ros_domain), *extra],
        env=env,
        cwd=str(REPO),
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return dict(json.loads(out.read_text()))


def test_distributed_run_equals_the_batch_library(ros_domain: int, tmp_path: Path) -> None:
    """10 s of the distributed vehicle = the batch library run of the same config (1e-6 relative)."""
    from regen_suspension.plant.run import Summary, run_batch, run_config_from_params

    # a generous deadline: a scheduling hiccup must never trigger the fail-safe here
    dist = _up(ros_domain, tmp_path, "--duration", "10", "--deadline", "20")
    assert dist["extra"]["complete"] and dist["failsafe_steps"] == [0, 0, 0, 0]
    batch = run_batch(run_config_from_params("nodes", {"duration": 10.0}))
    d = Summary(**{k: v for k, v in dist.items() if k in Summary.__dataclass_fields__}).physics_vector()
    b = batch.physics_vector()
    assert d.shape == b.shape and len(d) > 20
    scale = np.maximum(np.abs(b), 1e-9 * np.max(np.abs(b)))
    assert np.max(np.abs(d - b) / scale) <= 1e-6, (d, b)
    assert math.isfinite(dist["total_eta_g"])


# Every damping law, a fault injected at a sim time and a full battery: three runs cover them.
_CASES: dict[str, dict[str, Any]] = {
    "laws_a": {
        "fl": {"damping.mode": "constant_ceq", "damping.ceq": 5.0},
        "fr": {"damping.mode": "linear", "damping.coefficient": 2500.0},
        "rl": {"damping.mode": "shunt", "damping.shunt_resistance": 0.14},
        "rr": {"damping.mode": "skyhook", "damping.skyhook_gain": 2000.0},
    },
    "laws_b_fault": {
        "fl": {"damping.mode": "groundhook", "damping.groundhook_gain": 2000.0},
        "fr": {"damping.mode": "open_circuit"},
        "rl": {"damping.mode": "short_circuit"},
        "inject": ["rr:overcurrent@1.0+0.3"],
    },
    "full_battery": {"battery.initial_soc": 0.995},
}


def _case_file(tmp_path: Path, name: str) -> tuple[Path, list[str]]:
    """A parameter file with the case's per-corner laws / battery, and the extra ``up`` options."""
    import yaml

    from regen_suspension.config import load_yaml

    case = _CASES[name]
    params = load_yaml(REPO / "config" / "nodes.yaml")
    for corner in ("fl", "fr", "rl", "rr"):
        if corner in case:
            params[f"/{corner}/corner_controller"] = {"ros__parameters": dict(case[corner])}
    if "battery.initial_soc" in case:
        params["/road_vehicle"]["ros__parameters"]["battery.initial_soc"] = case["battery.initial_soc"]
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    extra: list[str] = []
    for item in case.get("inject", []):
        extra += ["--inject", item]
    return path, extra


@pytest.mark.parametrize("case", sorted(_CASES))
def test_up_single_process_and_batch_agree_for_every_law_fault_and_full_battery(
    case: str, ros_domain: int, tmp_path: Path
) -> None:
    """``up``, ``up --single-process`` and ``up --batch``: every physics figure of the summary to 1e-6."""
    from regen_suspension.plant.run import Summary

    cfg, extra = _case_file(tmp_path, case)
    # full battery: 8 s, long enough that a slow DDS match of a /faults writer still lands in the log
    common = ["--config", str(cfg), "--duration", "8" if case == "full_battery" else "3", *extra]
    dist = _up(ros_domain, tmp_path, *common, "--deadline", "20")
    single = _up(ros_domain, tmp_path, *common, "--deadline", "20", "--single-process")
    batch = _up(ros_domain, tmp_path, *common, "--batch")
    assert batch["extra"]["batch"] and batch["extra"]["complete"]
    b = Summary.from_dict(batch).physics_vector()
    assert np.isfinite(b).all() and len(b) > 30
    assert single["extra"]["single_process"] and not dist["extra"]["single_process"]
    # the in-process lockstep's exit path (spin slices, SIGINT) and the distributed one (release_executor:
    # a corner once hung at exit here before it; a killed node names itself and logs its stacks)
    for name, run in (("distributed", dist), ("single-process", single)):
        assert run["extra"]["clean_shutdown"], (name, run["extra"]["killed_nodes"], run["extra"]["log_dir"])
    for name, run in (("distributed", dist), ("single-process", single)):
        assert run["extra"]["complete"] and run["failsafe_steps"] == [0, 0, 0, 0], name
        d = Summary.from_dict(run).physics_vector()
        scale = np.maximum(np.abs(b), 1e-9 * np.max(np.abs(b)))
        assert np.max(np.abs(d - b) / scale) <= 1e-6, (name, d, b)
    if case == "laws_b_fault":
        # the injected overcurrent trips rr into FAULT at 1.0 s in every mode
        assert batch["faults"].get("OVERCURRENT", 0) >= 1
        assert dist["faults"].get("OVERCURRENT", 0) >= 1
    if case == "full_battery":
        # §2.1.2: with the battery full, both ECUs divert their corners' power to the dissipative load
        raised = [ln for ln in dist["extra"]["fault_log"] if "RAISED BATTERY_FULL" in ln]
        assert any("front" in ln for ln in raised) and any("rear" in ln for ln in raised), dist["extra"]
        for run in (dist, batch):
            # the plant routes every corner's generated DC power to the load from step 0 (battery full)
            assert sum(run["energy_load_J"]) > 1.0, run["energy_load_J"]
            for e_dc, e_load in zip(run["energy_dc_J"], run["energy_load_J"], strict=True):
                assert e_load >= e_dc - 1e-9  # only what the inverters drew stays on the bus
            # no charge accepted: SOC can only fall (the inverters still draw their losses from the bus)
            assert 0.99 < run["battery_soc"] <= 0.995 + 1e-9


def test_pace_holds_the_requested_real_time_factor(ros_domain: int, tmp_path: Path) -> None:
    # single process: it runs at several times real time on 2 cores, so pace 1 is well below what it can do
    # (the 7-process graph reaches only ~1.1x here, too little headroom for a pacing test; docs/performance.md)
    s = _up(ros_domain, tmp_path, "--pace", "1", "--duration", "3", "--single-process")
    rtf = s["extra"]["real_time_factor"]
    assert 0.85 <= rtf <= 1.05, rtf
