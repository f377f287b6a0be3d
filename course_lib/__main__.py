"""GraspLab's command line: python -m course_lib COMMAND [--help].

Every argument is checked before any work starts.  A user error (a bad argument, a missing
file or data set) prints one line, ``error: ...``, and exits with status 2; Ctrl-C prints one
line saying how to resume and exits with 130.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

DESCRIPTION = "GraspLab's command line: build data, train and score grasp detectors, check the set-up."
EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C
MAX_THREADS = 1024
MAX_SCALE = 256  # an anchor scale; 1.5 px x 256 = 384 px outgrows the 260 x 346 image

DETECTORS = {
    "mask_centre": "one grasp at each object mask's centre, the train split's mean size, angle 0",
    "mask_pca": "one grasp at each object mask's centroid closing along its minor axis, as wide as the mask "
                "there plus a fifth, the train split's mean jaw size (masks from segment_objects where a sample "
                "has none)",
    "lenz": "Lenz's SSAE sliding-window detector (cascade search), from --checkpoint "
            "(default data/checkpoints/lenz.pt, made by 'train lenz')",
}

#: the oriented-anchor two-stage detector's input modes (course_lib.rpn.MODALITIES), and what each reads
RPN_MODALITIES = {
    "rgb": "colour (3 channels)",
    "depth": "depth (1 channel)",
    "rgd": "red, green and depth in place of blue",
    "rgbd": "colour and depth in two streams fused before the heads",
}
#: the share of train rpn's train side held out for validation (its default --val-fraction)
_RPN_VAL_FRACTION = 0.1
for _m, _what in RPN_MODALITIES.items():
    DETECTORS[f"rpn_{_m}"] = (f"the oriented-anchor two-stage detector (Jiang et al. 2021) on {_what}, from "
                              f"--checkpoint (default data/checkpoints/rpn_{_m}.pt, made by "
                              f"'train rpn --modality {_m}')")
del _m, _what

# What Ctrl-C prints, per command: how to go on.
RESUME_HINT = {
    "data": "the build is resumable: run the same command again to finish it",
    "train lenz": "train lenz does not resume: nothing was written; run the same command again to start over "
                  "(--scenes, --epochs and the sizes make it quicker)",
    "train rpn": "train rpn resumes: the training state beside --out (NAME.training.pt) holds the last finished "
                 "epoch, if one finished; run the same command with --resume to go on from it",
    "evaluate": "nothing was written; run the same command again",
    "doctor": "nothing was written",
}


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line: ``error: <message> (see <prog> --help)``."""

    def error(self, message):
        self.exit(EXIT_USER_ERROR, f"error: {message} (see {self.prog} --help)\n")


# ----------------------------------------------------------------------------- argument types
def _int_in(low: int, high: int | None = None, what: str = "an integer"):
    """An argparse type: an integer in [low, high]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < low or (high is not None and value > high):
            bound = f">= {low}" if high is None else f"from {low} to {high:,}"
            raise argparse.ArgumentTypeError(f"expected {what} {bound}, got {text}")
        return value
    return parse


def _number_in(what: str, inside) -> Callable[[str], float]:
    """An argparse type: a float for which ``inside(value)`` holds; errors say ``what`` it must be."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not inside(value):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text}")
        return value
    return parse


#: a share strictly between 0 and 1 (split ratios)
_fraction = _number_in("a number strictly between 0 and 1", lambda v: 0.0 < v < 1.0)
#: a label-smoothing share in [0, 1)
_smoothing = _number_in("a number in [0, 1)", lambda v: 0.0 <= v < 1.0)


def _comma_list(convert: Callable[[str], object], example: str, valid, expected: str):
    """An argparse type: comma-separated values, each read by ``convert``, for which ``valid(values)`` holds.

    Errors say 'expected comma-separated <example>' (a value ``convert`` refuses) or 'expected <expected>'.
    """
    def parse(text: str) -> tuple:
        try:
            vals = tuple(convert(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {example}, got {text!r}") from None
        if not vals or not valid(vals):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return vals
    return parse


#: hidden-unit sizes such as 50,50
_int_list = _comma_list(int, "integers such as 50,50", lambda v: min(v) >= 1, "positive integers")


def _build_size(text: str) -> str | int:
    """--size: a named size or a number of scenes up to the builder's maximum."""
    from course_lib.datasets import synthetic

    if text in synthetic.BUILD_SIZES:
        return text
    return _int_in(1, synthetic.MAX_SCENES, f"one of {', '.join(synthetic.BUILD_SIZES)} or a number of scenes")(text)


def _sequence_count(text: str) -> int:
    from course_lib.datasets import synthetic

    return _int_in(0, synthetic.MAX_SEQUENCES, "a number of sequences")(text)


def _check_writable(path: Path, overwrite: bool) -> None:
    """Refuse, before any work, an output file that exists (without overwrite) or cannot be written."""
    if path.is_dir():
        raise ValueError(f"--out: {path} is a folder; give a file name such as {path / 'model.pt'}")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: exists; pass --overwrite to replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".write-test-"):
            pass
    except OSError as err:
        raise ValueError(f"--out: cannot write {path} ({err.strerror or err}); choose another path") from None


# ----------------------------------------------------------------------------- commands
def _cmd_data(args: argparse.Namespace) -> int:
    from course_lib.datasets import synthetic
    from course_lib.datasets.synthetic.builder import SIZE_SEEDS

    out = Path(args.out)
    target = out / args.size if isinstance(args.size, str) else out
    synthetic.check_build(target, args.size, seed=args.seed, overwrite=args.overwrite, sequences=args.sequences)
    seed = args.seed if args.seed is not None else SIZE_SEEDS.get(args.size, 0) if isinstance(args.size, str) else 0
    print(f"building the {str(args.size)!r} synthetic set into {target} (seed {seed})")
    synthetic.build(target, args.size, seed=args.seed, overwrite=args.overwrite, progress=not args.no_progress,
                    sequences=args.sequences)
    print(f"done: {target}")
    return 0


def _make_detector(name: str, checkpoint, train_samples):
    """The detector called ``name``: loaded from ``checkpoint`` or fitted on ``train_samples``."""
    if name == "mask_centre":
        from course_lib.baselines import MaskCentreBaseline

        if checkpoint:
            return MaskCentreBaseline.from_checkpoint(checkpoint)
        return MaskCentreBaseline.from_samples(train_samples)
    if name == "mask_pca":
        from course_lib.baselines import MaskPCABaseline

        if checkpoint:
            return MaskPCABaseline.from_checkpoint(checkpoint)
        return MaskPCABaseline.from_samples(train_samples)
    if name == "lenz":
        from course_lib.lenz.detector import DEFAULT_CHECKPOINT, LenzDetector

        return LenzDetector.from_checkpoint(checkpoint or DEFAULT_CHECKPOINT)
    if name.startswith("rpn_") and name[len("rpn_"):] in RPN_MODALITIES:
        return _load_rpn(name[len("rpn_"):], checkpoint)
    raise ValueError(f"--model: unknown detector {name!r}; choose from {sorted(DETECTORS)}")


def _load_rpn(modality: str, checkpoint):
    """The two-stage detector in ``checkpoint`` (default data/checkpoints/rpn_<modality>.pt), checked to be of that
    modality."""
    from course_lib.rpn import DEFAULT_CHECKPOINTS, TwoStageGraspDetector

    path = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINTS[modality]
    if not path.is_file():
        raise FileNotFoundError(f"--checkpoint: {path} does not exist; make it with python -m course_lib train rpn "
                                f"--modality {modality}" + (f" --out {path}" if checkpoint else ""))
    det = TwoStageGraspDetector.from_checkpoint(path)
    trained = det.info.get("modality", getattr(det, "modality", None))
    if trained != modality:
        raise ValueError(f"--checkpoint: {path} holds a model of modality {trained}, not {modality}; "
                         f"use --model rpn_{trained}")
    return det


def _cmd_train_lenz(args: argparse.Namespace) -> int:
    import numpy as np

    from course_lib import datasets
    from course_lib.lenz.detector import split_scenes

    out = Path(args.out)
    _check_writable(out, args.overwrite)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    ds = datasets.load(args.data)
    print(f"training the Lenz detector on {args.data or '$COURSE_DATA'} ({len(ds)} scenes), seed {args.seed}")
    parts = split_scenes(ds, seed=args.seed, ratio=args.ratio, val_fraction=args.val_fraction)
    train_pos = parts["train"]
    if args.scenes is not None and args.scenes < len(train_pos):
        train_pos = np.sort(np.random.default_rng(args.seed).choice(train_pos, args.scenes, replace=False))
    val_pos, test_pos = parts["val"][: args.val_scenes], parts["test"]
    print(f"object-wise split (synthetic objects are unique per scene, so in effect image-wise): "
          f"{len(parts['train'])} train ({len(train_pos)} used), {len(parts['val'])} validation "
          f"({len(val_pos)} used), {len(test_pos)} test scenes")
    subset = lambda pos: datasets.load(args.data, split=[ds.indices[int(i)] for i in pos])  # noqa: E731
    det = _train_lenz(args, subset(train_pos), subset(val_pos) if len(val_pos) else None)
    _report_held_out(args, det, subset(test_pos))
    det.save(out, overwrite=args.overwrite)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB); training took {det.info['seconds']['total']:.0f} s")
    return 0


def _train_lenz(args: argparse.Namespace, train, val):
    from course_lib.lenz.detector import train_lenz

    return train_lenz(
        train, val_samples=val, kind=args.kind,
        size=args.patch_size, small_sizes=args.small_sizes, large_sizes=args.large_sizes,
        pretrain=not args.no_pretrain, structured=not args.no_structured, penalty=args.penalty,
        mask_scaling=not args.no_mask_scaling,
        n_random=args.random_negatives, n_unlabelled=args.unlabelled, max_pretrain_patches=args.pretrain_patches,
        pretrain_epochs=args.pretrain_epochs, finetune_epochs=args.epochs, hard_negative_rounds=args.hard_negatives,
        hard_negative_scenes=args.hard_negative_scenes, label_smoothing=args.label_smoothing, seed=args.seed,
        progress=not args.no_progress, log=(lambda msg: None) if args.no_progress else print)


def _held_out_positions(args: argparse.Namespace, test) -> tuple[list[int], int]:
    """The positions in ``test`` of the scenes with a positive grasp (the first --test-scenes), and how many had none."""
    keep = [i for i in range(len(test)) if len(test[i]["grasps"])]
    n_without = len(test) - len(keep)
    return (keep if args.test_scenes is None else keep[: args.test_scenes]), n_without


def _report_held_out(args: argparse.Namespace, det, test) -> None:
    """Score ``det`` on the test scenes with at least one positive grasp (none can be right on the others)."""
    from course_lib import datasets
    from course_lib.lenz.detector import evaluate_detector

    keep, n_without = _held_out_positions(args, test)
    if not keep:
        return
    held = datasets.load(args.data, split=[test.indices[i] for i in keep])
    r = evaluate_detector(det, held, search=args.search, progress=not args.no_progress)
    det.info["test_accuracy"] = float(r["accuracy"])
    det.info["test_scenes"] = int(r["n_images"])
    print(f"held-out top-1 accuracy ({args.search}, rectangle metric): {r['accuracy']:.3f} "
          f"({r['n_correct']}/{r['n_images']} test scenes with a positive grasp; the {n_without} without one "
          f"are left out); "
          f"{r['seconds_per_image']:.2f} s and {r['evaluations_per_image']:.0f} network evaluations per image")


# ----------------------------------------------------------------------------- train rpn
def _rpn_split(n: int, seed: int, ratio: float, val_fraction: float) -> dict:
    """The image-wise split ``train rpn`` makes of a synthetic set: sorted positions 'train', 'val', 'test'."""
    from course_lib.rpn_training import split_scenes

    return split_scenes(n, seed=seed, ratio=ratio, val_fraction=val_fraction)


class _Geometric:
    """A folder's samples, each read and brought to the detector's input geometry when it is asked for."""

    def __init__(self, ds, positions, shape, depth_interp: str):
        self.ds, self.positions, self.shape, self.depth_interp = ds, [int(i) for i in positions], shape, depth_interp

    def __len__(self) -> int:
        return len(self.positions)

    def __getitem__(self, i: int) -> dict:
        from course_lib.datasets import crop_resize

        if not -len(self) <= i < len(self):
            raise IndexError(i)
        return crop_resize.to_geometry(self.ds[self.positions[i]], self.shape, depth_interp=self.depth_interp)


def _rpn_scenes(args: argparse.Namespace) -> tuple[object, object, object, list[str], dict]:
    """(train, validation, held-out test scenes, lines saying how they were split, the split's record).

    A named set or a GraspLab build: the seeded image-wise split, validation cut from the train side.
    A Cornell, Jacquard or NeuroGrasp-layout folder: one fold's train side (validation cut from it) and its
    test side, each image cropped and resized to the synthetic 260 x 346, fx 300 px geometry.
    """
    import numpy as np

    from course_lib import datasets
    from course_lib.datasets import folders

    if args.data == "test":
        raise ValueError("--data test: the fresh-seed test set is kept for scoring (no training or validation set "
                         "uses its seed); train on tiny, small, full or a folder")
    layout = "grasplab"
    if args.data not in datasets.known_names():
        layout = folders.detect_layout(args.data)
    if layout == "grasplab":
        if args.fold is not None:
            raise ValueError("--fold: only for a Cornell, Jacquard or NeuroGrasp-layout folder; a synthetic set is "
                             "split image-wise by --seed and --ratio")
        ds = datasets.load(args.data)
        parts = _rpn_split(len(ds), args.seed, args.ratio, args.val_fraction)
        how = (f"image-wise split, seed {args.seed}, {args.ratio:.0%} train, {args.val_fraction:.0%} of it for "
               "validation")
        record = {"data": str(args.data), "split": "image_wise", "seed": args.seed, "ratio": args.ratio,
                  "val_fraction": args.val_fraction}
        subset = lambda pos: datasets.load(args.data, split=[ds.indices[int(i)] for i in pos])  # noqa: E731
    else:
        from course_lib.datasets import crop_resize

        _, ds = folders.open_folder(args.data, jacquard_depth=args.jacquard_depth)
        fold = 0 if args.fold is None else args.fold
        train, test, _ = _folder_positions(argparse.Namespace(**{**vars(args), "fold": fold}), ds, layout)
        n_val = int(np.floor(args.val_fraction * len(train) + 0.5))
        if 0 < n_val < len(train):  # validation: a seeded share of the fold's train side
            order = np.random.default_rng([args.seed, 1]).permutation(train)
            parts = {"train": np.sort(order[n_val:]), "val": np.sort(order[:n_val]), "test": test}
        else:
            parts = {"train": train, "val": np.zeros(0, np.int64), "test": test}
        how = (f"{layout} folder, fold {fold} of {args.folds} ({args.fold_by}-wise, seed {args.seed}), "
               f"{args.val_fraction:.0%} of its train side for validation; each image cropped and resized to "
               "260 x 346 (the synthetic geometry, fx 300 px)")
        record = {"data": str(Path(args.data).resolve()), "split": f"{args.fold_by}_wise_folds", "seed": args.seed,
                  "fold": fold, "folds": args.folds, "val_fraction": args.val_fraction}
        shape, _, _ = crop_resize.model_geometry(None)
        subset = lambda pos: _Geometric(ds, pos, shape, args.depth_resize)  # noqa: E731
    train_pos = parts["train"]
    if args.scenes is not None and args.scenes < len(train_pos):
        train_pos = np.sort(np.random.default_rng(args.seed).choice(train_pos, args.scenes, replace=False))
    val_pos, test_pos = parts["val"][: args.val_scenes], parts["test"]
    lines = [f"{how}: {len(parts['train'])} train ({len(train_pos)} used), {len(parts['val'])} validation "
             f"({len(val_pos)} used), {len(test_pos)} test scenes"]
    if not len(train_pos):
        raise ValueError(f"--data: {args.data} leaves no training scene")
    return (subset(train_pos), subset(val_pos) if len(val_pos) else None, subset(test_pos), lines,
            {**record, "n_train": int(len(train_pos)), "n_val": int(len(val_pos))})


def _check_device(name: str) -> str:
    """The torch device --device names, refused (before any work) where it is not there."""
    if name == "cpu":
        return name
    import torch

    if not torch.cuda.is_available():
        raise ValueError(f"--device {name}: torch sees no CUDA GPU here (torch.cuda.is_available() is False); "
                         "leave --device out to train on the CPU")
    index = int(name.split(":")[1]) if ":" in name else 0
    if index >= torch.cuda.device_count():
        raise ValueError(f"--device {name}: torch sees {torch.cuda.device_count()} CUDA GPU(s), numbered from 0")
    return name


def _training_state(out: Path) -> Path:
    """Where train rpn keeps fit's training state while it trains: beside --out, removed once --out is written."""
    return out.with_name(out.stem + ".training" + (out.suffix or ".pt"))


def _check_rpn_out(args: argparse.Namespace, out: Path) -> Path:
    """Refuse, before any work, an --out or a training state that would be replaced or cannot be continued.

    Returns the training state's path (beside --out).
    """
    if args.resume and args.overwrite:
        raise ValueError("--resume, --overwrite: pick one (--resume continues an interrupted run, --overwrite "
                         "starts afresh)")
    state = _training_state(out)
    if args.resume and not state.exists() and out.exists():
        raise ValueError(f"--resume: {out} is a finished detector and no training state ({state.name}) is left "
                         "beside it to continue; pass --overwrite to train a new one")
    _check_writable(out, args.overwrite or (args.resume and state.exists()))
    if args.resume and state.exists():
        from course_lib.train import load_checkpoint

        extra = load_checkpoint(state).get("extra", {})
        made = (extra.get("modality"), list((extra.get("arch") or {}).get("scales", [])))
        if made != (args.modality, list(args.scales)):
            raise ValueError(f"--resume: {state} is a run of modality {made[0]} with anchor scales "
                             f"{','.join(map(str, made[1]))}; repeat its --modality and --scales, or pass --overwrite")
    elif state.exists() and not args.overwrite:
        raise FileExistsError(f"{state}: an interrupted run's training state; pass --resume to continue it or "
                              "--overwrite to start afresh")
    return state


def _cmd_train_rpn(args: argparse.Namespace) -> int:
    from course_lib.rpn import DEFAULT_CHECKPOINTS

    out = Path(args.out) if args.out else DEFAULT_CHECKPOINTS[args.modality]
    state = _check_rpn_out(args, out)
    device = _check_device(args.device)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    train, val, test, lines, record = _rpn_scenes(args)
    print(f"training the oriented-anchor two-stage detector (Jiang et al. 2021), modality {args.modality}, on "
          f"{args.data} ({len(train)} training scenes), seed {args.seed}, anchor scales "
          f"{','.join(map(str, args.scales))}, augmentation {'off' if args.no_augment else 'on'}, device {device}")
    for line in lines:
        print(line)
    print(f"resuming from {state}" if args.resume and state.exists() else
          f"the training state goes to {state} after every epoch (--resume continues it after an interruption)")
    det = _train_rpn(args, train, val, state, device)
    det.info["split"] = record
    _report_rpn_held_out(args, det, test)
    det.save(out, overwrite=True)  # checked above: --out was free, or --overwrite / --resume said so
    state.unlink(missing_ok=True)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB); training took {det.info.get('seconds', 0):.0f} s")
    return 0


def _train_rpn(args: argparse.Namespace, train, val, state: Path, device: str):
    from course_lib.rpn_training import train_rpn

    budget = {k: v for k, v in (("epochs", args.epochs), ("batch_size", args.batch_size), ("lr", args.lr))
              if v is not None}
    return train_rpn(train, args.modality, val_samples=val, seed=args.seed, augment=not args.no_augment,
                     checkpoint=state, resume=args.resume, overwrite=args.overwrite, progress=not args.no_progress,
                     device=device, scales=tuple(args.scales), log=(lambda msg: None) if args.no_progress else print,
                     data_name=str(args.data), **budget)


def _report_rpn_held_out(args: argparse.Namespace, det, test) -> None:
    """Top-1 and top-5 of ``det`` on the held-out scenes with a positive grasp, printed and kept in ``det.info``."""
    import time

    from course_lib import metrics

    keep, n_without = _held_out_positions(args, test)
    if not keep:
        print("no held-out scene with a positive grasp: nothing to report")
        return
    samples = [test[i] for i in keep]
    t0 = time.perf_counter()
    preds = _predict_all(det, samples, "held-out", not args.no_progress)
    per_image = (time.perf_counter() - t0) / len(samples)
    top = {k: metrics.evaluate(preds, samples, top_k=k) for k in (1, 5)}
    det.info.update(test_top1=float(top[1]["accuracy"]), test_top5=float(top[5]["accuracy"]),
                    test_scenes=int(top[1]["n_images"]))
    print(f"held-out accuracy (rectangle metric): top-1 {top[1]['accuracy']:.3f} ({top[1]['n_correct']}/"
          f"{top[1]['n_images']}), top-5 {top[5]['accuracy']:.3f} ({top[5]['n_correct']}/{top[5]['n_images']}) on the "
          f"test scenes with a positive grasp" + (f" (the {n_without} without one are left out)" if n_without else "")
          + f"; {per_image:.2f} s per image")


def _evaluation_split(args: argparse.Namespace, ds):
    """(train positions, scored positions, how the split was made, why this side is scored)."""
    import numpy as np

    from course_lib.datasets import splits

    if args.data == "test":
        every = np.arange(len(ds))
        return every, every, "the fresh-seed test set, every scene", (
            "no training or validation set uses the test set's seed, so every scene is unseen; a fitted baseline "
            "takes its mean sizes from these scenes")
    if args.model == "lenz":
        # the split `train lenz` trained on: object-wise, by the same seed and ratio (validation on the train side)
        from course_lib.lenz.detector import split_scenes

        parts = split_scenes(ds, seed=args.seed, ratio=args.ratio)
        train, test = np.sort(np.concatenate([parts["train"], parts["val"]])), parts["test"]
        how = "object-wise, as train lenz splits"
        fitted = "the checkpoint was trained on the train side"
    elif args.model.startswith("rpn_"):
        # the split `train rpn` trained on: image-wise, by the same seed and ratio (validation on the train side)
        parts = _rpn_split(len(ds), args.seed, args.ratio, _RPN_VAL_FRACTION)
        train, test = np.sort(np.concatenate([parts["train"], parts["val"]])), parts["test"]
        how = "image-wise, as train rpn splits"
        fitted = "the checkpoint was trained on the train side"
    else:
        train, test = splits.image_wise(len(ds), ratio=args.ratio, seed=args.seed)
        how = "image-wise"
        fitted = f"{args.model} is fitted on the {len(train)} train images"
    chosen = {"test": test, "train": train, "all": np.arange(len(ds))}[args.split]
    why = {
        "test": f"{fitted}, so only the held-out images are a fair score; --split all scores every image, "
                "as notebook 01 does",
        "train": f"{fitted}: this score flatters it",
        "all": f"{fitted}, so this score includes images it was fitted on (notebook 01 scores all, too)",
    }[args.split]
    return train, chosen, how, why


#: the named synthetic sets that report the fresh-seed test set beside their split by default (--fresh auto)
FRESH_BY_DEFAULT = ("small", "full")


def _with_positives(samples: list) -> tuple[list, int]:
    """The samples with at least one positive grasp (none can be scored right without one), and how many were not."""
    keep = [s for s in samples if len(s["grasps"])]
    return keep, len(samples) - len(keep)


def _predict_all(detector, samples: list, what: str, progress: bool) -> list:
    from tqdm.auto import tqdm

    return [detector.predict(s) for s in tqdm(samples, desc=what, disable=not progress or len(samples) < 2,
                                              leave=False)]


def _accuracies(args: argparse.Namespace, preds: list, samples: list) -> list[dict]:
    from course_lib import metrics

    return [metrics.evaluate(preds, samples, top_k=args.top_k, iou_thr=t, criterion=args.criterion) for t in args.iou]


def _report_rows(args: argparse.Namespace, rows: list[tuple[str, str, list[dict]]]) -> None:
    """One line per (set, model): the scenes and the top-k accuracy at each --iou threshold."""
    kind = "IoU" if args.criterion == "jaccard" else "overlap"
    head = "".join(f"  {kind} > {t:.2f}" for t in args.iou)
    print(f"top-{args.top_k} accuracy ({args.criterion}, angle < 30 deg), scenes with a positive grasp only:")
    width = max(len(where) for where, _, _ in rows)
    print(f"  {'set':<{width}} {'model':<12} {'scenes':>6}{head}")
    for where, model, results in rows:
        cells = "".join(f"  {r['accuracy']:>{len(kind) + 7}.3f}" for r in results)
        print(f"  {where:<{width}} {model:<12} {results[0]['n_images']:>6}{cells}")


def _baseline_for(args: argparse.Namespace, train_samples: list):
    """The --baseline detector fitted on ``train_samples`` (None for --baseline none or when it is --model)."""
    if args.baseline == "none" or args.baseline == args.model:
        return None
    return _make_detector(args.baseline, None, train_samples)


def _fresh_test_set(args: argparse.Namespace):
    """The fresh-seed test set (``datasets.ensure('test', progress=True)``), or None when --fresh leaves it out."""
    from course_lib import datasets

    name = args.data if args.data is not None else __import__("os").environ.get("COURSE_DATA", "tiny")
    wanted = args.fresh == "on" or (args.fresh == "auto" and name in FRESH_BY_DEFAULT)
    if not wanted or name == "test":
        return None
    ensure = getattr(datasets, "ensure", None)
    if ensure is None:
        raise ValueError("--fresh: this course_lib has no datasets.ensure('test') to build the fresh-seed test set; "
                         "pass --fresh off")
    return ensure("test", progress=not args.no_progress)


def _set_seed(ds) -> str:
    """'seed N' of a GraspLab build's manifest (the seed its scenes are drawn from), or '' when unknown."""
    import json

    root = getattr(ds, "root", None)
    try:
        doc = json.loads((Path(root) / "manifest.json").read_text(encoding="utf-8")) if root is not None else {}
    except (OSError, ValueError):
        return ""
    return f"seed {doc['seed']}" if isinstance(doc, dict) and "seed" in doc else ""


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from course_lib import datasets
    from course_lib.datasets import folders

    if args.data is not None and args.data not in datasets.known_names() and args.data != "test":
        layout = folders.detect_layout(args.data)
        if layout != "grasplab":
            return _evaluate_folder(args, layout)
    return _evaluate_synthetic(args)


def _evaluate_synthetic(args: argparse.Namespace) -> int:
    from course_lib import datasets, metrics

    fresh = _fresh_test_set(args)  # built (if missing) before the long part, so a failure comes first
    ds = datasets.ensure("test", progress=not args.no_progress) if args.data == "test" else datasets.load(args.data)
    train, chosen, how, why = _evaluation_split(args, ds)
    train_samples = [ds[int(i)] for i in train]
    detector = _make_detector(args.model, args.checkpoint, train_samples)
    baseline = _baseline_for(args, train_samples)
    print(f"evaluating {args.model!r} on {args.data or '$COURSE_DATA'}: {len(chosen)} images, {args.split} split "
          f"of {len(ds)} ({how}, {args.ratio:.0%} train, seed {args.seed})")
    print(f"why this split: {why}")
    trained = getattr(detector, "info", {}).get("seed")
    made = getattr(detector, "info", {}).get("split") or {}
    if args.data != "test" and made.get("ratio") not in (None, args.ratio):
        print(f"note: the checkpoint was trained on a {made['ratio']:.0%} train split; with --ratio {args.ratio} "
              f"its test scenes may include scenes it was trained on (pass --ratio {made['ratio']})")
    if trained is not None:
        print(f"the checkpoint was trained with seed {trained}")
        if trained != args.seed and args.split == "test":
            print(f"note: the checkpoint was trained on the split of seed {trained}; with --seed {args.seed} "
                  "its test scenes may include scenes it was trained on")
    samples, n_without = _with_positives([ds[int(i)] for i in chosen])
    if n_without:
        print(f"{n_without} of the {len(chosen)} images have no positive grasp and are left out (as Cornell "
              "evaluations do)")
    if not samples:
        raise ValueError(f"--data: no image of the {args.split} split has a positive grasp; nothing to score")
    preds = _predict_all(detector, samples, args.model, not args.no_progress)
    result = metrics.evaluate(preds, samples, top_k=args.top_k, criterion=args.criterion)
    print(f"top-{args.top_k} accuracy ({args.criterion}): {result['accuracy']:.3f}  ({result['n_correct']}/{result['n_images']})")
    print(metrics.format_curve(result))
    set_seed = _set_seed(ds)
    where = f"{args.split} split (split seed {args.seed}" + (f", set {set_seed})" if set_seed else ")")
    rows = [(where, args.model, _accuracies(args, preds, samples))]
    if baseline is not None:
        rows.append((where, args.baseline, _accuracies(args, _predict_all(baseline, samples, args.baseline, False), samples)))
    if fresh is not None:
        test, n_out = _with_positives(list(fresh))
        if args.fresh_scenes is not None:
            test = test[: args.fresh_scenes]
        print(f"fresh-seed test set ({fresh.root}, {_set_seed(fresh) or 'seed unknown'}): {len(test)} scenes with a "
              f"positive grasp scored (of its {len(fresh)} scenes, {n_out} have none and are left out); no training or "
              "validation set uses its seed")
        if test:
            name = f"fresh test set (set {_set_seed(fresh) or 'seed unknown'})"
            rows.append((name, args.model, _accuracies(args, _predict_all(detector, test, "fresh " + args.model,
                                                                          not args.no_progress), test)))
            if baseline is not None:
                rows.append((name, args.baseline, _accuracies(args, _predict_all(baseline, test, args.baseline, False),
                                                             test)))
    _report_rows(args, rows)
    return 0


def _folder_positions(args: argparse.Namespace, ds, layout: str):
    """(train positions, scored positions, a line saying which) for a folder: every image, or one fold's test side."""
    import numpy as np

    from course_lib.datasets import splits

    n = len(ds)
    if args.fold is None:
        return np.arange(n), np.arange(n), (f"all {n} images (the detector was not trained on this folder; "
                                            "--fold picks one of the --folds folds)")
    if args.fold >= args.folds:
        raise ValueError(f"--fold: {args.fold} is not one of the {args.folds} folds (0..{args.folds - 1})")
    if args.fold_by == "object":
        if not hasattr(ds, "object_ids"):
            raise ValueError(f"--fold-by object: a {layout} folder has no object ids; use --fold-by image")
        parts = splits.object_wise(ds.object_ids(), folds=args.folds, seed=args.seed)
    else:
        parts = splits.image_wise(n, folds=args.folds, seed=args.seed)
    train, test = parts[args.fold]
    return train, test, (f"fold {args.fold} of {args.folds} ({args.fold_by}-wise, seed {args.seed}): {len(test)} "
                         f"test images; the baselines are fitted on the other {len(train)}")


def _evaluate_folder(args: argparse.Namespace, layout: str) -> int:
    import numpy as np

    from course_lib.datasets import crop_resize, folders

    _, ds = folders.open_folder(args.data, jacquard_depth=args.jacquard_depth)
    train, chosen, which = _folder_positions(args, ds, layout)
    learned = args.model == "lenz" or args.model.startswith("rpn_")
    detector = _make_detector(args.model, args.checkpoint, None) if learned else None
    shape, K_model, geo_from = crop_resize.model_geometry(detector)
    loaded: dict = {}

    def to_model(i: int) -> dict:  # each image is read and brought to the model's geometry once
        if i not in loaded:
            loaded[i] = crop_resize.to_geometry(ds[i], shape, depth_interp=args.depth_resize)
        return loaded[i]

    train_samples = None
    if not learned or args.baseline not in ("none", args.model):
        train_samples, _ = _with_positives([to_model(int(i)) for i in train])
        if not train_samples:
            raise ValueError(f"--data: no image of {args.data} has a positive grasp to fit the baseline on")
    if detector is None:
        detector = _make_detector(args.model, args.checkpoint, train_samples)
    baseline = _baseline_for(args, train_samples)
    made = getattr(detector, "info", {}).get("split") or {}
    mine = made.get("data") == str(Path(args.data).resolve())  # a checkpoint train rpn made on this very folder
    if mine and args.fold is None:
        which = which.split(" (")[0]
    print(f"evaluating {args.model!r} on the {layout} folder {args.data}: {len(ds)} images; scoring {which}")
    by = made.get("split", "").split("_")[0]  # 'image' or 'object'
    if mine and (args.fold, args.folds, args.fold_by, args.seed) != (made.get("fold"), made.get("folds"), by,
                                                                     made.get("seed")):
        print(f"note: the checkpoint was trained on the train side of fold {made['fold']} of {made['folds']} "
              f"({by}-wise, seed {made['seed']}) of this folder; pass --fold {made['fold']} --folds {made['folds']} "
              f"--fold-by {by} --seed {made['seed']} to score only its held-out side")
    samples, n_without = _with_positives([to_model(int(i)) for i in chosen])
    if n_without:
        print(f"{n_without} images have no positive grasp and are left out")
    if not samples:
        raise ValueError(f"--data: no scored image of {args.data} has a positive grasp")
    m0 = samples[0]["meta"]
    box, K0 = m0["crop_resize"], np.asarray(m0["crop_resize"]["K_before"])
    print(f"each image is cropped to the model's aspect and resized to {shape[0]} x {shape[1]} ({geo_from} "
          f"geometry, whose fx = {K_model[0, 0]:.1f} px); the first: box (x0, y0, w, h) = {tuple(box['box'])} of "
          f"{box['from_shape'][0]} x {box['from_shape'][1]}, scale {box['scale'][0]:.4f} x {box['scale'][1]:.4f}")
    print(f"K: {m0.get('K_source', 'as the folder gives it')} (fx {K0[0, 0]:.1f}, fy {K0[1, 1]:.1f}, cx {K0[0, 2]:.1f}, cy "
          f"{K0[1, 2]:.1f}) -> after the resize fx {samples[0]['K'][0, 0]:.1f}, fy {samples[0]['K'][1, 1]:.1f}, "
          f"cx {samples[0]['K'][0, 2]:.1f}, cy {samples[0]['K'][1, 2]:.1f}"
          + (f"; depth from {m0['depth_source']}" if "depth_source" in m0 else ""))
    dropped = sum(s["meta"]["crop_resize"]["grasps_dropped"] for s in samples)
    if dropped:
        print(f"{dropped} ground-truth grasps fall outside the crops and are not scored")
    preds = _predict_all(detector, samples, args.model, not args.no_progress)
    rows = [(f"{layout}: {which.split(':')[0].split(' (')[0]}", args.model, _accuracies(args, preds, samples))]
    if baseline is not None:
        rows.append((rows[0][0], args.baseline, _accuracies(args, _predict_all(baseline, samples, args.baseline, False),
                                                           samples)))
    _report_rows(args, rows)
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


# ----------------------------------------------------------------------------- the parser
def _add_data(sub) -> None:
    p = sub.add_parser("data", help="build a synthetic dataset (tiny, small, full or a number of scenes)", description=(
        "Render a synthetic tabletop dataset in Cornell layout (pcdXXXXr.png, d.tiff, cpos/cneg, mask, meta), "
        "plus event sequences from the DVS emulator in the NeuroGrasp layout (events.txt, frames, timestamps, labels). "
        "Sizes: tiny (32 scenes), small (about 1,000), full (8,753, the NeuroGrasp size), test (240, the "
        "fresh-seed test set) or a number. "
        "The build is resumable: run the same command again to finish an interrupted one."))
    p.add_argument("--size", default="small", type=_build_size,
                   help="tiny, small, full, test, or a number of scenes (default: small)")
    p.add_argument("--out", default="data/generated", help="parent folder; a named size goes into OUT/SIZE (default: data/generated)")
    p.add_argument("--seed", type=_int_in(0, what="a seed"), default=None,
                   help="base seed; scene i is drawn from it deterministically (default: 0; the test set always "
                        "uses its reserved seed 7919)")
    p.add_argument("--sequences", type=_sequence_count, default=None, help=(
        "how many event sequences (NeuroGrasp layout, in OUT/SIZE/sequences) to emulate as well "
        "(default: tiny 8, small 100, full 1000, a number of scenes 0)"))
    p.add_argument("--overwrite", action="store_true", help="replace a previous GraspLab build in that folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_data)


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="train a detector (lenz, rpn) and save its checkpoint", description=(
        "Train a detector and save its checkpoint.  Models: lenz (Lenz et al. 2015's SSAE sliding-window detector), "
        "rpn (Jiang et al. 2021's oriented-anchor two-stage detector, four input modes)."))
    models = p.add_subparsers(dest="model", required=True, metavar="model")
    q = models.add_parser("lenz", help="Lenz's SSAE sliding-window detector", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                          description=(
        "Train the Lenz-style detector (course_lib.lenz): split the synthetic set object-wise (seeded), "
        "pre-train two stacked sparse autoencoders (small 50/50, large 200/200) on unlabelled patches around the "
        "objects, fine-tune them on positive and negative grasp rectangles (optionally mining hard negatives), report the "
        "held-out top-1 accuracy on every test scene with a positive grasp, and write the checkpoint.  With the "
        "defaults on the small set this takes about 5 minutes on 2 CPU cores (2 of them the held-out report); "
        "--scenes, --epochs, --small-sizes, --large-sizes and --test-scenes make it quicker."))
    count, positive = _int_in(0, what="a count"), _int_in(1, what="an integer")
    q.add_argument("--data", default="small", help="dataset name (tiny, small, full) or folder")
    q.add_argument("--out", default="data/checkpoints/lenz.pt", help="checkpoint to write")
    q.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refuse)")
    q.add_argument("--seed", type=_int_in(0, what="a seed"), default=0, help="seed of the split, the patches and the networks")
    q.add_argument("--ratio", type=_fraction, default=0.8, help="train share of the objects (object-wise split)")
    q.add_argument("--val-fraction", type=_fraction, default=0.1, help="share of the train side held out for validation")
    q.add_argument("--scenes", type=positive, default=None, help="train on this many of the training scenes, drawn with the seed (default: all)")
    q.add_argument("--val-scenes", type=count, default=40, help="validation scenes scored at the end of training")
    q.add_argument("--test-scenes", type=count, default=None, help="held-out scenes to report on (default: all)")
    q.add_argument("--kind", choices=["lenz", "wang"], default="lenz", help="channels: Lenz's 7 or Wang's 9")
    q.add_argument("--patch-size", type=_int_in(4, 256, "a patch side"), default=24, help="patch side in pixels")
    q.add_argument("--small-sizes", type=_int_list, default=(50, 50), help="hidden units of the small network")
    q.add_argument("--large-sizes", type=_int_list, default=(200, 200), help="hidden units of the large network")
    q.add_argument("--pretrain-epochs", type=count, default=5, help="SSAE pre-training epochs per layer")
    q.add_argument("--epochs", type=count, default=8, help="fine-tuning epochs (15 overfit on the validation scenes)")
    q.add_argument("--label-smoothing", type=_smoothing, default=0.0, help="fine-tune towards y * (1 - e) + e / 2 instead of the 0/1 labels (default 0: off; 0.1-0.3 moved the validation scenes by 1-2 of 80, within the run-to-run spread)")
    q.add_argument("--hard-negatives", type=count, default=0, help="rounds of hard-negative mining (0: none; 2 did not help on the validation scenes)")
    q.add_argument("--hard-negative-scenes", type=positive, default=100, help="training scenes mined per round")
    q.add_argument("--random-negatives", type=count, default=48, help="random rectangles on the objects per scene")
    q.add_argument("--unlabelled", type=count, default=16, help="extra unlabelled rectangles per scene for pre-training")
    q.add_argument("--pretrain-patches", type=positive, default=20000, help="at most this many patches pre-train")
    q.add_argument("--no-pretrain", action="store_true", help="skip SSAE pre-training (random init, fine-tuned only)")
    q.add_argument("--no-structured", action="store_true", help="drop Lenz's multimodal structured penalty")
    q.add_argument("--penalty", choices=("lenz", "weighted_l1"), default="lenz",
                   help="form of the multimodal structured penalty: Lenz 2015's smooth L0 of each modality's largest "
                        "weight ('lenz'), or GraspLab's own size-weighted L1 of it ('weighted_l1')")
    q.add_argument("--no-mask-scaling", action="store_true", help="drop the whitening's visible-fraction scaling")
    q.add_argument("--search", choices=["cascade", "exhaustive", "closed_loop"], default="cascade",
                   help="search used for the held-out report")
    q.add_argument("--threads", type=_int_in(1, MAX_THREADS, "a number of threads"),
                   default=None, help="torch threads (default: torch's choice)")
    q.add_argument("--no-progress", action="store_true", help="no progress bars or notes")
    q.set_defaults(func=_cmd_train_lenz)
    _add_train_rpn(models)


_anchor_scales = _comma_list(int, "anchor scales such as 4,8,16,32",
                             lambda v: all(1 <= x <= MAX_SCALE for x in v) and len(set(v)) == len(v),
                             f"distinct anchor scales from 1 to {MAX_SCALE}")


def _scales(text: str) -> tuple[int, ...]:
    """--scales: distinct positive anchor scales, comma-separated, returned ascending."""
    return tuple(sorted(_anchor_scales(text)))


def _device_name(text: str) -> str:
    """--device: 'cpu', 'cuda' or 'cuda:N' (whether the GPU is there is checked before training starts)."""
    import re

    if not re.fullmatch(r"cpu|cuda(:\d{1,3})?", text):
        raise argparse.ArgumentTypeError(f"expected cpu, cuda or cuda:N, got {text!r}")
    return text


def _add_train_rpn(models) -> None:
    q = models.add_parser("rpn", help="the oriented-anchor two-stage detector (Jiang et al. 2021)", description=(
        "Train the oriented-anchor two-stage grasp detector (course_lib.rpn, Jiang et al. 2021): a ResNet and FPN, "
        "a region proposal network over oriented anchors (six angles, --scales), rotated ROI align and two fully "
        "connected layers that refine and score each proposal.  A synthetic set is split image-wise by --seed "
        "(validation from the train side; printed); a Cornell, Jacquard or NeuroGrasp-layout folder trains on the "
        "train side of --fold, each image cropped and resized to the synthetic 260 x 346, fx 300 px geometry.  "
        "Training goes through course_lib.train.fit (progress bars; the training state is written beside --out, "
        "as NAME.training.pt, after every epoch, and --resume continues it after an interruption), then the held-out "
        "top-1 and top-5 accuracy is printed, the detector is written to --out and the training state removed.  "
        "--scenes and --epochs make it quicker."))
    count, positive = _int_in(0, what="a count"), _int_in(1, what="an integer")
    q.add_argument("--modality", choices=tuple(RPN_MODALITIES), default="rgbd", help=(
        "input mode: " + "; ".join(f"{k}: {v}" for k, v in RPN_MODALITIES.items()) + " (default: rgbd)"))
    q.add_argument("--data", default="small", help=(
        "a named set (tiny, small, full) or a folder: a GraspLab build, or a Cornell, Jacquard or "
        "NeuroGrasp-layout one (default: small)"))
    q.add_argument("--out", default=None, help="checkpoint to write (default: data/checkpoints/rpn_MODALITY.pt)")
    q.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refuse)")
    q.add_argument("--resume", action="store_true", help=(
        "continue an interrupted run from the training state beside --out (NAME.training.pt); repeat its settings"))
    q.add_argument("--seed", type=_int_in(0, what="a seed"), default=0, help=(
        "seed of the split, the augmentations and the network (default: 0)"))
    q.add_argument("--ratio", type=_fraction, default=0.8, help="train share of the image-wise split (default: 0.8)")
    q.add_argument("--val-fraction", type=_fraction, default=_RPN_VAL_FRACTION, help=(
        f"share of the train side held out for validation (default: {_RPN_VAL_FRACTION})"))
    q.add_argument("--epochs", type=positive, default=None, help=(
        "training epochs (default: train_rpn's, a fixed budget of training crops per modality divided by the number "
        "of training scenes: rpn_training.default_epochs)"))
    q.add_argument("--batch-size", type=positive, default=None, help="scenes per batch (default: train_rpn's)")
    q.add_argument("--lr", type=_number_in("a positive learning rate", lambda v: 0.0 < v < float("inf")),
                   default=None, help="learning rate (default: train_rpn's)")
    q.add_argument("--scales", type=_scales, default=(4, 8, 16, 32), help=(
        "anchor scales, comma-separated; an anchor's size sqrt(w h) is 1.5 px times its scale (default: 4,8,16,32; "
        "the paper's ablation also tries 8,16,32 and 4,8,16)"))
    q.add_argument("--scenes", type=positive, default=None, help=(
        "train on this many of the training scenes, drawn with the seed (default: all)"))
    q.add_argument("--val-scenes", type=count, default=40, help="at most this many validation scenes (default: 40)")
    q.add_argument("--test-scenes", type=count, default=None, help="held-out scenes to report on (default: all)")
    q.add_argument("--no-augment", action="store_true", help=(
        "no augmentation (default: flips, rotations, colour jitter and camera effects drawn per scene and epoch)"))
    q.add_argument("--device", type=_device_name, default="cpu", help=(
        "cpu (default), or cuda / cuda:N where torch sees a GPU; training never needs one"))
    _add_folder_options(q, "folders: train on the train side of this fold (0-based) of --folds and report on its "
                           "test side (default: 0)")
    q.add_argument("--threads", type=_int_in(1, MAX_THREADS, "a number of threads"),
                   default=None, help="torch threads (default: torch's choice)")
    q.add_argument("--no-progress", action="store_true", help="no progress bars or notes")
    q.set_defaults(func=_cmd_train_rpn)


#: --iou: overlap thresholds such as 0.25,0.35
_iou_list = _comma_list(float, "thresholds such as 0.25,0.35", lambda v: all(0.0 <= x < 1.0 for x in v),
                        "thresholds in [0, 1)")


def _add_folder_options(p, fold_help: str) -> None:
    """The options of a Cornell, Jacquard or NeuroGrasp-layout --data folder (evaluate, train rpn)."""
    p.add_argument("--fold", type=_int_in(0, what="a fold number"), default=None, help=fold_help)
    p.add_argument("--folds", type=_int_in(2, what="a number of folds"), default=5,
                   help="folders: the number of cross-validation folds (default: 5, the Cornell practice)")
    p.add_argument("--fold-by", choices=["image", "object"], default="image", help=(
        "folders: image-wise folds, or object-wise ones (no object on both sides; Cornell needs its z.txt, "
        "Jacquard uses the model id; default: image)"))
    p.add_argument("--jacquard-depth", choices=["perfect", "stereo"], default="perfect",
                   help="Jacquard folders: the rendered (perfect) or the simulated stereo depth (default: perfect)")
    p.add_argument("--depth-resize", choices=["masked", "nearest"], default="masked", help=(
        "folders: how depth is resized: masked (average of the valid readings only, so missing 0s never blend) "
        "or nearest (default: masked)"))


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="score a detector with the rectangle metric", description=(
        "Run a detector on a dataset and print top-k accuracy under the rectangle metric "
        "(IoU > 25% and angle within 30 deg), with the table over IoU and angle thresholds, then a table of "
        "top-k accuracy at each --iou threshold (default 0.25 and 0.35, the outside checks' two) for the model "
        "and, beside it, the --baseline rule (default mask_pca), counting only scenes with a positive grasp. "
        "On a named synthetic set it scores the held-out (test) side of a seeded split by default and says "
        "which split it scored and why (a fitted detector's score on its own training images would flatter it); "
        "for small and full it also scores the fresh-seed test set (load('test'), built if missing, from a seed "
        "no training or validation set uses) beside the split, and prints the seeds.  --data may instead be a "
        "Cornell, Jacquard or NeuroGrasp-layout folder (detected by its file names): each image is cropped to "
        "the model's aspect ratio and resized to its input geometry (the Lenz and RPN detectors': the synthetic "
        "260 x 346, fx 300 px), the ground truth and K are mapped the same way, and the K and depth source "
        "used are printed."))
    p.add_argument("--model", default="mask_centre", choices=sorted(DETECTORS), metavar="MODEL",
                   help="detector: " + "; ".join(f"{k}: {v}" for k, v in DETECTORS.items()) + " (default: mask_centre)")
    p.add_argument("--checkpoint", default=None, help="checkpoint path for learned detectors")
    p.add_argument("--data", default=None, help=(
        "a named set (tiny, small, full, test: the fresh-seed test set) or a folder: a GraspLab build, or a "
        "Cornell (pcdXXXXr.png ...), Jacquard (<n>_<model>_RGB.png ...) or NeuroGrasp-layout (timestamps.txt) "
        "folder; default: $COURSE_DATA or tiny"))
    p.add_argument("--split", choices=["test", "train", "all"], default="test", help=(
        "named sets: which images to score: the test or train side of the split (image-wise; for lenz the "
        "object-wise split train lenz uses; a fitted baseline is fitted on train), or all of them (default: test)"))
    p.add_argument("--ratio", type=_fraction, default=0.8, help="train fraction of the split (default: 0.8)")
    p.add_argument("--seed", type=_int_in(0, what="a seed"), default=0, help="split and fold seed (default: 0)")
    p.add_argument("--top-k", type=_int_in(1, what="a number of predictions"), default=1,
                   help="an image counts correct if any of its top k predictions is (default: 1)")
    p.add_argument("--criterion", choices=["jaccard", "gt_overlap"], default="jaccard", help="overlap criterion (default: jaccard)")
    p.add_argument("--iou", type=_iou_list, default=(0.25, 0.35), help=(
        "comma-separated overlap thresholds of the summary table (default: 0.25,0.35)"))
    p.add_argument("--baseline", choices=["mask_pca", "mask_centre", "none"], default="mask_pca", help=(
        "the trivial rule scored beside the model on the same images, fitted on the same train side "
        "(default: mask_pca; none: leave it out)"))
    p.add_argument("--fresh", choices=["auto", "on", "off"], default="auto", help=(
        "score the fresh-seed test set beside the split: auto (default) for small and full, not for tiny "
        "(CI's set; building 200 scenes would dominate) or folders; on: always; off: never"))
    p.add_argument("--fresh-scenes", type=_int_in(1, what="a number of scenes"), default=None,
                   help="score only the first N fresh test scenes with a positive grasp (default: all)")
    _add_folder_options(p, "folders: score the test side of this fold (0-based) of --folds, fitting baselines on "
                           "the rest (default: score every image; the detector was not trained on the folder)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_evaluate)


def _add_doctor(sub) -> None:
    p = sub.add_parser("doctor", help="say whether the optional parts (Open3D, torch) work here",
                       description="Say whether Open3D and torch import here, and how to fix them if not.")
    p.add_argument("--quiet", action="store_true", help="print only what is wrong")
    p.set_defaults(func=_cmd_doctor)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m course_lib``: one sub-command per entry of ``--help``."""
    parser = _Parser(prog="python -m course_lib", description=DESCRIPTION,
                     epilog="python -m course_lib COMMAND --help shows a command's options.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")
    for add in (_add_data, _add_train, _add_evaluate, _add_doctor):
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit status (0 done, 2 a user error, 130 interrupted)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help (0) or a bad argument (2, one line already printed)
        return done.code
    try:
        return args.func(args)
    except (ValueError, OSError) as err:  # OSError: FileNotFoundError, FileExistsError, PermissionError, ...
        print("error: " + " ".join(str(err).split()), file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        key = f"{args.command} {args.model}" if args.command == "train" else args.command
        print(f"\ninterrupted: {RESUME_HINT[key]}", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
