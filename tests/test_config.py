"""The settings dataclasses of :mod:`scanimate.config` and their one ``key=value`` parser:
unknown keys and values of the wrong type are one-line errors, values are converted to the
field's type, and what :func:`to_yaml` writes reads back the same."""

from __future__ import annotations

from dataclasses import fields

import pytest

from scanimate.config import (
    FitConfig,
    RefitConfig,
    RunConfig,
    SkinningConfig,
    load_config,
    parse_overrides,
    settings_from_yaml,
    to_yaml,
)
from scanimate.errors import ConfigError


def test_unknown_fit_key_is_an_error_that_lists_the_keys():
    with pytest.raises(ConfigError) as info:
        parse_overrides(FitConfig, ["track_iterations=5", "track_iteration=5"], "fit")
    msg = str(info.value)
    assert "unknown fit setting 'track_iteration'" in msg and "\n" not in msg
    listed = msg.split("settings: ", 1)[1].split(", ")
    assert listed == [f.name for f in fields(FitConfig)]


def test_unknown_nested_key_lists_the_keys_of_its_level():
    with pytest.raises(ConfigError) as info:
        load_config("fast", ["skinning.cycles=false"])
    msg = str(info.value)
    assert "'skinning.cycles'" in msg
    assert msg.split("settings of skinning: ", 1)[1].split(", ") == [
        f.name for f in fields(SkinningConfig)]


def test_overrides_are_converted_to_the_field_types():
    cfg = parse_overrides(FitConfig, ["track_iterations=50", "refine_shape=true", "lr=1e-3",
                                      "w_neutral=3"], "fit")
    assert cfg.track_iterations == 50 and type(cfg.track_iterations) is int
    assert cfg.refine_shape is True
    assert cfg.lr == pytest.approx(1e-3) and type(cfg.lr) is float
    assert cfg.w_neutral == 3.0 and type(cfg.w_neutral) is float
    # the fields not named keep their defaults
    assert cfg.init_iterations == FitConfig().init_iterations
    refit = parse_overrides(RefitConfig, ["iterations=600", "w_prior=0.002"], "refit")
    assert (refit.iterations, refit.w_prior) == (600, 0.002)


@pytest.mark.parametrize("item, message", [
    ("track_iterations=many", "fit setting track_iterations needs a value of type int"),
    ("track_iterations=1.5", "fit setting track_iterations needs a value of type int"),
    ("refine_shape=perhaps", "fit setting refine_shape needs a value of type bool"),
    ("lr=fast", "fit setting lr needs a value of type float"),
    ("lr", "fit override 'lr' is not key=value"),
    ("=3", "fit override '=3' is not key=value"),
])
def test_bad_values_are_one_line_errors(item, message):
    with pytest.raises(ConfigError) as info:
        parse_overrides(FitConfig, [item], "fit")
    assert message in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("schema, overrides", [
    (FitConfig, ["track_iterations=7", "refine_shape=true", "lr=0.005", "seed=3"]),
    (RefitConfig, ["iterations=11", "sigma=0.01", "resolution=48"]),
    (RunConfig, ["seed=5", "skinning.net.widths=[32,32]", "canonical.bridged_hip_degrees=5"]),
])
def test_saved_settings_round_trip(schema, overrides):
    cfg = parse_overrides(schema, overrides)
    assert cfg != schema()
    back = settings_from_yaml(schema, to_yaml(cfg), "saved")
    assert back == cfg and type(back) is schema


def test_saved_settings_are_checked_when_read():
    with pytest.raises(ConfigError, match="unknown refit setting 'sigmas'"):
        settings_from_yaml(RefitConfig, "sigmas: 0.1\n", "refit")
    with pytest.raises(ConfigError, match="not a mapping"):
        settings_from_yaml(FitConfig, "- 1\n- 2\n", "fit")
    # keys left out keep their defaults
    assert settings_from_yaml(FitConfig, "seed: 4\n", "fit") == FitConfig(seed=4)
