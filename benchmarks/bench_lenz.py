"""The Lenz-style detector (course_lib.lenz): top-1 accuracy, network evaluations and wall-clock time per image.

Data:

* the **fresh-seed test set**, ``course_lib.datasets.ensure('test')``: scenes
  from the reserved seed ``synthetic.seeds.TEST_SEED`` that no training,
  validation or tuning set uses (built into data/generated/test on first use,
  a minute or two).  ``--quick`` does not build it: it uses it when it is
  there, else renders 4 scenes of the same reserved seed range (the first
  scenes of that set, light, no shadows; labelled as such);
* the **trainer's split**: the held-out scenes of data/generated/small
  (data/tiny if it is missing; ``--quick``: 8 of them), split object-wise with
  ``course_lib.lenz.training.split_scenes`` (seed printed).

Only scenes with at least one positive grasp are scored, as Cornell
evaluations count (no detector can be right on the others).  Metric: the
rectangle metric, top-1 (IoU > 0.25, angle within 30 degrees).

Rows:

* accuracy of the shipped detector (data/checkpoints/lenz.pt, cascade search)
  on the fresh set beside the issue's 85 % target, and on the trainer's split
  beside the fresh set; Lenz et al. (2015)'s published 73.9 % on Cornell (a
  reference, not a comparison) and the MaskCentreBaseline floor on the same
  fresh scenes;
* the three searches of the shipped detector on the same fresh scenes, one
  after the other on each scene (the order rotated scene by scene, so a change
  in machine load falls on all three alike), one thread each: wall-clock
  seconds per image (segmentation, channels, candidates, scores; the closed
  loop against the exhaustive window, target >= 4x, and against the cascade)
  beside network evaluations per image (target >= 8x fewer, Wang 2016's
  figure), and top-1 accuracy (the closed loop at least the exhaustive
  window's);
* per training seed (0, 1, 2; ``--quick``: 0): a detector trained here at the
  ablation size, the closed loop against the exhaustive window on the same
  fresh scenes: top-1 and wall-clock ratio;
* the cascade's full-image time with torch and cv2 set to 2 threads for that
  row only (the harness pins 1), beside the 2 s target;
* ablations, each trained here at reduced size (150 of the training scenes,
  small 50/50 and large 100/100 networks, 3 pre-training epochs per layer, 8 of
  fine-tuning, seed printed) and scored with the closed loop on the same fresh
  scenes: SSAE pre-training against random initialisation (fine-tuned only),
  the structured multimodal penalty (Lenz's smooth-L0 form, the default)
  against none and against GraspLab's own size-weighted L1 form, and the
  whitening's mask scaling against none.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._harness import Row

SEED = 0
TRAIN_SEEDS = (0, 1, 2)
SEARCHES = ("closed_loop", "cascade", "exhaustive")


def _data(quick: bool):
    from course_lib import datasets

    try:
        return datasets.load("small"), "small"
    except FileNotFoundError:
        return datasets.load("tiny"), "tiny"


def _fresh(quick: bool) -> tuple[list, str]:
    """The fresh-seed test set's scenes with a positive grasp, and how they were obtained."""
    from course_lib import datasets

    if not quick:
        ds = datasets.ensure("test", progress=True)
        return [s for s in ds if len(s["grasps"])], "the fresh-seed test set (datasets.ensure('test'))"
    try:
        ds = datasets.load("test")
        return [s for s in (ds[i] for i in range(min(len(ds), 12))) if len(s["grasps"])][:4], \
            "4 scenes of the fresh-seed test set"
    except FileNotFoundError:
        from course_lib.datasets.synthetic import render_scene
        from course_lib.datasets.synthetic.seeds import TEST_SEED, scene_seed

        out, i = [], 0
        while len(out) < 4 and i < 40:
            s = render_scene(scene_seed(TEST_SEED, i))
            i += 1
            if len(s["grasps"]):
                out.append(s)
        return out, f"4 scenes rendered from the test set's reserved seed {TEST_SEED} (light, no shadows; --quick)"


def _threads(n: int) -> None:
    import cv2
    import torch

    torch.set_num_threads(n)
    cv2.setNumThreads(n)


def compare_searches(det, samples, searches=SEARCHES, seed: int = 0) -> dict:
    """Each search on each sample, the searches one after the other per sample (order rotated per sample).

    Returns {search: {'accuracy', 'seconds_per_image' (wall), 'cpu_per_image', 'evaluations_per_image',
    'n_small_per_image', 'n_large_per_image'}}.
    """
    from course_lib.metrics import evaluate

    preds = {s: [] for s in searches}
    wall = {s: [] for s in searches}
    cpu = {s: [] for s in searches}
    stats = {s: [] for s in searches}
    for i, sample in enumerate(samples):
        order = list(searches[i % len(searches):]) + list(searches[:i % len(searches)])
        for name in order:
            t, c = time.perf_counter(), time.process_time()
            ex = det.explain(sample, name, seed=seed)
            wall[name].append(time.perf_counter() - t)
            cpu[name].append(time.process_time() - c)
            preds[name].append(ex.predictions)
            stats[name].append(ex.stats)
    out = {}
    for name in searches:
        st = stats[name]
        out[name] = {
            "accuracy": evaluate(preds[name], list(samples))["accuracy"],
            "seconds_per_image": float(np.mean(wall[name])),
            "cpu_per_image": float(np.mean(cpu[name])),
            "evaluations_per_image": float(np.mean([x["n_evaluations"] for x in st])),
            "n_small_per_image": float(np.mean([x["n_small"] for x in st])),
            "n_large_per_image": float(np.mean([x["n_large"] for x in st])),
        }
    return out


def run(quick: bool = False, seed: int = SEED) -> list[Row]:
    from course_lib.baselines import MaskCentreBaseline
    from course_lib.lenz.detector import DEFAULT_CHECKPOINT, LenzDetector
    from course_lib.lenz.evaluation import evaluate_detector
    from course_lib.lenz.training import split_scenes, train_lenz
    from course_lib.metrics import evaluate

    _threads(1)
    ds, name = _data(quick)
    samples = [ds[i] for i in range(len(ds))]
    parts = split_scenes(samples, seed=seed)
    split = [s for s in (samples[i] for i in parts["test"]) if len(s["grasps"])]
    if quick:
        split = split[:8]
    fresh, fresh_note = _fresh(quick)
    rng = np.random.default_rng(seed)
    n_train = 12 if quick else 150
    train_pos = np.sort(rng.choice(parts["train"], min(n_train, len(parts["train"])), replace=False))
    train = [samples[i] for i in train_pos]
    print(f"bench_lenz: fresh scenes: {fresh_note}, {len(fresh)} with a positive grasp; trainer's split: data "
          f"{name!r}, object-wise split seed {seed}: {len(parts['train'])} train / {len(parts['test'])} test "
          f"scenes, {len(split)} with a positive grasp; reduced-size training: {len(train)} scenes drawn with "
          f"seed {seed}, training seeds {TRAIN_SEEDS[:1] if quick else TRAIN_SEEDS}; closed-loop seed 0")
    rows: list[Row] = []
    where = f"{len(fresh)} fresh scenes"

    # --- the shipped detector: fresh set, trainer's split, floor, published figure -----------------
    if DEFAULT_CHECKPOINT.is_file():
        det = LenzDetector.from_checkpoint(DEFAULT_CHECKPOINT)
        det_note = f"data/checkpoints/lenz.pt ({det.info.get('n_train_scenes', '?')} training scenes)"
    else:
        det = train_lenz(train, small_sizes=(16, 16), large_sizes=(32, 32), pretrain_epochs=1, finetune_epochs=3,
                         hard_negative_rounds=0, seed=seed, progress=False)
        det_note = "no data/checkpoints/lenz.pt: a reduced detector trained here"
    res = compare_searches(det, fresh)
    on_split = evaluate_detector(det, split, "cascade")["accuracy"]
    base = MaskCentreBaseline.from_samples(train)
    floor = evaluate([base.predict(s) for s in fresh], fresh)["accuracy"]
    acc = 100 * res["cascade"]["accuracy"]
    rows.append(Row("lenz top-1, cascade, fresh set", acc, "%", "issue target", 85.0, True, 1.0,
                    f"{where} ({fresh_note}); {det_note}"))
    rows.append(Row("lenz top-1, cascade, fresh set", acc, "%", f"trainer's split ({name})", 100 * on_split, True,
                    None, f"{len(split)} held-out {name} scenes with a positive grasp, split seed {seed}"))
    rows.append(Row("lenz top-1, cascade, fresh set", acc, "%", "Lenz 2015 on Cornell", 73.9, True, None,
                    "published figure on Cornell, not the same data: a reference only"))
    rows.append(Row("lenz top-1, cascade, fresh set", acc, "%", "MaskCentreBaseline (floor)", 100 * floor, True, None,
                    "the floor: one grasp at each object's mask centre, mean size, angle 0; same scenes"))

    # --- the searches: wall-clock beside the counts, same scenes, same thread -----------------------
    cl, ca, ex = res["closed_loop"], res["cascade"], res["exhaustive"]
    rows.append(Row("closed loop: wall-clock s/image (1 thread)", cl["seconds_per_image"], "s", "exhaustive window",
                    ex["seconds_per_image"], False, 4.0,
                    f"CPU s/image {cl['cpu_per_image']:.3f} vs {ex['cpu_per_image']:.3f}; {where}, the searches "
                    "interleaved per scene; segmentation, channels, candidates and scores"))
    rows.append(Row("closed loop: wall-clock s/image (1 thread)", cl["seconds_per_image"], "s", "cascade",
                    ca["seconds_per_image"], False, None, f"CPU s/image {ca['cpu_per_image']:.3f} for the cascade"))
    rows.append(Row("closed loop: network evaluations/image", cl["evaluations_per_image"], "", "exhaustive window",
                    ex["evaluations_per_image"], False, 8.0,
                    f"closed loop: {cl['n_small_per_image']:.0f} small + {cl['n_large_per_image']:.0f} large; "
                    "Wang 2016 report about 8x faster"))
    rows.append(Row("closed loop: top-1 accuracy", 100 * cl["accuracy"], "%", "exhaustive window",
                    100 * ex["accuracy"], True, 1.0, "Wang 2016 report +1.3 %; loop seed 0"))
    rows.append(Row("cascade: top-1 accuracy", 100 * ca["accuracy"], "%", "exhaustive window", 100 * ex["accuracy"],
                    True, None, f"cascade: {ca['n_small_per_image']:.0f} small + {ca['n_large_per_image']:.0f} "
                    "large evaluations/image"))
    for search in SEARCHES:
        rows.append(Row(f"{search}: wall-clock s/image (1 thread)", res[search]["seconds_per_image"], "s",
                        "Lenz 2015 (MATLAB)", 13.5, False, None, "Lenz's figure is from his paper"))

    # --- full-image time on 2 cores -------------------------------------------------------------
    _threads(2)
    try:
        timed = fresh[: 6 if quick else 30]
        det.predict(timed[0])  # warm up
        t0 = time.perf_counter()
        for s in timed:
            det.predict(s, "cascade")
        per_image = (time.perf_counter() - t0) / len(timed)
    finally:
        _threads(1)
    rows.append(Row("cascade: seconds/image, 2 threads", per_image, "s", "issue target", 2.0, False, 1.0,
                    f"torch and cv2 set to 2 threads for this row only (the harness pins 1); {len(timed)} scenes"))

    # --- detectors trained here at reduced size: per training seed, and the ablations ---------------
    kw = dict(small_sizes=(16, 16), large_sizes=(32, 32), pretrain_epochs=1, finetune_epochs=3, n_random=24,
              max_pretrain_patches=2000) if quick else dict(
              small_sizes=(50, 50), large_sizes=(100, 100), pretrain_epochs=3, finetune_epochs=8,
              max_pretrain_patches=10_000)
    size = f"{len(train)} training scenes, nets {kw['small_sizes']}/{kw['large_sizes']}"
    scored = fresh[:4] if quick else fresh[:60]
    pretrained = {}
    for train_seed in (TRAIN_SEEDS[:1] if quick else TRAIN_SEEDS):
        d = train_lenz(train, hard_negative_rounds=0, seed=train_seed, progress=False, **kw)
        pretrained[train_seed] = d
        r = compare_searches(d, scored, ("closed_loop", "exhaustive"))
        rows.append(Row(f"training seed {train_seed}: closed loop top-1", 100 * r["closed_loop"]["accuracy"], "%",
                        "exhaustive window", 100 * r["exhaustive"]["accuracy"], True, 1.0,
                        f"{size}; {len(scored)} fresh scenes"))
        rows.append(Row(f"training seed {train_seed}: closed loop s/image", r["closed_loop"]["seconds_per_image"],
                        "s", "exhaustive window", r["exhaustive"]["seconds_per_image"], False, 4.0,
                        f"wall-clock, 1 thread, interleaved; {r['closed_loop']['evaluations_per_image']:.0f} vs "
                        f"{r['exhaustive']['evaluations_per_image']:.0f} evaluations/image"))
    variants = {
        "no pre-training": dict(pretrain=False),
        "no structured penalty": dict(structured=False),
        "weighted_l1 penalty": dict(penalty="weighted_l1"),
        "no mask scaling": dict(mask_scaling=False),
    }
    abl = {"pretrained": 100 * evaluate_detector(pretrained[TRAIN_SEEDS[0]], fresh, "closed_loop")["accuracy"]}
    for label, extra in variants.items():
        d = train_lenz(train, hard_negative_rounds=0, seed=TRAIN_SEEDS[0], progress=False, **kw, **extra)
        abl[label] = 100 * evaluate_detector(d, fresh, "closed_loop")["accuracy"]
    size += f", training seed {TRAIN_SEEDS[0]}, closed-loop search, {where}"
    rows.append(Row("ablation: SSAE pre-training", abl["pretrained"], "%", "random init, fine-tuned only",
                    abl["no pre-training"], True, None, size))
    rows.append(Row("ablation: structured penalty (Lenz's form)", abl["pretrained"], "%", "no structured penalty",
                    abl["no structured penalty"], True, None, size))
    rows.append(Row("ablation: Lenz's penalty form", abl["pretrained"], "%", "GraspLab's weighted_l1 form",
                    abl["weighted_l1 penalty"], True, None, size + "; weighted_l1 = n_r * max|W|, our old variant"))
    rows.append(Row("ablation: mask scaling", abl["pretrained"], "%", "no mask scaling", abl["no mask scaling"],
                    True, None, size + "; Lenz: 73.9 % with it, 39.9 % without, on Cornell"))
    return rows
