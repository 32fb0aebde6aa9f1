"""Our PNG encoder (numpy SUB filter + libdeflate) writes files that the
usual readers decode to the exact pixels, and the same pixels give the same
bytes in any process."""

import hashlib

import cv2
import numpy as np
import open3d as o3d
import pytest
from PIL import Image

from mine_o3d.core.errors import OutputError
from mine_o3d.dataset.writers.png import LEVELS, encode_png, write_png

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
    with pytest.raises(OSError, match="missing"):  # an OS failure, not bad input: the run keeps its frames
        write_png(tmp_path / "missing" / "x.png", CASES["grey8"])


def _real_looking_maps(rng) -> dict[str, np.ndarray]:
    """Maps shaped like a tunnel frame's at 640×480: class ids in long runs,
    instance ids in blocks, a smooth depth with holes, their panoptic colours."""
    h, w = 480, 640
    instance = np.zeros((h, w), np.uint16)
    for _ in range(60):
        r, c = rng.integers(0, h), rng.integers(0, w)
        instance[r : r + rng.integers(2, 120), c : c + rng.integers(2, 200)] = rng.integers(1, 400)
    classes = (instance % 7).astype(np.uint8)
    v, u = np.mgrid[0:h, 0:w]
    depth = (4000 + 9 * v + 2 * u + rng.integers(0, 3, (h, w))).astype(np.uint16)
    depth[instance == 0] = 0
    panoptic = np.stack([instance & 255, instance >> 8, (instance * 37) & 255], axis=-1).astype(np.uint8)
    return {"class": classes, "instance": instance, "depth": depth, "panoptic": panoptic}


# Run in fresh interpreters: fill the heap with look-alike data (and, through
# MALLOC_PERTURB_, every allocation and free with a chosen byte), encode other
# maps first, then print the digests of the maps in ``argv[1]``. The package is
# entered below its __init__ (scipy, pydantic: longer than the check itself)
_ENCODE_ELSEWHERE = """
import hashlib, json, sys, types
import numpy as np
sys.modules["mine_o3d"] = types.ModuleType("mine_o3d")
sys.modules["mine_o3d"].__path__ = [sys.argv[3]]
from mine_o3d.dataset.writers.png import LEVELS, encode_png, filtered_rows
maps = dict(np.load(sys.argv[1]))
salt = int(sys.argv[2])
junk = [bytearray(filtered_rows(m).tobytes()[salt:] * (1 + k % 3)) for k, m in enumerate(maps.values())]
junk += [np.full(1 << (14 + k), salt + k, np.uint8) for k in range(8)]
other = {k: np.roll(m, 17 * salt + 1, axis=1) for k, m in maps.items()}
[encode_png(m, 1) for m in other.values()]
del junk[::2]
digests = {f"{k} {lv}": hashlib.sha256(encode_png(m, lv)).hexdigest() for k, m in maps.items() for lv in LEVELS}
print(json.dumps(digests))
"""


def test_bytes_do_not_depend_on_the_process(tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    maps = _real_looking_maps(np.random.default_rng(11))
    np.savez(tmp_path / "maps.npz", **maps)
    here = {f"{k} {lv}": hashlib.sha256(encode_png(m, lv)).hexdigest() for k, m in maps.items() for lv in LEVELS}
    package = str(Path(__file__).resolve().parents[1] / "mine_o3d")
    procs = [subprocess.Popen([sys.executable, "-c", _ENCODE_ELSEWHERE, str(tmp_path / "maps.npz"), str(salt), package],
                              env={**os.environ, "MALLOC_PERTURB_": str(perturb)},
                              stdout=subprocess.PIPE, text=True)
             for salt, perturb in ((1, 0), (2, 85), (3, 170))]
    for p in procs:
        out, _ = p.communicate(timeout=120)
        assert p.returncode == 0
        assert json.loads(out) == here


def test_a_frame_writes_its_pngs_on_its_share_of_the_cores(tmp_path):
    """Frame.png encodes in the pool where the process has two cores or more, in the caller's thread where it
    has one (a local run's helper); the files and their digests are the same either way."""
    from concurrent.futures import Future

    from mine_o3d.dataset.writers.png import encode_threads, encoder
    from mine_o3d.products import Frame, SceneInfo

    img = np.random.default_rng(3).integers(0, 65535, (61, 83), dtype=np.uint16)
    got = {}
    try:
        for n in (1, 2, 0):
            encode_threads(n)
            assert (encoder() is None) == (n == 1)
            frame = Frame(0, 0.0, {}, SceneInfo(tmp_path, "s", 0, 83, 61))
            out = frame.png(f"x{n}.png", img, 1)
            assert isinstance(out[f"x{n}.png"], Future) == (n != 1) and len(frame.pending) == (n != 1)
            digest = out[f"x{n}.png"] if n == 1 else out[f"x{n}.png"].result()
            got[n] = (digest, (tmp_path / f"x{n}.png").read_bytes())
    finally:
        encode_threads(0)
    assert got[1] == got[2] == got[0] and got[1][0] == hashlib.sha256(got[1][1]).hexdigest()


@pytest.mark.parametrize("interrupts", [1, 2])
def test_an_interrupt_while_a_frame_waits_for_its_pngs_is_raised_once_they_are_written(interrupts, tmp_path,
                                                                                       monkeypatch):
    """A KeyboardInterrupt that arrives while finish_frame waits for the PNG threads (a signal handler raises it,
    as Python's own does for Ctrl-C; sent from within the wait) is raised only once every file is written; a
    second one is raised at once."""
    import signal
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    from mine_o3d.run import frame as frame_mod

    gate, path, sent = threading.Event(), tmp_path / "late.bin", []

    def slow_write():
        gate.wait(5.0)  # released only when the interrupt arrives, and still writing a while after it
        time.sleep(0.3)
        path.write_bytes(b"x" * 1000)

    def interrupt(signum, frame):
        gate.set()
        raise KeyboardInterrupt

    real_wait = frame_mod.wait

    def wait_interrupted(futures):  # the handler runs here, as pthread_kill returns: inside wait_all's try
        if len(sent) < interrupts:
            sent.append(1)
            signal.pthread_kill(threading.main_thread().ident, signal.SIGALRM)
        return real_wait(futures)

    old = signal.signal(signal.SIGALRM, interrupt)
    monkeypatch.setattr(frame_mod, "wait", wait_interrupted)
    try:
        with ThreadPoolExecutor(1) as pool:
            job = pool.submit(slow_write)
            with pytest.raises(KeyboardInterrupt):
                frame_mod.wait_all([job])
            assert job.done() == (interrupts == 1) and len(sent) == interrupts
            job.result(5.0)
        assert path.read_bytes() == b"x" * 1000
    finally:
        signal.signal(signal.SIGALRM, old)


def test_a_wait_interrupted_while_it_holds_a_futures_lock_does_not_hang(monkeypatch):
    """concurrent.futures.wait takes the futures' locks one by one: an interrupt in between leaves one held, so
    that the PNG thread cannot set its result. wait_all lets it go before it waits again."""
    import threading
    import time
    from concurrent.futures import Future

    from mine_o3d.run import frame as frame_mod

    real_wait, calls, out = frame_mod.wait, [], {}

    def wait_interrupted(futures):
        calls.append(1)
        if len(calls) == 1:
            futures[0]._condition.acquire()  # as an interrupted _AcquireFutures.__enter__ leaves it
            raise KeyboardInterrupt
        return real_wait(futures)

    monkeypatch.setattr(frame_mod, "wait", wait_interrupted)
    job = Future()

    def png_thread():  # daemons both: should the wait hang, nothing holds up the test run's exit
        time.sleep(0.2)
        job.set_result("sha")

    def waiter():
        try:
            frame_mod.wait_all([job])
        except KeyboardInterrupt:
            out["done"] = job.done()

    threads = [threading.Thread(target=f, daemon=True) for f in (png_thread, waiter)]
    for t in threads:
        t.start()
    threads[1].join(10.0)
    assert not threads[1].is_alive() and out == {"done": True}


def test_a_helper_with_one_raycast_thread_encodes_in_its_own_thread():
    from mine_o3d.config import parse_config
    from mine_o3d.dataset.writers.png import encoder
    from mine_o3d.run.work import SceneWork

    from .helpers import tiny_config

    work = SceneWork.build(parse_config(tiny_config(2)), 0, threads=1)
    try:
        assert encoder() is None
        work.threads = 2
        assert encoder() is not None
        work.threads = 1
        assert encoder() is None
    finally:
        work.threads = 0  # every core again, for the kernels too
