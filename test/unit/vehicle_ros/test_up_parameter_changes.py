"""``up``'s monitor books the parameter changes of the vehicle's nodes during the run (a real rclpy node)."""

from __future__ import annotations

import json

from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue

from regen_suspension.commands.up import _Monitor, format_summary


def _event(node: str, sec: int, *params: tuple[str, ParameterValue]) -> ParameterEvent:
    ev = ParameterEvent(node=node)
    ev.stamp.sec = sec
    for name, value in params:
        ev.changed_parameters.append(Parameter(name=name, value=value))
    return ev


def test_changes_of_the_vehicle_after_its_first_step_are_booked(ros_domain: int) -> None:
    mon = _Monitor(ros_domain)
    try:
        double = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=8.0)
        # before the first step: the nodes' own set-up, not a change of the run
        mon._on_parameter_event(_event("/road_vehicle", 0, ("use_sim_time", ParameterValue(type=1))))
        assert mon.parameter_changes == []
        mon.started, mon.sim_time = True, 3.5
        mon._on_parameter_event(_event("/fl/corner_controller", 3, ("damping.ceq", double)))
        raw = ParameterValue(type=ParameterType.PARAMETER_BYTE_ARRAY, byte_array_value=[b"\x01", b"\xff"])
        mon._on_parameter_event(_event("/front/axle_ecu", 1_800_000_000, ("blob", raw)))  # a wall-clock stamp
        mon._on_parameter_event(_event("/someone/else", 4, ("damping.ceq", double)))  # not the vehicle's
        assert mon.parameter_changes == [
            {
                "t_s": 3.0,
                "node": "/fl/corner_controller",
                "parameter": "damping.ceq",
                "value": 8.0,
                "change": "changed",
            },
            {"t_s": 3.5, "node": "/front/axle_ecu", "parameter": "blob", "value": [1, -1], "change": "changed"},
        ]
        json.dumps(mon.parameter_changes)  # the summary's JSON takes them as they are
    finally:
        mon.close()


def test_the_summary_says_the_figures_mix_the_settings() -> None:
    base = {
        "sim_time_s": 10.0,
        "steps": 5000,
        "energy_dc_J": [1.0] * 4,
        "mean_power_dc_W": [0.1] * 4,
        "mean_power_damper_W": [1.0] * 4,
        "eta_g": [0.1] * 4,
        "comfort_rms_mps2": [1.0] * 4,
        "road_holding_rms": [0.1] * 4,
        "failsafe_steps": [0] * 4,
        "axle_energy_dc_J": {"front": 2.0, "rear": 2.0},
        "axle_mean_power_dc_W": {"front": 0.2, "rear": 0.2},
        "axle_eta_g": {"front": 0.1, "rear": 0.1},
        "total_energy_dc_J": 4.0,
        "total_eta_g": 0.1,
        "comfort_mean_rms_mps2": 1.0,
    }
    change = {
        "t_s": 3.0,
        "node": "/fl/corner_controller",
        "parameter": "damping.ceq",
        "value": 8.0,
        "change": "changed",
    }
    text = format_summary({**base, "extra": {"parameter_changes": [change]}})
    assert (
        "settings changed during the run (the figures mix them): /fl/corner_controller damping.ceq = 8.0 at 3.00 s"
        in text
    )
    assert "settings changed" not in format_summary({**base, "extra": {}})
