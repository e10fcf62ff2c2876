#!/usr/bin/env python3
"""Reads an omnifuzz run.mcap with the reference Python reader and prints what it holds.

    python3 -m venv /tmp/mcap-venv && /tmp/mcap-venv/bin/pip install 'mcap>=1.1' 'zstandard'
    /tmp/mcap-venv/bin/python scripts/check-mcap.py runs/case-a/run.mcap

Prints every channel with its schema, encoding and message count, checks that every
message decodes as JSON and that log times never decrease per channel, and exits non-zero
if any check fails (docs/mcap.md says what to expect).
"""
import json
import sys
from collections import Counter

from mcap.reader import make_reader


def main(path: str) -> int:
    counts, last, bad = Counter(), {}, 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            try:
                json.loads(message.data)
            except ValueError:
                bad += 1
            if message.log_time < last.get(channel.topic, 0):
                print(f"{channel.topic}: log time went back at sequence {message.sequence}")
                bad += 1
            last[channel.topic] = message.log_time
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas[ch.schema_id]
        print(f"{ch.topic:18} {schema.name:22} {ch.message_encoding}/{schema.encoding:10} {counts[ch.topic]:8} messages")
    stats = summary.statistics
    print(f"{stats.message_count} messages, {stats.chunk_count} chunks, "
          f"{(stats.message_end_time - stats.message_start_time) / 1e9:.3f} s of log time")
    if bad:
        print(f"{bad} bad messages")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
