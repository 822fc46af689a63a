"""Seeded procedural value noise for surface textures.

Textures are functions of *surface* coordinates (a point on a fruit's unit sphere, a position on a
leaf blade, a world position on the ground), never of screen position, so the left and right views
of a stereo pair see the same texture and NCC matching works as on real images.

Lattice values are looked up in one fixed table of 2**16 uniform random numbers (drawn once from
``numpy.random.default_rng(0x5EED)``) at the index ``(ix·P1 + iy·P2 + iz·P3 + seed·P4) mod 2**16``
with large odd multipliers: a cheap hash that consumes no random state, so the same seed always
gives the same texture. Values are interpolated with smoothstep weights; ``fbm*`` sums octaves.
Computation is in float32 (textures do not need more).
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["fbm2", "fbm3", "hash_unit", "value_noise2", "value_noise3"]

_BITS = 16
_MASK = (1 << _BITS) - 1
_P1 = 73856093
_P2 = 19349663
_P3 = 83492791
_P4 = 2654435761 & _MASK | 1

F32 = NDArray[np.float32]


@cache
def _table() -> F32:
    table: F32 = np.random.default_rng(0x5EED).random(1 << _BITS, dtype=np.float32)
    table.setflags(write=False)
    return table


def _seed_index(seed: ArrayLike) -> NDArray[np.int64]:
    s = np.asarray(seed, dtype=np.int64)
    out: NDArray[np.int64] = (s & _MASK) * _P4 & _MASK
    return out


def hash_unit(
    ix: ArrayLike, iy: ArrayLike, iz: ArrayLike | None = None, *, seed: ArrayLike = 0
) -> F32:
    """A deterministic pseudo-random value in [0, 1) for each integer lattice point."""
    idx = np.asarray(ix, dtype=np.int64) * _P1 + np.asarray(iy, dtype=np.int64) * _P2
    if iz is not None:
        idx = idx + np.asarray(iz, dtype=np.int64) * _P3
    out: F32 = _table()[(idx + _seed_index(seed)) & _MASK]
    return out


def _smooth(f: F32) -> F32:
    out: F32 = f * f * (np.float32(3.0) - np.float32(2.0) * f)
    return out


def _split(x: ArrayLike) -> tuple[NDArray[np.int64], F32]:
    xf = np.asarray(x, dtype=np.float32)
    fl = np.floor(xf)
    return fl.astype(np.int64), _smooth(xf - fl)


def value_noise2(x: ArrayLike, y: ArrayLike, *, seed: ArrayLike = 0) -> F32:
    """Smooth value noise in [0, 1) on a unit lattice (bilinear, smoothstep weights)."""
    tab = _table()
    ix, tx = _split(x)
    iy, ty = _split(y)
    base = ix * _P1 + iy * _P2 + _seed_index(seed)
    v00 = tab[base & _MASK]
    v10 = tab[(base + _P1) & _MASK]
    v01 = tab[(base + _P2) & _MASK]
    v11 = tab[(base + (_P1 + _P2)) & _MASK]
    a = v00 + (v10 - v00) * tx
    b = v01 + (v11 - v01) * tx
    out: F32 = a + (b - a) * ty
    return out


def value_noise3(x: ArrayLike, y: ArrayLike, z: ArrayLike, *, seed: ArrayLike = 0) -> F32:
    """Smooth 3D value noise in [0, 1) on a unit lattice (trilinear, smoothstep weights)."""
    tab = _table()
    ix, tx = _split(x)
    iy, ty = _split(y)
    iz, tz = _split(z)
    base = ix * _P1 + iy * _P2 + iz * _P3 + _seed_index(seed)
    layers = []
    for dz in (0, _P3):
        v00 = tab[(base + dz) & _MASK]
        v10 = tab[(base + dz + _P1) & _MASK]
        v01 = tab[(base + dz + _P2) & _MASK]
        v11 = tab[(base + dz + _P1 + _P2) & _MASK]
        a = v00 + (v10 - v00) * tx
        b = v01 + (v11 - v01) * tx
        layers.append(a + (b - a) * ty)
    out: F32 = layers[0] + (layers[1] - layers[0]) * tz
    return out


def fbm2(
    x: ArrayLike, y: ArrayLike, *, seed: ArrayLike = 0, octaves: int = 3, gain: float = 0.5
) -> F32:
    """Fractal sum of 2D value noise, normalised to [0, 1); octave k has frequency 2**k."""
    xf = np.asarray(x, dtype=np.float32)
    yf = np.asarray(y, dtype=np.float32)
    s = np.asarray(seed, dtype=np.int64)
    total = np.zeros(np.broadcast(xf, yf).shape, dtype=np.float32)
    amp, norm, freq = 1.0, 0.0, 1.0
    for k in range(octaves):
        f = np.float32(freq)
        total += np.float32(amp) * value_noise2(xf * f, yf * f, seed=s + (101 * k + 7))
        norm += amp
        amp *= gain
        freq *= 2.0
    out: F32 = total / np.float32(norm)
    return out


def fbm3(
    x: ArrayLike,
    y: ArrayLike,
    z: ArrayLike,
    *,
    seed: ArrayLike = 0,
    octaves: int = 2,
    gain: float = 0.5,
) -> F32:
    """Fractal sum of 3D value noise, normalised to [0, 1)."""
    xf = np.asarray(x, dtype=np.float32)
    yf = np.asarray(y, dtype=np.float32)
    zf = np.asarray(z, dtype=np.float32)
    s = np.asarray(seed, dtype=np.int64)
    total = np.zeros(np.broadcast(xf, yf, zf).shape, dtype=np.float32)
    amp, norm, freq = 1.0, 0.0, 1.0
    for k in range(octaves):
        f = np.float32(freq)
        total += np.float32(amp) * value_noise3(xf * f, yf * f, zf * f, seed=s + (131 * k + 3))
        norm += amp
        amp *= gain
        freq *= 2.0
    out: F32 = total / np.float32(norm)
    return out
