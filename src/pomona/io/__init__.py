"""Readers and writers behind one small interface.

Everything pomona reads is converted at this boundary to the conventions of
``docs/conventions.md``: colour RGB uint8, masks bool, depth float32 metres with NaN for invalid,
boxes in pixel-centre coordinates. Every failure is a :class:`~pomona.errors.DataFileError` that
names the file and what is wrong with it.

- images: :func:`read_color`, :func:`write_color`, :func:`read_mask`, :func:`write_mask`,
  :func:`read_label_map`, :func:`write_label_map`
- depth and IR: :func:`read_depth`, :func:`write_depth` (16-bit PNG mm, ``.npy``, ``.mat``, TIFF),
  :func:`read_ir`, :func:`write_ir`, :func:`depth_mm_to_m`, :func:`depth_m_to_mm`, :func:`read_mat`
- calibration: :func:`read_intrinsics`, :func:`write_intrinsics`, :func:`read_stereo_rig`,
  :func:`write_stereo_rig`, :func:`read_transform`, :func:`write_transform`,
  :func:`preset_intrinsics`
- datasets (:mod:`pomona.io.datasets`): :func:`open_dataset`, :func:`write_dataset`,
  :func:`convert_dataset`
"""

from __future__ import annotations

from pomona.io.calibration import (
    PRESET_INTRINSICS,
    preset_intrinsics,
    read_intrinsics,
    read_stereo_rig,
    read_transform,
    write_intrinsics,
    write_stereo_rig,
    write_transform,
)
from pomona.io.datasets import Dataset, convert_dataset, open_dataset, write_dataset
from pomona.io.depth import (
    depth_m_to_mm,
    depth_mm_to_m,
    read_depth,
    read_ir,
    read_mat,
    write_depth,
    write_ir,
)
from pomona.io.images import (
    read_color,
    read_label_map,
    read_mask,
    write_color,
    write_label_map,
    write_mask,
)

__all__ = [
    "PRESET_INTRINSICS",
    "Dataset",
    "convert_dataset",
    "depth_m_to_mm",
    "depth_mm_to_m",
    "open_dataset",
    "preset_intrinsics",
    "read_color",
    "read_depth",
    "read_intrinsics",
    "read_ir",
    "read_label_map",
    "read_mask",
    "read_mat",
    "read_stereo_rig",
    "read_transform",
    "write_color",
    "write_dataset",
    "write_depth",
    "write_intrinsics",
    "write_ir",
    "write_label_map",
    "write_mask",
    "write_stereo_rig",
    "write_transform",
]
