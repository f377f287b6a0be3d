"""Optional heavy dependencies, imported lazily with one clear line when they fail.

course_lib's own numpy paths never need Open3D; only ``backend='open3d'``
options and the benchmarks do.  Set ``GRASPLAB_NO_OPEN3D=1`` to make Open3D look
missing (to try the numpy-only path, or the tests' skip rule, on a machine that has it).
"""

from __future__ import annotations

import functools
import os

LIBUSB_HINT = (
    "Open3D needs the system library libusb-1.0-0: install it with "
    "`sudo apt-get install libusb-1.0-0` (course_lib's numpy paths work without it)"
)


@functools.lru_cache(maxsize=None)
def open3d_problem() -> str | None:
    """Why Open3D cannot be imported here, in one line, or None when it can.

    The answer is cached for the process (``open3d_problem.cache_clear()`` asks again).
    """
    if os.environ.get("GRASPLAB_NO_OPEN3D", "").strip() not in ("", "0"):
        return "Open3D is switched off here by GRASPLAB_NO_OPEN3D (unset it to use Open3D)"
    try:
        import open3d  # noqa: F401
    except ImportError as err:  # includes a missing shared library
        if "libusb" in str(err):
            return LIBUSB_HINT
        return f"Open3D is not available ({err}); install open3d-cpu (Linux) or open3d"
    except Exception as err:  # pragma: no cover - odd platform failures
        return f"Open3D failed to import ({type(err).__name__}: {err})"
    return None


def import_open3d():
    """Import and return the ``open3d`` module, or raise ImportError with one clear line."""
    problem = open3d_problem()
    if problem:
        raise ImportError(problem)
    import open3d

    return open3d
