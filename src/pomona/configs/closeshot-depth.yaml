name: closeshot-depth
description: >
  Depth-only close shots at 160–700 mm (000): depth-sphere cutting finds the fruit from the depth
  image alone (colour and light do not matter), then each fruit's 3D centre and diameters.
input: depth
stages:
  - name: depthsphere
    params: {variant: paper}
  - name: measure
