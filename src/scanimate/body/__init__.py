"""Body models (open anny24, user-supplied SMPL), kinematics, linear blend skinning and the
body-weight field over canonical space."""

from scanimate.body.loaders import load_anny24, load_body_model, load_smpl
from scanimate.body.model import BodyModel, BodyOutput
from scanimate.body.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, vitruvian_pose

__all__ = [
    "BodyModel",
    "BodyOutput",
    "JOINT_NAMES",
    "NUM_JOINTS",
    "PARENTS",
    "load_anny24",
    "load_body_model",
    "load_smpl",
    "vitruvian_pose",
]
