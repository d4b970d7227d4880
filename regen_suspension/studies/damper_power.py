"""Simulated mean damper power against Eq. 2.43 (π²·G_r·v·k_u) over damping, road class and speed.

All variants of one corner run together as one batch of quarter cars (array-first).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from regen_suspension.physics import metrics
from regen_suspension.physics.road import VehicleRoad, iso_class
from regen_suspension.physics.vehicle import LinearDamper, load_quarter_car, simulate

__all__ = ["EQ_2_43_TOLERANCE", "damper_power_study"]

EQ_2_43_TOLERANCE = 0.05  # a row departs from Eq. 2.43 beyond ±5 % (issue: lift-off makes it invalid)


def damper_power_study(
    dampings_Nspm: Sequence[float] = (500.0, 1000.0, 2000.0, 4000.0),
    classes: Sequence[str] = ("A", "B", "C", "D"),
    speeds_kmh: Sequence[float] = (20.0, 35.0, 70.0),
    duration_s: float = 120.0,
    corners: Sequence[str] = ("front", "rear"),
    seed: int = 1,
    dt_s: float = 0.002,
    settle_s: float = 5.0,
    method: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Mean damper power of linear-damper quarter cars on ISO roads, compared with Eq. 2.43.

    Returns
    -------
    list of dict
        One row per (corner, damping, class, speed): ``damper_power_mean_W``,
        ``damper_power_estimate_W``, ``ratio``, ``lift_off_fraction``.
    """
    if duration_s <= settle_s:
        raise ValueError(f"duration_s: must exceed the settling time {settle_s} s, got {duration_s}")
    n_steps = round(duration_s / dt_s)
    variants = [(c, cl, v) for c in dampings_Nspm for cl in classes for v in speeds_kmh]
    total = n_steps * len(corners)
    rows: list[dict[str, Any]] = []
    for ci, corner in enumerate(corners):
        veh = load_quarter_car(corner)
        col = 2 if corner == "rear" else 0
        roads = {}
        for cl in classes:
            for v in speeds_kmh:
                vr = VehicleRoad.iso(cl, v / 3.6, duration_s, seed, dt_s=dt_s, method=method)
                roads[(cl, v)] = vr.heights(n_steps)[:, col]
        r = np.stack([roads[(cl, v)] for _, cl, v in variants], axis=1)[:, :, None]  # (n+1, B, 1)
        c = np.array([c for c, _, _ in variants], dtype=float)[:, None]

        def prog(k: int, n: int, ci: int = ci) -> None:
            if progress is not None:
                progress(ci * n_steps + k, total)

        res = simulate(veh, LinearDamper(c), r, dt_s, record=("damper_power_W", "z_hub_m", "z_road_m"), progress=prog)
        k0 = round(settle_s / dt_s)
        P = res["damper_power_W"][k0:, :, 0].mean(axis=0)
        eta = metrics.road_holding(
            res["z_hub_m"][k0:, :, 0], res["z_road_m"][k0:, :, 0], veh.k_u[0], veh.params.m_s_kg, veh.params.m_u_kg
        )
        lift = metrics.lift_off_fraction(eta)
        for i, (cc, cl, v) in enumerate(variants):
            est = float(metrics.damper_power_estimate(iso_class(cl).G_r, v / 3.6, veh.k_u[0]))
            rows.append(
                {
                    "corner": corner,
                    "damping_Nspm": cc,
                    "road_class": cl,
                    "speed_kmh": v,
                    "damper_power_mean_W": float(P[i]),
                    "damper_power_estimate_W": est,
                    "ratio": float(P[i]) / est if est > 0 else math.nan,
                    "lift_off_fraction": float(lift[i]),
                    # Eq. 2.43 assumes the tyre never leaves the road: flag where the simulation departs
                    "departs_from_eq_2_43": not (est > 0 and abs(float(P[i]) / est - 1.0) <= EQ_2_43_TOLERANCE),
                }
            )
    return rows
