"""GraspLab's command line: ``python -m course_lib <command> [--help]``.

Commands
  data      build a synthetic dataset (tiny, small or full) in Cornell layout
  train     train a detector (lenz: the SSAE sliding-window detector) and save its checkpoint
  evaluate  score a detector on a dataset with the rectangle metric
  doctor    say which optional parts (Open3D, torch) work on this machine

More commands (grade, release) arrive with the issues that need them.
"""

from __future__ import annotations

import argparse
import sys


def _cmd_data(args: argparse.Namespace) -> int:
    from pathlib import Path

    from course_lib.datasets import synthetic

    out = Path(args.out)
    size = int(args.size) if args.size.isdigit() else args.size
    target = out / args.size if args.size in synthetic.BUILD_SIZES else out
    print(f"building the {args.size!r} synthetic set into {target} (seed {args.seed})")
    synthetic.build(target, size, seed=args.seed, overwrite=args.overwrite, progress=not args.no_progress,
                    sequences=args.sequences)
    print(f"done: {target}")
    return 0


DETECTORS = {
    "mask_centre": "one grasp at each object mask's centre, the train split's mean size, angle 0",
    "lenz": "Lenz's SSAE sliding-window detector (cascade search), from --checkpoint "
            "(default data/checkpoints/lenz.pt, made by `train lenz`)",
}


def _make_detector(name: str, checkpoint, train_samples):
    """The detector called ``name``: loaded from ``checkpoint`` or fitted on ``train_samples``."""
    if name == "mask_centre":
        from course_lib.baselines import MaskCentreBaseline

        if checkpoint:
            return MaskCentreBaseline.from_checkpoint(checkpoint)
        return MaskCentreBaseline.from_samples(train_samples)
    if name == "lenz":
        from course_lib.lenz.detector import DEFAULT_CHECKPOINT, LenzDetector

        return LenzDetector.from_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    raise ValueError(f"--model: unknown detector {name!r}; choose from {sorted(DETECTORS)}")


def _int_list(text: str) -> tuple[int, ...]:
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers such as 50,50, got {text!r}") from None
    if not vals or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return vals


def _cmd_train_lenz(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from course_lib import datasets
    from course_lib.lenz.detector import evaluate_detector, split_scenes, train_lenz

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise FileExistsError(f"{out}: exists; pass --overwrite to replace it")
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    ds = datasets.load(args.data)
    name = args.data or "$COURSE_DATA"
    print(f"training the Lenz detector on {name} ({len(ds)} scenes), seed {args.seed}")
    parts = split_scenes(ds, seed=args.seed, ratio=args.ratio, val_fraction=args.val_fraction)
    rng = np.random.default_rng(args.seed)
    train_pos = parts["train"]
    if args.scenes is not None and args.scenes < len(train_pos):
        train_pos = np.sort(rng.choice(train_pos, args.scenes, replace=False))
    subset = lambda pos: datasets.load(args.data, split=[ds.indices[int(i)] for i in pos])  # noqa: E731
    val_pos = parts["val"][: args.val_scenes]
    test_pos = parts["test"]
    print(f"object-wise split (synthetic objects are unique per scene, so in effect image-wise): "
          f"{len(parts['train'])} train ({len(train_pos)} used), {len(parts['val'])} validation "
          f"({len(val_pos)} used), {len(test_pos)} test scenes")
    log = None if args.no_progress else print
    det = train_lenz(
        subset(train_pos), val_samples=subset(val_pos) if len(val_pos) else None, kind=args.kind,
        size=args.patch_size, small_sizes=args.small_sizes, large_sizes=args.large_sizes,
        pretrain=not args.no_pretrain, structured=not args.no_structured, mask_scaling=not args.no_mask_scaling,
        n_random=args.random_negatives, n_unlabelled=args.unlabelled, max_pretrain_patches=args.pretrain_patches,
        pretrain_epochs=args.pretrain_epochs, finetune_epochs=args.epochs, hard_negative_rounds=args.hard_negatives,
        hard_negative_scenes=args.hard_negative_scenes, label_smoothing=args.label_smoothing, seed=args.seed,
        progress=not args.no_progress, log=log or (lambda msg: None))
    # held-out report: test scenes with at least one positive grasp (none can be right on the others)
    test = subset(test_pos)
    keep = [i for i in range(len(test)) if len(test[i]["grasps"])]
    n_without = len(test) - len(keep)
    if args.test_scenes is not None:
        keep = keep[: args.test_scenes]
    if keep:
        held = datasets.load(args.data, split=[test.indices[i] for i in keep])
        r = evaluate_detector(det, held, search=args.search, progress=not args.no_progress)
        det.info["test_accuracy"] = float(r["accuracy"])
        det.info["test_scenes"] = int(r["n_images"])
        print(f"held-out top-1 accuracy ({args.search}, rectangle metric): {r['accuracy']:.3f} "
              f"({r['n_correct']}/{r['n_images']} test scenes with a positive grasp; the {n_without} without one "
              f"are left out); "
              f"{r['seconds_per_image']:.2f} s and {r['evaluations_per_image']:.0f} network evaluations per image")
    det.save(out, overwrite=args.overwrite)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB); training took {det.info['seconds']['total']:.0f} s")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    from course_lib import datasets, metrics
    from course_lib.datasets import splits

    ds = datasets.load(args.data)
    if args.model == "lenz":
        # the split `train lenz` trained on: object-wise, by the same seed and ratio (validation on the train side)
        from course_lib.lenz.detector import split_scenes

        parts = split_scenes(ds, seed=args.seed, ratio=args.ratio)
        train, test = np.sort(np.concatenate([parts["train"], parts["val"]])), parts["test"]
        how = "object-wise, as `train lenz` splits"
    else:
        train, test = splits.image_wise(len(ds), ratio=args.ratio, seed=args.seed)
        how = "image-wise"
    chosen = {"test": test, "train": train, "all": range(len(ds))}[args.split]
    name = args.data or "$COURSE_DATA"
    print(f"evaluating {args.model!r} on {name}: {len(chosen)} images, {args.split} split "
          f"({how}, {args.ratio:.0%} train, seed {args.seed})")
    detector = _make_detector(args.model, args.checkpoint, [ds[int(i)] for i in train])
    trained = getattr(detector, "info", {}).get("seed")
    if trained is not None and trained != args.seed and args.split == "test":
        print(f"note: the checkpoint was trained on the split of seed {trained}; with --seed {args.seed} "
              "its test scenes may include scenes it was trained on")
    samples = [ds[int(i)] for i in chosen]
    preds = [detector.predict(s) for s in samples]
    result = metrics.evaluate(preds, samples, top_k=args.top_k, criterion=args.criterion)
    print(f"top-{args.top_k} accuracy ({args.criterion}): {result['accuracy']:.3f}  ({result['n_correct']}/{result['n_images']})")
    print(metrics.format_curve(result))
    return 0


def _cmd_doctor(args: argparse.Namespace) -> int:
    from course_lib.optional import open3d_problem

    problem = open3d_problem()
    if problem or not args.quiet:
        print("Open3D: ok" if problem is None else f"Open3D: unavailable. {problem}")
    try:
        import torch

        if not args.quiet:
            print(f"torch: {torch.__version__}")
    except ImportError as err:
        print(f"torch: unavailable ({err}); run `make setup` or `pip install torch==2.13.0`")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m course_lib", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="command")

    p = sub.add_parser("data", help="build a synthetic dataset", description=(
        "Render a synthetic tabletop dataset in Cornell layout (pcdXXXXr.png, d.tiff, cpos/cneg, mask, meta), "
        "plus event sequences from the DVS emulator in the NeuroGrasp layout (events.txt, frames, timestamps, labels). "
        "Sizes: tiny (32 scenes), small (about 1,000), full (8,753, the NeuroGrasp size), or a number. "
        "The build is resumable: run the same command again to finish an interrupted one."))
    p.add_argument("--size", default="small", help="tiny, small, full, or a number of scenes (default: small)")
    p.add_argument("--out", default="data/generated", help="parent folder; a named size goes into OUT/SIZE (default: data/generated)")
    p.add_argument("--seed", type=int, default=0, help="base seed; scene i is drawn from it deterministically (default: 0)")
    p.add_argument("--sequences", type=int, default=None, help=(
        "how many event sequences (NeuroGrasp layout, in OUT/SIZE/sequences) to emulate as well "
        "(default: tiny 8, small 100, full 1000, a number of scenes 0)"))
    p.add_argument("--overwrite", action="store_true", help="replace a folder that holds something else")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_data)

    p = sub.add_parser("train", help="train a detector", description=(
        "Train a detector and save its checkpoint.  Models: lenz (Lenz et al. 2015's SSAE sliding-window detector)."))
    models = p.add_subparsers(dest="model", required=True, metavar="model")
    q = models.add_parser("lenz", help="Lenz's SSAE sliding-window detector", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                          description=(
        "Train the Lenz-style detector (course_lib.lenz): split the synthetic set object-wise (seeded), "
        "pre-train two stacked sparse autoencoders (small 50/50, large 200/200) on unlabelled patches around the "
        "objects, fine-tune them on positive and negative grasp rectangles (optionally mining hard negatives), report the "
        "held-out top-1 accuracy on every test scene with a positive grasp, and write the checkpoint.  With the "
        "defaults on the small set this takes about 5 minutes on 2 CPU cores (2 of them the held-out report); "
        "--scenes, --epochs, --small-sizes, --large-sizes and --test-scenes make it quicker."))
    q.add_argument("--data", default="small", help="dataset name (tiny, small, full) or folder")
    q.add_argument("--out", default="data/checkpoints/lenz.pt", help="checkpoint to write")
    q.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refuse)")
    q.add_argument("--seed", type=int, default=0, help="seed of the split, the patches and the networks")
    q.add_argument("--ratio", type=float, default=0.8, help="train share of the objects (object-wise split)")
    q.add_argument("--val-fraction", type=float, default=0.1, help="share of the train side held out for validation")
    q.add_argument("--scenes", type=int, default=None, help="train on this many of the training scenes, drawn with the seed (default: all)")
    q.add_argument("--val-scenes", type=int, default=40, help="validation scenes scored at the end of training")
    q.add_argument("--test-scenes", type=int, default=None, help="held-out scenes to report on (default: all)")
    q.add_argument("--kind", choices=["lenz", "wang"], default="lenz", help="channels: Lenz's 7 or Wang's 9")
    q.add_argument("--patch-size", type=int, default=24, help="patch side in pixels")
    q.add_argument("--small-sizes", type=_int_list, default=(50, 50), help="hidden units of the small network")
    q.add_argument("--large-sizes", type=_int_list, default=(200, 200), help="hidden units of the large network")
    q.add_argument("--pretrain-epochs", type=int, default=5, help="SSAE pre-training epochs per layer")
    q.add_argument("--epochs", type=int, default=8, help="fine-tuning epochs (15 overfit on the validation scenes)")
    q.add_argument("--label-smoothing", type=float, default=0.0, help="fine-tune towards y * (1 - e) + e / 2 instead of the 0/1 labels (default 0: off; 0.1-0.3 moved the validation scenes by 1-2 of 80, within the run-to-run spread)")
    q.add_argument("--hard-negatives", type=int, default=0, help="rounds of hard-negative mining (0: none; 2 did not help on the validation scenes)")
    q.add_argument("--hard-negative-scenes", type=int, default=100, help="training scenes mined per round")
    q.add_argument("--random-negatives", type=int, default=48, help="random rectangles on the objects per scene")
    q.add_argument("--unlabelled", type=int, default=16, help="extra unlabelled rectangles per scene for pre-training")
    q.add_argument("--pretrain-patches", type=int, default=20000, help="at most this many patches pre-train")
    q.add_argument("--no-pretrain", action="store_true", help="skip SSAE pre-training (random init, fine-tuned only)")
    q.add_argument("--no-structured", action="store_true", help="drop Lenz's multimodal structured penalty")
    q.add_argument("--no-mask-scaling", action="store_true", help="drop the whitening's visible-fraction scaling")
    q.add_argument("--search", choices=["cascade", "exhaustive", "closed_loop"], default="cascade",
                   help="search used for the held-out report")
    q.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    q.add_argument("--no-progress", action="store_true", help="no progress bars or notes")
    q.set_defaults(func=_cmd_train_lenz)

    p = sub.add_parser("evaluate", help="score a detector with the rectangle metric", description=(
        "Run a detector on a dataset and print top-k accuracy under the rectangle metric "
        "(IoU > 25% and angle within 30 deg), with the table over IoU and angle thresholds."))
    p.add_argument("--model", default="mask_centre", help="detector: " + "; ".join(f"{k}: {v}" for k, v in DETECTORS.items()) + " (default: mask_centre)")
    p.add_argument("--checkpoint", default=None, help="checkpoint path for learned detectors")
    p.add_argument("--data", default=None, help="dataset name (tiny, small, full) or folder; default: $COURSE_DATA or tiny")
    p.add_argument("--split", choices=["test", "train", "all"], default="test", help="which side of the split to score: image-wise, or for lenz the object-wise split `train lenz` uses; a fitted baseline is fitted on train (default: test)")
    p.add_argument("--ratio", type=float, default=0.8, help="train fraction of the image-wise split (default: 0.8)")
    p.add_argument("--seed", type=int, default=0, help="split seed (default: 0)")
    p.add_argument("--top-k", type=int, default=1, help="an image counts correct if any of its top k predictions is (default: 1)")
    p.add_argument("--criterion", choices=["jaccard", "gt_overlap"], default="jaccard", help="overlap criterion (default: jaccard)")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("doctor", help="check optional parts", description="Say whether Open3D and torch import here, and how to fix them if not.")
    p.add_argument("--quiet", action="store_true", help="print only what is wrong")
    p.set_defaults(func=_cmd_doctor)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
