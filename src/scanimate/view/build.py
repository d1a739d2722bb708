"""Build the viewer folder from a run (or from a rigged GLB alone).

From a run: the rigged avatar (``avatar.glb``: the canonical mesh with the weights of g^c, see
:mod:`scanimate.export.rig`) with one animation per motion and per held-out sequence; the
SCANimate surface (``surface.glb``: one mesh per frame, pose-dependent, from an ``animate``
output folder or posed here) together with the avatar animation of exactly those poses, so
switching between them shows what the pose-dependent surface adds over plain skinning; and,
when the run has been evaluated, the error colours (``eval.glb``, :mod:`scanimate.view.errors`).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanimate.errors import InputError
from scanimate.export.animation import RigAnimation
from scanimate.view.site import ViewerManifest, copy_into, write_site

log = logging.getLogger(__name__)


@dataclass
class ViewerSpec:
    """What to put in the viewer.

    Attributes:
        motions: named motions (built-in names or files), one animation each.
        frames: frame range "A:B" of each motion (None: all); stride: every N-th frame.
        held_out: add the subject's held-out sequences.
        resolution: marching cubes on about resolution^3 cells.
        animation: an ``animate`` output folder (frame_*.ply + motion.json) for the surface.
        surface_frames: without ``animation``: pose the surface on this many frames of the
            first motion (0: no surface); with it, the most meshes taken from the folder.
        metrics: ``scanimate eval --json`` output for the error colours (None: none).
        eval_frames: evaluated frames shown per split.
        joint_map: BVH joint map for the motions.
    """

    motions: list[str] = field(default_factory=lambda: ["cmu_01_01", "cmu_01_03"])
    frames: str | None = "0:600"
    stride: int = 4
    held_out: bool = True
    resolution: int = 128
    animation: Path | None = None
    surface_frames: int = 8
    metrics: Path | None = None
    eval_frames: int = 2
    joint_map: Path | None = None


def _clip_info(clip: RigAnimation, label: str | None = None) -> dict:
    return {"fps": clip.fps, "frames": len(clip.poses), "label": label or clip.name}


def surface_from_animation(folder: Path, body, joint_map: Path | None = None,
                           max_frames: int = 12) -> tuple[list, RigAnimation]:
    """The meshes of an ``animate`` output folder (every k-th, so at most ``max_frames``) and
    the clip of the poses they were made with (rebuilt from its motion.json: source, first
    frame, stride, frames, fps)."""
    from scanimate.data.meshio import read_mesh
    from scanimate.data.motion import load_motion, resample

    info_path = folder / "motion.json"
    if not info_path.is_file():
        raise InputError("not an animate output folder (no motion.json)", folder)
    info = json.loads(info_path.read_text())
    paths = sorted(folder.glob("frame_*.ply")) or sorted(folder.glob("frame_*.obj"))
    if len(paths) != info["frames"]:
        raise InputError(f"motion.json lists {info['frames']} frames, the folder has "
                         f"{len(paths)} meshes", folder)
    motion = load_motion(info["source"], body=body, joint_map=joint_map)
    stride = int(info.get("stride", 1))
    if abs(motion.fps / stride - info["fps"]) > 1e-6 * info["fps"]:
        motion = resample(motion, info["fps"] * stride)  # animate --fps resampled it
    start = int(info.get("first_frame", 0))
    every = max(1, -(-len(paths) // max(1, max_frames)))
    motion = motion.slice(start, start + stride * len(paths), stride * every)
    meshes = []
    for path in paths[::every]:
        mesh = read_mesh(path)
        meshes.append((mesh.vertices, mesh.faces, mesh.colors))
    name = f"{Path(str(info['source'])).stem} (surface frames)"
    return meshes, RigAnimation(name, motion.poses, motion.trans, motion.fps)


def posed_surface(avatar, clip: RigAnimation, count: int, resolution: int
                  ) -> tuple[list, RigAnimation]:
    """``count`` frames spread over ``clip`` posed with the avatar, and the clip of them."""
    stride = max(1, int(np.ceil(len(clip.poses) / count)))
    poses, trans = clip.poses[::stride][:count], clip.trans[::stride][:count]
    motions = avatar.sequence_motions(clip.poses, clip.trans, clip.fps)[::stride][:count]
    meshes = []
    for pose, transl, motion in zip(poses, trans, motions, strict=True):
        posed = avatar.pose_mesh(pose, transl, resolution=resolution, motion=motion)
        meshes.append((posed.vertices, posed.faces, posed.colors))
    return meshes, RigAnimation(f"{clip.name} (surface frames)", poses, trans,
                                clip.fps / stride)


def build_from_run(folder: str | Path, run_dir: str | Path, spec: ViewerSpec,
                   device: str = "cpu", subject_dir: str | Path | None = None) -> Path:
    """Write the viewer of a trained run into ``folder``; returns index.html's path."""
    from scanimate.animate.avatar import Avatar
    from scanimate.body import JOINT_NAMES
    from scanimate.export.gltf import write_animated_glb, write_rigged_glb
    from scanimate.export.rig import held_out_clips, motion_clips, rigged_avatar

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    avatar = Avatar(run_dir, device, subject_dir=subject_dir)
    body = avatar.subject.body
    clips = motion_clips(spec.motions, body, spec.frames, spec.stride, spec.joint_map)
    labels = {c.name: f"{c.name} ({len(c.poses)} frames)" for c in clips}
    if spec.held_out:
        for clip in held_out_clips(avatar.subject.root):
            clips.append(clip)
            labels[clip.name] = f"held out: {clip.name} ({len(clip.poses)} frames)"
    manifest = ViewerManifest("avatar.glb", title=f"scanimate: {Path(run_dir).name}")
    surface_clip = None
    if spec.animation is not None:
        meshes, surface_clip = surface_from_animation(Path(spec.animation), body,
                                                      spec.joint_map, spec.surface_frames)
    elif spec.surface_frames > 0 and clips:
        meshes, surface_clip = posed_surface(avatar, clips[0], spec.surface_frames,
                                             spec.resolution)
    if surface_clip is not None:
        write_animated_glb(folder / "surface.glb", meshes, surface_clip.fps, mode="nodes")
        clips.append(surface_clip)
        labels[surface_clip.name] = (f"{surface_clip.name}: the poses of the SCANimate "
                                     f"surface ({len(meshes)} frames)")
        manifest.surface = {"file": "surface.glb", "fps": surface_clip.fps,
                            "frames": len(meshes), "clip": surface_clip.name}
    rest, faces, colors, weights = rigged_avatar(avatar, spec.resolution)
    write_rigged_glb(folder / "avatar.glb", rest, faces, colors, weights,
                     avatar.rest_joints.numpy(), body.parents, JOINT_NAMES, animations=clips)
    manifest.clips = {c.name: _clip_info(c, labels.get(c.name)) for c in clips}
    manifest.default_clip = clips[0].name if clips else None
    if spec.metrics is not None:
        from scanimate.view.errors import read_metrics, write_error_glb

        metrics = read_metrics(spec.metrics)
        data = subject_dir or metrics.get("data")
        if data is None or not Path(data).is_dir():
            data = avatar.subject.root
        frames = write_error_glb(folder / "eval.glb", avatar, metrics, data, spec.resolution,
                                 spec.eval_frames)
        manifest.eval = {"file": "eval.glb", "max_mm": 20.0, "frames": frames}
    return write_site(folder, manifest)


def build_from_glb(folder: str | Path, glb: str | Path, animation: Path | None = None
                   ) -> Path:
    """Write the viewer of a rigged GLB (as ``scanimate export`` writes it) into ``folder``,
    with the meshes of an ``animate`` folder as the surface when given."""
    from scanimate.data.meshio.gltf import read_glb
    from scanimate.export.gltf import write_animated_glb

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        doc = read_glb(glb).gltf
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the GLB ({exc})", glb) from exc
    if not doc.get("skins"):
        raise InputError("the GLB has no skinned mesh (write one with scanimate export)", glb)
    manifest = ViewerManifest(copy_into(Path(glb), folder, "avatar.glb"),
                              title=f"scanimate: {Path(glb).name}")
    manifest.clips = {a.get("name", f"animation_{k}"): {"label": a.get("name", "")}
                      for k, a in enumerate(doc.get("animations", []))}
    if animation is not None:
        from scanimate.data.meshio import read_mesh

        info_path = Path(animation) / "motion.json"
        if not info_path.is_file():
            raise InputError("not an animate output folder (no motion.json)", animation)
        info = json.loads(info_path.read_text())
        meshes = [(m.vertices, m.faces, m.colors) for m in
                  map(read_mesh, sorted(Path(animation).glob("frame_*.ply")))]
        if not meshes:
            raise InputError("no frame_*.ply meshes", animation)
        write_animated_glb(folder / "surface.glb", meshes, info["fps"], mode="nodes")
        manifest.surface = {"file": "surface.glb", "fps": info["fps"], "frames": len(meshes),
                            "clip": None}
    return write_site(folder, manifest)
