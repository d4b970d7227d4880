"""One transmission ratio τ (Eq. 3.2-3.5): machine.yaml's τ, the corner's V_g/A_rod and the drive's agree."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from regen_suspension.config import find_config
from regen_suspension.errors import ConfigError
from regen_suspension.physics.machine import ceq_to_piston_damping, load_machine_params
from regen_suspension.plant.corner import Corner

# Eq. 3.3: 1.5 m/s piston speed at 12 krpm
TAU_DESIGN = 1.5 / (12000.0 * 2.0 * math.pi / 60.0)


@pytest.mark.parametrize("calibration", ["prototype", "design"])
def test_one_tau_in_machine_corner_and_drive(calibration: str) -> None:
    mp = load_machine_params(calibration)
    assert mp.transmission_ratio_m_per_rad == pytest.approx(TAU_DESIGN, rel=1e-6)
    corner = Corner.from_config(calibration)
    # the hydraulic kinematics: Omega = Q/V_g with Q = A_rod v  ->  v/Omega = V_g/A_rod
    assert corner.V_g / corner.A_r == pytest.approx(mp.transmission_ratio_m_per_rad, rel=1e-5)
    assert corner.A_r == pytest.approx(4.8e-4, rel=1e-5)  # A_p = V_g/tau (MODEL §1)
    drive_tau = corner.drive.params.transmission_ratio_m_per_rad
    assert drive_tau == mp.transmission_ratio_m_per_rad
    # the c_eq conversion the laws use is the machine.yaml one
    assert ceq_to_piston_damping(1.0, corner.drive.params) == ceq_to_piston_damping(1.0, mp)


def test_inconsistent_rod_area_is_a_config_error(tmp_path: Path) -> None:
    text = Path(find_config("corners")).read_text(encoding="utf-8")
    assert "rod_diameter_m: 0.02472155" in text
    bad = tmp_path / "corners.yaml"
    bad.write_text(text.replace("rod_diameter_m: 0.02472155", "rod_diameter_m: 0.02475"), encoding="utf-8")
    with pytest.raises(ConfigError, match="rod_diameter_m"):
        Corner.from_config("prototype", corners_path=str(bad))
