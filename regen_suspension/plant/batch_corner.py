"""Array-first fast corner: B fast-fidelity corners stepped at once from one set of arrays.

:class:`BatchCorner` steps B variants of :class:`~regen_suspension.plant.corner.Corner`
(``fidelity="fast"``) together, each lane with its own calibration, damping law and
values, power stage and gains: twin-tube cylinder with cavitation, quasi-static
pump-inlet node, implicit-midpoint rotor, the averaged FOC current loop of
:class:`~regen_suspension.plant.drive.FastDrive` on the Hall estimate (the
estimator's edge events are taken lane-wise with masks, as
:meth:`~regen_suspension.control.hall.HallEstimator.advance` takes them), the
state machine's fault logic (Table 5.1), the thermal network, energies and the
non-state-machine faults.

Contract::

    corners = [Corner.from_config(cal, "fast") for cal in ...]   # set law / stage / enable on each
    batch = BatchCorner.from_corners(corners)                    # copies parameters and state
    out = batch.step(stroke_m, stroke_velocity_mps, dt_s, body_velocity_mps=None,
                     hub_velocity_mps=None, stroke_acceleration_mps2=None)  # arrays (B,)
    out["force"], out["force_slope"], out["power_dc"], ...      # CornerOutput field names
    batch.command(lane, "enable" | "idle" | "reset"); batch.inject_fault(lane, code, duration_s)
    out = batch.step_corrected(...)      # as step, with a snapshot (coupling correction)
    fixed = batch.correct(v_mean_real)   # Corner.correct of every lane: redo it with the realised v̄

Every output is an array of B values named as the :class:`CornerOutput` field
(``damping_mode`` is :attr:`BatchCorner.damping_modes`). With B = 1 the numbers
equal those of the scalar corner (tested to 1e-12 relative over road runs with
every damping law and with an injected fault).

Technique (docs/batch.md): vectorised numpy over B. Every lane-dependent branch of
the scalar step is evaluated for all lanes and selected with ``np.where``; the rare
branches (the Hall estimator's edges and 1/elapsed decay, the voltage limit, the
bridge-off diode bridge) run on the subset of lanes that take them. The
bridge-off diode bridge below its onset (a PWM-period loop with an exact
turn-off) calls the lane's own scalar drive (:meth:`Drive._diode`), the
thermal stepping matrices and the winding resistance come from the lanes'
scalar objects, so those parts are not written twice.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regen_suspension.faults import STATE_MACHINE_FAULTS, fault_code
from regen_suspension.physics.hydraulics import P_ATM_PA, MonotoneTable
from regen_suspension.plant.corner import Corner, corner_output_fields

__all__ = ["LAW_CODES", "OUTPUT_FIELDS", "BatchCorner", "LaneTable"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: damping mode -> lane code
LAW_CODES: dict[str, int] = {
    "constant_ceq": 0,
    "linear": 1,
    "shunt": 2,
    "skyhook": 3,
    "groundhook": 4,
    "open_circuit": 5,
    "short_circuit": 6,
}
_STAGE_CODES = {"inverter": 0, "diode_bridge": 1, "shunt": 2}
_SECTOR = math.pi / 3.0
_TWO_PI = 2.0 * math.pi
_N_CODES = 16
_SM_CODES = tuple(int(c) for c in STATE_MACHINE_FAULTS)
_OC, _OT, _OV = 0, 1, 2
_CAV_BIT = 1 << 7
_OVP_BIT = 1 << 6


def _arr(values: Sequence[float]) -> FloatArray:
    return np.asarray(values, dtype=np.float64)


def _thermal(c: Corner) -> Any:
    return c.thermal


def _sm(c: Corner) -> Any:
    return c.state_machine


def _where(m: Any, a: Any, b: Any) -> Any:
    """``np.where(m, a, b)`` for float64/int64 values, branch-free (a bitwise select: exact, and
    3-4x faster than ``np.where`` on a large mask that varies from lane to lane)."""
    if m.size < 512:
        return np.where(m, a, b)
    ta = a.dtype if isinstance(a, np.ndarray) else np.dtype(type(a))
    tb = b.dtype if isinstance(b, np.ndarray) else np.dtype(type(b))
    if ta.kind in "iu" and tb.kind in "iu":
        kind: Any = np.int64
    elif ta.kind in "iuf" and tb.kind in "iuf":
        kind = np.float64
    else:
        return np.where(m, a, b)
    if not isinstance(a, np.ndarray) or a.dtype != kind or a.shape != m.shape:
        a = np.full(m.shape, a, dtype=kind) if np.ndim(a) == 0 else np.asarray(a, dtype=kind)
    if not isinstance(b, np.ndarray) or b.dtype != kind or b.shape != m.shape:
        b = np.full(m.shape, b, dtype=kind) if np.ndim(b) == 0 else np.asarray(b, dtype=kind)
    ai = a.view(np.int64)
    bi = b.view(np.int64)
    mk = m.view(np.int8).astype(np.int64)
    np.negative(mk, out=mk)
    ai = ai ^ bi
    ai &= mk
    ai ^= bi
    return ai.view(kind)


def _cexp(z: Any) -> Any:
    """e^z as ``cmath.exp`` computes it: e^x (cos y + i sin y)."""
    ex = np.exp(z.real)
    out = np.empty(z.shape, dtype=np.complex128)
    out.real = ex * np.cos(z.imag)
    out.imag = ex * np.sin(z.imag)
    return out


def _csqrt(z: Any) -> Any:
    """Principal square root, by the algorithm of ``cmath.sqrt`` (scaled by 1/8 against overflow)."""
    x, y = z.real, z.imag
    ax = np.abs(x) / 8.0
    s = 2.0 * np.sqrt(ax + np.hypot(ax, np.abs(y) / 8.0))
    d = np.abs(y) / (2.0 * s)
    out = np.empty(z.shape, dtype=np.complex128)
    pos = x >= 0.0
    out.real = _where(pos, s, d)
    out.imag = np.copysign(_where(pos, d, s), y)
    return out


def _crecip(z: Any) -> Any:
    """1/z for complex arrays (a real division by |z|²)."""
    a, b = z.real, z.imag
    den = a * a + b * b
    out = np.empty(z.shape, dtype=np.complex128)
    out.real = a / den
    out.imag = -b / den
    return out


def _cdivr(z: Any, r: Any) -> Any:
    """z / r for a real r, part by part (what Python's complex / float gives)."""
    out = np.empty(np.broadcast(z, r).shape, dtype=np.complex128)
    out.real = z.real / r
    out.imag = z.imag / r
    return out


class LaneTable:
    """A :class:`MonotoneTable` per lane, evaluated on arrays; ``eval_slope`` equals each lane's
    ``table.eval_slope(x)``.

    The lanes' knots are concatenated (each table padded with ∓inf) and every lane keeps the
    knot interval of its last query: a query walks from there (a step's queries move by a few
    knots at most), and the lanes still not bracketed after a few moves are located by
    bisection. The walk ends on the interval ``bisect_right`` gives, so the values are those
    of the scalar table exactly.
    """

    _WALK = 3

    def __init__(self, tables: Sequence[MonotoneTable], walk: bool = True) -> None:
        self.walk = walk
        uniq: dict[int, int] = {}
        xs: list[FloatArray] = []
        ys: list[FloatArray] = []
        ss: list[FloatArray] = []
        offs: list[int] = []
        sizes: list[int] = []
        off = 0
        lane_group = []
        for t in tables:
            key = id(t)
            if key not in uniq:
                uniq[key] = len(xs)
                x = _arr(t.x)
                n = x.size
                xs.append(np.concatenate(([-np.inf], x, [np.inf])))
                ys.append(np.concatenate(([0.0], _arr(t.y), [0.0])))
                ss.append(np.concatenate(([0.0], _arr(t._s), [0.0, 0.0])))
                offs.append(off)
                sizes.append(n)
                off += n + 2
            lane_group.append(uniq[key])
        g = np.asarray(lane_group, dtype=np.int64)
        self._xe = np.concatenate(xs)
        self._ye = np.concatenate(ys)
        self._se = np.concatenate(ss)
        self._group_x = [x[1:-1] for x in xs]
        self._off = np.asarray(offs, dtype=np.int64)[g]
        self._nmax = np.asarray(sizes, dtype=np.int64)[g] - 2
        self._lane_group = g
        self._group_lanes = [np.nonzero(g == k)[0] for k in range(len(xs))]
        self._j = self._off + 1  # per lane: index in the padded knots with xe[j] <= x < xe[j + 1]

    def _search(self, xq: FloatArray) -> IntArray:
        """Bisection of every lane (``searchsorted`` per group of lanes sharing a table)."""
        if len(self._group_x) == 1:
            return np.asarray(self._off + np.searchsorted(self._group_x[0], xq, side="right"))
        j = np.empty(xq.shape, dtype=np.int64)
        for g, lanes in enumerate(self._group_lanes):
            j[lanes] = self._off[lanes] + np.searchsorted(self._group_x[g], xq[lanes], side="right")
        return j

    def _locate(self, xq: FloatArray) -> IntArray:
        if not self.walk:
            return self._search(xq)
        xe = self._xe
        j = self._j
        for _ in range(self._WALK):
            up = xe[j + 1] <= xq
            dn = xe[j] > xq
            if not (up.any() or dn.any()):
                self._j = j
                return j
            j = j + up - dn
        bad = np.nonzero((xe[j + 1] <= xq) | (xe[j] > xq))[0]
        if bad.size:
            gb = self._lane_group[bad]
            for g, gx in enumerate(self._group_x):
                lanes = bad[gb == g]
                if lanes.size:
                    j[lanes] = self._off[lanes] + np.searchsorted(gx, xq[lanes], side="right")
        self._j = j
        return j

    def eval_slope(self, xq: FloatArray, j: IntArray | None = None) -> tuple[FloatArray, FloatArray]:
        """Value and slope of each lane's table at ``xq`` (shape (B,)); ``j``: the knot intervals
        of another table with the same knots, located at the same ``xq`` (:meth:`locate`)."""
        if j is None:
            j = self._locate(xq)
        off = self._off
        # bisect_right - 1, clipped to the first/last interval, as MonotoneTable.eval_slope
        i = np.minimum(np.maximum(j - off - 1, 0), self._nmax) + off + 1
        s = self._se[i]
        return self._ye[i] + s * (xq - self._xe[i]), s

    def __call__(self, xq: FloatArray) -> FloatArray:
        return self.eval_slope(xq)[0]

    def locate(self, xq: FloatArray) -> IntArray:
        """Each lane's knot interval at ``xq`` (for :meth:`eval_slope` of a table with the same knots)."""
        return self._locate(xq)

    def same_knots(self, other: LaneTable) -> bool:
        """Both tables have the same knots in every lane."""
        return bool(np.array_equal(self._xe, other._xe) and np.array_equal(self._off, other._off))


class _Valve:
    """:meth:`ValveAssembly.drop_and_slope` of each lane on arrays (q >= 0)."""

    def __init__(self, valves: Sequence[Any]) -> None:
        # the flow jumps by many knots of this quadratic grid from step to step: bisect
        self.table = LaneTable([v._table for v in valves], walk=False)
        self.q_max = _arr([v.q_max for v in valves])
        self.dp_max = _arr([v._dp_max for v in valves])
        self.slope0 = _arr([v._table.eval_slope(0.0)[1] for v in valves])

    def drop_and_slope(self, q: FloatArray, j: IntArray | None = None) -> tuple[FloatArray, FloatArray]:
        dp, s = self.table.eval_slope(q, j)
        r = q / self.q_max
        hi = q > self.q_max
        if hi.any():
            dp = _where(hi, self.dp_max * r * r, dp)
            s = _where(hi, 2.0 * self.dp_max * r / self.q_max, s)
        lo = q <= 0.0
        if lo.any():
            dp = _where(lo, 0.0, dp)
            s = _where(lo, self.slope0, s)
        return dp, s


def _sel(a: Any, idx: Any) -> Any:
    """``a[idx]`` of a per-lane array, ``a`` itself for a number shared by every lane."""
    return a[idx] if isinstance(a, np.ndarray) else a


def _lanes(const: dict[str, Any], name: str, idx: Any) -> Any:
    v = const[name]
    return v[idx] if isinstance(v, np.ndarray) else v


class _HallLanes:
    """The Hall estimator state and constants of a subset of lanes (local copies, stored back at the end)."""

    def __init__(self, b: BatchCorner, idx: IntArray) -> None:
        self.k = b.h_k[idx]
        self.cnt = b.h_count[idx]
        self.es = b.h_edges[idx]
        self.P = b.h_P[idx]
        self.raw = b.h_raw[idx]
        self.s = b.h_s[idx]
        self.ang = b.h_ang[idx]
        self.thp = b.h_thp[idx]
        # the estimator's constants: one number when every lane has the same (the usual case)
        u = b._hall_const
        self.pp, self.T, self.alpha, self.lnb = (_lanes(u, n, idx) for n in ("pp", "h_T", "h_alpha", "h_lnb"))
        self.ept, self.tout, self.wmin = (_lanes(u, n, idx) for n in ("h_ept", "h_tout", "h_wmin"))
        self.cmin_inf, self.cmin = _lanes(u, "h_cmin_inf", idx), _lanes(u, "h_cmin", idx)

    def store(self, b: BatchCorner, idx: IntArray, theta_last: FloatArray) -> None:
        b.h_k[idx] = self.k
        b.h_count[idx] = self.cnt
        b.h_edges[idx] = self.es
        b.h_P[idx] = self.P
        b.h_raw[idx] = self.raw
        b.h_s[idx] = self.s
        b.h_ang[idx] = self.ang
        b.h_thp[idx] = theta_last


class BatchCorner:
    """B fast corners stepped together (see the module docstring).

    Build it with :meth:`from_corners` from configured scalar corners; the scalar
    objects stay the source of every parameter and are used for the rare paths.
    """

    def __init__(self, corners: Sequence[Corner], lanes: Sequence[int] | None = None) -> None:
        if not corners:
            raise ValueError("corners: need at least one corner")
        for c in corners:
            if c.fidelity != "fast":
                raise ValueError(f"fidelity: the batched corner is the fast corner, got {c.fidelity!r}")
            if c.thermal is None or c.state_machine is None:
                raise ValueError("corners: the batched corner needs corners with a thermal network and state machine")
        # lane j is a copy of corners[lanes[j]] (the scalar objects are read, never stepped)
        self.corners = list(corners) if lanes is None else [corners[int(i)] for i in lanes]
        self.B = len(self.corners)
        self._params()
        self._load_state()

    @classmethod
    def from_corners(cls, corners: Sequence[Corner], lanes: Sequence[int] | None = None) -> BatchCorner:
        """The batch of ``corners`` (parameters, law, power stage and present state copied).

        ``lanes`` (optional): lane j is a copy of ``corners[lanes[j]]``, so that B lanes
        need only as many scalar corners as there are distinct set-ups.
        """
        return cls(corners, lanes)

    # ------------------------------------------------------------------ parameters
    def _params(self) -> None:
        cs = self.corners
        drv = [c.drive for c in cs]
        circ = [c.circuit for c in cs]

        def a(f: Any) -> FloatArray:
            return _arr([f(c) for c in cs])

        self.A_p, self.A_r, self.A_a = a(lambda c: c.A_p), a(lambda c: c.A_r), a(lambda c: c.A_a)
        self.V_g, self.p_vap, self.f_static = a(lambda c: c.V_g), a(lambda c: c.p_vap), a(lambda c: c.f_static)
        self.J = a(lambda c: c.J)
        self.t_st, self.w_s, self.c_m, self.c_2 = (_arr([c._tl[j] for c in cs]) for j in range(4))
        self.f_c, self.f_st, self.f_vs = a(lambda c: c._f_c), a(lambda c: c._f_st), a(lambda c: c._f_vs)
        acc = [c.circuit.accumulator for c in cs]
        self.acc_c = _arr([x._c for x in acc])
        self.acc_g = _arr([x.gamma for x in acc])
        self.acc_v0 = _arr([x.v0 for x in acc])
        self.acc_p0 = _arr([x.p0 for x in acc])
        if np.any(self.acc_g == 1.0):
            raise ValueError("accumulator.polytropic_index: the batched corner needs γ > 1")
        # the node's three queries of a step lie far apart on its fine grid: bisect
        self.node = LaneTable([c.circuit._node for c in cs], walk=False)
        self.refill = LaneTable([c._base_refill for c in cs])
        self.freewheel = LaneTable([c._freewheel_flow for c in circ])
        self.base_valve = _Valve([c.base_valve for c in circ])
        self.piston_valve = _Valve([c.piston_valve for c in circ])
        self._valves_share_knots = self.base_valve.table.same_knots(self.piston_valve.table)
        rv = [c.relief for c in circ]
        self.rv_dp = _arr([c.params.relief_dp_Pa for c in circ])
        self.rv_leak = _arr([r.p.leak_area_m2 for r in rv])
        self.rv_open = _arr([r.p.open_area_m2 for r in rv])
        self.rv_crack = _arr([r.p.cracking_dp_Pa for r in rv])
        self.rv_full = _arr([r.p.full_open_dp_Pa for r in rv])
        self.rv_cd = _arr([r.p.discharge_coefficient for r in rv])
        self.rv_rho = _arr([r.rho for r in rv])
        self.rv_re_nu = _arr([r._re_nu for r in rv])
        self.rv_s2r = _arr([r._sqrt2rho for r in rv])
        self.rv_slope = _arr([r._slope for r in rv])
        pumps = [c.pump for c in circ]
        self.leak_a = _arr([p._a_lo for p in pumps])
        self.leak_b = _arr([p._b for p in pumps])
        if np.any(_arr([p._dpj for p in pumps]) <= 1.0):
            raise ValueError("pump_losses.leak_jump_dp_Pa: the batched corner needs a jump above 1 Pa")
        self.i_trip, self.v_trip = a(lambda c: c._i_trip), a(lambda c: c._v_trip)
        self.tw_trip, self.tm_trip = a(lambda c: c._tw_trip), a(lambda c: c._tm_trip)
        self.th_k = np.array([c._th_k for c in cs], dtype=float)  # (B, 3)
        self.th_upd = a(lambda c: c.thermal_update_s)
        self.r_step = a(lambda c: c._r_step_K)
        self.ctrl_from_bus = np.array([c._ctrl_from_bus for c in cs])
        # thermal groups (same parameters: same stepping matrices)
        th_key: dict[Any, int] = {}
        tg = []
        self._th_nets: list[Any] = []
        for c in cs:
            net: Any = c.thermal
            if net.params not in th_key:
                th_key[net.params] = len(self._th_nets)
                self._th_nets.append(net)
            tg.append(th_key[net.params])
        self._th_group = np.asarray(tg)
        self.ambient = _arr([n.params.ambient_C for n in self._th_nets])[self._th_group]
        # drive
        self.K_e = _arr([d._K_e for d in drv])
        self.R_c = _arr([d._R_c for d in drv])
        self.L = _arr([d._L for d in drv])
        self.pp = np.array([d._pp for d in drv])
        self.V_dc = _arr([d._V_dc for d in drv])
        self.V_lim = _arr([d._V_lim for d in drv])
        self.I_max = _arr([d._I_max for d in drv])
        self.K_p = _arr([d._K_p for d in drv])
        self.K_i = _arr([d._K_i for d in drv])
        self.k_sw = _arr([d._k_sw for d in drv])
        self.P_ctrl = _arr([d._P_ctrl for d in drv])
        self.ctrl_bus = np.array([d._ctrl_bus for d in drv])
        self.tau_f = _arr([d._tau_f for d in drv])
        self.w_min = _arr([d._w_min for d in drv])
        self.f_s = _arr([d._f_s for d in drv])
        self.R_nom = _arr([d.params.phase_resistance_ohm for d in drv])
        self.K_t = _arr([d.params.torque_constant_Nm_per_A for d in drv])
        self.tau = _arr([d.params.transmission_ratio_m_per_rad for d in drv])
        self._dt_cache = -1.0
        self._phif = np.zeros(self.B)
        self._settings()
        # hall
        hs = [d.hall for d in drv]
        self.h_T = _arr([h.sample_period_s for h in hs])
        self.h_edge = _arr([h.edge_angle_mech for h in hs])
        self.h_tout = np.array([h.timeout_samples for h in hs], dtype=np.int64)
        self.h_wmin = _arr([h.min_speed for h in hs])
        self.h_alpha = _arr([h.alpha for h in hs])
        self.h_lnb = _arr([h._ln_beta for h in hs])
        self.h_ept = _arr([h._e_per_t for h in hs])
        cmin = _arr([h._c_min for h in hs])
        self.h_cmin_inf = ~(cmin < 1e18)
        self.h_cmin = np.floor(_where(self.h_cmin_inf, 0.0, cmin)).astype(np.int64)
        # the same constant in every lane: kept as one number for the event passes
        self._hall_const: dict[str, Any] = {}
        for n in ("pp", "h_T", "h_alpha", "h_lnb", "h_ept", "h_tout", "h_wmin", "h_cmin_inf", "h_cmin"):
            arr: NDArray[Any] = getattr(self, n)
            self._hall_const[n] = arr[0].item() if bool(np.all(arr == arr[0])) else arr

    def _settings(self) -> None:
        """Law, power stage and their gains of each lane, from the scalar drives."""
        drv = [c.drive for c in self.corners]
        self.law = np.array([LAW_CODES[d.law.mode] for d in drv], dtype=np.int64)
        self.k_lin = _arr([d._k_lin for d in drv])
        self.law_coef = _arr([d.law.coefficient_Nspm for d in drv])
        self.law_sky = _arr([d.law.skyhook_gain_Nspm for d in drv])
        self.law_gnd = _arr([d.law.groundhook_gain_Nspm for d in drv])
        self.stage = np.array([_STAGE_CODES[d.power_stage.value] for d in drv], dtype=np.int64)
        self.load_R = _arr([d._load_R for d in drv])
        self.inverter = self.stage == 0
        self.linear_law = self.k_lin >= 0.0
        self.needs_aux = np.isin(self.law, (3, 4)) & self.inverter
        self.damping_modes = [c._damping_mode for c in self.corners]
        self._V0_lane = _arr([d._V_0 for d in drv])
        self.ctrl_from_bus = np.array([c._ctrl_from_bus for c in self.corners])

    # ------------------------------------------------------------------ state
    def _load_state(self) -> None:
        cs = self.corners
        drv = [c.drive for c in cs]

        def a(f: Any) -> FloatArray:
            return _arr([f(c) for c in cs])

        self.omega = a(lambda c: c.omega)
        self.v_gas = a(lambda c: c.v_gas)
        self.v_cav = a(lambda c: c.v_cav)
        self.t_pred = a(lambda c: c._t_pred)
        self.k_pred = a(lambda c: c._k_pred)
        self.k = np.array([c.k for c in cs], dtype=np.int64)
        self.e_mech, self.e_dc, self.e_loss = a(lambda c: c.e_mech), a(lambda c: c.e_dc), a(lambda c: c.e_loss)
        self.e_load, self.e_hyd, self.e_kin = a(lambda c: c.e_load), a(lambda c: c.e_hyd), a(lambda c: c.e_kin)
        self.e_gas0 = a(lambda c: c.e_gas0)
        self.stroke_integral = a(lambda c: c.stroke_integral)
        self.e_oil = a(lambda c: c._e_oil)
        self.e_mag0 = a(lambda c: c._e_mag0)
        self.th_acc = np.array([c._th_acc for c in cs], dtype=float)
        self.rise = np.array([_thermal(c)._rise for c in cs], dtype=np.float64)
        self.temps = np.array([c._temps for c in cs], dtype=float)
        self.r_temp = a(lambda c: c._r_temp_C)
        self.R = _arr([d._R for d in drv])
        self.i = np.array([d._i for d in drv], dtype=complex)
        self.theta = _arr([d._theta for d in drv])
        self.ctrl_active = np.array([d.current_controller.active for d in drv])
        self.integ = np.array([d.current_controller.integrator for d in drv], dtype=complex)
        hs = [d.hall for d in drv]
        self.h_k = np.array([h._k for h in hs], dtype=np.int64)
        self.h_count = np.array([h._count for h in hs], dtype=np.int64)
        self.h_edges = np.array([h._edges_seen for h in hs], dtype=np.int64)
        self.h_P = _arr([h._period_speed for h in hs])
        self.h_raw = _arr([h.speed_raw for h in hs])
        self.h_s = _arr([h.speed for h in hs])
        self.h_ang = _arr([h.angle_cumulative for h in hs])
        self.h_thp = _arr([h._theta_prev for h in hs])
        # state machine: state, injected conditions (remaining s, one-step), measured
        self.sm_state = np.array([int(_sm(c)._state) for c in cs], dtype=np.int64)
        self.inj_on = np.zeros((self.B, _N_CODES), dtype=bool)
        self.inj_rem = np.zeros((self.B, _N_CODES))
        self.inj_one = np.zeros((self.B, _N_CODES), dtype=bool)
        self.meas = np.zeros((self.B, _N_CODES), dtype=bool)
        for j, c in enumerate(cs):
            sm = _sm(c)
            for kind, inj in sm._injected.items():
                self.inj_on[j, int(kind)] = True
                self.inj_rem[j, int(kind)] = inj.remaining_s
                self.inj_one[j, int(kind)] = inj.one_step
            for kind in sm._measured:
                self.meas[j, int(kind)] = True
            for code, rem in c._faults.items():
                self.inj_on[j, code] = True
                self.inj_rem[j, code] = rem
        self._any_inj = bool(self.inj_on.any())
        self._snap: dict[str, Any] | None = None
        self._last_args: tuple[Any, ...] = ()
        self._trial_args: tuple[Any, ...] = ()

    # ------------------------------------------------------------------ control
    @property
    def bridge_on(self) -> BoolArray:
        """True where the lane is in S2 EXECUTING."""
        return np.asarray(self.sm_state == 2)

    def command(self, lane: int, name: str) -> tuple[bool, int]:
        """``"enable"`` (S1→S2), ``"idle"`` (S2→S1), ``"reset"`` (S3→S1 without faults) of one lane."""
        if name not in ("enable", "idle", "reset"):
            raise ValueError(f"command: must be enable, idle or reset, got {name!r}")
        self._snap = None  # a command after a step: that step stays as it was (Corner._drop_snapshot)
        st = int(self.sm_state[lane])
        sm_codes = list(_SM_CODES)
        active = bool(self.inj_on[lane, sm_codes].any() or self.meas[lane, sm_codes].any())
        ok = False
        if name == "enable" and st == 1 and not active:
            self.sm_state[lane], ok = 2, True
        elif name == "idle" and st == 2:
            self.sm_state[lane], ok = 1, True
        elif name == "reset" and st == 3 and not active:
            self.sm_state[lane], ok = 1, True
        return ok, int(self.sm_state[lane])

    def inject_fault(self, lane: int, code: str | int, duration_s: float) -> None:
        """Raise fault ``code`` on ``lane`` for ``duration_s`` (as :meth:`Corner.inject_fault`)."""
        num = int(fault_code(code))
        d = float(duration_s)
        if math.isnan(d) or d < 0.0:
            raise ValueError(f"duration_s: must be >= 0, got {duration_s!r}")
        self._snap = None  # as Corner._drop_snapshot
        self.inj_on[lane, num] = True
        if num in _SM_CODES:
            self.inj_rem[lane, num] = d
            self.inj_one[lane, num] = d == 0.0
        else:
            self.inj_rem[lane, num] = d if d > 0.0 else 1e-12
            self.inj_one[lane, num] = False
        self._any_inj = True

    # ------------------------------------------------------------------ hall
    def _hold(self, s: Any, w: Any, L: Any, alpha: Any, lnb: Any) -> tuple[Any, Any]:
        bL = np.exp(L * lnb)
        d = s - w
        return w + d * bL, L * w + d * (1.0 - bL) * (1.0 - alpha) / alpha

    def _hall_advance(self, theta0: FloatArray, dtheta: FloatArray, n: IntArray) -> FloatArray:
        """:meth:`HallEstimator.advance` of every lane; returns the mean filtered speed."""
        S = _SECTOR
        k, P, s = self.h_k, self.h_P, self.h_s
        c1 = self.h_count + n
        lim = (k + 1) * S
        last_theta = theta0 + (n - 1) * dtheta
        fast = (
            ((dtheta <= 0.0) | (last_theta < lim))
            & (self.h_edges > 1)
            & (P >= self.h_wmin)
            & (c1 * P <= self.h_ept)
            & (c1 <= self.h_tout)
        )
        alpha = self.h_alpha
        bL = np.exp(n * self.h_lnb)
        d = s - P
        mean = P + d * (1.0 - bL) * (1.0 - alpha) / (alpha * n)
        ang = self.h_ang + self.pp * P * self.h_T * n
        if fast.all():
            self.h_count = c1
            self.h_s = P + d * bL
            self.h_raw = P.copy()
            self.h_ang = _where(ang < lim, ang, lim)
            self.h_thp = last_theta
            return mean
        slow = np.nonzero(~fast)[0]
        fi = np.nonzero(fast)[0]
        self.h_count[fi] = c1[fi]
        self.h_s = _where(fast, P + d * bL, s)
        self.h_raw = _where(fast, P, self.h_raw)
        self.h_ang = _where(fast, _where(ang < lim, ang, lim), self.h_ang)
        self.h_thp = _where(fast, last_theta, self.h_thp)
        mean[slow] = self._hall_events(slow, theta0[slow], dtheta[slow], n[slow])
        return mean

    def _hall_events(self, idx: IntArray, th0: FloatArray, dth: FloatArray, nn: IntArray) -> FloatArray:
        """The event loop of :meth:`HallEstimator.advance` on the lanes ``idx``.

        Each pass takes every still-active lane to its next edge (the stretch without an
        edge, then the edge); the arrays shrink to the lanes that have another edge.
        """
        S = _SECTOR
        st = _HallLanes(self, idx)
        total = np.zeros(idx.size)
        m = np.zeros(idx.size, dtype=np.int64)
        pos = dth > 0.0
        dth_safe = _where(pos, dth, 1.0)
        a = np.arange(idx.size)
        whole = True  # the first pass takes every lane: no gathers
        while a.size:
            if whole:
                ka, th0a, dtha, nna, ma, posa, dsa = st.k, th0, dth, nn, m, pos, dth_safe
                whole = False
            else:
                ka, th0a, dtha, nna, ma, posa, dsa = st.k[a], th0[a], dth[a], nn[a], m[a], pos[a], dth_safe[a]
            me_f = np.clip(np.ceil(((ka + 1) * S - th0a) / dsa), -1.0, nna)
            me = _where(posa, me_f, nna).astype(np.int64)
            me = _where(posa & (me < ma), ma, me)
            me = me + (posa & (me < nna) & (np.floor((th0a + me * dtha) / S) <= ka))
            L = np.minimum(me, nna) - ma
            ne = L > 0
            if ne.any():
                total[a[ne]] += self._hall_no_edge(st, a[ne], L[ne])
            edge = me < nna
            if not edge.any():
                break
            e = a[edge]
            me_e = me[edge]
            th = th0[e] + me_e * dth[e]
            kk = np.floor(th / S).astype(np.int64)
            es_e = st.es[e]
            P_e = _where(es_e > 0, (kk - st.k[e]) * _sel(st.ept, e) / (st.cnt[e] + 1), st.P[e])
            es_e = es_e + 1
            th_prev = _where(me_e > 0, th0[e] + (me_e - 1) * dth[e], st.thp[e])
            ang_e = kk * S
            interp = (es_e > 1) & (th > th_prev)
            f = (th - kk * S) / _where(interp, th - th_prev, 1.0)
            ang_e = _where(interp, ang_e + _sel(st.pp, e) * P_e * _where(f < 1.0, f, 1.0) * _sel(st.T, e), ang_e)
            w = _where(P_e < _sel(st.wmin, e), 0.0, P_e)
            s_e = st.s[e] + _sel(st.alpha, e) * (w - st.s[e])
            st.P[e], st.es[e], st.k[e], st.cnt[e], st.ang[e], st.raw[e], st.s[e] = P_e, es_e, kk, 0, ang_e, w, s_e
            total[e] += s_e
            m[e] = me_e + 1
            a = e
        st.store(self, idx, th0 + (nn - 1) * dth)
        return np.asarray(total / nn)

    def _hall_no_edge(self, st: _HallLanes, q: IntArray, L: IntArray) -> FloatArray:
        """:meth:`HallEstimator._no_edge` of the local lanes ``q`` over ``L`` samples → Σ of the filter states."""
        S = _SECTOR
        c0 = st.cnt[q]
        c1 = c0 + L
        st.cnt[q] = c1
        P, s, alpha, lnb = st.P[q], st.s[q], _sel(st.alpha, q), _sel(st.lnb, q)
        w_h = _where(P >= _sel(st.wmin, q), P, 0.0)
        cx = (st.es[q] > 1) & (P > 0.0)
        c_h = np.floor(np.minimum(_sel(st.ept, q) / _where(cx, P, 1.0), _sel(st.tout, q))).astype(np.int64)
        # common: no captured speed (plain hold), or the captured speed held over all L samples
        plain = cx & (c1 <= c_h)
        common = ~cx | plain
        total = np.zeros(q.size)
        if common.any():
            s2, tot = self._hold(s, w_h, L, alpha, lnb)
            s = _where(common, s2, s)
            total = _where(common, tot, total)
            st.raw[q] = _where(common, w_h, st.raw[q])
            if plain.any():
                k = st.k[q]
                a2 = st.ang[q] + _sel(st.pp, q) * P * _sel(st.T, q) * L
                lim = (k + 1) * S
                st.ang[q] = _where(plain, _where(a2 < lim, a2, lim), st.ang[q])
        rare = cx & ~plain
        if rare.any():
            r = np.nonzero(rare)[0]
            total[r] = self._hall_no_edge_rare(st, q[r], c0[r], c1[r], c_h[r], w_h[r], s, r)
        st.s[q] = s
        return total

    def _hall_no_edge_rare(
        self,
        st: _HallLanes,
        q: IntArray,
        c0: IntArray,
        c1: IntArray,
        c_h: IntArray,
        w_h: FloatArray,
        s_all: FloatArray,
        r: IntArray,
    ) -> FloatArray:
        """The late-edge part of :meth:`HallEstimator._no_edge`: hold to the expected edge, 1/elapsed decay, timeout."""
        S = _SECTOR
        s = s_all[r]
        P, alpha, lnb, ept, tout = st.P[q], _sel(st.alpha, q), _sel(st.lnb, q), _sel(st.ept, q), _sel(st.tout, q)
        k = st.k[q]
        ang = st.ang[q]
        raw = st.raw[q]
        total = np.zeros(q.size)
        A = c0 < c_h
        if A.any():
            nh = np.minimum(c1, c_h) - c0
            s2, tot = self._hold(s, w_h, nh, alpha, lnb)
            s = _where(A, s2, s)
            total = total + _where(A, tot, 0.0)
            a2 = ang + _sel(st.pp, q) * P * _sel(st.T, q) * nh
            lim = (k + 1) * S
            ang = _where(A, _where(a2 < lim, a2, lim), ang)
            raw = _where(A, w_h, raw)
            c0 = _where(A, c0 + nh, c0)
        ang = _where(c0 < c1, (k + 1) * S, ang)
        ci = _sel(st.cmin_inf, q)
        c_min = np.where(ci, c1, _sel(st.cmin, q)) if isinstance(ci, np.ndarray) else (c1 if ci else _sel(st.cmin, q))
        c_d = np.minimum(np.minimum(c1, tout), c_min)
        # the decay in chunks, on the lanes still decaying (fewer each pass)
        c0 = np.array(c0, dtype=np.int64)
        s = np.array(s, dtype=float)
        raw = np.array(raw, dtype=float)
        d_idx = np.nonzero(c0 < c_d)[0]
        while d_idx.size:
            c0d, cdd = c0[d_idx], c_d[d_idx]
            width = np.maximum(c0d >> 3, 4)
            width = np.where(c0d + width > cdd, cdd - c0d, width)
            w = _sel(ept, d_idx) / (c0d + 0.5 * (width + 1))
            s2, tot = self._hold(s[d_idx], w, width, _sel(alpha, d_idx), _sel(lnb, d_idx))
            s[d_idx] = s2
            total[d_idx] = total[d_idx] + tot
            raw[d_idx] = w
            c0d = c0d + width
            c0[d_idx] = c0d
            d_idx = d_idx[c0d < cdd]
        D = c0 < c1
        if D.any():
            st.P[q] = _where(D & (c1 > tout), 0.0, P)
            s2, tot = self._hold(s, 0.0, c1 - c0, alpha, lnb)
            s = _where(D, s2, s)
            total = total + _where(D, tot, 0.0)
            raw = _where(D, 0.0, raw)
        st.ang[q] = ang
        st.raw[q] = raw
        s_all[r] = s
        return total

    # ------------------------------------------------------------------ drive
    def _reference(
        self, lanes: IntArray, wf: FloatArray, zs: FloatArray | None, zu: FloatArray | None
    ) -> tuple[FloatArray, FloatArray, BoolArray, FloatArray, FloatArray]:
        """:func:`reference_current` of the non-linear laws (short circuit, skyhook, groundhook) on ``lanes``."""
        law = self.law[lanes]
        w = _where(wf > 0.0, wf, 0.0)
        i_d = np.zeros(lanes.size)
        i_q = np.zeros(lanes.size)
        dd = np.zeros(lanes.size)
        dq = np.zeros(lanes.size)
        sc = law == 6
        if sc.any():
            R_t = self.R_nom[lanes] + self.R_c[lanes]
            pp, L, K_e = self.pp[lanes], self.L[lanes], self.K_e[lanes]
            X = pp * w * L
            den = R_t * R_t + X * X
            E = K_e * w
            a_d, a_q = E * X / den, E * R_t / den
            h = 1e-3 * (w + 1.0)
            X2 = pp * (w + h) * L
            den2 = R_t * R_t + X2 * X2
            E2 = K_e * (w + h)
            i_d = _where(sc, a_d, i_d)
            i_q = _where(sc, a_q, i_q)
            dd = _where(sc, (E2 * X2 / den2 - a_d) / h, dd)
            dq = _where(sc, (E2 * R_t / den2 - a_q) / h, dq)
        semi = ~sc
        if semi.any():
            if zs is None or zu is None:
                raise ValueError("body_velocity_mps/hub_velocity_mps: skyhook and groundhook need them")
            b, u = zs[lanes], zu[lanes]
            v_rel = b - u
            floor = self.law_coef[lanes] * np.abs(v_rel)
            F_sky = _where(b * v_rel > 0.0, self.law_sky[lanes] * np.abs(b), 0.0)
            F_gnd = _where(-u * v_rel > 0.0, self.law_gnd[lanes] * np.abs(u), 0.0)
            F = _where(law == 3, F_sky, F_gnd)
            F = _where(F > floor, F, floor)
            i_q = _where(semi, F * self.tau[lanes] / self.K_t[lanes], i_q)
        I_max = self.I_max[lanes]
        mag2 = i_d * i_d + i_q * i_q
        sat = mag2 > I_max * I_max
        sc_f = I_max / np.sqrt(_where(sat, mag2, 1.0))
        return (
            _where(sat, i_d * sc_f, i_d),
            _where(sat, i_q * sc_f, i_q),
            sat,
            _where(sat, 0.0, dd),
            _where(sat, 0.0, dq),
        )

    @staticmethod
    def _linear1(i0: Any, i_ss: Any, lam: Any, h: float) -> tuple[Any, Any, Any, Any, Any]:
        """:meth:`Drive._linear1` on arrays."""
        d = i0 - i_ss
        eh = np.exp(0.5 * lam * h)
        e = eh * eh
        mu = lam * h
        small = np.abs(mu) < 1e-6
        ph = _where(small, 1.0 + 0.5 * mu, (e - 1.0) / _where(small, 1.0, mu))
        r = 2.0 * lam.real * h
        smr = np.abs(r) < 1e-6
        psi2 = _where(smr, 1.0 + 0.5 * r, (np.exp(r) - 1.0) / _where(smr, 1.0, r))
        mean_i2 = np.abs(i_ss) ** 2 + 2.0 * (i_ss.conjugate() * d * ph).real + np.abs(d) ** 2 * psi2
        return i_ss + d * e, i_ss + d * ph, i_ss + d * eh, mean_i2, ph

    def _drive(
        self, w: FloatArray, h: float, bridge: BoolArray, zs: FloatArray | None, zu: FloatArray | None
    ) -> dict[str, Any]:
        """:meth:`FastDrive._step_impl` + :meth:`Drive._finish` of every lane at speed ``w`` (>= 0)."""
        B = self.B
        pp, L, K_e = self.pp, self.L, self.K_e
        w_e = pp * w
        E = K_e * w
        jE = 1j * E
        n_s = np.maximum(np.round(h * self.f_s), 1).astype(np.int64)
        wf_avg = self._hall_advance(self.theta, pp * w * h / n_s, n_s)
        wf_end = self.h_s
        if h != self._dt_cache:
            self._dt_cache = h
            self._phif = (1.0 - np.exp(-h / self.tau_f)) * self.tau_f / h
        dwf = _where(w >= self.w_min, 1.0 - self._phif, 0.0)
        i0 = self.i
        z = np.zeros(B)
        i1 = np.zeros(B, dtype=complex)
        i_avg = np.zeros(B, dtype=complex)
        mean_i2 = z.copy()
        u_avg = np.zeros(B, dtype=complex)
        u_ref = np.zeros(B, dtype=complex)
        ir = np.zeros(B, dtype=complex)
        di_avg = np.zeros(B, dtype=complex)
        p_cond, p_sw, p_ctrl, p_load = z.copy(), z.copy(), z.copy(), z.copy()
        vl = np.zeros(B, dtype=bool)
        cl = np.zeros(B, dtype=bool)
        diode = np.zeros(B, dtype=bool)
        i_pk = z.copy()
        foc = self.inverter & bridge
        all_foc = bool(foc.all())
        if all_foc or foc.any():
            f = slice(None) if all_foc else np.nonzero(foc)[0]
            wf = wf_avg[f]
            k_lin = self.k_lin[f]
            I_max = self.I_max[f]
            i_qr = k_lin * wf
            over = i_qr > I_max
            ir_f = 1j * _where(over, I_max, i_qr)
            dir_dw = 1j * _where(over, 0.0, k_lin * dwf[f])
            cl_f = over.copy()
            nl = ~self.linear_law[f]
            if nl.any():
                lanes = np.arange(B)[f][nl]
                a_d, a_q, a_cl, a_dd, a_dq = self._reference(lanes, wf[nl], zs, zu)
                ir_f[nl] = a_d + 1j * a_q
                dir_dw[nl] = (a_dd + 1j * a_dq) * dwf[f][nl]
                cl_f[nl] = a_cl
            R_t = self.R[f] + self.R_c[f]
            Lf = L[f]
            Z = R_t + 1j * (w_e[f] * Lf)
            jEf = jE[f]
            i0f = i0[f]
            u_ss = jEf - Z * ir_f
            K_p, K_i = self.K_p[f], self.K_i[f]
            x_ss = -u_ss
            act = self.ctrl_active[f]
            if act.all():
                x0 = self.integ[f]
            else:
                x0 = np.where(act, self.integ[f], -(jEf - Z * i0f) - K_p * (ir_f - i0f))
            lim_v = self.V_lim[f]
            limited = np.abs(u_ss) > lim_v
            # closed form of the 2-state loop (all lanes; the limited ones are replaced below)
            a11 = _cdivr(-(Z + K_p), Lf)
            a12 = 1.0 / Lf
            a21 = -K_i
            disc = _csqrt(a11 * a11 - 4.0 * K_i / Lf)
            l1 = 0.5 * (a11 + disc)
            l2 = 0.5 * (a11 - disc)
            dl = l1 - l2
            d0 = i0f - ir_f
            d1 = x0 - x_ss
            g0 = a11 * d0 + a12 * d1
            g1 = a21 * d0
            inv_dl = _crecip(dl)
            al1 = (g0 - l2 * d0) * inv_dl
            al2 = -(g0 - l1 * d0) * inv_dl
            be1 = (g1 - l2 * d1) * inv_dl
            be2 = -(g1 - l1 * d1) * inv_dl
            e1h = _cexp(0.5 * l1 * h)
            e2h = _cexp(0.5 * l2 * h)
            e1 = e1h * e1h
            e2 = e2h * e2h
            ph1 = (e1 - 1.0) * _crecip(l1 * h)
            ph2 = (e2 - 1.0) * _crecip(l2 * h)
            i1f = ir_f + al1 * e1 + al2 * e2
            x1 = x_ss + be1 * e1 + be2 * e2
            i_mid = ir_f + al1 * e1h + al2 * e2h
            i_avgf = ir_f + al1 * ph1 + al2 * ph2
            x_avg = x_ss + be1 * ph1 + be2 * ph2
            r1 = 2.0 * l1.real * h
            r2 = 2.0 * l2.real * h
            m12 = (l1 + l2.conjugate()) * h
            a1r, a1i, a2r, a2i = al1.real, al1.imag, al2.real, al2.imag
            irr, iri = ir_f.real, ir_f.imag
            mi2 = (
                irr * irr
                + iri * iri
                + 2.0 * (ir_f.conjugate() * (i_avgf - ir_f)).real
                + (a1r * a1r + a1i * a1i) * (np.exp(r1) - 1.0) / r1
                + (a2r * a2r + a2i * a2i) * (np.exp(r2) - 1.0) / r2
                + 2.0 * (al1 * al2.conjugate() * ((e1 * e2.conjugate() - 1.0) * _crecip(m12))).real
            )
            ua = -(K_p * (ir_f - i_avgf) + x_avg)
            ur = ua.copy()
            integ = x1
            dd0 = dir_dw
            dd1 = Z * dir_dw + 1j * (pp[f] * Lf) * ir_f - 1j * K_e[f]
            gg0 = a11 * dd0 + a12 * dd1
            dia = dir_dw - ((gg0 - l2 * dd0) * inv_dl * ph1 - (gg0 - l1 * dd0) * inv_dl * ph2)
            vlf = np.zeros(limited.shape, dtype=bool)
            if limited.any():
                sel = np.nonzero(limited)[0]
                us = u_ss[sel]
                Zs = Z[sel]
                u = us * (lim_v[sel] / np.abs(us))
                i_ss = (jEf[sel] - u) / Zs
                a_i1, a_avg, a_mid, a_m2, m_avg = self._linear1(i0f[sel], i_ss, -Zs / Lf[sel], h)
                i1f[sel], i_avgf[sel], i_mid[sel], mi2[sel] = a_i1, a_avg, a_mid, a_m2
                ua[sel] = u
                ur[sel] = us
                integ[sel] = -u - K_p[sel] * (ir_f[sel] - a_i1)
                dia[sel] = (1.0 - m_avg) * (1j * K_e[f][sel] / Zs)
                vlf[sel] = True
            self.integ[f] = integ
            self.ctrl_active[f] = True
            a0, am, a1_ = np.abs(i0f), np.abs(i_mid), np.abs(i1f)
            mean_abs = (a0 + 4.0 * am + a1_) / 6.0
            i1[f], i_avg[f], mean_i2[f], u_avg[f], u_ref[f], ir[f], di_avg[f] = i1f, i_avgf, mi2, ua, ur, ir_f, dia
            i_pk[f] = np.maximum(np.maximum(a0, am), a1_)
            p_cond[f] = 1.5 * self.R_c[f] * mi2
            p_sw[f] = self.k_sw[f] * mean_abs
            p_ctrl[f] = self.P_ctrl[f]
            vl[f] = vlf
            cl[f] = cl_f
        if not all_foc:
            off = ~foc
            self.ctrl_active[off] = False
            sh = off & (self.stage == 2)
            if sh.any():
                s_ = np.nonzero(sh)[0]
                Z = (self.R[s_] + self.load_R[s_]) + 1j * (w_e[s_] * L[s_])
                i_ss = jE[s_] / Z
                a_i1, a_avg, a_mid, a_m2, m_avg = self._linear1(i0[s_], i_ss, -Z / L[s_], h)
                i1[s_], i_avg[s_], mean_i2[s_] = a_i1, a_avg, a_m2
                u_avg[s_] = self.load_R[s_] * a_avg
                p_load[s_] = 1.5 * self.load_R[s_] * a_m2
                di_avg[s_] = (1.0 - m_avg) * (1j * K_e[s_] / Z)
                i_pk[s_] = np.maximum(np.maximum(np.abs(i0[s_]), np.abs(a_mid)), np.abs(a_i1))
            diode_lanes = off & (self.stage != 2)
            # the inverter's control electronics stay supplied with the bridge off
            inv_off = off & self.inverter
            p_ctrl[inv_off] = self.P_ctrl[inv_off]
            if diode_lanes.any():
                # no current and the back-EMF below the diode bridge's voltage: it blocks
                # (Drive._diode's first exit: all zeros); the other lanes take the lane's own drive
                v0 = self._V0_lane
                blocked = (i0 == 0j) & (E <= v0)
                diode_lanes &= ~blocked
            for j in np.nonzero(diode_lanes)[0]:
                d = self.corners[j].drive
                R_eq, V_0 = d._R_eq, d._V_0
                d._R = float(self.R[j])  # the lane's winding resistance (the drive may be shared)
                chi = 1.0
                if self.stage[j] == 1:
                    # the road-test bridge's commutation overlap (FastDrive: Drive._diode_overlap)
                    R_eq, chi = d._diode_overlap(float(w_e[j]), float(E[j]))
                r = d._diode(complex(i0[j]), float(w_e[j]), float(E[j]), R_eq, V_0, h, chi)
                i1[j], i_avg[j], mean_i2[j], di_avg[j], diode[j], u_avg[j] = r[0], r[1], r[2], r[3], r[4], r[5]
                i_pk[j] = r[7]
                p_cond[j] = 2.0 * d._V_f * (3.0 / math.pi * r[6])
                if self.stage[j] == 1:
                    p_load[j] = 1.5 * R_eq * r[2]
        # Drive._finish
        self.i = i1
        self.theta = self.theta + pp * w * h
        big = self.theta > 1e6
        if big.any():
            turns = _where(big, np.floor(self.theta / _TWO_PI), 0.0)
            self.theta = self.theta - turns * _TWO_PI
            ti = turns.astype(np.int64)
            self.h_k = self.h_k - 6 * ti
            self.h_ang = self.h_ang - turns * _TWO_PI
            self.h_thp = self.h_thp - turns * _TWO_PI
        # T_m = 3/2 K_e i_q
        T = 1.5 * K_e * i_avg.imag
        p_em = T * w
        # P_cu = 3/2 R |i|²
        p_cu = 1.5 * self.R * mean_i2
        e_l0 = 0.75 * L * (i0.real**2 + i0.imag**2)
        e_l1 = 0.75 * L * (i1.real**2 + i1.imag**2)
        p_mag = (e_l1 - e_l0) / h
        p_term = p_em - p_cu - p_mag
        stage = self.stage
        p_dc = _where(self.inverter, p_term - p_cond - p_sw - _where(self.ctrl_bus, p_ctrl, 0.0), 0.0)
        p_load = _where(stage == 2, p_term, _where(stage == 1, p_term - p_cond, p_load))
        return {
            "T": T,
            "k": 1.5 * K_e * di_avg.imag,
            "i_avg": i_avg,
            "ir": ir,
            "u_avg": u_avg,
            "u_ref": u_ref,
            "theta": self.theta % _TWO_PI,
            "speed": wf_end,
            "p_em": p_em,
            "p_dc": p_dc,
            "p_cu": p_cu,
            "p_cond": p_cond,
            "p_sw": p_sw,
            "p_ctrl": p_ctrl,
            "p_load": p_load,
            "e_mag": e_l1,
            "i_pk": i_pk,
            "regen": p_term >= -1e-9 * (np.abs(p_em) + 1.0),
            "vl": vl,
            "cl": cl,
        }

    # ------------------------------------------------------------------ corner
    def _cylinder(self, v: FloatArray, dt: float, p_a: FloatArray) -> tuple[FloatArray, ...]:
        """:meth:`Corner._cylinder` of every lane."""
        p_vap = self.p_vap
        A_p, A_r, A_a = self.A_p, self.A_r, self.A_a
        v_cav = self.v_cav
        reb = v >= 0.0
        ap = p_a > p_vap
        q_max = _where(ap, self.refill(_where(ap, p_a - p_vap, 0.0)), 0.0)
        u = -v
        # rebound
        d_r = A_p * v
        normal = (v_cav <= 0.0) & (d_r <= q_max)
        rate_r = d_r - q_max
        shrink = (rate_r < 0.0) & (v_cav + rate_r * dt < 0.0)
        f_r = _where(normal, 0.0, _where(shrink, v_cav / _where(shrink, -rate_r * dt, 1.0), 1.0))
        # compression
        cav_c = v_cav > 0.0
        rate_c = _where(cav_c, -(A_r * u + q_max), 0.0)
        qm_c = _where(cav_c, q_max, 0.0)
        f_c = _where(cav_c, np.minimum(1.0, v_cav / _where(cav_c, -rate_c * dt, 1.0)), 0.0)
        d = A_p * np.abs(v)
        jv = self.base_valve.table.locate(d) if self._valves_share_knots else None
        dp_bv, s_bv = self.base_valve.drop_and_slope(d, jv)
        dp_pv, s_pv = self.piston_valve.drop_and_slope(d, jv)
        f_n_c = 1.0 - f_c
        one_r = 1.0 - f_r
        pa_vap = p_a - p_vap
        q_in = _where(reb, A_a * v, f_n_c * A_r * u)
        f_n = _where(reb, 1.0, f_n_c)
        pc = _where(reb, f_r * p_vap + one_r * (p_a - dp_bv), dp_pv)
        f_void = _where(reb, 0.0, f_c)
        q_b = _where(reb, f_r * q_max + one_r * d_r, f_c * qm_c)
        loss = _where(reb, f_r * q_max * pa_vap + one_r * d_r * dp_bv, f_n_c * d * dp_pv + f_c * qm_c * pa_vap)
        dv_cav = _where(reb, f_r * rate_r * dt, f_c * rate_c * dt)
        slope = _where(reb, one_r * A_p**2 * s_bv, f_n_c * A_p**2 * s_pv)
        return q_in, f_n, pc, f_void, q_b, loss, dv_cav, slope

    def _pressure(self, v_gas: FloatArray) -> FloatArray:
        """:meth:`Accumulator.pressure` of every lane [Pa]."""
        v0 = 1e-3 * self.acc_v0
        v = _where(v_gas > v0, v_gas, v0)
        # Eq. 2.10: P = P0·(V0/V)^γ
        return np.asarray(self.acc_c / v**self.acc_g)

    def _relief_flow(self, dp: FloatArray) -> FloatArray:
        """:meth:`TwinTubeCircuit.relief_flow` (Eq. 2.11-2.13 with the area law of Fig. 2.4)."""
        on = dp > self.rv_dp
        if not on.any():
            return np.zeros(self.B)
        area = _where(
            dp <= self.rv_crack,
            self.rv_leak,
            _where(dp >= self.rv_full, self.rv_open, self.rv_leak + self.rv_slope * (dp - self.rv_crack)),
        )
        ok = on & (area > 0.0)
        a = _where(ok, area, 1.0)
        cd = self.rv_cd
        d_h = np.sqrt(4.0 * a / math.pi)
        dp_cr = self.rv_rho / 2.0 * (self.rv_re_nu / (cd * d_h)) ** 2
        q = cd * a * self.rv_s2r * dp / (dp * dp + dp_cr * dp_cr) ** 0.25
        return _where(ok, q, 0.0)

    def step(
        self,
        stroke_m: Any,
        stroke_velocity_mps: Any,
        dt_s: float,
        body_velocity_mps: Any = None,
        hub_velocity_mps: Any = None,
        stroke_acceleration_mps2: Any = None,
    ) -> dict[str, Any]:
        """Advance every lane by ``dt_s`` (as :meth:`Corner.step`); arrays of B values in and out."""
        B = self.B
        x = np.broadcast_to(np.asarray(stroke_m, dtype=float), (B,))
        v_exc = np.broadcast_to(np.asarray(stroke_velocity_mps, dtype=float), (B,))
        dt = float(dt_s)
        if not (dt > 0.0 and dt < 1.0):
            raise ValueError(f"dt_s: must be in (0, 1) s, got {dt_s!r}")
        a_s = (
            0.0
            if stroke_acceleration_mps2 is None
            else np.broadcast_to(np.asarray(stroke_acceleration_mps2, dtype=float), (B,))
        )
        if not (np.isfinite(x).all() and np.isfinite(v_exc).all() and np.isfinite(a_s).all()):
            raise ValueError("stroke_m/stroke_velocity_mps/stroke_acceleration_mps2: must be finite")
        zs = None if body_velocity_mps is None else np.broadcast_to(np.asarray(body_velocity_mps, dtype=float), (B,))
        zu = None if hub_velocity_mps is None else np.broadcast_to(np.asarray(hub_velocity_mps, dtype=float), (B,))
        v = v_exc + 0.5 * a_s * dt
        return self._advance(x, v, dt, v_exc, zs, zu)

    # ------------------------------------------------------------------ coupling correction
    #: everything a step changes (Corner.correct restores the same from its snapshot)
    _STATE: tuple[str, ...] = (
        "omega", "v_gas", "v_cav", "t_pred", "k_pred", "k", "e_mech", "e_dc", "e_loss", "e_load", "e_hyd",
        "stroke_integral", "th_acc", "rise", "temps", "r_temp", "R", "i", "theta", "ctrl_active", "integ",
        "h_k", "h_count", "h_edges", "h_P", "h_raw", "h_s", "h_ang", "h_thp",
        "sm_state", "inj_on", "inj_rem", "inj_one", "meas", "_any_inj",
    )  # fmt: skip

    def step_corrected(
        self,
        stroke_m: Any,
        stroke_velocity_mps: Any,
        dt_s: float,
        body_velocity_mps: Any = None,
        hub_velocity_mps: Any = None,
        stroke_acceleration_mps2: Any = None,
    ) -> dict[str, Any]:
        """:meth:`step`, keeping a snapshot of the state before it so that :meth:`correct` can redo it."""
        snap = {}
        for n in self._STATE:
            v = getattr(self, n)
            snap[n] = v.copy() if isinstance(v, np.ndarray) else v
        out = self.step(
            stroke_m, stroke_velocity_mps, dt_s, body_velocity_mps, hub_velocity_mps, stroke_acceleration_mps2
        )
        self._snap = snap
        self._trial_args = self._last_args
        return out

    @property
    def can_correct(self) -> bool:
        """A :meth:`step_corrected` was taken and nothing changed the lanes since."""
        return self._snap is not None

    def correct(self, stroke_velocity_mean_mps: Any) -> dict[str, Any]:
        """:meth:`Corner.correct` of every lane: redo the last step with the realised step-mean velocity."""
        snap = self._snap
        if snap is None:
            raise RuntimeError("correct: no step to correct (step_corrected() first)")
        for n, v in snap.items():
            setattr(self, n, v)
        self._snap = None
        x, _v, dt, v_exc, zs, zu = self._trial_args
        vbar = np.broadcast_to(np.asarray(stroke_velocity_mean_mps, dtype=float), (self.B,))
        if not np.isfinite(vbar).all():
            raise ValueError("stroke_velocity_mean_mps: must be finite")
        return self._advance(x, vbar, dt, v_exc, zs, zu)

    def _advance(self, x: FloatArray, v: FloatArray, dt: float, v_exc: FloatArray, zs: Any, zu: Any) -> dict[str, Any]:
        self._last_args = (x, v, dt, v_exc, zs, zu)

        V_g = self.V_g
        p_a0 = self._pressure(self.v_gas)
        q_in, f_n, pc_x, f_void, q_b, loss_valves, dv_cav, s_valves = self._cylinder(v, dt, p_a0)
        p_a = self._pressure(self.v_gas + 0.5 * (q_b - q_in) * dt)
        bridge = self.sm_state == 2
        omega0 = self.omega
        # Corner._rotor_fast: implicit midpoint on Ω with ΔP_g = H(q_in − V_g·Ω)
        a = 2.0 * self.J / dt
        t_st, w_s, c_m, c_2 = self.t_st, self.w_s, self.c_m, self.c_2
        vg2 = V_g * V_g
        wm = omega0
        dp, dH = self.node.eval_slope(q_in - V_g * wm)
        th = np.tanh(wm / w_s)
        g = -V_g * dp + self.t_pred + t_st * th + c_m * wm + c_2 * wm * wm
        dg = a + vg2 * dH + self.k_pred + t_st / w_s * (1.0 - th * th) + c_m + 2.0 * c_2 * wm
        wm = wm - g / dg
        wm = _where(wm < 0.0, 0.0, wm)
        dout = self._drive(wm, dt, bridge, zs, zu)
        t_m = dout["T"]
        k_m = dout["k"]
        dp, dH = self.node.eval_slope(q_in - V_g * wm)
        th = np.tanh(wm / w_s)
        aw = np.abs(wm)
        g = a * (wm - omega0) - V_g * dp + t_m + t_st * th + c_m * wm + c_2 * wm * aw
        dg = a + vg2 * dH + t_st / w_s * (1.0 - th * th) + c_m + 2.0 * c_2 * aw + k_m
        wm = wm - g / dg
        omega1 = 2.0 * wm - omega0
        stop = omega1 < 0.0
        omega1 = _where(stop, 0.0, omega1)
        wm = _where(stop, 0.5 * omega0, wm)
        dp, dH = self.node.eval_slope(q_in - V_g * wm)
        t_loss = _where(
            stop, _where(wm > 0.0, V_g * dp - t_m + a * omega0 * 0.5, 0.0), V_g * dp - t_m - a * (wm - omega0)
        )
        self.t_pred, self.k_pred = t_m, k_m
        slope_omega = V_g * dH / dg
        omega_m = wm
        dp_g = dp
        p_mech = V_g * dp * wm
        l_node = (q_in - V_g * wm) * dp
        l_torque = t_loss * wm
        q_out = q_in
        self.omega = omega1
        # Corner._advance: node loss split, pressures, force
        q_rv = self._relief_flow(dp_g)
        neg = dp_g < 0.0
        q_fw = _where(neg, self.freewheel(_where(neg, -dp_g, 0.0)), 0.0)
        q_fw = _where(neg & (-dp_g > 0.0), q_fw, 0.0)
        l_rv = q_rv * dp_g
        l_fw = -q_fw * dp_g
        l_leak = l_node - l_rv - l_fw
        big = (dp_g > 1.0) | (dp_g < -1.0)
        q_leak = _where(big, l_leak / _where(big, dp_g, 1.0), self.leak_a * dp_g + self.leak_b * dp_g * np.abs(dp_g))
        p_h = p_a + dp_g
        A_a, A_p, A_r = self.A_a, self.A_p, self.A_r
        reb = v >= 0.0
        p_r = _where(reb, p_h, f_n * p_h + f_void * self.p_vap)
        p_c = _where(reb, pc_x, f_n * (p_h + pc_x) + f_void * self.p_vap)
        f_rep = p_r * A_a - p_c * A_p + P_ATM_PA * A_r - self.f_static
        slope = _where(
            reb,
            A_a * A_a * dH * (1.0 - V_g * slope_omega) + s_valves,
            f_n * A_r * A_r * dH * (1.0 - V_g * slope_omega) + s_valves,
        )
        # Eq. 2.14 with the sign smoothed
        thf = np.tanh(v / self.f_vs)
        f_fric = self.f_c * v + self.f_st * thf
        slope = slope + (self.f_c + self.f_st / self.f_vs * (1.0 - thf * thf))
        force = f_rep + f_fric
        v_cav = self.v_cav + dv_cav
        self.v_cav = _where(v_cav > 0.0, v_cav, 0.0)
        self.v_gas = self.v_gas + (q_b - q_out) * dt
        self.stroke_integral = self.stroke_integral + v * dt
        p_damper = force * v
        p_hyd = dp_g * q_in
        p_fric = f_fric * v
        p_dc = dout["p_dc"]
        p_em = t_m * omega_m
        p_load = dout["p_load"]
        loss_el = (
            dout["p_cu"] + dout["p_cond"] + dout["p_sw"] + p_load + _where(self.ctrl_from_bus, dout["p_ctrl"], 0.0)
        )
        losses = loss_valves + p_fric + l_node + l_torque + loss_el
        self.e_mech = self.e_mech + p_damper * dt
        self.e_hyd = self.e_hyd + p_hyd * dt
        self.e_dc = self.e_dc + p_dc * dt
        self.e_loss = self.e_loss + losses * dt
        self.e_load = self.e_load + p_load * dt
        self.k = self.k + 1
        e_stored = 0.5 * self.J * omega1 * omega1 - self.e_kin + dout["e_mag"] - self.e_mag0 + self.e_oil
        g1 = 1.0 - self.acc_g
        vg = self.v_gas
        # Accumulator.stored_work: -∫(P - P_atm) dV from V0, P·V^γ = const (Eq. 2.10)
        w_gas = -self.acc_c * (vg**g1 - self.acc_v0**g1) / g1
        e_stored = e_stored + (
            (w_gas + P_ATM_PA * (vg - self.acc_v0))
            - self.e_gas0
            + (self.acc_p0 - P_ATM_PA) * A_r * self.stroke_integral
            + (P_ATM_PA - self.p_vap) * self.v_cav
        )
        residual = self.e_mech - self.e_dc - self.e_loss - e_stored
        # efficiencies (Eq. 2.16-2.19)
        q_g = V_g * omega_m + q_leak
        t_h = V_g * dp_g
        nan = np.nan
        with np.errstate(divide="ignore", invalid="ignore"):
            eta_v = _where(q_g > 1e-9, V_g * omega_m / q_g, nan)
            eta_hm = _where(t_h > 1e-6, t_m / t_h, nan)
            eta_e = _where(p_em > 1e-6, p_dc / p_em, nan)
            pq = dp_g * q_g
            eta_t = _where(pq > 1e-6, p_dc / pq, nan)
        flags = np.zeros(self.B, dtype=np.int64)
        # thermal (mean losses over thermal_update_s)
        acc = self.th_acc
        acc[:, 0] += dt
        tk = self.th_k
        acc[:, 1] += (dout["p_cu"] + tk[:, 0] * omega_m + tk[:, 1] * omega_m * omega_m) * dt
        acc[:, 2] += tk[:, 2] * omega_m * omega_m * dt
        due = acc[:, 0] >= self.th_upd
        if due.any():
            self._thermal_update(np.nonzero(due)[0])
        t_w, t_mag = self.temps[:, 0], self.temps[:, 1]
        # faults: the corner's own (non state machine) ones tick first, then the state machine
        if self._any_inj:
            self._tick_corner_faults(dt)
        i_pk = dout["i_pk"]
        v_dc = self.V_dc
        meas = self.meas
        meas[:, _OC] = np.abs(i_pk) > self.i_trip
        meas[:, _OT] = (t_w > self.tw_trip) | (t_mag > self.tm_trip)
        meas[:, _OV] = v_dc > self.v_trip
        sm_cols = list(_SM_CODES)
        active = meas.any(axis=1)
        if self._any_inj:
            active |= self.inj_on[:, sm_cols].any(axis=1)
        self.sm_state = _where(active & (self.sm_state != 3), 3, self.sm_state)
        if self._any_inj:
            self._age_sm_faults(dt)
            on = self.inj_on | meas
        else:
            on = meas
        if on.any():
            bits = np.left_shift(np.int64(1), np.arange(_N_CODES, dtype=np.int64))
            flags = flags | (on.astype(np.int64) @ bits)
        cav = (self.v_cav > 0.0) | (f_void > 0.0) | (dv_cav > 0.0) | (p_r < self.p_vap)
        flags = flags | _where(cav, _CAV_BIT, 0) | _where(q_rv > 0.0, _OVP_BIT, 0)
        i_avg, ir, u_avg, u_ref = dout["i_avg"], dout["ir"], dout["u_avg"], dout["u_ref"]
        return {
            "control_state": self.sm_state.copy(),
            "step": self.k.copy(),
            "dt": np.full(self.B, dt),
            "stroke": x.copy(),
            "stroke_velocity": v_exc.copy(),
            "force": force + slope * (v_exc - v),
            "force_slope": slope,
            "force_friction": f_fric,
            "pressure_rebound_chamber": p_r,
            "pressure_compression_chamber": p_c,
            "pressure_accumulator": p_a,
            "pressure_pump_delta": dp_g,
            "flow_pump": q_g,
            "flow_leakage": q_leak,
            "accumulator_gas_volume": self.v_gas.copy(),
            "cavitation": cav,
            "relief_valve_open": q_rv > 0.0,
            "rotor_overrun": (dp_g < 0.0) & (omega_m > 0.0),
            "pump_speed": omega1,
            "pump_speed_estimate": dout["speed"].copy(),
            "electrical_angle": dout["theta"],
            "torque_hydraulic": t_h,
            "torque_machine": t_m,
            "torque_loss": t_loss,
            "current_d": i_avg.real.copy(),
            "current_q": i_avg.imag.copy(),
            "current_d_ref": ir.real.copy(),
            "current_q_ref": ir.imag.copy(),
            "voltage_d": u_avg.real.copy(),
            "voltage_q": u_avg.imag.copy(),
            "voltage_d_ref": u_ref.real.copy(),
            "voltage_q_ref": u_ref.imag.copy(),
            "dc_bus_voltage": v_dc,
            "dc_bus_current": p_dc / v_dc,
            "regenerative": dout["regen"],
            "voltage_limited": dout["vl"],
            "current_limited": dout["cl"],
            "power_damper": p_damper,
            "power_hydraulic": p_hyd,
            "power_pump_mechanical": p_mech,
            "power_electromagnetic": p_em,
            "power_dc": p_dc,
            "power_loss_valves": loss_valves,
            "power_loss_friction": p_fric,
            "power_loss_leakage": l_leak,
            "power_loss_pump_torque": l_torque,
            "power_loss_copper": dout["p_cu"],
            "power_loss_inverter_conduction": dout["p_cond"],
            "power_loss_inverter_switching": dout["p_sw"],
            "power_loss_control_supply": dout["p_ctrl"],
            "power_load": p_load,
            "eta_v": eta_v,
            "eta_hm": eta_hm,
            "eta_e": eta_e,
            "eta_t": eta_t,
            "temperature_winding": self.temps[:, 0].copy(),
            "temperature_magnet": self.temps[:, 1].copy(),
            "temperature_housing": self.temps[:, 2].copy(),
            "energy_damper": self.e_mech.copy(),
            "energy_dc": self.e_dc.copy(),
            "energy_losses": self.e_loss.copy(),
            "energy_load": self.e_load.copy(),
            "fault_flags": flags,
            "flow_relief": q_rv,
            "flow_freewheel": q_fw,
            "cavity_volume": self.v_cav.copy(),
            "power_loss_relief": l_rv,
            "power_loss_freewheel": l_fw,
            "energy_mechanical": self.e_mech.copy(),
            "energy_stored": e_stored,
            "energy_residual": residual,
            "energy_hydraulic": self.e_hyd.copy(),
            "force_mean": force,
            "stroke_velocity_mean": v,
        }

    def _thermal_update(self, lanes: IntArray) -> None:
        acc = self.th_acc
        for g, net in enumerate(self._th_nets):
            sel = lanes[self._th_group[lanes] == g]
            if sel.size == 0:
                continue
            for dt_acc in np.unique(acc[sel, 0]):
                s = sel[acc[sel, 0] == dt_acc]
                Ad, Bd = net._discrete(float(dt_acc))
                P = np.zeros((s.size, 3))
                P[:, 0] = acc[s, 1] / acc[s, 0]
                P[:, 1] = acc[s, 2] / acc[s, 0]
                # Ad·rise + Bd·P term by term (a matrix product's BLAS path would depend on the batch)
                r = self.rise[s]
                new = np.zeros_like(r)
                for i in range(3):
                    new[:, i] = r[:, 0] * Ad[i, 0] + r[:, 1] * Ad[i, 1] + r[:, 2] * Ad[i, 2]
                    new[:, i] += P[:, 0] * Bd[i, 0] + P[:, 1] * Bd[i, 1]
                self.rise[s] = new
        self.temps[lanes] = self.rise[lanes] + self.ambient[lanes, None]
        acc[lanes] = 0.0
        t_w = self.temps[lanes, 0]
        moved = np.abs(t_w - self.r_temp[lanes]) > self.r_step[lanes]
        for j in lanes[moved]:
            # R(T) of the lane's machine (MachineParams.phase_resistance_at, as Drive.set_winding_temperature)
            self.r_temp[j] = self.temps[j, 0]
            self.R[j] = self.corners[j].drive.params.phase_resistance_at(float(self.temps[j, 0]))

    def _tick_corner_faults(self, dt: float) -> None:
        sm_cols = list(_SM_CODES)
        mask = self.inj_on.copy()
        mask[:, sm_cols] = False
        if not mask.any():
            return
        self.inj_rem = _where(mask, self.inj_rem - dt, self.inj_rem)
        done = mask & (self.inj_rem <= 0.0)
        self.inj_on &= ~done

    def _age_sm_faults(self, dt: float) -> None:
        sm = np.zeros(_N_CODES, dtype=bool)
        sm[list(_SM_CODES)] = True
        on = self.inj_on & sm[None, :]
        one = on & self.inj_one
        self.inj_rem = _where(on & ~one, self.inj_rem - dt, self.inj_rem)
        done = one | (on & ~one & (self.inj_rem <= 0.0))
        self.inj_on &= ~done
        self._any_inj = bool(self.inj_on.any())


#: the output keys of :meth:`BatchCorner.step` that are :class:`CornerOutput` fields
OUTPUT_FIELDS: tuple[str, ...] = tuple(f for f in corner_output_fields() if f != "damping_mode")
