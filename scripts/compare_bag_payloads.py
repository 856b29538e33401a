"""Compares two bags sample by sample: per topic, the CDR payload of each header stamp
(the first arrival of a stamp; resent steps repeat it) in bag A against bag B.

Usage: .ros2_env/venv/bin/python scripts/compare_bag_payloads.py BAG_DIR_A BAG_DIR_B
(`sh scripts/setup_ros2_env.sh` makes the venv). Exit code 1 if any topic differs.
Every brake topic starts with a `builtin_interfaces/Time` stamp right after the 4-byte CDR
encapsulation header (`std_msgs/Header` first, or `/clock` itself), which is the key.
"""
import glob
import sys

from mcap.reader import make_reader


def payloads_by_stamp(bag_dir):
    topics = {}
    for path in sorted(glob.glob(f"{bag_dir}/*.mcap")):
        with open(path, "rb") as f:
            for _schema, channel, message in make_reader(f).iter_messages():
                topics.setdefault(channel.topic, {}).setdefault(message.data[4:12], message.data)
    return topics


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    a, b = payloads_by_stamp(sys.argv[1]), payloads_by_stamp(sys.argv[2])
    differ = False
    for topic in sorted(set(a) | set(b)):
        ta, tb = a.get(topic, {}), b.get(topic, {})
        common = set(ta) & set(tb)
        same = sum(1 for k in common if ta[k] == tb[k])
        ok = len(ta) == len(tb) == len(common) == same
        differ |= not ok
        print(f"{topic}: {len(ta)} / {len(tb)} stamps, {same} identical payloads{'' if ok else '  DIFFERENT'}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
