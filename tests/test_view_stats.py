"""Seeing the data: headless pose overview (PNG + HTML checked in Chromium),
previews and dataset statistics."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import pytest
from pycocotools.coco import COCO

from mine_o3d.analysis import stats
from mine_o3d.analysis.preview import contact_sheet
from mine_o3d.core.classes import BY_NAME

from .helpers import tiny_config

ROOT = Path(__file__).resolve().parents[1]


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def test_headless_view_writes_png_and_html_that_chromium_renders(tmp_path, write_cfg):
    cfg = tiny_config(7)
    p = write_cfg(cfg)
    out = tmp_path / "view"
    out.mkdir()
    (out / "scene.html").write_text("<html>an older view</html>")  # view's own file: replaced
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    # its own process: the overview needs an offscreen renderer of another size
    r = subprocess.run(
        [sys.executable, "-m", "mine_o3d.view", "--trajectory", str(p), "--out", str(out)],
        capture_output=True, text=True, env=env, cwd=ROOT, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "no display" in r.stdout
    assert sorted(os.listdir(out)) == ["overview.png", "scene.html"]  # no temporary file left behind
    png = cv2.imread(str(out / "overview.png"))
    assert png is not None and png.shape[1] > png.shape[0] and png.std() > 5
    html = out / "scene.html"
    assert html.stat().st_size > 1_000_000  # plotly.js is embedded: opens offline
    exe = chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("Chromium is missing in CI: `make test` installs the Debian package chromium")
        pytest.skip("Chromium not installed (make test installs it)")
    with tempfile.TemporaryDirectory() as profile:
        dom = subprocess.run(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--enable-unsafe-swiftshader", "--virtual-time-budget=30000",
             "--dump-dom", html.as_uri()],
            capture_output=True, text=True, timeout=180,
        ).stdout
    assert "<title>frustums:7 canvases:" in dom
    assert "canvases:0" not in dom  # the WebGL scene was created


def test_view_writes_only_into_a_new_or_empty_directory_or_over_its_own_files(tmp_path):
    from mine_o3d.cli.view import check_view_out
    from mine_o3d.core.errors import OutputError

    (tmp_path / "empty").mkdir()
    own = tmp_path / "own"
    own.mkdir()
    (own / "overview.png").write_bytes(b"png")
    (own / "scene.html").write_text("html")
    for ok in (tmp_path / "new" / "deeper", tmp_path / "empty", own):
        check_view_out(ok)
    (own / "scene.html").unlink()
    (own / "scene.html").symlink_to(tmp_path / "elsewhere.html")  # renaming over it would not be our file
    with pytest.raises(OutputError, match="holds scene.html, which view did not write"):
        check_view_out(own)
    (tmp_path / "home").mkdir()
    for k in range(5):
        (tmp_path / "home" / f"f{k}.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"holds f0.txt, f1.txt, f2.txt and 2 more"):
        check_view_out(tmp_path / "home")


def test_stats_agree_with_pycocotools(tiny_dataset_copy):
    sdir = stats.write(tiny_dataset_copy, stats.compute(tiny_dataset_copy))
    data = json.loads((sdir / "stats.json").read_text())
    coco = COCO(str(tiny_dataset_copy / "annotations" / "instances.json"))
    for name, c in data["per_class"].items():
        ids = coco.getAnnIds(catIds=[BY_NAME[name].id])
        anns = coco.loadAnns(ids)
        assert c["count"] == len(ids)
        assert c["total_area"] == sum(a["area"] for a in anns)
        assert sum(c["size_buckets"].values()) == len(ids)
    assert data["images"] == len(coco.getImgIds())
    assert sum(data["per_frame"]["instances"]) == len(coco.getAnnIds())
    for f in ("per_class.png", "distributions.png", "summary.md"):
        assert (sdir / f).is_file()
    assert "| pipe |" in (sdir / "summary.md").read_text()


def test_contact_sheet(tiny_dataset_copy):
    path = contact_sheet(tiny_dataset_copy, frames=4, columns=2, tile_width=160)
    assert path.is_relative_to(tiny_dataset_copy)
    img = cv2.imread(str(path))
    # four 128×96 frames scaled to 160 wide (120 high), two by two
    assert img.shape == (2 * 120, 2 * 160, 3)


def test_stats_cli_rejects_a_non_dataset(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "mine_o3d.stats", str(tmp_path)], capture_output=True, text=True, cwd=ROOT
    )
    assert r.returncode == 2 and "not a mine_o3d dataset" in r.stderr


def test_interactive_viewer_opens_its_windows_on_a_desktop(tmp_path, write_cfg):
    xvfb, xwininfo = shutil.which("Xvfb"), shutil.which("xwininfo")
    if not (xvfb and xwininfo):
        if os.environ.get("CI"):
            pytest.fail("Xvfb/xwininfo missing in CI: `make test` installs xvfb and x11-utils")
        pytest.skip("Xvfb not installed (make test installs it)")
    cfg = tiny_config(3)
    p = write_cfg(cfg)
    display = f":{70 + os.getpid() % 200}"
    server = subprocess.Popen(
        [xvfb, display, "-screen", "0", "1024x768x24"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    viewer = None
    try:
        time.sleep(1.5)
        env = dict(os.environ, DISPLAY=display)
        viewer = subprocess.Popen(
            [sys.executable, "-m", "mine_o3d.view", "--trajectory", str(p)],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        names = ""
        deadline = time.time() + 90
        while time.time() < deadline and viewer.poll() is None:
            names = subprocess.run([xwininfo, "-root", "-tree"], env=env, capture_output=True, text=True).stdout
            if '"mine_o3d poses"' in names and '"labels"' in names:
                break
            time.sleep(0.5)
        assert '"mine_o3d poses"' in names and '"labels"' in names, (viewer.poll(), names[-500:])
    finally:
        if viewer is not None:
            viewer.kill()
            viewer.wait()
        server.kill()
        server.wait()
