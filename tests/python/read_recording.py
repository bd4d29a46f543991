"""Decode a session recording with the Python `mcap` and `mcap-protobuf-support` packages, the
way a user would, and print what it holds as JSON: message counts per topic, the metadata record
names, and the first and last command's seq and phase."""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

counts = {}
commands = []
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for _schema, channel, _message, decoded in reader.iter_decoded_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/platform_command":
            commands.append((decoded.seq, decoded.phase, list(decoded.actuator_lengths_m)))
    metadata = sorted(m.name for m in reader.iter_metadata())
print(json.dumps({"counts": counts, "metadata": metadata, "first": commands[0], "last": commands[-1]}))
