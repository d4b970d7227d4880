"""Table 2.3 of the thesis: CO₂ saving of four regenerative dampers per ISO road class (Eq. 2.48)."""

from __future__ import annotations

from typing import Any

from regen_suspension.physics import metrics
from regen_suspension.physics.road import iso_classes
from regen_suspension.physics.vehicle import load_vehicle_config

__all__ = ["THESIS_TABLE_2_3", "co2_table", "eq_2_43_range", "model_eta_g", "model_eta_g_with_band"]

# Table 2.3 as printed (g CO₂/km, four corners, η_g = 0.54), for comparison only.
THESIS_TABLE_2_3: dict[str, float] = {"A": 0.16, "B": 0.64, "C": 2.6, "D": 10.0, "E": 41.0}


# Eq. 2.43 (P_d = π²·G_r·v·k_u) assumes the tyre never leaves the road; where this vehicle's
# wheels lift off, the simulated damper power falls below it and Eq. 2.48 overstates the saving.
# A class is in range when neither axle departs from Eq. 2.43 by more than
# studies.damper_power.EQ_2_43_TOLERANCE (5 %).


def eq_2_43_range(
    classes: tuple[str, ...], speed_kmh: float = 50.0, duration_s: float = 120.0
) -> dict[str, dict[str, float | bool]]:
    """Where Eq. 2.43 holds for this vehicle: per class, simulated/Eq. 2.43 and the lift-off fraction.

    Linear-damper quarter cars (front and rear, 1500 N·s/m; Eq. 2.43 does not depend on the
    damping) on each class at ``speed_kmh``. Returns ``{class: {ratio_front, ratio_rear,
    lift_off_front, lift_off_rear, in_range}}`` (validation: numbers the model predicts).
    """
    from regen_suspension.studies.damper_power import damper_power_study

    rows = damper_power_study(
        dampings_Nspm=(1500.0,), classes=classes, speeds_kmh=(speed_kmh,), duration_s=duration_s, settle_s=5.0
    )
    out: dict[str, dict[str, float | bool]] = {}
    for r in rows:
        d = out.setdefault(r["road_class"], {"in_range": True})
        d[f"ratio_{r['corner']}"] = float(r["ratio"])
        d[f"lift_off_{r['corner']}"] = float(r["lift_off_fraction"])
        d["in_range"] = bool(d["in_range"]) and not r["departs_from_eq_2_43"]
    return out


def model_eta_g(road_class: str, speed_kmh: float = 50.0, duration_s: float = 10.0, law: str | None = None) -> float:
    """The model's own η_g: the EHA corner (prototype, fast) on the front quarter car of this class.

    ``law`` defaults to the corners' default damping (``config/nodes.yaml``).
    """
    return float(model_eta_g_with_band(road_class, speed_kmh, duration_s, law)["value"])


def model_eta_g_with_band(
    road_class: str, speed_kmh: float = 50.0, duration_s: float = 10.0, law: str | None = None
) -> dict[str, float]:
    """:func:`model_eta_g` with its loss-split band, ``{value, low, high}`` (studies.uncertainty)."""
    from regen_suspension.physics.road import VehicleRoad
    from regen_suspension.physics.vehicle import load_vehicle_config
    from regen_suspension.plant.corner_unit import default_law
    from regen_suspension.studies.ride import CornerDamper, corner_summary, run_ride_corner

    if law is None:
        law = default_law()
    cfg = load_vehicle_config()
    v = speed_kmh / 3.6
    road = VehicleRoad.iso(
        road_class, v, duration_s, 1, wheelbase_m=cfg.wheelbase_m, track_m=cfg.track_m, dt_s=cfg.dt_s
    )
    _, vehicle, summary = run_ride_corner(
        "quarter", "front", CornerDamper("prototype", "fast", law), road, duration_s, cfg.dt_s
    )
    lo, hi = corner_summary(summary, vehicle)["eta_g_band"]
    value = float(summary.total_eta_g)
    # the band spans the value and its alternative; the value is the run's energy ratio, the band's
    # ends the ratio of mean powers, which can differ from it in the last bit
    return {"value": value, "low": min(float(lo), value), "high": max(float(hi), value)}


def co2_table(
    eta_g: float | None = None,
    classes: tuple[str, ...] | None = None,
    check_range: bool = False,
    eta_g_model: bool = False,
) -> list[dict[str, Any]]:
    """Rows ``{road_class, G_r, co2_saving_g_per_km, thesis_g_per_km}`` for each class.

    The tyre stiffnesses are the four corners of Table 2.2 (2 × front, 2 × rear).
    ``check_range`` adds ``in_range``, ``lift_off_fraction`` and ``simulated_over_eq_2_43``
    (:func:`eq_2_43_range`): Eq. 2.43/2.48 only hold where the wheels stay on the road.
    ``eta_g_model`` adds ``eta_g_model`` (:func:`model_eta_g`) and the saving with it,
    ``co2_saving_model_eta_g_g_per_km``, for the classes in range (all if not checked),
    each with its loss-split band ``[low, high]`` (``eta_g_model_band``,
    ``co2_saving_model_eta_g_band_g_per_km``).
    """
    cfg = load_vehicle_config()
    k_u = [cfg.front.k_u_Npm, cfg.front.k_u_Npm, cfg.rear.k_u_Npm, cfg.rear.k_u_Npm]
    eta = metrics.co2_constants().eta_g_default if eta_g is None else eta_g
    names = [n for n in iso_classes() if classes is None or n in classes]
    ranges = eq_2_43_range(tuple(names)) if check_range else {}
    rows = []
    for name in names:
        rc = iso_classes()[name]
        s = float(metrics.co2_saving_estimate(rc.G_r, k_u, eta))
        row: dict[str, Any] = {
            "road_class": name,
            "G_r": rc.G_r,
            "eta_g": eta,
            "co2_saving_g_per_km": s,
            "thesis_g_per_km": THESIS_TABLE_2_3.get(name),
        }
        if check_range:
            rg = ranges[name]
            row["in_range"] = bool(rg["in_range"])
            row["lift_off_fraction"] = max(float(rg["lift_off_front"]), float(rg["lift_off_rear"]))
            row["simulated_over_eq_2_43"] = min(float(rg["ratio_front"]), float(rg["ratio_rear"]))
        if eta_g_model and row.get("in_range", True):
            band = model_eta_g_with_band(name)
            em = band["value"]
            row["eta_g_model"] = em
            row["eta_g_model_band"] = [band["low"], band["high"]]

            # η_g ≤ 0: the corner's losses exceed what it harvests, nothing is saved
            sv = [
                float(metrics.co2_saving_estimate(rc.G_r, k_u, e)) if e > 0.0 else 0.0
                for e in (em, *row["eta_g_model_band"])
            ]
            row["co2_saving_model_eta_g_g_per_km"] = sv[0]
            row["co2_saving_model_eta_g_band_g_per_km"] = sv[1:]
        rows.append(row)
    return rows
