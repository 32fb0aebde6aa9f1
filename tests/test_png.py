"""Our PNG encoder (numpy SUB filter + ISA-L deflate) writes files that the
usual readers decode to the exact pixels."""

import hashlib

import cv2
import numpy as np
import open3d as o3d
import pytest
from PIL import Image

from mine_o3d.errors import OutputError
from mine_o3d.writers.png import LEVELS, encode_png, write_png

RNG = np.random.default_rng(7)
CASES = {
    "grey8": RNG.integers(0, 256, (37, 53), dtype=np.uint8),
    "grey16": RNG.integers(0, 65536, (29, 41), dtype=np.uint16),  # both bytes vary: byte order matters
    "rgb8": RNG.integers(0, 256, (31, 17, 3), dtype=np.uint8),
    "rgba8": RNG.integers(0, 256, (5, 9, 4), dtype=np.uint8),
    "one_pixel16": np.array([[0xABCD]], np.uint16),
    "one_column8": RNG.integers(0, 256, (19, 1), dtype=np.uint8),
    "flat16": np.full((8, 300), 60000, np.uint16),
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("level", LEVELS)
def test_readers_decode_the_exact_pixels(tmp_path, name, level):
    img = CASES[name]
    path = tmp_path / f"{name}.png"
    digest = write_png(path, img, level)
    assert digest == hashlib.sha256(path.read_bytes()).hexdigest()
    # OpenCV (libpng), channels back in RGB order
    cv = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img.ndim == 3:
        cv = cv[..., [2, 1, 0, 3][: img.shape[2]]]
    assert cv.dtype == img.dtype and np.array_equal(cv.reshape(img.shape), img)
    # Pillow (what COCO's panoptic tools read with)
    with Image.open(path) as im:
        pil = np.asarray(im)
    assert np.array_equal(pil.astype(img.dtype).reshape(img.shape), img)
    # Open3D's own reader (what its TSDF examples read depth with)
    o3 = np.asarray(o3d.io.read_image(str(path)))
    assert np.array_equal(o3.reshape(img.shape), img)


def test_same_pixels_same_bytes():
    img = CASES["grey16"]
    assert encode_png(img.copy(), 1) == encode_png(img, 1)
    assert encode_png(np.asfortranarray(img), 1) == encode_png(img, 1)  # memory layout does not matter


@pytest.mark.parametrize("bad", [np.zeros((4, 4), np.float32), np.zeros((4, 4, 3), np.uint16),
                                 np.zeros((4, 4, 2), np.uint8), np.zeros((0, 4), np.uint8), np.zeros(4, np.uint8)])
def test_refuses_what_png_cannot_hold(bad):
    with pytest.raises(OutputError, match="PNG"):
        encode_png(bad)


def test_refuses_unknown_level():
    with pytest.raises(OutputError, match="level"):
        encode_png(CASES["grey8"], 9)


def test_write_error_names_the_file(tmp_path):
    with pytest.raises(OutputError, match="missing"):
        write_png(tmp_path / "missing" / "x.png", CASES["grey8"])
