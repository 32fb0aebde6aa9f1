"""Rule-based placement in tunnel coordinates (station, side, height) with
oriented-box collision tests.

Rules, one per class:

* pipe — a run along a wall at a height, following the bends, flanged, on wall
  brackets; with probability ``pass_through`` an end turns into the rock
  (those parts may leave the tunnel);
* valve — on a placed pipe (may overlap its host pipe, nothing else);
* ladder — against a wall, on the floor, brackets into the rock;
* motor / pump / heat exchanger — on the floor beside a wall.

Everything else must stay inside the tunnel opening, keep ``clearance`` from
every other solid and out of the walkway (the box the walking camera sweeps:
``trajectory.walkway_half_width_m`` plus the head sway either side of the
walk's line). Candidates are drawn, tested and rejected a bounded number of times.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..core.errors import PlacementError
from ..core.geometry import FrameSamples, rotation_minimising_normals
from ..core.types import OBB, Mesh
from . import assets
from .colliders import WALKWAY, ColliderSet, obb_overlap  # noqa: F401 - WALKWAY and obb_overlap re-exported
from .placed_assets import asset_candidate
from .primitives import box, box_obb, circle, cylinder, ellipsoid, place, sweep
from .tunnel import Profile


# ---------------------------------------------------------------- pipes
@dataclass(frozen=True)
class PipeRun:
    owner: int
    side: int  # +1 left wall, -1 right wall
    radius: float
    s0: float
    s1: float
    positions: np.ndarray
    tangents: np.ndarray


def _side_sign(rng: np.random.Generator, side: str) -> int:
    if side == "left":
        return 1
    if side == "right":
        return -1
    return 1 if rng.random() < 0.5 else -1


def _station_range(cfg_range, length: float, need: float = 0.0) -> tuple[float, float]:
    lo, hi = (0.0, length) if cfg_range is None else (max(0.0, cfg_range[0]), min(length, cfg_range[1]))
    return lo, hi - need


def _pipe_chunks(path: np.ndarray, r: float, spacing: float) -> list[OBB]:
    """Colliders of a pipe run: one box per ~1 m chunk, covering flanges and the chord's sag."""
    colliders = []
    idx = np.unique(np.concatenate([np.arange(0, len(path), max(1, int(1.0 / min(spacing, 0.5)))), [len(path) - 1]]))
    for i0, i1 in zip(idx[:-1], idx[1:]):
        chunk = path[i0 : i1 + 1]
        ax = chunk[-1] - chunk[0]
        half_len = np.linalg.norm(ax) / 2
        ax = ax / max(2 * half_len, 1e-12)
        ctr = (chunk[0] + chunk[-1]) / 2
        rel = chunk - ctr
        sag = np.max(np.linalg.norm(rel - np.outer(rel @ ax, ax), axis=1))
        m = place(ax, ctr)
        colliders.append(OBB(ctr, m[:3, :3], np.array([1.6 * r + sag, 1.6 * r + sag, half_len + r])))
    return colliders


def _pipe_fittings(parts: list, colliders: list, path, tang, into_wall, st, span, r, gap, flange_gap, through) -> None:
    """Flanges at joints, brackets to the wall and, where ``through``, the ends turning into the wall
    (appended to ``parts`` and ``colliders``). ``into_wall``: (n, 3) unit vectors towards the wall."""
    s0, s1 = span
    for sf in np.arange(s0 + flange_gap / 2, s1 - 0.2, flange_gap):
        k = int(np.argmin(np.abs(st - sf)))
        parts.append(cylinder(1.6 * r, 0.05, 24).transformed(place(tang[k], path[k])))
        parts.append(cylinder(1.6 * r, 0.05, 24).transformed(place(tang[k], path[k] + 0.06 * tang[k])))
    for sb in np.arange(s0 + 1.0, s1 - 0.5, 3.0):
        k = int(np.argmin(np.abs(st - sb)))
        into = into_wall[k]
        half = (0.03, gap / 2 + r / 2 + 0.02, 0.03)
        c = path[k] + into * (r / 2 + gap / 2 + 0.02)
        m = np.eye(4)
        m[:3, :3] = np.stack([tang[k], into, np.cross(tang[k], into)], -1)
        m[:3, 3] = c
        parts.append(box(half).transformed(m))
        colliders.append(box_obb(half, pass_through=True).transformed(m))
    for end, go in zip((0, len(path) - 1), through):
        if not go:
            continue
        into = into_wall[end]
        stub = gap + r + 0.6
        ctr = path[end] + into * stub / 2
        parts.append(ellipsoid((r, r, r), 16, 8).transformed(place(into, path[end])))
        parts.append(cylinder(r, stub, 20).transformed(place(into, ctr)))
        colliders.append(OBB(ctr, place(into, ctr)[:3, :3], np.array([r, r, stub / 2]), pass_through=True))


def build_pipe(rng, samples: FrameSamples, profile: Profile, placement, size, spacing: float):
    """A flanged pipe run along a wall. Returns (mesh, colliders, PipeRun fields, params) or None."""
    side = _side_sign(rng, placement.side)
    length = float(rng.uniform(*size.length))
    lo, hi = _station_range(placement.station, samples.length)
    length = min(length, hi - lo)
    if length < 1.0:
        return None
    s0 = float(rng.uniform(lo, hi - length)) if hi - length > lo else lo
    s1 = s0 + length
    r = float(rng.uniform(*size.diameter)) / 2
    z = float(rng.uniform(*placement.height))
    gap = float(rng.uniform(*placement.wall_gap))
    wall = float(profile.half_width(np.array(z + r)))
    y = side * (wall - gap - r)
    st = np.unique(np.concatenate([np.arange(s0, s1, min(spacing, 0.5)), [s1]]))
    pos, t, n, b = samples.frame_at(st)
    path = pos + y * n + z * b
    tang = np.gradient(path, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    nrm = rotation_minimising_normals(path, tang)
    bin_ = np.cross(tang, nrm)
    through = [rng.random() < placement.pass_through for _ in range(2)]
    parts = [sweep(path, nrm, bin_, circle(r, 20), closed=True, caps=True)]
    colliders = _pipe_chunks(path, r, spacing)
    flange_gap = float(rng.uniform(*size.flange_spacing))
    _pipe_fittings(parts, colliders, path, tang, side * n, st, (s0, s1), r, gap, flange_gap, through)
    run = dict(side=side, radius=r, s0=s0, s1=s1, positions=path, tangents=tang)
    params = {"diameter": 2 * r, "length": length, "height": z, "side": "left" if side > 0 else "right",
              "pass_through": [bool(x) for x in through]}
    return Mesh.merge(parts), tuple(colliders), run, params


# ---------------------------------------------------------------- placement
def inside_tunnel(obbs, samples: FrameSamples, profile: Profile, tol: float = 2e-3) -> bool:
    """All corners of every non-pass-through box lie inside the opening."""
    corners = [o.corners() for o in obbs if not o.pass_through]
    if not corners:
        return True
    local = samples.to_local(np.vstack(corners))
    within = (local[:, 0] >= 0) & (local[:, 0] <= samples.length)
    return bool(np.all(within & profile.contains(local[:, 1], local[:, 2], margin=-tol)))


def walkway_colliders(samples: FrameSamples, lateral: float, half_width: float, height: float) -> list[OBB]:
    st = np.arange(0.0, samples.length + 1e-9, 1.0)
    st = np.append(st, samples.length) if st[-1] < samples.length else st
    out = []
    mid = (st[:-1] + st[1:]) / 2
    pos, t, n, b = samples.frame_at(mid)
    for i in range(len(mid)):
        ctr = pos[i] + lateral * n[i] + (height / 2) * b[i]
        half = (st[i + 1] - st[i]) / 2 + 0.05
        out.append(OBB(ctr, np.stack([t[i], n[i], b[i]], -1), np.array([half, half_width, height / 2])))
    return out


@dataclass(frozen=True)
class Placed:
    class_name: str
    mesh: Mesh
    colliders: tuple[OBB, ...]
    params: dict
    texture: object = None  # an asset file's own materials (mine_o3d.library.surface.Surface)


def _frame_on_wall(samples, s, side):
    pos, t, n, b = (a[0] for a in samples.frame_at(np.array([s])))
    x = t if side > 0 else -t
    y = side * n
    return pos, np.stack([x, y, b], -1), n, b


@dataclass(frozen=True)
class _Candidate:
    """One drawn position of an object, before the rules are checked."""

    mesh: Mesh
    obbs: tuple[OBB, ...]
    params: dict
    ignore: tuple[int, ...] = ()  # colliders it may touch (a valve its host pipe)
    run: dict | None = None  # a pipe's PipeRun fields


def _valve_candidate(rng, entry, key, samples, pipes) -> _Candidate | str:
    """A valve on a pipe of the chosen side, or the rule it failed."""
    pl = entry.placement
    hosts = [p for p in pipes if pl.side == "either" or p.side == (1 if pl.side == "left" else -1)]
    if not hosts:
        raise PlacementError(f"{key}: a valve needs a pipe on the {pl.side} wall, and none was placed; add "
                             "one or change side")
    host = hosts[int(rng.integers(len(hosts)))]
    lo, hi = _station_range(pl.station, samples.length)
    lo, hi = max(lo, host.s0 + 0.5), min(hi, host.s1 - 0.5)
    if hi <= lo:
        return "station range outside every host pipe"
    s = float(rng.uniform(lo, hi))
    frac = (s - host.s0) / (host.s1 - host.s0)
    k = int(round(frac * (len(host.positions) - 1)))
    asset = assets.valve(rng, entry.size, host.radius)
    _, _, n, b = (a[0] for a in samples.frame_at(np.array([s])))
    x = host.tangents[k]
    up = b if rng.random() < 0.5 else -host.side * n
    z = up - (up @ x) * x
    z /= np.linalg.norm(z)
    m = np.eye(4)
    m[:3, :3] = np.stack([x, np.cross(z, x), z], -1)
    m[:3, 3] = host.positions[k]
    return _Candidate(asset.mesh.transformed(m), tuple(o.transformed(m) for o in asset.colliders),
                      dict(asset.params, host=host.owner), ignore=(host.owner,))


def _wall_candidate(rng, entry, samples, profile) -> _Candidate:
    """A ladder, or floor equipment, standing against a wall."""
    cls, pl = entry.cls, entry.placement
    side = _side_sign(rng, pl.side)
    lo, hi = _station_range(pl.station, samples.length)
    s = float(rng.uniform(lo, hi))
    gap = float(rng.uniform(*pl.wall_gap))
    pos, rot, n, b = _frame_on_wall(samples, s, side)
    if cls == "ladder":
        asset = assets.ladder(rng, entry.size)
        br_mesh, br_obbs = assets.ladder_brackets(asset.params["width"], asset.params["height"], gap)
        local_mesh = Mesh.merge([asset.mesh, br_mesh])
        local_obbs = asset.colliders + br_obbs
        offset = profile.width / 2 - gap
    else:
        asset = assets.FLOOR_ASSETS[cls](rng, entry.size)
        # centre the footprint on the local origin
        lo_v, hi_v = asset.mesh.vertices.min(0), asset.mesh.vertices.max(0)
        shift = np.eye(4)
        shift[:2, 3] = -(lo_v[:2] + hi_v[:2]) / 2
        local_mesh = asset.mesh.transformed(shift)
        local_obbs = tuple(o.transformed(shift) for o in asset.colliders)
        offset = profile.width / 2 - gap - (hi_v[1] - lo_v[1]) / 2
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = pos + side * offset * n
    return _Candidate(local_mesh.transformed(m), tuple(o.transformed(m) for o in local_obbs),
                      dict(asset.params, station=s, side="left" if side > 0 else "right"))


def _from_asset(rng, entry, key, samples, profile, pipes, asset) -> _Candidate | str:
    """A candidate made from a loaded asset file (mine_o3d.scene.placed_assets)."""
    pl = entry.placement
    want = {"left": 1, "right": -1}.get(pl.side)

    def host_pipe(r):
        hosts = [p for p in pipes if want is None or p.side == want]
        if not hosts:
            raise PlacementError(f"{key}: {asset.name} sits on a pipe on the {pl.side} wall, and none was placed; "
                                 "add one or change side")
        return hosts[int(r.integers(len(hosts)))]

    got = asset_candidate(rng, entry, asset, samples, profile, _station_range(pl.station, samples.length),
                          lambda r: _side_sign(r, pl.side), host_pipe)
    if isinstance(got, str):
        return got
    mesh, obbs, params, ignore = got
    return _Candidate(mesh, obbs, params, ignore=ignore)


def _candidate(rng, entry, key, samples, profile, pipes, spacing, asset=None) -> _Candidate | str:
    """One drawn candidate of ``entry``'s class (from ``asset`` when one is given), or the rule it failed."""
    if asset is not None:
        return _from_asset(rng, entry, key, samples, profile, pipes, asset)
    if entry.cls == "pipe":
        built = build_pipe(rng, samples, profile, entry.placement, entry.size, spacing)
        if built is None:
            return "station range shorter than 1 m"
        mesh, obbs, run, params = built
        return _Candidate(mesh, obbs, params, run=run)
    if entry.cls == "valve":
        return _valve_candidate(rng, entry, key, samples, pipes)
    return _wall_candidate(rng, entry, samples, profile)


def place_object(rng, entry, key: str, samples: FrameSamples, profile: Profile, colliders: ColliderSet,
                 pipes: list[PipeRun], owner: int, spacing: float, asset=None) -> Placed:
    """Draw candidates for one object (of ``asset``, a loaded asset file, when given) until one satisfies
    every rule."""
    cls, pl = entry.cls, entry.placement
    clearance = pl.clearance if asset is None else max(pl.clearance, asset.entry.clearance)
    failures: Counter = Counter()
    notes: dict[str, str] = {}  # rule → what the solid it names says of itself
    for _ in range(pl.max_tries):
        c = _candidate(rng, entry, key, samples, profile, pipes, spacing, asset)
        if isinstance(c, str):
            failures[c] += 1
            continue
        if not inside_tunnel(c.obbs, samples, profile):
            failures["stays inside the tunnel"] += 1
            continue
        hit = colliders.first_hit(c.obbs, clearance, c.ignore)
        if hit is not None:
            rule = f"no overlap with the {colliders.labels[hit].split('#')[0]}"
            failures[rule] += 1
            notes[rule] = colliders.notes.get(hit, "")
            continue
        if c.run is not None:
            pipes.append(PipeRun(owner=owner, **c.run))
        return Placed(cls, c.mesh, c.obbs, c.params, None if asset is None else asset.texture)
    rule, n = failures.most_common(1)[0] if failures else ("unknown", 0)
    note = f" ({notes[rule]})" if notes.get(rule) else ""
    fix = ", shrink size or narrow the walkway" if rule.endswith("walkway") else " or shrink size"
    raise PlacementError(
        f"{key}: could not place a {cls}{'' if asset is None else f' ({asset.name})'} in {pl.max_tries} tries;"
        f" {n} failed the rule '{rule}'{note}; lower count, widen placement.station{fix}"
    )
