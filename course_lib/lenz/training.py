"""How a Lenz detector is trained: one named function per stage, run in order by :func:`train_lenz`.

1. :func:`fit_size_grid`: the sliding window's grid of openings w and jaw
   sizes h, fitted to the training positives;
2. :func:`build_patch_sets`: per scene, patches of the labelled rectangles
   (``course_lib.lenz.rectangles.training_rectangles``) and of unlabelled
   ones (``unlabelled_rectangles``);
3. :func:`fit_pretraining_whitening`: Lenz's whitening, fitted on the
   pre-training pool (a seeded sample of every patch, labels ignored);
4. :func:`pretrain_networks`: both stacks pre-trained as sparse
   autoencoders on that pool (or left at their random initial weights,
   the ablation);
5. :func:`fine_tune_networks`: both scorers fine-tuned on the labelled
   patches;
6. :func:`add_hard_negatives`: rounds of hard-negative mining (none by
   default);
7. :func:`validate`: the figures on the validation scenes, recorded in
   ``detector.info``.

:func:`pretraining_patches` is the pre-training data of notebook 05
(patches of labelled and unlabelled rectangles, for a toy autoencoder), and
:func:`split_scenes` is the object-wise train / validation / test split that
``python -m course_lib train lenz`` trains on.

Every stage draws from a seed derived from ``(seed, stage, ...)``
(:func:`derived_seed`), so a run with the same seed gives the same weights
(on the same number of torch threads).

(Over 500 lines: seven stages, each with its contract in a docstring, and
the recipe that calls them; they share one settings object.)

>>> from course_lib.datasets import load
>>> P, M = pretraining_patches([load('tiny')[0]], size=12, n_labelled=4, n_unlabelled=4)
>>> P.shape[1:], M.dtype
((7, 12, 12), dtype('bool'))
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from course_lib.grasp import as_grasps
from course_lib.lenz.detector import LenzDetector
from course_lib.lenz.patches import extract_patches, modality_names, sample_channels
from course_lib.lenz.rectangles import training_rectangles, unlabelled_rectangles
from course_lib.lenz.scale import px_per_m, rescale_factor, to_scale
from course_lib.lenz.search import DEFAULT_HEIGHTS_PX, DEFAULT_WIDTHS_PX, grasp_size_grid
from course_lib.lenz.ssae import PENALTIES, SIZES, SparseAutoencoder, pretrain_stack
from course_lib.lenz.scorer import GraspScorer, fine_tune
from course_lib.lenz.whitening import WhiteningStats, feature_groups, fit_whitening, whiten

__all__ = [
    "LenzRecipe",
    "PatchSet",
    "derived_seed",
    "pretraining_patches",
    "fit_size_grid",
    "build_patch_sets",
    "fit_pretraining_whitening",
    "pretrain_networks",
    "fine_tune_networks",
    "mine_hard_negatives",
    "add_hard_negatives",
    "validate",
    "train_lenz",
    "synthetic_object_ids",
    "split_scenes",
]

_NETS = ("small", "large")


def derived_seed(seed: int, *key: int) -> int:
    """A seed for one stage of a run: ``SeedSequence([seed, *key])``'s first 32-bit word.

    >>> derived_seed(0, 1) == derived_seed(0, 1) != derived_seed(0, 2)
    True
    """
    return int(np.random.SeedSequence([int(seed), *key]).generate_state(1)[0])


def _progress(iterable, progress: bool, desc: str, total=None):
    from tqdm.auto import tqdm

    return tqdm(iterable, desc=desc, total=total, disable=not progress, unit="scene")


# --------------------------------------------------------------------------
# the settings of a training run
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class LenzRecipe:
    """The settings of one :func:`train_lenz` run (its keyword arguments; see there)."""

    kind: str = "lenz"
    size: int = 24
    small_sizes: Sequence[int] = SIZES["small"]
    large_sizes: Sequence[int] = SIZES["large"]
    pretrain: bool = True
    structured: bool = True
    penalty: str = "lenz"
    structured_weight: float | None = None
    share_filters: bool | None = None
    mask_scaling: bool = True
    n_random: int = 48
    n_jitter: int = 2
    near_misses: bool = True
    n_unlabelled: int = 16
    max_pretrain_patches: int = 20_000
    pretrain_epochs: int = 6
    finetune_epochs: int = 8
    hard_negative_rounds: int = 0
    hard_negative_scenes: int = 100
    hard_negative_epochs: int = 6
    batch_size: int = 256
    label_smoothing: float = 0.0
    seed: int = 0
    progress: bool = True

    def __post_init__(self):
        if self.kind not in ("lenz", "wang"):
            raise ValueError(f"kind: expected 'lenz' or 'wang', got {self.kind!r}")
        if self.penalty not in PENALTIES:
            raise ValueError(f"penalty: expected one of {PENALTIES}, got {self.penalty!r}")
        if self.share_filters is None:  # Wang's colour-depth sharing for Wang's channels, none for Lenz's
            object.__setattr__(self, "share_filters", self.kind == "wang")
        elif self.share_filters and self.kind != "wang":
            raise ValueError("share_filters: Wang's colour-depth filters need kind='wang' (RGB and XYZ, 3 channels "
                             "each); Lenz's depth and YUV differ in size")


@dataclass
class PatchSet:
    """Patches of training rectangles: (N, C, S, S) float32 ``patches`` and bool ``masks``, (N,) int64
    ``labels`` (1 good, 0 bad, -1 unlabelled) and the number of scenes they came from; ``input_shape``
    ([H, W], the scenes' most common image size) and ``K`` (3x3 list, the mean of the scenes' K)."""

    patches: np.ndarray
    masks: np.ndarray
    labels: np.ndarray
    n_scenes: int
    input_shape: list | None = None
    K: list | None = None


def _geometry(shapes: list, Ks: list) -> tuple[list, list]:
    """The most common (H, W) of the scenes (the first of equally common ones) and the mean of their K."""
    values, counts = np.unique(np.array(shapes, dtype=np.int64), axis=0, return_counts=True)
    first = {tuple(v): i for i, v in reversed(list(enumerate(shapes)))}
    best = max(range(len(values)), key=lambda k: (counts[k], -first[tuple(values[k])]))
    return [int(v) for v in values[best]], np.mean(np.array(Ks, dtype=np.float64), axis=0).tolist()


# --------------------------------------------------------------------------
# patches
# --------------------------------------------------------------------------


def pretraining_patches(samples, *, size: int = 24, n_labelled: int = 8, n_unlabelled: int = 16,
                        seed=0) -> tuple[np.ndarray, np.ndarray]:
    """Patches to pre-train an autoencoder on, as notebook 05 cuts them (labels ignored).

    samples: sample dicts (rgb, depth, K, grasps, objects with masks), in
    order.  One ``rng = numpy.random.default_rng(seed)`` is drawn from over
    all of them: per sample, ``training_rectangles(s, n_labelled, rng)``'s
    rectangles and ``unlabelled_rectangles(s, n_unlabelled, rng)``, cut from
    Lenz's channels (``lenz_channels``) as ``size`` x ``size`` patches
    (``extract_patches``).  Returns ``(patches, masks)``: (N, 7, size, size)
    float32 and bool, the samples' patches concatenated in order.
    ValueError when there are no samples.

    >>> from course_lib.datasets import load
    >>> P, M = pretraining_patches([load('tiny')[1]], size=8, n_labelled=2, n_unlabelled=3)
    >>> P.shape[1:], bool(M.any())
    ((7, 8, 8), True)
    """
    rng = np.random.default_rng(seed)
    P, M = [], []
    for s in samples:
        rects = np.concatenate([training_rectangles(s, n_labelled, rng)[0], unlabelled_rectangles(s, n_unlabelled, rng)])
        channels, valid = sample_channels(s, "lenz")
        patches, masks = extract_patches(channels, rects, size=size, valid=valid)
        P.append(patches)
        M.append(masks)
    if not P:
        raise ValueError("samples: no samples to cut patches from")
    return np.concatenate(P), np.concatenate(M)


def fit_size_grid(samples, search: dict | None = None) -> dict:
    """Stage 1: the search settings with the window's w x h grid fitted to the samples' positives.

    search: settings that win over the fit (a ``widths_px`` and
    ``heights_px`` given there are kept).  Returns a new dict with
    ``widths_px`` and ``heights_px`` (``grasp_size_grid``, as many values
    as ``DEFAULT_WIDTHS_PX`` and ``DEFAULT_HEIGHTS_PX``).  ValueError when
    the samples hold no positive grasp.
    """
    search = dict(search or {})
    positives = np.concatenate([as_grasps(s["grasps"], "train_samples[...]['grasps']")[:, :5] for s in samples])
    if len(positives) == 0:
        raise ValueError("train_samples: no positive grasps")
    if "widths_px" not in search or "heights_px" not in search:
        widths, heights = grasp_size_grid(positives, n_widths=len(DEFAULT_WIDTHS_PX),
                                          n_heights=len(DEFAULT_HEIGHTS_PX))
        search.setdefault("widths_px", list(widths))
        search.setdefault("heights_px", list(heights))
    return search


def build_patch_sets(samples, recipe: LenzRecipe, widths_px, heights_px, *, n_jitter: int | None = None,
                     n_unlabelled: int | None = None, seed: int | None = None,
                     desc: str = "training patches") -> PatchSet:
    """Stage 2: per sample, patches of its labelled and unlabelled rectangles.

    Sample i draws from ``default_rng([seed, i])`` (seed: the recipe's by
    default): ``training_rectangles`` (``recipe.n_random``, ``n_jitter``,
    ``recipe.near_misses``) and ``unlabelled_rectangles`` (``n_unlabelled``)
    on the w x h grid.  n_jitter, n_unlabelled: the recipe's by default
    (validation patches use 0 and 0).  ValueError naming ``desc`` when
    there are no samples.
    """
    n_jitter = recipe.n_jitter if n_jitter is None else n_jitter
    n_unlabelled = recipe.n_unlabelled if n_unlabelled is None else n_unlabelled
    seed = recipe.seed if seed is None else seed
    P, M, Y, n = [], [], [], 0
    shapes, Ks = [], []
    total = len(samples) if hasattr(samples, "__len__") else None
    for i, s in enumerate(_progress(samples, recipe.progress, desc, total=total)):
        rng = np.random.default_rng([int(seed), i])
        g, y, _ = training_rectangles(s, recipe.n_random, rng, n_jitter=n_jitter, near_misses=recipe.near_misses,
                                      widths_px=widths_px, heights_px=heights_px)
        u = unlabelled_rectangles(s, n_unlabelled, rng, widths_px=widths_px, heights_px=heights_px)
        ch, ok = sample_channels(s, recipe.kind)
        p, m = extract_patches(ch, np.concatenate([g, u]), recipe.size, valid=ok, kind=recipe.kind)
        P.append(p)
        M.append(m)
        Y.append(np.concatenate([y, np.full(len(u), -1, np.int64)]))
        shapes.append(np.shape(s["rgb"])[:2])
        Ks.append(np.asarray(s["K"], dtype=np.float64))
        n += 1
    if n == 0:
        raise ValueError(f"{desc}: no samples")
    return PatchSet(np.concatenate(P), np.concatenate(M), np.concatenate(Y), n, *_geometry(shapes, Ks))


# --------------------------------------------------------------------------
# whitening, pre-training, fine-tuning
# --------------------------------------------------------------------------


def fit_pretraining_whitening(patch_set: PatchSet, recipe: LenzRecipe) -> tuple[WhiteningStats, np.ndarray]:
    """Stage 3: the pre-training pool (up to ``recipe.max_pretrain_patches`` patches, a seeded
    permutation, labels ignored) and the whitening fitted on it.  Returns ``(stats, pool indices)``."""
    rng = np.random.default_rng(derived_seed(recipe.seed, 1))
    pool = rng.permutation(len(patch_set.labels))[:recipe.max_pretrain_patches]
    stats = fit_whitening(patch_set.patches[pool], patch_set.masks[pool], recipe.kind)
    return stats, pool


def _random_stack(n_in: int, sizes, groups, recipe: LenzRecipe, names, seed: int):
    """Layers built as ``pretrain_stack`` builds them, left at their random initial weights."""
    layers, d = [], n_in
    for i, h in enumerate(sizes):
        first = i == 0
        layers.append(SparseAutoencoder(d, int(h), decoder="linear" if first else "sigmoid",
                                        groups=groups if first else None, modality_names=names if first else None,
                                        structured=recipe.structured and first, penalty=recipe.penalty,
                                        structured_weight=recipe.structured_weight,
                                        share_filters=bool(recipe.share_filters) and first,
                                        patch_size=recipe.size if first else None,
                                        seed=int(np.random.SeedSequence([seed, i]).generate_state(1)[0])))
        d = int(h)
    return layers


def pretrain_networks(X_pool, V_pool, stats: WhiteningStats, recipe: LenzRecipe) -> dict:
    """Stage 4: ``{'small': stack, 'large': stack}``, each pre-trained greedily on the whitened pool
    (``pretrain_stack``), or with ``recipe.pretrain=False`` left at its random initial weights."""
    groups = feature_groups(stats)
    names = list(modality_names(recipe.kind))
    stacks = {}
    for j, (net, sizes) in enumerate(zip(_NETS, (recipe.small_sizes, recipe.large_sizes))):
        if recipe.pretrain:
            stacks[net] = pretrain_stack(X_pool, V_pool, groups, sizes=sizes, epochs=recipe.pretrain_epochs,
                                         seed=derived_seed(recipe.seed, 2, j), structured=recipe.structured,
                                         penalty=recipe.penalty, structured_weight=recipe.structured_weight,
                                         share_filters=bool(recipe.share_filters),
                                         patch_size=recipe.size, modality_names=names,
                                         batch_size=recipe.batch_size, progress=recipe.progress)
        else:
            stacks[net] = _random_stack(X_pool.shape[1], sizes, groups, recipe, names, derived_seed(recipe.seed, 2, j))
    return stacks


def fine_tune_networks(nets: dict, X, y, V, recipe: LenzRecipe, *, epochs: int, seed_key: tuple,
                       val=None) -> dict:
    """Stages 5 and 6: fine-tune each scorer of ``nets`` (in place) on labelled whitened patches.

    ``seed_key``: the stage's key, network j draws from ``derived_seed(seed, *seed_key, j)``.
    Returns ``{'small': History, 'large': History}``.
    """
    histories = {}
    for j, net in enumerate(_NETS):
        histories[net] = fine_tune(nets[net], X, y, V, epochs=epochs, seed=derived_seed(recipe.seed, *seed_key, j),
                                   batch_size=recipe.batch_size, label_smoothing=recipe.label_smoothing, val=val,
                                   progress=recipe.progress)
    return histories


def mine_hard_negatives(detector: LenzDetector, samples, n_top: int = 10, progress: bool = False):
    """Rectangles the detector ranks high that match no ground truth, as ``(patches, masks)`` or None.

    Per sample: the cascade's first ``n_top`` re-ranked rows and the small
    network's first ``2 n_top`` first-stage rows that ``grasp_correct``
    calls wrong.
    """
    from course_lib.metrics import grasp_correct

    P, M = [], []
    for s in _progress(samples, progress, "mine hard negatives", total=len(samples)):
        res = detector.explain(s, "cascade").result
        rows = [res.grasps[:n_top, :5]]
        if res.first_stage is not None and len(res.first_stage):
            fs = res.first_stage
            rows.append(fs[np.argsort(-fs[:, 5], kind="stable")[: 2 * n_top], :5])
        g = np.concatenate(rows)
        if len(g) == 0:
            continue
        g = g[~grasp_correct(g, s["grasps"])] if len(s["grasps"]) else g
        if len(g):
            ch, ok = detector.channels(s)
            p, m = extract_patches(ch, g, detector.size, valid=ok, kind=detector.kind)
            P.append(p)
            M.append(m)
    if not P:
        return None
    return np.concatenate(P), np.concatenate(M)


def add_hard_negatives(detector: LenzDetector, train_samples, labelled: tuple, recipe: LenzRecipe,
                       histories: dict, val=None, say=None) -> tuple[tuple, int]:
    """Stage 6: ``recipe.hard_negative_rounds`` rounds of mining on ``recipe.hard_negative_scenes``
    seeded training scenes; each round adds the mined patches as negatives to ``labelled``
    ``(X, V, y)`` and fine-tunes both networks ``recipe.hard_negative_epochs`` more (``histories``
    updated).  Returns ``(labelled, number of hard negatives)``."""
    say = say or (lambda msg: None)
    X_lab, V_lab, y_lab = labelled
    nets = {"small": detector.small, "large": detector.large}
    n_hard = 0
    for r in range(int(recipe.hard_negative_rounds)):
        pick = np.random.default_rng(derived_seed(recipe.seed, 5, r)).permutation(len(train_samples))
        pick = pick[:recipe.hard_negative_scenes]
        mined = mine_hard_negatives(detector, [train_samples[int(i)] for i in np.sort(pick)], 10, recipe.progress)
        if mined is None:
            break
        Xh, Vh = whiten(*mined, detector.whitening, mask_scaling=recipe.mask_scaling)
        n_hard += len(Xh)
        X_lab = np.concatenate([X_lab, Xh])
        V_lab = np.concatenate([V_lab, Vh])
        y_lab = np.concatenate([y_lab, np.zeros(len(Xh), np.int64)])
        histories.update(fine_tune_networks(nets, X_lab, y_lab, V_lab, recipe, epochs=recipe.hard_negative_epochs,
                                            seed_key=(6, r), val=val))
        say(f"hard negatives, round {r + 1}: {len(Xh)} mined")
    return (X_lab, V_lab, y_lab), n_hard


def validate(detector: LenzDetector, val_samples, histories: dict, say=None) -> dict:
    """Stage 7: ``val_patch_accuracy`` (each network's last validation-patch accuracy) and
    ``val_accuracy`` (the cascade's top-1 accuracy on the validation scenes with a positive grasp)."""
    from course_lib.lenz.evaluation import evaluate_detector

    say = say or (lambda msg: None)
    out = {"val_patch_accuracy": {k: float(h.val["accuracy"][-1]) for k, h in histories.items()
                                  if h.val.get("accuracy")}}
    scored = [s for s in val_samples if len(s["grasps"])]  # no detector is right where there is no positive
    if scored:
        out["val_accuracy"] = float(evaluate_detector(detector, scored)["accuracy"])
        say(f"validation top-1 accuracy (cascade): {out['val_accuracy']:.3f} on {len(scored)} scenes "
            "with a positive grasp")
    return out


def _training_info(recipe: LenzRecipe, n_scenes: int, y_lab, n_hard: int, n_pool: int, histories: dict) -> dict:
    return {
        "kind": recipe.kind, "size": int(recipe.size), "small_sizes": [int(v) for v in recipe.small_sizes],
        "large_sizes": [int(v) for v in recipe.large_sizes], "pretrain": bool(recipe.pretrain),
        "structured": bool(recipe.structured), "penalty": recipe.penalty,
        "structured_weight": None if recipe.structured_weight is None else float(recipe.structured_weight),
        "share_filters": bool(recipe.share_filters), "mask_scaling": bool(recipe.mask_scaling), "seed": int(recipe.seed),
        "n_train_scenes": int(n_scenes), "n_positive": int((y_lab == 1).sum()), "n_negative": int((y_lab == 0).sum()),
        "n_hard_negative": int(n_hard), "n_pretrain_patches": int(n_pool),
        "pretrain_epochs": int(recipe.pretrain_epochs), "finetune_epochs": int(recipe.finetune_epochs),
        "hard_negative_rounds": int(recipe.hard_negative_rounds), "label_smoothing": float(recipe.label_smoothing),
        "n_random": int(recipe.n_random), "n_jitter": int(recipe.n_jitter), "near_misses": bool(recipe.near_misses),
        "n_unlabelled": int(recipe.n_unlabelled),
        "final_loss": {k: float(h.loss[-1]) for k, h in histories.items() if h.loss},
    }


# --------------------------------------------------------------------------
# the recipe
# --------------------------------------------------------------------------


def train_lenz(
    train_samples,
    *,
    val_samples=None,
    kind: str = LenzRecipe.kind,
    size: int = LenzRecipe.size,
    small_sizes: Sequence[int] = LenzRecipe.small_sizes,
    large_sizes: Sequence[int] = LenzRecipe.large_sizes,
    pretrain: bool = LenzRecipe.pretrain,
    structured: bool = LenzRecipe.structured,
    penalty: str = LenzRecipe.penalty,
    structured_weight: float | None = LenzRecipe.structured_weight,
    share_filters: bool | None = LenzRecipe.share_filters,
    mask_scaling: bool = LenzRecipe.mask_scaling,
    n_random: int = LenzRecipe.n_random,
    n_jitter: int = LenzRecipe.n_jitter,
    near_misses: bool = LenzRecipe.near_misses,
    n_unlabelled: int = LenzRecipe.n_unlabelled,
    max_pretrain_patches: int = LenzRecipe.max_pretrain_patches,
    pretrain_epochs: int = LenzRecipe.pretrain_epochs,
    finetune_epochs: int = LenzRecipe.finetune_epochs,
    hard_negative_rounds: int = LenzRecipe.hard_negative_rounds,
    hard_negative_scenes: int = LenzRecipe.hard_negative_scenes,
    hard_negative_epochs: int = LenzRecipe.hard_negative_epochs,
    batch_size: int = LenzRecipe.batch_size,
    label_smoothing: float = LenzRecipe.label_smoothing,
    search: dict | None = None,
    seed: int = LenzRecipe.seed,
    progress: bool = LenzRecipe.progress,
    log=None,
) -> LenzDetector:
    """Train a :class:`LenzDetector` on RGB-D samples with grasp labels: the stages of the module docstring.

    train_samples: a sequence of sample dicts (rgb, depth, K, grasps,
    neg_grasps, objects with masks), e.g. a ``CornellDataset``.
    val_samples: optional held-out samples (from the training side of the
    split, never the test side): their patches give the fine-tuning's
    validation loss and accuracy, and the detector's top-1 accuracy on them
    is recorded in ``info['val_accuracy']`` (over the scenes with at least
    one positive grasp).
    kind, size: channels ('lenz' or 'wang') and patch side.
    small_sizes, large_sizes: hidden units of the two networks (Lenz: 50/50
    and 200/200).
    pretrain: SSAE pre-training (False: both stacks keep their random
    initial weights and are only fine-tuned, the ablation).  structured:
    the multimodal group penalty on the first layer (pre-training and
    fine-tuning); penalty: its form, ``'lenz'`` (Lenz 2015's smooth L0 of
    each modality's largest weight, the default) or ``'weighted_l1'``
    (GraspLab's own size-weighted L1 of it; ``course_lib.lenz.ssae``);
    structured_weight: its coefficient (None: the form's default,
    ``ssae.STRUCTURED_WEIGHT[penalty]``).
    share_filters: Wang's colour-depth shared first-layer filters (None:
    on for ``kind='wang'``, off for ``'lenz'``; True needs ``'wang'``).
    mask_scaling: the whitening's visible-fraction scaling.

    Data, per training scene (seeded by ``(seed, scene position)``):
    labelled rectangles from ``training_rectangles`` (the positives,
    ``n_jitter`` jittered copies each, the ``neg_grasps``, with
    ``near_misses`` a near miss of each positive, and ``n_random`` random
    rectangles on the objects labelled by the rectangle metric) and
    ``n_unlabelled`` rectangles around the objects
    (``unlabelled_rectangles``).  The whitening is fitted on, and both
    stacks are pre-trained (``pretrain_epochs`` per layer, Adam) on, up to
    ``max_pretrain_patches`` of all these patches with the labels ignored.
    Then each network is fine-tuned (``fine_tune``: logistic output, the
    weight penalties kept, ``finetune_epochs`` of Adam in minibatches of
    ``batch_size``, through ``course_lib.train.fit``).  label_smoothing:
    passed to ``fine_tune`` (0: the labels as given).
    hard_negative_rounds: rounds of hard-negative mining (default none): the
    detector is run on ``hard_negative_scenes`` training scenes, the
    rectangles it ranks high that match no ground truth are added as
    negatives, and both networks are fine-tuned ``hard_negative_epochs``
    more.

    The sliding-window size grid is fitted to the training positives
    (``grasp_size_grid``) unless ``search`` sets ``widths_px``/``heights_px``.
    log: a callable taking a str (e.g. ``print``) for progress notes.
    Returns the detector; ``detector.info`` records the settings, the patch
    counts, the seconds each stage took, the validation figures and the
    training geometry: ``input_shape`` ([H, W], the training images' most
    common size) and ``K`` (3x3 nested list, the mean of their intrinsics).
    Raises ValueError for no samples, no positive grasp, a bad ``kind`` or
    ``penalty``, or ``share_filters=True`` with ``kind='lenz'``.

    Cheap settings for a smoke test (a few seconds on one core): ``size=12,
    small_sizes=(8, 8), large_sizes=(8, 8), pretrain_epochs=1,
    finetune_epochs=1, n_random=12, n_unlabelled=4``, two to four scenes.
    """
    recipe = LenzRecipe(kind=kind, size=size, small_sizes=small_sizes, large_sizes=large_sizes, pretrain=pretrain,
                        structured=structured, penalty=penalty, structured_weight=structured_weight,
                        share_filters=share_filters,
                        mask_scaling=mask_scaling, n_random=n_random, n_jitter=n_jitter,
                        near_misses=near_misses, n_unlabelled=n_unlabelled,
                        max_pretrain_patches=max_pretrain_patches, pretrain_epochs=pretrain_epochs,
                        finetune_epochs=finetune_epochs, hard_negative_rounds=hard_negative_rounds,
                        hard_negative_scenes=hard_negative_scenes, hard_negative_epochs=hard_negative_epochs,
                        batch_size=batch_size, label_smoothing=label_smoothing, seed=seed, progress=progress)
    say = log or (lambda msg: None)
    t_start = time.perf_counter()
    train_samples = list(train_samples) if not hasattr(train_samples, "__getitem__") else train_samples
    if len(train_samples) == 0:
        raise ValueError("train_samples: no samples to train on")
    # metric scale (ours, course_lib.lenz.scale): learn at the training scenes' median pixels per metre, and
    # resample the scenes far from it, as predict does
    search = dict(search or {})
    if "reference_px_per_m" not in search:
        search["reference_px_per_m"] = float(np.median([px_per_m(s) for s in train_samples]))
    band = search.get("rescale_band", 1.5)
    train_samples = [to_scale(s, rescale_factor(s, search["reference_px_per_m"], band)) for s in train_samples]
    search = fit_size_grid(train_samples, search)
    widths, heights = search["widths_px"], search["heights_px"]
    seconds = {}

    t = time.perf_counter()
    patch_set = build_patch_sets(train_samples, recipe, widths, heights)
    seconds["patches"] = time.perf_counter() - t
    Y = patch_set.labels
    say(f"training patches: {int((Y == 1).sum())} positive, {int((Y == 0).sum())} negative, "
        f"{int((Y < 0).sum())} unlabelled, from {patch_set.n_scenes} scenes ({seconds['patches']:.0f} s)")

    stats, pool = fit_pretraining_whitening(patch_set, recipe)
    X, V = whiten(patch_set.patches, patch_set.masks, stats, mask_scaling=mask_scaling)
    patch_set.patches = patch_set.masks = None  # free them: the whitened copies are what the networks read

    t = time.perf_counter()
    stacks = pretrain_networks(X[pool], V[pool], stats, recipe)
    seconds["pretrain"] = time.perf_counter() - t
    if pretrain:
        say(f"pre-trained {small_sizes} and {large_sizes} on {len(pool)} patches ({seconds['pretrain']:.0f} s)")

    lab = Y >= 0
    X_lab, V_lab, y_lab = X[lab], V[lab], Y[lab]
    del X, V
    val = None
    if val_samples is not None and len(val_samples):
        vset = build_patch_sets(val_samples, recipe, widths, heights, n_jitter=0, n_unlabelled=0,
                                seed=derived_seed(seed, 3), desc="validation patches")
        val = (whiten(vset.patches, vset.masks, stats, mask_scaling=mask_scaling)[0], vset.labels.astype(np.float32))
        del vset
    t = time.perf_counter()
    nets = {net: GraspScorer(stacks[net]) for net in _NETS}
    histories = fine_tune_networks(nets, X_lab, y_lab, V_lab, recipe, epochs=finetune_epochs, seed_key=(4,), val=val)
    seconds["finetune"] = time.perf_counter() - t
    detector = LenzDetector(stats, nets["small"], nets["large"], mask_scaling=mask_scaling, search=search)

    t = time.perf_counter()
    (X_lab, V_lab, y_lab), n_hard = add_hard_negatives(detector, train_samples, (X_lab, V_lab, y_lab), recipe,
                                                        histories, val, say)
    seconds["hard_negatives"] = time.perf_counter() - t

    info = _training_info(recipe, patch_set.n_scenes, y_lab, n_hard, len(pool), histories)
    # the training geometry, for evaluating on other cameras (crop and resize to it)
    info["input_shape"], info["K"] = patch_set.input_shape, patch_set.K
    if val is not None:
        t = time.perf_counter()
        info.update(validate(detector, val_samples, histories, say))
        seconds["validate"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t_start
    info["seconds"] = {k: float(v) for k, v in seconds.items()}
    detector.info = info
    return detector


# --------------------------------------------------------------------------
# the split
# --------------------------------------------------------------------------


def synthetic_object_ids(samples) -> list[list[str]]:
    """Per sample, the ids of its objects, unique across scenes: ``'<scene seed>:<object id>'``.

    The synthetic generator draws every object afresh for each scene, so an
    object-wise split of a synthetic set (``splits.object_wise`` on these
    ids) is in effect an image-wise one; it is the split the Lenz issue asks
    for, and it is what it says: no object is on both sides.

    >>> synthetic_object_ids([{"meta": {"seed": 7}, "objects": [{"id": 1}, {"id": 2}]}])
    [['7:1', '7:2']]
    """
    out = []
    for i, s in enumerate(samples):
        seed = s.get("meta", {}).get("seed", f"sample{i}")
        ids = [f"{seed}:{o['id']}" for o in s.get("objects", [])]
        out.append(ids or [f"{seed}:none"])
    return out


def split_scenes(samples, seed: int = 0, ratio: float = 0.8, val_fraction: float = 0.1) -> dict:
    """The object-wise train / validation / test split of a synthetic set, as sample positions.

    samples: a dataset or list of samples (their ``meta['seed']`` and
    object ids name the objects, :func:`synthetic_object_ids`).  ratio: the
    train share of the objects (``splits.object_wise``, seeded by
    ``seed``); val_fraction: the share of the training side's objects set
    aside for validation (choices are made on it, never on the test side).
    Synthetic objects are unique per scene, so this is in effect an
    image-wise split.  Returns ``{'train', 'val', 'test'}``: sorted int64
    arrays of positions in ``samples``.
    """
    from course_lib.datasets import splits

    ids = synthetic_object_ids(samples)
    train, test = splits.object_wise(ids, ratio=ratio, seed=seed)
    if val_fraction and len(train) >= 2:
        fit_pos, val_pos = splits.object_wise([ids[i] for i in train], ratio=1.0 - float(val_fraction),
                                              seed=derived_seed(seed, 7))
        return {"train": train[fit_pos], "val": train[val_pos], "test": test}
    return {"train": train, "val": np.zeros(0, np.int64), "test": test}
