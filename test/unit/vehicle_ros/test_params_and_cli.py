"""Parameter specs (descriptors, checks), run config from the parameter file, CLI helpers, launcher."""

from __future__ import annotations

import math
import signal
import sys
import time
from pathlib import Path

import pytest

from regen_suspension.nodes._runtime import ParamSpec
from regen_suspension.nodes.corner_controller import CORNER_PARAMETERS


def test_param_spec_descriptor_has_unit_range_and_read_only() -> None:
    spec = next(s for s in CORNER_PARAMETERS if s.name == "damping.ceq")
    d = spec.descriptor()
    assert "mA/rpm" in d.description
    assert d.floating_point_range[0].from_value == 0.0 and d.floating_point_range[0].to_value == 500.0
    assert not d.read_only
    assert next(s for s in CORNER_PARAMETERS if s.name == "calibration").descriptor().read_only


@pytest.mark.parametrize(
    ("value", "fragment"),
    [(-1.0, ">= 0"), (math.nan, "finite"), (math.inf, "finite"), ("abc", "double"), (20, "double"), (600.0, "<= 500")],
)
def test_param_spec_check_gives_reasons(value: object, fragment: str) -> None:
    spec = next(s for s in CORNER_PARAMETERS if s.name == "damping.ceq")
    reason = spec.check(value)
    assert reason is not None and fragment in reason and "damping.ceq" in reason
    assert spec.check(35.0) is None


def test_mode_choices_and_bool_type() -> None:
    mode = next(s for s in CORNER_PARAMETERS if s.name == "damping.mode")
    assert mode.check("skyhook") is None
    assert "unknown" in (mode.check("bogus") or "")
    flag = ParamSpec("x", False, "a flag")
    assert flag.check(True) is None and flag.check(1) is not None


def test_run_config_from_the_parameter_file_matches_the_nodes() -> None:
    from regen_suspension.plant.corner_unit import damping_command_kwargs
    from regen_suspension.plant.run import run_config_from_params

    cfg = run_config_from_params("nodes", {"duration": 10.0, "road.seed": 7})
    assert (cfg.road_class, cfg.speed_kmh, cfg.duration_s, cfg.seed, cfg.dt_s) == ("C", 50.0, 10.0, 7, 0.002)
    assert cfg.n_steps == 5000 and cfg.calibration == "prototype"
    kw = damping_command_kwargs(cfg.damping)
    assert kw["mode"] == "constant_ceq" and kw["ceq_mA_per_rpm"] == 6.0 and kw["resistance_ohm"] == 0.14


def test_summarize_and_format_summary() -> None:
    import numpy as np

    from regen_suspension.commands.up import format_summary
    from regen_suspension.plant.run import RunConfig, RunRecorder, build_vehicle, summarize

    vehicle = build_vehicle(RunConfig())
    rec = RunRecorder(100, 4, 0.002, vehicle)

    class Exc:
        body_accel_mps2 = np.ones(4)
        z_hub_m = np.zeros(4)
        road_m = np.zeros(4)
        stroke_velocity_mps = np.full(4, 0.1)

    for _ in range(100):
        rec.record(Exc(), np.full(4, 100.0), np.full(4, 10.0), np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(4, bool))
    s = summarize(rec, vehicle, 0.002)
    assert s.sim_time_s == pytest.approx(0.2)
    assert s.energy_dc_J == pytest.approx([0.2, 0.4, 0.6, 0.8])
    assert s.axle_energy_dc_J["front"] == pytest.approx(0.6) and s.eta_g[3] == pytest.approx(0.4)
    d = s.to_dict()
    d["extra"]["config"] = {"road_class": "C", "speed_kmh": 50.0, "seed": 1}
    text = format_summary(d)
    for word in ("FL", "RR", "front", "rear", "vehicle", "eta_g", "faults: none"):
        assert word in text


def test_resolve_node_names() -> None:
    from regen_suspension.commands._graph import resolve_node
    from regen_suspension.errors import UserError

    assert resolve_node("fl") == "/fl/corner_controller"
    assert resolve_node("front") == "/front/axle_ecu"
    assert resolve_node("road_vehicle") == "/road_vehicle"
    assert resolve_node("/rr/corner_controller") == "/rr/corner_controller"
    with pytest.raises(UserError, match="unknown node"):
        resolve_node("nowhere")


def test_param_values_parse_like_ros2_param_set() -> None:
    from regen_suspension.commands.param import parse_value

    assert parse_value("30") == 30 and parse_value("30.0") == 30.0 and parse_value("true") is True
    assert parse_value("linear") == "linear"
    # issue 10: '2.5e3' was refused as a STRING (YAML 1.1) while '0x10' was taken as 16
    assert parse_value("2.5e3") == 2500.0 and isinstance(parse_value("2.5e3"), float)
    assert parse_value("0x10") == "0x10" and parse_value("[1, 2]") == [1, 2]
    assert parse_value("{a: 1}") == "{a: 1}"  # a string the node rejects with its reason, not a mapping


def test_launcher_lists_children_that_end_with_an_error_status_when_stopped(tmp_path: Path) -> None:
    """stop() counts a child that ends with an error status in failed_stops, one that its shutdown
    watchdog ended (its signal: a teardown that hung after the work) in watchdog_stops, and neither
    one that ends with 0, dies of the SIGINT itself, or had died before."""
    from regen_suspension.launcher import VehicleProcesses
    from regen_suspension.process import SHUTDOWN_WATCHDOG_SIGNAL

    procs = VehicleProcesses({"PATH": "/usr/bin:/bin"}, tmp_path)

    def on_sigint(status: int) -> list[str]:
        code = (
            "import os, signal, time\n"
            f"signal.signal(signal.SIGINT, lambda *a: os._exit({status}))\n"
            "print('ready', flush=True)\n"
            "time.sleep(60)\n"
        )
        return [sys.executable, "-c", code]

    failing = procs.start("failing", on_sigint(1))
    hung_code = (
        "import os, signal, time\n"
        f"signal.signal(signal.SIGINT, lambda *a: os.kill(os.getpid(), {int(SHUTDOWN_WATCHDOG_SIGNAL)}))\n"
        f"signal.signal({int(SHUTDOWN_WATCHDOG_SIGNAL)}, signal.SIG_DFL)\n"
        "print('ready', flush=True)\n"
        "time.sleep(60)\n"
    )
    hung = procs.start("hung", [sys.executable, "-c", hung_code])
    fine = procs.start("fine", on_sigint(0))
    procs.start("plain", [sys.executable, "-c", "import time; print('ready', flush=True); time.sleep(60)"])
    early = procs.start("early", [sys.executable, "-c", "raise SystemExit(3)"])
    early.popen.wait(10)
    end = time.monotonic() + 10
    while time.monotonic() < end and not all(
        "ready" in p.log_path.read_text() for p in procs.procs if p.label != "early"
    ):
        time.sleep(0.05)
    assert procs.stop(sigint_s=5.0, sigterm_s=1.0)  # none had to be killed
    assert procs.failed_stops == [("failing", 1)]
    assert procs.watchdog_stops == ["hung"]
    assert failing.popen.returncode == 1 and fine.popen.returncode == 0
    assert hung.popen.returncode == -SHUTDOWN_WATCHDOG_SIGNAL


def test_launcher_escalates_sigint_sigterm_sigkill(tmp_path: Path) -> None:
    """SIGINT, SIGTERM, then (after SIGUSR1, the stack dump: ignored here) SIGKILL."""
    from regen_suspension.launcher import VehicleProcesses

    procs = VehicleProcesses({"PATH": "/usr/bin:/bin"}, tmp_path)
    polite = procs.start("polite", [sys.executable, "-c", "import time; time.sleep(60)"])
    stubborn = procs.start(
        "stubborn",
        [
            sys.executable,
            "-c",
            "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "signal.signal(signal.SIGTERM, signal.SIG_IGN); signal.signal(signal.SIGUSR1, signal.SIG_IGN); "
            "print('ready', flush=True); time.sleep(60)",
        ],
    )
    end = time.monotonic() + 10
    while "ready" not in stubborn.log_path.read_text() and time.monotonic() < end:
        time.sleep(0.05)
    t0 = time.monotonic()
    clean = procs.stop(sigint_s=1.0, sigterm_s=0.5)
    assert not clean and procs.killed == ["stubborn"]
    assert polite.popen.returncode == -signal.SIGINT or polite.popen.returncode != 0
    assert stubborn.popen.returncode == -signal.SIGKILL
    assert time.monotonic() - t0 < 10
    assert len(procs.dead()) == 2
