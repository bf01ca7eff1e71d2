"""Identification of recordings into reports: per run and run-averaged (``report``), in parallel
(``pipeline``), the paper's figures (``figures``) and the live analysis service (``service``).

The numerics are :mod:`hoexp.analysis`; this layer reads recordings and writes tables,
JSON and figures.
"""
