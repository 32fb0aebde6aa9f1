"""Config → Scene: centreline, tunnel surfaces and placed equipment.

Random streams: every object draws from its own generator seeded by
``SeedSequence(seed, spawn_key=(variation, STREAM_SCENE, entry, k))``, so
changing the walk, another entry's count or the frame count never reshuffles
what is already there.
"""

from __future__ import annotations

from dataclasses import replace
from types import MappingProxyType

import numpy as np

from ..core.classes import class_table
from ..core.errors import PlacementError
from ..core.geometry import Centreline
from ..core.seeds import STREAM_CLUTTER, STREAM_ROCK, STREAM_SCENE, rng_for
from ..core.types import Scene, SceneObject
from ..library import AssetLibrary
from .clutter import place_clutter
from .colliders import WALKWAY, ColliderSet
from .placement import place_object, walkway_colliders
from .rock import rock_meshes, shotcrete_sections
from .trajectory import check_walk_fits
from .tunnel import check_bends, profile_from_config, tunnel_meshes

STUFF_IDS = MappingProxyType({"floor": 1, "wall": 2, "roof": 3})
FIRST_THING_ID = 4


def asset_weights(entry, library) -> tuple[list[str], np.ndarray] | None:
    """(names, probabilities) an entry draws its objects' assets from; None = its parametric builder only."""
    if entry.assets is not None:
        names = sorted(entry.assets)  # a mapping: its draws must not depend on the order the YAML lists it in
        w = np.array([entry.assets[n] for n in names], dtype=np.float64)
    elif not entry.is_builtin:
        names = sorted(n for n, a in library.assets.items() if a.entry.cls == entry.cls)
        w = np.ones(len(names))
    else:
        return None
    return names, w / w.sum()


def _draw_asset(rng, choice, library):
    """The loaded asset of one object (None = the parametric builder); draws only when the entry has assets."""
    if choice is None:
        return None
    names, p = choice
    name = names[int(rng.choice(len(names), p=p))] if len(names) > 1 else names[0]
    return None if name == "parametric" else library.assets[name]


def check_stations(entries, length: float) -> None:
    """Every ``placement.station`` range must overlap the tunnel [0, length] m
    (the tunnel's length is known only once its centreline is sampled)."""
    for i, entry in enumerate(entries):
        st = entry.placement.station
        if st is not None and entry.count > 0 and (st[0] > length or st[1] < 0):
            raise PlacementError(
                f"objects[{i}].placement.station: [{st[0]:g}, {st[1]:g}] m lies outside the tunnel (0 to {length:.1f} "
                "m "
                "along the centreline); choose a range within it or null for the whole tunnel"
            )


def build_scene(cfg, variation: int = 0) -> Scene:
    """Build scene variation ``variation`` of a validated :class:`Config`."""
    centre = Centreline(np.array(cfg.tunnel.centreline, dtype=np.float64))
    samples = centre.sample(cfg.tunnel.sample_spacing)
    profile = profile_from_config(cfg.tunnel.profile)
    rock = cfg.tunnel.rock
    reach = rock.overbreak_m + rock.amplitude_m if rock.active else 0.0  # the rock's walls lie up to this outside
    check_bends(samples, replace(profile, width=profile.width + 2 * reach, height=profile.height + reach), centre)
    check_stations(cfg.objects, samples.length)
    check_walk_fits(cfg.trajectory, samples.length)  # before the rock and the equipment are made
    table = class_table(cfg)
    colliders = ColliderSet()
    tr = cfg.trajectory
    half, height = tr.walkway_half_width_m + tr.step.bob_lateral_m, tr.eye_height + tr.step.bob_vertical_m + 0.25
    colliders.add(
        walkway_colliders(samples, tr.lateral_offset, half, height),
        WALKWAY,
        "walkway",
        f"±{half:g} m either side of the walk's line and {height:g} m high: trajectory.walkway_half_width_m "
        f"{tr.walkway_half_width_m:g} + step.bob_lateral_m {tr.step.bob_lateral_m:g}",
    )
    things = _place_entries(cfg, variation, table, samples, profile, colliders)
    if any(c.count for c in cfg.clutter):
        things += place_clutter(cfg, variation, samples, profile, colliders,
                                (things[-1].id if things else FIRST_THING_ID - 1) + 1, rng_for, STREAM_CLUTTER)
    objects = _stuff(cfg, variation, samples, profile, things) + things
    lo, hi = samples.position.min(0), samples.position.max(0)
    origin = np.round((lo + hi) / 2)
    return Scene(
        name=f"scene_{variation:03d}",
        objects=tuple(objects),
        local_origin=origin,
        samples=samples,
        profile=profile,
        seed_entropy=int(cfg.seed),
        variation=variation,
        classes=table,
    )


def _stuff(cfg, variation: int, samples, profile, things: list[SceneObject]) -> list[SceneObject]:
    """The floor, wall and roof: swept from the profile, or (tunnel.rock on) displaced rock that keeps still
    where the placed ``things`` touch it; shotcrete flags per triangle in attributes["shotcrete"]."""
    rock, scale = cfg.tunnel.rock, cfg.tunnel.texture_scale_m
    if not rock.active:
        return [SceneObject(STUFF_IDS[n], n, n, m) for n, m in tunnel_meshes(samples, profile, scale).items()]
    sections = shotcrete_sections(rock, samples.length, rng_for(cfg.seed, variation, STREAM_ROCK, 0))
    key = int(rng_for(cfg.seed, variation, STREAM_ROCK, 1).integers(0, 2**63))
    boxes = [o for t in things for o in t.colliders]
    meshes = rock_meshes(rock, samples, profile, scale, key, sections, boxes)
    return [SceneObject(STUFF_IDS[n], n, n, m, attributes={"shotcrete": flags} if flags.any() else {})
            for n, (m, flags) in meshes.items()]


def _place_entries(cfg, variation: int, table, samples, profile, colliders) -> list[SceneObject]:
    """Every object of every entry, entries in their classes' build order (valves after pipes)."""
    library = cfg.library if cfg.library is not None else AssetLibrary(MappingProxyType({}))
    pipes: list = []
    out: list[SceneObject] = []
    next_id = FIRST_THING_ID
    order = sorted(range(len(cfg.objects)), key=lambda i: (table.by_name[cfg.objects[i].cls].order, i))
    counts: dict[str, int] = {}
    for i in order:
        entry = cfg.objects[i]
        choice = asset_weights(entry, library) if entry.count else None
        for k in range(entry.count):
            rng = rng_for(cfg.seed, variation, STREAM_SCENE, i, k)
            asset = _draw_asset(rng, choice, library)
            placed = place_object(rng, entry, f"objects[{i}] #{k + 1}", samples, profile, colliders, pipes, next_id,
                                  cfg.tunnel.sample_spacing, asset)
            counts[entry.cls] = counts.get(entry.cls, 0) + 1
            name = f"{entry.cls}_{counts[entry.cls]:03d}"
            colliders.add(placed.colliders, next_id, f"{entry.cls}#{next_id}")
            out.append(SceneObject(next_id, entry.cls, name, placed.mesh, placed.colliders,
                                   dict(placed.params, config_entry=i), placed.texture))
            next_id += 1
    return out
