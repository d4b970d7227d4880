"""Lumped thermal network of the corner machine: winding, magnet, housing (thesis §4.3, Table 4.2).

Three nodes with heat capacities ``C`` and conductances ``G`` to each other and
to the ambient::

    C_w dT_w/dt = P_w - G_wh (T_w - T_h) - G_wm (T_w - T_m)
    C_m dT_m/dt = P_m - G_mh (T_m - T_h) + G_wm (T_w - T_m)
    C_h dT_h/dt = P_h + G_wh (T_w - T_h) + G_mh (T_m - T_h) - G_ha (T_h - T_a)

``P_w`` is the copper loss 3/2 R |i|^2 plus the stator iron loss, ``P_m`` the
magnet eddy loss (:func:`iron_losses`, assumed Bertotti-type in the electrical
frequency), ``P_h`` anything deposited in the casing (e.g. pump friction, by
choice of the caller). The conductances are calibrated so that the Table 4.2
worst case — quarter car on ISO C at 120 km/h with short-circuit damping — settles
at winding 137.7 °C and magnet 123.5 °C (``regen-suspension study thermal``);
:func:`calibrate_conductances` is the calibration used, documented in
``config/machine.yaml``. The stepper is exact for losses held over a step
(matrix exponential, cached per step length).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg

from regen_suspension.errors import ConfigError
from regen_suspension.physics.machine import load_machine_config

__all__ = [
    "ThermalNetwork",
    "ThermalParams",
    "calibrate_conductances",
    "iron_losses",
    "load_thermal_params",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ThermalParams:
    """Parameters of the three-node network (units in the names); validated on construction."""

    ambient_C: float
    initial_C: float
    capacity_winding_J_per_K: float
    capacity_magnet_J_per_K: float
    capacity_housing_J_per_K: float
    conductance_winding_housing_W_per_K: float
    conductance_winding_magnet_W_per_K: float
    conductance_magnet_housing_W_per_K: float
    conductance_housing_ambient_W_per_K: float
    iron_hysteresis_W_per_Hz: float
    iron_eddy_W_per_Hz2: float
    magnet_eddy_W_per_Hz2: float
    pole_pairs: int = 5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "pole_pairs":
                if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                    raise ValueError(f"pole_pairs: must be an integer >= 1, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{f.name}: must be a finite number, got {v!r}")
            if f.name.startswith(("capacity_", "conductance_")) and v <= 0.0:
                raise ValueError(f"{f.name}: must be > 0, got {v!r}")
            if f.name.startswith(("iron_", "magnet_")) and v < 0.0:
                raise ValueError(f"{f.name}: must be >= 0, got {v!r}")

    def with_changes(self, **changes: Any) -> ThermalParams:
        """A validated copy with some fields changed."""
        from dataclasses import replace

        return replace(self, **changes)


def load_thermal_params(calibration: str = "prototype", path: str | None = None) -> ThermalParams:
    """Thermal network of a calibration from the ``thermal`` section of ``config/machine.yaml``.

    Raises
    ------
    ConfigError
        Missing or invalid key (naming key and file).
    """
    merged, src = load_machine_config(calibration, path)
    th = merged.get("thermal")
    if not isinstance(th, dict):
        raise ConfigError("missing mapping", "common.thermal", src)
    kwargs: dict[str, Any] = {}
    for f in fields(ThermalParams):
        if f.name == "pole_pairs":
            kwargs[f.name] = merged.get("machine", {}).get("pole_pairs", 5)
            continue
        if f.name == "initial_C" and f.name not in th:
            # a run starts in equilibrium with the ambient unless the file says otherwise
            kwargs[f.name] = kwargs["ambient_C"]
            continue
        if f.name not in th:
            raise ConfigError("missing key", f"common.thermal.{f.name}", src)
        v = th[f.name]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"expected a number, got {v!r}", f"common.thermal.{f.name}", src)
        kwargs[f.name] = float(v)
    try:
        return ThermalParams(**kwargs)
    except ValueError as exc:
        raise ConfigError(str(exc), None, src) from None


def iron_losses(omega_radps: float | FloatArray, params: ThermalParams) -> tuple[Any, Any]:
    """(stator iron loss, magnet eddy loss) at rotor speed Omega [W] (assumed model).

    f = p Omega / 2pi; P_fe = k_h f + k_e f^2; P_pm = k_pm f^2.
    """
    f = params.pole_pairs * np.abs(np.asarray(omega_radps, dtype=float)) / (2.0 * math.pi)
    return (
        params.iron_hysteresis_W_per_Hz * f + params.iron_eddy_W_per_Hz2 * f * f,
        params.magnet_eddy_W_per_Hz2 * f * f,
    )


def _matrices(p: ThermalParams) -> tuple[FloatArray, FloatArray]:
    G_wh = p.conductance_winding_housing_W_per_K
    G_wm = p.conductance_winding_magnet_W_per_K
    G_mh = p.conductance_magnet_housing_W_per_K
    G_ha = p.conductance_housing_ambient_W_per_K
    # conductance matrix on temperature rises above ambient
    G = np.array(
        [
            [G_wh + G_wm, -G_wm, -G_wh],
            [-G_wm, G_wm + G_mh, -G_mh],
            [-G_wh, -G_mh, G_wh + G_mh + G_ha],
        ]
    )
    C = np.array([p.capacity_winding_J_per_K, p.capacity_magnet_J_per_K, p.capacity_housing_J_per_K])
    return G, C


class ThermalNetwork:
    """Three-node stepper; temperatures in °C, state held in the object.

    Parameters
    ----------
    params
        Network parameters.
    initial_C
        Initial temperature of every node (default ``params.initial_C``).
    """

    def __init__(self, params: ThermalParams, initial_C: float | None = None) -> None:
        self.params = params
        G, C = _matrices(params)
        self._G = G
        self._A = -G / C[:, None]
        self._B = np.diag(1.0 / C)
        self._cache: dict[float, tuple[FloatArray, FloatArray]] = {}
        t0 = params.initial_C if initial_C is None else float(initial_C)
        self._rise = np.full(3, t0 - params.ambient_C)

    @classmethod
    def from_config(cls, calibration: str = "prototype") -> ThermalNetwork:
        """Network of a calibration from ``config/machine.yaml``."""
        return cls(load_thermal_params(calibration))

    @property
    def temperatures(self) -> tuple[float, float, float]:
        """(winding, magnet, housing) [°C]."""
        a = self.params.ambient_C
        return float(self._rise[0] + a), float(self._rise[1] + a), float(self._rise[2] + a)

    @property
    def winding_C(self) -> float:
        return float(self._rise[0] + self.params.ambient_C)

    @property
    def magnet_C(self) -> float:
        return float(self._rise[1] + self.params.ambient_C)

    @property
    def housing_C(self) -> float:
        return float(self._rise[2] + self.params.ambient_C)

    def _discrete(self, dt: float) -> tuple[FloatArray, FloatArray]:
        d = self._cache.get(dt)
        if d is None:
            # exact ZOH: [Ad Bd; 0 I] = expm([A B; 0 0] dt)
            M = np.zeros((6, 6))
            M[:3, :3] = self._A * dt
            M[:3, 3:] = self._B * dt
            E = scipy.linalg.expm(M)
            d = (E[:3, :3].copy(), E[:3, 3:].copy())
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[dt] = d
        return d

    def step(
        self, dt_s: float, winding_W: float, magnet_W: float = 0.0, housing_W: float = 0.0
    ) -> tuple[float, float, float]:
        """Advance by ``dt_s`` with the losses held; returns (winding, magnet, housing) [°C]."""
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s: must be finite and > 0, got {dt_s!r}")
        for name, v in (("winding_W", winding_W), ("magnet_W", magnet_W), ("housing_W", housing_W)):
            if not math.isfinite(v):
                raise ValueError(f"{name}: must be finite, got {v!r}")
        Ad, Bd = self._discrete(float(dt_s))
        self._rise = Ad @ self._rise + Bd @ np.array([winding_W, magnet_W, housing_W])
        return self.temperatures

    def step_machine(
        self, dt_s: float, copper_W: float, omega_radps: float, housing_W: float = 0.0
    ) -> tuple[float, float, float]:
        """Advance with the machine's losses: copper (e.g. ``DriveOutput.power_loss_copper``)
        plus the iron loss at ``omega_radps`` in the winding node, the magnet loss in the magnet.

        Returns (winding, magnet, housing) [°C].
        """
        p_fe, p_pm = iron_losses(omega_radps, self.params)
        return self.step(dt_s, copper_W + float(p_fe), float(p_pm), housing_W)

    def steady_state(
        self, winding_W: float, magnet_W: float = 0.0, housing_W: float = 0.0
    ) -> tuple[float, float, float]:
        """Steady (winding, magnet, housing) temperatures for constant losses [°C]."""
        rise = np.linalg.solve(self._G, np.array([winding_W, magnet_W, housing_W], dtype=float))
        a = self.params.ambient_C
        return float(rise[0] + a), float(rise[1] + a), float(rise[2] + a)


def calibrate_conductances(
    winding_W: float,
    magnet_W: float,
    winding_C: float,
    magnet_C: float,
    housing_C: float,
    ambient_C: float,
    winding_magnet_W_per_K: float,
) -> dict[str, float]:
    """Conductances that make the steady state hit the given temperatures.

    With the housing temperature and G_wm chosen (assumed), the three node
    balances give G_ha, G_mh and G_wh in closed form.

    Raises
    ------
    ValueError
        If the targets need a non-positive conductance.
    """
    G_wm = winding_magnet_W_per_K
    total = winding_W + magnet_W
    G_ha = total / (housing_C - ambient_C)
    # magnet: P_m + G_wm (T_w - T_m) = G_mh (T_m - T_h)
    G_mh = (magnet_W + G_wm * (winding_C - magnet_C)) / (magnet_C - housing_C)
    # winding: P_w = G_wh (T_w - T_h) + G_wm (T_w - T_m)
    G_wh = (winding_W - G_wm * (winding_C - magnet_C)) / (winding_C - housing_C)
    out = {
        "conductance_winding_housing_W_per_K": G_wh,
        "conductance_winding_magnet_W_per_K": G_wm,
        "conductance_magnet_housing_W_per_K": G_mh,
        "conductance_housing_ambient_W_per_K": G_ha,
    }
    for k, v in out.items():
        if not (v > 0.0 and math.isfinite(v)):
            raise ValueError(f"{k}: calibration gives {v!r}; choose other housing_C / winding_magnet_W_per_K")
    return out
