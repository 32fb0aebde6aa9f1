"""The asset reader process (started by mine_o3d.library.reader, run as a
script: it imports nothing of mine_o3d).

Open3D's C++ readers can crash on a malformed file (a PLY face naming a
vertex that does not exist is a segmentation fault), so asset files are read
here and never in a process that holds a run. Each request is one JSON line
on stdin, ``{"path": mesh file, "out": .npz to write}``; each reply one JSON
line: whether triangles were read, what Open3D said, and whether this
process stays healthy. The arrays go to ``out`` (``numpy.savez``, plain
arrays, read back without pickle): vertices (n, 3) float64, triangles
(m, 3) int64, and, when every part shares one textured material, uv
(3m, 2) float64 per corner and texture (h, w, 3) uint8.
"""

import sys

sys.path.pop(0)  # not this folder: only the standard library, numpy and Open3D are imported

import json  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402
import tempfile  # noqa: E402

import numpy as np  # noqa: E402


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
    """Every mesh of the file merged (Open3D's model reader: assimp, glTF materials), or None."""
    import open3d as o3d

    model = o3d.io.read_triangle_model(path, print_progress=False)
    parts = [m for m in model.meshes if len(m.mesh.triangles) > 0]
    if not parts:
        return None
    verts, tris, off = [], [], 0
    for m in parts:
        verts.append(np.asarray(m.mesh.vertices, dtype=np.float64))
        tris.append(np.asarray(m.mesh.triangles, dtype=np.int64) + off)
        off += len(verts[-1])
    out = {"vertices": np.concatenate(verts), "triangles": np.concatenate(tris)}
    mats = {m.material_idx for m in parts}
    if len(mats) == 1 and all(m.mesh.has_triangle_uvs() for m in parts) and model.materials:
        texture = _albedo(model.materials[mats.pop()])
        if texture is not None:
            out["texture"] = texture
            out["uv"] = np.concatenate([np.asarray(m.mesh.triangle_uvs, dtype=np.float64) for m in parts])
    return out


def _said(text: str) -> str:
    """Open3D's last warning, without colour codes and the file name it repeats."""
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", s).strip() for s in text.splitlines()]
    lines = [s for s in lines if s]
    return lines[-1].split("ASSIMP: ", 1)[-1][:300].rstrip(".") if lines else ""


def main() -> None:
    reply = os.fdopen(os.dup(1), "w", encoding="utf-8")
    quiet = os.open(os.devnull, os.O_WRONLY)
    for line in sys.stdin:
        req = json.loads(line)
        with tempfile.TemporaryFile("w+", encoding="utf-8", errors="replace") as chatter:
            os.dup2(chatter.fileno(), 1)  # Open3D and assimp write to the file descriptors
            os.dup2(chatter.fileno(), 2)
            try:
                arrays, error = read(req["path"]), ""
            except Exception as err:  # noqa: BLE001 - reported to the parent, which names the file
                arrays, error = None, f"{type(err).__name__}: {err}"
            os.dup2(quiet, 1)
            os.dup2(quiet, 2)
            chatter.seek(0)
            said = error or _said(chatter.read())
        healthy = not error
        if arrays is not None:
            t = arrays["triangles"]
            healthy = healthy and bool(t.min() >= 0 and t.max() < len(arrays["vertices"]))
            np.savez(req["out"], **arrays)
        reply.write(json.dumps({"read": arrays is not None, "said": said, "healthy": healthy}) + "\n")
        reply.flush()
        if not healthy:  # a reader that went wrong may have damaged its memory: a fresh process reads the next file
            return


if __name__ == "__main__":
    main()
