"""Corner state machine of thesis Table 5.1: every transition, every illegal one, fault injection."""

from __future__ import annotations

import pytest

from regen_suspension.control.state_machine import (
    ControlState,
    CornerStateMachine,
    FaultKind,
    Transition,
)
from regen_suspension.physics.machine import load_machine_params

READY, EXECUTING, FAULT = ControlState.READY, ControlState.EXECUTING, ControlState.FAULT


def make() -> CornerStateMachine:
    return CornerStateMachine(load_machine_params("prototype"))


def to_fault(sm: CornerStateMachine) -> None:
    r = sm.update(0.001, current_A=sm.overcurrent_A + 1.0)
    assert r is not None and r.transition == "c"


def test_values_match_the_ros_interfaces() -> None:
    assert (int(READY), int(EXECUTING), int(FAULT)) == (1, 2, 3)
    assert (int(Transition.ENABLE), int(Transition.FORCE_IDLE), int(Transition.FAULT_RESET)) == (1, 2, 3)
    assert int(FaultKind.OVERCURRENT) == 0 and int(FaultKind.OVERTEMPERATURE) == 1
    assert int(FaultKind.DC_OVERVOLTAGE) == 2 and int(FaultKind.SENSOR_FAULT) == 5


def test_thresholds_from_params() -> None:
    p = load_machine_params("prototype")
    sm = CornerStateMachine(p)
    assert (sm.overcurrent_A, sm.winding_limit_C, sm.magnet_limit_C) == (p.overcurrent_A, 180.0, 150.0)
    assert CornerStateMachine.from_params(p).dc_overvoltage_V == p.dc_overvoltage_V
    assert CornerStateMachine(p, overcurrent_A=70.0).overcurrent_A == 70.0
    with pytest.raises(ValueError, match="overcurrent_A"):
        CornerStateMachine(overcurrent_A=-1.0)


def test_legal_transitions_a_b_c_d() -> None:
    sm = make()
    assert sm.state is READY and not sm.bridge_on
    r = sm.enable()
    assert r and r.transition == "a" and sm.state is EXECUTING and sm.bridge_on
    r = sm.force_idle()
    assert r and r.transition == "b" and sm.state is READY
    # c from READY
    to_fault(sm)
    assert sm.state is FAULT and not sm.bridge_on
    sm.update(0.001)  # condition gone
    r = sm.fault_reset()
    assert r and r.transition == "d" and sm.state is READY
    # c from EXECUTING, by overtemperature (winding and magnet separately)
    for kw in ({"winding_C": 181.0}, {"magnet_C": 151.0}):
        sm.enable()
        r = sm.update(0.001, **kw)
        assert r is not None and r.transition == "c" and FaultKind.OVERTEMPERATURE in sm.active_faults
        assert sm.state is FAULT
        sm.update(0.001)
        assert sm.fault_reset().accepted
    assert [h.transition for h in sm.history] == ["a", "b", "c", "d", "a", "c", "d", "a", "c", "d"]


def test_illegal_transitions_are_rejected_with_a_reason() -> None:
    sm = make()
    # from READY
    for call, why in ((sm.force_idle, "already READY"), (sm.fault_reset, "not in FAULT")):
        r = call()
        assert not r and r.state is READY and why in r.message
    sm.enable()
    # from EXECUTING
    for call, why in ((sm.enable, "already EXECUTING"), (sm.fault_reset, "not in FAULT")):
        r = call()
        assert not r and r.state is EXECUTING and why in r.message
    # from FAULT
    to_fault(sm)
    for call, why in ((sm.enable, "FAULT_RESET first"), (sm.force_idle, "FAULT_RESET first")):
        r = call()
        assert not r and r.state is FAULT and why in r.message
    # d needs the fault to be gone (overcurrent still present)
    sm.update(0.001, current_A=100.0)
    r = sm.fault_reset()
    assert not r and "fault still present (OVERCURRENT)" in r.message and sm.state is FAULT
    # a no-op update while in FAULT does not fire c again
    assert sm.update(0.001, current_A=100.0) is None
    # unknown command
    r = sm.command(9)
    assert not r and "unknown command" in r.message


def test_command_codes_and_names() -> None:
    sm = make()
    assert sm.command(1).transition == "a"
    assert sm.command("force_idle").transition == "b"
    assert sm.command("ENABLE").accepted
    assert not sm.command("bogus").accepted


@pytest.mark.parametrize("kind", list(FaultKind))
def test_fault_injection_paths(kind: FaultKind) -> None:
    sm = make()
    sm.enable()
    msg = sm.inject_fault(kind, duration_s=0.01)
    assert kind.name in msg
    assert kind in sm.active_faults and sm.fault_flags == 1 << int(kind)
    r = sm.update(0.004)
    assert r is not None and r.transition == "c" and sm.state is FAULT
    assert sm.fault_value(kind) > 0.0
    # still present: reset rejected
    assert not sm.fault_reset().accepted
    sm.update(0.004)
    sm.update(0.004)  # 12 ms > 10 ms: expired
    assert kind not in sm.active_faults
    assert sm.fault_reset().accepted and sm.state is READY


def test_one_step_injection_and_measured_faults() -> None:
    sm = make()
    sm.inject_fault(FaultKind.OVERCURRENT)  # duration 0: the next update only
    assert sm.update(0.002) is not None and sm.state is FAULT
    assert sm.active_faults == frozenset()
    assert sm.fault_reset().accepted
    # measured DC overvoltage and sensor fault
    assert sm.update(0.002, dc_bus_V=65.0) is not None
    assert sm.fault_value(FaultKind.DC_OVERVOLTAGE) == 65.0
    sm.update(0.002)
    sm.fault_reset()
    assert sm.update(0.002, sensor_ok=False) is not None and FaultKind.SENSOR_FAULT in sm.active_faults
    # enable refused while a fault is present even in READY (after reset attempt fails)
    sm2 = make()
    sm2.inject_fault(FaultKind.SENSOR_FAULT, duration_s=1.0)
    assert not sm2.enable().accepted
    with pytest.raises(ValueError, match="kind: cannot inject fault code 42"):
        sm2.inject_fault(42)
    with pytest.raises(ValueError, match="duration_s"):
        sm2.inject_fault(FaultKind.OVERCURRENT, duration_s=-1.0)
    sm2.clear_injected()
    assert sm2.enable().accepted
