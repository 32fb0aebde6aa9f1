"""What the installed OpenCV can do, checked once."""

import cv2
import numpy as np


def _has_lut16() -> bool:
    """OpenCV ≥ 5 maps 16-bit images through 65536-entry tables; 4.x does not."""
    try:
        return bool(cv2.LUT(np.zeros((1, 1), np.uint16), np.arange(1 << 16, dtype=np.uint16)).dtype == np.uint16)
    except cv2.error:
        return False


LUT16 = _has_lut16()
