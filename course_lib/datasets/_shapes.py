"""Moved to :mod:`course_lib.datasets.synthetic.shapes`; this alias keeps ``datasets._shapes`` working."""
from course_lib.datasets.synthetic.shapes import *  # noqa: F401,F403
