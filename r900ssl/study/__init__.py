"""One command runs the whole R900 study: ``python -m r900ssl.study +study=<name>`` (see docs/study.md).

:mod:`r900ssl.study.graph` is the resumable step runner; :mod:`r900ssl.study.steps` holds the steps
(frames, shards, pre-training, demonstrations, policies, evaluation, saliency, report) and
:mod:`r900ssl.study.plan` turns a study config into the step graph; :mod:`r900ssl.study.run` runs it and
publishes the report (:mod:`r900ssl.study.report`).
"""
