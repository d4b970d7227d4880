"""Sweep specs: the design-space study of ``regen-suspension study sweep``, validated and expanded.

A spec (YAML) names the model, the run settings and the factors; sampling is a
full grid or random / Latin-hypercube samples with a seed::

    model: quarter            # quarter (with corner: front|rear) or full
    corner: front
    duration_s: 10
    settle_s: 2
    sampling: grid            # or {random: N, seed: S} or {lhs: N, seed: S} with ranges [lo, hi]
    factors:
      calibration: [prototype, design]
      law: ["constant_ceq:5", "constant_ceq:20", "shunt:0.14", "skyhook:2000"]
      road_class: [C, D]
      speed_kmh: [35, 70]
      seed: [1, 2]

Factors (:data:`FACTORS`): ``calibration``, ``law`` (``MODE[:VALUE]`` as ``--law``),
``ceq_mA_per_rpm``, ``coefficient_Nspm``, ``shunt_resistance_ohm``,
``skyhook_gain_Nspm``, ``groundhook_gain_Nspm`` (the law's parameters, applied over the
law's own value), ``power_stage`` (``inverter``, or ``shunt``: a physical resistor
``shunt_resistance_ohm`` across the phases, the set-up of Fig. 2.14), ``road_class``,
``speed_kmh``, ``seed`` (road seed), ``duration_s``. A factor missing from
``factors`` takes its default (:data:`DEFAULTS`, or the top-level key of the same name).

Values: for ``grid`` a list, or for numbers ``{linspace: [lo, hi, n]}`` /
``{geomspace: [lo, hi, n]}``. For ``random``/``lhs`` a number factor is a range
``[lo, hi]`` (``{log: [lo, hi]}`` samples log-uniformly; ``seed`` is an integer range),
a list of words or ``{values: [...]}`` is a set to choose from (stratified by ``lhs``).

Every problem is found before anything runs and reported as one
:class:`~regen_suspension.errors.ConfigError` naming the key. Pure Python + numpy.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from regen_suspension.errors import ConfigError
from regen_suspension.plant.corner_unit import default_law

__all__ = [
    "DEFAULTS",
    "FACTORS",
    "MODELS",
    "SweepSpec",
    "Variant",
    "load_spec",
    "parse_spec",
]

MODELS: tuple[str, ...] = ("quarter", "full")
# factor -> kind: "cal", "law", "stage", "road" (words), "float" (> 0), "int" (>= 0)
FACTORS: dict[str, str] = {
    "calibration": "cal",
    "law": "law",
    "ceq_mA_per_rpm": "float0",
    "coefficient_Nspm": "float",
    "shunt_resistance_ohm": "float",
    "skyhook_gain_Nspm": "float",
    "groundhook_gain_Nspm": "float",
    "power_stage": "stage",
    "road_class": "road",
    "speed_kmh": "float",
    "seed": "int",
    "duration_s": "float",
}
# law parameter factors -> the corner's damping parameter (as on the ROS graph)
LAW_PARAMETER_FACTORS: dict[str, str] = {
    "ceq_mA_per_rpm": "damping.ceq",
    "coefficient_Nspm": "damping.coefficient",
    "shunt_resistance_ohm": "damping.shunt_resistance",
    "skyhook_gain_Nspm": "damping.skyhook_gain",
    "groundhook_gain_Nspm": "damping.groundhook_gain",
}
DEFAULTS: dict[str, Any] = {
    "calibration": "prototype",
    "law": default_law(),  # the corners' default (plant/corner_unit.py)
    "power_stage": "inverter",
    "road_class": "C",
    "speed_kmh": 35.0,
    "seed": 1,
    "duration_s": 10.0,
}
POWER_STAGES: tuple[str, ...] = ("inverter", "shunt")
_TOP_KEYS = {"model", "corner", "duration_s", "settle_s", "dt_s", "fidelity", "sampling", "factors", "title", "chunk"}
_TOP_KEYS |= set(FACTORS)


@dataclass(frozen=True)
class Variant:
    """One point of the design space: every factor's value (defaults filled in) and its index."""

    index: int
    values: dict[str, Any]

    def law_text(self) -> str:
        """The variant's law as ``MODE[:VALUE]`` with the parameter factors applied (for tables)."""
        from regen_suspension.plant.corner_unit import LAW_VALUE_PARAMETER

        mode = str(self.values["law"]).partition(":")[0].strip().lower()
        pname = LAW_VALUE_PARAMETER.get(mode)
        damping = self.damping()
        if self.values.get("power_stage") == "shunt":
            return f"shunt stage {damping['damping.shunt_resistance']:.3g} ohm"
        return f"{mode}:{damping[pname]:.4g}" if pname else mode

    def damping(self) -> dict[str, Any]:
        """Corner damping parameters (``damping.mode`` and values): the law, then the parameter factors."""
        from regen_suspension.plant.corner_unit import DAMPING_DEFAULTS, parse_law

        d = {**DAMPING_DEFAULTS, **parse_law(str(self.values["law"]))}
        for fac, pname in LAW_PARAMETER_FACTORS.items():
            if fac in self.values:
                d[pname] = float(self.values[fac])
        return d


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: run settings, the factors swept and the expanded variants."""

    model: str
    corner: str
    settle_s: float
    dt_s: float
    fidelity: str
    sampling: dict[str, Any]
    factors: dict[str, Any]
    swept: tuple[str, ...]
    variants: tuple[Variant, ...]
    source: str = ""
    title: str = ""
    chunk: int | None = None
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def n_corners(self) -> int:
        """Corners per variant (1 quarter car, 4 full car)."""
        return 1 if self.model == "quarter" else 4

    def canonical(self) -> dict[str, Any]:
        """What defines the results (hashed to guard a resume against another spec)."""
        return {
            "model": self.model,
            "corner": self.corner,
            "settle_s": self.settle_s,
            "dt_s": self.dt_s,
            "fidelity": self.fidelity,
            "variants": [v.values for v in self.variants],
        }

    def digest(self) -> str:
        """SHA-256 (16 hex digits) of :meth:`canonical`."""
        text = json.dumps(self.canonical(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def sim_seconds(self) -> float:
        """Simulated seconds of the whole sweep (for progress and ETA)."""
        return float(sum(float(v.values["duration_s"]) for v in self.variants))


def load_spec(path: str) -> SweepSpec:
    """Read and validate a sweep spec file (:class:`ConfigError` naming file and key)."""
    from regen_suspension.config import load_yaml

    return parse_spec(load_yaml(path), source=str(path))


def _err(message: str, key: str, source: str) -> ConfigError:
    return ConfigError(message, key=key, source=source or None)


def _is_num(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(float(v))


def _check_value(name: str, kind: str, v: Any, key: str, src: str) -> Any:
    """One factor value checked and normalised (float, int or word)."""
    from regen_suspension.plant.corner import CALIBRATIONS
    from regen_suspension.plant.corner_unit import parse_law
    from regen_suspension.plant.run import ROAD_CLASSES

    if kind in ("cal", "road", "stage", "law"):
        if not isinstance(v, str):
            raise _err(f"must be a word (string), got {v!r}", key, src)
        if kind == "cal" and v not in CALIBRATIONS:
            raise _err(f"unknown calibration {v!r} (known: {', '.join(CALIBRATIONS)})", key, src)
        if kind == "road" and v not in ROAD_CLASSES:
            raise _err(f"unknown ISO 8608 road class {v!r} (known: {', '.join(ROAD_CLASSES)})", key, src)
        if kind == "stage" and v not in POWER_STAGES:
            raise _err(f"unknown power stage {v!r} (known: {', '.join(POWER_STAGES)})", key, src)
        if kind == "law":
            try:
                parse_law(v)
            except ValueError as exc:
                raise _err(str(exc), key, src) from None
        return v
    if kind == "int":
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            raise _err(f"must be an integer, got {v!r}", key, src)
        if not 0 <= v <= 2**31 - 1:
            raise _err(f"must be in [0, 2^31 - 1], got {v!r}", key, src)
        return v
    if not _is_num(v):
        raise _err(f"must be a finite number, got {v!r}", key, src)
    f = float(v)
    lo = 0.0
    if (kind == "float0" and f < lo) or (kind == "float" and f <= lo):
        raise _err(f"must be {'>= 0' if kind == 'float0' else '> 0'}, got {v!r}", key, src)
    limits = {"speed_kmh": (1.0, 250.0), "duration_s": (0.05, 36000.0)}
    if name in limits and not limits[name][0] <= f <= limits[name][1]:
        raise _err(f"must be in [{limits[name][0]:g}, {limits[name][1]:g}], got {v!r}", key, src)
    return f


def _grid_values(name: str, kind: str, spec: Any, key: str, src: str) -> list[Any]:
    if isinstance(spec, Mapping):
        if len(spec) != 1 or next(iter(spec)) not in ("linspace", "geomspace", "values"):
            raise _err(
                "expected a list, {linspace: [lo, hi, n]}, {geomspace: [lo, hi, n]} or {values: [...]}", key, src
            )
        how, arg = next(iter(spec.items()))
        if how == "values":
            return _grid_values(name, kind, arg, f"{key}.values", src)
        if kind not in ("float", "float0"):
            raise _err(f"{how} needs a number factor, {name} is not one", key, src)
        if not (isinstance(arg, list) and len(arg) == 3 and all(_is_num(a) for a in arg)):
            raise _err(f"{how}: expected [lo, hi, n], got {arg!r}", key, src)
        lo, hi, n = float(arg[0]), float(arg[1]), arg[2]
        if not (isinstance(n, int) and n >= 1):
            raise _err(f"{how}: n must be an integer >= 1, got {n!r}", key, src)
        if not lo < hi and n > 1:
            raise _err(f"{how}: empty range [{lo:g}, {hi:g}] (need lo < hi)", key, src)
        if how == "geomspace" and lo <= 0:
            raise _err(f"geomspace: needs lo > 0, got {lo:g}", key, src)
        grid = np.geomspace(lo, hi, n) if how == "geomspace" else np.linspace(lo, hi, n)
        return [_check_value(name, kind, float(round(g, 12)), key, src) for g in grid]
    if not isinstance(spec, list):
        spec = [spec]
    if not spec:
        raise _err("empty list of values", key, src)
    vals = [_check_value(name, kind, v, f"{key}[{i}]", src) for i, v in enumerate(spec)]
    if len(set(map(repr, vals))) != len(vals):
        raise _err(f"repeated values in {spec!r}", key, src)
    return vals


@dataclass(frozen=True)
class _Axis:
    """A factor for random/LHS sampling: a continuous range or a finite set."""

    name: str
    kind: str
    choices: list[Any] | None = None
    lo: float = 0.0
    hi: float = 0.0
    log: bool = False

    def draw(self, u: float) -> Any:
        """The value at quantile ``u`` in [0, 1)."""
        if self.choices is not None:
            return self.choices[min(int(u * len(self.choices)), len(self.choices) - 1)]
        if self.kind == "int":
            return int(min(self.lo + math.floor(u * (self.hi - self.lo + 1)), self.hi))
        if self.log:
            return float(math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + u * (self.hi - self.lo))


def _sample_axis(name: str, kind: str, spec: Any, key: str, src: str) -> _Axis:
    numeric = kind in ("float", "float0", "int")
    if isinstance(spec, Mapping):
        if len(spec) == 1 and "values" in spec:
            return _Axis(name, kind, choices=_grid_values(name, kind, spec["values"], f"{key}.values", src))
        if len(spec) == 1 and "log" in spec and numeric and kind != "int":
            ax = _sample_axis(name, kind, spec["log"], f"{key}.log", src)
            if ax.lo <= 0:
                raise _err(f"log range needs lo > 0, got {ax.lo:g}", key, src)
            return _Axis(name, kind, lo=ax.lo, hi=ax.hi, log=True)
        raise _err("expected [lo, hi], {log: [lo, hi]} or {values: [...]}", key, src)
    if not numeric:
        return _Axis(name, kind, choices=_grid_values(name, kind, spec, key, src))
    if not isinstance(spec, list) or len(spec) != 2:
        raise _err(f"random/lhs sampling needs a range [lo, hi] (or {{values: [...]}}), got {spec!r}", key, src)
    lo = _check_value(name, kind, spec[0], f"{key}[0]", src)
    hi = _check_value(name, kind, spec[1], f"{key}[1]", src)
    if not lo < hi:
        raise _err(f"empty range [{lo:g}, {hi:g}] (need lo < hi)", key, src)
    return _Axis(name, kind, lo=float(lo), hi=float(hi))


def _sampling(raw: Any, src: str) -> dict[str, Any]:
    if raw is None or raw == "grid":
        return {"method": "grid"}
    if isinstance(raw, Mapping):
        methods = [m for m in ("random", "lhs") if m in raw]
        extra = set(raw) - {"random", "lhs", "seed"}
        if len(methods) != 1 or extra:
            raise _err("expected grid, {random: N, seed: S} or {lhs: N, seed: S}", "sampling", src)
        m = methods[0]
        n, seed = raw[m], raw.get("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise _err(f"must be an integer >= 1, got {n!r}", f"sampling.{m}", src)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise _err(f"must be an integer >= 0, got {seed!r}", "sampling.seed", src)
        return {"method": m, "n": n, "seed": seed}
    raise _err(f"expected grid, {{random: N, seed: S}} or {{lhs: N, seed: S}}, got {raw!r}", "sampling", src)


def parse_spec(data: Mapping[str, Any], source: str = "") -> SweepSpec:
    """Validate a loaded spec mapping and expand its variants (see the module docstring).

    Raises
    ------
    ConfigError
        The first problem, naming the key (``factors.speed_kmh[1]``) and ``source``.
    """
    from regen_suspension.plant.corner import FIDELITIES

    src = source
    if not isinstance(data, Mapping):
        raise _err("a sweep spec must be a mapping", "spec", src)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise _err(f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})", unknown[0], src)
    model = data.get("model", "quarter")
    if model not in MODELS:
        raise _err(f"must be quarter or full, got {model!r}", "model", src)
    corner = data.get("corner", "front")
    if model == "quarter" and corner not in ("front", "rear"):
        raise _err(f"must be front or rear, got {corner!r}", "corner", src)
    if model == "full":
        if "corner" in data:
            raise _err("only for model: quarter (the full car has all four corners)", "corner", src)
        corner = "all"
    fidelity = data.get("fidelity", "fast")
    if fidelity not in FIDELITIES:
        raise _err(f"must be one of {', '.join(FIDELITIES)}, got {fidelity!r}", "fidelity", src)
    dt = data.get("dt_s", 0.002)
    if not _is_num(dt) or not 1e-4 <= float(dt) <= 0.01:
        raise _err(f"must be a number in [0.0001, 0.01] s, got {dt!r}", "dt_s", src)
    settle = data.get("settle_s", 2.0)
    if not _is_num(settle) or float(settle) < 0:
        raise _err(f"must be a number >= 0 s, got {settle!r}", "settle_s", src)
    chunk = data.get("chunk")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise _err(f"must be an integer >= 1, got {chunk!r}", "chunk", src)
    title = data.get("title", "")
    if not isinstance(title, str):
        raise _err(f"must be a string, got {title!r}", "title", src)
    factors = data.get("factors")
    if not isinstance(factors, Mapping) or not factors:
        raise _err("needs at least one factor (a mapping of factor: values)", "factors", src)
    bad = sorted(set(factors) - set(FACTORS))
    if bad:
        raise _err(f"unknown factor (known: {', '.join(FACTORS)})", f"factors.{bad[0]}", src)
    fixed: dict[str, Any] = {}
    for name, kind in FACTORS.items():
        if name in data:
            if name in factors:
                raise _err("given both at the top level and under factors", name, src)
            fixed[name] = _check_value(name, kind, data[name], name, src)
        elif name in DEFAULTS and name not in factors:
            fixed[name] = DEFAULTS[name]
    sampling = _sampling(data.get("sampling"), src)
    swept = tuple(factors)
    rows: list[dict[str, Any]] = []
    if sampling["method"] == "grid":
        lists = [_grid_values(n, FACTORS[n], factors[n], f"factors.{n}", src) for n in swept]
        for combo in itertools.product(*lists):
            rows.append({**fixed, **dict(zip(swept, combo, strict=True))})
    else:
        axes = [_sample_axis(n, FACTORS[n], factors[n], f"factors.{n}", src) for n in swept]
        rng = np.random.default_rng(sampling["seed"])
        n = sampling["n"]
        if sampling["method"] == "random":
            u = rng.random((n, len(axes)))
        else:
            # Latin hypercube: one sample in each of n strata per factor, strata shuffled per factor
            u = (np.stack([rng.permutation(n) for _ in axes], axis=1) + rng.random((n, len(axes)))) / n
        for i in range(n):
            rows.append({**fixed, **{ax.name: ax.draw(float(u[i, j])) for j, ax in enumerate(axes)}})
    variants: list[Variant] = []
    for i, values in enumerate(rows):
        values = {k: values[k] for k in FACTORS if k in values}
        v = Variant(i, values)
        if v.values.get("power_stage") == "shunt" and "shunt_resistance_ohm" not in v.values:
            mode = str(v.values["law"]).partition(":")
            if mode[0] != "shunt" or not mode[2]:
                raise _err("power_stage shunt needs shunt_resistance_ohm (or law shunt:R)", "power_stage", src)
        reason = _check_damping(v)
        if reason:
            raise _err(f"variant {i} ({_describe(v, swept)}): {reason}", "factors", src)
        if float(v.values["duration_s"]) <= float(settle):
            raise _err(f"must exceed settle_s ({float(settle):g} s), got {v.values['duration_s']!r}", "duration_s", src)
        variants.append(v)
    return SweepSpec(
        model=model,
        corner=corner,
        settle_s=float(settle),
        dt_s=float(dt),
        fidelity=str(fidelity),
        sampling=sampling,
        factors=dict(factors),
        swept=swept,
        variants=tuple(variants),
        source=src,
        title=title,
        chunk=chunk,
        raw=dict(data),
    )


def _check_damping(v: Variant) -> str | None:
    from regen_suspension.plant.corner_unit import check_damping

    return check_damping(v.damping())


def _describe(v: Variant, names: Sequence[str]) -> str:
    return ", ".join(f"{n}={v.values[n]}" for n in names)
