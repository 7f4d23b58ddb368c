"""Paradigm I of the R900 paper: unattended random-action collection and staged bootstrapping.

- :mod:`r900ssl.collect.balance`: Eq. 1 balancing (exact top-k), the {1,2}E variant, ``L1_avg``;
- :mod:`r900ssl.collect.cost`: Tab. I / Tab. VII cost formulas;
- :mod:`r900ssl.collect.services`: tracking, verification and episode-management services over an
  in-process or ZeroMQ transport, with a supervisor that restarts crashed or stalled services;
- :mod:`r900ssl.collect.robot`: the robot side: stream sources (simulator or a real cell) and the
  episode loop that runs in lock-step with the services;
- :mod:`r900ssl.collect.stages`: the resumable S1..S6 state machine (``python -m r900ssl.collect``);
- :mod:`r900ssl.collect.report`: Tab. I, II, VI and Fig. 5/6 (``python -m r900ssl.collect_report``).

See docs/collect.md.
"""
