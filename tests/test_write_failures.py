"""A write that fails (a full disk, a file-size limit) keeps the staging
directory and ends in one line that says how to resume; the resumed run is the
dataset an uninterrupted run makes. Only bad input removes the staging directory.

The failures are real: a small tmpfs where this machine lets a test mount one
(a private mount namespace), and everywhere a file-size limit (RLIMIT_FSIZE:
a write past it fails with EFBIG) on the walk's process."""

from __future__ import annotations

import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mine_o3d.config import parse_config
from mine_o3d.core.errors import RunStopped
from mine_o3d.dataset.records import read_file_list

from .helpers import Interrupted, run, tiny_config

ROOT = Path(__file__).resolve().parents[1]
RESUME = "run again with --resume"


def walk_cmd(traj: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(traj), "--out", str(out), "--no-progress",
            *extra]


def config(tmp: Path, frames: int, meshes: bool, scale: int = 1) -> tuple[Path, dict]:
    cfg = tiny_config(frames, fps=2.0)  # 0.6 m a frame: 40 frames fit the tunnel
    cfg["outputs"] = {"meshes": meshes}
    cfg["camera"].update(width=128 * scale, height=96 * scale)  # no RGB: any size
    p = tmp / "t.yaml"
    p.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    return p, cfg


def limited(size: int):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))  # Python ignores SIGXFSZ: the write gets EFBIG

    return limit


def sha256sum_check(folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["sha256sum", "--check", "--strict", "--quiet", "files.sha256"], cwd=folder,
                          capture_output=True, text=True)


# (case, frames, image scale, meshes, stats, file-size limit in bytes, the file that cannot be written, arguments)
LIMITS = [
    ("png", 3, 1, False, False, 6000, "depth/000000.png", ()),  # a depth PNG is ~9 kB, every scene file smaller
    ("png-in-a-helper", 12, 2, False, False, 20000, "/depth/0000", ("--workers", "2")),  # ~35 kB; trajectory ~9 kB
    ("ply", 3, 1, True, False, 30000, ".ply", ()),  # the floor's mesh is ~40 kB
    ("stats", 3, 1, False, True, 30000, "stats/per_class.png", ()),  # the charts ~40 kB, every other file smaller
]


@pytest.mark.parametrize("case,frames,scale,meshes,stats,limit,failed,extra", LIMITS, ids=[c[0] for c in LIMITS])
def test_a_write_past_the_file_size_limit_keeps_the_frames_for_resume(case, frames, scale, meshes, stats, limit,
                                                                      failed, extra, tmp_path):
    traj, cfg = config(tmp_path, frames, meshes, scale)
    out = tmp_path / "out"
    cmd = walk_cmd(traj, out, *extra, *(() if stats else ("--no-stats",)))
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, preexec_fn=limited(limit), timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert failed in lines[0] and ".out.partial" in lines[0] and "file too large" in lines[0], lines[0]
    assert lines[0].endswith(f"free some space, then {RESUME}"), lines[0]
    staging = tmp_path / ".out.partial"
    assert staging.is_dir() and (staging / "run.json").is_file() and not out.exists()  # nothing looks finished
    if stats:  # every frame was made and stays committed: the resume only writes the stats and the list
        assert len(list((staging / "records").rglob("*.json"))) == frames
    r = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref"
    run(parse_config(cfg), ref, stats=stats)
    assert (out / "files.sha256").read_bytes() == (ref / "files.sha256").read_bytes()
    assert sha256sum_check(out).returncode == 0
    assert not staging.exists()
    if stats:  # written before the rename, listed, and the same bytes as an uninterrupted run's
        assert {"stats/per_class.png", "previews/contact_sheet.png"} <= set(read_file_list(out))


def test_a_frame_file_that_cannot_be_written_keeps_the_frames(tmp_path):
    """Not the disk but the file system refusing one file (a folder in its place: EISDIR) is no bad input
    either: the staging directory stays, with the frames made so far, and the resume completes it."""
    cfg = parse_config(tiny_config(4))
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run(cfg, out, backend=Interrupted(2))  # frames 0 and 1 committed
    staging = tmp_path / ".out.partial"
    blocker = staging / "scenes/scene_000/labels/000002.png"
    blocker.mkdir()
    with pytest.raises(RunStopped, match=f"labels/000002.png: Is a directory; the frames made so far are kept in "
                                         f".out.partial: {RESUME}"):
        run(cfg, out, resume=True)
    assert (staging / "records/scene_000/000001.json").is_file() and not out.exists()
    blocker.rmdir()
    run(cfg, out, resume=True)
    run(cfg, tmp_path / "ref")
    assert (out / "files.sha256").read_bytes() == (tmp_path / "ref" / "files.sha256").read_bytes()
    assert sha256sum_check(out).returncode == 0


def tmpfs_script(tmp: Path, size: str, cmd: list[str]) -> str:
    """sh: mount a tmpfs of ``size`` at tmp/disk, run the walk (its stderr into tmp/first.err), keep what is
    there, make the disk large, resume, and copy out what the test checks (the mount ends with the script)."""
    disk, walk = tmp / "disk", " ".join(cmd)
    return (f"mount -t tmpfs -o size={size} tmpfs {disk} || exit 77; "
            f"{walk} 2> {tmp}/first.err; echo $? > {tmp}/first.rc; ls -A {disk} > {tmp}/first.ls; "
            f"mount -o remount,size=64m {disk} && {walk} --resume 2> {tmp}/second.err; echo $? > {tmp}/second.rc; "
            f"cp {disk}/out/files.sha256 {tmp}/resumed.sha256; "
            f"cd {disk}/out && sha256sum --check --strict --quiet files.sha256 > {tmp}/check.txt 2>&1; "
            f"echo $? > {tmp}/check.rc")


FULL = [("frames", 40, False, "256k", ".png"), ("meshes", 3, True, "256k", ".ply")]


@pytest.mark.parametrize("case,frames,meshes,size,failed", FULL, ids=[c[0] for c in FULL])
def test_a_full_disk_keeps_the_frames_for_resume(case, frames, meshes, size, failed, tmp_path):
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1) to mount a small tmpfs")
    traj, cfg = config(tmp_path, frames, meshes)
    (tmp_path / "disk").mkdir()
    cmd = walk_cmd(traj, tmp_path / "disk" / "out", "--no-stats")
    script = tmpfs_script(tmp_path, size, cmd)
    r = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    if r.returncode == 77 or "unshare failed" in r.stderr or "Operation not permitted" in r.stderr:
        pytest.skip("this machine does not allow a private mount namespace (to mount a small tmpfs)")
    first = (tmp_path / "first.err").read_text().strip().splitlines()
    assert (tmp_path / "first.rc").read_text().strip() == "2" and len(first) == 1, first
    assert "no space left on the device" in first[0] and failed in first[0], first[0]
    assert first[0].endswith(f"free some space, then {RESUME}"), first[0]
    assert (tmp_path / "first.ls").read_text().split() == [".out.partial"]  # kept, and no dataset in place
    assert (tmp_path / "second.rc").read_text().strip() == "0", (tmp_path / "second.err").read_text()
    assert (tmp_path / "check.rc").read_text().strip() == "0", (tmp_path / "check.txt").read_text()
    ref = tmp_path / "ref"
    run(parse_config(cfg), ref)
    assert (tmp_path / "resumed.sha256").read_bytes() == (ref / "files.sha256").read_bytes()


def test_the_mesh_files_are_the_bytes_open3d_writes(tmp_path):
    """Meshes are written by mine_o3d (so that a short write is an OSError), in Open3D's own layout: the same
    bytes as open3d.io.write_triangle_mesh, and read back by it to the same vertices and triangles."""
    import numpy as np
    import open3d as o3d

    from mine_o3d.core.o3d_convert import legacy_mesh
    from mine_o3d.dataset.writers.meshes import ply_bytes
    from mine_o3d.scene.primitives import box

    mesh = box((0.5, 0.25, 1.5))
    mesh = type(mesh)(mesh.vertices + [1e4 + 0.1, -3.3, 2.0], mesh.triangles)  # far from 0: float64 kept
    path = tmp_path / "o3d.ply"
    assert o3d.io.write_triangle_mesh(str(path), legacy_mesh(mesh), write_ascii=False, compressed=False,
                                      write_vertex_normals=False, write_vertex_colors=False,
                                      write_triangle_uvs=False, print_progress=False)
    assert ply_bytes(mesh) == path.read_bytes()
    (tmp_path / "ours.ply").write_bytes(ply_bytes(mesh))
    back = o3d.io.read_triangle_mesh(str(tmp_path / "ours.ply"))
    assert np.array_equal(np.asarray(back.vertices), mesh.vertices)
    assert np.array_equal(np.asarray(back.triangles), mesh.triangles)
