"""Import a GLB into Blender and report what Blender makes of it (run as its own process).

``python blender_check.py REQUEST.json`` with the ``bpy`` module (Blender 5.0 as a Python module,
GPL; an optional test dependency installed in a separate environment, never imported by
scanimate itself). REQUEST.json holds one job or a list of jobs::

    {"glb": "avatar.glb", "out": "report.npz",
     "evaluate": [{"animation": "cmu_01_01" or null, "time": 0.5}, ...]}

The file is imported with ``bpy.ops.import_scene.gltf`` (default options: Blender converts glTF's
y-up metres to its z-up world, (x, y, z) -> (x, -z, y)). For each evaluation the named action
is made the armature's only active one (its NLA tracks muted), the scene is set to the frame of
``time`` seconds (``time * scene fps``, sub-frames included) and every visible mesh object's
vertices are read from the evaluated depsgraph (modifiers, i.e. the armature deformation,
applied), in Blender's world coordinates.

report.npz holds ``meta`` (a JSON string: scene fps, bones with parents, actions with their key
counts and key frames, the meshes with vertex counts and vertex group names), per mesh
``weights/<name>`` (V, G) vertex group weights and ``rest/<name>`` (V, 3) world vertices at
import, and per evaluation ``eval<k>/<object name>`` (V, 3) world vertices.
"""

from __future__ import annotations

import json
import sys


def _fcurves(action):
    """Every F-curve of an action (Blender 5's layered actions, or the legacy list)."""
    if hasattr(action, "fcurves"):
        return list(action.fcurves)
    from bpy_extras import anim_utils

    curves = []
    for slot in action.slots:
        bag = anim_utils.action_get_channelbag_for_slot(action, slot)
        if bag is not None:
            curves += list(bag.fcurves)
    return curves


def _actions_meta(bpy) -> dict:
    out = {}
    for action in bpy.data.actions:
        curves = _fcurves(action)
        keys = max((len(c.keyframe_points) for c in curves), default=0)
        rotation = [c for c in curves if c.data_path.endswith("rotation_quaternion")]
        frames = [k.co[0] for k in rotation[0].keyframe_points] if rotation else []
        out[action.name] = {"fcurves": len(curves), "keys": keys, "key_frames": frames,
                            "paths": sorted({c.data_path for c in curves})[:200]}
    return out


def _world_vertices(obj, depsgraph):
    import numpy as np

    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        co = np.zeros(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        m = np.array(evaluated.matrix_world)
        return co @ m[:3, :3].T + m[:3, 3], abs(np.linalg.det(m[:3, :3]))
    finally:
        evaluated.to_mesh_clear()


def main(argv: list[str]) -> int:
    """Run every job of REQUEST.json (one object, or a list of them); returns the exit code."""
    with open(argv[0], encoding="utf-8") as handle:
        request = json.load(handle)
    for job in request if isinstance(request, list) else [request]:
        check(job)
    return 0


def check(request: dict) -> None:
    """Import one GLB and write its report (see the module docstring)."""
    import bpy
    import numpy as np

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=request["glb"])
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    armatures = [o for o in scene.objects if o.type == "ARMATURE"]
    # (the importer's bone display shape, an icosphere, is not part of the content)
    meshes = [o for o in scene.objects if o.type == "MESH" and len(o.data.vertices)
              and not o.name.startswith("Icosphere")]
    arrays = {}
    meta = {"fps": fps, "frame_start": scene.frame_start, "actions": _actions_meta(bpy),
            "armatures": [], "meshes": []}
    for arm in armatures:
        bones = arm.data.bones
        meta["armatures"].append({
            "name": arm.name, "bones": [b.name for b in bones],
            "parents": [b.parent.name if b.parent else None for b in bones],
            "nla_tracks": [t.name for t in arm.animation_data.nla_tracks]
            if arm.animation_data else []})
    for obj in meshes:
        groups = [g.name for g in obj.vertex_groups]
        weights = np.zeros((len(obj.data.vertices), len(groups)))
        for v in obj.data.vertices:
            for g in v.groups:
                weights[v.index, g.group] = g.weight
        arrays[f"weights/{obj.name}"] = weights
        co = np.zeros(len(obj.data.vertices) * 3)
        obj.data.vertices.foreach_get("co", co)  # the mesh as imported, not deformed
        m = np.array(obj.matrix_world)
        arrays[f"rest/{obj.name}"] = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
        images = []
        for slot in obj.material_slots:
            tree = slot.material.node_tree if slot.material and slot.material.use_nodes else None
            for node in tree.nodes if tree else []:
                if node.type == "TEX_IMAGE" and node.image is not None:
                    linked = [link.to_socket.name for out in node.outputs for link in out.links]
                    images.append({"size": list(node.image.size), "to": linked})
        meta["meshes"].append({"name": obj.name, "vertices": len(obj.data.vertices),
                               "groups": groups, "uv_layers": [u.name for u in obj.data.uv_layers],
                               "images": images,
                               "modifiers": [m.type for m in obj.modifiers]})
    for k, item in enumerate(request.get("evaluate", [])):
        name = item.get("animation")
        for arm in armatures:
            if arm.animation_data is None:
                arm.animation_data_create()
            for track in arm.animation_data.nla_tracks:
                track.mute = True
            if name is not None:
                arm.animation_data.action = bpy.data.actions[name]
                slots = arm.animation_data.action_suitable_slots
                if slots:
                    arm.animation_data.action_slot = slots[0]
        frame = float(item["time"]) * fps  # the importer puts time 0 at frame 0
        whole = int(np.floor(frame + 1e-6))
        scene.frame_set(whole, subframe=max(frame - whole, 0.0))
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for obj in meshes:
            verts, det = _world_vertices(obj, depsgraph)
            if det > 1e-12:
                arrays[f"eval{k}/{obj.name}"] = verts
    np.savez(request["out"], meta=np.array(json.dumps(meta)), **arrays)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
