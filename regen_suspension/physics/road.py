"""Road profiles: ISO 8608 random roads (thesis §2.3.2, Eq. 2.33–2.40) and deterministic events.

Profiles are functions of distance along the road, sampled on a uniform grid
(``ds_m``) for two tracks, left and right. A vehicle driving at speed ``v(t)``
sees, at each wheel, the profile at its own distance: the front wheels at the
front-axle distance ``d(t)`` and the rear wheels at ``d(t) - wheelbase`` (at
constant speed that is the front track delayed by ``wheelbase / v``).

Generators (both deterministic for a given ``seed``):

``"thesis"``
    White noise through the first-order filter of Eq. 2.39,
    ``H_r(s) = 2π·sqrt(G_r·v) / (s + 2π·f0)``, ``f0 = v/λ0`` (Eq. 2.40). At
    constant speed this is, in distance, the Ornstein–Uhlenbeck process with
    one-sided PSD ``G_d(n) = G_r / (n² + 1/λ0²)``; it is generated in distance with
    its exact discretisation, so it holds for varying speed as well.
``"harmonic"``
    The standard's sum of cosines with random phases,
    ``z(s) = Σ sqrt(2·G_d(n_i)·Δn)·cos(2π·n_i·s + φ_i)`` for ``n_min ≤ n_i ≤ n_max``,
    evaluated with an inverse FFT (so the profile is periodic in its length).

Left/right coherence: the right track is ``Z_R(n) = γ(n)·Z_L(n) + sqrt(1 − γ²)·Z_2(n)``
with an independent ``Z_2`` of the same PSD, ``γ(n) = 1 / (1 + (n·track/ρ)²)``
(ρ assumed, ``config/road.yaml``), which keeps both tracks' PSD.

Main API
--------
``iso_class(name) -> RoadClass`` ; ``classify_G_r(G_r) -> str`` ;
``generate_profile(road_class, length_m, seed, ...) -> TrackProfile`` ;
``event_profile(kind, ...) -> TrackProfile`` ;
``TrackProfile.heights(distance_m, side)``, ``TrackProfile.wheel_heights(front_distance_m, wheelbase_m)``
(``(..., 4)``, order FL, FR, RL, RR) ;
``VehicleRoad`` (profile + speed + wheelbase → heights per vehicle step, used by the
road_vehicle node and :func:`regen_suspension.physics.vehicle.simulate`) ;
``estimate_psd`` and ``estimate_road_class`` (PSD check of a profile).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from regen_suspension.config import find_config, load_yaml, require, require_number

__all__ = [
    "EVENT_KINDS",
    "GENERATORS",
    "RoadClass",
    "RoadConfig",
    "TrackProfile",
    "VehicleRoad",
    "classify_G_r",
    "coherence",
    "distance_travelled",
    "estimate_psd",
    "estimate_road_class",
    "event_profile",
    "generate_profile",
    "iso_class",
    "iso_classes",
    "load_road_config",
]

FloatArray = NDArray[np.float64]
GENERATORS = ("thesis", "harmonic")
EVENT_KINDS = ("bump", "pothole", "step", "sine", "chirp")
Side = Literal["left", "right"]


@dataclass(frozen=True)
class RoadClass:
    """One ISO 8608 class: ``G_d(n) = G_r·n⁻²``.

    Attributes
    ----------
    name
        ``"A"`` … ``"H"``.
    G_d_n0
        PSD at ``n0`` [m³/cycle] (Table 2.1).
    G_r
        Roughness coefficient ``G_d(n0)·n0²`` [m/cycle].
    """

    name: str
    G_d_n0: float
    G_r: float


@dataclass(frozen=True)
class RoadConfig:
    """Contents of ``config/road.yaml``."""

    n0: float
    classes: dict[str, RoadClass]
    lambda0_m: float
    default_class: str
    default_speed_kmh: float
    default_seed: int
    default_method: str
    ds_m: float
    n_min: float
    n_max: float
    coherence_rho: float
    source: str = field(default="")


@functools.lru_cache(maxsize=8)
def load_road_config(name: str = "road") -> RoadConfig:
    """Load ``config/road.yaml`` (or another file); errors name key and file."""
    path = find_config(name)
    src = str(path)
    data = load_yaml(path)
    n0 = require_number(data, "n0_cycle_per_m", src, min_value=0.0, min_inclusive=False)
    raw = require(data, "iso_classes", dict, src)
    classes: dict[str, RoadClass] = {}
    for key in raw:
        gd = require_number(raw, str(key), src, min_value=0.0, min_inclusive=False)
        classes[str(key).upper()] = RoadClass(str(key).upper(), gd, gd * n0**2)
    method = require(data, "defaults.method", str, src)
    if method not in GENERATORS:
        from regen_suspension.errors import ConfigError

        raise ConfigError(f"must be one of {', '.join(GENERATORS)}, got {method!r}", key="defaults.method", source=src)
    return RoadConfig(
        n0=n0,
        classes=classes,
        lambda0_m=require_number(data, "lambda0_m", src, min_value=0.0, min_inclusive=False),
        default_class=require(data, "defaults.road_class", str, src).upper(),
        default_speed_kmh=require_number(data, "defaults.speed_kmh", src, min_value=0.0, min_inclusive=False),
        default_seed=require(data, "defaults.seed", int, src),
        default_method=method,
        ds_m=require_number(data, "defaults.ds_m", src, min_value=0.0, min_inclusive=False),
        n_min=require_number(data, "harmonic.n_min_cycle_per_m", src, min_value=0.0, min_inclusive=False),
        n_max=require_number(data, "harmonic.n_max_cycle_per_m", src, min_value=0.0, min_inclusive=False),
        coherence_rho=require_number(data, "coherence.rho", src, min_value=0.0, min_inclusive=False),
        source=src,
    )


def iso_classes() -> dict[str, RoadClass]:
    """All ISO 8608 classes A–H from ``config/road.yaml``."""
    return dict(load_road_config().classes)


def iso_class(name: str) -> RoadClass:
    """The ISO 8608 class ``name`` (case-insensitive).

    Raises
    ------
    ValueError
        If ``name`` is not a known class (the message names ``road_class``).
    """
    classes = load_road_config().classes
    key = str(name).strip().upper()
    if key not in classes:
        raise ValueError(f"road_class: unknown ISO 8608 class {name!r} (expected one of {', '.join(classes)})")
    return classes[key]


def classify_G_r(G_r: float) -> str:
    """ISO 8608 class of a roughness coefficient ``G_r`` [m/cycle].

    Class boundaries are the geometric means of neighbouring class values (the
    standard's ranges, a factor 2 either side of each class's ``G_d(n0)``).
    """
    if not (G_r > 0 and math.isfinite(G_r)):
        raise ValueError(f"G_r: must be finite and > 0, got {G_r}")
    classes = sorted(load_road_config().classes.values(), key=lambda c: c.G_r)
    for lo, hi in itertools.pairwise(classes):
        if G_r < math.sqrt(lo.G_r * hi.G_r):
            return lo.name
    return classes[-1].name


def coherence(n: ArrayLike, track_m: float, rho: float | None = None) -> FloatArray:
    """Left/right coherence ``γ(n) = 1 / (1 + (n·track/ρ)²)`` (assumed model).

    Parameters
    ----------
    n
        Spatial frequency [cycle/m].
    track_m
        Distance between the two tracks [m]; 0 gives identical tracks.
    rho
        Model constant (dimensionless); default from ``config/road.yaml``.
    """
    rho = load_road_config().coherence_rho if rho is None else rho
    n_arr = np.asarray(n, dtype=float)
    return np.asarray(1.0 / (1.0 + (n_arr * track_m / rho) ** 2), dtype=float)


@dataclass(frozen=True)
class TrackProfile:
    """Heights of the left and right tracks on a uniform distance grid.

    Attributes
    ----------
    ds_m
        Grid spacing [m].
    left_m, right_m
        Heights [m], shape ``(N,)``; sample ``i`` is at distance ``start_m + i·ds_m``.
    start_m
        Distance of the first sample [m].
    periodic
        True: distances beyond the grid wrap around (ISO profiles; the harmonic
        generator is seamless, the thesis generator has a jump at the seam).
        False: the end values hold outside (events).
    G_r
        Roughness coefficient used to generate it [m/cycle] (NaN for events).
    """

    ds_m: float
    left_m: FloatArray
    right_m: FloatArray
    start_m: float = 0.0
    periodic: bool = True
    G_r: float = float("nan")
    description: str = ""

    @property
    def length_m(self) -> float:
        """Length covered by the grid [m]."""
        return float(self.left_m.shape[0] * self.ds_m)

    def heights(self, distance_m: ArrayLike, side: Side = "left") -> FloatArray:
        """Height [m] of one track at ``distance_m`` (any shape), linear interpolation."""
        z = self.left_m if side == "left" else self.right_m
        n = z.shape[0]
        u = (np.asarray(distance_m, dtype=float) - self.start_m) / self.ds_m
        i0 = np.floor(u)
        frac = u - i0
        i = i0.astype(np.int64)
        if self.periodic:
            i = np.mod(i, n)
            j = np.mod(i + 1, n)
        else:
            lo = i < 0
            hi = i >= n - 1
            frac = np.where(lo, 0.0, np.where(hi, 1.0, frac))
            i = np.clip(i, 0, n - 2)
            j = i + 1
        # linear interpolation between grid samples
        return np.asarray(z[i] * (1.0 - frac) + z[j] * frac, dtype=float)

    def wheel_heights(self, front_distance_m: ArrayLike, wheelbase_m: float) -> FloatArray:
        """Road height under each wheel, shape ``(..., 4)`` ordered FL, FR, RL, RR [m].

        The front wheels are at ``front_distance_m``, the rear wheels ``wheelbase_m`` behind.
        """
        d = np.asarray(front_distance_m, dtype=float)
        return np.stack(
            [
                self.heights(d, "left"),
                self.heights(d, "right"),
                self.heights(d - wheelbase_m, "left"),
                self.heights(d - wheelbase_m, "right"),
            ],
            axis=-1,
        )


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def _thesis_track(G_r: float, n_points: int, ds_m: float, lambda0_m: float, rng: np.random.Generator) -> FloatArray:
    from scipy.signal import lfilter

    # Eq. 2.39 in distance: dz/ds = -a·z + 2π·sqrt(G_r)·w(s), a = 2π/λ0, one-sided PSD of w = 1
    a = 2.0 * math.pi / lambda0_m
    phi = math.exp(-a * ds_m)
    # stationary variance ∫ G_r/(n² + 1/λ0²) dn = π·G_r·λ0/2
    var = math.pi * G_r * lambda0_m / 2.0
    xi = rng.standard_normal(n_points)
    drive = math.sqrt(var * (1.0 - phi * phi)) * xi[1:]
    z0 = math.sqrt(var) * xi[0]
    out = np.empty(n_points)
    out[0] = z0
    # exact discretisation: z_{k+1} = φ·z_k + sqrt(var·(1-φ²))·ξ_k
    out[1:], _ = lfilter([1.0], [1.0, -phi], drive, zi=[phi * z0])
    return out


def _harmonic_spectrum(
    G_r: float, n_points: int, ds_m: float, n_min: float, n_max: float, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """Amplitudes (rfft bins) and spatial frequencies of the harmonic method."""
    n = np.fft.rfftfreq(n_points, ds_m)
    dn = 1.0 / (n_points * ds_m)
    amp = np.zeros_like(n)
    band = (n >= n_min) & (n <= n_max) & (n > 0)
    band[-1] = band[-1] and (n_points % 2 == 1)  # no Nyquist bin
    # A_i = sqrt(2·G_d(n_i)·Δn), G_d = G_r·n⁻² (Eq. 2.33, β = -2)
    amp[band] = np.sqrt(2.0 * G_r * n[band] ** -2 * dn)
    return amp, np.asarray(n, dtype=float)


def generate_profile(
    road_class: str | float = "C",
    length_m: float = 1000.0,
    seed: int | np.random.Generator | None = 1,
    *,
    method: str | None = None,
    ds_m: float | None = None,
    track_m: float = 1.55,
    start_m: float = 0.0,
    rho: float | None = None,
    lambda0_m: float | None = None,
    n_min: float | None = None,
    n_max: float | None = None,
) -> TrackProfile:
    """Generate a two-track ISO 8608 random profile.

    Parameters
    ----------
    road_class
        Class letter ``"A"``…``"H"`` or a roughness coefficient ``G_r`` [m/cycle].
    length_m
        Length of the profile [m] (> 0).
    seed
        Seed (or a numpy Generator); equal seeds give identical profiles.
    method
        ``"thesis"`` (Eq. 2.39 filter) or ``"harmonic"`` (sum of cosines); default from config.
    ds_m
        Grid spacing [m]; default from config (0.02 m).
    track_m
        Track width for the coherence model [m]; 0 makes both tracks identical.
    start_m
        Distance of the first sample [m] (negative to cover rear wheels at the start).
    rho, lambda0_m, n_min, n_max
        Coherence constant, low-frequency pole wavelength [m] (thesis method),
        band of the harmonic method [cycle/m]; defaults from config.

    Returns
    -------
    TrackProfile
        Periodic profile of ``ceil(length_m/ds_m)`` samples per track.
    """
    cfg = load_road_config()
    method = cfg.default_method if method is None else method
    if method not in GENERATORS:
        raise ValueError(f"method: must be one of {', '.join(GENERATORS)}, got {method!r}")
    ds = cfg.ds_m if ds_m is None else float(ds_m)
    if not (ds > 0 and math.isfinite(ds)):
        raise ValueError(f"ds_m: must be > 0, got {ds_m}")
    if not (length_m > 0 and math.isfinite(length_m)):
        raise ValueError(f"length_m: must be > 0, got {length_m}")
    if track_m < 0:
        raise ValueError(f"track_m: must be >= 0, got {track_m}")
    if isinstance(road_class, str):
        rc = iso_class(road_class)
        G_r, label = rc.G_r, f"ISO 8608 class {rc.name}"
    else:
        G_r = float(road_class)
        if not (G_r > 0 and math.isfinite(G_r)):
            raise ValueError(f"road_class: G_r must be > 0, got {road_class}")
        label = f"G_r = {G_r:.3g} m/cycle"
    lam0 = cfg.lambda0_m if lambda0_m is None else lambda0_m
    nlo = cfg.n_min if n_min is None else n_min
    nhi = cfg.n_max if n_max is None else n_max
    n_points = max(math.ceil(length_m / ds), 16)
    rng = _rng(seed)
    if method == "thesis":
        z1 = _thesis_track(G_r, n_points, ds, lam0, rng)
        z2 = _thesis_track(G_r, n_points, ds, lam0, rng)
        Z1, Z2 = np.fft.rfft(z1), np.fft.rfft(z2)
        n = np.fft.rfftfreq(n_points, ds)
    else:
        amp, n = _harmonic_spectrum(G_r, n_points, ds, nlo, nhi, rng)
        ph1 = rng.uniform(0.0, 2.0 * math.pi, n.shape[0])
        ph2 = rng.uniform(0.0, 2.0 * math.pi, n.shape[0])
        # irfft(N/2·A·e^{iφ}) = Σ A·cos(2π·n·s + φ)
        Z1 = 0.5 * n_points * amp * np.exp(1j * ph1)
        Z2 = 0.5 * n_points * amp * np.exp(1j * ph2)
        z1 = np.fft.irfft(Z1, n_points)
    gam = coherence(n, track_m, rho)
    # Z_R = γ·Z_L + sqrt(1-γ²)·Z_2 keeps the PSD of both tracks
    zr = np.fft.irfft(gam * Z1 + np.sqrt(1.0 - gam**2) * Z2, n_points)
    return TrackProfile(ds, z1, zr, start_m=start_m, periodic=True, G_r=G_r, description=f"{label}, {method}")


def event_profile(
    kind: str,
    *,
    amplitude_m: float = 0.05,
    length_m: float = 0.5,
    start_m: float = 5.0,
    total_length_m: float = 50.0,
    wavelength_m: float = 5.0,
    wavelength_end_m: float = 0.5,
    side: str = "both",
    ds_m: float | None = None,
) -> TrackProfile:
    """Deterministic event profile for tests and benches.

    Parameters
    ----------
    kind
        ``"bump"`` (raised cosine of height ``amplitude_m`` over ``length_m``),
        ``"pothole"`` (flat-bottomed hole of depth ``amplitude_m``, length ``length_m``,
        5 cm ramps), ``"step"`` (rise of ``amplitude_m`` at ``start_m``),
        ``"sine"`` (amplitude ``amplitude_m``, wavelength ``wavelength_m``, from
        ``start_m`` on) or ``"chirp"`` (amplitude ``amplitude_m``, spatial frequency
        sweeping linearly from ``1/wavelength_m`` to ``1/wavelength_end_m`` between
        ``start_m`` and ``total_length_m``). For a time frequency f at speed v use
        ``wavelength = v/f``.
    side
        ``"both"``, ``"left"`` or ``"right"``; the other track stays flat.
    total_length_m
        Profile length [m]; outside ``[0, total_length_m]`` the end values hold.
    ds_m
        Grid spacing [m] (default from config).
    """
    if kind not in EVENT_KINDS:
        raise ValueError(f"kind: unknown event {kind!r} (expected one of {', '.join(EVENT_KINDS)})")
    if side not in ("both", "left", "right"):
        raise ValueError(f"side: must be both, left or right, got {side!r}")
    ds = load_road_config().ds_m if ds_m is None else ds_m
    for name, value in (("length_m", length_m), ("total_length_m", total_length_m), ("ds_m", ds)):
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"{name}: must be > 0, got {value}")
    s = np.arange(math.ceil(total_length_m / ds) + 1) * ds
    u = s - start_m
    A = amplitude_m
    if kind == "bump":
        inside = (u >= 0) & (u <= length_m)
        z = np.where(inside, 0.5 * A * (1.0 - np.cos(2.0 * math.pi * u / length_m)), 0.0)
    elif kind == "pothole":
        ramp = min(0.05, length_m / 4)
        z = -A * np.clip(np.minimum(u, length_m - u) / ramp, 0.0, 1.0)
    elif kind == "step":
        z = A * np.clip(u / ds, 0.0, 1.0)
    elif kind == "sine":
        if not wavelength_m > 0:
            raise ValueError(f"wavelength_m: must be > 0, got {wavelength_m}")
        z = np.where(u >= 0, A * np.sin(2.0 * math.pi * u / wavelength_m), 0.0)
    else:
        if not (wavelength_m > 0 and wavelength_end_m > 0):
            raise ValueError("wavelength_m, wavelength_end_m: must be > 0")
        span = max(total_length_m - start_m, ds)
        n0, n1 = 1.0 / wavelength_m, 1.0 / wavelength_end_m
        # phase of a linear sweep of spatial frequency: 2π(n0·u + (n1-n0)·u²/(2·span))
        phase = 2.0 * math.pi * (n0 * u + (n1 - n0) * u**2 / (2.0 * span))
        z = np.where(u >= 0, A * np.sin(phase), 0.0)
    flat = np.zeros_like(z)
    left = z if side in ("both", "left") else flat
    right = z if side in ("both", "right") else flat
    return TrackProfile(ds, left, right, start_m=0.0, periodic=False, description=f"event {kind}")


def distance_travelled(t_s: ArrayLike, speed_mps: float | ArrayLike | Callable[[FloatArray], FloatArray]) -> FloatArray:
    """Distance [m] covered at each time ``t_s`` (starting at 0 at ``t_s[0]``).

    ``speed_mps`` is a constant, an array sampled at ``t_s`` (trapezoidal
    integration) or a callable ``v(t)`` evaluated at ``t_s``.
    """
    t = np.asarray(t_s, dtype=float)
    if callable(speed_mps):
        v = np.asarray(speed_mps(t), dtype=float)
    else:
        v = np.asarray(speed_mps, dtype=float)
    if v.ndim == 0:
        return np.asarray(float(v) * (t - t[0]), dtype=float)
    if v.shape != t.shape:
        raise ValueError(f"speed_mps: shape {v.shape} does not match time shape {t.shape}")
    if np.any(v < 0):
        raise ValueError("speed_mps: must be >= 0")
    d = np.zeros_like(t)
    d[1:] = np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))
    return d


class VehicleRoad:
    """Road heights under the four wheels at each vehicle step (the road_vehicle node's road).

    Parameters
    ----------
    profile
        Two-track profile.
    speed_mps
        Constant speed [m/s] or a callable ``v(t)`` [m/s] (varying speed, integrated
        with the trapezoidal rule at the vehicle step).
    wheelbase_m
        Rear wheels run ``wheelbase_m`` behind the front wheels.
    dt_s
        Vehicle step [s].
    start_distance_m
        Front-axle distance at step 0 [m].

    Notes
    -----
    ``heights_at_step(k)`` returns shape ``(4,)`` (FL, FR, RL, RR); ``heights(n_steps)``
    returns all ``(n_steps + 1, 4)`` samples at once. Both are deterministic.
    """

    def __init__(
        self,
        profile: TrackProfile,
        speed_mps: float | Callable[[FloatArray], FloatArray],
        wheelbase_m: float,
        dt_s: float,
        start_distance_m: float = 0.0,
    ) -> None:
        if not callable(speed_mps) and not (speed_mps > 0 and math.isfinite(speed_mps)):
            raise ValueError(f"speed_mps: must be > 0, got {speed_mps}")
        if not dt_s > 0:
            raise ValueError(f"dt_s: must be > 0, got {dt_s}")
        self.profile = profile
        self.speed_mps = speed_mps
        self.wheelbase_m = float(wheelbase_m)
        self.dt_s = float(dt_s)
        self.start_distance_m = float(start_distance_m)
        self._d_cache: FloatArray = np.array([self.start_distance_m])

    def distance(self, n_steps: int) -> FloatArray:
        """Front-axle distance at steps ``0..n_steps`` [m], shape ``(n_steps + 1,)``."""
        t = np.arange(n_steps + 1) * self.dt_s
        if callable(self.speed_mps):
            return np.asarray(self.start_distance_m + distance_travelled(t, self.speed_mps), dtype=float)
        return np.asarray(self.start_distance_m + self.speed_mps * t, dtype=float)

    def heights(self, n_steps: int) -> FloatArray:
        """Wheel heights at steps ``0..n_steps``, shape ``(n_steps + 1, 4)`` [m]."""
        return self.profile.wheel_heights(self.distance(n_steps), self.wheelbase_m)

    def heights_at_step(self, k: int) -> FloatArray:
        """Wheel heights at step ``k``, shape ``(4,)`` [m] (FL, FR, RL, RR)."""
        if callable(self.speed_mps):
            if self._d_cache.shape[0] <= k:
                self._d_cache = self.distance(max(k + 1, 2 * self._d_cache.shape[0]))
            d = float(self._d_cache[k])
        else:
            d = self.start_distance_m + self.speed_mps * k * self.dt_s
        return self.profile.wheel_heights(d, self.wheelbase_m)

    @classmethod
    def iso(
        cls,
        road_class: str | float,
        speed_mps: float,
        duration_s: float,
        seed: int,
        *,
        wheelbase_m: float = 2.57,
        track_m: float = 1.55,
        dt_s: float = 0.002,
        method: str | None = None,
        **kwargs: Any,
    ) -> VehicleRoad:
        """ISO road long enough for ``duration_s`` at ``speed_mps`` (plus the wheelbase behind)."""
        if not (speed_mps > 0 and math.isfinite(speed_mps)):
            raise ValueError(f"speed_mps: must be > 0, got {speed_mps}")
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s: must be > 0, got {duration_s}")
        margin = wheelbase_m + 5.0
        length = speed_mps * duration_s + margin + 5.0
        prof = generate_profile(road_class, length, seed, method=method, track_m=track_m, start_m=-margin, **kwargs)
        return cls(prof, speed_mps, wheelbase_m, dt_s)


def estimate_psd(z_m: ArrayLike, ds_m: float, segment_m: float = 200.0) -> tuple[FloatArray, FloatArray]:
    """One-sided displacement PSD of a profile by Welch's method.

    Parameters
    ----------
    z_m
        Heights on a uniform grid [m], shape ``(N,)``.
    ds_m
        Grid spacing [m].
    segment_m
        Welch segment length [m] (resolution ``1/segment_m`` cycle/m).

    Returns
    -------
    n, G_d
        Spatial frequency [cycle/m] and PSD [m³/cycle].
    """
    from scipy.signal import welch

    z = np.asarray(z_m, dtype=float)
    nper = int(min(z.shape[0], 2 ** round(math.log2(max(segment_m / ds_m, 16)))))
    n, G = welch(z, fs=1.0 / ds_m, nperseg=nper, detrend="constant")
    return np.asarray(n, dtype=float), np.asarray(G, dtype=float)


def estimate_road_class(
    z_m: ArrayLike, ds_m: float, band: tuple[float, float] = (0.05, 5.0), segment_m: float = 200.0
) -> tuple[float, str]:
    """Estimate ``G_r`` [m/cycle] and the ISO class of a profile from its PSD.

    ``G_r`` is the geometric mean of ``G_d(n)·n²`` over the Welch bins in ``band``
    [cycle/m] (a least-squares fit of ``G_r·n⁻²`` in log coordinates).
    """
    n, G = estimate_psd(z_m, ds_m, segment_m)
    sel = (n >= band[0]) & (n <= band[1])
    if not np.any(sel):
        raise ValueError(f"band: no PSD bins in {band} cycle/m (profile too short or too coarse)")
    # G_d(n) = G_r·n⁻² → G_r = G_d·n²
    G_r = float(np.exp(np.mean(np.log(G[sel] * n[sel] ** 2))))
    return G_r, classify_G_r(G_r)
