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
