"""Fixtures shared by the test modules, and the Hypothesis profiles.

Hypothesis runs derandomized by default ('course' profile): every run, CI's
included, tries the same examples, so a result never depends on the draw.
``HYPOTHESIS_PROFILE=explore`` draws fresh examples each run, to hunt for
counterexamples locally.
"""

import os

import pytest
from hypothesis import settings

settings.register_profile("course", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "course"))


@pytest.fixture(scope="module")
def one_torch_thread():
    """Run torch on one thread for a module: tiny matrices run far faster so when ``pytest -n 2`` shares
    the cores.  Use with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
