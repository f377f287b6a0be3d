"""The Lenz-style grasp detector: segments, candidate rectangles, two scoring networks.

Lenz, Lee & Saxena (IJRR 2015) detect a grasp in an RGB-D image by scoring
many candidate rectangles with a network that was pre-trained as a stacked
sparse autoencoder and fine-tuned on labelled grasps, and by taking the best.
:class:`LenzDetector` is that pipeline, stage by stage:

1. **Objects**: ``course_lib.segmentation.segment_objects`` (RANSAC table
   plane, Wang et al. 2016); the search covers the segments it calls
   graspable (Wang's rule, ``search['segments'] = 'graspable'``).  The
   default, ``'fallback'``, is GraspLab's: segments that cover more than
   ``search['max_segment_fraction']`` (45 %) of the image are taken
   for the table or the background and never searched (on oblique, far
   views segmentation can return table-sized segments, and a grasp found
   there lies off every object); of the rest, the graspable ones are
   searched, or, when none is graspable, all of them, and the network
   decides.  When nothing is left (segmentation found no object), there
   is nothing to search and ``predict`` returns no grasp, a (0, 6) array:
   the detector never guesses a grasp off the objects.  ``'all'``
   searches every segment.
2. **Channels**: ``course_lib.lenz.patches.lenz_channels`` (depth, YUV,
   surface normals; ``kind='wang'``: Wang's RGB, XYZ, normals).
3. **Candidates** (``course_lib.lenz.search``): Lenz's sliding window (12
   angles, centres every ``10 * H / 480`` px, a grid of w x h fitted to the
   training grasps) over each searched segment.
4. **Scores**: each rectangle is cut out as a 24 x 24 patch
   (``extract_patches``), whitened with statistics fitted on training
   patches (``whiten``), and scored by a :class:`~course_lib.lenz.scorer.GraspScorer`:
   the small network (50 + 50 hidden units) or the large one (200 + 200).
5. **Search**:

   * ``'cascade'`` (default, Lenz): the small net scores every candidate,
     the large net re-scores the best 100;
   * ``'exhaustive'``: the large net scores every candidate;
   * ``'closed_loop'`` (Wang's two-stage closed-loop estimator;
     ``course_lib.lenz.closed_loop``): the small net drives a loop that
     starts from seeds suggested by the object's shape (Wang's first
     stage) and proposes the next rectangles where the scores are high
     (Wang's second stage; written here as a cross-entropy method, five
     rounds of sampling from Gaussians fitted to the best: GraspLab's
     reading), snapped to the same grid, and then one round that scores
     the missing grid neighbours of the 40 best cells (grid snapping and
     that completion round are GraspLab's additions), about a tenth of the
     exhaustive window's rectangles; the large net re-scores its best 100.
     Every search scores through the same :meth:`LenzDetector.score`, so
     the counts and the seconds compare like with like.

6. **Vote** (``search['vote']``, default on; GraspLab's addition, in
   neither paper): the re-scored finalists are
   ranked by :func:`~course_lib.lenz.vote.neighbourhood_vote`, the mean
   of the large net's probabilities over the 27 grid cells around each
   (one step in x, y and angle; cells outside the finalists count 0),
   instead of by their own probability; with ``search['vote_small']``
   (default on) that vote is averaged with the small net's vote over
   every rectangle it scored, so the two networks must agree.  The
   fine-tuned networks are confident (many finalists score 0.99+), and
   their arg-max lands on an isolated peak as often as on a good grasp; a
   rectangle whose neighbours score high as well is robust to a one-step
   error (``python -m benchmarks lenz`` measures what the vote is worth).
   ``vote=False`` is Lenz's plain arg-max.

``predict(sample)`` returns (N, 6) ``[x, y, w, h, theta, score]`` best first
(score: the vote, or the large net's probability without it, in (0, 1))
and keeps no state; ``explain(sample)`` returns the same rows with the
search itself (rounds, first-stage scores, the probabilities) and what the
call cost.

Training is ``course_lib.lenz.training.train_lenz`` (its rectangles:
``course_lib.lenz.rectangles``), evaluation
``course_lib.lenz.evaluation.evaluate_detector``; both, and the other
names that lived here, stay importable from this module.  A checkpoint
(:meth:`LenzDetector.save`, :meth:`LenzDetector.from_checkpoint`) is read
with ``course_lib.train.read_state``: integrity, finiteness and every
tensor's shape are checked, and a bad file is a ValueError naming it.
The module stays one file (about 500 lines, a fifth of them this
docstring): the detector class, its search settings and its checkpoint
state are one idea.

>>> from course_lib.datasets import load
>>> det = LenzDetector.from_checkpoint(DEFAULT_CHECKPOINT)
>>> ex = det.explain(load('tiny')[10])
>>> ex.predictions.shape[1], ex.stats['n_large']
(6, 100)
"""

from __future__ import annotations

import copy
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from dataclasses import dataclass

import numpy as np
import torch

from course_lib.checks import check_choice, check_float, check_int, check_sample
from course_lib.grasp import as_grasps
from course_lib.lenz import closed_loop as _closed_loop
from course_lib.lenz import search as _search
from course_lib.lenz.patches import extract_patches, sample_channels
from course_lib.lenz.scorer import GraspScorer, scorer_from_state, scorer_state
from course_lib.lenz.whitening import WhiteningStats, whiten

__all__ = ["DEFAULT_CHECKPOINT", "DEFAULT_SEARCH", "SEARCHES", "LenzDetector", "Explanation",
           "segment_image_fraction"]

# moved (issue 9): the training recipe to course_lib.lenz.training, its rectangles to
# course_lib.lenz.rectangles, evaluate_detector to course_lib.lenz.evaluation; still importable from here
_MOVED = {
    "training_rectangles": "rectangles", "unlabelled_rectangles": "rectangles", "train_lenz": "training",
    "split_scenes": "training", "synthetic_object_ids": "training", "evaluate_detector": "evaluation",
}


def __getattr__(name: str):
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(f"course_lib.lenz.{_MOVED[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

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
    "max_segment_fraction": 0.45,  # 'fallback': a segment covering more of the image is the table, not an object
    "reference_px_per_m": None,  # the training scale (lenz.scale; ours): predict resamples scenes far from it
    "rescale_band": 1.5,  # ... those outside a factor of 1.5 of it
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


# --------------------------------------------------------------------------
# the detector
# --------------------------------------------------------------------------


def segment_image_fraction(segment) -> float:
    """The share of the image a segment's mask covers, in [0, 1] (0.0 for a segment without a mask).

    segment: a ``course_lib.segmentation.Segment`` (or anything with an (H, W) bool ``mask``), or a mask.

    >>> m = np.zeros((10, 10), bool); m[:5, :4] = True
    >>> segment_image_fraction(m)
    0.2
    """
    mask = getattr(segment, "mask", segment)
    if mask is None or not hasattr(mask, "shape") or np.ndim(mask) != 2 or np.size(mask) == 0:
        return 0.0
    return float(np.count_nonzero(mask)) / float(np.size(mask))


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
        return sample_channels(sample, self.kind)

    def segments(self, sample: dict) -> list:
        """``segment_objects`` on the sample (RANSAC seed 0): every segment, graspable or not."""
        from course_lib.segmentation import segment_objects

        return segment_objects(sample["rgb"], sample["depth"], sample["K"], seed=0)

    def searched(self, segments: list) -> list:
        """The segments the search covers, by ``search['segments']`` (see the module docstring).

        'graspable' (Wang's rule): the graspable ones.  'all': every one.
        'fallback' (the default, GraspLab's): the graspable ones that look
        like objects, else every one that looks like an object, where a
        segment looks like an object when its mask covers at most
        ``search['max_segment_fraction']`` of the image (a larger one is
        taken for the table or the background, as segmentation returns on
        oblique, far views: it is never searched, so no grasp lands on it).
        An empty list means there is nothing to search: ``predict`` then
        returns no grasp, (0, 6).
        """
        rule = self.search["segments"]
        graspable = [s for s in segments if getattr(s, "graspable", True)]
        if rule == "graspable":
            return graspable
        if rule == "all":
            return list(segments)
        limit = self.search["max_segment_fraction"]
        objects = [s for s in segments if segment_image_fraction(s) <= limit]
        return [s for s in objects if getattr(s, "graspable", True)] or objects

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

        Metric scale (GraspLab's own, ``course_lib.lenz.scale``): when the
        detector records the scale it was trained at
        (``search['reference_px_per_m']``), a scene whose pixels per metre
        lie outside a factor ``search['rescale_band']`` of it is resampled to
        that scale first (segments given are then not used: segmentation
        runs on the resampled scene), and the rectangles are mapped back to
        the scene's own pixels.  :meth:`explain` always works in the pixels
        it is given.
        """
        from course_lib.lenz import scale as _scale

        if self.search["reference_px_per_m"] is None:
            return self.explain(sample, search, segments=segments, top_k=top_k, seed=seed).predictions
        check_sample(sample)
        f = _scale.rescale_factor(sample, self.search["reference_px_per_m"], self.search["rescale_band"])
        if f == 1.0:
            return self.explain(sample, search, segments=segments, top_k=top_k, seed=seed).predictions
        scaled = _scale.to_scale(sample, f)
        pred = self.explain(scaled, search, top_k=top_k, seed=seed).predictions
        return _scale.grasps_to_original(pred, np.asarray(sample["depth"]).shape, scaled["depth"].shape)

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
        check_sample(sample)
        top_k = self.search["top_k"] if top_k is None else check_int(top_k, "top_k", low=1)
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
            loop = _closed_loop.closed_loop_search(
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
        """The detector as plain values and tensors (``torch.load(weights_only=True)``-safe), a copy:
        changing it does not change the detector."""
        return {
            "format": _FORMAT, "version": _VERSION, "kind": self.kind, "size": self.size,
            "mask_scaling": self.mask_scaling, "whitening": self.whitening.to_state(),
            "small": scorer_state(self.small), "large": scorer_state(self.large),
            "search": copy.deepcopy(self.search), "info": copy.deepcopy(self.info),
        }

    @classmethod
    def from_state(cls, state: dict, where: str = "state") -> "LenzDetector":
        """Rebuild from :meth:`state`'s dict.

        ValueError naming ``where`` and the part for a wrong one: another
        format or version, a missing key, whitening statistics that are not
        finite or do not fit Lenz's or Wang's channels, a layer config or
        tensor shape that does not fit (``scorer_from_state``), networks that
        do not read the whitening's features, or a bad search setting.
        """
        if not isinstance(state, dict) or state.get("format") != _FORMAT:
            raise ValueError(f"{where}: not a LenzDetector checkpoint (format {_FORMAT!r} expected)")
        if state.get("version") != _VERSION:
            raise ValueError(f"{where}: checkpoint version {state.get('version')!r}, this code reads {_VERSION}")
        missing = [k for k in ("whitening", "small", "large", "mask_scaling") if k not in state]
        if missing:
            raise ValueError(f"{where}: missing key(s) {missing}")
        whitening = _whitening_from_state(state["whitening"], f"{where}: whitening")
        small = scorer_from_state(state["small"], f"{where}: small")
        large = scorer_from_state(state["large"], f"{where}: large")
        if not isinstance(state["mask_scaling"], bool):
            raise ValueError(f"{where}: mask_scaling: expected True or False, got {state['mask_scaling']!r}")
        info = state.get("info")
        if info is not None and not isinstance(info, dict):
            raise ValueError(f"{where}: info: expected a dict, got {type(info).__name__}")
        try:
            return cls(whitening, small, large, mask_scaling=state["mask_scaling"], search=state.get("search"),
                       info=info)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def save(self, path, overwrite: bool = False) -> Path:
        """Write the checkpoint to ``path`` (FileExistsError if it exists and not ``overwrite``)."""
        from course_lib.train import write_state

        return write_state(path, self.state(), overwrite=overwrite)

    @classmethod
    def from_checkpoint(cls, path) -> "LenzDetector":
        """Load a checkpoint written by :meth:`save` (with ``torch.load(weights_only=True)``)."""
        from course_lib.train import read_state

        state = read_state(path, " (train one with `python -m course_lib train lenz`)")
        try:
            return cls.from_state(state, where=str(path))
        except (TypeError, KeyError, AttributeError, IndexError, RuntimeError, OverflowError) as err:
            # a case from_state's checks did not foresee: still an error about the file, not a traceback
            raise ValueError(f"{path}: not a valid LenzDetector checkpoint ({type(err).__name__}: {err})") from None


def _whitening_from_state(state, where: str) -> WhiteningStats:
    """``WhiteningStats.from_state`` with errors that name ``where``, checked against the kind's channels."""
    from course_lib.lenz.patches import channel_layout

    try:
        stats = WhiteningStats.from_state(state)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as err:
        raise ValueError(f"{where}: {err}") from None
    names, groups = channel_layout(stats.kind)
    if stats.channel_names != names or not np.array_equal(stats.channel_groups, groups):
        raise ValueError(f"{where}: channels {stats.channel_names} do not match the {stats.kind!r} layout {names}")
    if stats.size < 4:
        raise ValueError(f"{where}: size: expected a patch side of at least 4 pixels, got {stats.size}")
    if not (np.isfinite(stats.min_patch_std) and np.isfinite(stats.min_visible)):
        raise ValueError(f"{where}: min_patch_std, min_visible: must be finite")
    return stats


#: How each search setting is checked (beyond its presence in DEFAULT_SEARCH).
_INT_SETTINGS = {"n_rerank": 1, "closed_loop_iter": 0, "closed_loop_samples": 1, "closed_loop_grid_seed": 0,
                 "closed_loop_complete": 0, "top_k": 1}
_BOOL_SETTINGS = ("vote", "vote_small")
_LIST_SETTINGS = {"angles_deg": None, "widths_px": 0.0, "heights_px": 0.0}  # lower bound (exclusive) or None
_CHOICES = {"segments": ("graspable", "all", "fallback"), "closed_loop_net": ("small", "large")}


def _check_search(search: dict | None) -> dict:
    """DEFAULT_SEARCH with ``search``'s settings, each checked; ValueError naming ``search['key']``."""
    if search is not None and not isinstance(search, dict):
        raise ValueError(f"search: expected a dict of settings, got {type(search).__name__}")
    out = {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in DEFAULT_SEARCH.items()}
    for k, v in dict(search or {}).items():
        if k not in DEFAULT_SEARCH:
            raise ValueError(f"search: unknown setting {k!r}; known: {sorted(DEFAULT_SEARCH)}")
        out[k] = [check_float(x, f"search[{k!r}]") for x in v] if isinstance(v, (list, tuple, np.ndarray)) else v
    for k, v in out.items():
        name = f"search[{k!r}]"
        if k in _INT_SETTINGS:
            check_int(v, name, low=_INT_SETTINGS[k])
        elif k in _BOOL_SETTINGS:
            if not isinstance(v, bool):
                raise ValueError(f"{name}: expected True or False, got {v!r}")
        elif k in _CHOICES:
            check_choice(v, name, _CHOICES[k])
        elif k in _LIST_SETTINGS:
            if not isinstance(v, list) or not v:
                raise ValueError(f"{name}: expected a non-empty list of numbers, got {v!r}")
            low = _LIST_SETTINGS[k]
            for x in v:
                if check_float(x, name) <= (low if low is not None else -np.inf):
                    raise ValueError(f"{name}: expected numbers > {low}, got {x!r}")
        elif k == "pad_px":
            check_float(v, name, low=0.0)
        elif k == "step_px":
            if v is not None and check_float(v, name) <= 0:
                raise ValueError(f"{name}: expected a positive number of pixels or None, got {v!r}")
        elif k == "reference_px_per_m":
            if v is not None and check_float(v, name) <= 0:
                raise ValueError(f"{name}: expected a positive scale (pixels per metre) or None, got {v!r}")
        elif k == "rescale_band":
            check_float(v, name, low=1.0)
        else:  # fractions
            check_float(v, name, low=0.0, high=1.0)
    if out["closed_loop_elite_frac"] == 0:
        raise ValueError("search['closed_loop_elite_frac']: must be > 0")
    return out
