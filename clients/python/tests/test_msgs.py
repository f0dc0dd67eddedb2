"""The ctypes layouts against the schema `srs schema --json` prints (clients/schema/srs-schema.json,
checked against a fresh generation from the Rust types by shared/schema/tests/generated.rs)."""

import ctypes
import json
import pathlib
import unittest

from srs_station import msgs

SCHEMA = pathlib.Path(__file__).resolve().parents[2] / "schema/srs-schema.json"


class Layouts(unittest.TestCase):
    def test_every_payload_has_the_rust_layout_and_type_name(self):
        schema = json.loads(SCHEMA.read_text())
        types = {t["name"]: t for t in schema["types"]}
        payloads = {t.payload.__name__ for t in msgs.TOPICS.values()} | {"Header"}
        self.assertEqual(len(payloads), 10)
        for name in sorted(payloads):
            with self.subTest(name):
                self.assertIn(name, types, f"{name} is not in {SCHEMA}")
                cls, rust = getattr(msgs, name), types[name]
                self.assertEqual(ctypes.sizeof(cls), rust["size"])
                self.assertEqual(ctypes.alignment(cls), rust["align"])
                self.assertEqual(cls.type_name(), rust["type_name"])
                offsets = [(n, getattr(cls, n).offset) for n, _ in cls._fields_]
                self.assertEqual(offsets, [(f["name"], f["offset"]) for f in rust["fields"]])
        for topic in schema["topics"]:
            info = msgs.TOPICS[topic["topic"]]
            self.assertEqual(info.qos._asdict(), topic["qos"])
            self.assertEqual(info.payload.type_name(), topic["type_name"])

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
