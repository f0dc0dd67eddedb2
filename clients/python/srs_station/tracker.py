"""The tracker role in Python: waypoint tracking by the paper's Eq. 7, path + state in,
steering out, a port of the Rust tracker (services/tracker/src/lib.rs, shell/src/main.rs).

    φ = wrap(atan2(y_w − y, x_w − x) − θ), clamped to [−phi_limit, phi_limit]

Each node of the planned path is a waypoint; the tracker steers at the current one and moves to
the next once the centroid is within the proximity of it or has passed it (the line through the
waypoint perpendicular to the path), and finishes at the last. Run by the supervisor as the
tracker's `python` alternative (deploy/pipelines/navigate.toml), or by hand:

    python -m srs_station.tracker --prefix srs_ [--config tracker.toml]

It takes the Rust tracker's config file and the flags every role takes (`CommonArgs`). Not
ported: the warm-restart checkpoint; a restarted or swapped-in Python tracker takes the path
from the path topic's history and skips the waypoints the snake has passed.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import stat
import sys
import tomllib
from dataclasses import dataclass, fields
from typing import Optional

from . import msgs
from .station import Station, StationError, validate_prefix

log = logging.getLogger("srs_station.tracker")

_MAX_CONFIG_BYTES = 1 << 20


class TrackerError(Exception):
    pass


@dataclass
class TrackerConfig:
    """As `TrackerConfig` of the Rust tracker, with its defaults."""

    proximity: float = 0.06
    final_proximity: float = 0.03
    phi_limit: float = 0.3
    phi_rate_limit: Optional[float] = None
    advance_when_passed: bool = True
    max_cross_track: float = 1.0

    @classmethod
    def from_toml(cls, text: str, source: str) -> "TrackerConfig":
        try:
            table = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise TrackerError(f"parsing tracker config {source}: {e}") from None
        known = {f.name for f in fields(cls)}
        cfg = cls()
        for key, value in table.items():
            if key not in known:
                raise TrackerError(
                    f"parsing tracker config {source}: unknown field `{key}`, expected one of "
                    + ", ".join(f"`{k}`" for k in sorted(known))
                )
            if key == "advance_when_passed":
                if not isinstance(value, bool):
                    raise TrackerError(f"tracker config {source}: {key} = {value!r}: not a bool")
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TrackerError(f"tracker config {source}: {key} = {value!r}: not a number")
            else:
                value = float(value)
            setattr(cfg, key, value)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        def bad(field: str, value: float, why: str) -> TrackerError:
            return TrackerError(f"tracker.{field}: {value} {why}")

        if not (math.isfinite(self.proximity) and self.proximity > 0):
            raise bad("proximity", self.proximity, "must be > 0 m")
        if not (math.isfinite(self.final_proximity) and self.final_proximity > 0):
            raise bad("final_proximity", self.final_proximity, "must be > 0 m")
        if not (math.isfinite(self.phi_limit) and 0 < self.phi_limit <= 1):
            raise bad("phi_limit", self.phi_limit, "must be in (0, 1]")
        r = self.phi_rate_limit
        if r is not None and not (math.isfinite(r) and r > 0):
            raise bad("phi_rate_limit", r, "must be > 0 per second")
        if not (math.isfinite(self.max_cross_track) and self.max_cross_track > 0):
            raise bad("max_cross_track", self.max_cross_track, "must be > 0 m")


def wrap_angle(a: float) -> float:
    """Into (−π, π], as srs_geom::wrap_angle."""
    w = math.remainder(a, 2 * math.pi)
    return math.pi if w == -math.pi else w


@dataclass
class Output:
    phi: float
    waypoint: int
    cross_track: float
    status: msgs.TrackStatus


class Tracker:
    """The state machine of the Rust `Tracker`: messages in, output out, no IPC."""

    def __init__(self, cfg: TrackerConfig) -> None:
        cfg.validate()
        self.cfg = cfg
        self.nodes: list = []  # (x, y, theta) of each waypoint
        self.request_id = 0
        self.current = 0
        self.status = msgs.TrackStatus.IDLE
        self.phi = 0.0
        self.last_t: Optional[float] = None

    def follows(self, path: msgs.Path) -> bool:
        """Whether `path` is the path being tracked (same request and waypoints, to 1 nm)."""
        if path.request_id != self.request_id or path.n_nodes != len(self.nodes):
            return False
        return all(
            abs(path.nodes[i].pose.x - x) <= 1e-9
            and abs(path.nodes[i].pose.y - y) <= 1e-9
            and abs(path.nodes[i].pose.theta - t) <= 1e-9
            for i, (x, y, t) in enumerate(self.nodes)
        )

    def set_path(self, path: msgs.Path) -> bool:
        """Takes a planned path; the same request again is ignored. True if taken."""
        ok = path.status == msgs.PathStatus.OK
        if path.request_id == self.request_id and self.nodes and (self.follows(path) or not ok):
            return False
        if not ok:
            status = msgs.PathStatus(path.status).name.capitalize() if path.status <= 2 else path.status
            raise TrackerError(
                f"path {path.request_id}: not a planned path (status {status}): {path.reason.get()}"
            )
        n = min(path.n_nodes, msgs.MAX_PATH_NODES)
        if n < 2:
            raise TrackerError(f"path {path.request_id}: {n} nodes; a path needs at least 2")
        nodes = [(path.nodes[i].pose.x, path.nodes[i].pose.y, path.nodes[i].pose.theta) for i in range(n)]
        for i, p in enumerate(nodes):
            if not all(math.isfinite(v) for v in p):
                raise TrackerError(f"path {path.request_id}: node {i} has a non-finite pose")
        self.nodes = nodes
        self.request_id = path.request_id
        # Node 0 is the start pose: steer at node 1 first.
        self.current = 1
        self.status = msgs.TrackStatus.TRACKING
        return True

    def cross_track(self, x: float, y: float) -> float:
        """Distance from the centroid to the path polyline, m."""
        best = math.inf
        for (ax, ay, _), (bx, by, _) in zip(self.nodes, self.nodes[1:]):
            dx, dy = bx - ax, by - ay
            len2 = dx * dx + dy * dy
            s = min(max(((x - ax) * dx + (y - ay) * dy) / len2, 0.0), 1.0) if len2 > 0 else 0.0
            best = min(best, math.hypot(x - ax - s * dx, y - ay - s * dy))
        return best

    def _reached(self, i: int, x: float, y: float) -> bool:
        wx, wy, _ = self.nodes[i]
        last = i + 1 == len(self.nodes)
        proximity = self.cfg.final_proximity if last else self.cfg.proximity
        if math.hypot(x - wx, y - wy) <= proximity:
            return True
        if not self.cfg.advance_when_passed:
            return False
        # Past the line through w perpendicular to the path's direction there.
        px, py, _ = self.nodes[i - 1]
        return (x - wx) * (wx - px) + (y - wy) * (wy - py) > 0

    def update(self, x: float, y: float, theta: float, t: float) -> Output:
        """One tracking step at time `t` (s) from the centroid pose."""
        if not all(math.isfinite(v) for v in (x, y, theta, t)):
            raise TrackerError(f"pose ({x}, {y}, {theta}) is not finite")
        dt = 0.0 if self.last_t is None else max(t - self.last_t, 0.0)
        self.last_t = t
        if self.status != msgs.TrackStatus.TRACKING:
            return Output(0.0, self.current, math.nan, self.status)
        while self.current < len(self.nodes) and self._reached(self.current, x, y):
            self.current += 1
        cross = self.cross_track(x, y)
        if self.current >= len(self.nodes):
            self.current = len(self.nodes) - 1
            self.status = msgs.TrackStatus.DONE
            self.phi = 0.0
            return Output(0.0, self.current, cross, self.status)
        if cross > self.cfg.max_cross_track:
            self.status = msgs.TrackStatus.FAILED
            self.phi = 0.0
            return Output(0.0, self.current, cross, self.status)
        wx, wy, _ = self.nodes[self.current]
        # Eq. 7.
        lim = self.cfg.phi_limit
        target = min(max(wrap_angle(math.atan2(wy - y, wx - x) - theta), -lim), lim)
        rate = self.cfg.phi_rate_limit
        if rate is not None and dt > 0:
            self.phi += min(max(target - self.phi, -rate * dt), rate * dt)
        else:
            self.phi = target
        return Output(self.phi, self.current, cross, self.status)


def read_config(path: str) -> str:
    """The config file's text: a regular file (not through a symlink) of at most 1 MiB."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as e:
        raise TrackerError(f"reading tracker config {path}: {e.strerror}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise TrackerError(f"reading tracker config {path}: not a regular file")
        if st.st_size > _MAX_CONFIG_BYTES:
            raise TrackerError(
                f"reading tracker config {path}: {st.st_size} bytes, over the limit of "
                f"{_MAX_CONFIG_BYTES}"
            )
        raw = f.read(_MAX_CONFIG_BYTES + 1)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise TrackerError(f"reading tracker config {path}: not UTF-8: {e}") from None


def _env(name: str, default: str) -> str:
    return os.environ.get(name, default)


def parse_args(argv: list) -> argparse.Namespace:
    """The flags of the Rust tracker: `CommonArgs` (shared/runtime/src/args.rs) and
    `--phi-rate-limit`. An unknown flag is refused (exit 2) naming it."""
    p = argparse.ArgumentParser(
        prog="srs_station.tracker",
        description="SRS tracker in Python: follows the planned path by the steering offset (Eq. 7)",
        allow_abbrev=False,
    )
    p.add_argument("--snake", type=int, default=int(_env("SRS_SNAKE", "0")))
    p.add_argument("--prefix", default=_env("SRS_PREFIX", "srs_"))
    p.add_argument("--config", help="tracker config (TOML, the Rust tracker's format)")
    p.add_argument("--log-format", choices=["text", "json"], default=_env("SRS_LOG_FORMAT", "text"))
    p.add_argument("--wait", choices=["poll", "event"], default=_env("SRS_WAIT", "event"))
    p.add_argument("--poll-interval-us", type=int, default=int(_env("SRS_POLL_INTERVAL_US", "200")))
    p.add_argument("--clock", choices=["monotonic", "source"], default=_env("SRS_CLOCK", "monotonic"))
    p.add_argument("--phi-rate-limit", type=float)
    a = p.parse_args(argv)
    if not 0 <= a.snake <= 0xFFFF:
        p.error(f"--snake {a.snake}: expected 0..=65535")
    if a.poll_interval_us < 0:
        p.error(f"--poll-interval-us {a.poll_interval_us}: must be >= 0")
    try:
        validate_prefix(a.prefix)
    except ValueError as e:
        p.error(f"--prefix: {e}")
    return a


class _JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return json.dumps(
            {"level": record.levelname, "target": record.name, "message": record.getMessage()}
        )


def _init_logging(fmt: str) -> None:
    # The level of RUST_LOG when it is a plain level (what the supervisor's tools set).
    levels = {"error": logging.ERROR, "warn": logging.WARNING, "info": logging.INFO,
              "debug": logging.DEBUG, "trace": logging.DEBUG}
    level = levels.get(os.environ.get("RUST_LOG", "info").strip().lower(), logging.INFO)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(
        _JsonFormatter() if fmt == "json" else logging.Formatter("%(levelname)s %(name)s: %(message)s")
    )
    logging.basicConfig(level=level, handlers=[handler])


def run(a: argparse.Namespace) -> None:
    cfg = TrackerConfig.from_toml(read_config(a.config), a.config) if a.config else TrackerConfig()
    if a.phi_rate_limit is not None:
        cfg.phi_rate_limit = a.phi_rate_limit
        cfg.validate()
    tracker = Tracker(cfg)
    station = Station(
        a.prefix, f"tracker.python.{a.snake}", wait=a.wait, poll_interval_us=a.poll_interval_us
    )
    try:
        hb = station.heartbeat("tracker", "python", a.snake)
        paths = station.subscriber("path", a.snake)
        states = station.subscriber("state", a.snake)
        steering = station.publisher("steering", a.snake)
        hb.ready()
        log.info("ready (snake %d, prefix %s, wait %s)", a.snake, a.prefix, a.wait)
        # The planner re-sends its current answer; a refused one is reported once.
        refused = None
        while not station.terminated:
            station.wait(0.1)
            for p in paths.receive():
                if refused == (p.request_id, p.status):
                    continue
                try:
                    if tracker.set_path(p):
                        log.info("tracking path %d (%d nodes)", p.request_id, p.n_nodes)
                except TrackerError as e:
                    refused = (p.request_id, p.status)
                    hb.report_error(e)
                    log.warning("%s", e)
            for s in states.receive():
                if s.pose_valid == 0:
                    continue
                try:
                    o = tracker.update(s.pose.x, s.pose.y, s.pose.theta, s.header.stamp_ns * 1e-9)
                except TrackerError as e:
                    hb.report_error(e)
                    continue
                m = msgs.Steering()
                m.phi = o.phi
                m.cross_track = o.cross_track if math.isfinite(o.cross_track) else 0.0
                m.request_id = tracker.request_id
                m.waypoint = o.waypoint
                m.n_waypoints = len(tracker.nodes)
                m.status = int(o.status)
                stamp = s.header.stamp_ns if a.clock == "source" else None
                steering.send(m, stamp_ns=stamp, origin_ns=s.header.origin_ns)
        log.info("stopped")
    finally:
        station.close()


def main(argv: Optional[list] = None) -> int:
    a = parse_args(sys.argv[1:] if argv is None else argv)
    _init_logging(a.log_format)
    try:
        run(a)
    except (TrackerError, StationError) as e:
        log.error("%s", e)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
