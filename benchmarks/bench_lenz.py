"""The Lenz-style detector (course_lib.lenz): top-1 accuracy, network evaluations and time per image.

Data: the held-out scenes of data/generated/small (data/tiny if it is
missing; ``--quick``: the first 8 of them), split object-wise with ``course_lib.lenz.training.split_scenes``
(seed printed; synthetic objects are unique per scene, so the split is in
effect image-wise).  Only test scenes with at least one positive grasp are
scored (no detector can be right on the others).  Metric: the rectangle
metric, top-1 (IoU > 0.25, angle within 30 degrees).

Rows:

* accuracy of the shipped detector (data/checkpoints/lenz.pt, cascade
  search) beside the issue's target of 80 %, Lenz et al. (2015)'s published
  73.9 % on Cornell (a different data set: a reference, not a comparison),
  and the MaskCentreBaseline floor measured here on the same scenes;
* ablations, each trained here at reduced size (150 of the training
  scenes, small 50/50 and large 100/100 networks, 3 pre-training epochs
  per layer, 8 of fine-tuning, seed printed) and scored with the
  closed-loop search on the same test scenes: SSAE
  pre-training against random initialisation (fine-tuned only), the
  structured multimodal penalty against none, and the whitening's mask
  scaling against none;
* the three searches of the shipped detector on the same scenes:
  evaluations per image and accuracy of the closed loop against the
  exhaustive sliding window (targets: >= 8x fewer evaluations, accuracy at
  least equal; the closed loop draws its samples, so its accuracy is also
  given as the mean over loop seeds 0-3, 0-1 with ``--quick``), the
  cascade against the exhaustive window, and seconds per image (one
  thread, like every other row, beside Lenz's 13.5 s in MATLAB);
* the cascade's full-image time with torch and cv2 set to 2 threads for
  that row only (the harness pins 1), beside the 2 s target.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._harness import Row

SEED = 0


def _data(quick: bool):
    from course_lib import datasets

    try:
        ds = datasets.load("small")
        name = "small"
    except FileNotFoundError:
        ds = datasets.load("tiny")
        name = "tiny"
    return ds, name


def _threads(n: int) -> None:
    import cv2
    import torch

    torch.set_num_threads(n)
    cv2.setNumThreads(n)


def _accuracy(det, samples, search: str, seed: int = 0) -> dict:
    from course_lib.lenz.evaluation import evaluate_detector

    return evaluate_detector(det, samples, search=search, seed=seed)


def run(quick: bool = False, seed: int = SEED) -> list[Row]:
    from course_lib.baselines import MaskCentreBaseline
    from course_lib.lenz.detector import DEFAULT_CHECKPOINT, LenzDetector
    from course_lib.lenz.training import split_scenes, train_lenz
    from course_lib.metrics import evaluate

    _threads(1)
    ds, name = _data(quick)
    samples = [ds[i] for i in range(len(ds))]
    parts = split_scenes(samples, seed=seed)
    test_all = [samples[i] for i in parts["test"]]
    test = [s for s in test_all if len(s["grasps"])]
    if quick:
        test = test[:8]
    rng = np.random.default_rng(seed)
    n_train = 12 if quick else 150
    train_pos = np.sort(rng.choice(parts["train"], min(n_train, len(parts["train"])), replace=False))
    train = [samples[i] for i in train_pos]
    print(f"bench_lenz: data {name!r}, object-wise split seed {seed}: {len(parts['train'])} train / "
          f"{len(parts['test'])} test scenes; scoring {len(test)} test scenes with a positive grasp")
    rows: list[Row] = []
    where = f"{len(test)} held-out {name} scenes, seed {seed}"

    # --- the shipped detector, its floor and the published figure ---------------------------
    if DEFAULT_CHECKPOINT.is_file():
        det = LenzDetector.from_checkpoint(DEFAULT_CHECKPOINT)
        det_note = f"data/checkpoints/lenz.pt ({det.info.get('n_train_scenes', '?')} training scenes)"
    else:
        det = train_lenz(train, small_sizes=(16, 16), large_sizes=(32, 32), pretrain_epochs=1, finetune_epochs=3,
                         hard_negative_rounds=0, seed=seed, progress=False)
        det_note = "no data/checkpoints/lenz.pt: a reduced detector trained here"
    res = {s: _accuracy(det, test, s) for s in ("cascade", "exhaustive", "closed_loop")}
    base = MaskCentreBaseline.from_samples(train)
    floor = evaluate([base.predict(s) for s in test], test)["accuracy"]
    acc = 100 * res["cascade"]["accuracy"]
    rows.append(Row("lenz top-1 accuracy, cascade", acc, "%", "issue target", 80.0, True, 1.0,
                    f"{where}; {det_note}"))
    rows.append(Row("lenz top-1 accuracy, cascade", acc, "%", "Lenz 2015 on Cornell", 73.9, True, None,
                    "published figure on Cornell, not the same data: a reference only"))
    rows.append(Row("lenz top-1 accuracy, cascade", acc, "%", "MaskCentreBaseline (floor)", 100 * floor, True, None,
                    "the floor: one grasp at each object's mask centre, mean size, angle 0; same scenes"))

    # --- the searches -------------------------------------------------------------------------
    ex, cl, ca = res["exhaustive"], res["closed_loop"], res["cascade"]
    rows.append(Row("closed loop: network evaluations/image", cl["evaluations_per_image"], "", "exhaustive window",
                    ex["evaluations_per_image"], False, 8.0,
                    f"closed loop: {cl['n_small_per_image']:.0f} small + {cl['n_large_per_image']:.0f} large"))
    rows.append(Row("closed loop: top-1 accuracy", 100 * cl["accuracy"], "%", "exhaustive window",
                    100 * ex["accuracy"], True, 1.0, "Wang 2016 report about 8x faster and +1.3 %"))
    # the loop draws its samples: the same test scenes under other loop seeds show its spread
    loop_seeds = (0, 1) if quick else (0, 1, 2, 3)
    spread = [100 * cl["accuracy"]] + [100 * _accuracy(det, test, "closed_loop", k)["accuracy"] for k in loop_seeds[1:]]
    rows.append(Row(f"closed loop: top-1, mean of seeds {loop_seeds[0]}-{loop_seeds[-1]}",
                    float(np.mean(spread)), "%", "exhaustive window", 100 * ex["accuracy"], True, 1.0,
                    "per seed: " + ", ".join(f"{a:.1f}" for a in spread) + " %"))
    rows.append(Row("cascade: top-1 accuracy", 100 * ca["accuracy"], "%", "exhaustive window", 100 * ex["accuracy"],
                    True, None, f"cascade: {ca['n_small_per_image']:.0f} small + {ca['n_large_per_image']:.0f} "
                    "large evaluations/image"))
    for search in ("cascade", "exhaustive", "closed_loop"):
        rows.append(Row(f"{search}: seconds/image (1 thread)", res[search]["seconds_per_image"], "s",
                        "Lenz 2015 (MATLAB)", 13.5, False, None,
                        "segmentation, channels, candidates and scores; Lenz's figure is from his paper"))

    # --- full-image time on 2 cores -------------------------------------------------------------
    _threads(2)
    try:
        timed = test[: 6 if quick else 30]
        det.predict(timed[0])  # warm up
        t0 = time.perf_counter()
        for s in timed:
            det.predict(s, "cascade")
        per_image = (time.perf_counter() - t0) / len(timed)
    finally:
        _threads(1)
    rows.append(Row("cascade: seconds/image, 2 threads", per_image, "s", "issue target", 2.0, False, 1.0,
                    f"torch and cv2 set to 2 threads for this row only (the harness pins 1); {len(timed)} scenes"))

    # --- ablations, trained here at reduced size ------------------------------------------------
    kw = dict(small_sizes=(16, 16), large_sizes=(32, 32), pretrain_epochs=1, finetune_epochs=3, n_random=24,
              max_pretrain_patches=2000) if quick else dict(
              small_sizes=(50, 50), large_sizes=(100, 100), pretrain_epochs=3, finetune_epochs=8,
              max_pretrain_patches=10_000)
    variants = {
        "pretrained": dict(),
        "no pre-training": dict(pretrain=False),
        "no structured penalty": dict(structured=False),
        "no mask scaling": dict(mask_scaling=False),
    }
    abl = {}
    for label, extra in variants.items():
        d = train_lenz(train, hard_negative_rounds=0, seed=seed, progress=False, **kw, **extra)
        abl[label] = 100 * _accuracy(d, test, "closed_loop")["accuracy"]
    size = f"{len(train)} training scenes, nets {kw['small_sizes']}/{kw['large_sizes']}, closed-loop search"
    rows.append(Row("ablation: SSAE pre-training", abl["pretrained"], "%", "random init, fine-tuned only",
                    abl["no pre-training"], True, None, size))
    rows.append(Row("ablation: structured penalty", abl["pretrained"], "%", "no structured penalty",
                    abl["no structured penalty"], True, None, size))
    rows.append(Row("ablation: mask scaling", abl["pretrained"], "%", "no mask scaling", abl["no mask scaling"],
                    True, None, size + "; Lenz: 73.9 % with it, 39.9 % without, on Cornell"))
    return rows
