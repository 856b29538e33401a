#!/usr/bin/env python3
"""rclpy (Fast DDS) against the Rust brake nodes, as a ROS 2 user would meet them.

Run inside a private network namespace with the plant and controller nodes up
(brake_controller/node/tests/it/ros2_interop.rs does this). Checks, in order:
1. the Rust nodes are in the ROS graph with their names and namespace;
2. a ForceDemand published with default QoS (what `ros2 topic pub` uses) makes the
   loop drive supporting_force to it, seen on brake_state (BrakeState) by rclpy;
3. an rclpy parameter client gets and sets a controller parameter, and a rejected
   value leaves the old one;
4. a set takes effect in the running loop: ten times the spool damping slows the
   spool's first 2 ms after a demand step to under half its travel with the default
   (the spool's slow time constant goes from about 3 ms to about 30 ms), and
   `mode:=open_loop` switches the law (ValveCommand.mode) while the open-loop brake, at
   the nominal mu it is calibrated for, still holds the demand within 5 %; switching
   back restores MODE_HYDROMECHANICAL.
Prints one line per check and exits non-zero on the first failure.
"""
import time

import rclpy
from rclpy.node import Node

from brake_msgs.msg import ValveCommand
from probe import DemandLoop, Params, fail, spin_until

NS = "/brake"
DEMAND_N = 1570.8  # 50 bar set pressure on A_valve = pi (10 mm)^2
TIMEOUT_S = 30.0


def main():
    rclpy.init()
    node = Node("interop_probe", namespace="/test")

    # 1. Graph
    want = {("brake_plant_sim", NS), ("brake_controller", NS)}
    spin_until(node, lambda: want <= set(node.get_node_names_and_namespaces()), TIMEOUT_S, f"nodes {want} in the graph")
    print(f"graph: {sorted(want)} present", flush=True)

    # 2. Closed loop driven by an rclpy ForceDemand with default QoS (reliable, keep-last 10)
    loop = DemandLoop(node, NS, DEMAND_N, TIMEOUT_S)
    states, pub, msg, settled = loop.states, loop.pub, loop.msg, loop.settled

    spin_until(node, settled, TIMEOUT_S, f"supporting_force to settle within 1 % of {DEMAND_N} N")
    s = states[-1]
    print(f"loop: F_S = {s.supporting_force:.2f} N for demand {DEMAND_N} N, p = {s.pressure / 1e5:.2f} bar, "
          f"mu = {s.friction_coefficient}, alpha = {s.alpha:.4f}", flush=True)
    if not (0.0 < s.pressure < 1e7 and abs(s.friction_coefficient - 0.38) < 1e-12):
        fail(f"implausible BrakeState: {s}")

    # 3. Parameters of the controller
    params = Params(node, f"{NS}/brake_controller", TIMEOUT_S)

    def get_damping():
        return params.get_double("spool.damping")

    before = get_damping()
    if abs(before - 1650.0) > 1e-9:
        fail(f"spool.damping = {before}, expected the default 1650")

    def set_damping(v):
        return params.set("spool.damping", v)

    ok = set_damping(1600.0)
    if not ok.successful:
        fail(f"setting spool.damping = 1600 was refused: {ok.reason}")
    bad = set_damping(-5.0)
    if bad.successful:
        fail("setting spool.damping = -5 was accepted")
    after = get_damping()
    if abs(after - 1600.0) > 1e-9:
        fail(f"spool.damping = {after} after a rejected set, expected 1600")
    print(f"params: get {before} -> set 1600 ok -> set -5 refused ({bad.reason!r}) -> get {after}", flush=True)

    # 4. Effects of live parameter sets on the commands
    cmds = []
    # Deep enough for a second of commands: rclpy may fall behind the lockstep loop (about
    # 4 000 commands/s) on a loaded host, and a keep-last reader then loses the oldest.
    node.create_subscription(ValveCommand, f"{NS}/valve_command", lambda m: cmds.append(m), 5000)
    spin_until(node, lambda: len(cmds) > 10, TIMEOUT_S, "valve_command samples")

    def stamp(m):
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

    def settle_at(force, tolerance=0.01):
        msg.force = force
        spin_until(node, lambda: settled(tolerance), TIMEOUT_S,
                   f"supporting_force to settle within {tolerance * 100:.0f} % of {force} N")

    def set_param(name, value):
        r = params.set(name, value)
        if not r.successful:
            fail(f"setting {name} = {value} was refused: {r.reason}")

    STEP_N = 2000.0
    WINDOW_S = 0.002
    MAX_GAP_S = 5e-4  # ten lockstep steps of 50 us (integration.step), one command each

    def spool_travel_after_step():
        """Spool travel [m] in the first WINDOW_S of sim time after the controller takes
        up a step of the demand from DEMAND_N to STEP_N. The step must be seen between two
        commands at most MAX_GAP_S apart: the controller's valve_command writer keeps the
        last 10 samples (2-3 ms of lockstep), so a starved rclpy loses some on a loaded
        host. Up to 0.5 ms of the 2 ms window unseen changes the travel by at most a
        quarter, against the factor 7 between the two dampings; a larger gap is measured
        again, not guessed."""
        for attempt in range(8):
            settle_at(DEMAND_N)
            start = len(cmds) - 1  # the last command before the step: the pair may straddle it
            msg.force = STEP_N
            found = {}

            def measured():
                pub.publish(msg)
                new = cmds[start:]
                if "t0" not in found:
                    for prev, m in zip(new, new[1:]):
                        if m.set_force - prev.set_force > 0.5 * (STEP_N - DEMAND_N):
                            found["t0"], found["y0"] = stamp(m), prev.spool_position
                            found["gap"] = stamp(m) - stamp(prev)
                            break
                    return False
                later = [m for m in new if stamp(m) >= found["t0"] + WINDOW_S]
                if later:
                    found["travel"] = later[0].spool_position - found["y0"]
                    return True
                return False

            spin_until(node, measured, TIMEOUT_S, "the spool's response to a demand step")
            if found["gap"] <= MAX_GAP_S:
                return found["travel"]
            print(f"damping: attempt {attempt + 1}: commands around the step lost "
                  f"({found['gap'] * 1e3:.3f} ms between the two seen), measuring again", flush=True)
        fail("eight demand steps in a row with the commands around the step lost")

    set_param("spool.damping", 1650.0)
    fast = spool_travel_after_step()
    set_param("spool.damping", 16500.0)
    slow = spool_travel_after_step()
    if not (fast > 0.0 and 0.0 <= slow < 0.5 * fast):
        fail(f"spool travel in {WINDOW_S * 1e3} ms: {fast * 1e6:.2f} um at d = 1650, "
             f"{slow * 1e6:.2f} um at d = 16500 N s/m (expected less than half)")
    set_param("spool.damping", 1650.0)
    print(f"damping: spool travel {WINDOW_S * 1e3:.0f} ms after a step {fast * 1e6:.2f} um at 1650 N s/m, "
          f"{slow * 1e6:.2f} um at 16500 N s/m", flush=True)

    def modes_after(start):
        return {m.mode for m in cmds[start:]}

    def try_until(predicate, what):
        """Spins until `predicate()`; fails with `what()` (the modes seen) after TIMEOUT_S."""
        end = time.monotonic() + TIMEOUT_S
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if predicate():
                return
        fail(what())

    set_param("mode", "open_loop")
    start = len(cmds)
    settle_at(DEMAND_N, tolerance=0.05)

    def last_modes_are(mode):
        # The reader may lag the loop by up to its depth: wait until the newest 100
        # commands all carry the new law, rather than judging a backlog from before the set.
        return lambda: len(cmds) > start + 200 and {m.mode for m in cmds[-100:]} == {mode}

    try_until(last_modes_are(ValveCommand.MODE_OPEN_LOOP),
              lambda: f"modes after mode:=open_loop: {modes_after(start)}")
    s = states[-1]
    set_param("mode", "hydromechanical")
    start = len(cmds)
    try_until(last_modes_are(ValveCommand.MODE_HYDROMECHANICAL),
              lambda: f"modes after mode:=hydromechanical: {modes_after(start)}")
    print(f"mode: open_loop commands MODE_OPEN_LOOP with F_S = {s.supporting_force:.1f} N, "
          f"back to MODE_HYDROMECHANICAL", flush=True)

    node.destroy_node()
    rclpy.shutdown()
    print("ALL OK", flush=True)


if __name__ == "__main__":
    main()
