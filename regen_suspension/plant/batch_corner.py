"""Array-first fast corner: B fast-fidelity corners stepped at once from one set of arrays.

:class:`BatchCorner` steps B variants of :class:`~regen_suspension.plant.corner.Corner`
(``fidelity="fast"``) together, each lane with its own calibration, damping law and
values, power stage and gains: twin-tube cylinder with cavitation, quasi-static
pump-inlet node, implicit-midpoint rotor, the averaged FOC current loop of
:class:`~regen_suspension.plant.drive.FastDrive` on the Hall estimate (the estimator's
edge events as :meth:`~regen_suspension.control.hall.HallEstimator.advance` takes
them), the state machine's fault logic (Table 5.1), the thermal network, energies and
the non-state-machine faults.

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

Technique (docs/batch.md): a compiled per-lane kernel (numba,
:func:`regen_suspension.plant._batch_kernels.run_lanes`, ``cache=True``, no
``fastmath``): the parameters, state and scratch of every lane are one row of a float
and one row of an int array, and one kernel call steps every lane with the scalar
corner's arithmetic and branches (the tables through a per-site hint and a bucket
index, exact). The first call in a process compiles it (≈ 25 s), or loads it from
numba's on-disk cache (≈ 0.2 s). Three rare paths stay in Python on the lanes that
take them, on the lane's own scalar objects, so that they are not written twice: the
bridge-off diode bridge (:meth:`Drive._diode`, a PWM-period loop with an exact
turn-off; the kernel then finishes those lanes), the thermal stepping matrices
(:meth:`ThermalNetwork._discrete`) with the winding resistance
(:meth:`MachineParams.phase_resistance_at`), and the injected faults.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from regen_suspension.faults import STATE_MACHINE_FAULTS, fault_code
from regen_suspension.physics.hydraulics import MonotoneTable
from regen_suspension.plant import _batch_kernels as K
from regen_suspension.plant.corner import Corner, corner_output_fields

__all__ = ["LAW_CODES", "OUTPUT_FIELDS", "BatchCorner", "CornerOutputs"]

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
_N_CODES = 16
_SM_CODES = tuple(int(c) for c in STATE_MACHINE_FAULTS)
_BITS = np.left_shift(np.int64(1), np.arange(_N_CODES, dtype=np.int64))

#: the output keys of :meth:`BatchCorner.step` that are :class:`CornerOutput` fields
OUTPUT_FIELDS: tuple[str, ...] = tuple(f for f in corner_output_fields() if f != "damping_mode")


def _arr(values: Sequence[float]) -> FloatArray:
    return np.asarray(values, dtype=np.float64)


def _sm(c: Corner) -> Any:
    return c.state_machine


class _Tables:
    """The lanes' :class:`MonotoneTable` s concatenated for the kernels: each distinct table once,
    padded with ∓inf knots (values and slopes 0), with a bucket index for :func:`_batch_kernels._lookup`
    (2n uniform buckets over the knots' span, each the last knot at or below its lower edge)."""

    def __init__(self) -> None:
        self._xs: list[FloatArray] = []
        self._ys: list[FloatArray] = []
        self._ss: list[FloatArray] = []
        self._bs: list[IntArray] = []
        self._at: dict[int, tuple[int, int, int, float, float, int]] = {}
        self._size = 0
        self._bsize = 0

    def add(self, t: MonotoneTable) -> tuple[int, int, int, float, float, int]:
        """(offset of the padding knot in front of ``t``, knots, bucket offset, first knot, buckets per
        unit of x, buckets)."""
        got = self._at.get(id(t))
        if got is None:
            x = _arr(t.x)
            n = x.size
            off = self._size
            self._xs.append(np.concatenate(([-np.inf], x, [np.inf])))
            self._ys.append(np.concatenate(([0.0], _arr(t.y), [0.0])))
            self._ss.append(np.concatenate(([0.0], _arr(t._s), [0.0, 0.0])))
            nb = max(2 * n, 16)
            iw = nb / (x[-1] - x[0])
            edges = x[0] + np.arange(nb + 1) / iw
            self._bs.append(off + np.searchsorted(x, edges, side="right").astype(np.int64))
            got = (off, n, self._bsize, float(x[0]), float(iw), nb)
            self._at[id(t)] = got
            self._size += n + 2
            self._bsize += nb + 1
        return got

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
        return np.concatenate(self._xs), np.concatenate(self._ys), np.concatenate(self._ss), np.concatenate(self._bs)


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
        """The kernels' lane rows ``fa`` (float: parameters, then state and scratch) and ``ia`` (int:
        parameters, then state and table hints), and the tables, from the scalar corners."""
        cs = self.corners
        B = self.B
        self.fa = pf = np.zeros((B, K.NFA))
        self.ia = pi = np.zeros((B, K.NIA), dtype=np.int64)
        col = {n: i for i, n in enumerate(K.PF_NAMES)}
        icol = {n: i for i, n in enumerate(K.PI_NAMES)}

        def put(name: str, f: Any) -> None:
            pf[:, col[name]] = [f(c) for c in cs]

        def iput(name: str, f: Any) -> None:
            pi[:, icol[name]] = [f(c) for c in cs]

        for name, attr in (("A_p", "A_p"), ("A_r", "A_r"), ("A_a", "A_a"), ("V_g", "V_g"), ("p_vap", "p_vap")):
            put(name, lambda c, a=attr: getattr(c, a))
        put("f_static", lambda c: c.f_static)
        put("J", lambda c: c.J)
        for k, name in enumerate(("t_st", "w_s", "c_m", "c_2")):
            put(name, lambda c, k=k: c._tl[k])
        put("f_c", lambda c: c._f_c)
        put("f_st", lambda c: c._f_st)
        put("f_vs", lambda c: c._f_vs)
        acc = lambda c: c.circuit.accumulator  # noqa: E731
        put("acc_c", lambda c: acc(c)._c)
        put("acc_g", lambda c: acc(c).gamma)
        put("acc_v0", lambda c: acc(c).v0)
        put("acc_p0", lambda c: acc(c).p0)
        if np.any(pf[:, col["acc_g"]] == 1.0):
            raise ValueError("accumulator.polytropic_index: the batched corner needs γ > 1")
        # the same number Accumulator.stored_work computes every time: V0^(1−γ)
        put("acc_v0g1", lambda c: acc(c).v0 ** (1.0 - acc(c).gamma))
        put("rv_dp", lambda c: c.circuit.params.relief_dp_Pa)
        rv = lambda c: c.circuit.relief  # noqa: E731
        put("rv_leak", lambda c: rv(c).p.leak_area_m2)
        put("rv_open", lambda c: rv(c).p.open_area_m2)
        put("rv_crack", lambda c: rv(c).p.cracking_dp_Pa)
        put("rv_full", lambda c: rv(c).p.full_open_dp_Pa)
        put("rv_cd", lambda c: rv(c).p.discharge_coefficient)
        put("rv_rho", lambda c: rv(c).rho)
        put("rv_re_nu", lambda c: rv(c)._re_nu)
        put("rv_s2r", lambda c: rv(c)._sqrt2rho)
        put("rv_slope", lambda c: rv(c)._slope)
        put("leak_a", lambda c: c.circuit.pump._a_lo)
        put("leak_b", lambda c: c.circuit.pump._b)
        if any(c.circuit.pump._dpj <= 1.0 for c in cs):
            raise ValueError("pump_losses.leak_jump_dp_Pa: the batched corner needs a jump above 1 Pa")
        for pre, attr in (("bv", "base_valve"), ("pv", "piston_valve")):
            put(f"{pre}_qmax", lambda c, a=attr: getattr(c.circuit, a).q_max)
            put(f"{pre}_dpmax", lambda c, a=attr: getattr(c.circuit, a)._dp_max)
            put(f"{pre}_slope0", lambda c, a=attr: getattr(c.circuit, a)._table.eval_slope(0.0)[1])
        put("i_trip", lambda c: c._i_trip)
        put("v_trip", lambda c: c._v_trip)
        put("tw_trip", lambda c: c._tw_trip)
        put("tm_trip", lambda c: c._tm_trip)
        for k in range(3):
            put(f"th_k{k}", lambda c, k=k: c._th_k[k])
        put("th_upd", lambda c: c.thermal_update_s)
        # constant in the fast corner (its oil energy term does not change)
        put("e_kin", lambda c: c.e_kin)
        put("e_gas0", lambda c: c.e_gas0)
        put("e_oil", lambda c: c._e_oil)
        put("e_mag0", lambda c: c._e_mag0)
        # drive
        for name, attr in (
            ("K_e", "_K_e"), ("R_c", "_R_c"), ("L", "_L"), ("V_dc", "_V_dc"), ("V_lim", "_V_lim"),
            ("I_max", "_I_max"), ("K_p", "_K_p"), ("K_i", "_K_i"), ("k_sw", "_k_sw"), ("P_ctrl", "_P_ctrl"),
            ("w_min", "_w_min"),
        ):  # fmt: skip
            put(name, lambda c, a=attr: getattr(c.drive, a))
        # constant quotients and products of the step, computed as the step computes them
        pf[:, K.F_VG2] = pf[:, K.F_V_G] * pf[:, K.F_V_G]
        pf[:, K.F_TST_WS] = pf[:, K.F_T_ST] / pf[:, K.F_W_S]
        pf[:, K.F_FST_FVS] = pf[:, K.F_F_ST] / pf[:, K.F_F_VS]
        pf[:, K.F_INV_L] = 1.0 / pf[:, K.F_L]
        pf[:, K.F_KI4_L] = 4.0 * pf[:, K.F_K_I] / pf[:, K.F_L]
        put("R_nom", lambda c: c.drive.params.phase_resistance_ohm)
        put("K_t", lambda c: c.drive.params.torque_constant_Nm_per_A)
        put("tau", lambda c: c.drive.params.transmission_ratio_m_per_rad)
        iput("pp", lambda c: c.drive._pp)
        iput("ctrl_bus", lambda c: c.drive._ctrl_bus)
        # hall
        hall = lambda c: c.drive.hall  # noqa: E731
        put("h_T", lambda c: hall(c).sample_period_s)
        put("h_alpha", lambda c: hall(c).alpha)
        put("h_lnb", lambda c: hall(c)._ln_beta)
        put("h_ept", lambda c: hall(c)._e_per_t)
        put("h_wmin", lambda c: hall(c).min_speed)
        iput("h_tout", lambda c: hall(c).timeout_samples)
        iput("h_cmin_inf", lambda c: not hall(c)._c_min < 1e18)
        iput("h_cmin", lambda c: math.floor(hall(c)._c_min) if hall(c)._c_min < 1e18 else 0)
        # tables (each distinct one once)
        tabs = _Tables()
        for tab, get in (
            (K.T_NODE, lambda c: c.circuit._node),
            (K.T_REFILL, lambda c: c._base_refill),
            (K.T_FW, lambda c: c.circuit._freewheel_flow),
            (K.T_BV, lambda c: c.circuit.base_valve._table),
            (K.T_PV, lambda c: c.circuit.piston_valve._table),
        ):
            at = [tabs.add(get(c)) for c in cs]
            pi[:, K.I_T_OFF + tab] = [a[0] for a in at]
            pi[:, K.I_T_N + tab] = [a[1] for a in at]
            pi[:, K.I_T_B + tab] = [a[2] for a in at]
            pf[:, K.F_T_X0 + tab] = [a[3] for a in at]
            pf[:, K.F_T_IW + tab] = [a[4] for a in at]
            pi[:, K.I_T_NB + tab] = [a[5] for a in at]
        xe, ye, se, self._bk = tabs.arrays()
        self._tf_tables = np.stack([xe, ye, se])
        self._tf = self._tf_tables
        self._col, self._icol = col, icol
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
        self._tau_f = _arr([c.drive._tau_f for c in cs])
        self._r_step = _arr([c._r_step_K for c in cs])
        self._f_s = _arr([c.drive._f_s for c in cs])
        self._dt_cache = -1.0
        self._settings()

    def _settings(self) -> None:
        """Law, power stage and their gains of each lane, from the scalar drives."""
        drv = [c.drive for c in self.corners]
        pf, pi, col, icol = self.fa, self.ia, self._col, self._icol
        self.law = np.array([LAW_CODES[d.law.mode] for d in drv], dtype=np.int64)
        self.stage = np.array([_STAGE_CODES[d.power_stage.value] for d in drv], dtype=np.int64)
        pi[:, icol["law"]] = self.law
        pi[:, icol["stage"]] = self.stage
        pi[:, icol["ctrl_from_bus"]] = [c._ctrl_from_bus for c in self.corners]
        pf[:, col["k_lin"]] = [d._k_lin for d in drv]
        pf[:, col["law_coef"]] = [d.law.coefficient_Nspm for d in drv]
        pf[:, col["law_sky"]] = [d.law.skyhook_gain_Nspm for d in drv]
        pf[:, col["law_gnd"]] = [d.law.groundhook_gain_Nspm for d in drv]
        pf[:, col["load_R"]] = [d._load_R for d in drv]
        pf[:, col["V_0"]] = [d._V_0 for d in drv]
        self.needs_aux = np.isin(self.law, (3, 4)) & (self.stage == 0)
        self._any_aux = bool(self.needs_aux.any())
        self.damping_modes = [c._damping_mode for c in self.corners]

    def _set_dt(self, h: float) -> None:
        """The per-lane constants of a step length: PWM samples, the speed filter's step mean
        (FastDrive._update_filter) and its decay over the samples, exp(n·ln β)."""
        self._dt_cache = h
        n_s = [max(round(h * f), 1) for f in self._f_s.tolist()]
        lnb = self.fa[:, K.F_H_LNB].tolist()
        self.ia[:, K.I_N_S] = n_s
        self.fa[:, K.F_PHIF] = [(1.0 - math.exp(-h / t)) * t / h for t in self._tau_f.tolist()]
        self.fa[:, K.F_H_BLN] = [math.exp(n * b) for n, b in zip(n_s, lnb, strict=True)]
        self.fa[:, K.F_A_ROT] = 2.0 * self.fa[:, K.F_J] / h
        # β^n = exp(n·ln β) of the speed filter for n = 0 … samples a step, after the tables in tf[0]
        pairs: dict[tuple[int, float], int] = {}
        rows: list[FloatArray] = []
        at = self._tf_tables.shape[1]
        offs = []
        for n, b in zip(n_s, lnb, strict=True):
            key = (n, b)
            if key not in pairs:
                pairs[key] = at
                rows.append(_arr([math.exp(m * b) for m in range(n + 1)]))
                at += n + 1
            offs.append(pairs[key])
        self.ia[:, K.I_BT_OFF] = offs
        ext = np.zeros((3, at - self._tf_tables.shape[1]))
        ext[0] = np.concatenate(rows)
        self._tf = np.ascontiguousarray(np.concatenate([self._tf_tables, ext], axis=1))

    # ------------------------------------------------------------------ state
    def _load_state(self) -> None:
        cs = self.corners
        B = self.B
        sf, si = self.fa, self.ia
        col = {n: K.NPF + i for i, n in enumerate(K.SF_NAMES)}
        icol = {n: K.NPI + i for i, n in enumerate(K.SI_NAMES)}

        def put(name: str, f: Any) -> None:
            sf[:, col[name]] = [f(c) for c in cs]

        def iput(name: str, f: Any) -> None:
            si[:, icol[name]] = [f(c) for c in cs]

        for name in ("omega", "v_gas", "v_cav", "e_mech", "e_dc", "e_loss", "e_load", "e_hyd", "stroke_integral"):
            put(name, lambda c, a=name: getattr(c, a))
        put("t_pred", lambda c: c._t_pred)
        put("k_pred", lambda c: c._k_pred)
        iput("k", lambda c: c.k)
        for k in range(3):
            put(f"th_acc{k}", lambda c, k=k: c._th_acc[k])
        for k, name in enumerate(("t_w", "t_mag", "t_house")):
            put(name, lambda c, k=k: c._temps[k])
        put("r_temp", lambda c: c._r_temp_C)
        put("R", lambda c: c.drive._R)
        put("i_re", lambda c: complex(c.drive._i).real)
        put("i_im", lambda c: complex(c.drive._i).imag)
        put("theta", lambda c: c.drive._theta)
        iput("ctrl_active", lambda c: c.drive.current_controller.active)
        put("integ_re", lambda c: complex(c.drive.current_controller.integrator).real)
        put("integ_im", lambda c: complex(c.drive.current_controller.integrator).imag)
        hall = lambda c: c.drive.hall  # noqa: E731
        iput("h_k", lambda c: hall(c)._k)
        iput("h_count", lambda c: hall(c)._count)
        iput("h_edges", lambda c: hall(c)._edges_seen)
        put("h_P", lambda c: hall(c)._period_speed)
        put("h_raw", lambda c: hall(c).speed_raw)
        put("h_s", lambda c: hall(c).speed)
        put("h_ang", lambda c: hall(c).angle_cumulative)
        put("h_thp", lambda c: hall(c)._theta_prev)
        iput("sm_state", lambda c: int(_sm(c)._state))
        self.rise = np.array([c.thermal._rise for c in cs], dtype=np.float64)  # type: ignore[union-attr]
        # the tables' walk hints: each query site's last knot interval (not state: any start gives the same)
        hint_tables = [K.I_T_OFF + t for t in (K.T_NODE,) * 3 + (K.T_REFILL, K.T_FW, K.T_BV, K.T_PV)]  # H_* order
        self.ia[:, K.H_NODE0 : K.H_NODE0 + K.NHINT] = self.ia[:, hint_tables] + 1
        # state machine: injected conditions (remaining s, one-step), measured
        self.inj_on = np.zeros((B, _N_CODES), dtype=bool)
        self.inj_rem = np.zeros((B, _N_CODES))
        self.inj_one = np.zeros((B, _N_CODES), dtype=bool)
        self.meas = np.zeros((B, _N_CODES), dtype=bool)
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
        # measured conditions the kernel does not evaluate (it sets overcurrent, temperature, voltage)
        self._meas_other = bool(self.meas[:, 3:].any())
        self._snap: dict[str, Any] | None = None
        # the kernel state of every lane before the last step_corrected (the kernel writes it)
        self._sf_snap = np.zeros((B, K.NSF))
        self._si_snap = np.zeros((B, K.NSI), dtype=np.int64)
        self._last_args: tuple[Any, ...] = ()
        self._trial_args: tuple[Any, ...] = ()
        self._need = np.zeros(B, dtype=bool)
        self._due = np.zeros(B, dtype=bool)
        self._zeros = np.zeros(B)
        self._no_lanes = np.zeros(0, dtype=np.int64)
        self._ring: list[tuple[FloatArray, IntArray, BoolArray]] = []
        self._ring_at = 0

    def reuse_outputs(self, n: int) -> None:
        """Write the outputs of the steps into a ring of ``n`` preallocated arrays instead of new ones:
        a step's :class:`CornerOutputs` then holds until ``n`` more steps (or corrections) were taken
        (the batched run loop keeps three: the step before, its correction and the new step). ``0``: a
        new set of arrays every step (the default)."""
        B = self.B
        self._ring = [
            (np.empty((B, K.NOF)), np.empty((B, K.NOI), dtype=np.int64), np.empty((B, K.NOB), dtype=np.bool_))
            for _ in range(int(n))
        ]
        self._ring_at = 0

    @property
    def sm_state(self) -> IntArray:
        """The state of every lane (1 READY, 2 EXECUTING, 3 FAULT); a view of the kernel state."""
        return self.ia[:, K.J_SM]

    @property
    def omega(self) -> FloatArray:
        """Rotor speed of every lane [rad/s] (a view of the kernel state)."""
        return self.fa[:, K.S_OMEGA]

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

    # ------------------------------------------------------------------ step
    def step(
        self,
        stroke_m: Any,
        stroke_velocity_mps: Any,
        dt_s: float,
        body_velocity_mps: Any = None,
        hub_velocity_mps: Any = None,
        stroke_acceleration_mps2: Any = None,
    ) -> CornerOutputs:
        """Advance every lane by ``dt_s`` (as :meth:`Corner.step`); arrays of B values in and out."""
        return self._step(
            stroke_m, stroke_velocity_mps, dt_s, body_velocity_mps, hub_velocity_mps, stroke_acceleration_mps2,
            K.NO_SNAPSHOT,
        )  # fmt: skip

    def _step(
        self, stroke_m: Any, stroke_velocity_mps: Any, dt_s: float, body_velocity_mps: Any, hub_velocity_mps: Any,
        stroke_acceleration_mps2: Any, snap: int,
    ) -> CornerOutputs:  # fmt: skip
        B = self.B
        x = _lane_array(stroke_m, B)
        v_exc = _lane_array(stroke_velocity_mps, B)
        dt = float(dt_s)
        if not (dt > 0.0 and dt < 1.0):
            raise ValueError(f"dt_s: must be in (0, 1) s, got {dt_s!r}")
        a_s = None if stroke_acceleration_mps2 is None else _lane_array(stroke_acceleration_mps2, B)
        if not (np.isfinite(x).all() and np.isfinite(v_exc).all() and (a_s is None or np.isfinite(a_s).all())):
            raise ValueError("stroke_m/stroke_velocity_mps/stroke_acceleration_mps2: must be finite")
        zs = None if body_velocity_mps is None else _lane_array(body_velocity_mps, B)
        zu = None if hub_velocity_mps is None else _lane_array(hub_velocity_mps, B)
        # v(t) = v_k + a_k·(t − t_k): the midpoint rule sees the step-mean velocity v̄ = v_k + a_k·dt/2
        v = v_exc + 0.5 * (0.0 if a_s is None else a_s) * dt
        return self._advance(x, v, dt, v_exc, zs, zu, snap)

    # ------------------------------------------------------------------ coupling correction
    #: everything a step changes besides the kernel state (Corner.correct restores the same from its
    #: snapshot; the kernel saves and restores the state columns of fa and ia itself, lane by lane)
    _STATE: tuple[str, ...] = ("rise", "meas", "inj_on", "inj_rem", "inj_one", "_any_inj")

    def step_corrected(
        self,
        stroke_m: Any,
        stroke_velocity_mps: Any,
        dt_s: float,
        body_velocity_mps: Any = None,
        hub_velocity_mps: Any = None,
        stroke_acceleration_mps2: Any = None,
    ) -> CornerOutputs:
        """:meth:`step`, keeping a snapshot of the state before it so that :meth:`correct` can redo it."""
        snap: dict[str, Any] = {}
        # the injected conditions change in a step only when some are on (a new one drops the snapshot)
        for n in self._STATE if self._any_inj else self._STATE[:2]:
            v = getattr(self, n)
            snap[n] = v.copy() if isinstance(v, np.ndarray) else v
        self._snap = None  # the kernel overwrites the saved state: a failed step leaves nothing to correct
        out = self._step(
            stroke_m,
            stroke_velocity_mps,
            dt_s,
            body_velocity_mps,
            hub_velocity_mps,
            stroke_acceleration_mps2,
            K.SAVE,
        )
        self._snap = snap
        self._trial_args = self._last_args
        return out

    @property
    def can_correct(self) -> bool:
        """A :meth:`step_corrected` was taken and nothing changed the lanes since."""
        return self._snap is not None

    def correct(self, stroke_velocity_mean_mps: Any, *, reply_only: bool = False) -> CornerOutputs:
        """:meth:`Corner.correct` of every lane: redo the last step with the realised step-mean velocity.

        ``reply_only``: the state as always, but of the outputs only ``force_mean``, ``power_damper``,
        ``power_dc`` and ``step`` are written (what the coupled reply reads of a correction; the other
        fields hold stale numbers): the node loss split, the stored energy, the efficiencies and the
        angle's wrap are not computed (the batched run loop's correction)."""
        snap = self._snap
        if snap is None:
            raise RuntimeError("correct: no step to correct (step_corrected() first)")
        vbar = _lane_array(stroke_velocity_mean_mps, self.B)
        if not np.isfinite(vbar).all():
            raise ValueError("stroke_velocity_mean_mps: must be finite")
        for n, v in snap.items():
            setattr(self, n, v)
        self._snap = None
        x, _v, dt, v_exc, zs, zu = self._trial_args
        snap_mode = K.RESTORE_REPLY if reply_only else K.RESTORE
        return self._advance(x, vbar, dt, v_exc, zs, zu, snap_mode)  # the kernel restores the state first

    def _advance(
        self, x: FloatArray, v: FloatArray, dt: float, v_exc: FloatArray, zs: Any, zu: Any, snap: int
    ) -> CornerOutputs:
        self._last_args = (x, v, dt, v_exc, zs, zu)
        if dt != self._dt_cache:
            self._set_dt(dt)
        if zs is None or zu is None:
            if self._any_aux and bool(np.any(self.needs_aux & (self.ia[:, K.J_SM] == 2))):
                raise ValueError("body_velocity_mps/hub_velocity_mps: skyhook and groundhook need them")
            zs = zu = self._zeros
        B = self.B
        if self._ring:
            # preallocated (reuse_outputs): no new pages to fault in every step
            of, oi, ob = self._ring[self._ring_at]
            self._ring_at = (self._ring_at + 1) % len(self._ring)
        else:
            of = np.empty((B, K.NOF))
            oi = np.empty((B, K.NOI), dtype=np.int64)
            ob = np.empty((B, K.NOB), dtype=np.bool_)
        need, due = self._need, self._due
        no = self._no_lanes
        args = (x, v, v_exc, zs, zu, dt, self.fa, self.ia, self._tf, self._bk, self.meas, of, ob, oi, need, due)
        n_need, n_due = K.run_lanes(K.STEP, no, *args, snap, self._sf_snap, self._si_snap)
        if n_need:
            lanes = np.flatnonzero(need)
            self._diode(lanes, dt)
            # (RESTORE_REPLY: the lean outputs in FINISH too; the state was restored in STEP)
            fin = K.RESTORE_REPLY if snap == K.RESTORE_REPLY else K.NO_SNAPSHOT
            n_due += K.run_lanes(K.FINISH, lanes, *args, fin, self._sf_snap, self._si_snap)[1]
        if n_due:
            lanes = np.flatnonzero(due)
            self._thermal_update(lanes)
            K.run_lanes(K.STATE_MACHINE, lanes, *args, K.NO_SNAPSHOT, self._sf_snap, self._si_snap)
        if self._any_inj or self._meas_other:
            self._faults(dt, oi)
        return CornerOutputs(of, oi, ob)

    def _faults(self, dt: float, oi: IntArray) -> None:
        """The injected faults (the corner's own tick first, then the state machine's) and the
        measured conditions the kernel does not evaluate: FAULT transition and flags."""
        sm_cols = list(_SM_CODES)
        active = self.meas[:, 3:].any(axis=1)
        if self._any_inj:
            self._tick_corner_faults(dt)
            active |= self.inj_on[:, sm_cols].any(axis=1)
        st = self.ia[:, K.J_SM]
        st[active] = 3
        on = self.meas
        if self._any_inj:
            self._age_sm_faults(dt)
            on = self.inj_on | self.meas
        oi[:, K.OI_FLAGS] |= on.astype(np.int64) @ _BITS
        oi[:, K.OI_STATE] = st

    def _diode(self, lanes: IntArray, h: float) -> None:
        """The bridge-off diode bridge of ``lanes`` on each lane's own drive (``Drive._diode``) into the scratch rows."""
        sc = sf = self.fa
        for j in lanes.tolist():
            d: Any = self.corners[j].drive
            R_eq, V_0 = d._R_eq, d._V_0
            d._R = float(sf[j, K.S_R])  # the lane's winding resistance (the drive may be shared)
            w_e, E = float(sc[j, K.C_W_E]), float(sc[j, K.C_E])
            chi = 1.0
            stage = int(self.stage[j])
            if stage == 1:
                # the road-test bridge's commutation overlap (FastDrive: Drive._diode_overlap)
                R_eq, chi = d._diode_overlap(w_e, E)
            i0 = complex(float(sc[j, K.C_I0_RE]), float(sc[j, K.C_I0_IM]))
            r = d._diode(i0, w_e, E, R_eq, V_0, h, chi)
            row = sc[j]
            row[K.C_I1_RE], row[K.C_I1_IM] = r[0].real, r[0].imag
            row[K.C_IAVG_RE], row[K.C_IAVG_IM] = r[1].real, r[1].imag
            row[K.C_MI2] = r[2]
            row[K.C_DIA_RE], row[K.C_DIA_IM] = r[3].real, r[3].imag
            row[K.C_UAVG_RE], row[K.C_UAVG_IM] = r[5].real, r[5].imag
            row[K.C_I_PK] = r[7]
            row[K.C_P_COND] = 2.0 * d._V_f * (3.0 / math.pi * r[6])
            row[K.C_P_LOAD] = 1.5 * R_eq * r[2] if stage == 1 else 0.0

    def _thermal_update(self, lanes: IntArray) -> None:
        """The thermal step of ``lanes`` (mean losses over the accumulated time) and R(T) of their windings."""
        sf = self.fa
        a0, a1, a2 = K.S_TH_ACC0, K.S_TH_ACC1, K.S_TH_ACC2
        for g, net in enumerate(self._th_nets):
            sel = lanes[self._th_group[lanes] == g]
            if sel.size == 0:
                continue
            for dt_acc in np.unique(sf[sel, a0]):
                s = sel[sf[sel, a0] == dt_acc]
                Ad, Bd = net._discrete(float(dt_acc))
                P0 = sf[s, a1] / sf[s, a0]
                P1 = sf[s, a2] / sf[s, a0]
                # Ad·rise + Bd·P term by term (a matrix product's BLAS path would depend on the batch)
                r = self.rise[s]
                new = np.zeros_like(r)
                for i in range(3):
                    new[:, i] = r[:, 0] * Ad[i, 0] + r[:, 1] * Ad[i, 1] + r[:, 2] * Ad[i, 2]
                    new[:, i] += P0 * Bd[i, 0] + P1 * Bd[i, 1]
                self.rise[s] = new
        temps = self.rise[lanes] + self.ambient[lanes, None]
        sf[lanes, K.S_T_W] = temps[:, 0]
        sf[lanes, K.S_T_MAG] = temps[:, 1]
        sf[lanes, K.S_T_HOUSE] = temps[:, 2]
        sf[lanes, a0] = 0.0
        sf[lanes, a1] = 0.0
        sf[lanes, a2] = 0.0
        t_w = temps[:, 0]
        moved = np.abs(t_w - sf[lanes, K.S_R_TEMP]) > self._r_step[lanes]
        for j in lanes[moved].tolist():
            # R(T) of the lane's machine (MachineParams.phase_resistance_at, as Drive.set_winding_temperature)
            sf[j, K.S_R_TEMP] = sf[j, K.S_T_W]
            sf[j, K.S_R] = self.corners[j].drive.params.phase_resistance_at(float(sf[j, K.S_T_W]))

    def _tick_corner_faults(self, dt: float) -> None:
        sm_cols = list(_SM_CODES)
        mask = self.inj_on.copy()
        mask[:, sm_cols] = False
        if not mask.any():
            return
        self.inj_rem = np.where(mask, self.inj_rem - dt, self.inj_rem)
        done = mask & (self.inj_rem <= 0.0)
        self.inj_on &= ~done

    def _age_sm_faults(self, dt: float) -> None:
        sm = np.zeros(_N_CODES, dtype=bool)
        sm[list(_SM_CODES)] = True
        on = self.inj_on & sm[None, :]
        one = on & self.inj_one
        self.inj_rem = np.where(on & ~one, self.inj_rem - dt, self.inj_rem)
        done = one | (on & ~one & (self.inj_rem <= 0.0))
        self.inj_on &= ~done
        self._any_inj = bool(self.inj_on.any())


def _lane_array(a: Any, B: int) -> FloatArray:
    """``a`` as a contiguous float64 array of B values (a number is every lane's)."""
    out = np.asarray(a, dtype=np.float64)
    if out.shape != (B,):
        out = np.broadcast_to(out, (B,))
    return np.ascontiguousarray(out)


#: output name -> (0 float / 1 int / 2 bool, column of the kernels' output arrays), in OUTPUT_FIELDS order
_OUT_AT: dict[str, tuple[int, int]] = {
    f: (0, K.OUT_FLOAT.index(f))
    if f in K.OUT_FLOAT
    else ((1, K.OUT_INT.index(f)) if f in K.OUT_INT else (2, K.OUT_BOOL.index(f)))
    for f in OUTPUT_FIELDS
}
assert len(_OUT_AT) == len(K.OUT_FLOAT) + len(K.OUT_INT) + len(K.OUT_BOOL)


class CornerOutputs(Mapping[str, Any]):
    """A step's outputs of every lane, by :class:`CornerOutput` field name: ``out["force"]`` is
    the column of the kernels' output rows (a view, made when asked: a step hands over its three
    output arrays, not ~75 views of them)."""

    __slots__ = ("_arrays",)

    def __init__(self, of: FloatArray, oi: IntArray, ob: BoolArray) -> None:
        self._arrays: tuple[Any, Any, Any] = (of, oi, ob)

    @property
    def rows(self) -> FloatArray:
        """The float output rows ``(B, len(OUT_FLOAT))`` (a column per float field, as the kernel writes them)."""
        of: FloatArray = self._arrays[0]
        return of

    def __getitem__(self, name: str) -> Any:
        kind, col = _OUT_AT[name]
        return self._arrays[kind][:, col]

    def __iter__(self) -> Iterator[str]:
        return iter(OUTPUT_FIELDS)

    def __len__(self) -> int:
        return len(OUTPUT_FIELDS)

    def __contains__(self, name: object) -> bool:
        return name in _OUT_AT
