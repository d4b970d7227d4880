"""The batched run loop: N cars (or quarter cars), each its own variant, stepped together.

:func:`run_batched` is :func:`~regen_suspension.plant.run.run_batch` for N
:class:`~regen_suspension.plant.run.RunConfig` at once: every variant has its own road
(class, speed, seed), calibration, damping law and values (per corner), power stage,
battery and fault schedule; cars of the same vehicle file share one vehicle model,
stepped car by car by compiled kernels (``corner_kinematics`` and
:meth:`LinearVehicle.advance`: a car's numbers do not depend on the batch), the 4N
corners are one :class:`~regen_suspension.plant.batch_corner.BatchCorner`. Per step it does what
:class:`~regen_suspension.plant.run.VehiclePlant` and the
:class:`~regen_suspension.plant.corner_unit.CornerUnit` do for one car (excitation,
velocity observer of the semi-active laws, fault schedule, corners, vehicle
integration, dissipative routing of a full battery, battery, recording; every corner step
is corrected with the motion the vehicle realised, as
:class:`~regen_suspension.plant.corner.CouplingCorrector` does) and ends with
the same :func:`~regen_suspension.plant.run.summarize` per variant, so each
:class:`~regen_suspension.plant.run.Summary` is the one ``run_batch`` gives for that
config (tested for B = 1 and for a mixed batch).

Not here: corners lost on the lockstep (a batch has none), damping changes during a run.
No rclpy here.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regen_suspension.faults import FAULT_NAMES
from regen_suspension.physics._blas import single_threaded_blas
from regen_suspension.physics.vehicle import LinearVehicle
from regen_suspension.plant import _batch_kernels as K
from regen_suspension.plant.batch_corner import BatchCorner, CornerOutputs
from regen_suspension.plant.corner import Corner
from regen_suspension.plant.corner_unit import VELOCITY_LEAK_S, damping_command_kwargs
from regen_suspension.plant.run import (
    AXLES,
    CORNERS,
    RoadBlocks,
    RunConfig,
    RunRecorder,
    Summary,
    _corner_masses,
    build_vehicle,
    build_vehicle_road,
    summarize,
)

__all__ = ["BatchStep", "CarVariant", "run_batched"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CarVariant:
    """One variant of a batched run: its config and, optionally, another vehicle and road.

    ``vehicle``/``road`` as for :class:`~regen_suspension.plant.run.VehiclePlant`
    (e.g. a quarter car and its wheel heights ``(n_steps + 1, 1)``; the vehicle a
    :class:`~regen_suspension.physics.vehicle.LinearVehicle`); ``corner_names``
    names the corners of such a vehicle (damping overrides and fault schedule).
    ``power_stage``/``load_resistance_ohm`` select a passive stage for every corner.
    """

    cfg: RunConfig
    vehicle: Any = None
    road: FloatArray | None = None
    corner_names: tuple[str, ...] = CORNERS
    power_stage: str | None = None
    load_resistance_ohm: float | None = None


@dataclass
class BatchStep:
    """What an ``on_step`` hook sees of step k (arrays of all lanes, lane = variant·n_corners + corner).

    As a :class:`~regen_suspension.plant.corner_unit.CornerUnit`'s ``out`` and its reply:
    ``corner`` is the step as first integrated, ``power_damper``/``power_dc`` the reply's.
    """

    k: int
    stroke_m: FloatArray
    body_accel_mps2: FloatArray
    z_hub_m: FloatArray
    road_m: FloatArray
    corner: CornerOutputs  # BatchCorner.step output (the step as integrated with the predicted velocity)
    power_damper: FloatArray  # the reply's damper power (with the previous step's correction) [W]
    power_dc: FloatArray  # the reply's DC power (with the previous step's correction) [W]


class _Group:
    """Variants sharing one vehicle model: their states, roads and the model's arrays for the
    compiled vehicle step (:func:`~regen_suspension.plant._batch_kernels.vehicle_excitation`,
    :func:`~regen_suspension.plant._batch_kernels.vehicle_advance`: ``corner_kinematics`` and
    ``advance`` of :class:`~regen_suspension.physics.vehicle.LinearVehicle` car by car, each car's
    numbers independent of the others; pinned to the numpy model in test_batch_run.py)."""

    def __init__(
        self, vehicle: Any, members: list[int], variants: Sequence[CarVariant], n_steps: int, dt: float
    ) -> None:
        if not isinstance(vehicle, LinearVehicle):
            raise TypeError(f"vehicle: the batched loop steps a LinearVehicle (FullCar, QuarterCar), got {vehicle!r}")
        self.vehicle = vehicle
        self.members = members
        self.roads: list[RoadBlocks] = []
        for j in members:
            v = variants[j]
            src = v.road if v.road is not None else build_vehicle_road(v.cfg, vehicle)
            self.roads.append(RoadBlocks(np.asarray(src, dtype=float) if v.road is not None else src))
        self.nc = m = int(vehicle.n_corners)
        self._blk = np.zeros((0, len(members), self.nc))
        self._k0 = 0
        # static equilibrium car by car, as VehiclePlant starts one car (a matrix product over
        # several rows would take another BLAS path than the single row's)
        r0 = self.row(0)
        self.x = np.ascontiguousarray(np.stack([vehicle.initial_state(r0[i]).x for i in range(len(members))]))
        self.force = np.zeros((len(members), self.nc))
        #: the corner lanes of the members, car by car (lane = variant·n_corners + corner)
        self.lanes = (np.asarray(members, dtype=np.int64)[:, None] * m + np.arange(m)).reshape(-1)
        c = np.ascontiguousarray
        self._kin = tuple(
            c(a, dtype=np.float64)
            for a in (
                vehicle._C_pos, vehicle._acc_q, vehicle._acc_F, vehicle._acc_T, vehicle.hub_map, vehicle.body_map,
                vehicle.delta0, vehicle.k_u,
            )
        )  # fmt: skip
        D = vehicle.discrete(dt)
        codes = range(1 << m)

        def stack(d: dict[int, Any]) -> FloatArray:
            return c(np.stack([d[code] for code in codes]), dtype=np.float64)

        self._adv = (
            c(vehicle._S3, dtype=np.float64), c(vehicle.reference_damping, dtype=np.float64),
            c(vehicle.delta0, dtype=np.float64), stack(D.Phi_T), stack(D.Gr0_T), stack(D.Gr1_T),
            stack(D.gamma_R), stack(D.gamma_air), stack(D.N), stack(D.N_diag),
            np.array([D.N_diagonal[code] for code in codes], dtype=np.bool_),
        )  # fmt: skip
        self._wk = np.zeros(8 * vehicle.n_states + 8 * m + m * m + 8)

    def excitation(self, k: int, out: tuple[FloatArray, ...]) -> None:
        """Step k's corner excitation of the members into the lane arrays ``out``: stroke, stroke
        velocity, body and hub accelerations, hub height, road height."""
        K.vehicle_excitation(self.x, self.force, self.row(k), self.lanes, *self._kin, self._wk, *out)

    def advance(self, k: int, force: FloatArray, slope: FloatArray, dt: float) -> int:
        """Integrate step k with the corners' forces and slopes (lane arrays); returns the cars with
        a tyre out of contact over the step."""
        return K.vehicle_advance(
            self.x, self.force, self.row(k), self.row(k + 1), self.lanes, force, slope, dt, *self._adv, self._wk
        )

    def row(self, k: int) -> FloatArray:
        """Wheel heights of step k, ``(n_members, n_corners)``: sub-blocks of up to :data:`_SUB_BLOCK` steps
        gathered from each road's :class:`RoadBlocks` block (``RoadBlocks.BLOCK`` steps, the numbers of
        ``VehicleRoad.heights`` whatever the block origin), so that the gathered rows stay a few MB."""
        j = k - self._k0
        if not 0 <= j < self._blk.shape[0]:
            n = _SUB_BLOCK
            self._k0 = k
            parts = []
            for rb in self.roads:
                if rb._array is not None:
                    a = rb._array[k : k + n]
                    if a.shape[0] < n:
                        a = np.concatenate([a, np.repeat(a[-1:], n - a.shape[0], axis=0)])
                    parts.append(a)
                else:
                    rb[k]  # the road's block holding step k (computed from k if it does not)
                    j0 = k - rb._k0
                    parts.append(rb._blk[j0 : j0 + n])
            m = min(a.shape[0] for a in parts)
            self._blk = np.ascontiguousarray(np.stack([a[:m] for a in parts], axis=1), dtype=np.float64)
            j = 0
        return self._blk[j]


#: steps of wheel heights gathered at a time for a group's cars (1,000 cars: 8 MB)
_SUB_BLOCK = 256


class _Battery:
    """:class:`~regen_suspension.physics.battery.Battery` of every variant on arrays (same equations,
    compiled: :func:`~regen_suspension.plant._batch_kernels.battery_step`)."""

    def __init__(self, params: Sequence[Any]) -> None:
        def a(name: str) -> FloatArray:
            return np.array([float(getattr(p, name)) for p in params])

        self.V_nom, self.span, self.R = a("nominal_voltage_V"), a("voltage_span_V"), a("internal_resistance_ohm")
        self.aux, self.full_soc, self.resume_soc = a("auxiliary_load_W"), a("full_soc"), a("resume_soc")
        self.q_As = a("capacity_Ah") * 3600.0
        self.soc = a("initial_soc")
        self.energy_in_J = np.zeros(len(params))
        self.full = np.asarray(self.soc >= self.full_soc, dtype=np.bool_)

    def step(self, power_in_W: FloatArray, dt_s: float) -> None:
        """One step of every variant with its bus power ``power_in_W`` [W] (in place)."""
        K.battery_step(
            np.ascontiguousarray(power_in_W, dtype=np.float64), float(dt_s), self.soc, self.energy_in_J, self.full,
            self.V_nom, self.span, self.R, self.aux, self.full_soc, self.resume_soc, self.q_As,
        )  # fmt: skip


def _set_up_copy(base: Corner) -> Corner:
    """A corner of ``base``'s calibration to set a law, stage and state on: it shares the
    (read-only) hydraulic tables, thermal network and machine parameters, has its own drive
    settings and state machine. Only read by :class:`BatchCorner`, never stepped."""
    c = copy.copy(base)
    drive = object.__new__(type(base.drive))  # Drive.__new__ wants the parameters; copy the attributes
    drive.__dict__.update(base.drive.__dict__)
    c.drive = drive
    c.state_machine = copy.deepcopy(base.state_machine)
    c._faults = {}
    c._fault_values = {}
    return c


def _template_key(cfg: RunConfig, damping: dict[str, Any], stage: str | None, load_R: float | None) -> tuple[Any, ...]:
    return (cfg.calibration, cfg.fidelity, tuple(sorted(damping.items())), cfg.enable, stage, load_R)


def run_batched(
    variants: Sequence[CarVariant | RunConfig],
    *,
    on_step: Callable[[BatchStep], None] | None = None,
    progress: Callable[[float], None] | None = None,
) -> list[Summary]:
    """Run every variant to its end in one loop; one :class:`Summary` per variant, in order.

    Every variant needs the same step ``dt_s`` and number of steps. ``on_step(step)``
    sees each step's excitation and corner outputs (before the vehicle is integrated);
    ``progress(sim_time_s)`` is called about every 0.5 s of sim time.

    Raises
    ------
    ValueError
        Variants of different ``dt_s`` or length, a fidelity other than ``fast``.
    """
    vs = [v if isinstance(v, CarVariant) else CarVariant(v) for v in variants]
    if not vs:
        raise ValueError("variants: need at least one")
    dt = vs[0].cfg.dt_s
    n_steps = [v.cfg.n_steps if v.road is None else min(v.cfg.n_steps, np.shape(v.road)[0] - 1) for v in vs]
    if any(v.cfg.dt_s != dt for v in vs) or len(set(n_steps)) != 1:
        raise ValueError("variants: a batch needs one dt_s and one number of steps")
    n = n_steps[0]
    # vehicles: one model per vehicle file (or per vehicle object given)
    vehicles: dict[Any, Any] = {}
    keys = []
    for v in vs:
        key: Any = id(v.vehicle) if v.vehicle is not None else v.cfg.vehicle_config
        if key not in vehicles:
            vehicles[key] = v.vehicle if v.vehicle is not None else build_vehicle(v.cfg)
        keys.append(key)
    groups = [_Group(veh, [j for j, k in enumerate(keys) if k == key], vs, n, dt) for key, veh in vehicles.items()]
    nc = {g.nc for g in groups}
    if len(nc) != 1:
        raise ValueError("variants: a batch needs vehicles with the same number of corners")
    n_c = nc.pop()
    N = len(vs)
    L = N * n_c  # lanes
    # lanes: variant j, corner i -> j·n_c + i; corners built once per distinct set-up
    templates: list[Corner] = []
    bases: dict[tuple[str, str], Corner] = {}
    tkeys: dict[tuple[Any, ...], int] = {}
    lane_t: list[int] = []
    semi: list[bool] = []
    for v in vs:
        for name in v.corner_names[:n_c]:
            damping = v.cfg.damping_of(name)
            key2 = _template_key(v.cfg, damping, v.power_stage, v.load_resistance_ohm)
            if key2 not in tkeys:
                bk = (v.cfg.calibration, v.cfg.fidelity)
                if bk not in bases:
                    bases[bk] = Corner.from_config(calibration=v.cfg.calibration, fidelity=v.cfg.fidelity)
                c = _set_up_copy(bases[bk])
                c.set_damping(**damping_command_kwargs(damping))
                if v.power_stage is not None:
                    c.set_power_stage(v.power_stage, v.load_resistance_ohm)
                if v.cfg.enable:
                    c.command("enable")
                tkeys[key2] = len(templates)
                templates.append(c)
            lane_t.append(tkeys[key2])
            semi.append(damping["damping.mode"] in ("skyhook", "groundhook"))
    corners = BatchCorner.from_corners(templates, lane_t)
    # the outputs live in three preallocated sets: the step before (trial), its correction, the new step
    corners.reuse_outputs(3)
    semi_any = any(semi)
    # fault schedules: (first step, lane, code, duration)
    sched: dict[int, list[tuple[int, int, float]]] = {}
    for j, v in enumerate(vs):
        for f in v.cfg.faults:
            names = v.corner_names[:n_c]
            for i, name in enumerate(names):
                if f.corner != name:  # as CornerUnit picks its entries
                    continue
                sched.setdefault(f.first_step(dt), []).append((j * n_c + i, f.code, f.duration_s))
    battery = _Battery([v.cfg.battery for v in vs])
    dissipative = np.array([v.cfg.dissipative_on_full for v in vs])
    to_load_prev = np.zeros(N, dtype=bool)
    full_events = np.zeros(N, dtype=np.int64)
    # a fixed block (6 channels x 256 steps x lanes): the sums do not depend on the batch
    # (and one lane more when there is one only: numpy sums a single column pairwise, several row by row)
    pad = N * n_c == 1
    rec = RunRecorder(n, N * n_c + pad, dt, None, block=256)
    k_u = np.ones(N * n_c + pad)
    m_s = np.ones(N * n_c + pad)
    m_u = np.ones(N * n_c + pad)
    grav = np.ones(N * n_c + pad)
    for g in groups:
        ms_g, mu_g = _corner_masses(g.vehicle)
        for j in g.members:
            sl = slice(j * n_c, (j + 1) * n_c)
            k_u[sl] = np.broadcast_to(g.vehicle.k_u, (n_c,))
            m_s[sl], m_u[sl] = ms_g, mu_g
            grav[sl] = float(g.vehicle.gravity_mps2)
    rec.road_holding_parameters = (k_u, m_s, m_u, grav)
    leak = math.exp(-dt / VELOCITY_LEAK_S)
    vb = np.zeros(N * n_c)
    vh = np.zeros(N * n_c)
    prev: tuple[FloatArray, FloatArray] | None = None
    trial: CornerOutputs | None = None
    fixed: CornerOutputs | None = None
    prev_trial: CornerOutputs | None = None
    vbar = zero = np.zeros(N * n_c)
    x_prev = zero
    # the reply (force, slope, damper and DC power), two sets: the recorder and the hook see one step's
    reply = [tuple(np.empty(N * n_c) for _ in range(4)) for _ in range(2)]
    flags_prev = np.zeros(N * n_c, dtype=np.int64)
    faults: list[dict[str, int]] = [{} for _ in range(N)]
    every = max(1, round(0.5 / dt))
    t0 = time.perf_counter()
    # one BLAS thread: a sweep runs one batch per worker process on each core
    with single_threaded_blas():
        for k in range(n):
            # the excitation of every lane (each group writes its cars' lanes)
            exc = tuple(np.empty(L) for _ in range(6))
            for g in groups:
                g.excitation(k, exc)
            x, xv, a_b, a_h, z_hub, road_m = exc
            # CouplingCorrector.close: redo step k-1 with the realised mean velocity (x_k − x_{k−1})/dt
            if trial is not None and corners.can_correct:
                vbar = (x - x_prev) / dt
                fixed = corners.correct(vbar, reply_only=True)  # coupled_reply reads force_mean, powers
            else:
                fixed = None
            for lane, code, dur in sched.get(k, ()):
                corners.inject_fault(lane, code, dur)
            if prev is not None and semi_any:
                # VelocityObserver: v_k = (v_{k-1} + (a_{k-1} + a_k)/2 · dt) · exp(-dt/τ) (only the
                # semi-active laws read it)
                vb = (vb + 0.5 * (prev[0] + a_b) * dt) * leak
                vh = (vh + 0.5 * (prev[1] + a_h) * dt) * leak
            prev = (a_b, a_h)
            out = corners.step_corrected(x, xv, dt, vb if semi_any else None, vh if semi_any else None, a_b - a_h)
            prev_trial = trial
            trial, x_prev = out, x
            f = out["fault_flags"]
            new = f & ~flags_prev
            if new.any():
                for ln in np.nonzero(new)[0].tolist():
                    for code in range(32):
                        if int(new[ln]) & (1 << code):
                            name = FAULT_NAMES.get(code, str(code))
                            d = faults[ln // n_c]
                            d[name] = d.get(name, 0) + 1
            flags_prev = f
            # the reply (CoupledReply): the previous step's impulse defect and energy corrections added
            if fixed is not None and prev_trial is not None:
                force, slope, p_d, p_dc = reply[k % 2]
                K.coupled_reply(out.rows, prev_trial.rows, fixed.rows, vbar, dt, force, slope, p_d, p_dc)
            else:
                force, slope = out["force"] + zero, out["force_slope"]
                p_d, p_dc = out["power_damper"] + zero / dt, out["power_dc"] + zero / dt
            if on_step is not None:
                on_step(BatchStep(k, x, a_b, z_hub, road_m, out, p_d, p_dc))
            for g in groups:
                g.advance(k, force, slope, dt)
            # §2.1.2: a full battery takes no charge, the generated DC power goes to the dissipative load
            to_load = dissipative & battery.full
            full_events += to_load & ~to_load_prev
            to_load_prev = to_load
            p_load = np.where(np.repeat(to_load, n_c), np.maximum(p_dc, 0.0), 0.0) if to_load.any() else None
            p_bus = p_dc - p_load if p_load is not None else p_dc
            if pad:
                rec.record_values(
                    *(np.append(c, 0.0) for c in (a_b, z_hub, road_m, p_d, p_dc)),
                    power_load_W=None if p_load is None else np.append(p_load, 0.0),
                )
            else:
                rec.record_values(a_b, z_hub, road_m, p_d, p_dc, power_load_W=p_load)
            battery.step(p_bus.reshape(N, n_c).sum(axis=1), dt)
            if progress is not None and (k + 1) % every == 0:
                progress((k + 1) * dt)
    wall = time.perf_counter() - t0
    summaries = []
    for j in range(N):
        g = next(g for g in groups if j in g.members)
        final = g.x[g.members.index(j)].copy()
        s = summarize(rec.lanes(slice(j * n_c, (j + 1) * n_c), g.vehicle), g.vehicle, dt, final)
        s.battery_soc = float(battery.soc[j])
        s.battery_energy_in_J = float(battery.energy_in_J[j])
        fj = dict(faults[j])
        if full_events[j]:
            fj["BATTERY_FULL"] = int(full_events[j]) * len(AXLES)
        s.faults = fj
        s.extra["wall_time_s"] = wall
        s.extra["real_time_factor"] = n * dt / wall if wall > 0 else float("nan")
        summaries.append(s)
    return summaries
