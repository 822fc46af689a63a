name: rgbd-sizing-003
description: >
  003's method as published: SVM colour segmentation → instances → ellipse poles on the registered
  depth, σ outlier filter (N = 1), closest valid depth point, Euclidean polar/equatorial diameters.
input: rgbd
stages:
  - name: svm-segment
  - name: fruit-instances
    params: {min_area_px: 200}
  - name: measure
    params: {method: ellipse-poles}
