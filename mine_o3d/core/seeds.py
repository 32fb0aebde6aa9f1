"""Every random stream of mine_o3d, and the one per-frame generator.

Every draw comes from ``numpy.random.SeedSequence(seed, spawn_key=key)``
with a key that names its purpose, so that changing one thing (the walk, an
entry's count, the frame count) never reshuffles another, and any frame can be
made alone, by any process, in any order:

* scene streams ``(variation, STREAM, ...)``: the id after the variation is
  one of the ``STREAM_*`` constants below, then the stream's own indices;
* run streams ``(RUN_STREAMS, STREAM, ...)``: experiments on a finished
  dataset (mapping, training), keyed without a variation; ``RUN_STREAMS`` is
  an index no variation has, so no key of one kind is a key of the other.

No two streams share an id (tests/test_architecture.py checks it).
"""

from __future__ import annotations

import numpy as np

# scene streams: SeedSequence(seed, spawn_key=(variation, STREAM, ...))
STREAM_SCENE = 1  # (v, 1, entry, k): object k of objects[entry]
STREAM_TRAJECTORY = 2  # (v, 2, oscillator, block): the head's motion
STREAM_LOOKS = 3  # (v, 3): materials and lighting of the variation
STREAM_CLUTTER = 4  # (v, 4, entry, k): clutter
# (v, 5, 0): shotcrete sections; (v, 5, 1): the rock's noise key; (v, 5, 2, id): a sectioned surface's looks
STREAM_ROCK = 5
# (v, 6, 0, id): an object's paint, rust, dirt; (v, 6, 1): tones; (v, 6, 2, frame): the cap lamp;
# (v, 6, 3): lamps; (v, 6, 4, frame): the exposure offset
STREAM_RANDOMISE = 6
STREAM_CAMERA = 7  # (v, 7, frame): the RGB sensor's noise in one frame (frame_rng)
STREAM_DEPTH_SENSOR = 8  # (v, 8, frame): the depth sensor's noise in one frame (frame_rng)
STREAM_IMU = 9  # (v, 9): the IMU's white noise and bias random walks (mine_o3d/sensors/imu.py)
STREAM_SHADING = 10  # (v, 10, id): the fine relief of a tunnel surface in the ray-shaded RGB (sensors/textures.py)

# run streams: SeedSequence(seed, spawn_key=(RUN_STREAMS, STREAM, ...))
RUN_STREAMS = 1 << 32  # above every variation index (config: variations ≤ 100000)
STREAM_MAP_DRIFT = 17  # mapping's drifting poses
STREAM_MAP_SAMPLES = 18  # the points a map is scored on
STREAM_MAP_ODOMETRY = 19  # (19, frame): odometry noise of one frame
STREAM_TRAIN_SPLIT = 20  # the training / held-out split
STREAM_TRAIN_BATCHES = 21  # (21, epoch): the order of a from-scratch run's images
STREAM_TRAIN_AUGMENT = 22  # (22, epoch, image id): one image's flip and zoom


def rng_for(seed: int, *key: int) -> np.random.Generator:
    """The PCG64 generator of stream ``key`` (see the module's docstring)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def run_rng(seed: int, stream: int, *key: int) -> np.random.Generator:
    """The PCG64 generator of run stream ``stream`` (and its indices ``key``)."""
    return rng_for(seed, RUN_STREAMS, stream, *key)


def frame_rng(seed: int, variation: int, stream: int, frame: int) -> np.random.Generator:
    """A sensor's random stream for one frame (changing the walk's length never changes a frame's noise):
    SFC64, whose raw words come cheaper than PCG64's, seeded by the frame's SeedSequence."""
    return np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(variation, stream, frame))))


def streams() -> dict[str, int]:
    """Every ``STREAM_*`` constant of this module, by name."""
    return {k: v for k, v in globals().items() if k.startswith("STREAM_") and isinstance(v, int)}
