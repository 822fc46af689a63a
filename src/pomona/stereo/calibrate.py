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

from pomona.core.camera import CameraIntrinsics, StereoRig
from pomona.core.transform import Transform
from pomona.errors import InputError

__all__ = ["StereoCalibration", "board_points", "calibrate_stereo", "render_checkerboard_pair"]


@dataclass(frozen=True, slots=True)
class StereoCalibration:
    """Result of :func:`calibrate_stereo`: the rig, the stereo RMS reprojection error (px), and
    how many pairs were used of how many given."""

    rig: StereoRig
    rms_px: float
    n_used: int
    n_given: int


def board_points(board: tuple[int, int], square_m: float) -> NDArray[np.float32]:
    """(cols·rows, 3) inner-corner coordinates of a board in its plane (z = 0), metres."""
    cols, rows = board
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32)
    pts = np.zeros((cols * rows, 3), np.float32)
    pts[:, :2] = grid * float(square_m)
    return pts


def _corners(grey: Any, board: tuple[int, int]) -> NDArray[np.float32] | None:
    found, corners = cv2.findChessboardCorners(
        grey, board, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    refined = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), crit)
    return np.asarray(refined, dtype=np.float32)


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
    obj = board_points(board, square_m)
    objs, lpts, rpts = [], [], []
    size: tuple[int, int] | None = None
    for k, (li, ri) in enumerate(zip(left_images, right_images, strict=True)):
        gl = li if li.ndim == 2 else cv2.cvtColor(li, cv2.COLOR_RGB2GRAY)
        gr = ri if ri.ndim == 2 else cv2.cvtColor(ri, cv2.COLOR_RGB2GRAY)
        if gl.shape != gr.shape or (size is not None and (gl.shape[1], gl.shape[0]) != size):
            raise InputError(f"pair {k}", "images of one size", f"{gl.shape} and {gr.shape}")
        size = (int(gl.shape[1]), int(gl.shape[0]))
        cl, cr = _corners(gl, board), _corners(gr, board)
        if cl is not None and cr is not None:
            objs.append(obj)
            lpts.append(cl)
            rpts.append(cr)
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
    """Grey images of a checkerboard (``board`` inner corners, white margin of one square) seen
    by both (distortion-free) cameras of ``rig``: a homography warp of a board image."""
    cols, rows = board
    ppm = 40  # board image pixels per square
    nx, ny = cols + 3, rows + 3  # squares incl. a one-square white margin all round
    tex = np.full((ny * ppm, nx * ppm), 255, np.uint8)
    for j in range(rows + 1):
        for i in range(cols + 1):
            if (i + j) % 2 == 0:
                y0, x0 = (j + 1) * ppm, (i + 1) * ppm
                tex[y0 : y0 + ppm, x0 : x0 + ppm] = 0
    # board-plane metres of texture pixel centre (px, py): inner corner (0, 0) lies between
    # texture pixels 2·ppm − 1 and 2·ppm, at 2·ppm − 0.5
    o = (2 * ppm - 0.5) * square_m / ppm
    to_m = np.array([[square_m / ppm, 0, -o], [0, square_m / ppm, -o], [0, 0, 1]])
    out = []
    for cam, pose in (
        (rig.left, left_from_board),
        (rig.right, rig.right_from_left @ left_from_board),
    ):
        r = np.asarray(pose.rotation)
        t = np.asarray(pose.translation_m)
        h_plane = cam.K @ np.column_stack([r[:, 0], r[:, 1], t])  # board (x, y, 1) → image
        # render 4× supersampled (pixel centres: u4 = 4·u + 1.5), then average 4×4 blocks
        up = np.array([[4.0, 0, 1.5], [0, 4.0, 1.5], [0, 0, 1]])
        hom = up @ h_plane @ to_m
        big = cv2.warpPerspective(
            tex, hom, (4 * cam.width, 4 * cam.height), flags=cv2.INTER_LINEAR, borderValue=(128,)
        )
        img = cv2.resize(big, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
        out.append(np.asarray(img, dtype=np.uint8))
    return out[0], out[1]
