"""Synthetic road-run bags with known road roughness (tests, benchmarks, demos).

Four linear quarter cars (front/rear parameters of ``config/vehicle.yaml``)
with a linear damper ``c`` drive over a two-track ISO 8608 profile
(:func:`regen_suspension.physics.road.generate_profile`, rear wheels a
wheelbase behind). Their signals are written as the topics of
ARCHITECTURE.md at the default rates with the project's message types, encoded
vectorised (:class:`regen_suspension.bags.cdr.BatchEncoder`), so an hour of
driving is a few minutes of work and every reader sees an ordinary ``up`` bag.
The regenerated power is ``η·P_d`` with a fixed conversion efficiency ``η``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from regen_suspension import topics as T
from regen_suspension.bags.cdr import BatchEncoder
from regen_suspension.bags.msgdefs import message_definition, parse_definition
from regen_suspension.bags.writer import BagWriter
from regen_suspension.physics.machine import load_machine_params

__all__ = ["SyntheticRun", "simulate_corners", "write_synthetic_bag"]

_T0_NS = 1_700_000_000_000_000_000  # log time of t = 0 (2023-11-14)


@dataclass
class SyntheticRun:
    """Parameters of a synthetic run.

    Attributes
    ----------
    duration_s
        Driving time [s].
    speed_mps
        Constant speed [m/s].
    road_class
        ISO class letter or ``G_r`` [m/cycle].
    damping_Nspm
        Linear damper coefficient at the piston [N·s/m].
    eta_regen
        Regenerated / damper power [-].
    dt_s
        Vehicle step [s] (500 Hz default).
    full
        Also write the per-step topics (/clock, excitation, damper_force) like ``up``.
    parameter_events
        ``(t_s, node, parameter, value)`` double parameters set during the run, written to
        ``/parameter_events`` (after a declaration event of each at t = 0, as a node starting sends).
    """

    duration_s: float = 120.0
    speed_mps: float = 35.0 / 3.6
    road_class: str | float = "C"
    damping_Nspm: float = 1500.0
    eta_regen: float = 0.45
    dt_s: float = 0.002
    seed: int = 1
    full: bool = False
    state_rate_hz: float = 100.0
    axle_rate_hz: float = 50.0
    battery_rate_hz: float = 10.0
    parameter_events: tuple[tuple[float, str, str, float], ...] = ()


def _quarter_car_states(ms: float, mu: float, ks: float, ku: float, c: float, dt: float, z_r: np.ndarray) -> np.ndarray:
    """States ``[z_s, z_u, ż_s, ż_u]`` (n, 4) of a quarter car over road ``z_r`` (exact FOH, modal form)."""
    from scipy.signal import cont2discrete, lfilter

    # x = [z_s, z_u, ż_s, ż_u];  m_s z̈_s = −k_s(z_s−z_u) − c(ż_s−ż_u);  m_u z̈_u = k_s(z_s−z_u) + c(ż_s−ż_u) − k_u(z_u−z_r)
    A = np.array(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [-ks / ms, ks / ms, -c / ms, c / ms],
            [ks / mu, -(ks + ku) / mu, c / mu, -c / mu],
        ]
    )
    B = np.array([[0.0], [0.0], [0.0], [ku / mu]])
    # first-order hold: the road is piecewise linear between samples (continuous, like a real road),
    # so the sampled hub acceleration integrates back to the hub motion
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), dt, method="foh")
    # ξ[k+1] = Ad ξ[k] + Bd u[k], x = Cd ξ + Dd u: diagonalise, one complex first-order recursion per mode
    lam, V = np.linalg.eig(Ad)
    w = np.linalg.solve(V, Bd[:, 0])
    y = np.empty((4, z_r.size), dtype=complex)
    for i in range(4):
        y[i] = lfilter([0.0, w[i]], [1.0, -lam[i]], z_r.astype(complex))
    xi = (V @ y).real
    return np.asarray((Cd @ xi + Dd @ z_r[None, :]).T)


def simulate_corners(run: SyntheticRun) -> dict[str, np.ndarray]:
    """Quarter-car responses at the vehicle step, arrays ``(n, 4)`` in CornerId order."""
    from regen_suspension.physics.road import generate_profile
    from regen_suspension.physics.vehicle import load_vehicle_config

    veh = load_vehicle_config()
    n = round(run.duration_s / run.dt_s)
    t = np.arange(n) * run.dt_s
    settle = 5.0  # s driven before t = 0 so the filters start in steady state
    length = run.speed_mps * (run.duration_s + settle) + veh.wheelbase_m + 20.0
    profile = generate_profile(run.road_class, length, run.seed, track_m=veh.track_m)
    n_pre = round(settle / run.dt_s)
    tt = np.arange(-n_pre, n) * run.dt_s
    dist = veh.wheelbase_m + 5.0 + run.speed_mps * (tt + settle)
    zr = profile.wheel_heights(dist, veh.wheelbase_m)  # (n_pre + n, 4)
    res: dict[str, np.ndarray] = {k: np.empty((n, 4)) for k in ("z_s", "z_u", "v_s", "v_u", "a_s", "a_u")}
    for j in range(4):
        p = veh.front if j < 2 else veh.rear
        zr0 = zr[0, j]
        x = _quarter_car_states(p.m_s_kg, p.m_u_kg, p.k_s_Npm, p.k_u_Npm, run.damping_Nspm, run.dt_s, zr[:, j] - zr0)
        res["z_s"][:, j] = x[n_pre:, 0] + zr0
        res["z_u"][:, j] = x[n_pre:, 1] + zr0
        res["v_s"][:, j] = x[n_pre:, 2]
        res["v_u"][:, j] = x[n_pre:, 3]
    res["t"] = t
    res["z_r"] = zr[n_pre:]
    res["stroke"] = res["z_s"] - res["z_u"]
    res["stroke_velocity"] = res["v_s"] - res["v_u"]
    # accelerations from the equations of motion at the sampled states (the a_u transfer
    # function has a feed-through term that the zpk conversion represents poorly)
    ax = {"front": veh.front, "rear": veh.rear}
    for j in range(4):
        p = ax["front"] if j < 2 else ax["rear"]
        f_sd = p.k_s_Npm * res["stroke"][:, j] + run.damping_Nspm * res["stroke_velocity"][:, j]
        res["a_s"][:, j] = -f_sd / p.m_s_kg
        res["a_u"][:, j] = (f_sd - p.k_u_Npm * (res["z_u"][:, j] - res["z_r"][:, j])) / p.m_u_kg
    res["force"] = run.damping_Nspm * res["stroke_velocity"]
    res["power_damper"] = res["force"] * res["stroke_velocity"]
    res["power_dc"] = run.eta_regen * res["power_damper"]
    k_u = np.array([veh.front.k_u_Npm] * 2 + [veh.rear.k_u_Npm] * 2)
    res["tyre_force"] = -k_u * (res["z_u"] - res["z_r"])
    return res


def _template(typename: str, **fields: Any) -> bytes:
    import importlib

    from rclpy.serialization import serialize_message

    pkg, kind, name = typename.split("/")
    msg = getattr(importlib.import_module(f"{pkg}.{kind}"), name)()
    for k, v in fields.items():
        obj = msg
        parts = k.split(".")
        for part in parts[:-1]:
            obj = getattr(obj, part)
        setattr(obj, parts[-1], v)
    return bytes(serialize_message(msg))


class _Topic:
    def __init__(self, writer: BagWriter, topic: str, typename: str, **template: Any) -> None:
        self.topic = topic
        writer.add_topic(topic, typename)
        text, _ = message_definition(typename)
        self.enc = BatchEncoder(parse_definition(typename, text), typename, _template(typename, **template))


def _stamp(t: np.ndarray) -> dict[str, np.ndarray]:
    sec = np.floor(t).astype(np.int64)
    return {"header.stamp.sec": sec, "header.stamp.nanosec": np.round((t - sec) * 1e9).astype(np.int64)}


def _write_parameter_events(w: BagWriter, events: tuple[tuple[float, str, str, float], ...]) -> None:
    """``/parameter_events`` as nodes send them: each parameter declared at t = 0, then the changes."""
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
    from rclpy.serialization import serialize_message

    def event(t_s: float, node: str, name: str, value: float, new: bool) -> bytes:
        ev = ParameterEvent(node=node)
        ev.stamp.sec, ev.stamp.nanosec = int(t_s), round((t_s - int(t_s)) * 1e9)
        p = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
        (ev.new_parameters if new else ev.changed_parameters).append(p)
        return bytes(serialize_message(ev))

    w.add_topic(T.PARAMETER_EVENTS, "rcl_interfaces/msg/ParameterEvent")
    declared = {(node, name) for _, node, name, _ in events}
    for node, name in sorted(declared):
        w.write(T.PARAMETER_EVENTS, _T0_NS, event(0.0, node, name, 0.0, True))
    for t_s, node, name, value in sorted(events):
        w.write(T.PARAMETER_EVENTS, _T0_NS + round(t_s * 1e9) + 90_000, event(t_s, node, name, value, False))


def write_synthetic_bag(
    path: str | os.PathLike[str], run: SyntheticRun | None = None, *, block_s: float = 10.0
) -> dict[str, Any]:
    """Write a synthetic road-run bag; returns the ground truth (G_r, class, mean powers per corner)."""
    from regen_suspension.physics.road import iso_class
    from regen_suspension.physics.vehicle import load_vehicle_config

    run = run or SyntheticRun()
    veh = load_vehicle_config()
    sim = simulate_corners(run)
    G_r = iso_class(run.road_class).G_r if isinstance(run.road_class, str) else float(run.road_class)
    n = sim["t"].shape[0]
    w = BagWriter(Path(path), custom_data={"synthetic": f"G_r={G_r:.6g} speed={run.speed_mps:.6g} m/s"})
    corner_ids = {c: i for i, c in enumerate(T.CORNERS)}
    # pump speed Ω = |v|/τ of the prototype's kinematics (machine.yaml)
    tau = load_machine_params("prototype").transmission_ratio_m_per_rad
    mps = "regen_suspension_msgs/msg/"
    states = {
        c: _Topic(
            w,
            T.corner_topic(c, T.CORNER_STATE),
            mps + "CornerState",
            **{"header.frame_id": c, "corner.id": i, "control_state.value": 2, "damping_mode": "linear"},
        )
        for c, i in corner_ids.items()
    }
    vstate = _Topic(w, T.VEHICLE_STATE, mps + "VehicleState", **{"header.frame_id": "base_link"})
    axles = {
        a: _Topic(
            w,
            f"/{a}/{T.AXLE_POWER}",
            mps + "AxlePower",
            **{"header.frame_id": a, "axle": k, "left.id": 2 * k, "right.id": 2 * k + 1},
        )
        for k, a in enumerate(T.AXLES)
    }
    battery = _Topic(
        w,
        T.VEHICLE_BATTERY,
        "sensor_msgs/msg/BatteryState",
        **{"header.frame_id": "battery", "cell_voltage": [3.7] * 13, "cell_temperature": [25.0] * 13},
    )
    faults = _Topic(w, T.FAULTS, mps + "Fault", source="/rr/corner_controller", message="winding over limit")
    full: dict[str, _Topic] = {}
    if run.full:
        full["clock"] = _Topic(w, T.CLOCK, "rosgraph_msgs/msg/Clock")
        for c, i in corner_ids.items():
            full[f"exc/{c}"] = _Topic(
                w, T.corner_topic(c, T.EXCITATION), mps + "CornerExcitation", **{"header.frame_id": c, "corner.id": i}
            )
            full[f"df/{c}"] = _Topic(
                w, T.corner_topic(c, T.DAMPER_FORCE), mps + "DamperForce", **{"header.frame_id": c, "corner.id": i}
            )
        full["diag"] = _Topic(w, T.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray")
    dt = run.dt_s
    every_state = max(1, round(1.0 / (run.state_rate_hz * dt)))
    every_axle = max(1, round(1.0 / (run.axle_rate_hz * dt)))
    every_batt = max(1, round(1.0 / (run.battery_rate_hz * dt)))
    # accelerometer signals at the state rate are anti-aliased like a data-acquisition channel
    from scipy.signal import butter, sosfiltfilt

    aa = butter(6, 0.3 * run.state_rate_hz, fs=1.0 / dt, output="sos")
    a_s_aa = sosfiltfilt(aa, sim["a_s"], axis=0)
    a_u_aa = sosfiltfilt(aa, sim["a_u"], axis=0)
    e_d = np.cumsum(sim["power_damper"], axis=0) * dt
    e_dc = np.cumsum(sim["power_dc"], axis=0) * dt
    block = max(1, round(block_s / dt))
    speed = run.speed_mps
    for b0 in range(0, n, block):
        b1 = min(n, b0 + block)

        def sel(every: int, b0: int = b0, b1: int = b1) -> np.ndarray:
            return np.arange(((b0 + every - 1) // every) * every, b1, every)

        def lt(idx: np.ndarray) -> np.ndarray:
            return _T0_NS + np.round(sim["t"][idx] * 1e9).astype(np.int64) + 50_000

        if run.full:
            idx = np.arange(b0, b1)
            ts = sim["t"][idx]
            sec = np.floor(ts).astype(np.int64)
            clock = full["clock"].enc.encode(
                len(idx), {"clock.sec": sec, "clock.nanosec": np.round((ts - sec) * 1e9).astype(np.int64)}
            )
            w.write_many(full["clock"].topic, lt(idx), clock)
            for c, j in corner_ids.items():
                base: dict[str, Any] = {**_stamp(ts), "step": idx, "dt": dt, "vehicle_speed": speed}
                exc = full[f"exc/{c}"].enc.encode(
                    len(idx),
                    {
                        **base,
                        "stroke": sim["stroke"][idx, j],
                        "stroke_velocity": sim["stroke_velocity"][idx, j],
                        "hub_acceleration": sim["a_u"][idx, j],
                        "body_acceleration": sim["a_s"][idx, j],
                        "road_height": sim["z_r"][idx, j],
                    },
                )
                w.write_many(full[f"exc/{c}"].topic, lt(idx), exc)
                df = full[f"df/{c}"].enc.encode(
                    len(idx),
                    {
                        **_stamp(ts),
                        "step": idx,
                        "force": sim["force"][idx, j],
                        "force_slope": run.damping_Nspm,
                        "power_damper": sim["power_damper"][idx, j],
                        "power_dc": sim["power_dc"][idx, j],
                        "control_state.value": 2,
                    },
                )
                w.write_many(full[f"df/{c}"].topic, lt(idx) + 200_000, df)
            di = np.arange(((b0 + 499) // 500) * 500, b1, 500)
            w.write_many(full["diag"].topic, lt(di), full["diag"].enc.encode(len(di), {}))
        idx = sel(every_state)
        ts = sim["t"][idx]
        for c, j in corner_ids.items():
            m = states[c].enc.encode(
                len(idx),
                {
                    **_stamp(ts),
                    "step": idx,
                    "dt": dt,
                    "stroke": sim["stroke"][idx, j],
                    "stroke_velocity": sim["stroke_velocity"][idx, j],
                    "force": sim["force"][idx, j],
                    "force_slope": run.damping_Nspm,
                    "power_damper": sim["power_damper"][idx, j],
                    "power_dc": sim["power_dc"][idx, j],
                    "dc_bus_voltage": 48.0,
                    "dc_bus_current": sim["power_dc"][idx, j] / 48.0,
                    "pump_speed": np.abs(sim["stroke_velocity"][idx, j]) / tau,
                    "eta_t": run.eta_regen,
                    "energy_damper": e_d[idx, j],
                    "energy_dc": e_dc[idx, j],
                    "temperature_winding": 60.0,
                },
            )
            w.write_many(states[c].topic, lt(idx) + 300_000, m)
        w.write_many(
            vstate.topic,
            lt(idx) + 400_000,
            vstate.enc.encode(
                len(idx),
                {
                    **_stamp(ts),
                    "step": idx,
                    "dt": dt,
                    "speed": speed,
                    "distance": speed * ts,
                    "heave_acceleration": a_s_aa[idx].mean(axis=1),
                    "body_position": sim["z_s"][idx],
                    "body_acceleration": a_s_aa[idx],
                    "hub_position": sim["z_u"][idx],
                    "hub_velocity": sim["v_u"][idx],
                    "hub_acceleration": a_u_aa[idx],
                    "road_height": sim["z_r"][idx],
                    "stroke": sim["stroke"][idx],
                    "stroke_velocity": sim["stroke_velocity"][idx],
                    "damper_force": sim["force"][idx],
                    "tyre_force": sim["tyre_force"][idx],
                    "tyre_contact": np.ones((len(idx), 4), dtype=bool),
                    "real_time_factor": 1.0,
                },
            ),
        )
        idx = sel(every_axle)
        for k, a in enumerate(T.AXLES):
            jl, jr = 2 * k, 2 * k + 1
            pl, pr = sim["power_dc"][idx, jl], sim["power_dc"][idx, jr]
            el, er = e_dc[idx, jl], e_dc[idx, jr]
            ed = e_d[idx, jl] + e_d[idx, jr]
            m = axles[a].enc.encode(
                len(idx),
                {
                    **_stamp(sim["t"][idx]),
                    "power_left": pl,
                    "power_right": pr,
                    "power_sum": pl + pr,
                    "energy_left": el,
                    "energy_right": er,
                    "energy_sum": el + er,
                    "power_damper_sum": sim["power_damper"][idx, jl] + sim["power_damper"][idx, jr],
                    "energy_damper_sum": ed,
                    "eta_g": np.where(ed > 0, (el + er) / np.maximum(ed, 1e-12), np.nan),
                    "state_left.value": 2,
                    "state_right.value": 2,
                },
            )
            w.write_many(axles[a].topic, lt(idx) + 500_000, m)
        idx = sel(every_batt)
        p_tot = sim["power_dc"][idx].sum(axis=1)
        m = battery.enc.encode(
            len(idx),
            {**_stamp(sim["t"][idx]), "voltage": 48.0, "current": p_tot / 48.0, "percentage": 0.6, "present": True},
        )
        w.write_many(battery.topic, lt(idx) + 600_000, m)
        for k_f, active in ((n // 3, True), (2 * n // 3, False)):
            if b0 <= k_f < b1:
                idx = np.array([k_f])
                m = faults.enc.encode(
                    1,
                    {
                        **_stamp(sim["t"][idx]),
                        "corner.id": 3,
                        "code": 1,
                        "severity": 1,
                        "active": active,
                        "value": 181.0 if active else 170.0,
                        "threshold": 180.0,
                    },
                )
                w.write_many(faults.topic, lt(idx) + 700_000, m)
    if run.parameter_events:
        _write_parameter_events(w, run.parameter_events)
    w.close()
    k_u = np.array([veh.front.k_u_Npm] * 2 + [veh.rear.k_u_Npm] * 2)
    return {
        "G_r": G_r,
        "road_class": run.road_class if isinstance(run.road_class, str) else None,
        "speed_mps": speed,
        "power_suspension_mean_W": dict(zip(T.CORNERS, sim["power_damper"].mean(axis=0).tolist(), strict=True)),
        "power_regen_mean_W": dict(zip(T.CORNERS, sim["power_dc"].mean(axis=0).tolist(), strict=True)),
        "power_suspension_theory_W": dict(zip(T.CORNERS, (np.pi**2 * G_r * speed * k_u).tolist(), strict=True)),
        "eta_g": run.eta_regen,
    }
