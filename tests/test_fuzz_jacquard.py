"""Fuzz: Jacquard scenes (``jacquard.load_sample``, both depth kinds, and ``load_grasps``).

Each example mutates one file of a small scene: its bytes
(tests/fuzz_mutations.py) or, for the depth TIFFs, its values (NaN, inf,
-1, 1e30, 5e29 ...).  The loader must give a sample meeting the
conventions or a ValueError / FileNotFoundError naming the mutated file.
"""

from pathlib import Path

import numpy as np
import pytest
from fuzz_mutations import (Restore, Tally, depth_value_mutation, fuzz_settings, mutated, run_loader, tally_report,
                            valid_grasps, valid_sample)
from hypothesis import given
from hypothesis import strategies as st

from course_lib.datasets import jacquard

TALLY = Tally("jacquard")


report = tally_report(TALLY)


@pytest.fixture(scope="module")
def prefix(tmp_path_factory):
    """A 24 x 24 Jacquard scene with both depth kinds (stereo has -1 holes) and a few grasps."""
    pre = tmp_path_factory.mktemp("jacquard") / "3_1a2b3c"
    rng = np.random.default_rng(0)
    shape = (24, 24)
    mask = np.zeros(shape, bool)
    mask[6:18, 8:16] = True
    perfect = rng.uniform(1.0, 1.4, shape).astype(np.float32)
    s = {"rgb": rng.integers(0, 256, shape + (3,), dtype=np.uint8), "depth": perfect,
         "grasps": [[12, 12, 8, 3, 0.3], [11, 13, 6, 2, -1.2], [12.5, 11, 9, 4, 1.5]],
         "objects": [{"id": 1, "class": "unknown", "mask": mask}]}
    jacquard.save_sample(pre, s)
    stereo = perfect.copy()
    stereo[0, :5] = 0.0  # written as -1
    jacquard.save_sample(pre, {**s, "depth": stereo}, depth="stereo", overwrite=True)
    for kind in ("perfect", "stereo"):
        valid_sample(jacquard.load_sample(pre, depth=kind))
    return pre


@fuzz_settings(120)
@given(data=st.data())
def test_fuzz_load_sample(prefix, data):
    files = sorted(prefix.parent.glob(prefix.name + "_*"))
    path = data.draw(st.sampled_from(files), label="file")
    kind = data.draw(st.sampled_from(["perfect", "stereo"]), label="depth kind")
    if path.suffix == ".tiff" and data.draw(st.booleans(), label="value mutation"):
        new = depth_value_mutation(data, path)
    else:
        new, _ = data.draw(mutated(path.read_bytes()), label="mutation")
    with Restore(path, new):
        # a mutated file the chosen depth kind does not read must leave the sample valid
        run_loader(TALLY, path, lambda: jacquard.load_sample(prefix, depth=kind), valid_sample)


@fuzz_settings(100)
@given(data=st.data())
def test_fuzz_load_grasps(prefix, data):
    path = Path(f"{prefix}_grasps.txt")
    new, _ = data.draw(mutated(path.read_bytes()), label="mutation")
    with Restore(path, new):
        run_loader(TALLY, path, lambda: jacquard.load_grasps(path), valid_grasps)
