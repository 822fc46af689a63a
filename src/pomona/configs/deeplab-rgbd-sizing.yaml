name: deeplab-rgbd-sizing
description: >
  003 end to end: colour + registered depth → DeepLabv3+ fruit segmentation (003 §2.3; a pomona
  checkpoint or its ONNX export) → fruit instances (003 §2.4) → 3D centre and diameters.
  `--set segmenter.model=FILE` (.pt or .onnx).
input: rgbd
stages:
  - name: segmenter
  - name: fruit-instances
    params: {min_area_px: 150, closing_radius_px: 2, max_eccentricity: 0.9}
  - name: measure
