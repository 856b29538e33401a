#!/usr/bin/env python3
"""Unenrolled peers against a secured brake loop: rclpy on Fast DDS and a raw Cyclone DDS
participant, neither with DDS Security (their PyPI builds have none, docs/security.md).
For `seconds` s each publishes a ForceDemand of 40 000 N on /brake/force_demand every
10 ms and listens: rclpy to /brake/brake_state, Cyclone to /brake/supporting_force.
Prints one JSON line: what each received and which topics rclpy's graph shows beyond
the rogues' own. The test (launch_secure_attacks.rs) runs it beside a secured
lockstep run and expects nothing received, no topic seen, and a bag identical to an
unsecured run without rogues.

  python tests/interop/rogue_peers.py SECONDS
"""
import json
import sys
import time

import rclpy
from rclpy.node import Node
from brake_msgs.msg import BrakeState, ForceDemand as RosForceDemand
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from cyclonedds_closed_loop import ForceDemand, Header, SupportingForce, Time

ROGUE_DEMAND_N = 40000.0


def main():
    seconds = float(sys.argv[1])
    rclpy.init()
    node = Node("rogue_rclpy", namespace="/brake")
    states = []
    node.create_subscription(BrakeState, "/brake/brake_state", states.append, 10)
    pub = node.create_publisher(RosForceDemand, "/brake/force_demand", 10)

    dp = DomainParticipant(0)
    c_demand = DataWriter(dp, Topic(dp, "rt/brake/force_demand", ForceDemand))
    c_forces = DataReader(dp, Topic(dp, "rt/brake/supporting_force", SupportingForce))
    c_received = 0

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        msg = RosForceDemand()
        msg.force = ROGUE_DEMAND_N
        pub.publish(msg)
        c_demand.write(ForceDemand(Header(Time(0, 0), "rogue"), ROGUE_DEMAND_N))
        c_received += len(c_forces.take(N=100))
        rclpy.spin_once(node, timeout_sec=0.01)
    # Its own topics and the other rogues' (the test's RustDDS rogues write
    # valve_command and read supporting_force, as Cyclone does here): a leak of the
    # loop's discovery shows on the loop's other topics.
    own = {"/brake/brake_state", "/brake/force_demand", "/brake/valve_command",
           "/brake/supporting_force", "/rosout", "/parameter_events"}
    seen = sorted(t for t, _ in node.get_topic_names_and_types() if t not in own)
    print(json.dumps({
        "rclpy_brake_state": len(states),
        "rclpy_topics": seen,
        "cyclone_supporting_force": c_received,
    }), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
