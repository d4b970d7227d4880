"""Road-test analysis of a bag (thesis §6.3, MODEL.md §2 and §4).

Per corner and axle: mean regenerated power, energy, mechanical suspension
power and the conversion efficiency η_g = P_g/P_d; the 1-DOF body model of
Eq. 6.14 driven by the measured hub acceleration (20 Hz low-pass, bias removed)
against the measured body acceleration, with fit quality; ``G_r`` and the ISO
class from the mean suspension power (Eq. 2.43 inverted); ISO 2631 comfort and
road holding; the CO₂ estimate (Eq. 2.47); operating points on the force–speed
plane; a fault timeline.

Where the signals come from is a :class:`TopicMapping`: the default one reads
the topics of ``regen-suspension up``; a YAML file can point any signal at other
topics and fields (``sensor_msgs/Imu`` accelerometers, a stroke sensor, ...).
The metrics themselves are :mod:`regen_suspension.physics.metrics`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from regen_suspension import topics as T
from regen_suspension.bags.params import parameter_changes
from regen_suspension.bags.reader import Bag, BagError
from regen_suspension.config import load_yaml
from regen_suspension.errors import ConfigError
from regen_suspension.faults import FAULT_NAMES

__all__ = [
    "FAULT_NAMES",
    "AnalysisResult",
    "Signal",
    "TopicMapping",
    "analyze_bag",
    "default_mapping",
    "load_mapping",
    "one_dof_body_model",
]

CORNER_SIGNALS = (
    "power_regen",
    "energy_regen",
    "power_suspension",
    "energy_suspension",
    "force",
    "stroke",
    "stroke_velocity",
    "body_acceleration",
    "hub_acceleration",
    "hub_position",
    "road_height",
    "tyre_force",
    "eta_t",
)
LOWPASS_HZ = 20.0  # §6.3 pre-processing


@dataclass(frozen=True)
class Signal:
    """Where one signal lives: ``topic``, dotted ``field`` (``name[i]`` picks an array element), ``scale``/``offset``."""

    topic: str
    field: str
    scale: float = 1.0
    offset: float = 0.0

    @property
    def base(self) -> str:
        """Field path without the element index."""
        return self.field.split("[")[0]

    @property
    def index(self) -> int | None:
        """Array element, if any."""
        if "[" in self.field:
            return int(self.field.split("[")[1].rstrip("]"))
        return None


@dataclass
class TopicMapping:
    """Signals of a run: per corner, per axle, speed, battery and faults."""

    corners: dict[str, dict[str, Signal]] = field(default_factory=dict)
    # used instead of the corner signal of the same name when their topic is in the bag
    preferred: dict[str, dict[str, Signal]] = field(default_factory=dict)
    corner_axle: dict[str, str] = field(default_factory=dict)
    axles: dict[str, dict[str, Signal]] = field(default_factory=dict)
    speed: Signal | float | None = None
    battery: dict[str, Signal] = field(default_factory=dict)
    faults_topic: str | None = None
    vehicle: dict[str, dict[str, float]] = field(default_factory=dict)
    source: str = "default (regen-suspension up topics)"
    time: str = "header"  # "header": header.stamp (sim time) where a message has one; "log": receive time


def default_mapping() -> TopicMapping:
    """Signals of a bag recorded from ``regen-suspension up`` (names from :mod:`regen_suspension.topics`)."""
    m = TopicMapping()
    for i, c in enumerate(T.CORNERS):
        st = T.corner_topic(c, T.CORNER_STATE)
        m.corners[c] = {
            "power_regen": Signal(st, "power_dc"),
            "energy_regen": Signal(st, "energy_dc"),
            "power_suspension": Signal(st, "power_damper"),
            "energy_suspension": Signal(st, "energy_damper"),
            "force": Signal(st, "force"),
            "eta_t": Signal(st, "eta_t"),
            "stroke": Signal(T.VEHICLE_STATE, f"stroke[{i}]"),
            "stroke_velocity": Signal(T.VEHICLE_STATE, f"stroke_velocity[{i}]"),
            "body_acceleration": Signal(T.VEHICLE_STATE, f"body_acceleration[{i}]"),
            "hub_acceleration": Signal(T.VEHICLE_STATE, f"hub_acceleration[{i}]"),
            "hub_position": Signal(T.VEHICLE_STATE, f"hub_position[{i}]"),
            "road_height": Signal(T.VEHICLE_STATE, f"road_height[{i}]"),
        }
        m.corner_axle[c] = "front" if i < 2 else "rear"
        # the per-step excitation (every vehicle step, 500 Hz) beats the 100 Hz vehicle state for the
        # 1-DOF model: point samples at 100 Hz alias the hub acceleration
        ex = T.corner_topic(c, T.EXCITATION)
        m.preferred[c] = {
            "body_acceleration": Signal(ex, "body_acceleration"),
            "hub_acceleration": Signal(ex, "hub_acceleration"),
            "stroke": Signal(ex, "stroke"),
            "stroke_velocity": Signal(ex, "stroke_velocity"),
        }
    for a in T.AXLES:
        topic = f"/{a}/{T.AXLE_POWER}"
        m.axles[a] = {
            "power": Signal(topic, "power_sum"),
            "energy": Signal(topic, "energy_sum"),
            "power_suspension": Signal(topic, "power_damper_sum"),
            "energy_suspension": Signal(topic, "energy_damper_sum"),
        }
    m.speed = Signal(T.VEHICLE_STATE, "speed")
    m.battery = {"voltage": Signal(T.VEHICLE_BATTERY, "voltage"), "current": Signal(T.VEHICLE_BATTERY, "current")}
    m.faults_topic = T.FAULTS
    return m


def _signal(spec: Any, key: str, src: str) -> Signal:
    if not isinstance(spec, dict) or "topic" not in spec or "field" not in spec:
        raise ConfigError("expected a mapping with 'topic' and 'field' (optional 'scale', 'offset')", key, src)
    try:
        sig = Signal(
            str(spec["topic"]), str(spec["field"]), float(spec.get("scale", 1.0)), float(spec.get("offset", 0.0))
        )
    except (TypeError, ValueError):
        raise ConfigError("scale and offset must be numbers", key, src) from None
    if not (math.isfinite(sig.scale) and math.isfinite(sig.offset)):
        raise ConfigError("scale and offset must be finite", key, src)
    return sig


_VEHICLE_KEYS = ("m_s_kg", "m_u_kg", "k_s_Npm", "k_u_Npm")


def _positive(v: Any, key: str, src: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"expected a number, got {v!r}", key, src)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"must be finite and > 0, got {v!r}", key, src)
    return float(v)


def load_mapping(path: str | os.PathLike[str]) -> TopicMapping:
    """Read a topic-mapping YAML file (format in the README, section "Bags").

    Top-level keys: ``corners`` (corner -> signal -> {topic, field, scale, offset},
    plus ``axle: front|rear``), ``axles`` (axle -> signal), ``speed`` (a signal or a
    number in m/s), ``battery`` (voltage/current signals), ``faults`` (topic),
    ``vehicle`` (front/rear overrides of ``m_s_kg``, ``m_u_kg``, ``k_s_Npm``, ``k_u_Npm``),
    ``time`` (``header``, the default: the messages' header stamps, sim time on the vehicle's
    graph, whatever the real-time factor of the recording; ``log``: the receive times).
    """
    src = str(path)
    data = load_yaml(path)
    known = {"corners", "axles", "speed", "battery", "faults", "vehicle", "time"}
    for k in data:
        if k not in known:
            raise ConfigError(f"unknown key (expected {', '.join(sorted(known))})", str(k), src)
    m = TopicMapping(source=src, time=str(data.get("time", TopicMapping.time)))
    if m.time not in ("log", "header"):
        raise ConfigError("time must be 'log' (receive time) or 'header' (header.stamp)", "time", src)
    corners = data.get("corners") or {}
    if not isinstance(corners, dict) or not corners:
        raise ConfigError("at least one corner is needed", "corners", src)
    for c, sigs in corners.items():
        if not isinstance(sigs, dict):
            raise ConfigError("expected a mapping of signals", f"corners.{c}", src)
        axle = str(sigs.get("axle", "front" if str(c).startswith("f") else "rear"))
        if axle not in ("front", "rear"):
            raise ConfigError("axle must be front or rear", f"corners.{c}.axle", src)
        m.corner_axle[str(c)] = axle
        m.corners[str(c)] = {}
        for name, spec in sigs.items():
            if name == "axle":
                continue
            if name not in CORNER_SIGNALS:
                raise ConfigError(f"unknown signal (expected {', '.join(CORNER_SIGNALS)})", f"corners.{c}.{name}", src)
            m.corners[str(c)][name] = _signal(spec, f"corners.{c}.{name}", src)
    axles = data.get("axles") or {}
    if not isinstance(axles, dict):
        raise ConfigError("expected a mapping of axles", "axles", src)
    for a, sigs in axles.items():
        if not isinstance(sigs, dict | None):
            raise ConfigError("expected a mapping of signals", f"axles.{a}", src)
        m.axles[str(a)] = {n: _signal(s, f"axles.{a}.{n}", src) for n, s in (sigs or {}).items()}
    sp = data.get("speed")
    if isinstance(sp, int | float) and not isinstance(sp, bool):
        if not (math.isfinite(sp) and sp > 0):
            raise ConfigError("speed must be finite and > 0 m/s", "speed", src)
        m.speed = float(sp)
    elif sp is not None:
        m.speed = _signal(sp, "speed", src)
    battery = data.get("battery") or {}
    if not isinstance(battery, dict):
        raise ConfigError("expected a mapping of signals", "battery", src)
    m.battery = {n: _signal(s, f"battery.{n}", src) for n, s in battery.items()}
    f = data.get("faults")
    m.faults_topic = str(f["topic"]) if isinstance(f, dict) and "topic" in f else (str(f) if f else None)
    vehicle = data.get("vehicle") or {}
    if not isinstance(vehicle, dict):
        raise ConfigError("expected front/rear mappings of quarter-car values", "vehicle", src)
    for axle, vals in vehicle.items():
        if axle not in ("front", "rear") or not isinstance(vals, dict):
            raise ConfigError("expected front/rear mappings of quarter-car values", f"vehicle.{axle}", src)
        for k in vals:
            if k not in _VEHICLE_KEYS:
                raise ConfigError(f"unknown key (expected {', '.join(_VEHICLE_KEYS)})", f"vehicle.{axle}.{k}", src)
        # the same check as a --vehicle file: masses and stiffnesses are positive and finite
        m.vehicle[axle] = {str(k): _positive(v, f"vehicle.{axle}.{k}", src) for k, v in vals.items()}
    return m


@dataclass
class Series:
    """A time series: times [s since bag start] and values."""

    t: np.ndarray
    v: np.ndarray

    @property
    def fs(self) -> float:
        """Median sample rate [Hz]."""
        if self.t.size < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.t)))


@dataclass
class AnalysisResult:
    """Everything the report shows; :meth:`to_json` is the JSON document."""

    summary: dict[str, Any]
    corners: dict[str, dict[str, Any]]
    axles: dict[str, dict[str, Any]]
    faults: list[dict[str, Any]]
    series: dict[str, dict[str, Series]]
    model: dict[str, dict[str, np.ndarray]]
    warnings: list[str]
    #: parameters set while the bag recorded (``/parameter_events``): the statistics mix the settings
    parameter_changes: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Plain-data results (keys ``road_class``, ``G_r``, ``corners.<c>.power_regen_mean_W``, ...)."""

        def clean(x: Any) -> Any:
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, list | tuple):
                return [clean(v) for v in x]
            if isinstance(x, np.generic):
                x = x.item()
            if isinstance(x, float) and not math.isfinite(x):
                return None
            return x

        return clean(
            {
                **self.summary,
                "corners": self.corners,
                "axles": self.axles,
                "faults": self.faults,
                "parameter_changes": self.parameter_changes,
                "warnings": self.warnings,
            }
        )


def _load(
    bag: Bag, mapping: TopicMapping
) -> tuple[dict[str, dict[str, Series]], dict[str, dict[str, Series]], dict[str, Series], list[str], int, bool]:
    """Signals of the mapping as series on one time base (the last value: header stamps used)."""
    warnings: list[str] = []
    wanted: dict[str, set[str]] = {}
    all_sigs: list[Signal] = []
    if mapping.preferred:
        corners_map = {c: dict(sigs) for c, sigs in mapping.corners.items()}
        for c, prefs in mapping.preferred.items():
            for name, sig in prefs.items():
                if sig.topic in bag.topics and c in corners_map:
                    corners_map[c][name] = sig
        mapping = TopicMapping(**{**mapping.__dict__, "corners": corners_map, "preferred": {}})
    for sigs in [*mapping.corners.values(), *mapping.axles.values(), mapping.battery]:
        all_sigs.extend(sigs.values())
    if isinstance(mapping.speed, Signal):
        all_sigs.append(mapping.speed)
    for s in all_sigs:
        if s.topic not in bag.topics:
            continue
        known = dict(bag.fields(s.topic))
        if s.base not in known:
            raise BagError(f"mapping {mapping.source}: {s.topic} has no field {s.field!r}")
        wanted.setdefault(s.topic, set()).add(s.base)
    stamped = set()
    if mapping.time == "header":
        for topic, fields in wanted.items():
            known = dict(bag.fields(topic))
            if "header.stamp.sec" in known and "header.stamp.nanosec" in known:
                fields.update(("header.stamp.sec", "header.stamp.nanosec"))
                stamped.add(topic)
    data = bag.read_topics({t: sorted(f) for t, f in wanted.items()})
    stamps: dict[str, np.ndarray] = {}
    for topic in stamped:
        d = data[topic]
        sec, nsec = d.pop("header.stamp.sec"), d.pop("header.stamp.nanosec")
        stamps[topic] = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
        del sec, nsec
    # one time base: header stamps only if every topic read has them set (not all equal); a mix of
    # stamps and receive times would put two clocks (sim and wall) on one axis
    unset = sorted(t for t, ns in stamps.items() if ns.size > 1 and not np.any(np.diff(ns) > 0))
    unstamped = sorted(set(data) - stamped)
    use_header = bool(stamps) and not unset and not unstamped
    if stamps and not use_header:
        why = (
            f"{', '.join(unstamped)} {'has' if len(unstamped) == 1 else 'have'} no header"
            if unstamped
            else f"the header stamps of {', '.join(unset)} are not set"
        )
        warnings.append(f"{why}: receive times used for every topic (one time base)")
    for topic, d in data.items():
        d["time_ns"] = stamps[topic] if use_header else d["log_time"]
    firsts = [int(d["time_ns"][0]) for d in data.values() if d["time_ns"].size]
    t0 = min(firsts) if firsts else 0

    def series(s: Signal) -> Series | None:
        if s.topic not in data:
            return None
        d = data[s.topic]
        v = d[s.base]
        if s.index is not None:
            if v.ndim != 2 or s.index >= v.shape[1]:
                raise BagError(f"mapping {mapping.source}: {s.topic} {s.field!r}: index out of range")
            v = v[:, s.index]
        if v.ndim != 1 or v.dtype == object:
            raise BagError(f"mapping {mapping.source}: {s.topic} {s.field!r} is not a numeric scalar")
        t = (d["time_ns"] - t0) * 1e-9
        order = np.argsort(t, kind="stable")
        return Series(t[order], (v.astype(float) * s.scale + s.offset)[order])

    corners: dict[str, dict[str, Series]] = {}
    for c, sigs in mapping.corners.items():
        corners[c] = {}
        for name, s in sigs.items():
            ser = series(s)
            if ser is not None and ser.t.size:
                corners[c][name] = ser
    axles = {
        a: {n: ser for n, s in sigs.items() if (ser := series(s)) is not None and ser.t.size}
        for a, sigs in mapping.axles.items()
    }
    other: dict[str, Series] = {}
    if isinstance(mapping.speed, Signal):
        sp = series(mapping.speed)
        if sp is not None and sp.t.size:
            other["speed"] = sp
    for n, s in mapping.battery.items():
        ser = series(s)
        if ser is not None and ser.t.size:
            other[f"battery_{n}"] = ser
    missing = sorted({s.topic for s in all_sigs if s.topic not in bag.topics})
    if missing:
        warnings.append(f"topics not in the bag (signals skipped): {', '.join(missing)}")
    return corners, axles, other, warnings, t0, use_header


def _uniform(s: Series, fs: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    fs = fs or s.fs
    if not (fs > 0 and math.isfinite(fs)) or s.t.size < 4:
        return s.t, s.v, float("nan")
    t = np.arange(s.t[0], s.t[-1], 1.0 / fs)
    return t, np.interp(t, s.t, s.v), fs


def _mean_power(power: Series | None, energy: Series | None) -> tuple[float, float, float]:
    """(mean power [W], energy [J], duration [s]) preferring the cumulative energy counter."""
    if energy is not None and energy.t.size >= 2 and energy.t[-1] > energy.t[0]:
        e = float(energy.v[-1] - energy.v[0])
        d = float(energy.t[-1] - energy.t[0])
        return e / d, e, d
    if power is not None and power.t.size >= 2:
        d = float(power.t[-1] - power.t[0])
        return float(np.mean(power.v)), float(np.mean(power.v)) * d, d
    return float("nan"), float("nan"), float("nan")


def _lowpass(x: np.ndarray, fs: float, fc: float = LOWPASS_HZ) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    if fc >= 0.45 * fs or x.size < 30:
        return x - np.mean(x)
    sos = butter(4, fc, fs=fs, output="sos")
    y = sosfiltfilt(sos, x)
    return np.asarray(y - np.mean(y))  # bias removal (§6.3)


def one_dof_body_model(a_hub: np.ndarray, fs: float, m_s: float, k_s: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """Body acceleration and stroke of Eq. 6.14 driven by hub acceleration.

    ``m_s·z̈_s + k_s·x + c·ẋ = 0`` with ``x = z_s − z_u``, i.e. ``m_s·(ẍ + z̈_u) + c·ẋ + k_s·x = 0``:
    ``A_s/A_u = (c·s + k_s)/(m_s·s² + c·s + k_s)``, ``X/A_u = −m_s/(m_s·s² + c·s + k_s)``
    (bilinear discretisation at ``fs``; relative coordinates, so no double integration drifts).
    """
    from scipy.signal import bilinear, lfilter

    den = [m_s, c, k_s]
    b, a = bilinear([c, k_s], den, fs)
    a_s = lfilter(b, a, a_hub)
    b2, a2 = bilinear([-m_s], den, fs)
    x = lfilter(b2, a2, a_hub)
    return np.asarray(a_s), np.asarray(x)


def _fit(meas: np.ndarray, model: np.ndarray) -> dict[str, float]:
    err = meas - model
    sst = float(np.sum((meas - meas.mean()) ** 2))
    r2 = 1.0 - float(np.sum(err**2)) / sst if sst > 0 else float("nan")
    rms = float(np.sqrt(np.mean(meas**2)))
    corr = float(np.corrcoef(meas, model)[0, 1]) if meas.std() > 0 and model.std() > 0 else float("nan")
    return {"r2": r2, "nrmse": float(np.sqrt(np.mean(err**2))) / rms if rms > 0 else float("nan"), "correlation": corr}


def _peak_hz(x: np.ndarray, fs: float, f_max: float = 5.0) -> float:
    from scipy.signal import welch

    if x.size < 256:
        return float("nan")
    f, p = welch(x, fs=fs, nperseg=min(x.size, int(fs * 20)))
    sel = (f > 0.3) & (f < f_max)
    return float(f[sel][np.argmax(p[sel])]) if sel.any() else float("nan")


def analyze_bag(
    bag: Bag,
    mapping: TopicMapping | None = None,
    *,
    vehicle_config: str = "vehicle",
    skip_s: float = 0.0,
) -> AnalysisResult:
    """Run the road-test analysis on an open bag.

    Parameters
    ----------
    mapping
        Where the signals are (default: the ``up`` topics).
    vehicle_config
        Quarter-car parameters (``config/vehicle.yaml``), overridable per axle in the mapping.
    skip_s
        Leading seconds left out (start-up transient).
    """
    from regen_suspension.physics import metrics
    from regen_suspension.physics.road import classify_G_r
    from regen_suspension.physics.vehicle import load_vehicle_config

    mapping = mapping or default_mapping()
    veh = load_vehicle_config(vehicle_config)
    params = {}
    for axle in ("front", "rear"):
        p = getattr(veh, axle)
        base = {"m_s_kg": p.m_s_kg, "m_u_kg": p.m_u_kg, "k_s_Npm": p.k_s_Npm, "k_u_Npm": p.k_u_Npm}
        base.update(mapping.vehicle.get(axle, {}))
        params[axle] = base
    corners_s, axles_s, other, warnings, t0_ns, use_header = _load(bag, mapping)
    if skip_s > 0:

        def cut(s: Series) -> Series:
            keep = s.t >= skip_s
            return Series(s.t[keep], s.v[keep])

        corners_s = {c: {k: cut(v) for k, v in d.items()} for c, d in corners_s.items()}
        axles_s = {a: {k: cut(v) for k, v in d.items()} for a, d in axles_s.items()}
        other = {k: cut(v) for k, v in other.items()}
    if not any(corners_s.values()):
        raise BagError(
            f"no corner signal of the mapping ({mapping.source}) is in {bag.path}; "
            "give a topic-mapping file with --mapping"
        )
    if isinstance(mapping.speed, float):
        speed = mapping.speed
    elif "speed" in other:
        speed = float(np.mean(other["speed"].v))
    else:
        speed = float("nan")
        warnings.append("no vehicle speed: G_r, class and CO₂ need it (add 'speed' to the mapping)")
    spans = [(x.t[0], x.t[-1]) for d in corners_s.values() for x in d.values() if x.t.size]
    duration = (max(b for _, b in spans) - min(a for a, _ in spans)) if spans else 0.0
    corners: dict[str, dict[str, Any]] = {}
    model: dict[str, dict[str, np.ndarray]] = {}
    g = veh.gravity_mps2
    for c, s in corners_s.items():
        p = params[mapping.corner_axle.get(c, "front")]
        r: dict[str, Any] = {"axle": mapping.corner_axle.get(c, "front")}
        p_g, e_g, _ = _mean_power(s.get("power_regen"), s.get("energy_regen"))
        p_d, e_d, _ = _mean_power(s.get("power_suspension"), s.get("energy_suspension"))
        derived = False
        fs_model = float("nan")
        if not math.isfinite(p_d) and "body_acceleration" in s and "stroke" in s:
            # P_d = F_d·ẋ with F_d = −m_s·z̈_s − k_s·x (Eq. 6.14), ẋ from the stroke sensor
            t, x, fs = _uniform(s["stroke"])
            a_b = np.interp(t, s["body_acceleration"].t, s["body_acceleration"].v)
            # bias removed but no low-pass here: the power above 20 Hz is part of P_d
            x_c = x - np.mean(x)
            v = (
                np.gradient(x_c, 1.0 / fs)
                if "stroke_velocity" not in s
                else np.interp(t, s["stroke_velocity"].t, s["stroke_velocity"].v)
            )
            f_d = -p["m_s_kg"] * (a_b - np.mean(a_b)) - p["k_s_Npm"] * x_c
            p_d = float(np.mean(f_d * v))
            e_d = p_d * (t[-1] - t[0])
            derived = True
        r["power_regen_mean_W"] = p_g
        r["energy_regen_J"] = e_g
        r["power_suspension_mean_W"] = p_d
        r["energy_suspension_J"] = e_d
        r["power_suspension_source"] = "1-DOF from body acceleration and stroke (Eq. 6.14)" if derived else "measured"
        r["eta_g"] = p_g / p_d if math.isfinite(p_g) and math.isfinite(p_d) and p_d > 0 else float("nan")
        if math.isfinite(p_d) and p_d > 0 and math.isfinite(speed) and speed > 0:
            G_r, cls = metrics.identify_road(p_d, speed, p["k_u_Npm"])
            r["G_r"] = G_r
            r["road_class"] = cls
            r["power_suspension_theory_W"] = float(metrics.damper_power_estimate(G_r, speed, p["k_u_Npm"]))
        # damping estimate for the 1-DOF model: least squares F = c·v, else P_d / mean(v²)
        c_eff = float("nan")
        if "force" in s and "stroke_velocity" in s:
            v_at = np.interp(s["force"].t, s["stroke_velocity"].t, s["stroke_velocity"].v)
            den = float(np.sum(v_at**2))
            c_eff = float(np.sum(s["force"].v * v_at)) / den if den > 0 else float("nan")
        elif "stroke_velocity" in s and math.isfinite(p_d):
            c_eff = p_d / float(np.mean(s["stroke_velocity"].v ** 2))
        elif "stroke" in s and math.isfinite(p_d):
            t, x, fs = _uniform(s["stroke"])
            c_eff = p_d / float(np.mean(np.gradient(_lowpass(x, fs), 1.0 / fs) ** 2))
        r["damping_estimate_Nspm"] = c_eff
        if "body_acceleration" in s:
            t, a_b, fs = _uniform(s["body_acceleration"])
            if math.isfinite(fs):
                r["comfort_aw_rms_mps2"] = float(metrics.weighted_rms(a_b, fs, settle_s=min(2.0, 0.1 * duration)))
                r["body_acceleration_rms_mps2"] = float(np.sqrt(np.mean(a_b**2)))
        if "hub_position" in s and "road_height" in s:
            zr = np.interp(s["hub_position"].t, s["road_height"].t, s["road_height"].v)
            eta = metrics.road_holding(s["hub_position"].v, zr, p["k_u_Npm"], p["m_s_kg"], p["m_u_kg"], g)
            r["road_holding_rms"] = float(metrics.road_holding_rms(eta))
            r["lift_off_fraction"] = float(metrics.lift_off_fraction(eta))
        elif "tyre_force" in s:
            eta = -s["tyre_force"].v / ((p["m_s_kg"] + p["m_u_kg"]) * g)
            r["road_holding_rms"] = float(metrics.road_holding_rms(eta))
            r["lift_off_fraction"] = float(metrics.lift_off_fraction(eta))
        if "stroke" in s:
            rms, peak = metrics.suspension_working_space(s["stroke"].v)
            r["stroke_rms_m"], r["stroke_peak_m"] = float(rms), float(peak)
        if "hub_acceleration" in s and "body_acceleration" in s and math.isfinite(c_eff) and c_eff > 0:
            t, a_u, fs_model = _uniform(s["hub_acceleration"])
            a_b = np.interp(t, s["body_acceleration"].t, s["body_acceleration"].v)
            a_u_f = _lowpass(a_u, fs_model)
            a_b_f = _lowpass(a_b, fs_model)
            a_model, x_model = one_dof_body_model(a_u_f, fs_model, p["m_s_kg"], p["k_s_Npm"], c_eff)
            settle = min(int(3.0 * fs_model), a_model.size // 4)
            fit = _fit(a_b_f[settle:], a_model[settle:])
            fit["resonance_measured_Hz"] = _peak_hz(a_b_f, fs_model)
            fit["resonance_model_Hz"] = _peak_hz(a_model, fs_model)
            fit["natural_frequency_Hz"] = math.sqrt(p["k_s_Npm"] / p["m_s_kg"]) / (2 * math.pi)
            if "stroke" in s:
                x_meas = np.interp(t, s["stroke"].t, s["stroke"].v)
                x_meas = _lowpass(x_meas, fs_model)
                fit["stroke_r2"] = _fit(x_meas[settle:], x_model[settle:] - x_model[settle:].mean())["r2"]
            r["one_dof_model"] = fit
            model[c] = {"t": t, "a_body_measured": a_b_f, "a_body_model": a_model, "a_hub": a_u_f}
        corners[c] = r
    axles: dict[str, dict[str, Any]] = {}
    for a in sorted({*mapping.corner_axle.values(), *axles_s}):
        s_a = axles_s.get(a, {})
        members = [c for c, ax in mapping.corner_axle.items() if ax == a and c in corners]
        p_g, e_g, _ = _mean_power(s_a.get("power"), s_a.get("energy"))
        p_d, e_d, _ = _mean_power(s_a.get("power_suspension"), s_a.get("energy_suspension"))
        if not math.isfinite(p_g) and members:
            p_g = float(np.nansum([corners[c]["power_regen_mean_W"] for c in members]))
            e_g = float(np.nansum([corners[c]["energy_regen_J"] for c in members]))
        if not math.isfinite(p_d) and members:
            p_d = float(np.nansum([corners[c]["power_suspension_mean_W"] for c in members]))
            e_d = float(np.nansum([corners[c]["energy_suspension_J"] for c in members]))
        axles[a] = {
            "corners": members,
            "power_regen_mean_W": p_g,
            "energy_regen_J": e_g,
            "power_suspension_mean_W": p_d,
            "energy_suspension_J": e_d,
            "eta_g": p_g / p_d if p_d and math.isfinite(p_d) and p_d > 0 else float("nan"),
        }
    # whole vehicle: G_r from the total suspension power over the total tyre stiffness (Eq. 2.43)
    with_pd = [
        c
        for c, r in corners.items()
        if math.isfinite(r["power_suspension_mean_W"]) and r["power_suspension_mean_W"] > 0
    ]
    summary: dict[str, Any] = {
        "bag": str(bag.path),
        "mapping": mapping.source,
        "duration_s": duration,
        "speed_mps": speed,
        "speed_kmh": speed * 3.6,
        "G_r": float("nan"),
        "road_class": None,
    }
    if with_pd and math.isfinite(speed) and speed > 0:
        pd_sum = sum(corners[c]["power_suspension_mean_W"] for c in with_pd)
        ku_sum = sum(params[mapping.corner_axle.get(c, "front")]["k_u_Npm"] for c in with_pd)
        G_r = pd_sum / (math.pi**2 * speed * ku_sum)
        summary["G_r"] = G_r
        summary["road_class"] = classify_G_r(G_r)
        summary["G_r_corners"] = {c: corners[c].get("G_r") for c in with_pd}
    pg_all = [r["power_regen_mean_W"] for r in corners.values() if math.isfinite(r["power_regen_mean_W"])]
    pd_all = [r["power_suspension_mean_W"] for r in corners.values() if math.isfinite(r["power_suspension_mean_W"])]
    summary["power_regen_total_W"] = float(sum(pg_all)) if pg_all else float("nan")
    summary["power_suspension_total_W"] = float(sum(pd_all)) if pd_all else float("nan")
    summary["eta_g"] = (
        summary["power_regen_total_W"] / summary["power_suspension_total_W"]
        if pg_all and pd_all and summary["power_suspension_total_W"] > 0
        else float("nan")
    )
    if pg_all and math.isfinite(speed) and speed > 0:
        summary["co2_saving_g_per_km"] = float(metrics.co2_saving(max(summary["power_regen_total_W"], 0.0), speed))
    if "battery_voltage" in other and "battery_current" in other:
        bv, bc = other["battery_voltage"], other["battery_current"]
        p_b = bv.v * np.interp(bv.t, bc.t, bc.v)
        summary["battery_power_mean_W"] = float(np.mean(p_b))
        summary["battery_voltage_mean_V"] = float(np.mean(bv.v))
    faults = _faults(bag, mapping, warnings, t0_ns, use_header)
    changes = parameter_changes(bag, t0_ns, use_header)
    if changes:
        names = sorted({f"{c['node']} {c['parameter']}" for c in changes})
        warnings.append(
            f"{len(changes)} parameter change(s) while recording ({', '.join(names[:4])}"
            f"{', ...' if len(names) > 4 else ''}): the statistics mix the settings before and after "
            "(table 'Parameters changed during the recording')"
        )
    series = {
        c: {k: v for k, v in s.items() if k in ("force", "stroke_velocity", "eta_t", "power_regen", "power_suspension")}
        for c, s in corners_s.items()
    }
    return AnalysisResult(summary, corners, axles, faults, series, model, warnings, changes)


def _faults(bag: Bag, mapping: TopicMapping, warnings: list[str], t0: int, use_header: bool) -> list[dict[str, Any]]:
    """The fault timeline, on the time base of the signals (``use_header``: header stamps)."""
    topic = mapping.faults_topic
    if not topic or topic not in bag.topics:
        return []
    fields = dict(bag.fields(topic))
    need = ["source", "corner.id", "code", "severity", "active", "value", "threshold", "message"]
    if not all(f in fields for f in need):
        warnings.append(f"{topic} is not regen_suspension_msgs/Fault: fault timeline skipped")
        return []
    header = use_header and "header.stamp.sec" in fields
    d = bag.read_fields(topic, need + (["header.stamp.sec", "header.stamp.nanosec"] if header else []))
    times = (
        d["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + d["header.stamp.nanosec"].astype(np.int64)
        if header
        else d["log_time"]
    )
    names = {i: c for i, c in enumerate(T.CORNERS)}
    out = []
    for i in range(d["log_time"].size):
        out.append(
            {
                "t_s": float((times[i] - t0) * 1e-9),
                "source": str(d["source"][i]),
                "corner": names.get(int(d["corner.id"][i]), "none"),
                "code": int(d["code"][i]),
                "name": FAULT_NAMES.get(int(d["code"][i]), f"CODE_{int(d['code'][i])}"),
                "severity": int(d["severity"][i]),
                "active": bool(d["active"][i]),
                "value": float(d["value"][i]),
                "threshold": float(d["threshold"][i]),
                "message": str(d["message"][i]),
            }
        )
    return out
