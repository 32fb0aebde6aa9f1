"""Segment plans: a scene cut into stretches of the tunnel, for culling.

Part of the scene description, renderer-agnostic (no Open3D): the raycaster
(mine_o3d.sensors.raycast) and the renderer (mine_o3d.sensors.render) both draw only the
stretches near the camera, from the same per-object triangle sets, so the
two backends always hold the same geometry.
"""

from __future__ import annotations

import numpy as np

from .tunnel import sweep_rate

STEP = 2  # stretches between the starts of consecutive raycasting windows


class SegmentPlan:
    """The scene cut into stretches of ``length`` metres of station, per
    object and triangle, and the window of stretches a camera can see.

    A hit within ``reach`` metres (straight line) of the camera lies inside
    the tunnel along a segment that stays in the opening, so its station is
    within reach / min(sweep rate) of the camera's: the sweep rate
    1 − (y κ·N + z κ·B) bounds how fast station changes with distance.

    The raycasting scene of a frame holds the stretches of :meth:`cover`, a
    pure function of the frame's pose: where two surfaces coincide (a
    coplanar overlap, the line where two surfaces cross) Embree gives an
    exact tie to whichever its BVH visits first, so a window that depended
    on the frames made before (in this process, in this order) would let the
    same frame come out differently under resume, workers or Ray.

    pieces : per object (in scene order) {stretch: (k,) int64 triangle indices}
    n : number of stretches
    span : stretches in a window of :meth:`cover` (fewer at the tunnel's end)
    """

    def __init__(self, scene, length: float, reach: float):
        samples, profile = scene.samples, scene.profile
        self.samples, self.length = samples, float(length)
        rate = sweep_rate(samples, profile)[0]
        self.half = reach / max(float(rate.min()), 0.05) + length  # + one stretch for station estimates
        self.n = int(np.ceil(samples.length / length)) + 1
        self.span = STEP + int(np.ceil(2 * self.half / self.length))  # covers any lo … hi of window()
        self.pieces = []  # per object: {segment: triangle indices}
        for obj in scene.objects:
            centroid = obj.mesh.vertices[obj.mesh.triangles].mean(axis=1)
            seg = np.clip((samples.to_local(centroid)[:, 0] // length).astype(np.int64), 0, self.n - 1)
            order = np.argsort(seg, kind="stable")
            bounds = np.searchsorted(seg[order], np.arange(self.n + 1))
            kept = [k for k in range(self.n) if bounds[k + 1] > bounds[k]]
            self.pieces.append({k: order[bounds[k] : bounds[k + 1]] for k in kept})

    def window(self, position: np.ndarray, station: float | None = None) -> tuple[int, int]:
        """Stretches lo … hi a camera at ``position`` (world, (3,)) or at
        ``station`` (metres along the centreline, when known) can see."""
        s = float(self.samples.to_local(position[None, :])[0, 0]) if station is None else float(station)
        return int(max((s - self.half) // self.length, 0)), int(min((s + self.half) // self.length, self.n - 1))

    def cover(self, lo: int, hi: int) -> tuple[int, int]:
        """The raycasting window holding stretches lo … hi: stretches
        a·STEP … a·STEP + span − 1 with a = lo // STEP, so consecutive frames
        share it until the camera has moved on STEP stretches, and a frame's
        window depends on that frame alone."""
        start = (lo // STEP) * STEP
        return start, min(max(start + self.span - 1, hi), self.n - 1)

    def select(self, lo: int, hi: int) -> tuple[list[int], dict]:
        """Objects (scene indices) with triangles in stretches lo … hi, and
        those triangles' indices per object, sorted."""
        objects, sel = [], {}
        for i, pieces in enumerate(self.pieces):
            parts = [pieces[k] for k in range(lo, hi + 1) if k in pieces]
            if parts:
                objects.append(i)
                sel[i] = np.sort(np.concatenate(parts))
        return objects, sel

    def stations(self, lo: int, hi: int) -> tuple[float, float]:
        """Station range (metres) covered by stretches lo … hi."""
        return lo * self.length, (hi + 1) * self.length
