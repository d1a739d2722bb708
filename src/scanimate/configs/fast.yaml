# Sized for 2 CPU cores: the skinning stages of the default synthetic subject in about 2 min.
skinning:
  net:
    widths: [128, 128, 128]
  batch_frames: 4
  scan_points: 2000
  body_points: 2000
  smooth_triangles: 500
  pretrain:
    epochs: 10
  joint:
    epochs: 20
geometry:
  net:
    widths: [128, 128, 128, 128, 128]
    skip_layer: 3
    skip_reduce: false
    num_freqs: 6
    init_radius: 0.5
  iterations: 600
  batch_frames: 2
  surface_points: 2000
  box_points: 500
  perturbed_points: 2000
texture:
  widths: [128, 128, 128, 128]
  skip_layer: 2
  iterations: 300
  batch_frames: 2
  surface_points: 2000
