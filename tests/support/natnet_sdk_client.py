#!/usr/bin/env python3
"""OptiTrack's own NatNet SDK Python sample client (PyPI natnetsdk 4.1.1, its NatNetClient
class) against a NatNet server such as `srs-sim --natnet`: the independent peer of the interop
test tests/natnet_sdk.rs, which runs it with the venv's python (clients/python/venv.sh).

    natnet_sdk_client.py --frames N JOB [JOB ...]
    JOB = unicast:X.Y:SERVER:COMMAND_PORT
        | multicast:X.Y:SERVER:COMMAND_PORT:GROUP:DATA_PORT

Every job is one NatNetClient, all running at once. A unicast client does what a user of the
sample does: run() (its NAT_CONNECT asks for 4.1), and for another X.Y the sample's own
set_nat_net_version(X, Y), i.e. the `Bitstream,X.Y` command; a multicast client decodes the
version the server announces, as the sample does (it cannot switch in multicast). Then it
requests the model definitions and decodes N frames (waiting 30 s at most). One JSON object goes to stdout:
per client the announced version, the Bitstream reply, the model as decoded (names, ids), frames
decoded and refused, decode errors, and the last decoded frames' markers, for the test to check.

Where the sample is used other than as shipped (site-packages is never edited; a subclass
overrides its name-mangled methods):
- Multicast data socket: the sample joins the group, then binds (local address, data port). On
  Linux a socket bound to a unicast address never receives datagrams sent to a group, so the
  sample would see no frame; the subclass binds (group, data port) instead, with the sample's
  SO_REUSEADDR and membership. This is the one change the sample needs to work on Linux.
- NatNet 4.0 frames: the sample reads the two precision-timestamp words at the end of a frame
  when `major >= 4`, though its own comment says "Version 4.1 and later", and OptiTrack's C++
  PacketClient reads them only for 4.1 and later (`major == 4 && minor > 0 || major > 4`), as
  the `natnet` crate the station decodes with does. So as shipped the sample reads 8 bytes too
  many of every 4.0 frame and fails on its last field (struct.error); the subclass decodes the
  4.0 frame suffix by the 4.1-and-later rule (as 3.x's: timestamps, no precision timestamp).
- Decoder exceptions: the sample's receive threads end at the first exception a decoder raises
  (struct.error, UnicodeDecodeError), silently. The subclass catches and counts them per
  datagram, so a bad datagram is reported rather than ending the client.
- Results: the sample's decoders keep what they decode to themselves (they only print). The
  subclass wraps its two unpack methods to keep their results and checks that they consumed
  the whole datagram: a frame's last 4 bytes are the end-of-data tag (0) that Motive sends and
  the sample leaves unread, so a frame is whole when exactly those 4 zero bytes are left. The
  sample's prints go to /dev/null, so stdout is only the JSON.
- Shutdown: closing a socket does not wake a thread blocked in recvfrom on Linux; the subclass
  shuts the sockets down first.
- NAT_CONNECT is resent until NAT_SERVERINFO answers (the sample sends it once; the server may
  still be starting).
"""

import argparse
import collections
import importlib.metadata
import json
import os
import socket
import sys
import threading
import time

from natnetsdk.NatNetClient import NatNetClient

NAT_SERVERINFO = 1
NAT_RESPONSE = 3
NAT_MODELDEF = 5
NAT_FRAMEOFDATA = 7
SAMPLES = 40
MAX_ERRORS = 5


def text(b):
    """A name as the sample decoded it: bytes (strict UTF-8, or the error counts) or str."""
    if isinstance(b, (bytes, bytearray, memoryview)):
        return bytes(b).decode("utf-8")
    return str(b)


class Probe(NatNetClient):
    def __init__(self, job):
        super().__init__()
        self.job = job
        self.set_print_level(0)
        self.mode = job["mode"]
        self.want = job["version"]
        self.server_ip_address = job["server"]
        self.local_ip_address = "127.0.0.1"
        self.command_port = job["command_port"]
        self.use_multicast = self.mode == "multicast"
        if self.use_multicast:
            self.multicast_address = job["group"]
            self.data_port = job["data_port"]
        self.lock = threading.Lock()
        self.local = threading.local()
        self.server_info = threading.Event()
        self.model_seen = threading.Event()
        self.bitstream_reply = None
        self.model = None
        self.frames_ok = 0
        self.frames_bad = 0
        self.frames_before = 0
        self.errors = []
        self.samples = collections.deque(maxlen=SAMPLES)

    # -- the one Linux change: where the multicast data socket is bound
    def _NatNetClient__create_data_socket(self, port):
        if not self.use_multicast:
            return NatNetClient._NatNetClient__create_data_socket(self, port)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, 0)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.setsockopt(
            socket.IPPROTO_IP,
            socket.IP_ADD_MEMBERSHIP,
            socket.inet_aton(self.multicast_address) + socket.inet_aton(self.local_ip_address),
        )
        s.bind((self.multicast_address, port))
        return s

    def switch_needed(self):
        return not self.use_multicast and self.want != (4, 1)

    def ready(self):
        """Frames processed now are in the version wanted, as far as the stream goes: the
        server has answered (and, if asked, switched), and the sample decodes that version."""
        if not self.server_info.is_set():
            return False
        if self.switch_needed() and self.bitstream_reply is None:
            return False
        return (self.get_major(), self.get_minor()) == self.want

    def error(self, what):
        with self.lock:
            if len(self.errors) < MAX_ERRORS:
                self.errors.append(what)

    def _NatNetClient__process_message(self, data, print_level=0):
        mid = int.from_bytes(data[0:2], byteorder="little", signed=True)
        self.local.ready = self.ready()
        if mid == NAT_RESPONSE and len(data) == 8 and self.bitstream_reply is None:
            self.bitstream_reply = int.from_bytes(data[4:8], byteorder="little", signed=True)
        try:
            r = NatNetClient._NatNetClient__process_message(self, data, print_level)
        except Exception as e:  # the sample's decoders raise struct.error, UnicodeDecodeError
            with self.lock:
                if mid == NAT_FRAMEOFDATA:
                    if self.local.ready:
                        self.frames_bad += 1
                    else:
                        self.frames_before += 1
            if mid != NAT_FRAMEOFDATA or self.local.ready:
                self.error("message %d: %s: %s" % (mid, type(e).__name__, e))
            return mid
        if mid == NAT_SERVERINFO:
            self.server_info.set()
        return r

    def _NatNetClient__unpack_data_descriptions(self, data, packet_size, major, minor):
        r = NatNetClient._NatNetClient__unpack_data_descriptions(self, data, packet_size, major, minor)
        if not isinstance(r, tuple):  # the sample's "PACKET DECODE STOPPED": a bare offset
            self.error("MODELDEF: unknown data set type after %d bytes" % r)
            return r
        offset, descs = r
        if self.local.ready:
            self.model = {
                "decoded_as": [major, minor],
                "exact": offset == len(data),
                "marker_sets": [
                    [text(ms.marker_set_name), [text(n) for n in ms.marker_names_list]]
                    for ms in descs.marker_set_list
                ],
                "rigid_bodies": [
                    [text(rb.sz_name), rb.id_num, [text(m.marker_name) for m in rb.rb_marker_list]]
                    for rb in descs.rigid_body_list
                ],
            }
            if not self.model["exact"]:
                self.error("MODELDEF: decoded %d of %d bytes" % (offset, len(data)))
            self.model_seen.set()
        return r

    def _NatNetClient__unpack_frame_suffix_data(self, data, packet_size, major, minor):
        if (major, minor) == (4, 0):
            major, minor = 3, 1  # the same suffix: no precision timestamp before 4.1
        return NatNetClient._NatNetClient__unpack_frame_suffix_data(self, data, packet_size, major, minor)

    def _NatNetClient__unpack_mocap_data(self, data, packet_size, major, minor):
        offset, mocap = NatNetClient._NatNetClient__unpack_mocap_data(self, data, packet_size, major, minor)
        if not self.local.ready:
            with self.lock:
                self.frames_before += 1
            return offset, mocap
        whole = offset == len(data) - 4 and bytes(data[offset:]) == b"\0\0\0\0"
        if not whole:
            with self.lock:
                self.frames_bad += 1
            self.error("frame: decoded %d of %d bytes" % (offset, len(data)))
            return offset, mocap
        sample = {
            "frame": mocap.prefix_data.frame_number,
            "decoded_as": [major, minor],
            "marker_sets": [
                [text(md.model_name), [list(p) for p in md.marker_pos_list]]
                for md in mocap.marker_set_data.marker_data_list
            ],
            "labeled": [
                [m.id_num, m.param] + list(m.pos)
                for m in mocap.labeled_marker_data.labeled_marker_list
            ],
            "rigid_bodies": [
                [rb.id_num, rb.tracking_valid] + list(rb.pos)
                for rb in mocap.rigid_body_data.rigid_body_list
            ],
        }
        with self.lock:
            self.frames_ok += 1
            self.samples.append(sample)
        return offset, mocap

    def server(self):
        return (self.server_ip_address, self.command_port)

    def stop(self):
        self.stop_threads = True
        for s in (self.command_socket, self.data_socket):
            if s is None:
                continue
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass  # ENOTCONN for an unconnected UDP socket, but the reader is woken
            s.close()
        for t in (self.command_thread, self.data_thread):
            if t is not None:
                t.join(timeout=5)

    def result(self, note):
        with self.lock:
            return {
                "mode": self.mode,
                "want": "%d.%d" % self.want,
                "announced": list(self.get_nat_net_version_server()),
                "application": self.get_application_name(),
                "can_change_bitstream": self.can_change_bitstream_version(),
                "bitstream_reply": self.bitstream_reply,
                "decodes_as": [self.get_major(), self.get_minor()],
                "model": self.model,
                "frames_ok": self.frames_ok,
                "frames_bad": self.frames_bad,
                "frames_before_switch": self.frames_before,
                "errors": list(self.errors),
                "note": note,
                "samples": list(self.samples),
            }


def drive(c, frames, out, i):
    note = ""
    try:
        if not c.run():
            out[i] = c.result("run() failed: no sockets")
            return
        deadline = time.monotonic() + 15
        while not c.server_info.wait(0.5):
            if time.monotonic() > deadline:
                out[i] = c.result("no NAT_SERVERINFO")
                return
            c.send_request(c.command_socket, c.NAT_CONNECT, "", c.server())
        if c.switch_needed():
            # The sample's own call: "Bitstream,X.Y", then its playback commands and 2 s sleep.
            c.set_nat_net_version(*c.want)
        deadline = time.monotonic() + 10
        while not c.model_seen.is_set():
            if time.monotonic() > deadline:
                note = "no NAT_MODELDEF decoded in the wanted version"
                break
            c.send_request(c.command_socket, c.NAT_REQUEST_MODELDEF, "", c.server())
            c.model_seen.wait(0.5)
        deadline = time.monotonic() + 30
        while c.frames_ok < frames and time.monotonic() < deadline:
            time.sleep(0.05)
    except Exception as e:
        note = "%s: %s" % (type(e).__name__, e)
    finally:
        c.stop()
    out[i] = c.result(note)


def parse_job(s):
    p = s.split(":")
    mode = p[0]
    if (mode, len(p)) not in (("unicast", 4), ("multicast", 6)):
        raise SystemExit("bad job %r: unicast:X.Y:SERVER:PORT or multicast:X.Y:SERVER:PORT:GROUP:DATA_PORT" % s)
    major, minor = (int(x) for x in p[1].split("."))
    job = {"mode": mode, "version": (major, minor), "server": p[2], "command_port": int(p[3])}
    if mode == "multicast":
        job["group"], job["data_port"] = p[4], int(p[5])
    return job


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=SAMPLES)
    ap.add_argument("jobs", nargs="+")
    a = ap.parse_args()
    jobs = [parse_job(j) for j in a.jobs]
    real_stdout = sys.stdout
    sys.stdout = open(os.devnull, "w")  # the sample prints every frame
    out = [None] * len(jobs)
    threads = [
        threading.Thread(target=drive, args=(Probe(j), a.frames, out, i)) for i, j in enumerate(jobs)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    real_stdout.write(
        json.dumps({"sdk": "natnetsdk " + importlib.metadata.version("natnetsdk"), "clients": out})
    )
    real_stdout.write("\n")
    real_stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
