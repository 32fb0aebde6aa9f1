"""Does mine_o3d's data teach? Train the light Mask R-CNN from scratch on it and
score it on held-out images, beside Kilian et al.'s Table 2.

    python bench/validation.py EXPERIMENT [--budget-min 35] [--work /work/val]

EXPERIMENT: reproduce (trajectories/kilian2024.yaml, 300 / 29 by frame, the
learning curve), unseen (the reproduce model on test sets it never saw: other
seeds, the rectangular profile, dim lighting, another equipment mix), ablation
(a model trained with rock, randomised looks, the camera model and clutter off,
both models on both kinds of unseen images), scale (10× the images, the same
budget), clutter (a model trained without clutter: how many of its confident
masks lie on rails, cables, ducts and grates), summary (every finished run).
Datasets come from ``python -m mine_o3d.walk`` (their YAML beside them in
--work, reused when unchanged), models from ``python -m mine_o3d.train --arch
r18 --schedule scratch --time-budget``, scores from ``python -m
mine_o3d.evaluate`` on images the model was not trained on. Each writes its
block of docs/validation.md."""

from __future__ import annotations

import argparse
import copy
import csv
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml
from report import ROOT, publish, table

VALIDATION_MD = ROOT / "docs" / "validation.md"
PRESET = ROOT / "trajectories" / "kilian2024.yaml"
PYTHON = sys.executable
PAPER = {"synthetic": {"segm_ap": 39.35, "pq": 49.16}, "real": {"segm_ap": 34.15, "pq": 32.41}}
CLASSES = ("pipe", "valve", "ladder", "induction_motor", "heat_exchanger", "centrifugal_pump")


class Load:
    """The 1-minute load average sampled every 30 s while an experiment runs."""

    def __init__(self):
        self.samples = [os.getloadavg()[0]]
        self._stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        while not self._stop.wait(30):
            self.samples.append(os.getloadavg()[0])

    def summary(self) -> str:
        return summary(self.samples)

    def stop(self) -> list[float]:
        self._stop.set()
        return self.samples


def summary(s: list[float]) -> str:
    return f"1-minute load average {min(s):.1f}–{max(s):.1f} (mean {sum(s) / len(s):.1f}) on {os.cpu_count()} cores"


def run(*argv: str) -> None:
    """``python ARGV`` from the repository root, its output passed through; a failure stops the bench."""
    print("$ python " + " ".join(argv), flush=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    subprocess.run([PYTHON, *argv], check=True, cwd=ROOT, env=env)


def preset() -> dict:
    return yaml.safe_load(PRESET.read_text(encoding="utf-8"))


def variant(base: dict, changes: dict) -> dict:
    """``base`` with dotted keys replaced (value None deletes the key)."""
    cfg = copy.deepcopy(base)
    for dotted, value in changes.items():
        *path, last = dotted.split(".")
        node = cfg
        for k in path:
            node = node.setdefault(k, {})
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    return cfg


def dataset(work: Path, name: str, cfg: dict) -> Path:
    """WORK/NAME made by mine_o3d.walk from WORK/NAME.yaml; reused when that file and a finished dataset exist."""
    out, spec = work / name, work / f"{name}.yaml"
    text = yaml.safe_dump(cfg, sort_keys=False)
    if (out / "annotations" / "panoptic.json").is_file() and spec.is_file() and spec.read_text() == text:
        return out
    work.mkdir(parents=True, exist_ok=True)
    spec.write_text(text, encoding="utf-8")
    run("-m", "mine_o3d.walk", "--trajectory", str(spec), "--out", str(out), "--overwrite", "--no-progress",
        "--no-stats")
    return out


def train(work: Path, name: str, data: Path, budget_min: float, split: str, evaluations: int,
          reuse_any: bool = False) -> Path:
    """WORK/runs/NAME: the light model trained from scratch for ``budget_min`` minutes (reused when that run
    finished with the same command, or with any command when ``reuse_any``)."""
    out = work / "runs" / name
    argv = ["-m", "mine_o3d.train", "--dataset", str(data), "--out", str(out), "--arch", "r18", "--schedule",
            "scratch", "--time-budget", f"{budget_min:g}", "--batch-size", "4", "--evaluations", str(evaluations),
            "--split", split, "--no-progress"]
    stamp = out / "command.json"
    if stamp.is_file() and (reuse_any or json.loads(stamp.read_text()) == argv and len(rows(out)) == evaluations):
        return out
    if out.exists():
        shutil.rmtree(out)
    load = Load()
    run(*argv)
    (out / "load.json").write_text(json.dumps(load.stop()), encoding="utf-8")
    stamp.write_text(json.dumps(argv), encoding="utf-8")
    return out


def rows(run_dir: Path) -> list[dict]:
    f = run_dir / "epochs.csv"
    return list(csv.DictReader(open(f, encoding="utf-8"))) if f.is_file() else []


def score_heldout(run_dir: Path, data: Path, name: str) -> dict:
    """mine_o3d.evaluate on the run's held-out images with its last predictions."""
    out = run_dir / "scores" / name
    run("-m", "mine_o3d.evaluate", "--dataset", str(data), "--predictions", str(run_dir / "predictions.json"),
        "--images", str(run_dir / "heldout.txt"), "--out", str(out), "--quiet")
    return json.loads((out / "metrics.json").read_text())


def score_unseen(run_dir: Path, data: Path, name: str) -> dict:
    """The run's model on every image of ``data`` (``train --predict`` on links named by image id, the ids
    mapped back), scored by mine_o3d.evaluate."""
    base = run_dir / "scores" / name
    links, pred = base / "images", base / "predict"
    shutil.rmtree(base, ignore_errors=True)
    links.mkdir(parents=True)
    for img in json.loads((data / "annotations" / "instances.json").read_text())["images"]:
        (links / f"{img['id']:06d}{Path(img['file_name']).suffix}").symlink_to(data / img["file_name"])
    ckpt = sorted((run_dir / "checkpoints").glob("iter_*.pt"))[-1]
    run("-m", "mine_o3d.train", "--predict", str(links), "--weights", str(ckpt), "--out", str(pred))
    ids = {e["id"]: int(Path(e["file_name"]).stem) for e in json.loads((pred / "images.json").read_text())}
    results = json.loads((pred / "predictions.json").read_text())
    for r in results:
        r["image_id"] = ids[r["image_id"]]
    (base / "predictions.json").write_text(json.dumps(results), encoding="utf-8")
    run("-m", "mine_o3d.evaluate", "--dataset", str(data), "--predictions", str(base / "predictions.json"),
        "--out", str(base / "eval"), "--quiet")
    return json.loads((base / "eval" / "metrics.json").read_text())


def pct(v) -> str:
    return "–" if v in (None, "") else f"{100 * float(v):.2f}"


def class_table(metrics: dict, label: str) -> str:
    """Per class and overall: mask AP (Kilian et al.'s "IoU"), instance IoU, PQ, SQ, RQ; Kilian et al.'s rows below."""
    keys = ("segm_ap", "segm_ap50", "instance_iou", "pq", "sq", "rq")
    body = [[f"{label}: {c}", *(pct(metrics["per_class"].get(c, {}).get(k)) for k in keys),
             str(metrics["per_class"].get(c, {}).get("gt_instances", 0))] for c in CLASSES]
    body.append([f"**{label}: all**", *(f"**{pct(metrics[k])}**" for k in keys), str(metrics["gt_instances"])])
    for kind, fig in PAPER.items():
        body.append([f"Kilian et al., {kind} held-out (all)", f"{fig['segm_ap']:.2f}", "—", "—", f"{fig['pq']:.2f}",
                     "—", "—", "—"])
    return table(["images: class", "mask AP (Kilian et al.'s IoU)", "mask AP50", "instance IoU", "PQ", "SQ", "RQ",
                  "instances"], body)


def curve_table(run_dir: Path) -> str:
    body = [[r["iteration"], r["epochs"], f"{float(r['seconds']) / 60:.1f}", f"{float(r['loss']):.3f}",
             pct(r["segm_ap"]), pct(r["segm_ap50"]), pct(r["pq"]), pct(r["instance_iou"])] for r in rows(run_dir)]
    return table(["iteration", "epochs", "training min", "loss", "mask AP", "mask AP50", "PQ", "instance IoU"], body)


def run_facts(run_dir: Path) -> str:
    """The run's budget (from its command), iterations reached and the load while it trained."""
    argv = json.loads((run_dir / "command.json").read_text())
    budget_min = float(argv[argv.index("--time-budget") + 1])
    last = rows(run_dir)[-1]
    load = run_dir / "load.json"
    during = f", {summary(json.loads(load.read_text()))} while it trained" if load.is_file() else ""
    return (f"budget {budget_min:g} min of training, {last['iteration']} iterations of batch 4 reached "
            f"({last['epochs']} epochs, {float(last['seconds']) / 60:.1f} min){during}")


def write(name: str, title: str, body: str) -> None:
    publish(name, title, body, VALIDATION_MD)


DIFFERS = ("Kilian et al. fine-tuned COCO-pretrained R50-FPN weights (5 epochs, 16 min on a GTX 1650); this model "
           "starts from random weights, is the light ResNet-18 one (`--arch r18`) and trained for the budget above "
           "on a shared 2-core CPU.")
TEST_FRAMES = {"variations": 2, "trajectory.frames": 24}  # 48 images per unseen test set
MIX = {"pipe": 2, "valve": 10, "ladder": 2, "induction_motor": 6, "heat_exchanger": 4, "centrifugal_pump": 6}
PLAIN = {"tunnel.rock": None, "randomise": None, "camera.sensor": None, "camera.haze": None, "clutter": [],
         "lighting": {"cap_lamp_intensity": [2.5e8, 2.5e8], "lamp_spacing_m": [20.0, 20.0],
                      "lamp_intensity": [2.0e7, 2.0e7], "lamp_kelvin": [4000.0, 4000.0], "ambient": [2.5e4, 2.5e4],
                      "dim_probability": 0.0}}


def test_sets(base: dict) -> dict[str, dict]:
    """The unseen test sets: (changes to the preset) each, 48 images, seeds no training set uses."""
    mix = [dict(o, count=MIX[o["class"]]) for o in base["objects"]]
    return {"other seed": {"seed": 9001}, "rectangular profile": {"seed": 9002, "tunnel.profile.shape": "rectangular",
                                                                   "tunnel.profile.wall_height": None},
            "dim lighting": {"seed": 9003, "lighting.dim_probability": 1.0},
            "other equipment mix": {"seed": 9004, "objects": mix}}


def test_set(args, name: str, changes: dict, base: dict | None = None) -> Path:
    slug = name.replace(" ", "-")
    return dataset(args.work, f"test-{slug}", variant(base or preset(), {**TEST_FRAMES, **changes}))


def reproduce_run(args, wait: bool = True) -> tuple[Path, Path]:
    """The reproduce dataset and model; another experiment waits for a reproduce run still training."""
    data = dataset(args.work, "kilian2024", preset())
    out = args.work / "runs" / "reproduce"
    while wait and out.is_dir() and not (out / "command.json").is_file():
        print(f"waiting for the reproduce run in {out} to finish", flush=True)
        time.sleep(60)
    return data, train(args.work, "reproduce", data, args.budget_min, "frame", args.evaluations, reuse_any=wait)


def reproduce(args, load: Load) -> None:
    data, r = reproduce_run(args, wait=False)
    m = score_heldout(r, data, "heldout")
    body = (f"`trajectories/kilian2024.yaml` (329 frames of 256×256, 7 variations × 47), 300 training / "
            f"{m['images']} held-out images split by frame as Kilian et al. did (neighbouring frames of one walk "
            f"fall on both sides, so this is the easy split: `unseen` is the hard one). {run_facts(r)}"
            f"; {load.summary()}.\n\n" + class_table(m, f"held-out {m['images']}") +
            "\n\nThe learning curve on the held-out images (`epochs.csv` of the run):\n\n" + curve_table(r) +
            "\n\n" + DIFFERS)
    write("reproduce", "## reproduce: Kilian et al.'s dataset, 300 / 29", body)


def copy_overlays(run_dir: Path, name: str, n: int = 2) -> list[str]:
    src = sorted((run_dir / "scores" / name / "predict" / "overlays").glob("*.png"))
    picked = [src[len(src) * k // n + len(src) // (2 * n)] for k in range(n)]
    (ROOT / "docs" / "images").mkdir(parents=True, exist_ok=True)
    out = []
    for k, f in enumerate(picked):
        dst = ROOT / "docs" / "images" / f"validation_{name.replace(' ', '_')}_{k}.png"
        shutil.copyfile(f, dst)
        out.append(f"![{name}, image {int(f.stem)}](images/{dst.name})")
    return out


def unseen(args, load: Load) -> None:
    tests = {name: test_set(args, name, changes) for name, changes in test_sets(preset()).items()}
    if args.data_only:
        return
    _, r = reproduce_run(args)
    parts, images = [], []
    for name, data in tests.items():
        m = score_unseen(r, data, name)
        parts.append(f"**{name}** ({m['images']} images):\n\n" + class_table(m, name))
        images += copy_overlays(r, name)
    body = (f"The `reproduce` model ({run_facts(r)}) on four test sets made from "
            "`kilian2024.yaml` with seeds no training set uses, 2 variations × 24 frames each: the same walk "
            "description, and the rectangular profile, every variation dim (lights × 0.35), another count of each "
            f"class. {load.summary()}.\n\n" + "\n\n".join(parts) + "\n\n" + DIFFERS +
            "\n\nPredictions (masks scored ≥ 0.5, `train --predict` overlays):\n\n" + " ".join(images))
    write("unseen", "## unseen: test sets the model never saw", body)


def pair_table(models: dict, tests: dict, keys=("pq", "segm_ap")) -> str:
    body = [[m, *(pct(tests[t][m][k]) for t in tests for k in keys)] for m in models]
    return table(["trained on", *(f"{k.upper().replace('SEGM_AP', 'mask AP')} on {t}" for t in tests for k in keys)],
                 body)


def ablation(args, load: Load) -> None:
    plain_data = dataset(args.work, "kilian2024-plain", variant(preset(), PLAIN))
    tests = {"randomised images": test_set(args, "other seed", {"seed": 9001}),
             "plain images": test_set(args, "plain", {"seed": 9005}, variant(preset(), PLAIN))}
    if args.data_only:
        return
    off = train(args.work, "plain", plain_data, args.budget_min, "frame", args.evaluations)
    _, on = reproduce_run(args)
    models = {"features on (kilian2024)": on, "features off (plain)": off}
    scores = {t: {m: score_unseen(r, d, f"ablation {t}") for m, r in models.items()} for t, d in tests.items()}
    body = ("Two models: the `reproduce` one on `kilian2024.yaml` (rock, randomised paint and lights, the camera "
            "model with blur, noise, vignetting and haze, clutter) and one on its plain copy (smooth design "
            "profile, fixed looks and lights, a clean pinhole camera, no clutter). Each is scored on 48 unseen "
            f"images of either kind. Features on: {run_facts(on)}. Features off: {run_facts(off)}. "
            f"{load.summary()} over the whole experiment.\n\n" + pair_table(models, scores) +
            "\n\n" + DIFFERS)
    write("ablation", "## ablation: what the reality-gap features are worth", body)


def on_clutter(scores_dir: Path, data: Path, thr: float = 0.5) -> tuple[int, int]:
    """(confident predictions, those lying more than half on clutter pixels of the class maps)."""
    import cv2
    import numpy as np
    from pycocotools import mask as mask_utils

    clutter = [c["id"] for c in json.loads((data / "dataset.json").read_text())["classes"] if c["name"] == "clutter"]
    images = json.loads((data / "annotations" / "instances.json").read_text())["images"]
    files = {i["id"]: i["file_name"] for i in images}
    n = hits = 0
    for r in json.loads((scores_dir / "predictions.json").read_text()):
        if r["score"] < thr:
            continue
        f = Path(files[r["image_id"]])
        cls = cv2.imread(str(data / f.parent.parent / "classes" / f"{f.stem}.png"), cv2.IMREAD_UNCHANGED)
        m = mask_utils.decode(r["segmentation"]).astype(bool)
        n += 1
        hits += int(m.any() and np.isin(cls[m], clutter).mean() > 0.5)
    return n, hits


def clutter(args, load: Load) -> None:
    bare_data = dataset(args.work, "kilian2024-noclutter", variant(preset(), {"clutter": []}))
    data = test_set(args, "other seed", {"seed": 9001})
    if args.data_only:
        return
    bare = train(args.work, "noclutter", bare_data, args.budget_min, "frame", args.evaluations)
    _, on = reproduce_run(args)
    body = []
    for label, r in (("with clutter (kilian2024)", on), ("without clutter", bare)):
        m = score_unseen(r, data, "clutter")
        n, hits = on_clutter(r / "scores" / "clutter", data)
        pipe = m["per_class"]["pipe"]
        body.append([label, str(n), str(hits), f"{100 * hits / max(n, 1):.1f}", str(pipe["fp"]), pct(pipe["pq"]),
                     pct(m["pq"])])
    text = ("Two models trained with clutter (the `reproduce` one) and without (rails, cables, duct, rock bolts, "
            "grates: unlabelled, void in panoptic), on the 48 unseen images of the other seed (with clutter). A "
            "confident mask (score ≥ 0.5) lies on clutter when more than half of its pixels are clutter in the "
            f"class maps. With clutter: {run_facts(on)}. Without: {run_facts(bare)}. {load.summary()} over the "
            "whole experiment.\n\n"
            + table(["trained", "confident masks", "on clutter", "% on clutter", "pipe FP (PQ)", "pipe PQ", "PQ"],
                    body) + "\n\n" + DIFFERS)
    write("clutter", "## clutter: false positives on look-alikes", text)


def scale(args, load: Load) -> None:
    big_data = dataset(args.work, "kilian2024-x10", variant(preset(), {"variations": 70}))
    data = test_set(args, "other seed", {"seed": 9001})
    if args.data_only:
        return
    big = train(args.work, "scale", big_data, args.budget_min, "frame", args.evaluations)
    _, small = reproduce_run(args)
    scores = {"unseen (other seed)": {"329 images": score_unseen(small, data, "scale"),
                                      "3,290 images": score_unseen(big, data, "scale")}}
    body = (f"The same budget ({run_facts(big)} on 3,290 images) on 10× the images (70 variations "
            f"× 47 frames) against the `reproduce` model, on the 48 unseen images of the other seed. "
            f"{load.summary()}.\n\n" + pair_table({"329 images": 0, "3,290 images": 0}, scores) + "\n\n" + DIFFERS)
    write("scale", "## scale: does more data buy PQ?", body)


def summary_of_runs(args, load: Load) -> None:
    """Every finished run in WORK/runs: budget, iterations, seconds per iteration, image passes, last figures."""
    body = []
    for run_dir in sorted((args.work / "runs").iterdir()):
        if not (run_dir / "command.json").is_file():
            continue
        argv = json.loads((run_dir / "command.json").read_text())
        last = rows(run_dir)[-1]
        it, secs = int(last["iteration"]), float(last["seconds"])
        body.append([run_dir.name, Path(argv[argv.index("--dataset") + 1]).name, argv[argv.index("--time-budget") + 1],
                     str(it), f"{secs / it:.1f}", str(it * 4), last["epochs"], pct(last["segm_ap50"]),
                     pct(last["segm_ap"]), pct(last["pq"])])
    text = ("Every model trained above, from its run folder (Kilian et al.'s schedule: 750 iterations of batch 2, "
            "1,500 image passes, from COCO weights). The last three columns are on the run's own held-out "
            "images.\n\n"
            + table(["run", "trained on", "budget, min", "iterations", "s / iteration", "image passes", "epochs",
                     "mask AP50", "mask AP", "PQ"], body))
    write("summary", "## What the budget bought", text)


EXPERIMENTS = {"reproduce": reproduce, "unseen": unseen, "ablation": ablation, "clutter": clutter, "scale": scale,
               "summary": summary_of_runs}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("experiment", choices=tuple(EXPERIMENTS))
    p.add_argument("--budget-min", type=float, default=35.0, help="minutes of training per model")
    p.add_argument("--evaluations", type=int, default=4, help="held-out scorings per training run")
    p.add_argument("--work", type=Path, default=Path("/work/val"), help="datasets, runs and scores (outside the repo)")
    p.add_argument("--data-only", action="store_true", help="make the experiment's datasets and stop")
    args = p.parse_args(argv)
    load = Load()
    t0 = time.perf_counter()
    EXPERIMENTS[args.experiment](args, load)
    print(f"{args.experiment}: {(time.perf_counter() - t0) / 60:.1f} min", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
