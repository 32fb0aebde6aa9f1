"""Parametric equipment meshes, one function per class.

Every function takes a ``numpy.random.Generator`` and the class's size config
and returns an :class:`Asset` in the object's own frame:

* floor equipment (motor, pump, heat exchanger): x along the tunnel, +y toward
  the wall it stands beside, z up, origin on the floor under the footprint centre;
* ladder: same axes, the rails in the plane y = 0, origin on the floor;
* valve: x along the host pipe's axis, +z the bonnet direction, origin on the
  pipe axis.

Pipes follow the tunnel and are built in :mod:`mine_o3d.scene.placement`.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..core.geometry import readonly
from ..core.types import OBB, Mesh
from .primitives import box, box_obb, circle, cylinder, cylinder_obb, ellipsoid, place, sweep, torus

AXIS_X = readonly([1.0, 0.0, 0.0])
AXIS_Y = readonly([0.0, 1.0, 0.0])
AXIS_Z = readonly([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Asset:
    mesh: Mesh
    colliders: tuple[OBB, ...]
    half_footprint: tuple[float, float]  # half extents along x and y of the local frame
    params: dict


def _u(rng: np.random.Generator, r) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def _cyl(radius, length, axis, center, segments=24) -> Mesh:
    return cylinder(radius, length, segments).transformed(place(axis, center))


def _bounds_obb(mesh: Mesh) -> OBB:
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    return box_obb((hi - lo) / 2, (hi + lo) / 2)


def _finish(parts: list[Mesh], params: dict) -> Asset:
    mesh = Mesh.merge(parts)
    obb = _bounds_obb(mesh)
    return Asset(mesh, (obb,), (float(obb.half[0]), float(obb.half[1])), params)


def induction_motor(rng: np.random.Generator, size) -> Asset:
    """TEFC induction motor: finned cylindrical frame, end shields, fan cowl,
    terminal box on top, two feet and a shaft."""
    length, dia = _u(rng, size.length), _u(rng, size.diameter)
    r = dia / 2
    foot_h = 0.06 + 0.1 * r
    zc = foot_h + r
    parts = [_cyl(r, length, AXIS_X, (0, 0, zc), 32)]
    n_fins = int(rng.integers(14, 22))
    fin_h = 0.12 * r
    for k in range(n_fins):
        a = 2 * np.pi * (k + 0.5) / n_fins
        if abs(np.sin(a) + 1) < 0.35:  # no fins through the feet
            continue
        radial = np.array([0.0, np.cos(a), np.sin(a)])
        fin = box((0.45 * length, fin_h / 2, 0.008))
        m = np.eye(4)
        m[:3, :3] = np.stack([AXIS_X, radial, np.cross(AXIS_X, radial)], -1)
        m[:3, 3] = np.array([0, 0, zc]) + radial * (r + fin_h / 2 - 0.004)
        parts.append(fin.transformed(m))
    # end shields, fan cowl at the non-drive end (-x), shaft at the drive end (+x)
    parts.append(_cyl(0.92 * r, 0.08, AXIS_X, (length / 2 + 0.04, 0, zc), 32))
    parts.append(_cyl(0.95 * r, 0.22 * length, AXIS_X, (-length / 2 - 0.11 * length, 0, zc), 32))
    shaft_l = 0.12 + 0.1 * length
    parts.append(_cyl(0.12 * r, shaft_l, AXIS_X, (length / 2 + 0.08 + shaft_l / 2, 0, zc), 16))
    tb = (0.14 * length + 0.05, 0.35 * r, 0.25 * r)
    parts.append(box(tb, (0.1 * length, 0, zc + r + fin_h + tb[2] - 0.01)))
    for x in (-0.3 * length, 0.3 * length):
        parts.append(box((0.06 + 0.04 * length, 0.9 * r, foot_h / 2 + 0.1 * r), (x, 0, foot_h / 2 + 0.1 * r)))
    return _finish(parts, {"length": length, "diameter": dia})


def heat_exchanger(rng: np.random.Generator, size) -> Asset:
    """Shell-and-tube heat exchanger on two saddles: shell, channel flanges,
    elliptical heads, shell-side and tube-side nozzles."""
    length, dia = _u(rng, size.length), _u(rng, size.diameter)
    r = dia / 2
    saddle_h = 0.25 + 0.2 * r
    zc = saddle_h + r
    parts = [_cyl(r, length, AXIS_X, (0, 0, zc), 36)]
    for sgn in (-1, 1):
        parts.append(_cyl(1.12 * r, 0.07, AXIS_X, (sgn * (length / 2 - 0.05), 0, zc), 36))
        head = ellipsoid((0.45 * r, r, r), 24, 12)
        parts.append(head.transformed(place(AXIS_Z, (sgn * length / 2, 0, zc))))
        # saddle: a web under the shell and a base plate
        x = sgn * 0.32 * length
        parts.append(box((0.05, 0.85 * r, saddle_h / 2 + 0.3 * r), (x, 0, (saddle_h + 0.6 * r) / 2)))
        parts.append(box((0.12, 0.95 * r, 0.02), (x, 0, 0.02)))
    nr = 0.18 * r + 0.03
    nl = 0.25 * r + 0.12
    nozzles = ((-0.38 * length, AXIS_Z), (0.38 * length, AXIS_Z), (-0.45 * length, -AXIS_Y), (0.2 * length, -AXIS_Y))
    for x, axis in nozzles:
        c = np.array([x, 0.0, zc]) + axis * (r + nl / 2 - 0.05)
        parts.append(_cyl(nr, nl, axis, c, 20))
        parts.append(_cyl(1.6 * nr, 0.04, axis, np.array([x, 0.0, zc]) + axis * (r + nl - 0.05), 20))
    return _finish(parts, {"length": length, "diameter": dia})


def centrifugal_pump(rng: np.random.Generator, size) -> Asset:
    """End-suction centrifugal pump on a base plate: spiral volute casing,
    axial suction with flange, tangential discharge up, bearing frame, coupling
    guard and a small drive motor."""
    dc = _u(rng, size.casing_diameter)
    rc = dc / 2
    base_h = 0.08
    zc = base_h + 0.25 + rc
    width = 0.35 * dc + 0.15  # casing thickness along the shaft
    # volute: a scroll of growing cross-section around the shaft axis (x)
    a = np.linspace(0.0, 1.85 * np.pi, 40)
    radius = rc * (0.62 + 0.12 * a / (2 * np.pi))
    tube = 0.5 * width * (0.45 + 0.55 * a / (2 * np.pi))
    pos = np.stack([np.zeros_like(a), radius * np.cos(a), zc + radius * np.sin(a)], -1)
    nrm = np.stack([np.zeros_like(a), np.cos(a), np.sin(a)], -1)
    bin_ = np.tile(AXIS_X, (len(a), 1))
    parts = [sweep(pos, nrm, bin_, circle(1.0, 16), closed=True, caps=True, scale=tube)]
    parts.append(_cyl(0.7 * rc, width, AXIS_X, (0, 0, zc), 32))  # casing core
    # discharge: tangential at the end of the scroll, turned upward
    dr = 0.18 * dc + 0.02
    top = pos[-1]
    dl = zc + rc + 0.2 - top[2]
    parts.append(_cyl(dr, dl, AXIS_Z, (0, top[1], top[2] + dl / 2), 20))
    parts.append(_cyl(1.5 * dr, 0.04, AXIS_Z, (0, top[1], top[2] + dl), 20))
    # suction: axial, toward -x
    sl = 0.35 * dc + 0.1
    parts.append(_cyl(1.1 * dr, sl, AXIS_X, (-width / 2 - sl / 2, 0, zc), 20))
    parts.append(_cyl(1.6 * dr, 0.04, AXIS_X, (-width / 2 - sl, 0, zc), 20))
    # bearing frame, coupling guard, drive motor along +x
    bl = 0.6 * dc + 0.1
    parts.append(_cyl(0.3 * rc, bl, AXIS_X, (width / 2 + bl / 2, 0, zc), 20))
    parts.append(
        box((0.3 * bl / 2 + 0.05, 0.3 * rc, (zc - base_h) / 2), (width / 2 + 0.6 * bl, 0, base_h + (zc - base_h) / 2))
    )
    gl = 0.35 * dc + 0.1
    parts.append(_cyl(0.4 * rc, gl, AXIS_X, (width / 2 + bl + gl / 2, 0, zc), 20))
    ml, mr = 0.9 * dc + 0.2, 0.55 * rc + 0.05
    parts.append(_cyl(mr, ml, AXIS_X, (width / 2 + bl + gl + ml / 2, 0, zc), 28))
    parts.append(box(
        (ml / 3, 0.8 * mr, (zc - mr - base_h) / 2 + 0.01),
        (width / 2 + bl + gl + ml / 2, 0, base_h + (zc - mr - base_h) / 2),
    ))
    # casing foot and the base plate under everything
    parts.append(box(
        (0.6 * width / 2, 0.5 * rc, (zc - rc * 0.6 - base_h) / 2 + 0.02), (0, 0, base_h + (zc - 0.6 * rc - base_h) / 2)
    ))
    x0, x1 = -width / 2 - sl - 0.05, width / 2 + bl + gl + ml + 0.05
    parts.append(box(((x1 - x0) / 2, rc + 0.08, base_h / 2), ((x1 + x0) / 2, 0, base_h / 2)))
    mesh = Mesh.merge(parts)
    # re-centre so the origin sits under the footprint centre
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, 0.0])
    m = np.eye(4)
    m[:3, 3] = shift
    return _finish([mesh.transformed(m)], {"casing_diameter": dc})


def ladder(rng: np.random.Generator, size) -> Asset:
    """Fixed ladder: two flat rails, round rungs, wall brackets (+y)."""
    height, width, pitch = _u(rng, size.height), _u(rng, size.width), _u(rng, size.rung_spacing)
    rail = (0.03, 0.008, height / 2)
    parts, colliders = [], []
    for x in (-width / 2, width / 2):
        parts.append(box(rail, (x, 0, height / 2)))
        colliders.append(box_obb(rail, (x, 0, height / 2)))
    n = max(1, int((height - 0.25) // pitch))
    rung_r = 0.014
    for k in range(n):
        z = 0.25 + k * pitch
        parts.append(_cyl(rung_r, width, AXIS_X, (0, 0, z), 12))
        colliders.append(cylinder_obb(rung_r, width).transformed(place(AXIS_X, (0, 0, z))))
    params = {"height": height, "width": width, "rungs": n}
    return Asset(Mesh.merge(parts), tuple(colliders), (width / 2 + 0.03, 0.008), params)


def ladder_brackets(width: float, height: float, gap: float) -> tuple[Mesh, tuple[OBB, ...]]:
    """Stand-off brackets from the rails to the wall (+y), allowed into the rock."""
    parts, colliders = [], []
    for x in (-width / 2, width / 2):
        for z in (0.4, max(0.5, height - 0.3)):
            half = (0.02, gap / 2 + 0.03, 0.02)
            c = (x, gap / 2 + 0.03, z)
            parts.append(box(half, c))
            colliders.append(box_obb(half, c, pass_through=True))
    return Mesh.merge(parts), tuple(colliders)


def valve(rng: np.random.Generator, size, pipe_radius: float) -> Asset:
    """Gate valve: flanged body on the pipe, bonnet, stem and a spoked handwheel."""
    wheel_d = _u(rng, size.handwheel_diameter)
    rp = pipe_radius
    body_r = 1.35 * rp + 0.02
    face = 2.4 * rp + 0.12
    parts = [ellipsoid((face / 2, body_r, body_r * 1.1), 24, 12)]
    for sgn in (-1, 1):
        parts.append(_cyl(1.7 * rp + 0.02, 0.045, AXIS_X, (sgn * face / 2, 0, 0), 28))
    bonnet_l = 1.6 * rp + 0.12
    parts.append(_cyl(0.55 * body_r, bonnet_l, AXIS_Z, (0, 0, body_r + bonnet_l / 2 - 0.03), 20))
    parts.append(_cyl(0.8 * body_r, 0.04, AXIS_Z, (0, 0, body_r + 0.0), 20))  # bonnet flange
    stem_l = 0.12 + 0.2 * wheel_d
    z_wheel = body_r + bonnet_l + stem_l - 0.03
    parts.append(_cyl(0.018, stem_l + 0.06, AXIS_Z, (0, 0, body_r + bonnet_l + stem_l / 2), 10))
    rw = wheel_d / 2
    parts.append(torus(rw - 0.015, 0.015, 36, 8).transformed(place(AXIS_Z, (0, 0, z_wheel))))
    parts.append(_cyl(0.035, 0.05, AXIS_Z, (0, 0, z_wheel), 12))
    for k in range(4):
        a = np.pi / 4 + k * np.pi / 2
        d = np.array([np.cos(a), np.sin(a), 0.0])
        parts.append(_cyl(0.008, rw - 0.02, d, d * (rw / 2) + np.array([0, 0, z_wheel]), 8))
    mesh = Mesh.merge(parts)
    obb = _bounds_obb(mesh)
    params = {"handwheel_diameter": wheel_d, "pipe_diameter": 2 * rp}
    return Asset(mesh, (obb,), (float(obb.half[0]), float(obb.half[1])), params)


FLOOR_ASSETS = MappingProxyType({
    "induction_motor": induction_motor,
    "heat_exchanger": heat_exchanger,
    "centrifugal_pump": centrifugal_pump,
})
