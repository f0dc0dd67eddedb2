#!/usr/bin/env python3
"""Decodes every message of an MCAP file with the PyPI readers (`mcap`, `mcap-ros2-support`), which
this project did not write, and prints, per topic, every primitive field by dotted path as JSON:
{"srs/0/telemetry": {"header.seq": [7], "angle": [1.5, ...], ...}, ...}."""
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def flatten(obj, prefix, out):
    if isinstance(obj, (int, float)):
        out[prefix] = [obj]
    elif isinstance(obj, (list, tuple)) or type(obj).__name__ == "ndarray":
        items = list(obj)
        if items and not isinstance(items[0], (int, float)):
            for i, item in enumerate(items):
                flatten(item, f"{prefix}[{i}]", out)
        else:
            out[prefix] = [x if isinstance(x, (int, float)) else x.item() for x in items]
    elif isinstance(obj, (bytes, bytearray)):
        out[prefix] = list(obj)
    else:
        for name in obj.__slots__:
            flatten(getattr(obj, name), f"{prefix}.{name}" if prefix else name, out)


def main(path):
    result = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out = {}
            flatten(decoded, "", out)
            result[channel.topic] = out
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
