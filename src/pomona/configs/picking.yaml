name: picking
description: ground-truth masks → sphere-fit centre and size → stem direction and picking point (001 OBB/PCA + stem pixels)
input: rgbd
stages:
  - name: truth-masks
  - name: measure
  - name: pick
    params: {method: auto, stems: truth, picking_offset_m: 0.010}
