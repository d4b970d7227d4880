"""The one run loop of the car: road, full car, four corners, battery, recording, summary.

Every way of running the vehicle goes through this module:

* the ROS graph: the ``road_vehicle`` node holds a :class:`VehiclePlant` and moves
  its excitations and the corners' replies over DDS (each ``corner_controller``
  holds a :class:`~regen_suspension.plant.corner_unit.CornerUnit`);
* ``up --single-process``: the same nodes in one process;
* ``up --batch`` and :func:`run_batch`: the same :class:`VehiclePlant` and the
  same corner units stepped in one loop, without ROS.

Per step k the plant gives the excitation of the four corners (lockstep call
(a)), the corners answer with force and slope dF/dv, the
:class:`~regen_suspension.plant.lockstep.LockstepCoordinator` closes the step
(replies indexed by corner, a missing corner replaced by fail-safe loss damping)
and :meth:`VehiclePlant.advance` integrates the car implicitly through dF/dv,
routes the DC power (battery, or the dissipative load when the battery is full,
§2.1.2), steps the battery and records what :func:`summarize` needs. The
arithmetic is the same whatever carries the messages, so a distributed run equals
the batch run of the same config to rounding (tested to 1e-6 for every damping
law, a full battery and an injected fault).

No rclpy here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from regen_suspension.faults import FAULT_NAMES
from regen_suspension.physics.battery import Battery, BatteryParams
from regen_suspension.plant.corner import CALIBRATIONS, FIDELITIES
from regen_suspension.plant.corner_unit import (
    DAMPING_DEFAULTS,
    CornerUnit,
    ScheduledFault,
    check_damping,
    parse_fault_schedule,
)
from regen_suspension.plant.lockstep import LockstepCoordinator, ScalarDamper, StepOutcome

__all__ = [
    "CORNERS",
    "ROAD_CLASSES",
    "ExcitationValues",
    "RoadBlocks",
    "RunConfig",
    "RunRecorder",
    "Summary",
    "VehiclePlant",
    "build_road",
    "build_units",
    "build_vehicle",
    "build_vehicle_road",
    "run_batch",
    "run_config_from_data",
    "run_config_from_params",
    "run_config_from_values",
    "run_plant",
    "summarize",
]

FloatArray = NDArray[np.float64]
CORNERS: tuple[str, ...] = ("fl", "fr", "rl", "rr")
AXLES: dict[str, tuple[int, int]] = {"front": (0, 1), "rear": (2, 3)}
ROAD_CLASSES: tuple[str, ...] = ("A", "B", "C", "D", "E", "F", "G", "H")
_BATCH_DEADLINE_S = 1e9  # in one process every corner answers at once; the deadline never acts


def _check_range(name: str, value: Any, lo: float, hi: float, integer: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or (integer and not isinstance(value, int)):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{name}: must be {kind}, got {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name}: must be in [{lo:g}, {hi:g}], got {value!r}")


@dataclass(frozen=True)
class RunConfig:
    """One vehicle run: road, speed, duration, step, corners, battery and fault schedule.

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
    battery
        48 V battery (assumed values, ``/road_vehicle`` ``battery.*``).
    failsafe_calibration
        Corner model of the fail-safe loss damping of a lost corner.
    dissipative_on_full
        A full battery sends the corners' DC power to the dissipative load (§2.1.2).
    faults
        Faults injected at given sim times.
    corner_damping
        Per-corner damping overrides (``{"fl": {"damping.mode": "skyhook", ...}}``), as
        ``/fl/corner_controller`` sections of a parameter file give them.
    """

    road_class: str = "C"
    speed_kmh: float = 50.0
    duration_s: float = 60.0
    seed: int = 1
    dt_s: float = 0.002
    calibration: str = "prototype"
    fidelity: str = "fast"
    damping: dict[str, Any] = field(default_factory=lambda: dict(DAMPING_DEFAULTS))
    vehicle_config: str = "vehicle"
    enable: bool = True
    battery: BatteryParams = field(default_factory=BatteryParams)
    failsafe_calibration: str = "prototype"
    dissipative_on_full: bool = True
    faults: tuple[ScheduledFault, ...] = ()
    corner_damping: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.road_class not in ROAD_CLASSES:
            raise ValueError(f"road_class: must be one of {', '.join(ROAD_CLASSES)}, got {self.road_class!r}")
        _check_range("speed_kmh", self.speed_kmh, 1.0, 250.0)
        _check_range("duration_s", self.duration_s, 0.01, 36000.0)
        _check_range("seed", self.seed, 0, 2**31 - 1, integer=True)
        _check_range("dt_s", self.dt_s, 1e-4, 0.02)
        for name in ("calibration", "failsafe_calibration"):
            if getattr(self, name) not in CALIBRATIONS:
                raise ValueError(f"{name}: must be one of {', '.join(CALIBRATIONS)}, got {getattr(self, name)!r}")
        if self.fidelity not in FIDELITIES:
            raise ValueError(f"fidelity: must be one of {', '.join(FIDELITIES)}, got {self.fidelity!r}")
        for corner in ("", *self.corner_damping):
            if corner and corner not in CORNERS:
                raise ValueError(f"corner_damping: unknown corner {corner!r} (known: {', '.join(CORNERS)})")
            reason = check_damping(self.damping_of(corner))
            if reason:
                raise ValueError(f"{corner}: {reason}" if corner else reason)

    def damping_of(self, corner: str) -> dict[str, Any]:
        """The damping parameters of one corner (defaults, the common values, its overrides)."""
        return {**DAMPING_DEFAULTS, **self.damping, **self.corner_damping.get(corner, {})}

    @property
    def speed_mps(self) -> float:
        """Speed [m/s]."""
        return self.speed_kmh / 3.6

    @property
    def n_steps(self) -> int:
        """Number of vehicle steps in the run."""
        return round(self.duration_s / self.dt_s)


# /road_vehicle parameter -> BatteryParams field
_BATTERY_PARAMETERS = {
    "battery.capacity_ah": "capacity_Ah",
    "battery.initial_soc": "initial_soc",
    "battery.full_soc": "full_soc",
    "battery.resume_soc": "resume_soc",
    "battery.nominal_voltage": "nominal_voltage_V",
    "battery.internal_resistance": "internal_resistance_ohm",
    "battery.auxiliary_load": "auxiliary_load_W",
}


def battery_params(values: Mapping[str, Any]) -> BatteryParams:
    """``BatteryParams`` from ``/road_vehicle`` ``battery.*`` values (defaults for the rest)."""
    base = BatteryParams()
    kw = {f: float(values.get(p, getattr(base, f))) for p, f in _BATTERY_PARAMETERS.items()}
    kw["resume_soc"] = min(kw["resume_soc"], kw["full_soc"])
    return BatteryParams(**kw)


def run_config_from_values(
    road_vehicle: Mapping[str, Any],
    corner: Mapping[str, Any],
    per_corner: Mapping[str, Mapping[str, Any]] | None = None,
) -> RunConfig:
    """The :class:`RunConfig` of the ``ros__parameters`` values of ``/road_vehicle`` and the corners.

    ``corner`` are the values every corner gets (``/**/corner_controller``),
    ``per_corner`` those of single corners (``/fl/corner_controller``: damping only).

    Raises
    ------
    ValueError
        Naming the parameter (``/road_vehicle`` ``speed_kmh``, ...) and the reason.
    """
    base = RunConfig()
    rv, cc = dict(road_vehicle), dict(corner)
    damping = {**DAMPING_DEFAULTS, **{k: v for k, v in cc.items() if k.startswith("damping.")}}
    try:
        schedule = parse_fault_schedule(str(cc.get("fault_schedule", "") or ""), CORNERS)
    except ValueError as exc:
        raise ValueError(f"corner_controller fault_schedule: {exc}") from None

    def num(section: dict[str, Any], key: str, default: Any, kind: type = float) -> Any:
        v = section.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"{key}: must be a number, got {v!r}")
        return kind(v)

    try:
        batt = battery_params(rv)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"battery: {exc}") from None
    return RunConfig(
        road_class=str(rv.get("road.class", base.road_class)),
        speed_kmh=num(rv, "speed_kmh", base.speed_kmh),
        duration_s=num(rv, "duration", base.duration_s),
        seed=num(rv, "road.seed", base.seed, int),
        dt_s=num(rv, "dt", base.dt_s),
        calibration=str(cc.get("calibration", base.calibration)),
        fidelity=str(cc.get("fidelity", base.fidelity)),
        damping=damping,
        vehicle_config=str(rv.get("vehicle_config", base.vehicle_config)),
        enable=bool(cc.get("enable_on_start", True)),
        battery=batt,
        failsafe_calibration=str(rv.get("failsafe.calibration", base.failsafe_calibration)),
        dissipative_on_full=bool(rv.get("dissipative_on_full", base.dissipative_on_full)),
        faults=schedule,
        corner_damping={
            c: {k: v for k, v in dict(vals).items() if k.startswith("damping.")}
            for c, vals in (per_corner or {}).items()
            if any(k.startswith("damping.") for k in vals)
        },
    )


def run_config_from_data(
    data: Mapping[str, Any],
    road_vehicle: Mapping[str, Any] | None = None,
    corner: Mapping[str, Any] | None = None,
) -> RunConfig:
    """The :class:`RunConfig` of a loaded ROS parameter file (``{node: {"ros__parameters": ...}}``).

    Reads ``/road_vehicle``, ``/**/corner_controller`` and ``/<corner>/corner_controller``;
    ``road_vehicle`` and ``corner`` override values as the ``up`` options do.
    """

    def section(name: str) -> dict[str, Any]:
        return dict((data.get(name) or {}).get("ros__parameters") or {})

    rv = section("/road_vehicle")
    rv.update(road_vehicle or {})
    cc = section("/**/corner_controller")
    cc.update(corner or {})
    per = {c: section(f"/{c}/corner_controller") for c in CORNERS}
    # overrides come last, as a second parameter file does on the ROS graph
    for v in per.values():
        if v:
            v.update(corner or {})
    return run_config_from_values(rv, cc, {c: v for c, v in per.items() if v})


def run_config_from_params(
    path: str = "nodes",
    road_vehicle: Mapping[str, Any] | None = None,
    corner: Mapping[str, Any] | None = None,
) -> RunConfig:
    """The :class:`RunConfig` a bring-up with the ROS parameter file ``path`` runs.

    Reads the ``/road_vehicle`` and ``/**/corner_controller``
    sections (``ros__parameters``) of ``config/nodes.yaml`` (or ``path``);
    ``road_vehicle`` and ``corner`` override values as the ``up`` options do.
    """
    from regen_suspension.config import find_config, load_yaml

    return run_config_from_data(load_yaml(find_config(path)), road_vehicle, corner)


def build_vehicle(cfg: RunConfig) -> Any:
    """The full car of ``cfg.vehicle_config`` (reference damping from the file)."""
    from regen_suspension.physics.vehicle import load_full_car

    return load_full_car(cfg.vehicle_config)


def build_vehicle_road(cfg: RunConfig, vehicle: Any) -> Any:
    """The ISO road of ``cfg`` under the car (``VehicleRoad``; heights per step on demand)."""
    from regen_suspension.physics.road import VehicleRoad

    return VehicleRoad.iso(
        cfg.road_class,
        cfg.speed_mps,
        cfg.duration_s + 1.0,
        cfg.seed,
        wheelbase_m=vehicle.wheelbase_m,
        track_m=vehicle.track_m,
        dt_s=cfg.dt_s,
    )


class RoadBlocks:
    """Wheel heights per step, computed a block of steps at a time (bounded memory on long runs).

    ``road[k]`` is the ``(n_corners,)`` row of step k. Backed by a ``VehicleRoad``
    (blocks of :attr:`BLOCK` steps, the same numbers as ``VehicleRoad.heights``) or a
    precomputed ``(n_steps + 1, n_corners)`` array.
    """

    BLOCK = 8192

    def __init__(self, source: Any) -> None:
        self._array: FloatArray | None = None
        self._road = None
        if isinstance(source, np.ndarray):
            self._array = source
            self.n_steps = source.shape[0] - 1
        else:
            self._road = source
            self.n_steps = -1  # as long as asked
        self._k0 = 0
        self._blk: FloatArray = np.zeros((0, 4))

    def __getitem__(self, k: int) -> FloatArray:
        if self._array is not None:
            return self._array[k]
        j = k - self._k0
        if not 0 <= j < self._blk.shape[0]:
            road = self._road
            assert road is not None
            self._k0 = k
            # d_k = d_0 + v·k·dt, the same samples as VehicleRoad.heights()
            t = np.arange(k, k + self.BLOCK + 1) * road.dt_s
            d = road.start_distance_m + road.speed_mps * t
            self._blk = road.profile.wheel_heights(d, road.wheelbase_m)
            j = 0
        return self._blk[j]


def build_road(cfg: RunConfig, vehicle: Any) -> FloatArray:
    """Road heights under the four wheels at steps ``0..n_steps``, shape ``(n_steps + 1, 4)`` [m]."""
    return np.asarray(build_vehicle_road(cfg, vehicle).heights(cfg.n_steps), dtype=float)


def build_units(cfg: RunConfig) -> list[CornerUnit]:
    """The four corner units as the ``corner_controller`` nodes set theirs up at start."""
    return [
        CornerUnit.from_settings(cfg.calibration, cfg.fidelity, cfg.damping_of(name), cfg.enable, cfg.faults, name)
        for name in CORNERS
    ]


class RunRecorder:
    """The run metrics, accumulated in blocks: memory does not grow with the run.

    Each step's values go into a block buffer; a full block is folded into running
    sums (energies, Σ a_w² of the ISO 2631-weighted body acceleration with the filter
    state carried across blocks, Σ η_rh², Σ stroke² and the peak stroke), so a 10 h run
    needs no more memory than a 10 s one. The one recorder of every way of running the
    car: :func:`summarize` (``up``, ``up --batch``, ``simulate``) and the design studies'
    rows (``study sweep``, with ``k_settle``).

    Parameters
    ----------
    n_steps
        Steps the run will record (more are ignored).
    n_corners
        Corners (4 for the full car, 1 for the quarter car), or lanes of a batch.
    dt_s
        Step [s] (the ISO 2631 filter's sample period).
    vehicle
        The vehicle (``k_u``, the corner masses and ``gravity_mps2``: Eq. 2.46); ``None``: road
        holding is NaN (or set :attr:`road_holding_parameters` later).
    block
        Steps per block (the sums of a lane do not depend on the other lanes for a fixed block).
    k_settle
        Steps filtered but not counted at the start (the studies' settling time): every sum and
        RMS is over the steps from ``k_settle`` on; the ISO 2631 filter runs from step 0, so a_w
        equals ``metrics.weighted_rms(..., settle_s=k_settle·dt)`` of the whole record.
    """

    CHANNELS = ("a_body", "z_hub", "z_road", "power_damper", "power_dc", "power_load", "stroke")

    def __init__(
        self,
        n_steps: int,
        n_corners: int = 4,
        dt_s: float = 0.002,
        vehicle: Any = None,
        block: int = 4096,
        k_settle: int = 0,
    ) -> None:
        self.k = 0
        self.n_steps = n_steps
        self.n_corners = n_corners
        self.dt_s = dt_s
        self.k_settle = max(0, int(k_settle))
        #: steps folded into the sums (those from ``k_settle`` on)
        self.counted = 0
        self._folded = 0
        self._block = max(1, min(block, n_steps))
        self._buf: dict[str, FloatArray] = {c: np.zeros((self._block, n_corners)) for c in self.CHANNELS}
        self._i = 0
        self.failsafe_steps = np.zeros(n_corners, dtype=np.int64)
        self.energy_dc_J = np.zeros(n_corners)
        self.energy_damper_J = np.zeros(n_corners)
        self.energy_load_J = np.zeros(n_corners)
        self._sum_aw2 = np.zeros(n_corners)
        self._sum_eta2 = np.zeros(n_corners)
        self._sum_x2 = np.zeros(n_corners)
        #: largest |stroke| over the counted steps [m] (0 when no stroke was given)
        self.stroke_peak_m = np.zeros(n_corners)
        self._has_stroke = False
        #: (k_u [N/m], m_s [kg], m_u [kg], g [m/s²]) per corner for η_rh (Eq. 2.46); None: no road holding
        self.road_holding_parameters: tuple[Any, Any, Any, Any] | None = None
        if vehicle is not None:
            m_s, m_u = _corner_masses(vehicle)
            self.road_holding_parameters = (vehicle.k_u, m_s, m_u, float(vehicle.gravity_mps2))
        self._iso: tuple[FloatArray, FloatArray] | None = None
        self._zi: FloatArray | None = None

    def record(
        self,
        exc: Any,
        force: FloatArray,
        power_damper: FloatArray,
        power_dc: FloatArray,
        failsafe: NDArray[np.bool_] | None = None,
        power_load: FloatArray | None = None,
    ) -> None:
        """Record step k from the vehicle excitation and the corners' replies (arrays of ``n_corners``)."""
        self.record_values(
            exc.body_accel_mps2,
            exc.z_hub_m,
            exc.road_m,
            power_damper,
            power_dc,
            power_load_W=power_load,
            failsafe=failsafe,
        )

    def record_values(
        self,
        body_accel_mps2: Any,
        z_hub_m: Any,
        z_road_m: Any,
        power_damper_W: Any,
        power_dc_W: Any,
        *,
        power_load_W: Any = None,
        stroke_m: Any = None,
        failsafe: NDArray[np.bool_] | None = None,
    ) -> None:
        """Record the next step from per-corner values (arrays of ``n_corners``); ``power_dc_W`` is the
        power whose energy is :attr:`energy_dc_J` (a study books the harvested power there)."""
        if self.k >= self.n_steps:
            return
        i = self._i
        b = self._buf
        b["a_body"][i] = body_accel_mps2
        b["z_hub"][i] = z_hub_m
        b["z_road"][i] = z_road_m
        b["power_damper"][i] = power_damper_W
        b["power_dc"][i] = power_dc_W
        b["power_load"][i] = 0.0 if power_load_W is None else power_load_W
        if stroke_m is not None:
            b["stroke"][i] = stroke_m
            self._has_stroke = True
        elif self._has_stroke:
            b["stroke"][i] = 0.0
        if failsafe is not None:
            self.failsafe_steps += failsafe
        self.k += 1
        self._i = i + 1
        if self._i == self._block:
            self.flush()

    def flush(self) -> None:
        """Fold the buffered steps into the running sums."""
        m = self._i
        if m == 0:
            return
        from regen_suspension.physics.iir import lfilter
        from regen_suspension.physics.metrics import road_holding, weighted_acceleration_filter

        b = self._buf
        dt = self.dt_s
        if self._iso is None:
            self._iso = weighted_acceleration_filter(1.0 / dt)
            # the filter starts at rest, as a one-shot lfilter over the whole record does
            self._zi = np.zeros((max(len(self._iso[0]), len(self._iso[1])) - 1, self.n_corners))
        num, den = self._iso
        aw, self._zi = lfilter(num, den, b["a_body"][:m], axis=0, zi=self._zi)
        j = max(0, self.k_settle - self._folded)  # the first buffered row from k_settle on
        self._folded += m
        self._i = 0
        if j >= m:
            return
        sl = slice(j, m)
        self.counted += m - j
        self.energy_dc_J += b["power_dc"][sl].sum(axis=0) * dt
        self.energy_damper_J += b["power_damper"][sl].sum(axis=0) * dt
        self.energy_load_J += b["power_load"][sl].sum(axis=0) * dt
        self._sum_aw2 += (np.asarray(aw)[sl] ** 2).sum(axis=0)
        if self.road_holding_parameters is not None:
            # η_rh = k_u (x_u − x_r) / ((m_s + m_u) g)   (Eq. 2.46)
            eta = road_holding(b["z_hub"][sl], b["z_road"][sl], *self.road_holding_parameters)
            self._sum_eta2 += (eta**2).sum(axis=0)
        if self._has_stroke:  # the runs' summaries give none: no sums over a column of zeros
            x = b["stroke"][sl]
            self._sum_x2 += (x**2).sum(axis=0)
            self.stroke_peak_m = np.maximum(self.stroke_peak_m, np.abs(x).max(axis=0))

    def comfort_rms_mps2(self) -> FloatArray:
        """ISO 2631 weighted RMS of the body acceleration so far [m/s²] (Eq. 2.45)."""
        self.flush()
        return np.sqrt(self._sum_aw2 / self.counted) if self.counted else np.full(self.n_corners, np.nan)

    def road_holding_rms(self) -> FloatArray:
        """RMS of the road-holding index so far (Eq. 2.46); NaN without the vehicle."""
        self.flush()
        if not self.counted or self.road_holding_parameters is None:
            return np.full(self.n_corners, np.nan)
        return np.asarray(np.sqrt(self._sum_eta2 / self.counted))

    def stroke_rms_m(self) -> FloatArray:
        """RMS of the stroke so far [m] (the suspension working space; 0 when no stroke was given)."""
        self.flush()
        return np.sqrt(self._sum_x2 / self.counted) if self.counted else np.full(self.n_corners, np.nan)

    def energies(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(DC, damper, to the load) energy per corner so far [J]."""
        self.flush()
        return self.energy_dc_J, self.energy_damper_J, self.energy_load_J

    def lanes(self, sl: slice, vehicle: Any = None) -> RunRecorder:
        """A recorder holding the sums of lanes ``sl`` so far (one variant of a batch), for :func:`summarize`;
        its road-holding parameters are ``vehicle``'s, or without one those lanes' of this recorder."""
        self.flush()
        n = len(range(self.n_corners)[sl])
        out = RunRecorder(max(self.n_steps, 1), n, self.dt_s, vehicle, k_settle=self.k_settle)
        if vehicle is None and self.road_holding_parameters is not None:
            k_u, m_s, m_u, g = (np.broadcast_to(v, (self.n_corners,))[sl].copy() for v in self.road_holding_parameters)
            out.road_holding_parameters = (k_u, m_s, m_u, g)
        out.k, out.counted, out._folded, out._has_stroke = self.k, self.counted, self._folded, self._has_stroke
        for name in ("energy_dc_J", "energy_damper_J", "energy_load_J", "failsafe_steps", "stroke_peak_m"):
            setattr(out, name, getattr(self, name)[sl].copy())
        out._sum_aw2 = self._sum_aw2[sl].copy()
        out._sum_eta2 = self._sum_eta2[sl].copy()
        out._sum_x2 = self._sum_x2[sl].copy()
        out._iso = self._iso
        return out


class ExcitationValues(NamedTuple):
    """Step k's excitation of the four corners as plain floats (what the excitation messages carry)."""

    step: int
    t_s: float
    dt_s: float
    stroke_m: list[float]
    stroke_velocity_mps: list[float]
    hub_accel_mps2: list[float]
    body_accel_mps2: list[float]
    road_m: list[float]
    speed_mps: float


class _FailsafeCorner:
    """Fail-safe loss damping of a lost corner: a corner model in S1 READY (bridge off).

    Built at once (``eager``, the ROS time master: no delay when a corner is lost)
    or on first use (the batch run, where no corner is ever lost).
    """

    def __init__(self, calibration: str, eager: bool) -> None:
        self.calibration = calibration
        self._damper: ScalarDamper | None = self._build() if eager else None

    def _build(self) -> ScalarDamper:
        from regen_suspension.plant.corner import Corner

        return ScalarDamper(Corner.from_config(calibration=self.calibration, fidelity="fast"))

    def step(self, stroke_m: float, stroke_velocity_mps: float, dt_s: float) -> tuple[float, float]:
        if self._damper is None:
            self._damper = self._build()
        return self._damper.step(stroke_m, stroke_velocity_mps, dt_s)


class VehiclePlant:
    """Road, full car, 48 V battery and the fail-safe dampers: the vehicle side of the lockstep.

    Parameters
    ----------
    cfg
        The run.
    eager_failsafe
        Build the fail-safe corner models at once (the ROS time master) or on first use.
    vehicle, road
        Another vehicle (e.g. a quarter car) and its road heights ``(n_steps + 1, n_corners)``
        instead of the full car of ``cfg.vehicle_config`` on its ISO road (``simulate``).

    Raises
    ------
    ValueError
        A bad vehicle/road configuration or ``failsafe.calibration`` (naming it).
    """

    def __init__(
        self, cfg: RunConfig, eager_failsafe: bool = True, vehicle: Any = None, road: FloatArray | None = None
    ) -> None:
        self.cfg = cfg
        self.dt = cfg.dt_s
        self.vehicle = build_vehicle(cfg) if vehicle is None else vehicle
        self.road = RoadBlocks(build_vehicle_road(cfg, self.vehicle) if road is None else np.asarray(road, dtype=float))
        self.n_corners = int(self.vehicle.n_corners)
        self.n_steps = cfg.n_steps if road is None else min(cfg.n_steps, self.road.n_steps)
        self.state = self.vehicle.initial_state(self.road[0])
        self.battery = Battery(cfg.battery)
        # a lost corner gets a corner model in S1 READY: bridge off, its passive loss damping (§3)
        self.failsafe = [_FailsafeCorner(cfg.failsafe_calibration, eager_failsafe) for _ in range(self.n_corners)]
        self.recorder = RunRecorder(self.n_steps, self.n_corners, self.dt, self.vehicle)
        self.k = 0
        self.exc: Any = None
        self.to_load = False
        self.battery_full_events = 0
        self.last: StepOutcome | None = None
        self._last_exc: Any = None  # the excitation of the step last integrated

    @property
    def done(self) -> bool:
        """Every step of the run has been integrated."""
        return self.k >= self.n_steps

    @property
    def time_s(self) -> float:
        """Sim time of the current step [s]."""
        return self.k * self.dt

    def excitation(self) -> ExcitationValues:
        """Lockstep call (a): the corners' excitation at the current step k."""
        exc = self.vehicle.corner_kinematics(self.state, self.road[self.k])
        self.exc = exc
        return ExcitationValues(
            self.k,
            self.k * self.dt,
            self.dt,
            exc.stroke_m.tolist(),
            exc.stroke_velocity_mps.tolist(),
            exc.hub_accel_mps2.tolist(),
            exc.body_accel_mps2.tolist(),
            exc.road_m.tolist(),
            self.cfg.speed_mps,
        )

    @property
    def applied_force_N(self) -> FloatArray:
        """The damper forces the vehicle applied over the last step, as step means [N].

        The replies' linearisation at the step-mean stroke velocity the vehicle realised,
        ``F_k + s·(v̄ − v_k)`` with ``v̄ = (x_{k+1} − x_k)/dt`` (what the damper work is
        booked with); zeros before the first step.
        """
        if self._last_exc is None or self.last is None:
            return np.zeros(self.n_corners)
        x0, v0 = self._last_exc.stroke_m, self._last_exc.stroke_velocity_mps
        x1 = self.vehicle.corner_kinematics(self.state, self.road[self.k]).stroke_m
        v_mean = (x1 - x0) / self.dt
        return np.asarray(self.last.force + self.last.slope * (v_mean - v0), dtype=float)

    def close_step(self, coord: LockstepCoordinator, now_s: float | None = None) -> StepOutcome:
        """Close the coordinator's open step; missing corners get the fail-safe damping."""
        exc = self.exc
        return coord.finish(exc.stroke_m, exc.stroke_velocity_mps, self.dt, self.failsafe, now_s)

    def advance(self, out: StepOutcome) -> None:
        """Lockstep call (c): integrate step k with the corners' forces and slopes, route and book the power."""
        k = self.k
        exc = self.exc
        self.state = self.vehicle.advance(self.state, self.road[k], self.road[k + 1], out.force, out.slope, self.dt)
        # §2.1.2: a full battery takes no charge, the generated DC power goes to the dissipative load
        to_load = self.cfg.dissipative_on_full and self.battery.full
        if to_load and not self.to_load:
            self.battery_full_events += 1
        self.to_load = to_load
        p_dc = out.power_dc
        if to_load:
            p_load = np.maximum(p_dc, 0.0)
            p_bus = p_dc - p_load
        else:
            p_load = None
            p_bus = p_dc
        self.recorder.record(exc, out.force, out.power_damper, p_dc, out.substituted, p_load)
        self.battery.step(float(p_bus.sum()), self.dt)
        self.last = out
        self._last_exc = exc
        self.k = k + 1

    def summary(self) -> Summary:
        """The run summary so far."""
        s = summarize(self.recorder, self.vehicle, self.dt, self.state.x)
        s.battery_soc = float(self.battery.soc)
        s.battery_energy_in_J = float(self.battery.energy_in_J)
        return s


@dataclass
class Summary:
    """Result of a run: energies, mean powers, η_g, comfort and road holding.

    Per-corner lists are in order FL, FR, RL, RR; axles are front, rear.
    Energies [J], powers [W], comfort [m/s²] (ISO 2631 weighted RMS of the body
    acceleration above each corner and their mean), road holding η_rh RMS [-].
    ``energy_dc_J`` is the DC energy each corner delivered (harvested), of which
    ``energy_load_J`` went to the dissipative load because the battery was full.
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
    energy_load_J: list[float] = field(default_factory=lambda: [0.0] * 4)
    battery_soc: float = float("nan")
    battery_energy_in_J: float = float("nan")
    faults: dict[str, int] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (NaN kept as float NaN)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Summary:
        """Back from :meth:`to_dict` (or an ``up --json`` file); unknown keys are ignored."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    def physics_vector(self) -> FloatArray:
        """The physics outputs compared between distributed and batch runs."""
        return np.array(
            [
                *self.energy_dc_J,
                *self.energy_damper_J,
                *self.energy_load_J,
                *self.comfort_rms_mps2,
                *self.road_holding_rms,
                self.battery_soc,
                self.battery_energy_in_J,
                *self.extra.get("final_state", []),
            ],
            dtype=float,
        )


def _ratio(a: float, b: float) -> float:
    return a / b if b != 0 and math.isfinite(b) else float("nan")


def _corner_masses(vehicle: Any) -> tuple[Any, Any]:
    """Sprung and unsprung mass per corner [kg] of a full or quarter car."""
    if hasattr(vehicle, "corner_sprung_mass_kg"):
        return vehicle.corner_sprung_mass_kg, vehicle.corner_unsprung_mass_kg
    return np.array([vehicle.params.m_s_kg]), np.array([vehicle.params.m_u_kg])


def summarize(rec: RunRecorder, vehicle: Any, dt_s: float, final_state: FloatArray | None = None) -> Summary:
    """Summary of a recorded run (the same function for distributed and batch runs)."""
    if rec.road_holding_parameters is None and vehicle is not None and rec.k:
        raise ValueError("summarize: the recorder was made without the vehicle (road holding needs it)")
    if rec.k_settle:
        raise ValueError("summarize: a run's summary counts every step (the recorder has k_settle > 0)")
    k = rec.k
    n = rec.n_corners
    T = k * dt_s
    e_dc_a, e_d_a, e_load_a = rec.energies()
    e_dc, e_d, e_load = e_dc_a.tolist(), e_d_a.tolist(), e_load_a.tolist()
    p_dc = [e / T if T > 0 else float("nan") for e in e_dc]
    p_d = [e / T if T > 0 else float("nan") for e in e_d]
    eta = [_ratio(a, b) for a, b in zip(e_dc, e_d, strict=True)]
    axles = AXLES if n == len(CORNERS) else {}
    ax_e = {a: e_dc[i] + e_dc[j] for a, (i, j) in axles.items()}
    ax_p = {a: ax_e[a] / T if T > 0 else float("nan") for a in axles}
    ax_eta = {a: _ratio(ax_e[a], e_d[i] + e_d[j]) for a, (i, j) in axles.items()}
    if k >= 8:
        comfort = rec.comfort_rms_mps2().tolist()
        rh = rec.road_holding_rms().tolist()
    else:
        comfort = [float("nan")] * n
        rh = [float("nan")] * n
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
        energy_load_J=e_load,
        extra=extra,
    )


def run_plant(
    plant: VehiclePlant,
    units: list[CornerUnit],
    progress: Callable[[float], None] | None = None,
    on_step: Callable[[Any, StepOutcome], None] | None = None,
) -> Summary:
    """The run loop: step ``plant`` and its corner ``units`` to the end, then summarise.

    Per step: the plant's excitation, every unit's reply offered to a
    :class:`~regen_suspension.plant.lockstep.LockstepCoordinator` (as over DDS),
    the step closed and integrated. ``on_step(excitation, outcome)`` (if given) sees
    each step before it is integrated; ``progress(sim_time_s)`` is called about every
    0.5 s of sim time.
    """
    coord = LockstepCoordinator(len(units), _BATCH_DEADLINE_S)
    faults: dict[str, int] = {}
    flags = [0] * len(units)
    every = max(1, round(0.5 / plant.dt))
    t0 = time.perf_counter()
    while not plant.done:
        e = plant.excitation()
        k, dt = e.step, e.dt_s
        coord.begin(k, 0.0)
        for i, unit in enumerate(units):
            coord.offer(
                i, unit.step(k, dt, e.stroke_m[i], e.stroke_velocity_mps[i], e.hub_accel_mps2[i], e.body_accel_mps2[i])
            )
            f = unit.out.fault_flags if unit.out is not None else 0
            if f != flags[i]:
                for code in range(32):
                    if f & ~flags[i] & (1 << code):
                        name = FAULT_NAMES.get(code, str(code))
                        faults[name] = faults.get(name, 0) + 1
                flags[i] = f
        out = plant.close_step(coord)
        if on_step is not None:
            on_step(plant.exc, out)
        plant.advance(out)
        if progress is not None and plant.k % every == 0:
            progress(plant.time_s)
    wall = time.perf_counter() - t0
    summary = plant.summary()
    if plant.battery_full_events:
        # each axle ECU raises BATTERY_FULL when it switches its corners to the load
        faults["BATTERY_FULL"] = plant.battery_full_events * len(AXLES)
    summary.faults = faults
    summary.extra["wall_time_s"] = wall
    summary.extra["real_time_factor"] = plant.time_s / wall if wall > 0 else float("nan")
    return summary


def run_batch(cfg: RunConfig, progress: Callable[[float], None] | None = None) -> Summary:
    """The batch run of ``cfg``: the plant and four corner units in one loop, no ROS.

    The same :class:`VehiclePlant`, :class:`~regen_suspension.plant.corner_unit.CornerUnit`
    and :class:`~regen_suspension.plant.lockstep.LockstepCoordinator` the nodes use.
    ``progress``, if given, is called as ``progress(sim_time_s)`` about every 0.5 s of sim time.
    """
    return run_plant(VehiclePlant(cfg, eager_failsafe=False), build_units(cfg), progress)
