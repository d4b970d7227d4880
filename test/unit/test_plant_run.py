"""The plant layer's run loop and its CLI: ``up --batch``, ``--law``, ``--inject``, ``simulate --damper corner:``."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from regen_suspension.plant.corner_unit import (
    CornerUnit,
    ScheduledFault,
    VelocityObserver,
    parse_fault_schedule,
    parse_law,
    route_dc_power,
)
from regen_suspension.plant.run import RunConfig, run_batch, run_config_from_params
from test.conftest import REPO

CLI = [sys.executable, "-m", "regen_suspension.cli"]


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300, cwd=str(cwd or REPO))


# -- pure pieces -------------------------------------------------------------------------------
def test_parse_law_gives_the_parameter_of_each_law() -> None:
    assert parse_law("constant_ceq:5") == {"damping.mode": "constant_ceq", "damping.ceq": 5.0}
    assert parse_law("skyhook:2000") == {"damping.mode": "skyhook", "damping.skyhook_gain": 2000.0}
    assert parse_law("shunt:0.14") == {"damping.mode": "shunt", "damping.shunt_resistance": 0.14}
    assert parse_law("short_circuit") == {"damping.mode": "short_circuit"}
    for bad, why in (
        ("foo", "unknown damping law"),
        ("skyhook:abc", "must be a number"),
        ("open_circuit:3", "takes no value"),
        ("constant_ceq:-1", "ceq"),
        ("linear:nan", "finite"),
    ):
        with pytest.raises(ValueError, match=why):
            parse_law(bad)


def test_fault_schedule_parses_and_names_the_bad_entry() -> None:
    (f,) = parse_fault_schedule("rr:overcurrent@2.0+0.5")
    assert f == ScheduledFault("rr", 0, 2.0, 0.5) and f.text() == "rr:overcurrent@2+0.5"
    assert f.first_step(0.002) == 1000
    assert parse_fault_schedule("fl:sensor_fault@1")[0].duration_s == 0.5
    for bad in ("rr:overcurrent", "xx:overcurrent@1", "rr:node_lost@1", "rr:overcurrent@-1", "rr:overcurrent@a+b"):
        with pytest.raises(ValueError, match="fault schedule"):
            parse_fault_schedule(bad)


def test_route_dc_power_sends_only_generated_power_to_the_load() -> None:
    assert route_dc_power(12.0, True) == (0.0, 12.0)
    assert route_dc_power(-3.0, True) == (-3.0, 0.0)  # what the inverter draws still comes from the bus
    assert route_dc_power(12.0, False) == (12.0, 0.0)


def test_velocity_observer_integrates_a_constant_acceleration() -> None:
    obs = VelocityObserver()
    dt = 0.002
    for _ in range(500):  # 1 s of 1 m/s² body acceleration
        vb, vh = obs.update(1.0, 0.0, dt)
    # v_n = (v_{n-1} + a·dt)·λ, λ = exp(-dt/τ), τ = 2 s, over the 499 intervals after the first sample
    lam = math.exp(-dt / 2.0)
    assert vb == pytest.approx(dt * lam * (1.0 - lam**499) / (1.0 - lam), rel=1e-12)
    assert vb == pytest.approx(2.0 * (1.0 - math.exp(-0.998 / 2.0)), rel=2e-3)  # → τ·a·(1 - e^{-t/τ})
    assert vh == 0.0


def test_a_scheduled_fault_trips_the_corner_at_its_step() -> None:
    unit = CornerUnit.from_settings(schedule=parse_fault_schedule("fl:overcurrent@0.01+0.02"), name="fl")
    states = [unit.step(k, 0.002, 0.0, 0.1, 0.0, 0.0).control_state for k in range(20)]
    assert states[:5] == [2] * 5 and states[5] == 3  # EXECUTING until step 5 (t = 0.01 s), then FAULT
    other = CornerUnit.from_settings(schedule=parse_fault_schedule("fl:overcurrent@0.01+0.02"), name="rr")
    assert all(other.step(k, 0.002, 0.0, 0.1, 0.0, 0.0).control_state == 2 for k in range(20))


def test_run_config_rejects_bad_values_naming_them() -> None:
    with pytest.raises(ValueError, match="failsafe_calibration"):
        RunConfig(failsafe_calibration="bogus")
    with pytest.raises(ValueError, match="speed_kmh"):
        RunConfig(speed_kmh=float("nan"))
    with pytest.raises(ValueError, match="fr: damping"):
        RunConfig(corner_damping={"fr": {"damping.mode": "linear", "damping.coefficient": -5.0}})


# -- the batch run -----------------------------------------------------------------------------
def test_batch_run_handles_every_law_including_the_semi_active_ones() -> None:
    """Issue 9: run_batch with skyhook raised 'needs LawInputs' (the observer lived in the node)."""
    for law in ("skyhook:2000", "groundhook:2000", "shunt:0.14", "open_circuit"):
        cfg = run_config_from_params("nodes", {"duration": 0.2}, parse_law(law))
        s = run_batch(cfg)
        assert s.steps == 100 and np.isfinite(s.physics_vector()).all(), law


def test_full_battery_routes_the_dc_power_to_the_load() -> None:
    cfg = run_config_from_params("nodes", {"duration": 1.0, "battery.initial_soc": 0.995})
    s = run_batch(cfg)
    assert sum(s.energy_load_J) > 0.1
    assert s.battery_soc <= 0.995 + 1e-12  # took no charge
    assert s.faults.get("BATTERY_FULL") == 2  # one per axle ECU


# -- the CLI -----------------------------------------------------------------------------------
def test_up_batch_with_a_law_and_an_injected_fault(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    p = _cli(
        "up", "--batch", "--duration", "1", "--law", "skyhook:2000", "--inject", "rr:overcurrent@0.5+0.1",
        "--quiet", "--json", str(out),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads(out.read_text())
    assert s["extra"]["batch"] and s["extra"]["complete"] and s["faults"] == {"OVERCURRENT": 1}
    assert "FL" in p.stdout and "faults: OVERCURRENT x1" in p.stdout


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (("up", "--batch", "--law", "skyhook:abc"), "--law"),
        (("up", "--law", "bogus"), "--law"),
        (("up", "--batch", "--inject", "zz:overcurrent@1"), "--inject"),
        (("up", "--batch", "--bag"), "--bag"),
        (("up", "--batch", "--calibration", "bogus"), "--calibration"),
        (("up", "--batch", "--json", "/proc/nope/s.json"), "--json"),
        (("simulate", "--damper", "corner:bogus"), "--damper"),
        (("simulate", "--damper", "linear:1500", "--law", "skyhook:2000"), "--law"),
        (("simulate", "--damper", "corner:prototype", "--law", "linear:x"), "--law"),
    ],
)
def test_bad_input_is_one_line_naming_the_option(args: tuple[str, ...], names: str, tmp_path: Path) -> None:
    p = _cli(*args, cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip() and not ln.startswith("regen-suspension up --")]
    assert len(lines) == 1 and names in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not list(tmp_path.iterdir())  # nothing written


def test_simulate_drives_the_eha_corner(tmp_path: Path) -> None:
    p = _cli(
        "simulate", "--damper", "corner:prototype", "--law", "constant_ceq:5", "--duration", "3", "--quiet",
        "--out", str(tmp_path / "run.csv"), "--json", str(tmp_path / "run.json"),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "run.json").read_text())
    assert s["law"] == "constant_ceq:5" and s["fidelity"] == "fast"
    assert 0.0 < s["harvested_power_mean_W"] < s["damper_power_corner_W"]
    assert 0.0 < s["eta_g"] < 1.0
    # the loss-attribution band (switching loss ∝ current vs ∝ speed, both fitted to Table 6.2)
    lo, hi = s["harvested_power_band_W"]
    assert lo <= s["harvested_power_mean_W"] <= hi and hi > lo
    assert s["eta_g_band"][0] <= s["eta_g"] <= s["eta_g_band"][1]
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "z_road_m", "z_body_m"] and "damper_force_N" in header


def test_block_recorder_and_road_equal_the_whole_run_arrays() -> None:
    """Bounded memory (issue 10): summaries folded block by block equal the one-shot metrics."""
    from regen_suspension.physics import metrics
    from regen_suspension.plant.run import RoadBlocks, VehiclePlant, build_road, build_units, run_plant

    cfg = run_config_from_params("nodes", {"duration": 20.0})  # 10,000 steps: more than one block of each kind
    plant = VehiclePlant(cfg, eager_failsafe=False)
    whole = build_road(cfg, plant.vehicle)
    assert isinstance(plant.road, RoadBlocks)
    for k in (0, 1, 8191, 8192, 8193, 9999, 10000):
        assert np.array_equal(plant.road[k], whole[k]), k
    a_body, z_hub, z_road = [], [], []

    def keep(exc: object, out: object) -> None:
        a_body.append(exc.body_accel_mps2.copy())  # type: ignore[attr-defined]
        z_hub.append(exc.z_hub_m.copy())  # type: ignore[attr-defined]
        z_road.append(exc.road_m.copy())  # type: ignore[attr-defined]

    s = run_plant(plant, build_units(cfg), on_step=keep)
    v = plant.vehicle
    aw = metrics.weighted_rms(np.array(a_body), 1.0 / cfg.dt_s, axis=0)
    eta = metrics.road_holding(
        np.array(z_hub), np.array(z_road), v.k_u, v.corner_sprung_mass_kg, v.corner_unsprung_mass_kg
    )
    np.testing.assert_allclose(s.comfort_rms_mps2, aw, rtol=1e-12)
    np.testing.assert_allclose(s.road_holding_rms, metrics.road_holding_rms(eta, axis=0), rtol=1e-12)


def test_simulate_takes_the_speed_from_the_road_file(tmp_path: Path) -> None:
    """Issue 11: a road made at 80 km/h used to run at the default 35 km/h without a word."""
    road = tmp_path / "road.csv"
    p = _cli("road", "--class", "C", "--speed", "80", "--duration", "6", "--seed", "2", "--out", str(road))
    assert p.returncode == 0, p.stderr
    p = _cli("simulate", "--road-file", str(road), "--duration", "3", "--quiet", "--out", str(tmp_path / "r.csv"),
             "--json", str(tmp_path / "r.json"))  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "r.json").read_text())["speed_kmh"] == pytest.approx(80.0, rel=1e-3)
    p = _cli("simulate", "--road-file", str(road), "--speed", "35", "--out", str(tmp_path / "s.csv"))
    assert p.returncode == 2 and "--speed" in p.stderr and "80" in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert not (tmp_path / "s.csv").exists()


def test_applied_force_is_the_replies_linearisation_at_the_realised_step_mean_velocity() -> None:
    """``VehiclePlant.applied_force_N`` (what /vehicle/state reports as damper force): F_k + s·(v̄ − v_k)
    with v̄ from the strokes the vehicle reached, close to the corners' step-mean force and far from
    the reply's intercept F_k while the stroke accelerates."""
    from regen_suspension.plant.lockstep import LockstepCoordinator
    from regen_suspension.plant.run import VehiclePlant, build_units

    cfg = RunConfig(duration_s=0.6)
    plant = VehiclePlant(cfg, eager_failsafe=False)
    units = build_units(cfg)
    coord = LockstepCoordinator(len(units), 10.0)
    assert not plant.applied_force_N.any()  # nothing applied before the first step
    rows = []
    while not plant.done:
        e = plant.excitation()
        coord.begin(e.step, 0.0)
        for i, u in enumerate(units):
            coord.offer(
                i,
                u.step(
                    e.step, e.dt_s, e.stroke_m[i], e.stroke_velocity_mps[i], e.hub_accel_mps2[i], e.body_accel_mps2[i]
                ),
            )
        out = plant.close_step(coord)
        x0, v0 = np.array(e.stroke_m), np.array(e.stroke_velocity_mps)
        plant.advance(out)
        x1 = plant.vehicle.corner_kinematics(plant.state, plant.road[plant.k]).stroke_m
        applied = plant.applied_force_N
        np.testing.assert_allclose(applied, out.force + out.slope * ((x1 - x0) / plant.dt - v0), rtol=1e-12, atol=1e-9)
        rows.append((applied, out.force, [u.out.force_mean if u.out is not None else np.nan for u in units]))
    applied, intercept, mean = (np.array([r[j] for r in rows[50:]]) for j in range(3))
    # (the trial means are at the predicted v̄, 1-2 % off the realised one: 16 N against 51 N here)
    assert np.median(np.abs(applied - mean)) < 0.5 * np.median(np.abs(applied - intercept))


def test_force_slope_stays_positive_through_valve_and_rotor_transitions() -> None:
    """The fast rotor's dΩ/dq uses the final Ω_m's node slope in numerator and denominator: at a
    check-valve/rotor transition the stale slope once gave s = -1e7 N·s/m and a -290 kN reply
    (default full car, ISO C 50 km/h, FL at 1.628 s)."""
    from regen_suspension.plant.run import VehiclePlant, build_units, run_plant

    cfg = RunConfig(duration_s=1.7)
    plant, units = VehiclePlant(cfg, eager_failsafe=False), build_units(cfg)
    slopes, forces = [], []

    def on_step(_exc: object, out: object) -> None:
        slopes.append(np.asarray(out.slope).copy())  # type: ignore[attr-defined]
        forces.append(np.asarray(out.force).copy())  # type: ignore[attr-defined]

    run_plant(plant, units, on_step=on_step)
    assert np.min(slopes) > 0.0, np.min(slopes)
    assert np.max(np.abs(forces)) < 10_000.0, np.max(np.abs(forces))
