"""Moved to ``course_lib.datasets.synthetic.render``; this alias keeps the old import path working."""
import sys; from course_lib.datasets.synthetic import render; sys.modules[__name__] = render  # noqa: E401,E702
