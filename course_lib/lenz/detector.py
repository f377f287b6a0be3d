"""The Lenz-style grasp detector: segments, candidate rectangles, two scoring networks.

Lenz, Lee & Saxena (IJRR 2015) detect a grasp in an RGB-D image by scoring
many candidate rectangles with a network that was pre-trained as a stacked
sparse autoencoder and fine-tuned on labelled grasps, and by taking the best.
:class:`LenzDetector` is that pipeline, stage by stage:

1. **Objects**: ``course_lib.segmentation.segment_objects`` (RANSAC table
   plane, Wang et al. 2016); the search covers the segments it calls
   graspable.  Its test is the footprint's minimum-area rectangle, which is
   too strict for L-shaped brackets, tape rings and touching objects (their
   arms and rims fit the gripper, the rectangle does not: 18 of 100 scenes
   of the small synthetic set have no graspable segment), so when no
   segment passes the detector searches every segment and lets the network
   decide (``search['segments'] = 'fallback'``, the default; 'graspable' is
   Wang's rule, 'all' searches everything).
2. **Channels**: ``course_lib.lenz.patches.lenz_channels`` (depth, YUV,
   surface normals; ``kind='wang'``: Wang's RGB, XYZ, normals).
3. **Candidates** (``course_lib.lenz.search``): Lenz's sliding window (12
   angles, centres every ``10 * H / 480`` px, a grid of w x h fitted to the
   training grasps) over each searched segment.
4. **Scores**: each rectangle is cut out as a 24 x 24 patch
   (``extract_patches``), whitened with statistics fitted on training
   patches (``whiten``), and scored by a :class:`~course_lib.lenz.ssae.GraspScorer`:
   the small network (50 + 50 hidden units) or the large one (200 + 200).
5. **Search**:

   * ``'cascade'`` (default, Lenz): the small net scores every candidate,
     the large net re-scores the best 100;
   * ``'exhaustive'``: the large net scores every candidate;
   * ``'closed_loop'`` (Wang): the small net drives a cross-entropy loop on
     the same grid (seeds from the object's shape, then five rounds of
     sampling from Gaussians fitted to the best, then one round that
     scores the missing grid neighbours of the 40 best cells), about 1,000
     rectangles an image instead of 13,000, and the large net re-scores
     its best 100.

6. **Vote** (``search['vote']``, default on): the re-scored finalists are
   ranked by :func:`~course_lib.lenz.search.neighbourhood_vote`, the mean
   of the large net's probabilities over the 27 grid cells around each
   (one step in x, y and angle; cells outside the finalists count 0),
   instead of by their own probability; with ``search['vote_small']``
   (default on) that vote is averaged with the small net's vote over
   every rectangle it scored, so the two networks must agree.  The
   fine-tuned networks are confident (many finalists score 0.99+), and
   their arg-max lands on an isolated peak as often as on a good grasp; a
   rectangle whose neighbours score high as well is robust to a one-step
   error.  On the 80 validation scenes the shipped detector's cascade
   top-1 accuracy is 76.2 % by the large net's arg-max, 82.5 % by its
   vote and 85.0 % by both votes (``python -m benchmarks lenz`` measures
   it on the test scenes).
   ``vote=False`` is Lenz's plain arg-max.

``predict(sample)`` returns (N, 6) ``[x, y, w, h, theta, score]`` best first
(score: the vote, or the large net's probability without it, in (0, 1))
and keeps no state; ``explain(sample)`` returns the same rows with the
search itself (rounds, first-stage scores, the probabilities) and what the
call cost.

Training (:func:`train_lenz`): patches of unlabelled rectangles around the
objects (and of the labelled ones, labels ignored) pre-train both stacks
and fit the whitening; positives (the ground-truth grasps, jittered copies,
random rectangles that match one closely) and negatives (``neg_grasps``,
near misses of the positives and random rectangles on the objects that
match no positive by the rectangle metric, then hard negatives the
detector ranks high) fine-tune them.

>>> from course_lib.datasets import load
>>> det = LenzDetector.from_checkpoint(DEFAULT_CHECKPOINT)
>>> ex = det.explain(load('tiny')[10])
>>> ex.predictions.shape[1], ex.stats['n_large']
(6, 100)
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from course_lib.grasp import as_grasps, normalize_angle
from course_lib.lenz import search as _search
from course_lib.lenz.patches import extract_patches, lenz_channels, modality_names, wang_channels
from course_lib.lenz.ssae import SIZES, GraspScorer, SparseAutoencoder, fine_tune, pretrain_stack, scorer_from_state, scorer_state
from course_lib.lenz.whitening import WhiteningStats, feature_groups, fit_whitening, whiten

__all__ = [
    "DEFAULT_CHECKPOINT",
    "DEFAULT_SEARCH",
    "SEARCHES",
    "LenzDetector",
    "training_rectangles",
    "unlabelled_rectangles",
    "train_lenz",
    "evaluate_detector",
    "synthetic_object_ids",
    "split_scenes",
]

#: Where ``python -m course_lib train lenz`` writes the shipped detector.
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent.parent / "data" / "checkpoints" / "lenz.pt"

SEARCHES = ("cascade", "exhaustive", "closed_loop")

#: The search settings a detector starts from (plain values; saved in checkpoints).
DEFAULT_SEARCH = {
    "angles_deg": list(_search.DEFAULT_ANGLES_DEG),
    "step_px": None,  # Lenz's 10 px at 480 rows, scaled to the image
    "widths_px": list(_search.DEFAULT_WIDTHS_PX),
    "heights_px": list(_search.DEFAULT_HEIGHTS_PX),
    "pad_px": 20.0,
    "min_mask_fraction": 0.5,
    "segments": "fallback",  # 'graspable' | 'all' | 'fallback'
    "n_rerank": 100,  # the cascade and the closed loop: large-net re-scores
    "vote": True,  # rank the re-scored finalists by their neighbourhood vote (False: Lenz's arg-max)
    "vote_small": True,  # ... averaged with the small net's vote over all it scored (cascade, small-driven loop)
    "closed_loop_net": "small",  # the network that drives the closed loop ('small' or 'large')
    "closed_loop_iter": 5,
    "closed_loop_elite_frac": 0.15,
    "closed_loop_samples": 96,  # per segment and round
    "closed_loop_grid_seed": 48,  # coarse-grid seeds per segment
    "closed_loop_complete": 40,  # best cells whose grid neighbours a last round scores (for the votes)
    "top_k": 100,  # rows predict returns
}

_FORMAT = "course_lib.lenz.LenzDetector"
_VERSION = 1
_CHUNK = 1024  # rectangles scored at a time: patches of 1024 x 7 x 24 x 24 stay in cache-friendly sizes


def _check_sample(sample) -> None:
    if not isinstance(sample, dict):
        raise ValueError(f"sample: expected a sample dict with rgb, depth and K, got {type(sample).__name__}")
    for key in ("rgb", "depth", "K"):
        if key not in sample:
            raise ValueError(f"sample: has no {key!r} (a detector needs rgb, depth and K)")


def _channels_of(kind: str, sample: dict):
    _check_sample(sample)
    fn = lenz_channels if kind == "lenz" else wang_channels
    return fn(sample["rgb"], sample["depth"], sample["K"])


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


# --------------------------------------------------------------------------
# the detector
# --------------------------------------------------------------------------


@dataclass
class Explanation:
    """What :meth:`LenzDetector.explain` returns for one sample.

    predictions: (N, 6) ``[x, y, w, h, theta, score]``, best first (what
        ``predict`` returns).
    result: the :class:`~course_lib.lenz.search.SearchResult` (finalists,
        first-stage scores, probabilities, the closed loop's rounds).
    stats: search, n_segments, n_candidates, n_small, n_large,
        n_evaluations and ``seconds`` per stage.
    """

    predictions: np.ndarray
    result: object
    stats: dict


class LenzDetector:
    """Lenz's two-network grasp detector (see the module docstring).

    whitening: the fitted ``WhiteningStats`` (its kind, 'lenz' or 'wang',
        and patch size, 24 by default, set the channels and patches).
    small, large: the fine-tuned ``GraspScorer`` networks (Lenz: 50 + 50 and
        200 + 200 hidden units); both read ``whitening.n_features`` inputs.
    mask_scaling: Lenz's visible-fraction scaling in the whitening (on in
        training and detection alike).
    search: overrides of ``DEFAULT_SEARCH`` (a dict of plain values).
    info: a dict of plain values kept in the checkpoint (how it was trained).
    workers: threads that cut and score chunks of rectangles in parallel
        (default: ``torch.get_num_threads()``; cv2 and torch release the GIL).

    ``explain(sample)`` returns the predictions with the search trace (an
    :class:`Explanation`); ``predict`` returns the predictions alone.
    """

    def __init__(self, whitening: WhiteningStats, small: GraspScorer, large: GraspScorer, *,
                 mask_scaling: bool = True, search: dict | None = None, info: dict | None = None,
                 workers: int | None = None):
        if not isinstance(whitening, WhiteningStats):
            raise ValueError(f"whitening: expected WhiteningStats, got {type(whitening).__name__}")
        for name, net in (("small", small), ("large", large)):
            if not isinstance(net, GraspScorer):
                raise ValueError(f"{name}: expected a GraspScorer, got {type(net).__name__}")
            if net.n_in != whitening.n_features:
                raise ValueError(f"{name}: reads {net.n_in} features, the whitening gives {whitening.n_features}")
        self.whitening = whitening
        self.small = small.eval()
        self.large = large.eval()
        self.mask_scaling = bool(mask_scaling)
        self.search = _check_search(search)
        self.info = dict(info or {})
        if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
            raise ValueError(f"workers: expected a positive number of threads or None, got {workers!r}")
        self.workers = None if workers is None else int(workers)

    # --- properties ----------------------------------------------------------

    @property
    def kind(self) -> str:
        """The channel layout: 'lenz' (7 channels) or 'wang' (9)."""
        return self.whitening.kind

    @property
    def size(self) -> int:
        """The patch side in pixels."""
        return self.whitening.size

    def __repr__(self) -> str:
        hid = lambda net: "+".join(str(l.n_hidden) for l in net.layers)  # noqa: E731
        return (f"LenzDetector(kind={self.kind!r}, size={self.size}, small={hid(self.small)}, "
                f"large={hid(self.large)}, mask_scaling={self.mask_scaling})")

    # --- the stages ----------------------------------------------------------

    def channels(self, sample: dict) -> tuple[np.ndarray, np.ndarray]:
        """The sample's (H, W, C) channel stack and validity (``lenz_channels`` or ``wang_channels``)."""
        return _channels_of(self.kind, sample)

    def segments(self, sample: dict) -> list:
        """``segment_objects`` on the sample (RANSAC seed 0): every segment, graspable or not."""
        from course_lib.segmentation import segment_objects

        return segment_objects(sample["rgb"], sample["depth"], sample["K"], seed=0)

    def searched(self, segments: list) -> list:
        """The segments the search covers, by ``search['segments']`` (see the module docstring)."""
        rule = self.search["segments"]
        graspable = [s for s in segments if getattr(s, "graspable", True)]
        if rule == "graspable" or (rule == "fallback" and graspable):
            return graspable
        return list(segments)

    def score(self, channels: np.ndarray, valid: np.ndarray, grasps, net: str = "large") -> np.ndarray:
        """Probabilities that rectangles are good grasps, by one network.

        channels, valid: from :meth:`channels`.  grasps: (N, 5) rectangles
        (pixels, radians).  net: 'small' or 'large'.  Returns (N,) float64
        in (0, 1).  Rectangles are cut, whitened and scored in chunks of
        1024, on ``workers`` threads.
        """
        if net not in ("small", "large"):
            raise ValueError(f"net: expected 'small' or 'large', got {net!r}")
        g = as_grasps(grasps, "grasps")[:, :5]
        if len(g) == 0:
            return np.zeros(0)
        scorer = self.small if net == "small" else self.large

        def one(i):
            P, M = extract_patches(channels, g[i:i + _CHUNK], self.size, valid=valid, kind=self.kind)
            X, _ = whiten(P, M, self.whitening, mask_scaling=self.mask_scaling)
            with torch.no_grad():
                logits = scorer(torch.from_numpy(X))
            return torch.sigmoid(logits.double()).numpy()

        starts = range(0, len(g), _CHUNK)
        workers = self.workers or torch.get_num_threads()
        if workers > 1 and len(starts) > 1:
            with ThreadPoolExecutor(min(workers, len(starts))) as pool:
                parts = list(pool.map(one, starts))
        else:
            parts = [one(i) for i in starts]
        return np.concatenate(parts)

    def candidates(self, segments: list, image_shape, return_segments: bool = False):
        """The sliding-window candidates on the searched segments (``sliding_window_candidates``)."""
        s = self.search
        return _search.sliding_window_candidates(
            self.searched(segments), image_shape, angles_deg=s["angles_deg"], step_px=s["step_px"],
            widths_px=s["widths_px"], heights_px=s["heights_px"], min_mask_fraction=s["min_mask_fraction"],
            pad_px=s["pad_px"], graspable_only=False, return_segments=return_segments)

    def predict(self, sample: dict, search: str = "cascade", *, segments: list | None = None,
                top_k: int | None = None, seed=0) -> np.ndarray:
        """Grasps of one RGB-D sample, best first: ``explain(...).predictions``.

        The arguments are those of :meth:`explain`.  The detector keeps no
        state between calls; use :meth:`explain` for the search trace.
        """
        return self.explain(sample, search, segments=segments, top_k=top_k, seed=seed).predictions

    def explain(self, sample: dict, search: str = "cascade", *, segments: list | None = None,
                top_k: int | None = None, seed=0) -> "Explanation":
        """Grasps of one RGB-D sample with the search that found them.

        sample: a dict with rgb, depth, K.  search: 'cascade' (default),
        'exhaustive' or 'closed_loop' (see the module docstring).
        segments: ``segment_objects`` output to reuse (None: computed).
        top_k: rows to return (default ``search['top_k']``, 100).
        seed: the closed loop's sampling seed.

        Returns (N, 6) float64 ``[x, y, w, h, theta, score]``, sorted by score
        (the neighbourhood vote of the large network's probabilities, or with
        ``search['vote'] = False`` the probability itself; in (0, 1)),
        N <= top_k (the cascade and the closed loop return their 100
        finalists); (0, 6) when there is no object.

        Returns an :class:`Explanation`: ``predictions`` (those rows),
        ``result`` (the ``SearchResult``, with the probabilities in
        ``probability`` and the closed loop's rounds in ``history``) and
        ``stats`` (search, n_segments, n_candidates, n_small, n_large,
        n_evaluations, seconds per stage).
        """
        if search not in SEARCHES:
            raise ValueError(f"search: expected one of {SEARCHES}, got {search!r}")
        _check_sample(sample)
        top_k = self.search["top_k"] if top_k is None else int(top_k)
        if top_k < 1:
            raise ValueError(f"top_k: expected a positive number of rows, got {top_k!r}")
        times = {}
        t0 = time.perf_counter()
        if segments is None:
            segments = self.segments(sample)
        times["segment"] = time.perf_counter() - t0
        t = time.perf_counter()
        ch, ok = self.channels(sample)
        times["channels"] = time.perf_counter() - t
        shape = ch.shape[:2]
        used = self.searched(segments)
        index_of = {id(s): i for i, s in enumerate(segments)}
        s = self.search
        step = _search.lenz_step_px(shape) if s["step_px"] is None else float(s["step_px"])
        vote = step if s["vote"] else None
        large = lambda g: self.score(ch, ok, g, "large")  # noqa: E731
        t = time.perf_counter()
        n_candidates = 0
        if search == "closed_loop":
            net = s["closed_loop_net"]
            loop = _search.closed_loop_search(
                lambda g: self.score(ch, ok, g, net), used, shape, n_iter=s["closed_loop_iter"],
                elite_frac=s["closed_loop_elite_frac"], n_samples=s["closed_loop_samples"],
                n_grid_seed=s["closed_loop_grid_seed"], angles_deg=s["angles_deg"], widths_px=s["widths_px"],
                heights_px=s["heights_px"], step_px=step, n_complete=s["closed_loop_complete"] if s["vote"] else 0,
                min_mask_fraction=s["min_mask_fraction"], pad_px=s["pad_px"], graspable_only=False, seed=seed)
            times["candidates"] = 0.0
            if net == "small":  # the second stage, as in the cascade: the large net re-scores the best
                fin = loop.grasps[: s["n_rerank"]]
                rows, seg, prob = _search.rerank(fin, large, loop.segment[: s["n_rerank"]], vote,
                                                 loop.first_stage if s["vote_small"] else None)
                res = _search.SearchResult(rows, seg, {"small": loop.n_evaluations, "large": len(fin)},
                                           "closed_loop", history=loop.history, first_stage=loop.first_stage,
                                           probability=prob)
            else:  # the large net drove the loop: rank its best by their vote
                k = s["n_rerank"]
                rows, seg, prob = _search.rank(loop.grasps[:k, :5], loop.probability[:k], loop.segment[:k], vote)
                res = _search.SearchResult(rows, seg, {"large": loop.n_evaluations}, "closed_loop",
                                           history=loop.history, first_stage=loop.first_stage, probability=prob)
            n_small, n_large = res.evaluations.get("small", 0), res.evaluations.get("large", 0)
        else:
            cands, seg = _search.sliding_window_candidates(
                used, shape, angles_deg=s["angles_deg"], step_px=step, widths_px=s["widths_px"],
                heights_px=s["heights_px"], min_mask_fraction=s["min_mask_fraction"], pad_px=s["pad_px"],
                graspable_only=False, return_segments=True)
            n_candidates = len(cands)
            times["candidates"] = time.perf_counter() - t
            t = time.perf_counter()
            if search == "cascade":
                res = _search.cascade_search(cands, lambda g: self.score(ch, ok, g, "small"), large, segment=seg,
                                             n_rerank=s["n_rerank"], vote_step_px=vote, both_vote=s["vote_small"])
                n_small, n_large = res.evaluations["small"], res.evaluations["large"]
            else:
                res = _search.exhaustive_search(cands, large, segment=seg, top_k=top_k, vote_step_px=vote,
                                                n_vote=s["n_rerank"])
                n_small, n_large = 0, res.n_evaluations
        times["score"] = time.perf_counter() - t
        # segment positions refer to `used`; map them back to the caller's list
        res.segment = np.array([index_of.get(id(used[j]), -1) if 0 <= j < len(used) else -1 for j in res.segment],
                               dtype=np.int64)
        out = res.grasps[:top_k].copy()
        times["total"] = time.perf_counter() - t0
        stats = {
            "search": search, "n_segments": len(used), "n_candidates": n_candidates, "n_small": int(n_small),
            "n_large": int(n_large), "n_evaluations": int(n_small + n_large), "seconds": times,
        }
        return Explanation(out, res, stats)

    # --- checkpoints -----------------------------------------------------------

    def state(self) -> dict:
        """The detector as plain values and tensors (``torch.load(weights_only=True)``-safe)."""
        return {
            "format": _FORMAT, "version": _VERSION, "kind": self.kind, "size": self.size,
            "mask_scaling": self.mask_scaling, "whitening": self.whitening.to_state(),
            "small": scorer_state(self.small), "large": scorer_state(self.large),
            "search": dict(self.search), "info": dict(self.info),
        }

    @classmethod
    def from_state(cls, state: dict, where: str = "state") -> "LenzDetector":
        """Rebuild from :meth:`state`'s dict; ValueError naming ``where`` for a wrong one."""
        if not isinstance(state, dict) or state.get("format") != _FORMAT:
            raise ValueError(f"{where}: not a LenzDetector checkpoint (format {_FORMAT!r} expected)")
        if state.get("version") != _VERSION:
            raise ValueError(f"{where}: checkpoint version {state.get('version')!r}, this code reads {_VERSION}")
        try:
            return cls(WhiteningStats.from_state(state["whitening"]), scorer_from_state(state["small"]),
                       scorer_from_state(state["large"]), mask_scaling=bool(state["mask_scaling"]),
                       search=state.get("search"), info=state.get("info"))
        except KeyError as err:
            raise ValueError(f"{where}: missing key {err}") from None

    def save(self, path, overwrite: bool = False) -> Path:
        """Write the checkpoint to ``path`` (FileExistsError if it exists and not ``overwrite``)."""
        from course_lib.train import write_state

        return write_state(path, self.state(), overwrite=overwrite)

    @classmethod
    def from_checkpoint(cls, path) -> "LenzDetector":
        """Load a checkpoint written by :meth:`save` (with ``torch.load(weights_only=True)``)."""
        from course_lib.train import read_state

        state = read_state(path, " (train one with `python -m course_lib train lenz`)")
        return cls.from_state(state, where=str(path))


def _check_search(search: dict | None) -> dict:
    out = {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in DEFAULT_SEARCH.items()}
    for k, v in dict(search or {}).items():
        if k not in DEFAULT_SEARCH:
            raise ValueError(f"search: unknown setting {k!r}; known: {sorted(DEFAULT_SEARCH)}")
        out[k] = [float(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else v
    if out["closed_loop_net"] not in ("small", "large"):
        raise ValueError(f"search['closed_loop_net']: expected 'small' or 'large', got {out['closed_loop_net']!r}")
    if out["segments"] not in ("graspable", "all", "fallback"):
        raise ValueError(f"search['segments']: expected 'graspable', 'all' or 'fallback', got {out['segments']!r}")
    return out


# --------------------------------------------------------------------------
# training rectangles
# --------------------------------------------------------------------------


def _object_masks(sample: dict, name: str = "sample") -> list[np.ndarray]:
    if "objects" not in sample:
        raise ValueError(f"{name}: has no 'objects' (training needs object masks)")
    return [np.asarray(o["mask"], bool) for o in sample["objects"] if np.asarray(o["mask"]).any()]


def _random_rectangles(masks, shape, n: int, rng: np.random.Generator, widths, heights,
                       min_mask_fraction: float, pad_px: float) -> np.ndarray:
    """Up to n random rectangles: centres uniform in a random object's box padded by ``pad_px``,
    any angle, w and h log-uniform over the grids' ranges with w >= h, all corners in the image
    and at least ``min_mask_fraction`` on the objects (their union)."""
    if n <= 0 or not masks:
        return np.zeros((0, 5))
    H, W = shape
    boxes = []
    for m in masks:
        ys, xs = np.nonzero(m)
        boxes.append((max(xs.min() - pad_px, 0), max(ys.min() - pad_px, 0),
                      min(xs.max() + pad_px, W - 1), min(ys.max() + pad_px, H - 1)))
    boxes = np.array(boxes, dtype=np.float64)
    union = np.logical_or.reduce(masks)
    lw, lh = (math.log(min(widths)), math.log(max(widths))), (math.log(min(heights)), math.log(max(heights)))
    out, got = [], 0
    for _ in range(8):  # draw 4n at a time until n are valid
        k = 4 * n
        b = boxes[rng.integers(0, len(boxes), k)]
        g = np.column_stack([rng.uniform(b[:, 0], b[:, 2]), rng.uniform(b[:, 1], b[:, 3]),
                             np.exp(rng.uniform(*lw, k)), np.exp(rng.uniform(*lh, k)),
                             rng.uniform(-math.pi / 2, math.pi / 2, k)])
        g = g[g[:, 2] >= g[:, 3]]
        g = g[_search.valid_candidates(g, union, shape, min_mask_fraction)]
        out.append(g)
        got += len(g)
        if got >= n:
            break
    return np.concatenate(out)[:n]


def _near_misses(pos: np.ndarray, shape, rng: np.random.Generator) -> np.ndarray:
    """One perturbed copy of each positive, moved too far to pass the rectangle metric
    (one change each: slid along the jaw by 0.8-1.5 h, along the opening by 0.5-1 w, turned by
    35-90 degrees, or opened to 0.35-0.55 or 1.8-2.5 times w)."""
    n = len(pos)
    g = pos.copy()
    kind = rng.integers(0, 4, n)
    sign = rng.choice([-1.0, 1.0], n)
    c, s = np.cos(g[:, 4]), np.sin(g[:, 4])
    jaw = np.where(kind == 0, sign * rng.uniform(0.8, 1.5, n) * g[:, 3], 0.0)  # along n = (sin t, cos t)
    opening = np.where(kind == 1, sign * rng.uniform(0.5, 1.0, n) * g[:, 2], 0.0)  # along d = (cos t, -sin t)
    g[:, 0] += jaw * s + opening * c
    g[:, 1] += jaw * c - opening * s
    g[:, 4] = np.where(kind == 2, normalize_angle(g[:, 4] + sign * np.radians(rng.uniform(35, 90, n))), g[:, 4])
    factor = np.where(sign > 0, rng.uniform(1.8, 2.5, n), rng.uniform(0.35, 0.55, n))
    g[:, 2] = np.where(kind == 3, np.maximum(g[:, 2] * factor, 2.0), g[:, 2])
    return g[_search._corners_inside(g, shape)] if n else g


def training_rectangles(sample: dict, n_random: int = 48, rng=None, *, n_jitter: int = 2, near_misses: bool = True,
                        widths_px: Sequence[float] = _search.DEFAULT_WIDTHS_PX,
                        heights_px: Sequence[float] = _search.DEFAULT_HEIGHTS_PX,
                        min_mask_fraction: float = 0.5, pad_px: float = 20.0):
    """Labelled rectangles of one training sample, for fine-tuning.

    * positives: the ground-truth ``grasps``, and ``n_jitter`` jittered
      copies of each (centre +- 1 px, angle +- 4 degrees, size +- 5 %, one
      standard deviation: well within the rectangle metric);
    * negatives: the sample's ``neg_grasps``; with ``near_misses``, one
      copy of each positive moved just too far (slid along the jaw by
      0.8-1.5 h or along the opening by 0.5-1 w, turned by 35-90 degrees,
      or opened to 0.35-0.55 or 1.8-2.5 w) that then matches no positive;
    * ``n_random`` random rectangles on the objects (centre in an object's
      box padded by ``pad_px``, any angle, w and h log-uniform over the
      grids' ranges with w >= h, at least ``min_mask_fraction`` on the
      objects: what the sliding window proposes), labelled by the
      rectangle metric against the positives: negative when no positive
      matches (``grasp_correct``: IoU > 0.25 and angle within 30 degrees),
      positive when one matches closely (IoU > 0.5 and angle within 15
      degrees), dropped in between (neither).

    rng: a ``numpy.random.Generator`` or seed.  Returns ``(grasps, labels,
    source)``: (N, 5) float64, (N,) int64 (1 good, 0 bad), (N,) str
    ('positive', 'jitter', 'negative', 'near_miss', 'random').

    >>> from course_lib.datasets import load
    >>> g, y, src = training_rectangles(load('tiny')[0], n_random=20, rng=0)
    >>> g.shape[1], sorted(set(src.tolist()))[:3], bool(y[src == 'positive'].all())
    (5, ['jitter', 'near_miss', 'negative'], True)
    """
    from course_lib.metrics import grasp_correct

    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    pos = as_grasps(sample.get("grasps", np.zeros((0, 5))), "sample['grasps']")[:, :5]
    neg = as_grasps(sample.get("neg_grasps", np.zeros((0, 5))), "sample['neg_grasps']")[:, :5]
    shape = np.asarray(sample["depth"]).shape
    parts, labels, source = [], [], []

    def add(g, label, name):
        parts.append(g)
        labels.append(np.full(len(g), label, np.int64))
        source.append(np.full(len(g), name))

    add(pos, 1, "positive")
    for _ in range(int(n_jitter)):
        j = pos.copy()
        j[:, :2] += rng.normal(0, 1.0, (len(j), 2))
        j[:, 2:4] *= np.exp(rng.normal(0, 0.05, (len(j), 2)))
        j[:, 4] = normalize_angle(j[:, 4] + rng.normal(0, math.radians(4.0), len(j)))
        add(j, 1, "jitter")
    add(neg, 0, "negative")
    if near_misses and len(pos):
        nm = _near_misses(pos, shape, rng)
        add(nm[~grasp_correct(nm, pos)] if len(nm) else nm, 0, "near_miss")
    rnd = _random_rectangles(_object_masks(sample), shape, int(n_random), rng, widths_px, heights_px,
                             min_mask_fraction, pad_px)
    if len(rnd) and len(pos):
        loose = grasp_correct(rnd, pos)
        strict = grasp_correct(rnd, pos, iou_thr=0.5, angle_thr_deg=15.0)
        y = np.where(strict, 1, np.where(loose, -1, 0))
    else:
        y = np.zeros(len(rnd), np.int64)
    parts.append(rnd[y >= 0])
    labels.append(y[y >= 0].astype(np.int64))
    source.append(np.full(int((y >= 0).sum()), "random"))
    return np.concatenate(parts), np.concatenate(labels), np.concatenate(source)


def unlabelled_rectangles(sample: dict, n: int = 16, rng=None, *,
                          widths_px: Sequence[float] = _search.DEFAULT_WIDTHS_PX,
                          heights_px: Sequence[float] = _search.DEFAULT_HEIGHTS_PX,
                          pad_px: float = 20.0) -> np.ndarray:
    """n random rectangles around the objects (centre in an object's padded box, any angle and size,
    at least 10 % on an object), for pre-training; no label is looked at.  (n, 5) float64."""
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    shape = np.asarray(sample["depth"]).shape
    return _random_rectangles(_object_masks(sample), shape, int(n), rng, widths_px, heights_px, 0.1, pad_px)


# --------------------------------------------------------------------------
# training
# --------------------------------------------------------------------------


def _random_stack(n_in: int, sizes, groups, structured: bool, patch_size: int, names, seed: int):
    """Layers built as ``pretrain_stack`` builds them, left at their random initial weights."""
    layers, d = [], n_in
    for i, h in enumerate(sizes):
        first = i == 0
        layers.append(SparseAutoencoder(d, int(h), decoder="linear" if first else "sigmoid",
                                        groups=groups if first else None, modality_names=names if first else None,
                                        structured=structured and first, patch_size=patch_size if first else None,
                                        seed=int(np.random.SeedSequence([seed, i]).generate_state(1)[0])))
        d = int(h)
    return layers


def _sub_seed(seed: int, *key: int) -> int:
    return int(np.random.SeedSequence([int(seed), *key]).generate_state(1)[0])


def _progress(iterable, progress: bool, desc: str, total=None):
    from tqdm.auto import tqdm

    return tqdm(iterable, desc=desc, total=total, disable=not progress, unit="scene")


def _patch_sets(samples, kind, size, widths, heights, n_random, n_jitter, near_misses, n_unlabelled, seed, progress,
                desc):
    """Per sample: patches of its labelled and unlabelled rectangles.  Returns (P, M, y, is_labelled, n_scenes)
    with y = -1 for the unlabelled ones."""
    P, M, Y, n = [], [], [], 0
    for i, s in enumerate(_progress(samples, progress, desc, total=len(samples) if hasattr(samples, "__len__") else None)):
        rng = np.random.default_rng([int(seed), i])
        g, y, _ = training_rectangles(s, n_random, rng, n_jitter=n_jitter, near_misses=near_misses,
                                      widths_px=widths, heights_px=heights)
        u = unlabelled_rectangles(s, n_unlabelled, rng, widths_px=widths, heights_px=heights)
        ch, ok = _channels_of(kind, s)
        p, m = extract_patches(ch, np.concatenate([g, u]), size, valid=ok, kind=kind)
        P.append(p)
        M.append(m)
        Y.append(np.concatenate([y, np.full(len(u), -1, np.int64)]))
        n += 1
    if n == 0:
        raise ValueError(f"{desc}: no samples")
    return np.concatenate(P), np.concatenate(M), np.concatenate(Y), n


def _mine_hard_negatives(detector: LenzDetector, samples, n_top: int, progress: bool):
    """Rectangles the current detector ranks high that match no ground truth, as (P, M) patches.

    Per sample: the cascade's first ``n_top`` re-ranked rows and the small network's first ``2 n_top``
    first-stage rows that ``grasp_correct`` calls wrong."""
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


def train_lenz(
    train_samples,
    *,
    val_samples=None,
    kind: str = "lenz",
    size: int = 24,
    small_sizes: Sequence[int] = SIZES["small"],
    large_sizes: Sequence[int] = SIZES["large"],
    pretrain: bool = True,
    structured: bool = True,
    mask_scaling: bool = True,
    n_random: int = 48,
    n_jitter: int = 2,
    near_misses: bool = True,
    n_unlabelled: int = 16,
    max_pretrain_patches: int = 20_000,
    pretrain_epochs: int = 6,
    finetune_epochs: int = 8,
    hard_negative_rounds: int = 0,
    hard_negative_scenes: int = 100,
    hard_negative_epochs: int = 6,
    batch_size: int = 256,
    label_smoothing: float = 0.0,
    search: dict | None = None,
    seed: int = 0,
    progress: bool = True,
    log=None,
) -> LenzDetector:
    """Train a :class:`LenzDetector` on RGB-D samples with grasp labels.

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
    Lenz's multimodal group penalty on the first layer (pre-training and
    fine-tuning).  mask_scaling: the whitening's visible-fraction scaling.

    Data, per training scene (seeded by ``(seed, scene position)``):
    labelled rectangles from :func:`training_rectangles` (the positives, one
    jittered copy each for ``n_jitter=1``, the ``neg_grasps`` and
    ``n_random`` random rectangles on the objects that match no positive)
    and ``n_unlabelled`` rectangles around the objects
    (:func:`unlabelled_rectangles`).  The whitening is fitted on, and both
    stacks are pre-trained (``pretrain_epochs`` per layer, Adam) on, up to
    ``max_pretrain_patches`` of all these patches with the labels ignored.
    Then each network is fine-tuned (``ssae.fine_tune``: logistic output,
    the weight penalties kept, ``finetune_epochs`` of Adam in minibatches of
    ``batch_size``, through ``course_lib.train.fit``).  label_smoothing:
    passed to ``ssae.fine_tune`` (0: the labels as given; on the small
    set's validation scenes 0.1-0.3 gave the cascade 86-88 % against 85 %,
    1-2 scenes of 80, and left the closed loop's gap to the exhaustive
    window to chance: it ranged from -5 to +5 points between trainings).
    hard_negative_rounds: rounds of hard-negative mining (default none): the
    detector is run on ``hard_negative_scenes`` training scenes, the
    rectangles it ranks high that match no ground truth are added as
    negatives, and both networks are fine-tuned ``hard_negative_epochs``
    more.  On the small synthetic set's validation scenes (719 training
    scenes, seed 0) the cascade's top-1 accuracy was 85.0 % with 8
    fine-tuning epochs and no mining, 80.0 % with 15 epochs and 80.0 % with
    15 epochs and two rounds of mining: longer fine-tuning overfits.

    The sliding-window size grid is fitted to the training positives
    (``grasp_size_grid``) unless ``search`` sets ``widths_px``/``heights_px``.
    log: a callable taking a str (e.g. ``print``) for progress notes.
    Returns the detector; ``detector.info`` records the settings, the patch
    counts, the seconds each stage took and the validation figures.
    """
    from course_lib.lenz.search import grasp_size_grid

    say = log or (lambda msg: None)
    t_start = time.perf_counter()
    train_samples = list(train_samples) if not hasattr(train_samples, "__getitem__") else train_samples
    if len(train_samples) == 0:
        raise ValueError("train_samples: no samples to train on")
    if kind not in ("lenz", "wang"):
        raise ValueError(f"kind: expected 'lenz' or 'wang', got {kind!r}")
    search = dict(search or {})
    positives = np.concatenate([as_grasps(s["grasps"], "train_samples[...]['grasps']")[:, :5] for s in train_samples])
    if len(positives) == 0:
        raise ValueError("train_samples: no positive grasps")
    if "widths_px" not in search or "heights_px" not in search:
        widths, heights = grasp_size_grid(positives, n_widths=len(_search.DEFAULT_WIDTHS_PX),
                                          n_heights=len(_search.DEFAULT_HEIGHTS_PX))
        search.setdefault("widths_px", list(widths))
        search.setdefault("heights_px", list(heights))
    widths, heights = search["widths_px"], search["heights_px"]
    seconds = {}

    # 1. patches
    t = time.perf_counter()
    P, M, Y, n_scenes = _patch_sets(train_samples, kind, size, widths, heights, n_random, n_jitter, near_misses,
                                    n_unlabelled, seed, progress, "training patches")
    seconds["patches"] = time.perf_counter() - t
    say(f"training patches: {int((Y == 1).sum())} positive, {int((Y == 0).sum())} negative, "
        f"{int((Y < 0).sum())} unlabelled, from {n_scenes} scenes ({seconds['patches']:.0f} s)")

    # 2. whitening, fitted on the pre-training pool (labels ignored)
    rng = np.random.default_rng(_sub_seed(seed, 1))
    pool = rng.permutation(len(Y))[:max_pretrain_patches]
    stats = fit_whitening(P[pool], M[pool], kind)
    X, V = whiten(P, M, stats, mask_scaling=mask_scaling)
    del P, M
    groups = feature_groups(stats)
    names = list(modality_names(kind))

    # 3. pre-training (no labels), or random initial weights
    t = time.perf_counter()
    stacks = {}
    for j, (net, sizes) in enumerate((("small", small_sizes), ("large", large_sizes))):
        if pretrain:
            stacks[net] = pretrain_stack(X[pool], V[pool], groups, sizes=sizes, epochs=pretrain_epochs,
                                         seed=_sub_seed(seed, 2, j), structured=structured, patch_size=size,
                                         modality_names=names, batch_size=batch_size, progress=progress)
        else:
            stacks[net] = _random_stack(X.shape[1], sizes, groups, structured, size, names, _sub_seed(seed, 2, j))
    seconds["pretrain"] = time.perf_counter() - t
    if pretrain:
        say(f"pre-trained {small_sizes} and {large_sizes} on {len(pool)} patches ({seconds['pretrain']:.0f} s)")

    # 4. fine-tuning on the labelled patches
    lab = Y >= 0
    X_lab, V_lab, y_lab = X[lab], V[lab], Y[lab]
    del X, V
    val = None
    if val_samples is not None and len(val_samples):
        Pv, Mv, Yv, _ = _patch_sets(val_samples, kind, size, widths, heights, n_random, 0, near_misses, 0,
                                    _sub_seed(seed, 3), progress, "validation patches")
        Xv, _ = whiten(Pv, Mv, stats, mask_scaling=mask_scaling)
        val = (Xv, Yv.astype(np.float32))
        del Pv, Mv
    t = time.perf_counter()
    nets, histories = {}, {}
    for j, net in enumerate(("small", "large")):
        scorer = GraspScorer(stacks[net])
        histories[net] = fine_tune(scorer, X_lab, y_lab, V_lab, epochs=finetune_epochs, seed=_sub_seed(seed, 4, j),
                                   batch_size=batch_size, label_smoothing=label_smoothing, val=val,
                                   progress=progress)
        nets[net] = scorer
    seconds["finetune"] = time.perf_counter() - t
    detector = LenzDetector(stats, nets["small"], nets["large"], mask_scaling=mask_scaling, search=search)

    # 5. hard negatives: what the detector ranks high and is wrong about
    n_hard = 0
    t = time.perf_counter()
    for r in range(int(hard_negative_rounds)):
        pick = np.random.default_rng(_sub_seed(seed, 5, r)).permutation(len(train_samples))[:hard_negative_scenes]
        mined = _mine_hard_negatives(detector, [train_samples[int(i)] for i in np.sort(pick)], 10, progress)
        if mined is None:
            break
        Xh, Vh = whiten(*mined, stats, mask_scaling=mask_scaling)
        n_hard += len(Xh)
        X_lab = np.concatenate([X_lab, Xh])
        V_lab = np.concatenate([V_lab, Vh])
        y_lab = np.concatenate([y_lab, np.zeros(len(Xh), np.int64)])
        for j, net in enumerate(("small", "large")):
            histories[net] = fine_tune(nets[net], X_lab, y_lab, V_lab, epochs=hard_negative_epochs,
                                       seed=_sub_seed(seed, 6, r, j), batch_size=batch_size,
                                       label_smoothing=label_smoothing, val=val, progress=progress)
        say(f"hard negatives, round {r + 1}: {len(Xh)} mined")
    seconds["hard_negatives"] = time.perf_counter() - t

    info = {
        "kind": kind, "size": int(size), "small_sizes": [int(v) for v in small_sizes],
        "large_sizes": [int(v) for v in large_sizes], "pretrain": bool(pretrain), "structured": bool(structured),
        "mask_scaling": bool(mask_scaling), "seed": int(seed), "n_train_scenes": int(n_scenes),
        "n_positive": int((y_lab == 1).sum()), "n_negative": int((y_lab == 0).sum()), "n_hard_negative": int(n_hard),
        "n_pretrain_patches": int(len(pool)), "pretrain_epochs": int(pretrain_epochs),
        "finetune_epochs": int(finetune_epochs), "hard_negative_rounds": int(hard_negative_rounds),
        "label_smoothing": float(label_smoothing),
        "n_random": int(n_random), "n_jitter": int(n_jitter), "near_misses": bool(near_misses),
        "n_unlabelled": int(n_unlabelled),
        "final_loss": {k: float(h.loss[-1]) for k, h in histories.items() if h.loss},
    }
    if val is not None:
        info["val_patch_accuracy"] = {k: float(h.val["accuracy"][-1]) for k, h in histories.items()
                                      if h.val.get("accuracy")}
        t = time.perf_counter()
        scored = [s for s in val_samples if len(s["grasps"])]  # no detector is right where there is no positive
        if scored:
            info["val_accuracy"] = float(evaluate_detector(detector, scored)["accuracy"])
            say(f"validation top-1 accuracy (cascade): {info['val_accuracy']:.3f} on {len(scored)} scenes "
                "with a positive grasp")
        seconds["validate"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t_start
    info["seconds"] = {k: float(v) for k, v in seconds.items()}
    detector.info = info
    return detector


def evaluate_detector(detector: LenzDetector, samples, search: str = "cascade", top_k: int = 1,
                      progress: bool = False, seed: int = 0, **metric_kwargs) -> dict:
    """Top-k accuracy of a detector on samples, with what the searches cost.

    seed: the closed loop's sampling seed, the same for every image (the
    cascade and the exhaustive search draw nothing).
    Returns ``course_lib.metrics.evaluate``'s dict plus ``'seconds'`` (per
    image, a list), ``'seconds_per_image'`` (the mean), ``'evaluations'``
    (per image: n_evaluations), ``'evaluations_per_image'``,
    ``'n_small_per_image'``, ``'n_large_per_image'`` and ``'search'``.
    """
    from course_lib.metrics import evaluate

    preds, secs, evals, small, large = [], [], [], [], []
    for s in _progress(samples, progress, f"evaluate ({search})", total=len(samples)):
        t = time.perf_counter()
        ex = detector.explain(s, search, seed=seed)
        preds.append(ex.predictions)
        secs.append(time.perf_counter() - t)
        st = ex.stats
        evals.append(st["n_evaluations"])
        small.append(st["n_small"])
        large.append(st["n_large"])
    out = evaluate(preds, list(samples), top_k=top_k, **metric_kwargs)
    out.update(search=search, seconds=secs, seconds_per_image=float(np.mean(secs)), evaluations=evals,
               evaluations_per_image=float(np.mean(evals)), n_small_per_image=float(np.mean(small)),
               n_large_per_image=float(np.mean(large)))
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
                                              seed=_sub_seed(seed, 7))
        return {"train": train[fit_pos], "val": train[val_pos], "test": test}
    return {"train": train, "val": np.zeros(0, np.int64), "test": test}
