"""Monitoring services: pipeline labels, ZeroMQ on loopback, restart after a crash or stall mid-episode."""

import os
import signal
import time

import numpy as np
import psutil
import pytest

from r900ssl.collect.robot import EpisodeRunner
from r900ssl.collect.services import build_service_specs
from r900ssl.collect.services.protocol import EpisodeSequence
from r900ssl.collect.services.runtime import Fault
from r900ssl.collect.services.supervisor import Supervisor
from r900ssl.collect.services.transport import InProcTransport, decode, encode
from r900ssl.errors import ConfigError
from tests._helpers.toy_stream import ScriptedGrasp, ScriptedSource

SERVICES = {"tracker": {"detector": "tests._helpers.toy_stream:ToyDetector"}, "manager": {"confirm_frames": 2}}


def _run(transport="inproc", faults=None, on_frame=None, actor=None, stall_timeout_s=2.0, episodes=("e0",)):
    sup = Supervisor(
        build_service_specs(SERVICES),
        transport=transport,
        heartbeat_s=0.05,
        stall_timeout_s=stall_timeout_s,
        faults=faults,
    )
    with sup:
        runner = EpisodeRunner(
            sup.transport_client,
            sup,
            ack_timeout_s=0.3,
            episode_timeout_s=60,
            on_frame=(lambda ep, i: on_frame(sup, ep, i)) if on_frame else None,
        )
        recs = [
            runner.run(ep, ScriptedSource(), actor or ScriptedGrasp(), seed=0, subtask="grasp", max_steps=40)
            for ep in episodes
        ]
        runner.close()
        pids = {n: sup.pid(n) for n in ("tracker", "verifier", "manager")}
        events = list(sup.events)
    return recs, events, pids


def _same(a, b):
    assert (a.success, a.reason, len(a)) == (b.success, b.reason, len(b))
    np.testing.assert_array_equal(a.flags, b.flags)
    np.testing.assert_array_equal(a.actions, b.actions)


@pytest.fixture(scope="module")
def reference():
    (rec,), events, _ = _run("inproc")
    assert events == []
    return rec


def test_pipeline_labels_a_grasp_from_the_streams(reference):
    rec = reference
    assert rec.success and rec.reason == "success pattern held"
    # Lifted with the fingers stopped on the cube from frame 8 (0-based); latched after 2 frames (9),
    # confirmed after 2 more (10): the episode ends there, before the actor's script is over.
    assert len(rec) == 11
    assert rec.flags[:, 0].tolist() == [0] * 9 + [1] * 2
    assert rec.tracks[0]["green_xy"] == [0.0, 0.0]


def test_missed_grasp_ends_the_episode_early():
    (rec,), _, _ = _run("inproc", actor=ScriptedGrasp(close_on_nothing=True))
    assert not rec.success and rec.reason == "missed grasp"
    assert rec.flags[:, 0].sum() == 0


def test_thread_crash_mid_episode_is_restarted_without_changing_the_labels(reference):
    (rec,), events, _ = _run("inproc", faults={"manager": Fault("crash", "e0", 4)})
    _same(rec, reference)
    assert [(e["service"], e["reason"]) for e in events] == [("manager", "crashed")]
    assert rec.replays >= 1


def test_stalled_service_is_detected_and_replaced(reference):
    (rec,), events, _ = _run("inproc", faults={"tracker": Fault("stall", "e0", 6)}, stall_timeout_s=0.5)
    _same(rec, reference)
    assert [(e["service"], e["reason"]) for e in events] == [("tracker", "stalled")]


@pytest.mark.slow
def test_zmq_services_survive_sigkill_mid_episode_and_shut_down_cleanly(reference):
    killed = {}

    def kill_verifier(sup, ep, i):
        if ep == "e1" and i == 5 and not killed:
            killed["pid"] = sup.pid("verifier")
            os.kill(killed["pid"], signal.SIGKILL)

    (r0, r1), events, pids = _run("zmq", on_frame=kill_verifier, episodes=("e0", "e1"))
    _same(r0, reference)
    _same(r1, reference)  # the episode in flight during the kill: same frames, same labels
    assert [(e["service"], e["reason"]) for e in events] == [("verifier", "crashed")]
    assert pids["verifier"] != killed["pid"]
    deadline = time.monotonic() + 5
    alive = [
        p
        for p in [killed["pid"], *pids.values()]
        if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE
    ]
    while alive and time.monotonic() < deadline:
        time.sleep(0.05)
        alive = [
            p for p in alive if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE
        ]
    assert alive == []


def test_episode_sequence_orders_replays_and_resends_duplicates():
    seq = EpisodeSequence(lambda prev, item, i: (prev or 0) + item)
    assert seq.add("a", 1, 10) == []  # gap: frame 0 missing
    assert seq.add("a", 0, 1) == [(0, 1), (1, 11)]
    assert seq.add("a", 1, 10) == [(1, 11)]  # duplicate: the cached output again
    assert seq.add("b", 0, 5) == [(0, 5)]
    assert seq.add("a", 2, 1) == [(2, 12)]  # an earlier episode's buffer survives a newer one


def test_transport_roundtrip_and_errors():
    msg = {"ep": "x", "i": 3, "img": np.arange(12, dtype=np.uint8).reshape(2, 2, 3), "p": [1.0]}
    topic, back = decode(encode("frame", msg))
    assert topic == "frame" and back["ep"] == "x" and back["p"] == [1.0]
    np.testing.assert_array_equal(back["img"], msg["img"])
    bus = InProcTransport()
    sub = bus.subscriber(["a"])
    bus.publisher().send("b", {})
    assert sub.recv(0.01) is None
    with pytest.raises(ConfigError, match="unknown transport 'tcp'; choices: inproc, zmq"):
        Supervisor([], transport="tcp")
    from r900ssl.collect.services.transport import ZmqBroker

    with pytest.raises(ConfigError, match="zmq address 'tcp://0.0.0.0:0' is not local"):
        ZmqBroker("tcp://0.0.0.0")
