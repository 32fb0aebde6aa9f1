"""The bad inputs and faults the suite tries, one ``Case`` each.

A case's ``setup`` writes what it needs into an empty directory and returns the
argv of one CLI (walk, stats, view, map, evaluate or train). Every case must end with ``code`` (2 for
bad input), exactly one stderr line containing ``message``, no traceback, and
the directory exactly as ``setup`` left it (nothing under --out, no
``.<name>.partial*`` beside it, inputs byte-identical). tests/test_bad_inputs.py
asserts that; bench/reliability.py tabulates it into docs/reliability.md.
A ``sandboxed`` case runs with its current directory and HOME inside that
directory, so that a case about ``.``, ``..`` or ``~`` could only ever touch it.
To add a case, append to CASES (or extend it from another module).
"""

from __future__ import annotations

import contextlib
import copy
import functools
import hashlib
import io
import os
import shutil
import stat
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import yaml

from tests.helpers import TINY, stl_box

ROOT = Path(__file__).resolve().parents[1]
CLI_MODULES = {"walk": "mine_o3d.walk", "stats": "mine_o3d.stats", "view": "mine_o3d.view", "map": "mine_o3d.map",
               "evaluate": "mine_o3d.evaluate", "train": "mine_o3d.train.__main__", "export": "mine_o3d.export"}


@dataclass(frozen=True)
class Case:
    id: str
    group: str
    setup: Callable[[Path], list[str]]  # writes inputs into the directory, returns the CLI's argv
    message: str  # a substring the one stderr line must contain
    describe: str  # the input, in words, for docs/reliability.md
    cli: str = "walk"  # a key of CLI_MODULES
    code: int = 2
    subprocess: bool = False  # run as `python -m` (needed where the case changes the process, e.g. its privileges)
    drop_file_privileges: bool = False  # root without CAP_DAC_OVERRIDE, so that mode 000 means unreadable
    sandboxed: bool = False  # cwd = tmp/here and HOME = tmp/home (see sandbox), not the checkout and the real home


@dataclass(frozen=True)
class Outcome:
    code: int
    stderr: str
    stdout: str
    changed: tuple[str, ...]  # paths created, removed or modified under the case's directory


# ---------------------------------------------------------------- running
def snapshot(root: Path) -> dict[str, str]:
    """Every path under ``root`` → a digest of its bytes ('dir' for directories, 'special' for a FIFO
    or device, which is never opened: a FIFO would block)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = "dir"
        for f in filenames:
            p = os.path.join(dirpath, f)
            if not stat.S_ISREG(os.lstat(p).st_mode):
                out[os.path.relpath(p, root)] = "link" if os.path.islink(p) else "special"
                continue
            try:
                with open(p, "rb") as fh:
                    out[os.path.relpath(p, root)] = hashlib.sha256(fh.read()).hexdigest()
            except OSError:
                out[os.path.relpath(p, root)] = "unreadable"
    return out


def sandbox(tmp: Path) -> tuple[Path, Path]:
    """(cwd, home) of a sandboxed case: tmp/here and tmp/home, each holding a file of the user's."""
    here, home = tmp / "here", tmp / "home"
    for d in (here, home):
        d.mkdir(exist_ok=True)
        (d / "keep.txt").write_text("the user's\n")
    return here, home


def run_case(case: Case, tmp: Path) -> Outcome:
    cwd, home = sandbox(tmp) if case.sandboxed else (ROOT, None)
    argv = case.setup(tmp)
    before = snapshot(tmp)
    if case.subprocess:
        code, err, out = _in_subprocess(case, argv, cwd, home)
    else:
        code, err, out = _in_process(case, argv, cwd, home)
    after = snapshot(tmp)
    changed = tuple(sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k)))
    return Outcome(code, err, out, changed)


@contextlib.contextmanager
def _inside(cwd: Path, home: Path | None):
    """This process with ``cwd`` as its current directory and, if given, HOME = ``home``; restored after."""
    old_cwd, old_home = os.getcwd(), os.environ.get("HOME")
    os.chdir(cwd)
    if home is not None:
        os.environ["HOME"] = str(home)
    try:
        yield
    finally:
        os.chdir(old_cwd)
        if old_home is None:
            os.environ.pop("HOME", None)
        else:
            os.environ["HOME"] = old_home


def _in_process(case: Case, argv: list[str], cwd: Path, home: Path | None) -> tuple[int, str, str]:
    import importlib

    main = importlib.import_module(CLI_MODULES[case.cli]).main
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out), _inside(cwd, home):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 1
    return code, err.getvalue(), out.getvalue()


def _in_subprocess(case: Case, argv: list[str], cwd: Path, home: Path | None) -> tuple[int, str, str]:
    cmd = [sys.executable, "-m", CLI_MODULES[case.cli], *argv]
    if case.drop_file_privileges and os.geteuid() == 0:
        caps = "-dac_override,-dac_read_search"
        cmd = ["setpriv", f"--bounding-set={caps}", f"--inh-caps={caps}", "--", *cmd]
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1")
    if home is not None:
        env["HOME"] = str(home)
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env, timeout=120)
    return r.returncode, r.stderr, r.stdout


# ---------------------------------------------------------------- builders
def walk_argv(tmp: Path, trajectory: Path | str, *extra: str) -> list[str]:
    return ["--trajectory", str(trajectory), "--out", str(tmp / "out"), "--no-progress", "--no-stats", *extra]


def set_key(data: dict, dotted: str, value) -> None:
    """Set ``a.b.0.c`` in nested dicts/lists (integers index lists, missing mappings are made);
    the value DELETE removes the key instead."""
    *parents, leaf = dotted.split(".")
    node = data
    for k in parents:
        node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
    key = int(leaf) if isinstance(node, list) else leaf
    if value is DELETE:
        del node[key]
    else:
        node[key] = value


def tiny_with(**changes) -> Callable[[Path], list[str]]:
    """Setup: TINY with ``{dotted__key: value}`` set (``__`` for dots; the value DELETE removes the key)."""

    def setup(tmp: Path) -> list[str]:
        data = copy.deepcopy(TINY)
        for k, v in changes.items():
            set_key(data, k.replace("__", "."), v)
        p = tmp / "t.yaml"
        p.write_text(yaml.safe_dump(data), encoding="utf-8")
        return walk_argv(tmp, p)

    return setup


DELETE = object()


def text_file(content: str | bytes, *extra: str, cli: str = "walk") -> Callable[[Path], list[str]]:
    """Setup: a trajectory file with exactly ``content``."""

    def setup(tmp: Path) -> list[str]:
        p = tmp / "t.yaml"
        p.write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
        return walk_argv(tmp, p, *extra) if cli == "walk" else view_argv(tmp, p)

    return setup


def tiny_text() -> str:
    return yaml.safe_dump(TINY)


def view_argv(tmp: Path, trajectory: Path | str, *extra: str) -> list[str]:
    return ["--trajectory", str(trajectory), "--out", str(tmp / "out"), "--headless", *extra]


def walk_args(*extra: str) -> Callable[[Path], list[str]]:
    """Setup: TINY as given, with extra walk arguments."""

    def setup(tmp: Path) -> list[str]:
        p = tmp / "t.yaml"
        p.write_text(tiny_text(), encoding="utf-8")
        return [a.replace("{t}", str(p)).replace("{out}", str(tmp / "out")) for a in extra]

    return setup


@functools.lru_cache(maxsize=1)
def dataset_template() -> Path:
    """A two-frame dataset of TINY, made once per process (stats cases copy it)."""
    from mine_o3d.cli.walk import main

    root = Path(tempfile.mkdtemp(prefix="mine_o3d_bad_inputs_"))
    data = copy.deepcopy(TINY)
    data["trajectory"]["frames"] = 2
    (root / "t.yaml").write_text(yaml.safe_dump(data), encoding="utf-8")
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(walk_argv(root, root / "t.yaml")) == 0
    return root / "out"


def dataset_with(change: Callable[[Path], None]) -> Callable[[Path], list[str]]:
    """Setup: a copy of the template dataset in tmp/data, changed by ``change(data_dir)``."""

    def setup(tmp: Path) -> list[str]:
        data = tmp / "data"
        shutil.copytree(dataset_template(), data)
        change(data)
        return [str(data)]

    return setup


def first(data: Path, pattern: str) -> Path:
    return sorted(data.glob(pattern))[0]


def truncate(path: Path) -> None:
    b = path.read_bytes()
    path.write_bytes(b[: len(b) // 2])


def billion_laughs() -> str:
    """version/tunnel as usual, and ``seed`` the 9^10-element expansion of nested aliases."""
    head = "version: 1\nanchors:\n"
    body = '  l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for k in range(1, 10):
        body += f"  l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 9) + "]\n"
    return head + body + "seed: *l9\n"


def deep_list(depth: int) -> str:
    return "version: 1\nseed: " + "[" * depth + "]" * depth + "\n"


def big_file(tmp: Path) -> list[str]:
    p = tmp / "t.yaml"
    with open(p, "wb") as fh:
        fh.write(tiny_text().encode())
        fh.truncate(50 * 2**20)  # sparse: 50 MB by size, no disk written
    return walk_argv(tmp, p)


def unreadable(tmp: Path) -> list[str]:
    p = tmp / "t.yaml"
    p.write_text(tiny_text(), encoding="utf-8")
    p.chmod(0)
    return walk_argv(tmp, p)


def directory(tmp: Path) -> list[str]:
    (tmp / "dir.yaml").mkdir()
    return walk_argv(tmp, tmp / "dir.yaml")


def view_out_is_file(tmp: Path) -> list[str]:
    p = tmp / "t.yaml"
    p.write_text(tiny_text(), encoding="utf-8")
    (tmp / "out").write_text("keep me\n")
    return view_argv(tmp, p)


def view_frames(n: str) -> Callable[[Path], list[str]]:
    def setup(tmp: Path) -> list[str]:
        p = tmp / "t.yaml"
        p.write_text(tiny_text(), encoding="utf-8")
        return view_argv(tmp, p, "--frames", n)

    return setup


def fifo(tmp: Path) -> list[str]:
    p = tmp / "t.yaml"
    os.mkfifo(p)
    return walk_argv(tmp, p)


def png_of_shape(path: Path, shape: tuple[int, ...]) -> None:
    """Replace the PNG at ``path`` by a valid 16-bit PNG of zeros of another ``shape``."""
    import cv2
    import numpy as np

    assert cv2.imwrite(str(path), np.zeros(shape, np.uint16))


def view_into(prepare: Callable[[Path], str]) -> Callable[[Path], list[str]]:
    """Setup: view of TINY with ``--out`` as ``prepare(tmp)`` returns it."""

    def setup(tmp: Path) -> list[str]:
        p = tmp / "t.yaml"
        p.write_text(tiny_text(), encoding="utf-8")
        return ["--trajectory", str(p), "--out", prepare(tmp), "--headless"]

    return setup


def folder_with_notes(tmp: Path) -> str:
    d = tmp / "v"
    d.mkdir()
    (d / "scene.html").write_text("<html>an older view</html>")
    (d / "notes.txt").write_text("mine")
    return str(d)


def stats_is_a_file(data: Path) -> None:
    (data / "stats").write_text("a file of the user's")


def foreign_manifest(data: Path) -> None:
    (data / "dataset.json").write_text('{"name": "another tool"}')


# ---------------------------------------------------------------- the cases
INF, NAN = float("inf"), float("nan")
FINITE = "finite number"


def C(id, group, setup, message, describe, **kw) -> Case:  # noqa: N802 - reads as a table row
    return Case(id=id, group=group, setup=setup, message=message, describe=describe, **kw)


CASES: list[Case] = [
    # non-finite numbers
    C("inf-depth-scale", "non-finite", tiny_with(camera__depth_scale=INF, outputs__depth=False), "camera.depth_scale: " + "input should be a " + FINITE, "`camera.depth_scale: .inf` with depth off"),
    C("inf-texture-scale", "non-finite", tiny_with(tunnel__texture_scale_m=INF), "tunnel.texture_scale_m", "`tunnel.texture_scale_m: .inf`"),
    C("inf-start-station", "non-finite", tiny_with(trajectory__start_station=INF), "trajectory.start_station", "`trajectory.start_station: .inf`"),
    C("inf-control-point", "non-finite", tiny_with(tunnel__centreline__1__0=INF), "tunnel.centreline[1][0]", "a control point with x = .inf"),
    C("nan-control-point", "non-finite", tiny_with(tunnel__centreline__2__2=NAN), "tunnel.centreline[2][2]", "a control point with z = .nan"),
    C("nan-hfov", "non-finite", tiny_with(camera__hfov_deg=NAN), "camera.hfov_deg", "`camera.hfov_deg: .nan`"),
    C("inf-fps", "non-finite", tiny_with(trajectory__fps=INF), "trajectory.fps", "`trajectory.fps: .inf`"),
    C("nan-damping", "non-finite", tiny_with(trajectory__head__damping=NAN), "trajectory.head.damping", "`trajectory.head.damping: .nan`"),
    C("nan-lighting-range", "non-finite", tiny_with(lighting__ambient=[NAN, 1.0]), "lighting.ambient[0]", "`lighting.ambient: [.nan, 1]`"),
    C("inf-size-range", "non-finite", tiny_with(objects__0__size__length=[10.0, INF]), "objects[0].size.length[1]", "pipe `size.length: [10, .inf]`"),
    C("inf-profile-width", "non-finite", tiny_with(tunnel__profile__width=-INF), "tunnel.profile.width", "`tunnel.profile.width: -.inf`"),
    # size budget
    C("huge-tunnel", "size budget", tiny_with(tunnel__centreline=[[0, 0, 0], [1e12, 0, 0]]), "over the budget of 400000", "two control points 10^12 m apart"),
    C("too-many-triangles", "size budget", tiny_with(tunnel__centreline=[[0, 0, 0], [20000, 0, 0]], tunnel__profile__segments=128), "tunnel.profile.segments", "a 20 km tunnel with 128 arch segments"),
    C("too-many-pixels", "size budget", tiny_with(trajectory__frames=10_000_000, camera__width=640, camera__height=480), "trajectory.frames: 10000000 frames", "10^7 frames of 640×480"),
    C("too-many-rays", "size budget", tiny_with(camera__grid=[8192, 8192]), "camera.grid", "`camera.grid: [8192, "
                                                                                           "8192]`"),
    C("supersampled-rays", "size budget", tiny_with(camera__grid=[2048, 2048], camera__supersample=4), "camera.grid", "a 2048² grid with supersample 4"),
    # placement and lighting against the tunnel
    C("station-outside", "placement", tiny_with(**{"objects__2__placement": {"station": [500.0, 600.0]}}), "objects[2].placement.station: [500, 600] m lies outside the tunnel", "ladder `station: [500, 600]` on a 36 m tunnel"),
    C("pipe-station-outside", "placement", tiny_with(**{"objects__0__placement": {"station": [500.0, 600.0]}}), "objects[0].placement.station", "pipe `station: [500, 600]` on a 36 m tunnel"),
    C("station-negative", "placement", tiny_with(**{"objects__3__placement": {"station": [-50.0, -10.0]}}), "objects[3].placement.station", "motor `station: [-50, -10]`"),
    C("station-reversed", "placement", tiny_with(**{"objects__3__placement": {"station": [20.0, 10.0]}}), "objects[3].placement.station: value error, range must be [min, max]", "motor `station: [20, 10]`"),
    C("lamp-spacing-short", "placement", tiny_with(lighting__lamp_spacing_m=[1.0, 1.5]), "lighting.lamp_spacing_m: maximum spacing 1.5 m is below 2 m", "`lighting.lamp_spacing_m: [1.0, 1.5]`"),
    C("valve-without-pipe", "placement", tiny_with(objects=[{"class": "valve", "count": 1}]), "objects[0].class: valves sit on pipes", "a valve and no pipe"),
    C("walk-past-end", "placement", tiny_with(trajectory__frames=500), "trajectory.frames: 500 "
                                                                       "frames", "500 frames on a 36 m tunnel"),
    C("walkway-too-wide", "placement", tiny_with(tunnel__centreline=[[0, 0, 0], [30, 0, 0]], trajectory__walkway_half_width_m=2.0), "objects[4] #1: could not place a heat_exchanger in 200 tries; 176 failed the rule 'no overlap with the walkway' (±2.015 m either side of the walk's line and 1.92 m high: trajectory.walkway_half_width_m 2 + step.bob_lateral_m 0.015)", "`trajectory.walkway_half_width_m: 2` in a 5 m tunnel"),
    C("walkway-negative", "placement", tiny_with(trajectory__walkway_half_width_m=-0.1), "trajectory.walkway_half_width_m: input should be greater than or equal to 0", "`trajectory.walkway_half_width_m: -0.1`"),
    C("eye-above-roof", "placement", tiny_with(trajectory__eye_height=5.0), "trajectory.eye_height: must be below the tunnel height", "`trajectory.eye_height: 5` in a 4.5 m tunnel"),
    C("offset-outside", "placement", tiny_with(trajectory__lateral_offset=3.0), "trajectory.lateral_offset: must lie within", "`trajectory.lateral_offset: 3` in a 5 m tunnel"),
    # wrong types, ranges and keys, per section
    C("version-missing", "config keys", tiny_with(version=DELETE), "version: required key is missing", "no `version`"),
    C("version-2", "config keys", tiny_with(version=2), "version: this mine_o3d reads version 1; got "
                                                        "2", "`version: 2`"),
    C("version-string", "config keys", tiny_with(version="1"), "version: this mine_o3d reads version "
                                                               "1", "`version: '1'`"),
    C("version-bool", "config keys", tiny_with(version=True), "version: this mine_o3d reads version "
                                                              "1", "`version: true`"),
    C("top-unknown-key", "config keys", tiny_with(scene={}), "scene: unknown key; expected one "
                                                             "of:", "an unknown top-level key `scene`"),
    C("seed-negative", "config keys", tiny_with(seed=-1), "seed: input should be greater than or equal to "
                                                          "0", "`seed: -1`"),
    C("seed-string", "config keys", tiny_with(seed="seven"), "seed: input should be a valid integer", "`seed: seven`"),
    C("variations-zero", "config keys", tiny_with(variations=0), "variations: input should be greater than or equal "
                                                                 "to 1", "`variations: 0`"),
    C("width-string", "config keys", tiny_with(camera__width="wide"), "camera.width: input should be a valid integer; "
                                                                      "got 'wide'", "`camera.width: wide`"),
    C("amodal-without-coco", "config keys", tiny_with(outputs__coco=False, outputs__amodal=True),
      "outputs.amodal: value error, the amodal masks go into the COCO annotations: turn on outputs.coco",
      "`outputs.amodal: true` with `outputs.coco: false`"),
    C("render-engine", "config keys", tiny_with(render__engine="opengl"), "render.engine: input should be 'raycast' "
                                                                         "or 'filament'; got 'opengl'",
      "`render.engine: opengl`"),
    C("render-relief", "non-finite", tiny_with(render__relief=NAN), "render.relief", "`render.relief: .nan`"),
    C("width-zero", "config keys", tiny_with(camera__width=0), "camera.width: input should be greater than or equal "
                                                               "to 1", "`camera.width: 0`"),
    C("height-huge", "config keys", tiny_with(camera__height=9000), "camera.height: input should be less than or "
                                                                    "equal to 8192", "`camera.height: 9000`"),
    C("hfov-200", "config keys", tiny_with(camera__hfov_deg=200), "camera.hfov_deg: input should be less than or "
                                                                  "equal to 170", "`camera.hfov_deg: 200`"),
    C("supersample-9", "config keys", tiny_with(camera__supersample=9), "camera.supersample", "`camera.supersample: "
                                                                                              "9`"),
    C("grid-one-number", "config keys", tiny_with(camera__grid=[10]), "camera.grid", "`camera.grid: [10]`"),
    C("grid-zero", "config keys", tiny_with(camera__grid=[0, 10]), "camera.grid[0]", "`camera.grid: [0, 10]`"),
    C("depth-negative", "config keys", tiny_with(camera__max_depth_m=-1), "camera.max_depth_m: input should be "
                                                                          "greater than 0", "`camera.max_depth_m: -1`"),
    C("depth-uint16", "config keys", tiny_with(camera__max_depth_m=100), "camera.max_depth_m: max_depth_m × depth_scale = 100000", "`camera.max_depth_m: 100` at 1000 units/m"),
    C("camera-unknown-key", "config keys", tiny_with(camera__fisheye=True), "camera.fisheye: unknown key; expected one of: depth_scale", "`camera.fisheye: true`"),
    C("distortion-folds", "config keys", tiny_with(camera__distortion=[-0.6, 0, 0, 0, 0]), "camera.distortion: [-0.6, 0.0, 0.0, 0.0, 0.0]: no ray reaches image point", "barrel `camera.distortion: [-0.6, 0, 0, 0, 0]` at 90°: the model folds over"),
    C("distortion-tangential-folds", "config keys", tiny_with(camera__distortion=[0, 0, 0.3, 0, 0]), "camera.distortion: [0.0, 0.0, 0.3, 0.0, 0.0]: no ray reaches image point", "tangential `camera.distortion: [0, 0, 0.3, 0, 0]`"),
    C("distortion-four-numbers", "config keys", tiny_with(camera__distortion=[-0.1, 0.01, 0, 0]), "camera.distortion: list should have at least 5 items", "`camera.distortion: [-0.1, 0.01, 0, 0]` (k3 left out)"),
    C("distortion-nan", "non-finite", tiny_with(camera__distortion=[NAN, 0, 0, 0, 0]), "camera.distortion[0]: input should be a " + FINITE, "`camera.distortion: [.nan, 0, 0, 0, 0]`"),
    C("distortion-huge", "config keys", tiny_with(camera__distortion=[1000, 0, 0, 0, 0]), "camera.distortion[0]: input should be less than or equal to 100", "`camera.distortion: [1000, 0, 0, 0, 0]`"),
    C("distortion-wide-render", "size budget", tiny_with(camera__width=4096, camera__height=3072, camera__distortion=[2, 0, 0, 0, 0], outputs__rgb=True, render__engine="filament"), "camera.distortion: [2.0, 0.0, 0.0, 0.0, 0.0]: the RGB would be remapped from a 8813×7472", "a 4096×3072 RGB camera drawn by Filament with `camera.distortion: [2, 0, 0, 0, 0]`"),
    C("tunnel-missing", "config keys", tiny_with(tunnel=DELETE), "tunnel: required key is missing", "no `tunnel`"),
    C("one-control-point", "config keys", tiny_with(tunnel__centreline=[[0, 0, 0]]), "tunnel.centreline: list should have at least 2 items", "one control point"),
    C("control-point-2d", "config keys", tiny_with(tunnel__centreline=[[0, 0], [10, 0]]), "tunnel.centreline[0]: list should have at least 3 items", "control points `[x, y]`"),
    C("control-points-same", "config keys", tiny_with(tunnel__centreline=[[1, 1, 0], [1, 1, 0]]), "tunnel.centreline: needs at least 2 distinct control points", "two identical control points"),
    C("profile-shape", "config keys", tiny_with(tunnel__profile__shape="round"), "tunnel.profile.shape: input should be 'arched' or 'rectangular'", "`shape: round`"),
    C("profile-narrow", "config keys", tiny_with(tunnel__profile__width=0.5), "tunnel.profile.width: input should be greater than or equal to 1", "`profile.width: 0.5`"),
    C("wall-above-roof", "config keys", tiny_with(tunnel__profile__wall_height=5.0), "tunnel.profile.wall_height: must be below height", "`wall_height: 5` under a 4.5 m roof"),
    C("wall-height-rectangular", "config keys", tiny_with(tunnel__profile__shape="rectangular"), "tunnel.profile.wall_height: only applies to shape: arched", "`wall_height` on a rectangular profile"),
    C("spacing-zero", "config keys", tiny_with(tunnel__sample_spacing=0), "tunnel.sample_spacing: input should be greater than or equal to 0.01", "`sample_spacing: 0`"),
    C("object-class", "config keys", tiny_with(objects__0__class="conveyor"), "objects[0].class: "
                                                                              "unknown class 'conveyor'", "`class: conveyor`"),
    C("object-no-class", "config keys", tiny_with(objects__1__class=DELETE), "objects[1]", "an object without `class`"),
    C("objects-mapping", "config keys", tiny_with(objects={"class": "pipe"}), "objects: input should be a valid "
                                                                              "list", "`objects:` a mapping"),
    C("count-negative", "config keys", tiny_with(objects__0__count=-1), "objects[0].count: input should be greater "
                                                                        "than or equal to 0", "`count: -1`"),
    C("size-reversed", "config keys", tiny_with(objects__0__size__diameter=[0.3, 0.1]), "objects[0].size.diameter: value error, range must be [min, max]", "`diameter: [0.3, 0.1]`"),
    C("size-one-bound", "config keys", tiny_with(objects__0__size__length=[10]), "objects[0].size.length: list should have at least 2 items", "`length: [10]`"),
    C("side-up", "config keys", tiny_with(**{"objects__2__placement": {"side": "up"}}), "objects[2].placement.side: input should be 'left', 'right' or 'either'; got 'up'", "`side: up`"),
    C("placement-typo", "config keys", tiny_with(**{"objects__2__placement": {"sid": "left"}}), "objects[2].placement.sid: unknown key; expected one of: clearance", "`placement: {sid: left}`"),
    C("pass-through-2", "config keys", tiny_with(**{"objects__0__placement": {"pass_through": 2}}), "objects[0].placement.pass_through", "`pass_through: 2`"),
    C("frames-zero", "config keys", tiny_with(trajectory__frames=0), "trajectory.frames: input should be greater than "
                                                                     "or equal to 1", "`trajectory.frames: 0`"),
    C("trajectory-typo", "config keys", tiny_with(trajectory__speed=3), "trajectory.speed: unknown "
                                                                        "key", "`trajectory.speed: 3`"),
    C("step-fast", "config keys", tiny_with(trajectory__step={"frequency_hz": 9}), "trajectory.step.frequency_hz", "`step.frequency_hz: 9`"),
    C("kelvin-reversed", "config keys", tiny_with(lighting__lamp_kelvin=[6000.0, 2700.0]), "lighting.lamp_kelvin: value error, range must be [min, max]", "`lamp_kelvin: [6000, 2700]`"),
    C("dim-probability", "config keys", tiny_with(lighting__dim_probability=1.5), "lighting.dim_probability", "`dim_probability: 1.5`"),
    C("coverage-needs-supersample", "config keys", tiny_with(outputs__coverage=True), "outputs.coverage: needs camera.supersample > 1", "`outputs.coverage: true` with supersample 1"),
    C("jpeg-quality-101", "config keys", tiny_with(outputs__jpeg_quality=101), "outputs.jpeg_quality: input should be less than or equal to 100", "`jpeg_quality: 101`"),
    C("read-noise-needs-full-well", "config keys", tiny_with(camera__sensor={"read_noise_e": 3.0}), "camera.sensor.read_noise_e: needs camera.sensor.full_well_e > 0", "`camera.sensor.read_noise_e: 3` without full_well_e"),
    C("white-balance-zero", "config keys", tiny_with(camera__sensor={"white_balance": [1.0, 0.0, 1.0]}), "camera.sensor.white_balance[1]: input should be greater than 0", "`white_balance: [1, 0, 1]`"),
    C("haze-negative", "config keys", tiny_with(camera__haze={"density_per_m": -0.1}), "camera.haze.density_per_m: input should be greater than or equal to 0", "`haze.density_per_m: -0.1`"),
    C("png-compression-9", "config keys", tiny_with(outputs__png_compression=9), "outputs.png_compression", "`png_compression: 9`"),
    C("rgb-yes-string", "config keys", tiny_with(outputs__rgb="yes"), "outputs.rgb: input should be a valid "
                                                                      "boolean", "`outputs.rgb: 'yes'`"),
    C("outputs-typo", "config keys", tiny_with(outputs__jpeg=True), "outputs.jpeg: unknown "
                                                                    "key", "`outputs.jpeg: true`"),
    # the YAML file itself
    C("empty-file", "yaml file", text_file(""), "(top level): the file is empty", "an empty file"),
    C("top-level-list", "yaml file", text_file("- 1\n- 2\n"), "(top level): expected a mapping of keys, got "
                                                              "list", "a list at top level"),
    C("top-level-scalar", "yaml file", text_file("hello\n"), "(top level): expected a mapping of keys, got "
                                                             "str", "a bare word"),
    C("syntax-error", "yaml file", text_file("version: 1\ncamera: "
                                             "[unclosed\n"), "YAML syntax error", "an unclosed `[`"),
    C("python-tag", "yaml file", text_file("version: 1\nseed: !!python/object/apply:os.system ['true']\n"), "could not determine a constructor", "`!!python/object/apply:os.system`"),
    C("billion-laughs", "yaml file", text_file(billion_laughs()), "expands to more than 200000 "
                                                                  "nodes", "a \"billion laughs\" alias bomb"),
    C("deep-nesting", "yaml file", text_file(deep_list(10_000)), "nesting deeper than 64 "
                                                                 "levels", "a 10,000-deep nested list"),
    C("huge-file", "yaml file", big_file, "larger than a trajectory file may be", "a 50 MB file"),
    C("duplicate-block", "yaml file", text_file(tiny_text() + "camera: {width: 64}\n"), "duplicate key 'camera' (first at line", "two `camera:` blocks"),
    C("duplicate-nested", "yaml file", text_file("version: 1\ncamera:\n  width: 64\n  width: 32\n"), ":4: duplicate key 'width' (first at line 3)", "`width` twice in `camera`"),
    C("latin-1", "yaml file", text_file("version: 1\n# "
                                        "caf\xe9\n".encode("latin-1")), "not a UTF-8 text file", "a Latin-1 file"),
    C("binary", "yaml file", text_file(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe"), "not a UTF-8 text file", "a PNG given as the trajectory"),
    C("nul-byte", "yaml file", text_file("version: 1\x00\n"), "YAML error: unacceptable "
                                                              "character", "a NUL byte in UTF-8 text"),
    C("directory", "yaml file", directory, "is a directory", "a directory as --trajectory"),
    C("missing-file", "yaml file", lambda tmp: walk_argv(tmp, tmp / "nope.yaml"), "no such file", "a path that does "
                                                                                                  "not exist"),
    C("unreadable", "yaml file", unreadable, "permission denied", "a file with mode 000, read without root's override", subprocess=True, drop_file_privileges=True),
    # command-line arguments
    C("frames-arg-zero", "walk arguments", walk_args("--trajectory", "{t}", "--out", "{out}", "--frames", "0"), "argument --frames: expected an integer >= 1, got '0'", "`--frames 0`"),
    C("frames-arg-negative", "walk arguments", walk_args("--trajectory", "{t}", "--out", "{out}", "--frames", "-3"), "argument --frames", "`--frames -3`"),
    C("frames-arg-word", "walk arguments", walk_args("--trajectory", "{t}", "--out", "{out}", "--frames", "many"), "argument --frames", "`--frames many`"),
    C("seed-arg-negative", "walk arguments", walk_args("--trajectory", "{t}", "--out", "{out}", "--seed", "-1"), "argument --seed: expected an integer from 0 to 2^63-1", "`--seed -1`"),
    C("seed-arg-huge", "walk arguments", walk_args("--trajectory", "{t}", "--out", "{out}", "--seed", str(2**63)), "argument --seed", "`--seed 2^63`"),
    C("no-trajectory", "walk arguments", walk_args("--out", "{out}"), "the following arguments are required: "
                                                                      "--trajectory", "no --trajectory"),
    C("unknown-option", "walk arguments", walk_args("--trajectory", "{t}", "--out", "{out}", "--fast"), "unrecognized arguments: --fast", "`--fast`"),
    C("workers-zero", "walk arguments", walk_args("--trajectory", "{t}", "--out", "{out}", "--workers", "0"), "argument --workers", "`--workers 0`"),
    C("override-into-list", "walk arguments", text_file(tiny_text().replace("trajectory:", "trajectory_old:") + "trajectory: [1, 2]\n", "--frames", "3"), "trajectory.frames: cannot override inside a non-mapping", "--frames with `trajectory:` a list"),
    # view
    C("view-out-is-file", "view", view_out_is_file, "--out is an existing file", "`--out` names a regular "
                                                                                 "file", cli="view"),
    C("view-frames-zero", "view", view_frames("0"), "argument --frames: expected an integer >= "
                                                    "1", "`--frames 0`", cli="view"),
    C("view-frames-negative", "view", view_frames("-2"), "argument --frames", "`--frames -2`", cli="view"),
    C("view-missing-file", "view", lambda tmp: view_argv(tmp, tmp / "nope.yaml"), "no such file", "a trajectory that does not exist", cli="view"),
    C("view-bad-config", "view", text_file("version: 1\ntunnel: {}\n", cli="view"), "tunnel.centreline: required key is missing", "a tunnel without a centreline", cli="view"),
    # stats on a damaged or foreign dataset
    C("stats-not-dataset", "stats", lambda tmp: [str(tmp)], "not a mine_o3d dataset (no dataset.json written by mine_o3d)", "a directory that is not a dataset", cli="stats"),
    C("stats-missing", "stats", lambda tmp: [str(tmp / "nope")], "not a mine_o3d dataset", "a path that does not "
                                                                                           "exist", cli="stats"),
    C("stats-truncated-json", "stats", dataset_with(lambda d: truncate(d / "annotations" / "instances.json")), "instances.json: cannot be read as JSON", "a truncated instances.json", cli="stats"),
    C("stats-corrupt-depth", "stats", dataset_with(lambda d: truncate(first(d, "scenes/*/depth/*.png"))), "cannot be decoded as a PNG", "a depth PNG cut in half", cli="stats"),
    C("stats-corrupt-labels", "stats", dataset_with(lambda d: first(d, "scenes/*/labels/*.png").write_bytes(b"not a png")), "cannot be decoded as a PNG", "a label PNG replaced by text", cli="stats"),
    C("stats-corrupt-camera", "stats", dataset_with(lambda d: first(d, "scenes/*/camera.json").write_text("{")), "camera.json: cannot be read as JSON", "a corrupt camera.json", cli="stats"),
    C("stats-corrupt-groundtruth", "stats", dataset_with(lambda d: first(d, "scenes/*/groundtruth.txt").write_text("1 2 x\n")), "groundtruth.txt: not a TUM trajectory", "a corrupt groundtruth.txt", cli="stats"),
    C("stats-no-coco", "stats", dataset_with(lambda d: (d / "annotations" / "instances.json").unlink()), "instances.json: not found", "a dataset without instances.json", cli="stats"),
]


# ---------------------------------------------------------------- the output directory
def out_case(prepare: Callable[[Path], str], *extra: str) -> Callable[[Path], list[str]]:
    """Setup: TINY in tmp/t.yaml and ``--out`` as ``prepare(tmp)`` returns it (after making what it needs)."""

    def setup(tmp: Path) -> list[str]:
        p = tmp / "t.yaml"
        p.write_text(tiny_text(), encoding="utf-8")
        return ["--trajectory", str(p), "--out", prepare(tmp), "--no-progress", "--no-stats", *extra]

    return setup


def user_files(tmp: Path) -> str:
    d = tmp / "thesis"
    (d / "sub").mkdir(parents=True)
    (d / "thesis.tex").write_text("\\documentclass{book}\n")
    (d / "sub" / "data.csv").write_text("a,b\n1,2\n")
    return str(d)


OUR_MANIFEST = ('{"mine_o3d": "0.1.0", "config": {}, "counts": {}, '
                '"files": ["dataset.json", "scenes/scene_000/labels/000000.png"]}')


def dataset_holding(extra: str, manifest: str = OUR_MANIFEST) -> Callable[[Path], str]:
    """A directory that looks like a dataset (``manifest`` as its dataset.json) and also holds ``extra``."""

    def prepare(tmp: Path) -> str:
        d = tmp / "ds"
        (d / "scenes" / "scene_000" / "labels").mkdir(parents=True)
        (d / "dataset.json").write_text(manifest)
        (d / "scenes" / "scene_000" / "labels" / "000000.png").write_bytes(b"png")
        if extra:
            (d / extra).parent.mkdir(parents=True, exist_ok=True)
            (d / extra).write_text("mine")
        return str(d)

    return prepare


def partial_run(marker: str | None) -> Callable[[Path], str]:
    """``tmp/out`` never finished: its staging directory holds a frame and ``run.json`` = ``marker``."""

    def prepare(tmp: Path) -> str:
        part = tmp / ".out.partial"
        (part / "scenes" / "scene_000" / "labels").mkdir(parents=True)
        (part / "scenes" / "scene_000" / "labels" / "000000.png").write_bytes(b"png")
        if marker is not None:
            (part / "run.json").write_text(marker)
        return str(tmp / "out")

    return prepare


def a_file(tmp: Path) -> str:
    (tmp / "file.txt").write_text("x")
    return str(tmp / "file.txt")


OTHER_RUN = '{"mine_o3d": "0.1.0", "config_key": "0000000000000000", "config": {"seed": 99}}'

CASES += [
    C("out-not-a-dataset", "output directory", out_case(user_files, "--overwrite"), "not replaced: it is not a mine_o3d dataset", "`--overwrite` on a folder with thesis.tex and sub/data.csv"),
    C("out-not-empty", "output directory", out_case(user_files), "directory is not empty; pass --overwrite", "a non-empty folder without `--overwrite`"),
    C("out-dataset-with-user-file", "output directory", out_case(dataset_holding("scenes/scene_000/notes.txt"), "--overwrite"), "scenes/scene_000/notes.txt, which mine_o3d did not write", "`--overwrite` on a dataset that also holds a file of the user's"),
    C("out-dataset-with-user-folder", "output directory", out_case(dataset_holding("mine/keep.txt"), "--overwrite"), "it holds mine/", "`--overwrite` on a dataset with a folder of the user's"),
    C("out-foreign-manifest", "output directory", out_case(dataset_holding("", '{"name": "other tool"}'), "--overwrite"), "not a mine_o3d dataset", "`--overwrite` on a folder whose dataset.json another tool wrote"),
    C("out-root", "output directory", out_case(lambda tmp: "/", "--overwrite"), "is the root directory", "`--out / --overwrite`"),
    C("out-home", "output directory", out_case(lambda tmp: "~", "--overwrite"), "is the home directory", "`--out ~ --overwrite` (HOME = TMP/home)", sandboxed=True),
    C("out-cwd", "output directory", out_case(lambda tmp: ".", "--overwrite"), "is the current directory or one of its parents", "`--out . --overwrite` (run in TMP/here)", sandboxed=True),
    C("out-parent-of-cwd", "output directory", out_case(lambda tmp: "..", "--overwrite"), "is the current directory or one of its parents", "`--out .. --overwrite` (run in TMP/here)", sandboxed=True),
    C("out-holds-trajectory", "output directory", out_case(lambda tmp: str(tmp), "--overwrite"), "t.yaml; mine_o3d never writes over it", "`--out` the folder that holds the trajectory file"),
    C("out-is-a-file", "output directory", out_case(a_file), "exists and is not a directory", "`--out` a regular file"),
    C("out-under-a-file", "output directory", out_case(lambda tmp: a_file(tmp) + "/out"), "a part of the path is a file", "`--out` inside a regular file"),
    C("out-name-too-long", "output directory", out_case(lambda tmp: str(tmp / ("n" * 250))), "the name is too long", "`--out` with a 250-byte name"),
    C("out-empty", "output directory", out_case(lambda tmp: ""), "--out is empty", '`--out ""`'),
    C("resume-other-run", "output directory", out_case(partial_run(OTHER_RUN), "--resume"), "--resume: the interrupted run differs from this one", "`--resume` into a partial run of another config and seed"),
    C("partial-not-a-run", "output directory", out_case(partial_run(None)), "holds files that are not a mine_o3d run in progress", "a `.out.partial` folder that no run marked as its own"),
    C("workers-too-many", "output directory", out_case(lambda tmp: str(tmp / "out"), "--workers", "999"), "--workers 999: at most", "`--workers 999`"),
    C("backend-unknown", "walk arguments", out_case(lambda tmp: str(tmp / "out"), "--backend", "spark"), "argument --backend: invalid choice", "`--backend spark`"),
]

EACH_BOUND = "value error, each bound must lie in"
CASES += [
    # sizes, spacings and distances that build nothing, divide by zero or never end
    C("rung-spacing-zero", "sizes", tiny_with(objects__2__size__rung_spacing=[0.0, 0.0]), "objects[2].size.rung_spacing: " + EACH_BOUND + " [0.1, 40]", "ladder `rung_spacing: [0, 0]`"),
    C("flange-spacing-zero", "sizes", tiny_with(objects__0__size__flange_spacing=[0.0, 0.0]), "objects[0].size.flange_spacing: " + EACH_BOUND + " [0.5,", "pipe `flange_spacing: [0, 0]`"),
    C("flange-spacing-tiny", "sizes", tiny_with(objects__0__size__flange_spacing=[1e-5, 1e-5]), "objects[0].size.flange_spacing", "pipe `flange_spacing: [1e-5, 1e-5]`"),
    C("rung-spacing-tiny", "sizes", tiny_with(objects__2__size__rung_spacing=[1e-5, 1e-5]), "objects[2].size.rung_spacing", "ladder `rung_spacing: [1e-5, 1e-5]`"),
    C("pipe-diameter-negative", "sizes", tiny_with(objects__0__size__diameter=[-0.3, -0.1]), "objects[0].size.diameter: " + EACH_BOUND + " [0.001, 40]", "pipe `diameter: [-0.3, -0.1]`"),
    C("motor-length-zero", "sizes", tiny_with(objects__3__size__length=[0.0, 0.0]), "objects[3].size.length: " + EACH_BOUND, "motor `length: [0, 0]`"),
    C("wall-gap-negative", "sizes", tiny_with(**{"objects__4__placement": {"wall_gap": [-1.0, 0.2]}}), "objects[4].placement.wall_gap: " + EACH_BOUND, "exchanger `wall_gap: [-1, 0.2]`"),
    C("pipe-height-zero", "sizes", tiny_with(**{"objects__0__placement": {"height": [0.0, 0.0]}}), "objects[0].placement.height: " + EACH_BOUND, "pipe `placement.height: [0, 0]`"),
    C("cull-segment-tiny", "sizes", tiny_with(tunnel__cull_segment_m=1e-7), "tunnel.cull_segment_m: input should be greater than or equal to 1", "`tunnel.cull_segment_m: 1e-7`"),
    C("depth-scale-tiny", "sizes", tiny_with(camera__depth_scale=1e-300), "camera.depth_scale: input should be greater than or equal to 1", "`camera.depth_scale: 1e-300`"),
    C("kelvin-negative", "sizes", tiny_with(lighting__lamp_kelvin=[-6000.0, 2700.0]), "lighting.lamp_kelvin: " + EACH_BOUND + " [1000, 40000]", "`lamp_kelvin: [-6000, 2700]`"),
    C("intensity-negative", "sizes", tiny_with(lighting__lamp_intensity=[-1e7, 1e7]), "lighting.lamp_intensity: " + EACH_BOUND, "`lamp_intensity: [-1e7, 1e7]`"),
    C("ambient-negative", "sizes", tiny_with(lighting__ambient=[-4e4, -1e4]), "lighting.ambient: " + EACH_BOUND, "`ambient: [-4e4, -1e4]`"),
    C("lamp-spacing-zero", "sizes", tiny_with(lighting__lamp_spacing_m=[0.0, 26.0]), "lighting.lamp_spacing_m: " + EACH_BOUND, "`lamp_spacing_m: [0, 26]`"),
    # the size budget counts what the run writes and builds
    C("huge-image-tiny-grid", "size budget", tiny_with(camera__width=8192, camera__height=8192, camera__grid=[1, 1], trajectory__frames=10_000_000), "trajectory.frames: 10000000 frames × 1 variations × 8192×8192 pixels", "an 8192² image on a 1×1 grid, 10^7 frames"),
    C("many-variations", "size budget", tiny_with(variations=100_000, trajectory__frames=1), "variations: 100000 variations", "`variations: 100000` (one scene build each)"),
    C("clutter-over-budget", "size budget", tiny_with(clutter=[{"kind": "rock_bolts", "count": 5000}]), "clutter: the clutter would have up to 1.1e+06 parts", "5000 rock-bolt panels (over the object-parts budget)"),
    C("long-pipes", "size budget", tiny_with(tunnel__centreline=[[0, 0, 0], [90_000, 0, 0]], trajectory__frames=1, objects__0__count=1000, objects__0__size__length=[10.0, 1e5]), "objects: the objects would have up to", "1000 pipes up to 100 km long in a 90 km tunnel"),
    # outputs that COCO cannot name a file for
    C("coco-without-images", "outputs", tiny_with(outputs={"rgb": False, "panoptic": False, "labels": False, "depth": False, "coco": True}), "outputs.coco: COCO images[*].file_name must name a file", "`coco: true` with rgb, panoptic, labels and depth off"),
    C("coco-at-grid-size", "outputs", tiny_with(camera__grid=[64, 48], outputs={"panoptic": False}), "outputs.coco: with rgb and panoptic off, images[*].file_name names the label or depth map", "`coco: true`, rgb and panoptic off, a 64×48 grid on a 128×96 image"),
    # the YAML file itself
    C("fifo", "yaml file", fifo, "not a regular file", "a FIFO as --trajectory"),
    C("dev-null", "yaml file", lambda tmp: walk_argv(tmp, "/dev/null"), "not a regular file", "`--trajectory /dev/null`"),
    # stats on a damaged or foreign dataset
    C("stats-coco-list", "stats", dataset_with(lambda d: (d / "annotations" / "instances.json").write_text("[]")), "instances.json: not COCO instances", "`instances.json` = `[]`", cli="stats"),
    C("stats-coco-bad-annotation", "stats", dataset_with(lambda d: (d / "annotations" / "instances.json").write_text('{"images": [{"id": 1}], "annotations": [{"id": 1}]}')), "instances.json: annotations[0] is not an annotation", "an annotation without image_id or category_id", cli="stats"),
    C("stats-labels-2x2", "stats", dataset_with(lambda d: png_of_shape(first(d, "scenes/*/labels/*.png"), (2, 2))), "2×2 pixels, but camera.json's grid is 128×96", "a 2×2 label PNG", cli="stats"),
    C("stats-depth-shape", "stats", dataset_with(lambda d: png_of_shape(first(d, "scenes/*/depth/*.png"), (96, 127))), "127×96 pixels, but camera.json's grid is 128×96", "a depth PNG one column short", cli="stats"),
    C("stats-dir-is-a-file", "stats", dataset_with(stats_is_a_file), "stats: exists and is not a directory", "`OUT/stats` a regular file", cli="stats"),
    C("stats-foreign-manifest", "stats", dataset_with(foreign_manifest), "not a mine_o3d dataset", "a `dataset.json` another tool wrote", cli="stats"),
    # view's output directory
    C("view-out-not-empty", "view", view_into(folder_with_notes), "--out holds notes.txt, which view did not write", "`--out` a folder with notes.txt and an older scene.html", cli="view"),
    C("view-out-under-file", "view", view_into(lambda tmp: a_file(tmp) + "/v"), "is a file, not a directory", "`--out afile/v`", cli="view"),
    C("view-out-home", "view", view_into(lambda tmp: str(tmp / "home")), "--out holds keep.txt", "`--out` the home directory (HOME = TMP/home)", cli="view", sandboxed=True),
]

# ---------------------------------------------------------------- asset files
def asset_case(file_text: str | bytes | None, file: str = "thing.obj", write_as: str = "thing.obj",
               **entry) -> Callable[[Path], list[str]]:
    """Setup: a catalogue with one asset (``file``; ``write_as`` holds ``file_text`` unless None) of an added
    class, and a trajectory that places one."""

    def setup(tmp: Path) -> list[str]:
        if file_text is not None:
            data = file_text if isinstance(file_text, bytes) else file_text.encode("utf-8")
            (tmp / write_as).write_bytes(data)
        e = dict({"name": "thing", "file": file, "class": "thing"}, **entry)
        (tmp / "cat.yaml").write_text(yaml.safe_dump({"version": 1, "assets": [e]}), encoding="utf-8")
        data = copy.deepcopy(TINY)
        data.update(catalogues=["cat.yaml"], classes=[{"name": "thing", "color": [1, 2, 3]}])
        data["objects"].append({"class": "thing", "count": 1})
        p = tmp / "t.yaml"
        p.write_text(yaml.safe_dump(data), encoding="utf-8")
        return walk_argv(tmp, p)

    return setup


CUBE_MM = "".join(f"v {x} {y} {z}\n" for x in (0, 500) for y in (0, 500) for z in (0, 500)) + \
    "f 1 2 4\nf 1 4 3\nf 5 7 8\nf 5 8 6\nf 1 5 6\nf 1 6 2\nf 3 4 8\nf 3 8 7\nf 1 3 7\nf 1 7 5\nf 2 6 8\nf 2 8 4\n"



def glb_cube(uri: str | None = None) -> bytes:
    """CUBE_MM as a binary glTF (positions and indices in its BIN chunk, or in ``uri``'s file when given)."""
    import json
    import struct

    v = [[x, y, z] for x in (0, 500) for y in (0, 500) for z in (0, 500)]
    f = [[int(i) - 1 for i in line.split()[1:]] for line in CUBE_MM.splitlines() if line.startswith("f ")]
    data = struct.pack(f"<{3 * len(v)}f", *sum(v, [])) + struct.pack(f"<{3 * len(f)}I", *sum(f, []))
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [dict({"byteLength": len(data)}, **({"uri": uri} if uri else {}))],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 96}, {"buffer": 0, "byteOffset": 96,
                                                                              "byteLength": len(data) - 96}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [0, 0, 0],
                          "max": [500, 500, 500]}, {"bufferView": 1, "componentType": 5125, "count": 36,
                                                    "type": "SCALAR"}]}
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + (b"" if uri else struct.pack("<II", len(data), 0x004E4942)
                                                         + data)
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def obj_with_mtl(mtllib: str, mtl_text: str) -> Callable[[Path], list[str]]:
    """Setup: asset_case's, the OBJ naming ``mtllib`` and thing.mtl holding ``mtl_text``."""
    inner = asset_case(f"mtllib {mtllib}\n" + CUBE_MM, units="mm")

    def setup(tmp: Path) -> list[str]:
        (tmp / "thing.mtl").write_text(mtl_text, encoding="utf-8")
        return inner(tmp)

    return setup


# a PLY face naming vertex 500000000 of 3: Open3D's reader segfaults on it
PLY_BAD_FACE = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n500 0 0\n0 500 0\n"
                "3 0 1 500000000\n")

CASES += [
    C("asset-ply-crash", "asset files", asset_case(PLY_BAD_FACE, "thing.ply", "thing.ply", units="mm"), "cat.yaml assets[0] (thing): Open3D's reader crashed on this file (SIGSEGV)", "a PLY whose face names a vertex that does not exist (Open3D's reader segfaults)"),
    C("asset-glb-truncated", "asset files", asset_case(glb_cube()[:300], "thing.glb", "thing.glb", units="mm"), "assets[0] (thing): no triangles could be read", "a binary glTF cut short"),
    C("asset-gltf-truncated", "asset files", asset_case(glb_cube()[20:200], "thing.gltf", "thing.gltf", units="mm"), "no triangles could be read", "a glTF whose JSON is cut short"),
    C("asset-gltf-uri-escape", "asset files", asset_case(glb_cube("../cube.bin"), "thing.glb", "thing.glb", units="mm"), "uri '../cube.bin': '../cube.bin' resolves to", "a glTF whose buffer is `../cube.bin`"),
    C("asset-obj-mtllib-escape", "asset files", obj_with_mtl("../thing.mtl", "newmtl m\n"), "mtllib '../thing.mtl': '../thing.mtl' resolves to", "an OBJ whose `mtllib` is `../thing.mtl`"),
    C("asset-mtl-map-escape", "asset files", obj_with_mtl("thing.mtl", "newmtl m\nmap_Kd -s 1 1 1 /etc/rock.png\n"), "thing.mtl: map_kd '/etc/rock.png': '/etc/rock.png' is an absolute path", "an MTL whose `map_Kd` is `/etc/rock.png`"),
    C("asset-dotdot", "asset files", asset_case(CUBE_MM, "../thing.obj", units="mm"), "outside the folders assets may come from", "an asset `file: ../thing.obj`"),
    C("asset-absolute", "asset files", asset_case(CUBE_MM, "/etc/thing.obj", units="mm"), "is an absolute path", "an asset `file: /etc/thing.obj`"),
    C("asset-missing", "asset files", asset_case(None, units="mm"), "no such file", "an asset file that does not exist"),
    C("asset-not-a-mesh", "asset files", asset_case("hello\n"), "no triangles could be read", "an asset file that is not a mesh"),
    C("asset-nan", "asset files", asset_case(CUBE_MM.replace("v 0 0 0", "v nan 0 0"), units="mm"), "vertices are NaN or Inf", "an OBJ with a NaN vertex"),
    C("asset-units", "asset files", asset_case(CUBE_MM), "likely in mm", "a millimetre OBJ read as metres (500 m)"),
    C("asset-size-reversed", "asset files", asset_case(CUBE_MM, units="mm", size=[0.7, 0.5]), "cat.yaml: assets[0].size: value error, range must be [min, max] with min <= max, got [0.7, 0.5]; swap the two values", "an asset `size: [0.7, 0.5]`"),
    C("asset-scale-reversed", "asset files", asset_case(CUBE_MM, units="mm", scale=[1.2, 0.8]), "cat.yaml: assets[0].scale: value error, range must be [min, max]", "an asset `scale: [1.2, 0.8]`"),
    C("asset-units-stl", "asset files", asset_case(stl_box((82.0, 40.0, 30.0)), "thing.stl", "thing.stl", units="m", size=[0.06, 0.1]), "likely in mm (then 0.082 m, nearest its size [0.06, 0.1] m): set units: mm; also plausible: cm (0.82 m), inch (2.08 m)", "an 82 mm STL read as metres (82 m), with `size: [0.06, 0.1]`"),
    C("asset-budget", "asset files", asset_case(CUBE_MM, units="mm", max_triangles=4, over_budget="refuse"), "12 triangles exceed max_triangles = 4", "a mesh over its triangle budget with `over_budget: refuse`"),
    C("asset-unknown-name", "asset files", tiny_with(objects__5__assets={"no_such_pump": 1}), "objects[5].assets.no_such_pump: no asset 'no_such_pump'", "`assets: {no_such_pump: 1}`"),
    C("asset-catalogue-escape", "asset files", tiny_with(catalogues=["../../cat.yaml"]), "catalogues[0]: '../../cat.yaml' resolves to", "`catalogues: [../../cat.yaml]`"),
    C("builtin-classes-unknown", "asset files", tiny_with(builtin_classes=["rail"]), "builtin_classes: value error, use all, none or a list of built-in classes", "`builtin_classes: [rail]`"),
    C("builtin-classes-left-out", "asset files", tiny_with(builtin_classes=["pipe"]), "objects[1].class: 'valve' is not among builtin_classes (pipe); add it there", "`builtin_classes: [pipe]` with valves placed"),
    C("class-builtin-name", "asset files", tiny_with(classes=[{"name": "pipe", "color": [1, 2, 3]}]), "classes[0].name: 'pipe' is a built-in class", "an added class named `pipe`"),
]


def map_case(change: Callable[[Path], None] | None, *extra: str, out: str | None = "map") -> Callable[[Path], list[str]]:
    """Setup: a copy of the template dataset in tmp/data (changed by ``change``), mapped into tmp/<out>."""

    def setup(tmp: Path) -> list[str]:
        argv = dataset_with(change or (lambda d: None))(tmp)
        return argv + (["--out", str(tmp / out)] if out else []) + ["--no-progress", *extra]

    return setup


def earlier_map(tmp: Path) -> list[str]:
    argv = map_case(None)(tmp)
    (tmp / "map").mkdir()
    (tmp / "map" / "metrics.json").write_text("{}")
    return argv


def map_into_dataset(where: str, link: bool = False) -> Callable[[Path], list[str]]:
    """Setup: a copy of the template dataset in tmp/data, mapped into tmp/data/<where> (through a link to the
    dataset, tmp/link, if ``link``)."""

    def setup(tmp: Path) -> list[str]:
        argv = dataset_with(lambda d: None)(tmp)
        if link:
            (tmp / "link").symlink_to(tmp / "data", target_is_directory=True)
        out = (tmp / "link" if link else tmp / "data") / where if where else tmp / "data"
        return argv + ["--out", str(out), "--no-progress"]

    return setup


def user_folder(tmp: Path) -> list[str]:
    argv = map_case(None)(tmp)
    (tmp / "map").mkdir()
    (tmp / "map" / "thesis.tex").write_text("mine")
    return argv


CASES += [
    C("map-not-dataset", "map", lambda tmp: [str(tmp), "--out", str(tmp / "map")], "not a mine_o3d dataset (no dataset.json)", "a folder that is not a dataset", cli="map"),
    C("map-nothing-to-do", "map", map_case(None, out=None), "nothing to do: pass --out DIR", "neither `--out` nor `--formats`", cli="map"),
    C("map-unknown-scene", "map", map_case(None, "--scene", "scene_009"), "no such scene in a mine_o3d dataset (scenes: scene_000)", "`--scene scene_009` of a one-scene dataset", cli="map"),
    C("map-no-depth", "map", map_case(lambda d: shutil.rmtree(first(d, "scenes/*/depth"))), "mapping needs outputs.depth: true", "a dataset without depth maps", cli="map"),
    C("map-no-meshes", "map", map_case(lambda d: shutil.rmtree(first(d, "scenes/*/meshes"))), "mapping needs outputs.meshes: true", "a dataset without meshes", cli="map"),
    C("map-corrupt-groundtruth", "map", map_case(lambda d: first(d, "scenes/*/groundtruth.txt").write_text("1 2 x\n")), "expected 'timestamp tx ty tz qx qy qz qw'", "a corrupt groundtruth.txt", cli="map"),
    C("map-out-user-folder", "map", user_folder, "holds files that are not a map's (thesis.tex)", "`--out` a folder of the user's", cli="map"),
    C("map-out-is-dataset", "map", map_into_dataset(""), "is the dataset (", "`--out` the dataset itself", cli="map"),
    C("map-out-inside-dataset", "map", map_into_dataset("map"), "is inside the dataset (", "`--out` a new folder inside the dataset", cli="map"),
    C("map-out-in-a-scene-through-a-link", "map", map_into_dataset("scenes/scene_000/stats", link=True), "which the map never writes into; choose an --out outside it", "`--out` a folder in a scene, through a link to the dataset", cli="map"),
    C("map-out-earlier-map", "map", earlier_map, "holds an earlier map; pass --overwrite", "`--out` an earlier map without `--overwrite`", cli="map"),
    C("map-voxel-negative", "map", map_case(None, "--voxel", "-0.05"), "argument --voxel: expected a finite number > 0", "`--voxel -0.05`", cli="map"),
    C("map-voxel-nan", "map", map_case(None, "--voxel", "nan"), "argument --voxel: expected a finite number > 0", "`--voxel nan`", cli="map"),
    C("map-poses-unknown", "map", map_case(None, "--poses", "slam"), "argument --poses: invalid choice", "`--poses slam`", cli="map"),
    C("map-sensor-unknown", "map", map_case(None, "--sensor", "kinect"), "argument --sensor: invalid choice", "`--sensor kinect`", cli="map"),
    C("map-format-unknown", "map", map_case(None, "--formats", "colmap,ply"), "expected a comma-separated list of colmap, transforms", "`--formats colmap,ply`", cli="map"),
    C("map-out-of-range", "map", map_case(None, "--max-range", "0.01"), "the fused map is empty", "`--max-range 0.01`: no depth close enough to fuse", cli="map"),
    C("map-lidar-no-scans", "map", map_case(None, "--source", "lidar"), "lidar.json: missing; LiDAR mapping needs a lidar: section", "`--source lidar` on a dataset walked without a LiDAR", cli="map"),
    C("map-icp-on-depth", "map", map_case(None, "--icp"), "--icp registers LiDAR scans: add --source lidar", "`--icp` without `--source lidar`", cli="map"),
    C("map-lidar-odometry", "map", map_case(None, "--source", "lidar", "--poses", "odometry"), "--poses odometry applies to the depth maps, not to --source lidar", "`--source lidar --poses odometry`", cli="map"),
    C("map-source-unknown", "map", map_case(None, "--source", "sonar"), "argument --source: invalid choice", "`--source sonar`", cli="map"),
]

CASES += [
    C("depth-sensor-unknown", "config keys", tiny_with(camera__depth_sensor={"model": "kinect"}), "camera.depth_sensor.model: input should be", "`camera.depth_sensor.model: kinect`"),
    C("depth-sensor-dropout", "config keys", tiny_with(camera__depth_sensor={"model": "time_of_flight", "dropout": 1.5}), "camera.depth_sensor.dropout", "`camera.depth_sensor.dropout: 1.5` (a probability)"),
    C("depth-sensor-nan", "non-finite", tiny_with(camera__depth_sensor={"model": "active_stereo", "baseline_m": NAN}), "camera.depth_sensor.baseline_m", "`camera.depth_sensor.baseline_m: .nan`"),
]

_SHEAR = [[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
CASES += [
    C("lidar-preset-unknown", "lidar", tiny_with(lidar={"preset": 48}), "lidar.preset: input should be 16, 32, 64 or 128", "`lidar.preset: 48`"),
    C("lidar-two-sources", "lidar", tiny_with(lidar={"preset": 16, "elevations_deg": [-5.0, 5.0]}), "lidar.elevations_deg: give one of preset, elevations_deg or vertical_fov_deg", "`preset` and `elevations_deg` both given"),
    C("lidar-fov-without-channels", "lidar", tiny_with(lidar={"vertical_fov_deg": [-15.0, 15.0]}), "lidar.channels: vertical_fov_deg and channels go together", "`vertical_fov_deg` without `channels`"),
    C("lidar-fov-reversed", "lidar", tiny_with(lidar={"vertical_fov_deg": [15.0, -15.0], "channels": 16}), "lidar.vertical_fov_deg: value error, range must be [min, max] with min <= max, got [15.0, -15.0]; swap the two values", "`vertical_fov_deg: [15, -15]`"),
    C("lidar-fov-flat", "lidar", tiny_with(lidar={"vertical_fov_deg": [10.0, 10.0], "channels": 16}), "lidar.vertical_fov_deg: must be [lowest, highest] elevation with lowest < highest", "`vertical_fov_deg: [10, 10]`"),
    C("lidar-elevations-unsorted", "lidar", tiny_with(lidar={"elevations_deg": [5.0, -5.0]}), "lidar.elevations_deg: must be strictly ascending", "`elevations_deg: [5, -5]`"),
    C("lidar-elevation-out-of-range", "lidar", tiny_with(lidar={"elevations_deg": [-5.0, 95.0]}), "lidar.elevations_deg[1]: input should be less than or equal to 90", "an elevation of 95°"),
    C("lidar-ranges-crossed", "lidar", tiny_with(lidar={"min_range_m": 50.0, "max_range_m": 20.0}), "lidar.min_range_m: the nearest return (50 m) must be below the farthest", "`min_range_m: 50`, `max_range_m: 20`"),
    C("lidar-range-nan", "non-finite", tiny_with(lidar={"max_range_m": NAN}), "lidar.max_range_m", "`lidar.max_range_m: .nan`"),
    C("lidar-too-many-rays", "size budget", tiny_with(lidar={"vertical_fov_deg": [-45.0, 45.0], "channels": 1024, "azimuth_step_deg": 0.01}), "lidar.azimuth_step_deg: 1024 channels × 36000 azimuths", "1024 channels at 0.01° steps (37 Mrays a scan)"),
    C("lidar-extrinsic-not-rigid", "lidar", tiny_with(lidar={"extrinsic": _SHEAR}), "lidar.extrinsic: the upper-left 3×3 must be a rotation", "a sheared `extrinsic`"),
    C("lidar-extrinsic-shape", "lidar", tiny_with(lidar={"extrinsic": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}), "lidar.extrinsic", "a 3×3 `extrinsic`"),
    C("lidar-every-zero", "lidar", tiny_with(lidar={"every": 0}), "lidar.every: input should be greater than or equal to 1", "`lidar.every: 0`"),
    C("lidar-unknown-key", "lidar", tiny_with(lidar={"beams": 16}), "lidar.beams: unknown key; expected one of", "`lidar.beams: 16`"),
    C("lidar-sweep-longer-than-walk", "lidar", tiny_with(lidar={"preset": 16, "rate_hz": 0.1}), "lidar.rate_hz: a sweep at 0.1 Hz lasts 10 s, longer than the walk (5 s: 6 frames at 1 fps): no scan fits", "a 0.1 Hz sweeping LiDAR on a 5 s walk (no whole sweep fits)"),
    C("lidar-sweep-too-many-scans", "size budget", tiny_with(trajectory__frames=1_000_000, trajectory__fps=1000.0, lidar={"preset": 128, "rate_hz": 1000.0}), "lidar.rate_hz: 999999 scans × 131712 rays", "a 1000 Hz 128-channel LiDAR sweeping a 1000 s walk (1.3e11 returns)"),
    C("lidar-rate-zero", "lidar", tiny_with(lidar={"rate_hz": 0}), "lidar.rate_hz: input should be greater than 0", "`lidar.rate_hz: 0`"),
    C("lidar-motion-distortion-not-bool", "lidar", tiny_with(lidar={"motion_distortion": "sometimes"}), "lidar.motion_distortion: input should be a valid boolean", "`lidar.motion_distortion: sometimes`"),
]


# ---------------------------------------------------------------- evaluate: predictions that do not fit
def first_result() -> dict:
    """The template dataset's first annotation as a result entry (valid as it is)."""
    import json

    a = json.loads((dataset_template() / "annotations" / "instances.json").read_text())["annotations"][0]
    return {"image_id": a["image_id"], "category_id": a["category_id"], "segmentation": a["segmentation"],
            "score": 0.9}


def evaluate_with(results=None, *extra: str, text: str | None = None,
                  change: Callable[[Path], None] | None = None) -> Callable[[Path], list[str]]:
    """Setup: the template dataset in tmp/data (changed by ``change``), ``results`` (a function of a valid
    entry, returning the list to write) or ``text`` in tmp/pred.json, and evaluate's argv (+ ``extra``)."""
    import json

    def setup(tmp: Path) -> list[str]:
        data = tmp / "data"
        shutil.copytree(dataset_template(), data)
        if change is not None:
            change(data)
        body = text if text is not None else json.dumps(results(first_result()))
        (tmp / "pred.json").write_text(body)
        argv = ["--dataset", str(data), "--predictions", str(tmp / "pred.json"), "--out", str(tmp / "ev"), *extra]
        return [a.replace("{tmp}", str(tmp)) for a in argv]

    return setup


def with_key(**changes) -> Callable[[dict], list]:
    """A results list of one valid entry with ``changes`` applied (None removes a key)."""
    def make(e: dict) -> list:
        e = dict(e, **changes)
        return [{k: v for k, v in e.items() if v is not None}]
    return make


def with_seg(**seg) -> Callable[[dict], list]:
    return lambda e: [dict(e, segmentation=dict(e["segmentation"], **seg))]


def _write_file(tmp: Path) -> None:
    (tmp / "ev").write_text("x")


CASES += [
    C("eval-not-json", "evaluate", evaluate_with(text="[{"), "pred.json: cannot be read as JSON", "a predictions file that is not JSON", cli="evaluate"),
    C("eval-not-a-list", "evaluate", evaluate_with(text='{"annotations": []}'), "expected a JSON list of COCO results, got a dict", "a JSON object instead of a results list", cli="evaluate"),
    C("eval-missing-file", "evaluate", lambda tmp: ["--dataset", str(dataset_template()), "--predictions", str(tmp / "nope.json"), "--out", str(tmp / "ev")], "nope.json: cannot be read as JSON (No such file or directory)", "a predictions file that does not exist", cli="evaluate"),
    C("eval-unknown-image", "evaluate", evaluate_with(with_key(image_id=999)), "entry 0 (image_id 999): image_id 999 is not an image of the dataset", "`image_id` 999 in a 2-image dataset", cli="evaluate"),
    C("eval-unknown-category", "evaluate", evaluate_with(with_key(category_id=42)), "category_id 42 is not a category of the dataset", "`category_id` 42", cli="evaluate"),
    C("eval-stuff-category", "evaluate", evaluate_with(with_key(category_id=8)), "category_id 8 is not a category of the dataset", "`category_id` 8 (wall: stuff, not an instance class)", cli="evaluate"),
    C("eval-wrong-mask-size", "evaluate", evaluate_with(with_seg(size=[48, 64])), "mask size [48, 64] is not the image's [96, 128]", "an RLE mask of 64×48 on a 128×96 image", cli="evaluate"),
    C("eval-malformed-rle", "evaluate", evaluate_with(with_seg(counts="~~~ not rle")), "segmentation.counts is not a valid compressed RLE string", "RLE counts with characters outside the format", cli="evaluate"),
    C("eval-rle-short", "evaluate", evaluate_with(with_seg(counts="PQ1")), "runs add up to", "RLE counts that cover fewer pixels than the image", cli="evaluate"),
    C("eval-nan-score", "evaluate", evaluate_with(text='[{"image_id": 1, "category_id": 1, "score": NaN, "bbox": [0, 0, 2, 2]}]'), "score nan must be a finite number >= 0", "a NaN score", cli="evaluate"),
    C("eval-negative-score", "evaluate", evaluate_with(with_key(score=-0.5)), "score -0.5 must be a finite number >= 0", "a negative score", cli="evaluate"),
    C("eval-no-mask-no-box", "evaluate", evaluate_with(with_key(segmentation=None)), "has neither segmentation nor bbox", "an entry without segmentation or bbox", cli="evaluate"),
    C("eval-mixed-masks", "evaluate", evaluate_with(lambda e: [e, {k: v for k, v in e.items() if k != "segmentation"} | {"bbox": [0, 0, 4, 4]}]), "entry 1 (image_id 1): has no segmentation while other entries do", "masks on some entries only", cli="evaluate"),
    C("eval-bad-polygon", "evaluate", evaluate_with(with_key(segmentation=[[1, 2, 3, 4]])), "each polygon must be a list of at least 3 (x, y) pairs", "a polygon of two points", cli="evaluate"),
    C("eval-bad-images", "evaluate", evaluate_with(lambda e: [e], "--images", "scene_009"), "--images: 'scene_009' is neither an image id nor a scene", "`--images scene_009`, a scene the dataset lacks", cli="evaluate"),
    C("eval-no-panoptic", "evaluate", evaluate_with(lambda e: [e], change=lambda d: (d / "annotations" / "panoptic.json").unlink()), "panoptic.json: not found; evaluation needs a dataset written with outputs.panoptic: true", "a dataset without panoptic.json", cli="evaluate"),
    C("eval-not-a-dataset", "evaluate", lambda tmp: ["--dataset", str(tmp), "--predictions", str(tmp / "p.json"), "--out", str(tmp / "ev")], "instances.json: not found", "`--dataset` a folder that is not a dataset", cli="evaluate"),
    C("eval-out-is-a-file", "evaluate", evaluate_with(lambda e: [e], change=lambda d: _write_file(d.parent)), "--out exists and is not a directory", "`--out` a regular file", cli="evaluate"),
    C("eval-out-empty", "evaluate", evaluate_with(lambda e: [e], "--out", ""), "--out is empty", '`--out ""`', cli="evaluate"),
    C("eval-missing-argument", "evaluate", lambda tmp: ["--dataset", str(tmp)], "the following arguments are required: --predictions, --out", "no `--predictions` nor `--out`", cli="evaluate"),
]


# ---------------------------------------------------------------- train: datasets and weights that do not fit
def train_on_template(*extra: str) -> Callable[[Path], list[str]]:
    """Setup: a copy of the template dataset (labels only, no RGB) and train's argv (+ ``extra``)."""

    def setup(tmp: Path) -> list[str]:
        shutil.copytree(dataset_template(), tmp / "data")
        return [a.replace("{tmp}", str(tmp)) for a in ["--dataset", str(tmp / "data"), "--out", str(tmp / "run"),
                                                       *extra]]

    return setup


# torch runs in a process of its own (tests/test_train.py says why)
CASES += [
    C("train-no-rgb", "train", train_on_template(), "has no RGB frame (panoptic/scene_000_000000.png); training needs a dataset written with outputs.rgb: true", "a dataset without RGB frames", cli="train", subprocess=True),
    C("train-predict-no-weights", "train", train_on_template("--predict", "{tmp}/data/panoptic"), "--predict needs --weights: a checkpoint written by mine_o3d.train", "`--predict` without `--weights`", cli="train", subprocess=True),
    C("train-predict-not-ours", "train", lambda tmp: ((tmp / "w.pth").write_bytes(b"not a checkpoint"), ["--predict", str(tmp), "--weights", str(tmp / "w.pth"), "--out", str(tmp / "p")])[1], "w.pth: cannot be read by torch.load", "`--predict` with a weights file that torch cannot read", cli="train", subprocess=True),
    C("train-resume-nothing", "train", train_on_template("--resume"), "--resume: no checkpoints/epoch_*.pt or iter_*.pt there", "`--resume` into a folder with no run", cli="train", subprocess=True),
    C("train-bad-lr", "train", train_on_template("--lr", "-1"), "argument --lr: expected a positive number", "`--lr -1`", cli="train", subprocess=True),
]

# rock with shape and domain randomisation: the triangle budget and the ranges
CASES += [
    C("rock-too-fine", "size budget", tiny_with(tunnel__rock={"amplitude_m": 0.1, "spacing_m": 0.02}), "tunnel.rock.spacing_m: the rock surface would have", "`tunnel.rock.spacing_m: 0.02` (over the triangles-per-metre budget)"),
    C("rock-amplitude-huge", "sizes", tiny_with(tunnel__rock={"amplitude_m": 5.0}), "tunnel.rock.amplitude_m: input should be less than or equal to 1", "`tunnel.rock.amplitude_m: 5`"),
    C("rock-overbreak-negative", "sizes", tiny_with(tunnel__rock={"overbreak_m": -0.1}), "tunnel.rock.overbreak_m: input should be greater than or equal to 0", "`tunnel.rock.overbreak_m: -0.1` (walls move outward only)"),
    C("rock-ruts-deep", "sizes", tiny_with(tunnel__rock={"floor": {"rut_depth_m": 0.5}}), "tunnel.rock.floor.rut_depth_m: input should be less than or equal to 0.1", "`tunnel.rock.floor.rut_depth_m: 0.5`"),
    C("shotcrete-section-zero", "sizes", tiny_with(tunnel__rock={"shotcrete": {"share": 0.5, "section_m": [0.0, 5.0]}}), "tunnel.rock.shotcrete.section_m: " + EACH_BOUND, "`shotcrete.section_m: [0, 5]`"),
    C("randomise-value-reversed", "sizes", tiny_with(randomise={"paint_value": [1.2, 0.8]}), "randomise.paint_value: value error, range must be [min, max]", "`randomise.paint_value: [1.2, 0.8]`"),
    C("randomise-rust-over-one", "sizes", tiny_with(randomise={"rust": [0.0, 1.5]}), "randomise.rust: " + EACH_BOUND, "`randomise.rust: [0, 1.5]`"),
    C("randomise-unknown-key", "config keys", tiny_with(randomise={"exposure": [0.5, 2.0]}), "randomise.exposure", "`randomise.exposure` (not a key: exposure belongs to the camera)"),
]

# the IMU: its rate against the frames', its noise and its mount
CASES += [
    C("imu-slower-than-frames", "imu", tiny_with(imu={"rate_hz": 0.5}), "imu.rate_hz: 0.5 Hz is below the frame rate (trajectory.fps 1)", "`imu.rate_hz: 0.5` with `trajectory.fps: 1`"),
    C("imu-negative-density", "imu", tiny_with(imu={"accelerometer_noise_density": -0.01}), "imu.accelerometer_noise_density: input should be greater than or equal to 0", "`imu.accelerometer_noise_density: -0.01`"),
    C("imu-negative-random-walk", "imu", tiny_with(imu={"gyroscope_random_walk": -1e-5}), "imu.gyroscope_random_walk: input should be greater than or equal to 0", "`imu.gyroscope_random_walk: -1e-5`"),
    C("imu-too-many-samples", "size budget", tiny_with(trajectory__frames=200000, imu={"rate_hz": 1000}), "imu.rate_hz: 2e+08 IMU samples over the walk's frames and variations, over the budget of 1e+07", "`imu.rate_hz: 1000` over 200000 frames at 1 fps"),
    C("imu-mount-not-rigid", "imu", tiny_with(imu={"extrinsic": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}), "imu.extrinsic: the upper-left 3×3 must be a rotation", "`imu.extrinsic` scaling x by 2"),
]


def export_case(fmt: str, out: str, prepare: Callable[[Path], None] | None = None) -> Callable[[Path], list[str]]:
    """Setup: a copy of the template dataset in tmp/data, exported as ``fmt`` into ``out`` ({tmp} and {data}
    replaced), after ``prepare(tmp)``."""

    def setup(tmp: Path) -> list[str]:
        data = dataset_with(lambda d: None)(tmp)[0]
        if prepare is not None:
            prepare(tmp)
        return [fmt, data, "--out", out.replace("{tmp}", str(tmp)).replace("{data}", data)]

    return setup


# exports: never into the dataset, never over what is not an export
CASES += [
    C("export-into-dataset", "export", export_case("kitti", "{data}/scenes/kitti"), "inside the dataset", "`export kitti OUT --out OUT/scenes/kitti`", cli="export"),
    C("export-is-dataset", "export", export_case("rosbag", "{data}"), "is the dataset itself; choose an --out outside it", "`export rosbag OUT --out OUT`", cli="export"),
    C("export-above-dataset", "export", export_case("colmap", "{tmp}"), "holds the dataset", "`--out` a folder that holds the dataset", cli="export"),
    C("export-over-user-files", "export", export_case("kitti", "{tmp}/notes", lambda t: (t / "notes").mkdir() or (t / "notes" / "a.txt").write_text("mine")), "holds files that are not an export of mine_o3d", "`--out` a folder of someone's files", cli="export"),
    C("export-not-a-dataset", "export", lambda tmp: ["kitti", str(tmp), "--out", str(tmp / "k")], "not a mine_o3d dataset (no dataset.json)", "`export kitti` of a folder that is no dataset", cli="export"),
    C("export-unknown-format", "export", export_case("ply", "{tmp}/x"), "argument format: invalid choice: 'ply'", "`export ply` (not a format)", cli="export"),
    C("export-bop-without-amodal", "export", export_case("bop", "{tmp}/x"), "annotations without amodal_segmentation; walk with outputs.amodal: true", "`export bop` of a walk without `outputs.amodal`", cli="export"),
    C("export-no-scene", "export", lambda tmp: dataset_with(lambda d: None)(tmp) and ["kitti", str(tmp / "data"), "--out", str(tmp / "k"), "--scene", "scene_007"], "no such scene in the dataset", "`--scene scene_007` of a one-scene dataset", cli="export"),
]
