"""Shared synthetic subjects for the synth tests (the tiny preset, built once per session)."""

from pathlib import Path

import pytest

from scanimate.synth.subject import synthesize_subject


@pytest.fixture(scope="session")
def tiny_subject(tmp_path_factory) -> Path:
    """The tiny preset, seed 0, with a preview, rendered inline (1 process)."""
    out = tmp_path_factory.mktemp("synth") / "tiny"
    return synthesize_subject(out, preset="tiny", seed=0, preview=True, workers=1)
