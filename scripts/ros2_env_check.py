#!/usr/bin/env python3
"""Self-check of .ros2_env (run by scripts/setup_ros2_env.sh at its end).

Inside the venv, with .ros2_env/env.sh sourced and in a loopback-only network
namespace:
  1. rclpy (rmw_fastrtps_cpp): one node publishes a brake_msgs/msg/ForceDemand and
     receives it on its own subscription (reliable, keep-last 10, the ROS default);
  2. cyclonedds (Python binding): one participant writes a plain IDL struct and
     reads it back.
Exits 0 when both round trips work, 1 with a message naming what failed, 2 on
timeout (ROS2_ENV_CHECK_TIMEOUT seconds, default 60).

It refuses to run outside a loopback-only network namespace, so it never opens DDS
on a real network:  unshare -n sh -c 'ip link set lo up; . .ros2_env/env.sh; python ...'
"""

import fcntl
import math
import os
import signal
import socket
import struct
import sys
import time
import traceback

TIMEOUT_S = float(os.environ.get("ROS2_ENV_CHECK_TIMEOUT", "60"))
ROUND_TRIP_S = 15.0  # per round trip; discovery inside one process takes well under 1 s


def fail(msg, code=1):
    sys.stdout.flush()
    print(f"ros2_env_check: FAIL: {msg}", file=sys.stderr, flush=True)
    # os._exit: a wedged DDS thread must not keep the process alive.
    os._exit(code)


def on_timeout(_signum, _frame):
    fail(f"timed out after {TIMEOUT_S:.0f} s", code=2)


def require_loopback_only_netns():
    """Refuse to open DDS unless 'lo' is the only network interface; bring lo up."""
    # if_nameindex() asks the kernel about this process's own network namespace
    # (/sys/class/net would show the namespace that mounted /sys, i.e. the host's).
    ifaces = sorted(name for _, name in socket.if_nameindex())
    if ifaces != ["lo"]:
        fail(
            f"network interfaces {ifaces} present: run this only inside a private "
            "network namespace, e.g. unshare -n sh -c 'ip link set lo up; ...'"
        )
    IFF_UP, SIOCGIFFLAGS, SIOCSIFFLAGS = 0x1, 0x8913, 0x8914
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        ifreq = struct.pack("16sH14x", b"lo", 0)
        flags = struct.unpack("16sH14x", fcntl.ioctl(s, SIOCGIFFLAGS, ifreq))[1]
        if not flags & IFF_UP:
            # Same as 'ip link set lo up', for machines without iproute2.
            fcntl.ioctl(s, SIOCSIFFLAGS, struct.pack("16sH14x", b"lo", flags | IFF_UP))


def check_rclpy():
    try:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from brake_msgs.msg import BrakeState, ForceDemand
    except Exception as e:  # ImportError, or a missing shared library (OSError)
        fail(f"cannot import rclpy / brake_msgs (is .ros2_env/env.sh sourced?): {e!r}")

    BrakeState()  # its typesupport is in the same libraries; constructing proves the module loads
    rclpy.init()
    try:
        rmw = rclpy.get_rmw_implementation_identifier()
        if rmw != "rmw_fastrtps_cpp":
            fail(f"rclpy runs on {rmw}, expected rmw_fastrtps_cpp")
        node = rclpy.create_node("ros2_env_check")
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
        )
        received = []
        topic = "ros2_env_check/force_demand"
        node.create_subscription(ForceDemand, topic, received.append, qos)
        pub = node.create_publisher(ForceDemand, topic, qos)
        executor = SingleThreadedExecutor()
        executor.add_node(node)

        sent = ForceDemand()
        sent.header.frame_id = "ros2_env_check"
        sent.header.stamp = node.get_clock().now().to_msg()
        sent.force = 12345.5
        # Volatile durability: a message sent before the writer has matched the reader
        # is lost, so resend until one arrives.
        deadline = time.monotonic() + ROUND_TRIP_S
        while not received and time.monotonic() < deadline:
            if pub.get_subscription_count() > 0:
                pub.publish(sent)
            executor.spin_once(timeout_sec=0.1)
        if not received:
            fail(
                f"rclpy: no ForceDemand received on /{topic} within {ROUND_TRIP_S:.0f} s "
                f"(matched subscriptions: {pub.get_subscription_count()})"
            )
        got = received[0]
        if got.force != sent.force or got.header.frame_id != sent.header.frame_id:
            fail(f"rclpy: received {got!r}, sent {sent!r}")
        executor.shutdown()
        node.destroy_node()
        print(f"ros2_env_check: rclpy ({rmw}) brake_msgs/msg/ForceDemand round trip ok")
    finally:
        rclpy.try_shutdown()


def check_cyclonedds():
    try:
        from dataclasses import dataclass

        import cyclonedds.idl.types as types
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.idl import IdlStruct
        from cyclonedds.pub import DataWriter
        from cyclonedds.qos import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration
    except Exception as e:
        fail(f"cannot import cyclonedds: {e!r}")

    @dataclass
    class CheckSample(IdlStruct, typename="ros2_env_check::CheckSample"):
        seq: types.int32
        force: types.float64
        text: str

    qos = Qos(
        Policy.Reliability.Reliable(duration(seconds=1)),
        Policy.History.KeepLast(10),
        Policy.Durability.Volatile,
    )
    # Domain 42, apart from the ROS default 0 that the rclpy check used.
    participant = DomainParticipant(42)
    topic = Topic(participant, "ros2_env_check_cyclonedds", CheckSample, qos=qos)
    reader = DataReader(participant, topic, qos=qos)
    writer = DataWriter(participant, topic, qos=qos)
    sent = CheckSample(seq=7, force=math.pi, text="brake")
    deadline = time.monotonic() + ROUND_TRIP_S
    got = []
    while not got and time.monotonic() < deadline:
        writer.write(sent)
        time.sleep(0.05)
        got = reader.take(N=10)
    if not got:
        fail(f"cyclonedds: no sample read back within {ROUND_TRIP_S:.0f} s")
    if got[0] != sent:
        fail(f"cyclonedds: read {got[0]!r}, wrote {sent!r}")
    print("ros2_env_check: cyclonedds IDL struct round trip ok")


def main():
    sys.stdout.reconfigure(line_buffering=True)  # progress lines survive fail()'s os._exit()
    signal.signal(signal.SIGALRM, on_timeout)
    signal.alarm(max(1, int(TIMEOUT_S)))
    require_loopback_only_netns()
    for name, check in (("rclpy", check_rclpy), ("cyclonedds", check_cyclonedds)):
        try:
            check()
        except Exception as e:  # an unexpected error: show where, then a one-line verdict
            traceback.print_exc()
            fail(f"{name} check raised {e!r}")
    signal.alarm(0)
    print("ros2_env_check: all ok")


if __name__ == "__main__":
    main()
