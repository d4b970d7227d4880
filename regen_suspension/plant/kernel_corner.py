"""A fast corner stepped by the compiled kernel: a drop-in for the scalar fast :class:`Corner`.

:class:`KernelCorner` is what :class:`~regen_suspension.plant.corner_unit.CornerUnit` steps
for ``fidelity="fast"`` (the ``corner_controller`` node and the batch run loop). It holds

* a scalar :class:`~regen_suspension.plant.corner.Corner` (:attr:`KernelCorner.scalar`),
  the source of every parameter and of the control plane;
* a one-lane :class:`~regen_suspension.plant.batch_corner.BatchCorner` built from it, whose
  kernel rows are the corner's state while it is stepped.

Stepping (:meth:`~KernelCorner.step`, the coupling correction's snapshot and
:meth:`~KernelCorner.correct`) calls the kernel :func:`~regen_suspension.plant._batch_kernels.run_lanes`
on preallocated one-lane arrays, the calls :meth:`BatchCorner._advance` makes including
its rare paths (the bridge-off diode bridge, the thermal update, injected and measured
faults, through the BatchCorner's own helpers), and returns a :class:`CornerOutput` built
from the kernel's output rows. The snapshot of a corrected step is the kernel's own
(``SAVE``/``RESTORE`` of the lane's state columns) plus the few Python-side items a step
can change. A coupled step (step + correct) costs ≈ 10 µs against ≈ 95 µs on the scalar
corner (docs/performance.md, section 7).

Control-plane operations (:meth:`~KernelCorner.command`, :meth:`~KernelCorner.inject_fault`,
:meth:`~KernelCorner.set_damping`, :meth:`~KernelCorner.set_power_stage`, resets, reading
the state machine's fault values and thresholds) run on the scalar corner: the lane's state
is written back into it (:meth:`~KernelCorner.sync`, the exact inverse of
:meth:`BatchCorner._load_state`), the operation runs there, and the lane is reloaded from it
(settings and state). Accepting or refusing a command, its message, the fault values and
thresholds are therefore the scalar corner's. The value that tripped a condition the kernel
measures (overcurrent: the step's peak current amplitude [A]; overtemperature: the larger of
the winding and magnet temperatures [°C]; DC overvoltage: the bus voltage [V]) is recorded
per step as the scalar state machine records it (``CornerStateMachine.update``) and written
back with the state.

Not mirrored: the scalar drive's cumulative :class:`~regen_suspension.plant.drive.DriveEnergy`
counters (no :class:`CornerOutput` field depends on them; the corner's own energies are
kept) and the state machine's ``history`` of FAULT transitions fired by a step.

No physics here: the module only moves numbers between the kernel, the BatchCorner's
helpers and the scalar corner.
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import tempfile
from collections.abc import Iterator
from operator import itemgetter
from typing import Any

import numpy as np

from regen_suspension.control.state_machine import ControlState, FaultKind
from regen_suspension.faults import STATE_MACHINE_FAULTS
from regen_suspension.plant import _batch_kernels as K
from regen_suspension.plant.batch_corner import BatchCorner
from regen_suspension.plant.corner import Corner, CornerOutput, checked_step_inputs, corner_output_fields

__all__ = ["KernelCorner"]

_DEFAULT_DT = 0.002  # [s] the step the kernel constants are first set up for (redone for another dt)
_SM_CODES = frozenset(int(c) for c in STATE_MACHINE_FAULTS)
_N_FLOAT, _N_INT = K.NOF, K.NOI
# CornerOutput(*_PICK(floats + ints + bools + [damping_mode])): each field from its kernel output column
_PICK = itemgetter(
    *(
        _N_FLOAT + _N_INT + K.NOB
        if f == "damping_mode"
        else (
            K.OUT_FLOAT.index(f)
            if f in K.OUT_FLOAT
            else (_N_FLOAT + K.OUT_INT.index(f) if f in K.OUT_INT else _N_FLOAT + _N_INT + K.OUT_BOOL.index(f))
        )
        for f in corner_output_fields()
    )
)
# the conditions the kernel measures (their bits of fault_flags) and the output columns of their trip values
_MEASURED_BITS = (1 << FaultKind.OVERCURRENT) | (1 << FaultKind.OVERTEMPERATURE) | (1 << FaultKind.DC_OVERVOLTAGE)
_O_T_W, _O_T_MAG, _O_V_DC = K.O_T_W, K.O_T_MAG, K.O_V_DC
_FLAGS_AT = _N_FLOAT + K.OI_FLAGS  # of the combined output list
# the kernel's float state columns -> (attribute of the scalar corner), as BatchCorner._load_state reads them
_CORNER_FLOATS: tuple[tuple[int, str], ...] = (
    *(
        (K.NPF + K.SF_NAMES.index(n), n)
        for n in ("omega", "v_gas", "v_cav", "e_mech", "e_dc", "e_loss", "e_load", "e_hyd", "stroke_integral")
    ),
    (K.S_T_PRED, "_t_pred"),
    (K.S_K_PRED, "_k_pred"),
    (K.S_R_TEMP, "_r_temp_C"),
)


def _compiled(*args: Any) -> Any:
    """The compiled :func:`run_lanes` for these argument types, called without numba's type dispatch.

    The dispatcher is asked once (it loads the cached machine code, or compiles it); a step then
    calls the overload's entry point directly, ≈ 0.7 µs cheaper a call. Falls back to the dispatcher.
    """
    d = K.run_lanes
    try:
        sig = tuple(d.typeof_pyval(a) for a in args)
        if sig not in d.overloads:
            if _on_disk(d, sig):
                d.compile(sig)  # a load: numba writes its cache files whole (temporary name, then rename)
            else:
                with _compile_lock():
                    d.compile(sig)  # numba's on-disk cache first: another process may just have written it
        return d.overloads[sig].entry_point
    except (AttributeError, KeyError, TypeError):  # a plain Python function (numba disabled)
        return d


def _on_disk(d: Any, sig: tuple[Any, ...]) -> bool:
    """Whether numba's on-disk cache holds this overload already (then loading it needs no lock: four
    corner nodes starting together load it side by side instead of one after the other).

    Reads the cache index the way the dispatcher does (``Cache._index_key``, numba 0.6x); any
    surprise in numba's internals answers False, i.e. the locked path."""
    try:
        cache = d._cache
        key = cache._index_key(sig, d.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except (AttributeError, TypeError, ValueError, OSError, EOFError):
        return False


@contextlib.contextmanager
def _compile_lock() -> Iterator[None]:
    """One process of this user at a time compiles the kernel (on a cache miss): four corner nodes started
    together on a cold cache (a fresh colcon install) compile it once, not four times in parallel
    (≈ 25 s each on a shared core), and the others then load what the first one cached."""
    path = os.path.join(tempfile.gettempdir(), f"regen_suspension-kernel-{os.getuid()}.lock")
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:  # no writable temporary directory: compile without the lock
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


class KernelCorner:
    """A fast-fidelity corner stepped by the compiled kernel (see the module docstring).

    Parameters
    ----------
    corner
        A configured scalar corner of ``fidelity="fast"`` with a thermal network and a
        state machine (:meth:`Corner.from_config`). It becomes :attr:`scalar`: do not step
        it yourself; read or change it only through :meth:`sync` and the control methods.
    """

    fidelity = "fast"

    def __init__(self, corner: Corner) -> None:
        self.scalar = corner
        self._bc = BatchCorner.from_corners([corner])
        self._x = np.zeros(1)  # stroke at the step start [m]
        self._v = np.zeros(1)  # step-mean stroke velocity [m/s]
        self._v_exc = np.zeros(1)  # excitation stroke velocity [m/s]
        self._zs = np.zeros(1)  # body velocity [m/s]
        self._zu = np.zeros(1)  # hub velocity [m/s]
        self._of = np.zeros((1, K.NOF))
        self._oi = np.zeros((1, K.NOI), dtype=np.int64)
        self._ob = np.zeros((1, K.NOB), dtype=np.bool_)
        self._of_row, self._oi_row, self._ob_row = self._of[0], self._oi[0], self._ob[0]
        self._sf = np.zeros((1, K.NSF))  # the kernel's snapshot of the lane state (SAVE / RESTORE)
        self._si = np.zeros((1, K.NSI), dtype=np.int64)
        self._lane0 = np.zeros(1, dtype=np.int64)
        self._no_lanes = np.zeros(0, dtype=np.int64)
        self._correcting = False
        self._can_correct = False
        self._py_snap: tuple[Any, ...] = ()
        self._rise_snap: Any = None
        self.last: CornerOutput | None = corner.last
        self._time_s = float(corner.time_s)
        self._dirty = False
        self._reloaded()
        # the compiled kernel now (numba's on-disk cache, ≈ 0.2 s once a process), not at the first step
        self._bind_dt(_DEFAULT_DT)

    # -- binding to the one-lane batch -------------------------------------------------------------
    def _reloaded(self) -> None:
        """Bind the kernel arguments to the batch's (re)loaded arrays; the measured values' base."""
        bc = self._bc
        self._fa_row = bc.fa[0]
        self._meas_row = bc.meas[0]
        self._dt = -1.0
        self._args: tuple[Any, ...] = ()
        self._mode = bc.damping_modes[0]
        self._needs_aux = bool(bc.needs_aux[0])
        sm: Any = self.scalar.state_machine
        self._values_base: dict[Any, float] = dict(sm._values)
        self._values: dict[int, float] = {}  # trip values the steps since the load recorded (code -> value)

    def _bind_dt(self, dt: float) -> None:
        bc = self._bc
        if dt != bc._dt_cache:
            bc._set_dt(dt)
        self._dt = dt
        self._args = (
            self._x, self._v, self._v_exc, self._zs, self._zu, dt, bc.fa, bc.ia, bc._tf, bc._bk, bc.meas,
            self._of, self._ob, self._oi, bc._need, bc._due,
        )  # fmt: skip
        self._run = _compiled(K.STEP, self._no_lanes, *self._args, K.NO_SNAPSHOT, self._sf, self._si)

    # -- stepping --------------------------------------------------------------------------------
    def step(
        self,
        stroke_m: float,
        stroke_velocity_mps: float,
        dt_s: float,
        body_velocity_mps: float | None = None,
        hub_velocity_mps: float | None = None,
        stroke_acceleration_mps2: float = 0.0,
    ) -> CornerOutput:
        """Advance by ``dt_s`` [s] from the excitation at the start of the step (as :meth:`Corner.step`).

        ``stroke_m`` [m], ``stroke_velocity_mps`` [m/s], ``stroke_acceleration_mps2`` [m/s²]
        (+ extension), ``body_velocity_mps``/``hub_velocity_mps`` [m/s] for the semi-active laws.
        """
        x, v, a, dt = checked_step_inputs(stroke_m, stroke_velocity_mps, stroke_acceleration_mps2, dt_s)
        if body_velocity_mps is None and hub_velocity_mps is None:
            if self._needs_aux and self._bc.ia[0, K.J_SM] == 2:
                raise ValueError(
                    f"aux: damping law {self._mode!r} needs LawInputs(body_velocity_mps, hub_velocity_mps)"
                )
            zs = zu = 0.0
        else:
            zs, zu = float(body_velocity_mps or 0.0), float(hub_velocity_mps or 0.0)
        if dt != self._dt:
            self._bind_dt(dt)
        self._x[0] = x
        self._v_exc[0] = v
        self._zs[0] = zs
        self._zu[0] = zu
        # v(t) = v_k + a_k·(t − t_k): the midpoint rule sees the step-mean velocity v̄ = v_k + a_k·dt/2
        vbar = v + 0.5 * a * dt
        if not self._correcting:
            return self._advance(vbar, K.NO_SNAPSHOT)
        bc = self._bc
        inj = (bc.inj_on.copy(), bc.inj_rem.copy(), bc.inj_one.copy(), bc._any_inj) if bc._any_inj else None
        self._py_snap = (self._time_s, self.last, self._values, inj)
        self._rise_snap = None
        self._can_correct = False  # the kernel overwrites its snapshot: a failed step leaves nothing to correct
        out = self._advance(vbar, K.SAVE)
        self._can_correct = True
        return out

    def enable_correction(self, on: bool = True) -> None:
        """Keep a snapshot before every :meth:`step` so that :meth:`correct` can redo it."""
        self._correcting = bool(on)
        self._can_correct = False

    @property
    def can_correct(self) -> bool:
        """A step was taken with correction on and nothing changed the corner since."""
        return self._can_correct

    def correct(self, stroke_velocity_mean_mps: float) -> CornerOutput:
        """Redo the last :meth:`step` with the realised step-mean stroke velocity [m/s] (:meth:`Corner.correct`)."""
        if not self._can_correct:
            raise RuntimeError("correct: no step to correct (enable_correction() and step() first)")
        vbar = float(stroke_velocity_mean_mps)
        if not math.isfinite(vbar):
            raise ValueError(f"stroke_velocity_mean_mps: must be finite, got {stroke_velocity_mean_mps!r}")
        self._can_correct = False
        self._time_s, self.last, self._values, inj = self._py_snap
        bc = self._bc
        if inj is not None:
            bc.inj_on, bc.inj_rem, bc.inj_one, bc._any_inj = inj
        if self._rise_snap is not None:
            bc.rise = self._rise_snap
        # the step's inputs are still in the argument arrays; the kernel restores the lane state first
        return self._advance(vbar, K.RESTORE)

    def _advance(self, vbar: float, snap: int) -> CornerOutput:
        """One kernel step with the step-mean velocity ``vbar`` [m/s] (BatchCorner._advance for one lane)."""
        bc = self._bc
        args = self._args
        dt = self._dt
        self._v[0] = vbar
        run = self._run
        n_need, n_due = run(K.STEP, self._no_lanes, *args, snap, self._sf, self._si)
        if n_need:
            lanes = self._lane0
            bc._diode(lanes, dt)
            n_due += run(K.FINISH, lanes, *args, K.NO_SNAPSHOT, self._sf, self._si)[1]
        if n_due:
            lanes = self._lane0
            if snap == K.SAVE:
                self._rise_snap = bc.rise.copy()
            bc._thermal_update(lanes)
            run(K.STATE_MACHINE, lanes, *args, K.NO_SNAPSHOT, self._sf, self._si)
        if bc._any_inj or bc._meas_other:
            bc._faults(dt, self._oi)
        self._time_s += dt
        vals = self._of_row.tolist()
        vals += self._oi_row.tolist()
        vals += self._ob_row.tolist()
        vals.append(self._mode)
        if vals[_FLAGS_AT] & _MEASURED_BITS:
            self._record_trip_values(vals)
        out = CornerOutput(*_PICK(vals))
        self.last = out
        self._dirty = True
        return out

    def _record_trip_values(self, vals: list[Any]) -> None:
        """The values of the measured conditions present this step, as ``CornerStateMachine.update`` takes them."""
        m = self._meas_row
        new = dict(self._values)  # a new dict: the correction's snapshot keeps the old one
        if m[0]:
            new[int(FaultKind.OVERCURRENT)] = abs(float(self._fa_row[K.C_I_PK]))
        if m[1]:
            new[int(FaultKind.OVERTEMPERATURE)] = max(vals[_O_T_W], vals[_O_T_MAG])
        if m[2]:
            new[int(FaultKind.DC_OVERVOLTAGE)] = vals[_O_V_DC]
        self._values = new

    # -- state of the scalar corner ------------------------------------------------------------------
    def sync(self) -> Corner:
        """Write the lane's state back into :attr:`scalar` (the inverse of ``BatchCorner._load_state``); returns it.

        After it the scalar corner holds this corner's present state: reading it is safe; a
        change to it acts on this corner only through the control methods (which reload).
        """
        if not self._dirty:
            return self.scalar
        c: Any = self.scalar
        bc = self._bc
        fa = bc.fa[0].tolist()
        ia = bc.ia[0].tolist()
        for col, name in _CORNER_FLOATS:
            setattr(c, name, fa[col])
        c.k = ia[K.J_K]
        c.time_s = self._time_s
        c.last = self.last
        c._th_acc = [fa[K.S_TH_ACC0], fa[K.S_TH_ACC1], fa[K.S_TH_ACC2]]
        c._temps = (fa[K.S_T_W], fa[K.S_T_MAG], fa[K.S_T_HOUSE])
        c.thermal._rise = bc.rise[0].copy()
        d = c.drive
        d._R = fa[K.S_R]
        d._winding_C = fa[K.S_R_TEMP]
        d._i = complex(fa[K.S_I_RE], fa[K.S_I_IM])
        d._theta = fa[K.S_THETA]
        ctrl = d.current_controller
        ctrl.active = bool(ia[K.J_CTRL_ACTIVE])
        ctrl.integrator = complex(fa[K.S_INTEG_RE], fa[K.S_INTEG_IM])
        h = d.hall
        h._k, h._count, h._edges_seen = ia[K.J_H_K], ia[K.J_H_COUNT], ia[K.J_H_EDGES]
        h._period_speed, h.speed_raw, h.speed = fa[K.S_H_P], fa[K.S_H_RAW], fa[K.S_H_S]
        h.angle_cumulative, h._theta_prev = fa[K.S_H_ANG], fa[K.S_H_THP]
        # state machine: state, trip values, measured and injected conditions
        sm = c.state_machine
        sm._state = ControlState(ia[K.J_SM])
        values = dict(self._values_base)
        for code, value in self._values.items():
            values[FaultKind(code)] = value
        sm._values = values
        meas = bc.meas[0].tolist()
        old_measured = sm._measured
        sm._measured = {
            FaultKind(k): values.get(FaultKind(k), old_measured.get(FaultKind(k), math.nan))
            for k in range(len(meas))
            if meas[k]
        }
        on, rem, one = bc.inj_on[0].tolist(), bc.inj_rem[0].tolist(), bc.inj_one[0].tolist()
        injected = {}
        for kind, inj in sm._injected.items():
            if on[int(kind)]:
                inj.remaining_s, inj.one_step = rem[int(kind)], one[int(kind)]
                injected[kind] = inj
        sm._injected = injected
        faults = {code: rem[code] for code in c._faults if on[code]}
        for code in range(len(on)):
            if on[code] and code not in _SM_CODES and code not in faults:
                faults[code] = rem[code]
        c._faults = faults
        self._dirty = False
        return self.scalar

    def _control(self, op: Any, *, parameters: bool = False) -> Any:
        """Run ``op(scalar)`` on the synced scalar corner, then reload the lane from it."""
        self._can_correct = False  # as Corner._drop_snapshot: the step before stays as it was
        c = self.sync()
        try:
            return op(c)
        finally:
            bc = self._bc
            if parameters:
                bc._params()
            else:
                bc._settings()
            bc._load_state()
            self.last = c.last
            self._time_s = float(c.time_s)
            self._reloaded()

    # -- control plane (on the scalar corner) ---------------------------------------------------------
    def command(self, name: str) -> tuple[bool, Any, str]:
        """``"enable"`` (S1→S2), ``"idle"`` (S2→S1), ``"reset"`` (S3→S1 without faults): (accepted, state, message)."""
        result: tuple[bool, Any, str] = self._control(lambda c: c.command(name))
        return result

    def inject_fault(self, code: str | int, duration_s: float, value: float | None = None) -> None:
        """Raise fault ``code`` (name or number of Fault.msg) for ``duration_s`` [s] (inf = until reset)."""
        self._control(lambda c: c.inject_fault(code, duration_s, value))

    def set_damping(self, mode: str, **values: float) -> None:
        """Set the damping law (``DampingCommand(mode=..., **values)``); ``ValueError`` with the reason."""
        self._control(lambda c: c.set_damping(mode, **values))

    def set_power_stage(self, power_stage: str, load_resistance_ohm: float | None = None) -> None:
        """Select the drive's power stage (:meth:`Corner.set_power_stage`); ``ValueError`` with the reason."""
        self._control(lambda c: c.set_power_stage(power_stage, load_resistance_ohm))

    def reset(self) -> None:
        """Initial state (:meth:`Corner.reset`)."""
        self._control(lambda c: c.reset(), parameters=True)

    def reset_energies(self) -> None:
        """Zero the cumulative energies, keep the physical state (:meth:`Corner.reset_energies`)."""
        self._control(lambda c: c.reset_energies(), parameters=True)

    # -- queries -------------------------------------------------------------------------------------
    @property
    def state(self) -> ControlState:
        """Current :class:`ControlState` (S1 READY, S2 EXECUTING, S3 FAULT)."""
        return ControlState(int(self._bc.ia[0, K.J_SM]))

    @property
    def bridge_on(self) -> bool:
        """True in S2 (FOC active)."""
        return bool(self._bc.ia[0, K.J_SM] == 2)

    @property
    def state_machine(self) -> Any:
        """The scalar corner's state machine, synced to this corner (read it: fault values, thresholds)."""
        return self.sync().state_machine

    @property
    def k(self) -> int:
        """Steps taken since the start or the last reset."""
        return int(self._bc.ia[0, K.J_K])

    @property
    def time_s(self) -> float:
        """Simulated time since the start or the last reset [s]."""
        return self._time_s

    @property
    def damping_mode(self) -> str:
        """The ``damping_mode`` the outputs carry (the law, or the passive power stage)."""
        return str(self._mode)
