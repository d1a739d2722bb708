"""OBJ meshes: positions, faces and vertex colours through trimesh's parser (order kept),
colours of textured OBJs (``mtllib`` + ``map_Kd`` + per-corner UVs) sampled from their images,
and the writer."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from scanimate.data.meshio.colour import image_array, mean_per_vertex, sample_texture
from scanimate.data.meshio.mesh import Mesh, mesh_from_raw
from scanimate.errors import InputError
from scanimate.utils.io import atomic_write


def read_obj(data: bytes, path: Path, notes: list[str]) -> Mesh:
    """The mesh of an OBJ file's bytes ``data``: positions, faces and vertex colours as
    stored, else the colours of its textures (see :func:`_obj_texture_colors`).

    Args:
        data: the file's bytes.
        path: the file (its folder holds the MTL and images), for messages.
        notes: gets a line for every texture left out (missing or unreadable MTL or image).

    Raises:
        InputError: malformed vertices / faces, or UV / vertex indices out of range.
    """
    mesh = mesh_from_raw(_load_obj(data), path)
    if mesh.colors is not None or b"mtllib" not in data or b"vt" not in data:
        return mesh
    text = data.decode("utf-8", errors="replace")
    mesh.colors = _obj_texture_colors(text, path, mesh.n_vertices, notes)
    return mesh


def _load_obj(data: bytes) -> dict:
    """trimesh's OBJ loader output: ``vertices`` and ``faces`` (several objects concatenated,
    their attributes dropped), ``vertex_colors`` where stored."""
    from trimesh.exchange.obj import load_obj

    text = data.decode("utf-8", errors="replace")
    out = load_obj(io.StringIO(text), resolver=None, skip_materials=True, maintain_order=True,
                   group_material=False)
    parts = list(out.get("geometry", {}).values())
    if not parts:  # vertices only (or nothing): a point cloud
        return {"vertices": out.get("vertices", np.zeros((0, 3))), "faces": None}
    if len(parts) == 1:
        return parts[0]
    # several objects: concatenate positions and faces (attributes are dropped)
    verts = [np.reshape(p["vertices"], (-1, 3)) for p in parts]
    offsets = np.cumsum([0] + [len(v) for v in verts])
    faces = [np.reshape(p.get("faces", []), (-1, 3)).astype(np.int64) + o
             for p, o in zip(parts, offsets, strict=False)]
    return {"vertices": np.concatenate(verts), "faces": np.concatenate(faces)}


def _obj_corners(text: str):
    """Mtllib names, UVs (T, 2), and every face corner's (vertex index, uv index, material),
    0-based, as :func:`_obj_corners_lines` returns them; parsed by numpy per block of faces
    for the common case of a large scan (one corner layout, no relative indices, no line
    continuations), else by the line loop."""
    data = text.encode()
    if b"\\\n" in data or b"\t" in data:
        return _obj_corners_lines(text)
    libs: list[str] = []
    uv_lines: list[bytes] = []
    materials: list[str | None] = [None]
    blocks: list[tuple[int, list[bytes]]] = [(0, [])]
    n_v = 0
    for line in data.split(b"\n"):
        head = line[:2]
        if head == b"f ":
            blocks[-1][1].append(line[2:])
        elif head == b"v ":
            n_v += 1
        elif head == b"vt":
            uv_lines.append(line[3:])
        elif line.startswith(b"usemtl"):
            name = line[6:].decode(errors="replace").strip()
            if name not in materials:
                materials.append(name)
            blocks.append((materials.index(name), []))
        elif line.startswith(b"mtllib"):
            libs.append(line[6:].decode(errors="replace").strip())
    uvs = np.zeros((len(uv_lines), 2))
    if uv_lines:
        values = np.array(b" ".join(uv_lines).split(), dtype=np.float64)
        if len(values) not in (2 * len(uv_lines), 3 * len(uv_lines)):
            return _obj_corners_lines(text)
        uvs = values.reshape(len(uv_lines), -1)[:, :2].copy()
    cv, ct, cm = [], [], []
    for index, lines in blocks:
        if not lines:
            continue
        pairs = _corner_pairs(b" ".join(lines))
        if pairs is None:  # relative indices or mixed corner layouts: the line loop
            return _obj_corners_lines(text)
        cv.append(pairs[:, 0] - 1)
        ct.append(pairs[:, 1] - 1)
        cm.append(np.full(len(pairs), index, dtype=np.int64))
    corners = (np.stack([np.concatenate(cv), np.concatenate(ct), np.concatenate(cm)])
               if cv else np.zeros((3, 0), dtype=np.int64))
    return libs, uvs, corners, materials, n_v


def _corner_pairs(faces: bytes) -> np.ndarray | None:
    """(C, 2) vertex and UV index (1-based) of every corner of the face tokens when they all
    share one ``v/vt`` or ``v/vt/vn`` layout, parsed in one numpy call; (0, 2) when none has a
    UV (``v``, ``v//vn``); None otherwise (relative indices, mixed layouts)."""
    if b"-" in faces:
        return None
    slashes = faces.count(b"/")
    if not slashes or (b"//" in faces and faces.count(b"//") * 2 == slashes):
        return np.zeros((0, 2), dtype=np.int64)
    if b"//" in faces:
        return None
    per = faces.split(None, 1)[0].count(b"/") + 1
    numbers = np.array(faces.replace(b"/", b" ").split(), dtype=np.int64)
    if len(numbers) % per or slashes * per != len(numbers) * (per - 1):
        return None
    return numbers.reshape(-1, per)[:, :2]


def _obj_corners_lines(text: str):
    """One pass over the OBJ text, line by line: mtllib names, UVs (T, 2), and every face
    corner's (vertex index, uv index, material name), 0-based, relative indices resolved."""
    libs: list[str] = []
    uvs: list[tuple[float, float]] = []
    corner_v: list[int] = []
    corner_t: list[int] = []
    corner_m: list[int] = []
    materials: list[str | None] = [None]
    current, n_v = 0, 0
    for line in text.splitlines():
        head = line[:2]
        if head == "v ":
            n_v += 1
        elif head == "vt":
            tok = line.split()
            uvs.append((float(tok[1]), float(tok[2]) if len(tok) > 2 else 0.0))
        elif head == "f ":
            for tok in line.split()[1:]:
                parts = tok.split("/")
                if len(parts) < 2 or not parts[1]:
                    continue
                vi, ti = int(parts[0]), int(parts[1])
                corner_v.append(vi - 1 if vi > 0 else n_v + vi)
                corner_t.append(ti - 1 if ti > 0 else len(uvs) + ti)
                corner_m.append(current)
        elif line.startswith("usemtl"):
            name = line[6:].strip()
            if name not in materials:
                materials.append(name)
            current = materials.index(name)
        elif line.startswith("mtllib"):
            libs.append(line[6:].strip())
    corners = np.array([corner_v, corner_t, corner_m], dtype=np.int64).reshape(3, -1)
    return libs, np.array(uvs, dtype=np.float64).reshape(-1, 2), corners, materials, n_v


def _find_file(name: str, folders: list[Path]) -> Path | None:
    """``name`` (as written in an OBJ / MTL: maybe Windows separators) in one of ``folders``,
    else its base name there."""
    name = name.strip().strip('"').replace("\\", "/")
    for candidate in (name, name.rsplit("/", 1)[-1]):
        for folder in folders:
            path = folder / candidate
            if candidate and path.is_file():
                return path
    return None


def _parse_mtl(path: Path) -> dict[str, dict]:
    """material name -> {"Kd": (3,) floats, "map_Kd": image file name as written}."""
    out: dict[str, dict] = {}
    current: dict = {}
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "newmtl":
            current = out.setdefault(line.split(None, 1)[1].strip() if len(tok) > 1 else "", {})
        elif tok[0] == "Kd" and len(tok) >= 4:
            current["Kd"] = np.array([float(t) for t in tok[1:4]])
        elif tok[0] == "map_Kd" and len(tok) >= 2:
            # options ("-o u v", "-bm 1", ...) come first; the file name is the rest
            words, i = tok[1:], 0
            while i < len(words) - 1 and words[i].startswith("-"):
                i += 1
                while i < len(words) - 1 and _is_number(words[i]):
                    i += 1
            current["map_Kd"] = " ".join(words[i:])
    return out


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _load_image(path: Path) -> np.ndarray:
    """(H, W, 3) float64 RGB in [0, 1] (sRGB values as stored) of an image file."""
    from PIL import Image

    with Image.open(path) as image:
        return image_array(image)


def _obj_texture_colors(text: str, path: Path, n_vertices: int, notes: list[str]):
    """(V, 3) colours sampled from the OBJ's textures (mean over each vertex's corners), or
    None (no texture, or one that cannot be read: a note says why)."""
    libs, uvs, corners, materials, n_v = _obj_corners(text)
    if not libs or not corners.shape[1] or not len(uvs):
        return None
    if n_v != n_vertices:
        notes.append(f"{n_v} vertex lines but {n_vertices} vertices read; texture colours "
                     "skipped")
        return None
    library: dict[str, dict] = {}
    for name in libs:
        mtl = _find_file(name, [path.parent])
        if mtl is None:
            notes.append(f"material library {name!r} not found; reading without colour")
            return None
        library.update(_parse_mtl(mtl))
        folders = [mtl.parent, path.parent]
    v, t, m = corners
    if v.min() < 0 or v.max() >= n_vertices or t.min() < 0 or t.max() >= len(uvs):
        raise InputError("face UV or vertex index out of range", path)
    samples = np.full((len(v), 3), np.nan)
    textured = False
    for index, name in enumerate(materials):
        mat = library.get(name) if name is not None else None
        mask = m == index
        if mat is None or not mask.any():
            continue
        if "map_Kd" in mat:
            image_path = _find_file(mat["map_Kd"], folders)
            if image_path is None:
                notes.append(f"texture image {mat['map_Kd']!r} (material {name!r}) not found; "
                             "reading without colour")
                return None
            try:
                image = _load_image(image_path)
            except Exception as exc:
                notes.append(f"texture image {image_path.name!r} unreadable "
                             f"({type(exc).__name__}); reading without colour")
                return None
            samples[mask] = sample_texture(image, uvs[t[mask]])
            textured = True
        else:
            samples[mask] = np.clip(mat.get("Kd", np.ones(3)), 0.0, 1.0)
    if not textured:
        return None
    return mean_per_vertex(samples, v, n_vertices)


def write_obj(path: Path, mesh: Mesh) -> None:
    """Write ``mesh`` atomically as an OBJ: positions as doubles, vertex colours as floats on
    the ``v`` lines, normals as ``vn`` lines (``f v//vn`` corners), 1-based faces."""
    with atomic_write(path, "w", newline="\n") as handle:
        _write_obj(handle, mesh)


def _write_obj(handle, mesh: Mesh) -> None:
    handle.write("# written by scanimate\n")
    if mesh.n_vertices:
        if mesh.colors is not None:
            rows = np.concatenate([mesh.vertices, mesh.colors.astype(np.float64)], axis=1)
            np.savetxt(handle, rows, fmt="v %.17g %.17g %.17g %.6g %.6g %.6g")
        else:
            np.savetxt(handle, mesh.vertices, fmt="v %.17g %.17g %.17g")
    if mesh.normals is not None and mesh.n_vertices:
        np.savetxt(handle, mesh.normals.astype(np.float64), fmt="vn %.9g %.9g %.9g")
    if mesh.n_faces:
        one = mesh.faces + 1
        if mesh.normals is not None:
            np.savetxt(handle, np.repeat(one, 2, axis=1), fmt="f %d//%d %d//%d %d//%d")
        else:
            np.savetxt(handle, one, fmt="f %d %d %d")
