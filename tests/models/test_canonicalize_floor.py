"""Canonicalisation reaches its floor with the true weights: on the synthetic tiny subject
(whose GT is exact), the scans canonicalised by inverse LBS with the GT skinning weights land on
the frame's GT canonical surface (the canonical clothed mesh plus that pose's displacement) as
closely as the raw scans lie on the GT posed surface: scanner noise is all that is left."""

import json

import igl
import numpy as np
import pytest
import torch

from scanimate.body import lbs
from scanimate.config import load_config
from scanimate.data.meshio import read_mesh
from scanimate.models.canonicalize import canonicalize_scan, nearest_body_weights_fn
from scanimate.synth import deform as D
from scanimate.synth.clothed import build_clothed
from tests.runs import skinning_setup

FRAMES = ("walk_0001", "walk_0003", "arms_0002")


@pytest.fixture(scope="module")
def setup(tiny_subject):
    cfg = load_config("fast", ["device=cpu"])
    run, subject, space, scans = skinning_setup(tiny_subject, cfg)
    meta = json.loads((tiny_subject / "subject.json").read_text())
    clothed = build_clothed(subject.body, np.array(meta["betas"]), meta["garments"],
                            seed=meta["seed"])
    return subject, space, {s.id: s for s in scans if s.id in FRAMES}, clothed


def _barycentric_weights(points, vertices, faces, weights):
    """GT weights (N, 24) interpolated at the closest point of the GT mesh, and the distance."""
    sq, face, closest = igl.point_mesh_squared_distance(points, vertices, faces)
    tri = faces[face]
    a, b, c = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
    e0, e1, e2 = b - a, c - a, closest - a
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    d20, d21 = (e2 * e0).sum(1), (e2 * e1).sum(1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    u = (d00 * d21 - d01 * d20) / den
    bary = np.stack([1 - v - u, v, u], axis=1)
    return (weights[tri] * bary[..., None]).sum(1), np.sqrt(sq)


def _kept(canon) -> np.ndarray:
    return np.unique(canon.faces[canon.keep].numpy().reshape(-1))


def test_gt_weights_put_the_scans_on_the_gt_canonical_surface(setup, tiny_subject):
    subject, space, scans, clothed = setup
    gt_weights = np.load(tiny_subject / "gt" / "weights.npy").astype(np.float64)
    model = D.deform_model(clothed)
    rest_joints = subject.rest_joints()
    assert np.abs(rest_joints.numpy() - clothed.rest_joints).max() < 1e-5
    floor_means, baseline_means = [], []
    for fid in FRAMES:
        scan = scans[fid]
        world = read_mesh(tiny_subject / "gt" / f"{fid}.npz")
        posed_gt = lbs.remove_global(torch.as_tensor(world.vertices)[None],
                                     scan.pose[None, :3].double(), rest_joints[None, 0].double(),
                                     scan.transl[None].double())[0].numpy()
        x = scan.vertices.double().numpy()
        w, noise = _barycentric_weights(x, posed_gt, world.faces, gt_weights)
        canon = canonicalize_scan(scan, lambda p, w=w: torch.as_tensor(w, dtype=torch.float32)
                                  [None])
        local = D.local_transforms(scan.pose.double().numpy()[None], clothed.rest_joints,
                                   space.pose)[0]
        surface = clothed.canonical_vertices + D.pose_displacement(model, local)
        kept = _kept(canon)
        d = np.sqrt(igl.point_mesh_squared_distance(
            canon.vertices.double().numpy()[kept], surface, clothed.faces)[0])
        # the floor: as far from the canonical GT as the scan is from the posed GT
        assert canon.kept_area_fraction > 0.95  # measured 0.974-0.981
        assert np.median(d) < 1.2e-3 and np.percentile(d, 99) < 5e-3
        assert d.mean() < 1.1 * noise[kept].mean() + 1e-4  # measured 0.83-0.90 mm vs 0.80
        floor_means.append(d.mean())
        # and what the weights of the nearest body vertex (the rigged-scan baseline) leave
        base = canonicalize_scan(scan, nearest_body_weights_fn(subject.body.tensor("weights"),
                                                               scan))
        kb = _kept(base)
        baseline_means.append(np.sqrt(igl.point_mesh_squared_distance(
            base.vertices.double().numpy()[kb], surface, clothed.faces)[0]).mean())
    assert np.mean(baseline_means) > 1.4 * np.mean(floor_means)  # measured 1.75
