"""Station ports within one process: QoS-compatible services, header stamping, event wake-ups,
history for a late joiner, the heartbeat, and clear refusals.

The prefix comes from SRS_TEST_PREFIX (tests/python.rs sets it and removes what the prefix
left in shared memory afterwards), else one of this process's own.
"""

import os
import time
import unittest

from srs_station import Station, StationError, msgs, now_ns

PREFIX = os.environ.get("SRS_TEST_PREFIX", f"pyunit_{os.getpid()}_")


class Ports(unittest.TestCase):
    def setUp(self):
        self.station = Station(PREFIX, f"test.{self.id().rsplit('.', 1)[-1]}")

    def tearDown(self):
        self.station.close()

    def test_send_stamps_the_header_and_wakes_the_subscriber(self):
        sub = self.station.subscriber("steering", snake=3)
        pub = self.station.publisher("steering", snake=3)
        m = msgs.Steering()
        m.phi = 0.125
        before = now_ns()
        self.assertEqual(pub.send(m), 1)
        self.assertEqual(pub.send(m, origin_ns=42), 2)
        self.assertEqual(pub.send(m, stamp_ns=7), 3)
        # The caller's message is not changed: each send stamps a copy.
        self.assertEqual((m.header.seq, m.header.origin_ns), (0, 0))
        self.assertEqual(self.station.wait(5.0), [sub])
        got = list(sub.receive())
        self.assertEqual([g.header.seq for g in got], [1, 2, 3])
        self.assertTrue(all(g.header.snake == 3 and g.phi == 0.125 for g in got))
        self.assertGreaterEqual(got[0].header.stamp_ns, before)
        self.assertEqual(got[0].header.origin_ns, got[0].header.stamp_ns)
        self.assertEqual(got[1].header.origin_ns, 42)
        self.assertEqual((got[2].header.stamp_ns, got[2].header.origin_ns), (7, 7))
        self.assertEqual((sub.stats.received, sub.stats.lost, sub.stats.publishers), (3, 0, 1))
        self.assertIsNone(sub.recv())

    def test_a_late_subscriber_gets_the_latched_history(self):
        pub = self.station.publisher("path", snake=1)
        p = msgs.Path()
        p.request_id = 9
        p.status = msgs.PathStatus.OK
        pub.send(p)
        sub = self.station.subscriber("path", snake=1)
        pub.update_connections()
        self.assertEqual(self.station.wait(5.0), [sub])
        self.assertEqual(sub.latest().request_id, 9)

    def test_the_heartbeat_says_who_and_how_far(self):
        hbs = self.station.subscriber("heartbeat")
        hb = self.station.heartbeat("tracker", "python", snake=2)
        hb.report_error("path 3: 1 nodes; a path needs at least 2")
        hb.ready()
        beats = []
        for _ in range(100):
            if len(beats) >= 2:
                break
            self.station.wait(5.0)
            beats += [b for b in hbs.receive() if b.pid == os.getpid()]
        self.assertGreaterEqual(len(beats), 2, "no heartbeats of this process")
        first, second = beats[:2]
        self.assertEqual((first.role.get(), first.implementation.get()), ("tracker", "python"))
        self.assertEqual(first.state, msgs.RoleState.STARTING)
        self.assertEqual(second.state, msgs.RoleState.READY)
        self.assertEqual((second.errors, second.header.snake), (1, 2))
        self.assertIn("needs at least 2", second.last_error.get())

    def test_wait_times_out_without_news(self):
        self.station.subscriber("state", snake=5)
        t0 = time.monotonic()
        self.assertEqual(self.station.wait(0.05), [])
        self.assertGreaterEqual(time.monotonic() - t0, 0.05)

    def test_a_publisher_only_station_sleeps_and_keeps_its_heartbeat(self):
        pub = self.station.publisher("plan_request", snake=6)
        hb = self.station.heartbeat("tool", "python", snake=6)
        t0 = time.monotonic()
        self.assertEqual(self.station.wait(0.05), [])
        self.assertGreaterEqual(time.monotonic() - t0, 0.05)
        # Waiting alone sends the heartbeat on (seq 1 went out at the start).
        give_up = time.monotonic() + 30
        while hb._publisher.seq < 3 and time.monotonic() < give_up:
            self.assertEqual(self.station.wait(0.05), [])
        self.assertGreaterEqual(hb._publisher.seq, 3)
        self.assertEqual(pub.seq, 0)

    def test_poll_mode_sees_samples_without_notifications(self):
        poll = Station(PREFIX, "test.poll", wait="poll", poll_interval_us=1000)
        try:
            sub = poll.subscriber("steering", snake=7)
            pub = poll.publisher("steering", snake=7)
            self.assertIsNone(sub.listener)
            pub.send(msgs.Steering())
            self.assertEqual(poll.wait(5.0), [sub])
            self.assertEqual(sub.latest().header.seq, 1)
        finally:
            poll.close()

    def test_refusals_name_what_was_wrong(self):
        with self.assertRaisesRegex(ValueError, "unknown topic 'stat'; known topics: telemetry"):
            self.station.subscriber("stat")
        with self.assertRaisesRegex(ValueError, "prefix '../x'"):
            Station("../x")
        pub = self.station.publisher("steering", snake=4)
        with self.assertRaisesRegex(TypeError, "steering carries Steering, not Path"):
            pub.send(msgs.Path())
        # The topic's QoS allows two publishers (a swap's successor while the old one drains).
        self.station.publisher("steering", snake=4)
        with self.assertRaisesRegex(StationError, "creating a publisher on srs/4/steering"):
            self.station.publisher("steering", snake=4)


if __name__ == "__main__":
    unittest.main()
