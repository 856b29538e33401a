#!/usr/bin/env python3
"""Drives a running recorder (started with start_paused:=true, recording only
/brake/force_demand) from rclpy: publishes ForceDemand in four bursts and toggles the
recorder's `paused` parameter between them with SetParameters, as `ros2 param set` does;
also tries to change `compression` while recording, which must be refused.

Bursts: 20 while paused (start), 20 after paused:=false, 20 after paused:=true,
10 after paused:=false. Prints one JSON line with what the services answered.
"""
import json
import sys
import time

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

from brake_msgs.msg import ForceDemand

NODE = "/brake/brake_recorder"
TIMEOUT_S = 30.0


def fail(msg):
    print(f"FAIL: {msg}", flush=True)
    sys.exit(1)


def main():
    rclpy.init()
    node = rclpy.create_node("pause_driver", namespace="/brake")
    pub = node.create_publisher(ForceDemand, "/brake/force_demand", 10)
    put = node.create_client(SetParameters, f"{NODE}/set_parameters")
    get = node.create_client(GetParameters, f"{NODE}/get_parameters")
    for c in (put, get):
        if not c.wait_for_service(timeout_sec=TIMEOUT_S):
            fail(f"service {c.srv_name} not available")
    end = time.time() + TIMEOUT_S
    while pub.get_subscription_count() < 1:
        if time.time() > end:
            fail("the recorder never subscribed to /brake/force_demand")
        rclpy.spin_once(node, timeout_sec=0.05)

    def call(client, req):
        fut = client.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=TIMEOUT_S)
        if fut.result() is None:
            fail(f"{client.srv_name}: no answer")
        return fut.result()

    def set_param(name, value):
        if isinstance(value, bool):
            v = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        else:
            v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        return call(put, SetParameters.Request(parameters=[Parameter(name=name, value=v)])).results[0]

    def get_paused():
        return call(get, GetParameters.Request(names=["paused"])).values[0].bool_value

    sent = 0

    def burst(n):
        nonlocal sent
        for _ in range(n):
            sent += 1
            pub.publish(ForceDemand(force=float(sent)))
            time.sleep(0.005)
        time.sleep(0.7)  # let every sample arrive before the next switch

    out = {"paused_at_start": get_paused()}
    burst(20)
    out["resume"] = set_param("paused", False).successful
    time.sleep(0.3)
    burst(20)
    out["pause"] = set_param("paused", True).successful
    out["paused_after_set"] = get_paused()
    time.sleep(0.3)
    burst(20)
    r = set_param("compression", "lz4")
    out["compression_refused"] = not r.successful
    out["compression_reason"] = r.reason
    out["resume_again"] = set_param("paused", False).successful
    time.sleep(0.3)
    burst(10)
    out["sent"] = sent
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
