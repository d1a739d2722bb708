"""TensorBoard logs: every loss and learning rate as scalars, and a preview image."""

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from scanimate.cli import main

ARGS = ["--quiet", "--stages", "skinning,geometry", "log_every=1", "preview_every=5",
        "skinning.net.widths=[16,16,16]", "skinning.scan_points=200", "skinning.body_points=200",
        "skinning.smooth_triangles=50", "skinning.pretrain.epochs=2", "skinning.joint.epochs=2",
        "skinning.batch_frames=4",
        "geometry.iterations=10", "geometry.net.widths=[32,32,32,32]",
        "geometry.surface_points=300", "geometry.box_points=100", "geometry.perturbed_points=300"]


def test_scalars_and_preview_image(body_subject, tmp_path):
    run = tmp_path / "run"
    assert main(["train", str(body_subject), "--out", str(run), *ARGS]) == 0
    acc = EventAccumulator(str(run / "logs"), size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for term in ("body", "scan_prior", "sparsity", "latent", "total", "lr"):
        assert f"skinning/pretrain/{term}" in tags
    for term in ("weight_cycle", "position_cycle", "smoothness", "lr"):
        assert f"skinning/joint/{term}" in tags
    for term in ("surface", "normal", "eikonal", "offsurface", "total", "lr"):
        assert f"geometry/{term}" in tags
    # 6 frames in batches of 4: 2 iterations per epoch, 2 epochs, logged every iteration
    assert len(acc.Scalars("skinning/pretrain/total")) == 4
    images = acc.Tags()["images"]
    assert "geometry/canonical_avatar" in images
    assert len(acc.Images("geometry/canonical_avatar")) >= 1
