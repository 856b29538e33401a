#!/usr/bin/env python3
"""rclpy as a test-rig driver: the Rust controller closes the loop on a rig, not on the Rust plant.

Proves that the controller's plant-side interface is all a rig needs: a driver that
publishes `supporting_force` (SupportingForce) and `pressure` (sensor_msgs/FluidPressure)
stamped with its own wall clock, and applies the newest `valve_command` it received, gets
F_S to the demand. The rig is an integrator stepped every DT = 5 ms on a timer,
    dF_S/dt = K_y * y,   K_y = 5.2e6 N/(m s),   p = F_S / 5.0e-4 m^2,
so with the spool statics y = (F_S,set - |F_S|) / c_f (c_f = 5.2e5 N/m) the closed loop
has a time constant c_f / K_y = 0.1 s. Checks, in order:
1. the controller is in the graph and matches all four topics;
2. with a ForceDemand of 1570.8 N, F_S stays within 1 % of it for 1 s (20 s limit);
3. every supporting_force stamp older than 0.5 s was answered by a valve_command with
   the same stamp, in hydromechanical mode; prints the count and the round-trip time
   (publish of supporting_force -> arrival of that stamp's valve_command, p50 and max).
Prints one line per check, "ALL OK" on success, exits 1 on the first failure.

Run inside a loopback-only network namespace with only the controller up (the Rust plant
must NOT run: it would publish the same topics). The controller answers each rig step
with a 1 ms spool step: its admission check refuses a 5 ms exchange period, which is
longer than the nominal plant's delay margin; with the rig's 0.1 s time constant the
slower spool in rig time does not matter. The controller validates its -p overrides
together, so their order does not matter.
  unshare -n sh -c 'ip link set lo up; B=target/debug;
    $B/brake_controller --ros-args -p integration.substeps:=10 -p integration.step:=0.001 > /tmp/c.log 2>&1 &
    C=$!; . ./.ros2_env/env.sh; timeout 60 python tests/interop/rclpy_rig_driver.py; r=$?;
    kill -INT $C; wait; exit $r'
"""
import statistics
import time

import rclpy
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import FluidPressure

from brake_msgs.msg import ForceDemand, SupportingForce, ValveCommand
from probe import fail, spin_for, spin_until

NS = "/brake"
DEMAND_N = 1570.8  # 50 bar set pressure on A_valve = pi (10 mm)^2
DT = 0.005  # rig step [s]
K_Y = 5.2e6  # rig gain dF_S/dt per spool position [N/(m s)]
A_PISTON = 5.0e-4  # F_S -> pressure [m^2]
TOLERANCE = 0.01  # 1 % of the demand
HOLD_S = 1.0  # must stay in the band this long [s]
LOOP_TIMEOUT_S = 20.0
DISCOVERY_TIMEOUT_S = 20.0
ANSWER_GRACE_S = 0.5  # stamps younger than this may still be in flight at the end


class Rig(Node):
    def __init__(self):
        super().__init__("rig_driver", namespace="/test")
        self.force_pub = self.create_publisher(SupportingForce, f"{NS}/supporting_force", 10)
        self.pressure_pub = self.create_publisher(FluidPressure, f"{NS}/pressure", 10)
        self.demand_pub = self.create_publisher(ForceDemand, f"{NS}/force_demand", 10)
        self.create_subscription(ValveCommand, f"{NS}/valve_command", self.on_command, 10)
        self.f_s = 0.0  # rig state [N]
        self.y = 0.0  # newest spool position [m]
        self.y_stamp = -1
        self.last_stamp = 0
        self.sent = {}  # stamp [ns] -> perf_counter at publish of supporting_force
        self.rtt = {}  # stamp [ns] -> round trip [s] (first answer only)
        self.commands = 0
        self.repeats = 0  # commands for a stamp already answered
        self.modes = set()
        self.set_force = None
        self.timer = None

    def stamp_now(self):
        """Wall-clock stamp [ns], strictly increasing."""
        ns = max(self.get_clock().now().nanoseconds, self.last_stamp + 1)
        self.last_stamp = ns
        return ns

    def publish_demand(self):
        m = ForceDemand()
        m.header.stamp = Time(nanoseconds=self.stamp_now()).to_msg()
        m.header.frame_id = "brake"
        m.force = DEMAND_N
        self.demand_pub.publish(m)

    def on_command(self, m):
        t = time.perf_counter()
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        self.commands += 1
        self.modes.add(m.mode)
        self.set_force = m.set_force
        if stamp in self.rtt:
            self.repeats += 1
        elif stamp in self.sent:
            self.rtt[stamp] = t - self.sent[stamp]
        if stamp > self.y_stamp:  # newest command wins
            self.y_stamp, self.y = stamp, m.spool_position

    def start(self):
        self.timer = self.create_timer(DT, self.step)

    def step(self):
        # The chamber pressure cannot fall below tank: F_S >= 0.
        self.f_s = max(0.0, self.f_s + K_Y * self.y * DT)
        stamp = self.stamp_now()
        hdr = Time(nanoseconds=stamp).to_msg()
        p = FluidPressure()
        p.header.stamp, p.header.frame_id = hdr, "brake"
        p.fluid_pressure = self.f_s / A_PISTON
        # Pressure first: the controller steps on supporting_force, and a pressure sample
        # with an already answered stamp would make it repeat its last command.
        self.pressure_pub.publish(p)
        f = SupportingForce()
        f.header.stamp, f.header.frame_id = hdr, "brake"
        f.force = self.f_s
        self.sent[stamp] = time.perf_counter()
        self.force_pub.publish(f)
        if len(self.sent) % 20 == 0:  # keep saying the demand, every 100 ms
            self.publish_demand()


def main():
    rclpy.init()
    rig = Rig()

    # 1. Graph and matching, before the rig starts stepping.
    spin_until(rig, lambda: ("brake_controller", NS) in rig.get_node_names_and_namespaces(),
               DISCOVERY_TIMEOUT_S, "brake_controller in the graph", step=0.01)
    if ("brake_plant_sim", NS) in rig.get_node_names_and_namespaces():
        fail("brake_plant_sim is running: it would publish supporting_force too")
    ends = {
        "supporting_force": lambda: rig.force_pub.get_subscription_count(),
        "pressure": lambda: rig.pressure_pub.get_subscription_count(),
        "force_demand": lambda: rig.demand_pub.get_subscription_count(),
        "valve_command": lambda: rig.count_publishers(f"{NS}/valve_command"),
    }
    spin_until(rig, lambda: all(n() >= 1 for n in ends.values()), DISCOVERY_TIMEOUT_S,
               "the controller to match supporting_force, pressure, force_demand and valve_command",
               step=0.01)
    print("graph: brake_controller present, matched " + ", ".join(f"{k} ({n()})" for k, n in ends.items()),
          flush=True)

    # 2. Closed loop on the rig. The demand goes first so the controller never steps
    # against a zero demand.
    rig.publish_demand()
    spin_for(rig, 0.2)
    t0 = time.monotonic()
    rig.start()
    in_band_since = None
    while True:
        rclpy.spin_once(rig, timeout_sec=0.01)
        now = time.monotonic()
        if abs(rig.f_s - DEMAND_N) <= TOLERANCE * DEMAND_N:
            in_band_since = now if in_band_since is None else in_band_since
            if now - in_band_since >= HOLD_S:
                break
        else:
            in_band_since = None
        if now - t0 > LOOP_TIMEOUT_S:
            fail(f"F_S = {rig.f_s:.2f} N not within {TOLERANCE:.0%} of {DEMAND_N} N for {HOLD_S} s "
                 f"after {LOOP_TIMEOUT_S} s ({rig.commands} valve commands received, "
                 f"{len(rig.sent)} supporting_force sent)")
    rig.destroy_timer(rig.timer)
    settle = in_band_since - t0
    print(f"loop: F_S = {rig.f_s:.2f} N for demand {DEMAND_N} N (error {100 * (rig.f_s / DEMAND_N - 1):+.3f} %), "
          f"in band from {settle:.2f} s, held {HOLD_S} s; y = {rig.y * 1e6:.2f} um, "
          f"set_force = {rig.set_force:.2f} N", flush=True)

    # 3. Every stamp answered with the same stamp; round-trip times.
    cutoff = time.perf_counter() - ANSWER_GRACE_S
    spin_for(rig, 0.3)  # let late answers in
    old = [s for s, t in rig.sent.items() if t < cutoff]
    missing = [s for s in old if s not in rig.rtt]
    if missing:
        fail(f"{len(missing)} of {len(old)} supporting_force stamps older than {ANSWER_GRACE_S} s "
             f"got no valve_command (first {missing[0]})")
    if rig.modes != {ValveCommand.MODE_HYDROMECHANICAL}:
        fail(f"valve_command modes {rig.modes}, expected only MODE_HYDROMECHANICAL")
    print(f"lockstep: {rig.commands} valve commands received for {len(rig.sent)} supporting_force sent: "
          f"{len(rig.rtt)} stamps answered ({rig.repeats} repeated commands), all {len(old)} older than "
          f"{ANSWER_GRACE_S} s answered", flush=True)
    in_order = [rig.rtt[s] * 1e3 for s in sorted(rig.rtt)]
    worst = max(range(len(in_order)), key=in_order.__getitem__)
    print(f"rtt: supporting_force -> valve_command p50 {statistics.median(in_order):.2f} ms, "
          f"p99 {statistics.quantiles(in_order, n=100)[98]:.2f} ms, max {in_order[worst]:.2f} ms "
          f"(exchange #{worst + 1} of {len(in_order)})", flush=True)

    rig.destroy_node()
    rclpy.shutdown()
    print("ALL OK", flush=True)


if __name__ == "__main__":
    main()
