"""Starts the monitoring services, watches their heartbeats, restarts any that crash or stall.

A service is *crashed* when its thread or process is gone and *stalled* when its heartbeat (sent from
its work loop) is older than ``stall_timeout_s``; a fresh incarnation gets ``start_timeout_s`` for its
first beat. Either way the supervisor kills what is left (SIGKILL for a process), starts the next
incarnation and records an event. The episode in flight survives because the robot replays its frames
until every service has answered (protocol.py): nothing here needs to know about episodes.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Self

from r900ssl.collect.services.protocol import CONTROL, HEARTBEAT, PONG
from r900ssl.collect.services.runtime import Fault, ServiceLogic, process_main, thread_main
from r900ssl.collect.services.transport import (
    InProcTransport,
    Transport,
    ZmqBroker,
    ZmqTransport,
    check_transport,
)
from r900ssl.errors import R900Error

log = logging.getLogger(__name__)


@dataclass
class ServiceSpec:
    """How to build one service. ``factory`` must be importable at module level (processes are
    spawned, so it is pickled by reference); ``kwargs`` must be picklable plain values."""

    name: str
    factory: Callable[..., ServiceLogic]
    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Running:
    spec: ServiceSpec
    incarnation: int = 0
    handle: Any = None  # Thread or Process
    stop: Any = None  # threading.Event (thread mode)
    started: float = 0.0
    last_beat: float | None = None
    pid: int | None = None
    restarts: int = 0


class Supervisor:
    """Run ``specs`` over ``transport`` (``inproc``: threads; ``zmq``: processes on loopback).

    Use as a context manager; ``transport_client`` is this process's connection to the bus (the robot
    side publishes frames and reads decisions through it).
    """

    def __init__(
        self,
        specs: list[ServiceSpec],
        transport: str = "inproc",
        address: str = "tcp://127.0.0.1",
        heartbeat_s: float = 0.1,
        stall_timeout_s: float = 2.0,
        start_timeout_s: float = 60.0,
        max_restarts: int = 20,
        faults: dict[str, Fault] | None = None,
    ):
        self.kind = check_transport(transport)
        self.specs = specs
        self.address = address
        self.heartbeat_s = heartbeat_s
        self.stall_timeout_s = stall_timeout_s
        self.start_timeout_s = start_timeout_s
        self.max_restarts = max_restarts
        self.faults = dict(faults or {})  # first incarnation only
        self.events: list[dict[str, Any]] = []
        self._running: dict[str, _Running] = {}
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._broker: ZmqBroker | None = None
        self.transport_client: Transport | None = None
        self._monitor: threading.Thread | None = None
        self._mp = mp.get_context("spawn")
        self._failure: str | None = None

    # --- lifecycle --------------------------------------------------------------------------------
    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        if self.kind == "zmq":
            self._broker = ZmqBroker(self.address)
            self.transport_client = ZmqTransport(self._broker.endpoints)
        else:
            self.transport_client = InProcTransport()
        self._hb_sub = self.transport_client.subscriber([HEARTBEAT, PONG])
        self._ctl_pub = self.transport_client.publisher()
        for spec in self.specs:
            self._running[spec.name] = _Running(spec)
            self._launch(spec.name)
        self._monitor = threading.Thread(target=self._watch, name="supervisor", daemon=True)
        self._monitor.start()
        self.wait_ready()

    def close(self) -> None:
        self._closing.set()
        if self._monitor is not None:
            self._monitor.join(timeout=5)
        if self.transport_client is not None:
            self._ctl_pub.send(CONTROL, {"cmd": "stop", "target": "*"})
        for r in self._running.values():
            self._halt(r, graceful=True)
        if self.transport_client is not None:
            self._hb_sub.close()
            self._ctl_pub.close()
            self.transport_client.close()
            self.transport_client = None
        if self._broker is not None:
            self._broker.close()
            self._broker = None

    # --- services ---------------------------------------------------------------------------------
    def _launch(self, name: str) -> None:
        r = self._running[name]
        r.incarnation += 1
        fault = self.faults.get(name) if r.incarnation == 1 else None
        r.started, r.last_beat = time.monotonic(), None
        if self.kind == "zmq":
            proc = self._mp.Process(
                target=process_main,
                args=(
                    r.spec.factory,
                    r.spec.kwargs,
                    self._broker.endpoints,
                    r.incarnation,
                    self.heartbeat_s,
                    fault,
                ),
                name=f"r900ssl-{name}",
                daemon=True,
            )
            proc.start()
            r.handle, r.pid = proc, proc.pid
        else:
            r.stop = threading.Event()
            logic = r.spec.factory(**r.spec.kwargs)
            th = threading.Thread(
                target=self._thread_guard,
                args=(name, logic, r.stop, r.incarnation, fault),
                name=f"r900ssl-{name}-{r.incarnation}",
                daemon=True,
            )
            th.start()
            r.handle = th

    def _thread_guard(self, name, logic, stop, incarnation, fault) -> None:
        try:
            thread_main(logic, self.transport_client, stop, incarnation, self.heartbeat_s, fault)
        except Exception as err:  # noqa: BLE001 - a crashed service is reported and restarted, not fatal
            log.warning("service %s (incarnation %d) crashed: %s", name, incarnation, err)

    def _halt(self, r: _Running, graceful: bool) -> None:
        h = r.handle
        if h is None:
            return
        if self.kind == "zmq":
            if graceful:
                h.join(timeout=2)
            if h.is_alive():
                h.kill()
            h.join(timeout=5)
            h.close() if hasattr(h, "close") and not h.is_alive() else None
        else:
            r.stop.set()
            h.join(timeout=2 if graceful else 0.5)  # a thread stuck in C code is abandoned (daemon)
        r.handle = None

    def _alive(self, r: _Running) -> bool:
        return r.handle is not None and r.handle.is_alive()

    def _watch(self) -> None:
        while not self._closing.is_set():
            item = self._hb_sub.recv(timeout_s=self.heartbeat_s / 2)
            now = time.monotonic()
            with self._lock:
                if item is not None and item[0] == HEARTBEAT:
                    r = self._running.get(item[1].get("service"))
                    if r is not None and item[1].get("incarnation") == r.incarnation:
                        r.last_beat = now
                for name, r in self._running.items():
                    reason = None
                    if not self._alive(r):
                        reason = "crashed"
                    elif r.last_beat is None and now - r.started > self.start_timeout_s:
                        reason = "did not start"
                    elif r.last_beat is not None and now - r.last_beat > self.stall_timeout_s:
                        reason = "stalled"
                    if reason is None or self._closing.is_set():
                        continue
                    if r.restarts >= self.max_restarts:
                        self._failure = f"service {name!r} {reason} {r.restarts + 1} times; giving up"
                        continue
                    self.events.append(
                        {"service": name, "incarnation": r.incarnation, "reason": reason, "time": time.time()}
                    )
                    log.warning("service %s (incarnation %d) %s; restarting", name, r.incarnation, reason)
                    self._halt(r, graceful=False)
                    r.restarts += 1
                    self._launch(name)

    def check(self) -> None:
        """Raise if a service keeps failing (called by the robot side while it waits)."""
        if self._failure:
            raise R900Error(self._failure)

    def wait_ready(self, timeout_s: float | None = None) -> None:
        """Block until every current incarnation answers a ping (its subscriptions are live)."""
        deadline = time.monotonic() + (timeout_s or self.start_timeout_s)
        nonce = uuid.uuid4().hex
        sub = self.transport_client.subscriber([PONG])
        try:
            waiting = set(self._running)
            while waiting:
                if time.monotonic() > deadline:
                    raise R900Error(
                        f"services {sorted(waiting)} did not answer within {timeout_s or self.start_timeout_s} s"
                    )
                self._ctl_pub.send(CONTROL, {"cmd": "ping", "target": "*", "nonce": nonce})
                t_end = time.monotonic() + 0.2
                while time.monotonic() < t_end:
                    item = sub.recv(timeout_s=0.05)
                    if item and item[1].get("nonce") == nonce:
                        r = self._running.get(item[1]["service"])
                        if r is not None and item[1].get("incarnation") == r.incarnation:
                            waiting.discard(item[1]["service"])
                self.check()
        finally:
            sub.close()

    # --- introspection ------------------------------------------------------------------------------
    def pid(self, name: str) -> int | None:
        return self._running[name].pid

    def restarts(self, name: str) -> int:
        return self._running[name].restarts

    def incarnation(self, name: str) -> int:
        return self._running[name].incarnation
