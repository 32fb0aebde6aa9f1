"""Pure-numpy geometry: centreline splines by arc length, rotation-minimising
frames, rotations, quaternions and SE(3) helpers.

Conventions (see docs/conventions.md): metres, float64, right-handed world
with +z up. A centreline frame at station ``s`` is ``(T, N, B)``: unit tangent
``T`` (walking direction), ``N`` to the walker's left and ``B = T x N`` up-ish.
Quaternions are ``(x, y, z, w)`` with ``w >= 0``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .errors import GeometryError

WORLD_UP = np.array([0.0, 0.0, 1.0])
WORLD_UP.setflags(write=False)  # a constant: shared by every caller

# Control points closer than this to their predecessor are dropped as duplicates.
MIN_CONTROL_SPACING_M = 1e-3
_TABLE_PER_SEGMENT = 512


def readonly(a) -> np.ndarray:
    """``a`` as an array that cannot be written to: a module-level constant no caller can change."""
    a = np.asarray(a)
    a.flags.writeable = False
    return a


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 1-D 3-vectors: np.cross's value (its very products and differences), without its cost for
    one pair (a placement makes thousands)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray, axis: int = -1) -> np.ndarray:
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


@dataclass(frozen=True)
class FrameSamples:
    """Centreline samples at equal arc-length spacing.

    s : (n,) float    station (arc length from the first control point), metres
    position : (n, 3) float   world position
    tangent, normal, binormal : (n, 3) float   orthonormal frame (T, N-left, B-up)
    curvature : (n, 3) float  dT/ds, 1/metres
    """

    s: np.ndarray
    position: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    binormal: np.ndarray
    curvature: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def frame_at(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """Linearly interpolated, re-orthonormalised frame at stations ``s`` (m,).

        Returns position, T, N, B, each (m, 3).
        """
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=np.float64)), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        w = ((s - self.s[i]) / (self.s[i + 1] - self.s[i]))[:, None]
        pos = (1 - w) * self.position[i] + w * self.position[i + 1]
        t = _unit((1 - w) * self.tangent[i] + w * self.tangent[i + 1])
        n = (1 - w) * self.normal[i] + w * self.normal[i + 1]
        n = _unit(n - np.sum(n * t, axis=1, keepdims=True) * t)
        b = np.cross(t, n)
        return pos, t, n, b

    @functools.cached_property
    def _tree(self):
        from scipy.spatial import cKDTree  # scipy comes with scikit-image

        return cKDTree(self.position)

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """World points (m, 3) → tunnel coordinates (m, 3): station, lateral (left +), up.

        Uses the nearest sample and the frame there; exact on straight runs and
        accurate to O(spacing² · curvature) in bends.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        _, i = self._tree.query(points)
        d = points - self.position[i]
        along = np.sum(d * self.tangent[i], axis=1)
        return np.stack(
            [
                self.s[i] + along,
                np.sum(d * self.normal[i], axis=1),
                np.sum(d * self.binormal[i], axis=1),
            ],
            axis=1,
        )


class Centreline:
    """Centripetal Catmull-Rom spline through control points (no cusps, no
    self-intersections within a segment), reparametrised by arc length.

    points : (n, 3) float, n >= 2 after dropping consecutive duplicates.
    """

    def __init__(self, points: np.ndarray, *, name: str = "tunnel.centreline"):
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise GeometryError(f"{name}: expected a list of [x, y, z] points, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise GeometryError(f"{name}: control points must be finite numbers")
        # Work relative to the first point so that survey-grid coordinates
        # (1e5-1e7 m) keep full float64 precision in the polynomial algebra.
        self.origin = pts[0].copy()
        rel = pts - self.origin
        keep = [0]
        for k in range(1, len(rel)):
            if np.linalg.norm(rel[k] - rel[keep[-1]]) > MIN_CONTROL_SPACING_M:
                keep.append(k)
        self.kept_indices = np.array(keep)
        rel = rel[keep]
        if len(rel) < 2:
            raise GeometryError(
                f"{name}: needs at least 2 distinct control points "
                f"(points closer than {MIN_CONTROL_SPACING_M} m are merged)"
            )
        # Phantom end points by reflection keep the end segments natural.
        ext = np.vstack([2 * rel[0] - rel[1], rel, 2 * rel[-1] - rel[-2]])
        self._ctrl = ext
        d = np.linalg.norm(np.diff(ext, axis=0), axis=1)
        self._knots = np.concatenate([[0.0], np.cumsum(np.sqrt(d))])  # centripetal
        self._build_hermite()
        self._build_length_table()

    # --- polynomial form -------------------------------------------------
    def _build_hermite(self) -> None:
        p, t = self._ctrl, self._knots
        nseg = len(p) - 3
        p0, p1, p2, p3 = p[:-3], p[1:-2], p[2:-1], p[3:]
        t0, t1, t2, t3 = (t[k : k + nseg][:, None] for k in range(4))
        dt = t2 - t1
        # Tangents of the centripetal Catmull-Rom segment in Hermite form.
        m1 = ((p1 - p0) / (t1 - t0) - (p2 - p0) / (t2 - t0) + (p2 - p1) / dt) * dt
        m2 = ((p2 - p1) / dt - (p3 - p1) / (t3 - t1) + (p3 - p2) / (t3 - t2)) * dt
        # p(u) = a u^3 + b u^2 + c u + d
        self._a = 2 * p1 - 2 * p2 + m1 + m2
        self._b = -3 * p1 + 3 * p2 - 2 * m1 - m2
        self._c = m1
        self._d = p1
        self.n_segments = nseg

    def _eval(self, seg: np.ndarray, u: np.ndarray, order: int) -> np.ndarray:
        a, b, c, d = self._a[seg], self._b[seg], self._c[seg], self._d[seg]
        u = u[:, None]
        if order == 0:
            return ((a * u + b) * u + c) * u + d
        if order == 1:
            return (3 * a * u + 2 * b) * u + c
        return 6 * a * u + 2 * b

    def _build_length_table(self) -> None:
        m = _TABLE_PER_SEGMENT
        u = np.linspace(0.0, 1.0, 2 * m + 1)
        seg = np.repeat(np.arange(self.n_segments), len(u))
        uu = np.tile(u, self.n_segments)
        speed = np.linalg.norm(self._eval(seg, uu, 1), axis=1).reshape(self.n_segments, -1)
        # Composite Simpson on each pair of sub-intervals.
        h = 1.0 / (2 * m)
        pair = (speed[:, 0:-1:2] + 4 * speed[:, 1::2] + speed[:, 2::2]) * h / 3.0
        cum = np.concatenate([np.zeros((self.n_segments, 1)), np.cumsum(pair, axis=1)], axis=1)
        seg_len = cum[:, -1]
        offsets = np.concatenate([[0.0], np.cumsum(seg_len)])
        self._table_s = (cum + offsets[:-1, None]).ravel()
        self._table_seg = np.repeat(np.arange(self.n_segments), m + 1)
        self._table_u = np.tile(u[::2], self.n_segments)
        self.length = float(offsets[-1])
        self.segment_start_s = offsets[:-1]

    def param_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        j = np.clip(np.searchsorted(self._table_s, s, side="right") - 1, 0, len(self._table_s) - 2)
        seg = self._table_seg[j]
        nxt_same = self._table_seg[j + 1] == seg
        s0, s1 = self._table_s[j], self._table_s[j + 1]
        u0 = self._table_u[j]
        u1 = np.where(nxt_same, self._table_u[j + 1], 1.0)
        s1 = np.where(nxt_same, s1, s0)
        w = np.where(s1 > s0, (s - s0) / np.where(s1 > s0, s1 - s0, 1.0), 0.0)
        return seg, u0 + w * (u1 - u0)

    def control_point_near(self, s: float) -> int:
        """Index (in the user's list) of the control point nearest to station ``s``."""
        starts = np.concatenate([self.segment_start_s, [self.length]])
        k = int(np.argmin(np.abs(starts - s)))
        return int(self.kept_indices[min(k, len(self.kept_indices) - 1)])

    # --- sampling --------------------------------------------------------
    def sample(self, spacing: float) -> FrameSamples:
        """Samples every ``spacing`` metres (the last one exactly at the end),
        with rotation-minimising frames by the double-reflection method
        (Wang, Jüttler, Zheng & Liu 2008)."""
        if not spacing > 0:
            raise GeometryError(f"sample spacing must be > 0 m, got {spacing}")
        n = max(2, int(np.ceil(self.length / spacing)) + 1)
        s = np.linspace(0.0, self.length, n)
        seg, u = self.param_at(s)
        pos = self._eval(seg, u, 0) + self.origin
        d1 = self._eval(seg, u, 1)
        d2 = self._eval(seg, u, 2)
        speed = np.linalg.norm(d1, axis=1)
        bad = np.flatnonzero(speed <= 1e-9 * max(self.length, 1.0))
        if len(bad):
            k = self.control_point_near(float(s[bad[0]]))
            raise GeometryError(
                f"tunnel.centreline[{k}]: the centreline turns back on itself here (a 180° reversal); "
                "a tunnel cannot do that: add a control point to the side to make a bend"
            )
        t = d1 / speed[:, None]
        curv = (d2 - np.sum(d2 * t, axis=1, keepdims=True) * t) / (speed**2)[:, None]
        normal = rotation_minimising_normals(pos - self.origin, t)
        binormal = np.cross(t, normal)
        return FrameSamples(s=s, position=pos, tangent=t, normal=normal, binormal=binormal, curvature=curv)


def initial_normal(t0: np.ndarray) -> np.ndarray:
    """A left-pointing unit normal for tangent ``t0``: horizontal when the
    tangent is not vertical, else world +y (a shaft start)."""
    n = np.cross(WORLD_UP, t0)
    if np.linalg.norm(n) < 1e-6:
        n = np.array([0.0, 1.0, 0.0]) - t0 * t0[1]
    return _unit(n)


def rotation_minimising_normals(pos: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Double-reflection rotation-minimising normals.

    pos, tangent : (n, 3) float.  Returns (n, 3) unit normals orthogonal to the tangents.
    """
    n = len(pos)
    out = np.empty_like(tangent)
    r = initial_normal(tangent[0])
    out[0] = r
    for i in range(n - 1):
        v1 = pos[i + 1] - pos[i]
        c1 = v1 @ v1
        if c1 > 1e-24:
            r_l = r - (2.0 / c1) * (v1 @ r) * v1
            t_l = tangent[i] - (2.0 / c1) * (v1 @ tangent[i]) * v1
        else:
            r_l, t_l = r, tangent[i]
        v2 = tangent[i + 1] - t_l
        c2 = v2 @ v2
        if c2 > 1e-24:
            r_l = r_l - (2.0 / c2) * (v2 @ r_l) * v2
        t1 = tangent[i + 1]
        r_l = r_l - (r_l @ t1) * t1  # Gram-Schmidt keeps the error near 1e-16
        r = r_l / np.linalg.norm(r_l)
        out[i + 1] = r
    return out


# --- rotations ----------------------------------------------------------
def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def frame_matrix(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Rotation whose columns are the given (already orthonormal) axes."""
    return np.stack([x, y, z], axis=-1)


def camera_rotation(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """world_from_camera rotation for the OpenCV optical frame (x right, y down,
    z forward) looking along ``forward`` with ``up`` as the image's up."""
    z = _unit(np.asarray(forward, dtype=np.float64))
    y = -np.asarray(up, dtype=np.float64)
    y = _unit(y - (y @ z) * z)
    x = np.cross(y, z)
    return frame_matrix(x, y, z)


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """(3, 3) rotation → quaternion (x, y, z, w), w >= 0 (Shepperd's method)."""
    m = np.asarray(r, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def se3_inverse_batch(m: np.ndarray) -> np.ndarray:
    """(n, 4, 4) rigid transforms → their inverses (Rᵀ, −Rᵀt), exactly orthogonal."""
    out = np.tile(np.eye(4), (len(m), 1, 1))
    rt = np.transpose(m[:, :3, :3], (0, 2, 1))
    out[:, :3, :3] = rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", rt, m[:, :3, 3])
    return out


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(n, 3) float32 unit vertex normals: the area-weighted sum of the faces around each vertex, as
    Open3D's compute_vertex_normals makes them (zero for a vertex of no face)."""
    p = vertices[triangles]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    out = np.zeros((len(vertices), 3))
    for c in range(3):
        out[:, c] = sum(np.bincount(triangles[:, k], fn[:, c], len(vertices)) for k in range(3))
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return (out / np.where(norm > 0, norm, 1.0)).astype(np.float32)
