"""The settings of every command as typed dataclasses: a training run's (:class:`RunConfig`,
YAML presets in ``scanimate/configs/``), the body fit's (:class:`FitConfig`) and the refit's
(:class:`RefitConfig`); one ``key=value`` override parser for all (:func:`parse_overrides`,
omegaconf), and the constants the data and the body share (:data:`BODY_MODELS`).

This module imports neither torch nor any geometry library, so a run's settings can be read,
checked and written anywhere. Every number that docs/method.md states is a default here; the
presets only list what they change.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import Field, asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import TypeVar, get_type_hints

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

from scanimate.errors import ConfigError

Settings = TypeVar("Settings")
"""A settings dataclass: :class:`RunConfig`, :class:`FitConfig`, :class:`RefitConfig`."""

PRESET_DIR = Path(__file__).resolve().parent / "configs"
STAGES = ("skinning", "geometry", "texture")
BODY_MODELS = ("anny24", "anny24-small", "smpl")
"""The body models a subject can name (``subject.json`` "body_model", ``scanimate fit
--body``; :func:`scanimate.body.loaders.load_body_model` loads them)."""
FIT_CONFIG_FILE = "fit_config.yaml"
"""The :class:`FitConfig` a fitted subject was fitted with (in the subject folder)."""
REFIT_CONFIG_FILE = "refit_config.yaml"
"""The :class:`RefitConfig` a refitted subject was refitted with (in the subject folder)."""
LEGACY_KEYS = ("preset", "skinning.net.forward_box_margin", "geometry.box_margin")
"""Keys that runs written by earlier versions carry and this one no longer reads: dropped when
such a run's ``config.yaml`` is read (its canonical boxes come from its checkpoints)."""
LEGACY_DEFAULTS = {"geometry.pose_map_sees": "ancestors", "poses.enabled": "never",
                   "poses.method": "gradient"}
"""Keys whose default differs from what runs written before the key existed did: filled in
when such a run's ``config.yaml`` lacks them, so its configuration says what it ran."""


@dataclass
class CanonicalConfig:
    """The canonical space all canonical quantities live in (docs/method.md#canonical-pose)."""

    hip_degrees: float = 25.0
    """Canonical (Vitruvian) pose: each hip turned outwards by this angle about +z."""
    bridged_hip_degrees: float | None = None
    """(impl) The hip angle used instead of ``hip_degrees`` when the scans show cloth hanging
    between the legs, away from both (a skirt, a dress; :func:`scanimate.models.canonical.
    bridged_fraction` over ``bridged_threshold`` in most of up to ``bridged_frames``
    training scans): spread legs would tear such cloth into two tubes in the canonical scans.
    None: never (paper)."""
    bridged_threshold: float = 0.05
    """Share of the scan points around the thighs that must hang between them."""
    bridged_frames: int = 24
    """Training scans (evenly spaced) that judge it, more than half of them deciding: enough
    that a garment whose shares straddle the threshold from frame to frame (a long dress) is
    not decided by a tie among a few (docs/loose_clothing.md has the case)."""
    box_margin: float = 0.15
    """The canonical box is the canonical body's box grown by this fraction of its size per
    side: g^c normalises its input by it, f lives in it and the avatar is extracted in it."""


@dataclass
class SkinningNetConfig:
    """Sizes of the two skinning nets (paper defaults)."""

    widths: tuple[int, ...] = (256, 256, 256)
    """Hidden widths; a final layer of 24 outputs is added."""
    skip_layer: int = 1
    """The encoded input is concatenated again into this layer (1 = the 2nd hidden layer)."""
    forward_freqs: int = 6
    """Positional-encoding octaves L of g^c."""
    inverse_freqs: int = 8
    """Positional-encoding octaves L of g^s."""
    latent_dim: int = 64
    """Size of the per-scan latent code z_i."""
    inverse_box_margin: float = 0.2
    """g^s normalises by the posed body's box enlarged by this fraction per side."""
    inverse_mode: str = "latent"
    """"latent": auto-decoded per-scan codes; "pose": codes regressed from the pose (ablation)."""
    forward_prior: str = "none"
    """"none": g^c = softmax(MLP(x)) as in the paper; "body": g^c = softmax(log w_grid(x) +
    MLP(x)), a learned correction of the body's weights extended over the canonical box
    (:mod:`scanimate.body.weight_field`), the MLP's last layer starting at zero."""
    prior_cell: float = 0.02
    """Node spacing (metres) of the body-weight grid of ``forward_prior = "body"``."""
    prior_neighbours: int = 8
    """Body vertices blended per grid node."""
    prior_field: str = "nearest"
    """(impl, not in the paper; issue 29) The body-weight field the body priors read
    (docs/method.md#diffused-body-weights). "nearest": each grid node blends its
    ``prior_neighbours`` nearest body vertices, each posed point takes its nearest posed body
    vertex's weights (a hem point between the legs follows one leg). "diffused": the same
    within ``prior_diffusion_margin`` of the body; farther away, the body's weights diffused
    over the canonical box (harmonic: a point between the legs mixes both legs and the pelvis
    by where it is; :func:`scanimate.body.weight_field.diffused_weight_grid`). It applies to
    all three priors at once: g^c's grid (``forward_prior = "body"``); and, for a posed scan
    point farther than the margin from the posed body, g^s's prior (``inverse_prior =
    "body"``) and E_S's target, which both blend from the nearest vertex's weights at the
    margin to the diffused field carried to the point at twice it: w <- w_diff(invLBS(x; w)),
    ``prior_posed_steps`` times from the nearest vertex's weights, so that the prior g^s
    starts from agrees with the prior g^c starts from through the cycle. (A posed-space
    diffusion per scan was not chosen: a solve per frame, and a prior that does not agree with
    g^c's.) The nearest-body baseline and E_B are unchanged. "pelvis": as "diffused", with
    the field of :func:`scanimate.body.weight_field.pelvis_weight_grid` instead of the
    harmonic one: cloth more than twice the margin from the body, where the body's weights are
    the legs', moves with the pelvis (docs/method.md#pelvis-weights). "legs": as "diffused",
    with :func:`scanimate.body.weight_field.legs_weight_grid`: cloth off the legs mixes the
    two legs' weights by the inverse squares of its distances to them, so that a skirt posed
    with the legs apart is stretched across the gap (docs/method.md#leg-mixed-weights)."""
    bridged_prior_field: str | None = None
    """(impl, issue 29) The body-weight field instead of ``prior_field`` for a subject whose
    cloth hangs between the legs (its run's canonical space took
    ``canonical.bridged_hip_degrees``); None: the same. Applied where the run builds its
    skinning model (:meth:`scanimate.models.trained_run.TrainedRun.skinning_config`)."""
    prior_legs_margin: float = 0.015
    """Metres: ``prior_diffusion_margin`` of the "legs" field (a skirt hangs 1-5 cm off the
    thighs, so the field starts nearer the skin than the others)."""
    prior_diffusion_margin: float = 0.03
    """Metres: grid nodes within this of a canonical body vertex, and posed points within it of
    the posed body, keep the "nearest" weights (``prior_field`` "diffused" or "pelvis"; "legs"
    reads ``prior_legs_margin``)."""
    prior_diffusion_iterations: int = 100
    """Conjugate-gradient steps at most per grid of the diffusion (three grids, coarse to
    fine); it stops earlier at a relative residual of 1e-4."""
    prior_posed_steps: int = 2
    """Fixed-point steps w <- w_diff(invLBS(x; w)) that carry the diffused field to a posed
    point (``prior_field = "diffused"``); 0: posed points keep the nearest vertex's weights."""
    inverse_prior: str = "none"
    """"none": g^s = softmax(MLP(x, z)) as in the paper; "body": g^s = softmax(log w_near +
    MLP(x, z)), a learned correction of the weights of the nearest posed body vertex (E_S's
    target), the MLP's last layer starting at zero."""
    leaky_slope: float = 0.2
    """Negative slope of the LeakyReLU after every hidden layer of both nets
    (docs/method.md#skinning-nets: the paper names the activation, not its slope; the
    authors' code uses PyTorch's default, 0.01)."""
    latent_init_std: float | None = None
    """Std of the normal the latent table starts from; None: 1 / sqrt(latent_dim), the
    authors' N(0, 1/sqrt(64)) (docs/method.md#skinning-nets, impl)."""


@dataclass
class SDFNetConfig:
    """Sizes and initialisation of :class:`SDFNet` (paper defaults).

    Skip design: ``skip_layer`` is the index (0-based) of the linear layer whose *input* is
    ``cat(h, input) / sqrt(2)``, with ``h`` the previous activation. The paper's widths put 343
    before the skip so that 343 + its input size (169) = 512; hence the default ``skip_layer=4``
    (the layer after the 343-wide 4th layer, i.e. the input is concatenated to the 4th hidden
    activation). With ``skip_reduce=True`` that pre-skip width is not taken from ``widths`` but
    computed as ``widths[skip_layer] - in_dim`` (the IGR/DeepSDF rule), so the concatenation is
    exactly as wide as the layer it feeds for any input size; the 343 entry then only records
    the paper's value. With ``skip_reduce=False`` all widths are used literally and the skip
    layer has ``widths[skip_layer - 1] + in_dim`` inputs. (The authors' released code takes
    its widths literally, with inputs other than 169 wide; ``configs/paper.yaml`` says why the
    paper preset keeps the rule.)
    """

    widths: tuple[int, ...] = (512, 512, 512, 343, 512, 512)
    """Output widths of the hidden layers; a final layer with one output is added."""
    skip_layer: int | None = 4
    """Index of the linear layer whose input gets the network input concatenated; None: no skip.
    Must be a hidden layer, 1..len(widths) - 1."""
    skip_reduce: bool = True
    """Replace the pre-skip width by ``widths[skip_layer] - in_dim`` (see the class docstring)."""
    num_freqs: int = 8
    """Positional-encoding octaves L of the normalised point (0: xyz only)."""
    cond_dim: int = 92
    """Size of the conditioning vector (the pose encoding); 0 for none."""
    beta: float = 100.0
    """Softplus sharpness."""
    init_radius: float = 1.0
    """Radius r of the initial sphere, normalised units: f(x) ~ |x| - r at initialisation
    (1 = the sphere inscribed in the box, as in IGR and the authors' code)."""
    geometric_init: bool = True
    """IGR/SAL sphere initialisation; False keeps PyTorch's default init."""
    use_weight_norm: bool = True
    """Weight-normalise every linear layer (after the initialisation)."""
    zero_output: bool = False
    """Start the output near 0 instead of a sphere (last layer ~N(0, 1e-4), zero bias): for a
    net that learns a correction of a prior signed distance (``geometry.prior``)."""


@dataclass
class SkinningStageConfig:
    """One skinning stage: epochs, learning rate and loss weights."""

    epochs: int = 80
    lr: float = 0.004
    body: float = 10.0
    scan_prior: float = 1.0
    weight_cycle: float = 0.0
    position_cycle: float = 0.0
    sparsity: float = 0.001
    smoothness: float = 0.0
    latent: float = 0.01
    position_cycle_boost: float = 1.0
    """Factor on lambda_C'' from ``boost_from`` of the stage on (10 in stage 2)."""
    boost_from: float = 0.5
    """Fraction of the stage after which lambda_C'' is multiplied by ``position_cycle_boost``."""
    lr_milestones: tuple[float, ...] = (0.5, 0.75)
    lr_gamma: float = 0.1

    def loss_weights(self, progress: float) -> dict[str, float]:
        w = {k: getattr(self, k) for k in ("body", "scan_prior", "weight_cycle",
                                           "position_cycle", "sparsity", "smoothness", "latent")}
        if progress >= self.boost_from:
            w["position_cycle"] *= self.position_cycle_boost
        return w


def _joint_stage() -> SkinningStageConfig:
    return SkinningStageConfig(epochs=200, lr=0.001, weight_cycle=1.0, position_cycle=1.0,
                               smoothness=0.1, position_cycle_boost=10.0)


@dataclass
class SkinningConfig:
    """Everything the skinning stages need (paper defaults)."""

    net: SkinningNetConfig = field(default_factory=SkinningNetConfig)
    pretrain: SkinningStageConfig = field(default_factory=SkinningStageConfig)
    joint: SkinningStageConfig = field(default_factory=_joint_stage)
    batch_frames: int = 4
    scan_points: int = 8000
    body_points: int = 0
    """Body vertices per frame and iteration; 0 = all of them (paper)."""
    smooth_triangles: int = 2000
    """Scan triangles sampled per frame for E_Sm."""
    concave_threshold: float = 0.2
    """A scan vertex is concave where -H >= this, H = c / curvature_scale + curvature_offset
    the normalised mean curvature (c in 1/metres; :mod:`scanimate.mesh.curvature`)."""
    curvature_scale: float = 20.0
    """Curvature normalisation (impl): c is divided by this (1/metres)..."""
    curvature_offset: float = 0.5
    """... and this is added, so a flat region has H = 0.5 and -H >= 0.2 needs c <= -14 /m."""
    concave_exclusion: bool = True
    """Ablation switch: False applies E_Sm on concave triangles too."""
    cycle: bool = True
    """Ablation switch: False turns both cycle terms off in stage 2."""
    cycle_trains_forward: bool = True
    """True (paper): the cycle terms (and the sparsity of g^c(x_c)) train both nets. False
    (impl): they train g^s only; g^c enters them with its parameters held, its input x_c
    still differentiable, so g^s learns to agree with g^c and g^c keeps to E_B."""
    refine_iterations: int = 0
    """Canonicalisation (impl): fixed-point steps w <- g^c(invLBS(x; w)) after g^s, so the
    canonical scans satisfy the position cycle; 0 = g^s alone (paper)."""
    clip_norm: float = 1.0
    """Total gradient norm clipped to this (0 = off). The paper is silent
    (docs/method.md#skinning-losses); without it a few near-singular inverse-LBS points in
    E_C'' can throw the nets off in one step, and E_B does not recover."""
    sparsity_power: float = 0.8
    """Exponent p of E_Sp = mean over points of sum_j |w_j|^p."""
    distortion_stretch: float = 4.0
    """Canonicalisation drops a triangle when a canonical edge is longer than this many times
    its posed length (docs/method.md#distorted-triangles, paper)."""
    distortion_shrink: float = 0.1
    """... or shorter than this many times it (impl)."""


@dataclass
class GeometryConfig:
    """Geometry stage settings (paper defaults unless marked)."""

    net: SDFNetConfig = field(default_factory=SDFNetConfig)
    pose_encoding: str = "local"
    """"local" (masked by M^T g^c(x)) or "global" (the full 92-vector; ablation)."""
    pose_map_sees: str = "descendants"
    """Direction of the map M of the local encoding (:func:`scanimate.nets.pose_encoding.
    ancestor_map`): a point weighted to joint i sees i and the joints "descendants" (below it:
    children, grandchildren, ...; the authors' ``get_posemap('both')``) or "ancestors" (above
    it: the joints that move it), or "legs" (impl: "ancestors", and a point of either leg
    sees both legs' joints, for cloth between the legs)."""
    pose_map_levels: int = 4
    """Generations of the kinematic chain M spans (the authors' ``n_traverse``)."""
    iterations: int = 10000
    """Not stated in the paper; our default for the paper preset."""
    bridged_iterations: int | None = None
    """Steps instead of ``iterations`` for a subject whose cloth hangs between the legs (its
    run's canonical space took ``canonical.bridged_hip_degrees``: a skirt, a dress), whose
    hem, a step from the cloth's radius to the leg's, takes longer to fit; None: the same."""
    bridged_pose_encoding: str | None = None
    """(impl, issue 29) The pose encoding instead of ``pose_encoding`` for a subject whose
    cloth hangs between the legs (its run's canonical space took
    ``canonical.bridged_hip_degrees``): "global" lets every point of a skirt see both legs,
    whose positions both shape the cloth between them, where the local encoding shows a point
    only its own leg's chain (docs/method.md#local-pose-encoding); None: the same. The run's
    surface is built with it at training and at inference alike
    (:meth:`scanimate.models.trained_run.TrainedRun.geometry_config`)."""
    refined_iterations: int | None = None
    """At least this many steps when the run refines its training poses (``poses.enabled``):
    each refit round moves the canonical scans, and f needs steps after the last one to learn
    the sharper surface they now agree on; None: no more than ``iterations``."""
    batch_frames: int = 4
    surface_points: int = 5000
    box_points: int = 2000
    perturbed_points: int = 10000
    perturb_sigma: float = 0.1
    """Std of the perturbation around the surface, metres."""
    normal_weight: float = 1.0
    """Weight of the normal term inside E_LS."""
    igr: float = 1.0
    offsurface: float = 0.1
    offsurface_alpha: float = 100.0
    """E_O = exp(-alpha |f_n|) on the box points."""
    lr: float = 0.001
    lr_milestones: tuple[float, ...] = (0.5, 0.75)
    lr_gamma: float = 0.1
    prior: str = "none"
    """"none" (paper): f learns the whole surface from its initial sphere. "body" (impl): f is
    the minimal canonical body's signed distance plus a learned correction that starts at 0
    (:mod:`scanimate.mesh.distance`), so the hands, feet and face start exact."""
    prior_ends: str = "auto"
    """docs/method.md#the-body-prior-meets-the-scans (impl): with the body prior, turn the
    prior's body at ``prior_end_joints`` so that its head, hands and feet meet the canonical
    scans before f is trained (:mod:`scanimate.models.prior_body`). "auto": when the
    subject's fits came from ``scanimate fit``; "always"; "never"."""
    prior_end_joints: tuple[str, ...] = ("neck", "head", "left_wrist", "right_wrist",
                                         "left_hand", "right_hand", "left_ankle",
                                         "right_ankle", "left_foot", "right_foot")
    """The joints whose segments are turned: the extremities a scan shows bare (head, hands)
    or in shoes, whose rotation a fit under clothes gets least right."""
    prior_end_iterations: int = 300
    near_surface: float = 0.0
    """docs/method.md#near-surface-distances, opt-in (impl, issue 29): weight of a term that
    holds f to each frame's own signed distance at points within ``near_surface_band`` of
    that frame's canonical scan (off the scan along its normals, kept where the scan is the
    closest surface there), so that a surface another frame put there is carved away; 0 (the
    paper): E_LS, E_IGR and E_O alone, which say nothing of the space beside a scan."""
    near_surface_band: float = 0.05
    """Largest offset (metres) of the near-surface points from their scan."""
    near_surface_points: int = 2000
    """Near-surface points a frame contributes to each batch."""
    bridged_near_surface: float | None = None
    """(impl, issue 29) ``near_surface`` instead for a subject whose cloth hangs between the
    legs (its run's canonical space took ``canonical.bridged_hip_degrees``); None: the same."""
    gap_share: float = 0.0
    """docs/method.md#cloth-between-the-legs-sampled-more, opt-in (impl, issue 29): the share
    of each frame's ``surface_points`` drawn from the kept triangles between the legs (those
    whose forward skinning weights give each leg at least ``gap_threshold``), the rest from
    the whole kept surface as before; 0 (the paper): every surface point uniform over the
    kept surface, where the cloth between the legs is a few per cent of it."""
    gap_threshold: float = 0.2
    """The least weight of each leg's joints (hip, knee, ankle, foot) for a triangle to be
    between the legs."""
    bridged_gap_share: float | None = None
    """(impl, issue 29) ``gap_share`` instead for a subject whose cloth hangs between the legs
    (its run's canonical space took ``canonical.bridged_hip_degrees``); None: the same."""
    motion_lags: tuple[float, ...] = ()
    """docs/method.md#recent-motion, opt-in (impl): f also sees the body's motion over these
    lags (seconds; e.g. (0.2, 0.4)): each joint's rotation change and the root's turn and
    travel since ``t - l`` (:mod:`scanimate.nets.motion_encoding`). Empty (the paper): the
    current pose alone."""
    bridged_motion_lags: tuple[float, ...] | None = None
    """(impl, issue 29) ``motion_lags`` instead for a subject whose cloth hangs between the
    legs (its run's canonical space took ``canonical.bridged_hip_degrees``); None: the same."""
    motion_break_speed: float = 4.0
    """(impl) A frame whose non-root joints turned faster than this since the frame before it
    (mean over the joints, radians per second) does not follow on from it: its recent motion
    starts still there (:func:`scanimate.data.motion_history.subject_stretches`)."""
    motion_min_share: float = 0.5
    """(impl) The recent motion is learned only when at least this share of the training
    frames have an earlier frame of their stretch within the longest lag; otherwise (scans
    that are not a sequence) the run's surface sees the pose alone, and says so."""
    replace_hands_feet: bool = False
    """docs/method.md#hands-and-feet, optional (impl): the canonical scans' hands and feet, which
    scanners capture badly, are swapped for the minimal body's before sampling."""


@dataclass
class TextureConfig:
    """Texture stage settings (paper defaults unless marked)."""

    widths: tuple[int, ...] = (512, 512, 512, 343, 512, 512)
    """Hidden widths (the paper uses the SDF net's)."""
    skip_layer: int | None = 4
    iterations: int = 5000
    """Not stated in the paper; our default for the paper preset."""
    batch_frames: int = 4
    surface_points: int = 5000
    lr: float = 0.001
    lr_milestones: tuple[float, ...] = (0.5, 0.75)
    lr_gamma: float = 0.1


@dataclass
class PoseRefineConfig:
    """Per-frame pose and translation corrections of the training frames, learned with the
    surface in the geometry stage (docs/method.md#poses-refined-in-training). Not in the
    paper, whose poses are fixed."""

    enabled: str = "auto"
    """"auto": refine when the subject's fits came from ``scanimate fit`` (its
    ``subject.json`` says so), not for given fits; "always" / "never" force it (the paper
    preset: "never")."""
    start: float = 0.2
    """Share of the geometry stage's iterations before the poses move (the surface first
    takes a shape from the fitted poses)."""
    lr: float = 0.02
    """Adam's step for the pose corrections (radians)."""
    lr_transl: float = 0.003
    """Adam's step for the translation corrections (metres)."""
    stay: float = 0.01
    """Pull of each correction towards the fit: this weight times the squared correction
    (radians^2, and metres^2 x 100 for the translation), summed over the frame."""
    smooth: float = 0.01
    """Pull between neighbouring frames of a sequence: this weight times the squared
    difference of their corrections (same units as ``stay``)."""
    neighbour_gap: int = 4
    """Frames of one sequence whose frame numbers differ by at most this are neighbours."""
    method: str = "refit"
    """How the corrections move: "gradient" (the surface term at the carried scan points steps
    them with f, from ``start`` on) or "refit" (at each share of ``refit_at`` the avatar as it
    stands, f with g^c, is posed against every training scan and each frame's pose and
    translation refined for it, the energy of ``scanimate refit``; the frames are sampled
    with those poses from then on)."""
    refit_at: tuple[float, ...] = (0.3, 0.6)
    """Shares of the geometry stage's iterations at which the "refit" rounds run (each round
    refines from the poses the last one found, with the avatar trained further)."""
    refit_iterations: int = 300
    """Adam steps per frame in a "refit" round."""
    refit_resolution: int = 144
    """Cells per axis (about) of the surface extracted for each frame in a "refit" round."""
    refit_points: int = 6000
    """Points drawn on that surface (and on the scan each step) in a "refit" round."""
    skeleton: bool = False
    """Whether each "refit" round first refines the subject's skeleton: one shape correction
    (betas) shared by every frame moves the rest joints the avatar is skinned with, fitted
    together with the poses of ``skeleton_frames`` frames (the body mesh stays the fit's)."""
    skeleton_frames: int = 20
    """Training frames (evenly spread) the skeleton is fitted to in a round."""
    skeleton_iterations: int = 100
    """Adam steps of the skeleton's fit in a round."""
    skeleton_points: int = 2000
    """Points drawn on each of those frames' surfaces and scans each step of that fit."""
    skeleton_lr: float = 0.05
    """Adam's step for the shape correction (betas, in the body's own units)."""
    skeleton_stay: float = 0.001
    """Pull of the shape correction towards the fit: this weight times the sum of its squared
    betas, each over the body's spread of that beta (``betas_std``)."""


@dataclass
class RunConfig:
    """Top-level settings of one training run."""

    seed: int = 0
    device: str = "auto"
    """"auto" (CUDA when available), "cpu" or "cuda[:N]"."""
    precision: str = "auto"
    """Matrix products of the nets while training: "float32", "tf32" (float32, but CUDA's
    matrix products may use TF32 tensor cores; float32 on a CPU), "bf16" (bfloat16 under
    ``torch.autocast``; weights, optimiser, skinning and losses stay float32) or "auto" (bf16
    on a CUDA GPU that supports it and on a CPU with AMX tiles, float32 elsewhere). Inference
    is float32."""
    subject: str = ""
    """The subject directory the run was trained on (filled by ``scanimate train``)."""
    body_path: str = ""
    """SMPL model file when the subject's body model is "smpl"."""
    checkpoint_every: int = 200
    log_every: int = 10
    """TensorBoard scalars and the progress bar's losses every this many iterations: the
    only steps that read the losses back from the device (and the last step of a stage)."""
    preview_every: int = 250
    """A rendered preview of the canonical avatar in TensorBoard every this many iterations."""
    canonical: CanonicalConfig = field(default_factory=CanonicalConfig)
    skinning: SkinningConfig = field(default_factory=SkinningConfig)
    geometry: GeometryConfig = field(default_factory=GeometryConfig)
    texture: TextureConfig = field(default_factory=TextureConfig)
    poses: PoseRefineConfig = field(default_factory=PoseRefineConfig)


@dataclass
class FitConfig:
    """Settings of the body fit's solver, :class:`scanimate.fit.solver.Solver` (``scanimate
    fit``'s ``key=value`` overrides; distances in metres)."""

    body_points: int = 2000
    scan_points: int = 1500
    """Scan points drawn afresh each iteration for the scan-to-body term."""
    init_iterations: int = 50
    init_refine_iterations: int = 150
    track_iterations: int = 35
    recover_iterations: int = 25
    refine_iterations: int = 20
    shape_sequences: int = 5
    """The shape is the mean of the shapes fitted alone to the first frame of each of the first
    this many sequences (1: the first frame's shape only)."""
    refine_shape: bool = False
    """Whether the joint refinement also moves the shape. Off: the shape found before tracking
    (``shape_sequences``) is kept (refining it with every frame made it worse on the
    benchmark, see the notes: poorly fitted frames pull it)."""
    lr: float = 0.02
    sigma_body: float = 0.03
    sigma_scan: float = 0.03
    outside_weight: float = 10.0
    anneal: float = 4.0
    """The first frame's robust scales start this many times wider (see Solver.optimise)."""
    w_body: float = 1.0
    w_scan: float = 1.0
    w_limits: float = 1.0
    w_pose_prior: float = 0.02
    w_neutral: float = 0.0
    """Weight of a pull towards no rotation on the joints a clothed scan hardly constrains
    (:data:`scanimate.fit.solver.NEUTRAL_JOINTS`: wrists, hands, toes), per squared radian (0:
    none, the default). Free, those joints soak up the arms' twist; pulled (3 is a good value),
    the arms' rotations come out better but the fit of some sequences worse (see the notes of
    the fitting issue); landmarks still move them."""
    w_shape: float = 0.0005
    w_smooth_pose: float = 0.5
    w_smooth_transl: float = 20.0
    w_floor: float = 50.0
    w_landmarks: float = 200.0
    momentum: float = 0.7
    """Share of the previous frame-to-frame change of pose and translation added to the start
    of a tracked frame."""
    track_anneal: float = 2.0
    lost_share: float = 0.02
    """A tracked frame is re-fitted from :meth:`scanimate.fit.solver.Solver.limb_hypotheses`
    (the better of the two kept) when the share of its scan points the body does not explain
    exceeds the sequence's lowest share so far by this much."""
    seed: int = 0
    """Seed of the scan points drawn each iteration, and of each scan's point pool
    (:data:`scanimate.fit.fitter.POOL_SEED_STRIDE`)."""
    step: float = 0.06
    """A scan whose symmetric mean nearest-point distance to the previous scan
    (:func:`scanimate.fit.checks.scan_step`, m) is over this is not a small step: it is fitted
    from the starting hypotheses, as a first frame is, and not smoothed against its
    predecessor (sparse or unordered scans)."""
    check_feet: float = 0.04
    """A fit whose lowest point lies more than this (m) above or below the scan's lowest
    points (its floor when it has one) is re-fitted, and rejected if still so."""
    check_far: float = 0.05
    """A scan point farther than this (m) from the fitted body is unexplained."""
    check_far_share: float = 0.07
    """A fit whose share of unexplained scan points exceeds the folder's median by this much is
    re-fitted, and rejected if still so."""
    check_region_share: float = 0.3
    """The same, of the scan points nearest one body region (an arm, a leg, the torso)."""
    check_loose_share: float = 0.2
    """A region where, in the folder's median frame, more than this share of the scan points
    lie farther than ``check_far`` from the body holds loose cloth (a skirt around the legs).
    A folder with such a region is not judged on the share in all (``check_far_share``), which
    the cloth's swing raises in some frames only, but region by region
    (``check_region_share``)."""
    check_jump: float = 0.06
    """A frame whose root-relative joints lie on average this far (m) from both neighbouring
    frames' (scans a small step apart), which agree with each other, is re-fitted, and rejected
    if still so."""
    check_refit: bool = True
    """Whether a frame failing a check is re-fitted from the starting hypotheses before it is
    rejected (off: rejected at once)."""


@dataclass
class RefitConfig:
    """Settings of :class:`scanimate.fit.surface_refine.SurfaceRefiner`: ``scanimate
    refit``'s ``key=value`` overrides, and ``scanimate eval``'s per-method poses (distances in
    metres)."""

    avatar_points: int = 12000
    """Points drawn on the avatar's canonical surface (held for the whole optimisation). The
    scan-to-avatar term measures each scan point against its nearest sample (point to plane,
    plus a share of the tangential offset), so sparse samples bias the pose; docs/method.md#refit
    says what more of them bought."""
    scan_points: int = 3000
    """Scan points drawn afresh each iteration for the scan-to-avatar term."""
    scan_pool: int = 30000
    """Scan vertices kept (spread at random) as the scan's target points."""
    iterations: int = 300
    """Adam steps per frame and pass."""
    passes: int = 2
    """Times the refinement runs, each pass drawing the surface again at the pose the last one
    reached (a pose-dependent surface changes with it) and starting its Adam afresh there."""
    lr: float = 0.015
    """Adam's step for the pose (radians)."""
    lr_transl: float = 0.01
    """Adam's step for the translation (metres)."""
    lr_final: float = 0.05
    """Share of both steps left at the last iteration (cosine decay; 1: constant)."""
    sigma: float = 0.005
    """Scale (metres) of the Geman-McClure robust distance of both data terms."""
    w_prior: float = 0.02
    """Weight of the body fit's pose prior."""
    w_limits: float = 1.0
    """Weight of the joint-limit penalty."""
    w_stay: float = 0.01
    """Pull towards the starting pose, per squared radian (root rotation excluded): the joints
    a scan barely shows keep the start's rotation."""
    resolution: int = 144
    """Cells per axis (about) of the canonical surface's extraction."""
    seed: int = 0
    """Seed of the surface and scan point draws."""

    def problem(self) -> str | None:
        """What is wrong with these settings, in a few words; None when nothing is."""
        if self.iterations < 0 or self.passes < 1 or min(
                self.avatar_points, self.scan_points, self.scan_pool) < 100 or \
                self.resolution < 16:
            return ("iterations must be >= 0, passes >= 1, the point counts >= 100 and "
                    "resolution >= 16")
        return None

    def to_json(self) -> dict:
        """The settings as a JSON-ready dict (what the refit's ``refit.json`` records)."""
        return asdict(self)


def presets() -> list[str]:
    """Names of the shipped presets (``configs/<name>.yaml``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def _field_at(schema: type, key: str) -> tuple[type | None, Field | None]:
    """For a dotted ``key`` below the dataclass ``schema``: the dataclass that holds its last
    part (None where the path leaves the dataclasses) and that part's field (None: unknown)."""
    node = schema
    *parents, leaf = key.split(".")
    for part in parents:
        if part not in {f.name for f in fields(node)}:
            return None, None
        inner = get_type_hints(node)[part]
        if not is_dataclass(inner):
            return None, None
        node = inner
    return node, {f.name: f for f in fields(node)}.get(leaf)


def _config_error(exc: OmegaConfBaseException, schema: type, what: str) -> ConfigError:
    """One line for an OmegaConf error on ``schema``: an unknown key with the known ones at its
    level, or a value of the wrong type with the type the key takes."""
    msg = str(exc).splitlines()[0]
    key = getattr(exc, "full_key", None) or ""
    holder, known = _field_at(schema, key) if key else (None, None)
    if isinstance(exc, ConfigKeyError) and holder is not None and known is None:
        parent = key.rpartition(".")[0]
        where = f" of {parent}" if parent else ""
        names = ", ".join(f.name for f in fields(holder))
        return ConfigError(f"unknown {what} setting {key!r}; settings{where}: {names}")
    if known is not None:
        return ConfigError(f"{what} setting {key} needs a value of type {known.type}: {msg}")
    where = f" {key}:" if key else ""
    return ConfigError(f"bad {what} setting{where} {msg}")


def _merge(schema: type[Settings], parts: list, what: str) -> Settings:
    """The defaults of the dataclass ``schema`` <- each of ``parts`` (OmegaConf nodes)."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), *parts)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        raise _config_error(exc, schema, what) from exc


def _dotlist(overrides: Sequence[str], what: str):
    """``key=value`` items as an OmegaConf node (values read as YAML: ``true``, ``1e-3``,
    ``null``, ``[1, 2]``)."""
    for item in overrides:
        key, eq, _ = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"{what} override {item!r} is not key=value")
    try:
        return OmegaConf.from_dotlist(list(overrides))
    except (OmegaConfBaseException, yaml.YAMLError) as exc:
        raise ConfigError(f"bad {what} override: {str(exc).splitlines()[0]}") from exc


def parse_overrides(schema: type[Settings], overrides: Sequence[str] = (),
                    what: str = "training") -> Settings:
    """The defaults of the settings dataclass ``schema`` (:class:`FitConfig`,
    :class:`RefitConfig`, ...) with ``key=value`` overrides (dotted keys into nested ones).

    Raises:
        ConfigError: an item without ``=``, an unknown key (the message lists the known keys
            at its level) or a value that is not of the key's type; ``what`` names the
            settings in the message.
    """
    return _merge(schema, [_dotlist(overrides, what)], what)


def add_settings_option(parser, flag: str, schema: type, what: str, example: str) -> None:
    """Add the repeatable ``flag KEY=VALUE`` option that fills ``schema`` (through
    :func:`parse_overrides`) to an ``argparse`` parser; its values land in a list."""
    parser.add_argument(flag, action="append", default=[], metavar="KEY=VALUE",
                        help=f"a setting of {what} (repeatable), e.g. {example} "
                             f"(see scanimate.config.{schema.__name__})")


def load_config(preset: str = "fast", overrides: Sequence[str] | None = None) -> RunConfig:
    """Defaults <- preset YAML <- ``key=value`` overrides (as :func:`parse_overrides`)."""
    path = PRESET_DIR / f"{preset}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown preset {preset!r}; choose from {', '.join(presets())}")
    try:
        parts = [OmegaConf.load(path)]
    except (OmegaConfBaseException, yaml.YAMLError) as exc:
        raise ConfigError(f"bad preset: {str(exc).splitlines()[0]}", path) from exc
    if overrides:
        parts.append(_dotlist(overrides, "training"))
    return _merge(RunConfig, parts, "training")


def to_yaml(cfg: object) -> str:
    """Resolved settings (an instance of :class:`RunConfig`, :class:`FitConfig`, ...) as YAML:
    what a run's ``config.yaml``, a fitted subject's :data:`FIT_CONFIG_FILE` and a refitted
    one's :data:`REFIT_CONFIG_FILE` hold."""
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


def settings_from_yaml(schema: type[Settings], text: str, what: str) -> Settings:
    """Read settings :func:`to_yaml` wrote (or any YAML subset of them: keys left out keep
    their defaults).

    Raises:
        ConfigError: as :func:`parse_overrides`, or text that is no YAML mapping.
    """
    try:
        node = OmegaConf.create(text or "{}")
    except (OmegaConfBaseException, yaml.YAMLError) as exc:
        raise ConfigError(f"bad {what} settings: {str(exc).splitlines()[0]}") from exc
    if not isinstance(node, DictConfig):
        raise ConfigError(f"bad {what} settings: not a mapping of keys to values")
    return _merge(schema, [node], what)


def _parent_node(data: dict, key: str, create: bool = False) -> tuple[dict | None, str]:
    """The dict holding dotted ``key`` in nested ``data`` (made on the way when ``create``;
    None when absent), and the key's last part."""
    *parents, leaf = key.split(".")
    node = data
    for p in parents:
        if create and isinstance(node, dict) and not isinstance(node.get(p), dict):
            node[p] = {}
        node = node.get(p) if isinstance(node, dict) else None
    return (node if isinstance(node, dict) else None), leaf


def from_yaml(text: str) -> RunConfig:
    """Read a ``config.yaml``: :data:`LEGACY_KEYS` dropped and :data:`LEGACY_DEFAULTS` filled
    in where missing (older runs) first."""
    data = OmegaConf.to_container(OmegaConf.create(text)) or {}
    for key in LEGACY_KEYS:
        node, leaf = _parent_node(data, key)
        if node is not None:
            node.pop(leaf, None)
    for key, value in LEGACY_DEFAULTS.items():
        node, leaf = _parent_node(data, key, create=True)
        node.setdefault(leaf, value)
    return _merge(RunConfig, [OmegaConf.create(data)], "training")
