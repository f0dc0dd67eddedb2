"""Publishers and subscribers of the station's topics over the official iceoryx2 binding.

Does what the Rust runtime (shared/runtime/src/ports.rs, shell.rs) does, so a Python process
is a peer of the Rust roles (docs/architecture.md):

- every port opens its service with the topic's QoS (`msgs.TOPICS[topic].qos`), open-or-create,
  safe overflow, so neither side refuses the other;
- `Publisher.send` stamps the header: the port's snake, seq +1 per publisher from 1,
  stamp_ns = CLOCK_MONOTONIC ns (or the stamp given), origin_ns kept when set, else the stamp;
  then notifies `<service>/event` (default event id) so event-mode subscribers wake;
- `Station.wait` sleeps on a WaitSet over the subscribers' listeners and says which have news;
- `Station.heartbeat` publishes `srs/heartbeat` at 10 Hz as the Rust shells do, so the
  supervisor (which matches heartbeats by pid) sees the process start and become ready.
"""

from __future__ import annotations

import ctypes
import os
import re
import time
from typing import Generic, Iterator, Optional, TypeVar

import iceoryx2 as iox2

from . import msgs

HEARTBEAT_PERIOD_S = 0.1
# A sample handed to a late joiner from a publisher's history comes without a notification:
# every subscriber is looked at this often even when no listener fired (as the Rust shell does).
_SWEEP_S = 0.1

M = TypeVar("M", bound=ctypes.Structure)

_PREFIX = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


class StationError(Exception):
    """A port or service iceoryx2 refused, naming what was being opened."""


def now_ns() -> int:
    """CLOCK_MONOTONIC in ns: the clock of every header stamp, comparable across processes."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def validate_prefix(prefix: str) -> str:
    """The prefix rule of the Rust runtime: one file name of letters, digits, `_`, `-`, `.`."""
    if not _PREFIX.match(prefix) or prefix in (".", ".."):
        raise ValueError(
            f"prefix {prefix!r}: must be 1 to 64 of letters, digits, '_', '-', '.' "
            "(one file name, not '.' or '..')"
        )
    return prefix


def _topic(topic: str) -> msgs.TopicInfo:
    try:
        return msgs.TOPICS[topic]
    except KeyError:
        known = ", ".join(msgs.TOPICS)
        raise ValueError(f"unknown topic {topic!r}; known topics: {known}") from None


class _Counters:
    def __init__(self) -> None:
        self.msgs_in = 0
        self.msgs_out = 0


class Publisher(Generic[M]):
    """A publisher that stamps the header and wakes the topic's event-mode subscribers."""

    def __init__(self, station: "Station", topic: str, snake: int) -> None:
        self.topic = topic
        self.snake = snake
        self.payload = _topic(topic).payload
        self.seq = 0
        self._counters = station._counters
        self._service = station._open_pubsub(topic, snake)
        name = msgs.service_name(topic, snake)
        self._publisher = station._call(
            f"creating a publisher on {name}", lambda: self._service.publisher_builder().create()
        )
        self._notifier = None
        if station.notify:
            event = station._open_event(topic, snake)
            self._notifier = station._call(
                f"creating a notifier on {msgs.event_name(topic, snake)}",
                lambda: event.notifier_builder().create(),
            )
            self._event = event

    def send(self, msg: M, stamp_ns: Optional[int] = None, origin_ns: Optional[int] = None) -> int:
        """Publishes a stamped copy of `msg` and returns its seq. `stamp_ns` defaults to now
        (give the input's stamp in a `--clock source` run); `origin_ns` defaults to the one
        `msg` carries (copied from its input), else the stamp."""
        if not isinstance(msg, self.payload):
            raise TypeError(
                f"{self.topic} carries {self.payload.__name__}, not {type(msg).__name__}"
            )
        m = self.payload.from_buffer_copy(msg)
        stamp = now_ns() if stamp_ns is None else int(stamp_ns)
        self.seq += 1
        m.header.snake = self.snake
        m.header.seq = self.seq
        m.header.stamp_ns = stamp
        if origin_ns is not None:
            m.header.origin_ns = int(origin_ns)
        if m.header.origin_ns == 0:
            m.header.origin_ns = stamp
        sample = self._publisher.loan_uninit().write_payload(m)
        sample.send()
        if self._notifier is not None:
            self._notifier.notify()
        self._counters.msgs_out += 1
        return self.seq

    def resume_seq(self, seq: int) -> None:
        """Continue numbering after `seq` (a predecessor's last message)."""
        self.seq = max(self.seq, seq)

    def update_connections(self) -> None:
        """Hands the history to subscribers that appeared since the last send."""
        self._publisher.update_connections()


class Stats:
    """Received, lost, duplicated and out-of-order counts of one subscriber, by header seq."""

    def __init__(self) -> None:
        self.received = 0
        self.lost = 0
        self.duplicated = 0
        self.out_of_order = 0
        self.publishers = 0

    def __repr__(self) -> str:
        return (
            f"Stats(received={self.received}, lost={self.lost}, duplicated={self.duplicated}, "
            f"out_of_order={self.out_of_order}, publishers={self.publishers})"
        )


class Subscriber(Generic[M]):
    """A subscriber that copies samples out and counts gaps per publisher."""

    def __init__(self, station: "Station", topic: str, snake: int, tap: bool) -> None:
        info = _topic(topic)
        self.topic = topic
        self.snake = snake
        self.payload = info.payload
        self.stats = Stats()
        self._counters = station._counters
        self._last_seq: dict = {}
        self._service = station._open_pubsub(topic, snake)
        buffer = info.qos.tap_buffer if tap else info.qos.subscriber_buffer
        self._subscriber = station._call(
            f"creating a subscriber on {msgs.service_name(topic, snake)}",
            lambda: self._service.subscriber_builder().buffer_size(buffer).create(),
        )
        self.listener = None
        if station.notify:
            event = station._open_event(topic, snake)
            self.listener = station._call(
                f"creating a listener on {msgs.event_name(topic, snake)}",
                lambda: event.listener_builder().create(),
            )
            self._event = event

    def has_samples(self) -> bool:
        return bool(self._subscriber.has_samples())

    def recv(self) -> Optional[M]:
        """The next sample, copied out, or None."""
        sample = self._subscriber.receive()
        if sample is None:
            return None
        try:
            msg = self.payload.from_buffer_copy(
                ctypes.string_at(sample.payload_ptr, ctypes.sizeof(self.payload))
            )
            self._account(sample.header.publisher_id.value, msg.header.seq)
        finally:
            sample.delete()
        return msg

    def receive(self) -> Iterator[M]:
        """Drains the queue: every sample waiting, oldest first."""
        while True:
            msg = self.recv()
            if msg is None:
                return
            yield msg

    def latest(self) -> Optional[M]:
        """Drains the queue and returns the newest sample, if any arrived."""
        last = None
        for m in self.receive():
            last = m
        return last

    def _account(self, origin, seq: int) -> None:
        s = self.stats
        s.received += 1
        self._counters.msgs_in += 1
        last = self._last_seq.get(origin)
        if last is None:
            s.publishers += 1
            self._last_seq[origin] = seq
        elif seq == last:
            s.duplicated += 1
        elif seq < last:
            s.out_of_order += 1
        else:
            s.lost += seq - last - 1
            self._last_seq[origin] = seq


class Heartbeat:
    """The process's `srs/heartbeat` at 10 Hz: role, implementation, pid, state, uptime,
    message counts and errors, as the Rust shells publish it. `Station.wait` sends it when due."""

    def __init__(self, station: "Station", role: str, implementation: str, snake: int) -> None:
        self.role = role
        self.implementation = implementation
        self.state = msgs.RoleState.STARTING
        self.errors = 0
        self.last_error = ""
        self._station = station
        self._started = time.monotonic()
        self._next = 0.0
        self._publisher: Publisher = Publisher(station, "heartbeat", snake)

    def ready(self) -> None:
        """Ready: the supervisor starts the roles that depend on this one."""
        self.set_state(msgs.RoleState.READY)

    def set_state(self, state: msgs.RoleState) -> None:
        self.state = state
        self.publish()

    def report_error(self, error: object) -> None:
        """A bad input or recoverable failure: counted and shown in `srs ps`."""
        self.errors += 1
        self.last_error = str(error)

    def due_in(self) -> float:
        return max(0.0, self._next - time.monotonic())

    def tick(self) -> None:
        """Publishes when a period has passed since the last one."""
        if time.monotonic() >= self._next:
            self.publish()

    def publish(self) -> None:
        hb = msgs.Heartbeat()
        hb.role.set(_marked(self.role, 30))
        hb.implementation.set(_marked(self.implementation, 30))
        hb.pid = os.getpid()
        hb.state = int(self.state)
        hb.uptime_ns = int((time.monotonic() - self._started) * 1e9)
        counters = self._station._counters
        hb.msgs_in = counters.msgs_in
        hb.msgs_out = counters.msgs_out
        hb.errors = self.errors
        hb.last_error.set(_marked(self.last_error, 126))
        self._station._refresh()
        self._publisher.send(hb)
        self._next = time.monotonic() + HEARTBEAT_PERIOD_S


def _marked(text: str, capacity: int) -> str:
    """Cut at a character boundary with a visible "…" (as FixedStr::new_marked)."""
    if len(text.encode("utf-8")) <= capacity:
        return text
    out = text
    while len(out.encode("utf-8")) + len("…".encode("utf-8")) > capacity:
        out = out[:-1]
    return out + "…"


class Station:
    """One iceoryx2 node in a station's prefix, with its ports.

    `wait="event"` (the default, as the Rust roles): publishers notify `<service>/event` and
    `wait` sleeps on a WaitSet over the subscribers' listeners. `wait="poll"`: no
    notifications, `wait` polls every `poll_interval_us`.
    """

    def __init__(
        self,
        prefix: str = "srs_",
        node_name: Optional[str] = None,
        wait: str = "event",
        poll_interval_us: int = 200,
    ) -> None:
        if wait not in ("event", "poll"):
            raise ValueError(f"wait mode {wait!r}: expected 'event' or 'poll'")
        self.prefix = validate_prefix(prefix)
        self.node_name = node_name or f"python.{os.getpid()}"
        self.notify = wait == "event"
        self.poll_interval_s = max(0, int(poll_interval_us)) * 1e-6
        self.terminated = False
        self._counters = _Counters()
        self._subscribers: list = []
        self._publishers: list = []
        self._heartbeat: Optional[Heartbeat] = None
        self._waitset = None
        self._attached: list = []
        self._last_sweep = 0.0
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        cfg = iox2.config.default()
        cfg.global_cfg.prefix = iox2.FileName.new(self.prefix)
        self._node = self._call(
            f"creating iceoryx2 node {self.node_name} in prefix {self.prefix!r}",
            lambda: iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(self.node_name))
            .config(cfg)
            .create(iox2.ServiceType.Ipc),
        )

    @staticmethod
    def _call(what: str, f):
        try:
            return f()
        except Exception as e:  # iceoryx2's errors are exceptions of many classes
            raise StationError(f"{what}: {type(e).__name__}: {e}") from e

    def _open_pubsub(self, topic: str, snake: int):
        info = _topic(topic)
        q = info.qos
        name = msgs.service_name(topic, snake)
        what = (
            f"opening service {name} as {info.payload.type_name()} "
            f"({ctypes.sizeof(info.payload)} bytes)"
        )
        return self._call(
            what,
            lambda: self._node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(info.payload)
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .subscriber_max_buffer_size(max(q.subscriber_buffer, q.tap_buffer))
            .history_size(q.history)
            .enable_safe_overflow(True)
            .open_or_create(),
        )

    def _open_event(self, topic: str, snake: int):
        q = _topic(topic).qos
        name = msgs.event_name(topic, snake)
        return self._call(
            f"opening event service {name}",
            lambda: self._node.service_builder(iox2.ServiceName.new(name))
            .event()
            .max_notifiers(q.max_publishers)
            .max_listeners(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .open_or_create(),
        )

    def publisher(self, topic: str, snake: int = 0) -> Publisher:
        p = Publisher(self, topic, snake)
        self._publishers.append(p)
        return p

    def subscriber(self, topic: str, snake: int = 0, tap: bool = False) -> Subscriber:
        """A subscriber; `tap=True` for a measurement tap's deeper buffer (recorders, views)."""
        s = Subscriber(self, topic, snake, tap)
        self._subscribers.append(s)
        if s.listener is not None:
            if self._waitset is None:
                self._waitset = self._call(
                    "creating the WaitSet",
                    lambda: iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc),
                )
            guard = self._call(
                f"attaching the listener of {s.topic} to the WaitSet",
                lambda: self._waitset.attach_notification(s.listener),
            )
            self._attached.append((guard, iox2.WaitSetAttachmentId.from_guard(guard), s))
        return s

    def heartbeat(self, role: str, implementation: str, snake: int = 0) -> Heartbeat:
        """Starts the heartbeat (state Starting, published at once); call `.ready()` when set up."""
        self._heartbeat = Heartbeat(self, role, implementation, snake)
        self._heartbeat.publish()
        return self._heartbeat

    def _refresh(self) -> None:
        # Late subscribers get the history of quiet publishers within a heartbeat period.
        for p in self._publishers:
            p.update_connections()

    def wait(self, timeout: float) -> list:
        """Sleeps until a subscriber has news or `timeout` s passed, publishing the heartbeat
        when due; returns the subscribers with samples waiting (empty on timeout). After
        SIGINT/SIGTERM it returns at once with `terminated` set."""
        deadline = time.monotonic() + max(0.0, timeout)
        while not self.terminated:
            if self._heartbeat is not None:
                self._heartbeat.tick()
            now = time.monotonic()
            fired = []
            if now - self._last_sweep >= _SWEEP_S:
                self._last_sweep = now
                fired = [s for s in self._subscribers if s.has_samples()]
            if fired:
                return fired
            left = deadline - now
            if left <= 0:
                return []
            sleep = min(left, _SWEEP_S - (now - self._last_sweep))
            if self._heartbeat is not None:
                sleep = min(sleep, self._heartbeat.due_in())
            if self.notify and self._waitset is not None:
                fired = self._wait_events(sleep)
            elif self.notify:
                # Nothing to be woken by (a publisher-only process): sleep until due.
                self._sleep(sleep)
            else:
                self._sleep(min(sleep, self.poll_interval_s))
                fired = [s for s in self._subscribers if s.has_samples()]
            if fired:
                return fired
        return []

    def _wait_events(self, sleep: float) -> list:
        ids, result = self._waitset.wait_and_process_with_timeout(
            iox2.Duration.from_secs_f64(max(sleep, 0.0))
        )
        # An Interrupt is any signal (a SIGCHLD); a SIGINT/SIGTERM behind it is reported by
        # the next wait as a TerminationRequest.
        if result == iox2.WaitSetRunResult.TerminationRequest:
            self.terminated = True
            return []
        fired = []
        for _guard, aid, sub in self._attached:
            if any(aid == i for i in ids):
                # Level-triggered: consume the notifications or it wakes at once again.
                sub.listener.try_wait()
                fired.append(sub)
        return [s for s in fired if s.has_samples()]

    def _sleep(self, seconds: float) -> None:
        try:
            self._node.wait(iox2.Duration.from_secs_f64(seconds))
        except Exception as e:
            if "TerminationRequest" in f"{type(e).__name__} {e}":
                self.terminated = True

    def close(self) -> None:
        """Sends the last heartbeat (state Stopping) and releases every port and the node."""
        if self._heartbeat is not None:
            try:
                self._heartbeat.set_state(msgs.RoleState.STOPPING)
            except Exception:
                pass
        self._attached.clear()
        for s in self._subscribers:
            if s.listener is not None:
                s.listener.delete()
            s._subscriber.delete()
        for p in self._publishers:
            if p._notifier is not None:
                p._notifier.delete()
            p._publisher.delete()
        if self._heartbeat is not None:
            hp = self._heartbeat._publisher
            if hp._notifier is not None:
                hp._notifier.delete()
            hp._publisher.delete()
        self._subscribers.clear()
        self._publishers.clear()
        self._heartbeat = None
        self._waitset = None
        self._node = None

    def __enter__(self) -> "Station":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
