"""rclpy (Fast DDS) as the bogie software beside a train's brake units: one container of
composed units (`brake_unit -p container.cars:=CARS`, the default 2 bogies x 4 discs per
car) is running in real time. The script must

1. see every unit's node (`/car<c>/bogie<b>/disc<d>/brake_unit`) in the ROS graph;
2. command a train brake step: 10 bar of set pressure (314.16 N of F_S) to every unit,
   then, once every unit holds it within 2 %, 50 bar (1570.8 N) to every unit;
3. receive every unit's `brake_state` and see each one hold 50 bar within 2 % over its
   last 10 states.

Usage: python tests/interop/rclpy_train.py CARS. Prints ALL OK and the counts.
"""
import sys
import time

import rclpy
from brake_msgs.msg import BrakeState, ForceDemand

from probe import fail, spin_until

LOW, HIGH = 314.159, 1570.796
RECENT = 10


def main():
    cars = int(sys.argv[1])
    namespaces = [
        f"/car{c}/bogie{b}/disc{d}"
        for c in range(1, cars + 1)
        for b in (1, 2)
        for d in (1, 2, 3, 4)
    ]
    rclpy.init()
    node = rclpy.create_node("bogie_software", namespace="/train")
    start = time.monotonic()

    def graph_has_all():
        have = set(node.get_node_names_and_namespaces())
        return all(("brake_unit", ns) in have for ns in namespaces)

    spin_until(node, graph_has_all, 90, f"all {len(namespaces)} units in the ROS graph", step=0.2)
    seen_graph = time.monotonic() - start
    states = {ns: [] for ns in namespaces}
    pubs = {}
    for ns in namespaces:
        node.create_subscription(BrakeState, f"{ns}/brake_state",
                                 lambda m, ns=ns: states[ns].append(m.supporting_force), 10)
        pubs[ns] = node.create_publisher(ForceDemand, f"{ns}/force_demand", 10)
    spin_until(node, lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 60,
               "every unit to match its force_demand")

    def command(force):
        msg = ForceDemand()
        msg.force = force
        for p in pubs.values():
            p.publish(msg)

    def all_hold(force):
        return all(len(s) >= RECENT and all(abs(f - force) <= 0.02 * force for f in s[-RECENT:])
                   for s in states.values())

    for force in (LOW, HIGH):
        command(force)
        end = time.monotonic() + 60
        last_sent = time.monotonic()
        while not all_hold(force):
            rclpy.spin_once(node, timeout_sec=0.01)
            now = time.monotonic()
            if now - last_sent > 0.5:
                command(force)  # like `ros2 topic pub -r 2`: keep saying it
                last_sent = now
            if now > end:
                off = [ns for ns, s in states.items()
                       if not (len(s) >= RECENT and all(abs(f - force) <= 0.02 * force for f in s[-RECENT:]))]
                fail(f"{len(off)} of {len(namespaces)} units not within 2 % of {force} N after 60 s, "
                     f"e.g. {off[:3]} (last {[states[o][-1:] for o in off[:3]]})")
    counts = [len(s) for s in states.values()]
    print(f"graph: {len(namespaces)} units seen after {seen_graph:.1f} s; step 10 -> 50 bar held by every unit; "
          f"brake_state received per unit: min {min(counts)}, max {max(counts)}")
    print("ALL OK", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
