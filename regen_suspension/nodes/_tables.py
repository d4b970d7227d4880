"""Parameter tables shared by more than one node (one place for each table; no node imports another node).

``CORNER_PARAMETERS`` is declared by every ``corner_controller``; the axle ECU
derives its per-channel ``<corner>.damping.*`` parameters from it.
"""

from __future__ import annotations

from regen_suspension.control.laws import DAMPING_MODES
from regen_suspension.nodes._runtime import ParamSpec
from regen_suspension.plant.corner_unit import DAMPING_DEFAULTS

__all__ = ["CORNER_PARAMETERS"]

CORNER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("calibration", "prototype", "corner model calibration", read_only=True, choices=("prototype", "design")),
    ParamSpec("fidelity", "fast", "corner model fidelity", read_only=True, choices=("fast", "detailed")),
    ParamSpec("damping.mode", DAMPING_DEFAULTS["damping.mode"], "active damping law", choices=DAMPING_MODES),
    ParamSpec(
        "damping.ceq",
        DAMPING_DEFAULTS["damping.ceq"],
        "damping gain c_eq of constant_ceq (thesis Algorithm 2)",
        "mA/rpm",
        0.0,
        500.0,
    ),
    ParamSpec(
        "damping.coefficient",
        DAMPING_DEFAULTS["damping.coefficient"],
        "piston damping of linear; floor of skyhook/groundhook",
        "N·s/m",
        0.0,
        1e5,
    ),
    ParamSpec(
        "damping.shunt_resistance",
        DAMPING_DEFAULTS["damping.shunt_resistance"],
        "emulated shunt resistance R_ext of shunt (Eq. 2.28)",
        "Ω",
        1e-6,
        1e3,
    ),
    ParamSpec(
        "damping.skyhook_gain", DAMPING_DEFAULTS["damping.skyhook_gain"], "skyhook gain c_sky", "N·s/m", 0.0, 1e5
    ),
    ParamSpec(
        "damping.groundhook_gain",
        DAMPING_DEFAULTS["damping.groundhook_gain"],
        "groundhook gain c_gnd",
        "N·s/m",
        0.0,
        1e5,
    ),
    ParamSpec(
        "fault_schedule",
        "",
        "faults injected at sim times, CORNER:FAULT@T_S+DURATION_S[,...] (entries of other corners are ignored)",
        read_only=True,
    ),
    ParamSpec("enable_on_start", True, "send ENABLE (S1 -> S2) at start", read_only=True),
    ParamSpec("dissipative_load", False, "DC power goes to the dissipative load, not the battery (§2.1.2)"),
    ParamSpec("state_rate_hz", 100.0, "CornerState publication rate (sim time)", "Hz", 1.0, 1000.0, read_only=True),
    ParamSpec("diagnostics_rate_hz", 1.0, "diagnostics rate (sim time)", "Hz", 0.1, 100.0, read_only=True),
)
