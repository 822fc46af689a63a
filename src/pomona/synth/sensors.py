"""Sensor models of the synthetic world: intrinsics, depth range, depth noise, IR.

Each :class:`Sensor` renders all of its channels (colour, depth, IR) with one set of intrinsics:
for RGB-D cameras these are the *colour* camera's, and depth is registered to colour, as the
RealSense ``align_to(color)`` and the Azure Kinect ``depth_image_to_color_camera`` outputs that the
seeds used (003 §2.1 "color-aligned depth images", 001 §3.2). The depth camera's own geometry
appears only through its artefacts: its field of view (Azure Kinect), and the band of invalid
pixels beside foreground objects where the second view of the depth sensor (the right IR imager
of a D435, the projector of a structured-light camera, the colour camera after registration) is
occluded (``shadow_baseline_m``).

Depth error model (per pixel, metres, z = true depth in metres):

    σ(z) = a + b·z + c·z²   with a, b, c = sigma_const_mm, sigma_linear_mm_per_m,
                            sigma_quadratic_mm_per_m2 (in mm), then × 1e-3

then rounding to ``depth_unit_m``, holes at depth discontinuities, dropout at grazing angles,
random dropout, NaN outside ``[depth_min_m, depth_max_m]`` (see :mod:`pomona.synth.noise`).

Figures and their sources are given next to each preset; where no source gives a figure it is
marked *assumed* and chosen to look like the sensor's published images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pomona.core.camera import CameraIntrinsics
from pomona.errors import InputError

__all__ = ["SENSORS", "Sensor", "get_sensor"]


def _from_hfov(width: int, height: int, hfov_deg: float, name: str) -> CameraIntrinsics:
    """Square pixels, centred principal point, fx from the horizontal FOV (the same nominal model
    as :data:`pomona.io.calibration.PRESET_INTRINSICS`)."""
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    return CameraIntrinsics(f, f, (width - 1) / 2, (height - 1) / 2, width, height, name=name)


@dataclass(frozen=True, slots=True)
class Sensor:
    """A camera and its depth/IR model.

    Args:
        name: preset name.
        intrinsics: the camera of every rendered channel (colour; depth registered to it).
        kind: ``"rgbd"`` (colour + depth + IR) or ``"stereo"`` (a rectified parallel pair of
            colour cameras with ``stereo_baseline_m``; no depth channel).
        depth_min_m, depth_max_m: valid depth range; outside it depth is NaN.
        sigma_const_mm, sigma_linear_mm_per_m, sigma_quadratic_mm_per_m2: σ(z) = a + b·z + c·z².
        depth_unit_m: quantisation step of the depth output.
        edge_jump_m: a depth step larger than this (or than 2 % of the depth) between neighbours
            is an edge; ``edge_hole_fraction`` of edge pixels (in blobs) become holes, within
            ``edge_hole_width_px`` of the edge.
        grazing_max_deg: surfaces seen at more than this angle from their normal drop out (a 5°
            ramp below it drops out at random).
        dropout_fraction: fraction of pixels dropped at random (speckle).
        shadow_baseline_m: offset (+x) of the depth sensor's second view; background pixels that
            view cannot see (left of foreground objects) are invalid. 0 for none.
        depth_fov_deg: (horizontal, vertical) FOV of the depth camera when it is narrower than the
            colour camera's; registered depth is NaN outside it. None: not narrower.
        has_depth, has_ir: which channels the sensor gives.
        ir_gain: IR counts for albedo 1 facing the emitter at 1 m (∝ cosθ / z²).
        ir_noise_rel: relative Gaussian noise of the IR image.
        stereo_baseline_m: baseline of a stereo rig (kind ``"stereo"``).
        color_read_noise, color_shot_noise: colour sensor noise in linear units: σ² = r² + s·v.
        source: where the figures come from (one line).
    """

    name: str
    intrinsics: CameraIntrinsics
    kind: Literal["rgbd", "stereo"] = "rgbd"
    depth_min_m: float = 0.3
    depth_max_m: float = 3.0
    sigma_const_mm: float = 0.5
    sigma_linear_mm_per_m: float = 0.0
    sigma_quadratic_mm_per_m2: float = 0.0
    depth_unit_m: float = 0.001
    edge_jump_m: float = 0.03
    edge_hole_fraction: float = 0.5
    edge_hole_width_px: int = 1
    grazing_max_deg: float = 80.0
    dropout_fraction: float = 0.001
    shadow_baseline_m: float = 0.0
    depth_fov_deg: tuple[float, float] | None = None
    has_depth: bool = True
    has_ir: bool = True
    ir_gain: float = 1000.0
    ir_noise_rel: float = 0.03
    stereo_baseline_m: float | None = None
    color_read_noise: float = 0.003
    color_shot_noise: float = 0.0006
    source: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("rgbd", "stereo"):
            raise InputError("Sensor.kind", "'rgbd' or 'stereo'", repr(self.kind))
        if not 0 < self.depth_min_m < self.depth_max_m:
            raise InputError(
                "Sensor depth range",
                "0 < depth_min_m < depth_max_m",
                f"{self.depth_min_m}..{self.depth_max_m}",
            )
        if self.kind == "stereo" and not (self.stereo_baseline_m and self.stereo_baseline_m > 0):
            raise InputError("Sensor.stereo_baseline_m", "a baseline > 0 for a stereo rig", "none")

    def sigma_m(self, z_m: ArrayLike) -> NDArray[np.float64]:
        """Standard deviation of the depth error at depth ``z_m`` (metres)."""
        z = np.asarray(z_m, dtype=np.float64)
        out: NDArray[np.float64] = 1e-3 * (
            self.sigma_const_mm
            + self.sigma_linear_mm_per_m * z
            + self.sigma_quadratic_mm_per_m2 * z**2
        )
        return out

    def scaled(self, scale: float) -> Sensor:
        """The same sensor with images ``scale`` times the native size (for fast tests)."""
        if not (math.isfinite(scale) and 0 < scale <= 4):
            raise InputError("resolution_scale", "a number in (0, 4]", repr(scale))
        if scale == 1.0:
            return self
        k = self.intrinsics
        w = max(8, round(k.width * scale))
        h = max(8, round(k.height * scale))
        return replace(self, intrinsics=k.scaled(width=w, height=h))

    @property
    def resolution_wh(self) -> tuple[int, int]:
        return self.intrinsics.resolution_wh


# -------------------------------------------------------------------------------------------------
# Presets. Intrinsics follow the nominal values in pomona.io.calibration (same figures, kept here so
# that the renderer does not depend on the io package).
# -------------------------------------------------------------------------------------------------
_F200 = Sensor(
    name="realsense-f200",
    # 640×480 depth/IR (000 Table 1), HFOV 73° (F200 datasheet, 73°×59°): fx ≈ 432.4 px.
    intrinsics=_from_hfov(640, 480, 73.0, "realsense-f200"),
    # 000 Table 1 gives 200–1200 mm; 000 §2.2 measured stable depth from 160 mm, and its close-shot
    # range gate is 160–700 mm, so the minimum is 0.16 m.
    depth_min_m=0.16,
    depth_max_m=1.2,
    # Coded-light triangulation: error ∝ z². Assumed 0.5 mm + 2 mm·z² (≈ 0.6 mm at 0.2 m, 1.5 mm at
    # 0.7 m), in line with 000 §2.2 ("noise and jump error small" at 160–700 mm).
    sigma_const_mm=0.5,
    sigma_quadratic_mm_per_m2=2.0,
    depth_unit_m=0.001,  # 000 §2.2 reads the depth as ushort millimetres
    edge_jump_m=0.02,
    edge_hole_fraction=0.5,
    edge_hole_width_px=1,
    grazing_max_deg=78.0,
    dropout_fraction=0.0005,
    shadow_baseline_m=0.03,  # assumed projector–IR-camera offset (structured-light shadow)
    ir_gain=1200.0,
    source="000 Table 1 & §2.2 (range, resolution, mm depth); F200 datasheet FOV; noise assumed",
)

_D435_COMMON = {
    # Ideal range 0.3–3 m (003 §2.1; D400 datasheet).
    "depth_min_m": 0.3,
    "depth_max_m": 3.0,
    # Stereo depth RMS error = z²·s / (f·B) (Intel, "Tuning depth cameras for best performance",
    # D400 white paper): s = 0.08 px subpixel, B = 50 mm, f = 674 px (1280×720 depth, 87° HFOV):
    # c = 0.08 / (674 · 0.050 m) = 2.4 mm/m² (≈ 5.3 mm at 1.5 m); 0.5 mm floor assumed.
    "sigma_const_mm": 0.5,
    "sigma_quadratic_mm_per_m2": 2.4,
    "depth_unit_m": 0.001,  # default RealSense depth unit
    "edge_jump_m": 0.03,
    "edge_hole_fraction": 0.45,
    "edge_hole_width_px": 1,
    "grazing_max_deg": 80.0,
    "dropout_fraction": 0.002,
    # Depth is referenced to the left IR imager; the right imager is 50 mm to its right (D400
    # datasheet), so background just left of foreground objects is invalid.
    "shadow_baseline_m": 0.05,
    "ir_gain": 9000.0,
}

_D435_720 = Sensor(
    name="realsense-d435-720p",
    # Colour camera at 1280×720 (003's acquisition resolution), HFOV 69° (datasheet, 003 §2.1):
    # fx ≈ 931.2 px; depth aligned to colour.
    intrinsics=_from_hfov(1280, 720, 69.0, "realsense-d435-720p"),
    source="003 §2.1 (1280×720, 69°×42° colour, 0.3–3 m, colour-aligned depth); Intel D400 "
    "white paper RMS formula",
    **_D435_COMMON,  # type: ignore[arg-type]
)
_D435_1080 = Sensor(
    name="realsense-d435-1080p",
    # Colour 1920×1080, HFOV 69°: fx ≈ 1396.8 px; depth aligned (upsampled) to colour.
    intrinsics=_from_hfov(1920, 1080, 69.0, "realsense-d435-1080p"),
    source="D435 colour 1920×1080 (003 §2.1), depth registered to colour; noise as 720p",
    **{**_D435_COMMON, "edge_hole_width_px": 2},  # type: ignore[arg-type]
)
_D435I_480 = Sensor(
    name="realsense-d435i-480p",
    # D435/D435i colour 640×480 (001 aligns a D435i's colour and depth): the central 960×720 of
    # the 1280×720 image scaled by 2/3, so fx = 931.2 · 2/3 ≈ 620.8 px (HFOV ≈ 54.5°).
    intrinsics=CameraIntrinsics(
        931.2 * 2 / 3, 931.2 * 2 / 3, 319.5, 239.5, 640, 480, name="realsense-d435i-480p"
    ),
    source="D435i colour 640×480 (crop of the 69° colour camera), aligned depth; noise as D435",
    **_D435_COMMON,  # type: ignore[arg-type]
)
_D435_DEPTH = Sensor(
    name="realsense-d435-depth-720p",
    # The depth imager itself: 1280×720, HFOV 87° (datasheet): fx ≈ 674.4 px; colour aligned to it.
    intrinsics=_from_hfov(1280, 720, 87.0, "realsense-d435-depth-720p"),
    source="D435 depth 1280×720, 87°×58° (003 §2.1); colour registered to depth",
    **_D435_COMMON,  # type: ignore[arg-type]
)
_AZURE = Sensor(
    name="azure-kinect-1080p",
    # Colour 1920×1080 with fx = fy = 1040 px, the nominal of pomona.io.calibration
    # ("azure-kinect-1080p-nominal", from the ak-apple-rgbd tool's defaults).
    intrinsics=CameraIntrinsics(
        1040.0, 1040.0, 959.5, 539.5, 1920, 1080, name="azure-kinect-1080p"
    ),
    # NFOV unbinned mode: 0.5–3.86 m, FOV 75°×65° (Azure Kinect DK hardware specification).
    depth_min_m=0.5,
    depth_max_m=3.86,
    depth_fov_deg=(75.0, 65.0),
    # ToF: random error σ ≤ 17 mm (spec); on foliage-like targets ≈ 1–3 mm at 1–2.5 m (measured in
    # Tölgyessy et al. 2021, "Evaluation of the Azure Kinect…"): σ = 1 mm + 1.2 mm/m · z (assumed
    # linear, as ToF noise grows with 1/√signal ∝ z).
    sigma_const_mm=1.0,
    sigma_linear_mm_per_m=1.2,
    depth_unit_m=0.001,  # Azure Kinect depth is uint16 millimetres
    # ToF invalidates mixed pixels at edges ("flying pixels" filtered by the SDK).
    edge_jump_m=0.04,
    edge_hole_fraction=0.7,
    edge_hole_width_px=2,
    grazing_max_deg=82.0,
    dropout_fraction=0.001,
    # Registered depth: the colour camera sits ≈ 32 mm from the depth camera (assumed), which
    # leaves occlusion holes beside foreground objects after registration.
    shadow_baseline_m=0.032,
    ir_gain=6000.0,
    source="Azure Kinect DK hardware spec (NFOV 0.5–3.86 m, 75°×65°, σ ≤ 17 mm); fx from "
    "pomona.io.calibration nominal; noise per Tölgyessy et al. 2021 (approximate)",
)
_CCD_STEREO = Sensor(
    name="ccd-stereo-1280x960",
    # 002 §II: two parallel MV-VD120SC CCD cameras, 1280×960, 6 mm lenses, 200 mm baseline. Pixel
    # pitch 3.75 µm (a 1/3" 1.2 MP CCD; not given in 002): fx = 6 mm / 3.75 µm = 1600 px.
    intrinsics=CameraIntrinsics(
        1600.0, 1600.0, 639.5, 479.5, 1280, 960, name="ccd-stereo-1280x960"
    ),
    kind="stereo",
    depth_min_m=0.3,  # 002 localisation experiments: 300–1600 mm
    depth_max_m=20.0,
    has_depth=False,
    has_ir=False,
    stereo_baseline_m=0.200,
    color_read_noise=0.004,
    color_shot_noise=0.0008,
    source="002 §II (1280×960 CCD, 6 mm, 200 mm parallel baseline); 3.75 µm pitch assumed",
)

SENSORS: dict[str, Sensor] = {
    s.name: s for s in (_F200, _D435_720, _D435_1080, _D435I_480, _D435_DEPTH, _AZURE, _CCD_STEREO)
}
"""Sensor presets by name."""


def get_sensor(name: str | Sensor) -> Sensor:
    """A preset by name (a :class:`Sensor` is returned unchanged)."""
    if isinstance(name, Sensor):
        return name
    try:
        return SENSORS[name]
    except (KeyError, TypeError):
        raise InputError("sensor", f"one of {sorted(SENSORS)}", repr(name)) from None
