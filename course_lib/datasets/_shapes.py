"""Moved to ``course_lib.datasets.synthetic.shapes``; this alias keeps the old import path working."""
import sys; from course_lib.datasets.synthetic import shapes; sys.modules[__name__] = shapes  # noqa: E401,E702
