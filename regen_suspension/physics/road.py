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
    its exact discretisation, so it holds for varying speed as well. Generated
    block by block (:class:`StreamProfile`): memory does not grow with the length,
    and a longer road of the same seed starts with the shorter one.
``"harmonic"``
    The standard's sum of cosines with random phases,
    ``z(s) = Σ sqrt(2·G_d(n_i)·Δn)·cos(2π·n_i·s + φ_i)`` for ``n_min ≤ n_i ≤ n_max``,
    evaluated with an inverse FFT (so the profile is periodic in its length).

Left/right coherence: the right track is ``Z_R(n) = γ(n)·Z_L(n) + B(n)·Z_2(n)``
with an independent ``Z_2`` of the same PSD, ``γ(n) = 1 / (1 + (n·track/ρ)²)``
(ρ assumed, ``config/road.yaml``) and ``|B|² = 1 − γ²``, which keeps both tracks'
PSD and makes ``γ`` the coherence. The harmonic method applies it on the FFT bins
of the whole profile (``B = sqrt(1 − γ²)``). The thesis method filters in distance,
so that it streams: ``γ = |H_1|²`` with ``H_1(p) = ω_c/(p + ω_c)``, ``ω_c = 2π·ρ/track``,
run forward and backward (zero phase), and ``B(p) = p·(p + √2·ω_c)/(p + ω_c)²``, the
causal factor of ``1 − γ²``, both discretised with the bilinear transform (exact
at the warped frequency: below 5 cycle/m within 3 % in n). Only the phase of the
independent part differs from the FFT form, which no statistic of the pair sees.

Main API
--------
``iso_class(name) -> RoadClass`` ; ``classify_G_r(G_r) -> str`` ;
``generate_profile(road_class, length_m, seed, ...) -> TrackProfile`` (arrays) ;
``stream_profile(road_class, seed, ...) -> StreamProfile`` (thesis method, any length, block by block) ;
``profile_memory_bytes`` and ``check_profile_memory`` (a profile too big for the machine is refused) ;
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
import os
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from regen_suspension.config import find_config, load_yaml, require, require_number

__all__ = [
    "EVENT_KINDS",
    "GENERATORS",
    "RoadClass",
    "RoadConfig",
    "StreamProfile",
    "TrackProfile",
    "VehicleRoad",
    "available_memory_bytes",
    "check_profile_memory",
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
    "profile_memory_bytes",
    "stream_profile",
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


class _WheelHeights:
    """``wheel_heights`` of a two-track profile from its ``heights``."""

    def heights(self, distance_m: ArrayLike, side: Side = "left") -> FloatArray:
        raise NotImplementedError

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


@dataclass(frozen=True)
class TrackProfile(_WheelHeights):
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


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


# Samples per generated block of a streamed profile (328 m at 0.02 m; ~0.7 MB per cached block with its
# tracks). Small enough that a road generates about what a run reads (a 60-s run at 50 km/h reads 42,000
# samples: with 65,536-sample blocks it generated 67,500 and its set-up cost 2.6x as much, 5.8 against
# 2.2 ms of CPU a car), large enough that a long road costs about the same a sample (104 against 98 ns
# with 65,536; 115 with 8,192).
_BLOCK = 1 << 14
# Blocks kept (tracks, and their base with the look-ahead): 262,144 samples (5.2 km), as many as the
# four blocks of 65,536 kept before, ~10 MB at most.
_CACHED_BLOCKS = 16
# Bytes per sample at the peak of generate_profile (tracemalloc, 2 M samples: thesis 44,
# harmonic 65 with its FFT work space), with a margin.
_BYTES_PER_SAMPLE = {"thesis": 48, "harmonic": 80}


def available_memory_bytes() -> int:
    """Memory the machine can still give [bytes] (``MemAvailable`` of /proc/meminfo, else physical memory)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def profile_memory_bytes(length_m: float, method: str, ds_m: float | None = None) -> int:
    """Peak memory [bytes] :func:`generate_profile` needs for a whole profile of ``length_m``.

    A :class:`StreamProfile` (what :meth:`VehicleRoad.iso` uses for the thesis method)
    needs a few MB whatever its length.
    """
    ds = load_road_config().ds_m if ds_m is None else ds_m
    return int(max(math.ceil(length_m / ds), 16) * _BYTES_PER_SAMPLE[method])


def check_profile_memory(length_m: float, method: str, ds_m: float | None = None) -> None:
    """Refuse, before any work, a whole profile that needs more memory than the machine has.

    Raises
    ------
    ValueError
        Naming ``length_m``, the estimate and what is available.
    """
    need = profile_memory_bytes(length_m, method, ds_m)
    have = available_memory_bytes()
    if need > have:
        raise ValueError(
            f"length_m: a {method} road of {length_m / 1000:.6g} km needs ~{need / 1e9:.3g} GB of memory, "
            f"more than the {have / 1e9:.3g} GB available"
            + ("; the thesis method streams any length" if method != "thesis" else "")
        )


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


class _StreamState(NamedTuple):
    """What the thesis generator carries from one block to the next (a checkpoint)."""

    rngs: tuple[np.random.Generator, np.random.Generator]
    z_last: tuple[float, float]  # last height of track 1 (left) and track 2 (independent)
    zi_h1: FloatArray  # forward H_1 filter of the left track
    zi_b: FloatArray  # B filter of track 2


def _copy_rng(rng: np.random.Generator) -> np.random.Generator:
    """A generator that draws what ``rng`` would draw next (``rng`` keeps its state): its bit
    generator's state copied, a third of ``copy.deepcopy``'s cost (the draws are identical, tested)."""
    bits = type(rng.bit_generator)(0)
    bits.state = rng.bit_generator.state
    return np.random.Generator(bits)


class _CoherenceFilters(NamedTuple):
    h1: tuple[FloatArray, FloatArray]  # (b, a) of H_1
    b: tuple[FloatArray, FloatArray]  # (b, a) of B
    zi_h1: FloatArray  # lfilter_zi of H_1 (steady state for a unit input)
    zi_b: FloatArray
    lookahead: int  # samples the backward pass of H_1 starts ahead of a block


@functools.lru_cache(maxsize=64)
def _coherence_filters(wc: float, fs: float) -> _CoherenceFilters:
    """The two coherence filters of the thesis generator, designed once per (ω_c [rad/m], f_s [1/m]).

    Every road of a study shares them (a design costs ≈ 3 ms, as much as generating a block of the road);
    the arrays are read-only, so the cached ones cannot be changed by a caller.
    """
    from regen_suspension.physics.iir import bilinear, lfilter_zi

    # γ = |H_1|², H_1(p) = ω_c/(p + ω_c) (bilinear)
    h1 = bilinear([wc], [1.0, wc], fs)
    # |B|² = 1 − γ², B(p) = p·(p + √2·ω_c)/(p + ω_c)² (its causal, minimum-phase factor)
    b = bilinear([1.0, math.sqrt(2.0) * wc, 0.0], [1.0, 2.0 * wc, wc * wc], fs)
    zi1 = np.asarray(lfilter_zi(*h1), dtype=float)
    zib = np.asarray(lfilter_zi(*b), dtype=float)
    pole = abs(float((2.0 * fs - wc) / (2.0 * fs + wc)))
    # the backward pass starts this far ahead: its start-up error decays as pole^M < e^-40
    lookahead = 1 if pole == 0.0 else math.ceil(40.0 / -math.log(pole)) + 1
    arrays = (*h1, *b, zi1, zib)
    for a in arrays:
        a.flags.writeable = False
    return _CoherenceFilters((arrays[0], arrays[1]), (arrays[2], arrays[3]), zi1, zib, lookahead)


class _ThesisStream:
    """Both tracks of the thesis generator, generated a block of samples at a time.

    Sample ``i`` of a track depends only on the seed and ``i``: the blocks are
    generated in order (the random streams and the filter states carried over; a
    checkpoint of them is kept per block, ~1 kB), a block that fell out of the
    cache is generated again from its checkpoint, to the same bits. The right
    track's zero-phase part needs the left track ``_lookahead`` samples ahead.
    """

    def __init__(
        self,
        G_r: float,
        ds_m: float,
        lambda0_m: float,
        track_m: float,
        rho: float,
        seed: int | np.random.Generator | None,
        block: int = _BLOCK,
    ) -> None:
        self.block = int(block)
        # the left track draws from the seed's own stream (the same numbers as before streaming),
        # the independent track from a child stream of it; a Generator passed in gives a child
        # (each call a new one) and is not drawn from
        rng = seed.spawn(1)[0] if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        second = rng.spawn(1)[0]
        a = 2.0 * math.pi / lambda0_m
        self._phi = math.exp(-a * ds_m)
        # stationary variance ∫ G_r/(n² + 1/λ0²) dn = π·G_r·λ0/2
        self._var = math.pi * G_r * lambda0_m / 2.0
        self._same = track_m == 0.0
        fs = 1.0 / ds_m
        wc = 2.0 * math.pi * rho / track_m if track_m > 0 else 1.0
        self._h1, self._b, self._zi1, self._zib, self._lookahead = _coherence_filters(wc, fs)
        self._ckpt: list[_StreamState | None] = [None]  # state at the start of block b (None: the start)
        self._first_rngs = (rng, second)
        self._base: OrderedDict[int, tuple[FloatArray, FloatArray, FloatArray]] = OrderedDict()
        self._tracks: OrderedDict[int, tuple[FloatArray, FloatArray]] = OrderedDict()

    def _ou(self, rng: np.random.Generator, z_last: float | None, n: int | None = None) -> FloatArray:
        """The first ``n`` (default a block) samples of a track's OU process, drawing from ``rng``."""
        from regen_suspension.physics.iir import lfilter

        phi, var = self._phi, self._var
        n = self.block if n is None else n
        xi = rng.standard_normal(n)
        c = math.sqrt(var * (1.0 - phi * phi))
        out = np.empty(n)
        if z_last is None:
            z0 = math.sqrt(var) * xi[0]  # the stationary distribution at the start
            out[0] = z0
            # exact discretisation: z_{k+1} = φ·z_k + sqrt(var·(1-φ²))·ξ_k
            out[1:], _ = lfilter([1.0], [1.0, -phi], c * xi[1:], zi=[phi * z0])
        else:
            out[:], _ = lfilter([1.0], [1.0, -phi], c * xi, zi=[phi * z_last])
        return out

    def _generate(self, state: _StreamState | None) -> tuple[tuple[FloatArray, FloatArray, FloatArray], _StreamState]:
        """One block from the state at its start; the checkpoint itself is left as it was."""
        from regen_suspension.physics.iir import lfilter

        r1, r2 = (_copy_rng(r) for r in (state.rngs if state else self._first_rngs))
        z1 = self._ou(r1, state.z_last[0] if state else None)
        z2 = self._ou(r2, state.z_last[1] if state else None)
        # filters start in their steady state for the first samples (no start-up transient)
        zi1 = state.zi_h1 if state else self._zi1 * z1[0]
        zib = state.zi_b if state else self._zib * z2[0]
        y1, zf1 = lfilter(*self._h1, z1, zi=zi1)
        w2, zfb = lfilter(*self._b, z2, zi=zib)
        nxt = _StreamState((r1, r2), (float(z1[-1]), float(z2[-1])), np.asarray(zf1), np.asarray(zfb))
        return (z1, np.asarray(y1, dtype=float), np.asarray(w2, dtype=float)), nxt

    def _base_block(self, b: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Left track, its forward H_1 and B of the independent track, block ``b``."""
        hit = self._base.get(b)
        if hit is not None:
            self._base.move_to_end(b)
            return hit
        while len(self._ckpt) <= b:  # blocks never generated: in order, keeping checkpoints
            k = len(self._ckpt) - 1
            self._base_block(k)
        out, nxt = self._generate(self._ckpt[b])
        if len(self._ckpt) == b + 1:
            self._ckpt.append(nxt)
        self._base[b] = out
        while len(self._base) > _CACHED_BLOCKS + math.ceil(self._lookahead / self.block):
            self._base.popitem(last=False)
        return out

    def _forward_h1(self, b: int, n: int) -> FloatArray:
        """The first ``n`` samples of block ``b``'s forward H_1 (the left track filtered).

        The backward pass of a block needs ``_lookahead`` samples of the next one; when that block is
        not cached, only those are generated, from its checkpoint (a road of one block then costs one
        block, not two). The same bits as the whole block's: the normals are drawn and the filters run
        sample by sample, so a prefix of either is the prefix of the whole.
        """
        if b in self._base or n >= self.block or len(self._ckpt) <= b or self._ckpt[b] is None:
            return self._base_block(b)[1][:n]
        from regen_suspension.physics.iir import lfilter

        state = self._ckpt[b]
        assert state is not None
        z1 = self._ou(_copy_rng(state.rngs[0]), state.z_last[0], n)
        return np.asarray(lfilter(*self._h1, z1, zi=state.zi_h1)[0], dtype=float)

    def block_tracks(self, b: int) -> tuple[FloatArray, FloatArray]:
        """Left and right track of block ``b`` (samples ``b·block .. (b+1)·block - 1``)."""
        hit = self._tracks.get(b)
        if hit is not None:
            self._tracks.move_to_end(b)
            return hit
        from regen_suspension.physics.iir import lfilter

        z1, y1, w2 = self._base_block(b)
        if self._same:
            out = (z1, z1)
        else:
            ahead = [y1]
            k, missing = b, self._lookahead
            while missing > 0:
                k += 1
                ahead.append(self._forward_h1(k, missing))
                missing -= ahead[-1].shape[0]
            y = np.concatenate(ahead)
            # backward pass of H_1 (zero phase: γ = |H_1|²), from its steady state far ahead
            back = lfilter(*self._h1, y[::-1], zi=self._zi1 * y[-1])[0][::-1]
            # Z_R = γ·Z_L + B·Z_2
            out = (z1, np.asarray(back[: self.block] + w2, dtype=float))
        self._tracks[b] = out
        while len(self._tracks) > _CACHED_BLOCKS:
            self._tracks.popitem(last=False)
        return out

    def samples(self, i0: int, i1: int) -> tuple[FloatArray, FloatArray]:
        """Left and right heights of samples ``i0 .. i1 - 1`` (``0 <= i0 <= i1``)."""
        if i1 <= i0:
            return np.zeros(0), np.zeros(0)
        b0, b1 = i0 // self.block, (i1 - 1) // self.block
        if b0 == b1:
            left, right = self.block_tracks(b0)
            j = i0 - b0 * self.block
            return left[j : j + i1 - i0], right[j : j + i1 - i0]
        left, right = np.empty(i1 - i0), np.empty(i1 - i0)
        for b in range(b0, b1 + 1):
            lb, rb = self.block_tracks(b)
            s0, s1 = max(i0, b * self.block), min(i1, (b + 1) * self.block)
            left[s0 - i0 : s1 - i0] = lb[s0 - b * self.block : s1 - b * self.block]
            right[s0 - i0 : s1 - i0] = rb[s0 - b * self.block : s1 - b * self.block]
        return left, right


class StreamProfile(_WheelHeights):
    """A thesis-method ISO road of unbounded length, generated a block at a time as it is read.

    The same interface as :class:`TrackProfile` (``heights``, ``wheel_heights``,
    ``ds_m``, ``start_m``, ``G_r``); sample ``i`` is at ``start_m + i·ds_m``.
    Distances before ``start_m`` see the first sample; there is no end. Memory is a
    few cached blocks (~10 MB) whatever is read; reading forward is what it is fast
    at, reading far back regenerates the block from its checkpoint.
    """

    periodic = False

    def __init__(self, stream: _ThesisStream, ds_m: float, start_m: float, G_r: float, description: str) -> None:
        self._stream = stream
        self.ds_m = float(ds_m)
        self.start_m = float(start_m)
        self.G_r = float(G_r)
        self.description = description

    @property
    def length_m(self) -> float:
        """Unbounded."""
        return math.inf

    def samples(self, i0: int, i1: int) -> tuple[FloatArray, FloatArray]:
        """Left and right grid samples ``i0 .. i1 - 1`` [m]."""
        return self._stream.samples(int(i0), int(i1))

    def _grid(self, distance_m: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
        """Grid sample at or before each distance and the fraction to the next (before the start: the first)."""
        u = (distance_m - self.start_m) / self.ds_m
        if not np.all(np.isfinite(u)):
            raise ValueError("distance_m: must be finite")
        i0 = np.floor(u)
        frac = u - i0
        i = i0.astype(np.int64)
        before = i < 0
        frac = np.where(before, 0.0, frac)  # before the start the first sample holds
        return np.maximum(i, 0), frac

    def heights(self, distance_m: ArrayLike, side: Side = "left") -> FloatArray:
        """Height [m] of one track at ``distance_m`` (any shape), linear interpolation."""
        d = np.asarray(distance_m, dtype=float)
        if d.size == 0:
            return np.zeros(d.shape)
        i, frac = self._grid(d)
        lo = int(i.min())
        left, right = self._stream.samples(lo, int(i.max()) + 2)
        z = left if side == "left" else right
        j = i - lo
        # linear interpolation between grid samples
        return np.asarray(z[j] * (1.0 - frac) + z[j + 1] * frac, dtype=float)

    def wheel_heights(self, front_distance_m: ArrayLike, wheelbase_m: float) -> FloatArray:
        """Road height under each wheel, shape ``(..., 4)`` ordered FL, FR, RL, RR [m]: the four from one
        read of both tracks over the span (what :meth:`heights` per wheel gives, without reading it four times)."""
        d = np.asarray(front_distance_m, dtype=float)
        if d.size == 0:
            return np.zeros((*d.shape, 4))
        i, frac = self._grid(np.stack([d, d - wheelbase_m]))
        lo = int(i.min())
        left, right = self._stream.samples(lo, int(i.max()) + 2)
        j = i - lo
        # linear interpolation between grid samples, front then rear axle, left then right track
        wheels = [z[j[a]] * (1.0 - frac[a]) + z[j[a] + 1] * frac[a] for a in (0, 1) for z in (left, right)]
        return np.stack(wheels, axis=-1)


def _road_params(
    road_class: str | float, ds_m: float | None, track_m: float, method: str | None
) -> tuple[RoadConfig, str, float, float, str]:
    """Config, method, grid step, G_r and label of a generator call (arguments checked, named)."""
    cfg = load_road_config()
    method = cfg.default_method if method is None else method
    if method not in GENERATORS:
        raise ValueError(f"method: must be one of {', '.join(GENERATORS)}, got {method!r}")
    ds = cfg.ds_m if ds_m is None else float(ds_m)
    if not (ds > 0 and math.isfinite(ds)):
        raise ValueError(f"ds_m: must be > 0, got {ds_m}")
    if not (track_m >= 0 and math.isfinite(track_m)):
        raise ValueError(f"track_m: must be >= 0, got {track_m}")
    if isinstance(road_class, str):
        rc = iso_class(road_class)
        return cfg, method, ds, rc.G_r, f"ISO 8608 class {rc.name}"
    G_r = float(road_class)
    if not (G_r > 0 and math.isfinite(G_r)):
        raise ValueError(f"road_class: G_r must be > 0, got {road_class}")
    return cfg, method, ds, G_r, f"G_r = {G_r:.3g} m/cycle"


def stream_profile(
    road_class: str | float = "C",
    seed: int | np.random.Generator | None = 1,
    *,
    ds_m: float | None = None,
    track_m: float = 1.55,
    start_m: float = 0.0,
    rho: float | None = None,
    lambda0_m: float | None = None,
) -> StreamProfile:
    """A two-track thesis-method ISO 8608 road of any length, generated as it is read.

    Its first ``N`` samples are those of ``generate_profile(road_class, N·ds_m, seed,
    method="thesis", ...)``. Parameters as :func:`generate_profile`.
    """
    cfg, _, ds, G_r, label = _road_params(road_class, ds_m, track_m, "thesis")
    lam0 = cfg.lambda0_m if lambda0_m is None else lambda0_m
    r = cfg.coherence_rho if rho is None else rho
    stream = _ThesisStream(G_r, ds, lam0, track_m, r, seed)
    return StreamProfile(stream, ds, start_m, G_r, f"{label}, thesis")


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
        Periodic profile of ``ceil(length_m/ds_m)`` samples per track (the thesis
        method: the first samples of :func:`stream_profile`'s).

    Raises
    ------
    ValueError
        A bad argument (named), or a profile that needs more memory than the
        machine has (``length_m``, with the estimate).
    """
    cfg, method, ds, G_r, label = _road_params(road_class, ds_m, track_m, method)
    if not (length_m > 0 and math.isfinite(length_m)):
        raise ValueError(f"length_m: must be > 0, got {length_m}")
    check_profile_memory(length_m, method, ds)
    n_points = max(math.ceil(length_m / ds), 16)
    if method == "thesis":
        lam0 = cfg.lambda0_m if lambda0_m is None else lambda0_m
        r = cfg.coherence_rho if rho is None else rho
        z1, zr = _ThesisStream(G_r, ds, lam0, track_m, r, seed).samples(0, n_points)
        return TrackProfile(ds, z1, zr, start_m=start_m, periodic=True, G_r=G_r, description=f"{label}, {method}")
    nlo = cfg.n_min if n_min is None else n_min
    nhi = cfg.n_max if n_max is None else n_max
    rng = _rng(seed)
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
    returns all ``(n_steps + 1, 4)`` samples at once, ``heights_between(k0, k1)`` the
    steps ``k0..k1-1`` (the same numbers, a block at a time). All are deterministic.
    """

    def __init__(
        self,
        profile: TrackProfile | StreamProfile,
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

    def distance_between(self, k0: int, k1: int) -> FloatArray:
        """Front-axle distance at steps ``k0..k1-1`` [m] (the values of :meth:`distance`)."""
        if callable(self.speed_mps):
            return self.distance(k1 - 1)[k0:k1]
        # d_k = d_0 + v·k·dt, the same samples as distance()
        return np.asarray(self.start_distance_m + self.speed_mps * (np.arange(k0, k1) * self.dt_s), dtype=float)

    def heights_between(self, k0: int, k1: int) -> FloatArray:
        """Wheel heights at steps ``k0..k1-1``, shape ``(k1 - k0, 4)`` [m] (rows of :meth:`heights`)."""
        return self.profile.wheel_heights(self.distance_between(k0, k1), self.wheelbase_m)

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
        """ISO road for ``duration_s`` at ``speed_mps`` (plus the wheelbase behind).

        The thesis method gives a :class:`StreamProfile` (any duration in a few MB;
        its samples are those of :func:`generate_profile`), the harmonic method a whole
        periodic profile of the needed length (refused if the machine lacks the memory).
        """
        if not (speed_mps > 0 and math.isfinite(speed_mps)):
            raise ValueError(f"speed_mps: must be > 0, got {speed_mps}")
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s: must be > 0, got {duration_s}")
        margin = wheelbase_m + 5.0
        length = speed_mps * duration_s + margin + 5.0
        resolved = load_road_config().default_method if method is None else method
        prof: TrackProfile | StreamProfile
        if resolved == "thesis":
            kw = {k: v for k, v in kwargs.items() if k not in ("n_min", "n_max")}  # harmonic-only
            prof = stream_profile(road_class, seed, track_m=track_m, start_m=-margin, **kw)
        else:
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
