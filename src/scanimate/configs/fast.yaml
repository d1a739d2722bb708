# Sized for 2 CPU cores: the skinning stages of the default synthetic subject in about 2 min.
# Skinning is step-bound, not sample-bound: at a fixed budget, 2 frames x 1000 points per
# iteration and 4x the iterations beat 4 frames x 2000 points (canonicalisation error 6.1 mm
# against 8.7 mm on the default subject, 20 + 40 epochs, before gradient clipping).
skinning:
  net:
    widths: [128, 128, 128]
    # Both nets learn a correction of the body's weights instead of the weights themselves
    # (the paper's nets predict them outright): g^c of the body weights on a 2 cm grid over the
    # canonical box, g^s of the nearest posed body vertex's (E_S's target). Default subject,
    # 12 scans scored: canonicalisation error 1.50 / 3.46 mm (mean / p95) -> 0.96 / 2.43 mm,
    # against 1.01 / 2.62 mm for the nearest-body baseline; the untrained priors alone score
    # 0.92 / 2.31 mm (scripts/bench_skinning.py). Demo D_s2m at 128: interp 1.61 -> 1.51 mm,
    # extrap 1.96 -> 1.71 mm.
    forward_prior: body
    inverse_prior: body
  batch_frames: 2
  scan_points: 1000
  body_points: 1000
  smooth_triangles: 250
  # One learning-rate decay (x0.1) at 90 % of each stage instead of the paper's two at 1/2 and
  # 3/4: at this budget the paper's schedule spends half the steps at 1/10 and 1/100 of the
  # rate. Default subject, 12 scans scored (scripts/bench_skinning.py --frames 12):
  # canonicalisation error 2.42 / 7.67 mm (mean / p95) -> 1.73 / 4.59 mm, same step count.
  # 15 + 25 epochs (was 20 + 35): canonicalisation error 0.962 / 2.431 -> 0.958 / 2.416 mm,
  # and the two stages fit in 2 minutes on 2 cores
  pretrain:
    epochs: 15
    lr_milestones: [0.9]
  joint:
    epochs: 25
    lr_milestones: [0.9]
  # Canonicalise with g^s, then 2 fixed-point steps w <- g^c(invLBS(x; w)) (METHOD.md uses g^s
  # alone). Default subject, 12 scans scored: canonicalisation error 1.73 / 4.59 mm ->
  # 1.50 / 3.4 mm; geometry retrained on the canonical scans: interp D_s2m 1.96 -> 1.78 mm,
  # extrap 2.61 -> 2.29 mm; canonicalising 60 scans takes about 15 s more.
  refine_iterations: 2
geometry:
  # f is the minimal canonical body's signed distance plus a learned correction that starts
  # at 0 (the paper's f starts as a sphere and learns the whole surface): the hands, feet and
  # face, which this small net cannot resolve, start exact. Default subject, 4 frames per
  # split at 128 (scanimate eval): D_s2m interp 1.51 -> 0.61 mm, extrap 1.71 -> 0.61 mm
  # (rigged scan 1.38 / 1.41 mm). The body's distance costs about 0.1 s per iteration, hence
  # 450 iterations (600: 0.58 / 0.58 mm, but 202 s for the stage on 2 cores).
  prior: body
  net:
    widths: [128, 128, 128, 128, 128]
    skip_layer: 3
    skip_reduce: false
    num_freqs: 8
    init_radius: 0.5
  iterations: 450
  batch_frames: 2
  surface_points: 2000
  box_points: 500
  perturbed_points: 2000
texture:
  # 10x the paper's rate, one decay at 90 %: colour error on 2 interp frames 0.078 -> 0.044
  # at the same 300 steps (0.060 with the paper's rate and 900 steps)
  lr: 0.01
  lr_milestones: [0.9]
  widths: [128, 128, 128, 128]
  skip_layer: 2
  iterations: 300
  batch_frames: 2
  surface_points: 2000
