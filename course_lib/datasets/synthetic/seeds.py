"""Seeds of the synthetic data: one random stream per concern, and the seed of a build's scene i.

Everything the generator draws comes from ``numpy.random.SeedSequence(seed)``
spawned with a key naming the concern (``stream(seed, LAYOUT)``, ...), so
drawing more for one concern (say, texture) never shifts another (say, the
layout): the same seed gives byte-identical output, and the 'light' and
'dark' renders of one seed show the same scene.
"""

from __future__ import annotations

import numpy as np

__all__ = ["stream", "scene_seed", "SEED_STRIDE", "TEST_SEED", "LAYOUT", "TEXTURE", "GRASPS", "SENSOR", "CONDITIONS", "MOTION",
           "EVENTS"]

# the stream keys, one per concern (their values are part of every seed's output: never renumber them)
LAYOUT, TEXTURE, GRASPS, SENSOR, CONDITIONS, MOTION = range(6)
EVENTS = 6  # the event emulator's seed
SEED_STRIDE = 1_000_003  # build scene i of a set with seed s uses scene_seed(s, i) = s * SEED_STRIDE + i
# The reserved seed of the fresh-seed test set (``build(out, 'test')``, ``datasets.load('test')``): its scene i is
# scene_seed(TEST_SEED, i) = 7_919_023_757 + i.  ``build`` refuses it for every other size, and it refuses any other
# seed for 'test'; since a build's scenes and sequences all lie in [s * SEED_STRIDE, (s + 1) * SEED_STRIDE) (see
# builder.MAX_SCENES), no training or validation set built by GraspLab shares a scene seed with the test set.
TEST_SEED = 7_919


def stream(seed: int, *key: int) -> np.random.Generator:
    """The generator of stream ``key`` of ``seed`` (e.g. ``stream(seed, SENSOR, 0)``).

    >>> float(stream(0, LAYOUT).random()) == float(stream(0, LAYOUT).random())
    True
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def scene_seed(seed: int, index: int) -> int:
    """The seed of scene ``index`` in a build with ``seed``: ``seed * 1_000_003 + index``.

    >>> scene_seed(0, 5), scene_seed(1, 0)
    (5, 1000003)
    """
    return int(seed) * SEED_STRIDE + int(index)
