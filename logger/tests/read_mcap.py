#!/usr/bin/env python3
"""Reads a pneuma-logger MCAP file with the official python `mcap` reader and prints, as JSON,
what the Rust test checks: message counts per topic, schema encodings, the state cycles'
first/last/gaps and a few fields of the first and last state samples.

usage: read_mcap.py FILE.mcap AXIS
"""
import json
import sys

from mcap.reader import make_reader


def main() -> int:
    path, axis = sys.argv[1], sys.argv[2]
    state_topic = f"/pneuma/{axis}/state"
    counts, encodings = {}, {}
    cycles, first, last = [], None, None
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            encodings[channel.topic] = [schema.encoding, channel.message_encoding, schema.name]
            if channel.topic == state_topic:
                sample = json.loads(message.data)
                cycles.append(sample["cycle"])
                if first is None:
                    first = sample
                last = sample
    gaps = sum(1 for a, b in zip(cycles, cycles[1:]) if b != a + 1)
    fields = ["cycle", "y", "y_d", "p1", "p2", "u", "q_hat", "machine_state", "t_s"]
    print(json.dumps({
        "has_summary": summary is not None,
        "counts": counts,
        "encodings": encodings,
        "state_first_cycle": cycles[0] if cycles else None,
        "state_last_cycle": cycles[-1] if cycles else None,
        "state_gaps": gaps,
        "first": {k: first[k] for k in fields} if first else None,
        "last": {k: last[k] for k in fields} if last else None,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
