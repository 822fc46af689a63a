name: stereo
description: >
  002: a rectified (or calibrated) colour stereo pair → fruit recognised in both images (colour
  threshold; or a trained detector: --set stereo-localise.detector=FILE.onnx) → window-zooming
  matching labels (Algorithm 1) → NCC along the rows with the epipolar and ordering constraints,
  sub-pixel disparity → triangulation (eq. 2) → fruit centres in the left camera frame from the
  fruit's silhouettes in both images (centre_model: silhouette; "sphere" is the spheroid NCC
  model, "offset" 002's label-centre feature point), NCC threshold 0.3 (or >= 0.15 where the
  fruit's two silhouettes agree at the peak's disparity), coarse-to-fine search: the measured
  best of `pomona eval stereo` (docs/stereo.md).
input: stereo
stages:
  - name: stereo-localise
    params:
      detector: colour
      template: zoom          # "box": 002's previous method
      target: union
      ncc_threshold: 0.3      # 002 gives no value; 0.5 is StereoParams' default
      min_depth_m: 0.25
      max_depth_m: 3.0
      require_right_detection: true
      ordering: true
      subpixel: true
      lr_check: false
      lr_tol_px: 2.0
      pyramid: true
      centre_model: silhouette
      silhouette_accept_ncc: 0.15   # second route: NCC >= 0.15 when both silhouettes agree
