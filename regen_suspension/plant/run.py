"""Co-simulation set-up shared by the ``road_vehicle`` node and the batch library run.

The distributed vehicle (four ``corner_controller`` nodes answering the
``road_vehicle`` over DDS) and the in-process batch run
(:func:`regen_suspension.physics.vehicle.simulate` with four
:class:`~regen_suspension.plant.corner.Corner` objects behind a
:class:`~regen_suspension.plant.corner.DamperAdapter`) are built here from one
:class:`RunConfig`, so both do the same arithmetic: same road samples, same
vehicle (reference damping from ``config/vehicle.yaml``), same corner set-up
(calibration, fidelity, damping law, enabled), same per-step recording and the
same :func:`summarize`. A distributed run therefore equals the batch run of the
same config and seed to rounding.

No rclpy here (``studies/`` is pure).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DAMPING_PARAMETERS",
    "RunConfig",
    "RunRecorder",
    "Summary",
    "build_corners",
    "build_road",
    "build_vehicle",
    "damping_command_kwargs",
    "run_batch",
    "run_config_from_params",
    "summarize",
]

FloatArray = NDArray[np.float64]

# ROS parameter name (on each corner) -> DampingCommand field, with its unit.
DAMPING_PARAMETERS: dict[str, tuple[str, str]] = {
    "damping.ceq": ("ceq_mA_per_rpm", "mA/rpm"),
    "damping.coefficient": ("coefficient_Nspm", "N·s/m"),
    "damping.shunt_resistance": ("resistance_ohm", "Ω"),
    "damping.skyhook_gain": ("skyhook_gain_Nspm", "N·s/m"),
    "damping.groundhook_gain": ("groundhook_gain_Nspm", "N·s/m"),
}


def damping_command_kwargs(values: dict[str, Any]) -> dict[str, Any]:
    """Translate ``{"damping.mode": ..., "damping.ceq": ...}`` into ``DampingCommand`` keywords."""
    kw: dict[str, Any] = {"mode": values["damping.mode"]}
    for pname, (field_name, _unit) in DAMPING_PARAMETERS.items():
        if pname in values:
            kw[field_name] = values[pname]
    return kw


@dataclass(frozen=True)
class RunConfig:
    """One vehicle run: road, speed, duration, step and corner set-up.

    Attributes
    ----------
    road_class
        ISO 8608 class letter (A..H).
    speed_kmh
        Constant forward speed [km/h].
    duration_s
        Simulated time [s].
    seed
        Road generator seed.
    dt_s
        Vehicle step [s] (500 Hz default).
    calibration, fidelity
        Corner model (``Corner.from_config``).
    damping
        Corner damping parameters as on the ROS graph (``damping.mode`` plus the values).
    vehicle_config
        Name or path of the vehicle YAML.
    enable
        Corners are enabled (S2 EXECUTING) from the first step.
    """

    road_class: str = "C"
    speed_kmh: float = 50.0
    duration_s: float = 60.0
    seed: int = 1
    dt_s: float = 0.002
    calibration: str = "prototype"
    fidelity: str = "fast"
    damping: dict[str, Any] = field(default_factory=lambda: {"damping.mode": "constant_ceq", "damping.ceq": 20.0})
    vehicle_config: str = "vehicle"
    enable: bool = True

    @property
    def speed_mps(self) -> float:
        """Speed [m/s]."""
        return self.speed_kmh / 3.6

    @property
    def n_steps(self) -> int:
        """Number of vehicle steps in the run."""
        return round(self.duration_s / self.dt_s)


def run_config_from_params(path: str = "nodes", road_vehicle: dict[str, Any] | None = None) -> RunConfig:
    """The :class:`RunConfig` a bring-up with the ROS parameter file ``path`` runs.

    Reads the ``/road_vehicle`` and ``/**/corner_controller`` sections (``ros__parameters``)
    of ``config/nodes.yaml`` (or ``path``); ``road_vehicle`` overrides values as the
    ``up`` options do.
    """
    from regen_suspension.config import find_config, load_yaml

    data = load_yaml(find_config(path))

    def section(name: str) -> dict[str, Any]:
        return dict((data.get(name) or {}).get("ros__parameters") or {})

    rv = section("/road_vehicle")
    rv.update(road_vehicle or {})
    cc = section("/**/corner_controller")
    damping = {k: v for k, v in cc.items() if k.startswith("damping.")}
    base = RunConfig()
    return RunConfig(
        road_class=str(rv.get("road.class", base.road_class)),
        speed_kmh=float(rv.get("speed_kmh", base.speed_kmh)),
        duration_s=float(rv.get("duration", base.duration_s)),
        seed=int(rv.get("road.seed", base.seed)),
        dt_s=float(rv.get("dt", base.dt_s)),
        calibration=str(cc.get("calibration", base.calibration)),
        fidelity=str(cc.get("fidelity", base.fidelity)),
        damping=damping or dict(base.damping),
        vehicle_config=str(rv.get("vehicle_config", base.vehicle_config)),
        enable=bool(cc.get("enable_on_start", True)),
    )


def build_vehicle(cfg: RunConfig) -> Any:
    """The full car of ``cfg.vehicle_config`` (reference damping from the file)."""
    from regen_suspension.physics.vehicle import load_full_car

    return load_full_car(cfg.vehicle_config)


def build_road(cfg: RunConfig, vehicle: Any) -> FloatArray:
    """Road heights under the four wheels at steps ``0..n_steps``, shape ``(n_steps + 1, 4)`` [m]."""
    from regen_suspension.physics.road import VehicleRoad

    road = VehicleRoad.iso(
        cfg.road_class,
        cfg.speed_mps,
        cfg.duration_s + 1.0,
        cfg.seed,
        wheelbase_m=vehicle.wheelbase_m,
        track_m=vehicle.track_m,
        dt_s=cfg.dt_s,
    )
    return np.asarray(road.heights(cfg.n_steps), dtype=float)


def build_corners(cfg: RunConfig, n: int = 4) -> list[Any]:
    """``n`` corners set up as the ``corner_controller`` nodes set theirs up at start."""
    from regen_suspension.plant.corner import Corner

    out = []
    for _ in range(n):
        c = Corner.from_config(calibration=cfg.calibration, fidelity=cfg.fidelity)
        c.set_damping(**damping_command_kwargs(dict(cfg.damping)))
        if cfg.enable:
            c.command("enable")
        out.append(c)
    return out


class RunRecorder:
    """Per-step record of a lockstep run (what :func:`summarize` needs), preallocated.

    Parameters
    ----------
    n_steps
        Capacity (steps).
    """

    CHANNELS = ("a_body", "z_hub", "z_road", "force", "stroke_velocity", "power_damper", "power_dc")

    def __init__(self, n_steps: int) -> None:
        self.k = 0
        self.data: dict[str, FloatArray] = {c: np.zeros((n_steps, 4)) for c in self.CHANNELS}
        self.failsafe_steps = np.zeros(4, dtype=np.int64)

    def record(
        self,
        exc: Any,
        force: FloatArray,
        power_damper: FloatArray,
        power_dc: FloatArray,
        failsafe: NDArray[np.bool_] | None = None,
    ) -> None:
        """Record step k from the vehicle excitation and the corners' replies (arrays of 4)."""
        k = self.k
        if k >= self.data["force"].shape[0]:
            return
        d = self.data
        d["a_body"][k] = exc.body_accel_mps2
        d["z_hub"][k] = exc.z_hub_m
        d["z_road"][k] = exc.road_m
        d["force"][k] = force
        d["stroke_velocity"][k] = exc.stroke_velocity_mps
        d["power_damper"][k] = power_damper
        d["power_dc"][k] = power_dc
        if failsafe is not None:
            self.failsafe_steps += failsafe
        self.k = k + 1

    def view(self) -> dict[str, FloatArray]:
        """The recorded part, each ``(k, 4)``."""
        return {c: v[: self.k] for c, v in self.data.items()}


@dataclass
class Summary:
    """Result of a run: energies, mean powers, η_g, comfort and road holding.

    Per-corner lists are in order FL, FR, RL, RR; axles are front, rear.
    Energies [J], powers [W], comfort [m/s²] (ISO 2631 weighted RMS of the body
    acceleration above each corner and their mean), road holding η_rh RMS [-].
    """

    sim_time_s: float
    steps: int
    energy_dc_J: list[float]
    energy_damper_J: list[float]
    mean_power_dc_W: list[float]
    mean_power_damper_W: list[float]
    eta_g: list[float]
    axle_energy_dc_J: dict[str, float]
    axle_mean_power_dc_W: dict[str, float]
    axle_eta_g: dict[str, float]
    total_energy_dc_J: float
    total_eta_g: float
    comfort_rms_mps2: list[float]
    comfort_mean_rms_mps2: float
    road_holding_rms: list[float]
    failsafe_steps: list[int]
    faults: dict[str, int] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (NaN kept as float NaN)."""
        return asdict(self)

    def physics_vector(self) -> FloatArray:
        """The physics outputs compared between distributed and batch runs."""
        return np.array(
            [
                *self.energy_dc_J,
                *self.energy_damper_J,
                *self.comfort_rms_mps2,
                *self.road_holding_rms,
                *self.extra.get("final_state", []),
            ],
            dtype=float,
        )


def _ratio(a: float, b: float) -> float:
    return a / b if b != 0 and math.isfinite(b) else float("nan")


def summarize(rec: RunRecorder, vehicle: Any, dt_s: float, final_state: FloatArray | None = None) -> Summary:
    """Summary of a recorded run (the same function for distributed and batch runs)."""
    from regen_suspension.physics.metrics import road_holding, road_holding_rms, weighted_rms

    d = rec.view()
    k = rec.k
    T = k * dt_s
    e_dc = (d["power_dc"].sum(axis=0) * dt_s).tolist() if k else [0.0] * 4
    e_d = (d["power_damper"].sum(axis=0) * dt_s).tolist() if k else [0.0] * 4
    p_dc = [e / T if T > 0 else float("nan") for e in e_dc]
    p_d = [e / T if T > 0 else float("nan") for e in e_d]
    eta = [_ratio(a, b) for a, b in zip(e_dc, e_d, strict=True)]
    axles = {"front": (0, 1), "rear": (2, 3)}
    ax_e = {a: e_dc[i] + e_dc[j] for a, (i, j) in axles.items()}
    ax_p = {a: ax_e[a] / T if T > 0 else float("nan") for a in axles}
    ax_eta = {a: _ratio(ax_e[a], e_d[i] + e_d[j]) for a, (i, j) in axles.items()}
    if k >= 8:
        comfort = weighted_rms(d["a_body"], 1.0 / dt_s, axis=0).tolist()
        eta_rh = road_holding(
            d["z_hub"],
            d["z_road"],
            vehicle.k_u,
            vehicle.corner_sprung_mass_kg,
            vehicle.corner_unsprung_mass_kg,
        )
        rh = road_holding_rms(eta_rh, axis=0).tolist()
    else:
        comfort = [float("nan")] * 4
        rh = [float("nan")] * 4
    extra: dict[str, Any] = {}
    if final_state is not None:
        extra["final_state"] = np.asarray(final_state, dtype=float).reshape(-1).tolist()
    return Summary(
        sim_time_s=T,
        steps=k,
        energy_dc_J=e_dc,
        energy_damper_J=e_d,
        mean_power_dc_W=p_dc,
        mean_power_damper_W=p_d,
        eta_g=eta,
        axle_energy_dc_J=ax_e,
        axle_mean_power_dc_W=ax_p,
        axle_eta_g=ax_eta,
        total_energy_dc_J=float(sum(e_dc)),
        total_eta_g=_ratio(sum(e_dc), sum(e_d)),
        comfort_rms_mps2=comfort,
        comfort_mean_rms_mps2=float(np.mean(comfort)),
        road_holding_rms=rh,
        failsafe_steps=rec.failsafe_steps.tolist(),
        extra=extra,
    )


def run_batch(cfg: RunConfig) -> Summary:
    """The batch library run of ``cfg``: ``simulate`` with four corners, then :func:`summarize`.

    Built on the vehicle's lockstep calls, exactly as the ``road_vehicle`` node steps.
    """
    from regen_suspension.physics.vehicle import simulate
    from regen_suspension.plant.corner import DamperAdapter

    vehicle = build_vehicle(cfg)
    road = build_road(cfg, vehicle)
    corners = build_corners(cfg)
    adapter = DamperAdapter(corners)
    rec = RunRecorder(cfg.n_steps)
    pdc, pd = rec.data["power_dc"], rec.data["power_damper"]
    k = [0]

    class _Recording:
        """Damper wrapper that records the corners' powers per step as the node path does."""

        def step(self, stroke: Any, velocity: Any, dt: float) -> tuple[Any, Any]:
            f, s = adapter.step(stroke, velocity, dt)
            for i, out in enumerate(adapter.outputs):
                assert out is not None
                pdc[k[0], i] = out.power_dc
                pd[k[0], i] = out.power_damper
            k[0] += 1
            return f, s

    import time

    t0 = time.perf_counter()
    result = simulate(
        vehicle,
        _Recording(),
        road,
        cfg.dt_s,
        record=("a_body_mps2", "z_hub_m", "z_road_m", "damper_force_N", "stroke_velocity_mps"),
        use_damper_reference=False,
    )
    wall = time.perf_counter() - t0
    rec.data["a_body"][:] = result["a_body_mps2"]
    rec.data["z_hub"][:] = result["z_hub_m"]
    rec.data["z_road"][:] = result["z_road_m"]
    rec.data["force"][:] = result["damper_force_N"]
    rec.data["stroke_velocity"][:] = result["stroke_velocity_mps"]
    rec.k = cfg.n_steps
    summary = summarize(rec, vehicle, cfg.dt_s, result.final_state.x)
    summary.extra["wall_time_s"] = wall
    summary.extra["real_time_factor"] = cfg.duration_s / wall if wall > 0 else float("nan")
    return summary
