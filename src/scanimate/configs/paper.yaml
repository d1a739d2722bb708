# The paper's settings (docs/method.md; meant for a GPU). Most equal the config defaults and are
# listed to make the preset readable on its own; where the description can be read two ways,
# the reading is stated.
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
  # Local pose map M, the authors' direction (their get_posemap('both', n_traverse=4)):
  # column k holds joint k and its ancestors up to 4 levels, so a point weighted to joint i
  # sees i and the joints below it, up to 4 levels (a knee point: knee, ankle, foot). This is
  # the first reading of docs/method.md#local-pose-encoding (each joint collects its own
  # weight and its ancestors'); "a point sees only the joints that move it" is the other
  # direction, "ancestors".
  pose_encoding: local
  pose_map_sees: descendants
  pose_map_levels: 4
  net:
    # SDF widths (docs/method.md#geometry): the paper's 343 is 512 minus its 169-wide input, so that
    # the input concatenated to the 343-wide activation feeds the 5th layer 512 wide. Our input is
    # 3 + 6 * 8 (encoded point) + 92 (pose) = 143 wide, so skip_reduce keeps the rule, not the
    # number: the 4th layer is 512 - 143 = 369 wide. The alternative reading (343 as written,
    # a 486-wide concatenation) is skip_reduce: false.
    widths: [512, 512, 512, 343, 512, 512]
    skip_layer: 4
    skip_reduce: true
  iterations: 10000
  batch_frames: 4
  surface_points: 5000
  box_points: 2000
  perturbed_points: 10000
texture:
  iterations: 5000
  surface_points: 5000
poses:
  # the paper trains on fixed body fits
  enabled: never
