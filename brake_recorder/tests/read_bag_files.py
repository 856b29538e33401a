#!/usr/bin/env python3
"""Opens a bag directory (one or many split files) with rosbags and with
mcap-ros2-support and decodes every message of every topic, custom types from the
embedded schemas alone.

Usage: read_bag_files.py BAG_DIR  ->  one JSON line:
  {"rosbags": {topic: count}, "mcap_ros2": {topic: count},
   "log_times": {topic: [first, last]}, "stamps": {topic: [stamp_ns, ...]} (supporting_force only)}
Exits non-zero (with the reader's error) when either reader fails.
"""
import json
import sys
from pathlib import Path

from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader


def main():
    bag = Path(sys.argv[1])
    out = {"rosbags": {}, "mcap_ros2": {}, "log_times": {}, "stamps": {}}
    with AnyReader([bag]) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out["rosbags"][conn.topic] = out["rosbags"].get(conn.topic, 0) + 1
            lt = out["log_times"].setdefault(conn.topic, [t, t])
            lt[0], lt[1] = min(lt[0], t), max(lt[1], t)
            if conn.topic.endswith("/supporting_force"):
                s = msg.header.stamp
                out["stamps"].setdefault(conn.topic, []).append(s.sec * 1_000_000_000 + s.nanosec)
    for f in sorted(bag.glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[-1])):
        for m in read_ros2_messages(str(f)):
            _ = m.ros_msg  # decoded from the schema
            out["mcap_ros2"][m.channel.topic] = out["mcap_ros2"].get(m.channel.topic, 0) + 1
    print(json.dumps(out))


if __name__ == "__main__":
    main()
