#!/usr/bin/env python3
"""rclpy (Fast DDS) as a second writer next to a running lockstep loop, as a user might
meet it by mistake: a rig console, a stale test script, a second simulator.

Run inside a private network namespace while plant, controller and disturbance
generator run a scenario of SIM_END_S simulated seconds
(brake_plant_sim/node/tests/it/rclpy_faults.rs does this and checks the loop's F_S and
`/diagnostics`). Follows the loop's sim time on `/clock` and, by sim time:
1. ROGUE window: second writers on every loop topic, stamped with the loop's own sim
   time (what a node synchronised to `/clock` sends): valve_command (spool 0.3 mm, the
   supply edge wide open), supporting_force (4000 N, which would release the brake),
   pressure (64 bar), friction (mu 0.9), suspension (20 mm), plus a supporting_force
   stamped 1 s ahead of the loop, and a second `/clock` stamped with the wall clock.
2. DEMAND window: ForceDemand{force: 0} stamped with node.get_clock().now(), the wall
   clock, as any rclpy node stamps it.
Prints what it sent per topic and "ALL OK"; exits 1 if the loop never reached a window.
"""
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure

from brake_msgs.msg import ForceDemand, Friction, SupportingForce, Suspension, ValveCommand
from probe import fail

NS = "/brake"
ROGUE_S = (0.1, 0.5)  # sim-time window of the rogue loop-topic writers [s]
DEMAND_S = (0.6, 0.62)  # sim-time window of the wall-stamped zero demands [s]
SIM_END_S = 0.95  # stop once the loop is this far [s]
PERIOD_S = 0.001  # wall time between two rounds of rogue samples [s]
TIMEOUT_S = 120.0


def main():
    rclpy.init()
    node = Node("fault_probe", namespace="/test")
    sim = {"ns": -1, "wall": time.monotonic()}

    def on_clock(m):
        ns = m.clock.sec * 1_000_000_000 + m.clock.nanosec
        if ns < 10**15:  # our own wall-stamped /clock is not the loop's time
            sim["ns"] = max(sim["ns"], ns)
            sim["wall"] = time.monotonic()

    node.create_subscription(Clock, "/clock", on_clock, qos_profile_sensor_data)
    # The plant waits for this reader before its first step, so every window is seen.
    node.create_subscription(SupportingForce, f"{NS}/supporting_force", lambda m: None, 10)
    pubs = {
        "valve_command": node.create_publisher(ValveCommand, f"{NS}/valve_command", 10),
        "supporting_force": node.create_publisher(SupportingForce, f"{NS}/supporting_force", 10),
        "pressure": node.create_publisher(FluidPressure, f"{NS}/pressure", 10),
        "friction": node.create_publisher(Friction, f"{NS}/friction", 10),
        "suspension": node.create_publisher(Suspension, f"{NS}/suspension", 10),
        "clock": node.create_publisher(Clock, "/clock", 10),
        "force_demand": node.create_publisher(ForceDemand, f"{NS}/force_demand", 10),
    }
    sent = {k: 0 for k in pubs}
    sent["supporting_force_future"] = 0

    def pub(name, msg):
        pubs[name].publish(msg)
        sent[name] += 1

    def stamp(ns):
        return Time(nanoseconds=ns).to_msg()

    end = time.monotonic() + TIMEOUT_S
    next_round = 0.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.0005)
        t = sim["ns"] * 1e-9
        if t >= SIM_END_S:
            break
        if sim["ns"] >= 0 and time.monotonic() - sim["wall"] > 20.0:
            fail(f"the loop stopped at sim time {t:.4f} s")
        now = time.monotonic()
        if now < next_round:
            continue
        next_round = now + PERIOD_S
        if ROGUE_S[0] <= t < ROGUE_S[1]:
            h = stamp(sim["ns"])
            m = ValveCommand()
            m.header.stamp, m.spool_position, m.set_force = h, 0.3e-3, 1570.8
            pub("valve_command", m)
            m = SupportingForce()
            m.header.stamp, m.force = h, 4000.0
            pub("supporting_force", m)
            m = SupportingForce()
            m.header.stamp, m.force = stamp(sim["ns"] + 1_000_000_000), 4000.0
            pubs["supporting_force"].publish(m)
            sent["supporting_force_future"] += 1
            m = FluidPressure()
            m.header.stamp, m.fluid_pressure = h, 64e5
            pub("pressure", m)
            m = Friction()
            m.header.stamp, m.friction_coefficient = h, 0.9
            pub("friction", m)
            m = Suspension()
            m.header.stamp, m.suspension_travel = h, 0.02
            pub("suspension", m)
            m = Clock()
            m.clock = node.get_clock().now().to_msg()
            pub("clock", m)
        elif DEMAND_S[0] <= t < DEMAND_S[1]:
            m = ForceDemand()
            m.header.stamp = node.get_clock().now().to_msg()
            m.force = 0.0
            pub("force_demand", m)
    else:
        fail(f"timed out after {TIMEOUT_S} s at sim time {sim['ns'] * 1e-9:.4f} s")
    print("sent: " + ", ".join(f"{k}={v}" for k, v in sent.items()), flush=True)
    if min(sent.values()) == 0:
        fail(f"a window passed without a fault: {sent}")
    print("ALL OK", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
