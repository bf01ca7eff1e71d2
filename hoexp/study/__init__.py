"""``hoexp study``: the paper's results section from a recordings folder in one command.

:mod:`hoexp.study.run` runs (or reuses) the stages analyze -> fit -> Monte Carlo,
:mod:`hoexp.study.stages` decides what is finished and valid, :mod:`hoexp.study.html` writes
the self-contained ``report.html`` from the template in ``templates/``. See docs/study.md.
"""
