"""Shared helpers of the synthetic-world tests: hand-built scenes in camera coordinates."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from pomona.core.camera import CameraIntrinsics
from pomona.synth import (
    Background,
    BranchSpec,
    FruitSpec,
    LeafSpec,
    Scene,
    Sensor,
    StemSpec,
    get_sensor,
    look_at,
    make_lighting,
)
from pomona.synth.scene import unit, vec3

POSE = look_at([0.0, 0.0, 1.0], [0.0, 1.0, 1.0])
"""Camera at 1 m height looking along world +y (camera x = world x, camera y = world −z)."""


def to_world(p_cam: Sequence[float]) -> tuple[float, float, float]:
    """A camera-frame point of :data:`POSE` in world coordinates."""
    return vec3(POSE.apply(np.asarray(p_cam, dtype=float)))


def dir_world(v_cam: Sequence[float]) -> tuple[float, float, float]:
    return unit(POSE.apply_to_vectors(np.asarray(v_cam, dtype=float)))


def small_sensor(name: str = "realsense-f200", width: int = 160, height: int = 120) -> Sensor:
    s = get_sensor(name)
    return replace(s, intrinsics=s.intrinsics.scaled(width=width, height=height))


def fruit_at(
    p_cam: Sequence[float],
    *,
    dp_mm: float = 60.0,
    de_mm: float = 70.0,
    axis_cam: Sequence[float] = (0.0, -1.0, 0.0),
    stem: bool = True,
) -> FruitSpec:
    a = dir_world(axis_cam)
    c = np.asarray(to_world(p_cam))
    st = (
        StemSpec(
            base_m=vec3(c + dp_mm / 2000 * np.asarray(a)),
            direction=a,
            length_m=0.02,
            radius_m=0.002,
        )
        if stem
        else None
    )
    return FruitSpec(
        center_m=vec3(c),
        polar_axis=a,
        diameter_polar_mm=dp_mm,
        diameter_equatorial_mm=de_mm,
        variety="gannan-navel-orange",
        albedo_rgb=(0.8, 0.3, 0.02),
        albedo_alt_rgb=(0.7, 0.4, 0.05),
        stem=st,
        texture_seed=7,
    )


def flat_leaf_at(p_cam: Sequence[float], *, length_m: float, width_m: float) -> LeafSpec:
    """An elliptic (γ = 0.5), flat leaf parallel to the image plane, midrib along camera x."""
    return LeafSpec(
        center_m=to_world(p_cam),
        normal=dir_world((0.0, 0.0, -1.0)),
        major_axis=dir_world((1.0, 0.0, 0.0)),
        length_m=length_m,
        width_m=width_m,
        shape_exponent=0.5,
        texture_seed=3,
    )


def make_scene(
    *,
    fruits: Sequence[FruitSpec] = (),
    leaves: Sequence[LeafSpec] = (),
    branches: Sequence[BranchSpec] = (),
    sensor: Sensor | None = None,
    lighting: str = "cloudy",
    seed: int = 0,
) -> Scene:
    return Scene(
        preset="test",
        seed=seed,
        sensor=sensor or small_sensor(),
        camera_pose=POSE,
        lighting=make_lighting(lighting, forward=(0, 1, 0), rng=np.random.default_rng(seed)),
        background=Background(far_point_m=(0.0, 6.0, 0.0), far_normal=(0.0, -1.0, 0.0)),
        fruits=tuple(fruits),
        leaves=tuple(leaves),
        branches=tuple(branches),
        frame_id="test",
    )


def backproject(intr: CameraIntrinsics, depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points of the masked pixels (pixel centres at integers, depth = z)."""
    v, u = np.nonzero(mask)
    z = depth[v, u].astype(np.float64)
    return np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], axis=1)


def spheroid_residual(
    points: np.ndarray, center: np.ndarray, axis: np.ndarray, dp_mm: float, de_mm: float
) -> np.ndarray:
    """Implicit function |M(p − c)|² − 1 of the true spheroid (0 on its surface)."""
    q = points - center
    along = q @ axis
    perp2 = np.einsum("ij,ij->i", q, q) - along**2
    return perp2 / (de_mm / 2000) ** 2 + along**2 / (dp_mm / 2000) ** 2 - 1.0


def ray_spheroid_depth(
    intr: CameraIntrinsics,
    u: np.ndarray,
    v: np.ndarray,
    center: np.ndarray,
    axis: np.ndarray,
    dp_mm: float,
    de_mm: float,
) -> np.ndarray:
    """Depth z of the first intersection of pixel rays with the spheroid (NaN if none):
    an independent solution of the quadratic, for checking the renderer."""
    d = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, float)], 1)
    re, rp = de_mm / 2000, dp_mm / 2000
    k = 1 / rp**2 - 1 / re**2
    da = d @ axis
    ca = center @ axis
    a = np.einsum("ij,ij->i", d, d) / re**2 + k * da**2
    b = -2 * ((d @ center) / re**2 + k * da * ca)
    c = center @ center / re**2 + k * ca**2 - 1
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore"):
        return np.where(disc >= 0, (-b - np.sqrt(disc)) / (2 * a), np.nan)


@pytest.fixture
def helpers() -> Any:
    """The helper functions of this module (tests import nothing from each other)."""

    class _H:
        pose = POSE
        to_world: Callable[..., Any] = staticmethod(to_world)
        dir_world: Callable[..., Any] = staticmethod(dir_world)
        small_sensor: Callable[..., Any] = staticmethod(small_sensor)
        fruit_at: Callable[..., Any] = staticmethod(fruit_at)
        flat_leaf_at: Callable[..., Any] = staticmethod(flat_leaf_at)
        make_scene: Callable[..., Any] = staticmethod(make_scene)
        backproject: Callable[..., Any] = staticmethod(backproject)
        spheroid_residual: Callable[..., Any] = staticmethod(spheroid_residual)
        ray_spheroid_depth: Callable[..., Any] = staticmethod(ray_spheroid_depth)

    return _H
