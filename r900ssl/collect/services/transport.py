"""Message transports for the monitoring services (paper Sec. IV-A: "independent microservices, which
communicate over the network using asynchronous processing").

One interface, two implementations:

* :class:`InProcTransport` - a topic bus of thread-safe queues; services run as threads of one
  process. The default on one machine: no sockets, no serialisation.
* :class:`ZmqTransport` - ZeroMQ PUB/SUB through a forwarder (``XSUB`` <-> ``XPUB``, run by
  :class:`ZmqBroker`) on ``tcp://127.0.0.1:<port>`` or ``ipc://``; services run as separate
  processes, or on other machines if the broker binds a reachable address. The broker is the only
  socket that binds; every service connects, so a restarted service simply reconnects.

Messages are ``(topic, dict)``; dict values may be numpy arrays (sent as raw buffers after a JSON
header, no pickle: a message can never run code on the receiver). PUB/SUB drops what a subscriber
misses while it is down, by design: the services' protocol (``protocol.py``) makes every message
idempotent and replayable, so loss is repaired by replay rather than by a reliable transport.

>>> bus = InProcTransport()
>>> sub = bus.subscriber(["frame"]); pub = bus.publisher()
>>> pub.send("frame", {"ep": 3, "i": 0})
>>> sub.recv(timeout_s=1.0)
('frame', {'ep': 3, 'i': 0})
"""

from __future__ import annotations

import json
import queue
import threading
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from r900ssl.errors import ConfigError, unknown_choice

_ND_KEY = "__ndarray__"
_SEP = b"|"  # topic terminator: ZeroMQ subscriptions match prefixes, "state|" never matches "stateX|"


class Publisher(ABC):
    @abstractmethod
    def send(self, topic: str, msg: dict[str, Any]) -> None: ...

    def close(self) -> None:
        pass


class Subscriber(ABC):
    @abstractmethod
    def recv(self, timeout_s: float) -> tuple[str, dict[str, Any]] | None:
        """Next message on a subscribed topic, or ``None`` after ``timeout_s`` seconds."""

    def close(self) -> None:
        pass


class Transport(ABC):
    """Factory of publishers and subscribers on one message bus."""

    kind: str = ""

    @abstractmethod
    def publisher(self) -> Publisher: ...

    @abstractmethod
    def subscriber(self, topics: Sequence[str]) -> Subscriber: ...

    def close(self) -> None:
        pass


# --------------------------------------------------------------------------------------------------
# in-process


class _QueueSubscriber(Subscriber):
    def __init__(self, bus: InProcTransport, topics: Sequence[str]):
        self._bus, self.topics, self.queue = bus, frozenset(topics), queue.Queue()

    def recv(self, timeout_s: float):
        try:
            return self.queue.get(timeout=max(timeout_s, 0.0))
        except queue.Empty:
            return None

    def close(self) -> None:
        self._bus._unsubscribe(self)


class _QueuePublisher(Publisher):
    def __init__(self, bus: InProcTransport):
        self._bus = bus

    def send(self, topic: str, msg: dict[str, Any]) -> None:
        self._bus._deliver(topic, msg)


class InProcTransport(Transport):
    """Topic bus of queues inside one process: every subscriber of a topic gets every message."""

    kind = "inproc"

    def __init__(self):
        self._lock = threading.Lock()
        self._subs: list[_QueueSubscriber] = []

    def publisher(self) -> Publisher:
        return _QueuePublisher(self)

    def subscriber(self, topics: Sequence[str]) -> Subscriber:
        sub = _QueueSubscriber(self, topics)
        with self._lock:
            self._subs.append(sub)
        return sub

    def _unsubscribe(self, sub: _QueueSubscriber) -> None:
        with self._lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def _deliver(self, topic: str, msg: dict[str, Any]) -> None:
        with self._lock:
            targets = [s for s in self._subs if topic in s.topics]
        for s in targets:
            s.queue.put((topic, msg))


# --------------------------------------------------------------------------------------------------
# ZeroMQ


def encode(topic: str, msg: dict[str, Any]) -> list[bytes]:
    """``[topic|, json header, *array buffers]``; top-level numpy arrays travel as raw bytes."""
    header: dict[str, Any] = {}
    buffers: list[bytes] = []
    for key, value in msg.items():
        if isinstance(value, np.ndarray):
            arr = np.ascontiguousarray(value)
            header[key] = {_ND_KEY: len(buffers), "dtype": arr.dtype.str, "shape": list(arr.shape)}
            buffers.append(arr.tobytes())
        else:
            header[key] = value
    return [topic.encode() + _SEP, json.dumps(header).encode(), *buffers]


def decode(frames: Sequence[bytes]) -> tuple[str, dict[str, Any]]:
    topic = bytes(frames[0]).rstrip(_SEP).decode()
    header = json.loads(bytes(frames[1]))
    for key, value in header.items():
        if isinstance(value, dict) and _ND_KEY in value:
            buf = frames[2 + value[_ND_KEY]]
            header[key] = np.frombuffer(buf, dtype=np.dtype(value["dtype"])).reshape(value["shape"]).copy()
    return topic, header


@dataclass(frozen=True)
class ZmqEndpoints:
    """Where the broker listens: publishers connect to ``xsub``, subscribers to ``xpub``. Picklable,
    so a child process can rebuild its transport from it."""

    xsub: str
    xpub: str


def _check_loopback(address: str) -> None:
    if not (address.startswith(("ipc://", "tcp://127.0.0.1:", "inproc://"))):
        raise ConfigError(
            f"zmq address {address!r} is not local; expected tcp://127.0.0.1:<port> or ipc://<path>"
        )


class ZmqBroker:
    """The forwarder every service talks through: binds XSUB (for publishers) and XPUB (for
    subscribers) and runs ``zmq.proxy`` in a daemon thread until :meth:`close`.

    ``address``: ``tcp://127.0.0.1`` (two random free ports) or ``ipc:///path/prefix``.
    """

    def __init__(self, address: str = "tcp://127.0.0.1"):
        import zmq

        _check_loopback(address if not address.startswith("tcp://") else address + ":0")
        self._ctx = zmq.Context()
        self._xsub = self._ctx.socket(zmq.XSUB)
        self._xpub = self._ctx.socket(zmq.XPUB)
        self._xpub.setsockopt(zmq.SNDHWM, 100_000)
        self._xsub.setsockopt(zmq.RCVHWM, 100_000)
        self._xpub.setsockopt(zmq.LINGER, 0)
        self._xsub.setsockopt(zmq.LINGER, 0)
        if address.startswith("tcp://"):
            xsub = f"{address}:{self._xsub.bind_to_random_port(address)}"
            xpub = f"{address}:{self._xpub.bind_to_random_port(address)}"
        else:
            xsub, xpub = f"{address}.xsub", f"{address}.xpub"
            self._xsub.bind(xsub)
            self._xpub.bind(xpub)
        self.endpoints = ZmqEndpoints(xsub=xsub, xpub=xpub)
        self._thread = threading.Thread(target=self._run, name="zmq-broker", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import zmq

        try:
            zmq.proxy(self._xsub, self._xpub)
        except zmq.ContextTerminated:
            pass
        finally:
            self._xsub.close(0)
            self._xpub.close(0)

    def close(self) -> None:
        self._ctx.term()  # interrupts zmq.proxy; the thread closes its sockets
        self._thread.join(timeout=5)


class _ZmqPublisher(Publisher):
    def __init__(self, ctx, endpoints: ZmqEndpoints):
        import zmq

        self._sock = ctx.socket(zmq.PUB)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.SNDHWM, 100_000)
        self._sock.connect(endpoints.xsub)
        self._lock = threading.Lock()  # ZeroMQ sockets are not thread-safe

    def send(self, topic: str, msg: dict[str, Any]) -> None:
        with self._lock:
            self._sock.send_multipart(encode(topic, msg), copy=False)

    def close(self) -> None:
        self._sock.close(0)


class _ZmqSubscriber(Subscriber):
    def __init__(self, ctx, endpoints: ZmqEndpoints, topics: Sequence[str]):
        import zmq

        self._zmq = zmq
        self._sock = ctx.socket(zmq.SUB)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.RCVHWM, 100_000)
        for t in topics:
            self._sock.setsockopt(zmq.SUBSCRIBE, t.encode() + _SEP)
        self._sock.connect(endpoints.xpub)

    def recv(self, timeout_s: float):
        if not self._sock.poll(int(max(timeout_s, 0.0) * 1000)):
            return None
        return decode(self._sock.recv_multipart())

    def close(self) -> None:
        self._sock.close(0)


class ZmqTransport(Transport):
    """Client side of the ZeroMQ bus (one per process): connects to a :class:`ZmqBroker`."""

    kind = "zmq"

    def __init__(self, endpoints: ZmqEndpoints):
        import zmq

        _check_loopback(endpoints.xsub)
        _check_loopback(endpoints.xpub)
        self.endpoints = endpoints
        self._ctx = zmq.Context()
        self._sockets: list[Publisher | Subscriber] = []

    def publisher(self) -> Publisher:
        p = _ZmqPublisher(self._ctx, self.endpoints)
        self._sockets.append(p)
        return p

    def subscriber(self, topics: Sequence[str]) -> Subscriber:
        s = _ZmqSubscriber(self._ctx, self.endpoints, topics)
        self._sockets.append(s)
        return s

    def close(self) -> None:
        for s in self._sockets:
            s.close()
        self._ctx.term()


TRANSPORTS = ("inproc", "zmq")


def check_transport(kind: str) -> str:
    if kind not in TRANSPORTS:
        raise unknown_choice("transport", kind, TRANSPORTS)
    return kind
