#!/usr/bin/env python3
"""Reads a replayable pneuma log (docs/replay.md) with the official python `mcap` reader, not
with pneuma's own code, and checks what a replay needs is there as documented: the inputs and
keyframes channels with JSON schemas, one inputs record per recorded state sample with
consecutive sequences, keyframes whose state is hex and whose config is the same TOML as the
file's `pneuma.config` metadata record and `pneumad.toml` attachment (parsed with tomllib).

  replay_log_check.py FILE.mcap...
"""
import json
import sys
import tomllib

from mcap.reader import make_reader


def check(path: str) -> list[str]:
    problems = []
    counts, sequences, states, keyframes, encodings = {}, [], [], [], {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages():
            kind = channel.topic.rsplit("/", 1)[-1]
            counts[kind] = counts.get(kind, 0) + 1
            encodings[kind] = (schema.encoding, channel.message_encoding, schema.name)
            data = json.loads(message.data)
            if kind == "inputs":
                sequences.append(data["sequence"])
                if data["command_count"] > len(data["commands"]):
                    problems.append(f"inputs {data['sequence']}: command_count beyond its slots")
            elif kind == "state":
                states.append(data["cycle"])
            elif kind == "keyframes":
                keyframes.append(data)
        stream.seek(0)
        reader = make_reader(stream)
        metadata = [m for m in reader.iter_metadata() if m.name == "pneuma.config"]
        attachments = [a for a in reader.iter_attachments() if a.name == "pneumad.toml"]
    for kind, name in [("inputs", "pneuma.LoopInput.v1"), ("keyframes", "pneuma.Keyframe.v1")]:
        if encodings.get(kind) != ("jsonschema", "json", name):
            problems.append(f"{kind}: encodings {encodings.get(kind)}")
    if sequences != sorted(sequences) or len(set(sequences)) != len(sequences):
        problems.append("inputs out of order or repeated")
    if sequences and sequences != list(range(sequences[0], sequences[-1] + 1)):
        problems.append("a gap in the inputs")
    if not set(states) <= set(sequences):
        problems.append(f"{len(set(states) - set(sequences))} state samples without an inputs record")
    if not keyframes:
        problems.append("no keyframe")
    for keyframe in keyframes:
        bytes.fromhex(keyframe["state_hex"])
        tomllib.loads(keyframe["config_toml"])
    if len(metadata) != 1 or len(attachments) != 1:
        problems.append(f"{len(metadata)} pneuma.config metadata records, {len(attachments)} pneumad.toml attachments")
    else:
        from_metadata = tomllib.loads(metadata[0].metadata["toml"])
        from_attachment = tomllib.loads(attachments[0].data.decode())
        if from_metadata != from_attachment or from_metadata != tomllib.loads(keyframes[0]["config_toml"]):
            problems.append("the config in the metadata, the attachment and the keyframe differ")
        if "controller" not in from_metadata or "loop" not in from_metadata:
            problems.append("the config lacks [controller] or [loop]")
    print(f"{path}: {counts.get('state', 0)} state, {len(sequences)} inputs, {len(keyframes)} keyframes, "
          f"config {len(metadata)} metadata + {len(attachments)} attachment: {'ok' if not problems else 'FAILED'}")
    return problems


def main() -> int:
    failed = False
    for path in sys.argv[1:]:
        for problem in check(path):
            print(f"  {problem}")
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
