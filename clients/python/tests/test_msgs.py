"""The ctypes layouts against the Rust ones pinned in shared/msgs/src/tests.rs."""

import ctypes
import pathlib
import re
import unittest

from srs_station import msgs

PINNED = pathlib.Path(__file__).resolve().parents[3] / "shared/msgs/src/tests.rs"


def pinned() -> dict:
    """`("Name", size, align, "type name")` rows of `layouts_are_pinned`."""
    text = PINNED.read_text()
    table = text.split("let pinned", 1)[1].split("];", 1)[0]
    rows = re.findall(r'\("(\w+)",\s*(\d+),\s*(\d+),\s*"([^"]+)"\)', table)
    return {name: (int(size), int(align), tn) for name, size, align, tn in rows}


class Layouts(unittest.TestCase):
    def test_every_payload_has_the_rust_size_alignment_and_type_name(self):
        rust = pinned()
        payloads = {t.payload.__name__ for t in msgs.TOPICS.values()} | {"Header"}
        self.assertEqual(len(payloads), 10)
        for name in sorted(payloads):
            with self.subTest(name):
                self.assertIn(name, rust, f"{name} is not pinned in {PINNED}")
                cls = getattr(msgs, name)
                size, align, type_name = rust[name]
                self.assertEqual(ctypes.sizeof(cls), size)
                self.assertEqual(ctypes.alignment(cls), align)
                self.assertEqual(cls.type_name(), type_name)

    def test_topics_and_names(self):
        self.assertEqual(msgs.service_name("state", 0), "srs/0/state")
        self.assertEqual(msgs.service_name("heartbeat", 3), "srs/heartbeat")
        self.assertEqual(msgs.event_name("path", 2), "srs/2/path/event")
        self.assertEqual(msgs.TOPICS["path"].qos.history, 1)
        self.assertEqual(msgs.TOPICS["heartbeat"].qos.max_publishers, 64)

    def test_fixed_str_round_trips_and_refuses_overflow(self):
        s = msgs.FixedStr30()
        s.set("tracker")
        self.assertEqual((s.get(), s.len), ("tracker", 7))
        s.set("é" * 15)
        self.assertEqual(s.get(), "é" * 15)
        with self.assertRaises(ValueError):
            s.set("x" * 31)
        # A foreign writer's cut character reads as the valid prefix.
        s.len = 3
        self.assertEqual(s.get(), "é")


if __name__ == "__main__":
    unittest.main()
