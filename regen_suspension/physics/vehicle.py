"""Quarter car (thesis Eq. 2.29–2.32, Table 2.2) and full car, stepped exactly and array-first.

Models
------
:class:`QuarterCar`
    Sprung mass ``m_s`` on spring ``k_s`` and damper, unsprung mass ``m_u`` on a
    tyre ``k_u``. Positions ``q = [z_s, z_u]``; one corner.
:class:`FullCar`
    Rigid body (heave ``z`` at the CG, pitch ``θ`` positive nose-up, roll ``φ``
    positive left side up) on four corners FL, FR, RL, RR, each with its own
    spring, damper, unsprung mass and tyre. Positions
    ``q = [z, θ, φ, z_u,FL, z_u,FR, z_u,RL, z_u,RR]``. Body height above corner i:
    ``z + x_i·θ + y_i·φ`` with ``x_i = +a`` (front) / ``-b`` (rear) from the CG and
    ``y_i = +track/2`` (left) / ``-track/2`` (right); small angles.

Both are :class:`LinearVehicle`: state ``x = [q, q̇]`` of length ``n_states``, shaped
``(..., n_states)`` so that thousands of variants step together; coordinates are
deviations from static equilibrium on a flat road (gravity cancels against the
static preloads while the tyres touch the road).

Tyres carry compression only: the tyre of corner i pushes with
``k_u·max(δ0 + r − z_u, 0)`` where ``δ0`` is its static compression. A tyre is in
contact over a step if it is compressed at the start of the step; out of contact
it exerts no force at all (its dynamic force is ``−k_u·δ0``, i.e. the static
support is lost), so the tyre force is never tensile.

Damper protocol
---------------
A damper is any object with ::

    step(stroke_m, stroke_velocity_mps, dt_s) -> (force_N, dforce_dv_Nspm)

taking and returning arrays shaped like the corner axis ``(..., n_corners)``
(``n_corners = 1`` for the quarter car, 4 for the full car, order FL, FR, RL, RR).
Stroke and stroke velocity are positive in EXTENSION (body moving away from the
hub); force is positive when it RESISTS extension (a linear damper gives
``F = c·v``), ``dforce_dv`` is the local slope ``∂F/∂v`` [N·s/m]. See
:class:`Damper` and :class:`LinearDamper`.

A damper whose ``accepts_stroke_acceleration`` attribute is true (e.g.
:class:`regen_suspension.plant.corner.DamperAdapter`) is called by :func:`simulate`
as ``step(stroke_m, stroke_velocity_mps, dt_s, stroke_acceleration_mps2=a)`` with
``a = body_accel_mps2 − hub_accel_mps2`` of the excitation (stroke = z_body − z_hub,
so + in extension); it can then integrate the step with the velocity varying
linearly and reply with its step linearisation evaluated at ``v_k`` (second-order
coupling, see :mod:`regen_suspension.plant.corner`).

Lockstep coupling API (used by the road_vehicle node and by :func:`simulate`)
-----------------------------------------------------------------------------
Each step k::

    exc = vehicle.corner_kinematics(state, road_k)          # (a) excitation at step k
    #   exc.stroke_m, exc.stroke_velocity_mps, exc.hub_accel_mps2,
    #   exc.body_accel_mps2, exc.road_m, exc.tyre_force_N   (all (..., n_corners))
    force, slope = damper.step(exc.stroke_m, exc.stroke_velocity_mps, dt)  # (b) or over topics
    state = vehicle.advance(state, road_k, road_k1, force, slope, dt)      # (c)

``road_k``/``road_k1`` are the road heights under each wheel at steps k and k+1
``(..., n_corners)`` (e.g. :meth:`regen_suspension.physics.road.VehicleRoad.heights_at_step`).
Start from ``state = vehicle.initial_state(road_0)`` (static equilibrium on the road).
:func:`simulate` is exactly this loop, so a distributed run and a batch run do the
same arithmetic; :class:`VehicleStepper` wraps the same calls with the state held
in the object (``excitation()``, ``step(force, slope, road_next)``). The default
step is ``load_vehicle_config().dt_s`` (500 Hz).

Numerics of :meth:`LinearVehicle.advance`. The spring–mass–tyre system plus a
*reference damping* ``c_ref`` (per corner, ``reference_damping``) is linear and
discretised exactly with the matrix exponential (road first-order hold, i.e.
piecewise linear between steps), recomputed only when parameters or ``dt``
change, for each tyre contact pattern. The damper force applied during the step
is ``F(t) = c_ref·v(t) + R``, with the constant residual ``R`` chosen implicitly
from the damper's reply: ``R = F_k − c_ref·v_k + (s − c_ref)·(v̄ − v_k)`` where ``v̄`` is
the mean stroke velocity over the step (linear in ``R`` through the discrete map's
sensitivity to the force input), a ``n_corners × n_corners`` linear solve. Hence
the implicit coupling ``F ≈ F_k + s·(v − v_k)`` is stable for stiff damping, and a
linear damper with ``c = c_ref`` is integrated exactly (``R = 0``).
:meth:`LinearVehicle.with_reference_damping` gives a vehicle with another ``c_ref``;
:func:`simulate` uses the damper's ``reference_slope_Nspm`` when it has one.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from regen_suspension.config import find_config, load_yaml, require_number
from regen_suspension.physics._blas import single_threaded_blas

__all__ = [
    "CHANNELS",
    "CORNER_NAMES",
    "CornerExcitation",
    "CornerParams",
    "Damper",
    "FullCar",
    "LinearDamper",
    "LinearVehicle",
    "MapDamper",
    "QuarterCar",
    "SimulationResult",
    "VehicleConfig",
    "VehicleState",
    "VehicleStepper",
    "load_full_car",
    "load_quarter_car",
    "load_vehicle_config",
    "simulate",
]

FloatArray = NDArray[np.float64]
CORNER_NAMES: tuple[str, ...] = ("fl", "fr", "rl", "rr")


# --------------------------------------------------------------------------- dampers
@runtime_checkable
class Damper(Protocol):
    """The damper protocol (see the module docstring for signs and shapes)."""

    def step(self, stroke_m: FloatArray, stroke_velocity_mps: FloatArray, dt_s: float) -> tuple[Any, Any]:
        """Return ``(force_N, dforce_dv_Nspm)`` for this step, arrays ``(..., n_corners)``."""
        ...


class LinearDamper:
    """Linear viscous damper ``F = c·v`` (positive force resists extension).

    Parameters
    ----------
    c_Nspm
        Damping coefficient [N·s/m] (> 0), scalar or array broadcastable to
        ``(..., n_corners)`` (one coefficient per variant and corner).
    """

    def __init__(self, c_Nspm: ArrayLike) -> None:
        c = np.asarray(c_Nspm, dtype=float)
        if not np.all(np.isfinite(c)) or np.any(c <= 0):
            raise ValueError(f"c_Nspm: damping must be finite and > 0, got {c!r}")
        self.c = c

    @property
    def reference_slope_Nspm(self) -> FloatArray | None:
        """The coefficient if it is one value per corner (used as the vehicle's exact reference)."""
        return self.c if self.c.ndim <= 1 else None

    def step(self, stroke_m: FloatArray, stroke_velocity_mps: FloatArray, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """``F = c·v`` and ``dF/dv = c``."""
        # F_damp = c_s·(ẋ_s − ẋ_u)  (Eq. 2.29)
        return self.c * stroke_velocity_mps, self.c


class MapDamper:
    """Damper given by a force–velocity map (piecewise linear, extrapolated linearly).

    Parameters
    ----------
    velocity_mps, force_N
        Increasing stroke velocities [m/s] and the forces there [N] (positive resists extension).
    """

    def __init__(self, velocity_mps: ArrayLike, force_N: ArrayLike) -> None:
        v = np.asarray(velocity_mps, dtype=float)
        f = np.asarray(force_N, dtype=float)
        if v.ndim != 1 or v.shape != f.shape or v.shape[0] < 2 or np.any(np.diff(v) <= 0):
            raise ValueError("velocity_mps: must be increasing, same length as force_N, at least 2 points")
        self.v = v
        self.f = f
        self.slopes = np.diff(f) / np.diff(v)

    def step(self, stroke_m: FloatArray, stroke_velocity_mps: FloatArray, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """Interpolated force and the slope of the segment containing ``v``."""
        v = np.asarray(stroke_velocity_mps, dtype=float)
        i = np.clip(np.searchsorted(self.v, v) - 1, 0, self.slopes.shape[0] - 1)
        s = self.slopes[i]
        return self.f[i] + s * (v - self.v[i]), s


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class CornerParams:
    """Quarter-car parameters of one corner (thesis Table 2.2)."""

    m_s_kg: float
    m_u_kg: float
    k_s_Npm: float
    k_u_Npm: float

    def __post_init__(self) -> None:
        for name in ("m_s_kg", "m_u_kg", "k_s_Npm", "k_u_Npm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {value}")


@dataclass(frozen=True)
class VehicleConfig:
    """Contents of ``config/vehicle.yaml``."""

    dt_s: float
    gravity_mps2: float
    front: CornerParams
    rear: CornerParams
    wheelbase_m: float
    track_m: float
    pitch_inertia_kgm2: float
    roll_inertia_kgm2: float
    reference_damping_Nspm: float
    source: str = ""


@functools.lru_cache(maxsize=8)
def load_vehicle_config(name: str = "vehicle") -> VehicleConfig:
    """Load ``config/vehicle.yaml`` (or another file); errors name key and file."""
    path = find_config(name)
    src = str(path)
    data = load_yaml(path)

    def pos(key: str) -> float:
        return require_number(data, key, src, min_value=0.0, min_inclusive=False)

    def corner(axle: str) -> CornerParams:
        p = f"quarter_car.{axle}."
        return CornerParams(pos(p + "m_s_kg"), pos(p + "m_u_kg"), pos(p + "k_s_Npm"), pos(p + "k_u_Npm"))

    return VehicleConfig(
        dt_s=pos("dt_s"),
        gravity_mps2=pos("gravity_mps2"),
        front=corner("front"),
        rear=corner("rear"),
        wheelbase_m=pos("full_car.wheelbase_m"),
        track_m=pos("full_car.track_m"),
        pitch_inertia_kgm2=pos("full_car.pitch_inertia_kgm2"),
        roll_inertia_kgm2=pos("full_car.roll_inertia_kgm2"),
        reference_damping_Nspm=pos("reference_damping_Nspm"),
        source=src,
    )


# --------------------------------------------------------------------------- state
@dataclass(frozen=True)
class VehicleState:
    """Vehicle state at one step.

    Attributes
    ----------
    x
        ``[q, q̇]`` deviations from static equilibrium, shape ``(..., n_states)`` [m, rad, m/s, rad/s].
    force_N
        Damper force acting at this instant (the end of the last step's applied
        force), shape ``(..., n_corners)`` [N]; used for the accelerations.
    """

    x: FloatArray
    force_N: FloatArray


@dataclass
class CornerExcitation:
    """Per-corner excitation at one step, all arrays ``(..., n_corners)`` (order FL, FR, RL, RR).

    ``stroke_m``, ``stroke_velocity_mps`` (positive in extension), ``road_m`` (road
    height under the wheel), ``z_body_m``/``z_hub_m``, ``v_body_mps``/``v_hub_mps``
    (body above the corner and hub, up positive) and ``tyre_force_N`` (≥ 0, total
    including the static load) are computed eagerly; ``hub_accel_mps2`` and
    ``body_accel_mps2`` (body above the corner) on first access.
    """

    stroke_m: FloatArray
    stroke_velocity_mps: FloatArray
    road_m: FloatArray
    z_body_m: FloatArray
    z_hub_m: FloatArray
    v_body_mps: FloatArray
    v_hub_mps: FloatArray
    tyre_force_N: FloatArray
    _accel: Callable[[], tuple[FloatArray, FloatArray]] = field(repr=False)
    _cache: tuple[FloatArray, FloatArray] | None = field(default=None, repr=False)

    def _acc(self) -> tuple[FloatArray, FloatArray]:
        if self._cache is None:
            self._cache = self._accel()
        return self._cache

    @property
    def hub_accel_mps2(self) -> FloatArray:
        """Hub acceleration [m/s²], up positive."""
        return self._acc()[0]

    @property
    def body_accel_mps2(self) -> FloatArray:
        """Body acceleration above the corner [m/s²], up positive."""
        return self._acc()[1]


@dataclass(frozen=True)
class _Discrete:
    """Exact discrete map for one ``dt``: per contact pattern (code = Σ contact_i·2^i)."""

    dt: float
    Phi_T: dict[int, FloatArray]  # (n, n): Φᵀ
    Gr0_T: dict[int, FloatArray]  # (m, n): road at k (first-order hold)
    Gr1_T: dict[int, FloatArray]  # (m, n): road at k+1
    gamma_R: dict[int, FloatArray]  # (m, n): x += R @ gamma_R
    gamma_air: dict[int, FloatArray]  # (n,)
    N: dict[int, FloatArray]  # (m, m): v̄ = v̄_free + R @ N
    N_diag: dict[int, FloatArray]  # (m,): diagonal of N
    N_diagonal: dict[int, bool]  # N has no off-diagonal terms


# --------------------------------------------------------------------------- vehicle
class LinearVehicle:
    """Spring–mass–tyre system with one damper per corner (base of :class:`QuarterCar`, :class:`FullCar`).

    Parameters
    ----------
    mass
        Diagonal of the mass matrix, shape ``(n_dof,)`` [kg, kg·m²].
    body_map
        ``(n_corners, n_dof)``: body height above each corner as a function of ``q``.
    hub_map
        ``(n_corners, n_dof)``: hub height of each corner.
    k_s, k_u
        Spring and tyre stiffness per corner [N/m], shape ``(n_corners,)``.
    static_load_N
        Static tyre load per corner [N] (sets the static tyre compression ``δ0``).
    reference_damping
        ``c_ref`` per corner [N·s/m] (scalar or ``(n_corners,)``), see the module docstring.
    corner_names
        Names of the corners (``("fl", "fr", "rl", "rr")`` for the full car).
    """

    def __init__(
        self,
        mass: ArrayLike,
        body_map: ArrayLike,
        hub_map: ArrayLike,
        k_s: ArrayLike,
        k_u: ArrayLike,
        static_load_N: ArrayLike,
        reference_damping: ArrayLike = 1500.0,
        corner_names: Sequence[str] = ("c0",),
        gravity_mps2: float = 9.81,
    ) -> None:
        self.mass = np.asarray(mass, dtype=float)
        self.body_map = np.atleast_2d(np.asarray(body_map, dtype=float))
        self.hub_map = np.atleast_2d(np.asarray(hub_map, dtype=float))
        self.n_dof = self.mass.shape[0]
        self.n_corners = self.body_map.shape[0]
        self.n_states = 2 * self.n_dof
        m = self.n_corners
        self.k_s = np.broadcast_to(np.asarray(k_s, dtype=float), (m,)).copy()
        self.k_u = np.broadcast_to(np.asarray(k_u, dtype=float), (m,)).copy()
        self.static_load_N = np.broadcast_to(np.asarray(static_load_N, dtype=float), (m,)).copy()
        c_ref = np.broadcast_to(np.asarray(reference_damping, dtype=float), (m,)).copy()
        if np.any(~np.isfinite(c_ref)) or np.any(c_ref < 0):
            raise ValueError(f"reference_damping: must be finite and >= 0, got {c_ref!r}")
        for name, arr in (
            ("mass", self.mass),
            ("k_s", self.k_s),
            ("k_u", self.k_u),
            ("static_load_N", self.static_load_N),
        ):
            if np.any(~np.isfinite(arr)) or np.any(arr <= 0):
                raise ValueError(f"{name}: must be finite and > 0, got {arr}")
        self.reference_damping = c_ref
        self.corner_names = tuple(corner_names)
        self.gravity_mps2 = float(gravity_mps2)
        # static tyre compression δ0 = F_static / k_u
        self.delta0 = self.static_load_N / self.k_u
        self.stroke_map = self.body_map - self.hub_map  # G: stroke = G q (positive in extension)
        n = self.n_dof
        # output rows for the eager kinematics: [stroke, z_body, z_hub] from q, same from q̇
        self._C_pos = np.concatenate([self.stroke_map, self.body_map, self.hub_map], axis=0).T.copy()  # (n, 3m)
        self._Minv = 1.0 / self.mass
        G, H = self.stroke_map, self.hub_map
        # K_s = Gᵀ diag(k_s) G, K_t = Hᵀ diag(k_u) H
        self.K_spring = G.T @ (self.k_s[:, None] * G)
        self._acc_q = -(self._Minv[:, None] * self.K_spring).T.copy()  # q @ → q̈ from springs
        self._acc_F = -(self._Minv[:, None] * G.T).T.copy()  # F @ → q̈ (force resists extension)
        self._acc_T = (self._Minv[:, None] * H.T).T.copy()  # tyre_dyn @ → q̈
        # x @ _S3 = [stroke, stroke velocity, z_u]
        self._S3 = np.zeros((2 * n, 3 * m))
        self._S3[:n, :m] = G.T
        self._S3[n:, m : 2 * m] = G.T
        self._S3[:n, 2 * m :] = H.T
        self._n = n
        self._discrete: dict[float, _Discrete] = {}
        self._full_code = (1 << m) - 1

    # ---------------------------------------------------------------- linear model
    def continuous(
        self, contact: Sequence[bool] | None = None, damping: ArrayLike | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Continuous-time model ``ẋ = A·x + B_r·r + B_F·F + b_air`` for a contact pattern.

        Parameters
        ----------
        contact
            Per-corner tyre contact (default all in contact).
        damping
            Damping folded into ``A`` per corner [N·s/m] (default ``reference_damping``);
            ``F`` is then the force *in addition* to ``damping·v``.

        Returns
        -------
        A, B_r, B_F, b_air
            Shapes ``(n, n)``, ``(n, m)``, ``(n, m)``, ``(n,)``.
        """
        m, nd = self.n_corners, self.n_dof
        c = np.ones(m) if contact is None else np.asarray(contact, dtype=float)
        cd = self.reference_damping if damping is None else np.broadcast_to(np.asarray(damping, float), (m,))
        G, H = self.stroke_map, self.hub_map
        ku_c = self.k_u * c
        K = self.K_spring + H.T @ (ku_c[:, None] * H)
        C = G.T @ (cd[:, None] * G)
        Minv = self._Minv[:, None]
        A = np.zeros((2 * nd, 2 * nd))
        A[:nd, nd:] = np.eye(nd)
        # M q̈ = −K q − C q̇ − Gᵀ F + Hᵀ k_u (r − z_u) (in contact)   (Eq. 2.29–2.30 generalised)
        A[nd:, :nd] = -Minv * K
        A[nd:, nd:] = -Minv * C
        B_r = np.zeros((2 * nd, m))
        B_r[nd:] = Minv * (H.T * ku_c[None, :])
        B_F = np.zeros((2 * nd, m))
        B_F[nd:] = -Minv * G.T
        b_air = np.zeros(2 * nd)
        # out of contact the static tyre support −k_u·δ0 is lost
        b_air[nd:] = (Minv * H.T) @ (-self.k_u * self.delta0 * (1.0 - c))
        return A, B_r, B_F, b_air

    def discrete(self, dt_s: float) -> _Discrete:
        """Exact discrete maps for step ``dt_s`` (cached; computed for every contact pattern)."""
        key = float(dt_s)
        d = self._discrete.get(key)
        if d is not None:
            return d
        if not (key > 0 and math.isfinite(key)):
            raise ValueError(f"dt_s: must be finite and > 0, got {dt_s}")
        from scipy.linalg import expm

        n, m = self.n_states, self.n_corners
        P, R0, R1, gR, gA, N = {}, {}, {}, {}, {}, {}
        for code in range(1 << m):
            contact = [(code >> i) & 1 == 1 for i in range(m)]
            A, B_r, B_F, b_air = self.continuous(contact)
            B = np.concatenate([B_r, B_F, b_air[:, None]], axis=1)
            p = B.shape[1]
            big = np.zeros((n + 2 * p, n + 2 * p))
            big[:n, :n] = A
            big[:n, n : n + p] = B
            big[n : n + p, n + p :] = np.eye(p)
            # exp([[A, B, 0], [0, 0, I], [0, 0, 0]]·T) = [[Φ, Γ1, Γ2], ...]: u(t) = u_k + (t/T)·Δu
            E = expm(big * key)
            Phi = E[:n, :n]
            G1 = E[:n, n : n + p]
            G2 = E[:n, n + p :] / key
            Gr0 = G1[:, :m] - G2[:, :m]  # first-order hold on the road
            Gr1 = G2[:, :m]
            P[code], R0[code], R1[code] = Phi.T.copy(), Gr0.T.copy(), Gr1.T.copy()
            gR[code] = G1[:, m : 2 * m].T.copy()  # zero-order hold on the force residual
            gA[code] = G1[:, 2 * m].copy()
            # v̄ = (stroke_{k+1} − stroke_k)/dt, stroke = G q
            N[code] = (gR[code][:, : self.n_dof] @ self.stroke_map.T) / key
        Nd = {c: np.diag(v).copy() for c, v in N.items()}
        Nb = {c: bool(np.all(v == np.diag(np.diag(v)))) for c, v in N.items()}
        d = _Discrete(key, P, R0, R1, gR, gA, N, Nd, Nb)
        self._discrete[key] = d
        return d

    def with_reference_damping(self, c_ref: ArrayLike) -> LinearVehicle:
        """Copy of this vehicle with another reference damping ``c_ref`` [N·s/m] per corner."""
        import copy

        c = np.broadcast_to(np.asarray(c_ref, dtype=float), (self.n_corners,)).copy()
        if np.array_equal(c, self.reference_damping):
            return self
        new = copy.copy(self)
        if np.any(~np.isfinite(c)) or np.any(c < 0):
            raise ValueError(f"reference_damping: must be finite and >= 0, got {c!r}")
        new.reference_damping = c
        new._discrete = {}
        return new

    # ---------------------------------------------------------------- states
    def initial_state(self, road_m: ArrayLike | None = None, batch_shape: tuple[int, ...] = ()) -> VehicleState:
        """Static equilibrium on road heights ``road_m`` ``(..., n_corners)`` (default flat, 0).

        Solves ``K·q = Hᵀ·k_u·r`` (springs and tyres in static balance), velocities 0.
        """
        m, _nd = self.n_corners, self.n_dof
        r = np.zeros((*batch_shape, m)) if road_m is None else np.asarray(road_m, dtype=float)
        r = np.broadcast_to(r, (*np.broadcast_shapes(r.shape[:-1], batch_shape), m))
        H = self.hub_map
        K = self.K_spring + H.T @ (self.k_u[:, None] * H)
        # K q = Hᵀ·diag(k_u)·r, in row form q = (k_u·r) H K⁻ᵀ
        q = (r * self.k_u) @ H @ np.linalg.inv(K).T
        x = np.concatenate([q, np.zeros_like(q)], axis=-1)
        return VehicleState(x, np.zeros((*x.shape[:-1], m)))

    def tyre_force(self, x: FloatArray, road_m: FloatArray) -> FloatArray:
        """Total tyre force per corner, ``k_u·max(δ0 + r − z_u, 0)`` [N], never tensile."""
        z_u = x[..., : self.n_dof] @ self.hub_map.T
        return np.asarray(self.k_u * np.maximum(self.delta0 + road_m - z_u, 0.0), dtype=float)

    def corner_kinematics(self, state: VehicleState, road_m: ArrayLike) -> CornerExcitation:
        """Per-corner excitation at the current step (lockstep call (a)).

        Parameters
        ----------
        state
            Current state.
        road_m
            Road height under each wheel now, ``(..., n_corners)`` [m].

        Returns
        -------
        CornerExcitation
            Stroke, stroke velocity, road, body/hub positions and velocities, tyre
            force; hub and body accelerations (computed with ``state.force_N``) on access.
        """
        x = state.x
        r = np.asarray(road_m, dtype=float)
        nd, m = self.n_dof, self.n_corners
        yp = x[..., :nd] @ self._C_pos
        yv = x[..., nd:] @ self._C_pos
        z_hub = yp[..., 2 * m :]
        defl = self.delta0 + r - z_hub
        tyre = self.k_u * np.maximum(defl, 0.0)
        force = state.force_N
        q = x[..., :nd]
        hub_map, body_map = self.hub_map, self.body_map

        def accel() -> tuple[FloatArray, FloatArray]:
            tyre_dyn = tyre - self.k_u * self.delta0
            qdd = q @ self._acc_q + force @ self._acc_F + tyre_dyn @ self._acc_T
            return qdd @ hub_map.T, qdd @ body_map.T

        return CornerExcitation(
            stroke_m=yp[..., :m],
            stroke_velocity_mps=yv[..., :m],
            road_m=r if r.shape == tyre.shape else np.broadcast_to(r, tyre.shape),
            z_body_m=yp[..., m : 2 * m],
            z_hub_m=z_hub,
            v_body_mps=yv[..., m : 2 * m],
            v_hub_mps=yv[..., 2 * m :],
            tyre_force_N=tyre,
            _accel=accel,
        )

    def advance(
        self,
        state: VehicleState,
        road_k: ArrayLike,
        road_k1: ArrayLike,
        force_N: ArrayLike,
        slope_Nspm: ArrayLike,
        dt_s: float,
    ) -> VehicleState:
        """Advance one step with the dampers' force and slope (lockstep call (c)).

        Parameters
        ----------
        state
            State at step k, ``x`` shaped ``(..., n_states)``.
        road_k, road_k1
            Road heights under the wheels at steps k and k+1, ``(..., n_corners)`` [m]
            (linear in between).
        force_N
            Damper force at step k, ``(..., n_corners)`` [N] (positive resists extension).
        slope_Nspm
            ``dF/dv`` at step k [N·s/m], ``(..., n_corners)``; coupling is implicit through it.
        dt_s
            Step [s].

        Returns
        -------
        VehicleState
            State at step k+1.
        """
        D = self._discrete.get(dt_s)
        if D is None:
            D = self.discrete(dt_s)
        m = self.n_corners
        x = state.x
        r0 = np.asarray(road_k, dtype=float)
        r1 = np.asarray(road_k1, dtype=float)
        F = np.asarray(force_N, dtype=float)
        s = np.asarray(slope_Nspm, dtype=float)
        # [stroke, stroke velocity, z_u] at step k
        y = x @ self._S3
        stroke0, v0, z_u = y[..., :m], y[..., m : 2 * m], y[..., 2 * m :]
        c_ref = self.reference_damping
        # contact over the step if the tyre is compressed at its start
        compressed = (self.delta0 + r0 - z_u) > 0.0
        b = F - c_ref * v0
        d = s - c_ref
        implicit = bool((d != 0.0).any())
        full = self._full_code
        if compressed.all():
            x1, f1 = self._advance_mode(D, full, x, r0, r1, stroke0, v0, b, d, implicit)
            return VehicleState(x1, f1)
        # some tyres out of contact: broadcast, flatten and redo those variants with their pattern
        batch = np.broadcast_shapes(x.shape[:-1], r0.shape[:-1], r1.shape[:-1], b.shape[:-1], d.shape[:-1])

        def flat(a: FloatArray, width: int) -> FloatArray:
            return np.broadcast_to(a, (*batch, width)).reshape(-1, width)

        n = self.n_states
        xf, r0f, r1f = flat(x, n), flat(r0, m), flat(r1, m)
        s0f, v0f, bf, df = flat(stroke0, m), flat(v0, m), flat(b, m), flat(d, m)
        x1, f1 = self._advance_mode(D, full, xf, r0f, r1f, s0f, v0f, bf, df, implicit)
        code = (flat(compressed, m) * (1 << np.arange(m))).sum(axis=1)
        idx = np.nonzero(code != full)[0]
        sub_codes = code[idx]
        for cc in np.unique(sub_codes):
            sel = idx[sub_codes == cc]
            xs, fs = self._advance_mode(
                D, int(cc), xf[sel], r0f[sel], r1f[sel], s0f[sel], v0f[sel], bf[sel], df[sel], implicit
            )
            x1[sel] = xs
            f1[sel] = fs
        return VehicleState(x1.reshape(*batch, n), f1.reshape(*batch, m))

    def _advance_mode(
        self,
        D: _Discrete,
        code: int,
        x: FloatArray,
        r0: FloatArray,
        r1: FloatArray,
        stroke0: FloatArray,
        v0: FloatArray,
        b: FloatArray,
        d: FloatArray,
        implicit: bool,
    ) -> tuple[FloatArray, FloatArray]:
        m = self.n_corners
        # x_free = Φ x_k + Γ_r0 r_k + Γ_r1 r_{k+1} (+ Γ_air out of contact)
        x_free = x @ D.Phi_T[code] + r0 @ D.Gr0_T[code] + r1 @ D.Gr1_T[code]
        if code != self._full_code:
            x_free = x_free + D.gamma_air[code]
        if implicit:
            # R = b + d·(v̄ − v_k), v̄ = v̄_free + R @ N  →  R @ (I − N·diag(d)) = b + d·(v̄_free − v_k)
            vbar_free = (x_free @ self._S3[:, :m] - stroke0) / D.dt
            rhs = b + d * (vbar_free - v0)
            N = D.N[code]
            if D.N_diagonal[code]:
                # decoupled corners (quarter car, independent corners): scalar solves
                R = rhs / (1.0 - d * D.N_diag[code])
            else:
                rhs, d = np.broadcast_arrays(rhs, d)
                Mmat = np.eye(m) - N * d[..., None, :]
                R = np.asarray(np.linalg.solve(np.swapaxes(Mmat, -1, -2), rhs[..., None])[..., 0], dtype=float)
        else:
            R = b
        x1 = x_free + R @ D.gamma_R[code]
        # force acting at the end of the step: c_ref·v_{k+1} + R
        f1 = self.reference_damping * (x1 @ self._S3[:, m : 2 * m]) + R
        return x1, f1

    def stored_energy(self, x: FloatArray, road_m: ArrayLike) -> FloatArray:
        """Kinetic + spring + tyre energy about equilibrium [J], shape ``x.shape[:-1]``.

        ``½·q̇ᵀMq̇ + ½·Σk_s·stroke² + ½·Σk_u·(r − z_u)²`` (tyres in contact).
        """
        nd = self.n_dof
        q, qd = x[..., :nd], x[..., nd:]
        stroke = q @ self.stroke_map.T
        z_u = q @ self.hub_map.T
        r = np.asarray(road_m, dtype=float)
        return np.asarray(
            0.5 * (qd**2 * self.mass).sum(-1)
            + 0.5 * (self.k_s * stroke**2).sum(-1)
            + 0.5 * (self.k_u * (r - z_u) ** 2).sum(-1),
            dtype=float,
        )


class QuarterCar(LinearVehicle):
    """Quarter car of Eq. 2.29–2.32: ``q = [z_s, z_u]``, one corner.

    Parameters
    ----------
    params
        Masses and stiffnesses (Table 2.2 front or rear).
    reference_damping
        ``c_ref`` [N·s/m] folded into the exact discrete map.
    """

    def __init__(
        self, params: CornerParams, reference_damping: float = 1500.0, gravity_mps2: float = 9.81, name: str = "front"
    ) -> None:
        self.params = params
        self.name = name
        super().__init__(
            mass=[params.m_s_kg, params.m_u_kg],
            body_map=[[1.0, 0.0]],
            hub_map=[[0.0, 1.0]],
            k_s=params.k_s_Npm,
            k_u=params.k_u_Npm,
            static_load_N=(params.m_s_kg + params.m_u_kg) * gravity_mps2,
            reference_damping=reference_damping,
            corner_names=(name,),
            gravity_mps2=gravity_mps2,
        )

    def transfer_functions(self, f_hz: ArrayLike, c_Nspm: float) -> dict[str, NDArray[np.complex128]]:
        """Analytic responses to road height for a linear damper ``c`` (Eq. 2.29–2.30 in Laplace).

        Returns ``z_s/z_r``, ``z_u/z_r``, ``stroke/z_r`` (= (z_s − z_u)/z_r) and
        ``a_s/z_r`` at frequencies ``f_hz``.
        """
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        p = self.params
        ms, mu, ks, ku, c = p.m_s_kg, p.m_u_kg, p.k_s_Npm, p.k_u_Npm, c_Nspm
        # (m_s s² + c s + k_s) Z_s = (c s + k_s) Z_u ; (m_u s² + c s + k_s + k_u) Z_u − (c s + k_s) Z_s = k_u Z_r
        den = (ms * s**2 + c * s + ks) * (mu * s**2 + c * s + ks + ku) - (c * s + ks) ** 2
        zs = ku * (c * s + ks) / den
        zu = ku * (ms * s**2 + c * s + ks) / den
        return {"z_s": zs, "z_u": zu, "stroke": zs - zu, "a_s": s**2 * zs}


class FullCar(LinearVehicle):
    """Full car: body heave, pitch, roll and four unsprung masses (order FL, FR, RL, RR).

    Parameters
    ----------
    front, rear
        Corner parameters; ``m_s`` of the corners sum to the body mass and set the
        CG position ``a = wheelbase·2·m_s,rear / m_body`` behind the front axle.
    wheelbase_m, track_m
        Geometry [m] (assumed values in ``config/vehicle.yaml``).
    pitch_inertia_kgm2, roll_inertia_kgm2
        Body inertias about the CG [kg·m²] (assumed).
    reference_damping
        ``c_ref`` per corner [N·s/m] (scalar or 4 values).
    """

    def __init__(
        self,
        front: CornerParams,
        rear: CornerParams,
        wheelbase_m: float = 2.57,
        track_m: float = 1.55,
        pitch_inertia_kgm2: float = 1900.0,
        roll_inertia_kgm2: float = 420.0,
        reference_damping: ArrayLike = 1500.0,
        gravity_mps2: float = 9.81,
    ) -> None:
        for name, value in (
            ("wheelbase_m", wheelbase_m),
            ("track_m", track_m),
            ("pitch_inertia_kgm2", pitch_inertia_kgm2),
            ("roll_inertia_kgm2", roll_inertia_kgm2),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {value}")
        self.front, self.rear = front, rear
        self.wheelbase_m, self.track_m = float(wheelbase_m), float(track_m)
        m_body = 2.0 * (front.m_s_kg + rear.m_s_kg)
        # static load split: a·m_s,front = b·m_s,rear, a + b = wheelbase
        self.a_m = wheelbase_m * 2.0 * rear.m_s_kg / m_body
        self.b_m = wheelbase_m - self.a_m
        self.body_mass_kg = m_body
        xs = np.array([self.a_m, self.a_m, -self.b_m, -self.b_m])
        ys = np.array([1.0, -1.0, 1.0, -1.0]) * track_m / 2.0
        self.corner_x_m, self.corner_y_m = xs, ys
        body_map = np.zeros((4, 7))
        body_map[:, 0], body_map[:, 1], body_map[:, 2] = 1.0, xs, ys
        hub_map = np.zeros((4, 7))
        hub_map[np.arange(4), 3 + np.arange(4)] = 1.0
        ms = np.array([front.m_s_kg, front.m_s_kg, rear.m_s_kg, rear.m_s_kg])
        mu = np.array([front.m_u_kg, front.m_u_kg, rear.m_u_kg, rear.m_u_kg])
        self.corner_sprung_mass_kg = ms
        self.corner_unsprung_mass_kg = mu
        super().__init__(
            mass=[m_body, pitch_inertia_kgm2, roll_inertia_kgm2, *mu],
            body_map=body_map,
            hub_map=hub_map,
            k_s=[front.k_s_Npm, front.k_s_Npm, rear.k_s_Npm, rear.k_s_Npm],
            k_u=[front.k_u_Npm, front.k_u_Npm, rear.k_u_Npm, rear.k_u_Npm],
            static_load_N=(ms + mu) * gravity_mps2,
            reference_damping=reference_damping,
            corner_names=CORNER_NAMES,
            gravity_mps2=gravity_mps2,
        )


def load_quarter_car(
    corner: str = "front", config: str = "vehicle", reference_damping: float | None = None
) -> QuarterCar:
    """Quarter car of Table 2.2 from ``config/vehicle.yaml`` (``corner``: ``"front"`` or ``"rear"``)."""
    if corner not in ("front", "rear"):
        raise ValueError(f"corner: must be front or rear, got {corner!r}")
    cfg = load_vehicle_config(config)
    params = cfg.front if corner == "front" else cfg.rear
    c_ref = cfg.reference_damping_Nspm if reference_damping is None else reference_damping
    return QuarterCar(params, c_ref, cfg.gravity_mps2, name=corner)


def load_full_car(config: str = "vehicle", reference_damping: ArrayLike | None = None) -> FullCar:
    """Full car (Jeep Renegade values, assumed geometry and inertias) from ``config/vehicle.yaml``."""
    cfg = load_vehicle_config(config)
    c_ref = cfg.reference_damping_Nspm if reference_damping is None else reference_damping
    return FullCar(
        cfg.front,
        cfg.rear,
        cfg.wheelbase_m,
        cfg.track_m,
        cfg.pitch_inertia_kgm2,
        cfg.roll_inertia_kgm2,
        c_ref,
        cfg.gravity_mps2,
    )


# --------------------------------------------------------------------------- stepping
class VehicleStepper:
    """Stateful wrapper around the lockstep API for one (batched) vehicle.

    ``excitation()`` gives the current :class:`CornerExcitation`; ``step(force, slope,
    road_next)`` advances by ``dt_s`` and keeps the state.
    """

    def __init__(
        self, vehicle: LinearVehicle, road0_m: ArrayLike, dt_s: float, batch_shape: tuple[int, ...] = ()
    ) -> None:
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self.road_m = np.asarray(road0_m, dtype=float)
        self.state = vehicle.initial_state(self.road_m, batch_shape)
        self.k = 0
        vehicle.discrete(self.dt_s)

    def excitation(self) -> CornerExcitation:
        """Excitation at the current step."""
        return self.vehicle.corner_kinematics(self.state, self.road_m)

    def step(self, force_N: ArrayLike, slope_Nspm: ArrayLike, road_next_m: ArrayLike) -> VehicleState:
        """Advance one step with the corners' replies; returns the new state."""
        road_next = np.asarray(road_next_m, dtype=float)
        self.state = self.vehicle.advance(self.state, self.road_m, road_next, force_N, slope_Nspm, self.dt_s)
        self.road_m = road_next
        self.k += 1
        return self.state


CHANNELS: tuple[str, ...] = (
    "z_road_m",
    "z_body_m",
    "z_hub_m",
    "v_body_mps",
    "v_hub_mps",
    "a_body_mps2",
    "a_hub_mps2",
    "stroke_m",
    "stroke_velocity_mps",
    "damper_force_N",
    "damper_slope_Nspm",
    "damper_power_W",
    "tyre_force_N",
)


@dataclass
class SimulationResult:
    """Time series of a :func:`simulate` run.

    Attributes
    ----------
    t_s
        Sample times ``k·dt`` for ``k = 0..n_steps−1`` [s], shape ``(n_steps,)``.
    channels
        Recorded channels (names in :data:`CHANNELS`), each ``(n_steps, *batch, n_corners)``,
        sampled at the start of each step (damper force and power are the damper's reply there).
    final_state
        State after the last step.
    dt_s
        Step [s].
    """

    t_s: FloatArray
    channels: dict[str, FloatArray]
    final_state: VehicleState
    dt_s: float

    def __getitem__(self, name: str) -> FloatArray:
        return self.channels[name]


def simulate(
    vehicle: LinearVehicle,
    damper: Damper,
    road_m: ArrayLike,
    dt_s: float,
    *,
    record: Iterable[str] | None = None,
    initial_state: VehicleState | None = None,
    use_damper_reference: bool = True,
    progress: Callable[[int, int], None] | None = None,
    progress_every: int = 5000,
) -> SimulationResult:
    """Run ``vehicle`` with ``damper`` over a road, built on the lockstep calls.

    Parameters
    ----------
    vehicle
        Quarter or full car.
    damper
        Object following the damper protocol.
    road_m
        Road heights under the wheels at steps ``0..n_steps``, shape
        ``(n_steps + 1, *batch, n_corners)`` (or ``(n_steps + 1, n_corners)``) [m].
    dt_s
        Vehicle step [s].
    record
        Channels to keep (default all of :data:`CHANNELS`).
    initial_state
        Start state (default: static equilibrium on ``road_m[0]``).
    use_damper_reference
        If the damper has ``reference_slope_Nspm`` (e.g. a :class:`LinearDamper` with one
        coefficient per corner), use it as the vehicle's reference damping (exact stepping).
    progress
        Called as ``progress(k, n_steps)`` every ``progress_every`` steps.

    Returns
    -------
    SimulationResult
    """
    road = np.asarray(road_m, dtype=float)
    if road.ndim < 2 or road.shape[-1] != vehicle.n_corners:
        raise ValueError(f"road_m: expected shape (n_steps + 1, ..., {vehicle.n_corners}), got {road.shape}")
    n_steps = road.shape[0] - 1
    if n_steps < 1:
        raise ValueError("road_m: needs at least two samples")
    names = tuple(CHANNELS if record is None else record)
    for nme in names:
        if nme not in CHANNELS:
            raise ValueError(f"record: unknown channel {nme!r} (expected some of {', '.join(CHANNELS)})")
    ref = getattr(damper, "reference_slope_Nspm", None) if use_damper_reference else None
    if ref is not None and np.ndim(ref) <= 1 and np.size(ref) in (1, vehicle.n_corners):
        vehicle = vehicle.with_reference_damping(ref)
    vehicle.discrete(dt_s)
    state = vehicle.initial_state(road[0]) if initial_state is None else initial_state
    out: dict[str, FloatArray] = {}
    with single_threaded_blas():
        state = _loop(vehicle, damper, road, dt_s, state, names, out, progress, progress_every)
    return SimulationResult(np.arange(n_steps) * dt_s, out, state, float(dt_s))


def _loop(
    vehicle: LinearVehicle,
    damper: Damper,
    road: FloatArray,
    dt_s: float,
    state: VehicleState,
    names: tuple[str, ...],
    out: dict[str, FloatArray],
    progress: Callable[[int, int], None] | None,
    progress_every: int,
) -> VehicleState:
    """The lockstep loop of :func:`simulate`; fills ``out`` and returns the final state."""
    n_steps = road.shape[0] - 1
    with_acc = bool(getattr(damper, "accepts_stroke_acceleration", False))
    reset = getattr(damper, "reset_coupling", None)
    if reset is not None:
        reset()  # a new run: its first step continues nothing
    for k in range(n_steps):
        r0 = road[k]
        exc = vehicle.corner_kinematics(state, r0)
        if with_acc:
            # stroke = z_body − z_hub, so the stroke acceleration is body minus hub acceleration
            acc = exc.body_accel_mps2 - exc.hub_accel_mps2
            step_acc: Any = damper.step
            force, slope = step_acc(exc.stroke_m, exc.stroke_velocity_mps, dt_s, stroke_acceleration_mps2=acc)
        else:
            force, slope = damper.step(exc.stroke_m, exc.stroke_velocity_mps, dt_s)
        if names:
            if k == 0:
                # the batch shape is that of everything involved, the damper's parameters included
                shape = np.broadcast_shapes(exc.stroke_m.shape, np.shape(force), np.shape(slope), road.shape[1:])
                out.update({nme: np.empty((n_steps, *shape)) for nme in names})
            _record(out, k, exc, force, slope)
        state = vehicle.advance(state, r0, road[k + 1], force, slope, dt_s)
        if progress is not None and (k + 1) % progress_every == 0:
            progress(k + 1, n_steps)
    if progress is not None:
        progress(n_steps, n_steps)
    return state


def _record(out: dict[str, FloatArray], k: int, exc: CornerExcitation, force: Any, slope: Any) -> None:
    for nme, arr in out.items():
        if nme == "z_road_m":
            arr[k] = exc.road_m
        elif nme == "z_body_m":
            arr[k] = exc.z_body_m
        elif nme == "z_hub_m":
            arr[k] = exc.z_hub_m
        elif nme == "v_body_mps":
            arr[k] = exc.v_body_mps
        elif nme == "v_hub_mps":
            arr[k] = exc.v_hub_mps
        elif nme == "a_body_mps2":
            arr[k] = exc.body_accel_mps2
        elif nme == "a_hub_mps2":
            arr[k] = exc.hub_accel_mps2
        elif nme == "stroke_m":
            arr[k] = exc.stroke_m
        elif nme == "stroke_velocity_mps":
            arr[k] = exc.stroke_velocity_mps
        elif nme == "damper_force_N":
            arr[k] = force
        elif nme == "damper_slope_Nspm":
            arr[k] = slope
        elif nme == "damper_power_W":
            # P_d = F_damp·(ẋ_s − ẋ_u)  (Eq. 2.42)
            arr[k] = np.asarray(force) * exc.stroke_velocity_mps
        elif nme == "tyre_force_N":
            arr[k] = exc.tyre_force_N
