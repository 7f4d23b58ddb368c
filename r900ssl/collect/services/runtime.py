"""The loop every monitoring service runs, as a thread (in-process transport) or a process (ZeroMQ).

A service is a :class:`ServiceLogic`: the topics it consumes and a ``handle(topic, msg)`` returning
the messages to publish. The loop adds the plumbing: heartbeats (sent from the work loop itself, so a
service stuck inside ``handle`` stops beating and is seen as stalled), ping/pong for readiness, stop,
and an optional injected fault for tests (``Fault``: crash or stall at a given episode and frame).
"""

from __future__ import annotations

import os
import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

from r900ssl.collect.services.protocol import CONTROL, HEARTBEAT, PONG
from r900ssl.collect.services.transport import InProcTransport, Transport, ZmqEndpoints, ZmqTransport


class ServiceLogic(ABC):
    """What a service computes. ``handle`` must be idempotent under replay (see protocol.py)."""

    name: str = ""
    inputs: tuple[str, ...] = ()

    @abstractmethod
    def handle(self, topic: str, msg: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]: ...


class InjectedCrash(RuntimeError):
    """Raised by a fault in thread mode (a process exits instead)."""


@dataclass(frozen=True)
class Fault:
    """Test hook: make the first incarnation of a service crash or stall on a given message."""

    kind: str  # "crash" | "stall"
    episode: Any
    frame: int

    def hits(self, msg: dict[str, Any]) -> bool:
        return msg.get("ep") == self.episode and msg.get("i") == self.frame


def _trigger(fault: Fault, in_process: bool, stop: threading.Event) -> None:
    if fault.kind == "crash":
        if in_process:
            os._exit(17)  # like a segfault or OOM kill: no cleanup, no goodbye
        raise InjectedCrash("injected crash")
    while not stop.is_set():  # stall: stop beating but stay alive
        time.sleep(0.05)


def serve(
    logic: ServiceLogic,
    transport: Transport,
    stop: threading.Event,
    incarnation: int = 0,
    heartbeat_s: float = 0.1,
    fault: Fault | None = None,
    in_process: bool = False,
) -> None:
    """Run ``logic`` until ``stop`` is set or a ``ctl`` stop message arrives."""
    pub = transport.publisher()
    sub = transport.subscriber([*logic.inputs, CONTROL])
    beat = {"service": logic.name, "incarnation": incarnation, "pid": os.getpid()}
    last_beat = 0.0
    parent = os.getppid()
    try:
        while not stop.is_set():
            if in_process and os.getppid() != parent:
                break  # the supervisor died (kill -9): do not linger as an orphan
            now = time.monotonic()
            if now - last_beat >= heartbeat_s:
                pub.send(HEARTBEAT, {**beat, "t": time.time()})
                last_beat = now
            item = sub.recv(timeout_s=heartbeat_s / 2)
            if item is None:
                continue
            topic, msg = item
            if topic == CONTROL:
                if msg.get("target") not in ("*", logic.name):
                    continue
                if msg.get("cmd") == "stop":
                    break
                if msg.get("cmd") == "ping":
                    pub.send(PONG, {**beat, "nonce": msg.get("nonce")})
                continue
            if fault is not None and fault.hits(msg):
                _trigger(fault, in_process, stop)
                if stop.is_set():
                    break
            for out_topic, out in logic.handle(topic, msg):
                pub.send(out_topic, out)
    finally:
        sub.close()
        pub.close()


def process_main(
    logic_factory,
    factory_kwargs: dict,
    endpoints: ZmqEndpoints,
    incarnation: int,
    heartbeat_s: float,
    fault: Fault | None,
) -> None:
    """Entry point of a service process (``multiprocessing`` spawn target)."""
    import signal

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the supervisor, which stops us
    transport = ZmqTransport(endpoints)
    try:
        serve(
            logic_factory(**factory_kwargs), transport, stop, incarnation, heartbeat_s, fault, in_process=True
        )
    finally:
        transport.close()


def thread_main(
    logic,
    transport: InProcTransport,
    stop: threading.Event,
    incarnation: int,
    heartbeat_s: float,
    fault: Fault | None,
) -> None:
    serve(logic, transport, stop, incarnation, heartbeat_s, fault, in_process=False)
