"""Moved to :mod:`course_lib.dvs.timing`; this alias keeps ``course_lib.event_timing`` working."""
from course_lib.dvs.timing import *  # noqa: F401,F403
