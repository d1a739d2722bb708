"""LayoutPath: a folder layout's fixed paths as read-only attributes."""

from pathlib import Path

import pytest

from scanimate.utils.layout import LayoutPath


class _Folder:
    config_path = LayoutPath("config.yaml")
    gt_dir = LayoutPath("gt")
    weights_path = LayoutPath("weights.npy", "gt_dir", doc="The weights.")

    def __init__(self, root):
        self.root = root


def test_paths_follow_their_folder_and_are_read_only(tmp_path):
    folder = _Folder(str(tmp_path))
    assert folder.config_path == tmp_path / "config.yaml"
    assert folder.weights_path == tmp_path / "gt" / "weights.npy"
    assert isinstance(folder.gt_dir, Path)
    assert _Folder.weights_path.name == "weights.npy"
    assert _Folder.weights_path.__doc__ == "The weights."
    with pytest.raises(AttributeError, match="gt_dir"):
        folder.gt_dir = tmp_path
