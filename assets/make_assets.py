"""Make the bundled asset files of assets/ (run from the repository root:
``.venv/bin/python assets/make_assets.py``). Every mesh and texture here is
made by this script from mine_o3d's own primitives, seeded, so the files are
the same bytes on every run; catalogue.yaml describes them.

* centrifugal_pump_mm.obj — the parametric pump, exported in millimetres, Z up;
* split_case_pump.obj — a horizontally split-case pump, in millimetres, Y up;
* butterfly_valve.ply — a wafer butterfly valve with a lever, sits on a pipe;
* axial_fan.stl — a ventilation fan in an open duct ring (not watertight), in inches, hung from the roof;
* junction_box.off — a wall-mounted electrical junction box with a conduit;
* transformer.gltf (+ .bin, + transformer_albedo.png) — a finned substation transformer, textured.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mine_o3d.core.types import Mesh  # noqa: E402
from mine_o3d.scene import assets as builders  # noqa: E402
from mine_o3d.scene.materials import fractal_noise  # noqa: E402
from mine_o3d.scene.primitives import box, cylinder, place, torus  # noqa: E402

HERE = Path(__file__).resolve().parent
X, Y, Z = np.eye(3)


def _cyl(r, length, axis, center, seg=24) -> Mesh:
    return cylinder(r, length, seg).transformed(place(np.asarray(axis, float), np.asarray(center, float)))


def _tube(r_out, r_in, length, seg=32) -> Mesh:
    """An open ring along +z (no caps: a mesh that is not watertight on purpose)."""
    a = np.linspace(0, 2 * np.pi, seg, endpoint=False)
    rings = [np.stack([r * np.cos(a), r * np.sin(a), np.full(seg, z)], -1)
             for r, z in ((r_out, -length / 2), (r_out, length / 2), (r_in, length / 2), (r_in, -length / 2))]
    v = np.concatenate(rings)
    tris = []
    for k in range(4):
        for i in range(seg):
            j = (i + 1) % seg
            a0, a1, b0, b1 = k * seg + i, k * seg + j, ((k + 1) % 4) * seg + i, ((k + 1) % 4) * seg + j
            tris += [[a0, a1, b1], [a0, b1, b0]]
    return Mesh(v, np.array(tris, np.int64))


def split_case_pump() -> Mesh:
    """Casing split along the shaft: a barrel with a top half flange line, side suction and discharge
    nozzles, bearing housings at both ends, a base frame."""
    parts = [_cyl(0.32, 0.9, X, (0, 0, 0.55), 40), box((0.47, 0.36, 0.025), (0, 0, 0.55))]
    for sgn in (-1, 1):
        parts.append(_cyl(0.16, 0.35, Y, (0, sgn * 0.42, 0.45), 28))
        parts.append(_cyl(0.24, 0.04, Y, (0, sgn * 0.6, 0.45), 28))
        parts.append(_cyl(0.11, 0.25, X, (sgn * 0.57, 0, 0.55), 24))
        parts.append(box((0.06, 0.14, 0.16), (sgn * 0.57, 0, 0.3)))
    parts.append(_cyl(0.04, 0.3, X, (0.8, 0, 0.55), 12))
    parts.append(box((0.95, 0.45, 0.06), (0.1, 0, 0.06)))
    parts.append(box((0.2, 0.25, 0.1), (0, 0, 0.2)))
    return Mesh.merge(parts)


def butterfly_valve() -> Mesh:
    """Wafer body ring around the pipe axis (x), a neck, a gearbox-free lever on top."""
    parts = [torus(0.19, 0.05, 40, 12).transformed(place(X, np.zeros(3)))]
    for y in (-0.17, 0.17):  # lugs
        parts.append(box((0.03, 0.035, 0.035), (0, y, 0.17)))
    parts.append(_cyl(0.045, 0.2, Z, (0, 0, 0.32), 16))
    parts.append(box((0.05, 0.05, 0.02), (0, 0, 0.43)))
    parts.append(box((0.02, 0.22, 0.012), (0, 0.15, 0.46)))
    parts.append(_cyl(0.018, 0.08, Y, (0, 0.38, 0.46), 10))
    return Mesh.merge(parts)


def axial_fan() -> Mesh:
    """Open duct ring, a hub with a motor pod, six twisted blades, two hanger straps to the roof (+z)."""
    parts = [_tube(0.45, 0.42, 0.7, 48).transformed(place(X, np.zeros(3)))]
    parts.append(_cyl(0.12, 0.45, X, (0.05, 0, 0), 24))
    for k in range(6):
        a = 2 * np.pi * k / 6
        d = np.array([0.0, np.cos(a), np.sin(a)])
        m = np.eye(4)
        m[:3, :3] = np.stack([np.cross(d, X), d, X], -1) @ _rx(0.5)  # each blade pitched 0.5 rad
        m[:3, 3] = d * 0.27
        parts.append(box((0.07, 0.15, 0.008)).transformed(m))
    for x in (-0.25, 0.25):
        parts.append(box((0.02, 0.02, 0.12), (x, 0, 0.56)))
        parts.append(box((0.06, 0.06, 0.01), (x, 0, 0.69)))
    return Mesh.merge(parts)


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def junction_box() -> Mesh:
    """Enclosure with a door frame and hinges on its front (−y), a back plate on the wall (+y) and a conduit up."""
    parts = [box((0.3, 0.1, 0.4), (0, 0, 0)), box((0.34, 0.01, 0.44), (0, 0.105, 0))]
    parts.append(box((0.28, 0.012, 0.38), (0, -0.11, 0)))
    for z in (-0.25, 0.25):
        parts.append(_cyl(0.012, 0.06, Z, (-0.29, -0.11, z), 10))
    parts.append(box((0.015, 0.02, 0.05), (0.24, -0.13, 0)))
    parts.append(_cyl(0.025, 0.5, Z, (0.15, 0.04, 0.65), 14))
    return Mesh.merge(parts)


def transformer() -> Mesh:
    """Tank with radiator fins on both long sides, three bushings on the lid, a conservator drum."""
    parts = [box((0.6, 0.45, 0.55), (0, 0, 0.65)), box((0.65, 0.5, 0.05), (0, 0, 0.05))]
    for sgn in (-1, 1):
        for x in np.linspace(-0.45, 0.45, 7):
            parts.append(box((0.015, 0.12, 0.4), (x, sgn * 0.57, 0.62)))
    for x in (-0.3, 0.0, 0.3):
        parts.append(_cyl(0.05, 0.3, Z, (x, -0.15, 1.35), 16))
    parts.append(_cyl(0.15, 0.9, X, (0, 0.25, 1.4), 24))
    return Mesh.merge(parts)


def parametric_pump() -> Mesh:
    class Size:
        casing_diameter = (0.55, 0.55)

    return builders.centrifugal_pump(np.random.default_rng(0), Size).mesh


# ---------------------------------------------------------------- writers
def write_obj(path: Path, mesh: Mesh, scale: float, file_from_object: np.ndarray) -> None:
    v = (mesh.vertices @ file_from_object.T) * scale
    lines = [f"# {path.name}: made by assets/make_assets.py (mine_o3d)"]
    lines += [f"v {a:.4f} {b:.4f} {c:.4f}" for a, b, c in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def write_with_open3d(path: Path, mesh: Mesh, scale: float = 1.0) -> None:
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices * scale),
                                  o3d.utility.Vector3iVector(mesh.triangles.astype(np.int32)))
    if path.suffix == ".stl":
        m.compute_triangle_normals()
    o3d.io.write_triangle_mesh(str(path), m, write_ascii=path.suffix == ".off", write_vertex_normals=False,
                               write_vertex_colors=False, print_progress=False)


def box_uvs(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """One vertex per triangle corner with UVs projected along each triangle's dominant normal axis."""
    v = mesh.vertices[mesh.triangles]  # (m, 3, 3)
    n = np.abs(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))
    axis = np.argmax(n, axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # the two other axes
    uv = np.take_along_axis(v, keep[:, None, :].repeat(3, 1), axis=2) / 1.4 + 0.5
    return v.reshape(-1, 3), uv.reshape(-1, 2)


def transformer_texture(size: int = 256) -> np.ndarray:
    """Green-grey paint with grime, a yellow-and-black warning band and a white rating plate (RGB uint8)."""
    rng = np.random.default_rng(14)
    n = fractal_noise(rng, size)[..., None]
    rgb = np.array([0.30, 0.40, 0.32]) * (0.75 + 0.25 * n)
    yy, xx = np.mgrid[0:size, 0:size]
    band = (yy > 0.7 * size) & (yy < 0.8 * size)
    stripes = ((xx + yy) // 16) % 2 == 0
    rgb[band & stripes] = (0.85, 0.70, 0.05)
    rgb[band & ~stripes] = (0.05, 0.05, 0.05)
    rgb[int(0.3 * size):int(0.45 * size), int(0.4 * size):int(0.6 * size)] = (0.9, 0.9, 0.88)
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def write_gltf(path: Path, mesh: Mesh, texture_name: str) -> None:
    """A glTF 2.0 file: one mesh, UVs, and a material whose base colour is the PNG ``texture_name``."""
    pos, uv = box_uvs(mesh)
    pos, uv = pos.astype(np.float32), uv.astype(np.float32)
    idx = np.arange(len(pos), dtype=np.uint32)
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    bin_name = path.with_suffix(".bin").name
    (path.parent / bin_name).write_bytes(blob)
    views = [(0, pos.nbytes, 34962), (pos.nbytes, uv.nbytes, 34962), (pos.nbytes + uv.nbytes, idx.nbytes, 34963)]
    doc = {
        "asset": {"version": "2.0", "generator": "mine_o3d assets/make_assets.py"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.2,
                                                "roughnessFactor": 0.6}}],
        "textures": [{"source": 0, "sampler": 0}], "samplers": [{}], "images": [{"uri": texture_name}],
        "buffers": [{"uri": bin_name, "byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": o, "byteLength": n, "target": t} for o, n, t in views],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
             "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
            {"bufferView": 1, "componentType": 5126, "count": len(uv), "type": "VEC2"},
            {"bufferView": 2, "componentType": 5125, "count": len(idx), "type": "SCALAR"},
        ],
    }
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def main() -> None:
    zup = np.eye(3)
    yup = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])  # file = (x, z, −y): file +y is up, file +z the front
    write_obj(HERE / "centrifugal_pump_mm.obj", parametric_pump(), 1000.0, zup)
    write_obj(HERE / "split_case_pump.obj", split_case_pump(), 1000.0, yup)
    write_with_open3d(HERE / "butterfly_valve.ply", butterfly_valve())
    write_with_open3d(HERE / "axial_fan.stl", axial_fan(), 1 / 0.0254)
    write_with_open3d(HERE / "junction_box.off", junction_box())
    cv2.imwrite(str(HERE / "transformer_albedo.png"), cv2.cvtColor(transformer_texture(), cv2.COLOR_RGB2BGR))
    write_gltf(HERE / "transformer.gltf", transformer(), "transformer_albedo.png")


if __name__ == "__main__":
    main()
