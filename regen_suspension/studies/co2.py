"""Table 2.3 of the thesis: CO₂ saving of four regenerative dampers per ISO road class (Eq. 2.48)."""

from __future__ import annotations

from typing import Any

from regen_suspension.physics import metrics
from regen_suspension.physics.road import iso_classes
from regen_suspension.physics.vehicle import load_vehicle_config

__all__ = ["THESIS_TABLE_2_3", "co2_table"]

# Table 2.3 as printed (g CO₂/km, four corners, η_g = 0.54), for comparison only.
THESIS_TABLE_2_3: dict[str, float] = {"A": 0.16, "B": 0.64, "C": 2.6, "D": 10.0, "E": 41.0}


def co2_table(eta_g: float | None = None, classes: tuple[str, ...] | None = None) -> list[dict[str, Any]]:
    """Rows ``{road_class, G_r, co2_saving_g_per_km, thesis_g_per_km}`` for each class.

    The tyre stiffnesses are the four corners of Table 2.2 (2 × front, 2 × rear).
    """
    cfg = load_vehicle_config()
    k_u = [cfg.front.k_u_Npm, cfg.front.k_u_Npm, cfg.rear.k_u_Npm, cfg.rear.k_u_Npm]
    eta = metrics.co2_constants().eta_g_default if eta_g is None else eta_g
    rows = []
    for name, rc in iso_classes().items():
        if classes is not None and name not in classes:
            continue
        s = float(metrics.co2_saving_estimate(rc.G_r, k_u, eta))
        rows.append(
            {
                "road_class": name,
                "G_r": rc.G_r,
                "eta_g": eta,
                "co2_saving_g_per_km": s,
                "thesis_g_per_km": THESIS_TABLE_2_3.get(name),
            }
        )
    return rows
