"""The study report: the paper's tables as measured here beside the paper's numbers, compute costs, figures.

:mod:`r900ssl.study.report.paper_numbers` holds the paper's numbers, :mod:`r900ssl.study.report.tables` decides
which measured result fills which cell, :mod:`r900ssl.study.report.render` writes ``report.md`` and a
self-contained ``report.html``.
"""
