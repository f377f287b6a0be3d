"""Moved to :mod:`course_lib.views.lenz`; this alias keeps ``course_lib.lenz.views`` working."""
from course_lib.views.lenz import *  # noqa: F401,F403
