"""mine_o3d.train smoke test: a few 256×192 RGB frames, 3 iterations from scratch
with fewer proposals, finite losses, a checkpoint written, the held-out frames
scored by mine_o3d.evaluate, the run resumed, and the checkpoint read back
through --weights to predict on a folder of images."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mine_o3d.evaluation.predictions import load_predictions
from mine_o3d.evaluation.score import load_ground_truth

from .helpers import tiny_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rgb_dataset(tmp_path_factory) -> Path:
    """Five 256×192 frames of TINY with RGB, made by the walk in its own process (one renderer size per process)."""
    tmp = tmp_path_factory.mktemp("train")
    cfg = tiny_config(5)
    cfg["camera"].update(width=256, height=192)
    cfg["outputs"] = {"rgb": True, "meshes": False}
    (tmp / "t.yaml").write_text(yaml.safe_dump(cfg), encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-m", "mine_o3d.walk", "--trajectory", str(tmp / "t.yaml"), "--out",
                    str(tmp / "data"), "--no-progress", "--no-stats"], check=True, env=env, cwd=ROOT,
                   capture_output=True)
    return tmp / "data"


def in_subprocess(*argv: str) -> subprocess.CompletedProcess:
    """``python ARGV`` from the checkout. torch runs in a process of its own: in a process that has
    used Open3D's offscreen renderer it can crash (a segfault in libc), as the suite showed."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, *argv], env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)


def train_main(*argv: str) -> int:
    r = in_subprocess("-m", "mine_o3d.train", *argv)
    assert r.returncode in (0, 2), r.stderr[-3000:]
    return r.returncode


def train_mains(*argvs: list[str]) -> list[int]:
    """The exit statuses of ``mine_o3d.train``'s main on each argument list in turn, in one process of its own
    (importing torch takes seconds)."""
    r = in_subprocess("-c", "import json, sys; from mine_o3d.train.__main__ import main; "
                      "print(json.dumps([main(a) for a in json.loads(sys.argv[1])]))", json.dumps(argvs))
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_train_resume_and_predict(rgb_dataset, tmp_path):
    out = tmp_path / "run"
    common = ["--dataset", str(rgb_dataset), "--out", str(out), "--batch-size", "1", "--light", "--split", "frame",
              "--val-fraction", "0.2", "--no-progress", "--seed", "1"]
    assert train_main(*common, "--epochs", "1", "--max-iters", "3") == 0
    rows = list(csv.DictReader(open(out / "epochs.csv", encoding="utf-8")))
    assert len(rows) == 1 and rows[0]["iterations"] == "3" and math.isfinite(float(rows[0]["loss"]))
    assert (out / "checkpoints" / "epoch_001.pt").stat().st_size > 1_000_000
    metrics = json.loads((out / "epoch_001" / "metrics.json").read_text())
    assert metrics["images"] == 1 and "pq" in metrics and "segm_ap" in metrics
    gt = load_ground_truth(rgb_dataset)
    preds = load_predictions(out / "predictions.json", gt.sizes(), set(gt.things))  # valid results (may be empty)
    assert all(e["image_id"] == int((out / "heldout.txt").read_text()) for e in preds.entries)
    assert "| epoch |" in (out / "epochs.md").read_text()

    pred, frames = tmp_path / "pred", tmp_path / "photos"
    frames.mkdir()
    for f in sorted((rgb_dataset / "scenes" / "scene_000" / "rgb").glob("*.png"))[:2]:
        shutil.copy(f, frames / f.name)
    resume = [*common, "--epochs", "2", "--resume", "--max-iters", "1"]  # continues with epoch 2
    predict = ["--predict", str(frames), "--weights", str(out / "checkpoints" / "epoch_002.pt"), "--out", str(pred),
               "--light"]
    assert train_mains(resume, predict) == [0, 0]
    rows2 = list(csv.DictReader(open(out / "epochs.csv", encoding="utf-8")))
    assert [r["epoch"] for r in rows2] == ["1", "2"] and rows2[0] == rows[0]
    assert float(rows2[1]["lr"]) == pytest.approx(0.004 * 0.5)
    assert len(list((pred / "overlays").glob("*.png"))) == 2
    images = json.loads((pred / "images.json").read_text())
    sizes = {i["id"]: (192, 256) for i in images}
    load_predictions(pred / "predictions.json", sizes, set(range(1, 7)))


@pytest.mark.slow
def test_weights_errors_are_one_line(rgb_dataset, tmp_path):
    bad = tmp_path / "bad.pth"
    r = in_subprocess("-c", f"import torch; torch.save({{'backbone.body.conv1.weight': torch.zeros(3)}}, {str(bad)!r})")
    assert r.returncode == 0, r.stderr
    for weights, message in ((tmp_path / "none.pth", "no such file"),
                             (bad, "not a Mask R-CNN R50-FPN v1 checkpoint")):
        r = in_subprocess("-m", "mine_o3d.train", "--dataset", str(rgb_dataset), "--out", str(tmp_path / "o"),
                          "--weights", str(weights))
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


def test_help_documents_every_flag():
    from mine_o3d.train.__main__ import build_parser

    p = build_parser()
    text = p.format_help()
    for action in p._actions:
        assert action.help and all(opt in text for opt in action.option_strings)


def test_split_by_scene_keeps_scenes_apart_and_is_seeded():
    from mine_o3d.train.data import split_images

    images = [{"id": 10 * s + f + 1, "scene": f"scene_{s:03d}"} for s in range(8) for f in range(5)]
    a = split_images(images, "auto", 0.25, seed=4)
    assert a.by == "scene" and a == split_images(images, "scene", 0.25, seed=4)
    scene = {i["id"]: i["scene"] for i in images}
    assert not {scene[i] for i in a.train} & {scene[i] for i in a.val}
    assert len(a.val) == 10 and sorted(a.train + a.val) == sorted(scene)  # 2 of 8 scenes: a quarter
    assert split_images(images, "scene", 0.25, seed=5) != a


def test_split_by_frame_holds_out_the_fraction():
    from mine_o3d.train.data import VAL_FRACTION, split_images

    images = [{"id": i, "scene": "scene_000"} for i in range(1, 330)]
    s = split_images(images, "auto", VAL_FRACTION, seed=0)
    assert s.by == "frame" and (len(s.train), len(s.val)) == (300, 29) and not set(s.train) & set(s.val)


def check_coco_layout(tmp: str) -> None:
    """A weights file in torchvision's COCO layout (91 classes, no BatchNorm counters) loads, the heads
    are replaced for our 7 classes, the body is frozen with the file's statistics (run in a subprocess)."""
    import torch
    from torchvision.ops import FrozenBatchNorm2d

    from mine_o3d.train.model import build, model_from

    torch.manual_seed(0)
    coco = build("v1", 91, (192, 256)).state_dict()
    coco = {k: v for k, v in coco.items() if not k.endswith("num_batches_tracked")}
    torch.save(coco, Path(tmp) / "coco.pth")
    model, meta = model_from("v1", Path(tmp) / "coco.pth", 7, (192, 256), light=False, frozen=True)
    assert meta == {"arch": "v1", "num_classes": 7, "frozen": True, "frozen_bn": True}
    assert model.roi_heads.box_predictor.cls_score.out_features == 7
    assert model.roi_heads.mask_predictor.mask_fcn_logits.out_channels == 7
    assert torch.equal(model.backbone.body.conv1.weight, coco["backbone.body.conv1.weight"])
    assert torch.equal(model.rpn.head.conv[0][0].weight, coco["rpn.head.conv.0.0.weight"])
    assert not any(p.requires_grad for p in model.backbone.body.parameters())
    assert all(p.requires_grad for p in model.backbone.fpn.parameters())
    assert isinstance(model.backbone.body.bn1, FrozenBatchNorm2d)
    assert torch.equal(model.backbone.body.bn1.running_var, coco["backbone.body.bn1.running_var"])
    print("checked")


def test_scratch_learning_rate_warms_up_then_follows_a_cosine():
    from mine_o3d.train.schedule import lr_factor, progress

    assert lr_factor(0, 0.0, 100) == pytest.approx(0.001)  # the warm-up starts at 0.001 of the rate
    assert lr_factor(50, 0.0, 100) == pytest.approx(0.001 + 0.999 * 0.5)  # half-way up: 0.5005
    assert lr_factor(100, 0.0, 100) == pytest.approx(1.0)
    assert lr_factor(500, 0.5, 100) == pytest.approx(0.5)  # cos(π/2): half the rate at half the run
    assert lr_factor(750, 0.75, 100) == pytest.approx(0.5 * (1 + math.cos(0.75 * math.pi)))  # 0.1464
    assert lr_factor(999, 1.0, 100) == pytest.approx(0.0)
    assert lr_factor(10, 0.5, 100) == pytest.approx((0.001 + 0.999 * 0.1) * 0.5)  # both at once
    assert progress(30, 60.0, 100, None) == pytest.approx(0.3)
    assert progress(30, 60.0, None, 120.0) == pytest.approx(0.5)
    assert progress(30, 60.0, 100, 120.0) == pytest.approx(0.5)  # whichever ends first


def test_scratch_batches_are_seeded_epochs_of_full_batches():
    from mine_o3d.train.schedule import batch_ids, epoch_of

    ids = tuple(range(10, 20))  # 10 images, batch 3: 3 full batches per epoch, one image left out each epoch
    epoch0 = [batch_ids(ids, 3, 7, k) for k in range(3)]
    assert all(len(b) == 3 for b in epoch0) and len({i for b in epoch0 for i in b}) == 9
    assert batch_ids(ids, 3, 7, 3) != epoch0[0] or batch_ids(ids, 3, 7, 4) != epoch0[1]  # epoch 1 reshuffles
    assert epoch0 == [batch_ids(ids, 3, 7, k) for k in range(3)]  # the same seed draws the same batches
    assert [epoch_of(k, 10, 3) for k in (0, 2, 3, 5, 6)] == [0, 0, 1, 1, 2]


@pytest.mark.slow
def test_in_a_torch_process(tmp_path):
    """The checks below in one process of their own (importing torch takes seconds): the augmentation, the
    light model and its checkpoint, and COCO-layout weights with new heads and a frozen body."""
    r = in_subprocess("-c", "from tests.test_train import check_augment, check_light_arch, check_coco_layout; "
                      f"check_augment(); check_light_arch(); check_coco_layout({str(tmp_path)!r})")
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["checked"] * 3, r.stdout


def check_augment() -> None:
    """A flip mirrors a hand-made mask and its box; a zoom by 2 crops a window; a zoom by 0.5 pads."""
    import numpy as np
    import torch

    from mine_o3d.train.augment import augment, boxes_of

    img = torch.zeros(3, 8, 10)
    masks = torch.zeros(2, 8, 10, dtype=torch.uint8)
    masks[0, 2:5, 1:4] = 1  # x 1-3, y 2-4: box [1, 2, 4, 5]
    masks[1, 0, 9] = 1  # one pixel: dropped (fewer than 4)
    target = {"boxes": boxes_of(masks), "labels": torch.tensor([3, 5]), "masks": masks}
    assert target["boxes"].tolist() == [[1, 2, 4, 5], [9, 0, 10, 1]]
    img2, t2 = augment(img, target, np.random.default_rng(0), flip=1.0, scale=None)
    assert t2["labels"].tolist() == [3] and t2["boxes"].tolist() == [[6, 2, 9, 5]]  # x → 9 - x
    big = torch.zeros(1, 8, 10, dtype=torch.uint8)
    big[0, 2:6, 2:8] = 1
    _, t3 = augment(img, {"boxes": boxes_of(big), "labels": torch.tensor([1]), "masks": big},
                    np.random.default_rng(1), flip=0.0, scale=(0.5, 0.5))
    assert t3["masks"].shape == (1, 8, 10) and int(t3["masks"].sum()) == 2 * 3  # the 4 × 6 box at half size
    x0, y0, x1, y1 = t3["boxes"][0].tolist()
    assert (x1 - x0, y1 - y0) == (3, 2)
    _, t4 = augment(img, {"boxes": boxes_of(big), "labels": torch.tensor([1]), "masks": big},
                    np.random.default_rng(1), flip=0.0, scale=(2.0, 2.0))
    assert t4["masks"].shape == (1, 8, 10) and int(t4["masks"].sum()) == int(t4["masks"][0].any(1).sum()) * int(
        t4["masks"][0].any(0).sum())  # the zoomed box, cropped to the window, is still a full rectangle
    print("checked")


def check_light_arch() -> None:
    """The r18 model builds with trainable BatchNorm, takes one SGD step at batch 2 with finite losses, and its
    checkpoint reads back with the arch and the schedule recorded."""
    import tempfile

    import torch

    from mine_o3d.train.loop import Settings
    from mine_o3d.train.model import build, model_from, save_checkpoint
    from mine_o3d.train.schedule import describe

    torch.manual_seed(0)
    model = build("r18", 7, (128, 160))
    assert isinstance(model.backbone.body.bn1, torch.nn.BatchNorm2d)
    assert all(p.requires_grad for p in model.parameters())
    images = [torch.rand(3, 128, 160) for _ in range(2)]
    masks = torch.zeros(1, 128, 160, dtype=torch.uint8)
    masks[0, 20:60, 30:90] = 1
    targets = [{"boxes": torch.tensor([[30.0, 20.0, 90.0, 60.0]]), "labels": torch.tensor([2]), "masks": masks}] * 2
    model.train()
    losses = model(images, targets)
    assert set(losses) >= {"loss_classifier", "loss_mask", "loss_objectness"}
    assert all(math.isfinite(float(v)) for v in losses.values())
    sum(losses.values()).backward()
    torch.optim.SGD(model.parameters(), lr=0.01).step()
    s = Settings(dataset=Path("d"), out=Path("o"), arch="r18", schedule="scratch", iterations=50, warmup=5,
                 lr=0.01, batch_size=2, augment=(0.5, 0.8, 1.25))
    meta = {"arch": "r18", "num_classes": 7, "frozen": False, "frozen_bn": False, "schedule": describe(s)}
    with tempfile.TemporaryDirectory() as tmp:
        save_checkpoint(Path(tmp) / "c.pt", model, meta, {})
        back, back_meta = model_from("v1", Path(tmp) / "c.pt", 7, (128, 160), light=False, frozen=False)
    assert back_meta["arch"] == "r18" and back_meta["schedule"]["name"] == "scratch"
    assert back_meta["schedule"]["iterations"] == 50 and back_meta["schedule"]["warmup"] == 5
    assert torch.equal(back.backbone.body.conv1.weight, model.backbone.body.conv1.weight)
    print("checked")


@pytest.mark.slow
def test_scratch_run_and_its_flag_errors(rgb_dataset, tmp_path):
    out = tmp_path / "scratch"
    assert train_main("--dataset", str(rgb_dataset), "--out", str(out), "--arch", "r18", "--schedule", "scratch",
                      "--iterations", "3", "--warmup", "1", "--evaluations", "2", "--batch-size", "2", "--split",
                      "frame", "--val-fraction", "0.2", "--no-progress") == 0
    rows = list(csv.DictReader(open(out / "epochs.csv", encoding="utf-8")))
    assert [r["iteration"] for r in rows] == ["2", "3"] and all(math.isfinite(float(r["loss"])) for r in rows)
    assert rows[0]["schedule"].startswith("scratch lr=0.01 warmup=1") and "iterations=3" in rows[0]["schedule"]
    assert [p.name for p in (out / "checkpoints").iterdir()] == ["iter_000003.pt"]
    assert "Schedule: `scratch" in (out / "epochs.md").read_text()
    for argv, flag in ((["--iterations", "5"], "--iterations"), (["--schedule", "scratch"], "--schedule scratch"),
                       (["--schedule", "scratch", "--iterations", "5", "--max-iters", "2"], "--max-iters"),
                       (["--schedule", "scratch", "--iterations", "5", "--warmup", "5"], "--warmup"),
                       (["--schedule", "scratch", "--time-budget", "-1"], "--time-budget")):
        r = in_subprocess("-m", "mine_o3d.train", "--dataset", str(rgb_dataset), "--out", str(tmp_path / "bad"),
                          *argv)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and flag in r.stderr, (argv, r.stderr)
    assert not (tmp_path / "bad").exists()


def test_preflight_needs_no_torch_and_leaves_a_resume_its_weights(rgb_dataset, tmp_path):
    """The checks made before torch is imported: a missing weights file is one line for a fresh run or
    --predict, but a resumed run starts from its checkpoint and never opens --weights."""
    from mine_o3d.core.errors import OutputError
    from mine_o3d.train.__main__ import build_parser, preflight

    gone = tmp_path / "gone.pth"
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "epoch_001.pt").write_bytes(b"")  # what --resume looks for
    fresh = ["--dataset", str(rgb_dataset), "--out", str(tmp_path / "new"), "--weights", str(gone)]
    with pytest.raises(OutputError, match="gone.pth: no such file"):
        preflight(build_parser().parse_args(fresh))
    with pytest.raises(OutputError, match="gone.pth: no such file"):
        preflight(build_parser().parse_args(["--predict", str(tmp_path), "--out", str(tmp_path / "p"),
                                             "--weights", str(gone)]))
    preflight(build_parser().parse_args(["--dataset", str(rgb_dataset), "--out", str(run), "--resume",
                                         "--weights", str(gone)]))
    r = in_subprocess("-c", "import sys; from mine_o3d.train.__main__ import main; "
                      f"rc = main(['--dataset', {str(rgb_dataset)!r}, '--out', {str(tmp_path / 'x')!r}, "
                      "'--iterations', '5']); print(rc, 'torch' in sys.modules)")
    assert r.stdout.split() == ["2", "False"], (r.stdout, r.stderr)  # the bad flag was found without torch
    r = in_subprocess("-c", "import sys; from mine_o3d.train.__main__ import main\ntry:\n    "
                      f"main(['--dataset', {str(rgb_dataset)!r}, '--out', {str(tmp_path / 'y')!r}, '--device', 'gpu0'])"
                      "\nexcept SystemExit as e:\n    print(e.code, 'torch' in sys.modules)")
    assert r.stdout.split() == ["2", "False"], (r.stdout, r.stderr)  # a bad device, found without torch
    assert r.stderr.count("\n") == 1 and "--device" in r.stderr and "cuda[:N]" in r.stderr, r.stderr
    flags = ["--dataset", str(rgb_dataset), "--out", str(tmp_path / "z"), "--device", "cuda:1"]
    assert build_parser().parse_args(flags).device == "cuda:1"
