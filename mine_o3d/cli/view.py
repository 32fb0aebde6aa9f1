"""``python -m mine_o3d.view --trajectory FILE``: see where the camera goes.

With a display: an Open3D window with the tunnel and equipment coloured by
class, the walking path and a frustum at every pose; N / P step through the
poses (the view jumps to that camera and a second window shows its labels
over the image), Q quits. Without a display (or with --headless): writes
``overview.png`` (bird's eye and oblique views, rendered offscreen) and a
self-contained ``scene.html`` (plotly) with the scene, path and frustums.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from ..analysis.overview import overview_geometries, write_html, write_overview_png
from ..core.errors import OutputError
from .common import OneLineParser, one_line_errors, positive_int


def load(trajectory: str, frames: int | None):
    from ..config import load_config
    from ..scene.variation import build_variation

    cfg = load_config(trajectory, {"trajectory.frames": frames} if frames is not None else None)
    var = build_variation(cfg, 0, trajectory)
    return cfg, var.scene, var.walk, var.intrinsics


# ---------------------------------------------------------------- HTML (plotly)
def interactive(scene, traj, intr, cfg) -> None:  # tested under Xvfb
    import open3d as o3d

    from ..analysis.preview import overlay, shaded_depth
    from ..sensors.gl_process import ensure_runtime_dir
    from ..sensors.lens import lens_of
    from ..sensors.raycast import Labeller

    ensure_runtime_dir()
    vis = o3d.visualization.VisualizerWithKeyCallback()
    vis.create_window("mine_o3d poses", intr.width, intr.height)
    for _, g, _ in overview_geometries(scene, traj, intr):
        vis.add_geometry(g)
    lab = Labeller(scene, intr, cfg.grid, lens=lens_of(cfg, intr))
    side = o3d.visualization.Visualizer()
    side.create_window("labels", intr.width, intr.height, left=intr.width + 20)
    state = {"i": 0, "img": None}

    def show(v):
        pose = traj.world_from_camera[state["i"]].copy()
        pose[:3, 3] -= scene.local_origin
        params = v.get_view_control().convert_to_pinhole_camera_parameters()
        params.extrinsic = np.linalg.inv(pose)
        v.get_view_control().convert_from_pinhole_camera_parameters(params, allow_arbitrary=True)
        labels = lab.cast(traj.world_from_camera[state["i"]])
        img = o3d.geometry.Image(np.ascontiguousarray(overlay(shaded_depth(labels.depth), labels.instance,
                                                              labels.class_id, classes=scene.classes)))
        if state["img"] is not None:
            side.remove_geometry(state["img"])
        side.add_geometry(img)
        state["img"] = img
        print(f"pose {state['i']}: t = {traj.times[state['i']]:.2f} s, station {traj.stations[state['i']]:.1f} m")
        return True

    def step(d):
        def cb(v):
            state["i"] = (state["i"] + d) % len(traj.times)
            return show(v)
        return cb

    vis.register_key_callback(ord("N"), step(1))
    vis.register_key_callback(ord("P"), step(-1))
    show(vis)
    while vis.poll_events():
        vis.update_renderer()
        side.poll_events()
        side.update_renderer()
    vis.destroy_window()
    side.destroy_window()


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


VIEW_FILES = ("overview.png", "scene.html")


def check_view_out(out: Path) -> None:
    """Refuse an ``--out`` that view could not write, or that holds anything but its own two
    files (which it replaces): a wrong path must never cost anyone a file."""
    for above in (out, *out.parents):
        if not above.exists():
            continue
        if above == out and not out.is_dir():
            raise OutputError(f"{out}: --out is an existing file, not a directory; "
                              "pass a directory for overview.png and scene.html")
        if not above.is_dir():
            raise OutputError(f"{out}: a part of the path ({above}) is a file, not a directory; pass a new or empty "
                              "directory as --out")
        break
    if out.is_dir():
        others = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir()
                        if not (p.name in VIEW_FILES and p.is_file() and not p.is_symlink()))
        if others:
            more = f" and {len(others) - 3} more" if len(others) > 3 else ""
            raise OutputError(f"{out}: --out holds {', '.join(others[:3])}{more}, which view did not write; pass a "
                              "new or empty directory (view writes only overview.png and scene.html)")


def write_headless(out: Path, scene, traj, intr) -> int:
    """overview.png and scene.html in ``out``, each written under a temporary name and then
    renamed, so a failure leaves the previous files whole; returns the number of frustums."""
    out.mkdir(parents=True, exist_ok=True)
    tmp_html, tmp_png = out / f".scene.{os.getpid()}.tmp.html", out / f".overview.{os.getpid()}.tmp.png"
    try:
        n = write_html(tmp_html, scene, traj, intr)
        write_overview_png(tmp_png, scene, traj, intr)
        if not tmp_png.is_file():  # cv2.imwrite reports some failures only by writing nothing
            raise OutputError(f"{out / 'overview.png'}: could not be written; check the free space of {out}")
        os.replace(tmp_html, out / "scene.html")
        os.replace(tmp_png, out / "overview.png")
    finally:
        tmp_html.unlink(missing_ok=True)
        tmp_png.unlink(missing_ok=True)
    return n


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m mine_o3d.view", description="View the sampled poses of a trajectory.")
    p.add_argument("--trajectory", required=True)
    p.add_argument("--frames", type=positive_int, default=None, help="override trajectory.frames")
    p.add_argument("--out", default=None, help="where the headless PNG and HTML go (default out/view/<name>); a new "
                                               "or empty directory, or one holding only those two files")
    p.add_argument("--headless", action="store_true", help="write the PNG and HTML even when a display exists")
    args = p.parse_args(argv)
    out = Path(args.out) if args.out else Path("out") / "view" / Path(args.trajectory).stem

    def body() -> int:
        headless = args.headless or not has_display()
        if headless:
            check_view_out(out)
        cfg, scene, traj, intr = load(args.trajectory, args.frames)
        if not headless:
            interactive(scene, traj, intr, cfg)
            return 0
        n = write_headless(out, scene, traj, intr)
        print(f"no display: wrote {out / 'overview.png'} and {out / 'scene.html'} ({n} frustums)")
        return 0

    return one_line_errors(body)


if __name__ == "__main__":
    sys.exit(main())
