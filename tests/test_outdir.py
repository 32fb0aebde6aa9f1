"""The output directory: nothing that mine_o3d did not write is ever deleted,
two runs never mix, and every refusal is one line with exit status 2."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from mine_o3d.cli import walk
from mine_o3d.config import parse_config
from mine_o3d.core.errors import OutputError
from mine_o3d.dataset.outdir import StagedDir, resolve_out

from .helpers import Interrupted, run, tiny_config

ROOT = Path(__file__).resolve().parents[1]


def snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def cli(argv, capsys) -> tuple[int, str]:
    code = walk.main([*argv, "--no-progress", "--no-stats"])
    return code, capsys.readouterr().err


@pytest.fixture
def traj(tmp_path):
    p = tmp_path / "cfg" / "tiny.yaml"
    p.parent.mkdir()
    p.write_text(yaml.safe_dump(tiny_config(2)), encoding="utf-8")
    return p


@pytest.fixture
def user_dir(tmp_path):
    d = tmp_path / "thesis"
    (d / "sub").mkdir(parents=True)
    (d / "thesis.tex").write_text("\\documentclass{book}")
    (d / "sub" / "data.csv").write_text("a,b\n1,2\n")
    return d


def test_overwrite_refuses_a_directory_that_is_not_a_dataset(traj, user_dir, capsys):
    before = snapshot(user_dir)
    code, err = cli(["--trajectory", str(traj), "--out", str(user_dir), "--overwrite"], capsys)
    assert code == 2 and "not a mine_o3d dataset" in err and str(user_dir) in err and len(err.splitlines()) == 1
    assert snapshot(user_dir) == before
    assert not list(user_dir.parent.glob(".thesis*"))


def test_overwrite_refuses_a_dataset_holding_a_file_of_the_user(traj, tmp_path, capsys):
    out = tmp_path / "ds"
    assert cli(["--trajectory", str(traj), "--out", str(out)], capsys)[0] == 0
    (out / "scenes" / "scene_000" / "notes.txt").write_text("mine")
    (out / "scenes" / "scene_000" / "labels" / "my_label.png").write_bytes(b"x")
    before = snapshot(out)
    code, err = cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)
    assert code == 2 and "scenes/scene_000/notes.txt" in err and "did not write" in err
    assert snapshot(out) == before


@pytest.mark.parametrize("user_file", ["scenes/my_capture/groundtruth.txt", "scenes/scene_000/rgb/000001.png",
                                       "stats/thesis_chapter3.md", "previews/paper_figure.png",
                                       "scenes/scene_000/labels/000009.png", "annotations/extra.json"])
def test_overwrite_refuses_a_user_file_named_like_ours(user_file, traj, tmp_path, capsys):
    """Only the files the dataset's own manifest lists (and the stats) may go, not any file with a likely name."""
    out = tmp_path / "ds"
    assert cli(["--trajectory", str(traj), "--out", str(out)], capsys)[0] == 0
    (out / user_file).parent.mkdir(parents=True, exist_ok=True)
    (out / user_file).write_text("mine")
    before = snapshot(out)
    code, err = cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)
    named = user_file in err or user_file.rsplit("/", 1)[0] + "/" in err  # the file, or its foreign folder
    assert code == 2 and named and "did not write" in err, err
    assert snapshot(out) == before


@pytest.mark.parametrize("manifest", ['"notes on mine_o3d"', '{"mine_o3d": "0.1.0"}', '["mine_o3d"]'])
def test_overwrite_refuses_a_manifest_mine_o3d_did_not_write(manifest, traj, tmp_path, capsys):
    out = tmp_path / "ds"
    (out / "stats").mkdir(parents=True)
    (out / "dataset.json").write_text(manifest)
    (out / "stats" / "chapter1.md").write_text("mine")
    before = snapshot(out)
    code, err = cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)
    assert code == 2 and "not a mine_o3d dataset" in err
    assert snapshot(out) == before


def test_overwrite_reads_the_list_in_files_sha256(traj, tmp_path, capsys):
    """What --overwrite may replace is what files.sha256 lists: a file dropped from the list is the user's,
    a dataset.json that names a missing list is not a dataset, and an older dataset (its list in
    dataset.json) is replaced."""
    out = tmp_path / "ds"
    assert cli(["--trajectory", str(traj), "--out", str(out)], capsys)[0] == 0
    listed = (out / "files.sha256").read_text().splitlines()
    (out / "files.sha256").write_text("".join(ln + "\n" for ln in listed if "depth/000001.png" not in ln))
    before = snapshot(out)
    code, err = cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)
    assert code == 2 and "scenes/scene_000/depth/000001.png" in err and "did not write" in err, err
    (out / "files.sha256").unlink()
    code, err = cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)
    assert code == 2 and "not a mine_o3d dataset" in err and "files.sha256 is missing" in err, err
    assert snapshot(out) == {k: v for k, v in before.items() if k != "files.sha256"}
    manifest = json.loads((out / "dataset.json").read_text())  # as an older mine_o3d wrote it
    manifest["files"] = sorted([ln[66:] for ln in listed] + ["dataset.json"])
    (out / "dataset.json").write_text(json.dumps(manifest))
    assert cli(["--trajectory", str(traj), "--out", str(out), "--overwrite", "--frames", "1"], capsys)[0] == 0
    assert [ln[66:] for ln in (out / "files.sha256").read_text().splitlines() if "/labels/" in ln] == [
        "scenes/scene_000/labels/000000.png"]  # the new dataset's list


def test_a_dataset_with_its_stats_can_be_replaced(traj, tmp_path, capsys):
    out = tmp_path / "ds"
    assert walk.main(["--trajectory", str(traj), "--out", str(out), "--no-progress"]) == 0  # stats and previews too
    assert (out / "stats" / "stats.json").is_file() and (out / "previews" / "contact_sheet.png").is_file()
    assert cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)[0] == 0
    assert not (out / "stats").exists()


def test_a_replacement_cut_short_is_finished_or_refused(traj, tmp_path, capsys):
    """A dataset left aside as .<name>.old by a replacement that was cut short goes with the next one; a
    .<name>.old that is not ours stops the run before anything is made."""
    out = tmp_path / "ds"
    assert cli(["--trajectory", str(traj), "--out", str(out)], capsys)[0] == 0
    shutil.copytree(out, tmp_path / ".ds.old")
    assert cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)[0] == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg", "ds"]
    (tmp_path / ".ds.old").mkdir()
    (tmp_path / ".ds.old" / "mine.txt").write_text("mine")
    code, err = cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)
    assert code == 2 and ".ds.old" in err and "interrupted replacement" in err
    assert (tmp_path / ".ds.old" / "mine.txt").read_text() == "mine"


def test_overwrite_with_the_longest_name(traj, tmp_path, capsys):
    out = tmp_path / ("n" * 246)  # its staging name is the longest this file system allows
    for _ in range(2):
        code, err = cli(["--trajectory", str(traj), "--out", str(out), "--overwrite"], capsys)
        assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg", out.name]


def test_overwrite_replaces_a_dataset(traj, tmp_path, capsys):
    out = tmp_path / "ds"
    assert cli(["--trajectory", str(traj), "--out", str(out)], capsys)[0] == 0
    (out / "stats").mkdir(exist_ok=True)  # what the stats write is part of a dataset
    (out / "stats" / "summary.md").write_text("old")
    assert cli(["--trajectory", str(traj), "--out", str(out), "--overwrite", "--frames", "1"], capsys)[0] == 0
    assert len(list((out / "scenes/scene_000/labels").iterdir())) == 1 and not (out / "stats").exists()
    assert not [p for p in tmp_path.iterdir() if ".old-" in p.name or ".partial" in p.name]


@pytest.mark.parametrize("where", ["cwd", "parent", "root", "home", "trajectory_dir", "trajectory_parent"])
def test_protected_directories_are_never_replaced(where, traj, tmp_path, monkeypatch, capsys):
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("mine")
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(work))
    out = {"cwd": ".", "parent": "..", "root": "/", "home": "~", "trajectory_dir": str(traj.parent),
           "trajectory_parent": str(traj.parent.parent)}[where]
    before = snapshot(tmp_path)
    code, err = cli(["--trajectory", str(traj), "--out", out, "--overwrite"], capsys)
    assert code == 2 and "never writes over it" in err and len(err.splitlines()) == 1, err
    assert snapshot(tmp_path) == before


def test_out_through_a_symlink_replaces_the_target_and_keeps_the_link(traj, tmp_path, capsys):
    real = tmp_path / "real"
    assert cli(["--trajectory", str(traj), "--out", str(real)], capsys)[0] == 0
    link = tmp_path / "link"
    link.symlink_to(real)
    assert cli(["--trajectory", str(traj), "--out", str(link), "--overwrite", "--frames", "1"], capsys)[0] == 0
    assert link.is_symlink() and (link / "dataset.json").is_file()
    assert len(list((real / "scenes/scene_000/labels").iterdir())) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg", "link", "real"]


@pytest.mark.parametrize("case", ["under_a_file", "name_too_long", "empty"])
def test_unusable_out_is_one_line(case, traj, tmp_path, capsys):
    (tmp_path / "file.txt").write_text("x")
    out = {"under_a_file": str(tmp_path / "file.txt" / "out"), "name_too_long": str(tmp_path / ("n" * 250)),
           "empty": ""}[case]
    code, err = cli(["--trajectory", str(traj), "--out", out], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg", "file.txt"]


def test_read_only_file_system(traj, tmp_path):
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1) to mount a read-only file system")
    ro = tmp_path / "ro"
    ro.mkdir()
    script = (f"mount -t tmpfs -o ro tmpfs {ro} || exit 77; exec {sys.executable} -m mine_o3d.walk "
              f"--trajectory {traj} --out {ro}/out --no-progress")
    r = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, cwd=ROOT)
    if r.returncode == 77 or "unshare failed" in r.stderr or "Operation not permitted" in r.stderr:
        pytest.skip("this machine does not allow a private mount namespace")
    assert r.returncode == 2 and "read-only" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def interrupted_run(cfg: dict, out: Path, n: int) -> Path:
    with pytest.raises(KeyboardInterrupt):
        run(parse_config(cfg), out, backend=Interrupted(n))
    partial = out.with_name(f".{out.name}.partial")
    assert partial.is_dir() and not out.exists()
    return partial


@pytest.mark.parametrize("change", ["seed", "frames", "outputs"])
def test_resume_refuses_a_partial_run_of_another_config(change, tmp_path):
    out = tmp_path / "o"
    partial = interrupted_run(tiny_config(4), out, 2)
    before = snapshot(partial)
    other = tiny_config(4 if change != "frames" else 3)
    if change == "seed":
        other["seed"] = 99
    if change == "outputs":
        other["outputs"] = {"normals": True}
    key = {"seed": "seed", "frames": "trajectory.frames", "outputs": "outputs.normals"}[change]
    with pytest.raises(OutputError, match=f"--resume: the interrupted run differs .*{key}"):
        run(parse_config(other), out, resume=True)
    assert snapshot(partial) == before and not out.exists()


def test_resumed_dataset_holds_exactly_the_files_of_its_run(tmp_path):
    cfg = tiny_config(4)
    ref = tmp_path / "ref"
    run(parse_config(cfg), ref)
    out = tmp_path / "o"
    partial = interrupted_run(cfg, out, 2)
    (partial / "scenes/scene_000/labels/000077.png").write_bytes(b"stale")  # left by nobody knows what
    (partial / "scenes/scene_000/normals").mkdir()
    (partial / "scenes/scene_000/normals/000001.npy").write_bytes(b"stale")
    run(parse_config(cfg), out, resume=True)
    a, b = snapshot(ref), snapshot(out)
    a.pop("dataset.json"), b.pop("dataset.json")  # seconds per stage
    assert a == b


def test_a_second_run_on_the_same_out_refuses_at_once(tmp_path):
    out = tmp_path / "o"
    cfg = parse_config(tiny_config(2))
    from mine_o3d.run.pipeline import config_key

    first = StagedDir(resolve_out(out), False, run={"config_key": config_key(cfg)})
    with first as partial:
        (partial / "scenes").mkdir()
        t0 = time.perf_counter()
        for resume in (False, True):
            with pytest.raises(OutputError, match="another mine_o3d run is writing it now"):
                run(cfg, out, resume=resume)
        assert time.perf_counter() - t0 < 5 and (partial / "scenes").is_dir()
        partial_files = snapshot(partial)
    assert not partial_files or "run.json" in partial_files


def test_cli_bounds_workers(traj, tmp_path, capsys):
    code, err = cli(["--trajectory", str(traj), "--out", str(tmp_path / "w"), "--workers", "999"], capsys)
    assert code == 2 and "--workers 999: at most" in err and not (tmp_path / "w").exists()


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_helpers_die_with_a_killed_run_and_resume_is_safe(tmp_path):
    cfg = tiny_config(40, fps=2.0)
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(p), "--out", str(out), "--no-progress",
           "--no-stats", "--workers", "2"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    records = tmp_path / ".o.partial" / "records" / "scene_000"
    helpers: list[int] = []
    deadline = time.time() + 120
    while time.time() < deadline and not (helpers and records.is_dir() and len(list(records.glob("*.json"))) >= 4):
        helpers = [c for c in _children(proc.pid) if "multiprocessing" in Path(f"/proc/{c}/cmdline").read_text()]
        time.sleep(0.05)
    assert helpers, "the helper never started"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    made = len(list(records.glob("*.json")))
    # a helper still starting up notices at its first statement; one making frames is killed by the kernel
    deadline = time.time() + 20
    while time.time() < deadline and any(_alive(h) for h in helpers):
        time.sleep(0.02)
    assert not any(_alive(h) for h in helpers), "a helper outlived its killed parent"
    assert len(list(records.glob("*.json"))) == made, "a frame was committed after the run was killed"
    r = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    ref = tmp_path / "ref"
    run(parse_config(cfg), ref)
    a, b = snapshot(ref), snapshot(out)
    a.pop("dataset.json"), b.pop("dataset.json")
    assert a == b
    assert json.loads((out / "dataset.json").read_text())["counts"]["frames"] == 40
