name: deep-detect
description: >
  Colour images → a trained deep fruit detector (Faster R-CNN as in 002, Mask R-CNN, SSDlite; a
  pomona checkpoint or its ONNX export, which runs without torch). Give the model with
  `pomona run --config deep-detect --set detector.model=FILE …`.
input: color
stages:
  - name: detector
    params: {score_threshold: 0.5}
