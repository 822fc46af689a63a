name: rgbd-sizing
description: >
  Colour + registered depth → 004 SVM colour segmentation (shipped default model) → fruit instances
  (003 §2.4: components, closing, moment ellipses) → 3D centre and polar/equatorial diameters.
input: rgbd
stages:
  - name: svm-segment
  - name: fruit-instances
    params: {min_area_px: 200}
  - name: measure
