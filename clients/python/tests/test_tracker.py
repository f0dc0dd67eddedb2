"""The Python tracker's algorithm against the Rust tracker's own unit tests
(services/tracker/src/lib.rs): the same inputs give the same outputs."""

import math
import os
import tempfile
import unittest

from srs_station import msgs
from srs_station.tracker import Tracker, TrackerConfig, TrackerError, parse_args, read_config


def straight_path(n: int, request_id: int = 7) -> msgs.Path:
    p = msgs.Path()
    p.request_id = request_id
    p.status = msgs.PathStatus.OK
    p.n_nodes = n
    for i in range(n):
        p.nodes[i].pose.x = 0.12 * i
        p.nodes[i].t = float(i)
    return p


class Eq7(unittest.TestCase):
    def test_steers_toward_the_waypoint(self):
        tr = Tracker(TrackerConfig())
        tr.set_path(straight_path(10))
        # Below the path, heading along it: the waypoint is to the left → positive φ.
        o = tr.update(0.0, -0.02, 0.0, 0.0)
        self.assertAlmostEqual(o.phi, math.atan2(0.02, 0.12), delta=1e-12)
        self.assertEqual(o.waypoint, 1)
        self.assertAlmostEqual(o.cross_track, 0.02, delta=1e-12)
        # Facing away: clamped to the calibrated range.
        self.assertEqual(tr.update(0.0, -0.05, -2.0, 0.1).phi, 0.3)

    def test_advances_and_finishes(self):
        tr = Tracker(TrackerConfig())
        tr.set_path(straight_path(5))
        for k in range(100):
            o = tr.update(0.01 * k, 0.0, 0.0, k * 0.1)
            if o.status == msgs.TrackStatus.DONE:
                break
        self.assertEqual((o.status, o.waypoint), (msgs.TrackStatus.DONE, 4))
        # The same path again does not restart.
        self.assertFalse(tr.set_path(straight_path(5)))

    def test_rate_limit_slows_phi(self):
        tr = Tracker(TrackerConfig(phi_rate_limit=0.5))
        tr.set_path(straight_path(10))
        tr.update(0.0, 0.0, 0.0, 0.0)
        self.assertAlmostEqual(tr.update(0.0, 0.0, -1.0, 0.1).phi, 0.05, delta=1e-12)

    def test_bad_input_is_named(self):
        tr = Tracker(TrackerConfig())
        failed = msgs.Path()
        failed.request_id = 3
        failed.status = msgs.PathStatus.FAILED
        failed.reason.set("goal inside obstacle 1")
        with self.assertRaisesRegex(TrackerError, "goal inside obstacle 1"):
            tr.set_path(failed)
        with self.assertRaisesRegex(TrackerError, "1 nodes; a path needs at least 2"):
            tr.set_path(straight_path(1, request_id=4))
        with self.assertRaisesRegex(TrackerError, "not finite"):
            tr.update(math.nan, 0.0, 0.0, 0.0)
        self.assertEqual(tr.update(0.0, 0.0, 0.0, 0.0).status, msgs.TrackStatus.IDLE)
        with self.assertRaisesRegex(TrackerError, "tracker.proximity: 0.0 must be > 0 m"):
            Tracker(TrackerConfig(proximity=0.0))

    def test_far_off_the_path_fails(self):
        tr = Tracker(TrackerConfig())
        tr.set_path(straight_path(10))
        self.assertEqual(tr.update(0.5, 2.0, 0.0, 0.0).status, msgs.TrackStatus.FAILED)

    def test_phi_is_always_in_range(self):
        tr = Tracker(TrackerConfig(max_cross_track=100.0))
        tr.set_path(straight_path(10))
        for i in range(-50, 51, 7):
            for th in (-10.0, -3.2, -1.0, 0.0, 2.0, 3.15, 9.0):
                o = tr.update(i * 0.1, -i * 0.07, th, 0.0)
                self.assertLessEqual(abs(o.phi), 0.3 + 1e-12)


class Config(unittest.TestCase):
    def write(self, text: str) -> str:
        f = tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False)
        f.write(text)
        f.close()
        self.addCleanup(os.unlink, f.name)
        return f.name

    def test_the_rust_trackers_file_is_read_and_checked(self):
        path = self.write("phi_rate_limit = 0.5\nproximity = 1\n")
        cfg = TrackerConfig.from_toml(read_config(path), path)
        self.assertEqual((cfg.phi_rate_limit, cfg.proximity, cfg.phi_limit), (0.5, 1.0, 0.3))
        with self.assertRaisesRegex(TrackerError, "unknown field `proximty`"):
            TrackerConfig.from_toml("proximty = 0.1", "t.toml")
        with self.assertRaisesRegex(TrackerError, "phi_limit = 'a': not a number"):
            TrackerConfig.from_toml("phi_limit = 'a'", "t.toml")
        with self.assertRaisesRegex(TrackerError, "phi_limit: 2.0 must be in"):
            TrackerConfig.from_toml("phi_limit = 2", "t.toml")
        with self.assertRaisesRegex(TrackerError, "No such file"):
            read_config(path + ".missing")

    def test_a_symlinked_config_is_refused(self):
        target = self.write("")
        link = target + ".link"
        os.symlink(target, link)
        self.addCleanup(os.unlink, link)
        with self.assertRaisesRegex(TrackerError, "reading tracker config"):
            read_config(link)

    def test_the_common_flags_are_taken_and_unknown_ones_refused(self):
        a = parse_args(["--snake", "3", "--prefix", "p_", "--log-format", "json", "--wait",
                        "poll", "--poll-interval-us", "0", "--clock", "source", "--config", "x"])
        self.assertEqual((a.snake, a.prefix, a.wait, a.clock, a.config), (3, "p_", "poll", "source", "x"))
        with self.assertRaises(SystemExit):
            parse_args(["--frobnicate"])
        with self.assertRaises(SystemExit):
            parse_args(["--prefix", "../etc"])


if __name__ == "__main__":
    unittest.main()
