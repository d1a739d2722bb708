"""Build the open ``anny24`` body asset from the ``anny`` package (run once, not in tests).

    pip install --no-deps anny==0.6.2 && pip install safetensors pyyaml
    python scripts/build_anny24.py            # writes src/scanimate/body/assets/anny24*.npz

What it does, for Anny's watertight topology and for a reduced one:
  1. evaluates Anny's rest pose (an A-pose, z up, facing -y) for many random adult phenotypes,
     in SMPL's axes (y up, facing +z);
  2. re-bakes each into a T-pose with Anny's own kinematics and skinning: upper arm and forearm
     rotated so that they point along +-x;
  3. merges Anny's 104 bones into SMPL's 24 joints (weights summed per joint; a joint sits at the
     head of its group's first bone);
  4. PCA of the T-posed shapes -> mean template + 10 unit-variance shape directions (the reduced
     mesh's directions are regressed on the same coefficients so both variants share betas);
  5. fits a sparse joint regressor (affine weights on the nearest vertices);
  6. writes a small reference of Anny's own forward kinematics + skinning for posed tests.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "src" / "scanimate" / "body" / "assets"
FIXTURES = ROOT / "tests" / "fixtures"

# Anny bone name prefixes -> SMPL joint (".L"/".R" resolved to left_/right_).
GROUPS = {
    "pelvis": ["root", "pelvis", "spine05"],
    "spine1": ["spine04", "spine03"],
    "spine2": ["spine02"],
    "spine3": ["spine01"],
    "neck": ["neck01", "neck02", "neck03"],
    "head": ["head", "eye"],
    "hip": ["upperleg01", "upperleg02"],
    "knee": ["lowerleg01", "lowerleg02"],
    "ankle": ["foot"],
    "foot": ["toe"],
    "collar": ["clavicle", "shoulder01"],
    "shoulder": ["upperarm01", "upperarm02"],
    "elbow": ["lowerarm01", "lowerarm02"],
    "wrist": ["wrist", "metacarpal"],
    "hand": ["finger"],
}

# Anny (z up, facing -y) -> SMPL axes (y up, facing +z): (x, y, z) -> (x, z, -y).
AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

PHENOTYPE_RANGES = {
    "gender": (0.0, 1.0),
    "age": (0.45, 0.8),
    "muscle": (0.1, 0.9),
    "weight": (0.1, 0.9),
    "height": (0.1, 0.9),
    "proportions": (0.1, 0.9),
}


def joint_of_bone(label: str) -> str:
    from scanimate.body.skeleton import JOINT_NAMES

    base, _, side = label.partition(".")
    for joint, prefixes in GROUPS.items():
        if any(base == p or base.startswith(p + "-") or (p in ("toe", "finger", "metacarpal")
               and base.startswith(p)) for p in prefixes):
            if joint in ("hip", "knee", "ankle", "foot", "collar", "shoulder", "elbow", "wrist",
                         "hand"):
                name = ("left_" if side == "L" else "right_") + joint
            else:
                name = joint
            assert name in JOINT_NAMES, name
            return name
    raise KeyError(label)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector a to unit vector b (3, 3)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


class AnnyRig:
    """Anny's model with helpers to evaluate rest shapes and T-pose them in SMPL axes."""

    def __init__(self, topology: str):
        import anny
        from anny.utils import kinematics

        self.kin = kinematics
        self.model = anny.Anny(topology=topology, pose_parameterization="world")
        self.model.to(torch.float64)
        self.labels = list(self.model.bone_labels)
        self.parents = [int(p) for p in self.model.bone_parents]
        self.bone_joint = [joint_of_bone(b) for b in self.labels]
        from scanimate.body.skeleton import JOINT_INDEX

        self.bone_joint_idx = np.array([JOINT_INDEX[j] for j in self.bone_joint])
        self.faces = self.model.get_triangular_faces().cpu().numpy().astype(np.int64)
        w = self.model.vertex_bone_weights.cpu().double()
        idx = self.model.vertex_bone_indices.cpu().long()
        from anny.skinning.skinning import dense_bone_weights

        self.dense_weights = dense_bone_weights(w, idx, len(self.labels)).numpy()
        self.weights24 = np.zeros((self.dense_weights.shape[0], 24))
        np.add.at(self.weights24.T, self.bone_joint_idx, self.dense_weights.T)
        # first bones of each joint group: their parent belongs to another group (or is none).
        # Toes and fingers have several; the joint sits at the mean of their heads (the thumb's
        # left out, so the hand joint lies on the knuckle line as in SMPL).
        self.group_roots: dict[int, list[int]] = {}
        for b, j in enumerate(self.bone_joint_idx):
            p = self.parents[b]
            if p < 0 or self.bone_joint_idx[p] != j:
                self.group_roots.setdefault(int(j), []).append(b)
        for j, roots in self.group_roots.items():
            if len(roots) > 1:
                self.group_roots[j] = [b for b in roots if "finger1-" not in self.labels[b]]
        assert len(self.group_roots) == 24

    def rest(self, phenotypes: dict[str, torch.Tensor]):
        """Rest vertices (B, V, 3) and rest bone poses (B, 104, 4, 4), SMPL axes."""
        with torch.no_grad():
            out = self.model(phenotype_kwargs=phenotypes)
        verts = out["rest_vertices"].cpu().numpy() @ AXES.T
        poses = out["rest_bone_poses"].cpu().numpy().copy()
        poses[..., :3, :3] = np.einsum("ij,bnjk->bnik", AXES, poses[..., :3, :3])
        poses[..., :3, 3] = poses[..., :3, 3] @ AXES.T
        return verts, poses

    def fk_world_orient(self, rest_poses: np.ndarray, orientations: np.ndarray):
        """Anny's kinematics: bone transforms for given world bone orientations (B, 104, 3, 3)."""
        chain = (self.model.kinematic_chain_levels, self.model.kinematic_chain_indices)
        delta = np.tile(np.eye(4), rest_poses.shape[:2] + (1, 1))
        delta[..., :3, :3] = orientations
        delta[:, 0, :3, 3] = rest_poses[:, 0, :3, 3]
        transforms, poses = self.kin.forward_kinematic(
            chain, torch.from_numpy(rest_poses), torch.from_numpy(delta), "world-orient"
        )
        return transforms.numpy(), poses.numpy()

    def skin(self, verts: np.ndarray, transforms: np.ndarray) -> np.ndarray:
        from anny.skinning.skinning import dense_linear_blend_skinning

        return dense_linear_blend_skinning(
            torch.from_numpy(verts), torch.from_numpy(self.dense_weights),
            torch.from_numpy(transforms),
        ).numpy()

    def t_pose(self, verts: np.ndarray, rest_poses: np.ndarray):
        """Re-bake A-pose rest shapes into a T-pose: returns (verts, bone poses, bone heads)."""
        b = verts.shape[0]
        orient = rest_poses[..., :3, :3].copy()
        heads = rest_poses[..., :3, 3]
        idx = {lab: i for i, lab in enumerate(self.labels)}
        for side, sign in (("L", 1.0), ("R", -1.0)):
            target = np.array([sign, 0.0, 0.0])
            up, low, wr = idx[f"upperarm01.{side}"], idx[f"lowerarm01.{side}"], idx[f"wrist.{side}"]
            sub_up = self.subtree(up)
            sub_low = self.subtree(low)
            for k in range(b):
                r1 = rotation_between(heads[k, low] - heads[k, up], target)
                fore = r1 @ (heads[k, wr] - heads[k, low])
                r2 = rotation_between(fore, target)
                orient[k, sub_up] = np.einsum("ij,njk->nik", r1, orient[k, sub_up])
                orient[k, sub_low] = np.einsum("ij,njk->nik", r2, orient[k, sub_low])
        transforms, poses = self.fk_world_orient(rest_poses, orient)
        return self.skin(verts, transforms), poses

    def subtree(self, bone: int) -> list[int]:
        out = [bone]
        for c, p in enumerate(self.parents):
            if p in out:
                out.append(c)
        return out

    def joints(self, bone_poses: np.ndarray) -> np.ndarray:
        """(B, 24, 3) joint positions: mean head of each group's first bones."""
        return np.stack(
            [bone_poses[:, self.group_roots[j]][..., :3, 3].mean(1) for j in range(24)], axis=1
        )


def sample_phenotypes(n: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
    return {
        k: torch.as_tensor(rng.uniform(lo, hi, n), dtype=torch.float64)
        for k, (lo, hi) in PHENOTYPE_RANGES.items()
    }


def evaluate(rig: AnnyRig, phen: dict[str, torch.Tensor], chunk: int = 50):
    n = len(next(iter(phen.values())))
    vs, js, ps = [], [], []
    for s in range(0, n, chunk):
        sub = {k: v[s:s + chunk] for k, v in phen.items()}
        verts, rest_poses = rig.rest(sub)
        tv, tposes = rig.t_pose(verts, rest_poses)
        vs.append(tv)
        js.append(rig.joints(tposes))
        ps.append(tposes)
    return np.concatenate(vs), np.concatenate(js), np.concatenate(ps)


def fit_regressor(verts: np.ndarray, joints: np.ndarray, template: np.ndarray, k: int = 400):
    """Sparse affine joint regressor (24, V): each joint from its k nearest template vertices."""
    n, v, _ = verts.shape
    reg = np.zeros((24, v))
    tj = joints.mean(0)
    for j in range(24):
        nn = np.argsort(np.linalg.norm(template - tj[j], axis=1))[:k]
        a = verts[:, nn, :].transpose(0, 2, 1).reshape(n * 3, k)  # (3n, k)
        y = joints[:, j, :].reshape(n * 3)
        # min |a r - y|^2 + eps |r|^2 subject to sum r = 1 (KKT system)
        eps = 1e-6
        kkt = np.zeros((k + 1, k + 1))
        kkt[:k, :k] = a.T @ a + eps * np.eye(k)
        kkt[:k, k] = 1.0
        kkt[k, :k] = 1.0
        rhs = np.concatenate([a.T @ y, [1.0]])
        reg[j, nn] = np.linalg.solve(kkt, rhs)[:k]
    return reg


def build(topology: str, phen, betas_fit=None, num_betas: int = 10):
    t0 = time.time()
    rig = AnnyRig(topology)
    verts, joints, _ = evaluate(rig, phen)
    n, v, _ = verts.shape
    flat = verts.reshape(n, -1)
    mean = flat.mean(0)
    if betas_fit is None:
        u, s, vt = np.linalg.svd(flat - mean, full_matrices=False)
        std = s[:num_betas] / np.sqrt(n - 1)
        shapedirs = (vt[:num_betas] * std[:, None]).T  # (3V, K): unit-variance betas
        betas = (flat - mean) @ vt[:num_betas].T / std
        explained = float((s[:num_betas] ** 2).sum() / (s ** 2).sum())
    else:
        betas = betas_fit
        sol, *_ = np.linalg.lstsq(betas, flat - mean, rcond=None)
        shapedirs = sol.T
        explained = None
    template = mean.reshape(v, 3)
    recon = (mean + betas @ shapedirs.T).reshape(n, v, 3)
    recon_err = np.linalg.norm(recon - verts, axis=-1)
    reg = fit_regressor(verts, joints, template)
    print(f"[{topology}] {v} vertices, {n} shapes, T-pose bake + PCA in {time.time() - t0:.1f}s; "
          f"shape-space error mean {recon_err.mean() * 1000:.2f} mm, "
          f"max {recon_err.max() * 1000:.2f} mm")
    return rig, dict(
        v_template=template, shapedirs=shapedirs.reshape(v, 3, -1), J_regressor=reg,
        weights=rig.weights24, faces=rig.faces, betas=betas, explained=explained,
        joints=joints, verts=verts,
    )


def regressor_error(rig: AnnyRig, reg: np.ndarray, phen) -> np.ndarray:
    verts, joints, _ = evaluate(rig, phen)
    pred = np.einsum("jv,nvc->njc", reg, verts)
    return np.linalg.norm(pred - joints, axis=-1)


def save_asset(path: Path, data: dict, info: dict) -> None:
    w = data["weights"].astype(np.float32)
    w[w < 1e-6] = 0.0
    w /= w.sum(1, keepdims=True)
    reg = data["J_regressor"]
    rows, cols = np.nonzero(reg)
    np.savez_compressed(
        path,
        v_template=data["v_template"].astype(np.float32),
        faces=data["faces"].astype(np.int32),
        shapedirs=data["shapedirs"].astype(np.float32),
        weights=w,
        J_regressor_rows=rows.astype(np.int16),
        J_regressor_cols=cols.astype(np.int32),
        J_regressor_vals=reg[rows, cols].astype(np.float64),
        info=np.array(json.dumps(info)),
    )
    print(f"wrote {path.name}: {path.stat().st_size / 1e6:.2f} MB")


def reference_poses(rng: np.random.Generator, n: int = 4) -> np.ndarray:
    from scanimate.body.skeleton import JOINT_INDEX

    poses = rng.normal(0.0, 0.25, (n, 24, 3))
    poses[:, 0] = rng.normal(0.0, 0.5, (n, 3))
    for name, axis, val in (("left_elbow", 1, -1.2), ("right_knee", 0, 1.0),
                            ("left_shoulder", 2, -0.8)):
        poses[:, JOINT_INDEX[name], axis] += val
    return poses.reshape(n, 72)


def write_reference(rig: AnnyRig, data: dict, path: Path, rng: np.random.Generator) -> None:
    """Anny's own kinematics and skinning of the T-posed, merged rig, for our LBS test."""
    from scipy.spatial.transform import Rotation

    from scanimate.body.skeleton import PARENTS

    phen = {k: torch.full((1,), 0.5, dtype=torch.float64) for k in PHENOTYPE_RANGES}
    verts, rest_poses = rig.rest(phen)
    tverts, tposes = rig.t_pose(verts, rest_poses)
    poses = reference_poses(rng)
    out = []
    from anny.utils import kinematics

    rest_joints = rig.joints(tposes)[0]
    chain = kinematics.get_kinematic_chain(PARENTS.tolist())
    joint_frames = np.tile(np.eye(4), (1, 24, 1, 1))
    joint_frames[0, :, :3, 3] = rest_joints
    for pose in poses:
        delta = np.tile(np.eye(4), (1, 24, 1, 1))
        delta[0, :, :3, :3] = Rotation.from_rotvec(pose.reshape(24, 3)).as_matrix()
        delta[0, 0, :3, 3] = rest_joints[0]
        transforms, _ = kinematics.forward_kinematic(
            chain, torch.from_numpy(joint_frames), torch.from_numpy(delta), "local-bone"
        )
        per_bone = transforms.numpy()[:, rig.bone_joint_idx]
        out.append(rig.skin(tverts, per_bone)[0])
    np.savez_compressed(
        path, poses=poses.astype(np.float64), rest_vertices=tverts[0].astype(np.float64),
        rest_joints=rest_joints, posed_vertices=np.stack(out).astype(np.float32),
    )
    print(f"wrote {path.name}: {path.stat().st_size / 1e3:.0f} kB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--betas", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    phen = sample_phenotypes(args.samples, rng)
    held_out = sample_phenotypes(50, rng)
    import anny

    base_info = {
        "source": f"anny {anny.__version__} (NAVER, Apache-2.0 code; MakeHuman CC0 assets)",
        "phenotype_ranges": PHENOTYPE_RANGES, "samples": args.samples, "seed": args.seed,
        "canonical": "T-pose, SMPL axes (metres, y up, facing +z)",
        "joint_groups": GROUPS,
    }
    rig, full = build("anny-noeyes-notongue", phen, num_betas=args.betas)
    err = regressor_error(rig, full["J_regressor"], held_out)
    print(f"[full] joint regressor on {len(err)} held-out phenotypes: mean "
          f"{err.mean() * 1000:.2f} mm, max {err.max() * 1000:.2f} mm")
    info = dict(base_info, topology="anny-noeyes-notongue", regressor_max_mm=float(err.max() * 1e3),
                explained_variance=full["explained"])
    save_asset(ASSETS / "anny24.npz", full, info)

    rig_s, small = build("notoes_collapse10pc", phen, betas_fit=full["betas"])
    err = regressor_error(rig_s, small["J_regressor"], held_out)
    print(f"[small] joint regressor on held-out phenotypes: mean {err.mean() * 1000:.2f} mm, "
          f"max {err.max() * 1000:.2f} mm")
    info = dict(base_info, topology="notoes_collapse10pc", regressor_max_mm=float(err.max() * 1e3))
    save_asset(ASSETS / "anny24_small.npz", small, info)
    FIXTURES.mkdir(parents=True, exist_ok=True)
    write_reference(rig_s, small, FIXTURES / "anny_reference_small.npz", rng)


if __name__ == "__main__":
    main()
