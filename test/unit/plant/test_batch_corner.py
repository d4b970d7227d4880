"""The batched fast corner equals the scalar corner lane by lane (B = 1 and a mixed batch).

Each case runs the front quarter car on an ISO road closed through a scalar
:class:`Corner` (every damping law, the shunt power stage, an injected fault),
records the excitation of every step, replays it into a :class:`BatchCorner` built
from an identically configured corner and compares every output field of every step.
Tolerance: 1e-12 of the largest magnitude the output reaches over the run (the
energy balance residual, a difference of energies, against the mechanical energy);
flags and states exactly, except the cavitation flag while the cavity is a rounding
residue (< 1e-18 m³: numpy's and libm's ``pow``/``exp`` differ in the last bit).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest

from regen_suspension.faults import FaultCode
from regen_suspension.plant.batch_corner import OUTPUT_FIELDS, BatchCorner, CornerOutputs
from test.unit.plant.batch_helpers import CAV_BIT, DT, EXACT_FIELDS, LAWS, law_runs, make_corner, road_run

_EXACT = EXACT_FIELDS
_CAV_BIT = CAV_BIT
_N = 1000


def _compare(ref: list[Any], got: Sequence[Mapping[str, Any]], lane: int = 0) -> None:
    s = {f: np.array([float(getattr(o, f)) for o in ref]) for f in OUTPUT_FIELDS}
    b = {f: np.array([float(r[f][lane]) for r in got]) for f in OUTPUT_FIELDS}
    residue = (s["cavity_volume"] < 1e-18) & (b["cavity_volume"] < 1e-18)
    for f in OUTPUT_FIELDS:
        x, y = s[f], b[f]
        if f in _EXACT:
            np.testing.assert_array_equal(y, x, err_msg=f)
            continue
        if f == "cavitation":
            np.testing.assert_array_equal(y[~residue], x[~residue], err_msg=f)
            continue
        if f == "fault_flags":
            xi, yi = x.astype(np.int64), y.astype(np.int64)
            np.testing.assert_array_equal(yi & ~_CAV_BIT, xi & ~_CAV_BIT, err_msg=f)
            np.testing.assert_array_equal((yi & _CAV_BIT)[~residue], (xi & _CAV_BIT)[~residue], err_msg=f)
            continue
        np.testing.assert_array_equal(np.isnan(y), np.isnan(x), err_msg=f)
        ok = ~np.isnan(x)
        scale_of = s["energy_mechanical"] if f == "energy_residual" else x
        scale = float(np.max(np.abs(scale_of[ok]))) if ok.any() else 0.0
        err = float(np.max(np.abs(x[ok] - y[ok]))) if ok.any() else 0.0
        assert err <= 1e-12 * scale, f"{f}: max |Δ| {err:.3e} > 1e-12 × {scale:.3e}"


def _replay(
    batch: BatchCorner, exc: list[dict[str, Any]], faults: dict[int, tuple[str, float]] | None = None
) -> list[CornerOutputs]:
    out = []
    for k, e in enumerate(exc):
        if faults and k in faults:
            batch.inject_fault(0, *faults[k])
        zs = None if e["zs"] is None else [e["zs"]]
        zu = None if e["zu"] is None else [e["zu"]]
        out.append(batch.step([e["x"]], [e["v"]], DT, zs, zu, [e["a"]]))
    return out


@pytest.mark.parametrize("case", range(len(LAWS)), ids=[f"{m}-{s or 'inverter'}" for m, _, s in LAWS])
def test_b1_equals_scalar_corner_on_a_road_run(case: int) -> None:
    mode, values, stage = LAWS[case]
    cal = ("prototype", "design")[case % 2]
    exc, ref = road_run(make_corner(cal, mode, values, stage), _N)
    got = _replay(BatchCorner.from_corners([make_corner(cal, mode, values, stage)]), exc)
    _compare(ref, got)
    # the run is not trivial: the rotor turns and the machine carries current
    assert max(o.pump_speed for o in ref) > 50.0
    if mode != "open_circuit":
        assert max(abs(o.current_q) for o in ref) > 0.1


@pytest.mark.parametrize("calibration", ["prototype", "design"])
def test_b1_equals_scalar_corner_with_injected_faults(calibration: str) -> None:
    # overcurrent trips the state machine (S3, bridge off: the diode bridge); a timeout is a corner fault
    faults = {200: ("EXCITATION_TIMEOUT", 0.05), 400: ("OVERCURRENT", 0.02)}
    exc, ref = road_run(make_corner(calibration, "constant_ceq", {"ceq_mA_per_rpm": 20.0}, None), _N, faults=faults)
    got = _replay(
        BatchCorner.from_corners([make_corner(calibration, "constant_ceq", {"ceq_mA_per_rpm": 20.0}, None)]),
        exc,
        faults,
    )
    _compare(ref, got)
    states = [o.control_state for o in ref]
    assert states[0] == 2 and states[-1] == 3
    assert any(o.fault_flags & (1 << FaultCode.EXCITATION_TIMEOUT) for o in ref)


def test_mixed_batch_lanes_equal_their_scalar_corners() -> None:
    # every law and both calibrations in one batch, each lane on its own road
    n = 400
    runs, templates = [], []
    for j, (mode, values, stage) in enumerate(LAWS):
        cal = ("design", "prototype")[j % 2]
        runs.append(road_run(make_corner(cal, mode, values, stage), n, seed=10 + j, semi_active=True))
        templates.append(make_corner(cal, mode, values, stage))
    batch = BatchCorner.from_corners(templates)
    got = []
    for k in range(n):
        e = [r[0][k] for r in runs]
        got.append(
            batch.step(
                [x["x"] for x in e],
                [x["v"] for x in e],
                DT,
                [x["zs"] for x in e],
                [x["zu"] for x in e],
                [x["a"] for x in e],
            )
        )
    for j, (_, ref) in enumerate(runs):
        _compare(ref, got, lane=j)


def test_lanes_share_templates_and_commands_act_per_lane() -> None:
    c = make_corner("prototype", "constant_ceq", {"ceq_mA_per_rpm": 6.0}, None)
    batch = BatchCorner.from_corners([c], lanes=[0, 0, 0])
    assert batch.B == 3
    assert batch.command(1, "idle") == (True, 1)
    x = np.full(3, 0.01)
    v = np.full(3, 0.3)
    for _ in range(50):
        out = batch.step(x, v, DT)
    np.testing.assert_array_equal(out["control_state"], [2, 1, 2])
    assert out["power_dc"][0] == out["power_dc"][2]
    assert out["power_dc"][1] == 0.0 and out["power_dc"][0] != 0.0
    with pytest.raises(ValueError, match="command"):
        batch.command(0, "start")
    with pytest.raises(ValueError, match="dt_s"):
        batch.step(x, v, 0.0)


def test_b1_correction_equals_the_scalar_corners() -> None:
    # Corner.correct (the coupling correction): redo each step with the realised mean velocity
    exc, _ = road_run(make_corner("design", "skyhook", LAWS[3][1], None), 400)
    ref = make_corner("design", "skyhook", LAWS[3][1], None)
    ref.enable_correction()
    batch = BatchCorner.from_corners([make_corner("design", "skyhook", LAWS[3][1], None)])
    fixed_ref, fixed_got = [], []
    for k, e in enumerate(exc[:-1]):
        ref.step(e["x"], e["v"], DT, e["zs"], e["zu"], stroke_acceleration_mps2=e["a"])
        batch.step_corrected([e["x"]], [e["v"]], DT, [e["zs"]], [e["zu"]], [e["a"]])
        vbar = (exc[k + 1]["x"] - e["x"]) / DT
        fixed_ref.append(ref.correct(vbar))
        fixed_got.append(batch.correct([vbar]))
    _compare(fixed_ref, fixed_got)
    assert not batch.can_correct
    with pytest.raises(RuntimeError, match="correct"):
        batch.correct([0.0])


def test_lanes_are_bit_identical_alone_and_in_a_batch() -> None:
    # a lane's numbers do not depend on what else the batch holds (the kernels' per-lane state,
    # scratch rows and table hints, the diode lanes finished after the others, the thermal steps)
    n = 300
    runs, templates = law_runs(n, 30)
    lanes = [0, 3, 8, 1, 7, 4, 2, 6, 5, 0, 8]
    batch = BatchCorner.from_corners(templates, lanes)
    alone = [BatchCorner.from_corners([templates[t]]) for t in lanes]
    # lanes 1 and 9 trip (overcurrent: S3, the body diodes), lane 4 has a corner fault
    faults = {60: [(1, "OVERCURRENT", 0.02), (4, "EXCITATION_TIMEOUT", 0.05)], 150: [(9, "OVERCURRENT", 0.0)]}
    got: list[CornerOutputs] = []
    ref: list[list[CornerOutputs]] = [[] for _ in lanes]
    for k in range(n - 1):
        for lane, code, dur in faults.get(k, []):
            batch.inject_fault(lane, code, dur)
            alone[lane].inject_fault(0, code, dur)
        e = [runs[t][k] for t in lanes]
        nxt = [runs[t][k + 1] for t in lanes]
        cols = {name: np.array([x[name] for x in e]) for name in ("x", "v", "zs", "zu", "a")}
        vbar = np.array([(b["x"] - a["x"]) / DT for a, b in zip(e, nxt, strict=True)])
        batch.step_corrected(cols["x"], cols["v"], DT, cols["zs"], cols["zu"], cols["a"])
        got.append(batch.correct(vbar))
        for j, one in enumerate(alone):
            c1 = {name: c[j : j + 1] for name, c in cols.items()}
            one.step_corrected(c1["x"], c1["v"], DT, c1["zs"], c1["zu"], c1["a"])
            ref[j].append(one.correct(vbar[j : j + 1]))
    for j in range(len(lanes)):
        for f in OUTPUT_FIELDS:
            np.testing.assert_array_equal(
                np.array([r[f][j] for r in got]), np.array([r[f][0] for r in ref[j]]), err_msg=f"lane {j}: {f}"
            )
    assert {int(got[-1]["control_state"][j]) for j in (1, 9)} == {3}


def test_b1_equals_scalar_corner_across_the_angle_rebase() -> None:
    # the drive rewinds its angle by whole turns past 1e6 rad, the Hall estimator with it
    def near_rebase() -> Any:
        c = make_corner("prototype", "constant_ceq", {"ceq_mA_per_rpm": 6.0}, None)
        c.drive._theta = 1e6 - 40.0
        c.drive.hall.reset(1e6 - 40.0)
        return c

    exc, ref = road_run(near_rebase(), 400)
    got = _replay(BatchCorner.from_corners([near_rebase()]), exc)
    _compare(ref, got)
    assert ref[0].electrical_angle != ref[-1].electrical_angle
    assert max(o.pump_speed for o in ref) > 50.0
