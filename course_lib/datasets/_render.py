"""Moved to :mod:`course_lib.datasets.synthetic.render` and :mod:`course_lib.datasets.synthetic.sensor`; this alias keeps ``datasets._render`` working."""
from course_lib.datasets.synthetic.render import *  # noqa: F401,F403
from course_lib.datasets.synthetic.sensor import *  # noqa: F401,F403
