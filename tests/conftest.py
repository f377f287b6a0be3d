"""Fixtures shared by the test modules, the Hypothesis profiles, and the Open3D rule.

Hypothesis runs derandomized by default ('course' profile): every run, CI's
included, tries the same examples, so a result never depends on the draw.
``HYPOTHESIS_PROFILE=explore`` draws fresh examples each run, to hunt for
counterexamples locally.

Open3D is optional (README): a test that needs it is skipped, with the
one-line reason, on a machine where it cannot be imported.  Such a test says so
in one of three ways:

* ``@pytest.mark.requires_open3d`` on the test (or
  ``pytest.param("open3d", marks=pytest.mark.requires_open3d)`` on one case);
* a parameter ``backend`` whose value is ``'open3d'``: marked automatically;
* the ``open3d`` fixture, which returns the module.

In CI (the environment variable ``CI`` set, as ``.ci/run`` runs) a skip for
want of Open3D is a failure instead: CI installs it, so a skip there would
hide a broken install.  ``pytest.importorskip("open3d")`` counts too.
``GRASPLAB_NO_OPEN3D=1`` makes Open3D look missing (``course_lib.optional``), to
try the skip path on a machine that has it.
"""

import os

import pytest
from hypothesis import settings

from course_lib.optional import open3d_problem

settings.register_profile("course", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "course"))

OPEN3D_SKIP_PREFIX = "needs Open3D: "


def in_ci() -> bool:
    """True where the environment variable CI is set to something other than '', '0' or 'false'."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def pytest_configure(config):
    config.addinivalue_line("markers", "requires_open3d: the test needs Open3D (skipped without it, "
                                       "a failure in CI)")


def pytest_collection_modifyitems(config, items):
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        if params.get("backend") == "open3d":
            item.add_marker(pytest.mark.requires_open3d)


def pytest_runtest_setup(item):
    if item.get_closest_marker("requires_open3d") is not None:
        problem = open3d_problem()
        if problem:
            pytest.skip(OPEN3D_SKIP_PREFIX + problem)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.skipped and in_ci() and _is_open3d_skip(report):
        report.outcome = "failed"
        report.longrepr = (f"CI must run the Open3D tests, but this one was skipped: {_skip_reason(report)}. "
                           "Install open3d-cpu and the system library libusb-1.0-0 (.ci/run does both).")


def _skip_reason(report) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:  # (path, line, "Skipped: reason")
        return str(longrepr[2])
    return str(longrepr)


def _is_open3d_skip(report) -> bool:
    reason = _skip_reason(report)
    return OPEN3D_SKIP_PREFIX in reason or "open3d" in reason.lower()


@pytest.fixture(scope="session")
def open3d():
    """The ``open3d`` module; the test is skipped (failed in CI) where it cannot be imported."""
    problem = open3d_problem()
    if problem:
        pytest.skip(OPEN3D_SKIP_PREFIX + problem)
    from course_lib.optional import import_open3d

    return import_open3d()


@pytest.fixture(scope="module")
def one_torch_thread():
    """Run torch on one thread for a module: tiny matrices run far faster so when ``pytest -n 2`` shares
    the cores.  Use with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
