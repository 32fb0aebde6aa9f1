"""Rock with shape: the tunnel's walls, roof and floor displaced along the
profile's outward normals by seeded fractal noise (``tunnel.rock``).

The surface is one closed ring of profile points (floor, right wall, roof,
left wall, clockwise as in :meth:`Profile.pieces`), finer than the profile
(``spacing_m``), swept at rings between (and on) the centreline samples. The
displacement of a ring point is a function of its design coordinates
``(station, y, z)`` only: the same point gets the same displacement whatever
is evaluated with it, and the vertices two surfaces share (floor and wall,
wall and roof) are one vertex of the ring, so the surfaces meet without a
crack.

Bounds (outward = away from the opening):

* walls and roof move outward only, by 0 … ``overbreak_m + amplitude_m``: the
  design opening (which placement tests against) stays clear;
* the floor moves by at most ``amplitude_m + rut_depth_m`` down and
  ``amplitude_m + loose_rock_m`` up;
* within ``CONTACT_M`` (floor) or ``WALL_CONTACT_M`` (walls, roof) of any
  placed object's collider the displacement is 0 (floor equipment stands on
  the design floor, brackets and bolts meet the design wall), blending to the
  full value over ``BLEND_M``; walls move outward only, so nothing else can
  meet them;
* the displacement tapers to 0 over ``CORNER_M`` on both sides of the two
  floor corners, where the floor's shape and the walls' overbreak meet.
"""

from __future__ import annotations

import numpy as np

from ..core.types import Mesh
from .noise import fbm
from .tunnel import Profile

CONTACT_M = 0.1  # no floor displacement this close to a placed object's collider, metres
WALL_CONTACT_M = 0.03  # … nor wall or roof displacement this close, metres
BLEND_M = 0.3  # … blending to the full displacement over this distance, metres
CORNER_M = 0.3  # the displacement tapers to 0 over this distance from a floor corner, metres
SECTION_BLEND_M = 0.5  # shotcrete's smoothing ramps in over ± this at a section's ends, metres
RUT_WANDER_M = 0.15  # the ruts wander sideways by up to this, metres
PIECES = ("floor", "right", "roof", "left")


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def profile_ring(profile: Profile, spacing: float):
    """The closed ring of profile points, no point repeated.

    Returns yz (k, 2) float, outward (k, 2) unit normals (the mean of the two
    sides' at a corner), arc (k,) metres along the ring from the left floor
    corner, and {piece: (kp,) indices into the ring, in sweep order}.
    """
    p = profile.pieces()
    polys = [p["floor"], p["wall"][0], p["roof"], p["wall"][1]]
    pts, starts = [], []
    for poly in polys:
        starts.append(sum(len(q) for q in pts))
        for a, b in zip(poly[:-1], poly[1:]):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing - 1e-9)))
            t = np.arange(n)[:, None] / n
            pts.append(a + t * (b - a))
    yz = np.concatenate(pts)
    k = len(yz)
    ends = starts[1:] + [k]
    pieces = {name: np.arange(s, e + 1) % k for name, s, e in zip(PIECES, starts, ends)}
    seg = np.roll(yz, -1, axis=0) - yz  # segment j runs from point j to j + 1
    seg_n = np.stack([-seg[:, 1], seg[:, 0]], -1) / np.linalg.norm(seg, axis=1, keepdims=True)
    outward = seg_n + np.roll(seg_n, 1, axis=0)
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))[:-1]])
    return yz, outward, arc, pieces


def ring_stations(samples, spacing: float) -> np.ndarray:
    """Stations of the rings: every centreline sample, and between two samples as many more as bring the ring
    spacing to at most ``spacing``. (r,) float."""
    s = samples.s
    per = max(1, int(np.ceil((s[1] - s[0]) / spacing - 1e-9))) if len(s) > 1 else 1
    inner = s[:-1, None] + (s[1:] - s[:-1])[:, None] * (np.arange(per)[None, :] / per)
    return np.concatenate([inner.reshape(-1), s[-1:]])


def shotcrete_sections(rock, length: float, rng: np.random.Generator) -> np.ndarray:
    """(k, 2) station intervals [from, to) of shotcrete: sections of seeded lengths along the whole tunnel, each
    shotcreted with probability ``rock.shotcrete.share``."""
    sc = rock.shotcrete
    out, s = [], 0.0
    while s < length:
        n = float(rng.uniform(*sc.section_m))
        if rng.random() < sc.share:
            out.append((s, s + n))
        s += n
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def in_sections(s: np.ndarray, sections: np.ndarray) -> np.ndarray:
    """(n,) bool: stations ``s`` inside one of the intervals ``sections`` (k, 2)."""
    s = np.asarray(s, dtype=np.float64)
    return np.any((s[:, None] >= sections[None, :, 0]) & (s[:, None] < sections[None, :, 1]), axis=1)


def _shotcrete_ramp(s: np.ndarray, sections: np.ndarray) -> np.ndarray:
    """(n,) 0 … 1: how much shotcrete covers station s (ramping over ± SECTION_BLEND_M at a section's ends)."""
    if len(sections) == 0:
        return np.zeros(len(s))
    d = np.minimum(s[:, None] - sections[None, :, 0], sections[None, :, 1] - s[:, None])
    return np.clip(d / (2 * SECTION_BLEND_M) + 0.5, 0.0, 1.0).max(axis=1)


def contact_mask(stations: np.ndarray, yz: np.ndarray, contact: np.ndarray, colliders, samples) -> np.ndarray:
    """(r, k) 0 … 1: how much of the displacement each ring point keeps near the placed objects' colliders
    (OBBs): 0 within contact (k,) metres of a box (in station and in the profile plane), 1 beyond contact +
    BLEND_M."""
    mask = np.ones((len(stations), len(yz)))
    boxes = list(colliders)
    if not boxes:
        return mask
    local = samples.to_local(np.vstack([o.corners() for o in boxes])).reshape(len(boxes), 8, 3)
    lo, hi = local.min(axis=1), local.max(axis=1)
    reach = float(contact.max()) + BLEND_M
    for b in range(len(boxes)):
        dy = np.maximum(np.maximum(lo[b, 1] - yz[:, 0], yz[:, 0] - hi[b, 1]), 0.0)
        dz = np.maximum(np.maximum(lo[b, 2] - yz[:, 1], yz[:, 1] - hi[b, 2]), 0.0)
        dp = np.hypot(dy, dz)
        near = np.flatnonzero(dp < reach)
        if len(near) == 0:
            continue
        r0 = int(np.searchsorted(stations, lo[b, 0] - reach))
        r1 = int(np.searchsorted(stations, hi[b, 0] + reach, side="right"))
        if r1 <= r0:
            continue
        st = stations[r0:r1]
        ds = np.maximum(np.maximum(lo[b, 0] - st, st - hi[b, 0]), 0.0)
        w = _smoothstep((np.maximum(ds[:, None], dp[None, near]) - contact[None, near]) / BLEND_M)
        block = mask[r0:r1]
        block[:, near] = np.minimum(block[:, near], w)
    return mask


def _corner_taper(yz: np.ndarray, arc: np.ndarray, pieces: dict) -> np.ndarray:
    """(k,) 0 at the two floor corners, 1 from CORNER_M along the ring away from them."""
    total = arc[-1] + np.linalg.norm(yz[0] - yz[-1])
    corners = arc[[pieces["floor"][0], pieces["floor"][-1]]]
    d = np.abs(arc[:, None] - corners[None, :])
    d = np.minimum(d, total - d).min(axis=1)
    return _smoothstep(d / CORNER_M)


def displacement(rock, stations: np.ndarray, yz: np.ndarray, arc: np.ndarray, pieces: dict, key: int,
                 sections: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(r, k) outward displacement, metres, of every ring point (bounds in the module docstring)."""
    r, k = len(stations), len(yz)
    pts = np.empty((r, k, 3))
    pts[..., 0] = stations[:, None]
    pts[..., 1:] = yz[None, :, :]
    on_floor = np.zeros(k, bool)
    on_floor[pieces["floor"]] = True
    out = np.zeros((r, k))
    walls = ~on_floor
    if rock.amplitude_m or rock.overbreak_m:
        amp = rock.amplitude_m * (1.0 - (1.0 - rock.shotcrete.smoothing) * _shotcrete_ramp(stations, sections))
        noise = fbm(pts[:, walls].reshape(-1, 3), rock.scale_m, rock.octaves, key).reshape(r, -1)
        out[:, walls] = np.maximum(rock.overbreak_m + amp[:, None] * noise, 0.0)
    fl = rock.floor
    if fl.amplitude_m or fl.rut_depth_m or fl.loose_rock_m:
        out[:, on_floor] = _floor(fl, rock, pts[:, on_floor], key, max(rock.spacing_m, 0.15))
    return out * mask * _corner_taper(yz, arc, pieces)[None, :]


def _floor(fl, rock, pts: np.ndarray, key: int, stone_m: float) -> np.ndarray:
    """(r, kf) outward (down +) displacement of the floor points pts (r, kf, 3) = (station, y, z)."""
    r, kf = pts.shape[:2]
    flat = pts.reshape(-1, 3)
    d = np.zeros(len(flat))
    if fl.amplitude_m:
        d -= fl.amplitude_m * fbm(flat, rock.scale_m, rock.octaves, key ^ 0x5EED0001)
    if fl.rut_depth_m:
        along = np.zeros((r, 3))
        along[:, 0] = pts[:, 0, 0]
        wander = RUT_WANDER_M * fbm(along, 8.0, 2, key ^ 0x5EED0002)
        y = pts[..., 1] - wander[:, None]
        for centre in (-fl.rut_gauge_m / 2, fl.rut_gauge_m / 2):
            x = np.clip(np.abs(y - centre) / (fl.rut_width_m / 2), 0.0, 1.0)
            d += (fl.rut_depth_m * np.cos(0.5 * np.pi * x) ** 2).reshape(-1)
    if fl.loose_rock_m:
        n = fbm(flat, 2.0 * stone_m, 2, key ^ 0x5EED0003)
        threshold = 0.6 * (1.0 - 2.0 * fl.loose_rock_density)
        d -= fl.loose_rock_m * _smoothstep((n - threshold) / 0.25)
    return d.reshape(r, kf)


def rock_meshes(rock, samples, profile: Profile, texture_scale_m: float, key: int, sections: np.ndarray,
                colliders) -> dict[str, tuple[Mesh, np.ndarray]]:
    """Displaced floor, wall and roof meshes in world coordinates, each with its triangles' shotcrete flags
    (m,) bool. colliders: the placed objects' OBBs (the surface keeps still where they touch it)."""
    yz, outward, arc, pieces = profile_ring(profile, rock.spacing_m)
    st = ring_stations(samples, rock.spacing_m)
    contact = np.full(len(yz), WALL_CONTACT_M)
    contact[pieces["floor"]] = CONTACT_M
    d = displacement(rock, st, yz, arc, pieces, key, sections, contact_mask(st, yz, contact, colliders, samples))
    pos, _, n, b = samples.frame_at(st)
    y = yz[None, :, 0] + d * outward[None, :, 0]
    z = yz[None, :, 1] + d * outward[None, :, 1]
    ring = pos[:, None, :] + y[..., None] * n[:, None, :] + z[..., None] * b[:, None, :]
    mid = in_sections((st[:-1] + st[1:]) / 2, sections)
    parts = {name: _grid(ring, yz, idx, st, texture_scale_m, mid) for name, idx in pieces.items()}
    out = {"floor": parts["floor"], "roof": parts["roof"]}
    wall = [parts["right"], parts["left"]]
    out["wall"] = (Mesh.merge([w[0] for w in wall]), np.concatenate([w[1] for w in wall]))
    out["floor"] = (out["floor"][0], np.zeros(len(out["floor"][1]), bool))  # the floor is never shotcreted
    return {name: out[name] for name in ("floor", "wall", "roof")}


def _grid(ring: np.ndarray, yz: np.ndarray, idx: np.ndarray, st: np.ndarray, u_scale: float,
          ring_flag: np.ndarray) -> tuple[Mesh, np.ndarray]:
    """One surface: ring points idx of every ring, triangulated as primitives.sweep does (open profile), with
    UVs (design arc length, station) / u_scale and each triangle's flag (from its ring interval's)."""
    r, kp = len(st), len(idx)
    verts = ring[:, idx].reshape(-1, 3)
    i = np.arange(r - 1)[:, None]
    j = np.arange(kp - 1)[None, :]
    a, bb, c, dd = i * kp + j, i * kp + j + 1, (i + 1) * kp + j + 1, (i + 1) * kp + j
    tris = np.concatenate([np.stack([a, bb, c], -1).reshape(-1, 3), np.stack([a, c, dd], -1).reshape(-1, 3)])
    flags = np.tile(np.repeat(ring_flag, kp - 1), 2)
    prof = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(yz[idx], axis=0), axis=1))])
    uvs = np.stack(np.broadcast_arrays(prof[None, :] / u_scale, st[:, None] / u_scale), -1).reshape(-1, 2)
    return Mesh(verts, tris.astype(np.int64), uvs), flags
