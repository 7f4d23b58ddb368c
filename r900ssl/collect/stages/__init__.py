"""Staged bootstrapping S1..S6 (paper Sec. IV-A, Tab. II) as a persistent, resumable state machine.

Each stage ``S_i`` runs up to four phases, and records each one in ``run_dir/state.json`` (atomic)::

    train    pi_i is trained on the stage's training set (``train_on``; none for random stages)
    collect  pi_i (or random actions) collects episodes through the monitoring services until
             ``target_successes`` successes or ``max_episodes`` episodes; every episode, successful or
             failed, becomes one file ``stages/<S>/episodes/ep_<k>.hdf5`` (seed = seed_base + k)
    compose  D_i := D'_{i-1} U D_i (Eq. 1 balancing + Eq. 2 composition), written to dataset.json
    done

A *part list* (``train_on``, ``compose``) builds a dataset from the successful episodes of earlier
stages, part by part, in order: ``{from: S1, take: 50, select: eq1}`` takes 50 of S1's successes,
chosen by ``select`` (``first``: collection order; ``eq1``: Eq. 1 against everything the earlier parts
selected; ``even``: the {1,2}E max-dispersion variant), ``{dataset: S2}`` takes stage S2's composed
D_2, and ``require: n`` fails unless ``n`` episodes are available.

Interrupted anywhere (Ctrl-C, SIGTERM, kill -9), a re-run of the same command resumes: training from
its checkpoint, collection from the first episode without a finished file (a finished file is never
rewritten; a half-written one is discarded and its episode re-run with the same seed).

Modules: :mod:`.spec` (the stage config), :mod:`.state` (``state.json``), :mod:`.compose` (part lists
-> datasets), :mod:`.runner` (:class:`StageRunner`, one stage's phases).
"""

from r900ssl.collect.stages.compose import dataset_record, resolve_parts, successes
from r900ssl.collect.stages.runner import START_STREAM, StageRunner, start_options
from r900ssl.collect.stages.spec import PHASES, POSITION_SOURCES, SUBTASKS, StageSpec
from r900ssl.collect.stages.state import STATE_FORMAT, RunState, best_policy_stage

__all__ = [
    "PHASES",
    "POSITION_SOURCES",
    "START_STREAM",
    "STATE_FORMAT",
    "SUBTASKS",
    "RunState",
    "StageRunner",
    "StageSpec",
    "best_policy_stage",
    "dataset_record",
    "resolve_parts",
    "start_options",
    "successes",
]
