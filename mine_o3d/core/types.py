"""Frozen value types passed between the stages.

Conventions, written once (docs/conventions.md has the long form):

* metres; world frame right-handed with +z up; float64 everywhere on our side;
* camera frame is OpenCV's optical frame: x right, y down, z forward;
* poses are ``world_from_camera`` (camera-to-world) 4×4 matrices;
* intrinsics put pixel centres at ``(u + 0.5, v + 0.5)``, as Open3D's
  raycaster and renderer do; ``Intrinsics.opencv_matrix`` is the same camera in
  the integer-centre convention of OpenCV (cx − 0.5, cy − 0.5);
* images are indexed ``[row, col]``; polygons and boxes are ``(x, y)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .classes import BUILTIN, ClassTable


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float  # pixel-centre-at-+0.5 convention: the image centre is width / 2
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> "Intrinsics":
        f = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
        return cls(width, height, float(f), float(f), width / 2.0, height / 2.0)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def opencv_matrix(self) -> np.ndarray:
        k = self.matrix
        k[0, 2] -= 0.5
        k[1, 2] -= 0.5
        return k

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same field of view sampled by a ``width × height`` grid.

        Continuous image coordinates scale linearly, so with the +0.5 centre
        convention fx, cx scale by width / self.width exactly.
        """
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)


@dataclass(frozen=True)
class Mesh:
    """Triangle mesh. vertices (n, 3) float64; triangles (m, 3) int64; uvs (n, 2) or None."""

    vertices: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray | None = None

    @staticmethod
    def merge(parts: list["Mesh"]) -> "Mesh":
        verts, tris, uvs, off = [], [], [], 0
        with_uv = all(p.uvs is not None for p in parts)
        for p in parts:
            verts.append(p.vertices)
            tris.append(p.triangles + off)
            if with_uv:
                uvs.append(p.uvs)
            off += len(p.vertices)
        return Mesh(
            np.concatenate(verts).astype(np.float64),
            np.concatenate(tris).astype(np.int64),
            np.concatenate(uvs) if with_uv else None,
        )

    def transformed(self, m: np.ndarray) -> "Mesh":
        return Mesh(self.vertices @ m[:3, :3].T + m[:3, 3], self.triangles, self.uvs)


@dataclass(frozen=True)
class OBB:
    """Oriented box collider. center (3,), axes (3, 3) with unit columns, half (3,)."""

    center: np.ndarray
    axes: np.ndarray
    half: np.ndarray
    pass_through: bool = False  # may leave the tunnel (a pipe into the rock)

    def transformed(self, m: np.ndarray) -> "OBB":
        return OBB(m[:3, :3] @ self.center + m[:3, 3], m[:3, :3] @ self.axes, self.half, self.pass_through)

    def corners(self) -> np.ndarray:
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=np.float64)
        return self.center + (signs * self.half) @ self.axes.T


@dataclass(frozen=True)
class SceneObject:
    """One labelled solid: a thing (equipment) or a stuff surface (floor, wall, roof).

    id : stable instance id within the scene (>= 1, 0 means "no hit").
    """

    id: int
    class_name: str
    name: str
    mesh: Mesh
    colliders: tuple[OBB, ...] = ()
    attributes: dict = field(default_factory=dict)
    texture: object = field(default=None, compare=False, repr=False)  # an asset file's materials (library.surface)


@dataclass(frozen=True)
class Scene:
    """A built scene variation. Geometry is in world coordinates (float64);
    ``local_origin`` is subtracted before anything goes to Open3D (float32)."""

    name: str
    objects: tuple[SceneObject, ...]
    local_origin: np.ndarray
    samples: object  # geometry.FrameSamples of the centreline
    profile: object  # scene.tunnel.Profile
    seed_entropy: int
    variation: int
    classes: ClassTable = BUILTIN  # the class registry of the config that built it


@dataclass(frozen=True)
class Labels:
    """Raycast result for one pose at grid resolution (rows, cols).

    instance : (rows, cols) uint16 instance ids, 0 = miss
    class_id : (rows, cols) uint8 class ids, 0 = miss
    depth : (rows, cols) float32 z-depth in metres along the optical axis, inf = miss
    normals : (rows, cols, 3) float32 world-frame unit face normals, or None
    coverage : (rows, cols) float32 share of the supersamples that hit ``instance``, or None
    """

    instance: np.ndarray
    class_id: np.ndarray
    depth: np.ndarray
    normals: np.ndarray | None = None
    coverage: np.ndarray | None = None
