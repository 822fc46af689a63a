"""Stereo calibration from checkerboard image pairs (OpenCV), as 002 §II-B calibrates its rig.

:func:`calibrate_stereo` finds the inner corners in every pair (``cv2.findChessboardCorners`` +
``cornerSubPix``), calibrates each camera (``calibrateCamera``) and then the pair
(``stereoCalibrate`` with the intrinsics fixed) and returns a :class:`~pomona.core.StereoRig`
(write it with :func:`pomona.io.write_stereo_rig`). :func:`render_checkerboard_pair` renders
synthetic views of a board seen by a known rig, for tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from pomona.camera.calibration import board_points_m, detect_board, render_checkerboard
from pomona.core.camera import CameraIntrinsics, StereoRig
from pomona.core.transform import Transform
from pomona.errors import InputError

__all__ = ["StereoCalibration", "calibrate_stereo", "render_checkerboard_pair"]


@dataclass(frozen=True, slots=True)
class StereoCalibration:
    """Result of :func:`calibrate_stereo`: the rig, the stereo RMS reprojection error (px), and
    how many pairs were used of how many given."""

    rig: StereoRig
    rms_px: float
    n_used: int
    n_given: int


def calibrate_stereo(
    left_images: Sequence[NDArray[np.uint8]],
    right_images: Sequence[NDArray[np.uint8]],
    *,
    board: tuple[int, int],
    square_m: float,
    name: str = "",
) -> StereoCalibration:
    """Calibrate a stereo rig from checkerboard pairs.

    Args:
        left_images, right_images: RGB (H, W, 3) or grey (H, W) uint8 images, pair by pair.
        board: inner corners ``(cols, rows)``.
        square_m: side of one square in metres.
        name: the rig's name.

    Raises:
        InputError: different numbers of images, mixed sizes, or fewer than 3 pairs with the
            board found in both images.
    """
    if len(left_images) != len(right_images):
        raise InputError(
            "right_images", f"{len(left_images)} images like left_images", str(len(right_images))
        )
    obj = board_points_m(board, square_m).astype(np.float32)
    objs, lpts, rpts = [], [], []
    size: tuple[int, int] | None = None
    for k, (li, ri) in enumerate(zip(left_images, right_images, strict=True)):
        gl = li if li.ndim == 2 else cv2.cvtColor(li, cv2.COLOR_RGB2GRAY)
        gr = ri if ri.ndim == 2 else cv2.cvtColor(ri, cv2.COLOR_RGB2GRAY)
        if gl.shape != gr.shape or (size is not None and (gl.shape[1], gl.shape[0]) != size):
            raise InputError(f"pair {k}", "images of one size", f"{gl.shape} and {gr.shape}")
        size = (int(gl.shape[1]), int(gl.shape[0]))
        cl, cr = detect_board(gl, board), detect_board(gr, board)
        if cl is not None and cr is not None:
            objs.append(obj)
            lpts.append(cl.astype(np.float32).reshape(-1, 1, 2))
            rpts.append(cr.astype(np.float32).reshape(-1, 1, 2))
    if len(objs) < 3 or size is None:
        raise InputError(
            "checkerboard pairs",
            f"at least 3 pairs with the {board[0]}x{board[1]} board found in both images",
            f"{len(objs)} of {len(left_images)}",
        )
    mono = cv2.CALIB_FIX_K3
    _, k1, d1, _, _ = cv2.calibrateCamera(objs, lpts, size, None, None, flags=mono)
    _, k2, d2, _, _ = cv2.calibrateCamera(objs, rpts, size, None, None, flags=mono)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-6)
    rms, k1, d1, k2, d2, rot, trans, _, _ = cv2.stereoCalibrate(
        objs, lpts, rpts, k1, d1, k2, d2, size, criteria=crit, flags=cv2.CALIB_FIX_INTRINSIC
    )

    def intr(k: Any, d: Any) -> CameraIntrinsics:
        return CameraIntrinsics(
            fx=float(k[0, 0]),
            fy=float(k[1, 1]),
            cx=float(k[0, 2]),
            cy=float(k[1, 2]),
            width=size[0],
            height=size[1],
            distortion_model="opencv",
            distortion_coeffs=tuple(float(x) for x in np.asarray(d).reshape(-1)),
        )

    rot_m = np.asarray(rot, dtype=np.float64)
    u, _, vt = np.linalg.svd(rot_m)
    rot_m = u @ vt
    rig = StereoRig(
        intr(k1, d1),
        intr(k2, d2),
        Transform(rot_m, np.asarray(trans, dtype=np.float64).reshape(3), "right", "left"),
        name=name,
    )
    return StereoCalibration(rig, float(rms), len(objs), len(left_images))


def render_checkerboard_pair(
    rig: StereoRig,
    left_from_board: Transform,
    *,
    board: tuple[int, int],
    square_m: float,
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Grey images of a checkerboard seen by both (distortion-free) cameras of ``rig``
    (:func:`pomona.camera.calibration.render_checkerboard` for each camera)."""
    left = render_checkerboard(rig.left, left_from_board, board=board, square_m=square_m)
    right_from_board = rig.right_from_left @ left_from_board
    right = render_checkerboard(rig.right, right_from_board, board=board, square_m=square_m)
    return left, right
