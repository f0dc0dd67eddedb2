"""The SRS base station from Python: the message contracts (`msgs`), ports with the station's QoS,
header stamping and event wake-ups (`Station`), and Python roles (`srs_station.tracker`)."""

from . import msgs
from .station import Heartbeat, Publisher, Station, StationError, Stats, Subscriber, now_ns

__all__ = ["msgs", "Station", "StationError", "Publisher", "Subscriber", "Heartbeat", "Stats", "now_ns"]
