"""SMPL through smplx: a model file in SMPL's own format, written from anny24, must give the same
vertices through the smplx package and through scanimate's own kinematics."""

import numpy as np
import pytest
import smplx
import torch
from smplx.utils import Struct

from scanimate.body import load_body_model, load_smpl
from scanimate.errors import InputError


@pytest.fixture(scope="module")
def smpl_file(tmp_path_factory):
    body = load_body_model("anny24-small")
    arrays = body.to_smpl_dict()
    rng = np.random.default_rng(0)
    # non-zero pose correctives so that path is exercised too
    arrays["posedirs"] = rng.normal(0.0, 2e-3, arrays["posedirs"].shape)
    path = tmp_path_factory.mktemp("smpl") / "SMPL_TEST.npz"
    np.savez(path, **arrays)
    return path


def test_same_vertices_as_smplx(smpl_file):
    ours = load_smpl(smpl_file)
    assert ours.has_pose_correctives and ours.num_betas == 10
    data = dict(np.load(smpl_file))
    # smplx adds extra "vertex joints" at SMPL vertex ids; point them at vertex 0 here
    vertex_ids = {k: 0 for k in smplx.vertex_ids.vertex_ids["smplh"]}
    ref = smplx.SMPL(str(smpl_file.parent), data_struct=Struct(**data), create_transl=False,
                     dtype=torch.float64, vertex_ids=vertex_ids)
    g = torch.Generator().manual_seed(1)
    pose = torch.randn(4, 72, generator=g, dtype=torch.float64) * 0.5
    betas = torch.randn(4, 10, generator=g, dtype=torch.float64)
    with torch.no_grad():
        expected = ref(global_orient=pose[:, :3], body_pose=pose[:, 3:], betas=betas).vertices
    got = torch.stack([ours.forward(pose[i:i + 1], betas[i]).vertices[0] for i in range(4)])
    assert (got - expected).abs().max() < 1e-5
    # and the correctives matter for the comparison
    assert ours.pose_offsets(pose).abs().max() > 1e-3


def test_pickle_needs_opt_in(tmp_path):
    path = tmp_path / "SMPL_NEUTRAL.pkl"
    path.write_bytes(b"not really a pickle")
    with pytest.raises(InputError, match="allow-pickle"):
        load_smpl(path)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_smpl(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 garbage")
    with pytest.raises(InputError, match="bad.npz"):
        load_smpl(bad)
