"""Monitoring services for unattended collection (paper Sec. IV-A, Fig. 3a): object tracking, task-state
verification and episode management, talking over a message transport (docs/collect.md)::

    StreamSource --frame--> tracker --track--> verifier --state--> manager --decision--> robot
"""

from __future__ import annotations

from typing import Any


def build_service_specs(cfg: dict[str, Any] | None = None):
    """The three services of a collection run, from the ``services`` config section."""
    from r900ssl.collect.services.manager import EpisodeManagerLogic
    from r900ssl.collect.services.supervisor import ServiceSpec
    from r900ssl.collect.services.tracker import ObjectTrackerLogic
    from r900ssl.collect.services.verifier import TaskVerifierLogic

    cfg = dict(cfg or {})
    tracker = dict(cfg.get("tracker") or {})
    return [
        ServiceSpec(
            "tracker",
            ObjectTrackerLogic,
            {
                "detector": str(tracker.get("detector", "colour")),
                "detector_kwargs": dict(tracker.get("detector_kwargs") or {}),
            },
        ),
        ServiceSpec("verifier", TaskVerifierLogic, dict(cfg.get("verifier") or {})),
        ServiceSpec("manager", EpisodeManagerLogic, dict(cfg.get("manager") or {})),
    ]
