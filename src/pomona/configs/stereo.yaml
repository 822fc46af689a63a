name: stereo
description: >
  002: a rectified (or calibrated) colour stereo pair → fruit recognised in both images (colour
  threshold; or a trained detector: --set stereo-localise.detector=FILE.onnx) → window-zooming
  matching labels (Algorithm 1) → NCC along the rows with the epipolar and ordering constraints,
  sub-pixel disparity → triangulation (eq. 2) → fruit centres in the left camera frame, with the
  sphere model of the fruit (centre_model: sphere; "offset" is 002's label-centre feature point),
  which halves the centre error in `pomona eval stereo` (docs/stereo.md).
input: stereo
stages:
  - name: stereo-localise
    params:
      detector: colour
      template: zoom          # "box": 002's previous method
      target: union
      ncc_threshold: 0.5
      min_depth_m: 0.25
      max_depth_m: 3.0
      require_right_detection: true
      ordering: true
      subpixel: true
      lr_check: false
      lr_tol_px: 2.0
      pyramid: false
      centre_model: sphere
