"""Hydraulic components against Eq. 2.9–2.14 and Fig. 2.4 (analytic limits, laws, validation)."""

from __future__ import annotations

import itertools
import math

import pytest

from regen_suspension.physics.hydraulics import (
    P_ATM_PA,
    Accumulator,
    CheckValve,
    CircuitParams,
    GerotorPump,
    OilProperties,
    Orifice,
    PumpLossParams,
    TwinTubeCircuit,
    ValveAssembly,
    ValveParams,
    chamber_pressure_rate,
    piston_friction,
)

OIL = OilProperties()


def test_orifice_laminar_and_turbulent_limits() -> None:
    A = 1e-5
    o = Orifice(A, OIL, 0.7)
    d_h = math.sqrt(4 * A / math.pi)  # Eq. 2.13
    dp_cr = OIL.density_kgpm3 / 2 * (OIL.critical_reynolds * OIL.kinematic_viscosity_m2ps / (0.7 * d_h)) ** 2
    assert o.dp_cr == pytest.approx(dp_cr, rel=1e-12)  # Eq. 2.12
    k = 0.7 * A * math.sqrt(2 / OIL.density_kgpm3)
    # turbulent: dp >> dp_cr -> Q = k sqrt(dp)
    dp = 1e4 * dp_cr
    assert o.flow(dp) == pytest.approx(k * math.sqrt(dp), rel=1e-6)
    # laminar: dp << dp_cr -> Q = k dp / sqrt(dp_cr)
    dp = 1e-4 * dp_cr
    assert o.flow(dp) == pytest.approx(k * dp / math.sqrt(dp_cr), rel=1e-6)
    assert o.laminar_conductance() == pytest.approx(k / math.sqrt(dp_cr))
    # odd, and the closed-form inverse
    assert o.flow(-5e5) == pytest.approx(-o.flow(5e5))
    for q in (1e-7, 1e-5, 3e-4, -2e-4):
        assert o.flow(o.pressure_drop(q)) == pytest.approx(q, rel=1e-9)


def test_check_valve_area_law() -> None:
    p = ValveParams(leak_area_m2=1e-7, open_area_m2=5e-5, cracking_dp_Pa=1e4, full_open_dp_Pa=5e4)
    v = CheckValve(p, OIL)
    assert v.area(-1e5) == 1e-7
    assert v.area(1e4) == 1e-7
    assert v.area(3e4) == pytest.approx(1e-7 + (5e-5 - 1e-7) * 0.5)  # linear growth (Fig. 2.4)
    assert v.area(5e4) == 5e-5
    assert v.area(1e6) == 5e-5
    # beyond full aperture it is an orifice of A_v1
    assert v.flow(1e6) == pytest.approx(Orifice(5e-5, OIL, 0.7).flow(1e6), rel=1e-12)
    # reverse: leakage area only
    assert v.flow(-1e5) == pytest.approx(Orifice(1e-7, OIL, 0.7).flow(-1e5), rel=1e-12)
    flows = [v.flow(d) for d in range(0, 200000, 1000)]
    assert all(b >= a for a, b in itertools.pairwise(flows))


def test_valve_assembly_inverse() -> None:
    va = ValveAssembly(ValveParams(0.0, 6e-5, 1e4, 5e4, 0.7, 2.5e-5), OIL)
    for q in (1e-5, 1e-4, 5e-4, 1e-3):
        dp = va.pressure_drop(q)
        port = Orifice(2.5e-5, OIL, 0.7)
        exact = va.valve_drop(q) + port.pressure_drop(q)
        assert dp == pytest.approx(exact, rel=2e-3)
        assert va.max_flow(dp) == pytest.approx(q, rel=1e-3)


def test_accumulator_polytropic_law_and_work() -> None:
    acc = Accumulator(7e5, 1.5e-4, 1.4)
    for v in (1.0e-4, 1.5e-4, 2.0e-4):
        assert acc.pressure(v) * v**1.4 == pytest.approx(7e5 * 1.5e-4**1.4, rel=1e-12)  # Eq. 2.10
    # stored work = -∫(P - P_atm) dV, by quadrature
    n = 20000
    a, b = 1.5e-4, 1.2e-4
    h = (b - a) / n
    w = -sum((acc.pressure(a + (i + 0.5) * h) - P_ATM_PA) * h for i in range(n))
    assert acc.stored_work(b) == pytest.approx(w, rel=1e-6)
    iso = Accumulator(7e5, 1.5e-4, 1.0)
    assert iso.pressure(0.75e-4) == pytest.approx(14e5)


def test_chamber_and_friction() -> None:
    assert chamber_pressure_rate(2.15e9, 1e-4, 1e-6) == pytest.approx(2.15e7)  # Eq. 2.9
    f, s = piston_friction(1.0, 20.0, 15.0, 0.005)  # Eq. 2.14 far from zero speed
    assert f == pytest.approx(35.0)
    assert s == pytest.approx(20.0)
    f0, _ = piston_friction(-1.0, 20.0, 15.0, 0.005)
    assert f0 == pytest.approx(-35.0)


def test_gerotor_losses() -> None:
    lp = PumpLossParams(1.5e-11, 1.0e-11, 19e5, 5e-6, 0.05, 1e-3, 1e-7, 5.0)
    g = GerotorPump(5.7296e-7, lp)
    assert g.leakage(10e5)[0] == pytest.approx(1.5e-5)
    # the change near 19 bar: lower leakage just above, never decreasing
    qs = [g.leakage(p)[0] for p in range(0, 4000000, 10000)]
    assert all(b >= a - 1e-18 for a, b in itertools.pairwise(qs))
    assert g.leakage(19.5e5)[1] == 0.0  # plateau after the jump
    t, dt = g.torque_loss(400.0)
    assert t == pytest.approx(0.05 * math.tanh(80) + 0.4 + 1e-7 * 400**2)
    assert dt > 0
    # ripple: zero mean, peak to peak = pulsation index
    rs = [g.ripple(2 * math.pi * i / 6000) for i in range(6000)]
    assert abs(sum(rs) / len(rs)) < 1e-12
    assert max(rs) - min(rs) == pytest.approx(0.0436, rel=1e-3)


def test_node_characteristic_is_monotonic_and_inverts() -> None:
    c = TwinTubeCircuit(CircuitParams(), OIL, PumpLossParams())
    for dp in (-2e5, -1e4, 0.0, 5e5, 25e5, 62e5):
        q = c.node_excess_flow(dp)
        assert c.node_pressure(q)[0] == pytest.approx(dp, abs=2e3)
    # relief valve caps the gerotor pressure near 60 bar even for large excess flows
    assert c.node_pressure(5e-4)[0] < 66e5
    # freewheel: pressure below the reservoir when the rotor overruns the flow
    assert c.node_pressure(-1e-4)[0] < 0.0


@pytest.mark.parametrize(
    ("ctor", "name"),
    [
        (lambda: Orifice(-1e-5, OIL), "orifice.area_m2"),
        (lambda: Orifice(1e-5, OIL, float("nan")), "orifice.discharge_coefficient"),
        (lambda: OilProperties(density_kgpm3=-1.0), "oil.density_kgpm3"),
        (lambda: OilProperties(bulk_modulus_Pa=float("nan")), "oil.bulk_modulus_Pa"),
        (lambda: Accumulator(7e5, -1.0), "accumulator.gas_volume_m3"),
        (lambda: Accumulator(7e5, 1e-4, 2.5), "accumulator.polytropic_index"),
        (lambda: CheckValve(ValveParams(cracking_dp_Pa=6e4, full_open_dp_Pa=5e4), OIL, "v"), "v.full_open_dp_Pa"),
        (lambda: GerotorPump(5.7e-7, PumpLossParams(torque_static_Nm=-1.0)), "pump_losses.torque_static_Nm"),
        (lambda: TwinTubeCircuit(CircuitParams(rod_diameter_m=0.05), OIL, PumpLossParams()), "rod_diameter_m"),
        (
            lambda: TwinTubeCircuit(CircuitParams(accumulator_gas_volume_m3=float("inf")), OIL, PumpLossParams()),
            "accumulator_gas_volume_m3",
        ),
    ],
)
def test_bad_parameters_name_themselves(ctor: object, name: str) -> None:
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        ctor()  # type: ignore[operator]
