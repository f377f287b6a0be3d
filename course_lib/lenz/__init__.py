"""Lenz, Lee & Saxena (IJRR 2015)'s grasp detector, with Wang et al. (2016)'s changes as options.

One idea per module, in the order a detection runs:

* ``patches``: the input channels (``lenz_channels``: depth, YUV, normals;
  ``wang_channels``: RGB, XYZ, normals; ``sample_channels``) and
  ``extract_patches``, which cuts a grasp rectangle out as an upright
  24 x 24 patch with its validity mask;
* ``whitening``: ``fit_whitening`` and ``whiten`` (Lenz's case-wise scheme
  with the visible-fraction scaling, or Wang's per-modality one);
* ``ssae``: ``SparseAutoencoder``, its penalties and ``pretrain_stack``
  (greedy, unlabelled, with the multimodal structured penalty);
* ``scorer``: ``GraspScorer`` (the pre-trained encoders plus a logistic
  unit) and ``fine_tune``; ``filters``: what the first layer learned;
* ``search``: ``sliding_window_candidates``, ``exhaustive_search`` and
  ``cascade_search`` (small net, then the large net on the best 100);
* ``vote``: ``neighbourhood_vote`` (GraspLab's addition: a rectangle's
  score averaged over its grid neighbourhood);
* ``closed_loop``: ``closed_loop_search`` (Wang's two-stage closed loop as
  a cross-entropy loop);
* ``detector``: ``LenzDetector`` (``predict``, ``explain``, ``save``,
  ``from_checkpoint``);
* ``rectangles``: the labelled and unlabelled rectangles training uses;
* ``training``: ``train_lenz``, its stages, ``pretraining_patches`` and
  ``split_scenes``; ``evaluation``: ``evaluate_detector``;
* ``course_lib.views.lenz``: the figures notebook 05 draws.

Names load on first use, so ``import course_lib.lenz`` costs nothing and
only the parts that need torch import it.

>>> from course_lib import lenz
>>> lenz.sliding_window_candidates.__module__
'course_lib.lenz.search'
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    # patches
    "lenz_channels": "patches",
    "wang_channels": "patches",
    "sample_channels": "patches",
    "channel_layout": "patches",
    "modality_names": "patches",
    "extract_patches": "patches",
    # whitening
    "WhiteningStats": "whitening",
    "fit_whitening": "whitening",
    "whiten": "whitening",
    "feature_groups": "whitening",
    # the networks
    "SIZES": "ssae",
    "SparseAutoencoder": "ssae",
    "pretrain_stack": "ssae",
    "GraspScorer": "scorer",
    "fine_tune": "scorer",
    "scorer_state": "scorer",
    "scorer_from_state": "scorer",
    "first_layer_filters": "filters",
    "filter_grid": "filters",
    "modality_usage": "filters",
    # the search
    "SearchResult": "search",
    "lenz_step_px": "search",
    "grasp_size_grid": "search",
    "mask_fraction": "search",
    "valid_candidates": "search",
    "sliding_window_candidates": "search",
    "exhaustive_search": "search",
    "rank": "search",
    "rerank": "search",
    "cascade_search": "search",
    "neighbourhood_vote": "vote",
    "angle_mean_std": "closed_loop",
    "geometry_seeds": "closed_loop",
    "closed_loop_search": "closed_loop",
    # the detector
    "DEFAULT_CHECKPOINT": "detector",
    "LenzDetector": "detector",
    "Explanation": "detector",
    # training and evaluation
    "training_rectangles": "rectangles",
    "unlabelled_rectangles": "rectangles",
    "pretraining_patches": "training",
    "train_lenz": "training",
    "split_scenes": "training",
    "synthetic_object_ids": "training",
    "evaluate_detector": "evaluation",
}
_SUBMODULES = ("patches", "whitening", "ssae", "scorer", "filters", "search", "vote", "closed_loop", "detector",
               "rectangles", "training", "evaluation", "views")

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        module = importlib.import_module(f"{__name__}.{_EXPORTS[name]}")
        return getattr(module, name)
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(__all__) | set(_SUBMODULES))
