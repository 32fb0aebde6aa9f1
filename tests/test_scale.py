"""Workers and resume: the output does not depend on how it was made."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mine_o3d import build_variation
from mine_o3d.config import parse_config
from mine_o3d.core.errors import ConfigError, OutputError
from mine_o3d.run.backends import Job, local
from mine_o3d.run.backends.base import usable_cores

from .helpers import Interrupted, run, tiny_config, tree_bytes

ROOT = Path(__file__).resolve().parents[1]


def cfg_frames(n: int) -> dict:
    """TINY walking ``n`` frames, with objects drawn from asset files, a class added in the YAML, one piece
    of every clutter kind, rock with shape and a LiDAR scan at every second frame (reaching 20 m, twice the
    camera's 10 m at max_depth_m 8 in the culling tests): what a run is made of must not depend on how it was made, for
    these too."""
    c = tiny_config(n, fps=2.0)
    c["lidar"] = {"preset": 16, "azimuth_step_deg": 2.0, "max_range_m": 20.0, "every": 2}
    c["classes"] = [{"name": "transformer", "color": [148, 103, 189]}]
    c["objects"][1]["assets"] = {"parametric": 1, "butterfly_valve": 1}
    c["objects"][5]["assets"] = {"parametric": 1, "split_case_pump": 1}
    c["objects"].append({"class": "transformer", "count": 1})
    c["clutter"] = [{"kind": k, "count": 1} for k in ("rails", "cables", "duct", "rock_bolts", "grate")]
    c["tunnel"]["rock"] = {"amplitude_m": 0.2, "overbreak_m": 0.1, "spacing_m": 0.25,  # the labels see the rock
                           "floor": {"rut_depth_m": 0.05, "loose_rock_m": 0.05}, "shotcrete": {"share": 0.5}}
    return c


def test_the_runs_here_hold_assets_and_clutter():
    scene = build_variation(parse_config(cfg_frames(2))).scene
    names = {o.class_name for o in scene.objects}
    assert {"transformer", "clutter"} <= names
    assert any(o.attributes.get("asset") == "transformer" for o in scene.objects)


def test_two_workers_give_identical_bytes(tmp_path):
    cfg = parse_config(cfg_frames(30))  # eight units of work
    run(cfg, tmp_path / "one", workers=1)
    two = local.create(2, rgb=False, wait_for_helpers=True)  # the helper is ready before the first unit is taken
    s = run(cfg, tmp_path / "two", backend=two)
    assert s.processes == 2 and s.seconds["team_setup"] > 0  # both made frames
    a, b = tree_bytes(tmp_path / "one"), tree_bytes(tmp_path / "two")
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []


def _three_variations() -> dict:
    d = cfg_frames(6)
    d["variations"] = 3
    return d


def _count_builds(monkeypatch) -> list:
    """The variations built from now on, in order (mine_o3d.run.work's build_variation, spied)."""
    from mine_o3d.run import work

    built, real = [], work.build_variation
    monkeypatch.setattr(work, "build_variation", lambda c, v, *a, **k: built.append(v) or real(c, v, *a, **k))
    return built


def test_staged_builds_are_kept_for_the_frames_this_process_makes_and_the_bytes_do_not_change(tmp_path,
                                                                                            monkeypatch):
    """Every variation is built before any frame; where this process makes frames (alone, or beside a helper),
    it makes them from the builds that staged the variations while those fit pipeline.KEEP_BUILDS_BYTES, and
    builds again past it (with a budget of 0, all but variation 0's). The dataset is the same each way."""
    from mine_o3d.run import pipeline

    cfg = parse_config(_three_variations())
    trees, builds = {}, {}
    for name, processes, budget in (("ref", 2, 0), ("one", 1, None), ("one, budget 0", 1, 0), ("two", 2, None)):
        with monkeypatch.context() as m:
            if budget is not None:
                m.setattr(pipeline, "KEEP_BUILDS_BYTES", budget)
            built = _count_builds(m)  # in this process only: a helper builds in its own
            backend = local.create(processes, rgb=False, wait_for_helpers=processes > 1)
            s = run(cfg, tmp_path / name, backend=backend)
        assert s.frames == 18 and s.processes == processes
        trees[name], builds[name] = tree_bytes(tmp_path / name), built
    assert builds["one"] == builds["two"] == [0, 1, 2] and builds["one, budget 0"] == [0, 1, 2, 1, 2]
    ref = trees.pop("ref")
    assert len(ref) > 3 * 6
    for name, tree in trees.items():
        assert tree.keys() == ref.keys(), name
        assert [k for k in tree if tree[k] != ref[k]] == [], name


def test_a_kept_build_is_let_go_once_its_frames_are_made(tmp_path, monkeypatch):
    """The builds kept from staging do not pile up: when a one-process run makes variation 2's frames, the
    SceneWorks of variations 0 and 1 (started: raycasting scene, renderer) are gone."""
    import gc
    import weakref

    from mine_o3d.run import work

    refs, alive, real = {}, {}, work.SceneWork.make_frames

    def make_frames(self, *a, **k):
        refs.setdefault(self.v, weakref.ref(self))
        gc.collect()
        alive[self.v] = sorted(v for v, r in refs.items() if r() is not None)
        return real(self, *a, **k)

    monkeypatch.setattr(work.SceneWork, "make_frames", make_frames)
    run(parse_config(_three_variations()), tmp_path / "out", workers=1)
    assert alive == {0: [0], 1: [1], 2: [2]}


def test_a_variation_that_cannot_be_built_fails_the_run_before_any_frame(tmp_path, monkeypatch):
    """The build of variation 2 fails: in one process too, the run stops before it has made a frame, and leaves
    nothing under OUT."""
    from mine_o3d.core.errors import PlacementError
    from mine_o3d.run import work

    real, made = work.build_variation, []

    def build(c, v, *a, **k):
        if v == 2:
            raise PlacementError("objects: no room for the heat exchanger; lower its count")
        return real(c, v, *a, **k)

    def make_frames(self, tmp, frames, key, on_frame=None):
        made.append(self.v)
        return {"frames": 0, "seconds": {}, "pid": 0}

    monkeypatch.setattr(work, "build_variation", build)
    monkeypatch.setattr(work.SceneWork, "make_frames", make_frames)
    with pytest.raises(PlacementError, match="no room"):
        run(parse_config(_three_variations()), tmp_path / "out", workers=1)
    assert made == [] and list(tmp_path.iterdir()) == []  # no OUT, no staging folder


class _StopsInVariation(local.LocalBackend):
    """One process that is interrupted (as by Ctrl-C) after ``n`` frames of variation ``v``."""

    def __init__(self, v: int, n: int):
        super().__init__(1)
        self.v, self.n = v, n

    def make(self, job, todo, on_frames, built=None):
        yield from super().make(job, [(u, fs if u < self.v else fs[: self.n]) for u, fs in todo if u <= self.v],
                                on_frames, built)
        raise KeyboardInterrupt


def test_an_interrupted_one_process_run_resumes_to_the_same_bytes(tmp_path, monkeypatch):
    """Interrupted after two frames of variation 1, the resumed one-process run makes only the frames left and
    writes the bytes of a run that was not interrupted."""
    from mine_o3d.run import work

    cfg = parse_config(_three_variations())
    run(cfg, tmp_path / "full", workers=1)
    with pytest.raises(KeyboardInterrupt):
        run(cfg, tmp_path / "again", backend=_StopsInVariation(1, 2))
    made, real = [], work.SceneWork.make_frames

    def make_frames(self, tmp, frames, *a, **k):
        made.append((self.v, list(frames)))
        return real(self, tmp, frames, *a, **k)

    monkeypatch.setattr(work.SceneWork, "make_frames", make_frames)
    run(cfg, tmp_path / "again", resume=True)
    assert [(v, f) for v, fs in made for f in fs] == [(1, f) for f in range(2, 6)] + [(2, f) for f in range(6)]
    a, b = tree_bytes(tmp_path / "full"), tree_bytes(tmp_path / "again")
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []


def test_helper_error_reaches_the_caller(tmp_path):
    """An error in a helper process is raised here, as itself."""
    good = cfg_frames(8)
    bad = {**good, "camera": {**good["camera"], "hfov_deg": "wide"}}  # only the helper parses this
    job = Job(parse_config(good), bad, tmp_path, None, "k")
    with pytest.raises(ConfigError, match="camera.hfov_deg"):
        list(local.create(2, rgb=False, wait_for_helpers=True).make(job, [(0, list(range(8)))], lambda n: None))


def test_a_helper_that_dies_fails_the_run(tmp_path):
    """A helper killed while it starts (SIGKILL: no goodbye) fails the run with a clear error; nothing under OUT."""
    import multiprocessing as mp
    import threading

    stop = threading.Event()

    def kill_first_helper():
        while not stop.is_set():
            for child in mp.active_children():  # the helper is this process's only child
                os.kill(child.pid, signal.SIGKILL)
                return
            time.sleep(0.01)

    killer = threading.Thread(target=kill_first_helper, daemon=True)
    killer.start()
    try:
        with pytest.raises(OutputError, match="helper process .*died"):
            two = local.create(2, rgb=False, wait_for_helpers=True)
            run(parse_config(cfg_frames(30)), tmp_path / "out", backend=two)
    finally:
        stop.set()
        killer.join()
    assert not (tmp_path / "out").exists()


def test_workers_auto_and_bad_values(tmp_path):
    assert local.create("auto", rgb=False).processes == min(usable_cores(), 8)
    assert local.create("auto", rgb=True).processes == 1  # rendering uses every core already
    assert local.create(2, rgb=False).processes == 2
    for bad in (0, -1, "two", 1.5, True):
        with pytest.raises(OutputError, match="workers"):
            local.create(bad, rgb=False)
    with pytest.raises(OutputError, match="--workers 999: at most"):  # bounded by cores and memory
        local.create(999, rgb=False)
    # "auto" starts helpers only when the frames left would take this process long enough
    assert not local.worth_helpers(20, 0.05) and local.worth_helpers(1000, 0.05)
    s = run(parse_config(cfg_frames(12)), tmp_path / "auto", workers="auto")
    assert s.processes == 1 and "team_setup" not in s.seconds


@pytest.mark.slow
def test_sigkill_then_resume_gives_identical_bytes(tmp_path, write_cfg):
    p = write_cfg(cfg_frames(26))
    ref = tmp_path / "ref"
    run(parse_config(cfg_frames(26)), ref)
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(p), "--out", str(out),
           "--no-progress", "--no-stats"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    records = tmp_path / ".killed.partial" / "records" / "scene_000"
    deadline = time.time() + 120
    while time.time() < deadline and (not records.is_dir() or len(list(records.glob("*.json"))) < 5):
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(records.glob("*.json")))
    assert 5 <= done < 26 and not out.exists()
    r = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    a, b = tree_bytes(ref), tree_bytes(out)
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []


def test_resume_redoes_a_damaged_frame(tmp_path):
    cfg = parse_config(cfg_frames(3))
    out = tmp_path / "o"
    staged = tmp_path / ".o.partial"
    # an interrupted run (two frames of three made), one of its files damaged, then resumed
    run(cfg, out)
    ref = tree_bytes(out)

    import shutil

    shutil.rmtree(out)
    with pytest.raises(KeyboardInterrupt):
        run(cfg, out, backend=Interrupted(2))
    assert staged.is_dir() and not out.exists()  # the partial run stays, for --resume
    (staged / "scenes/scene_000/labels/000001.png").write_bytes(b"broken")
    (staged / "scenes/scene_000/lidar/000000.ply").write_bytes(b"broken")
    run(cfg, out, resume=True)
    assert tree_bytes(out) == ref


def test_culled_and_unculled_labels_are_identical():
    from mine_o3d.sensors.raycast import Labeller

    c = cfg_frames(50)
    c["camera"]["max_depth_m"] = 8.0  # a short view range so that culling really drops geometry
    cfg = parse_config(c)
    var = build_variation(cfg)
    scene, traj, intr = var.scene, var.walk, var.intrinsics
    full = Labeller(scene, intr, cfg.grid, max_range=8.0)
    culled = Labeller(scene, intr, cfg.grid, max_range=8.0, cull_segment=3.0)
    seen_partial = False
    for pose in traj.world_from_camera:
        a, b = full.cast(pose), culled.cast(pose)
        assert (a.instance == b.instance).all()
        assert (a.class_id == b.class_id).all()
        assert ((a.depth == b.depth) | (~(a.depth < 1e9) & ~(b.depth < 1e9))).all()
        lo, hi = culled.window
        seen_partial |= (hi - lo + 1) < culled.cull.n
    assert culled.rebuilds > 1 and seen_partial


@pytest.mark.xdist_group("ray")
def test_ray_backend_merges_into_the_same_dataset(tmp_path):
    ray = pytest.importorskip("ray") if not os.environ.get("CI") else __import__("ray")
    cfg = parse_config(cfg_frames(30))
    run(cfg, tmp_path / "local", workers=1)
    try:
        run(cfg, tmp_path / "ray", workers=2, backend="ray")
    finally:
        ray.shutdown()
    a, b = tree_bytes(tmp_path / "local"), tree_bytes(tmp_path / "ray")
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []


def test_culled_and_unculled_datasets_are_identical(tmp_path):
    c = cfg_frames(40)
    c["camera"]["max_depth_m"] = 8.0
    c["tunnel"]["cull_segment_m"] = 3.0
    culled = parse_config(c)
    c["tunnel"]["cull_segment_m"] = None
    full = parse_config(c)
    run(culled, tmp_path / "culled")
    run(full, tmp_path / "full")
    a, b = tree_bytes(tmp_path / "culled"), tree_bytes(tmp_path / "full")
    assert any(k.endswith(".ply") and "lidar" in k for k in a)
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []


def test_id_maps_are_the_same_through_either_lookup():
    """OpenCV's 16-bit LUT (OpenCV ≥ 5, < 65535 geometries) and np.take give the same maps."""
    from mine_o3d.sensors import raycast as label

    cfg = parse_config(cfg_frames(6))
    var = build_variation(cfg)
    traj = var.walk
    fast_lab = label.Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m)
    slow_lab = label.Labeller(var.scene, var.intrinsics, cfg.grid, max_range=cfg.camera.max_depth_m, fast_lookup=False)
    if not fast_lab.fast_lookup:
        pytest.skip("this OpenCV has no 16-bit LUT: only np.take runs")
    for pose in traj.world_from_camera:
        fast, slow = fast_lab.cast(pose), slow_lab.cast(pose)
        assert np.array_equal(fast.instance, slow.instance) and np.array_equal(fast.class_id, slow.class_id)
        assert len(np.unique(fast.instance)) > 3  # stuff and things were both hit


def test_ray_workers_are_bounded():
    pytest.importorskip("ray")
    from mine_o3d.run.backends import ray as ray_backend

    with pytest.raises(OutputError, match="--workers 999: at most"):
        ray_backend.create(999, rgb=False).check(parse_config(cfg_frames(2)))
