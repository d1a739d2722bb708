"""A simulated garment on a synthetic subject: one solve per motion clip, the GT mesh it adds.

For every clip (in the order given, each in time order from its own settling phase, see
:mod:`scanimate.synth.cloth.schedule`) the garment is simulated on the clothed body
(:mod:`scanimate.synth.cloth.simulate`) and its positions at the clip's frames are kept. The
ground-truth mesh of a frame is the clothed body's posed surface followed by the garment,
refined by midpoint subdivision (positions interpolated linearly, as a renderer would) until
its edges are no longer than the body's, so the scanner re-meshes both at the same density.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from scanimate.mesh.subdivide import subdivide_n
from scanimate.synth.cloth import simulate as S
from scanimate.synth.cloth.schedule import timeline
from scanimate.synth.cloth.templates import ClothTemplate, build_template
from scanimate.synth.deform import deform_model


@dataclass
class SimulatedGarment:
    """The garment's part of every GT mesh.

    Attributes:
        template: the coarse simulated mesh (Vc vertices).
        faces: (Fd, 3) faces of the refined mesh, indices from 0.
        matrix: (Vd, Vc) sparse refinement (positions and colours).
        colors: (Vd, 3) RGB in [0, 1].
        rest: (Vd, 3) the refined template in the rest pose, metres.
        positions: clip name -> (N, Vd, 3) float64 world positions at the clip's frames.
        stats: JSON-able solver figures (``subject.json``'s "cloth").
    """

    template: ClothTemplate
    faces: np.ndarray
    matrix: sp.csr_matrix
    colors: np.ndarray
    rest: np.ndarray
    positions: dict[str, np.ndarray]
    stats: dict


def refinement(template: ClothTemplate, edge_length: float) -> tuple[np.ndarray, sp.csr_matrix]:
    """Midpoint subdivisions of the template until its mean edge is <= 1.5 ``edge_length`` (m):
    the scanner refines the whole GT mesh once more below its cell, so this keeps the cloth
    part from dominating the GT mesh's size (2 subdivisions for the shipped garments)."""
    times = max(0, int(np.ceil(np.log2(max(template.edge_length / (1.5 * edge_length), 1.0)))))
    return subdivide_n(template.faces, len(template.vertices), times)


def lead_in_frames(clip, periods: float) -> int:
    """Clip frames simulated before ``clip``'s first frame: ``periods`` times its N frames,
    rounded, for a procedural clip (one period of a looping motion); 0 for a motion file's."""
    if periods < 0:
        raise ValueError("the cloth lead-in must be >= 0 periods")
    return int(round(periods * len(clip.poses))) if clip.source == "procedural" else 0


def simulate_garment(name: str, body, clothed, clips, seed: int, params: S.ClothParams,
                     cache_dir: Path | None, log=None) -> SimulatedGarment:
    """Dress ``clothed`` (a :class:`~scanimate.synth.clothed.ClothedBody`) in cloth garment
    ``name`` and simulate it through every clip of ``clips`` ((MotionClip, role) pairs).

    Args:
        body: the body model (its faces and vertex count make the collider).
        seed: draws the garment's colours.
        cache_dir: solver cache (None: no cache).
        log: optional callable taking one progress line.
    """
    template = build_template(name, clothed.rest_vertices, clothed.body_weights,
                              clothed.weights, clothed.rest_joints, seed)
    faces, matrix = refinement(template, clothed.edge_length)
    model = deform_model(clothed)
    positions, sequences, blender = {}, {}, "?"
    for clip, _ in clips:
        lead = lead_in_frames(clip, params.lead_in)
        line = timeline(clip.poses, clip.trans, clip.fps, params.substeps, params.ramp,
                        params.hold, lead)
        collider = S.body_frames(model, clothed.canonical_vertices, clothed.rest_joints,
                                 clothed.canonical_pose, line, body.num_vertices)
        base = S.template_frames(template, clothed.rest_joints, line)
        out = S.simulate_clip(template, collider, body.faces, base, line, params, cache_dir)
        positions[clip.name] = np.stack([matrix @ p.astype(np.float64)
                                         for p in out["positions"]])
        sequences[clip.name] = {
            "solver_frames": out["frames"], "lead_in_frames": lead, "cached": out["cached"],
            "solver_seconds": round(float(out["seconds"].sum()), 3),
            "seconds_per_frame": round(float(out["seconds"].mean()), 4),
        }
        if log is not None:
            per = sequences[clip.name]["seconds_per_frame"]
            how = "cached" if out["cached"] else f"{per} s a solver frame"
            log(f"cloth {name}: {clip.name} ({out['frames']} solver frames, {how})")
        blender = out["blender"]
    solved = [s for s in sequences.values() if not s["cached"]]
    stats = {
        "garment": name, "solver": f"Blender {blender} cloth (bpy)",
        "vertices": int(len(template.vertices)), "faces": int(len(template.faces)),
        "pinned": int(len(template.pin)), "edge_mm": round(1000 * template.edge_length, 2),
        "gt_vertices": int(matrix.shape[0]), "params": asdict(params), "sequences": sequences,
        "seconds_per_frame": (round(sum(s["solver_seconds"] for s in solved)
                                    / sum(s["solver_frames"] for s in solved), 4)
                              if solved else None),
    }
    return SimulatedGarment(template, faces, matrix, np.clip(matrix @ template.colors, 0, 1),
                            matrix @ template.vertices, positions, stats)
