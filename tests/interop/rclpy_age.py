"""rclpy (Fast DDS) as the bogie software's state reader for the train_scale bench: it
subscribes every unit's `brake_state` (reliable, volatile, keep-last 10: rclpy's default,
as a vehicle application would) and, over a window, takes each sample's age, its receipt
on the wall clock minus its header stamp (the units stamp with the wall clock).

Usage: python tests/interop/rclpy_age.py NAMESPACES_FILE WARMUP_S WINDOW_S
(NAMESPACES_FILE: one unit namespace per line). Prints one JSON line: samples, units
heard, ages p50 and p99 [ms], and the gaps in each unit's header stamps longer than three
publish periods (lost or late samples as rclpy sees them), then ALL OK.
"""
import json
import sys
import time

import rclpy
from brake_msgs.msg import BrakeState

from probe import spin_for


def main():
    with open(sys.argv[1]) as f:
        namespaces = [l.strip() for l in f if l.strip()]
    warmup, window = float(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("bogie_state_reader", namespace="/train")
    ages, stamps = [], {ns: [] for ns in namespaces}
    measuring = [False]

    def on_state(m, ns):
        if not measuring[0]:
            return
        now = time.time_ns()
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        ages.append((now - stamp) * 1e-6)
        stamps[ns].append(stamp)

    for ns in namespaces:
        node.create_subscription(BrakeState, f"{ns}/brake_state",
                                 lambda m, ns=ns: on_state(m, ns), 10)
    spin_for(node, warmup)
    measuring[0] = True
    spin_for(node, window)
    ages.sort()

    def pct(p):
        return ages[min(len(ages) - 1, max(0, int(p * len(ages) + 0.5) - 1))] if ages else None

    gaps = 0
    for s in stamps.values():
        s.sort()
        gaps += sum(1 for a, b in zip(s, s[1:]) if b - a > 30_000_000)
    print(json.dumps({
        "samples": len(ages),
        "units_heard": sum(1 for s in stamps.values() if s),
        "age_p50_ms": pct(0.5),
        "age_p99_ms": pct(0.99),
        "gaps_over_30ms": gaps,
    }))
    print("ALL OK", flush=True)


if __name__ == "__main__":
    main()
