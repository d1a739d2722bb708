"""The run configuration: typed dataclasses, YAML presets in ``scanimate/configs``, and
``key=value`` overrides from the command line (omegaconf)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from scanimate.errors import ConfigError
from scanimate.train.geometry import GeometryConfig
from scanimate.train.skinning import SkinningConfig
from scanimate.train.texture import TextureConfig

PRESET_DIR = Path(__file__).resolve().parents[1] / "configs"
STAGES = ("skinning", "geometry", "texture")


@dataclass
class RunConfig:
    """Top-level settings of one training run."""

    seed: int = 0
    device: str = "auto"
    """"auto" (CUDA when available), "cpu" or "cuda[:N]"."""
    preset: str = "fast"
    subject: str = ""
    """The subject directory the run was trained on (filled by ``scanimate train``)."""
    body_path: str = ""
    """SMPL model file when the subject's body model is "smpl"."""
    checkpoint_every: int = 200
    log_every: int = 10
    """TensorBoard scalars every this many iterations."""
    preview_every: int = 250
    """A rendered preview of the canonical avatar in TensorBoard every this many iterations."""
    skinning: SkinningConfig = field(default_factory=SkinningConfig)
    geometry: GeometryConfig = field(default_factory=GeometryConfig)
    texture: TextureConfig = field(default_factory=TextureConfig)


def presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def load_config(preset: str = "fast", overrides: list[str] | None = None) -> RunConfig:
    """Defaults <- preset YAML <- ``key=value`` overrides; unknown keys are errors."""
    path = PRESET_DIR / f"{preset}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown preset {preset!r}; choose from {', '.join(presets())}")
    base = OmegaConf.structured(RunConfig)
    try:
        merged = OmegaConf.merge(base, OmegaConf.load(path), {"preset": preset})
        if overrides:
            merged = OmegaConf.merge(merged, OmegaConf.from_dotlist(list(overrides)))
    except OmegaConfBaseException as exc:
        msg = str(exc).splitlines()[0]
        key = getattr(exc, "full_key", None)
        where = f" {key}:" if key else ""
        raise ConfigError(f"bad configuration override{where} {msg}") from exc
    return OmegaConf.to_object(merged)


def to_yaml(cfg: RunConfig) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


def from_yaml(text: str) -> RunConfig:
    base = OmegaConf.structured(RunConfig)
    return OmegaConf.to_object(OmegaConf.merge(base, OmegaConf.create(text)))
