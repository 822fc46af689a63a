"""Pipeline stage ``stereo-localise`` (002) for configs with ``input: stereo``.

Registers itself on import; the pipeline imports it once ``"pomona.stereo.stages"`` is listed in
``pomona.pipeline._STAGE_MODULES``. It needs ``FrameState.stereo`` (the pair); detections from an
earlier stage are not used (a stereo pair needs detections in both images, so the stage runs its
own ``detector``: ``"colour"`` — :func:`pomona.stereo.colour_detector` — until the segmentation
stage offers a per-image detector).
"""

from __future__ import annotations

from typing import Any

from pomona.errors import InputError
from pomona.pipeline import FrameState, register_stage
from pomona.stereo.detect import colour_detector
from pomona.stereo.localise import localise_pair
from pomona.stereo.params import StereoParams

__all__: list[str] = []

_DETECTORS = {"colour": colour_detector}


@register_stage(
    "stereo-localise",
    kind="measure",
    description="002: recognise both images, window zooming, NCC along rows, triangulation",
)
def _stereo_localise(state: FrameState, *, detector: str = "colour", **params: Any) -> FrameState:
    if state.stereo is None:
        raise InputError(
            f"stage 'stereo-localise' on frame '{state.frame.frame_id}'",
            "a stereo pair (pipeline input: stereo)",
            "a single image",
        )
    if detector not in _DETECTORS:
        raise InputError("stereo-localise detector", f"one of {sorted(_DETECTORS)}", repr(detector))
    res = localise_pair(
        state.stereo, detector=_DETECTORS[detector], params=StereoParams.from_dict(params)
    )
    timings = {**state.timings_ms, **{f"stereo.{k}": v for k, v in res.timings_ms.items()}}
    return state.replace(
        detections=res.detections,
        fruits=res.fruits,
        timings_ms=timings,
        warnings=(*state.warnings, *res.warnings),
    )
