"""Parameters of the stereo localisation (002), one frozen object."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pomona.errors import InputError

__all__ = ["StereoParams"]


@dataclass(frozen=True, slots=True, kw_only=True)
class StereoParams:
    """How :func:`pomona.stereo.localise_pair` matches and triangulates.

    Attributes:
        template: ``"zoom"`` — the window-zooming label (002 Algorithm 1); ``"box"`` — the raw
            recognition box (002's "previous method", Table 2 right-hand columns).
        target: pixels counted as target by window zooming (``"union"``: all fruit, 002;
            ``"instance"``: only the box's own fruit).
        ncc_threshold: minimum NCC (eq. 1) of an accepted match (002's "preset threshold"; the
            paper gives no value).
        min_depth_m, max_depth_m: the depth range searched; with the rig this is the disparity
            range ``fx·B/max .. fx·B/min``.
        require_right_detection: the matched window's centre must lie on a fruit recognised in
            the right image (002: "if there were no fruits … in the right image … ignored").
        right_box_tol_px: tolerance of that test (pixels around each right box).
        ordering: enforce 002's ordering constraint (and one left fruit per right fruit).
        subpixel: parabola refinement of the disparity (not in 002; measured in the eval).
        lr_check: left–right consistency check (not in 002). Off by default: measured on the
            synthetic Table 2 scenes it rejected more correct matches than wrong ones (pooled
            success 59.9 % with it vs 72.4 % without, 352 targets, docs/stereo.md).
        lr_tol_px: largest disagreement of the backward search accepted by ``lr_check``.
        surface_to_centre: the fruit centre lies this many radii behind the triangulated
            feature point, along the viewing ray. Default (None): 0 for plain NCC — measured on
            synthetic pairs, the NCC peak of a label holding the whole fruit locks onto its
            silhouette, which lies at the depth of the centre (|d − d_centre| < 0.5 px); the
            mask-restricted refinement measured the same (2/3 of a radius, the sphere's mean
            surface offset, over-corrected by ~24 mm on unoccluded scenes).
        masked_refine: refine the disparity by eq. 1 over the fruit's own mask pixels only,
            ±``masked_radius_px`` around the NCC peak (not in 002: occluding leaves and the
            background stop voting).
        masked_ncc: score eq. 1 over the fruit's own mask pixels inside the template only
            (:func:`pomona.stereo.ncc.masked_ncc_row_scores`), over the whole searched range
            (not in 002; needs detections with masks, otherwise eq. 1 as printed).
        centre_model: how ``center_m`` is obtained from the match. ``"offset"``: the feature
            point (002's label centre at the matched disparity) moved ``surface_to_centre``
            radii along its ray (default 0: 002's feature point itself). ``"sphere"``: the
            fruit's mask re-matched around the NCC peak by a spheroid model of the fruit
            (:mod:`pomona.stereo.sphere`); the centre is the mask's enclosing-circle centre at
            the model's centre disparity (not in 002; needs masks, else ``"offset"``).
            ``"silhouette"``: the centre from the fruit's silhouette ellipses in both images
            (:mod:`pomona.stereo.silhouette`: no shape prior, partial outlines; not in 002;
            needs left and right masks, else per fruit ``"sphere"``) — the measured best
            (docs/stereo.md).
        sphere_depth_ratio: κ of the spheroid model (depth semi-axis / image radius).
        prefilter_sigma_px: Gaussian σ (px) applied to both grey images before the NCC search
            (not in 002; 0: off). Independent sensor noise lowers eq. 1 on low-contrast
            (backlit) fruit below the threshold; smoothing raises it. The sphere model still
            reads the unfiltered images.
        contrast: contrast normalisation of both grey images before the NCC search (not in
            002; after ``prefilter_sigma_px``): ``"clahe"`` (``cv2.createCLAHE``, clip 2, 8×8
            tiles: local histogram equalisation lifts backlit, low-contrast fruit texture) or
            ``"gradient"`` (Sobel gradient magnitude: NCC of edges, insensitive to the
            brightness differences of the two views); ``"none"``: 002.
        pyramid: coarse-to-fine search (not in 002; for speed): eq. 1 over the allowed range on
            a pair downsampled 2^k times (k <= 3, the template's short side staying
            >= ``pyramid_min_px``), then at full resolution over ±(2^k + 2) px of the peak.
        silhouette_accept_ncc: a second acceptance route (not in 002; None: off): a peak below
            ``ncc_threshold`` but at least this is accepted when the fruit's silhouette
            ellipses in both images agree at its disparity (the right fruit under the shifted
            left mask; semi-axes within ``silhouette_axis_tol``, silhouette disparity within
            ``silhouette_disparity_tol_radii`` semi-minor axes of the peak's). Needs masks in
            both images.
    """

    template: Literal["zoom", "box"] = "zoom"
    target: Literal["union", "instance"] = "union"
    ncc_threshold: float = 0.5
    min_depth_m: float = 0.25
    max_depth_m: float = 3.0
    require_right_detection: bool = True
    right_box_tol_px: float = 4.0
    ordering: bool = True
    subpixel: bool = True
    lr_check: bool = False
    lr_tol_px: float = 2.0
    surface_to_centre: float | None = None
    masked_refine: bool = False
    masked_ncc: bool = False
    centre_model: Literal["offset", "sphere", "silhouette"] = "offset"
    sphere_depth_ratio: float = 0.8
    prefilter_sigma_px: float = 0.0
    contrast: Literal["none", "clahe", "gradient"] = "none"
    masked_radius_px: int = 6
    pyramid: bool = False
    pyramid_min_px: int = 12
    silhouette_accept_ncc: float | None = None
    silhouette_axis_tol: float = 0.1
    silhouette_disparity_tol_radii: float = 0.5

    def __post_init__(self) -> None:
        if self.template not in ("zoom", "box"):
            raise InputError("StereoParams.template", "'zoom' or 'box'", repr(self.template))
        if self.target not in ("union", "instance"):
            raise InputError("StereoParams.target", "'union' or 'instance'", repr(self.target))
        if not -1.0 <= float(self.ncc_threshold) <= 1.0:
            raise InputError(
                "StereoParams.ncc_threshold", "a number in [-1, 1]", repr(self.ncc_threshold)
            )
        if not 0 < float(self.min_depth_m) < float(self.max_depth_m):
            raise InputError(
                "StereoParams.min_depth_m/max_depth_m",
                "0 < min_depth_m < max_depth_m",
                f"{self.min_depth_m}, {self.max_depth_m}",
            )
        if self.centre_model not in ("offset", "sphere", "silhouette"):
            raise InputError(
                "StereoParams.centre_model",
                "'offset', 'sphere' or 'silhouette'",
                repr(self.centre_model),
            )
        if not 0 < float(self.sphere_depth_ratio) <= 2:
            raise InputError(
                "StereoParams.sphere_depth_ratio",
                "a number in (0, 2]",
                repr(self.sphere_depth_ratio),
            )
        if not 0 <= float(self.prefilter_sigma_px) <= 20:
            raise InputError(
                "StereoParams.prefilter_sigma_px",
                "a number in [0, 20]",
                repr(self.prefilter_sigma_px),
            )
        if self.contrast not in ("none", "clahe", "gradient"):
            raise InputError(
                "StereoParams.contrast", "'none', 'clahe' or 'gradient'", repr(self.contrast)
            )
        if self.silhouette_accept_ncc is not None and not (
            -1.0 <= float(self.silhouette_accept_ncc) <= float(self.ncc_threshold)
        ):
            raise InputError(
                "StereoParams.silhouette_accept_ncc",
                "None or a number in [-1, ncc_threshold]",
                repr(self.silhouette_accept_ncc),
            )
        if float(self.lr_tol_px) < 0 or float(self.right_box_tol_px) < 0:
            raise InputError("StereoParams tolerances", "numbers >= 0", "a negative tolerance")

    @property
    def centre_offset_radii(self) -> float:
        """The resolved ``surface_to_centre``."""
        if self.surface_to_centre is not None:
            return float(self.surface_to_centre)
        return 0.0

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StereoParams:
        """From a config mapping; unknown keys are refused."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError("stereo params", f"keys among {sorted(known)}", str(unknown))
        return cls(**data)

    def replace(self, **changes: Any) -> StereoParams:
        """A copy with some fields changed."""
        values = {k: getattr(self, k) for k in self.__dataclass_fields__}
        values.update(changes)
        return StereoParams(**values)
