"""Moved to :mod:`course_lib.views.dvs`, :mod:`course_lib.views.events` and :mod:`course_lib.event_timing`; this alias keeps ``event_view`` working."""
from course_lib.event_timing import *  # noqa: F401,F403
from course_lib.views.dvs import *  # noqa: F401,F403
from course_lib.views.events import *  # noqa: F401,F403
