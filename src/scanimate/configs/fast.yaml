# Sized for 2 CPU cores. Each entry departs from the paper (the defaults, see paper.yaml);
# figures measured with these settings belong in benchmark output (scripts/bench_*.py), not here.
canonical:
  # a skirt or a dress (cloth hanging between the legs in the scans) is canonicalised with the
  # legs straight down, as it hangs: spread legs would tear it into two tubes
  bridged_hip_degrees: 0.0
skinning:
  net:
    # smaller nets: a CPU step at the paper's width costs too much for the budget
    widths: [128, 128, 128]
    # both nets learn a correction of the body's weights instead of the weights themselves:
    # g^c of the body weights on a grid over the canonical box, g^s of the nearest posed body
    # vertex's (E_S's target); they start at a good answer, so few steps suffice
    forward_prior: body
    inverse_prior: body
    # a skirt or a dress: weights that mix both legs' by position between them, so that the
    # cloth between the legs stretches across the gap when the legs part instead of following
    # one leg (docs/method.md#leg-mixed-weights)
    bridged_prior_field: legs
  # fewer samples per step, more steps: at a fixed budget skinning gains more from steps
  batch_frames: 2
  scan_points: 1000
  body_points: 1000
  smooth_triangles: 250
  # short stages, each with one learning-rate decay late instead of two at 1/2 and 3/4, which
  # would spend half of so few steps at a tenth and a hundredth of the rate
  pretrain:
    epochs: 15
    lr_milestones: [0.9]
  joint:
    epochs: 25
    lr_milestones: [0.9]
  # canonicalise with g^s, then fixed-point steps w <- g^c(invLBS(x; w)) (the paper uses g^s
  # alone), so that forward skinning carries each canonical scan back onto its scan
  refine_iterations: 2
geometry:
  # f is the minimal canonical body's signed distance plus a learned correction starting at 0
  # (the paper's f starts as a sphere): the hands, feet and face, which this small net cannot
  # resolve, start exact
  prior: body
  # the local pose map as before the paper preset took the authors' direction: a point sees
  # its joint and the joints above it (those that move it)
  pose_map_sees: ancestors
  # a skirt or a dress: every point sees the whole pose (the cloth between the legs is shaped
  # by both legs and the spine), is held to its frame's own signed distance near its scan,
  # and sees the body's recent motion (the cloth lags behind the legs)
  bridged_pose_encoding: global
  bridged_near_surface: 1.0
  bridged_motion_lags: [0.2, 0.4]
  net:
    # a smaller net, the skip one layer earlier, widths used as written (no 512 - input rule)
    widths: [128, 128, 128, 128, 128]
    skip_layer: 3
    skip_reduce: false
    # initial sphere nearer the body's size than the box's inscribed one (it matters only
    # without the body prior)
    init_radius: 0.5
  # CPU budget: fewer steps and samples
  iterations: 450
  # a skirt or a dress (its run's canonical pose chosen for cloth between the legs): more
  # steps, for the hem
  bridged_iterations: 1500
  # training poses refined (fitted bodies): the refit rounds move the canonical scans, and f
  # needs steps after them to learn the sharper surface they agree on
  refined_iterations: 1350
  # so few steps: twice the rate with one late decay (as the texture stage), and the normal
  # term weighted down, since the noisy scan normals leave it a floor that otherwise outweighs
  # the surface term |f| and slows the fit of sharp features such as a skirt's hem
  lr: 0.002
  lr_milestones: [0.9]
  normal_weight: 0.3
  batch_frames: 2
  surface_points: 2000
  box_points: 500
  perturbed_points: 2000
texture:
  # few steps: a 10x higher rate with one late decay
  lr: 0.01
  lr_milestones: [0.9]
  # CPU budget: a smaller net, fewer steps and samples
  widths: [128, 128, 128, 128]
  skip_layer: 2
  iterations: 700
  batch_frames: 2
  surface_points: 2000
