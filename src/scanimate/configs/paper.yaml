# METHOD.md settings (meant for a GPU).
skinning:
  net:
    widths: [256, 256, 256]
  batch_frames: 4
  scan_points: 8000
  body_points: 0
  pretrain:
    epochs: 80
    lr: 0.004
  joint:
    epochs: 200
    lr: 0.001
geometry:
  iterations: 10000
  batch_frames: 4
  surface_points: 5000
  box_points: 2000
  perturbed_points: 10000
texture:
  iterations: 5000
  surface_points: 5000
