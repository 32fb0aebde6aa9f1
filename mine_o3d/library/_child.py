"""The asset reader process (started by mine_o3d.library.reader, run as a
script: it imports nothing of mine_o3d but the standard-library module that
defers Open3D-ML, mine_o3d/core/open3d_ml.py, loaded by its path).

Open3D's C++ readers can crash on a malformed file (a PLY face naming a
vertex that does not exist is a segmentation fault), so asset files are read
here and never in a process that holds a run. Each request is one JSON line
on stdin, ``{"path": mesh file, "out": .npz to write, "textures": [image
files the mesh file names]}``; each reply one JSON
line: whether triangles were read, what Open3D said, which of the image
files named by the request's ``textures`` Open3D cannot read, and whether
this process stays healthy. The arrays go to ``out`` (``numpy.savez``, plain
arrays, read back without pickle): vertices (n, 3) float64, triangles
(m, 3) int64; material (m,) int64, each triangle's material among those its
parts use (in the file's order); per material base_color (k, 4), roughness
(k,) and metallic (k,) float64, and texture<j> (h, w, 3) uint8 for material j
when it has an albedo image; and, when some part has UVs, uv (3m, 2) float64
per corner with uv_given (m,) bool (False: that part had none; its UVs are 0).
"""

import sys

sys.path.pop(0)  # not this folder: only the standard library, numpy and Open3D are imported

import json  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402
import tempfile  # noqa: E402

import numpy as np  # noqa: E402


def _defer_open3d_ml() -> None:
    """Open3D-ML loaded on first use, as in every process of mine_o3d (this process never uses it)."""
    import importlib.util

    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "core", "open3d_ml.py")
    spec = importlib.util.spec_from_file_location("_mine_o3d_open3d_ml", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.defer_open3d_ml()


def _albedo(material):
    """The material's albedo image as (h, w, 3) uint8, or None."""
    img = material.albedo_img
    if img is None:
        return None
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] < 3 or a.size == 0:
        return None
    if a.dtype != np.uint8:
        a = np.clip(a.astype(np.float64) * (255.0 if a.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(a[:, :, :3])


def read(path: str):
    """Every mesh of the file merged, with its materials (Open3D's model reader: assimp, glTF materials), or
    None."""
    import open3d as o3d

    model = o3d.io.read_triangle_model(path, print_progress=False)
    parts = [m for m in model.meshes if len(m.mesh.triangles) > 0]
    if not parts:
        return None
    used = sorted({m.material_idx for m in parts if 0 <= m.material_idx < len(model.materials)})
    slot = {j: k for k, j in enumerate(used)}
    verts, tris, mats, uvs, given, off = [], [], [], [], [], 0
    for m in parts:
        n = len(m.mesh.triangles)
        verts.append(np.asarray(m.mesh.vertices, dtype=np.float64))
        tris.append(np.asarray(m.mesh.triangles, dtype=np.int64) + off)
        mats.append(np.full(n, slot.get(m.material_idx, -1), np.int64))
        has = m.mesh.has_triangle_uvs()
        uvs.append(np.asarray(m.mesh.triangle_uvs, dtype=np.float64) if has else np.zeros((3 * n, 2)))
        given.append(np.full(n, has))
        off += len(verts[-1])
    out = {"vertices": np.concatenate(verts), "triangles": np.concatenate(tris), "material": np.concatenate(mats)}
    if (out["material"] < 0).any():  # a part without a material of the file: Open3D's default one
        out["material"] = np.where(out["material"] < 0, len(used), out["material"])
        used.append(None)
    records = [model.materials[j] if j is not None else None for j in used]
    out["base_color"] = np.array([r.base_color if r is not None else (1.0, 1.0, 1.0, 1.0) for r in records],
                                 np.float64).reshape(-1, 4)
    out["roughness"] = np.array([r.base_roughness if r is not None else 1.0 for r in records], np.float64)
    out["metallic"] = np.array([r.base_metallic if r is not None else 0.0 for r in records], np.float64)
    for k, r in enumerate(records):
        texture = None if r is None else _albedo(r)
        if texture is not None:
            out[f"texture{k}"] = texture
    if any(g.any() for g in given):
        out["uv"], out["uv_given"] = np.concatenate(uvs), np.concatenate(given)
    return out


def unreadable(paths) -> list:
    """The image files among ``paths`` that Open3D's image reader (the one its model reader uses) cannot read."""
    import open3d as o3d

    return [p for p in paths if not os.path.isfile(p) or o3d.io.read_image(p).is_empty()]


def _said(text: str) -> str:
    """Open3D's last warning, without colour codes and the file name it repeats."""
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", s).strip() for s in text.splitlines()]
    lines = [s for s in lines if s]
    return lines[-1].split("ASSIMP: ", 1)[-1][:300].rstrip(".") if lines else ""


def main() -> None:
    _defer_open3d_ml()
    reply = os.fdopen(os.dup(1), "w", encoding="utf-8")
    quiet = os.open(os.devnull, os.O_WRONLY)
    for line in sys.stdin:
        req = json.loads(line)
        with tempfile.TemporaryFile("w+", encoding="utf-8", errors="replace") as chatter:
            os.dup2(chatter.fileno(), 1)  # Open3D and assimp write to the file descriptors
            os.dup2(chatter.fileno(), 2)
            try:
                arrays, error = read(req["path"]), ""
                missing = unreadable(req.get("textures", []))
            except Exception as err:  # noqa: BLE001 - reported to the parent, which names the file
                arrays, error, missing = None, f"{type(err).__name__}: {err}", []
            os.dup2(quiet, 1)
            os.dup2(quiet, 2)
            chatter.seek(0)
            said = error or _said(chatter.read())
        healthy = not error
        if arrays is not None:
            t = arrays["triangles"]
            healthy = healthy and bool(t.min() >= 0 and t.max() < len(arrays["vertices"]))
            np.savez(req["out"], **arrays)
        reply.write(json.dumps({"read": arrays is not None, "said": said, "healthy": healthy,
                                "unreadable": missing}) + "\n")
        reply.flush()
        if not healthy:  # a reader that went wrong may have damaged its memory: a fresh process reads the next file
            return


if __name__ == "__main__":
    main()
