"""Pair selection: candidate generation and the criteria that admit a pair of views.

``criteria``: one small pure function per criterion on the shared geometry;
``presets``: the settings of the ``paper`` and ``released-code`` filters;
``engine``: runs them over one video, cheapest first, counting every rejection;
``testset``: the diverse test-set selection.
"""
