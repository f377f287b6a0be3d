"""Open3D is optional: a failed import becomes one clear line, never a crash."""

import builtins

import pytest

from course_lib import optional


@pytest.fixture
def broken_open3d(monkeypatch):
    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "open3d" or name.startswith("open3d."):
            raise ImportError("libusb-1.0.so.0: cannot open shared object file: No such file or directory")
        return real_import(name, *args, **kwargs)

    optional.open3d_problem.cache_clear()
    monkeypatch.setattr(builtins, "__import__", fake_import)
    yield
    optional.open3d_problem.cache_clear()


def test_missing_libusb_gives_the_apt_line(broken_open3d):
    problem = optional.open3d_problem()
    assert "apt-get install libusb-1.0-0" in problem
    assert "\n" not in problem


def test_import_open3d_raises_import_error_with_the_reason(broken_open3d):
    with pytest.raises(ImportError, match="libusb-1.0-0"):
        optional.import_open3d()


def test_the_numpy_paths_work_without_open3d_and_the_open3d_backend_says_why(broken_open3d):
    """With Open3D unimportable, segmentation and the plane fit still run on numpy, and asking
    for backend='open3d' raises ImportError with the one-line reason."""
    import numpy as np

    from course_lib.datasets import synthetic
    from course_lib.segmentation import backproject, fit_plane_ransac, segment_objects

    s = synthetic.render_scene(1)
    pts = backproject(s["depth"], s["K"])
    plane, inliers = fit_plane_ransac(pts, seed=0)
    assert np.isfinite(plane).all() and inliers.any()
    assert len(segment_objects(s["rgb"], s["depth"], s["K"], plane=plane)) >= 1
    with pytest.raises(ImportError, match="libusb-1.0-0"):
        fit_plane_ransac(pts, seed=0, backend="open3d")


# ----------------------------------------------------------------------------- the tests' Open3D rule
OPEN3D_TESTS = '''
import pytest

@pytest.mark.requires_open3d
def test_marked():
    import open3d

@pytest.mark.parametrize("backend", ["numpy", "open3d"])
def test_backend(backend):
    if backend == "open3d":
        raise ImportError("a test that needs Open3D ran without it")

def test_fixture(open3d):
    pass

def test_importorskip():
    pytest.importorskip("open3d_no_such_module")
'''


def _run_open3d_tests(tmp_path, ci: str):
    """Run four Open3D tests, in a folder with a copy of tests/conftest.py, with Open3D switched off."""
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    shutil.copy(Path(__file__).with_name("conftest.py"), tmp_path / "conftest.py")
    (tmp_path / "test_o3d.py").write_text(OPEN3D_TESTS)
    env = {**os.environ, "GRASPLAB_NO_OPEN3D": "1", "CI": ci}
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "-p", "no:xdist",
                          "test_o3d.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    return res.returncode, res.stdout


def test_open3d_tests_skip_with_the_reason_locally(tmp_path):
    rc, out = _run_open3d_tests(tmp_path, ci="")
    assert rc == 0, out
    assert "1 passed, 4 skipped" in out  # the numpy case runs; marked, backend='open3d', fixture, importorskip skip
    assert "needs Open3D: Open3D is switched off here by GRASPLAB_NO_OPEN3D" in out


def test_open3d_skips_fail_in_ci(tmp_path):
    rc, out = _run_open3d_tests(tmp_path, ci="true")
    assert rc == 1, out
    summary = out.strip().splitlines()[-1]
    # a skip in set-up (marker, backend, fixture) becomes an error, the importorskip in the call a failure
    assert summary.startswith("1 failed, 1 passed, 3 errors"), summary
    assert "CI must run the Open3D tests" in out
