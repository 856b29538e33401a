#!/usr/bin/env python3
"""rclpy `ros2 param set`s that would break the loop are refused, and the loop lives on.

Run inside a private network namespace with the plant and controller nodes up
(brake_controller/node/tests/it/ros2_interop.rs does this). Each value below was once
accepted and stalled the lockstep loop for good (the controller commanded NaN, inf or
tens of metres, the plant refused every command). Checks, in order:
1. the loop drives supporting_force to a ForceDemand within 1 %;
2. for each bad value, SetParameters answers successful=false with a reason naming the
   parameter, GetParameters still reads the old value, and F_S is again within 1 % of the
   demand over the last 200 brake_state samples after it;
3. a good set (spool.damping = 1600) is still accepted afterwards, then restored.
Prints one line per check (with the round-trip time of each set), "ALL OK" on success,
exits 1 on the first failure.
"""
import time

import rclpy
from rclpy.node import Node

from probe import DemandLoop, Params, fail, spin_until

NS = "/brake"
DEMAND_N = 1570.8  # 50 bar set pressure on A_valve = pi (10 mm)^2
TIMEOUT_S = 30.0
BAD = [
    ("spool.moving_mass", 1e-3),
    ("spool.moving_mass", 1e-300),
    ("spool.spring_stiffness", 1e12),
    ("spool.max_set_pressure", 1e30),
    ("spool.damping", 0.0),
]


def main():
    rclpy.init()
    node = Node("admission_probe", namespace="/test")
    loop = DemandLoop(node, NS, DEMAND_N, TIMEOUT_S)
    states, settled = loop.states, loop.settled

    def settle(what):
        start = len(states)
        # Only samples taken after the set count.
        spin_until(node, lambda: len(states) >= start + 200 and settled(), TIMEOUT_S,
                   f"supporting_force within 1 % of {DEMAND_N} N {what}")

    settle("at the start")
    print(f"loop: F_S = {states[-1].supporting_force:.2f} N for demand {DEMAND_N} N", flush=True)

    params = Params(node, f"{NS}/brake_controller", TIMEOUT_S)

    def get_value(name):
        return params.get_double(name)

    def set_value(name, v):
        t = time.monotonic()
        r = params.set(name, v)
        return r, time.monotonic() - t

    for name, value in BAD:
        old = get_value(name)
        r, rtt = set_value(name, value)
        if r.successful:
            fail(f"setting {name} = {value} was accepted")
        if name not in r.reason:
            fail(f"refusal of {name} = {value} does not name it: {r.reason!r}")
        now = get_value(name)
        if now != old:
            fail(f"{name} reads {now} after a refused set, expected the old {old}")
        settle(f"after the refused {name} = {value}")
        print(f"refused: {name} = {value} in {rtt * 1e3:.1f} ms ({r.reason!r}); reads {now}; "
              f"F_S = {states[-1].supporting_force:.2f} N", flush=True)

    r, rtt = set_value("spool.damping", 1600.0)
    if not r.successful:
        fail(f"setting spool.damping = 1600 was refused: {r.reason}")
    settle("after spool.damping = 1600")
    r, _ = set_value("spool.damping", 1650.0)
    if not r.successful:
        fail(f"restoring spool.damping = 1650 was refused: {r.reason}")
    print(f"accepted: spool.damping = 1600 in {rtt * 1e3:.1f} ms, loop within 1 %, restored 1650", flush=True)

    node.destroy_node()
    rclpy.shutdown()
    print("ALL OK", flush=True)


if __name__ == "__main__":
    main()
