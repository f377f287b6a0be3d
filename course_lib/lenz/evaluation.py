"""How well a Lenz detector finds grasps, and what its searches cost: :func:`evaluate_detector`.

>>> from course_lib.datasets import load
>>> from course_lib.lenz.detector import DEFAULT_CHECKPOINT, LenzDetector
>>> r = evaluate_detector(LenzDetector.from_checkpoint(DEFAULT_CHECKPOINT), [load('tiny')[10]], "closed_loop")
>>> r["n_images"], r["search"], r["n_large_per_image"]
(1, 'closed_loop', 100.0)
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["evaluate_detector"]


def evaluate_detector(detector, samples, search: str = "cascade", top_k: int = 1, progress: bool = False,
                      seed: int = 0, **metric_kwargs) -> dict:
    """Top-k accuracy of a detector on samples, with what the searches cost.

    detector: a :class:`~course_lib.lenz.detector.LenzDetector` (anything
    with its ``explain``).  samples: sample dicts with ``grasps``.
    search: 'cascade', 'exhaustive' or 'closed_loop'.  seed: the closed
    loop's sampling seed, the same for every image (the cascade and the
    exhaustive search draw nothing).  metric_kwargs: passed to
    ``course_lib.metrics.evaluate``.
    Returns ``course_lib.metrics.evaluate``'s dict plus ``'seconds'`` (per
    image, a list), ``'seconds_per_image'`` (the mean), ``'evaluations'``
    (per image: n_evaluations), ``'evaluations_per_image'``,
    ``'n_small_per_image'``, ``'n_large_per_image'`` and ``'search'``.
    """
    from tqdm.auto import tqdm

    from course_lib.metrics import evaluate

    preds, secs, evals, small, large = [], [], [], [], []
    for s in tqdm(samples, desc=f"evaluate ({search})", total=len(samples), disable=not progress, unit="scene"):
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
