"""Issue 12: "the Hall edge is assigned one PWM sample late: i_d = 5.2 A at 10 krpm / 40 A".

Checked on the detailed drive (40 kHz PWM, Hall latches sampled at f_sw, edge angle
interpolated with the captured speed, output at the mid-period estimated angle): at a
constant 10 krpm with a 40 A q-axis reference the true-frame d current stays at zero and
the torque equals the fast drive's (the closed loop solved exactly). Validation, nothing
fitted. A late edge of one PWM sample would be 7.5° electrical: i_d = 40·sin(7.5°) = 5.2 A.
"""

from __future__ import annotations

import math

import pytest

from regen_suspension.control.laws import DampingCommand
from regen_suspension.physics.machine import load_machine_params
from regen_suspension.plant.drive import make_drive


@pytest.mark.parametrize("rpm", [3000.0, 10000.0])
def test_no_d_current_from_the_hall_angle_in_steady_state(rpm: float) -> None:
    p = load_machine_params("prototype")
    out = {}
    for fidelity in ("detailed", "fast"):
        d = make_drive(p, fidelity)
        d.set_law(DampingCommand(mode="constant_ceq", ceq_mA_per_rpm=40_000.0 / rpm))  # 40 A at this speed
        w = rpm / 60.0 * 2.0 * math.pi
        i_d, i_q, torque = [], [], []
        for k in range(300):
            o = d.step(w, 0.002, True, None)
            if k >= 150:  # after the 50 Hz speed filter has settled
                i_d.append(o.current_d)
                i_q.append(o.current_q)
                torque.append(o.torque_machine)
        out[fidelity] = (sum(i_d) / len(i_d), sum(i_q) / len(i_q), sum(torque) / len(torque))
    i_d_det, i_q_det, t_det = out["detailed"]
    assert abs(i_d_det) < 0.1  # a one-sample-late edge would give 5.2 A at 10 krpm
    assert i_q_det == pytest.approx(40.0, rel=2e-3)
    assert t_det == pytest.approx(out["fast"][2], rel=1e-3)
