"""The trainer's configuration: the run's typed settings (defined in :mod:`scanimate.config`,
torch-free, so that inference reads a run without the training code) and the preset loader."""

from scanimate.config import (
    STAGES,
    CanonicalConfig,
    GeometryConfig,
    RunConfig,
    SkinningConfig,
    SkinningStageConfig,
    TextureConfig,
    from_yaml,
    load_config,
    presets,
    to_yaml,
)

__all__ = ["STAGES", "CanonicalConfig", "GeometryConfig", "RunConfig", "SkinningConfig",
           "SkinningStageConfig", "TextureConfig", "from_yaml", "load_config", "presets",
           "to_yaml"]
