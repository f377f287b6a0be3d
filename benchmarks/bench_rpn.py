"""The oriented-anchor two-stage detector (course_lib.rpn): speed, top-1 and top-5, anchor scales, modalities.

Data:

* the **fresh-seed test set**, ``course_lib.datasets.ensure('test')``: scenes
  of the reserved seed ``synthetic.seeds.TEST_SEED`` that no training,
  validation or tuning set uses (built into data/generated/test on first
  use).  ``--quick`` does not build it: it takes its first scenes when it is
  there, else renders a few scenes of the same reserved seed range;
* the **trainer's splits** of data/generated/small (data/tiny when it is
  missing): the test side of the image-wise split ``train rpn`` makes
  (``rpn_training.split_scenes``, seed printed), which the shipped
  checkpoints were not trained on; and the test side of the object-wise split
  (``lenz.training.split_scenes``, the one ``train lenz`` makes), of which
  only the scenes outside the image-wise train side are scored, since the
  shipped checkpoints trained on the others (synthetic objects are unique per
  scene, so object-wise is in effect image-wise here).

Only scenes with at least one positive grasp are scored, as Cornell
evaluations count.  Metric: the rectangle metric (IoU > 0.25, angle within
30 degrees), top-1 and top-5 (an image counts when any of its first five
rectangles is right).

Rows:

* (a) inference speed at 260 x 346 with torch and cv2 at 2 threads (the
  issue's 2 cores), frames per second of each shipped checkpoint's
  ``predict`` (input, both stages, NMS): beside the paper's published 8 fps on
  a GPU (a stated figure; the issue's target is 10 fps, a ratio of 1.25) and
  beside the Lenz detector (cascade search) timed on the same scenes in the
  same run;
* (b) top-1 and top-5 of the four shipped checkpoints on the fresh set,
  beside the Lenz detector and the mask_pca baseline (fitted on the small
  set's image-wise train side) on the same scenes, and beside the issue's
  targets (rgbd top-1 >= 92 %, rgb >= 85 %);
* (c) the same on the trainer's image-wise split and on its object-wise
  split, beside the paper's published 94.3 % image-wise and 90.6 % object-wise
  (on its own data: a reference, not a comparison);
* (d) the anchor-scale ablation (Jiang et al.'s Table 1, in direction): three
  detectors trained here with the same reduced budget on the same subset of
  the image-wise train side (modality ``ABLATION_MODALITY``; scales (8, 16,
  32), (4, 8, 16) and (4, 8, 16, 32); training seed printed), top-1 and top-5
  on the same fresh scenes, each beside the full set (4, 8, 16, 32);
* (e) the modality table (Table 3, in direction) from the shipped
  checkpoints on the fresh set: colour, depth and rgd beside the multimodal
  rgbd.

A missing shipped checkpoint is replaced by a detector trained here with the
ablation budget, and the rows say so.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._harness import Row

SEED = 0
ABLATION_SCALES = ((8, 16, 32), (4, 8, 16), (4, 8, 16, 32))
ABLATION_MODALITY = "depth"  # one stream (the budget), and the fastest learner of the four (its shipped run led from epoch 3 on)
TARGET_TOP1 = {"rgbd": 92.0, "rgb": 85.0}  # the issue's, in percent
PAPER_FPS = 8.0  # Jiang et al. 2021, on a GPU
TARGET_FPS = 10.0
PAPER_TOP1 = {"image-wise": 94.3, "object-wise": 90.6}  # Jiang et al. 2021's multimodal figures, on their data

#: the reduced training budgets of (d) (and of a stand-in for a missing shipped checkpoint)
BUDGET = {"quick": {"scenes": 8, "epochs": 1}, "full": {"scenes": 240, "epochs": 20}}
#: scenes scored per set, and frames timed
SIZES = {"quick": {"fresh": 6, "split": 6, "ablation": 6, "frames": 4, "lenz_frames": 2},
         "full": {"fresh": None, "split": None, "ablation": 100, "frames": 30, "lenz_frames": 10}}


def _threads(n: int) -> None:
    import cv2
    import torch

    torch.set_num_threads(n)
    cv2.setNumThreads(n)


def _small():
    """The small set (data/tiny when it is missing) and its name."""
    from course_lib import datasets

    try:
        return datasets.load("small"), "small"
    except FileNotFoundError:
        return datasets.load("tiny"), "tiny"


def _fresh(quick: bool, n: int | None) -> tuple[list, str]:
    """The fresh-seed test set's scenes with a positive grasp (the first ``n``), and how they were obtained."""
    from course_lib import datasets

    if not quick:
        ds = datasets.ensure("test", progress=True)
        scenes = [s for s in ds if len(s["grasps"])]
        return scenes[:n], f"the fresh-seed test set (datasets.ensure('test'), seed {_test_seed()})"
    try:
        ds = datasets.load("test")
        scenes = [s for s in (ds[i] for i in range(min(len(ds), 3 * n))) if len(s["grasps"])][:n]
        return scenes, f"the first {len(scenes)} scenes of the fresh-seed test set (seed {_test_seed()})"
    except FileNotFoundError:
        from course_lib.datasets.synthetic import render_scene
        from course_lib.datasets.synthetic.seeds import scene_seed

        out, i = [], 0
        while len(out) < n and i < 10 * n:
            s = render_scene(scene_seed(_test_seed(), i))
            i += 1
            if len(s["grasps"]):
                out.append(s)
        return out, f"{len(out)} scenes rendered from the test set's reserved seed {_test_seed()} (--quick)"


def _test_seed() -> int:
    from course_lib.datasets.synthetic.seeds import TEST_SEED

    return TEST_SEED


def _positives(samples) -> list:
    return [s for s in samples if len(s["grasps"])]


def _scores(det, samples: list) -> dict:
    """Top-1 and top-5 (in %) of ``det`` on ``samples``, and its wall-clock seconds per image."""
    from course_lib.metrics import evaluate

    t0 = time.perf_counter()
    preds = [det.predict(s) for s in samples]
    per_image = (time.perf_counter() - t0) / max(1, len(samples))
    return {"top1": 100 * evaluate(preds, samples, top_k=1)["accuracy"],
            "top5": 100 * evaluate(preds, samples, top_k=5)["accuracy"], "seconds": per_image}


def _fps(det, samples: list) -> float:
    """Frames per second of ``det.predict`` over ``samples`` (after one warm-up call), torch and cv2 at 2 threads."""
    _threads(2)
    try:
        det.predict(samples[0])
        t0 = time.perf_counter()
        for s in samples:
            det.predict(s)
        return len(samples) / (time.perf_counter() - t0)
    finally:
        _threads(1)


def _train(train: list, modality: str, scales, budget: dict, seed: int):
    from course_lib.rpn_training import train_rpn

    return train_rpn(train[: budget["scenes"]], modality, epochs=budget["epochs"], scales=tuple(scales), seed=seed,
                     progress=False, log=lambda msg: None)


def run(quick: bool = False, seed: int = SEED) -> list[Row]:
    from course_lib import datasets
    from course_lib.baselines import MaskPCABaseline
    from course_lib.lenz.detector import DEFAULT_CHECKPOINT, LenzDetector
    from course_lib.lenz.training import split_scenes as object_wise_split
    from course_lib.rpn import DEFAULT_CHECKPOINTS, MODALITIES, TwoStageGraspDetector
    from course_lib.rpn_training import split_scenes

    mode = "quick" if quick else "full"
    size, budget = SIZES[mode], BUDGET[mode]
    _threads(1)
    ds, name = _small()
    shipped = {m: TwoStageGraspDetector.from_checkpoint(DEFAULT_CHECKPOINTS[m]) for m in MODALITIES
               if DEFAULT_CHECKPOINTS[m].is_file()}
    recorded = {((d.info.get("split") or {}).get("seed", seed), (d.info.get("split") or {}).get("ratio", 0.8))
                for d in shipped.values()}  # the split train rpn made for the shipped checkpoints
    split_seed, ratio = next(iter(recorded)) if len(recorded) == 1 else (seed, 0.8)
    if len(recorded) > 1:
        print(f"bench_rpn: warning: the shipped checkpoints were trained on different splits (seed, ratio: "
              f"{sorted(recorded)}); the split of seed {seed} is scored, so some may have trained on its scenes")
    parts = split_scenes(len(ds), seed=split_seed, ratio=ratio, val_fraction=0.1)
    trained_on = set(np.concatenate([parts["train"], parts["val"]]).tolist())
    subset = lambda pos: datasets.load(name, split=[ds.indices[int(i)] for i in pos])  # noqa: E731
    image_test = _positives(subset(parts["test"]))[: size["split"]]
    obj = object_wise_split(ds, seed=split_seed)
    obj_pos = [int(i) for i in obj["test"] if int(i) not in trained_on]
    object_test = _positives(subset(obj_pos))[: size["split"]]
    fresh, fresh_note = _fresh(quick, size["fresh"])
    rng = np.random.default_rng(seed)
    train_pos = np.sort(rng.choice(parts["train"], min(budget["scenes"], len(parts["train"])), replace=False))
    train = list(subset(train_pos))
    pca = MaskPCABaseline.from_samples(_positives(subset(parts["train"])))
    ablation_fresh = fresh[: size["ablation"]]
    print(f"bench_rpn: fresh scenes: {fresh_note}, {len(fresh)} with a positive grasp scored; trainer's splits "
          f"of {name!r}: image-wise (rpn_training.split_scenes, seed {split_seed}, {ratio:.0%} train) "
          f"{len(parts['train'])} train / {len(parts['val'])} validation / {len(parts['test'])} test, "
          f"{len(image_test)} test scenes with a positive grasp scored; object-wise (lenz split_scenes, seed "
          f"{split_seed}) {len(obj['test'])} test scenes, of which {len(obj_pos)} outside the image-wise train "
          f"side, {len(object_test)} with a positive grasp scored; reduced training: {len(train)} scenes drawn "
          f"with seed {seed}, {budget['epochs']} epoch(s), training seed {seed}; mask_pca fitted on the "
          "image-wise train side")

    # --- the detectors: the four shipped checkpoints (or stand-ins), Lenz, mask_pca ----------------
    dets, notes = {}, {}
    for m in MODALITIES:
        if m in shipped:
            dets[m] = shipped[m]
            notes[m] = f"data/checkpoints/rpn_{m}.pt"
        else:
            dets[m] = _train(train, m, (4, 8, 16, 32), budget, seed)
            notes[m] = f"no data/checkpoints/rpn_{m}.pt: a reduced detector trained here"
    if DEFAULT_CHECKPOINT.is_file():
        lenz, lenz_note = LenzDetector.from_checkpoint(DEFAULT_CHECKPOINT), "data/checkpoints/lenz.pt, cascade"
    else:
        from course_lib.lenz.training import train_lenz

        lenz = train_lenz(train, small_sizes=(16, 16), large_sizes=(32, 32), pretrain_epochs=1, finetune_epochs=3,
                          hard_negative_rounds=0, seed=seed, progress=False)
        lenz_note = "no data/checkpoints/lenz.pt: a reduced Lenz detector trained here, cascade"
    rows: list[Row] = []

    # --- (a) speed at 260 x 346, 2 threads --------------------------------------------------------
    frames = fresh[: size["frames"]]
    lenz_fps = _fps(lenz, fresh[: size["lenz_frames"]])
    for m in MODALITIES:
        fps = _fps(dets[m], frames)
        rows.append(Row(f"rpn_{m}: frames/s at 260x346, 2 threads", fps, "fps", "Jiang 2021 on a GPU (stated)",
                        PAPER_FPS, True, TARGET_FPS / PAPER_FPS,
                        f"target {TARGET_FPS:g} fps; predict over {len(frames)} fresh scenes; {notes[m]}"))
        rows.append(Row(f"rpn_{m}: frames/s at 260x346, 2 threads", fps, "fps", "lenz (cascade), same run",
                        lenz_fps, True, None, f"{lenz_note}; {min(len(fresh), size['lenz_frames'])} scenes"))

    # --- (b), (c) top-1 / top-5 on the fresh set and the trainer's splits -------------------------
    sets = {"fresh set": fresh, "image-wise split": image_test, "object-wise split": object_test}
    score = {(s, m): _scores(dets[m], samples) for s, samples in sets.items() for m in MODALITIES if samples}
    peers = {s: {"lenz": _scores(lenz, samples), "mask_pca": _scores(pca, samples)} for s, samples in sets.items()
             if samples}
    for where, samples in sets.items():
        if not samples:
            continue
        n = f"{len(samples)} scenes"
        for m in MODALITIES:
            r = score[(where, m)]
            for k in ("top1", "top5"):
                label = f"rpn_{m} {k[:3]}-{k[3]}, {where}"
                if where == "fresh set" and k == "top1" and m in TARGET_TOP1:
                    rows.append(Row(label, r[k], "%", "issue target", TARGET_TOP1[m], True, 1.0, f"{n}; {notes[m]}"))
                rows.append(Row(label, r[k], "%", "lenz, same scenes", peers[where]["lenz"][k], True, None,
                                f"{n}; {lenz_note}"))
                rows.append(Row(label, r[k], "%", "mask_pca, same scenes", peers[where]["mask_pca"][k], True, None,
                                f"{n}; one rectangle per object mask"))
            if m == "rgbd" and where != "fresh set":
                paper = PAPER_TOP1[where.split()[0]]
                rows.append(Row(f"rpn_rgbd top-1, {where}", score[(where, m)]["top1"], "%",
                                f"Jiang 2021 {where.split()[0]} (stated)", paper, True, None,
                                "published on the paper's own data: a reference, not a comparison"))

    # --- (d) the anchor-scale ablation (Table 1, in direction) ------------------------------------
    abl = {}
    for scales in ABLATION_SCALES:
        t0 = time.perf_counter()
        det = _train(train, ABLATION_MODALITY, scales, budget, seed)
        abl[scales] = {**_scores(det, ablation_fresh), "train_s": time.perf_counter() - t0}
    full = abl[(4, 8, 16, 32)]
    how = (f"{ABLATION_MODALITY}, {len(train)} training scenes, {budget['epochs']} epoch(s), seed {seed}; "
           f"{len(ablation_fresh)} fresh scenes")
    for scales in ABLATION_SCALES:
        r = abl[scales]
        for k in ("top1", "top5"):
            rows.append(Row(f"scales {','.join(map(str, scales))}: {k[:3]}-{k[3]}", r[k], "%", "scales 4,8,16,32",
                            full[k], True, None, f"{how}; trained in {r['train_s']:.0f} s"))

    # --- (e) the modality table (Table 3, in direction) -------------------------------------------
    for m in MODALITIES[:-1] if MODALITIES[-1] == "rgbd" else MODALITIES:
        for k in ("top1", "top5"):
            rows.append(Row(f"modality {m}: {k[:3]}-{k[3]}, fresh set", score[("fresh set", m)][k], "%",
                            "rgbd (multimodal)", score[("fresh set", "rgbd")][k], True, None,
                            f"{len(fresh)} fresh scenes; {notes[m]}"))
    return rows
