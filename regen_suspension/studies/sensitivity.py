"""One-at-a-time sensitivity of road η_g and comfort to the calibration parameters (``study sensitivity``).

The road figures rest on parameters that are fitted to bench numbers (the pump losses
of Table 6.2, the inverter loss) or assumed (machine inductance, conduction resistance,
piston friction, ambient). Each parameter of :data:`PARAMETERS` is moved to the low and
to the high end of a plausible range, one at a time, every other value at its
configured one; the same quarter-car ride (the plant's corner on the same seeded ISO
road, the default damping law) is run for each. The parameters are ranked by the
swing |X(high) - X(low)| of road η_g and of comfort (ISO 2631 a_w RMS). The ranges are
**assumed**: ±20 % for a fitted value (the fit's spread against the tolerances of its
targets), ±50 % for an assumed value, 0-50 °C for the ambient. The inverter-loss
attribution needs no extra run: its ends are the band of the base run
(:mod:`regen_suspension.studies.uncertainty`), comfort unchanged (the loss is behind
the current loop).

A parameter is changed in a copy of ``config/`` (``$REGEN_SUSPENSION_CONFIG_DIR``), so
the run builds its corner through the same loaders as every other run.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import yaml

__all__ = ["LOSS_SPLIT", "PARAMETERS", "Parameter", "plot_tornado", "run_sensitivity"]

#: name of the row of the inverter-loss attribution (from the base run's band)
LOSS_SPLIT = "loss split (t_sw vs k_Omega)"


class Parameter(NamedTuple):
    """A calibration parameter and its plausible range (assumed)."""

    name: str
    file: str  # config file name
    key: str  # dotted path under ``common``
    low: float  # factor (relative) or value (absolute)
    high: float
    relative: bool
    kind: str  # "fitted" or "assumed"
    unit: str = ""  # of an absolute range


PARAMETERS: tuple[Parameter, ...] = (
    Parameter("pump static torque T_st", "corners.yaml", "pump_losses.torque_static_Nm", 0.8, 1.2, True, "fitted"),
    Parameter("pump viscous torque c_m", "corners.yaml", "pump_losses.torque_viscous_Nmspr", 0.8, 1.2, True, "fitted"),
    Parameter("pump quadratic drag", "corners.yaml", "pump_losses.torque_quadratic_Nms2pr2", 0.8, 1.2, True, "fitted"),
    Parameter("pump leakage (low dP)", "corners.yaml", "pump_losses.leak_coeff_low_m3psPa", 0.8, 1.2, True, "fitted"),
    Parameter("piston viscous friction", "corners.yaml", "circuit.friction_viscous_Nspm", 0.5, 1.5, True, "assumed"),
    Parameter("piston static friction", "corners.yaml", "circuit.friction_static_N", 0.5, 1.5, True, "assumed"),
    Parameter("switching time t_sw", "machine.yaml", "inverter.switching_time_s", 0.8, 1.2, True, "fitted"),
    Parameter("conduction resistance", "machine.yaml", "inverter.conduction_resistance_ohm", 0.5, 1.5, True, "assumed"),
    Parameter("phase inductance L", "machine.yaml", "machine.inductance_H", 0.5, 1.5, True, "assumed"),
    Parameter("rotor inertia J", "machine.yaml", "machine.rotor_inertia_kgm2", 0.5, 1.5, True, "assumed"),
    Parameter("ambient temperature", "machine.yaml", "thermal.ambient_C", 0.0, 50.0, False, "assumed", "°C"),
)


@contextlib.contextmanager
def _changed_config(changes: Sequence[tuple[Parameter, float]]) -> Iterator[None]:
    """A copy of the config directory with ``common.<key>`` set, active in this process."""
    from regen_suspension.config import config_dir

    src = config_dir()
    old = os.environ.get("REGEN_SUSPENSION_CONFIG_DIR")
    with tempfile.TemporaryDirectory(prefix="regen-sens-") as tmp:
        dst = Path(tmp) / "config"
        shutil.copytree(src, dst)
        for p, value in changes:
            path = dst / p.file
            data = yaml.safe_load(path.read_text())
            node = data["common"]
            *parents, leaf = p.key.split(".")
            for k in parents:
                node = node[k]
            if leaf not in node:
                raise KeyError(f"{p.file}: common.{p.key} not found")
            node[leaf] = float(value)
            path.write_text(yaml.safe_dump(data, sort_keys=False))
        os.environ["REGEN_SUSPENSION_CONFIG_DIR"] = str(dst)
        try:
            yield
        finally:
            if old is None:
                os.environ.pop("REGEN_SUSPENSION_CONFIG_DIR", None)
            else:
                os.environ["REGEN_SUSPENSION_CONFIG_DIR"] = old


def _base_value(p: Parameter, calibration: str) -> float:
    from regen_suspension.config import load_calibration

    data, _src = load_calibration(p.file.removesuffix(".yaml"), calibration)
    node: Any = data
    for k in p.key.split("."):
        node = node[k]
    return float(node)


def _ride(
    calibration: str, corner: str, road_class: str, speed_kmh: float, duration_s: float, seed: int, dt_s: float
) -> dict[str, float]:
    """η_g (with its band), harvested power and comfort of one quarter-car ride with the plant's corner."""
    from regen_suspension.physics.road import VehicleRoad
    from regen_suspension.studies.ride import CornerDamper, corner_summary, run_ride_corner

    road = VehicleRoad.iso(road_class, speed_kmh / 3.6, duration_s, seed, dt_s=dt_s)
    from regen_suspension.plant.corner_unit import default_law

    _res, vehicle, summary = run_ride_corner(
        "quarter", corner, CornerDamper(calibration, "fast", default_law()), road, duration_s, dt_s
    )
    s = corner_summary(summary, vehicle)
    lo, hi = s["eta_g_band"]
    return {
        "eta_g": float(s["eta_g"]),
        "eta_g_low": float(lo),
        "eta_g_high": float(hi),
        "harvested_power_W": float(s["harvested_power_mean_W"]),
        "comfort_mps2": float(summary.comfort_mean_rms_mps2),
    }


def run_sensitivity(
    calibration: str = "prototype",
    *,
    corner: str = "front",
    road_class: str = "C",
    speed_kmh: float = 50.0,
    duration_s: float = 20.0,
    seed: int = 1,
    dt_s: float = 0.002,
    parameters: Sequence[Parameter] = PARAMETERS,
    progress: Callable[[float, str], None] | None = None,
) -> dict[str, Any]:
    """The one-at-a-time study; rows ranked by the η_g swing (``rank_eta_g``) and comfort swing.

    Returns the JSON document of ``study sensitivity``: ``base`` (η_g, its band, P_g,
    comfort), ``rows`` (per parameter: ``low_value``/``high_value`` and the metrics at
    each end, the swings ``swing_eta_g`` and ``swing_comfort_mps2``), ``rank_eta_g`` and
    ``rank_comfort`` (names, largest swing first) and the run settings.
    """
    if not (math.isfinite(duration_s) and duration_s > 2.0):
        raise ValueError(f"duration_s: must be > 2 s, got {duration_s!r}")
    n = 1 + 2 * len(parameters)
    done = 0

    def tick(label: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done / n, label)

    args = (calibration, corner, road_class, speed_kmh, duration_s, seed, dt_s)
    base = _ride(*args)
    tick("base")
    rows: list[dict[str, Any]] = [
        {
            "name": LOSS_SPLIT,
            "key": "inverter.switching_time_s / loss_split.speed_loss_W_per_radps",
            "kind": "fitted",
            "range": "current end .. speed end",
            "base_value": math.nan,
            "low_value": math.nan,
            "high_value": math.nan,
            "eta_g_at_low": base["eta_g_low"],
            "eta_g_at_high": base["eta_g_high"],
            "comfort_at_low_mps2": base["comfort_mps2"],
            "comfort_at_high_mps2": base["comfort_mps2"],
        }
    ]
    for p in parameters:
        b = _base_value(p, calibration)
        ends = (b * p.low, b * p.high) if p.relative else (p.low, p.high)
        out = []
        for v in ends:
            with _changed_config([(p, v)]):
                out.append(_ride(*args))
            tick(p.name)
        rows.append(
            {
                "name": p.name,
                "key": f"{p.file}: {p.key}",
                "kind": p.kind,
                "range": f"x{p.low:g} .. x{p.high:g}" if p.relative else f"{p.low:g} .. {p.high:g} {p.unit}".rstrip(),
                "base_value": b,
                "low_value": ends[0],
                "high_value": ends[1],
                "eta_g_at_low": out[0]["eta_g"],
                "eta_g_at_high": out[1]["eta_g"],
                "comfort_at_low_mps2": out[0]["comfort_mps2"],
                "comfort_at_high_mps2": out[1]["comfort_mps2"],
            }
        )
    for r in rows:
        r["swing_eta_g"] = abs(r["eta_g_at_high"] - r["eta_g_at_low"])
        r["swing_comfort_mps2"] = abs(r["comfort_at_high_mps2"] - r["comfort_at_low_mps2"])
    return {
        "calibration": calibration,
        "corner": corner,
        "road_class": road_class,
        "speed_kmh": speed_kmh,
        "duration_s": duration_s,
        "seed": seed,
        "dt_s": dt_s,
        "method": "one at a time, each parameter at the ends of its assumed range, the rest as configured",
        "base": base,
        "rows": rows,
        "rank_eta_g": [r["name"] for r in sorted(rows, key=lambda r: -r["swing_eta_g"])],
        "rank_comfort": [r["name"] for r in sorted(rows, key=lambda r: -r["swing_comfort_mps2"])],
    }


def plot_tornado(result: dict[str, Any], path: str) -> None:
    """Tornado chart of the η_g and comfort swings (largest on top), saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = result["base"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.42 * len(result["rows"]) + 2.2))
    panels = (
        ("eta_g", "eta_g_at_low", "eta_g_at_high", "swing_eta_g", "road conversion efficiency η_g [-]", 1.0),
        (
            "comfort_mps2",
            "comfort_at_low_mps2",
            "comfort_at_high_mps2",
            "swing_comfort_mps2",
            "comfort a_w RMS [m/s²]",
            1.0,
        ),
    )
    for ax, (bkey, lo_k, hi_k, sw_k, label, _s) in zip(axes, panels, strict=True):
        rows = sorted(result["rows"], key=lambda r: r[sw_k])
        x0 = base[bkey]
        for y, r in enumerate(rows):
            lo, hi = r[lo_k], r[hi_k]
            ax.barh(y, lo - x0, left=x0, color="tab:blue", height=0.6, label="low end of the range" if y == 0 else None)
            ax.barh(
                y, hi - x0, left=x0, color="tab:orange", height=0.6, label="high end of the range" if y == 0 else None
            )
        ax.set_yticks(range(len(rows)), [f"{r['name']} ({r['kind']}, {r['range']})" for r in rows], fontsize=8)
        ax.axvline(x0, color="k", lw=1, label=f"base {x0:.3g}")
        ax.set_xlabel(label)
        ax.grid(True, axis="x", alpha=0.4)
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_title("η_g swing per parameter")
    axes[1].set_title("comfort swing per parameter")
    fig.suptitle(
        f"One-at-a-time sensitivity: {result['calibration']} corner, {result['corner']} quarter car, "
        f"ISO {result['road_class']} at {result['speed_kmh']:g} km/h, {result['duration_s']:g} s, seed {result['seed']}",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
