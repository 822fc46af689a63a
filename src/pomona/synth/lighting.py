"""Lighting presets: 002's sunny front-lit / sunny back-lit / cloudy, 000's lamp-lit and dark.

002 Table 1 evaluates six conditions — sunny front-lighting, sunny back-lighting and cloudy day,
each with partial occlusion (P) or without (N): SFP, SFN, SBP, SBN, CP, CN. The illumination half of
a condition is a :class:`~pomona.synth.scene.Lighting` preset below; the occlusion half is chosen by
the layout (:data:`CONDITIONS_002`). 000 §4.2.3 compares an incandescent lamp ("light") with no
light at all ("dark"): the active depth and IR channels do not change, the colour image goes black
apart from sensor noise.

Radiometry is deliberately simple and relative: a Lambertian surface of albedo ρ facing the sun
has radiance ρ·(sun + ambient); the camera maps ``exposure × radiance`` to [0, 1] and applies an
sRGB-like gamma.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pomona.errors import InputError
from pomona.synth.scene import Lighting, unit, vec3

__all__ = ["CONDITIONS_002", "LIGHTING_PRESETS", "make_lighting"]

LIGHTING_PRESETS: dict[str, str] = {
    "sunny-front": "clear sky, sun behind the camera (002 'sunny front-lighting')",
    "sunny-back": "clear sky, sun behind the trees facing the camera (002 'sunny back-lighting')",
    "cloudy": "overcast: diffuse light, soft shadows, low contrast (002 'cloudy day')",
    "lamp": "indoor incandescent lamp near the camera (000 'light' experiments)",
    "dark": "no light: colour is sensor noise only; depth and IR unchanged (000 'dark')",
}
"""Lighting preset names and what they reproduce."""

CONDITIONS_002: dict[str, tuple[str, bool]] = {
    "SFP": ("sunny-front", True),
    "SFN": ("sunny-front", False),
    "SBP": ("sunny-back", True),
    "SBN": ("sunny-back", False),
    "CP": ("cloudy", True),
    "CN": ("cloudy", False),
}
"""002 Table 1 conditions: code → (lighting preset, partial occlusion?)."""


def _direction(forward: np.ndarray, azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """World direction at ``azimuth`` (degrees, from the horizontal ``forward``, positive to the
    left) and ``elevation`` above the horizon."""
    f = np.array([forward[0], forward[1], 0.0])
    f /= np.linalg.norm(f)
    left = np.array([-f[1], f[0], 0.0])
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    d = math.cos(el) * (math.cos(az) * f + math.sin(az) * left) + np.array([0, 0, math.sin(el)])
    out: np.ndarray = d / np.linalg.norm(d)
    return out


def make_lighting(name: str, *, forward: ArrayLike, rng: np.random.Generator) -> Lighting:
    """A lighting preset for a camera looking along world ``forward``, with its free parameters
    (sun azimuth/elevation, intensity jitter) drawn from ``rng``."""
    fwd = np.asarray(forward, dtype=np.float64)
    if abs(fwd[0]) + abs(fwd[1]) < 1e-9:
        fwd = np.array([0.0, 1.0, 0.0])
    jitter = float(rng.uniform(0.92, 1.08))
    if name == "sunny-front":
        sun = _direction(-fwd, rng.uniform(-40, 40), rng.uniform(25, 60))
        return Lighting(
            name=name,
            sun_direction=unit(sun),
            sun_rgb=vec3(np.array([1.0, 0.96, 0.88]) * 1.05 * jitter),
            ambient_rgb=(0.20, 0.24, 0.32),
            sky_zenith_rgb=(0.22, 0.42, 0.85),
            sky_horizon_rgb=(0.62, 0.74, 0.90),
            sun_glow=0.25,
            exposure=0.85,
        )
    if name == "sunny-back":
        sun = _direction(fwd, rng.uniform(-30, 30), rng.uniform(18, 42))
        return Lighting(
            name=name,
            sun_direction=unit(sun),
            sun_rgb=vec3(np.array([1.0, 0.95, 0.85]) * 1.1 * jitter),
            ambient_rgb=(0.26, 0.29, 0.34),
            sky_zenith_rgb=(0.45, 0.62, 0.92),
            sky_horizon_rgb=(0.92, 0.93, 0.95),
            sun_glow=2.2,
            exposure=1.25,
        )
    if name == "cloudy":
        sun = _direction(fwd, rng.uniform(-90, 90), rng.uniform(45, 80))
        return Lighting(
            name=name,
            sun_direction=unit(sun),
            sun_rgb=vec3(np.array([0.16, 0.16, 0.17]) * jitter),
            ambient_rgb=vec3(np.array([0.62, 0.64, 0.68]) * jitter),
            sky_zenith_rgb=(0.66, 0.68, 0.72),
            sky_horizon_rgb=(0.80, 0.81, 0.83),
            sun_glow=0.0,
            exposure=1.15,
        )
    if name == "lamp":
        sun = _direction(-fwd, rng.uniform(-35, 35), rng.uniform(15, 40))
        return Lighting(
            name=name,
            sun_direction=unit(sun),
            sun_rgb=vec3(np.array([1.0, 0.80, 0.55]) * 1.1 * jitter),
            ambient_rgb=(0.10, 0.095, 0.085),
            sky_zenith_rgb=(0.10, 0.095, 0.09),
            sky_horizon_rgb=(0.16, 0.15, 0.13),
            sun_glow=0.0,
            exposure=1.2,
        )
    if name == "dark":
        sun = _direction(-fwd, rng.uniform(-35, 35), rng.uniform(15, 40))
        return Lighting(
            name=name,
            sun_direction=unit(sun),
            sun_rgb=(0.0, 0.0, 0.0),
            ambient_rgb=(0.006, 0.006, 0.007),
            sky_zenith_rgb=(0.004, 0.004, 0.005),
            sky_horizon_rgb=(0.005, 0.005, 0.006),
            sun_glow=0.0,
            exposure=1.0,
            shadows=False,
        )
    raise InputError("lighting", f"one of {sorted(LIGHTING_PRESETS)}", repr(name))
