"""The uncertainty band of the harvested power and η_g (the inverter-loss attribution).

Table 6.2 gives the electrical efficiency of the static bench but does not split the
loss beyond copper and conduction into a current-proportional part (a switching time
``t_sw``, what the plant books: ``inverter.switching_time_s``) and a speed-proportional
part (k_Ω·|Ω| while the bridge conducts: ``loss_split.speed_loss_W_per_radps``). Both
ends are fitted to the same bench mean η_e (:func:`regen_suspension.studies.bench_static.fit_inverter_loss`),
so they agree on the bench and disagree on the road, where the piston is slow and the
current small. A run is booked with both: the loss is on the DC side of the current
loop, so the forces, the motion and the damper power are the same and only the DC
power differs::

    P_dc(speed end) = P_dc(current end) + E_sw / T - k_Ω · ∫|Ω| dt / T   (over conducting steps)

The band is the interval between the two bookings; :func:`band` is the one shape every
command reports it in (``{"value", "low", "high"}``, ``value`` the plant's own, current-end
figure). :class:`LossSplitMeter` accumulates the two energies from the corner outputs
of any run loop; :func:`run_batch_with_band` is :func:`regen_suspension.plant.run.run_batch`
with the meter attached.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "LOSS_SPLIT_KEYS",
    "LossSplitMeter",
    "band",
    "band_document",
    "band_from_alternative",
    "band_from_samples",
    "conducting",
    "conducting_mask",
    "loss_split_step",
    "run_batch_with_band",
    "speed_loss_W_per_radps",
    "summary_band",
]

#: the /diagnostics keys a corner node reports its :class:`LossSplitMeter` under: booked switching
#: energy [J], speed-end energy [J], time recorded [s]
LOSS_SPLIT_KEYS = ("loss_split_switching_J", "loss_split_speed_J", "loss_split_time_s")

# the bridge conducts current in S2 RUNNING (control_state 2) with a non-zero dq current
_RUNNING = 2


def speed_loss_W_per_radps(calibration: str) -> float:
    """``loss_split.speed_loss_W_per_radps`` of ``config/machine.yaml`` (0 if the calibration has none)."""
    from regen_suspension.config import load_calibration

    m, _src = load_calibration("machine", calibration)
    return float((m.get("loss_split") or {}).get("speed_loss_W_per_radps", 0.0))


def band(value: float, *alternatives: float) -> dict[str, float]:
    """``{"value", "low", "high"}``: ``value`` and the interval spanned by it and the alternatives."""
    vals = [float(value), *(float(a) for a in alternatives)]
    finite = [v for v in vals if math.isfinite(v)]
    if not finite:
        return {"value": float(value), "low": math.nan, "high": math.nan}
    return {"value": float(value), "low": min(finite), "high": max(finite)}


def band_from_alternative(power_W: float, power_alt_W: float, damper_power_W: float) -> dict[str, Any]:
    """The harvested power and η_g bands of one total (or corner, or axle).

    Keys: ``harvested_power_W`` and ``eta_g`` (each :func:`band`), and the same two
    intervals as lists (``harvested_power_band_W``, ``eta_g_band``).
    """
    p = band(power_W, power_alt_W)
    ok = damper_power_W > 0 and math.isfinite(damper_power_W)
    e = (
        band(power_W / damper_power_W, power_alt_W / damper_power_W)
        if ok
        else {"value": math.nan, "low": math.nan, "high": math.nan}
    )
    return {
        "harvested_power_W": p,
        "eta_g": e,
        "harvested_power_band_W": [p["low"], p["high"]],
        "eta_g_band": [e["low"], e["high"]],
    }


def band_from_samples(
    power_switching_W: Any, pump_speed_radps: Any, conducting_mask: Any, k_omega_W_per_radps: float
) -> float:
    """Mean DC-power difference speed end - current end [W] from sampled corner states (a bag).

    The samples are those of the recorded corner state (e.g. 100 Hz): the mean of
    P_sw - k_Ω·|Ω| over the conducting samples, weighted as every sample counts equally.
    """
    p = np.asarray(power_switching_W, dtype=float)
    w = np.asarray(pump_speed_radps, dtype=float)
    on = np.asarray(conducting_mask, dtype=bool)
    if p.size == 0:
        return math.nan
    return float(np.mean(np.where(on, p - k_omega_W_per_radps * np.abs(w), 0.0)))


def conducting_mask(control_state: Any, current_q: Any, current_d: Any) -> Any:
    """:func:`conducting` on arrays (a batched run's outputs, a bag's corner states)."""
    return (np.asarray(control_state) == _RUNNING) & ((np.asarray(current_q) != 0.0) | (np.asarray(current_d) != 0.0))


def conducting(out: Any) -> bool:
    """The bridge conducts current at this corner output (S2 RUNNING, non-zero dq current)."""
    return bool(int(out.control_state) == _RUNNING and (out.current_q != 0.0 or out.current_d != 0.0))


def loss_split_step(out: Any, k_omega_W_per_radps: float, dt_s: float) -> tuple[float, float]:
    """(switching, speed-end) energy [J] one corner output books over a step of ``dt_s``.

    What :class:`LossSplitMeter` adds per corner and a ``corner_controller`` adds every step:
    ``P_sw·dt`` and ``k_Ω·|Ω|·dt`` while the bridge conducts (:func:`conducting`), else nothing.
    """
    if out is not None and conducting(out):
        return out.power_loss_inverter_switching * dt_s, k_omega_W_per_radps * abs(out.pump_speed) * dt_s
    return 0.0, 0.0


class LossSplitMeter:
    """Energy booked as switching loss, and as the speed-end loss, per corner of a run.

    Parameters
    ----------
    n_corners
        Corners of the run.
    calibration
        Calibration whose ``loss_split`` gives k_Ω.
    """

    def __init__(self, n_corners: int, calibration: str) -> None:
        self.k_omega = speed_loss_W_per_radps(calibration)
        self.e_switching_J = np.zeros(n_corners)
        self.e_speed_J = np.zeros(n_corners)
        self.time_s = 0.0

    def record(self, outputs: Iterable[Any], dt_s: float) -> None:
        """Add one step of the corners' outputs (None for a corner that has none)."""
        for i, o in enumerate(outputs):
            sw, sp = loss_split_step(o, self.k_omega, dt_s)
            self.e_switching_J[i] += sw
            self.e_speed_J[i] += sp
        self.time_s += dt_s

    def record_arrays(
        self, control_state: Any, current_q: Any, current_d: Any, power_switching_W: Any, pump_speed: Any, dt_s: float
    ) -> None:
        """:meth:`record` of one step from arrays of every corner (a batched run's outputs)."""
        on = conducting_mask(control_state, current_q, current_d)
        self.e_switching_J += np.where(on, np.asarray(power_switching_W, dtype=float) * dt_s, 0.0)
        self.e_speed_J += np.where(on, self.k_omega * np.abs(np.asarray(pump_speed, dtype=float)) * dt_s, 0.0)
        self.time_s += dt_s

    def alternative_power_W(self, mean_power_dc_W: Sequence[float]) -> list[float]:
        """Per corner the mean DC power booked with the speed-end loss [W]."""
        T = self.time_s
        if T <= 0:
            return [math.nan] * len(mean_power_dc_W)
        return (np.asarray(mean_power_dc_W, dtype=float) + (self.e_switching_J - self.e_speed_J) / T).tolist()


def summary_band(summary: Any, meter: LossSplitMeter) -> dict[str, Any]:
    """Bands of a run summary: the total (``harvested_power_W``, ``eta_g``, ...), per corner and per axle.

    ``summary`` is a :class:`regen_suspension.plant.run.Summary`; the corners are those of
    ``summary.mean_power_dc_W`` in order; axles are front (corners 0, 1) and rear (2, 3)
    for a four-corner car.
    """
    p_dc = list(summary.mean_power_dc_W)
    alt = meter.alternative_power_W(p_dc)
    return band_document(p_dc, list(summary.mean_power_damper_W), alt, meter.k_omega)


def band_document(
    p_dc: Sequence[float], p_d: Sequence[float], alt: Sequence[float], k_omega: float, how: str = ""
) -> dict[str, Any]:
    """The band document of a run from its per-corner DC, damper and speed-end DC powers [W].

    Total (``harvested_power_W``, ``eta_g``, the ``..._band`` lists), ``corners`` and, for a
    four-corner car, ``axles`` (front = corners 0, 1; rear = 2, 3); ``method`` says how.
    """
    p_dc, p_d, alt = list(p_dc), list(p_d), list(alt)
    out: dict[str, Any] = band_from_alternative(float(sum(p_dc)), float(sum(alt)), float(sum(p_d)))
    out["corners"] = [band_from_alternative(a, b, c) for a, b, c in zip(p_dc, alt, p_d, strict=True)]
    if len(p_dc) == 4:
        out["axles"] = {
            name: band_from_alternative(p_dc[i] + p_dc[j], alt[i] + alt[j], p_d[i] + p_d[j])
            for name, (i, j) in (("front", (0, 1)), ("rear", (2, 3)))
        }
    out["method"] = (
        "loss attribution of Table 6.2: current end (switching time, the plant's) vs speed end "
        f"(k_Omega = {k_omega:g} W s/rad), both fitted to the bench mean eta_e" + (f"; {how}" if how else "")
    )
    return out


def run_batch_with_band(cfg: Any, progress: Callable[[float], None] | None = None) -> Any:
    """The batch run of ``cfg`` with the loss-split band in ``summary.extra["uncertainty"]``.

    The fast corner runs through the batched run loop
    (:func:`regen_suspension.plant.batch_run.run_batched`, one car: the compiled corner
    kernel, equal to :func:`regen_suspension.plant.run.run_batch` to 1e-9, tested); the
    detailed corner through :func:`~regen_suspension.plant.run.run_batch` itself.
    """
    if cfg.fidelity == "fast":
        return _run_batched_with_band(cfg, progress)
    from regen_suspension.plant.run import VehiclePlant, build_units, run_plant

    plant = VehiclePlant(cfg, eager_failsafe=False)
    units = build_units(cfg)
    meter = LossSplitMeter(len(units), cfg.calibration)
    dt = plant.dt

    def on_step(_exc: Any, _out: Any) -> None:
        meter.record((u.out for u in units), dt)

    summary = run_plant(plant, units, progress, on_step=on_step)
    summary.extra["uncertainty"] = summary_band(summary, meter)
    return summary


def _run_batched_with_band(cfg: Any, progress: Callable[[float], None] | None) -> Any:
    from regen_suspension.plant.batch_run import run_batched

    meter: LossSplitMeter | None = None
    dt = cfg.dt_s

    def on_step(st: Any) -> None:
        nonlocal meter
        c = st.corner
        if meter is None:
            meter = LossSplitMeter(len(c["control_state"]), cfg.calibration)
        meter.record_arrays(
            c["control_state"], c["current_q"], c["current_d"], c["power_loss_inverter_switching"], c["pump_speed"], dt
        )

    summary = run_batched([cfg], on_step=on_step, progress=progress)[0]
    summary.extra["loop"] = "batched (plant.batch_run, compiled fast-corner kernel)"
    if meter is not None:
        summary.extra["uncertainty"] = summary_band(summary, meter)
    return summary
