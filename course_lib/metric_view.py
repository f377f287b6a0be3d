"""Moved to :mod:`course_lib.views.metric`; this alias keeps ``from course_lib import metric_view`` working."""
from course_lib.views.metric import *  # noqa: F401,F403
