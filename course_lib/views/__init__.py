"""What the notebooks show, one pure module per notebook: numpy in, images, HTML or numbers out.

* :mod:`~course_lib.views.metric`: notebook 01, the rectangle metric;
* :mod:`~course_lib.views.dvs`: notebook 02, the DVS emulator;
* :mod:`~course_lib.views.events`: notebook 03, event windows and encodings;
* :mod:`~course_lib.views.ransac`: notebook 04, RANSAC and table segmentation;
* :mod:`~course_lib.views.lenz`: notebook 05, the Lenz detector (imports torch).

The widgets of :mod:`course_lib.widgets` are shells over these: each
callback is one call into a view, and each explorer's arguments are checked
by its view.  Drawing that several notebooks share is in :mod:`course_lib.viz`;
algorithms live in their capability's module (``segmentation``, ``events``,
``dvs.timing``, ``lenz``).  Import the submodules themselves
(``from course_lib.views import ransac``); this package imports none of them.
"""
