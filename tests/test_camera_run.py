"""The RGB camera model in a run: it changes the RGB frames only, writes real
JPEG files when asked, and the output still does not depend on how it was made."""

import copy
import json
import shutil

import cv2
import numpy as np
import pytest

from mine_o3d.config import parse_config
from mine_o3d.dataset.records import read_file_list
from mine_o3d.run.backends import local

from .helpers import Interrupted, run, tiny_config, tree_bytes

# the bundled walk's kind of values, strong enough to see in 128×96
CAMERA = {"sensor": {"exposure_s": 0.02, "ev": -0.5, "white_balance": [1.0, 1.0, 1.05], "vignetting": 0.3,
                     "full_well_e": 6000.0, "read_noise_e": 6.0, "gamma": 1.8},
          "haze": {"density_per_m": 0.03, "airlight": 0.05}}
ZERO = {"sensor": {"exposure_s": 0.0, "ev": 0.0, "gain_db": 0.0, "white_balance": None, "vignetting": 0.0,
                   "full_well_e": 0.0, "read_noise_e": 0.0, "gamma": 0.0},
        "haze": {"density_per_m": 0.0, "airlight": 0.3}}


def with_rgb(frames: int, camera: dict | None = None, jpeg: int = 0) -> dict:
    c = tiny_config(frames, fps=2.0)
    c["outputs"] = {"rgb": True, "jpeg_quality": jpeg}
    if camera is not None:
        c["camera"].update(copy.deepcopy(camera))
    return c


@pytest.fixture(scope="module")
def clean_and_camera(tmp_path_factory):
    base = tmp_path_factory.mktemp("camera")
    run(parse_config(with_rgb(4)), base / "clean")
    run(parse_config(with_rgb(4, CAMERA, jpeg=90)), base / "camera")
    return base / "clean", base / "camera"


def test_effects_change_the_rgb_and_no_label(clean_and_camera):
    clean, cam = clean_and_camera
    a, b = tree_bytes(clean), tree_bytes(cam)
    labels = [k for k in a if "/rgb" not in k and not k.startswith("annotations/") and k not in ("records",
                                                                                                  "files.sha256")]
    assert labels and all(k in b and a[k] == b[k] for k in labels if not k.startswith("records/"))
    ca = json.loads((clean / "annotations" / "instances.json").read_text())
    cb = json.loads((cam / "annotations" / "instances.json").read_text())
    assert ca["annotations"] == cb["annotations"]  # every mask, box and area is the raycast's
    s = "scenes/scene_000"
    for f in range(4):
        sharp = cv2.imread(str(clean / s / "rgb" / f"{f:06d}.png"))
        seen = cv2.imread(str(cam / s / "rgb" / f"{f:06d}.jpg"))
        assert seen.shape == sharp.shape and np.abs(seen.astype(int) - sharp).mean() > 2
        assert not (cam / s / "rgb" / f"{f:06d}.png").exists()


def test_jpeg_frames_are_named_everywhere_a_loader_looks(clean_and_camera):
    _, cam = clean_and_camera
    coco = json.loads((cam / "annotations" / "instances.json").read_text())
    names = [img["file_name"] for img in coco["images"]]
    assert names == [f"scenes/scene_000/rgb/{f:06d}.jpg" for f in range(4)]
    assert all((cam / n).read_bytes()[:2] == b"\xff\xd8" for n in names)  # JPEG files, not renamed PNGs
    lines = [ln.split()[1] for ln in (cam / "scenes/scene_000/rgb.txt").read_text().splitlines()
             if not ln.startswith("#")]
    assert lines == [f"rgb/{f:06d}.jpg" for f in range(4)]
    files = read_file_list(cam)
    assert set(names) <= set(files) and not any(f.startswith("scenes/scene_000/rgb/") and f.endswith(".png")
                                                 for f in files)  # the files the dataset holds


def test_jpeg_frames_are_read_by_the_preview_and_the_mapping_loader(clean_and_camera, tmp_path):
    from mine_o3d.analysis.preview import contact_sheet
    from mine_o3d.mapping.dataset import load_scene

    _, cam = clean_and_camera
    out = tmp_path / "copy"
    shutil.copytree(cam, out)
    sheet = cv2.imread(str(contact_sheet(out, frames=2, columns=2)))
    assert sheet is not None and sheet.std() > 5  # the RGB frames under the labels, not the grey stand-in
    data = load_scene(out, "scene_000")
    rgb = data.rgb(1)
    jpg = cv2.cvtColor(cv2.imread(str(cam / "scenes/scene_000/rgb/000001.jpg")), cv2.COLOR_BGR2RGB)
    assert data.has_rgb and np.array_equal(rgb, jpg)
    from mine_o3d.mapping.map_files import write_format

    write_format(data, "colmap")  # COLMAP's images name the frames as written
    assert "rgb/000003.jpg" in (out / "scenes/scene_000/colmap/images.txt").read_text()


def test_every_effect_at_zero_is_byte_identical_to_none(clean_and_camera, tmp_path):
    clean, _ = clean_and_camera
    run(parse_config(with_rgb(4, ZERO)), tmp_path / "zero")
    assert tree_bytes(tmp_path / "zero") == tree_bytes(clean)


@pytest.mark.slow
def test_effects_on_resume_and_two_workers_give_identical_bytes(tmp_path):
    """Every camera effect, rock and per-frame randomisation at once (a lens renders wider: a renderer of
    another size, which this process cannot open beside its 128×96 one)."""
    c = with_rgb(4, CAMERA, jpeg=90)
    c["tunnel"]["rock"] = {"amplitude_m": 0.3, "overbreak_m": 0.1, "spacing_m": 0.25}
    c["randomise"] = {"paint_hue_deg": 12, "rust": [0.0, 0.3], "cap_lamp_kelvin": [4500, 6500],
                      "cap_lamp_flicker": [0.85, 1.0], "exposure_ev": [-0.3, 0.3]}
    cfg = parse_config(c)
    ref = tmp_path / "one"
    run(cfg, ref)
    two = local.create(2, rgb=True, wait_for_helpers=True)
    run(cfg, tmp_path / "two", backend=two)
    assert tree_bytes(tmp_path / "two") == tree_bytes(ref)

    out = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        run(cfg, out, backend=Interrupted(2, rgb=True))
    run(cfg, out, resume=True)  # frames 2 and 3 made by a fresh walk of the same frames
    assert tree_bytes(out) == tree_bytes(ref)
    shutil.rmtree(tmp_path / "two")
