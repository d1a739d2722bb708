"""The ground-truth canonical mesh of a synthetic subject, in a run's canonical pose.

``scanimate synth`` writes ``gt/canonical.ply`` in the subject's canonical pose
(``subject.json``'s ``canonical_pose``). A run may have chosen another one (straight legs for
a skirt, ``canonical.bridged_hip_degrees``); the GT is then skinned again from the rest-pose
mesh ``gt/rest.ply`` with the GT weights, as the synthesiser made it.
"""

from __future__ import annotations

import numpy as np
import torch

from scanimate.body import lbs, lbs_numpy
from scanimate.body.skeleton import VITRUVIAN_HIP_DEGREES, vitruvian_pose
from scanimate.data.dataset import SubjectDataset
from scanimate.data.meshio import Mesh


def declared_canonical_pose(ds: SubjectDataset) -> np.ndarray | None:
    """(72,) the canonical pose ``gt/canonical.ply`` is in, as ``subject.json`` names it (the
    Vitruvian pose at its ``hip_degrees``; the default one when unnamed), or None for a pose
    this version cannot rebuild."""
    declared = ds.info.canonical_pose or {"name": "vitruvian"}
    if not isinstance(declared, dict) or declared.get("name") != "vitruvian":
        return None
    return vitruvian_pose(float(declared.get("hip_degrees", VITRUVIAN_HIP_DEGREES)))


def gt_canonical_in(ds: SubjectDataset, pose: np.ndarray, rest_joints: np.ndarray,
                    parents) -> tuple[Mesh, np.ndarray | None] | None:
    """The subject's GT canonical mesh and (V, 24) weights in the (72,) canonical ``pose``.

    Args:
        ds: the subject.
        pose: (72,) axis-angle of the run's canonical pose.
        rest_joints: (24, 3) rest-pose joints of the subject's shape, metres.
        parents: (24,) kinematic tree.

    Returns:
        ``gt/canonical.ply`` as it is when ``pose`` is the pose it was written in; else the
        rest-pose GT skinned into ``pose`` with the GT weights; None without a GT canonical
        mesh, or when it is in another pose and the rest mesh or the weights are missing.
    """
    gt = ds.gt_canonical()
    if gt is None:
        return None
    declared = declared_canonical_pose(ds)
    pose = np.asarray(pose, dtype=np.float64)
    if declared is not None and np.allclose(declared, pose, atol=1e-9):
        return gt
    mesh, weights = gt
    rest = ds.gt_rest()
    if weights is None or rest is None or rest.n_vertices != mesh.n_vertices:
        return None
    transforms = lbs.bone_transforms(torch.as_tensor(pose, dtype=torch.float64)[None],
                                     torch.as_tensor(rest_joints, dtype=torch.float64),
                                     parents)[0].numpy()
    vertices = lbs_numpy.lbs(np.asarray(rest.vertices, dtype=np.float64),
                             weights.astype(np.float64), transforms[None])[0]
    return Mesh(vertices, mesh.faces, mesh.colors), weights
