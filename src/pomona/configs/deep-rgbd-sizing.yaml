name: deep-rgbd-sizing
description: >
  Colour + registered depth → a trained deep fruit detector (boxes, and masks for Mask R-CNN) →
  3D centre and polar/equatorial diameters. `--set detector.model=FILE` (.pt or .onnx).
input: rgbd
stages:
  - name: detector
    params: {score_threshold: 0.5}
  - name: measure
