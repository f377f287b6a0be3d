"""Moved to :mod:`course_lib.views.ransac` (figures) and :mod:`course_lib.segmentation.ransac` (the readable RANSAC); this alias keeps ``ransac_view`` working."""
from course_lib.segmentation.ransac import *  # noqa: F401,F403
from course_lib.views.ransac import *  # noqa: F401,F403
