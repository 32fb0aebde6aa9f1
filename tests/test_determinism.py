"""A frame's labels are a function of the config, the seed and the frame: not of
the raycast threads, nor of the frames cast before it in the same process."""

import numpy as np
import pytest

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.scene.segments import STEP, SegmentPlan
from mine_o3d.sensors.raycast import Labeller

from .helpers import twin_floor_walk, with_twin_floor


@pytest.fixture(scope="module")
def twin():
    """TINY's walk through its scene with a twin floor (exact ties on every floor pixel)."""
    cfg = parse_config(twin_floor_walk(24))
    var = build_variation(cfg)
    return cfg, var, with_twin_floor(var.scene)


def _labeller(cfg, var, scene, threads: int) -> Labeller:
    return Labeller(scene, var.intrinsics, cfg.grid, normals=True, max_range=cfg.camera.max_depth_m,
                    cull_segment=cfg.tunnel.cull_segment_m, threads=threads)


def _frame(lab: Labeller, var, f: int) -> tuple[bytes, bytes, bytes]:
    out = lab.cast(var.walk.world_from_camera[f], station=float(var.walk.stations[f]))
    return out.instance.tobytes(), out.depth.tobytes(), out.normals.tobytes()


def test_tied_surfaces_label_the_same_in_any_order_and_on_any_threads(twin):
    """Each frame cast alone (a fresh raycaster: a resumed run, a helper's first unit) is the reference;
    casting the walk forwards, backwards or interleaved, on 1 or 2 threads, gives it bit for bit."""
    cfg, var, scene = twin
    n = len(var.walk.times)
    ref, windows = [], set()
    for f in range(n):
        lab = _labeller(cfg, var, scene, 1)
        ref.append(_frame(lab, var, f))
        windows.add(lab.window)
    assert len(windows) > 3  # the window moves along the walk
    floor_ids = np.frombuffer(b"".join(r[0] for r in ref), np.uint16)
    twin_id = scene.objects[-1].id
    assert (floor_ids == 1).any() and (floor_ids == twin_id).any()  # the ties really go both ways
    for threads in (1, 2):
        for order in (range(n), range(n - 1, -1, -1), [*range(1, n, 2), *range(0, n, 2)]):
            lab = _labeller(cfg, var, scene, threads)
            bad = [f for f in order if _frame(lab, var, f) != ref[f]]
            assert bad == [], f"threads {threads}, order {list(order)}: frames {bad} differ"


@pytest.mark.parametrize("length", [1.0, 3.0, 25.0])
def test_the_window_holds_what_the_camera_sees_and_moves_in_steps(twin, length):
    """cover() holds every stretch window() asks for, at every station, and changes only every STEP stretches:
    a walk rebuilds its raycasting scene about once per STEP · length metres."""
    _, var, _ = twin
    plan = SegmentPlan(var.scene, length, 4.8)
    stations = np.linspace(0.0, var.scene.samples.length, 2000)
    covers = []
    for s in stations:
        lo, hi = plan.window(np.zeros(3), float(s))
        c_lo, c_hi = plan.cover(lo, hi)
        assert c_lo <= lo and hi <= c_hi <= plan.n - 1 and c_hi - c_lo + 1 <= plan.span
        covers.append((c_lo, c_hi))
    changes = sum(a != b for a, b in zip(covers, covers[1:]))
    assert changes <= var.scene.samples.length / (STEP * length) + 1
