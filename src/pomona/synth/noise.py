"""Sensor artefacts: depth noise, quantisation, holes and dropout; IR intensity; colour noise.

Every function takes its own ``numpy.random.Generator``; the renderer gives depth, IR and colour
separate streams derived from the scene seed, so changing the lighting (say, to ``"dark"``)
changes the colour image only — depth and IR stay bit-identical, as with 000's active sensor.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.synth.sensors import Sensor

__all__ = ["color_sensor", "depth_sensor", "ir_sensor", "second_view_occlusion"]

F64 = NDArray[np.float64]


def second_view_occlusion(z_m: F64, *, f_px: float, baseline_m: float) -> NDArray[np.bool_]:
    """Pixels that a second view ``baseline_m`` to the right (+x) cannot see.

    With disparity ``d = f·B/z`` a pixel at column u appears at ``u − d`` in the second view; it is
    hidden there when some pixel to its right lands at or left of it (that pixel is nearer).
    ``z_m`` is inf/NaN where there is no surface (disparity 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        disp = np.where(np.isfinite(z_m) & (z_m > 0), f_px * baseline_m / z_m, 0.0)
    h, w = z_m.shape
    xr = np.arange(w, dtype=np.float64)[None, :] - disp
    run_min = np.minimum.accumulate(xr[:, ::-1], axis=1)[:, ::-1]
    nxt = np.full((h, w), np.inf)
    nxt[:, :-1] = run_min[:, 1:]
    occluded: NDArray[np.bool_] = nxt < xr - 1.0
    return occluded


def _blobs(shape: tuple[int, int], rng: np.random.Generator, scale_px: float) -> F64:
    """A smooth random field in [0, 1) with features of about ``scale_px`` pixels (uniform noise
    on a coarse grid, bilinearly upsampled)."""
    h, w = shape
    gh = max(2, int(np.ceil(h / scale_px)) + 1)
    gw = max(2, int(np.ceil(w / scale_px)) + 1)
    coarse = rng.random((gh, gw), dtype=np.float32)
    fine = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    out: F64 = fine.astype(np.float64)
    return out


def depth_sensor(
    z_true_m: F64,
    cos_view: F64,
    sensor: Sensor,
    rng: np.random.Generator,
    *,
    noise: bool = True,
) -> NDArray[np.float32]:
    """The sensor's depth image from the true z-depth.

    Args:
        z_true_m: (H, W) true depth, inf or NaN where no surface.
        cos_view: (H, W) |cos| of the angle between the surface normal and the viewing ray.
        sensor: noise model and range.
        rng: random stream of the depth channel.
        noise: False gives the ideal depth (still NaN outside the range and the depth FOV).

    Returns:
        (H, W) float32 metres, NaN invalid.
    """
    z = np.where(np.isfinite(z_true_m), z_true_m, np.nan)
    h, w = z.shape
    k = sensor.intrinsics
    if noise:
        sigma = sensor.sigma_m(np.nan_to_num(z, nan=0.0))
        z = z + rng.standard_normal((h, w)) * sigma
        if sensor.depth_unit_m > 0:
            z = np.round(z / sensor.depth_unit_m) * sensor.depth_unit_m
        invalid = np.zeros((h, w), dtype=bool)
        # holes at depth discontinuities
        zt = np.where(np.isfinite(z_true_m), z_true_m, 1e3).astype(np.float32)
        kernel = np.ones((3, 3), np.uint8)
        jump = cv2.dilate(zt, kernel) - cv2.erode(zt, kernel)
        near = np.minimum(zt, 1e3)
        edge = jump > np.maximum(sensor.edge_jump_m, 0.02 * near)
        if sensor.edge_hole_width_px > 1:
            size = 2 * sensor.edge_hole_width_px - 1
            edge = cv2.dilate(edge.astype(np.uint8), np.ones((size, size), np.uint8)) > 0
        blobs = _blobs((h, w), rng, 2.5)
        invalid |= edge & (blobs < sensor.edge_hole_fraction)
        # grazing angles: certain above the limit, a 5° random ramp below it
        ang = np.degrees(np.arccos(np.clip(cos_view, 0.0, 1.0)))
        ramp = np.clip((ang - (sensor.grazing_max_deg - 5.0)) / 5.0, 0.0, 1.0)
        invalid |= rng.random((h, w)) < ramp
        # speckle dropout
        if sensor.dropout_fraction > 0:
            invalid |= rng.random((h, w)) < sensor.dropout_fraction
        # the second view of the sensor (right imager / projector / colour camera) is occluded
        if sensor.shadow_baseline_m > 0:
            invalid |= second_view_occlusion(
                z_true_m, f_px=k.fx, baseline_m=sensor.shadow_baseline_m
            )
        z = np.where(invalid, np.nan, z)
    if sensor.depth_fov_deg is not None:
        hx = math.tan(math.radians(sensor.depth_fov_deg[0]) / 2)
        hy = math.tan(math.radians(sensor.depth_fov_deg[1]) / 2)
        xn = np.abs((np.arange(w) - k.cx) / k.fx)[None, :]
        yn = np.abs((np.arange(h) - k.cy) / k.fy)[:, None]
        z = np.where((xn <= hx) & (yn <= hy), z, np.nan)
    with np.errstate(invalid="ignore"):
        z = np.where((z >= sensor.depth_min_m) & (z <= sensor.depth_max_m), z, np.nan)
    return z.astype(np.float32)


def ir_sensor(
    range_m: F64,
    cos_view: F64,
    albedo_ir: F64,
    sensor: Sensor,
    rng: np.random.Generator,
    *,
    noise: bool = True,
) -> NDArray[np.uint16]:
    """Active IR intensity ``gain · albedo · cosθ / r²`` from an emitter at the camera (r = ray
    length), with relative Gaussian noise; independent of sun and darkness. uint16 counts."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(np.isfinite(range_m) & (range_m > 0), range_m**2, np.inf)
        ir = sensor.ir_gain * albedo_ir * np.clip(cos_view, 0.0, 1.0) / r2
    ir = np.nan_to_num(ir, nan=0.0, posinf=0.0)
    if noise:
        ir = ir * (1.0 + sensor.ir_noise_rel * rng.standard_normal(ir.shape)) + 4.0 * rng.random(
            ir.shape
        )
    return np.clip(np.round(ir), 0, 65535).astype(np.uint16)


def color_sensor(
    radiance: F64,
    sensor: Sensor,
    rng: np.random.Generator,
    *,
    exposure: float,
    noise: bool = True,
    blur_sigma_px: float = 0.6,
) -> NDArray[np.uint8]:
    """Camera response: optics blur and vignetting, exposure, shot + read noise, gamma, 8 bits."""
    h, w = radiance.shape[:2]
    img: NDArray[np.float32] = radiance.astype(np.float32) * np.float32(exposure)
    if blur_sigma_px > 0:
        img = np.asarray(
            cv2.GaussianBlur(img, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REFLECT),
            dtype=np.float32,
        )
    k = sensor.intrinsics
    xn = ((np.arange(w) - k.cx) / k.fx)[None, :]
    yn = ((np.arange(h) - k.cy) / k.fy)[:, None]
    vignette = (1.0 / (1.0 + xn**2 + yn**2)) ** 0.6  # a mild cos⁴-like falloff
    img = img * vignette[..., None].astype(np.float32)
    img = np.clip(img, 0.0, 1.0)
    if noise:
        var = sensor.color_read_noise**2 + sensor.color_shot_noise * img
        img = img + np.sqrt(var) * rng.standard_normal(img.shape).astype(np.float32)
        img = np.clip(img, 0.0, 1.0)
    encoded = np.power(img, 1.0 / 2.2)
    out: NDArray[np.uint8] = np.clip(np.round(encoded * 255.0), 0, 255).astype(np.uint8)
    return out
