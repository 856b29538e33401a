"""What the interop scripts in this folder share: failing with a message, waiting for a
condition (spinning an rclpy node, or polling for the raw-DDS script), driving the loop
with a demand and watching it settle, and calling a node's parameter services.

The scripts import it as `from probe import ...`: Python puts a script's own folder first
on its path, so they stay runnable as `python tests/interop/<script>.py`. rclpy is imported
only by the helpers that spin, so the Cyclone DDS script needs no ROS client library.
"""
import sys
import time


def fail(msg):
    """Reports the failed check on stdout (the test shows it) and exits 1."""
    print(f"FAIL: {msg}", flush=True)
    sys.exit(1)


def spin_until(node, predicate, timeout, what, step=0.05):
    """Spins `node` (`step` s at a time) until `predicate()` holds; fails after `timeout` s."""
    import rclpy

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=step)
        if predicate():
            return
    fail(f"timed out after {timeout} s waiting for {what}")


def spin_for(node, seconds, step=0.01):
    """Spins `node` for `seconds` s of wall time."""
    import rclpy

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=step)


def wait_until(predicate, timeout, what, step=0.02):
    """Polls `predicate()` every `step` s (no node to spin); fails after `timeout` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(step)
    fail(f"timed out after {timeout} s waiting for {what}")


class DemandLoop:
    """The loop as a test node drives it: `states` collects every BrakeState, `pub` (default
    QoS: reliable, keep-last 10) sends `msg`, a ForceDemand of `demand` [N], once the
    controller's reader has matched it (else the script fails after `timeout` s)."""

    def __init__(self, node, ns, demand, timeout):
        from brake_msgs.msg import BrakeState, ForceDemand

        self.states = []
        node.create_subscription(BrakeState, f"{ns}/brake_state", self.states.append, 10)
        self.pub = node.create_publisher(ForceDemand, f"{ns}/force_demand", 10)
        spin_until(node, lambda: self.pub.get_subscription_count() >= 1, timeout,
                   "the controller to match force_demand")
        self.msg = ForceDemand()
        self.msg.force = demand

    def settled(self, tolerance=0.01):
        """Sends the demand again (like `ros2 topic pub -r`: keep saying it); true when the
        last 200 supporting_force values are all within `tolerance` of it."""
        self.pub.publish(self.msg)
        recent = self.states[-200:]
        target = self.msg.force
        return len(recent) == 200 and all(abs(m.supporting_force - target) < tolerance * target for m in recent)


class Params:
    """The GetParameters/SetParameters services of node `target` (e.g. /brake/brake_controller),
    called from `node`; every call fails the script after `timeout` s without an answer."""

    def __init__(self, node, target, timeout):
        from rcl_interfaces.srv import GetParameters, SetParameters

        self.node, self.timeout = node, timeout
        self.get = node.create_client(GetParameters, f"{target}/get_parameters")
        self.put = node.create_client(SetParameters, f"{target}/set_parameters")
        for c in (self.get, self.put):
            if not c.wait_for_service(timeout_sec=timeout):
                fail(f"service {c.srv_name} not available")

    def call(self, client, req):
        import rclpy

        fut = client.call_async(req)
        rclpy.spin_until_future_complete(self.node, fut, timeout_sec=self.timeout)
        if fut.result() is None:
            fail(f"{client.srv_name}: no answer")
        return fut.result()

    def get_double(self, name):
        from rcl_interfaces.srv import GetParameters

        return self.call(self.get, GetParameters.Request(names=[name])).values[0].double_value

    def set(self, name, value):
        """The SetParametersResult of setting `name` to `value` (a string or a double)."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        if isinstance(value, str):
            v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        else:
            v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        p = Parameter(name=name, value=v)
        return self.call(self.put, SetParameters.Request(parameters=[p])).results[0]
