"""The kernel-backed fast corner equals the scalar fast corner, coupled step by coupled step.

Each case closes the front quarter car on an ISO road through a scalar :class:`Corner`
stepped by its :class:`CouplingCorrector` (trial step, then the correction with the
realised mean velocity) and feeds the same excitation to a :class:`KernelCorner` built
from an identically configured corner, through its own corrector. Every
:class:`CornerOutput` field of every trial step, every correction and every reply is
compared: tolerance 1e-12 of the largest magnitude the field reaches over the run (the
energy balance residual against the mechanical energy), ints, bools and strings exactly,
except the cavitation flag while the cavity is a rounding residue (< 1e-18 m³; as in
test_batch_corner.py). Between steps the control plane acts on both corners in the same
way (damping changes, commands and their refusals, injected faults, power stages); what
it returns and the state machines' fault values must be the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pytest

from regen_suspension.control.state_machine import ControlState, FaultKind
from regen_suspension.faults import FaultCode
from regen_suspension.physics.road import VehicleRoad
from regen_suspension.physics.vehicle import VehicleStepper, load_quarter_car
from regen_suspension.plant.corner import Corner, CornerOutput, CouplingCorrector, corner_output_fields
from regen_suspension.plant.corner_unit import CornerUnit
from regen_suspension.plant.kernel_corner import KernelCorner
from test.unit.plant.batch_helpers import CAV_BIT, DT, EXACT_FIELDS, LAWS, make_corner

_FIELDS = corner_output_fields()
_EXACT = EXACT_FIELDS | {"damping_mode"}
_CAV_BIT = CAV_BIT
_REPLY = ("force", "slope", "power_damper", "power_dc")

#: an action between steps, applied to the scalar and to the kernel corner alike; its result is compared
Action = Callable[[Any], Any]


def compare_outputs(ref: Sequence[CornerOutput], got: Sequence[CornerOutput], what: str = "") -> None:
    """Every field of two runs of outputs (see the module docstring for the tolerances)."""
    assert len(ref) == len(got) and ref, what
    s = {f: [getattr(o, f) for o in ref] for f in _FIELDS}
    g = {f: [getattr(o, f) for o in got] for f in _FIELDS}
    residue = (np.array(s["cavity_volume"]) < 1e-18) & (np.array(g["cavity_volume"]) < 1e-18)
    for f in _FIELDS:
        if f in _EXACT:
            assert g[f] == s[f], f"{what}{f}"
            assert [type(v) for v in g[f]] == [type(v) for v in s[f]], f"{what}{f}: types"
            continue
        x, y = np.array(s[f], dtype=np.float64), np.array(g[f], dtype=np.float64)
        if f == "cavitation":
            np.testing.assert_array_equal(y[~residue], x[~residue], err_msg=f"{what}{f}")
            continue
        if f == "fault_flags":
            xi, yi = x.astype(np.int64), y.astype(np.int64)
            np.testing.assert_array_equal(yi & ~_CAV_BIT, xi & ~_CAV_BIT, err_msg=f"{what}{f}")
            np.testing.assert_array_equal((yi & _CAV_BIT)[~residue], (xi & _CAV_BIT)[~residue], err_msg=f"{what}{f}")
            continue
        _close(x, y, np.array(s["energy_mechanical"]) if f == "energy_residual" else x, f"{what}{f}")


def _close(x: Any, y: Any, scale_of: Any, name: str) -> None:
    x, y, scale_of = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64), np.asarray(scale_of)
    np.testing.assert_array_equal(np.isnan(y), np.isnan(x), err_msg=name)
    ok = ~np.isnan(x)
    scale = float(np.max(np.abs(scale_of[ok]))) if ok.any() else 0.0
    err = float(np.max(np.abs(x[ok] - y[ok]))) if ok.any() else 0.0
    assert err <= 1e-12 * scale, f"{name}: max |Δ| {err:.3e} > 1e-12 × {scale:.3e}"


class _Run:
    """What a coupled run produced on one corner: trial outputs, corrections, replies, action results."""

    def __init__(self) -> None:
        self.trial: list[CornerOutput] = []
        self.fixed: list[CornerOutput] = []
        self.reply: list[tuple[float, ...]] = []
        self.results: list[Any] = []


def coupled_run(
    ref: Corner,
    kc: KernelCorner,
    n_steps: int,
    *,
    road_class: str = "D",
    speed_kmh: float = 60.0,
    seed: int = 3,
    semi_active: bool = True,
    actions: Mapping[int, Sequence[Action]] | None = None,
) -> tuple[_Run, _Run]:
    """The quarter car on an ISO road closed through ``ref``'s corrector; ``kc`` gets the same excitation.

    ``actions[k]``: called with each corner before step ``k`` (after the correction of step k − 1);
    a raised ``ValueError``/``RuntimeError`` is recorded as its (type, message).
    """
    car = load_quarter_car("front")
    road = VehicleRoad.iso(road_class, speed_kmh / 3.6, n_steps * DT + 1.0, seed, dt_s=DT)
    h = road.heights(n_steps)[:, 0:1]
    st = VehicleStepper(car, h[0], DT)
    runs = (_Run(), _Run())
    couplers = (CouplingCorrector(ref), CouplingCorrector(kc))
    corners: tuple[Any, Any] = (ref, kc)
    for k in range(n_steps):
        e = st.excitation()
        x = float(e.stroke_m[0])
        for run, cc in zip(runs, couplers, strict=True):
            fixed = cc.close(x)
            if fixed is not None:
                run.fixed.append(fixed)
        for act in (actions or {}).get(k, ()):
            for run, c in zip(runs, corners, strict=True):
                try:
                    run.results.append(act(c))
                except (ValueError, RuntimeError) as exc:
                    run.results.append((type(exc).__name__, str(exc)))
        zs = float(e.v_body_mps[0]) if semi_active else None
        zu = float(e.v_hub_mps[0]) if semi_active else None
        a = float(e.body_accel_mps2[0] - e.hub_accel_mps2[0])
        replies = [cc.step(x, float(e.stroke_velocity_mps[0]), DT, zs, zu, a) for cc in couplers]
        for run, r in zip(runs, replies, strict=True):
            run.trial.append(r.output)
            run.reply.append((r.force, r.slope, r.power_damper, r.power_dc))
        st.step(np.array([replies[0].force]), np.array([replies[0].slope]), h[k + 1])
    return runs


def check_runs(a: _Run, b: _Run) -> None:
    compare_outputs(a.trial, b.trial, "trial: ")
    compare_outputs(a.fixed, b.fixed, "corrected: ")
    ra, rb = np.array(a.reply), np.array(b.reply)
    for i, name in enumerate(_REPLY):
        _close(ra[:, i], rb[:, i], ra[:, i], f"reply {name}")
    assert b.results == a.results


def _pair(*args: Any, **kw: Any) -> tuple[Corner, KernelCorner]:
    return make_corner(*args, **kw), KernelCorner(make_corner(*args, **kw))


@pytest.mark.parametrize("case", range(len(LAWS)), ids=[f"{m}-{s or 'inverter'}" for m, _, s in LAWS])
def test_coupled_road_run_equals_the_scalar_corner(case: int) -> None:
    # every damping law (skyhook/groundhook with the body/hub velocities), the shunt and diode-bridge stages;
    # 1500 steps of 2 ms: 30 thermal updates
    mode, values, stage = LAWS[case]
    cal = ("prototype", "design")[case % 2]
    ref, kc = _pair(cal, mode, values, stage)
    a, b = coupled_run(ref, kc, 1500)
    check_runs(a, b)
    assert max(o.pump_speed for o in a.trial) > 50.0
    if mode != "open_circuit":
        assert max(abs(o.current_q) for o in a.trial) > 0.1
    # the thermal network stepped (the temperatures moved) and the kernel corner's step count is the scalar's
    assert a.trial[-1].temperature_winding > a.trial[0].temperature_winding
    assert kc.k == ref.k == 1500
    if mode == "short_circuit":  # warm enough for the winding resistance to be re-evaluated (R(T) steps)
        assert ref._r_temp_C > a.trial[0].temperature_winding + 2 * ref._r_step_K
        assert kc.sync()._r_temp_C == ref._r_temp_C


def test_the_control_plane_acts_as_on_the_scalar_corner() -> None:
    # a live damping change, enable / idle / reset and their refusals, an injected fault with a value
    # (FAULT, refused reset while present, accepted after), a corner fault, the power stages, invalid requests,
    # the energies zeroed and the corner reset (the kernel's parameters reloaded)
    oc = int(FaultCode.OVERCURRENT)
    actions: dict[int, list[Action]] = {
        100: [lambda c: c.set_damping("skyhook", skyhook_gain_Nspm=2500.0, coefficient_Nspm=300.0)],
        200: [lambda c: c.command("enable"), lambda c: c.command("reset"), lambda c: c.command("idle")],
        260: [lambda c: c.command("idle"), lambda c: c.command("enable")],
        300: [
            lambda c: c.inject_fault("OVERCURRENT", 0.04, 77.0),
            lambda c: (c.state_machine.fault_value(oc), c.state_machine.threshold(oc)),
        ],
        305: [lambda c: (int(c.state), c.command("enable"), c.command("reset"), c.command("idle"))],
        340: [lambda c: c.command("reset"), lambda c: c.command("enable")],
        400: [lambda c: c.inject_fault("EXCITATION_TIMEOUT", 0.05)],
        450: [lambda c: c.set_damping("linear", coefficient_Nspm=1800.0)],
        500: [lambda c: c.set_power_stage("diode_bridge", 0.5)],
        600: [lambda c: c.set_power_stage("inverter")],
        650: [
            lambda c: c.set_damping("no_such_law"),
            lambda c: c.set_power_stage("shunt"),
            lambda c: c.inject_fault("OVERCURRENT", -1.0),
            lambda c: c.command("start"),
            lambda c: c.correct(0.0),
        ],
        700: [lambda c: c.inject_fault("OVERCURRENT", 0.0)],  # one step only
        720: [lambda c: c.command("reset"), lambda c: c.command("enable"), lambda c: c.state_machine.fault_value(oc)],
        780: [lambda c: c.reset_energies()],
        850: [lambda c: c.reset(), lambda c: c.command("enable")],
    }
    ref, kc = _pair("prototype", "constant_ceq", {"ceq_mA_per_rpm": 6.0}, None)
    a, b = coupled_run(ref, kc, 900, actions=actions)
    check_runs(a, b)
    states = [o.control_state for o in a.trial]
    assert states[301] == 3 and states[-1] == 2 and states[550] == 2
    assert {o.damping_mode for o in a.trial} == {"constant_ceq", "skyhook", "linear", "diode_bridge"}
    assert any(o.fault_flags & (1 << FaultCode.EXCITATION_TIMEOUT) for o in a.trial)
    assert ("ValueError", "command: must be enable, idle or reset, got 'start'") in a.results
    sm: Any = ref.state_machine
    assert (77.0, sm.overcurrent_A) in a.results  # the injected value, the scalar's threshold
    assert a.trial[800].energy_dc < a.trial[779].energy_dc and a.trial[850].step == 1


def test_a_missing_velocity_is_refused_as_on_the_scalar_corner() -> None:
    values = {"skyhook_gain_Nspm": 2500.0, "coefficient_Nspm": 300.0}
    ref, kc = _pair("design", "skyhook", values, None)
    for c in (ref, kc):
        with pytest.raises(ValueError, match="needs LawInputs") as info:
            c.step(0.01, 0.2, DT)
        assert str(info.value) == "aux: damping law 'skyhook' needs LawInputs(body_velocity_mps, hub_velocity_mps)"
        with pytest.raises(ValueError, match="dt_s"):
            c.step(0.01, 0.2, 0.0, 0.1, 0.0)
        with pytest.raises(ValueError, match="finite"):
            c.step(math.nan, 0.2, DT, 0.1, 0.0)
        c.command("idle")  # bridge off: the velocities are not needed
    compare_outputs([ref.step(0.01, 0.2, DT)], [kc.step(0.01, 0.2, DT)])


def _with_limits(**limits: float) -> Callable[[], Corner]:
    """A corner whose state machine trips at the given limits (the corner reads them at construction)."""

    def make() -> Corner:
        c = Corner.from_config("prototype", "fast")
        for name, value in limits.items():
            setattr(c.state_machine, name, value)
        c._precompute()
        c.set_damping("constant_ceq", ceq_mA_per_rpm=20.0)
        c.command("enable")
        return c

    return make


@pytest.mark.parametrize(
    ("kind", "limits"),
    [
        (FaultKind.OVERCURRENT, {"overcurrent_A": 12.0}),
        (FaultKind.OVERTEMPERATURE, {"winding_limit_C": 25.02}),
        (FaultKind.DC_OVERVOLTAGE, {"dc_overvoltage_V": 40.0}),
    ],
)
def test_a_measured_fault_trips_with_the_scalar_corners_value(kind: FaultKind, limits: dict[str, float]) -> None:
    make = _with_limits(**limits)
    ref, kc = make(), KernelCorner(make())
    detail: list[Action] = [lambda c: (c.state_machine.fault_value(kind), c.state_machine.threshold(kind))]
    actions = {k: [*detail, lambda c: c.command("reset"), lambda c: c.command("enable")] for k in range(50, 1000, 50)}
    a, b = coupled_run(ref, kc, 1000, actions=actions)
    check_runs(a, b)
    tripped = [o.control_state == 3 and bool(o.fault_flags & (1 << kind)) for o in a.trial]
    assert any(tripped)
    values = [r for r in a.results if isinstance(r, tuple) and len(r) == 2 and isinstance(r[0], float)]
    assert any(math.isfinite(v) for v, _ in values)  # a value was recorded, the same on both
    sm: Any = ref.state_machine
    assert values[-1][1] == sm.threshold(kind)


def test_write_back_and_reload_are_lossless() -> None:
    # write the lane back and reload it every 7 steps (a refused command: nothing changes): the run is the
    # scalar corner's; then the synced scalar corner itself continues exactly as the reference does
    values = {"groundhook_gain_Nspm": 2500.0, "coefficient_Nspm": 300.0}
    ref, kc = _pair("design", "groundhook", values, None)
    actions: dict[int, list[Action]] = {k: [lambda c: c.command("enable")] for k in range(3, 1200, 7)}
    actions[600] = [lambda c: c.inject_fault("OVERCURRENT", 0.03, 55.0)]
    actions[700] = [lambda c: c.command("reset"), lambda c: c.command("enable")]
    a, b = coupled_run(ref, kc, 1200, actions=actions)
    check_runs(a, b)
    assert a.trial[-1].control_state == 2
    # the state the scalar corner holds after the write-back
    s = kc.sync()
    for name in ("omega", "v_gas", "v_cav", "e_mech", "e_dc", "e_loss", "e_load", "e_hyd", "stroke_integral"):
        _close([getattr(ref, name)], [getattr(s, name)], [getattr(ref, name)], name)
    sm_s: Any = s.state_machine
    sm_r: Any = ref.state_machine
    assert s.k == ref.k and sm_s.state is sm_r.state is ControlState.EXECUTING
    _close(ref.thermal._rise, s.thermal._rise, ref.thermal._rise, "thermal rise")  # type: ignore[union-attr]
    assert (s.drive.hall._k, s.drive.hall._count) == (ref.drive.hall._k, ref.drive.hall._count)
    _close([abs(ref.drive._i)], [abs(s.drive._i)], [abs(ref.drive._i)], "drive current")
    # hand the scalar corner back to scalar stepping (each with a new corrector): it continues as the reference
    runs = (_Run(), _Run())
    couplers = (CouplingCorrector(ref), CouplingCorrector(s))
    w1, w2 = 2 * math.pi * 1.3, 2 * math.pi * 4.1
    for k in range(400):
        t = k * DT
        x = 0.015 * math.sin(w1 * t) + 0.006 * math.sin(w2 * t)
        v = 0.015 * w1 * math.cos(w1 * t) + 0.006 * w2 * math.cos(w2 * t)
        acc = -0.015 * w1 * w1 * math.sin(w1 * t) - 0.006 * w2 * w2 * math.sin(w2 * t)
        for run, cc in zip(runs, couplers, strict=True):
            fixed = cc.close(x)
            if fixed is not None:
                run.fixed.append(fixed)
            run.trial.append(cc.step(x, v, DT, 0.3 * v, -0.2 * v, acc).output)
    compare_outputs(runs[0].trial, runs[1].trial, "handed back, trial: ")
    compare_outputs(runs[0].fixed, runs[1].fixed, "handed back, corrected: ")


def test_the_diode_bridge_path_runs_and_matches(monkeypatch: pytest.MonkeyPatch) -> None:
    # bridge off at speed: the body diodes / road-test rectifier conduct, a PWM-period loop on the scalar drive
    calls = {"n": 0}
    ref, kc = _pair("prototype", "constant_ceq", {"ceq_mA_per_rpm": 6.0}, "diode_bridge")
    diode = kc._bc._diode

    def counted(lanes: Any, h: float) -> None:
        calls["n"] += 1
        diode(lanes, h)

    monkeypatch.setattr(kc._bc, "_diode", counted)
    a, b = coupled_run(ref, kc, 800, road_class="E", speed_kmh=80.0)
    check_runs(a, b)
    assert calls["n"] > 50
    assert max(o.power_load for o in a.trial) > 1.0


def test_corner_unit_steps_the_kernel_corner_for_the_fast_fidelity() -> None:
    fast = CornerUnit.from_settings(fidelity="fast", name="fl")
    assert isinstance(fast.corner, KernelCorner)
    assert fast.corner.state is ControlState.EXECUTING
    detailed = CornerUnit.from_settings(fidelity="detailed", name="fl")
    assert type(detailed.corner) is Corner
    # the unit's fault detail comes from the scalar state machine, synced
    fast.step(0, DT, 0.01, 0.2, 0.0, 0.0)
    fast.corner.inject_fault(int(FaultCode.OVERCURRENT), 0.01, 66.0)
    fast.step(1, DT, 0.0104, 0.2, 0.0, 0.0)
    sm: Any = fast.corner.scalar.state_machine
    assert fast.fault_detail(int(FaultCode.OVERCURRENT)) == (66.0, sm.overcurrent_A)
    assert fast.out is not None and fast.out.control_state == 3
