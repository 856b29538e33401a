# The controller's state after it answered one lockstep step (published before that step's
# valve_command): everything its next step needs, so a restarted controller continues
# where the killed one stopped. The controller publishes it on `controller_state`; the
# plant keeps the latest and sends it back on `controller_state_held` while it waits for
# a valve_command (docs/fail_safe.md, "Restart in lockstep").
# header.stamp is the step answered (the plant's time of that step).
std_msgs/Header header
# Spool position y after the step [m] (the command's spool_position).
float64 spool_position
# Spool velocity dy/dt after the step [m/s].
float64 spool_velocity
# Set force F_S,set of the command [N].
float64 set_force
# Mode of the command (ValveCommand.MODE_*).
uint8 mode
# Demand the step applied [N].
float64 demand
