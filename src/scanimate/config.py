"""The run configuration: typed dataclasses for every stage, YAML presets in
``scanimate/configs/``, ``key=value`` overrides (omegaconf).

This module imports neither torch nor any geometry library, so a run's settings can be read,
checked and written anywhere. Every number that METHOD.md states is a default here; the presets
only list what they change.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from scanimate.errors import ConfigError

PRESET_DIR = Path(__file__).resolve().parent / "configs"
STAGES = ("skinning", "geometry", "texture")
LEGACY_KEYS = ("preset", "skinning.net.forward_box_margin", "geometry.box_margin")
"""Keys that runs written by earlier versions carry and this one no longer reads: dropped when
such a run's ``config.yaml`` is read (its canonical boxes come from its checkpoints)."""
LEGACY_DEFAULTS = {"geometry.pose_map_sees": "ancestors"}
"""Keys whose default differs from what runs written before the key existed did: filled in
when such a run's ``config.yaml`` lacks them, so its configuration says what it ran."""


@dataclass
class CanonicalConfig:
    """The canonical space all canonical quantities live in (METHOD.md section 1)."""

    hip_degrees: float = 25.0
    """Canonical (Vitruvian) pose: each hip turned outwards by this angle about +z."""
    bridged_hip_degrees: float | None = None
    """(impl) The hip angle used instead of ``hip_degrees`` when the scans show cloth hanging
    between the legs, away from both (a skirt, a dress; :func:`scanimate.models.canonical.
    bridged_fraction` over ``bridged_threshold`` in most of up to 8 training scans): spread
    legs would tear such cloth into two tubes in the canonical scans. None: never (paper)."""
    bridged_threshold: float = 0.05
    """Share of the scan points around the thighs that must hang between them."""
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
    inverse_prior: str = "none"
    """"none": g^s = softmax(MLP(x, z)) as in the paper; "body": g^s = softmax(log w_near +
    MLP(x, z)), a learned correction of the weights of the nearest posed body vertex (E_S's
    target), the MLP's last layer starting at zero."""
    leaky_slope: float = 0.2
    """Negative slope of the LeakyReLU after every hidden layer of both nets (METHOD.md names
    the activation, not its slope; the authors' code uses PyTorch's default, 0.01)."""
    latent_init_std: float | None = None
    """Std of the normal the latent table starts from; None: 1 / sqrt(latent_dim), the
    authors' N(0, 1/sqrt(64)) (METHOD.md section 2, impl)."""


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
    """Total gradient norm clipped to this (0 = off). METHOD.md is silent; without it a few
    near-singular inverse-LBS points in E_C'' can throw the nets off in one step, and E_B does
    not recover."""
    sparsity_power: float = 0.8
    """Exponent p of E_Sp = mean over points of sum_j |w_j|^p."""
    distortion_stretch: float = 4.0
    """Canonicalisation drops a triangle when a canonical edge is longer than this many times
    its posed length (METHOD.md section 3, paper)."""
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
    it: the joints that move it)."""
    pose_map_levels: int = 4
    """Generations of the kinematic chain M spans (the authors' ``n_traverse``)."""
    iterations: int = 10000
    """Not stated in the paper; our default for the paper preset."""
    bridged_iterations: int | None = None
    """Steps instead of ``iterations`` for a subject whose cloth hangs between the legs (its
    run's canonical space took ``canonical.bridged_hip_degrees``: a skirt, a dress), whose
    hem, a step from the cloth's radius to the leg's, takes longer to fit; None: the same."""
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
    replace_hands_feet: bool = False
    """METHOD.md section 3, optional (impl): the canonical scans' hands and feet, which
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


def presets() -> list[str]:
    """Names of the shipped presets (``configs/<name>.yaml``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def _merge(*parts) -> RunConfig:
    try:
        merged = OmegaConf.merge(OmegaConf.structured(RunConfig), *parts)
    except OmegaConfBaseException as exc:
        msg = str(exc).splitlines()[0]
        key = getattr(exc, "full_key", None)
        where = f" {key}:" if key else ""
        raise ConfigError(f"bad configuration override{where} {msg}") from exc
    return OmegaConf.to_object(merged)


def load_config(preset: str = "fast", overrides: list[str] | None = None) -> RunConfig:
    """Defaults <- preset YAML <- ``key=value`` overrides; unknown keys are errors."""
    path = PRESET_DIR / f"{preset}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown preset {preset!r}; choose from {', '.join(presets())}")
    try:
        parts = [OmegaConf.load(path)]
        if overrides:
            parts.append(OmegaConf.from_dotlist(list(overrides)))
    except OmegaConfBaseException as exc:
        raise ConfigError(f"bad configuration override {str(exc).splitlines()[0]}") from exc
    return _merge(*parts)


def to_yaml(cfg: RunConfig) -> str:
    """The resolved configuration as YAML (what a run directory's ``config.yaml`` holds)."""
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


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
    return _merge(OmegaConf.create(data))
