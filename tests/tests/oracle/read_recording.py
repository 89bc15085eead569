"""Reads a recording of the stack with the MCAP project's own Python readers: `mcap` for the
file, `mcap-ros2-support` for the CDR channels (decoded from their ros2msg schemas alone) and
`mcap-protobuf-support` for the Foxglove channels (/tf, /markers). An independent decoder: it
knows nothing of the Rust code.

usage: read_recording.py FILE.mcap

Prints one JSON object: per topic its schema name, message encoding and message count, and
for the payload channels digests the Rust test computes too (the bits of chosen fields of the
first and last message, sums of sequence numbers).
"""

import json
import struct
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory


def bits(x):
    """The IEEE-754 bits of a float, as the Rust side prints them."""
    return "%016x" % struct.unpack("<Q", struct.pack("<d", x))[0]


def main():
    path = sys.argv[1]
    topics = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[Ros2DecoderFactory(), ProtobufDecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            t = topics.setdefault(
                channel.topic,
                {
                    "schema": schema.name if schema else "",
                    "encoding": channel.message_encoding,
                    "messages": 0,
                    "seq_sum": 0,
                    "first": None,
                    "last": None,
                },
            )
            t["messages"] += 1
            digest = None
            if channel.topic == "/robot_state":
                digest = {
                    "seq": decoded.header.seq,
                    "time_s": bits(decoded.time_s),
                    "leg_q_rad": [bits(v) for v in decoded.leg_q_rad],
                    "tcp_position_m": [bits(v) for v in decoded.tcp_position_m],
                    "flags": decoded.flags,
                }
            elif channel.topic == "/command":
                digest = {
                    "seq": decoded.header.seq,
                    "answers_state_seq": decoded.answers_state_seq,
                    "qdd": [bits(v) for v in decoded.qdd],
                    "arm_q_rad": [bits(v) for v in decoded.arm_q_rad],
                    "mode": decoded.mode,
                }
            elif channel.topic == "/planner_status":
                digest = {
                    "seq": decoded.header.seq,
                    "ee_desired_m": [bits(v) for v in decoded.ee_desired_m],
                    "solved_cycles": decoded.solved_cycles,
                }
            elif channel.topic == "/task":
                digest = {
                    "seq": decoded.header.seq,
                    "task_id": decoded.task_id,
                    "target_m": [bits(v) for v in decoded.target_m],
                    "kind": decoded.kind,
                }
            elif channel.topic == "/robot_description":
                digest = {"seq": 0, "chars": len(decoded.data.encode("utf-8"))}
            elif channel.topic == "/tf":
                digest = {"seq": 0, "transforms": len(decoded.transforms)}
            elif channel.topic == "/markers":
                digest = {"seq": 0, "entities": len(decoded.entities)}
            elif channel.topic == "/recorder/gap":
                digest = {"seq": 0, "missing": decoded.missing}
            if digest is not None:
                t["seq_sum"] += digest["seq"]
                if t["first"] is None:
                    t["first"] = digest
                t["last"] = digest
    json.dump(topics, sys.stdout, sort_keys=True)


if __name__ == "__main__":
    main()
