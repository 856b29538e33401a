#!/usr/bin/env python3
"""Opens a bag directory with two third-party readers and decodes every message of every
topic, custom types from the embedded schemas alone.

Usage: read_bag.py BAG_DIR  ->  prints one JSON line:
  {"rosbags": {topic: count}, "mcap_ros2": {topic: count}, "sample": {topic: {field: value}}}
Exits non-zero (with the reader's error) when either reader fails.
"""
import json
import sys
from pathlib import Path

from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader


def main():
    bag = Path(sys.argv[1])
    out = {"rosbags": {}, "mcap_ros2": {}, "sample": {}}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out["rosbags"][conn.topic] = out["rosbags"].get(conn.topic, 0) + 1
            if conn.topic not in out["sample"]:
                fields = {k: getattr(msg, k) for k in msg.__dataclass_fields__ if isinstance(getattr(msg, k), (int, float, str))}
                out["sample"][conn.topic] = fields
    mcap_file = next(bag.glob("*.mcap"))
    for m in read_ros2_messages(str(mcap_file)):
        _ = m.ros_msg  # decoded from the schema
        out["mcap_ros2"][m.channel.topic] = out["mcap_ros2"].get(m.channel.topic, 0) + 1
    print(json.dumps(out))


if __name__ == "__main__":
    main()
