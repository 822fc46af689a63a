name: rgbd-truth-masks
description: >
  A labelled RGB-D dataset's own fruit masks → 3D centre and diameters from the registered depth.
  Isolates the sizing stage from segmentation (pomona eval sizing --masks dataset does the same).
input: depth
stages:
  - name: truth-masks
  - name: measure
