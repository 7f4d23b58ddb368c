"""Shared helpers of the test suite, imported as ``tests._helpers.<module>``.

A module here is importable from spawned workers too (they inherit ``sys.path``, which holds the
repository root through pytest's ``pythonpath``), so it can hold DDP rank bodies, fake simulators and
detectors named by a ``module:attr`` string.
"""
