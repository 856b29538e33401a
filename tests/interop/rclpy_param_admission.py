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
import sys
import time

import rclpy
from rclpy.node import Node
from rcl_interfaces.srv import GetParameters, SetParameters
from rcl_interfaces.msg import ParameterValue, ParameterType, Parameter as ParameterMsg

from brake_msgs.msg import BrakeState, ForceDemand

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


def fail(msg):
    print(f"FAIL: {msg}", flush=True)
    sys.exit(1)


def spin_until(node, predicate, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
        if predicate():
            return
    fail(f"timed out after {timeout} s waiting for {what}")


def main():
    rclpy.init()
    node = Node("admission_probe", namespace="/test")
    states = []
    node.create_subscription(BrakeState, f"{NS}/brake_state", lambda m: states.append(m), 10)
    pub = node.create_publisher(ForceDemand, f"{NS}/force_demand", 10)
    spin_until(node, lambda: pub.get_subscription_count() >= 1, TIMEOUT_S, "the controller to match force_demand")
    msg = ForceDemand()
    msg.force = DEMAND_N

    def settled():
        pub.publish(msg)  # like `ros2 topic pub -r`: keep saying it
        recent = states[-200:]
        return len(recent) == 200 and all(abs(m.supporting_force - DEMAND_N) < 0.01 * DEMAND_N for m in recent)

    def settle(what):
        start = len(states)
        # Only samples taken after the set count.
        spin_until(node, lambda: len(states) >= start + 200 and settled(), TIMEOUT_S,
                   f"supporting_force within 1 % of {DEMAND_N} N {what}")

    settle("at the start")
    print(f"loop: F_S = {states[-1].supporting_force:.2f} N for demand {DEMAND_N} N", flush=True)

    get = node.create_client(GetParameters, f"{NS}/brake_controller/get_parameters")
    put = node.create_client(SetParameters, f"{NS}/brake_controller/set_parameters")
    for c in (get, put):
        if not c.wait_for_service(timeout_sec=TIMEOUT_S):
            fail(f"service {c.srv_name} not available")

    def call(client, req):
        fut = client.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=TIMEOUT_S)
        if fut.result() is None:
            fail(f"{client.srv_name}: no answer")
        return fut.result()

    def get_value(name):
        return call(get, GetParameters.Request(names=[name])).values[0].double_value

    def set_value(name, v):
        p = ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v))
        t = time.monotonic()
        r = call(put, SetParameters.Request(parameters=[p])).results[0]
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
